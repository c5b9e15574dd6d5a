//! `behave sweep` end to end on the embedded synthetic set: the shipped sweeps plan the paper's
//! grids; bad sweep files are one-line errors; a run killed mid-training resumes (from the
//! previous checkpoint when the last is damaged) and ends with the weights of a run never
//! interrupted; and a 2 × 2 sweep submitted to a real single-node Slurm (Debian's slurm-wlm and
//! munge, started by tests/slurm/cluster.sh), with one array task cancelled mid-run and the
//! sweep submitted again, collects the same table as the same sweep run here — from a folder
//! whose name would run a command if it were ever pasted into a shell unquoted.
//!
//! The Slurm test needs root and `slurmctld`/`slurmd`/`munged`; without them it is skipped,
//! unless BEHAVE_REQUIRE_SLURM=1 (set by .ci/run), which makes their absence a failure.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn behave_cmd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_behave"));
    c.env("BURN_DEVICE", "flex");
    c
}

fn behave<S: AsRef<OsStr>>(args: &[S]) -> Output {
    behave_cmd().args(args).output().unwrap()
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "stdout: {}\nstderr: {}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
}

fn one_line_error(o: Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(needle), "wanted {needle:?} in: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sweeps").join(name)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// A sweep of the tiny preset: `variants` × `seeds`, 3 epochs of 4 batches, evaluated beside
/// stand-still only (the other baselines take longer and are tested elsewhere).
fn tiny_sweep(dir: &Path, variants: &[&str], seeds: &[u64]) -> PathBuf {
    let p = dir.join("tiny.toml");
    let v: Vec<String> = variants.iter().map(|v| format!("\"{v}\"")).collect();
    let s: Vec<String> = seeds.iter().map(|s| s.to_string()).collect();
    std::fs::write(
        &p,
        format!(
            "name = \"tiny\"\n[grid]\nvariants = [{}]\nscenarios = [\"all\"]\npresets = [\"tiny\"]\nseeds = [{}]\n[set]\nepochs = 3\n[eval]\nbaselines = [\"stand-still\"]\n",
            v.join(", "),
            s.join(", ")
        ),
    )
    .unwrap();
    p
}

/// Waits until `f` holds, or fails after `secs`.
fn wait_for(secs: u64, what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < Duration::from_secs(secs), "timed out after {secs} s waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// What a collected table says of each run, without paths and timings.
fn table(collect_json: &Path) -> Vec<(String, String, serde_json::Value, serde_json::Value)> {
    let v = json(collect_json);
    v["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["name"].as_str().unwrap().to_string(),
                r["state"].as_str().unwrap().to_string(),
                r["overall"].clone(),
                r["per_scenario"].clone(),
            )
        })
        .collect()
}

#[test]
fn the_shipped_sweeps_plan_the_papers_grids() {
    let dir = tempfile::tempdir().unwrap();
    let fig7 = dir.path().join("fig7");
    let out = ok(behave(&[
        OsStr::new("sweep"),
        OsStr::new("plan"),
        shipped("fig7.toml").as_os_str(),
        OsStr::new("--out"),
        fig7.as_os_str(),
        OsStr::new("--set"),
        OsStr::new("epochs=1"),
    ]));
    assert!(out.contains("planned 5 runs"), "{out}");
    let m = json(&fig7.join("sweep.json"));
    let names: Vec<&str> = m["runs"].as_array().unwrap().iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["full-all-quick-s1", "original-gan-all-quick-s1", "no-gan-all-quick-s1", "user-3d-all-quick-s1", "robot-3d-all-quick-s1"]
    );
    for r in m["runs"].as_array().unwrap() {
        assert_eq!(r["train"]["epochs"], 1, "--set applies to every run");
        assert_eq!(r["train"]["lr_generator"], 1e-3, "the quick preset's other settings stay");
        assert!(fig7.join("runs").join(r["name"].as_str().unwrap()).is_dir());
    }
    assert!(fig7.join("sweep.toml").exists());

    let t3 = dir.path().join("table3");
    ok(behave(&[OsStr::new("sweep"), OsStr::new("plan"), shipped("table3.toml").as_os_str(), OsStr::new("--out"), t3.as_os_str()]));
    let m = json(&t3.join("sweep.json"));
    let runs = m["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 8, "seven single-behaviour runs and one on all scenarios");
    assert_eq!(runs[0]["scenarios"], serde_json::json!(["A001"]));
    assert_eq!(runs[7]["name"], "full-all-quick-s1");
    assert_eq!(runs[7]["scenarios"], serde_json::json!([]));

    // Nothing has run: status says pending; collect names every run as unfinished and succeeds.
    let status = ok(behave(&[OsStr::new("sweep"), OsStr::new("status"), t3.as_os_str()]));
    assert_eq!(status.matches("pending").count(), 8, "{status}");
    let cj = dir.path().join("c.json");
    let out = ok(behave(&[OsStr::new("sweep"), OsStr::new("collect"), t3.as_os_str(), OsStr::new("--json"), cj.as_os_str()]));
    assert!(out.contains("0 of 8 runs finished") && out.contains("full-A005-quick-s1 (pending)"), "{out}");
    assert!(table(&cj).iter().all(|(_, state, overall, _)| state == "pending" && overall.is_null()));
}

#[test]
fn bad_sweeps_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let plan = |text: &str| {
        let f = dir.path().join("bad.toml");
        std::fs::write(&f, text).unwrap();
        behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), out.as_os_str()])
    };
    one_line_error(plan("[grid]\nvariants = [\"full\", \"ful\"]\n"), "bad.toml: grid.variants: unknown value `ful`");
    one_line_error(
        plan("[grid]\nvariants = [\"full\"]\n[set]\nlearning_rate = 1\n"),
        "bad.toml: set.learning_rate: unknown training setting",
    );
    one_line_error(plan("[grid]\nvariants = [\"full\"]\nscenarios = [\"A042\"]\n"), "bad.toml: grid.scenarios: A042 is not in");
    one_line_error(plan("[grid]\nvariants = [\"full\"]\nvariant = \"x\"\n"), "bad.toml: line 3: unknown field `variant`");
    one_line_error(plan("[grid\n"), "bad.toml: line 1:");
    assert!(!out.exists(), "nothing planned from a bad file");
    let f = tiny_sweep(dir.path(), &["full"], &[1]);
    one_line_error(
        behave(&[
            OsStr::new("sweep"),
            OsStr::new("plan"),
            f.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
            OsStr::new("--set"),
            OsStr::new("epochz=1"),
        ]),
        "--set.epochz: unknown training setting",
    );
    ok(behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), out.as_os_str()]));
    one_line_error(
        behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), out.as_os_str()]),
        "a sweep is already planned here",
    );
    one_line_error(behave(&[OsStr::new("sweep"), OsStr::new("task"), out.as_os_str(), OsStr::new("7")]), "there is no run 7");
    one_line_error(behave(&[OsStr::new("sweep"), OsStr::new("status"), dir.path().as_os_str()]), "not a sweep folder");
    // No Slurm on the PATH: one line, nothing written.
    let empty = dir.path().join("no-slurm");
    std::fs::create_dir(&empty).unwrap();
    let o = behave_cmd().args([OsStr::new("sweep"), OsStr::new("submit"), out.as_os_str()]).env("PATH", &empty).output().unwrap();
    one_line_error(o, "sbatch is not on the PATH");
    assert!(!out.join("slurm").exists());
}

#[test]
fn a_killed_run_resumes_past_a_damaged_checkpoint_and_ends_as_if_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let f = tiny_sweep(dir.path(), &["full"], &[3]);
    let (a, b) = (dir.path().join("straight"), dir.path().join("killed"));
    for d in [&a, &b] {
        ok(behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), d.as_os_str()]));
    }
    let run = |d: &Path| d.join("runs/full-all-tiny-s3");
    // The reference: run straight through, here.
    let out = ok(behave(&[OsStr::new("sweep"), OsStr::new("run"), a.as_os_str()]));
    assert!(out.contains("[1/1] full-all-tiny-s3: done") && out.contains("1/1 runs done"), "{out}");
    // The other: killed (SIGKILL, as a lost node) after its second epoch, while a second task
    // for the same run is refused; then its last checkpoint damaged.
    let mut child = behave_cmd()
        .args([OsStr::new("sweep"), OsStr::new("task"), b.as_os_str(), OsStr::new("0")])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let last = run(&b).join("last.ckpt");
    wait_for(300, "two epochs", || behave::model::checkpoint::read_header(&last).is_ok_and(|h| h.epoch >= 2));
    one_line_error(behave(&[OsStr::new("sweep"), OsStr::new("task"), b.as_os_str(), OsStr::new("0")]), "another task is running this run");
    child.kill().unwrap();
    child.wait().unwrap();
    let status = ok(behave(&[OsStr::new("sweep"), OsStr::new("status"), b.as_os_str()]));
    assert!(status.contains("interrupted"), "{status}");
    let mut bytes = std::fs::read(&last).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&last, &bytes).unwrap();
    let resumed = behave(&[OsStr::new("sweep"), OsStr::new("task"), b.as_os_str(), OsStr::new("0")]);
    let said = ok(resumed);
    assert!(said.contains("corrupted checkpoint") && said.contains("resuming from") && said.contains("last.prev.ckpt"), "{said}");
    // Same weights at the end as the uninterrupted run: the same evaluation, number for number.
    let (ra, rb) = (json(&run(&a).join("eval.json")), json(&run(&b).join("eval.json")));
    assert_eq!(ra["overall"], rb["overall"]);
    assert_eq!(ra["scenarios"], rb["scenarios"]);
    assert_eq!(std::fs::read_to_string(run(&b).join("train.jsonl")).unwrap().lines().count(), 3, "one log line per epoch");
    // Finished runs are skipped.
    let again = ok(behave(&[OsStr::new("sweep"), OsStr::new("run"), b.as_os_str()]));
    assert!(again.contains("1/1 runs done") && !again.contains("[1/1]"), "{again}");
}

#[test]
fn a_failed_run_is_marked_with_its_error_and_log_and_retried() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("wild.toml");
    // An absurd learning rate: the losses explode in the first epoch.
    std::fs::write(
        &f,
        "name = \"wild\"\n[grid]\nvariants = [\"no-gan\"]\npresets = [\"tiny\"]\n[set]\nlr_generator = 1e30\n[eval]\nbaselines = []\n",
    )
    .unwrap();
    let d = dir.path().join("s");
    ok(behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), d.as_os_str()]));
    let o = behave(&[OsStr::new("sweep"), OsStr::new("run"), d.as_os_str()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("[1/1] no-gan-all-tiny-s1: failed") && stderr.contains("diverged"), "{stderr}");
    assert!(stderr.trim_end().lines().last().unwrap().contains("1 run(s) failed: no-gan-all-tiny-s1"), "{stderr}");
    let state = json(&d.join("runs/no-gan-all-tiny-s1/state.json"));
    assert_eq!(state["state"], "failed");
    assert!(state["error"].as_str().unwrap().contains("diverged at epoch 1"), "{state}");
    let tail: Vec<&str> = state["log_tail"].as_array().unwrap().iter().map(|l| l.as_str().unwrap()).collect();
    assert!(tail.first().unwrap().starts_with("task 0 of sweep wild") && tail.last().unwrap().starts_with("error: "), "{tail:?}");
    let status = ok(behave(&[OsStr::new("sweep"), OsStr::new("status"), d.as_os_str()]));
    assert!(status.contains("failed") && status.contains("diverged"), "{status}");
    // Run again: the failed run is retried (and fails the same way).
    let again = behave(&[OsStr::new("sweep"), OsStr::new("run"), d.as_os_str()]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("[1/1] no-gan-all-tiny-s1: failed"));
    assert_eq!(std::fs::read_to_string(d.join("runs/no-gan-all-tiny-s1/task.log")).unwrap().matches("task 0 of sweep wild").count(), 2);
}

/// The single-node cluster of tests/slurm/cluster.sh, stopped (by its pid files) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: PathBuf) -> Cluster {
        std::fs::create_dir_all(&dir).unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/slurm/cluster.sh");
        let o = Command::new("bash").arg(&script).arg("start").arg(&dir).output().unwrap();
        assert!(o.status.success(), "cluster.sh start: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        let conf = dir.join("slurm.conf");
        Cluster { dir, conf }
    }

    fn cmd(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn queue_is_empty(&self, job: &str) -> bool {
        let o = self.cmd("squeue").args(["-h", "-r", "-j", job]).output().unwrap();
        String::from_utf8_lossy(&o.stdout).trim().is_empty()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/slurm/cluster.sh");
        let _ = Command::new("bash").arg(&script).arg("stop").arg(&self.dir).status();
    }
}

fn slurm_available() -> bool {
    let root = std::fs::read_to_string("/proc/self/status")
        .is_ok_and(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0")));
    root && ["slurmctld", "slurmd", "munged", "sbatch", "squeue", "scancel"].iter().all(|p| behave::sweep::slurm::on_path(p))
}

fn submit(cluster: &Cluster, dir: &Path) -> (Option<String>, String) {
    let o = cluster
        .cmd(env!("CARGO_BIN_EXE_behave"))
        .env("BURN_DEVICE", "flex")
        .args([OsStr::new("sweep"), OsStr::new("submit"), dir.as_os_str(), OsStr::new("--cpus-per-task"), OsStr::new("1")])
        .output()
        .unwrap();
    let out = ok(o);
    let id = out.split("submitted job ").nth(1).and_then(|s| s.split(':').next()).map(str::to_string);
    (id, out)
}

#[test]
fn a_sweep_on_slurm_survives_a_cancelled_task_and_collects_the_local_table() {
    if !slurm_available() {
        crate::support::skip_without(
            "BEHAVE_REQUIRE_SLURM",
            "no Slurm here (slurmctld, slurmd, munged, sbatch as root: scripts/setup installs them)",
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let f = tiny_sweep(tmp.path(), &["full", "no-gan"], &[1, 2]);

    // The reference: the same sweep run here.
    let local = tmp.path().join("local");
    ok(behave(&[OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), local.as_os_str()]));
    let out = ok(behave(&[OsStr::new("sweep"), OsStr::new("run"), local.as_os_str(), OsStr::new("--jobs"), OsStr::new("2")]));
    assert!(out.contains("4/4 runs done"), "{out}");
    let local_json = tmp.path().join("local.json");
    ok(behave(&[OsStr::new("sweep"), OsStr::new("collect"), local.as_os_str(), OsStr::new("--json"), local_json.as_os_str()]));

    // On Slurm, from a folder whose name is a shell injection if pasted unquoted.
    let cluster = Cluster::start(tmp.path().join("cluster"));
    let work = tmp.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let dir = work.join("a b'c\"$(touch pwned)");
    let plan = behave_cmd()
        .current_dir(&work)
        .args([OsStr::new("sweep"), OsStr::new("plan"), f.as_os_str(), OsStr::new("--out"), dir.as_os_str()])
        .output()
        .unwrap();
    ok(plan);
    let (job, out) = submit(&cluster, &dir);
    let job = job.unwrap_or_else(|| panic!("no job id in: {out}"));
    assert!(out.contains("4 array task(s) 0,1,2,3"), "{out}");
    // Cancel the first array task once it is past its first epoch (and not done).
    let run0 = dir.join("runs/full-all-tiny-s1");
    wait_for(600, "task 0's first epoch", || behave::model::checkpoint::read_header(&run0.join("last.ckpt")).is_ok_and(|h| h.epoch >= 1));
    let o = cluster.cmd("scancel").arg(format!("{job}_0")).output().unwrap();
    assert!(o.status.success(), "scancel: {}", String::from_utf8_lossy(&o.stderr));
    wait_for(900, "the first job to leave the queue", || cluster.queue_is_empty(&job));
    let status =
        ok(cluster.cmd(env!("CARGO_BIN_EXE_behave")).args([OsStr::new("sweep"), OsStr::new("status"), dir.as_os_str()]).output().unwrap());
    assert!(status.contains("full-all-tiny-s1") && status.contains("interrupted") && status.contains("3/4 done"), "{status}");

    // Submitted again: only the cancelled run goes; it resumes from its last checkpoint.
    let (job2, out) = submit(&cluster, &dir);
    let job2 = job2.unwrap_or_else(|| panic!("no job id in: {out}"));
    assert!(out.contains("1 array task(s) 0 "), "{out}");
    wait_for(900, "the second job", || cluster.queue_is_empty(&job2));
    let log = std::fs::read_to_string(run0.join("task.log")).unwrap();
    assert!(log.contains("resuming after epoch"), "{log}");
    let (again, out) = submit(&cluster, &dir);
    assert!(again.is_none() && out.contains("nothing to submit"), "{out}");

    let slurm_json = tmp.path().join("slurm.json");
    let out = ok(behave(&[OsStr::new("sweep"), OsStr::new("collect"), dir.as_os_str(), OsStr::new("--json"), slurm_json.as_os_str()]));
    assert!(out.contains("4 of 4 runs finished"), "{out}");
    assert!(dir.join("collect/compare.md").exists() && dir.join("collect/metrics.png").exists());
    let (a, b) = (table(&local_json), table(&slurm_json));
    assert_eq!(a.len(), 4);
    assert!(b.iter().all(|r| r.1 == "done" && r.2["S1"].is_number()), "{b:?}");
    assert_eq!(a, b, "the table collected from Slurm is the local one");
    drop(cluster);

    // Nothing ran from the folder's name, anywhere.
    let mut stack = vec![tmp.path().to_path_buf(), std::env::current_dir().unwrap()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            assert_ne!(e.file_name(), "pwned", "{}", e.path().display());
            if e.file_type().unwrap().is_dir() && d.starts_with(tmp.path()) {
                stack.push(e.path());
            }
        }
    }
}
