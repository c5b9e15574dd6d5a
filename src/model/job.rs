//! A training run from start to end: its inputs from a dataset (the windows of both split
//! sides, the data summary the checkpoint carries, the paper's model-selection measure), how it
//! starts or resumes (falling back to the previous checkpoint when the last is damaged), and
//! `run.json`. `behave train` and `behave sweep` run it; the workbench's training panel uses its
//! inputs.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use crate::data::Dataset;
use crate::data::extraction::Features;
use crate::data::windows::{RobotEncoding, SplitSide};
use crate::model::batch::WindowSet;
use crate::model::checkpoint::{self, DataSummary};
use crate::model::network::Generator;
use crate::model::training::{self, LAST_CHECKPOINT, PREVIOUS_CHECKPOINT, Progress, Run, SelectionScore, TrainConfig, Trainer};
use crate::model::training::{FineTune, InvalidSetting, TrainError};
use crate::model::{Backend, InvalidModel, ModelConfig, NoDevice};

/// Why a training run could not start or stopped with an error (one line each).
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("model: {0}")]
    Model(#[from] InvalidModel),
    #[error(transparent)]
    Device(#[from] NoDevice),
    #[error("training setting {0}")]
    Setting(#[from] InvalidSetting),
    /// The settings of a resumed run could not be made (the caller's own error, as one line).
    #[error("{0}")]
    Configure(ConfigureError),
    #[error("{}: a run is already here (pass --resume to continue it, or choose another --out)", path.display())]
    AlreadyRun { path: PathBuf },
    #[error("{first}; and the previous checkpoint: {previous}")]
    NoCheckpointToResume { first: String, previous: String },
    #[error("{}: cannot create folder: {source}", path.display())]
    Folder { path: PathBuf, source: std::io::Error },
    #[error("{}: cannot write run.json: {source}", path.display())]
    RunInfo { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(
        "{store}: none of its {ranges} chosen annotated ranges is in a training sample of {dataset} (annotations of the validation side, or of another dataset?)"
    )]
    NoAnnotatedWindows { store: String, ranges: usize, dataset: String },
}

/// Turns a resumed checkpoint's settings into the run's (e.g. with more epochs); its error is
/// shown as it is.
pub type Configure = Box<dyn Fn(TrainConfig) -> Result<TrainConfig, ConfigureError>>;
/// Why the caller could not make a resumed run's settings (its own error, whatever its type).
pub type ConfigureError = Box<dyn std::error::Error + Send + Sync>;

pub struct TrainingData<'a> {
    pub train: WindowSet,
    /// The held-out windows training validates on: the validation side (the test side for a
    /// dataset too small to have one).
    pub validation: WindowSet,
    pub summary: DataSummary,
    /// The same side's samples (closed-loop S1–S3 and recognition for model selection); which
    /// side it is, `summary.selected_on` says.
    pub validation_features: Vec<&'a Features>,
}

impl<'a> TrainingData<'a> {
    /// Splits `dataset` by identity (train / validation / test) and cuts its windows for
    /// `model`. The test side is never read.
    pub fn new(dataset: &'a Dataset, model: &ModelConfig) -> TrainingData<'a> {
        let sides = dataset.splits();
        let pick = |side| dataset.samples.iter().zip(&sides).filter(move |(_, s)| **s == side).map(|(d, _)| &d.features);
        // A set of two performers a scenario has no validation side: fall back to the test side,
        // as the paper selects (and say so in the run's first line).
        let selected_on = if pick(SplitSide::Validation).next().is_some() { SplitSide::Validation } else { SplitSide::Test };
        let train = WindowSet::new(pick(SplitSide::Train), model);
        let validation = WindowSet::new(pick(selected_on), model);
        let mut scenarios: Vec<String> = dataset.samples.iter().map(|s| s.id.scenario.to_string()).collect();
        scenarios.sort();
        scenarios.dedup();
        let summary = DataSummary {
            dataset: dataset.describe(),
            scenarios,
            train_samples: train.samples(),
            train_windows: train.len(),
            validation_samples: validation.samples(),
            validation_windows: validation.len(),
            selected_on: selected_on.name().to_string(),
            train_recordings: pick(SplitSide::Train).map(|f| f.recording_key()).collect(),
        };
        TrainingData { train, validation, summary, validation_features: pick(selected_on).collect() }
    }
}

/// Model selection's measures of a generator, prepared once for a run: the validation samples,
/// the classifier that reads their behaviours, and the users of a small handshake sweep.
pub struct Selector<'a> {
    samples: &'a [&'a Features],
    model: ModelConfig,
    classifier: Option<crate::recognition::classifier::Classifier>,
    handshake: Option<(Vec<crate::data::synthetic::scenes::HandshakeTarget>, Vec<crate::handshake::SweepUser>)>,
    device: burn::tensor::Device,
}

/// The selection sweep's users: a body no dataset has (performer 999 of the embedded seed), so
/// the choice of epoch does not flatter `behave handshake-sweep`'s default (performer 1), and
/// a 4 × 4 grid (16 closed-loop generations an epoch).
pub const SELECTION_SWEEP_PERFORMER: u16 = 999;

impl<'a> Selector<'a> {
    pub fn new(data: &'a TrainingData<'a>, model: &ModelConfig, device: &burn::tensor::Device) -> Selector<'a> {
        let flex = burn::tensor::Device::flex();
        let classifier = crate::recognition::classifier::Classifier::bundled(&flex).ok();
        let handshake = data.summary.scenarios.iter().any(|s| s == "A005").then(|| {
            let targets = crate::handshake::grid(4, 4);
            crate::handshake::samples(&targets, 1, SELECTION_SWEEP_PERFORMER).ok().map(|users| (targets, users))
        });
        Selector { samples: &data.validation_features, model: *model, classifier, handshake: handshake.flatten(), device: device.clone() }
    }

    /// S1–S3, recognition and the handshake's r of `generator` (see [`SelectionScore`]).
    pub fn score(&self, generator: &Generator) -> SelectionScore {
        let scored = crate::eval::selection_summary(generator, &self.model, self.samples, &self.device);
        let s = &scored.summary;
        let recognised = self.classifier.as_ref().and_then(|c| {
            // Only the classes the classifier knows, as `eval::add_recognition` counts them.
            let verdicts: Vec<bool> = scored
                .behaviours
                .iter()
                .map(|(f, b)| (crate::recognition::class_of(f.id.scenario), f, b))
                .filter(|(class, ..)| c.header.classes.contains(class))
                .map(|(class, f, b)| c.recognised(&b.angles, f.id.scenario).class == class)
                .collect();
            (!verdicts.is_empty()).then(|| verdicts.iter().filter(|&&v| v).count() as f64 / verdicts.len() as f64)
        });
        let handshake_r = self.handshake.as_ref().map(|(targets, users)| {
            let refs: Vec<&Features> = users.iter().map(|u| &u.features).collect();
            let learned =
                crate::generate::generate(generator, &self.model, &refs, crate::generate::Draw::default(), &self.device, |_, _| {});
            let r = crate::handshake::report(targets, users, &learned);
            r.lateral.r.min(r.vertical.r)
        });
        SelectionScore { s: [s.s1, s.s2, s.s3], recognised, handshake_r }
    }
}

/// How a training run starts.
pub enum Start {
    /// A new run; refused when `out` already holds one. Optionally from another checkpoint's
    /// weights (fine-tuning).
    Fresh { config: TrainConfig, init: Option<PathBuf>, fine_tune: Option<FineTune> },
    /// Continues the run in `out`; `configure` turns the checkpoint's settings into the run's
    /// (e.g. more epochs).
    Resume { configure: Configure },
    /// Continues the run in `out` when there is one, else starts it with `config` (a sweep's
    /// run, which may have been interrupted).
    Continue { config: TrainConfig },
}

/// One training run as `behave train` and `behave sweep` run it: the data (already loaded and
/// cut to the run's scenarios), what to train, where, and how it starts.
pub struct TrainJob<'a> {
    pub dataset: &'a Dataset,
    /// The network: a variant's sizes (and whether its decoder reads the seed's motion).
    pub model: ModelConfig,
    pub backend: Backend,
    pub out: PathBuf,
    pub start: Start,
    /// The command that asked for it (recorded in `run.json`).
    pub command: Vec<String>,
    /// Keep every epoch's generator (`out/epochs/NNN.ckpt`).
    pub keep_epochs: bool,
}

/// Continues from `out/last.ckpt`, or, when that file cannot be used (damaged, cut short,
/// missing after a crash between two writes), from `out/last.prev.ckpt`, the epoch before;
/// the note says what happened.
fn resume(
    out: &Path,
    configure: &dyn Fn(TrainConfig) -> Result<TrainConfig, ConfigureError>,
    device: &burn::tensor::Device,
    model: &ModelConfig,
) -> Result<(Trainer, Option<String>), JobError> {
    let attempt = |path: &Path| -> Result<Trainer, JobError> {
        let header = checkpoint::read_header(path)?;
        let config = configure(header.train.clone()).map_err(JobError::Configure)?;
        Ok(Trainer::resume(path, config, device.clone(), model)?)
    };
    let last = out.join(LAST_CHECKPOINT);
    let prev = out.join(PREVIOUS_CHECKPOINT);
    match attempt(&last) {
        Ok(t) => Ok((t, None)),
        Err(e) if prev.exists() => {
            let first = e.to_string();
            match attempt(&prev) {
                Ok(t) => {
                    let note = format!("{first}; resuming from {} (epoch {}) instead", prev.display(), t.epoch);
                    Ok((t, Some(note)))
                }
                Err(e2) => Err(JobError::NoCheckpointToResume { first, previous: e2.to_string() }),
            }
        }
        Err(e) => Err(e),
    }
}

/// What the training loop reports, and the lines a run says to its user.
pub enum JobEvent<'a> {
    /// A line to show as it is (the run's start, a resume note).
    Note(String),
    Progress(&'a Progress),
}

/// Runs a training job to its end (or to `stop`): prepares the windows, starts or resumes the
/// trainer, writes `out/run.json`, and trains with the paper's model selection.
pub fn run(job: TrainJob<'_>, stop: &AtomicBool, mut events: impl FnMut(JobEvent<'_>)) -> Result<(), JobError> {
    let model = job.model;
    model.validate()?;
    let device = job.backend.device()?;
    let prepared = TrainingData::new(job.dataset, &model);
    let out = &job.out;
    let has_run = out.join(LAST_CHECKPOINT).exists() || out.join(PREVIOUS_CHECKPOINT).exists();
    let (mut trainer, resumed, init) = match job.start {
        Start::Resume { configure } => {
            let (t, note) = resume(out, &*configure, &device, &model)?;
            if let Some(n) = note {
                events(JobEvent::Note(format!("warning: {n}")));
            }
            (t, true, None)
        }
        Start::Continue { config } if has_run => {
            let (t, note) = resume(out, &move |_| Ok(config.clone()), &device, &model)?;
            if let Some(n) = note {
                events(JobEvent::Note(format!("warning: {n}")));
            }
            (t, true, None)
        }
        Start::Fresh { .. } if has_run => return Err(JobError::AlreadyRun { path: out.join(LAST_CHECKPOINT) }),
        Start::Fresh { config, init, fine_tune } => {
            let mut t = Trainer::new(model, config, device.clone());
            if let Some(p) = &init {
                t.init_from(p)?;
            }
            if let Some(f) = fine_tune {
                let (windows, unmatched) = prepared.train.overlapping(&f);
                if windows == 0 {
                    return Err(JobError::NoAnnotatedWindows {
                        store: f.store.clone(),
                        ranges: f.ranges.len(),
                        dataset: prepared.summary.dataset.clone(),
                    });
                }
                events(JobEvent::Note(format!(
                    "{}: {windows} training windows overlap them, each {}× as often{}",
                    f.describe(),
                    t.config.annotation_repeats,
                    if unmatched > 0 { format!("; {unmatched} ranges not in a training sample, left out") } else { String::new() }
                )));
                t.fine_tune = Some(f);
            }
            (t, false, init)
        }
        Start::Continue { config } => (Trainer::new(model, config, device.clone()), false, None),
    };
    trainer.config.validate()?;
    if trainer.config.position_weight > 0.0 && model.variant.robot_encoding() != RobotEncoding::Angles {
        return Err(InvalidSetting(format!(
            "position_weight = {}: the {} variant's robot pose is bone vectors, not angles; the position term needs angles",
            trainer.config.position_weight, model.variant
        ))
        .into());
    }
    if trainer.config.energy_weight > 0.0 && !trainer.model.samples() {
        return Err(InvalidSetting(format!(
            "energy_weight = {}: a deterministic generator's K rollouts are one behaviour K times; give it latent noise (behave train --noise-dim D)",
            trainer.config.energy_weight
        ))
        .into());
    }
    std::fs::create_dir_all(out).map_err(|source| JobError::Folder { path: out.clone(), source })?;
    let data = prepared.summary.clone();
    let run_info = serde_json::json!({
        "command": job.command,
        "backend": job.backend.name(),
        "engine": trainer.engine(),
        "model": trainer.model,
        "train": trainer.config,
        "data": data,
        "resumed_at_epoch": resumed.then_some(trainer.epoch),
        "initialised_from": init.as_ref().map(|p| p.display().to_string()),
        "fine_tuned_from": trainer.fine_tune,
    });
    crate::fsutil::write_atomically(&out.join("run.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &run_info).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .map_err(|source| JobError::RunInfo { path: out.clone(), source })?;
    // Repeated scenarios make an epoch longer than the training windows: say by how much.
    let focus = trainer.fine_tune.as_ref().map(|f| (f, trainer.config.annotation_repeats));
    let per_epoch = prepared.train.epoch_windows(&trainer.config.scenario_repeats, focus).len();
    let mut repeats = trainer.config.scenario_repeats.iter().map(|(s, n)| format!("{s} ×{n}")).collect::<Vec<_>>();
    repeats.extend(focus.map(|(_, n)| format!("annotated ×{n}")));
    events(JobEvent::Note(format!(
        "training {} on {} ({} train{} / {} {} windows), {} backend, {} epochs{}, out {}",
        model.variant,
        data.dataset,
        data.train_windows,
        if repeats.is_empty() { String::new() } else { format!(", {per_epoch} an epoch with {}", repeats.join(", ")) },
        data.validation_windows,
        data.selected_on,
        job.backend.name(),
        trainer.config.epochs,
        if resumed { format!(" (resuming after epoch {})", trainer.epoch) } else { String::new() },
        out.display()
    )));
    // Model selection on the validation side: S1 + S2 + S3, recognition, the handshake's r.
    let selector = Selector::new(&prepared, &model, &trainer.device);
    let select = |g: &Generator| selector.score(g);
    let run = Run {
        train: &prepared.train,
        validation: &prepared.validation,
        data,
        out,
        stop,
        select: (!prepared.validation_features.is_empty()).then_some(&select as &dyn Fn(&Generator) -> SelectionScore),
        keep_epochs: job.keep_epochs,
    };
    training::train(&mut trainer, run, |p| events(JobEvent::Progress(&p)))?;
    Ok(())
}
