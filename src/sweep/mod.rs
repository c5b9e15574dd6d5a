//! Sweeps: the paper's experiments as grids of trainings and evaluations, planned from a TOML
//! file ([`file`]) into a folder with one run folder per combination, run here
//! ([`run_local`]) or as a Slurm job array ([`slurm`]), resumable, and collected into the
//! paper's tables ([`collect`]).
//!
//! A sweep folder holds `sweep.json` (the manifest: every run's name and resolved settings),
//! `sweep.toml` (the file it was planned from), `runs/NAME/` per run and `slurm/` (job scripts,
//! submissions, Slurm's own output). A run folder holds what `behave train` writes (`run.json`,
//! `train.jsonl`, `last.ckpt`, `last.prev.ckpt`, `best.ckpt`), then `eval.json` (the
//! evaluation, as `behave eval --json` writes it), `task.log` (what its tasks said) and
//! `state.json` once it is done or has failed. A task holds the run folder's `lock` (an
//! advisory `flock`) while it works, so two tasks never write the same run.

pub mod file;
pub mod slurm;

mod error;
mod lock;
pub(crate) use error::invalid;
pub use error::{Result, SweepError};
pub use lock::RunLock;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::data::Dataset;
use crate::data::scenario::ScenarioId;
use crate::eval::{CheckpointInfo, EvalRequest, Report};
use crate::metrics::Summary;
use crate::model::training::{Preset, TrainConfig};
use crate::model::{Backend, Variant};
pub use file::{CheckpointChoice, EvalPlan, ScenarioSet, SweepFile};

/// The manifest's file name inside a sweep folder.
pub const MANIFEST: &str = "sweep.json";

/// One run of a sweep: what to train and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub index: usize,
    /// The run folder's name: variant, scenarios, preset, seed and setting set.
    pub name: String,
    pub variant: Variant,
    /// The scenarios trained on (and evaluated on); empty = all of the data.
    pub scenarios: Vec<String>,
    pub preset: Preset,
    pub seed: u64,
    /// The grid's setting set, when the sweep has that axis.
    pub settings: Option<String>,
    /// Every training setting, resolved (preset, setting set, `[set]`, `--set`, seed).
    pub train: TrainConfig,
}

/// `sweep.json`: a planned sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub name: String,
    pub description: String,
    /// The sweep file it was planned from, as given.
    pub source: String,
    /// The dataset folder (absolute); the embedded synthetic set when absent.
    pub data: Option<PathBuf>,
    pub backend: Backend,
    pub eval: EvalPlan,
    pub runs: Vec<RunSpec>,
}

impl Manifest {
    pub fn read(dir: &Path) -> Result<Manifest> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                invalid!("{}: not a sweep folder (no {MANIFEST}; make one with `behave sweep plan FILE.toml --out DIR`)", dir.display())
            } else {
                invalid!("{}: {e}", path.display())
            }
        })?;
        serde_json::from_str(&text).map_err(|e| invalid!("{}: not a sweep manifest: {e}", path.display()))
    }

    pub fn run_dir(&self, dir: &Path, run: &RunSpec) -> PathBuf {
        dir.join("runs").join(&run.name)
    }

    pub fn run(&self, index: usize) -> Result<&RunSpec> {
        self.runs.get(index).ok_or_else(|| {
            invalid!(
                "sweep {} has {} runs (indices 0 to {}); there is no run {index}",
                self.name,
                self.runs.len(),
                self.runs.len().saturating_sub(1)
            )
        })
    }
}

fn scenario_label(ids: &[ScenarioId]) -> String {
    ids.iter().map(|s| s.to_string()).collect::<Vec<_>>().join("+")
}

/// Expands a sweep file into its runs, in the order variants × scenarios × presets × seeds ×
/// setting sets, against `dataset` (which resolves `all` and `each` and must hold every scenario
/// named). `extra` is `--set` of `behave sweep plan`: it applies to every run, last.
pub fn expand(file: &SweepFile, dataset: &Dataset, extra: &toml::Table) -> Result<Vec<RunSpec>> {
    let present: Vec<ScenarioId> = {
        let mut v: Vec<ScenarioId> = dataset.samples.iter().map(|s| s.id.scenario).collect();
        v.sort();
        v.dedup();
        v
    };
    let fname = file.path.display();
    let mut sets: Vec<(String, Vec<ScenarioId>)> = Vec::new();
    for s in &file.scenarios {
        match s {
            ScenarioSet::All => sets.push(("all".into(), Vec::new())),
            ScenarioSet::Each => sets.extend(present.iter().map(|p| (p.to_string(), vec![*p]))),
            ScenarioSet::Only(ids) => {
                if let Some(missing) = ids.iter().find(|i| !present.contains(i)) {
                    return Err(invalid!(
                        "{fname}: grid.scenarios: {missing} is not in {} (it has {})",
                        dataset.describe(),
                        present.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(", ")
                    ));
                }
                sets.push((scenario_label(ids), ids.clone()));
            }
        }
    }
    let settings: Vec<(Option<&String>, Option<&toml::Table>)> =
        if file.settings.is_empty() { vec![(None, None)] } else { file.settings.iter().map(|(k, v)| (Some(k), Some(v))).collect() };
    let mut runs = Vec::new();
    for &variant in &file.variants {
        for (label, ids) in &sets {
            for &preset in &file.presets {
                for &seed in &file.seeds {
                    for (sname, stable) in &settings {
                        let mut config = TrainConfig::preset(preset);
                        for table in stable.iter().copied().chain([&file.set, extra]) {
                            config = file::apply_settings(&config, table).map_err(|e| invalid!("{fname}: {e}"))?;
                        }
                        config.seed = seed;
                        let mut name = format!("{}-{label}-{}-s{seed}", variant.name(), preset.name());
                        if let Some(s) = sname {
                            name.push('-');
                            name.push_str(s);
                        }
                        config.validate().map_err(|e| invalid!("{fname}: run {name}: {e}"))?;
                        runs.push(RunSpec {
                            index: runs.len(),
                            name,
                            variant,
                            scenarios: ids.iter().map(|s| s.to_string()).collect(),
                            preset,
                            seed,
                            settings: sname.cloned(),
                            train: config,
                        });
                    }
                }
            }
        }
    }
    let mut names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        return Err(invalid!("{fname}: two runs would be named {} (a value appears twice in the grid)", w[0]));
    }
    Ok(runs)
}

/// Plans a sweep into `out`: `sweep.json`, a copy of the file, and one folder per run.
pub fn plan(path: &Path, extra_sets: &[String], out: &Path) -> Result<Manifest> {
    let file = SweepFile::read(path)?;
    let extra = file::parse_sets(extra_sets).map_err(|e| invalid!("{e}"))?;
    let manifest_path = out.join(MANIFEST);
    if manifest_path.exists() {
        return Err(invalid!(
            "{}: a sweep is already planned here (run it with `behave sweep run`, or plan into another --out)",
            manifest_path.display()
        ));
    }
    let data = match &file.data {
        // A named set (`embedded:paper`) is a name, not a path.
        Some(d) if crate::data::dataset::named(d).is_some() => Some(d.clone()),
        Some(d) => Some(std::fs::canonicalize(d).map_err(|e| invalid!("{}: data: {}: {e}", path.display(), d.display()))?),
        None => None,
    };
    let dataset = Dataset::open(data.as_deref())?;
    let runs = expand(&file, &dataset, &extra)?;
    let manifest = Manifest {
        format: 1,
        name: file.name.clone(),
        description: file.description.clone(),
        source: path.display().to_string(),
        data,
        backend: file.backend,
        eval: file.eval.clone(),
        runs,
    };
    std::fs::create_dir_all(out.join("runs")).map_err(|source| SweepError::io(out, "cannot create folder", source))?;
    let text = std::fs::read(path).map_err(|source| SweepError::io(path, "cannot read", source))?;
    crate::fsutil::write_atomically(&out.join("sweep.toml"), |w| w.write_all(&text))
        .map_err(|source| SweepError::io(out, "cannot write", source))?;
    for r in &manifest.runs {
        let d = manifest.run_dir(out, r);
        std::fs::create_dir_all(&d).map_err(|source| SweepError::io(&d, "cannot create folder", source))?;
    }
    // The manifest last: a folder with one is complete.
    write_json(&manifest_path, &manifest)?;
    Ok(manifest)
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    crate::fsutil::write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .map_err(|source| SweepError::io(path, "cannot write", source))
}

/// `state.json` of a run that ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ended {
    /// `done` or `failed`.
    pub state: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The last lines of `task.log` (failed runs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub log_tail: Vec<String>,
    /// Seconds the finishing task took, and of them training's and the evaluation's (the rest
    /// is the task's overhead: the manifest, the lock, the data, the files).
    pub seconds: f64,
    #[serde(default)]
    pub training_seconds: f64,
    #[serde(default)]
    pub evaluation_seconds: f64,
}

/// Where a run stands, from its folder.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// Nothing done yet.
    Pending,
    /// A task holds the run's lock now.
    Running {
        epoch: usize,
    },
    /// Stopped part way (killed, cancelled, out of time): the next task resumes it from its
    /// last checkpoint (or starts it again if it had none yet). `epoch`: epochs logged.
    Interrupted {
        epoch: usize,
    },
    Failed {
        error: String,
        log_tail: Vec<String>,
    },
    Done,
}

impl RunState {
    pub fn name(&self) -> &'static str {
        match self {
            RunState::Pending => "pending",
            RunState::Running { .. } => "running",
            RunState::Interrupted { .. } => "interrupted",
            RunState::Failed { .. } => "failed",
            RunState::Done => "done",
        }
    }

    pub fn is_done(&self) -> bool {
        *self == RunState::Done
    }
}

/// Epochs completed, from the training log (cheap: no checkpoint is read).
fn epochs_logged(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("train.jsonl"))
        .ok()
        .and_then(|t| t.lines().rev().find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["epoch"].as_u64()))
        .unwrap_or(0) as usize
}

/// The state of the run in `dir`.
pub fn run_state(dir: &Path) -> RunState {
    if let Ok(text) = std::fs::read_to_string(dir.join("state.json"))
        && let Ok(e) = serde_json::from_str::<Ended>(&text)
    {
        match e.state.as_str() {
            "done" if dir.join("eval.json").exists() => return RunState::Done,
            "failed" => return RunState::Failed { error: e.error.unwrap_or_default(), log_tail: e.log_tail },
            _ => {}
        }
    }
    let epoch = epochs_logged(dir);
    if RunLock::is_held(dir) {
        return RunState::Running { epoch };
    }
    // A task has worked on it (its log) or left a checkpoint, and none works on it now.
    if dir.join("task.log").exists()
        || dir.join(crate::model::training::LAST_CHECKPOINT).exists()
        || dir.join(crate::model::training::PREVIOUS_CHECKPOINT).exists()
    {
        RunState::Interrupted { epoch }
    } else {
        RunState::Pending
    }
}

/// A task's log: each line to stderr and appended to the run's `task.log`.
pub struct TaskLog {
    file: Option<std::fs::File>,
    prefix: String,
}

impl TaskLog {
    pub fn open(dir: &Path, prefix: &str) -> TaskLog {
        let file = std::fs::OpenOptions::new().create(true).append(true).open(dir.join("task.log")).ok();
        TaskLog { file, prefix: prefix.to_string() }
    }

    pub fn line(&mut self, line: &str) {
        eprintln!("{}: {line}", self.prefix);
        if let Some(f) = &mut self.file {
            let _ = writeln!(f, "{line}");
        }
    }
}

/// The last `n` lines of a run's `task.log`.
pub fn log_tail(dir: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("task.log")).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].iter().map(|s| s.to_string()).collect()
}

/// What a task did.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutcome {
    /// The run was already done; nothing was run.
    AlreadyDone,
    Finished {
        seconds: f64,
    },
}

/// Runs one run of a sweep to its end: takes its lock, trains (resuming what an earlier task
/// left), evaluates, and records the end in `state.json` — `failed` with the error and the
/// log's last lines when anything fails.
pub fn task(dir: &Path, index: usize, stop: &std::sync::atomic::AtomicBool) -> Result<TaskOutcome> {
    let manifest = Manifest::read(dir)?;
    let spec = manifest.run(index)?.clone();
    let run_dir = manifest.run_dir(dir, &spec);
    std::fs::create_dir_all(&run_dir).map_err(|source| SweepError::io(&run_dir, "cannot create folder", source))?;
    let _lock = RunLock::acquire(&run_dir)?;
    if run_state(&run_dir).is_done() {
        eprintln!("{}: already done", spec.name);
        return Ok(TaskOutcome::AlreadyDone);
    }
    let started = Instant::now();
    let mut log = TaskLog::open(&run_dir, &spec.name);
    log.line(&format!("task {index} of sweep {} (pid {})", manifest.name, std::process::id()));
    let _ = std::fs::remove_file(run_dir.join("state.json"));
    let mut phases = Phases::default();
    match train_and_evaluate(&manifest, &spec, &run_dir, stop, &mut log, &mut phases) {
        Ok(()) if stop.load(std::sync::atomic::Ordering::SeqCst) => {
            log.line("stopped; the next task resumes this run");
            Ok(TaskOutcome::Finished { seconds: started.elapsed().as_secs_f64() })
        }
        Ok(()) => {
            let seconds = started.elapsed().as_secs_f64();
            log.line(&format!("done in {seconds:.1} s (training {:.1} s, evaluation {:.1} s)", phases.training, phases.evaluation));
            let ended = Ended {
                state: "done".into(),
                error: None,
                log_tail: Vec::new(),
                seconds,
                training_seconds: phases.training,
                evaluation_seconds: phases.evaluation,
            };
            write_json(&run_dir.join("state.json"), &ended)?;
            Ok(TaskOutcome::Finished { seconds })
        }
        Err(e) => {
            let error = format!("{e:#}").replace('\n', " ");
            log.line(&format!("error: {error}"));
            let ended = Ended {
                state: "failed".into(),
                error: Some(error.clone()),
                log_tail: log_tail(&run_dir, 10),
                seconds: started.elapsed().as_secs_f64(),
                training_seconds: phases.training,
                evaluation_seconds: phases.evaluation,
            };
            write_json(&run_dir.join("state.json"), &ended)?;
            Err(invalid!("{}: {error}", spec.name))
        }
    }
}

/// Seconds a task spent training (from the first epoch's start) and evaluating.
#[derive(Default)]
struct Phases {
    training: f64,
    evaluation: f64,
}

fn train_and_evaluate(
    manifest: &Manifest,
    spec: &RunSpec,
    run_dir: &Path,
    stop: &std::sync::atomic::AtomicBool,
    log: &mut TaskLog,
    phases: &mut Phases,
) -> Result<()> {
    use crate::model::job::{self, JobEvent, Start, TrainJob};
    use crate::model::training::Progress;
    let scenarios: Vec<ScenarioId> =
        spec.scenarios.iter().map(|s| s.parse::<ScenarioId>().map_err(|e| invalid!("{e}"))).collect::<Result<_>>()?;
    let mut dataset = Dataset::open(manifest.data.as_deref())?;
    for w in &dataset.skipped {
        log.line(&format!("warning: {w}"));
    }
    if !scenarios.is_empty() {
        dataset.samples.retain(|s| scenarios.contains(&s.id.scenario));
        if dataset.samples.is_empty() {
            return Err(invalid!("{}: no samples of {}", dataset.describe(), spec.scenarios.join(", ")));
        }
    }
    let job = TrainJob {
        dataset: &dataset,
        model: crate::model::ModelConfig::paper(spec.variant),
        backend: manifest.backend,
        out: run_dir.to_path_buf(),
        start: Start::Continue { config: spec.train.clone() },
        command: std::env::args().collect(),
        keep_epochs: false,
    };
    let mut training_started = None;
    job::run(job, stop, |event| match event {
        JobEvent::Note(line) => log.line(&line),
        JobEvent::Progress(Progress::Start { .. }) => training_started = Some(Instant::now()),
        JobEvent::Progress(Progress::Epoch(r)) => log.line(&r.line()),
        JobEvent::Progress(_) => {}
    })?;
    phases.training = training_started.map(|t| t.elapsed().as_secs_f64()).unwrap_or(0.0);
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        return Ok(());
    }
    // The evaluation, on the run's own scenarios (a single-behaviour run on its one, as in the
    // paper's Table 3), with the split and baselines of the sweep.
    let file = match manifest.eval.checkpoint {
        CheckpointChoice::Best => "best.ckpt",
        CheckpointChoice::Last => "last.ckpt",
    };
    let ck_path = run_dir.join(file);
    let device = manifest.backend.device().map_err(|e| invalid!("{e}"))?;
    let ck = crate::model::checkpoint::load(&ck_path, &device, None)?;
    // The split is per scenario (by performer), so the run's own scenarios split as in the
    // whole dataset.
    let req = EvalRequest {
        dataset: &dataset,
        split: manifest.eval.split,
        scenarios,
        baselines: manifest.eval.baselines.clone(),
        reach: false,
        baselines_from: None,
        draws: crate::eval::DrawPlan::default(),
    };
    if crate::eval::select(&req).is_empty() {
        return Err(invalid!("{}: no samples in the {} split to evaluate on", dataset.describe(), manifest.eval.split.name()));
    }
    log.line(&format!("evaluating {file} on the {} split", manifest.eval.split.name()));
    let info = CheckpointInfo {
        path: ck_path.display().to_string(),
        variant: Some(ck.header.model.variant),
        epoch: ck.header.epoch,
        trained_on: ck.header.data.scenarios.clone(),
    };
    let evaluating = Instant::now();
    let evaluation = crate::eval::evaluate(&ck.generator, &ck.header.model, info, &req, &device, |_| {});
    phases.evaluation = evaluating.elapsed().as_secs_f64();
    let o = evaluation.report.overall;
    log.line(&format!("S1 {:.3} S2 {:.3} S3 {:.3} on {} samples", o.s1, o.s2, o.s3, evaluation.report.samples.len()));
    write_json(&run_dir.join("eval.json"), &evaluation.report)
}

/// One line of `behave sweep run`'s progress.
#[derive(Clone, Debug)]
pub struct LocalResult {
    pub name: String,
    pub state: RunState,
    pub seconds: f64,
    pub overall: Option<Summary>,
}

/// Runs every unfinished run of the sweep in `dir` here, `jobs` at a time, each as its own
/// process (`exe sweep task DIR INDEX`: the same task a Slurm array task runs). `report` hears
/// each run as it ends. Returns all runs' results in manifest order.
pub fn run_local(dir: &Path, jobs: usize, exe: &Path, mut report: impl FnMut(usize, usize, &LocalResult)) -> Result<Vec<LocalResult>> {
    let manifest = Manifest::read(dir)?;
    let todo: Vec<usize> = manifest.runs.iter().filter(|r| !run_state(&manifest.run_dir(dir, r)).is_done()).map(|r| r.index).collect();
    let mut results: Vec<Option<LocalResult>> = vec![None; manifest.runs.len()];
    let mut queue = todo.iter().copied();
    let mut running: Vec<(usize, std::process::Child, Instant)> = Vec::new();
    let mut finished = 0usize;
    loop {
        while running.len() < jobs.max(1) {
            let Some(i) = queue.next() else { break };
            let child = std::process::Command::new(exe)
                .arg("sweep")
                .arg("task")
                .arg(dir)
                .arg(i.to_string())
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .map_err(|source| SweepError::io(exe, "cannot start", source))?;
            running.push((i, child, Instant::now()));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            let done = running[k].1.try_wait().map_err(|source| SweepError::io(exe, "cannot wait for a task", source))?;
            let Some(status) = done else {
                k += 1;
                continue;
            };
            let (i, _, t0) = running.swap_remove(k);
            let spec = &manifest.runs[i];
            let rdir = manifest.run_dir(dir, spec);
            let mut state = run_state(&rdir);
            if !status.success() && !matches!(state, RunState::Failed { .. } | RunState::Done) {
                // The task died without a word (a signal, a crash): its own log says the rest.
                let error = match status.code() {
                    Some(c) => format!("the task exited with code {c}"),
                    None => "the task was killed by a signal".to_string(),
                };
                let tail = log_tail(&rdir, 10);
                if RunLock::is_held(&rdir) {
                    // Another task has it: leave its folder alone.
                    state = RunState::Failed { error: format!("{error}: another task is running this run"), log_tail: tail };
                } else {
                    let ended = Ended {
                        state: "failed".into(),
                        error: Some(error.clone()),
                        log_tail: tail.clone(),
                        seconds: t0.elapsed().as_secs_f64(),
                        training_seconds: 0.0,
                        evaluation_seconds: 0.0,
                    };
                    write_json(&rdir.join("state.json"), &ended)?;
                    state = RunState::Failed { error, log_tail: tail };
                }
            }
            let overall = read_report(&rdir).ok().map(|r| r.overall);
            let r = LocalResult { name: spec.name.clone(), state, seconds: t0.elapsed().as_secs_f64(), overall };
            finished += 1;
            report(finished, todo.len(), &r);
            results[i] = Some(r);
        }
    }
    Ok(manifest
        .runs
        .iter()
        .enumerate()
        .map(|(i, spec)| {
            results[i].take().unwrap_or_else(|| {
                let rdir = manifest.run_dir(dir, spec);
                LocalResult {
                    name: spec.name.clone(),
                    state: run_state(&rdir),
                    seconds: 0.0,
                    overall: read_report(&rdir).ok().map(|r| r.overall),
                }
            })
        })
        .collect())
}

fn read_report(run_dir: &Path) -> Result<Report> {
    let path = run_dir.join("eval.json");
    let text = std::fs::read_to_string(&path).map_err(|source| SweepError::io(&path, "cannot read", source))?;
    serde_json::from_str(&text).map_err(|e| invalid!("{}: not an evaluation report: {e}", path.display()))
}

/// One run in `behave sweep collect --json`.
#[derive(Clone, Debug, Serialize)]
pub struct CollectedRun {
    pub name: String,
    pub state: String,
    pub variant: Variant,
    pub scenarios: Vec<String>,
    pub preset: Preset,
    pub seed: u64,
    pub settings: Option<String>,
    /// The model's overall row (S1, S2, S3, their parts, …); absent until the run is done.
    pub overall: Option<Summary>,
    /// The model's per-scenario rows.
    pub per_scenario: Option<std::collections::BTreeMap<String, Summary>>,
    pub epoch: Option<usize>,
}

/// What `behave sweep collect` gathered.
pub struct Collected {
    pub name: String,
    pub runs: Vec<CollectedRun>,
    /// The finished runs, as `behave compare` takes them.
    pub entries: Vec<crate::compare::Entry>,
}

impl Collected {
    /// The runs that are not done, with their state.
    pub fn unfinished(&self) -> Vec<(&str, &str)> {
        self.runs.iter().filter(|r| r.state != "done").map(|r| (r.name.as_str(), r.state.as_str())).collect()
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({ "sweep": self.name, "runs": self.runs })
    }
}

/// Gathers the finished runs' evaluations (and training logs) of the sweep in `dir`.
pub fn collect(dir: &Path) -> Result<Collected> {
    let manifest = Manifest::read(dir)?;
    let mut runs = Vec::new();
    let mut entries = Vec::new();
    for spec in &manifest.runs {
        let rdir = manifest.run_dir(dir, spec);
        let state = run_state(&rdir);
        let report = if state.is_done() { Some(read_report(&rdir)?) } else { None };
        if let Some(r) = &report {
            let log_path = rdir.join("train.jsonl");
            let log = if log_path.exists() { crate::compare::read_log(&log_path)? } else { Vec::new() };
            entries.push(crate::compare::Entry { label: spec.name.clone(), report: r.clone(), log });
        }
        runs.push(CollectedRun {
            name: spec.name.clone(),
            state: state.name().to_string(),
            variant: spec.variant,
            scenarios: spec.scenarios.clone(),
            preset: spec.preset,
            seed: spec.seed,
            settings: spec.settings.clone(),
            overall: report.as_ref().map(|r| r.overall),
            per_scenario: report.as_ref().map(|r| r.scenarios.clone()),
            epoch: report.as_ref().map(|r| r.checkpoint.epoch),
        });
    }
    Ok(Collected { name: manifest.name, runs, entries })
}
