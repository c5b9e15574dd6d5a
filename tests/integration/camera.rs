//! A person at a camera (`behave stream --image/--video`, `behave live --from image://…`):
//! MediaPipe on real photographs that a package ships (scikit-image's astronaut, coffee cup and
//! cat), their landmarks made Kinect joints and sent over TCP into `behave live`, which answers
//! a person and holds for nobody.

use std::path::{Path, PathBuf};
use std::process::Command;

use behave::data::format::{JointFile, KinectJoint};

use crate::live::{Live, bin, last_health, link_log};

/// scikit-image's bundled photographs, or `None` (a skip, or a failure where python is required)
/// when python3 lacks MediaPipe or scikit-image.
pub(crate) fn photos() -> Option<PathBuf> {
    let o = Command::new("python3")
        .args(["-c", "import cv2, mediapipe, skimage, os; print(os.path.join(os.path.dirname(skimage.__file__), 'data'))"])
        .output();
    match o {
        Ok(o) if o.status.success() => Some(PathBuf::from(String::from_utf8_lossy(&o.stdout).trim())),
        _ => {
            crate::support::skip_without("BEHAVE_REQUIRE_PYTHON", "no python3 with mediapipe and scikit-image (bash scripts/setup)");
            None
        }
    }
}

fn length(f: &JointFile, frame: usize, a: KinectJoint, b: KinectJoint) -> f64 {
    let body = f.frames[frame].body(1).expect("the user in slot 1");
    let (p, q) = (body.joint(a), body.joint(b));
    assert!(p.is_tracked() && q.is_tracked(), "{a:?}–{b:?} tracked");
    (((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)) as f64).sqrt()
}

fn c001(dir: &Path) -> JointFile {
    let p = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path()).find(|p| p.to_str().unwrap().contains("C001")).expect("C001");
    JointFile::read(&p).unwrap()
}

#[test]
fn a_photographed_person_drives_the_loop_over_tcp_with_an_adults_proportions() {
    let Some(photos) = photos() else { return };
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let live = Live::start(&["--from", "tcp://127.0.0.1:0", "--exit-on-disconnect", "--quiet", "--record", rec.to_str().unwrap()]);
    let o =
        bin().args(["stream", "--image"]).arg(photos.join("astronaut.png")).args(["--repeat", "30", "--to", &live.url]).output().unwrap();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("sent 30 frames") && said.contains("1 person"), "{said}");
    live.wait();
    let f = c001(&rec);
    assert_eq!(f.frames.len(), 30);
    let body = f.frames[0].body(1).unwrap();
    assert_eq!(body.joints.len(), 25);
    // The synthetic set's mean adult (1.70 m, the proportions the model learnt from):
    // shoulders 0.357 m apart, upper arms 0.316 m.
    let (shoulders, upper_arm) = (0.357, 0.316);
    use KinectJoint as K;
    let within = |got: f64, want: f64| (got / want - 1.0).abs() <= 0.25;
    for k in [0, 29] {
        let span = length(&f, k, K::ShoulderLeft, K::ShoulderRight);
        assert!(within(span, shoulders), "frame {k}: shoulders {span:.3} m");
        // Her right arm is in view; the left is mostly hidden by the helmet she holds (MediaPipe's
        // visibility 0.33: sent as inferred) and comes out short (docs/live.md measures it).
        let right = length(&f, k, K::ShoulderRight, K::ElbowRight);
        assert!(within(right, upper_arm), "frame {k}: right upper arm {right:.3} m");
        let left = length(&f, k, K::ShoulderLeft, K::ElbowLeft);
        assert!(left > 0.5 * upper_arm && left < 1.25 * upper_arm, "frame {k}: left upper arm {left:.3} m");
    }
    // The loop answered her: steps recorded.
    let behaviour: serde_json::Value = serde_json::from_slice(&std::fs::read(rec.join("P900A000S001.behaviour.json")).unwrap()).unwrap();
    let steps = behaviour["episodes"][0]["generated"].as_array().map_or(0, Vec::len);
    assert!(steps >= 5, "{steps} steps");
}

#[test]
fn a_coffee_cup_and_a_cat_are_nobody_and_the_loop_holds() {
    let Some(photos) = photos() else { return };
    let dir = tempfile::tempdir().unwrap();
    for photo in ["coffee.png", "chelsea.png"] {
        let log = dir.path().join(format!("{photo}.jsonl"));
        let live = Live::start(&["--from", "tcp://127.0.0.1:0", "--exit-on-disconnect", "--quiet", "--log", log.to_str().unwrap()]);
        let o = bin().args(["stream", "--image"]).arg(photos.join(photo)).args(["--repeat", "10", "--to", &live.url]).output().unwrap();
        let said = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{photo}: {said}");
        assert!(said.contains("nobody in view; 10 frames: 10 without a person"), "{photo}: {said}");
        live.wait();
        let lines = link_log(&log);
        let h = last_health(&lines);
        assert_eq!(h["counters"]["frames"].as_u64(), Some(10), "{photo}");
        assert_eq!(h["counters"]["no_user"].as_u64(), Some(10), "{photo}");
        assert_eq!(h["counters"]["steps"].as_u64(), Some(0), "{photo}: the robot holds at rest");
        assert_eq!(h["phase"].as_str(), Some("Waiting"), "{photo}");
    }
}

#[test]
fn a_file_that_is_no_photograph_is_one_line_naming_it() {
    let Some(_) = photos() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("not a photo.png");
    std::fs::write(&bad, b"not an image").unwrap();
    let o = bin().args(["stream", "--image"]).arg(&bad).args(["--to", "tcp://127.0.0.1:9"]).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not a photo.png"), "{err}");
}

#[test]
fn of_two_people_the_nearest_or_the_most_central_is_the_user() {
    let Some(photos) = photos() else { return };
    let dir = tempfile::tempdir().unwrap();
    // The astronaut large on the left (near), and small just right of the centre (far).
    let two = dir.path().join("two.png");
    let o = Command::new("python3")
        .args([
            "-c",
            "import sys, cv2, numpy as np\n\
             p = cv2.imread(sys.argv[1]); c = np.full((512, 1024, 3), 90, np.uint8)\n\
             c[:, :512] = p; c[230:486, 470:726] = cv2.resize(p, (256, 256))[:, ::-1]\n\
             cv2.imwrite(sys.argv[2], c)",
        ])
        .arg(photos.join("astronaut.png"))
        .arg(&two)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (rule, left_half) in [("nearest", true), ("central", false)] {
        let rec = dir.path().join(rule);
        let live = Live::start(&["--from", "tcp://127.0.0.1:0", "--exit-on-disconnect", "--quiet", "--record", rec.to_str().unwrap()]);
        let o = bin().args(["stream", "--image"]).arg(&two).args(["--repeat", "12", "--choose", rule, "--to", &live.url]).output().unwrap();
        let said = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{said}");
        assert!(said.contains(&format!("2 people, the {rule} is the user")), "{rule}: {said}");
        live.wait();
        let f = c001(&rec);
        let body = f.frames.last().unwrap().body(1).expect("a user");
        // The shoulders' place in the image (colour pixels) says which one was taken.
        let x = (body.joint(KinectJoint::ShoulderLeft).color_x + body.joint(KinectJoint::ShoulderRight).color_x) / 2.0;
        assert_eq!(x < 512.0, left_half, "{rule}: the user's shoulders at x = {x}");
    }
}
