//! The paper's network (§3.5): encoder, decoder (together the generator G) and discriminator D.
//!
//! - Encoder: LSTM(user pose → 256) over U_t; the last output → Linear → z (128).
//! - Decoder: (h, c) = split(tanh(Linear(z))); an LSTM(512) whose input at every step is
//!   [previous robot pose, z] (the paper's skip connection from the input to all LSTM units);
//!   each output → Linear → one robot pose. The seed is R_t. The input map of [pose, z] is kept
//!   as its two blocks so that z's part is computed once per window. With
//!   [`ModelConfig::seed_motion`] k > 0 (beyond the paper) the pose block reads [pose,
//!   velocity], the velocity over the last k poses fed, and a seed is R_{t−k} … R_t.
//! - Discriminator: LSTM(robot pose → 512) over n poses; the last output → Linear → a logit.
//! - With [`ModelConfig::noise_dim`] d > 0 (beyond the paper: a generator that samples), the
//!   decoder reads z + A·ε, ε ~ N(0, I_d) drawn once per episode (one rollout in training,
//!   one sample or live session in operation): ε shifts the first state and every step's
//!   input through the one map A, so a draw stays one coherent behaviour.
//!
//! Parameter counts (full variant): encoder 321,664, decoder 1,470,474, generator 1,792,138,
//! discriminator 1,071,617. (PyTorch's LSTMs carry two bias vectors per layer where one is
//! enough: its counts are higher by 4H per LSTM.)

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::tanh;
use std::collections::VecDeque;

use burn::tensor::{Device, Tensor, TensorData};

use crate::data::windows::{RobotEncoding, Series};

use super::ModelConfig;
use super::lstm::{FusedLstm, FusedLstmConfig};
use super::lstm_op::{DecodeArgs, decode_window};

#[derive(Module, Debug)]
pub struct Encoder {
    pub lstm: FusedLstm,
    pub to_z: Linear,
}

#[derive(Module, Debug)]
pub struct Decoder {
    /// z → (h, c) of the first step.
    pub init: Linear,
    /// The LSTM; its input map takes the previous pose.
    pub lstm: FusedLstm,
    /// The z block of the input map (no bias: the pose block has it).
    pub from_z: Linear,
    /// Hidden state → robot pose.
    pub out: Linear,
    /// A: latent noise ε → an offset of z (no bias); None for the paper's deterministic decoder.
    pub from_noise: Option<Linear>,
}

/// The generator G: encoder and decoder.
#[derive(Module, Debug)]
pub struct Generator {
    pub encoder: Encoder,
    pub decoder: Decoder,
}

#[derive(Module, Debug)]
pub struct Discriminator {
    pub lstm: FusedLstm,
    pub fc: Linear,
}

impl Generator {
    pub fn new(config: &ModelConfig, device: &Device) -> Generator {
        let lstm = |d_input, d_hidden| FusedLstmConfig { d_input, d_hidden }.init(device);
        Generator {
            encoder: Encoder {
                lstm: lstm(config.user_dim, config.encoder_hidden),
                to_z: LinearConfig::new(config.encoder_hidden, config.z_dim).init(device),
            },
            decoder: Decoder {
                init: LinearConfig::new(config.z_dim, 2 * config.decoder_hidden).init(device),
                lstm: lstm(config.decoder_pose_input(), config.decoder_hidden),
                from_z: LinearConfig::new(config.z_dim, 4 * config.decoder_hidden).with_bias(false).init(device),
                out: LinearConfig::new(config.decoder_hidden, config.robot_dim).init(device),
                from_noise: config.samples().then(|| LinearConfig::new(config.noise_dim, config.z_dim).with_bias(false).init(device)),
            },
        }
    }

    /// The size of the latent noise the decoder reads (0: deterministic).
    pub fn noise_dim(&self) -> usize {
        self.decoder.from_noise.as_ref().map(|l| l.weight.dims()[0]).unwrap_or(0)
    }

    /// This deterministic generator as a sampling one: a map A from `d` dimensions of latent
    /// noise onto z, its weights `scale` times a fresh layer's, so that at a small scale it
    /// starts out generating nearly what it did (a paper checkpoint fine-tuned into a sampler).
    /// A generator that samples already is returned as it is.
    pub fn sampling(mut self, d: usize, scale: f64) -> Generator {
        if self.decoder.from_noise.is_none() && d > 0 {
            let z_dim = self.decoder.from_z.weight.dims()[0];
            let device = self.decoder.from_z.weight.val().device();
            let mut l = LinearConfig::new(d, z_dim).with_bias(false).init(&device);
            l.weight = burn::module::Param::from_tensor(l.weight.val().mul_scalar(scale).detach());
            self.decoder.from_noise = Some(l);
        }
        self
    }

    /// z moved by the latent noise `noise` [B, d] (z as it is for a deterministic decoder or no
    /// noise).
    fn with_noise(&self, z: Tensor<2>, noise: Option<&Tensor<2>>) -> Tensor<2> {
        match (&self.decoder.from_noise, noise) {
            (Some(a), Some(e)) => z + a.forward(e.clone()),
            _ => z,
        }
    }

    /// This generator with a decoder that also reads its seed's motion
    /// ([`ModelConfig::seed_motion`]), the velocity's weights at zero: it generates exactly what
    /// it did, so a paper checkpoint can be fine-tuned into one that reads the motion. A decoder
    /// that reads it already is returned as it is.
    pub fn reading_seed_motion(mut self) -> Generator {
        let w = self.decoder.lstm.input.weight.val();
        let [d_in, gates] = w.dims();
        if d_in == self.decoder.out.weight.dims()[1] {
            let zeros = Tensor::zeros([d_in, gates], &w.device());
            self.decoder.lstm.input.weight = burn::module::Param::from_tensor(Tensor::cat(vec![w, zeros], 0).detach());
        }
        self
    }

    /// z of a user window [B, m, U].
    pub fn encode(&self, users: Tensor<3>) -> Tensor<2> {
        self.encoder.to_z.forward(self.encoder.lstm.last_hidden(users))
    }

    /// The decoder's first [h, c] [B, 2H].
    fn initial_state(&self, z: &Tensor<2>) -> Tensor<2> {
        tanh(self.decoder.init.forward(z.clone()))
    }

    /// Decodes `steps` poses after `seed` [B, 1 + k, R] (the last k + 1 poses, oldest first;
    /// k = [`ModelConfig::seed_motion`]) given z; where `teacher` is given, step s + 1 is fed
    /// the target pose s instead of the generated one when `force[s]`.
    ///
    /// The whole window is one fused op ([`decode_window`]): under autodiff one graph node
    /// whose backward takes each weight's gradient over all steps in one product, instead of a
    /// dozen nodes a step. Teacher forcing is defined for the first 64 steps.
    pub fn decode(&self, z: Tensor<2>, seed: Tensor<3>, steps: usize, teacher: Option<(&Tensor<3>, &[bool])>) -> Tensor<3> {
        self.decode_from(self.z_gates(z.clone()), self.initial_state(&z), seed, steps, teacher)
    }

    /// [`Generator::decode`] without teacher forcing, z moved by the latent noise [B, d] first.
    pub fn decode_with_noise(&self, z: Tensor<2>, noise: Option<&Tensor<2>>, seed: Tensor<3>, steps: usize) -> Tensor<3> {
        self.decode(self.with_noise(z, noise), seed, steps, None)
    }

    /// The decoder's gates from z [B, 4H]: z's block of the input map and the input's bias,
    /// the same at every step of a window.
    fn z_gates(&self, z: Tensor<2>) -> Tensor<2> {
        let d = &self.decoder;
        let gz = d.from_z.forward(z);
        match &d.lstm.input.bias {
            Some(bias) => gz + bias.val().unsqueeze_dim(0),
            None => gz,
        }
    }

    /// [`Generator::decode`] from z's gates `gz` ([`Generator::z_gates`]) and the first state
    /// `hc0` [B, 2H].
    fn decode_from(
        &self,
        gz: Tensor<2>,
        hc0: Tensor<2>,
        seed: Tensor<3>,
        steps: usize,
        teacher: Option<(&Tensor<3>, &[bool])>,
    ) -> Tensor<3> {
        let d = &self.decoder;
        let [b, _] = gz.dims();
        let [_, _, r] = seed.dims();
        let device = gz.device();
        let (teacher, force) = match teacher {
            Some((target, force)) => {
                let [_, have, _] = target.dims();
                let bits =
                    force.iter().take(steps.min(have).min(64)).enumerate().fold(0u64, |bits, (s, &f)| if f { bits | 1 << s } else { bits });
                let target = target.clone().slice([0..b, 0..steps.min(have), 0..r]);
                let target = if have < steps { Tensor::cat(vec![target, Tensor::zeros([b, steps - have, r], &device)], 1) } else { target };
                (target, bits)
            }
            None => (Tensor::zeros([b, steps, r], &device), 0),
        };
        let out_bias = match &d.out.bias {
            Some(bias) => bias.val(),
            None => Tensor::zeros([r], &device),
        };
        let args = DecodeArgs {
            gz,
            hc0,
            seed,
            teacher,
            w_in: d.lstm.input.weight.val(),
            w_hh: d.lstm.hidden.weight.val(),
            w_out: d.out.weight.val(),
            b_out: out_bias,
        };
        decode_window(args, force)
    }

    /// One training rollout (paper §3.5, SPEC §4): the current window R̄_t (teacher forced
    /// where `force` says), then closed-loop windows — the user window shifted by n each time,
    /// seeded by the last generated pose — until the window l ahead. `users` is [B, m + l, U],
    /// frames t−m+1 … t+l; `seed` is [B, 1 + k, R] (see [`Generator::decode`]). Returns
    /// (R̄_t, R̄_{t+l}); with one window both are R̄_t. A sampling decoder reads `noise`
    /// [B, d], one ε per rollout, the same in all of its windows.
    pub fn rollout(
        &self,
        config: &ModelConfig,
        users: Tensor<3>,
        seed: Tensor<3>,
        target: &Tensor<3>,
        force: &[bool],
        noise: Option<&Tensor<2>>,
    ) -> (Tensor<3>, Tensor<3>) {
        let (m, n) = (config.windows.m, config.windows.n);
        let k = config.rollout_windows();
        let [b, _, u] = users.dims();
        // The user windows do not depend on the generated poses: encode all k of them as one
        // batch of k·B sequences (15 recurrent steps instead of 15·k).
        let windows: Vec<Tensor<3>> = (0..k).map(|w| users.clone().slice([0..b, n * w..n * w + m, 0..u])).collect();
        let z_all = self.encode(Tensor::cat(windows, 0));
        let z_all = self.with_noise(z_all, noise.map(|e| e.clone().repeat_dim(0, k)).as_ref());
        let [_, zd] = z_all.dims();
        let window_z = |w: usize| z_all.clone().slice([w * b..(w + 1) * b, 0..zd]);
        let first = self.decode(window_z(0), seed, n, Some((target, force)));
        let mut last = first.clone();
        let depth = config.seed_depth();
        for w in 1..k {
            let [_, _, r] = last.dims();
            let seed = last.clone().slice([0..b, n - depth..n, 0..r]);
            last = self.decode(window_z(w), seed, n, None);
        }
        (first, last)
    }

    /// One step of generation in operation (n = 1): the next pose [B, R] after the last poses
    /// `recent` [B, 1 + k, R] (oldest first) given the last m user poses [B, m, U] (and, for a
    /// sampling decoder, the episode's latent noise [B, d]).
    pub fn step(&self, users: Tensor<3>, recent: Tensor<3>, noise: Option<&Tensor<2>>) -> Tensor<2> {
        let z = self.with_noise(self.encode(users), noise);
        let out = self.decode(z, recent, 1, None);
        let [b, _, r] = out.dims();
        out.reshape([b, r])
    }
}

impl Generator {
    /// Closed-loop generation in operation (n = 1, SPEC §5) for S sequences at once.
    /// `users` holds, step-major, the user window ending at each step t = 0..T−1
    /// ([T·S, m, U]: rows t·S .. t·S + S are step t); `seed` is each sequence's first pose
    /// [S, R]. Step t decodes one pose from z of window t, seeded by the pose of step t − 1
    /// after `feedback` (e.g. clamping into the limits) and the `depth` − 1 before it (the first
    /// pose where there are none yet, as training pads a sample's start). A sampling decoder
    /// reads each sequence's latent noise `noise` [S, d] at every one of its steps. Returns the
    /// raw outputs [T, S, R].
    ///
    /// The user windows do not depend on what is generated, so all of them are encoded (and
    /// mapped to the decoder's initial state and z-gates) in large batches first; only the
    /// single decoder step runs T times.
    pub fn closed_loop(
        &self,
        users: Tensor<3>,
        seed: Tensor<2>,
        noise: Option<&Tensor<2>>,
        depth: usize,
        feedback: impl Fn(Tensor<2>) -> Tensor<2>,
    ) -> Tensor<3> {
        const ENCODE_CHUNK: usize = 1024;
        let [rows, m, u] = users.dims();
        let [s, r] = seed.dims();
        let steps = rows.checked_div(s).unwrap_or(0);
        if steps == 0 {
            return Tensor::zeros([0, s, r], &seed.device());
        }
        let chunks: Vec<Tensor<2>> = (0..rows)
            .step_by(ENCODE_CHUNK)
            .map(|start| self.encode(users.clone().slice([start..(start + ENCODE_CHUNK).min(rows), 0..m, 0..u])))
            .collect();
        // Rows are step-major: sequence s's noise repeats once a step.
        let z = self.with_noise(Tensor::cat(chunks, 0), noise.map(|e| e.clone().repeat_dim(0, steps)).as_ref());
        let h = self.decoder.lstm.hidden_size();
        let gz = self.z_gates(z.clone());
        let hc = self.initial_state(&z);
        let mut recent: VecDeque<Tensor<2>> = std::iter::repeat_n(seed, depth.max(1)).collect();
        let mut outs = Vec::with_capacity(steps);
        for t in 0..steps {
            let rows = t * s..(t + 1) * s;
            let state = hc.clone().slice([rows.clone(), 0..2 * h]);
            // One step of the decoder's window op: the pose input (and its velocity) and the cell
            // as training runs them.
            let fed = Tensor::stack(recent.iter().cloned().collect(), 1);
            let y = self.decode_from(gz.clone().slice([rows, 0..4 * h]), state, fed, 1, None).reshape([s, r]);
            recent.pop_front();
            recent.push_back(feedback(y.clone()));
            outs.push(y);
        }
        Tensor::stack(outs, 0)
    }
}

/// Samples generated together: one decoder step serves all of them (shorter ones are padded
/// with their last frame and cut afterwards).
const GROUP: usize = 32;

impl Generator {
    /// Closed-loop generation in operation (SPEC §5) of whole samples: the one generation loop
    /// behind `generate::generate` (evaluation, the workbench's samples) and the training
    /// rollouts ([`super::batch::WindowSet::rollouts`]). For each series, its first robot pose
    /// (the seed) followed by one raw decoder output per later frame, each decoded from the
    /// last m user poses and the previous output as [`RobotEncoding::feed_back`] feeds it
    /// back. One flat [len · R] vector per series, in their order; up to 32 series share each
    /// decoder step (similar lengths together, so little is padded). A sampling decoder reads
    /// `noise[i]` (d values) all through series i; a deterministic one ignores `noise`.
    pub fn generate_series(&self, config: &ModelConfig, series: &[&Series], noise: &[Vec<f32>], device: &Device) -> Vec<Vec<f32>> {
        let (m, r, u) = (config.windows.m, config.robot_dim, config.user_dim);
        let encoding = config.variant.robot_encoding();
        let mut order: Vec<usize> = (0..series.len()).collect();
        order.sort_by_key(|&i| (series[i].len, i));
        let mut out = vec![Vec::new(); series.len()];
        for group in order.chunks(GROUP) {
            let s = group.len();
            let steps = group.iter().map(|&i| series[i].len).max().unwrap_or(0).saturating_sub(1);
            let seeds: Vec<f32> = group.iter().flat_map(|&i| series[i].robot_at(0).to_vec()).collect();
            let raw: Vec<f32> = if steps == 0 {
                Vec::new()
            } else {
                let mut users = Vec::with_capacity(steps * s * m * u);
                for t in 0..steps {
                    for &i in group {
                        series[i].push_user_window(t, m, &mut users);
                    }
                }
                let users = Tensor::<3>::from_data(TensorData::new(users, [steps * s, m, u]), device);
                let seed = Tensor::<2>::from_data(TensorData::new(seeds.clone(), [s, r]), device);
                let d = self.noise_dim();
                let noise = (d > 0).then(|| {
                    let values: Vec<f32> = group.iter().flat_map(|&i| latent_or_zero(noise.get(i), d)).collect();
                    Tensor::<2>::from_data(TensorData::new(values, [s, d]), device)
                });
                let feedback = |y: Tensor<2>| match encoding {
                    RobotEncoding::Angles => y.clamp(-1.0, 1.0),
                    RobotEncoding::Vectors => y,
                };
                self.closed_loop(users, seed, noise.as_ref(), config.seed_depth(), feedback).into_data().iter::<f32>().collect()
            };
            for (k, &i) in group.iter().enumerate() {
                let len = series[i].len;
                let mut poses = Vec::with_capacity(len * r);
                poses.extend_from_slice(&seeds[k * r..(k + 1) * r]);
                for t in 0..len.saturating_sub(1) {
                    poses.extend_from_slice(&raw[(t * s + k) * r..(t * s + k + 1) * r]);
                }
                out[i] = poses;
            }
        }
        out
    }
}

/// Series i's latent noise of `d` values: as given, or zeros (the latent's mean) where none or
/// a vector of another size was given.
fn latent_or_zero(noise: Option<&Vec<f32>>, d: usize) -> Vec<f32> {
    match noise {
        Some(v) if v.len() == d => v.clone(),
        _ => vec![0.0; d],
    }
}

impl Discriminator {
    pub fn new(config: &ModelConfig, device: &Device) -> Discriminator {
        Discriminator {
            lstm: FusedLstmConfig { d_input: config.discriminator_input(), d_hidden: config.discriminator_hidden }.init(device),
            fc: LinearConfig::new(config.discriminator_hidden, 1).init(device),
        }
    }

    /// The logit that a window of robot poses [B, n, R] is real (a D built to read velocities,
    /// [`ModelConfig::discriminator_velocities`], computes them here from the window).
    pub fn forward(&self, poses: Tensor<3>) -> Tensor<2> {
        let [_, _, r] = poses.dims();
        let reads_velocities = self.lstm.input.weight.dims()[0] == 2 * r;
        let input = if reads_velocities { with_velocities(poses) } else { poses };
        self.fc.forward(self.lstm.last_hidden(input))
    }
}

/// A window of poses [B, n, R] with each pose's velocity per second (10 Hz) beside it:
/// [B, n, 2R]; the first step's velocity is 0 (no pose before the window in it).
pub fn with_velocities(poses: Tensor<3>) -> Tensor<3> {
    let [b, n, r] = poses.dims();
    let before = Tensor::cat(vec![poses.clone().slice([0..b, 0..1, 0..r]), poses.clone().slice([0..b, 0..n - 1, 0..r])], 1);
    let velocities = (poses.clone() - before).mul_scalar(10.0);
    Tensor::cat(vec![poses, velocities], 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Variant;

    fn cpu() -> Device {
        Device::flex()
    }

    #[test]
    fn parameter_counts_match_the_papers_sizes() {
        let dev = cpu();
        let c = ModelConfig::paper(Variant::Full);
        let g = Generator::new(&c, &dev);
        let d = Discriminator::new(&c, &dev);
        // Encoder: LSTM 25→256 (25·1024 + 1024 + 256·1024) + Linear 256→128.
        assert_eq!(g.encoder.num_params(), 25 * 1024 + 1024 + 256 * 1024 + 256 * 128 + 128);
        assert_eq!(g.encoder.num_params(), 321_664);
        // Decoder: init 128→1024, LSTM [10 + 128]→512, out 512→10.
        assert_eq!(g.decoder.num_params(), 128 * 1024 + 1024 + (10 + 128) * 2048 + 2048 + 512 * 2048 + 512 * 10 + 10);
        assert_eq!(g.decoder.num_params(), 1_470_474);
        assert_eq!(g.num_params(), 1_792_138);
        assert_eq!(d.num_params(), 10 * 2048 + 2048 + 512 * 2048 + 512 + 1);
        assert_eq!(d.num_params(), 1_071_617);
    }

    /// The batched loop is the single step repeated, with the seed's motion too: a decoder
    /// that reads it is fed the last k + 1 poses (the first pose repeated at the start); a
    /// sampling decoder reads each sequence's latent at every step.
    #[test]
    fn closed_loop_steps_match_single_steps() {
        let dev = cpu();
        for (k, d) in [(0, 0), (3, 0), (0, 6)] {
            let c = ModelConfig::paper(Variant::Full).with_seed_motion(k).with_noise(d);
            let g = Generator::new(&c, &dev);
            let (steps, s) = (6, 2);
            let users = Tensor::<3>::random([steps * s, c.windows.m, c.user_dim], burn::tensor::Distribution::Uniform(-1.0, 1.0), &dev);
            let seed = Tensor::<2>::random([s, c.robot_dim], burn::tensor::Distribution::Uniform(-1.0, 1.0), &dev);
            let noise = (d > 0).then(|| Tensor::<2>::random([s, d], burn::tensor::Distribution::Normal(0.0, 1.0), &dev));
            let all = g.closed_loop(users.clone(), seed.clone(), noise.as_ref(), c.seed_depth(), |y| y.clamp(-1.0, 1.0));
            assert_eq!(all.dims(), [steps, s, c.robot_dim]);
            let mut recent: Vec<Tensor<2>> = vec![seed; c.seed_depth()];
            for t in 0..steps {
                let window = users.clone().narrow(0, t * s, s);
                let y = g.step(window, Tensor::stack(recent.clone(), 1), noise.as_ref());
                let from_loop = all.clone().narrow(0, t, 1).reshape([s, c.robot_dim]);
                let diff = (y.clone() - from_loop).abs().max().into_scalar::<f32>();
                assert!(diff < 1e-5, "k {k}, noise {d}, step {t}: {diff}");
                recent.remove(0);
                recent.push(y.clamp(-1.0, 1.0));
            }
        }
    }

    /// A decoder that reads its seed's motion sees the velocity (r − r_k)·10/k: the same last
    /// pose after other poses gives another output, and a still seed is the pose repeated.
    #[test]
    fn the_seed_motion_reaches_the_decoder() {
        let dev = cpu();
        let c = ModelConfig::paper(Variant::Full).with_seed_motion(2);
        assert_eq!(c.decoder_pose_input(), 20);
        let g = Generator::new(&c, &dev);
        assert_eq!(g.decoder.lstm.input.weight.dims(), [20, 4 * c.decoder_hidden]);
        assert_eq!(g.decoder.num_params(), ModelConfig::paper(Variant::Full).robot_dim * 4 * c.decoder_hidden + 1_470_474);
        let u = burn::tensor::Distribution::Uniform(-1.0, 1.0);
        let users = Tensor::<3>::random([1, c.windows.m, c.user_dim], u, &dev);
        let last = Tensor::<2>::random([1, c.robot_dim], u, &dev);
        let before = Tensor::<2>::random([1, c.robot_dim], u, &dev);
        let still = g.step(users.clone(), Tensor::stack(vec![last.clone(); 3], 1), None);
        let moving = g.step(users.clone(), Tensor::stack(vec![before.clone(), before.clone(), last.clone()], 1), None);
        let diff = (still.clone() - moving.clone()).abs().max().into_scalar::<f32>();
        assert!(diff > 1e-4, "the velocity changes the output ({diff})");
        // Only the oldest and the newest pose enter: another middle one changes nothing.
        let middle = Tensor::<2>::random([1, c.robot_dim], u, &dev);
        let other = g.step(users, Tensor::stack(vec![before, middle, last], 1), None);
        assert!((other - moving).abs().max().into_scalar::<f32>() < 1e-6);
        assert!(ModelConfig::paper(Variant::Full).with_seed_motion(5).validate().is_err(), "k must stay within one window (n = 5)");
        // A paper generator widened to read the motion generates what it did, whatever the motion
        // (on the autodiff device, where training widens it).
        let dev = dev.autodiff();
        let paper = Generator::new(&ModelConfig::paper(Variant::Full), &dev);
        let users = Tensor::<3>::random([2, c.windows.m, c.user_dim], u, &dev);
        let recent = Tensor::<3>::random([2, 3, c.robot_dim], u, &dev);
        let newest = recent.clone().slice([0..2, 2..3]);
        let want = paper.step(users.clone(), newest, None);
        let widened = paper.reading_seed_motion();
        assert_eq!(widened.decoder.lstm.input.weight.dims(), [20, 4 * c.decoder_hidden]);
        assert!((widened.step(users.clone(), recent.clone(), None) - want.clone()).abs().max().into_scalar::<f32>() < 1e-6);
        let twice = widened.reading_seed_motion();
        assert!((twice.step(users, recent, None) - want).abs().max().into_scalar::<f32>() < 1e-6, "widening is done once");
        assert!(ModelConfig::paper(Variant::Full).with_seed_motion(4).validate().is_ok());
    }

    /// A sampling generator: another latent, another behaviour; the same latent, the same one;
    /// made from a deterministic generator at a small scale, nearly what that one generated.
    #[test]
    fn the_latent_draws_the_behaviour() {
        let dev = cpu();
        let c = ModelConfig::paper(Variant::Full).with_noise(8);
        let g = Generator::new(&c, &dev);
        assert_eq!(g.noise_dim(), 8);
        let u = burn::tensor::Distribution::Uniform(-1.0, 1.0);
        let users = Tensor::<3>::random([1, c.windows.m, c.user_dim], u, &dev);
        let recent = Tensor::<3>::random([1, 1, c.robot_dim], u, &dev);
        let e1 = Tensor::<2>::random([1, 8], burn::tensor::Distribution::Normal(0.0, 1.0), &dev);
        let e2 = Tensor::<2>::random([1, 8], burn::tensor::Distribution::Normal(0.0, 1.0), &dev);
        let y = |g: &Generator, e: Option<&Tensor<2>>| g.step(users.clone(), recent.clone(), e);
        let gap = |a: Tensor<2>, b: Tensor<2>| (a - b).abs().max().into_scalar::<f32>();
        assert_eq!(gap(y(&g, Some(&e1)), y(&g, Some(&e1))), 0.0);
        assert!(gap(y(&g, Some(&e1)), y(&g, Some(&e2))) > 1e-3, "another latent, another pose");
        let paper = Generator::new(&ModelConfig::paper(Variant::Full), &dev);
        assert_eq!(paper.noise_dim(), 0);
        let want = y(&paper, None);
        assert_eq!(gap(y(&paper, Some(&e1)), want.clone()), 0.0, "a deterministic decoder ignores a latent");
        let small = paper.clone().sampling(8, 0.01);
        let large = paper.sampling(8, 1.0);
        let (near, far) = (gap(y(&small, Some(&e1)), want.clone()), gap(y(&large, Some(&e1)), want.clone()));
        assert!(near > 0.0 && near < 0.1 * far, "scale 0.01: {near}, scale 1: {far}");
        assert_eq!(gap(y(&small, None), want), 0.0, "without a latent it is the deterministic generator");
    }

    #[test]
    fn shapes_follow_the_variant() {
        let dev = cpu();
        for (v, k) in Variant::ALL.into_iter().map(|v| (v, 0)).chain([(Variant::Full, 4)]) {
            let c = ModelConfig::paper(v).with_seed_motion(k);
            let g = Generator::new(&c, &dev);
            let b = 3;
            let users = Tensor::<3>::zeros([b, c.rollout_user_frames(), c.user_dim], &dev);
            let seed = Tensor::<3>::zeros([b, c.seed_depth(), c.robot_dim], &dev);
            let target = Tensor::<3>::zeros([b, c.windows.n, c.robot_dim], &dev);
            let (first, last) = g.rollout(&c, users, seed.clone(), &target, &[true, false, true, false], None);
            assert_eq!(first.dims(), [b, 5, c.robot_dim], "{v}");
            assert_eq!(last.dims(), [b, 5, c.robot_dim], "{v}");
            let d = Discriminator::new(&c, &dev);
            assert_eq!(d.forward(last).dims(), [b, 1]);
            let step =
                g.step(Tensor::zeros([1, c.windows.m, c.user_dim], &dev), Tensor::zeros([1, c.seed_depth(), c.robot_dim], &dev), None);
            assert_eq!(step.dims(), [1, c.robot_dim]);
        }
    }
}
