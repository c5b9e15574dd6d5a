//! The behaviour classifier: an LSTM over a whole behaviour's ten Pepper angles at 10 Hz
//! (scaled to [−1, 1], any length), its last state with each angle's mean, minimum and
//! maximum → Linear → ReLU (the 32 features FID and diversity are measured in) → Linear → one
//! logit per class. Trained with Adam on the
//! ground-truth behaviours of a dataset's training split; saved as one file with its classes.

use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams};
use burn::store::ModuleRecord;
use burn::tensor::activation::{log_softmax, relu, softmax};
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::class_of;
use crate::data::scenario::ScenarioId;
use crate::model::lstm::{FusedLstm, FusedLstmConfig};
use crate::rng::Rng;
use crate::robot::{ANGLES, PepperAngles};

const MAGIC: &[u8] = b"BEHAVE-CLASSIFIER 1\n";
/// Hidden units of the LSTM and the feature size.
pub const HIDDEN: usize = 64;
pub const FEATURES: usize = 32;

#[derive(Module, Debug)]
pub struct ClassifierNet {
    pub lstm: FusedLstm,
    pub features: Linear,
    pub out: Linear,
}

impl ClassifierNet {
    fn new(classes: usize, device: &Device) -> ClassifierNet {
        ClassifierNet {
            lstm: FusedLstmConfig { d_input: ANGLES, d_hidden: HIDDEN }.init(device),
            features: LinearConfig::new(HIDDEN + 3 * ANGLES, FEATURES).init(device),
            out: LinearConfig::new(FEATURES, classes).init(device),
        }
    }

    /// (features [1, F], logits [1, C]) of one behaviour [1, T, 10]: the LSTM's last state
    /// and each angle's mean, minimum and maximum over the behaviour (a bow's deepest hip
    /// pitch, a handshake's highest arm, wherever in the behaviour they happen).
    fn forward(&self, x: Tensor<3>) -> (Tensor<2>, Tensor<2>) {
        let [b, _, a] = x.dims();
        let stats = [x.clone().mean_dim(1), x.clone().min_dim(1), x.clone().max_dim(1)].map(|t| t.reshape([b, a]));
        let [mean, min, max] = stats;
        let f = relu(self.features.forward(Tensor::cat(vec![self.lstm.last_hidden(x), mean, min, max], 1)));
        let logits = self.out.forward(f.clone());
        (f, logits)
    }
}

/// What the file says besides the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassifierHeader {
    /// The class names, in the order of the logits.
    pub classes: Vec<String>,
    /// What it was trained on (the dataset's description) and how many behaviours.
    pub trained_on: String,
    pub training_behaviours: usize,
    pub epochs: usize,
    /// Accuracy on its own training behaviours at the end.
    pub training_accuracy: f64,
}

/// A trained classifier.
#[derive(Debug)]
pub struct Classifier {
    pub header: ClassifierHeader,
    net: ClassifierNet,
    device: Device,
}

/// A classifier file that could not be read or written; each message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ClassifierError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a behave classifier file")]
    Foreign { path: PathBuf },
    #[error("{path}: {message}")]
    Corrupt { path: PathBuf, message: String },
}

/// Training settings.
#[derive(Clone, Copy, Debug)]
pub struct ClassifierTraining {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl Default for ClassifierTraining {
    fn default() -> Self {
        ClassifierTraining { epochs: 120, batch: 8, lr: 3e-3, seed: 1 }
    }
}

/// A training copy of a behaviour: up to a tenth cut from each end, played 0.8–1.25× as fast
/// (linear interpolation) and with noise of 0.02 rad on every angle, so that the classifier
/// learns the behaviour, not one recording's timing (without it: 100 % on the training
/// behaviours, 12–13 of the 14 test ones of the embedded set).
fn augment(angles: &[PepperAngles], rng: &mut Rng) -> Vec<PepperAngles> {
    let n = angles.len();
    if n < 4 {
        return angles.to_vec();
    }
    let start = rng.below(n / 10 + 1);
    let end = n - rng.below(n / 10 + 1);
    let speed = rng.uniform(0.8, 1.25);
    let len = (((end - start) as f64) / speed).round().max(2.0) as usize;
    (0..len)
        .map(|k| {
            let x = start as f64 + k as f64 * (end - 1 - start) as f64 / (len - 1) as f64;
            let (i, w) = (x.floor() as usize, x.fract());
            let (a, b) = (angles[i.min(n - 1)], angles[(i + 1).min(n - 1)]);
            let mut out = PepperAngles::default();
            for j in crate::robot::PepperJoint::ALL {
                out.set(j, a.get(j) * (1.0 - w) + b.get(j) * w + 0.02 * rng.normal());
            }
            out
        })
        .collect()
}

fn behaviour_tensor(angles: &[PepperAngles], device: &Device) -> Tensor<3> {
    let values: Vec<f32> = angles.iter().flat_map(|a| a.clamped().scaled()).collect();
    Tensor::from_data(TensorData::new(values, [1, angles.len().max(1), ANGLES]), device)
}

impl Classifier {
    /// Trains on `behaviours` (angles at 10 Hz, with their scenarios): one class per distinct
    /// [`class_of`] of the scenarios, in sorted order. `progress(epoch, loss, accuracy)`.
    pub fn train(
        behaviours: &[(&[PepperAngles], ScenarioId)],
        trained_on: &str,
        settings: ClassifierTraining,
        device: &Device,
        mut progress: impl FnMut(usize, f64, f64),
    ) -> Classifier {
        let mut classes: Vec<String> = behaviours.iter().map(|(_, s)| class_of(*s)).collect();
        classes.sort();
        classes.dedup();
        let ad = device.clone().autodiff();
        ad.seed(settings.seed);
        let mut net = ClassifierNet::new(classes.len().max(1), &ad);
        let mut opt = AdamConfig::new().init();
        let labels: Vec<usize> = behaviours.iter().map(|(_, s)| classes.iter().position(|c| *c == class_of(*s)).unwrap_or(0)).collect();
        let mut rng = Rng::new(settings.seed);
        let mut accuracy = 0.0;
        for epoch in 0..settings.epochs {
            let mut order: Vec<usize> = (0..behaviours.len()).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, rng.below(i + 1));
            }
            let (mut loss_sum, mut hits) = (0.0, 0usize);
            for batch in order.chunks(settings.batch.max(1)) {
                let logits: Vec<Tensor<2>> =
                    batch.iter().map(|&i| net.forward(behaviour_tensor(&augment(behaviours[i].0, &mut rng), &ad)).1).collect();
                let logits = Tensor::cat(logits, 0);
                let c = classes.len().max(1);
                let onehot: Vec<f32> = batch
                    .iter()
                    .flat_map(|&i| {
                        let label = labels[i];
                        (0..c).map(move |k| if k == label { 1.0 } else { 0.0 })
                    })
                    .collect();
                let onehot = Tensor::<2>::from_data(TensorData::new(onehot, [batch.len(), c]), &ad);
                let predicted: Vec<usize> = argmax_rows(&logits.clone().inner());
                hits += batch.iter().zip(&predicted).filter(|(i, p)| labels[**i] == **p).count();
                let loss = (log_softmax(logits, 1) * onehot).sum().neg().div_scalar(batch.len() as f32);
                loss_sum += loss.clone().into_scalar::<f32>() as f64 * batch.len() as f64;
                let grads = GradientsParams::from_grads(loss.backward(), &net);
                // A half cosine from lr down to lr / 100 over the run.
                let position = epoch as f64 / settings.epochs.max(1) as f64;
                let lr = settings.lr * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * position).cos()));
                net = opt.step(lr, net, grads);
            }
            accuracy = hits as f64 / behaviours.len().max(1) as f64;
            progress(epoch + 1, loss_sum / behaviours.len().max(1) as f64, accuracy);
        }
        let header = ClassifierHeader {
            classes,
            trained_on: trained_on.into(),
            training_behaviours: behaviours.len(),
            epochs: settings.epochs,
            training_accuracy: accuracy,
        };
        Classifier { header, net: net.valid(), device: device.clone() }
    }

    /// The recognised class (its index in [`ClassifierHeader::classes`]), its probability and
    /// the features of one behaviour.
    pub fn recognise(&self, angles: &[PepperAngles]) -> (usize, f64, Vec<f64>) {
        let (f, logits) = self.net.forward(behaviour_tensor(angles, &self.device));
        let p: Vec<f32> = softmax(logits, 1).into_data().iter::<f32>().collect();
        let (best, conf) = p.iter().enumerate().fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        (best, conf as f64, f.into_data().iter::<f32>().map(f64::from).collect())
    }

    /// [`Classifier::recognise`] as a [`super::Recognised`] of a behaviour of `scenario`.
    pub fn recognised(&self, angles: &[PepperAngles], scenario: ScenarioId) -> super::Recognised {
        let (class, confidence, features) = self.recognise(angles);
        super::Recognised {
            scenario,
            truth: class_of(scenario),
            class: self.header.classes.get(class).cloned().unwrap_or_default(),
            confidence,
            features,
        }
    }

    /// Writes the classifier atomically: magic, header length, header JSON, weights.
    pub fn save(&self, path: &Path) -> Result<(), ClassifierError> {
        let io = |source| ClassifierError::Io { path: path.into(), source };
        let weights = self
            .net
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| ClassifierError::Corrupt { path: path.into(), message: e.to_string() })?;
        let json = serde_json::to_vec(&self.header).map_err(|e| ClassifierError::Corrupt { path: path.into(), message: e.to_string() })?;
        crate::fsutil::write_atomically(path, |w| {
            w.write_all(MAGIC)?;
            w.write_all(&(json.len() as u32).to_le_bytes())?;
            w.write_all(&json)?;
            w.write_all(&weights)
        })
        .map_err(io)
    }

    pub fn load(path: &Path, device: &Device) -> Result<Classifier, ClassifierError> {
        let bytes = std::fs::read(path).map_err(|source| ClassifierError::Io { path: path.into(), source })?;
        Classifier::from_bytes(path, &bytes, device)
    }

    /// `path` names the bytes in errors.
    pub fn from_bytes(path: &Path, bytes: &[u8], device: &Device) -> Result<Classifier, ClassifierError> {
        let corrupt = |message: String| ClassifierError::Corrupt { path: path.into(), message };
        let rest = bytes.strip_prefix(MAGIC).ok_or_else(|| ClassifierError::Foreign { path: path.into() })?;
        let len = rest
            .get(..4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| corrupt("truncated header".into()))?;
        let json = rest.get(4..4 + len).ok_or_else(|| corrupt("truncated header".into()))?;
        let header: ClassifierHeader = serde_json::from_slice(json).map_err(|e| corrupt(format!("unreadable header: {e}")))?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(rest[4 + len..].to_vec()))
            .map_err(|e| corrupt(format!("unreadable weights: {e}")))?;
        let net = ClassifierNet::new(header.classes.len().max(1), device)
            .try_load_record(record)
            .map_err(|e| corrupt(format!("weights do not fit: {e}")))?;
        Ok(Classifier { header, net, device: device.clone() })
    }

    /// The classifier bundled for the embedded synthetic set (inside the binary).
    pub fn bundled(device: &Device) -> Result<Classifier, ClassifierError> {
        Classifier::from_bytes(Path::new("(bundled classifier)"), BUNDLED, device)
    }
}

/// Trained by `behave classifier train` on the embedded set (docs/metrics.md).
const BUNDLED: &[u8] = include_bytes!("../../assets/classifier.bin");

fn argmax_rows(t: &Tensor<2>) -> Vec<usize> {
    let [_, c] = t.dims();
    let v: Vec<f32> = t.clone().into_data().iter::<f32>().collect();
    v.chunks(c.max(1)).map(|row| row.iter().enumerate().fold((0, f32::MIN), |b, (i, &x)| if x > b.1 { (i, x) } else { b }).0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PepperJoint;

    /// A bow (hip pitch down and back) and a raise of the right arm (shoulder pitch up), with
    /// random timing and amplitude.
    fn constructed(rng: &mut Rng, bow: bool) -> Vec<PepperAngles> {
        let len = 30 + rng.below(30);
        let amp = rng.uniform(0.6, 1.0);
        let start = rng.below(10);
        (0..len)
            .map(|t| {
                let mut a = PepperAngles::default();
                let phase = ((t.saturating_sub(start)) as f64 / (len - start) as f64 * std::f64::consts::PI).sin().max(0.0);
                if bow {
                    a.set(PepperJoint::HipPitch, -0.45 * amp * phase);
                } else {
                    a.set(PepperJoint::RShoulderPitch, 1.4 - 1.8 * amp * phase);
                }
                a
            })
            .collect()
    }

    #[test]
    fn the_classifier_learns_to_tell_a_bow_from_a_raised_arm() {
        let dev = Device::flex();
        let mut rng = Rng::new(5);
        let train: Vec<(Vec<PepperAngles>, ScenarioId)> =
            (0..24).map(|i| (constructed(&mut rng, i % 2 == 0), ScenarioId(if i % 2 == 0 { 1 } else { 5 }))).collect();
        let refs: Vec<(&[PepperAngles], ScenarioId)> = train.iter().map(|(a, s)| (a.as_slice(), *s)).collect();
        let c = Classifier::train(&refs, "constructed", ClassifierTraining { epochs: 25, ..Default::default() }, &dev, |_, _, _| {});
        assert_eq!(c.header.classes, vec!["bow".to_string(), "handshake".to_string()]);
        let held_out: Vec<(Vec<PepperAngles>, bool)> = (0..20).map(|i| (constructed(&mut rng, i % 2 == 0), i % 2 == 0)).collect();
        let right = held_out.iter().filter(|(a, bow)| (c.recognised(a, ScenarioId(1)).class == "bow") == *bow).count();
        assert!(right >= 19, "{right} of 20 held-out constructed behaviours recognised");
        // Saved and loaded, it says the same.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.bin");
        c.save(&path).unwrap();
        let back = Classifier::load(&path, &dev).unwrap();
        assert_eq!(back.header, c.header);
        for (a, _) in &held_out[..4] {
            let (x, y) = (c.recognise(a), back.recognise(a));
            assert_eq!(x.0, y.0);
            assert!((x.1 - y.1).abs() < 1e-6);
        }
        assert!(matches!(Classifier::from_bytes(&path, b"nonsense", &dev), Err(ClassifierError::Foreign { .. })));
    }
}
