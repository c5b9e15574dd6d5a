//! `behave generate`, `behave eval` and `behave compare` end to end with the bundled checkpoint
//! on the embedded synthetic set: outputs, their shapes, and one-line errors for bad input.

use std::process::{Command, Output};

/// Runs `behave`; an `eval` that names no data evaluates the paper-sized test split
/// (`--data embedded:paper`: 14 samples, a second) — the default, the benchmark of 210, has a
/// test of its own ([`eval_scores_the_benchmark_by_default_with_intervals`]).
fn behave(args: &[&str]) -> Output {
    let mut args: Vec<&str> = args.to_vec();
    if args.first() == Some(&"eval") && !args.contains(&"--data") {
        args.splice(1..1, ["--data", "embedded:paper"]);
    }
    behave_as_given(&args)
}

fn behave_as_given(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_behave")).args(args).env("BURN_DEVICE", "flex").output().unwrap()
}

/// Without --data, `behave eval` scores the benchmark (held out: its own seed and performers
/// P101–P130, every sample test), and every figure carries a 95 % interval that holds it.
#[test]
fn eval_scores_the_benchmark_by_default_with_intervals() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let o =
        behave_as_given(&["eval", "--quiet", "--scenarios", "A005,A011", "--baseline", "stand-still", "--json", json.to_str().unwrap()]);
    let out = ok(&o);
    assert!(out.contains("embedded benchmark") && out.contains("S1 95 % CI"), "{out}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(r["dataset"].as_str().unwrap().starts_with("embedded benchmark"), "{}", r["dataset"]);
    let samples = r["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 60, "30 of each scenario");
    assert!(samples.iter().all(|s| s["performer"].as_u64().unwrap() >= 101), "no performer of the training set");
    let inside = |row: &serde_json::Value, k: &str, what: &str| {
        let v = row[k].as_f64().unwrap();
        let ci = row["ci"][k].as_array().unwrap_or_else(|| panic!("{what}: no interval for {k} in {row}"));
        let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
        assert!(lo <= v && v <= hi && lo < hi, "{what} {k}: {v} outside [{lo}, {hi}]");
    };
    for k in ["S1", "S2", "S3"] {
        inside(&r["overall"], k, "model overall");
        inside(&r["scenarios"]["A005"], k, "model A005");
        inside(&r["baselines"]["stand-still"]["overall"], k, "stand-still overall");
    }
    let rec = &r["recognition"];
    let acc_ci = rec["ci"]["accuracy"].as_array().unwrap();
    let acc = rec["accuracy"].as_f64().unwrap();
    assert!(acc_ci[0].as_f64().unwrap() <= acc && acc <= acc_ci[1].as_f64().unwrap(), "{rec}");
    assert!(rec["ci"]["FID"][1].as_f64().unwrap() >= rec["ci"]["FID"][0].as_f64().unwrap());
    assert!(rec["per_scenario_ci"]["A005"].is_array(), "{rec}");
    // The benchmark is never trained on.
    let o = behave_as_given(&["train", "--data", "embedded:benchmark", "--out", dir.path().join("run").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("held out from training"), "{}", String::from_utf8_lossy(&o.stderr));
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "stderr: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn fails_with(args: &[&str], needle: &str) {
    let o = behave(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(stderr.contains(needle), "{args:?}: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
}

#[test]
fn eval_writes_the_table_json_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let csv = dir.path().join("samples.csv");
    let out = ok(&behave(&["eval", "--quiet", "--json", json.to_str().unwrap(), "--csv", csv.to_str().unwrap()]));
    for want in ["S1", "L wrist", "A005 handshake", "mean", "stand-still", "nearest-neighbour", "14 samples evaluated", "mean S2 95 % CI"] {
        assert!(out.contains(want), "missing {want:?}:\n{out}");
    }
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["split"], "test");
    assert!(r["checkpoint"]["path"].as_str().unwrap().ends_with("full.ckpt"));
    for sc in ["A001", "A002", "A005", "A006", "A008", "A010", "A011"] {
        for k in ["S1", "S2", "S3", "S2_head", "S2_lwrist", "S2_rwrist", "S3_head", "S3_lwrist", "S3_rwrist"] {
            assert!(r["scenarios"][sc][k].as_f64().is_some_and(f64::is_finite), "{sc} {k}");
        }
    }
    for b in ["stand-still", "mean-behaviour", "nearest-neighbour", "mean-plus-noise"] {
        assert!(r["baselines"][b]["overall"]["S2"].is_number(), "{b}");
        assert!(r["baselines"][b]["scenarios"]["A005"]["S1"].is_number(), "{b}");
    }
    let samples = r["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 14);
    assert!(samples.iter().all(|s| s["name"].is_string() && s["S1"].is_number() && s["key_gt"].is_u64()));
    for k in ["S1", "S2", "S3"] {
        let ci = r["overall"]["ci"][k].as_array().unwrap();
        assert!(ci[0].as_f64().unwrap() <= r["overall"][k].as_f64().unwrap(), "{k}");
        assert!(r["baselines"]["mean-behaviour"]["scenarios"]["A001"]["ci"][k].is_array(), "{k}");
    }
    let csv = std::fs::read_to_string(&csv).unwrap();
    // A header, 14 samples, then each method's (the model's and four baselines') 7 scenario rows
    // and overall row with intervals.
    assert_eq!(csv.lines().count(), 1 + 14 + 5 * 8);
    assert!(csv.starts_with("name,scenario,performer,setup,split,frames,S1,"));
    let columns = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() == columns), "every row has every column");
    let overall = csv.lines().find(|l| l.starts_with("model,all,")).expect("the model's overall row");
    let cells: Vec<&str> = overall.split(',').collect();
    let (s1, lo, hi): (f64, f64, f64) =
        (cells[6].parse().unwrap(), cells[columns - 6].parse().unwrap(), cells[columns - 5].parse().unwrap());
    assert!(lo <= s1 && s1 <= hi, "{overall}");

    // The markdown form, one baseline, the training split of one scenario (seen by the checkpoint: asked for).
    let md = ok(&behave(&[
        "eval",
        "--quiet",
        "--markdown",
        "--baseline",
        "stand-still",
        "--split",
        "train",
        "--scenarios",
        "A002",
        "--allow-seen",
    ]));
    assert!(md.contains("| A002 stare |") && md.contains("stand-still") && !md.contains("nearest-neighbour"), "{md}");
}

#[test]
fn generate_writes_json_and_csv_for_a_sample_and_for_a_user_file() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("gen.json");
    let o = behave(&["generate", "--sample", "P010A005S001", "--out", json.to_str().unwrap()]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("real time"));
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let frames = g["frames"].as_array().unwrap();
    let truth = g["ground_truth"].as_array().unwrap();
    assert_eq!(frames.len(), truth.len());
    assert_eq!(frames[0]["angles"], truth[0]["angles"], "the first pose is the ground truth's");
    assert_eq!(frames[0]["positions"].as_array().unwrap().len(), 9);
    assert_eq!(g["layout"]["angle_names"][9], "RElbowRoll");
    assert!(g["scores"]["S2"].is_number());
    // Deterministic: the same command writes the same behaviour.
    let again = dir.path().join("again.json");
    ok(&behave(&["generate", "--sample", "P010A005S001", "--out", again.to_str().unwrap()]));
    let g2: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&again).unwrap()).unwrap();
    assert_eq!(g["frames"], g2["frames"]);

    // A user file alone (written by `behave synth`), as CSV.
    let data = dir.path().join("data");
    ok(&behave(&["synth", "--out", data.to_str().unwrap(), "--per-scenario", "1", "--scenarios", "A005"]));
    let user = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("C001"))
        .unwrap();
    let csv = dir.path().join("gen.csv");
    ok(&behave(&["generate", "--user", user.to_str().unwrap(), "--out", csv.to_str().unwrap()]));
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("t,HipPitch,HeadPitch,") && header.ends_with("r_wrist_z"), "{header}");
    let cols = header.split(',').count();
    assert_eq!(cols, 1 + 10 + 1 + 27);
    assert!(text.lines().skip(1).all(|l| l.split(',').count() == cols));
    assert!(text.lines().count() > 20);
}

#[test]
fn compare_reads_reports_and_writes_tables_and_charts() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("full.json");
    ok(&behave(&["eval", "--quiet", "--json", a.to_str().unwrap()]));
    let b = dir.path().join("full-stare-only.json");
    ok(&behave(&["eval", "--quiet", "--scenarios", "A002", "--json", b.to_str().unwrap()]));
    let out = dir.path().join("cmp");
    let md = ok(&behave(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    assert!(md.contains("| full |") && md.contains("| full-stare-only |"), "{md}");
    for f in ["compare.md", "compare.json", "metrics.png"] {
        assert!(out.join(f).metadata().unwrap().len() > 100, "{f}");
    }
}

#[test]
fn bad_input_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.json");
    let o = out.to_str().unwrap();
    fails_with(&["generate", "--sample", "P099A005S001", "--out", o], "no sample P099A005S001");
    fails_with(&["generate", "--sample", "P010A005S001", "--out", dir.path().join("x.txt").to_str().unwrap()], ".json or .csv");
    let truncated = dir.path().join("cut.ckpt");
    let bytes = std::fs::read(behave::model::checkpoint::bundled_path()).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    fails_with(&["eval", "--checkpoint", truncated.to_str().unwrap()], "truncated checkpoint");
    fails_with(&["eval", "--scenarios", "A042"], "no samples");
    // One cause, once, and what was expected.
    let r = behave(&["eval", "--checkpoint", dir.path().to_str().unwrap()]);
    assert_eq!(
        String::from_utf8_lossy(&r.stderr).trim_end(),
        format!("error: {}: is a folder; expected a checkpoint file (.ckpt)", dir.path().display())
    );
    let missing = dir.path().join("none.ckpt");
    let r = behave(&["eval", "--checkpoint", missing.to_str().unwrap()]);
    assert_eq!(
        String::from_utf8_lossy(&r.stderr).trim_end(),
        format!("error: {}: no such file; expected a checkpoint file (.ckpt)", missing.display())
    );
    let missing = dir.path().join("C001P001A005S001.joint");
    fails_with(&["generate", "--user", missing.to_str().unwrap(), "--out", o], "C001P001A005S001.joint");
    let not_report = dir.path().join("r.json");
    std::fs::write(&not_report, "{\"x\": 1}").unwrap();
    fails_with(
        &["compare", not_report.to_str().unwrap(), "--out", dir.path().join("c").to_str().unwrap()],
        "not a `behave eval --json` report",
    );
    assert!(!out.exists(), "nothing written on error");
}

/// `--reach` scores the model with its hand retargeted to the user's: the report says so, the
/// handshakes change (their hand is no longer where the human responder's arm directions put
/// it) and no other scenario does (reach stays out of them).
#[test]
fn eval_with_reach_changes_only_the_handshakes_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, reached) = (dir.path().join("plain.json"), dir.path().join("reach.json"));
    ok(&behave(&["eval", "--quiet", "--no-baselines", "--json", plain.to_str().unwrap()]));
    let out = ok(&behave(&["eval", "--quiet", "--no-baselines", "--reach", "--json", reached.to_str().unwrap()]));
    assert!(out.contains("with reach"), "{out}");
    let read = |p: &std::path::Path| serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap();
    let (a, b) = (read(&plain), read(&reached));
    assert_eq!(a["reach"], false);
    assert_eq!(b["reach"], true);
    for sc in ["A001", "A002", "A006", "A008", "A010", "A011"] {
        assert_eq!(a["scenarios"][sc], b["scenarios"][sc], "{sc}");
    }
    assert_ne!(a["scenarios"]["A005"]["S1"], b["scenarios"]["A005"]["S1"]);
}

/// The baselines never score a recording they were fitted on by accident: `--split all` on a
/// folder (whose training side fits them) is refused in one line unless `--allow-seen`, which
/// marks those rows `seen`; fitted on another folder (`--baselines-from`, another seed: the same
/// names, other recordings), the nearest neighbour is never exactly right.
#[test]
fn baselines_never_score_what_they_were_fitted_on_by_accident() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (folder, seed) in [(&a, "3"), (&b, "4")] {
        ok(&behave(&["synth", "--out", folder.to_str().unwrap(), "--per-scenario", "2", "--seed", seed, "--scenarios", "A005,A006"]));
    }
    // By default the baselines learn what the checkpoint learned from (the embedded set's
    // training split for the bundled one): a held-out folder is scored whole, and the nearest
    // neighbour is never exactly right.
    let held_out = dir.path().join("held-out.json");
    let o = behave(&["eval", "--data", a.to_str().unwrap(), "--split", "all", "--quiet", "--json", held_out.to_str().unwrap()]);
    ok(&o);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("fitted on what the checkpoint was trained on"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&held_out).unwrap()).unwrap();
    assert_eq!(r["samples"].as_array().unwrap().len(), 4);
    for s in r["samples"].as_array().unwrap() {
        assert_eq!(s["seen"], false);
        let nn = s["baselines"]["nearest-neighbour"]["S1"].as_f64().unwrap();
        assert!(nn > 1e-4, "{}: nearest-neighbour S1 {nn}", s["name"]);
    }
    // Fitted on the evaluated folder itself, its samples are refused, or marked when allowed.
    fails_with(
        &["eval", "--data", a.to_str().unwrap(), "--split", "all", "--quiet", "--baselines-from", a.to_str().unwrap()],
        "--allow-seen",
    );
    let json = dir.path().join("seen.json");
    ok(&behave(&[
        "eval",
        "--data",
        a.to_str().unwrap(),
        "--split",
        "all",
        "--quiet",
        "--baselines-from",
        a.to_str().unwrap(),
        "--allow-seen",
        "--json",
        json.to_str().unwrap(),
    ]));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(r["samples"].as_array().unwrap().iter().all(|s| s["seen"] == true), "every row seen");
    // Another folder of other recordings: nothing seen.
    let other = dir.path().join("other.json");
    ok(&behave(&[
        "eval",
        "--data",
        a.to_str().unwrap(),
        "--split",
        "all",
        "--quiet",
        "--baselines-from",
        b.to_str().unwrap(),
        "--json",
        other.to_str().unwrap(),
    ]));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&other).unwrap()).unwrap();
    assert!(r["samples"].as_array().unwrap().iter().all(|s| s["seen"] == false));
}

/// Recognition by the bundled behaviour classifier: the model's, every baseline's and the
/// ground truth's accuracy, FID, diversity, multimodality, per scenario and confusion, in the
/// JSON and the table; `--no-recognition` leaves it out; a classifier file that is not one is
/// a one-line error naming it.
#[test]
fn eval_reports_recognition_by_the_bundled_classifier() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let out = ok(&behave(&["eval", "--quiet", "--json", json.to_str().unwrap()]));
    assert!(out.contains("recognition:") && out.contains("ground truth") && out.contains("the model's confusion matrix"), "{out}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let check = |x: &serde_json::Value, what: &str| {
        for k in ["accuracy", "fid", "diversity", "multimodality"] {
            assert!(x[k].as_f64().is_some_and(f64::is_finite), "{what}: {k} in {x}");
        }
        let acc = x["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&acc), "{what}: accuracy {acc}");
        let counted: u64 = x["confusion"]
            .as_object()
            .unwrap()
            .values()
            .flat_map(|row| row.as_object().unwrap().values().map(|v| v.as_u64().unwrap()))
            .sum();
        assert_eq!(counted, 14, "{what}: every test behaviour in the confusion matrix");
        assert!(x["per_scenario"]["A005"].as_f64().is_some(), "{what}: per scenario");
    };
    check(&r["recognition"], "model");
    check(&r["ground_truth_recognition"], "ground truth");
    assert_eq!(r["ground_truth_recognition"]["fid"].as_f64(), Some(0.0));
    // The bundled classifier recognises the embedded set's real test behaviours.
    assert!(r["ground_truth_recognition"]["accuracy"].as_f64().unwrap() >= 0.95, "{}", r["ground_truth_recognition"]);
    for b in ["stand-still", "mean-behaviour", "nearest-neighbour"] {
        check(&r["baselines"][b]["recognition"], b);
    }
    // Standing still is recognised as the one behaviour that stands still (stare): near chance.
    assert!(r["baselines"]["stand-still"]["recognition"]["accuracy"].as_f64().unwrap() < 0.5);
    assert!(r["samples"][0]["recognised"].as_str().is_some() && r["samples"][0]["ground_truth_recognised"].as_str().is_some());

    let plain = dir.path().join("plain.json");
    ok(&behave(&["eval", "--quiet", "--no-baselines", "--no-recognition", "--json", plain.to_str().unwrap()]));
    let p: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plain).unwrap()).unwrap();
    assert!(p.get("recognition").is_none());
    let bogus = dir.path().join("bogus.bin");
    std::fs::write(&bogus, b"not a classifier").unwrap();
    fails_with(&["eval", "--quiet", "--classifier", bogus.to_str().unwrap()], "bogus.bin: not a behave classifier file");
}

/// Samples the checkpoint was trained on are refused unless `--allow-seen`, which marks those
/// rows `seen_by_checkpoint`: the recordings the bundled checkpoint lists (or, for a checkpoint
/// from before they were listed, the training side of the set it names).
#[test]
fn the_checkpoints_own_training_samples_are_not_scored_by_accident() {
    fails_with(&["eval", "--split", "all", "--no-baselines", "--no-recognition", "--quiet"], "in the checkpoint's training data");
    fails_with(&["eval", "--split", "train", "--no-baselines", "--no-recognition", "--quiet"], "--allow-seen");
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("all.json");
    ok(&behave(&[
        "eval",
        "--split",
        "all",
        "--no-baselines",
        "--no-recognition",
        "--quiet",
        "--allow-seen",
        "--json",
        json.to_str().unwrap(),
    ]));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    // Its training side is seen, its test side never; a checkpoint from before the validation
    // side existed was trained on that side too.
    for s in r["samples"].as_array().unwrap() {
        match s["split"].as_str().unwrap() {
            "train" => assert_eq!(s["seen_by_checkpoint"], true, "{}", s["name"]),
            "test" => assert_eq!(s["seen_by_checkpoint"], false, "{}", s["name"]),
            _ => {}
        }
    }
}

/// `behave classifier fid`: the recorded behaviours of a set against themselves score 0, against
/// another set of real recordings more (the floor a model's FID is read against); a split too
/// small for FID is a one-line error.
#[test]
fn the_fid_of_two_recorded_sets() {
    let out = ok(&behave(&["classifier", "fid"]));
    assert!(out.starts_with("FID 0.000 between") && out.contains("(420) and") && out.contains("all split"), "{out}");
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("other");
    ok(&behave(&["synth", "--out", other.to_str().unwrap(), "--per-scenario", "3", "--seed", "2"]));
    let out = ok(&behave(&["classifier", "fid", "--other", other.to_str().unwrap()]));
    let fid: f64 = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(fid > 0.01 && fid.is_finite(), "{out}");
    assert!(out.contains("(21), all split"), "{out}");
    let one = dir.path().join("one");
    ok(&behave(&["synth", "--out", one.to_str().unwrap(), "--per-scenario", "1", "--scenarios", "A005"]));
    fails_with(&["classifier", "fid", "--other", one.to_str().unwrap()], "too few recorded behaviours for FID (420 and 1");
}

/// A folder whose scenarios the classifier was never trained on (here A101, as a new dataset
/// would number its own) gets no recognition rows of zeros, but one line naming those
/// scenarios and how to train a classifier for them; mixed with known ones, only the known
/// samples are recognised.
#[test]
fn recognition_says_which_scenarios_the_classifier_does_not_know() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(&behave(&["synth", "--out", data.to_str().unwrap(), "--per-scenario", "3", "--scenarios", "A005"]));
    // Samples 1 and 2 become scenario A101 (the same files under a name the project does not know).
    for entry in std::fs::read_dir(&data).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.contains("P003") {
            std::fs::rename(&path, data.join(name.replace("A005", "A101"))).unwrap();
        }
    }
    let d = data.to_str().unwrap();
    let only_unknown = ok(&behave(&[
        "eval",
        "--quiet",
        "--data",
        d,
        "--split",
        "all",
        "--allow-seen",
        "--scenarios",
        "A101",
        "--baseline",
        "stand-still",
    ]));
    assert!(only_unknown.contains("the classifier does not know the behaviours of A101 (no recognition figures)"), "{only_unknown}");
    assert!(only_unknown.contains("behave classifier train --data DIR"), "{only_unknown}");
    assert!(!only_unknown.contains("accuracy %"), "no recognition table: {only_unknown}");

    let json = dir.path().join("r.json");
    let mixed = ok(&behave(&[
        "eval",
        "--quiet",
        "--data",
        d,
        "--split",
        "all",
        "--allow-seen",
        "--baseline",
        "stand-still",
        "--json",
        json.to_str().unwrap(),
    ]));
    assert!(mixed.contains("A101 (their samples are left out of recognition)"), "{mixed}");
    assert!(mixed.contains("accuracy %"), "{mixed}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["unrecognisable_scenarios"], serde_json::json!(["A101"]));
    for s in r["samples"].as_array().unwrap() {
        let known = s["scenario"].as_str().unwrap() == "A005";
        assert_eq!(s["recognised"].is_string(), known, "{s}");
    }
    // The ground truth of the one known sample is recognised as a handshake: 1 of 1.
    assert_eq!(r["ground_truth_recognition"]["per_class"]["handshake"].as_f64(), Some(1.0), "{}", r["ground_truth_recognition"]);
}

/// `behave annotations suggest` on a dataset folder: suggestions written beside it once (a
/// second run for the same checkpoint adds none), each with its rule's tag and a measured note;
/// an annotations file it cannot read is refused in one line naming it, and left as it is.
#[test]
fn annotations_suggest_proposes_failures_once_and_refuses_a_bad_store() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("few");
    ok(&behave(&["synth", "--out", data.to_str().unwrap(), "--per-scenario", "2", "--seed", "4", "--scenarios", "A001,A002,A005"]));
    let first = ok(&behave(&["annotations", "suggest", "--data", data.to_str().unwrap()]));
    let added: usize = first.lines().last().unwrap().split(": ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    let store = data.join("behave-annotations.json");
    let file: serde_json::Value = serde_json::from_slice(&std::fs::read(&store).unwrap()).unwrap();
    let notes = file["annotations"].as_array().unwrap();
    assert!(added >= 1, "a bow recognised as a stare among them: {first}");
    assert_eq!(notes.len(), added, "{first}");
    for a in notes {
        let tag = a["tag"].as_str().unwrap();
        let rule = tag.strip_prefix("suggested:").expect("a suggestion's tag");
        assert!(behave::suggest::FailureKind::from_name(rule).is_some(), "{tag}");
        assert_eq!(a["suggestion"].as_str(), Some(rule));
        assert!(!a["note"].as_str().unwrap().is_empty());
    }
    let again = ok(&behave(&["annotations", "suggest", "--data", data.to_str().unwrap()]));
    assert!(again.contains(&format!(": 0 added, {added} already there")), "{again}");
    std::fs::write(&store, b"{ not json").unwrap();
    let o = behave(&["annotations", "suggest", "--data", data.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("behave-annotations.json") && err.trim().lines().count() == 1, "{err}");
    assert_eq!(std::fs::read(&store).unwrap(), b"{ not json");
}

/// `behave eval --annotated`: the annotated ranges per tag beside the rest (the hand computation
/// is `targeted::tests`); a tag none has and another dataset's annotations are one line each.
#[test]
fn eval_annotated_scores_the_ranges_beside_the_rest_and_refuses_what_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("few");
    ok(&behave(&["synth", "--out", data.to_str().unwrap(), "--per-scenario", "2", "--seed", "4", "--scenarios", "A001,A005"]));
    let mut store = behave::annotate::Store::open(&data.join("behave-annotations.json")).unwrap();
    store.add("P001A001S001", (5, 15), "too late", "bows after the user", None).unwrap();
    store.add("P002A005S001", (0, 9), "too late", "", None).unwrap();
    store.add("P002A005S001", (20, 25), "jitter", "", None).unwrap();
    let json = dir.path().join("targeted.json");
    let d = data.to_str().unwrap();
    let out = ok(&behave(&["eval", "--data", d, "--split", "all", "--no-baselines", "--annotated", "--json", json.to_str().unwrap()]));
    assert!(out.contains("| too late | annotated ranges | 2 | 2 |"), "{out}");
    assert!(out.contains("| jitter | annotated ranges | 1 | 1 |"), "{out}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let late = r.as_array().unwrap().iter().find(|t| t["tag"] == "too late").unwrap();
    assert_eq!(late["rest"]["samples"], 2, "the two samples without a `too late` annotation, whole");
    for g in ["annotated", "rest"] {
        let s1 = &late[g]["S1"];
        let (m, lo, hi) = (s1["mean"].as_f64().unwrap(), s1["ci"][0].as_f64().unwrap(), s1["ci"][1].as_f64().unwrap());
        assert!(lo <= m && m <= hi && m > 0.0, "{g}: {s1}");
    }
    let only = ok(&behave(&["eval", "--data", d, "--split", "all", "--no-baselines", "--annotated", "--tag", "jitter"]));
    assert!(only.contains("| jitter |") && !only.contains("| too late |"), "{only}");
    fails_with(
        &["eval", "--data", d, "--split", "all", "--annotated", "--tag", "wrong behaviour"],
        "no annotation is tagged `wrong behaviour`",
    );
    // Another dataset's annotations (the samples it names are not here).
    let other = dir.path().join("other");
    ok(&behave(&[
        "synth",
        "--out",
        other.to_str().unwrap(),
        "--per-scenario",
        "1",
        "--seed",
        "5",
        "--first-performer",
        "50",
        "--scenarios",
        "A001",
    ]));
    std::fs::copy(data.join("behave-annotations.json"), other.join("behave-annotations.json")).unwrap();
    fails_with(&["eval", "--data", other.to_str().unwrap(), "--split", "all", "--annotated"], "the annotations of another dataset?");
}
