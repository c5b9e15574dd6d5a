//! `behave export`: the NAOqi script compiles as Python, its JSON twin has matching lengths,
//! every angle is inside Pepper's limits, times strictly increase, and no step is faster than a
//! joint's velocity limit; CSV and JSON carry every frame; bad input fails cleanly.

use std::process::Command;

use behave::robot::PepperJoint;

fn behave(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_behave")).args(args).output().unwrap()
}

#[test]
fn naoqi_export_is_valid_python_and_respects_limits_and_velocities() {
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [("gen.py", vec![]), ("gt.py", vec!["--ground-truth"])] {
        let out = dir.path().join(name);
        let mut args = vec!["export", "--sample", "P003A005S001", "--format", "naoqi", "--out", out.to_str().unwrap()];
        args.extend(extra);
        let o = behave(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let script = std::fs::read_to_string(&out).unwrap();
        assert!(script.contains("angleInterpolation(names, angleLists, timeLists, isAbsolute)"));
        assert!(script.contains("source = [\n    u\"behave "), "`source` says what produced it");
        let py = Command::new("python3").args(["-m", "py_compile"]).arg(&out).output().expect("python3");
        assert!(py.status.success(), "py_compile: {}", String::from_utf8_lossy(&py.stderr));

        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.with_extension("json")).unwrap()).unwrap();
        let m = &json["motion"];
        let names: Vec<&str> = m["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
        let angles = m["angleLists"].as_array().unwrap();
        let times = m["timeLists"].as_array().unwrap();
        assert_eq!((names.len(), angles.len(), times.len()), (10, 10, 10));
        for (k, name) in names.iter().enumerate() {
            let j = PepperJoint::ALL.iter().find(|j| j.name() == *name).expect("a NAOqi joint name");
            let a: Vec<f64> = angles[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let t: Vec<f64> = times[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert_eq!(a.len(), t.len(), "{name}");
            assert!(a.len() > 10);
            let (lo, hi) = j.limits();
            assert!(a.iter().all(|v| *v >= lo - 1e-6 && *v <= hi + 1e-6), "{name} inside its limits");
            assert!(t[0] > 0.0 && t.windows(2).all(|w| w[1] > w[0]), "{name}: times strictly increase");
            for i in 1..a.len() {
                let v = (a[i] - a[i - 1]).abs() / (t[i] - t[i - 1]);
                assert!(v <= j.max_velocity() + 1e-3, "{name} step {i}: {v:.3} rad/s > {}", j.max_velocity());
            }
        }
    }
}

#[test]
fn csv_and_json_exports_carry_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("b.csv");
    let o = behave(&["export", "--sample", "P003A005S001", "--format", "csv", "--out", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with("t,HipPitch,HeadPitch"));
    let json = dir.path().join("b.json");
    let o = behave(&["export", "--sample", "P003A005S001", "--format", "json", "--out", json.to_str().unwrap()]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["frames"].as_array().unwrap().len(), text.lines().count() - 1);
}

#[test]
fn bad_export_requests_fail_with_one_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.py");
    for args in [
        vec!["export", "--sample", "P099A005S009", "--format", "naoqi", "--out", out.to_str().unwrap()],
        vec![
            "export",
            "--sample",
            "P003A005S001",
            "--checkpoint",
            "/nonexistent.ckpt",
            "--format",
            "naoqi",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = behave(&args);
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists() && !out.with_extension("json").exists());
    }
}

/// A checkpoint and a dataset named to break out of a Python comment or string (carriage
/// returns, newlines, U+2028, quotes, backslashes): the script Python parses is exactly the
/// expected statements, and its `source` holds the names as they are.
#[test]
fn names_from_files_never_become_code_in_the_script() {
    use std::os::unix::ffi::OsStrExt;
    if !behave::export::python_here() {
        crate::support::skip_without("BEHAVE_REQUIRE_PYTHON", "no python3");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ck = dir.path().join("a\rprint(\"INJECTED\")\r#.ckpt");
    std::fs::copy(behave::model::checkpoint::bundled_path(), &ck).unwrap();
    let data = dir.path().join("d\u{2028}x\nimport os\\ '\"\"\"");
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["synth", "--per-scenario", "2", "--scenarios", "A005", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("m.py");
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["export", "--sample", "P001A005S001", "--format", "naoqi", "--checkpoint"])
        .arg(&ck)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .env("BURN_DEVICE", "flex")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read(&out).unwrap();
    assert!(script.iter().all(|&b| b == b'\n' || (0x20..0x7f).contains(&b)), "printable ASCII and newlines only");
    let (statements, source) = behave::export::parse_script(&out);
    assert_eq!(statements, behave::export::EXPECTED_STATEMENTS);
    assert!(source.iter().any(|l| l.as_bytes().ends_with(ck.as_os_str().as_bytes())), "{source:?}");
    assert!(source.iter().any(|l| l.as_bytes().ends_with(data.as_os_str().as_bytes())), "{source:?}");
    // Python runs it as far as connecting to a robot (none listens on port 1), and prints
    // nothing before: no name ran as code.
    // (libqi's own log lines, `[W] …`, are all it may print.)
    let run = Command::new("python3").arg(&out).args(["127.0.0.1", "1"]).output().unwrap();
    assert!(!run.status.success());
    let printed = String::from_utf8_lossy(&run.stdout);
    assert!(printed.lines().all(|l| l.starts_with('[')) && !printed.contains("INJECTED"), "printed: {printed}");
}

/// `--reach` exports the generated handshake with its hand retargeted: another motion than the
/// learned one, still inside the limits and velocities the script promises; refused with
/// `--ground-truth` (reach is for generated behaviours).
#[test]
fn a_handshake_exports_with_reach() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, reached) = (dir.path().join("plain.json"), dir.path().join("reach.json"));
    for (out, extra) in [(&plain, None), (&reached, Some("--reach"))] {
        let mut args = vec!["export", "--sample", "P010A005S001", "--format", "json", "--out", out.to_str().unwrap()];
        args.extend(extra);
        let o = behave(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let read = |p: &std::path::Path| serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap();
    let (a, b) = (read(&plain), read(&reached));
    assert_ne!(a["frames"], b["frames"], "reach moved the arm");
    let frames = b["frames"].as_array().unwrap();
    for f in frames {
        let angles: Vec<f64> = f["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let pose = behave::robot::PepperAngles(angles.try_into().unwrap());
        assert!(pose.in_limits());
    }
    let o = behave(&[
        "export",
        "--sample",
        "P010A005S001",
        "--format",
        "json",
        "--reach",
        "--ground-truth",
        "--out",
        dir.path().join("x.json").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
}
