//! A sweep's own cost, apart from training and evaluation: a task's overhead (the process,
//! the manifest, the lock, the data, the windows, the files: a task's wall time less what it
//! spent training and evaluating) over a few tiny runs, and `behave sweep collect` of 40
//! finished runs (tables, JSON and charts). `cargo bench --bench sweep`; prints medians.
//! Targets (issue 21): overhead under 1 s per task, collect of 40 runs under 5 s.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn behave(args: &[&std::ffi::OsStr]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_behave")).args(args).env("BURN_DEVICE", "flex").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let runs: usize = std::env::var("BEHAVE_BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bench.toml");
    let seeds: Vec<String> = (1..=runs).map(|s| s.to_string()).collect();
    std::fs::write(&file, format!("name = \"bench\"\n[grid]\nvariants = [\"full\"]\npresets = [\"tiny\"]\nseeds = [{}]\n[set]\nepochs = 1\nmax_batches = 1\n[eval]\nbaselines = [\"stand-still\"]\n", seeds.join(", "))).unwrap();
    let dir = tmp.path().join("sweep");
    behave(&["sweep".as_ref(), "plan".as_ref(), file.as_os_str(), "--out".as_ref(), dir.as_os_str()]);
    let mut overhead = Vec::new();
    for i in 0..runs {
        let t = Instant::now();
        behave(&["sweep".as_ref(), "task".as_ref(), dir.as_os_str(), i.to_string().as_ref()]);
        let wall = t.elapsed().as_secs_f64();
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(format!("runs/full-all-tiny-s{}/state.json", i + 1))).unwrap()).unwrap();
        let (train, eval) = (state["training_seconds"].as_f64().unwrap(), state["evaluation_seconds"].as_f64().unwrap());
        println!("task {i}: wall {wall:.2} s, training {train:.2} s, evaluation {eval:.2} s, overhead {:.2} s", wall - train - eval);
        overhead.push(wall - train - eval);
    }
    println!("task overhead (everything but training and evaluation): median {:.2} s over {runs} tasks", median(overhead));

    // 40 finished runs: the manifest repeats the first run's spec under 40 names, each folder a
    // copy of its finished folder (checkpoints left out: collect reads the report and the log).
    let big = tmp.path().join("forty");
    std::fs::create_dir_all(big.join("runs")).unwrap();
    let mut manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let first = manifest["runs"][0].clone();
    let src = dir.join("runs/full-all-tiny-s1");
    let mut list = Vec::new();
    for k in 0..40 {
        let mut r = first.clone();
        let name = format!("full-all-tiny-s{}", k + 1);
        r["index"] = k.into();
        r["name"] = name.clone().into();
        let d = big.join("runs").join(&name);
        std::fs::create_dir_all(&d).unwrap();
        for f in ["eval.json", "train.jsonl", "state.json", "run.json"] {
            std::fs::copy(src.join(f), d.join(f)).unwrap();
        }
        list.push(r);
    }
    manifest["runs"] = list.into();
    std::fs::write(big.join("sweep.json"), serde_json::to_string(&manifest).unwrap()).unwrap();
    let collect = |out: &Path| {
        let t = Instant::now();
        behave(&[
            "sweep".as_ref(),
            "collect".as_ref(),
            big.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--json".as_ref(),
            out.join("c.json").as_os_str(),
        ]);
        t.elapsed().as_secs_f64()
    };
    let times: Vec<f64> = (0..5).map(|k| collect(&tmp.path().join(format!("c{k}")))).collect();
    println!(
        "collect of 40 runs (tables, JSON, charts): median {:.2} s over 5 (all: {:?})",
        median(times.clone()),
        times.iter().map(|t| format!("{t:.2}")).collect::<Vec<_>>()
    );
}
