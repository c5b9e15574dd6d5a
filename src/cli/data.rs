//! `behave synth`, `behave data stats`, `behave features` and `behave classifier train|fid`:
//! the data, its poses, and the behaviour classifier.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::data::dataset::{DatasetStats, Strictness};
use crate::data::extraction;
use crate::data::format::{JointFile, SLOTS};
use crate::data::scenario::ScenarioId;
use crate::data::synthetic::{self, SynthConfig};
use crate::data::{Dataset, RESPONDER_SLOT, USER_SLOT};
use crate::eval::SplitChoice;

pub(super) fn synth(out: &Path, config: SynthConfig) -> Result<()> {
    for s in &config.scenarios {
        if !synthetic::scenes::supported(*s) {
            bail!("{}", synthetic::UnsupportedScenario(*s));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create folder", out.display()))?;
    let total = config.per_scenario * config.scenarios.len();
    let mut written = 0usize;
    synthetic::for_each_sample(&config, |sample| -> Result<()> {
        synthetic::write_sample(&sample, out).with_context(|| format!("{}: cannot write sample {}", out.display(), sample.id))?;
        written += 1;
        if written.is_multiple_of(50) || written == total {
            eprintln!("wrote {written}/{total} samples");
        }
        Ok(())
    })?;
    println!("{} samples ({} files) in {}", written, written * 3, out.display());
    Ok(())
}

pub(super) fn stats(data: Option<&Path>, json: bool, strict: Strictness) -> Result<()> {
    let dataset = Dataset::open_with(data, strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    let stats = dataset.stats();
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer_pretty(&mut out, &stats)?;
        writeln!(out)?;
    } else {
        write_stats_table(&mut out, &stats)?;
    }
    Ok(())
}

pub(super) fn write_stats_table(out: &mut impl Write, s: &DatasetStats) -> std::io::Result<()> {
    writeln!(out, "dataset: {}", s.dataset)?;
    writeln!(out, "{:<58} {:<10} {:>8} {:>12} {:>12} {:>9}", "scenario", "split", "samples", "frames@30Hz", "frames@10Hz", "windows")?;
    let row = |out: &mut dyn Write, name: &str, split: &str, c: &crate::data::dataset::Counts| {
        writeln!(out, "{:<58} {:<10} {:>8} {:>12} {:>12} {:>9}", name, split, c.samples, c.frames_30hz, c.frames_10hz, c.windows)
    };
    for sc in s.scenarios.values() {
        row(out, &sc.label, "train", &sc.train)?;
        row(out, "", "validation", &sc.validation)?;
        row(out, "", "test", &sc.test)?;
    }
    row(out, "total", "train", &s.total.train)?;
    row(out, "", "validation", &s.total.validation)?;
    row(out, "", "test", &s.total.test)?;
    Ok(())
}

pub(super) fn features(user: Option<PathBuf>, robot: Option<PathBuf>, body: Option<usize>) -> Result<()> {
    let (path, is_user) = match (user, robot) {
        (Some(p), _) => (p, true),
        (None, Some(p)) => (p, false),
        (None, None) => bail!("give --user FILE or --robot FILE"),
    };
    let slot = body.unwrap_or(if is_user { USER_SLOT } else { RESPONDER_SLOT });
    if slot >= SLOTS {
        bail!("--body {slot}: a Kinect frame has body slots 0 to {}", SLOTS - 1);
    }
    let file = JointFile::read(&path)?;
    let frames: Vec<serde_json::Value> = if is_user {
        extraction::user_poses(&file, slot).into_iter().map(|f| serde_json::json!(f.map(|v| v.to_vec()))).collect()
    } else {
        let Some(angles) = extraction::robot_angles(&file, slot) else {
            bail!("{}: body slot {slot} is never tracked (no frame has all nine upper-body joints)", path.display());
        };
        angles.into_iter().map(|f| serde_json::json!(f.map(|a| a.0.to_vec()))).collect()
    };
    let mut out = std::io::stdout().lock();
    serde_json::to_writer(&mut out, &serde_json::json!({ "frames": frames }))?;
    writeln!(out)?;
    Ok(())
}

pub(super) fn recorded_fid(
    data: Option<&Path>,
    other: Option<&Path>,
    split: SplitChoice,
    classifier: Option<&Path>,
    strict: Strictness,
) -> Result<()> {
    use crate::recognition::classifier::Classifier;
    let (a, b) = (Dataset::open_with(data, strict)?, Dataset::open_with(other, strict)?);
    for w in a.skipped.iter().chain(&b.skipped) {
        eprintln!("warning: {w}");
    }
    let cpu = burn::tensor::Device::flex();
    let classifier = match classifier {
        Some(p) => Classifier::load(p, &cpu)?,
        None => Classifier::bundled(&cpu)?,
    };
    let (fid, na, nb) = crate::eval::recorded_fid(&a, &b, split, &classifier);
    if na < 2 || nb < 2 {
        bail!(
            "{}: too few recorded behaviours for FID ({na} and {nb} in the {} split; at least 2 each)",
            if na < 2 { a.describe() } else { b.describe() },
            split.name()
        );
    }
    println!("FID {fid:.3} between the recorded behaviours of {} ({na}) and {} ({nb}), {} split", a.describe(), b.describe(), split.name());
    Ok(())
}

pub(super) fn train_classifier(data: Option<&Path>, out: &Path, epochs: usize, seed: u64, strict: Strictness) -> Result<()> {
    use crate::recognition::classifier::{Classifier, ClassifierTraining};
    let dataset = Dataset::open_with(data, strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    let sides = dataset.splits();
    use crate::data::windows::SplitSide;
    let side_of = |want: SplitSide| -> Vec<(&[crate::robot::PepperAngles], ScenarioId)> {
        dataset.samples.iter().zip(&sides).filter(|(_, s)| **s == want).map(|(d, _)| (d.features.robot.as_slice(), d.id.scenario)).collect()
    };
    let (train, test) = (side_of(SplitSide::Train), side_of(SplitSide::Test));
    if train.is_empty() {
        bail!("{}: no training samples to learn from", dataset.describe());
    }
    let started = std::time::Instant::now();
    let device = burn::tensor::Device::flex();
    let settings = ClassifierTraining { epochs: epochs.max(1), seed, ..Default::default() };
    let c = Classifier::train(&train, &dataset.describe(), settings, &device, |epoch, loss, accuracy| {
        eprintln!("epoch {epoch}: loss {loss:.4}, training accuracy {:.1} %", 100.0 * accuracy);
    });
    c.save(out)?;
    let right = test.iter().filter(|(a, s)| c.recognised(a, *s).class == crate::recognition::class_of(*s)).count();
    println!(
        "classifier ({}) trained on {} behaviours in {:.1} s: training accuracy {:.1} %, test ground truth {right} of {} recognised; written to {}",
        c.header.classes.join(", "),
        train.len(),
        started.elapsed().as_secs_f64(),
        100.0 * c.header.training_accuracy,
        test.len(),
        out.display()
    );
    Ok(())
}
