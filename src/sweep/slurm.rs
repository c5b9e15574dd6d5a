//! A sweep as a Slurm job array: the job script (one array task per unfinished run, each
//! `behave sweep task DIR INDEX`), its submission with `sbatch`, and the queue's view of it
//! (`squeue`). Every path that goes into the script is quoted for the shell, so a folder named
//! with spaces, quotes, `$(…)` or a newline runs like any other and executes nothing; the
//! options go to `sbatch` as arguments, never through a shell.

use std::collections::BTreeMap;
use std::io::Write;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};

use super::{Result, SweepError, invalid};
use serde::{Deserialize, Serialize};

use super::{Manifest, RunState, run_state};

/// `s` as one shell word: in single quotes, each `'` written as `'\''`. Nothing inside single
/// quotes is special to the shell (not `$`, `` ` ``, `\`, `"` nor a newline), so the word is
/// exactly these bytes.
pub fn shell_quote(s: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(s.len() + 2);
    out.push(b'\'');
    for &b in s {
        if b == b'\'' {
            out.extend_from_slice(b"'\\''");
        } else {
            out.push(b);
        }
    }
    out.push(b'\'');
    out
}

/// Where and how the array runs (`sbatch` options).
#[derive(Clone, Debug, Default)]
pub struct Resources {
    pub partition: Option<String>,
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    pub gpus_per_task: Option<u32>,
}

/// The job script: every array task runs the run whose index is its array index.
pub fn job_script(dir: &Path, behave: &Path) -> Vec<u8> {
    let d = shell_quote(dir.as_os_str().as_bytes());
    let b = shell_quote(behave.as_os_str().as_bytes());
    let mut s: Vec<u8> = Vec::new();
    s.extend_from_slice(
        b"#!/bin/bash\n\
# Written by `behave sweep submit`: one array task per run of the sweep; the array index is the\n\
# run's index in sweep.json. Every path below is quoted for the shell.\n\
set -eu\n\
# Training's threads follow the task's CPUs.\n\
if [ -n \"${SLURM_CPUS_PER_TASK:-}\" ]; then export RAYON_NUM_THREADS=\"$SLURM_CPUS_PER_TASK\"; fi\n\
cd -- ",
    );
    s.extend_from_slice(&d);
    s.extend_from_slice(b"\nexec ");
    s.extend_from_slice(&b);
    s.extend_from_slice(b" sweep task ");
    s.extend_from_slice(&d);
    s.extend_from_slice(b" \"$SLURM_ARRAY_TASK_ID\"\n");
    s
}

/// One `sbatch` of the sweep, as recorded in `slurm/submissions.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    pub job_id: String,
    pub indices: Vec<usize>,
    pub script: String,
}

fn submissions_path(dir: &Path) -> PathBuf {
    dir.join("slurm").join("submissions.jsonl")
}

pub fn submissions(dir: &Path) -> Vec<Submission> {
    std::fs::read_to_string(submissions_path(dir)).unwrap_or_default().lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// Whether `program` is on the PATH.
pub fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(program).is_file()))
}

/// What Slurm's accounting says of each run index's latest array task (`COMPLETED`,
/// `CANCELLED by 0`, `TIMEOUT`, `FAILED`, …), where `sacct` works (clusters without accounting
/// storage answer nothing).
pub fn accounting(dir: &Path) -> BTreeMap<usize, String> {
    let subs = submissions(dir);
    let mut states = BTreeMap::new();
    if subs.is_empty() || !on_path("sacct") {
        return states;
    }
    let ids: Vec<&str> = subs.iter().map(|s| s.job_id.as_str()).collect();
    let Ok(out) = std::process::Command::new("sacct").args(["-n", "-P", "-X", "-o", "JobID,State", "-j", &ids.join(",")]).output() else {
        return states;
    };
    if !out.status.success() {
        return states;
    }
    // Submissions in order: a later job's state of the same run replaces an earlier one's.
    let mut by_job: BTreeMap<(usize, usize), String> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((id, state)) = line.split_once('|') else { continue };
        let Some((job, task)) = id.split_once('_') else { continue };
        let (Some(k), Ok(i)) = (subs.iter().position(|s| s.job_id == job), task.parse::<usize>()) else { continue };
        by_job.insert((k, i), state.trim().to_string());
    }
    for ((_, i), state) in by_job {
        states.insert(i, state);
    }
    states
}

/// The queue's state of each run index of this sweep's submissions (`PENDING`, `RUNNING`, …);
/// runs the queue does not list are absent. `None` when `squeue` cannot be asked.
pub fn queue(dir: &Path) -> Option<BTreeMap<usize, String>> {
    let subs = submissions(dir);
    if subs.is_empty() {
        return Some(BTreeMap::new());
    }
    if !on_path("squeue") {
        return None;
    }
    let ids: Vec<&str> = subs.iter().map(|s| s.job_id.as_str()).collect();
    let out = std::process::Command::new("squeue").args(["-h", "-r", "-o", "%F|%K|%T", "-j", &ids.join(",")]).output().ok()?;
    // squeue fails for job ids it has forgotten; that only means none of them is queued.
    let text = String::from_utf8_lossy(&out.stdout);
    let mut states = BTreeMap::new();
    for line in text.lines() {
        let mut parts = line.trim().split('|');
        let (Some(_job), Some(task), Some(state)) = (parts.next(), parts.next(), parts.next()) else { continue };
        if let Ok(i) = task.parse::<usize>() {
            states.insert(i, state.to_string());
        }
    }
    Some(states)
}

/// What `submit` did.
pub struct Submitted {
    pub job_id: Option<String>,
    pub indices: Vec<usize>,
    /// Runs left out because the queue already has them.
    pub queued: Vec<usize>,
    pub script: PathBuf,
}

/// Writes the job script for every run that is neither done nor in the queue and submits it
/// with `sbatch` (found on the PATH). Nothing is submitted when every run is done or queued.
pub fn submit(dir: &Path, behave: &Path, res: &Resources) -> Result<Submitted> {
    let manifest = Manifest::read(dir)?;
    if !on_path("sbatch") {
        return Err(invalid!(
            "sbatch is not on the PATH: `behave sweep submit` needs a Slurm cluster's commands (run the sweep here with `behave sweep run {}`)",
            dir.display()
        ));
    }
    let dir = std::fs::canonicalize(dir).map_err(|source| SweepError::io(dir, "cannot resolve", source))?;
    let behave = std::fs::canonicalize(behave).map_err(|source| SweepError::io(behave, "cannot resolve", source))?;
    let queued_now = queue(&dir).unwrap_or_default();
    let mut indices = Vec::new();
    let mut queued = Vec::new();
    for r in &manifest.runs {
        if run_state(&manifest.run_dir(&dir, r)) == RunState::Done {
            continue;
        }
        if queued_now
            .get(&r.index)
            .is_some_and(|s| matches!(s.as_str(), "PENDING" | "RUNNING" | "CONFIGURING" | "REQUEUED" | "RESIZING" | "SUSPENDED"))
        {
            queued.push(r.index);
        } else {
            indices.push(r.index);
        }
    }
    let slurm_dir = dir.join("slurm");
    std::fs::create_dir_all(&slurm_dir).map_err(|source| SweepError::io(&slurm_dir, "cannot create folder", source))?;
    let n = submissions(&dir).len() + 1;
    let script = slurm_dir.join(format!("job-{n}.sh"));
    if indices.is_empty() {
        return Ok(Submitted { job_id: None, indices, queued, script });
    }
    let text = job_script(&dir, &behave);
    crate::fsutil::write_atomically(&script, |w| w.write_all(&text)).map_err(|source| SweepError::io(&script, "cannot write", source))?;
    let list = indices.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",");
    let mut cmd = std::process::Command::new("sbatch");
    cmd.arg("--parsable")
        .arg(format!("--job-name=behave-{}", manifest.name))
        .arg(format!("--array={list}"))
        .arg("--chdir")
        .arg(&dir)
        // Relative to --chdir, so the folder's name never meets sbatch's %-patterns.
        .arg("--output=slurm/%A_%a.out")
        .arg("--open-mode=append");
    if let Some(p) = &res.partition {
        cmd.arg(format!("--partition={p}"));
    }
    if let Some(t) = &res.time {
        cmd.arg(format!("--time={t}"));
    }
    if let Some(c) = res.cpus_per_task {
        cmd.arg(format!("--cpus-per-task={c}"));
    }
    if let Some(g) = res.gpus_per_task {
        cmd.arg(format!("--gpus-per-task={g}"));
    }
    cmd.arg(&script).stdin(std::process::Stdio::null());
    let out = cmd.output().map_err(|source| SweepError::io(Path::new("sbatch"), "cannot run", source))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(invalid!("sbatch refused the job: {}", err.trim().replace('\n', " ")));
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let job_id = stdout.trim().split(';').next().unwrap_or("").trim().to_string();
    if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
        return Err(invalid!("sbatch answered `{}`, not a job id", stdout.trim()));
    }
    let record = Submission { job_id: job_id.clone(), indices: indices.clone(), script: script.display().to_string() };
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(submissions_path(&dir))
        .map_err(|source| SweepError::io(submissions_path(&dir), "cannot write", source))?;
    let line = serde_json::to_string(&record).map_err(std::io::Error::other);
    line.and_then(|l| writeln!(f, "{l}"))
        .and_then(|()| f.sync_data())
        .map_err(|source| SweepError::io(submissions_path(&dir), "cannot write", source))?;
    Ok(Submitted { job_id: Some(job_id), indices, queued, script })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_survives_the_shell() {
        // What bash makes of each quoted word is exactly the original bytes.
        let words: [&[u8]; 6] = [b"plain", b"a b'c\"$(touch pwned)", b"new\nline", b"`x` $HOME \\ '' *", b"", "ü\u{2028}".as_bytes()];
        let dir = tempfile::tempdir().unwrap();
        for w in words {
            let mut script = b"printf %s ".to_vec();
            script.extend(shell_quote(w));
            let out = std::process::Command::new("bash")
                .arg("-c")
                .arg(std::ffi::OsStr::from_bytes(&script))
                .current_dir(dir.path())
                .output()
                .unwrap();
            assert_eq!(out.stdout, w, "{:?}", String::from_utf8_lossy(w));
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing was executed");
    }

    #[test]
    fn the_job_script_names_the_folder_and_binary_as_single_words() {
        let s = job_script(Path::new("/x/a b'c\"$(touch pwned)"), Path::new("/bin/be have"));
        let s = String::from_utf8(s).unwrap();
        assert!(s.contains("cd -- '/x/a b'\\''c\"$(touch pwned)'\n"), "{s}");
        assert!(s.contains("exec '/bin/be have' sweep task '/x/a b'\\''c\"$(touch pwned)' \"$SLURM_ARRAY_TASK_ID\"\n"), "{s}");
        let out = std::process::Command::new("bash").arg("-n").arg("-c").arg(&s).output().unwrap();
        assert!(out.status.success(), "bash -n: {}", String::from_utf8_lossy(&out.stderr));
    }
}
