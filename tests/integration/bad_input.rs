//! Bad input never panics: every broken file gives a one-line error naming the file and the
//! place (frame, body, joint, field), and the command line exits non-zero.

use std::path::{Path, PathBuf};
use std::process::Command;

use behave::data::format::JointFile;
use behave::data::synthetic;
use behave::data::{Camera, SampleId, ScenarioId};

fn behave() -> Command {
    Command::new(env!("CARGO_BIN_EXE_behave"))
}

/// Runs `behave args`, expects failure, returns stderr (checked to be one line, no panic).
fn fails(args: &[&str]) -> String {
    let out = behave().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure for {args:?}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    stderr
}

/// A real synthetic C002 file as text, to break in various ways.
fn valid_c002() -> String {
    let id = SampleId { performer: 1, scenario: ScenarioId(5), setup: 1 };
    let s = synthetic::generate(1, id).unwrap();
    let mut out = Vec::new();
    s.c002.write_to(&mut out).unwrap();
    String::from_utf8(out).unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn features_robot(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "C002P001A005S001.joint", text);
    let err = fails(&["features", "--robot", p.to_str().unwrap()]);
    assert!(err.contains("C002P001A005S001.joint"), "names the file: {err}");
    err
}

/// The byte offset of frame `k` in a compact file (frames are `[`…`]` arrays inside the top one).
fn frame_offset(text: &str, k: usize) -> usize {
    let mut depth = 0;
    let mut frames = 0;
    for (i, c) in text.char_indices() {
        match c {
            '[' => {
                depth += 1;
                if depth == 2 {
                    if frames == k {
                        return i;
                    }
                    frames += 1;
                }
            }
            ']' => depth -= 1,
            _ => {}
        }
    }
    panic!("no frame {k}");
}

#[test]
fn truncated_file_names_file_and_frame() {
    let text = valid_c002();
    let cut = frame_offset(&text, 40) + 500;
    let err = features_robot(&text[..cut]);
    assert!(err.contains("ends inside frame 40"), "{err}");
    assert!(err.contains(&format!("(byte {cut}): the file is cut short")), "{err}");
}

#[test]
fn wrong_type_names_frame_joint_and_field() {
    let text = valid_c002();
    let at = frame_offset(&text, 7);
    let x = at + text[at..].find("\"x\":").unwrap() + 4;
    let end = x + text[x..].find(',').unwrap();
    let broken = format!("{}\"left\"{}", &text[..x], &text[end..]);
    let err = features_robot(&broken);
    assert!(err.contains("frame 7, body 0, joint 0 (SpineBase), field `x`"), "{err}");
    assert!(err.contains("invalid type"), "{err}");
}

#[test]
fn nan_and_infinite_coordinates_are_refused() {
    let text = valid_c002();
    for bad in ["NaN", "Infinity", "-Infinity", "1e999"] {
        let at = frame_offset(&text, 3);
        let y = at + text[at..].find("\"y\":").unwrap() + 4;
        let end = y + text[y..].find(',').unwrap();
        let broken = format!("{}{bad}{}", &text[..y], &text[end..]);
        let err = features_robot(&broken);
        assert!(err.contains("frame 3"), "{bad}: {err}");
        assert!(err.contains("field `y`"), "{bad}: {err}");
    }
}

#[test]
fn empty_file_is_refused() {
    let err = features_robot("");
    assert!(err.contains("empty"), "{err}");
    let err = features_robot("  \n");
    assert!(err.contains("empty"), "{err}");
}

#[test]
fn not_an_array_of_frames_is_refused() {
    let err = features_robot("{\"frames\": []}");
    assert!(err.contains("array of frames"), "{err}");
}

#[test]
fn fewer_than_six_slots_names_the_frame() {
    let text = valid_c002();
    let at = frame_offset(&text, 12);
    // Drop the frame's last slot: `,null]` → `]`.
    let close = at + text[at..].find(",null]").unwrap();
    let broken = format!("{}]{}", &text[..close], &text[close + 6..]);
    let err = features_robot(&broken);
    assert!(err.contains("frame 12") && err.contains("5 body slots, expected 6"), "{err}");
}

#[test]
fn fewer_than_25_joints_names_the_frame_and_body() {
    let text = valid_c002();
    let at = frame_offset(&text, 20);
    let joints = at + text[at..].find("\"joints\":[").unwrap() + 10;
    let first_end = joints + text[joints..].find("},").unwrap() + 2;
    let broken = format!("{}{}", &text[..joints], &text[first_end..]);
    let err = features_robot(&broken);
    assert!(err.contains("frame 20, body 0") && err.contains("24 joints, expected 25"), "{err}");
}

#[test]
fn responder_never_tracked_is_an_error() {
    let frame = "[null,null,null,null,null,null]";
    let text = format!("[{}]", vec![frame; 30].join(","));
    let err = features_robot(&text);
    assert!(err.contains("never tracked"), "{err}");
}

#[test]
fn missing_file_is_an_error() {
    let err = fails(&["features", "--user", "/nonexistent/C001P001A001S001.joint"]);
    assert!(err.contains("/nonexistent/C001P001A001S001.joint"), "{err}");
}

fn sample_dir(id: SampleId) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let s = synthetic::generate(1, id).unwrap();
    synthetic::write_sample(&s, dir.path()).unwrap();
    dir
}

#[test]
fn mismatched_frame_counts_name_both_files_and_the_frame() {
    let id = SampleId { performer: 2, scenario: ScenarioId(8), setup: 1 };
    let dir = sample_dir(id);
    let c002 = dir.path().join(Camera::C002.file_name(id));
    let mut file = JointFile::read(&c002).unwrap();
    let keep = file.frames.len() / 3;
    file.frames.truncate(keep);
    file.write(&c002).unwrap();
    let err = fails(&["data", "stats", dir.path().to_str().unwrap()]);
    assert!(err.contains("C002P002A008S001.joint") && err.contains("C001P002A008S001.joint"), "{err}");
    assert!(err.contains(&format!("frame {keep} onward")), "{err}");
}

#[test]
fn a_broken_file_in_a_dataset_names_the_file() {
    let id = SampleId { performer: 3, scenario: ScenarioId(1), setup: 1 };
    let dir = sample_dir(id);
    let c001 = dir.path().join(Camera::C001.file_name(id));
    let text = std::fs::read_to_string(&c001).unwrap();
    std::fs::write(&c001, &text[..text.len() / 2]).unwrap();
    let err = fails(&["data", "stats", dir.path().to_str().unwrap()]);
    assert!(err.contains("C001P003A001S001.joint") && err.contains("frame "), "{err}");
}

#[test]
fn missing_c002_skips_the_sample_with_one_warning() {
    let keep = SampleId { performer: 1, scenario: ScenarioId(2), setup: 1 };
    let lose = SampleId { performer: 2, scenario: ScenarioId(2), setup: 1 };
    let dir = sample_dir(keep);
    let other = synthetic::generate(1, lose).unwrap();
    synthetic::write_sample(&other, dir.path()).unwrap();
    std::fs::remove_file(dir.path().join(Camera::C002.file_name(lose))).unwrap();
    std::fs::remove_file(dir.path().join(Camera::C003.file_name(keep))).unwrap(); // optional
    let out = behave().args(["data", "stats", "--json", dir.path().to_str().unwrap()]).output().unwrap();
    assert!(out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("P002A002S001") && stderr.contains("C002P002A002S001.joint"), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["samples"], serde_json::json!(["P001A002S001"]));
}

#[test]
fn an_empty_folder_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let err = fails(&["data", "stats", dir.path().to_str().unwrap()]);
    assert!(err.contains("no samples found"), "{err}");
}

#[test]
fn bad_arguments_exit_non_zero() {
    let out = behave().args(["features", "--body", "9", "--user", "x.joint"]).output().unwrap();
    assert!(!out.status.success());
    let out = behave().args(["synth"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "usage error");
    let err = fails(&["synth", "--out", "/tmp/behave-never", "--scenarios", "A003"]);
    assert!(err.contains("A003"), "{err}");
}

/// One truncated file in a folder of six samples: `behave data stats` and `behave eval` load the
/// other five, name the skipped sample and why (stderr, and the eval report's warnings), and
/// `--strict` refuses the folder with that one line.
#[test]
fn one_broken_file_skips_its_sample_not_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_behave")).args(args).env("BURN_DEVICE", "flex").output().unwrap();
    let folder = dir.path().join("data");
    // Seed 5: recordings the bundled checkpoint was not trained on (it refuses those under --split all).
    assert!(
        run(&["synth", "--out", folder.to_str().unwrap(), "--per-scenario", "2", "--seed", "5", "--scenarios", "A001,A005,A006"])
            .status
            .success()
    );
    let broken = folder.join("C001P001A005S001.joint");
    let bytes = std::fs::read(&broken).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() / 3]).unwrap();

    let o = run(&["data", "stats", folder.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("skipping sample P001A005S001") && stderr.contains("C001P001A005S001.joint"), "{stderr}");
    let stats: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stats["samples"].as_array().unwrap().len(), 5, "{stats}");
    assert!(stats["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("P001A005S001")));

    let report = dir.path().join("report.json");
    let o = run(&[
        "eval",
        "--data",
        folder.to_str().unwrap(),
        "--split",
        "all",
        "--quiet",
        "--no-baselines",
        "--json",
        report.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 sample(s) of the folder skipped"));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["samples"].as_array().unwrap().len(), 5);
    assert!(r["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("P001A005S001")), "{}", r["warnings"]);

    for args in [
        vec!["--strict", "data", "stats", folder.to_str().unwrap()],
        vec!["eval", "--strict", "--data", folder.to_str().unwrap(), "--quiet"],
    ] {
        let o = run(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains("C001P001A005S001.joint"), "{stderr}");
    }
}
