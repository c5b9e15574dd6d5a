//! The bundled checkpoint is a working model: it loads on the CPU, says what it is, fits the
//! size budget, and generates better than an untrained network on the embedded test split.

use behave::data::Dataset;
use behave::data::windows::SplitSide;
use behave::model::batch::WindowSet;
use behave::model::checkpoint;
use behave::model::network::Generator;
use behave::model::training::validation_mse;
use behave::model::{ModelConfig, Variant};
use burn::tensor::Device;

#[test]
fn the_bundled_checkpoint_loads_and_beats_an_untrained_network() {
    let path = checkpoint::bundled_path();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size <= 8 * 1024 * 1024, "{size} bytes");
    let model = ModelConfig::paper(Variant::Full);
    let device = Device::flex();
    let ck = checkpoint::load(&path, &device, Some(&model)).unwrap();
    assert_eq!(ck.header.model, model);
    assert!(ck.header.data.dataset.starts_with("embedded synthetic set"), "{}", ck.header.data.dataset);
    assert!(ck.header.epoch >= 1);

    let ds = Dataset::embedded().unwrap();
    let sides = ds.splits();
    let test = WindowSet::new(ds.samples.iter().zip(&sides).filter(|(_, s)| **s == SplitSide::Test).map(|(d, _)| &d.features), &model);
    assert_eq!(test.len(), ck.header.data.test_windows, "the same test split it was validated on");
    let trained = validation_mse(&ck.generator, &model, &test, &device);
    device.seed(3);
    let untrained = validation_mse(&Generator::new(&model, &device), &model, &test, &device);
    eprintln!("closed-loop validation MSE: bundled {trained:.5}, untrained {untrained:.5}");
    assert!(trained < untrained / 5.0, "bundled {trained} vs untrained {untrained}");
    // The run selected it by S1 + S2 + S3 of closed-loop generation on the test samples (the
    // paper's selection) and recorded that sum: generation is deterministic, so it re-measures.
    let samples: Vec<&behave::data::extraction::Features> =
        ds.samples.iter().zip(&sides).filter(|(_, s)| **s == SplitSide::Test).map(|(d, _)| &d.features).collect();
    let selection = behave::eval::selection_summary(&ck.generator, &model, &samples, &device).selection();
    let recorded = ck.header.validation.expect("the bundled checkpoint records its validation");
    assert!((recorded - selection).abs() < 1e-4, "recorded S1+S2+S3 {recorded}, measured {selection}");
}
