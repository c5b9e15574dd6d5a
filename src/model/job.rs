//! A training run's inputs from a dataset: the windows of both split sides, the data summary
//! the checkpoint carries, and the paper's model-selection measure. Shared by `behave train`
//! and the workbench's training panel.

use crate::data::Dataset;
use crate::data::extraction::Features;
use crate::data::windows::SplitSide;
use crate::model::batch::WindowSet;
use crate::model::ModelConfig;
use crate::model::checkpoint::DataSummary;
use crate::model::network::Generator;

pub struct TrainingData<'a> {
    pub train: WindowSet,
    pub test: WindowSet,
    pub summary: DataSummary,
    /// The test side's samples (closed-loop S1–S3 for model selection).
    pub test_features: Vec<&'a Features>,
}

impl<'a> TrainingData<'a> {
    /// Splits `dataset` 90/10 by identity and cuts its windows for `model`.
    pub fn new(dataset: &'a Dataset, model: &ModelConfig) -> TrainingData<'a> {
        let sides = dataset.splits();
        let pick = |side| dataset.samples.iter().zip(&sides).filter(move |(_, s)| **s == side).map(|(d, _)| &d.features);
        let train = WindowSet::new(pick(SplitSide::Train), model);
        let test = WindowSet::new(pick(SplitSide::Test), model);
        let mut scenarios: Vec<String> = dataset.samples.iter().map(|s| s.id.scenario.to_string()).collect();
        scenarios.sort();
        scenarios.dedup();
        let summary = DataSummary {
            dataset: dataset.describe(),
            scenarios,
            train_samples: train.samples(),
            train_windows: train.len(),
            test_samples: test.samples(),
            test_windows: test.len(),
        };
        TrainingData { train, test, summary, test_features: pick(SplitSide::Test).collect() }
    }

    /// The paper's model selection: S1, S2, S3 (overall rows) of closed-loop generation on the
    /// test samples, for `training::Run::select`.
    pub fn selection(&self, generator: &Generator, model: &ModelConfig, device: &burn::tensor::Device) -> [f64; 3] {
        let s = crate::eval::selection_summary(generator, model, &self.test_features, device);
        [s.s1, s.s2, s.s3]
    }
}
