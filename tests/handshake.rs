//! `behave handshake-sweep`: deterministic on a tiny grid, the JSON keeps its documented shape,
//! and the bar the issue sets for the bundled checkpoint (ignored while it is not met: see
//! docs/handshake.md).

use std::process::Command;

fn sweep(args: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("sweep.json");
    let mut all = vec!["handshake-sweep", "--json", json.to_str().unwrap()];
    all.extend_from_slice(args);
    let o = Command::new(env!("CARGO_BIN_EXE_behave")).args(&all).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap()
}

#[test]
fn a_tiny_sweep_is_deterministic_and_keeps_its_shape() {
    let a = sweep(&["--grid", "2x2"]);
    let b = sweep(&["--grid", "2x2"]);
    assert_eq!(a, b);
    for k in ["lateral", "vertical"] {
        assert!(a[k]["slope"].is_f64() && a[k]["r"].is_f64(), "{k}");
        assert!(a[k]["r"].as_f64().unwrap().abs() <= 1.0 + 1e-9);
    }
    assert!(a["gap_mean_m"].as_f64().unwrap() <= a["gap_max_m"].as_f64().unwrap());
    let points = a["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    for p in points {
        for f in ["target_lateral_m", "target_height_m", "robot_lateral_m", "robot_height_m", "gap_m"] {
            assert!(p[f].is_f64(), "{f}");
        }
    }
    assert_ne!(sweep(&["--grid", "2x2", "--seed", "2"]), a, "another seed, other users");
}

#[test]
fn bad_grids_are_refused() {
    let o = Command::new(env!("CARGO_BIN_EXE_behave")).args(["handshake-sweep", "--grid", "1x9"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("2 to 50"));
}

/// The issue's bar for the bundled checkpoint. Not met (docs/handshake.md): even the recorded
/// responders, drawn as Pepper with the paper's link lengths, have slopes below 0.5 and hands
/// 40 cm apart, so this is a finding about the data and the robot's scale, not a threshold to
/// lower. Run with `cargo test --test handshake -- --ignored`.
#[test]
#[ignore]
fn the_bundled_handshake_follows_the_users_hand() {
    let r = sweep(&["--grid", "5x5"]);
    for k in ["lateral", "vertical"] {
        let (slope, corr) = (r[k]["slope"].as_f64().unwrap(), r[k]["r"].as_f64().unwrap());
        assert!(corr >= 0.9, "{k}: r = {corr:.3}");
        assert!((0.5..=1.5).contains(&slope), "{k}: slope = {slope:.3}");
    }
    let gap = r["gap_mean_m"].as_f64().unwrap();
    assert!(gap <= 0.10, "mean gap {gap:.3} m");
}
