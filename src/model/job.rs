//! A training run from start to end: its inputs from a dataset (the windows of both split
//! sides, the data summary the checkpoint carries, the paper's model-selection measure), how it
//! starts or resumes (falling back to the previous checkpoint when the last is damaged), and
//! `run.json`. `behave train` and `behave sweep` run it; the workbench's training panel uses its
//! inputs.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use crate::data::Dataset;
use crate::data::extraction::Features;
use crate::data::windows::SplitSide;
use crate::model::batch::WindowSet;
use crate::model::checkpoint::{self, DataSummary};
use crate::model::network::Generator;
use crate::model::training::{self, LAST_CHECKPOINT, PREVIOUS_CHECKPOINT, Progress, Run, TrainConfig, Trainer};
use crate::model::{Backend, ModelConfig};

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
            train_recordings: pick(SplitSide::Train).map(|f| f.recording_key()).collect(),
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

/// How a training run starts.
pub enum Start {
    /// A new run; refused when `out` already holds one. Optionally from another checkpoint's
    /// weights (fine-tuning).
    Fresh { config: TrainConfig, init: Option<PathBuf> },
    /// Continues the run in `out`; `configure` turns the checkpoint's settings into the run's
    /// (e.g. more epochs).
    Resume { configure: Box<dyn Fn(TrainConfig) -> anyhow::Result<TrainConfig>> },
    /// Continues the run in `out` when there is one, else starts it with `config` (a sweep's
    /// run, which may have been interrupted).
    Continue { config: TrainConfig },
}

/// One training run as `behave train` and `behave sweep` run it: the data (already loaded and
/// cut to the run's scenarios), what to train, where, and how it starts.
pub struct TrainJob<'a> {
    pub dataset: &'a Dataset,
    /// The network: a variant's sizes (and whether its decoder reads the seed's motion).
    pub model: ModelConfig,
    pub backend: Backend,
    pub out: PathBuf,
    pub start: Start,
    /// The command that asked for it (recorded in `run.json`).
    pub command: Vec<String>,
}

/// Continues from `out/last.ckpt`, or, when that file cannot be used (damaged, cut short,
/// missing after a crash between two writes), from `out/last.prev.ckpt`, the epoch before;
/// the note says what happened.
fn resume(
    out: &Path,
    configure: &dyn Fn(TrainConfig) -> anyhow::Result<TrainConfig>,
    device: &burn::tensor::Device,
    model: &ModelConfig,
) -> anyhow::Result<(Trainer, Option<String>)> {
    let attempt = |path: &Path| -> anyhow::Result<Trainer> {
        let header = checkpoint::read_header(path)?;
        let config = configure(header.train.clone())?;
        Ok(Trainer::resume(path, config, device.clone(), model)?)
    };
    let last = out.join(LAST_CHECKPOINT);
    let prev = out.join(PREVIOUS_CHECKPOINT);
    match attempt(&last) {
        Ok(t) => Ok((t, None)),
        Err(e) if prev.exists() => {
            let first = format!("{e:#}");
            match attempt(&prev) {
                Ok(t) => {
                    let note = format!("{first}; resuming from {} (epoch {}) instead", prev.display(), t.epoch);
                    Ok((t, Some(note)))
                }
                Err(e2) => anyhow::bail!("{first}; and the previous checkpoint: {e2:#}"),
            }
        }
        Err(e) => Err(e),
    }
}

/// What the training loop reports, and the lines a run says to its user.
pub enum JobEvent<'a> {
    /// A line to show as it is (the run's start, a resume note).
    Note(String),
    Progress(&'a Progress),
}

/// Runs a training job to its end (or to `stop`): prepares the windows, starts or resumes the
/// trainer, writes `out/run.json`, and trains with the paper's model selection.
pub fn run(job: TrainJob<'_>, stop: &AtomicBool, mut events: impl FnMut(JobEvent<'_>)) -> anyhow::Result<()> {
    let model = job.model;
    model.validate().map_err(|e| anyhow::anyhow!("model: {e}"))?;
    let device = job.backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let prepared = TrainingData::new(job.dataset, &model);
    let out = &job.out;
    let has_run = out.join(LAST_CHECKPOINT).exists() || out.join(PREVIOUS_CHECKPOINT).exists();
    let (mut trainer, resumed, init) = match job.start {
        Start::Resume { configure } => {
            let (t, note) = resume(out, &*configure, &device, &model)?;
            if let Some(n) = note {
                events(JobEvent::Note(format!("warning: {n}")));
            }
            (t, true, None)
        }
        Start::Continue { config } if has_run => {
            let (t, note) = resume(out, &move |_| Ok(config.clone()), &device, &model)?;
            if let Some(n) = note {
                events(JobEvent::Note(format!("warning: {n}")));
            }
            (t, true, None)
        }
        Start::Fresh { .. } if has_run => {
            anyhow::bail!(
                "{}: a run is already here (pass --resume to continue it, or choose another --out)",
                out.join(LAST_CHECKPOINT).display()
            )
        }
        Start::Fresh { config, init } => {
            let mut t = Trainer::new(model, config, device.clone());
            if let Some(p) = &init {
                t.init_from(p)?;
            }
            (t, false, init)
        }
        Start::Continue { config } => (Trainer::new(model, config, device.clone()), false, None),
    };
    trainer.config.validate().map_err(|e| anyhow::anyhow!("training setting {e}"))?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create folder", out.display()))?;
    let data = prepared.summary.clone();
    let run_info = serde_json::json!({
        "command": job.command,
        "backend": job.backend.name(),
        "engine": trainer.engine(),
        "model": trainer.model,
        "train": trainer.config,
        "data": data,
        "resumed_at_epoch": resumed.then_some(trainer.epoch),
        "initialised_from": init.as_ref().map(|p| p.display().to_string()),
    });
    crate::fsutil::write_atomically(&out.join("run.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &run_info).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .with_context(|| format!("{}: cannot write run.json", out.display()))?;
    events(JobEvent::Note(format!(
        "training {} on {} ({} train / {} test windows), {} backend, {} epochs{}, out {}",
        model.variant,
        data.dataset,
        data.train_windows,
        data.test_windows,
        job.backend.name(),
        trainer.config.epochs,
        if resumed { format!(" (resuming after epoch {})", trainer.epoch) } else { String::new() },
        out.display()
    )));
    // The paper's model selection: S1 + S2 + S3 of closed-loop generation on the test samples.
    let select_device = trainer.device.clone();
    let select = |g: &Generator| prepared.selection(g, &model, &select_device);
    let run = Run {
        train: &prepared.train,
        test: &prepared.test,
        data,
        out,
        stop,
        select: (!prepared.test_features.is_empty()).then_some(&select as &dyn Fn(&Generator) -> [f64; 3]),
    };
    training::train(&mut trainer, run, |p| events(JobEvent::Progress(&p)))?;
    Ok(())
}
