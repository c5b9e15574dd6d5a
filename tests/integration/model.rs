//! The network trains, saves and loads on the CPU (flex) and on wgpu (in CI: Mesa's software
//! Vulkan device). With `BEHAVE_REQUIRE_GPU=1` a missing wgpu adapter fails these tests instead
//! of skipping the wgpu parts.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use behave::data::synthetic::SynthConfig;
use behave::data::{Dataset, ScenarioId};
use behave::model::batch::WindowSet;
use behave::model::checkpoint::{self, CheckpointError, DataSummary};
use behave::model::training::{self, Progress, Run, TrainConfig, Trainer};
use behave::model::{ModelConfig, Variant};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

use crate::support::wgpu;

fn small_dataset() -> Dataset {
    let config = SynthConfig::new(5, 3, vec![ScenarioId(5), ScenarioId(8)]);
    Dataset::synthetic(&config).unwrap()
}

fn windows(ds: &Dataset, model: &ModelConfig) -> WindowSet {
    WindowSet::new(ds.samples.iter().map(|s| &s.features), model)
}

fn quick(lr: f64) -> TrainConfig {
    TrainConfig { lr_generator: lr, lr_discriminator: lr * 0.2, batch_size: 16, ..TrainConfig::paper() }
}

/// Trains `iterations` steps on one fixed batch; returns the MSE term before and after.
fn overfit(device: Device, iterations: usize) -> (f64, f64) {
    let model = ModelConfig::paper(Variant::Full);
    let ds = small_dataset();
    let set = windows(&ds, &model);
    let mut trainer = Trainer::new(model, quick(2e-3), device);
    let idx: Vec<usize> = (0..16).map(|i| i * 7).collect();
    let batch = trainer.batch(&set, &idx);
    let first = trainer.step(batch).mse;
    let mut last = first;
    for _ in 0..iterations {
        let batch = trainer.batch(&set, &idx);
        last = trainer.step(batch).mse;
    }
    (first, last)
}

#[test]
fn a_fixed_batch_is_learned_on_the_cpu() {
    let (first, last) = overfit(Device::flex(), 40);
    eprintln!("cpu: mse {first:.5} -> {last:.5}");
    assert!(last < first / 5.0, "mse {first} -> {last}");
}

/// Training on wgpu is the same training: from the same weights and optimizer state, two steps
/// on wgpu give the CPU's losses (to float32 summation order), so what
/// `a_fixed_batch_is_learned_on_the_cpu` shows holds there too. (This replaced a 40-step
/// overfit run on wgpu, which took 9 minutes of CI on lavapipe and checked less: a wrong
/// gradient can still descend. docs/PERFORMANCE.md, "CI time".)
#[test]
fn training_steps_on_wgpu_equal_the_steps_on_the_cpu() {
    let Some(gpu) = wgpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let model = ModelConfig::paper(Variant::Full);
    let ds = small_dataset();
    let set = windows(&ds, &model);
    // Teacher forcing always: no draw that the two could make differently.
    let config = TrainConfig { teacher_forcing: 1.0, ..quick(2e-3) };
    let start = dir.path().join("start.ckpt");
    Trainer::new(model, config.clone(), Device::flex()).save(&start, &summary(), None).unwrap();
    let mut on_cpu = Trainer::resume(&start, config.clone(), Device::flex(), &model).unwrap();
    let mut on_gpu = Trainer::resume(&start, config, gpu, &model).unwrap();
    let idx: Vec<usize> = (0..16).map(|i| i * 7).collect();
    let mut mse = Vec::new();
    for step in 0..2 {
        let (a, b) = (on_cpu.batch(&set, &idx), on_gpu.batch(&set, &idx));
        let (a, b) = (on_cpu.step(a), on_gpu.step(b));
        eprintln!("step {step}: cpu {a:?}\n        wgpu {b:?}");
        for (name, x, y) in [
            ("L_G", a.generator, b.generator),
            ("L_D", a.discriminator, b.discriminator),
            ("MSE", a.mse, b.mse),
            ("adversarial", a.adversarial, b.adversarial),
        ] {
            // Measured on lavapipe: identical at step 0, within 2e-7 relative at step 1.
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1e-2), "step {step}: {name} cpu {x} vs wgpu {y}");
        }
        mse.push(b.mse);
    }
    // The first step did something: the batch's error fell.
    assert!(mse[1] < mse[0], "wgpu mse {mse:?}");
}

fn outputs(g: &behave::model::network::Generator, model: &ModelConfig, device: &Device) -> Vec<f32> {
    let u: Vec<f32> = (0..model.windows.m * model.user_dim).map(|i| ((i * 37 % 101) as f32 / 101.0) - 0.5).collect();
    let r: Vec<f32> = (0..model.robot_dim).map(|i| i as f32 / 20.0).collect();
    let users = Tensor::<3>::from_data(TensorData::new(u, [1, model.windows.m, model.user_dim]), device);
    let mut pose = Tensor::<2>::from_data(TensorData::new(r, [1, model.robot_dim]), device);
    let mut out = Vec::new();
    for _ in 0..5 {
        pose = g.step(users.clone(), pose.unsqueeze_dim(1), None);
        out.extend(pose.to_data().try_to_vec::<f32>().unwrap());
    }
    out
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn summary() -> DataSummary {
    DataSummary { dataset: "test".into(), ..Default::default() }
}

/// Outputs agree across backends to 1e-4 (float32 kernels differ in summation order).
const ACROSS_BACKENDS: f32 = 1e-4;

#[test]
fn checkpoints_load_on_the_other_backend_with_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let model = ModelConfig::paper(Variant::Full);
    let ds = small_dataset();
    let set = windows(&ds, &model);
    let cpu = Device::flex();
    let mut trainer = Trainer::new(model, quick(1e-3), cpu.clone());
    for k in 0..3 {
        let idx: Vec<usize> = (k * 10..k * 10 + 8).collect();
        let batch = trainer.batch(&set, &idx);
        trainer.step(batch);
    }
    let path = dir.path().join("cpu.ckpt");
    trainer.save_generator(&path, &summary(), None).unwrap();
    let want = outputs(&trainer.generator.valid(), &model, &cpu);
    let on_cpu = checkpoint::load(&path, &cpu, Some(&model)).unwrap();
    assert_eq!(max_diff(&outputs(&on_cpu.generator, &model, &cpu), &want), 0.0, "same backend: identical");
    assert!(on_cpu.discriminator.is_none() && !on_cpu.can_resume());
    if let Some(gpu) = wgpu() {
        let on_gpu = checkpoint::load(&path, &gpu, Some(&model)).unwrap();
        let got = outputs(&on_gpu.generator, &model, &gpu);
        assert!(max_diff(&got, &want) < ACROSS_BACKENDS, "cpu → wgpu: {}", max_diff(&got, &want));
        // And back: saved on wgpu, loaded on the CPU.
        let back = dir.path().join("gpu.ckpt");
        let header = trainer.header(&summary(), None);
        let parts = checkpoint::Parts { generator: &on_gpu.generator, discriminator: None, optimizers: None };
        checkpoint::save(&back, header, parts).unwrap();
        let again = checkpoint::load(&back, &cpu, Some(&model)).unwrap();
        assert!(max_diff(&outputs(&again.generator, &model, &cpu), &want) < ACROSS_BACKENDS);
    }
}

#[test]
fn a_checkpoint_of_another_variant_or_size_is_refused_with_what_differs() {
    let dir = tempfile::tempdir().unwrap();
    let model = ModelConfig::paper(Variant::Full);
    let trainer = Trainer::new(model, TrainConfig::paper(), Device::flex());
    let path = dir.path().join("full.ckpt");
    trainer.save_generator(&path, &summary(), None).unwrap();
    let err = checkpoint::load(&path, &Device::flex(), Some(&ModelConfig::paper(Variant::Robot3d))).err().unwrap();
    let msg = err.to_string();
    assert!(msg.contains("full.ckpt") && msg.contains("variant: robot-3d vs full") && msg.contains("robot pose size: 24 vs 10"), "{msg}");
    // A checkpoint whose sizes are not the code's (an older or edited file).
    let mut header = trainer.header(&summary(), None);
    header.model.decoder_hidden = 256;
    let odd = dir.path().join("odd.ckpt");
    let small = ModelConfig { decoder_hidden: 256, ..model };
    let g = behave::model::network::Generator::new(&small, &Device::flex());
    checkpoint::save(&odd, header, checkpoint::Parts { generator: &g, discriminator: None, optimizers: None }).unwrap();
    let msg = checkpoint::load(&odd, &Device::flex(), None).err().unwrap().to_string();
    assert!(msg.contains("decoder hidden: 256 vs 512"), "{msg}");
    // A decoder that reads its seed's motion: the header says so, the file loads as it was
    // saved (a checkpoint without the field is the paper's decoder), and a run that asks for
    // the paper's decoder is told what differs.
    let moving = ModelConfig::paper(Variant::Full).with_seed_motion(3);
    let trainer = Trainer::new(moving, TrainConfig::paper(), Device::flex());
    let path = dir.path().join("motion.ckpt");
    trainer.save_generator(&path, &summary(), None).unwrap();
    let back = checkpoint::load(&path, &Device::flex(), None).unwrap();
    assert_eq!(back.header.model, moving);
    let recent = Tensor::<3>::from_data(
        TensorData::new((0..40).map(|i| (i as f32 * 0.37).sin()).collect::<Vec<f32>>(), [1, 4, 10]),
        &Device::flex(),
    );
    let users = Tensor::<3>::zeros([1, moving.windows.m, moving.user_dim], &Device::flex());
    let (a, b) = (trainer.generator.valid().step(users.clone(), recent.clone(), None), back.generator.step(users, recent.clone(), None));
    assert!((a - b).abs().max().into_scalar::<f32>() < 1e-6);
    let msg = checkpoint::load(&path, &Device::flex(), Some(&model)).err().unwrap().to_string();
    assert!(msg.contains("seed motion (steps): 0 vs 3"), "{msg}");
    let mut header = trainer.header(&summary(), None);
    header.model.seed_motion = 7;
    let wrong = dir.path().join("wrong.ckpt");
    checkpoint::save(&wrong, header, checkpoint::Parts { generator: &back.generator, discriminator: None, optimizers: None }).unwrap();
    let msg = checkpoint::load(&wrong, &Device::flex(), None).err().unwrap().to_string();
    assert!(msg.contains("must be less than n = 5"), "{msg}");
    // A paper checkpoint starts a run that reads the seed's motion (`--init`): the velocity's
    // weights at zero, so it generates what the paper checkpoint does, whatever the motion.
    let mut widened = Trainer::new(moving, TrainConfig::paper(), Device::flex());
    widened.init_from(&dir.path().join("full.ckpt")).unwrap();
    let paper = checkpoint::load(&dir.path().join("full.ckpt"), &Device::flex(), None).unwrap();
    let users = Tensor::<3>::from_data(
        TensorData::new((0..15 * 25).map(|i| (i as f32 * 0.11).cos()).collect::<Vec<f32>>(), [1, 15, 25]),
        &Device::flex(),
    );
    let newest = recent.clone().slice([0..1, 3..4]);
    let want = paper.generator.step(users.clone(), newest, None);
    let got = widened.generator.valid().step(users, recent, None);
    assert!((got - want).abs().max().into_scalar::<f32>() < 1e-6);
    // An encoder that reads 30 user poses (`--user-window 30`): saved and loaded as it was, a
    // run of the paper's window is told what differs, a window of 0 or over 100 poses is refused,
    // and a paper checkpoint starts such a run unchanged (its weights do not depend on m).
    let long = ModelConfig::paper(Variant::Full).with_user_window(30);
    assert_eq!(long.windows.m, 30);
    let trainer = Trainer::new(long, TrainConfig::paper(), Device::flex());
    let path = dir.path().join("long.ckpt");
    trainer.save_generator(&path, &summary(), None).unwrap();
    assert_eq!(checkpoint::load(&path, &Device::flex(), None).unwrap().header.model, long);
    let msg = checkpoint::load(&path, &Device::flex(), Some(&model)).err().unwrap().to_string();
    assert!(msg.contains("windows (m, n, l)") && msg.contains("m: 15") && msg.contains("m: 30"), "{msg}");
    for m in [0, 101] {
        let e = ModelConfig::paper(Variant::Full).with_user_window(m).validate().unwrap_err().to_string();
        assert!(e.contains(&format!("user window of {m} poses")), "{e}");
    }
    let mut longer = Trainer::new(long, TrainConfig::paper(), Device::flex());
    longer.init_from(&dir.path().join("full.ckpt")).unwrap();
    assert_eq!(longer.model.windows.m, 30);
    assert_eq!(params(&longer.generator.valid()), params(&paper.generator));
}

#[test]
fn truncated_or_foreign_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let model = ModelConfig::paper(Variant::NoGan);
    let trainer = Trainer::new(model, TrainConfig::paper(), Device::flex());
    let path = dir.path().join("a.ckpt");
    trainer.save(&path, &summary(), None).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for cut in [0, 5, 20, 30, 200, bytes.len() / 2, bytes.len() - 1] {
        let p = dir.path().join(format!("cut{cut}.ckpt"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let err = checkpoint::load(&p, &Device::flex(), None).err().unwrap_or_else(|| panic!("cut {cut} loaded"));
        assert!(
            matches!(err, CheckpointError::Truncated { .. } | CheckpointError::Foreign { .. } | CheckpointError::Header { .. }),
            "{err}"
        );
    }
    // Damaged inside a section (right length, wrong bytes).
    let mut bad = bytes.clone();
    let n = bad.len();
    for b in &mut bad[n - 4000..n - 3000] {
        *b ^= 0x5A;
    }
    let p = dir.path().join("damaged.ckpt");
    std::fs::write(&p, &bad).unwrap();
    let err = checkpoint::load(&p, &Device::flex(), None).err().expect("a damaged checkpoint loaded");
    assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
    let p = dir.path().join("text.ckpt");
    std::fs::write(&p, "hello").unwrap();
    assert!(matches!(checkpoint::load(&p, &Device::flex(), None), Err(CheckpointError::Foreign { .. })));
}

/// Every parameter value, in module order.
fn params(g: &behave::model::network::Generator) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
            self.0.extend(p.val().to_data().try_to_vec::<f32>().unwrap());
        }
    }
    let mut c = Collect(Vec::new());
    g.visit(&mut c);
    c.0
}

#[test]
fn resume_continues_from_the_saved_epoch_with_the_same_optimizer_state() {
    let dir = tempfile::tempdir().unwrap();
    let model = ModelConfig::paper(Variant::Full);
    let ds = small_dataset();
    let set = windows(&ds, &model);
    // Deterministic steps: always teacher forcing, no shuffling influence on the compared step.
    let config = TrainConfig { teacher_forcing: 1.0, epochs: 2, max_batches: 2, ..quick(1e-3) };
    let mut original = Trainer::new(model, config.clone(), Device::flex());
    let stop = AtomicBool::new(false);
    let run = Run { train: &set, validation: &set, data: summary(), out: dir.path(), stop: &stop, select: None, keep_epochs: false };
    let mut epochs = Vec::new();
    training::train(&mut original, run, |p| {
        if let Progress::Epoch(r) = p {
            epochs.push(r.epoch)
        }
    })
    .unwrap();
    assert_eq!(epochs, [1, 2]);
    let log = std::fs::read_to_string(dir.path().join("train.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 2);
    assert!(dir.path().join("best.ckpt").exists());

    let last = dir.path().join("last.ckpt");
    let mut resumed = Trainer::resume(&last, config.clone(), Device::flex(), &model).unwrap();
    assert_eq!(resumed.epoch, 2);
    // The same step on the original and on the resumed trainer gives the same parameters …
    let idx: Vec<usize> = (0..8).collect();
    let batch = original.batch(&set, &idx);
    original.step(batch);
    let batch = resumed.batch(&set, &idx);
    resumed.step(batch);
    let (a, b) = (params(&original.generator), params(&resumed.generator));
    assert!(max_diff(&a, &b) < 1e-6, "resumed step differs by {}", max_diff(&a, &b));
    // … which fresh optimizers (Adam moments lost) would not.
    let ck = checkpoint::load(&last, &Device::flex().autodiff(), Some(&model)).unwrap();
    let mut fresh = Trainer::new(model, config, Device::flex());
    fresh.generator = ck.generator;
    fresh.discriminator = ck.discriminator;
    let batch = fresh.batch(&set, &idx);
    fresh.step(batch);
    assert!(max_diff(&a, &params(&fresh.generator)) > 1e-5, "the optimizer state must matter");
    // Extending the run continues at epoch 3.
    let more = TrainConfig { epochs: 3, ..resumed.config.clone() };
    let mut cont = Trainer::resume(&last, more, Device::flex(), &model).unwrap();
    let run = Run { train: &set, validation: &set, data: summary(), out: dir.path(), stop: &stop, select: None, keep_epochs: false };
    let mut seen = Vec::new();
    training::train(&mut cont, run, |p| {
        if let Progress::Epoch(r) = p {
            seen.push(r.epoch)
        }
    })
    .unwrap();
    assert_eq!(seen, [3]);
    assert_eq!(checkpoint::read_header(Path::new(&last)).unwrap().epoch, 3);
}
