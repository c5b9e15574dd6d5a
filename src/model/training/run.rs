//! The run loop around the trainer: epochs, validation and model selection, checkpoints kept
//! atomically (`last`, `last.prev`, `best`, the epochs), and `train.jsonl`, resumable.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::trainer::*;
use crate::model::batch::WindowSet;
use crate::model::checkpoint::DataSummary;
use crate::model::network::Generator;
use burn::module::Module;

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
    /// The position term of L_G (m² per coordinate), when it is weighted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<f64>,
    /// The energy score term of L_G, when it is weighted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy: Option<f64>,
    /// The energy score of 4 draws of each validation window (closed loop, network units), for
    /// a generator that samples: the proper score's view of the held-out windows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation_energy: Option<f64>,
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
            "epoch {:>3}: L_G {:.4}  L_D {:.4}{}  mse {:.5}{}  val mse {:.5}{}{}{}{}{}{}  {:.1} s",
            self.epoch,
            self.loss_generator,
            self.loss_discriminator,
            self.discriminator_accuracy.map(|a| format!(" (D right {:.0} %)", 100.0 * a)).unwrap_or_default(),
            self.mse,
            self.position.map(|p| format!("  position {p:.5}")).unwrap_or_default()
                + &self.energy.map(|e| format!("  energy {e:.4}")).unwrap_or_default(),
            self.validation_mse,
            self.validation_energy.map(|e| format!("  val energy {e:.4}")).unwrap_or_default(),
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
    // The same windows every epoch (the settings do not change within a run); only their order does.
    let focus = trainer.fine_tune.clone();
    let epoch_windows =
        run.train.epoch_windows(&trainer.config.scenario_repeats, focus.as_ref().map(|f| (f, trainer.config.annotation_repeats)));
    let batches_per_epoch = {
        let n = epoch_windows.len().div_ceil(trainer.config.batch_size.max(1));
        if trainer.config.max_batches > 0 { n.min(trainer.config.max_batches) } else { n }
    };
    progress(Progress::Start { epoch: trainer.epoch, epochs: trainer.config.epochs, batches: batches_per_epoch });
    while trainer.epoch < trainer.config.epochs {
        let started = Instant::now();
        // One stream per epoch: a run resumed at an epoch's start draws what an uninterrupted
        // run draws there, so a resumed run ends with the same weights.
        trainer.rng = epoch_rng(trainer.config.seed, trainer.epoch);
        let batches = trainer.epoch_batches(epoch_windows.clone());
        trainer.refresh_rollouts(run.train);
        let mut sum = Losses::default();
        let mut windows = 0usize;
        for (i, idx) in batches.iter().enumerate() {
            let batch = trainer.batch(run.train, idx);
            let epochs = trainer.config.epochs.max(1);
            trainer.position = (trainer.epoch as f64 + i as f64 / batches.len().max(1) as f64) / epochs as f64;
            let losses = trainer.step(batch);
            if !losses.finite() {
                let value = [losses.generator, losses.discriminator, losses.mse, losses.adversarial, losses.position, losses.energy]
                    .into_iter()
                    .find(|v| !v.is_finite())
                    .unwrap_or(f64::NAN);
                return Err(TrainError::Diverged { epoch: trainer.epoch + 1, batch: i + 1, value, losses });
            }
            sum.generator += losses.generator;
            sum.discriminator += losses.discriminator;
            sum.mse += losses.mse;
            sum.adversarial += losses.adversarial;
            sum.position += losses.position;
            sum.energy += losses.energy;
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
        let validation_energy = trainer.model.samples().then(|| trainer.validate_energy(run.validation));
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
            position: (trainer.config.position_weight > 0.0).then_some(sum.position / k),
            energy: (trainer.config.energy_weight > 0.0).then_some(sum.energy / k),
            validation_energy,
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

/// Moves `last.ckpt` aside to `last.prev.ckpt` before a new one is written.
pub(super) fn keep_previous(out: &Path) -> Result<(), TrainError> {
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
pub(super) fn keep_log_until(path: &Path, epoch: usize) -> Result<Option<f64>, TrainError> {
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

pub(super) fn append_line(path: &Path, record: &EpochRecord) -> Result<(), TrainError> {
    use std::io::Write;
    let line = serde_json::to_string(record).unwrap_or_default();
    let io = |source| TrainError::Io { path: path.into(), source };
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io)?;
    writeln!(f, "{line}").map_err(io)?;
    f.sync_data().map_err(io)
}
