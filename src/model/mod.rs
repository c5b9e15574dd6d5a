//! The behaviour generator of the paper (§3.5–3.6) on burn: an LSTM encoder of the user's
//! behaviour, an LSTM decoder of the robot's next behaviour, an LSTM discriminator, their GAN
//! training, and checkpoints that carry their configuration.
//!
//! - [`lstm`], [`lstm_op`]: the LSTM layer and its recurrence as one burn op with its own
//!   backward (a backend extension: our CPU kernels on Flex, burn's fused ops on wgpu);
//! - [`network`]: encoder, decoder, generator rollout and discriminator at the paper's sizes;
//! - [`batch`]: training windows as tensors;
//! - [`training`]: the two-optimizer training loop (burn's autodiff on every backend), presets
//!   and the per-epoch log;
//! - [`host`]: generation one sequence at a time on the CPU without burn's per-operation
//!   overhead (robots and the workbench);
//! - [`checkpoint`]: backend-independent checkpoint files;
//! - [`latent`]: the latent noise a sampling generator draws per episode;
//! - [`diagnose`]: can a discriminator tell the generator's windows from the recordings at all?
//! - [`bench`]: the training and generation benchmark of `behave bench`.

pub mod batch;
pub mod bench;
pub mod checkpoint;
mod cube_cell;
pub mod diagnose;
pub mod host;
pub mod job;
pub(crate) mod kernels;
pub mod latent;
pub mod lstm;
pub mod lstm_op;
pub mod network;
pub mod training;

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::data::windows::{RobotEncoding, UserEncoding, WindowConfig};

/// The architectures compared in the paper's §4.3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// The proposed network: the discriminator judges the future window l = 30 ahead.
    Full,
    /// A GAN whose discriminator judges the current window (l = 0).
    OriginalGan,
    /// The generator alone, trained on the MSE term only.
    NoGan,
    /// The user pose as raw 3D coordinates (27) instead of bone vectors.
    #[serde(rename = "user-3d", alias = "user3d")]
    #[value(name = "user-3d", alias = "user3d")]
    User3d,
    /// The robot pose as 3D bone vectors (24) instead of Pepper angles.
    #[serde(rename = "robot-3d", alias = "robot3d")]
    #[value(name = "robot-3d", alias = "robot3d")]
    Robot3d,
}

impl Variant {
    pub const ALL: [Variant; 5] = [Variant::Full, Variant::OriginalGan, Variant::NoGan, Variant::User3d, Variant::Robot3d];

    pub fn name(self) -> &'static str {
        match self {
            Variant::Full => "full",
            Variant::OriginalGan => "original-gan",
            Variant::NoGan => "no-gan",
            Variant::User3d => "user-3d",
            Variant::Robot3d => "robot-3d",
        }
    }

    pub fn user_encoding(self) -> UserEncoding {
        match self {
            Variant::User3d => UserEncoding::Coords,
            _ => UserEncoding::Vectors,
        }
    }

    pub fn robot_encoding(self) -> RobotEncoding {
        match self {
            Variant::Robot3d => RobotEncoding::Vectors,
            _ => RobotEncoding::Angles,
        }
    }

    pub fn has_discriminator(self) -> bool {
        self != Variant::NoGan
    }

    /// How far ahead the discriminator looks (l).
    pub fn future_offset(self, windows: &WindowConfig) -> usize {
        match self {
            Variant::OriginalGan | Variant::NoGan => 0,
            _ => windows.l,
        }
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Every size of the network (paper §3.5); a checkpoint carries it and is refused when it does
/// not match what the code expects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelConfig {
    pub variant: Variant,
    /// User pose size (25, or 27 for user-3d).
    pub user_dim: usize,
    /// Robot pose size (10 angles, or 24 for robot-3d).
    pub robot_dim: usize,
    /// Encoder LSTM hidden size (256).
    pub encoder_hidden: usize,
    /// Size of z (128).
    pub z_dim: usize,
    /// Decoder LSTM hidden size (512).
    pub decoder_hidden: usize,
    /// Discriminator LSTM hidden size (512).
    pub discriminator_hidden: usize,
    /// Window sizes m, n, l.
    pub windows: WindowConfig,
    /// How many 10 Hz steps back the decoder also reads its seed's motion (0: the paper, the
    /// previous pose alone). With k > 0, each decoder step reads [r, (r − r_k) · 10 / k]: the
    /// previous pose and its velocity per second over the last k steps, so that a motion under
    /// way (a bow going down) is carried by the seed and not only by where the pose is.
    #[serde(default)]
    pub seed_motion: usize,
    /// Size of the latent noise ε ~ N(0, I) a sampling generator draws once per interaction
    /// episode (0: the paper's deterministic generator). ε enters the decoder through a map
    /// onto z ([`network::Decoder::from_noise`]), so it shapes the decoder's first state and
    /// every step's input alike; the same user then gets another behaviour with another ε.
    #[serde(default)]
    pub noise_dim: usize,
    /// Beyond the paper: D reads each pose's velocity beside it ([r, ṙ], ṙ per second), which
    /// is what gives a generated window away (`behave discriminator-check --velocities`: 96 %
    /// against 77 % from the poses alone).
    #[serde(default)]
    pub discriminator_velocities: bool,
}

/// The largest latent noise accepted (a few to a few dozen dimensions is what samplers use).
pub const MAX_NOISE_DIM: usize = 256;

/// The most user poses one window may hold (10 s at 10 Hz).
pub const MAX_USER_WINDOW: usize = 100;

/// Network sizes that cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InvalidModel {
    #[error("user window of {0} poses: must be 1 to {MAX_USER_WINDOW} (10 s at 10 Hz)")]
    UserWindow(usize),
    #[error("seed motion over {k} steps: must be less than n = {n} (the poses of one window)")]
    SeedMotion { k: usize, n: usize },
    #[error("latent noise of {0} dimensions: must be 0 (deterministic) to {MAX_NOISE_DIM}")]
    Noise(usize),
}

impl ModelConfig {
    /// The paper's sizes for a variant.
    pub fn paper(variant: Variant) -> ModelConfig {
        ModelConfig {
            variant,
            user_dim: variant.user_encoding().dim(),
            robot_dim: variant.robot_encoding().dim(),
            encoder_hidden: 256,
            z_dim: 128,
            decoder_hidden: 512,
            discriminator_hidden: 512,
            windows: WindowConfig::default(),
            seed_motion: 0,
            noise_dim: 0,
            discriminator_velocities: false,
        }
    }

    /// The same sizes, with a decoder that reads `d` dimensions of latent noise (0: none).
    pub fn with_noise(self, d: usize) -> ModelConfig {
        ModelConfig { noise_dim: d, ..self }
    }

    /// The same sizes, with D reading the poses' velocities beside them (or not).
    pub fn with_discriminator_velocities(self, on: bool) -> ModelConfig {
        ModelConfig { discriminator_velocities: on, ..self }
    }

    /// Width of D's input per step: the pose, and its velocity where D reads it.
    pub fn discriminator_input(&self) -> usize {
        if self.discriminator_velocities { 2 * self.robot_dim } else { self.robot_dim }
    }

    /// Whether the generator samples: its behaviours depend on a latent drawn per episode.
    pub fn samples(&self) -> bool {
        self.noise_dim > 0
    }

    /// The same sizes, with the decoder reading its seed's motion over `k` steps.
    pub fn with_seed_motion(self, k: usize) -> ModelConfig {
        ModelConfig { seed_motion: k, ..self }
    }

    /// The same sizes, with the encoder reading `m` user poses per window (the paper's m = 15,
    /// 1.5 s). The weights do not depend on m, so a checkpoint can be fine-tuned with another.
    pub fn with_user_window(self, m: usize) -> ModelConfig {
        ModelConfig { windows: WindowConfig { m, ..self.windows }, ..self }
    }

    /// Poses a decoder seed holds: the previous pose and the k before it, oldest first.
    pub fn seed_depth(&self) -> usize {
        1 + self.seed_motion
    }

    /// Width of the decoder's pose input: the pose, and its velocity when the seed's motion is read.
    pub fn decoder_pose_input(&self) -> usize {
        if self.seed_motion > 0 { 2 * self.robot_dim } else { self.robot_dim }
    }

    /// Why these sizes cannot be built, if they cannot: the seed's motion must come from
    /// within one window of n poses (a closed-loop window seeds the next with its last poses).
    pub fn validate(&self) -> Result<(), InvalidModel> {
        if !(1..=MAX_USER_WINDOW).contains(&self.windows.m) {
            return Err(InvalidModel::UserWindow(self.windows.m));
        }
        if self.seed_motion >= self.windows.n {
            return Err(InvalidModel::SeedMotion { k: self.seed_motion, n: self.windows.n });
        }
        if self.noise_dim > MAX_NOISE_DIM {
            return Err(InvalidModel::Noise(self.noise_dim));
        }
        Ok(())
    }

    /// Windows in one rollout: the current one and, for a GAN with l > 0, the closed-loop
    /// windows up to the future one (1 + l / n).
    pub fn rollout_windows(&self) -> usize {
        1 + self.variant.future_offset(&self.windows) / self.windows.n
    }

    /// User frames one rollout reads (m + l).
    pub fn rollout_user_frames(&self) -> usize {
        self.windows.m + self.variant.future_offset(&self.windows)
    }

    /// What differs from `other`, as "field: a vs b" phrases (empty when equal).
    pub fn differences(&self, other: &ModelConfig) -> Vec<String> {
        let mut d = Vec::new();
        let mut check = |name: &str, a: String, b: String| {
            if a != b {
                d.push(format!("{name}: {a} vs {b}"));
            }
        };
        check("variant", self.variant.to_string(), other.variant.to_string());
        check("user pose size", self.user_dim.to_string(), other.user_dim.to_string());
        check("robot pose size", self.robot_dim.to_string(), other.robot_dim.to_string());
        check("encoder hidden", self.encoder_hidden.to_string(), other.encoder_hidden.to_string());
        check("z size", self.z_dim.to_string(), other.z_dim.to_string());
        check("decoder hidden", self.decoder_hidden.to_string(), other.decoder_hidden.to_string());
        check("discriminator hidden", self.discriminator_hidden.to_string(), other.discriminator_hidden.to_string());
        check("windows (m, n, l)", format!("{:?}", self.windows), format!("{:?}", other.windows));
        check("seed motion (steps)", self.seed_motion.to_string(), other.seed_motion.to_string());
        check("latent noise size", self.noise_dim.to_string(), other.noise_dim.to_string());
        check("D reads velocities", self.discriminator_velocities.to_string(), other.discriminator_velocities.to_string());
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_names_agree_on_the_command_line_in_files_and_in_print() {
        use clap::ValueEnum;
        for v in Variant::ALL {
            assert_eq!(serde_json::to_value(v).unwrap(), v.name(), "serde");
            assert_eq!(Variant::from_str(v.name(), false).unwrap(), v, "clap");
            assert_eq!(v.to_string(), v.name());
        }
        // Files written before the names were fixed still load.
        assert_eq!(serde_json::from_str::<Variant>("\"user3d\"").unwrap(), Variant::User3d);
        assert_eq!(Variant::from_str("robot3d", false).unwrap(), Variant::Robot3d);
    }

    #[test]
    fn variants_choose_their_pose_sizes() {
        assert_eq!(ModelConfig::paper(Variant::Full).user_dim, 25);
        assert_eq!(ModelConfig::paper(Variant::User3d).user_dim, 27);
        assert_eq!(ModelConfig::paper(Variant::Robot3d).robot_dim, 24);
        assert_eq!(ModelConfig::paper(Variant::Full).robot_dim, 10);
    }

    #[test]
    fn the_full_rollout_has_seven_windows_over_45_user_frames() {
        let c = ModelConfig::paper(Variant::Full);
        assert_eq!(c.rollout_windows(), 7);
        assert_eq!(c.rollout_user_frames(), 45);
        assert_eq!(ModelConfig::paper(Variant::OriginalGan).rollout_windows(), 1);
        assert_eq!(ModelConfig::paper(Variant::NoGan).rollout_windows(), 1);
    }

    #[test]
    fn differences_name_the_field() {
        let a = ModelConfig::paper(Variant::Full);
        let b = ModelConfig::paper(Variant::Robot3d);
        let d = a.differences(&b);
        assert!(d.iter().any(|s| s == "variant: full vs robot-3d"), "{d:?}");
        assert!(d.iter().any(|s| s == "robot pose size: 10 vs 24"), "{d:?}");
        assert!(a.differences(&a).is_empty());
    }
}

/// Where the network runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// burn's pure-Rust CPU backend (flex, multi-threaded).
    Cpu,
    /// burn's wgpu backend: a GPU through Vulkan/Metal/DX12 (or a software Vulkan device).
    Wgpu,
}

/// No GPU adapter for the wgpu backend (the cause as wgpu gives it).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("no wgpu device: {0} (install a Vulkan driver, e.g. mesa-vulkan-drivers, or use --backend cpu)")]
pub struct NoDevice(pub String);

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Wgpu => "wgpu",
        }
    }

    /// The device, or why there is none (no GPU adapter). `CUBECL_WGPU_DEFAULT_DEVICE=Cpu`
    /// picks a software Vulkan device such as Mesa's lavapipe.
    pub fn device(self) -> Result<burn::tensor::Device, NoDevice> {
        match self {
            Backend::Cpu => Ok(burn::tensor::Device::flex()),
            // burn registers its wgpu runtime once per process: keep the first answer.
            Backend::Wgpu => {
                static WGPU: std::sync::OnceLock<Result<burn::tensor::Device, NoDevice>> = std::sync::OnceLock::new();
                WGPU.get_or_init(|| burn::tensor::Device::wgpu_options().init().map_err(|e| NoDevice(e.to_string()))).clone()
            }
        }
    }
}
