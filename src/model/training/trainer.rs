//! The trainer: one iteration (rollout, D step, G step) on a batch, its losses, the global-norm
//! clipping and the CPU's shards.

use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use serde::Serialize;

use crate::model::ModelConfig;
use crate::model::batch::{Batch, Seed, WindowSet};
use crate::model::checkpoint::{self, CheckpointHeader, DataSummary, Parts, ROBOT_SCALING};
use crate::model::network::{Discriminator, Generator};
use crate::rng::Rng;

use super::annotated::FineTune;
use super::config::*;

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
    /// The position term of L_G (m² per coordinate, before weighting; 0 when its weight is 0).
    pub position: f64,
    /// The energy score term of L_G (scaled angles over a window, before weighting; 0 when its
    /// weight is 0).
    #[serde(default)]
    pub energy: f64,
    /// Share of the batch's real and generated futures that D tells apart (logit > 0 for the
    /// ground truth, < 0 for the generated), before its update; 0 without a discriminator.
    /// 0.5 is chance: a D that stays there gives G no signal.
    pub discriminator_accuracy: f64,
}

impl Losses {
    pub(super) fn finite(&self) -> bool {
        [self.generator, self.discriminator, self.mse, self.adversarial, self.position, self.energy].iter().all(|v| v.is_finite())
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
pub fn bce_with_logits(logits: Tensor<2>, real: bool) -> Tensor<1> {
    let x = if real { logits.neg() } else { logits };
    let soft = x.clone().clamp_min(0.0) + x.abs().neg().exp().log1p();
    soft.mean()
}

pub(super) fn mse(a: Tensor<3>, b: Tensor<3>) -> Tensor<1> {
    (a - b).square().mean()
}

/// Keeps the norm's gradient finite where two draws coincide (‖0‖).
const NORM_EPS: f32 = 1e-8;

/// The energy score (Gneiting & Raftery 2007) of `k` draws per window against the recorded
/// windows, averaged over the windows: `draws` [k·B, n, R] draw-major (rows j·B .. j·B + B
/// are draw j), `target` [B, n, R]. Each window is one vector of n·R values; per window
/// ES = mean_j ‖x_j − y‖ − ½ · mean_{j≠l} ‖x_j − x_l‖ with the unsquared L2 norm (squared, it
/// would not be strictly proper: any spread with the right mean would score alike).
pub fn energy_score(draws: Tensor<3>, target: Tensor<3>, k: usize) -> Tensor<1> {
    let [kb, n, r] = draws.dims();
    let b = kb / k.max(1);
    assert_eq!(b * k, kb, "energy score: {kb} rows are not {k} draws of whole batches");
    let x = draws.reshape([k, b, n * r]);
    let y = target.reshape([1, b, n * r]);
    let norm = |d: Tensor<3>| d.square().sum_dim(2).add_scalar(NORM_EPS).sqrt();
    let accuracy = norm(x.clone() - y).mean();
    let mut spread: Option<Tensor<1>> = None;
    let mut pairs = 0usize;
    for j in 0..k {
        for l in j + 1..k {
            let d = norm(x.clone().narrow(0, j, 1) - x.clone().narrow(0, l, 1)).mean();
            spread = Some(match spread.take() {
                Some(s) => s + d,
                None => d,
            });
            pairs += 1;
        }
    }
    match spread {
        Some(s) => accuracy - s.mul_scalar(0.5 / pairs as f64),
        None => accuracy,
    }
}

/// Sum of squared gradients of a module's parameters.
pub(super) struct SquaredNorm<'a> {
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

pub(super) struct Scale<'a> {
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
pub(super) fn discriminator_loss(d: &Discriminator, real: Tensor<3>, fake: Tensor<3>, weight: f64) -> (Tensor<1>, f64, f64) {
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
pub(super) fn default_shards(device: &Device) -> usize {
    if *device != Device::flex() {
        return 1;
    }
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, 4)
}

/// The latent map's weights, as a share of a fresh layer's, when a deterministic checkpoint
/// starts a sampling generator ([`Trainer::init_from`]): small enough that its first draws stay
/// close to what it generated, large enough that the draws differ and the energy score's spread
/// term has a gradient to follow (at exactly 0 every draw is the same and it has none).
pub const NOISE_INIT_SCALE: f64 = 0.1;

/// What a shard's rollout leaves for the G step.
pub(super) struct Rollout {
    generator: Generator,
    first: Tensor<3>,
    future: Tensor<3>,
    target: Tensor<3>,
    /// Which windows the position term scores, [B, 1, 1] (None: all of them).
    position_windows: Option<Tensor<3>>,
    /// Rollouts of each window (K, the first axis of `first` and `future` is K·B).
    draws: usize,
    /// D's gradient on this shard, L_D's value and D's accuracy (with a D).
    d_part: Option<(GradientsParams, f64, f64)>,
}

/// The [B, 1, 1] weights of a batch's windows in the position term: 1 for a window of one of
/// [`TrainConfig::position_scenarios`], 0 for the others; None when it scores every window.
fn position_windows(c: &TrainConfig, b: &Batch) -> Option<Tensor<3>> {
    if c.position_weight <= 0.0 || c.position_scenarios.is_empty() {
        return None;
    }
    let rows = b.len();
    assert_eq!(b.scenarios.len(), rows, "a scenario for every window of the batch");
    // Parsed once a batch, not once a window.
    let scored = c.position_scenario_ids();
    let w: Vec<f32> = b.scenarios.iter().map(|s| if scored.contains(s) { 1.0 } else { 0.0 }).collect();
    Some(Tensor::from_data(burn::tensor::TensorData::new(w, [rows, 1, 1]), &b.target.device()))
}

/// A copy of `module` whose parameters are new autodiff leaves (same values, same ids): its
/// graph is its own, so copies can run on different threads at once.
pub(super) fn leaf_copy<M: Module>(module: &M) -> M {
    struct Leaves;
    impl ModuleMapper for Leaves {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            param.map(|t| t.detach().require_grad())
        }
    }
    module.clone().map(&mut Leaves)
}

/// Σ weight · gradient per parameter of `module`, over shards.
pub(super) fn merge_grads<M: Module>(module: &M, shards: Vec<(GradientsParams, f64)>) -> GradientsParams {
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
pub(super) fn on_threads<T: Send, R: Send>(items: impl Iterator<Item = T>, f: impl Fn(T) -> R + Sync + Send) -> Vec<R> {
    use rayon::prelude::*;
    let items: Vec<T> = items.collect();
    if items.len() <= 1 {
        return items.into_iter().map(&f).collect();
    }
    items.into_par_iter().map(f).collect()
}

/// One update of D (see [`discriminator_loss`]); returns the updated D and L_D before it.
#[cfg(test)]
pub(super) fn discriminator_step(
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
    pub(super) rng: Rng,
    /// Epochs completed.
    pub epoch: usize,
    /// Threads a batch is cut into (see the module's notes): the CPU's cores on the CPU
    /// backend (at most 4, and at least 25 windows each), 1 on a GPU.
    pub shards: usize,
    /// How far through the run the next step is (0..1), for the learning-rate schedule.
    pub position: f64,
    /// The training samples generated in closed loop at the start of the epoch, when
    /// [`TrainConfig::rollout_seeds`] asks for them.
    pub(super) rollouts: Option<Vec<Vec<f32>>>,
    /// The annotated ranges a fine-tune weights, and where it started (recorded in every
    /// checkpoint it writes); None for other runs.
    pub fine_tune: Option<FineTune>,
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
            fine_tune: None,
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
        t.fine_tune = ck.header.fine_tuned_from.clone();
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
        // A deterministic generator may start a sampling one: its map from the latent is new and
        // small ([`NOISE_INIT_SCALE`]), so the fine-tune starts from nearly what it generated.
        let sample = self.model.noise_dim > 0 && header.noise_dim == 0;
        if sample {
            expect.noise_dim = 0;
        }
        // A D that reads velocities where the checkpoint's did not (or the other way round)
        // starts fresh: its input layer has another width.
        let same_d = header.discriminator_velocities == self.model.discriminator_velocities;
        expect.discriminator_velocities = header.discriminator_velocities;
        let ck = checkpoint::load(path, &self.train_device, Some(&expect))?;
        let g = if widen { ck.generator.reading_seed_motion() } else { ck.generator };
        self.generator = if sample { g.sampling(self.model.noise_dim, NOISE_INIT_SCALE) } else { g };
        if let (Some(d), true) = (ck.discriminator, self.discriminator.is_some() && same_d) {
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
    /// rollout seeds of the next batches (nothing when [`TrainConfig::rollout_seeds`] is 0); a
    /// sampling generator draws a new latent per sample each time.
    pub fn refresh_rollouts(&mut self, set: &WindowSet) {
        if self.config.rollout_seeds > 0.0 {
            let d = self.model.noise_dim;
            let noise: Vec<Vec<f32>> = (0..set.samples()).map(|_| crate::model::latent::draw(d, &mut self.rng)).collect();
            self.rollouts = Some(set.rollouts(&self.generator.valid(), &noise, &self.device));
        }
    }

    /// One latent per row for `rows` rollouts (None for a deterministic generator), drawn from
    /// the trainer's seeded stream.
    fn latents(&mut self, rows: usize) -> Option<Tensor<2>> {
        crate::model::latent::tensor(self.model.noise_dim, rows, &mut self.rng, &self.train_device)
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
        // K rollouts of each window, each with its own latent (one per rollout, drawn here so
        // that runs repeat).
        let draws = c.draws_per_window();
        let latents: Vec<Option<Tensor<2>>> = parts.iter().map(|(rows, _)| self.latents(rows * draws)).collect();
        let total: usize = parts.iter().map(|(rows, _)| rows).sum();
        let weights: Vec<f64> = parts.iter().map(|(rows, _)| *rows as f64 / total as f64).collect();
        let mut losses = Losses::default();

        // Rollouts, and D's gradient on each shard's (ground truth, detached generated) future.
        let rollouts: Vec<Rollout> = on_threads(
            parts
                .into_iter()
                .zip(latents)
                .map(|((_, b), e)| (b, e, leaf_copy(&self.generator), self.discriminator.as_ref().map(leaf_copy))),
            |(b, e, g, d)| {
                let position_windows = position_windows(&c, &b).map(|w| w.repeat_dim(0, draws));
                // The batch tiled K times, draw-major, for K rollouts of every window.
                let tile = |t: Tensor<3>| if draws > 1 { t.repeat_dim(0, draws) } else { t };
                let (target, real) = (tile(b.target.clone()), tile(b.future));
                let (first, future) = g.rollout(&model, tile(b.users), tile(b.seed), &target, &force, e.as_ref());
                let d_part = d.map(|d| {
                    let (loss, value, right) = discriminator_loss(&d, real, future.clone().detach(), c.discriminator_weight);
                    (GradientsParams::from_grads(loss.backward(), &d), value, right)
                });
                Rollout { generator: g, first, future, target: b.target, position_windows, draws, d_part }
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
            if self.position < c.discriminator_warmup {
                // D's warm-up: G is held (its losses stay 0 in the log).
                return losses;
            }
        }

        // G's loss on each shard, through the updated D.
        let (mse_w, adv_w, pos_w, energy_w) = (c.mse_weight, c.adversarial_weight, c.position_weight, c.energy_weight);
        let joints = c.position_joint_indices();
        let parts: Vec<(GradientsParams, [f64; 5])> =
            on_threads(rollouts.into_iter().map(|r| (r, self.discriminator.as_ref().map(leaf_copy))), |(r, d)| {
                let mut values = [0.0; 5];
                let tiled = if r.draws > 1 { r.target.clone().repeat_dim(0, r.draws) } else { r.target.clone() };
                let position = (pos_w > 0.0)
                    .then(|| super::position::position_mse(r.first.clone(), tiled.clone(), &joints, r.position_windows.clone()));
                let energy = (energy_w > 0.0).then(|| energy_score(r.first.clone(), r.target.clone(), r.draws));
                let mse_term = mse(r.first, tiled);
                values[0] = mse_term.clone().into_scalar::<f32>() as f64;
                let mut loss_g = mse_term.mul_scalar(mse_w);
                if let Some(position) = position {
                    values[3] = position.clone().into_scalar::<f32>() as f64;
                    loss_g = loss_g + position.mul_scalar(pos_w);
                }
                if let Some(energy) = energy {
                    values[4] = energy.clone().into_scalar::<f32>() as f64;
                    loss_g = loss_g + energy.mul_scalar(energy_w);
                }
                if let Some(d) = d {
                    let adv = bce_with_logits(d.forward(r.future), true);
                    values[1] = adv.clone().into_scalar::<f32>() as f64;
                    loss_g = loss_g + adv.mul_scalar(adv_w);
                }
                values[2] = loss_g.clone().into_scalar::<f32>() as f64;
                (GradientsParams::from_grads(loss_g.backward(), &r.generator), values)
            });
        let mut shards = Vec::new();
        for ((grads, [m, a, g, p, e]), w) in parts.into_iter().zip(&weights) {
            losses.energy += w * e;
            losses.mse += w * m;
            losses.adversarial += w * a;
            losses.generator += w * g;
            losses.position += w * p;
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
            backend: if flex { format!("flex ({})", crate::model::kernels::vector_isa()) } else { "wgpu".into() },
            threads: rayon::current_num_threads(),
            shards: self.shards,
            precision: "f32".into(),
        }
    }

    /// The batch with [`TrainConfig::seed_noise`] added to its seeds and
    /// [`TrainConfig::offset_noise`] to seeds, targets and real futures alike (drawn from the
    /// trainer's seeded stream, so runs repeat; nothing is drawn for a zero sd, so older runs
    /// repeat too).
    pub(super) fn perturb_seed(&mut self, mut batch: Batch) -> Batch {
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

    /// The closed-loop energy score of [`VALIDATION_DRAWS`] draws of every window of `set` (see
    /// [`validation_energy`]).
    pub fn validate_energy(&self, set: &WindowSet) -> f64 {
        validation_energy(&self.generator.valid(), &self.model, set, &self.device, self.config.seed)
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
            averaged_from: Vec::new(),
            fine_tuned_from: self.fine_tune.clone(),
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

    /// The epoch's batches: `windows` (positions in the training set, repeated as
    /// [`TrainConfig::scenario_repeats`] asks) shuffled and cut into batches.
    pub(super) fn epoch_batches(&mut self, windows: Vec<usize>) -> Vec<Vec<usize>> {
        let mut order = windows;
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

/// Draws of each window in [`validation_energy`].
pub const VALIDATION_DRAWS: usize = 4;

/// The energy score of R̄_t generated without teacher forcing, [`VALIDATION_DRAWS`] draws of
/// every window of `set` (latents from `seed`, the same each epoch), in the network's units;
/// NaN for an empty set. A deterministic generator's draws coincide: its score is the mean
/// unsquared error.
pub fn validation_energy(g: &Generator, model: &ModelConfig, set: &WindowSet, device: &Device, seed: u64) -> f64 {
    if set.is_empty() {
        return f64::NAN;
    }
    let k = VALIDATION_DRAWS;
    let mut rng = Rng::derive(seed, &[0xE5C0]);
    let (mut sum, mut count) = (0.0, 0usize);
    let indices: Vec<usize> = (0..set.len()).collect();
    for chunk in indices.chunks(200) {
        let b = set.batch(chunk, device);
        let m = model.windows.m;
        let [bs, frames, u] = b.users.dims();
        let users = b.users.slice([0..bs, 0..m.min(frames), 0..u]).repeat_dim(0, k);
        let noise = crate::model::latent::tensor(model.noise_dim, bs * k, &mut rng, device);
        let z = g.encode(users);
        let out = g.decode_with_noise(z, noise.as_ref(), b.seed.repeat_dim(0, k), model.windows.n);
        sum += energy_score(out, b.target, k).into_scalar::<f32>() as f64 * chunk.len() as f64;
        count += chunk.len();
    }
    sum / count as f64
}

/// The seeded stream of one epoch's batches and teacher forcing.
pub(super) fn epoch_rng(seed: u64, epoch: usize) -> Rng {
    Rng::derive(seed, &[0x7EAC, epoch as u64])
}
