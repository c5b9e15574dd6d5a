//! Training (paper §3.6): the generator G (encoder + decoder) and the discriminator D, trained in
//! alternation with two Adam optimizers.
//!
//! One iteration, reading like the paper:
//! 1. roll G out on a batch of windows: the current window R̄_t with teacher forcing
//!    (p = 0.5 per step, from a seeded host RNG), then closed-loop windows up to R̄_{t+l};
//! 2. D step: L_D = 0.5·BCE(D(R̄_{t+l} gt), 1) + 0.5·BCE(D(R̄_{t+l} gen, detached), 0);
//! 3. G step: L_G = 100·MSE(R̄_t gt, R̄_t gen) + 10·BCE(D(R̄_{t+l} gen), 1), with the updated D.
//!
//! Each model's gradient is clipped to a global norm of 1.0 over all its parameters together
//! (like PyTorch's `clip_grad_norm_`; burn's built-in clipping works per tensor). `no-gan` has no
//! D and trains on the MSE term; `original-gan` lets D judge R̄_t itself (l = 0).
//!
//! One engine on every backend: burn's autodiff, with each LSTM's recurrence one fused op
//! ([`super::lstm_op`]: its own kernels on the CPU, burn's fused ops on wgpu, a hand-written
//! backward), `GradientsParams`, the global-norm clipping and burn's Adam. [`Trainer::engine`]
//! says what ran (recorded in `run.json` and in each checkpoint).
//!
//! On the CPU the batch is cut into shards that run on their own threads: each shard rolls out a
//! copy of G whose parameters are fresh autodiff leaves with the same ids (burn locks each graph
//! separately, so shards do not wait on each other), and the shards' gradients are summed by
//! parameter, weighted by shard size — the gradient of the whole batch's mean loss, as one
//! batch would give it, up to float rounding. It exists because burn's CPU backend runs its
//! elementwise ops on one thread: one graph keeps only the matmuls parallel.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::ModelConfig;
use super::batch::{Batch, Seed, WindowSet};
use super::checkpoint::{self, CheckpointHeader, DataSummary, Parts, ROBOT_SCALING};
use super::network::{Discriminator, Generator};
use crate::rng::Rng;

/// Every training setting, with the paper's values as defaults. A TOML file or the command
/// line may override any of them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Passes over the training windows (paper: 300).
    pub epochs: usize,
    /// Windows per batch (paper: 100).
    pub batch_size: usize,
    /// Adam learning rate of G (paper: 1e-5).
    pub lr_generator: f64,
    /// Adam learning rate of D (paper: 1e-5).
    pub lr_discriminator: f64,
    /// Where both learning rates end, as a fraction of their start: they follow a half cosine
    /// from 1 to this over the run (paper: 1, constant).
    pub lr_decay_to: f64,
    pub adam_beta1: f32,
    pub adam_beta2: f32,
    /// Adam's ε (PyTorch's 1e-8, as the paper used; burn's default is 1e-5).
    pub adam_epsilon: f32,
    /// Global gradient norm limit per model (paper: 1.0).
    pub clip_norm: f64,
    /// Probability of feeding the ground-truth pose to the next decoder step (paper: 0.5).
    pub teacher_forcing: f64,
    /// Standard deviation of Gaussian noise added to each window's seed pose R_t, in the pose
    /// encoding's units (paper: 0). In operation the seed is the pose generated a step before,
    /// never exactly the ground truth; noise teaches the first step not to trust it blindly.
    pub seed_noise: f64,
    /// Where the seed noise ends, as a fraction of [`TrainConfig::seed_noise`]: it follows the
    /// learning rates' half cosine from 1 to this over the run (paper and presets: 1, constant).
    /// Noise on the seed makes the closed loop stable but also teaches the decoder to distrust
    /// the seed — where a motion such as a bow is carried (docs/results.md); a noise that fades
    /// keeps the first and gives back the second.
    pub seed_noise_to: f64,
    /// Standard deviation of one Gaussian offset per window added alike to its seed R_t, its
    /// targets R̄_t and its real future R̄_{t+l}, in the same units (paper: 0). Each performer
    /// has a rest pose of their own that only the seed tells; without this the best guess of
    /// the next pose pulls a noisy seed toward the population's rest, and in closed loop, step
    /// after step, the generated behaviour forgets where it started. A shared offset teaches
    /// the decoder to carry the seed's departure from the average forward.
    pub offset_noise: f64,
    /// Largest lag, in 10 Hz steps, of the seed (paper: 0): each window's seed is R_{t−k}
    /// instead of R_t, k drawn uniformly from 0..=this, while its targets stay R_{t+1..t+n}.
    /// In closed loop the generated behaviour mostly falls behind the ground truth rather than
    /// off it in a random direction; a seed that lags teaches the first step to catch up with
    /// what the user's poses say, where white noise on the seed teaches it to distrust it.
    pub seed_lag: usize,
    /// Share of windows (paper: 0) whose seed is not the ground truth R_t but the pose the
    /// generator itself reached at t, generating the window's sample in closed loop as in
    /// operation; the rollouts are redone with the current generator at the start of every
    /// epoch. Training then sees the states its own generation visits (its lag behind the
    /// ground truth, where it settles after a motion) with the ground truth's next poses as
    /// targets: DAgger's fix for exposure bias, with the recording as the expert.
    pub rollout_seeds: f64,
    /// α1, the weight of the MSE term of L_G (paper: 100).
    pub mse_weight: f64,
    /// α2, the weight of the adversarial term of L_G (paper: 10).
    pub adversarial_weight: f64,
    /// β1 = β2, the weights of L_D's two terms (paper: 0.5).
    pub discriminator_weight: f64,
    /// Seed of parameter initialisation, shuffling and teacher forcing.
    pub seed: u64,
    /// Stop an epoch after this many batches (0 = all): for short runs and tests.
    pub max_batches: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig::paper()
    }
}

/// A training setting out of its range: the message names it and says what it must be
/// (`batch_size = 0: must be at least 1`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidSetting(pub String);

/// The largest `epochs` accepted: the paper trains 300; a typo's 10⁹ would run for years.
pub const MAX_EPOCHS: usize = 100_000;
/// The largest `batch_size` accepted: about 12 GB of activations and gradients at the paper's
/// sizes (the embedded set has about 7,800 training windows in all).
pub const MAX_BATCH_SIZE: usize = 4096;

/// Named sets of training settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's settings (300 epochs, lr 1e-5, batch 100).
    Paper,
    /// Converges on the embedded synthetic set on a CPU in well under an hour.
    Quick,
    /// The whole pipeline in seconds (the quick settings, 2 epochs of 4 batches of 32 windows):
    /// a smoke test, e.g. of a sweep before it runs for hours, and the tests' sweeps.
    Tiny,
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Quick => "quick",
            Preset::Tiny => "tiny",
        }
    }
}

impl TrainConfig {
    pub fn paper() -> TrainConfig {
        TrainConfig {
            epochs: 300,
            batch_size: 100,
            lr_generator: 1e-5,
            lr_discriminator: 1e-5,
            lr_decay_to: 1.0,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_epsilon: 1e-8,
            clip_norm: 1.0,
            teacher_forcing: 0.5,
            seed_noise: 0.0,
            seed_noise_to: 1.0,
            offset_noise: 0.0,
            seed_lag: 0,
            rollout_seeds: 0.0,
            mse_weight: 100.0,
            adversarial_weight: 10.0,
            discriminator_weight: 0.5,
            seed: 1,
            max_batches: 0,
        }
    }

    /// What a 2-core CPU can do in a quarter of an hour: a larger learning rate decaying to
    /// 1/100 of itself, fewer epochs, and noise on the seed pose. (At a constant 1e-3 the
    /// closed-loop scores jumped by up to 5× from one epoch to the next, and decay alone did
    /// not settle them; with seed noise as well the last epochs are the best; 0.1 rather than
    /// 0.05 and 24 epochs rather than 16 lowered S1 + S2 + S3 from 0.28 to 0.25; docs/model.md.)
    pub fn quick() -> TrainConfig {
        TrainConfig { epochs: 24, lr_generator: 1e-3, lr_discriminator: 2e-4, lr_decay_to: 0.01, seed_noise: 0.1, ..TrainConfig::paper() }
    }

    /// Checks that every setting is in its valid range; the error names the first that is not
    /// (`batch_size = 0: must be at least 1`). Training refuses a configuration that fails this
    /// before any work starts, wherever it came from (preset, file, `--set`, a sweep).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let finite_in = |name: &str, v: f64, lo: f64, hi: f64, what: &str| -> Result<(), InvalidSetting> {
            if v.is_finite() && v >= lo && v <= hi { Ok(()) } else { Err(InvalidSetting(format!("{name} = {v}: must be {what}"))) }
        };
        let positive = |name: &str, v: f64| -> Result<(), InvalidSetting> {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(InvalidSetting(format!("{name} = {v}: must be a positive number"))) }
        };
        if self.epochs == 0 {
            return Err(InvalidSetting("epochs = 0: must be at least 1".into()));
        }
        if self.epochs > MAX_EPOCHS {
            return Err(InvalidSetting(format!("epochs = {}: must be at most {MAX_EPOCHS}", self.epochs)));
        }
        if self.batch_size == 0 {
            return Err(InvalidSetting("batch_size = 0: must be at least 1".into()));
        }
        if self.batch_size > MAX_BATCH_SIZE {
            return Err(InvalidSetting(format!(
                "batch_size = {}: must be at most {MAX_BATCH_SIZE} (a training batch holds about 3 MB a window at the paper's sizes)",
                self.batch_size
            )));
        }
        // No upper bound on the rates: a huge one is how a divergence is provoked on purpose
        // (the tests of the divergence guard), and training stops at the first non-finite loss.
        positive("lr_generator", self.lr_generator)?;
        positive("lr_discriminator", self.lr_discriminator)?;
        finite_in("lr_decay_to", self.lr_decay_to, f64::MIN_POSITIVE, 1.0, "in (0, 1] (a fraction of the starting rate)")?;
        finite_in("seed_noise_to", self.seed_noise_to, 0.0, 1.0, "in [0, 1] (a fraction of seed_noise)")?;
        finite_in("adam_beta1", self.adam_beta1 as f64, 0.0, 1.0 - f64::EPSILON, "in [0, 1)")?;
        finite_in("adam_beta2", self.adam_beta2 as f64, 0.0, 1.0 - f64::EPSILON, "in [0, 1)")?;
        positive("adam_epsilon", self.adam_epsilon as f64)?;
        positive("clip_norm", self.clip_norm)?;
        for (name, v) in [("teacher_forcing", self.teacher_forcing), ("rollout_seeds", self.rollout_seeds)] {
            finite_in(name, v, 0.0, 1.0, "a probability in [0, 1]")?;
        }
        for (name, v) in [
            ("seed_noise", self.seed_noise),
            ("offset_noise", self.offset_noise),
            ("mse_weight", self.mse_weight),
            ("adversarial_weight", self.adversarial_weight),
            ("discriminator_weight", self.discriminator_weight),
        ] {
            finite_in(name, v, 0.0, f64::MAX, "zero or positive")?;
        }
        if self.mse_weight == 0.0 && self.adversarial_weight == 0.0 {
            return Err(InvalidSetting("mse_weight = 0 and adversarial_weight = 0: the generator would learn nothing".into()));
        }
        if self.seed_lag > 14 {
            return Err(InvalidSetting(format!("seed_lag = {}: must be at most 14 (the user window's 15 poses)", self.seed_lag)));
        }
        Ok(())
    }

    /// The factor on both learning rates at `position` (0 = the run's start, 1 = its end).
    pub fn lr_factor(&self, position: f64) -> f64 {
        half_cosine(position, self.lr_decay_to)
    }

    /// The seed noise's standard deviation at `position`.
    pub fn seed_noise_at(&self, position: f64) -> f64 {
        self.seed_noise * half_cosine(position, self.seed_noise_to)
    }

    pub fn preset(p: Preset) -> TrainConfig {
        match p {
            Preset::Paper => TrainConfig::paper(),
            Preset::Quick => TrainConfig::quick(),
            Preset::Tiny => TrainConfig { epochs: 2, batch_size: 32, max_batches: 4, ..TrainConfig::quick() },
        }
    }

    fn adam(&self) -> ModuleOptimizer {
        AdamConfig::new().with_beta_1(self.adam_beta1).with_beta_2(self.adam_beta2).with_epsilon(self.adam_epsilon).init()
    }
}

/// From 1 at the run's start to `to` at its end along a half cosine (exactly 1 throughout when
/// `to` is 1).
fn half_cosine(position: f64, to: f64) -> f64 {
    let p = position.clamp(0.0, 1.0);
    to + (1.0 - to) * 0.5 * (1.0 + (std::f64::consts::PI * p).cos())
}

/// Losses of one iteration (or their mean over an epoch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Losses {
    /// L_G.
    pub generator: f64,
    /// L_D (0 without a discriminator).
    pub discriminator: f64,
    /// The MSE term of L_G (before weighting).
    pub mse: f64,
    /// The adversarial BCE term of L_G (before weighting).
    pub adversarial: f64,
    /// Share of the batch's real and generated futures that D tells apart (logit > 0 for the
    /// ground truth, < 0 for the generated), before its update; 0 without a discriminator.
    /// 0.5 is chance: a D that stays there gives G no signal.
    pub discriminator_accuracy: f64,
}

impl Losses {
    fn finite(&self) -> bool {
        [self.generator, self.discriminator, self.mse, self.adversarial].iter().all(|v| v.is_finite())
    }
}

/// Training stopped for a reason the user must hear about.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("training diverged at epoch {epoch}, batch {batch}: a loss became {value} ({losses:?}); the last good checkpoint is kept")]
    Diverged { epoch: usize, batch: usize, value: f64, losses: Losses },
    #[error("no training windows (the training split is empty)")]
    NoWindows,
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// BCE of logits against an all-ones (`real`) or all-zeros target, numerically stable:
/// softplus(∓x) = max(∓x, 0) + log(1 + e^−|x|).
fn bce_with_logits(logits: Tensor<2>, real: bool) -> Tensor<1> {
    let x = if real { logits.neg() } else { logits };
    let soft = x.clone().clamp_min(0.0) + x.abs().neg().exp().log1p();
    soft.mean()
}

fn mse(a: Tensor<3>, b: Tensor<3>) -> Tensor<1> {
    (a - b).square().mean()
}

/// Sum of squared gradients of a module's parameters.
struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let s = g.square().sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + s,
                None => s,
            });
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    factor: f64,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g.mul_scalar(self.factor));
        }
    }
}

/// Scales all of `module`'s gradients together so that their global L2 norm is at most
/// `max_norm`; returns the norm before clipping.
pub fn clip_global_norm<M: Module>(module: &M, mut grads: GradientsParams, max_norm: f64) -> (GradientsParams, f64) {
    let mut norm = SquaredNorm { grads: &grads, total: None };
    module.visit(&mut norm);
    let total = norm.total.map(|t| t.into_scalar::<f32>() as f64).unwrap_or(0.0).sqrt();
    if total > max_norm && total.is_finite() {
        let mut scale = Scale { grads: &mut grads, factor: max_norm / (total + 1e-6) };
        module.visit(&mut scale);
    }
    (grads, total)
}

/// L_D on ground-truth windows (label 1) and generated ones (label 0, already detached from
/// G), both [B, n, R], passed through D as one batch of 2B; its value, and the share of the 2B
/// windows D classifies right.
fn discriminator_loss(d: &Discriminator, real: Tensor<3>, fake: Tensor<3>, weight: f64) -> (Tensor<1>, f64, f64) {
    let [b, _, _] = real.dims();
    let logits = d.forward(Tensor::cat(vec![real, fake], 0));
    let right = {
        let v: Vec<f32> = logits.clone().detach().into_data().iter::<f32>().collect();
        let (real, fake) = v.split_at(b.min(v.len()));
        (real.iter().filter(|&&x| x > 0.0).count() + fake.iter().filter(|&&x| x < 0.0).count()) as f64 / v.len().max(1) as f64
    };
    let real = bce_with_logits(logits.clone().slice([0..b, 0..1]), true);
    let fake = bce_with_logits(logits.slice([b..2 * b, 0..1]), false);
    let loss = (real + fake).mul_scalar(weight);
    let value = loss.clone().into_scalar::<f32>() as f64;
    (loss, value, right)
}

/// How many threads a batch is cut into on `device` (see the module's notes).
fn default_shards(device: &Device) -> usize {
    if *device != Device::flex() {
        return 1;
    }
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, 4)
}

/// What computed a run's gradients, as `run.json` and each checkpoint record it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EngineInfo {
    /// "burn autodiff, fused LSTM op".
    pub engine: String,
    /// The backend's name ("flex" or "wgpu") and, on the CPU, the vector code of its kernels.
    pub backend: String,
    /// Worker threads of the CPU pool, and the shards a batch is cut into.
    pub threads: usize,
    pub shards: usize,
    /// The float type of parameters and activations.
    pub precision: String,
}

/// What a shard's rollout leaves for the G step.
struct Rollout {
    generator: Generator,
    first: Tensor<3>,
    future: Tensor<3>,
    target: Tensor<3>,
    /// D's gradient on this shard, L_D's value and D's accuracy (with a D).
    d_part: Option<(GradientsParams, f64, f64)>,
}

/// A copy of `module` whose parameters are new autodiff leaves (same values, same ids): its
/// graph is its own, so copies can run on different threads at once.
fn leaf_copy<M: Module>(module: &M) -> M {
    struct Leaves;
    impl ModuleMapper for Leaves {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            param.map(|t| t.detach().require_grad())
        }
    }
    module.clone().map(&mut Leaves)
}

/// Σ weight · gradient per parameter of `module`, over shards.
fn merge_grads<M: Module>(module: &M, shards: Vec<(GradientsParams, f64)>) -> GradientsParams {
    struct Merge {
        shards: Vec<(GradientsParams, f64)>,
        out: GradientsParams,
    }
    impl ModuleVisitor for Merge {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let mut sum: Option<Tensor<D>> = None;
            for (grads, w) in self.shards.iter_mut() {
                if let Some(g) = grads.remove::<D>(param.id) {
                    let g = if *w == 1.0 { g } else { g.mul_scalar(*w) };
                    sum = Some(match sum.take() {
                        Some(s) => s + g,
                        None => g,
                    });
                }
            }
            if let Some(s) = sum {
                self.out.register(param.id, s);
            }
        }
    }
    if shards.len() == 1 {
        return shards.into_iter().next().map(|(g, _)| g).unwrap_or_default();
    }
    let mut merge = Merge { shards, out: GradientsParams::new() };
    module.visit(&mut merge);
    merge.out
}

/// `f` over `items` in parallel on rayon's pool, results in order. On the pool (not on threads
/// of its own) so that the parallel matmuls inside each item share the same workers instead of
/// oversubscribing the cores.
fn on_threads<T: Send, R: Send>(items: impl Iterator<Item = T>, f: impl Fn(T) -> R + Sync + Send) -> Vec<R> {
    use rayon::prelude::*;
    let items: Vec<T> = items.collect();
    if items.len() <= 1 {
        return items.into_iter().map(&f).collect();
    }
    items.into_par_iter().map(f).collect()
}

/// One update of D (see [`discriminator_loss`]); returns the updated D and L_D before it.
#[cfg(test)]
fn discriminator_step(
    d: Discriminator,
    opt: &mut ModuleOptimizer,
    real: Tensor<3>,
    fake: Tensor<3>,
    c: &TrainConfig,
) -> (Discriminator, f64) {
    let (loss, value, _) = discriminator_loss(&d, real, fake, c.discriminator_weight);
    let grads = GradientsParams::from_grads(loss.backward(), &d);
    let (grads, _) = clip_global_norm(&d, grads, c.clip_norm);
    (opt.step(c.lr_discriminator, d, grads), value)
}

/// The models, their optimizers and where training stands.
pub struct Trainer {
    pub model: ModelConfig,
    pub config: TrainConfig,
    /// The plain device (inference, validation).
    pub device: Device,
    /// The same device with autodiff (training).
    train_device: Device,
    pub generator: Generator,
    pub discriminator: Option<Discriminator>,
    opt_g: ModuleOptimizer,
    opt_d: Option<ModuleOptimizer>,
    rng: Rng,
    /// Epochs completed.
    pub epoch: usize,
    /// Threads a batch is cut into (see the module's notes): the CPU's cores on the CPU
    /// backend (at most 4, and at least 25 windows each), 1 on a GPU.
    pub shards: usize,
    /// How far through the run the next step is (0..1), for the learning-rate schedule.
    pub position: f64,
    /// The training samples generated in closed loop at the start of the epoch, when
    /// [`TrainConfig::rollout_seeds`] asks for them.
    rollouts: Option<Vec<Vec<f32>>>,
}

impl Trainer {
    pub fn new(model: ModelConfig, config: TrainConfig, device: Device) -> Trainer {
        let train_device = device.clone().autodiff();
        train_device.seed(config.seed);
        let generator = Generator::new(&model, &train_device);
        let discriminator = model.variant.has_discriminator().then(|| Discriminator::new(&model, &train_device));
        let opt_d = discriminator.as_ref().map(|_| config.adam());
        let shards = default_shards(&device);
        Trainer {
            opt_g: config.adam(),
            opt_d,
            rng: epoch_rng(config.seed, 0),
            model,
            config,
            device,
            train_device,
            generator,
            discriminator,
            epoch: 0,
            shards,
            position: 0.0,
            rollouts: None,
        }
    }

    /// Continues from a training checkpoint: models, optimizer state and epoch count.
    pub fn resume(path: &Path, config: TrainConfig, device: Device, expect: &ModelConfig) -> Result<Trainer, TrainError> {
        let train_device = device.clone().autodiff();
        let ck = checkpoint::load(path, &train_device, Some(expect))?;
        let mut t = Trainer::new(ck.header.model, config, device);
        let (og, od) = ck.restore_optimizers(path, t.config.adam(), t.discriminator.as_ref().map(|_| t.config.adam()))?;
        t.generator = ck.generator;
        if let (Some(d), true) = (ck.discriminator, t.discriminator.is_some()) {
            t.discriminator = Some(d);
        }
        t.opt_g = og;
        t.opt_d = od;
        t.epoch = ck.header.epoch;
        // A different stream per epoch, so a resumed run does not repeat the first epochs' draws.
        t.rng = epoch_rng(t.config.seed, t.epoch);
        Ok(t)
    }

    /// Takes the generator (and the discriminator, when the file has one) of a checkpoint with
    /// the same sizes; the optimizers and the epoch stay fresh. The checkpoint may be of another
    /// variant with the same pose encodings (e.g. a *no-gan* generator to start *full* GAN
    /// training from, as GANs are often pretrained), and a paper decoder may start one that reads
    /// its seed's motion ([`Generator::reading_seed_motion`]: the velocity's weights at zero).
    pub fn init_from(&mut self, path: &Path) -> Result<(), TrainError> {
        let header = checkpoint::read_header(path)?.model;
        let theirs = header.variant;
        let same_encodings =
            theirs.user_encoding() == self.model.variant.user_encoding() && theirs.robot_encoding() == self.model.variant.robot_encoding();
        let mut expect = if same_encodings { ModelConfig { variant: theirs, ..self.model } } else { self.model };
        let widen = self.model.seed_motion > 0 && header.seed_motion == 0;
        if widen {
            expect.seed_motion = 0;
        }
        // The weights do not depend on how many user poses the encoder reads.
        expect.windows.m = header.windows.m;
        let ck = checkpoint::load(path, &self.train_device, Some(&expect))?;
        self.generator = if widen { ck.generator.reading_seed_motion() } else { ck.generator };
        if let (Some(d), true) = (ck.discriminator, self.discriminator.is_some()) {
            self.discriminator = Some(d);
        }
        Ok(())
    }

    /// The training windows at `indices`, each seed from a rollout with probability
    /// [`TrainConfig::rollout_seeds`] (once [`Trainer::refresh_rollouts`] made them), else
    /// lagged by up to [`TrainConfig::seed_lag`] (drawn from the trainer's seeded stream;
    /// nothing is drawn when both are 0, so older runs repeat).
    pub fn batch(&mut self, set: &WindowSet, indices: &[usize]) -> Batch {
        let (share, most) = (self.config.rollout_seeds, self.config.seed_lag);
        let rollouts = self.rollouts.as_deref().filter(|r| r.len() == set.samples());
        let seeds: Vec<Seed> = if share <= 0.0 && most == 0 {
            Vec::new()
        } else {
            indices
                .iter()
                .map(|_| {
                    if share > 0.0 && self.rng.chance(share) && rollouts.is_some() {
                        Seed::Rollout
                    } else if most > 0 {
                        Seed::Lag(self.rng.below(most + 1))
                    } else {
                        Seed::Truth
                    }
                })
                .collect()
        };
        set.batch_with_seeds(indices, &seeds, rollouts, &self.train_device)
    }

    /// Generates every sample of `set` in closed loop with the current generator, for the
    /// rollout seeds of the next batches (nothing when [`TrainConfig::rollout_seeds`] is 0).
    pub fn refresh_rollouts(&mut self, set: &WindowSet) {
        if self.config.rollout_seeds > 0.0 {
            self.rollouts = Some(set.rollouts(&self.generator.valid(), &self.device));
        }
    }

    /// One iteration: rollout, D step, G step. Returns the losses (before the updates).
    pub fn step(&mut self, batch: Batch) -> Losses {
        let c = self.config.clone();
        let lr_factor = c.lr_factor(self.position);
        let n = self.model.windows.n;
        let force: Vec<bool> = (0..n.saturating_sub(1)).map(|_| self.rng.chance(c.teacher_forcing)).collect();
        let model = self.model;
        let batch = self.perturb_seed(batch);
        let parts = batch.shards(self.shards);
        let total: usize = parts.iter().map(|(rows, _)| rows).sum();
        let weights: Vec<f64> = parts.iter().map(|(rows, _)| *rows as f64 / total as f64).collect();
        let mut losses = Losses::default();

        // Rollouts, and D's gradient on each shard's (ground truth, detached generated) future.
        let rollouts: Vec<Rollout> = on_threads(
            parts.into_iter().map(|(_, b)| (b, leaf_copy(&self.generator), self.discriminator.as_ref().map(leaf_copy))),
            |(b, g, d)| {
                let (first, future) = g.rollout(&model, b.users, b.seed, &b.target, &force);
                let d_part = d.map(|d| {
                    let (loss, value, right) = discriminator_loss(&d, b.future, future.clone().detach(), c.discriminator_weight);
                    (GradientsParams::from_grads(loss.backward(), &d), value, right)
                });
                Rollout { generator: g, first, future, target: b.target, d_part }
            },
        );
        let mut rollouts = rollouts;
        if let (Some(d), Some(opt_d)) = (self.discriminator.clone(), self.opt_d.as_mut()) {
            let mut shards = Vec::new();
            for (r, w) in rollouts.iter_mut().zip(&weights) {
                let (grads, value, right) = r.d_part.take().expect("a D part per shard");
                losses.discriminator += w * value;
                losses.discriminator_accuracy += w * right;
                shards.push((grads, *w));
            }
            let grads = merge_grads(&d, shards);
            let (grads, _) = clip_global_norm(&d, grads, c.clip_norm);
            self.discriminator = Some(opt_d.step(c.lr_discriminator * lr_factor, d, grads));
        }

        // G's loss on each shard, through the updated D.
        let (mse_w, adv_w) = (c.mse_weight, c.adversarial_weight);
        let parts: Vec<(GradientsParams, [f64; 3])> =
            on_threads(rollouts.into_iter().map(|r| (r, self.discriminator.as_ref().map(leaf_copy))), |(r, d)| {
                let mse_term = mse(r.first, r.target);
                let mut values = [mse_term.clone().into_scalar::<f32>() as f64, 0.0, 0.0];
                let mut loss_g = mse_term.mul_scalar(mse_w);
                if let Some(d) = d {
                    let adv = bce_with_logits(d.forward(r.future), true);
                    values[1] = adv.clone().into_scalar::<f32>() as f64;
                    loss_g = loss_g + adv.mul_scalar(adv_w);
                }
                values[2] = loss_g.clone().into_scalar::<f32>() as f64;
                (GradientsParams::from_grads(loss_g.backward(), &r.generator), values)
            });
        let mut shards = Vec::new();
        for ((grads, [m, a, g]), w) in parts.into_iter().zip(&weights) {
            losses.mse += w * m;
            losses.adversarial += w * a;
            losses.generator += w * g;
            shards.push((grads, *w));
        }
        let g = self.generator.clone();
        let grads = merge_grads(&g, shards);
        let (grads, _) = clip_global_norm(&g, grads, c.clip_norm);
        self.generator = self.opt_g.step(c.lr_generator * lr_factor, g, grads);
        losses
    }

    /// What computes this trainer's gradients (see the module's notes).
    pub fn engine(&self) -> EngineInfo {
        let flex = self.device == Device::flex();
        EngineInfo {
            engine: "burn autodiff, fused LSTM op".into(),
            backend: if flex { format!("flex ({})", super::kernels::vector_isa()) } else { "wgpu".into() },
            threads: rayon::current_num_threads(),
            shards: self.shards,
            precision: "f32".into(),
        }
    }

    /// The batch with [`TrainConfig::seed_noise`] added to its seeds and
    /// [`TrainConfig::offset_noise`] to seeds, targets and real futures alike (drawn from the
    /// trainer's seeded stream, so runs repeat; nothing is drawn for a zero sd, so older runs
    /// repeat too).
    fn perturb_seed(&mut self, mut batch: Batch) -> Batch {
        // One draw per window, alike on every pose of its seed: the noise stands for the seed
        // pose being off, and leaves the seed's motion (when it is read) as recorded.
        let [b, _, r] = batch.seed.dims();
        let device = batch.seed.device();
        let mut draw = |sd: f64| -> Option<Tensor<2>> {
            (sd > 0.0).then(|| {
                let v: Vec<f32> = (0..b * r).map(|_| (self.rng.normal() * sd) as f32).collect();
                Tensor::<2>::from_data(burn::tensor::TensorData::new(v, [b, r]), &device)
            })
        };
        if let Some(noise) = draw(self.config.seed_noise_at(self.position)) {
            batch.seed = batch.seed + noise.unsqueeze_dim::<3>(1);
        }
        if let Some(offset) = draw(self.config.offset_noise) {
            let per_step = offset.unsqueeze_dim::<3>(1);
            batch.seed = batch.seed + per_step.clone();
            batch.target = batch.target + per_step.clone();
            batch.future = batch.future + per_step;
        }
        batch
    }

    /// Closed-loop validation error of the current generator (see [`validation_mse`]).
    pub fn validate(&self, set: &WindowSet) -> f64 {
        validation_mse(&self.generator.valid(), &self.model, set, &self.device)
    }

    /// The header a checkpoint of this trainer carries.
    pub fn header(&self, data: &DataSummary, validation: Option<f64>) -> CheckpointHeader {
        CheckpointHeader {
            model: self.model,
            epoch: self.epoch,
            validation,
            train: self.config.clone(),
            data: data.clone(),
            robot_scaling: ROBOT_SCALING.into(),
            created_by: format!("behave {}", env!("CARGO_PKG_VERSION")),
            engine: Some(self.engine()),
            sections: Default::default(),
        }
    }

    /// Saves a training checkpoint (models and optimizer state).
    pub fn save(&self, path: &Path, data: &DataSummary, validation: Option<f64>) -> Result<(), TrainError> {
        let parts = Parts {
            generator: &self.generator,
            discriminator: self.discriminator.as_ref(),
            optimizers: Some((&self.opt_g, self.opt_d.as_ref())),
        };
        Ok(checkpoint::save(path, self.header(data, validation), parts)?)
    }

    /// Saves the generator alone (what generation needs; the bundled checkpoint).
    pub fn save_generator(&self, path: &Path, data: &DataSummary, validation: Option<f64>) -> Result<(), TrainError> {
        let parts = Parts { generator: &self.generator, discriminator: None, optimizers: None };
        Ok(checkpoint::save(path, self.header(data, validation), parts)?)
    }

    /// Shuffled batches of one epoch.
    fn epoch_batches(&mut self, windows: usize) -> Vec<Vec<usize>> {
        let mut order: Vec<usize> = (0..windows).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, self.rng.below(i + 1));
        }
        let mut batches: Vec<Vec<usize>> = order.chunks(self.config.batch_size.max(1)).map(<[usize]>::to_vec).collect();
        if self.config.max_batches > 0 {
            batches.truncate(self.config.max_batches);
        }
        batches
    }
}

/// Closed-loop validation error: the mean squared error of R̄_t generated without teacher
/// forcing, in the network's units, over every window of `set` (NaN for an empty set).
pub fn validation_mse(g: &Generator, model: &ModelConfig, set: &WindowSet, device: &Device) -> f64 {
    if set.is_empty() {
        return f64::NAN;
    }
    let (mut sum, mut count) = (0.0, 0usize);
    let indices: Vec<usize> = (0..set.len()).collect();
    for chunk in indices.chunks(400) {
        let b = set.batch(chunk, device);
        let m = model.windows.m;
        let [bs, frames, u] = b.users.dims();
        // The current window's users are the first m of the rollout's frames.
        let users = b.users.slice([0..bs, 0..m.min(frames), 0..u]);
        let out = g.decode(g.encode(users), b.seed, model.windows.n, None);
        sum += mse(out, b.target).into_scalar::<f32>() as f64 * chunk.len() as f64;
        count += chunk.len();
    }
    sum / count as f64
}

/// What the training loop reports as it goes.
#[derive(Clone, Debug)]
pub enum Progress {
    /// A run starts (or resumes) at `epoch` of `epochs`, with `batches` per epoch.
    Start {
        epoch: usize,
        epochs: usize,
        batches: usize,
    },
    Batch {
        epoch: usize,
        batch: usize,
        batches: usize,
        losses: Losses,
    },
    Epoch(EpochRecord),
    /// Ctrl-C (or a cancel) was honoured after a finished step; the state is saved.
    Stopped {
        epoch: usize,
    },
}

/// One line of the training log (`train.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub loss_generator: f64,
    pub loss_discriminator: f64,
    pub mse: f64,
    pub adversarial: f64,
    /// Mean share of real and generated futures D told apart (0.5: chance), with a D.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub discriminator_accuracy: Option<f64>,
    /// Closed-loop MSE on the validation windows (network units).
    pub validation_mse: f64,
    /// S1, S2, S3 of closed-loop generation on the validation samples (overall rows), when
    /// measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation_s: Option<[f64; 3]>,
    /// Share of the validation behaviours the classifier recognises as their class.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recognised: Option<f64>,
    /// The smaller r (lateral, vertical) of the learned handshake in the selection's sweep.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub handshake_r: Option<f64>,
    /// The selection score ([`SelectionScore::value`]), when measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection: Option<f64>,
    /// Whether this epoch is the best so far: by the selection score when measured, else by
    /// `validation_mse`.
    pub best: bool,
    pub seconds: f64,
    pub windows_per_second: f64,
}

impl EpochRecord {
    /// The epoch as `behave train` and the sweep tasks print it.
    pub fn line(&self) -> String {
        format!(
            "epoch {:>3}: L_G {:.4}  L_D {:.4}{}  mse {:.5}  val mse {:.5}{}{}{}{}{}  {:.1} s",
            self.epoch,
            self.loss_generator,
            self.loss_discriminator,
            self.discriminator_accuracy.map(|a| format!(" (D right {:.0} %)", 100.0 * a)).unwrap_or_default(),
            self.mse,
            self.validation_mse,
            self.validation_s.map(|s| format!("  S1 {:.3} S2 {:.3} S3 {:.3}", s[0], s[1], s[2])).unwrap_or_default(),
            self.recognised.map(|r| format!("  recognised {:.1} %", 100.0 * r)).unwrap_or_default(),
            self.handshake_r.map(|r| format!("  handshake r {r:.2}")).unwrap_or_default(),
            self.selection.map(|v| format!("  score {v:.3}")).unwrap_or_default(),
            if self.best { " (best)" } else { "" },
            self.seconds
        )
    }
}

/// A training run: data, where to write, and when to stop.
pub struct Run<'a> {
    pub train: &'a WindowSet,
    /// The held-out windows of the validation MSE (the validation side; never the benchmark).
    pub validation: &'a WindowSet,
    pub data: DataSummary,
    pub out: &'a Path,
    /// Set (by Ctrl-C or a cancel button) to stop after the current step.
    pub stop: &'a AtomicBool,
    /// Scores a generator on the validation samples (the evaluation's closed-loop generation,
    /// recognition, the handshake sweep); when given, the best checkpoint is the lowest score.
    pub select: Option<Selection<'a>>,
    /// Also keep every epoch's generator as `out/epochs/NNN.ckpt` (for choosing afterwards by
    /// another measure, or looking at how a behaviour developed).
    pub keep_epochs: bool,
}

/// Scores a generator (see [`Run::select`]).
pub type Selection<'a> = &'a dyn Fn(&Generator) -> SelectionScore;

/// What model selection weighs (docs/model.md, "Model selection"): the paper's S1 + S2 + S3 of
/// closed-loop generation, and — because the paper's measure alone chose epochs whose bows were
/// stares and whose handshake did not follow the hand — the share of behaviours not recognised
/// as their class and how far the learned handshake's r falls short of 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectionScore {
    /// S1, S2, S3 (overall rows) on the validation samples.
    pub s: [f64; 3],
    /// Share of the validation behaviours recognised as their class (None: not measured).
    pub recognised: Option<f64>,
    /// The smaller of the learned handshake's lateral and vertical r (None: not measured).
    pub handshake_r: Option<f64>,
}

/// Weight of the share not recognised: one behaviour in 35 misread costs as much as 0.014 m
/// of S1 + S2 + S3, about the spread between neighbouring good epochs.
pub const RECOGNITION_WEIGHT: f64 = 0.5;
/// Weight of the handshake's missing r: 0.1 less r costs 0.025 m.
pub const HANDSHAKE_WEIGHT: f64 = 0.25;

impl SelectionScore {
    /// Lower is better.
    pub fn value(&self) -> f64 {
        let s: f64 = self.s.iter().sum();
        let recognition = self.recognised.map_or(0.0, |r| RECOGNITION_WEIGHT * (1.0 - r));
        let handshake = self.handshake_r.map_or(0.0, |r| HANDSHAKE_WEIGHT * (1.0 - r.clamp(-1.0, 1.0)));
        s + recognition + handshake
    }
}

/// Trains until the configured number of epochs: after each epoch it validates, appends a line
/// to `out/train.jsonl`, and writes `out/last.ckpt` (training state) and, when validation
/// improves, `out/best.ckpt` (generator only) — each atomically. A non-finite loss stops with
/// an error and leaves the checkpoints of the last good epoch.
pub fn train(trainer: &mut Trainer, run: Run<'_>, mut progress: impl FnMut(Progress)) -> Result<(), TrainError> {
    if run.train.is_empty() {
        return Err(TrainError::NoWindows);
    }
    std::fs::create_dir_all(run.out).map_err(|source| TrainError::Io { path: run.out.into(), source })?;
    let log_path = run.out.join("train.jsonl");
    // The log keeps the epochs the state resumes from (a run resumed from the previous
    // checkpoint, or killed between its log line and its checkpoint, repeats the later ones),
    // and the best so far is the best of those.
    let mut best = keep_log_until(&log_path, trainer.epoch)?;
    let batches_per_epoch = {
        let n = run.train.len().div_ceil(trainer.config.batch_size.max(1));
        if trainer.config.max_batches > 0 { n.min(trainer.config.max_batches) } else { n }
    };
    progress(Progress::Start { epoch: trainer.epoch, epochs: trainer.config.epochs, batches: batches_per_epoch });
    while trainer.epoch < trainer.config.epochs {
        let started = Instant::now();
        // One stream per epoch: a run resumed at an epoch's start draws what an uninterrupted
        // run draws there, so a resumed run ends with the same weights.
        trainer.rng = epoch_rng(trainer.config.seed, trainer.epoch);
        let batches = trainer.epoch_batches(run.train.len());
        trainer.refresh_rollouts(run.train);
        let mut sum = Losses::default();
        let mut windows = 0usize;
        for (i, idx) in batches.iter().enumerate() {
            let batch = trainer.batch(run.train, idx);
            let epochs = trainer.config.epochs.max(1);
            trainer.position = (trainer.epoch as f64 + i as f64 / batches.len().max(1) as f64) / epochs as f64;
            let losses = trainer.step(batch);
            if !losses.finite() {
                let value = [losses.generator, losses.discriminator, losses.mse, losses.adversarial]
                    .into_iter()
                    .find(|v| !v.is_finite())
                    .unwrap_or(f64::NAN);
                return Err(TrainError::Diverged { epoch: trainer.epoch + 1, batch: i + 1, value, losses });
            }
            sum.generator += losses.generator;
            sum.discriminator += losses.discriminator;
            sum.mse += losses.mse;
            sum.adversarial += losses.adversarial;
            sum.discriminator_accuracy += losses.discriminator_accuracy;
            windows += idx.len();
            progress(Progress::Batch { epoch: trainer.epoch + 1, batch: i + 1, batches: batches.len(), losses });
            if run.stop.load(Ordering::SeqCst) {
                // The epoch is not complete: the saved state restarts it on resume.
                keep_previous(run.out)?;
                trainer.save(&run.out.join("last.ckpt"), &run.data, None)?;
                progress(Progress::Stopped { epoch: trainer.epoch });
                return Ok(());
            }
        }
        trainer.epoch += 1;
        let k = batches.len().max(1) as f64;
        let validation_mse = trainer.validate(run.validation);
        let score = run.select.map(|f| f(&trainer.generator.valid()));
        let validation = match &score {
            Some(s) => s.value(),
            None => validation_mse,
        };
        let improved = validation.is_finite() && best.is_none_or(|b| validation < b);
        let seconds = started.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch: trainer.epoch,
            loss_generator: sum.generator / k,
            loss_discriminator: sum.discriminator / k,
            mse: sum.mse / k,
            adversarial: sum.adversarial / k,
            discriminator_accuracy: trainer.discriminator.is_some().then_some(sum.discriminator_accuracy / k),
            validation_mse,
            validation_s: score.map(|s| s.s),
            recognised: score.and_then(|s| s.recognised),
            handshake_r: score.and_then(|s| s.handshake_r),
            selection: score.map(|s| s.value()),
            best: improved,
            seconds,
            windows_per_second: windows as f64 / seconds.max(1e-9),
        };
        // Log line, best, then last: a run killed between them resumes from the older last
        // checkpoint and repeats the epoch (see `keep_log_until`).
        append_line(&log_path, &record)?;
        if improved {
            best = Some(validation);
            trainer.save_generator(&run.out.join("best.ckpt"), &run.data, Some(validation))?;
        }
        if run.keep_epochs {
            let dir = run.out.join("epochs");
            std::fs::create_dir_all(&dir).map_err(|source| TrainError::Io { path: dir.clone(), source })?;
            trainer.save_generator(&dir.join(format!("{:03}.ckpt", trainer.epoch)), &run.data, Some(validation))?;
        }
        keep_previous(run.out)?;
        trainer.save(&run.out.join("last.ckpt"), &run.data, validation.is_finite().then_some(validation))?;
        progress(Progress::Epoch(record));
    }
    Ok(())
}

/// The training state a run folder resumes from; the one before it is kept beside it.
pub const LAST_CHECKPOINT: &str = "last.ckpt";
/// `last.ckpt` of the epoch before: what a resume falls back to when `last.ckpt` is damaged.
pub const PREVIOUS_CHECKPOINT: &str = "last.prev.ckpt";

fn epoch_rng(seed: u64, epoch: usize) -> Rng {
    Rng::derive(seed, &[0x7EAC, epoch as u64])
}

/// Moves `last.ckpt` aside to `last.prev.ckpt` before a new one is written.
fn keep_previous(out: &Path) -> Result<(), TrainError> {
    let last = out.join(LAST_CHECKPOINT);
    if last.exists() {
        let prev = out.join(PREVIOUS_CHECKPOINT);
        std::fs::rename(&last, &prev).map_err(|source| TrainError::Io { path: prev, source })?;
    }
    Ok(())
}

/// Drops the lines of `train.jsonl` after `epoch` (rewriting the file atomically when any are
/// dropped) and returns the best selection value of the lines kept: the selection score where an
/// epoch has one, S1 + S2 + S3 in logs written before it, else the validation MSE (what
/// `best.ckpt` was chosen by).
fn keep_log_until(path: &Path, epoch: usize) -> Result<Option<f64>, TrainError> {
    #[derive(Deserialize)]
    struct Line {
        epoch: usize,
        validation_mse: f64,
        #[serde(default)]
        validation_s: Option<[f64; 3]>,
        #[serde(default)]
        selection: Option<f64>,
    }
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(TrainError::Io { path: path.into(), source }),
    };
    let mut kept = String::new();
    let mut best: Option<f64> = None;
    let mut dropped = false;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<Line>(line) {
            Ok(l) if l.epoch <= epoch => {
                let v = l.selection.or(l.validation_s.map(|s| s.iter().sum())).unwrap_or(l.validation_mse);
                if v.is_finite() && best.is_none_or(|b| v < b) {
                    best = Some(v);
                }
                kept.push_str(line);
                kept.push('\n');
            }
            // A later epoch, or a line cut short by a crash: the resumed run writes it again.
            _ => dropped = true,
        }
    }
    if dropped {
        crate::fsutil::write_atomically(path, |w| std::io::Write::write_all(w, kept.as_bytes()))
            .map_err(|source| TrainError::Io { path: path.into(), source })?;
    }
    Ok(best)
}

fn append_line(path: &Path, record: &EpochRecord) -> Result<(), TrainError> {
    use std::io::Write;
    let line = serde_json::to_string(record).unwrap_or_default();
    let io = |source| TrainError::Io { path: path.into(), source };
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io)?;
    writeln!(f, "{line}").map_err(io)?;
    f.sync_data().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bce_matches_its_definition() {
        let dev = Device::flex();
        let logits = Tensor::<2>::from_floats([[0.0], [2.0], [-3.0]], &dev);
        let real = bce_with_logits(logits.clone(), true).into_scalar::<f32>() as f64;
        let fake = bce_with_logits(logits, false).into_scalar::<f32>() as f64;
        let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
        let want_real = -([0.0, 2.0, -3.0].iter().map(|&x| sig(x).ln()).sum::<f64>()) / 3.0;
        let want_fake = -([0.0, 2.0, -3.0].iter().map(|&x| (1.0 - sig(x)).ln()).sum::<f64>()) / 3.0;
        assert!((real - want_real).abs() < 1e-5, "{real} {want_real}");
        assert!((fake - want_fake).abs() < 1e-5, "{fake} {want_fake}");
    }

    #[test]
    fn the_selection_score_adds_what_recognition_and_the_handshake_miss() {
        let s = SelectionScore { s: [0.02, 0.15, 0.08], recognised: None, handshake_r: None };
        assert!((s.value() - 0.25).abs() < 1e-12, "S1 + S2 + S3 alone without the others");
        let perfect = SelectionScore { recognised: Some(1.0), handshake_r: Some(1.0), ..s };
        assert!((perfect.value() - 0.25).abs() < 1e-12);
        let one_missed = SelectionScore { recognised: Some(34.0 / 35.0), ..perfect };
        assert!((one_missed.value() - perfect.value() - RECOGNITION_WEIGHT / 35.0).abs() < 1e-12);
        // Worse recognition or a handshake that follows less always costs; r below −1 is −1.
        let weak = SelectionScore { handshake_r: Some(0.8), ..perfect };
        assert!(weak.value() > perfect.value() && one_missed.value() > perfect.value());
        let anti = SelectionScore { handshake_r: Some(-3.0), ..perfect };
        assert!((anti.value() - perfect.value() - 2.0 * HANDSHAKE_WEIGHT).abs() < 1e-12);
    }

    #[test]
    fn every_preset_is_valid_and_nonsense_is_named() {
        for p in [Preset::Paper, Preset::Quick, Preset::Tiny] {
            TrainConfig::preset(p).validate().unwrap();
        }
        let q = TrainConfig::quick();
        for (c, want) in [
            (TrainConfig { batch_size: 0, ..q.clone() }, "batch_size = 0: must be at least 1"),
            (TrainConfig { batch_size: 99_999_999_999, ..q.clone() }, "batch_size = 99999999999: must be at most 4096"),
            (TrainConfig { epochs: 1_000_000_000, ..q.clone() }, "epochs = 1000000000: must be at most 100000"),
            (TrainConfig { epochs: 0, ..q.clone() }, "epochs = 0"),
            (TrainConfig { lr_generator: 0.0, ..q.clone() }, "lr_generator = 0: must be a positive number"),
            (TrainConfig { lr_discriminator: f64::NAN, ..q.clone() }, "lr_discriminator = NaN"),
            (TrainConfig { teacher_forcing: 1.5, ..q.clone() }, "teacher_forcing = 1.5: must be a probability in [0, 1]"),
            (TrainConfig { rollout_seeds: -0.1, ..q.clone() }, "rollout_seeds = -0.1"),
            (TrainConfig { adam_beta2: 1.0, ..q.clone() }, "adam_beta2 = 1: must be in [0, 1)"),
            (TrainConfig { seed_noise: -1.0, ..q.clone() }, "seed_noise = -1"),
            (TrainConfig { clip_norm: 0.0, ..q.clone() }, "clip_norm = 0"),
            (TrainConfig { lr_decay_to: 0.0, ..q.clone() }, "lr_decay_to = 0"),
            (TrainConfig { seed_noise_to: 1.5, ..q.clone() }, "seed_noise_to = 1.5: must be in [0, 1]"),
            (TrainConfig { mse_weight: 0.0, adversarial_weight: 0.0, ..q.clone() }, "would learn nothing"),
            (TrainConfig { seed_lag: 15, ..q.clone() }, "seed_lag = 15"),
        ] {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
        }
    }

    #[test]
    fn presets_differ_where_documented() {
        let p = TrainConfig::paper();
        assert_eq!((p.epochs, p.batch_size, p.lr_generator, p.adam_epsilon), (300, 100, 1e-5, 1e-8));
        assert!(TrainConfig::quick().epochs < p.epochs);
        // The paper's rate is constant; the quick one decays from 1 to 1/100 along a half cosine.
        assert!([0.0, 0.3, 1.0].iter().all(|&x| p.lr_factor(x) == 1.0));
        assert_eq!((p.seed_noise, TrainConfig::quick().seed_noise), (0.0, 0.1));
        let q = TrainConfig::quick();
        assert!((q.lr_factor(0.0) - 1.0).abs() < 1e-12 && (q.lr_factor(1.0) - 0.01).abs() < 1e-12);
        assert!((q.lr_factor(0.5) - 0.505).abs() < 1e-12);
        let mut last = f64::INFINITY;
        for k in 0..=20 {
            let f = q.lr_factor(k as f64 / 20.0);
            assert!(f <= last && (0.01..=1.0).contains(&f), "monotone and bounded at {k}: {f}");
            last = f;
        }
        // A header written before the schedule existed reads as constant.
        let old: TrainConfig = toml::from_str("epochs = 3").unwrap();
        assert_eq!((old.lr_decay_to, old.seed_noise_to), (1.0, 1.0));
        // The seed noise: constant by default (exactly), fading along the same cosine when asked.
        assert!([0.0, 0.4, 1.0].iter().all(|&x| q.seed_noise_at(x) == q.seed_noise));
        let fading = TrainConfig { seed_noise_to: 0.0, ..q.clone() };
        assert_eq!((fading.seed_noise_at(0.0), fading.seed_noise_at(1.0)), (0.1, 0.0));
        assert!((fading.seed_noise_at(0.5) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn toml_overrides_any_value_and_rejects_unknown_ones() {
        let c: TrainConfig = toml::from_str("epochs = 3\nlr_generator = 0.01").unwrap();
        assert_eq!((c.epochs, c.lr_generator, c.batch_size), (3, 0.01, 100));
        assert!(toml::from_str::<TrainConfig>("epoch = 3").is_err());
    }

    /// D's update path (cat, BCE, backward, global clipping, Adam) must be able to learn: on two
    /// clearly different kinds of window, at the quick preset's D learning rate, L_D falls well
    /// below chance (ln 2 ≈ 0.693).
    #[test]
    fn the_discriminator_learns_to_separate_two_kinds_of_window() {
        let dev = Device::flex().autodiff();
        dev.seed(3);
        let model = ModelConfig::paper(crate::model::Variant::Full);
        let c = TrainConfig::quick();
        let mut d = Discriminator::new(&model, &dev);
        let mut opt = c.adam();
        let (b, n, r) = (16, model.windows.n, model.robot_dim);
        let mut first = None;
        let mut last = 0.0;
        for _ in 0..60 {
            let real = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(0.2, 0.1), &dev);
            let fake = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(-0.2, 0.1), &dev);
            let (next, loss) = discriminator_step(d, &mut opt, real, fake, &c);
            d = next;
            first.get_or_insert(loss);
            last = loss;
        }
        let first = first.unwrap();
        assert!((first - 0.693).abs() < 0.05, "starts at chance: {first}");
        assert!(last < 0.35, "L_D after 60 steps: {last} (from {first})");
        // Its accuracy says the same: fresh windows of each kind are told apart, and a pair of
        // identical sets cannot be (every window is on one side of 0, so half are right).
        let real = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(0.2, 0.1), &dev);
        let fake = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(-0.2, 0.1), &dev);
        let (_, _, right) = discriminator_loss(&d, real.clone(), fake, 0.5);
        assert!(right >= 0.9, "D tells {right} of fresh windows apart");
        let (_, _, same) = discriminator_loss(&d, real.clone(), real, 0.5);
        assert!((same - 0.5).abs() < 1e-9, "the same windows on both sides: {same}");
    }

    /// Cutting the batch into shards on threads, or computing the gradients with the host engine,
    /// is the same update as burn's autodiff on one batch: same losses, same parameters after
    /// the step (up to float rounding of sums in another order).
    #[test]
    fn a_step_in_shards_equals_a_step_on_the_whole_batch() {
        let dev = Device::flex();
        let model = ModelConfig::paper(crate::model::Variant::Full);
        let c = TrainConfig { lr_generator: 1e-3, lr_discriminator: 1e-3, ..TrainConfig::quick() };
        let mut whole = Trainer::new(model, c.clone(), dev.clone());
        let mut shards = Trainer::new(model, c.clone(), dev.clone());
        shards.generator = whole.generator.clone();
        shards.discriminator = whole.discriminator.clone();
        whole.shards = 1;
        shards.shards = 2;
        let ad = dev.clone().autodiff();
        let u = burn::tensor::Distribution::Uniform(-1.0, 1.0);
        let (b, m, n, l) = (50, model.windows.m, model.windows.n, model.windows.l);
        let batch = Batch {
            users: Tensor::random([b, m + l, model.user_dim], u, &ad),
            seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
            target: Tensor::random([b, n, model.robot_dim], u, &ad),
            future: Tensor::random([b, n, model.robot_dim], u, &ad),
        };
        assert_eq!(batch.clone().shards(2).iter().map(|(r, _)| *r).collect::<Vec<_>>(), vec![25, 25]);
        let probe = (Tensor::<3>::random([4, m, model.user_dim], u, &dev), Tensor::<3>::random([4, 1, model.robot_dim], u, &dev));
        let out = |t: &Trainer| t.generator.valid().step(probe.0.clone(), probe.1.clone()).into_data().iter::<f32>().collect::<Vec<f32>>();
        let before = out(&whole);
        let a = whole.step(batch.clone());
        let s = shards.step(batch);
        let (ya, ys) = (out(&whole), out(&shards));
        let moved = ya.iter().zip(&before).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
        assert!(moved > 1e-3, "the step changes the generator ({moved})");
        for (what, other, y) in [("shards", s, ys)] {
            for (x, y) in [
                (a.generator, other.generator),
                (a.discriminator, other.discriminator),
                (a.mse, other.mse),
                (a.adversarial, other.adversarial),
            ] {
                assert!((x - y).abs() < 1e-5 * x.abs().max(1.0), "{what}: losses {a:?} vs {other:?}");
            }
            let diff = ya.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
            assert!(diff < 1e-4, "{what}: outputs after the step differ by {diff}");
        }
    }

    /// Every parameter of `module` set to a fixed pattern (no random stream involved), as
    /// autodiff leaves.
    fn patterned<M: Module>(module: M, device: &Device) -> M {
        struct Pattern<'a>(usize, &'a Device);
        impl ModuleMapper for Pattern<'_> {
            fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
                self.0 += 1;
                let k = self.0 as f32;
                let device = self.1.clone();
                param.map(|t| {
                    let shape = t.shape();
                    let values: Vec<f32> = (0..shape.num_elements()).map(|i| 0.3 * (0.37 * i as f32 + 1.3 * k).sin()).collect();
                    Tensor::<D>::from_data(burn::tensor::TensorData::new(values, shape), &device).require_grad()
                })
            }
        }
        module.map(&mut Pattern(0, device))
    }

    fn parameter_values<M: Module>(module: &M) -> Vec<f32> {
        struct Collect(Vec<f32>);
        impl ModuleVisitor for Collect {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.extend(param.val().into_data().iter::<f32>());
            }
        }
        let mut c = Collect(Vec::new());
        module.visit(&mut c);
        c.0
    }

    /// One training step of a small full-variant network from fixed parameters on a fixed
    /// batch: losses and every parameter after the step, as `tests/golden/one_step.json`
    /// holds them. The file was written by the host training engine (before it was deleted,
    /// `UPDATE_GOLDEN=1`); the step today must reproduce it within 1e-4.
    #[test]
    fn one_training_step_reproduces_the_golden_file() {
        let dev = Device::flex();
        let model = ModelConfig {
            encoder_hidden: 16,
            z_dim: 8,
            decoder_hidden: 24,
            discriminator_hidden: 16,
            ..ModelConfig::paper(crate::model::Variant::Full)
        };
        let c = TrainConfig { lr_generator: 1e-3, lr_discriminator: 1e-3, seed: 3, ..TrainConfig::paper() };
        let mut t = Trainer::new(model, c, dev.clone());
        let ad = dev.clone().autodiff();
        t.generator = patterned(t.generator.clone(), &ad);
        t.discriminator = t.discriminator.clone().map(|d| patterned(d, &ad));
        t.shards = 1;
        let (b, m, n, l) = (6, model.windows.m, model.windows.n, model.windows.l);
        let pattern = |shape: [usize; 3], k: f32| {
            let values: Vec<f32> = (0..shape.iter().product::<usize>()).map(|i| (0.11 * i as f32 + k).sin()).collect();
            Tensor::<3>::from_data(burn::tensor::TensorData::new(values, shape), &ad)
        };
        let batch = Batch {
            users: pattern([b, m + l, model.user_dim], 0.1),
            seed: pattern([b, 1, model.robot_dim], 0.2),
            target: pattern([b, n, model.robot_dim], 0.3),
            future: pattern([b, n, model.robot_dim], 0.4),
        };
        let losses = t.step(batch);
        let now = serde_json::json!({
            "losses": [losses.mse, losses.adversarial, losses.generator, losses.discriminator],
            "generator": parameter_values(&t.generator),
            "discriminator": t.discriminator.as_ref().map(parameter_values).unwrap_or_default(),
        });
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/one_step.json");
        if std::env::var_os("UPDATE_GOLDEN").is_some() {
            std::fs::write(&path, serde_json::to_string(&now).unwrap()).unwrap();
        }
        let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        for key in ["losses", "generator", "discriminator"] {
            let (a, g) = (now[key].as_array().unwrap(), golden[key].as_array().unwrap());
            assert_eq!(a.len(), g.len(), "{key}: sizes");
            let worst = a
                .iter()
                .zip(g)
                .map(|(x, y)| (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() / y.as_f64().unwrap().abs().max(1.0))
                .fold(0.0, f64::max);
            assert!(worst < 1e-4, "{key}: off the golden step by {worst}");
        }
        let moved = parameter_values(&patterned(t.generator.clone(), &ad))
            .iter()
            .zip(now["generator"].as_array().unwrap())
            .map(|(p, q)| (*p as f64 - q.as_f64().unwrap()).abs())
            .fold(0.0, f64::max);
        assert!(moved > 5e-4, "the step moved the parameters ({moved})");
    }

    /// With every window seeded from rollouts, a batch's seeds are the current generator's
    /// closed-loop poses (not the ground truth) once the epoch's rollouts exist; with lags only,
    /// earlier ground-truth poses; the paper's settings draw nothing and seed with R_t.
    #[test]
    fn rollout_seeds_come_from_the_generators_own_closed_loop() {
        use crate::data::synthetic::SynthConfig;
        use crate::data::{Dataset, ScenarioId};
        let dev = Device::flex();
        let ds = Dataset::synthetic(&SynthConfig::new(2, 2, vec![ScenarioId(10)])).unwrap();
        let model = ModelConfig::paper(crate::model::Variant::Full);
        let set = WindowSet::new(ds.samples.iter().map(|s| &s.features), &model);
        let indices: Vec<usize> = vec![3, 20, 41, set.len() - 1];
        let seeds = |b: Batch| b.seed.into_data().iter::<f32>().collect::<Vec<f32>>();
        let truth = seeds(set.batch(&indices, &dev));
        let mut t = Trainer::new(model, TrainConfig { rollout_seeds: 1.0, ..TrainConfig::paper() }, dev.clone());
        assert_eq!(seeds(t.batch(&set, &indices)), truth, "no rollouts yet: the ground truth");
        t.refresh_rollouts(&set);
        let from_rollouts = seeds(t.batch(&set, &indices));
        let expected = seeds(set.batch_with_seeds(&indices, &[Seed::Rollout; 4], Some(&set.rollouts(&t.generator.valid(), &dev)), &dev));
        assert_eq!(from_rollouts, expected);
        let off = from_rollouts.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(off > 1e-3, "an untrained generator's rollout is not the ground truth ({off})");
        let mut paper = Trainer::new(model, TrainConfig::paper(), dev.clone());
        paper.refresh_rollouts(&set);
        assert!(paper.rollouts.is_none(), "nothing generated when rollout seeds are off");
        assert_eq!(seeds(paper.batch(&set, &indices)), truth);
        let mut lagged = Trainer::new(model, TrainConfig { seed_lag: 4, ..TrainConfig::paper() }, dev);
        assert_ne!(seeds(lagged.batch(&set, &indices)), truth, "lagged seeds are earlier poses");
    }

    /// The offset moves a window's seed, targets and real future by the same amount per window
    /// and angle, about its sd, and leaves every other window's values apart.
    #[test]
    fn offset_noise_shifts_seed_targets_and_future_alike() {
        let dev = Device::flex();
        let model = ModelConfig::paper(crate::model::Variant::Full);
        let u = burn::tensor::Distribution::Uniform(-0.5, 0.5);
        let (b, m, n, l, r) = (64, model.windows.m, model.windows.n, model.windows.l, model.robot_dim);
        let batch = Batch {
            users: Tensor::random([b, m + l, model.user_dim], u, &dev),
            seed: Tensor::random([b, 1, r], u, &dev),
            target: Tensor::random([b, n, r], u, &dev),
            future: Tensor::random([b, n, r], u, &dev),
        };
        let values3 = |t: Tensor<3>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
        let mut t = Trainer::new(model, TrainConfig { offset_noise: 0.2, ..TrainConfig::paper() }, dev.clone());
        let moved = t.perturb_seed(batch.clone());
        let seed = values3(moved.seed.clone()).iter().zip(values3(batch.seed.clone())).map(|(a, b)| a - b).collect::<Vec<f32>>();
        for (after, before) in [(moved.target.clone(), batch.target.clone()), (moved.future.clone(), batch.future.clone())] {
            let shift: Vec<f32> = values3(after).iter().zip(values3(before)).map(|(a, b)| a - b).collect();
            for w in 0..b {
                for k in 0..n {
                    for a in 0..r {
                        let (s, d) = (seed[w * r + a], shift[(w * n + k) * r + a]);
                        assert!((s - d).abs() < 1e-5, "window {w} step {k} angle {a}: seed moved {s}, target {d}");
                    }
                }
            }
        }
        let sd = (seed.iter().map(|d| d * d).sum::<f32>() / seed.len() as f32).sqrt();
        assert!((0.17..0.23).contains(&sd), "offsets of about the sd: {sd}");
        let distinct = seed.iter().map(|v| v.to_bits()).collect::<std::collections::HashSet<_>>().len();
        assert!(distinct > seed.len() * 9 / 10, "one offset per window and angle, not one for all");
        assert_eq!(values3(moved.users), values3(batch.users.clone()), "user poses untouched");
        let mut again = Trainer::new(model, TrainConfig { offset_noise: 0.2, ..TrainConfig::paper() }, dev.clone());
        assert_eq!(values3(again.perturb_seed(batch.clone()).seed), values3(moved.seed), "repeatable with the seed");
        let mut none = Trainer::new(model, TrainConfig::paper(), dev);
        assert_eq!(values3(none.perturb_seed(batch.clone()).seed), values3(batch.seed), "no noise, no change");
    }

    /// Seed noise changes what the first decoder step sees (so the loss), repeats with the
    /// seed, and leaves the batch's own tensors alone.
    #[test]
    fn seed_noise_perturbs_the_seed_repeatably() {
        let dev = Device::flex();
        let model = ModelConfig::paper(crate::model::Variant::NoGan);
        let ad = dev.clone().autodiff();
        let u = burn::tensor::Distribution::Uniform(-0.5, 0.5);
        let (b, m, n, l) = (8, model.windows.m, model.windows.n, model.windows.l);
        let batch = Batch {
            users: Tensor::random([b, m + l, model.user_dim], u, &ad),
            seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
            target: Tensor::random([b, n, model.robot_dim], u, &ad),
            future: Tensor::random([b, n, model.robot_dim], u, &ad),
        };
        let seed_before: Vec<f32> = batch.seed.clone().into_data().iter::<f32>().collect();
        // One set of initial models for every run: a trainer draws its weights from the device's
        // generator, which tests on other threads of this process draw from (and reseed) too.
        let initial = Trainer::new(model, TrainConfig::quick(), dev.clone());
        let first_loss = |sd: f64| {
            let trainer = || {
                let mut t = Trainer::new(model, TrainConfig { seed_noise: sd, teacher_forcing: 0.0, ..TrainConfig::quick() }, dev.clone());
                t.shards = 1;
                t.generator = initial.generator.clone();
                t.discriminator = initial.discriminator.clone();
                t
            };
            let perturbed: Vec<f32> = trainer().perturb_seed(batch.clone()).seed.into_data().iter::<f32>().collect();
            (trainer().step(batch.clone()).mse, perturbed)
        };
        let (clean, same) = first_loss(0.0);
        assert_eq!(same, seed_before, "no noise, no change");
        let (noisy, moved) = first_loss(0.2);
        let (again, moved_again) = first_loss(0.2);
        assert_eq!((noisy, &moved), (again, &moved_again), "repeatable with the seed");
        let shift: Vec<f32> = moved.iter().zip(&seed_before).map(|(a, b)| a - b).collect();
        let sd = (shift.iter().map(|d| d * d).sum::<f32>() / shift.len() as f32).sqrt();
        assert!((0.1..0.35).contains(&sd), "the seeds moved by about the noise's sd: {sd}");
        assert!((noisy - clean).abs() > 1e-7, "the loss sees the noise: {clean} vs {noisy}");
        let after: Vec<f32> = batch.seed.into_data().iter::<f32>().collect();
        assert_eq!(after, seed_before);
    }
}
