//! `behave eval` (a checkpoint on a dataset: the paper's Table 3 with baselines, intervals and
//! recognition) and `behave compare` (several side by side).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::data::Dataset;
use crate::data::dataset::Strictness;
use crate::data::scenario::ScenarioId;
use crate::data::synthetic::{self, SynthConfig};
use crate::eval::{EvalRequest, SplitChoice, Stage};
use crate::generate::baselines::Baseline;
use crate::model::Backend;
use crate::model::checkpoint::{self};

use super::common::{checkpoint_info, load_checkpoint, prefer_cpu_default, write_file};

pub(super) struct EvalArgs {
    pub(super) checkpoint: Option<PathBuf>,
    pub(super) data: Option<PathBuf>,
    pub(super) split: SplitChoice,
    pub(super) scenarios: Vec<ScenarioId>,
    pub(super) baselines: Vec<Baseline>,
    pub(super) json: Option<PathBuf>,
    pub(super) csv: Option<PathBuf>,
    pub(super) markdown: bool,
    pub(super) backend: Backend,
    pub(super) quiet: bool,
    pub(super) reach: bool,
    pub(super) strict: Strictness,
    pub(super) baselines_from: Option<PathBuf>,
    pub(super) allow_seen: bool,
    pub(super) classifier: Option<PathBuf>,
    pub(super) no_recognition: bool,
    /// Draws per sample (`--samples`; None: [`crate::eval::sampling::DEFAULT_SAMPLES`] for a
    /// generator that samples, one for a deterministic one) and their seed.
    pub(super) samples: Option<usize>,
    pub(super) seed: u64,
    /// `--annotated [--tag T]`: the annotated ranges (of tag T) beside the rest, only.
    pub(super) annotated: Option<Option<String>>,
}

impl EvalArgs {
    /// The draws to make of `model`'s behaviours (and of the mean-plus-noise control).
    fn draws(&self, model: &crate::model::ModelConfig) -> crate::eval::DrawPlan {
        let default = if model.samples() { crate::eval::sampling::DEFAULT_SAMPLES } else { 1 };
        crate::eval::DrawPlan { seed: self.seed, samples: self.samples.unwrap_or(default).max(1) }
    }
}

/// The recordings a checkpoint was trained on, where they can be found here: the embedded set
/// or the folder its header names, cut to the recordings it lists (or, for older checkpoints,
/// to the training split). `None` when that is the evaluated dataset itself (whose training
/// side the baselines then learn from, as the checkpoint did) or when it is not here.
pub(super) fn checkpoint_training_data(data: &crate::model::checkpoint::DataSummary, evaluated: &Dataset) -> Option<Dataset> {
    use crate::data::windows::SplitSide;
    if data.dataset == evaluated.describe() {
        return None;
    }
    let mut ds = if let Some(config) = SynthConfig::from_description(&data.dataset) {
        Dataset::synthetic(&config).ok()?
    } else {
        let p = Path::new(&data.dataset);
        if !p.is_dir() {
            return None;
        }
        Dataset::open(Some(p)).ok()?
    };
    if data.train_recordings.is_empty() {
        let sides = ds.splits();
        let mut side = sides.into_iter();
        // Before the validation side existed, everything not in test was trained on.
        ds.samples.retain(|_| side.next() != Some(SplitSide::Test));
    } else {
        let keys: std::collections::HashSet<&str> = data.train_recordings.iter().map(String::as_str).collect();
        ds.samples.retain(|s| keys.contains(s.features.recording_key().as_str()));
    }
    (!ds.samples.is_empty()).then_some(ds)
}

/// Refuses an evaluation of samples the baselines were fitted on or the checkpoint was trained
/// on (their scores are no held-out measure), unless `--allow-seen` marks those rows; returns
/// the samples the checkpoint was trained on.
fn refuse_seen(
    a: &EvalArgs,
    req: &EvalRequest<'_>,
    data: &crate::model::checkpoint::DataSummary,
    baseline_data: Option<&Dataset>,
) -> Result<Vec<crate::data::SampleId>> {
    let seen = crate::eval::seen_by_baselines(req);
    if !seen.is_empty() && a.allow_seen {
        eprintln!("note: {} evaluated sample(s) are in the baselines' training data; their rows are marked `seen`", seen.len());
    }
    if !seen.is_empty() && !a.allow_seen {
        let fitted = baseline_data.map_or_else(|| format!("the training side of {}", req.dataset.describe()), |d| d.describe());
        bail!(
            "{} of the evaluated samples ({}{}) are in the data the baselines are fitted on ({fitted}): evaluate the test split, fit them elsewhere with --baselines-from DIR, or pass --allow-seen to mark those rows `seen`",
            seen.len(),
            seen.iter().take(3).map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
            if seen.len() > 3 { ", …" } else { "" }
        );
    }
    let trained_on = crate::eval::seen_by_checkpoint(data, req);
    if !trained_on.is_empty() && a.allow_seen {
        eprintln!(
            "note: the checkpoint was trained on {} evaluated sample(s); their rows are marked `seen_by_checkpoint`",
            trained_on.len()
        );
    }
    if !trained_on.is_empty() && !a.allow_seen {
        bail!(
            "{} of the evaluated samples ({}{}) are in the checkpoint's training data ({}): evaluate the test split or other recordings, or pass --allow-seen to mark those rows `seen_by_checkpoint`",
            trained_on.len(),
            trained_on.iter().take(3).map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
            if trained_on.len() > 3 { ", …" } else { "" },
            data.dataset
        );
    }
    Ok(trained_on)
}

pub(super) fn eval(a: EvalArgs) -> Result<()> {
    prefer_cpu_default(a.backend);
    let device = a.backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let (ck_path, ck) = load_checkpoint(a.checkpoint.as_deref(), &device)?;
    let benchmark = PathBuf::from(synthetic::NamedSet::Benchmark.name());
    let dataset = Dataset::open_with(Some(a.data.as_deref().unwrap_or(&benchmark)), a.strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    // Everything that can refuse the command comes before any note: an error is one line.
    let annotations = match &a.annotated {
        None => None,
        Some(tag) => {
            let path = super::annotations::store_path(&dataset);
            let store = crate::annotate::Store::open(&path)?;
            // A store that cannot be scored is refused before minutes of generation.
            let names: Vec<String> = dataset.samples.iter().map(|s| s.id.to_string()).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            crate::targeted::check(&names, store.all(), tag.as_deref(), &path.display().to_string(), &dataset.describe())?;
            Some((path, store.all().to_vec()))
        }
    };
    let classifier = match (a.no_recognition, &a.classifier) {
        (true, _) => None,
        (false, Some(p)) => Some(crate::recognition::classifier::Classifier::load(p, &burn::tensor::Device::flex())?),
        (false, None) => Some(crate::recognition::classifier::Classifier::bundled(&burn::tensor::Device::flex())?),
    };
    let mut baselines_note = None;
    let baseline_data = match &a.baselines_from {
        Some(dir) => Some(Dataset::open_with(Some(dir), a.strict)?),
        None if a.baselines.iter().any(|b| *b != Baseline::StandStill) => {
            let found = checkpoint_training_data(&ck.header.data, &dataset);
            baselines_note = found.as_ref().map(|d| {
                format!(
                    "note: the baselines are fitted on what the checkpoint was trained on: {} samples of {}",
                    d.samples.len(),
                    d.describe()
                )
            });
            found
        }
        None => None,
    };
    let req = EvalRequest {
        dataset: &dataset,
        split: a.split,
        scenarios: a.scenarios.clone(),
        baselines: a.baselines.clone(),
        reach: a.reach,
        baselines_from: baseline_data.as_ref(),
        draws: a.draws(&ck.header.model),
    };
    if crate::eval::select(&req).is_empty() {
        bail!(
            "{}: no samples in the {} split{}",
            dataset.describe(),
            a.split.name(),
            if a.scenarios.is_empty() { String::new() } else { " of the chosen scenarios".into() }
        );
    }
    let trained_on = refuse_seen(&a, &req, &ck.header.data, baseline_data.as_ref())?;
    let trained: Vec<String> = ck.header.data.scenarios.clone();
    let unseen: std::collections::BTreeSet<String> =
        dataset.samples.iter().map(|s| s.id.scenario.to_string()).filter(|s| !trained.is_empty() && !trained.contains(s)).collect();
    if !unseen.is_empty() && a.scenarios.is_empty() {
        eprintln!(
            "note: the checkpoint was not trained on {} (use --scenarios to leave them out)",
            unseen.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    if let Some(note) = baselines_note {
        eprintln!("{note}");
    }
    let bar = if a.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} samples | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let evaluation = crate::eval::evaluate(&ck.generator, &ck.header.model, checkpoint_info(&ck_path, &ck), &req, &device, |stage| {
        let (msg, done, total) = match stage {
            Stage::Generating { done, total } => ("generating", done, total),
            Stage::Scoring { done, total } => ("scoring", done, total),
        };
        bar.set_message(msg);
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let mut evaluation = evaluation;
    for s in &mut evaluation.report.samples {
        s.seen_by_checkpoint = trained_on.iter().any(|id| id.to_string() == s.name);
    }
    if let Some(classifier) = &classifier {
        crate::eval::add_recognition(&mut evaluation, &dataset, classifier);
    }
    if let Some((path, all)) = &annotations {
        return annotated_report(&a, &evaluation, &dataset, path, all);
    }
    // The report names what loading skipped, as well as what could not be scored.
    let mut report = evaluation.report;
    report.warnings.splice(0..0, dataset.skipped.iter().map(|w| format!("warning: {w}")));
    let report = &report;
    if let Some(path) = &a.json {
        write_file(path, |w| {
            serde_json::to_writer_pretty(&mut *w, report).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    if let Some(path) = &a.csv {
        write_file(path, |w| crate::eval::write_csv(w, report))?;
    }
    let mut out = std::io::stdout().lock();
    crate::eval::write_tables(&mut out, report, a.markdown)?;
    writeln!(out, "\n{} samples evaluated in {:.2} s", report.samples.len(), report.seconds)?;
    if !dataset.skipped.is_empty() {
        writeln!(
            out,
            "{} sample(s) of the folder skipped: they cannot be read (named above; --strict refuses such a folder)",
            dataset.skipped.len()
        )?;
    }
    Ok(())
}

/// `behave eval --annotated`: the targeted report, as a table (and JSON with --json).
fn annotated_report(
    a: &EvalArgs,
    ev: &crate::eval::Evaluation,
    dataset: &Dataset,
    path: &Path,
    all: &[crate::annotate::Annotation],
) -> Result<()> {
    let tag = a.annotated.as_ref().and_then(|t| t.as_deref());
    let reports = crate::targeted::report_for(ev, dataset, all, tag, &path.display().to_string(), a.seed)?;
    if let Some(p) = &a.json {
        write_file(p, |w| {
            serde_json::to_writer_pretty(&mut *w, &reports).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    let mut out = std::io::stdout().lock();
    writeln!(out, "{} on {} ({}), annotations of {}:\n", ev.report.checkpoint.path, dataset.describe(), a.split.name(), path.display())?;
    write!(out, "{}", crate::targeted::markdown(&reports))?;
    Ok(())
}

pub(super) struct CompareArgs {
    pub(super) inputs: Vec<PathBuf>,
    pub(super) data: Option<PathBuf>,
    pub(super) split: SplitChoice,
    pub(super) out: PathBuf,
    pub(super) logs: Vec<PathBuf>,
    pub(super) backend: Backend,
    pub(super) quiet: bool,
}

/// Compares checkpoints (evaluated here) and `behave eval --json` reports (read as they are).
pub(super) fn compare(a: CompareArgs) -> Result<()> {
    use crate::compare::{Entry, label_for, log_beside, read_log};
    if a.inputs.is_empty() {
        bail!("give at least one checkpoint (.ckpt) or evaluation report (.json)");
    }
    if !a.logs.is_empty() && a.logs.len() != a.inputs.len() {
        bail!(
            "--log: give one training log per input ({} inputs, {} logs), or none to use the train.jsonl beside each checkpoint",
            a.inputs.len(),
            a.logs.len()
        );
    }
    prefer_cpu_default(a.backend);
    let needs_model = a.inputs.iter().any(|p| p.extension().and_then(|e| e.to_str()) != Some("json"));
    let device = if needs_model { Some(a.backend.device().map_err(|e| anyhow::anyhow!(e))?) } else { None };
    let dataset = if needs_model { Some(Dataset::open(a.data.as_deref())?) } else { None };
    let mut entries = Vec::new();
    for (k, input) in a.inputs.iter().enumerate() {
        let report: crate::eval::Report = if input.extension().and_then(|e| e.to_str()) == Some("json") {
            let text = std::fs::read_to_string(input).with_context(|| format!("{}: cannot read", input.display()))?;
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: not a `behave eval --json` report: {e}", input.display()))?
        } else {
            let (Some(device), Some(dataset)) = (&device, &dataset) else { bail!("internal: no device") };
            let ck = checkpoint::load(input, device, None)?;
            // Each run is evaluated on the scenarios it was trained on (a single-behaviour run on its own,
            // as in the paper's Table 3).
            let trained: Vec<ScenarioId> = ck.header.data.scenarios.iter().filter_map(|s| s.parse().ok()).collect();
            let present: Vec<ScenarioId> =
                trained.iter().copied().filter(|s| dataset.samples.iter().any(|d| d.id.scenario == *s)).collect();
            let scenarios = if !present.is_empty() && present.len() == trained.len() { present } else { Vec::new() };
            let req = EvalRequest {
                dataset,
                split: a.split,
                scenarios,
                baselines: Baseline::ALL.to_vec(),
                reach: false,
                baselines_from: None,
                draws: crate::eval::DrawPlan::default(),
            };
            if !a.quiet {
                eprintln!("evaluating {} …", input.display());
            }
            crate::eval::evaluate(&ck.generator, &ck.header.model, checkpoint_info(input, &ck), &req, device, |_| {}).report
        };
        let log_path = a.logs.get(k).cloned().or_else(|| log_beside(input));
        let log = match &log_path {
            Some(p) => read_log(p).map_err(anyhow::Error::msg)?,
            None => Vec::new(),
        };
        entries.push(Entry { label: label_for(input), report, log });
    }
    // Labels must tell the entries apart.
    let mut seen = std::collections::HashMap::new();
    for e in &mut entries {
        let n = seen.entry(e.label.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            e.label = format!("{} ({})", e.label, n);
        }
    }
    let files = crate::compare::write(&a.out, &entries)?;
    print!("{}", crate::compare::markdown(&entries));
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
