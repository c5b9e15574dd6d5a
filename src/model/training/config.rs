//! Every training setting: the paper's values as defaults, the presets, the checks that refuse
//! a setting out of its range, and the schedules they define (learning rate, seed noise).

use std::collections::BTreeMap;

use burn::optim::{AdamConfig, ModuleOptimizer};
use serde::{Deserialize, Serialize};

use crate::robot::kinematics::PaperJoint;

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
    /// Weight of a term of L_G beyond the paper's (paper: 0): the mean squared distance (m² per
    /// coordinate) between the joint positions of R̄_t generated and recorded, by Pepper's
    /// forward kinematics with the paper's link lengths — what S1–S3 score, where the MSE term
    /// weighs every scaled angle alike. Needs a variant whose robot pose is angles.
    pub position_weight: f64,
    /// The scenarios whose windows the position term scores (beyond the paper; empty: every
    /// window), e.g. `["A005"]`: the handshakes alone. The term stays a mean over the whole
    /// batch, the other windows counting zero, so its weight on a handshake window does not
    /// depend on how many share its batch.
    pub position_scenarios: Vec<String>,
    /// The joints the position term scores (empty: the eight that move), by
    /// [`crate::robot::kinematics::PaperJoint`]'s names without the torso (`"RWrist"`,
    /// `"RElbow"`, …), e.g. `["RWrist"]`: where the hand is, however the arm's redundant
    /// angles put it there — what the handshake sweep measures, and what an angle MSE over
    /// recorded arms that reach one place several ways averages away (docs/handshake.md).
    pub position_joints: Vec<String>,
    /// How many times each window of a scenario appears in an epoch (beyond the paper, which
    /// has each once): `{A005 = 2}` gives the handshakes twice the weight; scenarios not named
    /// appear once. Weights what the MSE term asks of a behaviour without adding samples.
    pub scenario_repeats: BTreeMap<String, usize>,
    /// Weight of a term of L_G beyond the paper (paper: 0): the energy score of K rollouts of
    /// each window ([`TrainConfig::energy_draws`], each with its own latent) against the
    /// recorded window, over the whole window's scaled angles with an unsquared norm:
    /// mean_k ‖ŷ_k − y‖ − ½ mean_{j≠k} ‖ŷ_j − ŷ_k‖. Strictly proper: its optimum is the
    /// responders' distribution itself, where the MSE's is their mean (docs/model.md). Needs a
    /// generator that samples (`behave train --noise-dim`).
    pub energy_weight: f64,
    /// K, the rollouts of each window the energy score compares (2 to 16); each costs a
    /// rollout, so an epoch takes about K times as long.
    pub energy_draws: usize,
    /// How many times as often as otherwise a window overlapping an annotated range appears in
    /// an epoch of a fine-tune from annotations (`behave train --annotations`; 1 to 10). The
    /// rest of the data stays in every epoch, so that what was right is not forgotten.
    pub annotation_repeats: usize,
    /// Share of the run (0 to 0.5; paper: 0) at its start in which only D is trained, G held:
    /// a fresh D needs a hundred batches or more to tell the generator's windows apart
    /// (`behave discriminator-check`), and against a G that moves every step it never does.
    pub discriminator_warmup: f64,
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

/// The most rollouts of a window the energy score may compare (each costs a rollout).
pub const MAX_ENERGY_DRAWS: usize = 16;

/// The most times a scenario's windows may appear in an epoch.
pub const MAX_REPEATS: usize = 10;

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
            position_weight: 0.0,
            position_scenarios: Vec::new(),
            position_joints: Vec::new(),
            scenario_repeats: BTreeMap::new(),
            energy_weight: 0.0,
            energy_draws: 2,
            discriminator_warmup: 0.0,
            annotation_repeats: 4,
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

    /// The rollouts of each window a training step makes: K when the energy score is on, else one.
    pub fn draws_per_window(&self) -> usize {
        if self.energy_weight > 0.0 { self.energy_draws } else { 1 }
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
            ("position_weight", self.position_weight),
            ("energy_weight", self.energy_weight),
        ] {
            finite_in(name, v, 0.0, f64::MAX, "zero or positive")?;
        }
        if self.mse_weight == 0.0 && self.adversarial_weight == 0.0 && self.position_weight == 0.0 && self.energy_weight == 0.0 {
            return Err(InvalidSetting(
                "mse_weight = 0, adversarial_weight = 0, position_weight = 0 and energy_weight = 0: the generator would learn nothing"
                    .into(),
            ));
        }
        if !(1..=MAX_REPEATS).contains(&self.annotation_repeats) {
            return Err(InvalidSetting(format!("annotation_repeats = {}: must be 1 to {MAX_REPEATS}", self.annotation_repeats)));
        }
        finite_in("discriminator_warmup", self.discriminator_warmup, 0.0, 0.5, "0 to 0.5 (a share of the run)")?;
        if !(2..=MAX_ENERGY_DRAWS).contains(&self.energy_draws) {
            return Err(InvalidSetting(format!(
                "energy_draws = {}: must be 2 to {MAX_ENERGY_DRAWS} (the energy score compares draws with each other)",
                self.energy_draws
            )));
        }
        for scenario in &self.position_scenarios {
            if let Err(e) = scenario.parse::<crate::data::scenario::ScenarioId>() {
                return Err(InvalidSetting(format!("position_scenarios: {e}")));
            }
        }
        for joint in &self.position_joints {
            if position_joint(joint).is_none() {
                let names: Vec<String> = MOVING_JOINTS.iter().map(|j| format!("{j:?}")).collect();
                return Err(InvalidSetting(format!("position_joints: `{joint}` is not one of {}", names.join(", "))));
            }
        }
        for (scenario, &times) in &self.scenario_repeats {
            if let Err(e) = scenario.parse::<crate::data::scenario::ScenarioId>() {
                return Err(InvalidSetting(format!("scenario_repeats: {e}")));
            }
            if !(1..=MAX_REPEATS).contains(&times) {
                return Err(InvalidSetting(format!("scenario_repeats.{scenario} = {times}: must be 1 to {MAX_REPEATS}")));
            }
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

    /// The joints the position term scores, as positions in [`MOVING_JOINTS`] (all eight when
    /// [`TrainConfig::position_joints`] is empty; an unknown name was refused by `validate`).
    pub fn position_joint_indices(&self) -> Vec<usize> {
        if self.position_joints.is_empty() {
            return (0..MOVING_JOINTS.len()).collect();
        }
        let mut out: Vec<usize> = self.position_joints.iter().filter_map(|j| position_joint(j)).collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The scenarios the position term scores, parsed (empty: every scenario; an unparsable
    /// name was refused by `validate`).
    pub fn position_scenario_ids(&self) -> Vec<crate::data::scenario::ScenarioId> {
        self.position_scenarios.iter().filter_map(|s| s.parse().ok()).collect()
    }

    pub fn adam(&self) -> ModuleOptimizer {
        AdamConfig::new().with_beta_1(self.adam_beta1).with_beta_2(self.adam_beta2).with_epsilon(self.adam_epsilon).init()
    }
}

/// The joints the position term can score: the paper's nine without the torso (the origin of
/// the chain, which never moves), in the chain's order.
pub const MOVING_JOINTS: [PaperJoint; 8] = {
    use PaperJoint::*;
    [SpineShoulder, Head, LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist]
};

/// A moving joint's position in [`MOVING_JOINTS`] by its name (`"RWrist"`).
fn position_joint(name: &str) -> Option<usize> {
    MOVING_JOINTS.iter().position(|j| format!("{j:?}") == name)
}

/// From 1 at the run's start to `to` at its end along a half cosine (exactly 1 throughout when
/// `to` is 1).
pub(super) fn half_cosine(position: f64, to: f64) -> f64 {
    let p = position.clamp(0.0, 1.0);
    to + (1.0 - to) * 0.5 * (1.0 + (std::f64::consts::PI * p).cos())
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
