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
    /// Accept suggestions: each becomes a normal annotation tagged with its rule's name (or
    /// `--as TAG`), as the window's Accept does; undo in the window (Ctrl+Z) or reject later.
    Accept {
        #[command(flatten)]
        pick: Pick,
        /// The tag the accepted annotations get (default: the rule's name, e.g. `stare-for-bow`).
        #[arg(long = "as", value_name = "TAG")]
        tag: Option<String>,
    },
    /// Reject suggestions: kept as `rejected:<rule>`, so they are not proposed again for the
    /// same checkpoint.
    Reject {
        #[command(flatten)]
        pick: Pick,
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

/// Which suggestions `accept` and `reject` take: the unreviewed ones matching every filter given.
#[derive(clap::Args, Debug)]
pub struct Pick {
    /// The dataset folder or named set whose annotations these are (default: the embedded sets').
    #[arg(long)]
    data: Option<PathBuf>,
    /// Only suggestions of this rule (`stare-for-bow`, `misrecognised`, `key-pose-off`, …).
    #[arg(long)]
    kind: Option<String>,
    /// Only samples whose name contains this.
    #[arg(long)]
    sample: Option<String>,
    /// Only these annotations (ids, as `list --json` prints them; repeatable).
    #[arg(long = "id")]
    ids: Vec<u64>,
    /// Every unreviewed suggestion (needed when no other filter is given).
    #[arg(long)]
    all: bool,
}

/// The annotations' file of a dataset given on the command line: a folder's own, or the
/// embedded sets' (for no argument or a named set).
fn store_of(data: Option<&std::path::Path>) -> PathBuf {
    match data {
        Some(d) if crate::data::synthetic::NamedSet::parse(&d.to_string_lossy()).is_none() => annotate::path_for(Some(d)),
        _ => annotate::path_for(None),
    }
}

/// Accepts (`Some(tag)`: with that tag; `Some(None)`: the rule's) or rejects (`None`) the picked suggestions.
fn review(pick: Pick, accept: Option<Option<String>>) -> Result<()> {
    if pick.kind.is_none() && pick.sample.is_none() && pick.ids.is_empty() && !pick.all {
        anyhow::bail!("say which suggestions: --kind RULE, --sample NAME, --id N, or --all");
    }
    if let Some(k) = &pick.kind
        && crate::suggest::FailureKind::from_name(k).is_none()
    {
        let names: Vec<&str> = crate::suggest::FailureKind::ALL.iter().map(|k| k.name()).collect();
        anyhow::bail!("--kind {k}: no such rule (the rules: {})", names.join(", "));
    }
    let mut store = Store::open(&store_of(pick.data.as_deref()))?;
    let picked: Vec<u64> = store
        .all()
        .iter()
        .filter(|a| a.is_suggested())
        .filter(|a| pick.kind.as_ref().is_none_or(|k| a.suggestion.as_deref() == Some(k.as_str())))
        .filter(|a| pick.sample.as_ref().is_none_or(|s| a.sample.contains(s.as_str())))
        .filter(|a| pick.ids.is_empty() || pick.ids.contains(&a.id))
        .map(|a| a.id)
        .collect();
    if picked.is_empty() {
        anyhow::bail!("{}: no unreviewed suggestion matches", store.path().display());
    }
    store.review(&picked, accept.as_ref().map(|t| t.as_deref()))?;
    let verb = if accept.is_some() { "accepted" } else { "rejected" };
    println!("{}: {verb} {} suggestion{}", store.path().display(), picked.len(), if picked.len() == 1 { "" } else { "s" });
    Ok(())
}

pub fn run(c: AnnotationsCommand) -> Result<()> {
    match c {
        AnnotationsCommand::List { data, tag, sample, json } => {
            let store = Store::open(&store_of(data.as_deref()))?;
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
        AnnotationsCommand::Accept { pick, tag } => review(pick, Some(tag)),
        AnnotationsCommand::Reject { pick } => review(pick, None),
        AnnotationsCommand::Export { data, csv, json } => {
            let store = Store::open(&store_of(data.as_deref()))?;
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

/// A checkpoint's behaviours on `split` of `dataset` (first draws, no baselines) with their
/// recognition: what the failure rules read.
pub(super) fn judged(
    ck_path: &std::path::Path,
    ck: &crate::model::checkpoint::Checkpoint,
    dataset: &crate::data::Dataset,
    split: crate::eval::SplitChoice,
    reach: bool,
    device: &burn::tensor::Device,
) -> Result<crate::eval::Evaluation> {
    let classifier = crate::recognition::classifier::Classifier::bundled(&burn::tensor::Device::flex())?;
    let req = crate::eval::EvalRequest {
        dataset,
        split,
        scenarios: Vec::new(),
        baselines: Vec::new(),
        reach,
        baselines_from: None,
        draws: crate::eval::DrawPlan { seed: 0, samples: 1 },
    };
    let mut ev = crate::eval::evaluate(&ck.generator, &ck.header.model, super::common::checkpoint_info(ck_path, ck), &req, device, |_| {});
    crate::eval::add_recognition(&mut ev, dataset, &classifier);
    Ok(ev)
}

fn suggest(data: Option<PathBuf>, checkpoint: Option<PathBuf>, reach: bool, dry_run: bool) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let (ck_path, ck) = super::common::load_checkpoint(checkpoint.as_deref(), &device)?;
    let benchmark = PathBuf::from(crate::data::synthetic::NamedSet::Benchmark.name());
    let dataset = crate::data::Dataset::open(Some(data.as_deref().unwrap_or(&benchmark)))?;
    // The store first: a file that cannot be read is refused before minutes of generation.
    let path = store_path(&dataset);
    let mut store = Store::open(&path)?;
    let ev = judged(&ck_path, &ck, &dataset, crate::eval::SplitChoice::All, reach, &device)?;
    let (th, found) = crate::suggest::from_evaluation(&ev, &dataset, reach, None);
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
