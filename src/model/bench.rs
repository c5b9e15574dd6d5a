//! `behave bench`: the workload of `shared/bench/pytorch_reference.py`, so that the two can be
//! compared on one machine. Training: batch 100, full variant, one rollout of 7 windows
//! (l = 30, n = 5: 7 encoder passes, 35 decoder steps) with teacher forcing on the first, one D
//! step and one G step with Adam and global norm clipping. Generation: one closed-loop step at
//! batch 1 (encode 15 user poses, decode one pose, read it back), fed back into the next — on
//! the path the workbench and a robot use ([`HostGenerator`]), and through burn on `device`.

use std::time::Instant;

use burn::module::Module;
use burn::tensor::{Device, Distribution, Tensor};
use serde::Serialize;

use super::batch::Batch;
use super::host::HostGenerator;
use super::training::{EngineInfo, TrainConfig, Trainer};
use super::{ModelConfig, Variant};

/// The recurrent products on our panel kernels against `gemm` (`cargo bench --bench ops`).
pub use super::kernels::panels::{ProductTiming, time_products};

/// What `behave bench` prints.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub backend: String,
    /// What computed the training gradients, on which threads, at which precision.
    pub engine: EngineInfo,
    /// The first (untimed) iteration: on a GPU it includes compiling and tuning the kernels.
    pub warm_up_ms: f64,
    pub train_ms_per_iter: f64,
    /// One step of [`HostGenerator`] (what generation one sequence at a time runs).
    pub generate_ms_per_step: f64,
    /// The same step as burn tensors on the benchmarked device.
    pub generate_device_ms_per_step: f64,
    pub peak_rss_mb: f64,
    pub iterations: usize,
}

/// Peak resident memory of this process (Linux; 0 elsewhere).
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok()))
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}

/// Runs the benchmark on `device`: one warm-up iteration, then `iterations` timed ones (their
/// mean, as the PyTorch script reports); generation: 10 warm-up steps, 200 timed.
pub fn run(device: Device, backend: &str, iterations: usize) -> BenchReport {
    let model = ModelConfig::paper(Variant::Full);
    let mut trainer = Trainer::new(model, TrainConfig::paper(), device.clone());
    let engine = trainer.engine();
    let ad = device.clone().autodiff();
    let (b, m, n, l) = (100, model.windows.m, model.windows.n, model.windows.l);
    let uniform = Distribution::Uniform(0.0, 1.0);
    let batch = || Batch {
        users: Tensor::random([b, m + l, model.user_dim], uniform, &ad),
        seed: Tensor::random([b, 1, model.robot_dim], uniform, &ad),
        target: Tensor::random([b, n, model.robot_dim], uniform, &ad),
        future: Tensor::random([b, n, model.robot_dim], uniform, &ad),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let warm_up = Instant::now();
    trainer.step(batch());
    let _ = device.sync();
    let warm_up_ms = warm_up.elapsed().as_secs_f64() * 1000.0;
    let started = Instant::now();
    for _ in 0..iterations {
        trainer.step(batch());
    }
    let _ = device.sync();
    let train_ms = started.elapsed().as_secs_f64() * 1000.0 / iterations.max(1) as f64;

    let g = trainer.generator.valid();
    let users = Tensor::<3>::random([1, m, model.user_dim], uniform, &device);
    let seed = Tensor::<2>::random([1, model.robot_dim], uniform, &device);
    const WARM_UP: usize = 10;
    const STEPS: usize = 200;
    let mut pose = seed.clone();
    let mut timed = Instant::now();
    for k in 0..WARM_UP + STEPS {
        if k == WARM_UP {
            timed = Instant::now();
        }
        pose = g.step(users.clone(), pose.unsqueeze_dim(1), None);
        // A robot needs the pose every tick: reading it back is part of the step.
        let _ = pose.to_data();
    }
    let device_ms = timed.elapsed().as_secs_f64() * 1000.0 / STEPS as f64;

    let host = HostGenerator::new(&g);
    let host_users: Vec<f32> = users.into_data().iter::<f32>().collect();
    let mut pose: Vec<f32> = seed.into_data().iter::<f32>().collect();
    for k in 0..WARM_UP + STEPS {
        if k == WARM_UP {
            timed = Instant::now();
        }
        pose = host.step(&host_users, &pose, &[]);
    }
    let host_ms = timed.elapsed().as_secs_f64() * 1000.0 / STEPS as f64;
    BenchReport {
        backend: backend.to_string(),
        engine,
        warm_up_ms,
        train_ms_per_iter: train_ms,
        generate_ms_per_step: host_ms,
        generate_device_ms_per_step: device_ms,
        peak_rss_mb: peak_rss_mb(),
        iterations,
    }
}
