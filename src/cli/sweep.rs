//! `behave sweep`: plan, run, submit, watch and collect a sweep (see `crate::sweep`).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Subcommand;

use crate::sweep::{self, Manifest, RunState, slurm};

#[derive(Subcommand, Debug)]
pub enum SweepCommand {
    /// Plan a sweep: one run folder per combination of the file's grid, and a manifest.
    Plan {
        /// The sweep file (TOML), e.g. assets/sweeps/fig7.toml.
        file: PathBuf,
        /// The sweep folder to create.
        #[arg(long)]
        out: PathBuf,
        /// A training setting for every run, after the file's (repeatable), e.g. `--set epochs=1`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the unfinished runs here, JOBS at a time; finished runs are skipped, interrupted ones resume.
    Run {
        dir: PathBuf,
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Submit the unfinished runs to Slurm as one job array (sbatch).
    Submit {
        dir: PathBuf,
        #[arg(long)]
        partition: Option<String>,
        /// Time limit of each task (sbatch --time, e.g. 4:00:00).
        #[arg(long)]
        time: Option<String>,
        #[arg(long)]
        cpus_per_task: Option<u32>,
        #[arg(long)]
        gpus_per_task: Option<u32>,
        /// The behave binary the tasks run (default: this one; it must be visible to the nodes).
        #[arg(long)]
        behave: Option<PathBuf>,
    },
    /// Each run's state, from its folder and from the Slurm queue.
    Status {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// The paper's tables and charts from the finished runs (through `behave compare`'s output).
    Collect {
        dir: PathBuf,
        /// Output folder (default: DIR/collect).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write {"runs": [{"name", "state", "overall": {"S1", "S2", "S3", …}, …}]} here.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Run one run of a sweep (what each Slurm array task and `sweep run` call).
    Task { dir: PathBuf, index: usize },
}

pub fn run(cmd: SweepCommand) -> Result<()> {
    match cmd {
        SweepCommand::Plan { file, out, set } => {
            let m = sweep::plan(&file, &set, &out)?;
            println!("planned {} runs of sweep {} in {}", m.runs.len(), m.name, out.display());
            for r in &m.runs {
                println!("  {:>3}  {}", r.index, r.name);
            }
            Ok(())
        }
        SweepCommand::Run { dir, jobs } => {
            let exe = std::env::current_exe().context("cannot find this program's own binary")?;
            let manifest = Manifest::read(&dir)?;
            let started = std::time::Instant::now();
            let results = sweep::run_local(&dir, jobs, &exe, |k, n, r| {
                let detail = match &r.state {
                    RunState::Done => r.overall.map(|o| format!("S1 {:.3} S2 {:.3} S3 {:.3}", o.s1, o.s2, o.s3)).unwrap_or_default(),
                    RunState::Failed { error, .. } => error.clone(),
                    other => format!(
                        "epoch {}",
                        match other {
                            RunState::Interrupted { epoch } | RunState::Running { epoch } => *epoch,
                            _ => 0,
                        }
                    ),
                };
                eprintln!("[{k}/{n}] {}: {} in {:.1} s  {detail}", r.name, r.state.name(), r.seconds);
            })?;
            let done = results.iter().filter(|r| r.state.is_done()).count();
            let failed: Vec<&str> =
                results.iter().filter(|r| matches!(r.state, RunState::Failed { .. })).map(|r| r.name.as_str()).collect();
            eprintln!(
                "sweep {}: {done}/{} runs done, {} failed, in {:.1} s",
                manifest.name,
                results.len(),
                failed.len(),
                started.elapsed().as_secs_f64()
            );
            if !failed.is_empty() {
                bail!(
                    "{} run(s) failed: {} (see each run's task.log; `behave sweep run` again retries them)",
                    failed.len(),
                    failed.join(", ")
                );
            }
            if done < results.len() {
                bail!("{} run(s) did not finish", results.len() - done);
            }
            Ok(())
        }
        SweepCommand::Submit { dir, partition, time, cpus_per_task, gpus_per_task, behave } => {
            let exe = match behave {
                Some(b) => b,
                None => std::env::current_exe().context("cannot find this program's own binary")?,
            };
            let s = slurm::submit(&dir, &exe, &slurm::Resources { partition, time, cpus_per_task, gpus_per_task })?;
            if !s.queued.is_empty() {
                println!(
                    "{} run(s) already in the queue: {}",
                    s.queued.len(),
                    s.queued.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",")
                );
            }
            match s.job_id {
                Some(id) => println!(
                    "submitted job {id}: {} array task(s) {} ({})",
                    s.indices.len(),
                    s.indices.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(","),
                    s.script.display()
                ),
                None => println!("nothing to submit: every run is done or queued"),
            }
            Ok(())
        }
        SweepCommand::Status { dir, json } => status(&dir, json),
        SweepCommand::Collect { dir, out, json } => {
            let started = std::time::Instant::now();
            let c = sweep::collect(&dir)?;
            let out = out.unwrap_or_else(|| dir.join("collect"));
            let unfinished = c.unfinished();
            let mut notes = format!("Sweep **{}**: {} of {} runs finished.", c.name, c.entries.len(), c.runs.len());
            if !unfinished.is_empty() {
                notes.push_str(&format!(
                    " Not finished: {}.",
                    unfinished.iter().map(|(n, s)| format!("{n} ({s})")).collect::<Vec<_>>().join(", ")
                ));
            }
            eprintln!("{}", notes.replace("**", ""));
            if !c.entries.is_empty() {
                let files = crate::compare::write_with_notes(&out, &c.entries, &notes)?;
                print!("{}", crate::compare::markdown(&c.entries));
                for f in files {
                    eprintln!("wrote {}", f.display());
                }
            }
            if let Some(path) = json {
                crate::fsutil::write_atomically(&path, |w| {
                    serde_json::to_writer_pretty(&mut *w, &c.json()).map_err(std::io::Error::other)?;
                    writeln!(w)
                })
                .with_context(|| format!("{}: cannot write", path.display()))?;
            }
            eprintln!("collected {} runs in {:.2} s", c.runs.len(), started.elapsed().as_secs_f64());
            Ok(())
        }
        SweepCommand::Task { dir, index } => {
            static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
            sweep::task(&dir, index, &STOP)?;
            Ok(())
        }
    }
}

fn status(dir: &std::path::Path, json: bool) -> Result<()> {
    let m = Manifest::read(dir)?;
    let queue = slurm::queue(dir);
    let accounting = slurm::accounting(dir);
    let mut rows = Vec::new();
    for r in &m.runs {
        let state = sweep::run_state(&m.run_dir(dir, r));
        let (epoch, detail) = match &state {
            RunState::Running { epoch } | RunState::Interrupted { epoch } => (Some(*epoch), String::new()),
            RunState::Failed { error, log_tail } => {
                (None, format!("{error}{}", log_tail.last().map(|l| format!(" | {l}")).unwrap_or_default()))
            }
            _ => (None, String::new()),
        };
        let slurm_state = queue.as_ref().and_then(|q| q.get(&r.index).cloned()).or_else(|| accounting.get(&r.index).cloned());
        rows.push((r, state, epoch, detail, slurm_state));
    }
    let mut out = std::io::stdout().lock();
    if json {
        let v: Vec<serde_json::Value> = rows
            .iter()
            .map(|(r, s, e, d, q)| serde_json::json!({ "index": r.index, "name": r.name, "state": s.name(), "epoch": e, "epochs": r.train.epochs, "detail": d, "slurm": q }))
            .collect();
        serde_json::to_writer_pretty(&mut out, &serde_json::json!({ "sweep": m.name, "runs": v }))?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "sweep {} ({} runs) in {}", m.name, m.runs.len(), dir.display())?;
    writeln!(out, "{:>3}  {:<36} {:<12} {:>9}  {:<10} detail", "#", "run", "state", "epoch", "slurm")?;
    for (r, s, e, d, q) in &rows {
        let epoch = match (s, e) {
            (RunState::Done, _) => format!("{}/{}", r.train.epochs, r.train.epochs),
            (_, Some(e)) => format!("{e}/{}", r.train.epochs),
            _ => String::new(),
        };
        writeln!(out, "{:>3}  {:<36} {:<12} {:>9}  {:<10} {d}", r.index, r.name, s.name(), epoch, q.as_deref().unwrap_or("-"))?;
    }
    let done = rows.iter().filter(|r| r.1.is_done()).count();
    writeln!(out, "{done}/{} done{}", rows.len(), if queue.is_none() { " (squeue not available: the queue is not shown)" } else { "" })?;
    Ok(())
}
