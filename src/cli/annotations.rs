//! `behave annotations list|export`: the failure-case annotations of a dataset, for scripts and
//! papers.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::annotate::{self, Store};

#[derive(clap::Subcommand, Debug)]
pub enum AnnotationsCommand {
    /// Print the annotations, one line each (or JSON).
    List {
        /// The dataset folder (default: the embedded set, whose annotations live in the user's data folder).
        data: Option<PathBuf>,
        /// Only this tag.
        #[arg(long)]
        tag: Option<String>,
        /// Only samples whose name contains this.
        #[arg(long)]
        sample: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Propose annotations where the checkpoint's behaviours fail by a measured rule
    /// (misrecognised, a stare for a bow, the key pose off, joint or velocity limits, jerk
    /// spikes, a handshake's hands apart), tagged `suggested:<rule>` with the measurement in the
    /// note; accept or reject them in the window (Annotations tab). A suggestion already made for
    /// the same checkpoint, accepted or rejected, is not proposed again (docs/workflows.md).
    Suggest {
        /// The dataset (default: the held-out benchmark, embedded:benchmark).
        #[arg(long)]
        data: Option<PathBuf>,
        /// The checkpoint (default: the bundled one).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Judge the behaviours retargeted to the user's hand (reach), as the live handshake
        /// demonstration runs them: then a handshake's hands must meet within 0.25 m.
        #[arg(long)]
        reach: bool,
        /// Print them, write nothing.
        #[arg(long)]
        dry_run: bool,
    },
    /// Write the annotations as CSV and/or JSON files.
    Export {
        data: Option<PathBuf>,
        #[arg(long)]
        csv: Option<PathBuf>,
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

pub fn run(c: AnnotationsCommand) -> Result<()> {
    match c {
        AnnotationsCommand::List { data, tag, sample, json } => {
            let store = Store::open(&annotate::path_for(data.as_deref()))?;
            let picked: Vec<&annotate::Annotation> = store
                .all()
                .iter()
                .filter(|a| tag.as_ref().is_none_or(|t| &a.tag == t))
                .filter(|a| sample.as_ref().is_none_or(|s| a.sample.contains(s.as_str())))
                .collect();
            let mut out = std::io::stdout().lock();
            if json {
                serde_json::to_writer_pretty(&mut out, &picked)?;
                writeln!(out)?;
            } else {
                writeln!(out, "{}: {} annotation(s)", store.path().display(), picked.len())?;
                for a in picked {
                    writeln!(
                        out,
                        "{}  {}  {:.1}-{:.1} s  [{}]  {}{}",
                        a.modified,
                        a.sample,
                        a.start_frame as f64 / 10.0,
                        a.end_frame as f64 / 10.0,
                        a.tag,
                        a.note,
                        a.checkpoint.as_ref().map(|c| format!("  ({c})")).unwrap_or_default()
                    )?;
                }
            }
            Ok(())
        }
        AnnotationsCommand::Suggest { data, checkpoint, reach, dry_run } => suggest(data, checkpoint, reach, dry_run),
        AnnotationsCommand::Export { data, csv, json } => {
            let store = Store::open(&annotate::path_for(data.as_deref()))?;
            if csv.is_none() && json.is_none() {
                anyhow::bail!("give --csv FILE and/or --json FILE");
            }
            if let Some(p) = &csv {
                crate::fsutil::write_atomically(p, |w| annotate::write_csv(w, store.all()))
                    .with_context(|| format!("{}: cannot write", p.display()))?;
                eprintln!("wrote {} ({} annotations)", p.display(), store.all().len());
            }
            if let Some(p) = &json {
                crate::fsutil::write_atomically(p, |w| {
                    serde_json::to_writer_pretty(&mut *w, store.all()).map_err(std::io::Error::other)?;
                    writeln!(w)
                })
                .with_context(|| format!("{}: cannot write", p.display()))?;
                eprintln!("wrote {}", p.display());
            }
            Ok(())
        }
    }
}

/// The annotations' file of a dataset as the window finds it: beside a folder, or the embedded
/// sets' own.
pub(super) fn store_path(dataset: &crate::data::Dataset) -> PathBuf {
    match &dataset.origin {
        crate::data::dataset::Origin::Folder(dir) => annotate::path_for(Some(dir)),
        crate::data::dataset::Origin::Synthetic(_) => annotate::path_for(None),
    }
}

fn suggest(data: Option<PathBuf>, checkpoint: Option<PathBuf>, reach: bool, dry_run: bool) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let (ck_path, ck) = super::common::load_checkpoint(checkpoint.as_deref(), &device)?;
    let benchmark = PathBuf::from(crate::data::synthetic::NamedSet::Benchmark.name());
    let dataset = crate::data::Dataset::open(Some(data.as_deref().unwrap_or(&benchmark)))?;
    // The store first: a file that cannot be read is refused before minutes of generation.
    let path = store_path(&dataset);
    let mut store = Store::open(&path)?;
    let classifier = crate::recognition::classifier::Classifier::bundled(&device)?;
    let req = crate::eval::EvalRequest {
        dataset: &dataset,
        split: crate::eval::SplitChoice::All,
        scenarios: Vec::new(),
        baselines: Vec::new(),
        reach,
        baselines_from: None,
        draws: crate::eval::DrawPlan { seed: 0, samples: 1 },
    };
    let mut ev =
        crate::eval::evaluate(&ck.generator, &ck.header.model, super::common::checkpoint_info(&ck_path, &ck), &req, &device, |_| {});
    crate::eval::add_recognition(&mut ev, &dataset, &classifier);
    let (th, found) = crate::suggest::from_evaluation(&ev, &dataset, reach);
    let name = ck_path.display().to_string();
    let mut per_kind: std::collections::BTreeMap<&str, usize> = Default::default();
    for s in &found {
        *per_kind.entry(s.kind.name()).or_default() += 1;
    }
    let mut out = std::io::stdout().lock();
    if dry_run {
        for s in &found {
            writeln!(
                out,
                "{}  {:.1}-{:.1} s  [{}]  {}",
                s.sample,
                s.start_frame as f64 / 10.0,
                s.end_frame as f64 / 10.0,
                s.kind.tag(),
                s.note
            )?;
        }
    }
    let kinds: Vec<String> = per_kind.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let jerk = th.recorded_jerk_p99.map(|j| format!("; jerk spike above {:.0} m/s³", 2.0 * j)).unwrap_or_default();
    writeln!(
        out,
        "{} suggestions on {} samples of {} with {name}: {}{jerk}",
        found.len(),
        ev.results.len(),
        dataset.describe(),
        if kinds.is_empty() { "none".to_string() } else { kinds.join(", ") }
    )?;
    if dry_run {
        return Ok(());
    }
    let (added, skipped) = store.add_suggestions(&found, &name)?;
    writeln!(out, "{}: {added} added, {skipped} already there (proposed, accepted or rejected for this checkpoint)", path.display())?;
    Ok(())
}
