//! `behave train` end to end on the paper-sized embedded set (a few batches; the default, three
//! times larger set only costs time here): the files of a run, refusing to overwrite, resuming,
//! averaging epochs (`behave average`), and stopping with the last good checkpoint on divergence.

use std::process::Command;

use behave::model::checkpoint;

fn behave(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_behave")).args(args).env("BURN_DEVICE", "flex").output().unwrap()
}

#[test]
fn a_run_writes_its_log_and_checkpoints_resumes_and_survives_divergence() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let base = ["train", "--data", "embedded:paper", "--out", out_s, "--quiet", "--set", "max_batches=2", "--set", "batch_size=32"];

    let first = behave(&[&base[..], &["--epochs", "1"]].concat());
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    for f in ["run.json", "train.jsonl", "last.ckpt", "best.ckpt"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let log = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert_eq!(line["epoch"], 1);
    assert!(line["validation_mse"].as_f64().unwrap().is_finite());
    let d_right = line["discriminator_accuracy"].as_f64().expect("D's accuracy is logged");
    assert!((0.0..=1.0).contains(&d_right), "{d_right}");
    let best = checkpoint::read_header(&out.join("best.ckpt")).unwrap();
    assert_eq!(best.epoch, 1);
    assert_eq!(best.data.train_windows, 6966, "trained on the set's training split");
    assert_eq!((best.data.selected_on.as_str(), best.data.validation_windows), ("validation", 877), "selected on its validation side");
    // The epoch's line carries the selection score and its parts.
    for k in ["validation_s", "recognised", "handshake_r", "selection"] {
        assert!(!line[k].is_null(), "{k} in {line}");
    }
    assert_eq!(best.sections.discriminator, 0, "best.ckpt is the generator alone");
    assert_eq!(best.data.train_recordings.len(), best.data.train_samples, "the training recordings are listed");
    assert!(best.data.train_recordings.iter().all(|k| k.contains(':')), "name:checksum");
    let engine = best.engine.as_ref().expect("the engine is recorded");
    assert!(engine.engine.contains("fused LSTM op") && engine.precision == "f32" && engine.threads >= 1, "{engine:?}");
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert!(run["engine"]["backend"].as_str().is_some_and(|b| b.starts_with("flex")), "{run}");
    // What it was trained on is refused by evaluation unless asked for.
    let ev = behave(&[
        "eval",
        "--checkpoint",
        out.join("best.ckpt").to_str().unwrap(),
        "--data",
        "embedded:paper",
        "--split",
        "train",
        "--no-baselines",
        "--no-recognition",
        "--quiet",
    ]);
    assert_eq!(ev.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&ev.stderr).contains("in the checkpoint's training data"), "{}", String::from_utf8_lossy(&ev.stderr));

    // The run is not overwritten by accident.
    let again = behave(&[&base[..], &["--epochs", "1"]].concat());
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    // Resume and extend.
    let resumed = behave(&[&base[..], &["--epochs", "2", "--resume"]].concat());
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    assert_eq!(std::fs::read_to_string(out.join("train.jsonl")).unwrap().lines().count(), 2);
    assert_eq!(checkpoint::read_header(&out.join("last.ckpt")).unwrap().epoch, 2);

    // The two epochs averaged: scored on the validation side, listed, not resumable; one file
    // alone, or a file that is no checkpoint, refused (variants that differ: checkpoint.rs).
    let averaged = dir.path().join("averaged.ckpt");
    let (prev, last) = (out.join("last.prev.ckpt"), out.join("last.ckpt"));
    let avg = behave(&[
        "average",
        prev.to_str().unwrap(),
        last.to_str().unwrap(),
        "--data",
        "embedded:paper",
        "--out",
        averaged.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&avg.stdout);
    assert!(avg.status.success(), "{}", String::from_utf8_lossy(&avg.stderr));
    assert!(stdout.contains("the mean of 2 checkpoints' weights, validation score"), "{stdout}");
    let h = checkpoint::load(&averaged, &burn::tensor::Device::flex(), None).unwrap();
    assert_eq!(h.header.averaged_from.iter().map(|f| f.epoch).collect::<Vec<_>>(), [1, 2]);
    assert!(h.header.validation.is_some_and(f64::is_finite) && !h.can_resume(), "{:?}", h.header.validation);
    let alone = behave(&["average", last.to_str().unwrap(), "--out", averaged.to_str().unwrap()]);
    assert_eq!(alone.status.code(), Some(2), "at least two files");
    let foreign = behave(&["average", last.to_str().unwrap(), "Cargo.toml", "--out", averaged.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&foreign.stderr);
    assert_eq!(foreign.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim_end(), "error: Cargo.toml: not a behave checkpoint");
    assert_eq!(checkpoint::read_header(&averaged).unwrap().averaged_from.len(), 2, "the earlier average is untouched");

    // An absurd learning rate makes the losses explode: training stops with a clear message and
    // the last good checkpoint (epoch 2) stays loadable.
    let wild = behave(
        &[
            &base[..],
            &["--epochs", "3", "--resume", "--set", "lr_generator=1e30", "--set", "lr_discriminator=1e30", "--set", "max_batches=6"],
        ]
        .concat(),
    );
    let stderr = String::from_utf8_lossy(&wild.stderr);
    assert_eq!(wild.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("diverged at epoch 3"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 2, "the start line and one error line: {stderr}");
    let last = checkpoint::load(&out.join("last.ckpt"), &burn::tensor::Device::flex(), None).unwrap();
    assert_eq!(last.header.epoch, 2);
}

#[test]
fn bad_training_options_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["train", "--out", o, "--set", "epochz=3"], "unknown setting `epochz`"),
        (vec!["train", "--out", o, "--set", "epochs"], "expected KEY=VALUE"),
        (vec!["train", "--out", o, "--scenarios", "A042"], "no samples of scenario"),
        (vec!["train", "--out", o, "--resume"], "last.ckpt"),
        (vec!["train", "--out", o, "--set", "batch_size=0", "--epochs", "1"], "training setting batch_size = 0: must be at least 1"),
        (vec!["train", "--out", o, "--set", "batch_size=99999999999"], "batch_size = 99999999999: must be at most 4096"),
        (vec!["train", "--out", o, "--set", "epochs=99999999999"], "epochs = 99999999999: must be at most 100000"),
        (vec!["train", "--out", o, "--set", "teacher_forcing=1.5"], "teacher_forcing = 1.5: must be a probability in [0, 1]"),
        (vec!["train", "--out", o, "--set", "lr_generator=-1e-3"], "lr_generator = -0.001: must be a positive number"),
        (vec!["train", "--out", o, "--set", "scenario_repeats={A005 = 0}"], "scenario_repeats.A005 = 0: must be 1 to 10"),
        (vec!["train", "--out", o, "--set", "position_weight=-1"], "position_weight = -1: must be zero or positive"),
        (vec!["train", "--out", o, "--variant", "robot-3d", "--set", "position_weight=10"], "the position term needs angles"),
        (vec!["train", "--out", o, "--user-window", "0"], "model: user window of 0 poses: must be 1 to 100"),
        (vec!["train", "--out", o, "--seed-motion", "5"], "must be less than n = 5"),
        (vec!["train", "--out", o, "--set", "energy_weight=5"], "energy_weight = 5: a deterministic generator"),
        (vec!["train", "--out", o, "--noise-dim", "300"], "latent noise of 300 dimensions: must be 0 (deterministic) to 256"),
        (vec!["train", "--out", o, "--noise-dim", "4", "--set", "energy_draws=1"], "energy_draws = 1: must be 2 to 16"),
    ] {
        let r = behave(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(!out.exists(), "{args:?}: nothing written");
    }
}

/// Counts that would run for days or fill the memory are refused by the command line itself.
#[test]
fn counts_beyond_their_bound_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let o = out.to_str().unwrap();
    for args in [
        vec!["synth", "--out", o, "--per-scenario", "99999999999"],
        vec!["bench", "--iters", "100000000"],
        vec!["classifier", "train", "--out", o, "--epochs", "0"],
    ] {
        let r = behave(&args);
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("must be 1 to"), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: nothing written");
    }
}

/// A generator that samples, end to end: trained a few batches with the energy score from the
/// bundled (deterministic) checkpoint, it generates K different draws named by its seed,
/// `behave eval --samples` scores them with the energy score beside the baselines and the
/// mean-plus-noise control, and a deterministic checkpoint refuses `--samples`.
#[test]
fn a_sampling_generator_trains_generates_draws_and_is_scored_by_the_energy_score() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("energy");
    let bundled = checkpoint::bundled_path();
    let run = behave(&[
        "train",
        "--data",
        "embedded:paper",
        "--init",
        bundled.to_str().unwrap(),
        "--noise-dim",
        "8",
        "--epochs",
        "1",
        "--quiet",
        "--set",
        "max_batches=2",
        "--set",
        "batch_size=24",
        "--set",
        "mse_weight=0",
        "--set",
        "energy_weight=5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let log = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(log.lines().next().unwrap()).unwrap();
    assert!(line["energy"].as_f64().is_some_and(|e| e > 0.0) && line["validation_energy"].as_f64().is_some_and(f64::is_finite), "{line}");
    let ck = out.join("best.ckpt");
    assert_eq!(checkpoint::read_header(&ck).unwrap().model.noise_dim, 8, "the latent's size is in the header");
    // Three draws of one sample under a seed, as JSON.
    let draws_of = |seed: &str, name: &str| -> serde_json::Value {
        let path = dir.path().join(name);
        let r = behave(&[
            "generate",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--data",
            "embedded:paper",
            "--sample",
            "P001A005S001",
            "--seed",
            seed,
            "--samples",
            "3",
            "--out",
            path.to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    };
    let doc = draws_of("4", "draws.json");
    let draws = doc["draws"].as_array().unwrap();
    assert_eq!((draws.len(), doc["samples"].as_u64(), doc["seed"].as_u64()), (3, Some(3), Some(4)));
    assert_eq!(draws[0]["frames"], doc["frames"], "draw 0 is the one in `frames`");
    assert_ne!(draws[1]["frames"], draws[2]["frames"]);
    assert!(doc["spread"].as_f64().is_some_and(|s| s > 0.0) && doc["energy_score"].as_f64().is_some());
    // The same seed, the same draws; another seed, others.
    assert_eq!(draws_of("4", "again.json")["draws"], doc["draws"]);
    assert_ne!(draws_of("5", "other.json")["draws"], doc["draws"]);
    let draws_file = dir.path().join("draws.json");
    let read = |p: &std::path::Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let report = dir.path().join("eval.json");
    let ev = behave(&[
        "eval",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--data",
        "embedded:paper",
        "--scenarios",
        "A005,A006",
        "--samples",
        "3",
        "--no-recognition",
        "--quiet",
        "--json",
        report.to_str().unwrap(),
    ]);
    assert!(ev.status.success(), "{}", String::from_utf8_lossy(&ev.stderr));
    let text = String::from_utf8_lossy(&ev.stdout);
    assert!(text.contains("energy score") && text.contains("mean-plus-noise"), "{text}");
    let r = read(&report);
    assert_eq!(r["sampling"]["samples"], 3);
    for key in ["energy_score", "spread"] {
        assert!(r["sampling"][key]["value"].as_f64().is_some() && r["sampling"][key]["ci"].is_array(), "{key}");
    }
    assert!(r["sampling"]["baselines"]["mean-plus-noise"]["spread"]["value"].as_f64().unwrap() > 0.0);
    let det = behave(&[
        "generate",
        "--data",
        "embedded:paper",
        "--sample",
        "P001A005S001",
        "--samples",
        "2",
        "--out",
        draws_file.to_str().unwrap(),
    ]);
    assert_eq!(det.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&det.stderr).contains("a deterministic checkpoint has one behaviour per input"));
}

/// A fine-tune from annotated failures: the windows overlapping the reviewed annotations are
/// weighted, the checkpoint records where it came from; another dataset's store, a tag nothing
/// has and a checkpoint of another variant are one-line errors with nothing written.
#[test]
fn a_fine_tune_learns_from_the_annotations_and_records_them() {
    let dir = tempfile::tempdir().unwrap();
    let store_path = dir.path().join("notes.json");
    let store_s = store_path.to_str().unwrap();
    let data = behave::data::Dataset::open(Some(std::path::Path::new("embedded:paper"))).unwrap();
    let sides = data.splits();
    let trained: Vec<String> = data
        .samples
        .iter()
        .zip(&sides)
        .filter(|(s, side)| **side == behave::data::windows::SplitSide::Train && s.id.scenario.0 == 1)
        .map(|(s, _)| s.id.to_string())
        .take(2)
        .collect();
    let mut store = behave::annotate::Store::open(&store_path).unwrap();
    let first = store.add(&trained[0], (10, 30), "stare-for-bow", "a stare", None).unwrap();
    store.add(&trained[1], (0, 20), "jitter", "", None).unwrap();
    let base = ["train", "--data", "embedded:paper", "--preset", "tiny", "--epochs", "1", "--set", "max_batches=1", "--quiet"];
    let bundled = behave::model::checkpoint::bundled_path();
    let bundled_s = bundled.to_str().unwrap();

    // Refused, nothing written: a tag nothing has, a checkpoint of another variant, no --init,
    // another dataset's annotations.
    let refused = |extra: &[&str], says: &str| {
        let out = dir.path().join("refused");
        let o = behave(&[&base[..], extra, &["--out", out.to_str().unwrap()]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{extra:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "{extra:?} wrote {}", out.display());
    };
    refused(
        &["--init", bundled_s, "--annotations", store_s, "--tag", "too late"],
        "no annotation is tagged `too late` (its tags: jitter, stare-for-bow)",
    );
    refused(&["--from", bundled_s, "--annotations", store_s, "--variant", "no-gan"], "a full checkpoint, and this fine-tune trains no-gan");
    let o = behave(&[&base[..], &["--annotations", store_s, "--out", dir.path().join("refused").to_str().unwrap()]].concat());
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--init"), "a fine-tune needs its checkpoint");
    let other = dir.path().join("other.json");
    behave::annotate::Store::open(&other).unwrap().add("P101A001S001", (0, 5), "jitter", "", None).unwrap();
    refused(&["--init", bundled_s, "--annotations", other.to_str().unwrap()], "(the annotations of another dataset?)");

    let out = dir.path().join("run");
    let o = behave(
        &[
            &base[..],
            &[
                "--from",
                bundled_s,
                "--annotations",
                store_s,
                "--tag",
                "stare-for-bow",
                "--set",
                "annotation_repeats=3",
                "--out",
                out.to_str().unwrap(),
            ],
        ]
        .concat(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("on 1 annotated range of 1 sample tagged `stare-for-bow`")
            && err.contains("training windows overlap them, each 3× as often"),
        "{err}"
    );
    // Frames 10–30 of a window reaching 5 + 15 frames ahead: windows t = 0..=29 read them.
    assert!(err.contains(": 30 training windows overlap them"), "{err}");
    // Without a file, the dataset's own store: the embedded sets' in $BEHAVE_DATA_DIR.
    let own = dir.path().join("own");
    std::fs::create_dir_all(&own).unwrap();
    std::fs::copy(&store_path, own.join("embedded-annotations.json")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args([&base[..], &["--init", bundled_s, "--annotations", "--out", dir.path().join("own-run").to_str().unwrap()]].concat())
        .env("BEHAVE_DATA_DIR", &own)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("on 2 annotated ranges of 2 samples in"), "{err}");
    let header = checkpoint::read_header(&out.join("best.ckpt")).unwrap();
    let from = header.fine_tuned_from.expect("the header records the fine-tune");
    assert_eq!(from.checkpoint, bundled_s);
    assert_eq!(from.store, store_s);
    assert_eq!(from.tag.as_deref(), Some("stare-for-bow"));
    assert_eq!(
        from.ranges.iter().map(|r| (r.id, r.sample.as_str(), r.start_frame, r.end_frame)).collect::<Vec<_>>(),
        [(first, trained[0].as_str(), 10, 30)]
    );
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["fine_tuned_from"]["ranges"][0]["id"], first);
}
