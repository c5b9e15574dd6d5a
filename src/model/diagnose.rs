//! Can a discriminator tell the generator's windows from the recordings at all? The generator
//! frozen, a fresh discriminator is trained alone on the recorded future windows R̄_{t+l}
//! (label 1) against the ones the generator's training rollouts reach (label 0), and its
//! accuracy is measured on the validation side's windows, which it never trained on. In GAN
//! training D sits at chance (docs/results.md); this separates "D cannot see the difference"
//! from "D is not given the chance to learn it", and measures what the usual remedies add to
//! what D can see: the poses' velocities as inputs, the user's poses beside the robot's (a
//! conditional D), instance noise on both windows, and D's own learning rate.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::ModelConfig;
use super::batch::{Batch, WindowSet};
use super::lstm::{FusedLstm, FusedLstmConfig};
use super::network::Generator;
use super::training::TrainConfig;
use crate::rng::Rng;

/// What D reads and how it is trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseConfig {
    /// Passes of `batches` batches each.
    pub epochs: usize,
    /// Batches per epoch (0: every training window once).
    pub batches: usize,
    pub batch_size: usize,
    /// D's Adam learning rate.
    pub lr: f64,
    /// D also reads each step's velocity ((r_t − r_{t−1}) · 10 Hz).
    pub velocities: bool,
    /// D also reads the user's last n poses beside the robot's (a conditional D).
    pub user: bool,
    /// Standard deviation of Gaussian noise added to both windows D sees in training (the
    /// instance noise of Sønderby et al. 2017), in the scaled angles' units.
    pub instance_noise: f64,
    pub seed: u64,
}

impl Default for DiagnoseConfig {
    fn default() -> Self {
        DiagnoseConfig { epochs: 4, batches: 60, batch_size: 100, lr: 2e-4, velocities: false, user: false, instance_noise: 0.0, seed: 1 }
    }
}

/// One epoch of the diagnosis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseEpoch {
    pub epoch: usize,
    /// L_D (BCE, both halves) over the epoch's batches.
    pub loss: f64,
    /// Share of the epoch's training windows (real and generated) D classified right.
    pub train_accuracy: f64,
    /// The same on every validation window, after the epoch (0.5: chance).
    pub validation_accuracy: f64,
}

/// The diagnosis's discriminator: an LSTM over the window's features (as the paper's D, with
/// its hidden size) and a logit.
#[derive(Module, Debug)]
struct Probe {
    lstm: FusedLstm,
    fc: Linear,
}

/// D's input for a batch's robot windows [B, n, R] (and users [B, m + l, U]): the poses, then
/// their velocities and the user's last n poses where asked.
fn features(c: &DiagnoseConfig, robot: Tensor<3>, users: &Tensor<3>) -> Tensor<3> {
    let [b, n, _] = robot.dims();
    let mut parts = vec![if c.velocities { super::network::with_velocities(robot) } else { robot }];
    if c.user {
        let [_, frames, u] = users.dims();
        parts.push(users.clone().slice([0..b, frames - n..frames, 0..u]));
    }
    Tensor::cat(parts, 2)
}

/// Generated future windows of a batch from the frozen generator (one latent per rollout for a
/// generator that samples), on the plain device.
fn generated(g: &Generator, model: &ModelConfig, b: &Batch, rng: &mut Rng, device: &Device) -> Tensor<3> {
    let noise = super::latent::tensor(model.noise_dim, b.len(), rng, device);
    g.rollout(model, b.users.clone(), b.seed.clone(), &b.target, &[], noise.as_ref()).1
}

fn to(t: Tensor<3>, device: &Device) -> Tensor<3> {
    Tensor::from_data(t.into_data(), device)
}

/// How many of the logits [2B, 1] (real first) are right.
fn right(logits: Tensor<2>, b: usize) -> usize {
    let v: Vec<f32> = logits.into_data().iter::<f32>().collect();
    v.iter().enumerate().filter(|&(i, &x)| if i < b { x > 0.0 } else { x < 0.0 }).count()
}

/// Trains a fresh D against the frozen `g` on `train` and measures it on `validation` after
/// every epoch; `progress` hears each epoch.
pub fn diagnose(
    g: &Generator,
    model: &ModelConfig,
    train: &WindowSet,
    validation: &WindowSet,
    c: &DiagnoseConfig,
    device: &Device,
    mut progress: impl FnMut(&DiagnoseEpoch),
) -> Vec<DiagnoseEpoch> {
    let ad = device.clone().autodiff();
    ad.seed(c.seed);
    let width = model.robot_dim * if c.velocities { 2 } else { 1 } + if c.user { model.user_dim } else { 0 };
    let mut d = Probe {
        lstm: FusedLstmConfig { d_input: width, d_hidden: model.discriminator_hidden }.init(&ad),
        fc: LinearConfig::new(model.discriminator_hidden, 1).init(&ad),
    };
    let mut opt = TrainConfig::quick().adam();
    let mut rng = Rng::derive(c.seed, &[0xD1A6]);
    let logits = |d: &Probe, real: Tensor<3>, fake: Tensor<3>, users: &Tensor<3>| {
        let x = Tensor::cat(vec![features(c, real, users), features(c, fake, users)], 0);
        d.fc.forward(d.lstm.last_hidden(x))
    };
    let mut out = Vec::with_capacity(c.epochs);
    for epoch in 1..=c.epochs {
        let mut order: Vec<usize> = (0..train.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let mut chunks: Vec<&[usize]> = order.chunks(c.batch_size.max(1)).collect();
        if c.batches > 0 {
            chunks.truncate(c.batches);
        }
        let (mut loss_sum, mut hits, mut seen) = (0.0, 0usize, 0usize);
        for idx in &chunks {
            let b = train.batch(idx, device);
            let fake = generated(g, model, &b, &mut rng, device);
            let rows = idx.len();
            let noisy = |t: Tensor<3>, rng: &mut Rng| {
                if c.instance_noise <= 0.0 {
                    return t;
                }
                let dims = t.dims();
                let v: Vec<f32> = (0..dims.iter().product::<usize>()).map(|_| (rng.normal() * c.instance_noise) as f32).collect();
                t + Tensor::from_data(TensorData::new(v, dims), &ad)
            };
            let real = noisy(to(b.future.clone(), &ad), &mut rng);
            let fake = noisy(to(fake, &ad), &mut rng);
            let users = to(b.users.clone(), &ad);
            let z = logits(&d, real, fake, &users);
            hits += right(z.clone().detach(), rows);
            seen += 2 * rows;
            let loss = super::training::bce_with_logits(z.clone().slice([0..rows, 0..1]), true)
                + super::training::bce_with_logits(z.slice([rows..2 * rows, 0..1]), false);
            loss_sum += loss.clone().into_scalar::<f32>() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &d);
            let (grads, _) = super::training::clip_global_norm(&d, grads, 1.0);
            d = opt.step(c.lr, d, grads);
        }
        // Every validation window, real and generated, without noise.
        let valid = d.valid();
        let (mut v_hits, mut v_seen) = (0usize, 0usize);
        let all: Vec<usize> = (0..validation.len()).collect();
        for idx in all.chunks(400) {
            let b = validation.batch(idx, device);
            let fake = generated(g, model, &b, &mut rng, device);
            let z = logits(&valid, b.future.clone(), fake, &b.users);
            v_hits += right(z, idx.len());
            v_seen += 2 * idx.len();
        }
        let e = DiagnoseEpoch {
            epoch,
            loss: loss_sum / chunks.len().max(1) as f64,
            train_accuracy: hits as f64 / seen.max(1) as f64,
            validation_accuracy: v_hits as f64 / v_seen.max(1) as f64,
        };
        progress(&e);
        out.push(e);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;
    use crate::data::extraction::Features;
    use crate::data::scenario::ScenarioId;
    use crate::data::synthetic::SynthConfig;
    use crate::model::Variant;

    /// An untrained generator's windows are easy to tell from the recordings: the probe
    /// learns that in a few batches, on windows it never trained on, with every input variant.
    #[test]
    fn the_probe_tells_an_untrained_generator_from_the_recordings() {
        let dev = Device::flex();
        let data = Dataset::synthetic(&SynthConfig::new(5, 4, vec![ScenarioId(1), ScenarioId(5)])).unwrap();
        let model = ModelConfig::paper(Variant::Full);
        let f: Vec<&Features> = data.samples.iter().map(|s| &s.features).collect();
        let (train, validation) = (WindowSet::new(f[..6].iter().copied(), &model), WindowSet::new(f[6..].iter().copied(), &model));
        let g = Generator::new(&model, &dev);
        for (velocities, user, instance_noise) in [(false, false, 0.0), (true, true, 0.05)] {
            let c =
                DiagnoseConfig { epochs: 2, batches: 12, batch_size: 32, velocities, user, instance_noise, ..DiagnoseConfig::default() };
            let mut heard = 0;
            let epochs = diagnose(&g, &model, &train, &validation, &c, &dev, |_| heard += 1);
            assert_eq!((epochs.len(), heard), (2, 2));
            let last = epochs.last().unwrap();
            assert!(last.loss.is_finite() && (0.0..=1.0).contains(&last.train_accuracy));
            assert!(last.validation_accuracy > 0.8, "{c:?}: {last:?}");
        }
    }
}
