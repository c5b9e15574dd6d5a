//! The embedded synthetic data behaves like the paper's data: robot angles inside Pepper's
//! limits, a reactive handshake, Table 1 durations, files that load back identically.

use std::collections::BTreeMap;

use behave::data::format::KinectJoint;
use behave::data::synthetic::{self, SynthConfig};
use behave::data::{Dataset, SampleId, ScenarioId};
use behave::robot::PepperJoint;
use behave::robot::kinematics::PaperJoint;

/// The embedded set, generated once for the tests of this file (they share one process).
fn embedded() -> &'static Dataset {
    static SET: std::sync::OnceLock<Dataset> = std::sync::OnceLock::new();
    SET.get_or_init(|| Dataset::embedded().expect("the embedded set generates"))
}

#[test]
fn at_least_99_percent_of_robot_frames_are_inside_the_limits_before_clamping() {
    let ds = embedded();
    let mut frames = 0usize;
    let mut inside = 0usize;
    let mut per_joint: BTreeMap<&str, usize> = BTreeMap::new();
    for s in &ds.samples {
        for a in &s.features.robot {
            frames += 1;
            let v = a.violations();
            if v.is_empty() {
                inside += 1;
            }
            for j in v {
                *per_joint.entry(j.name()).or_default() += 1;
            }
        }
    }
    let share = inside as f64 / frames as f64;
    let mut by_scenario: BTreeMap<String, usize> = BTreeMap::new();
    for s in &ds.samples {
        for a in &s.features.robot {
            for j in a.violations() {
                let (lo, hi) = j.limits();
                let side = if a.get(j) < lo {
                    "low"
                } else if a.get(j) > hi {
                    "high"
                } else {
                    "?"
                };
                *by_scenario.entry(format!("{} {} {side}", s.id.scenario, j.name())).or_default() += 1;
            }
        }
    }
    println!("{by_scenario:#?}");
    println!("inside limits: {inside}/{frames} = {share:.4}; violations by joint: {per_joint:?}");
    assert!(share >= 0.99, "{share}: {per_joint:?}");
}

#[test]
fn handshake_responder_wrist_meets_the_initiators_hand() {
    let config = SynthConfig::new(1, 20, vec![ScenarioId(5)]);
    let mut worst: f64 = 0.0;
    for id in config.ids() {
        let s = synthetic::generate(config.seed, id).unwrap();
        // C003 films both people in one camera frame.
        let c003 = s.c003.as_ref().unwrap();
        let mut best = f64::INFINITY;
        for f in &c003.frames {
            let (Some(resp), Some(user)) = (f.body(0), f.body(1)) else { continue };
            let (w, h) = (resp.joint(KinectJoint::WristRight), user.joint(KinectJoint::HandRight));
            if w.is_tracked() && h.is_tracked() {
                best = best.min((w.position() - h.position()).length());
            }
        }
        println!("{id}: closest wrist-hand distance {best:.3} m");
        worst = worst.max(best);
    }
    assert!(worst < 0.10, "worst closest approach {worst} m");
}

#[test]
fn scenario_durations_are_near_the_papers_table_1() {
    let ds = embedded();
    let mut by: BTreeMap<ScenarioId, Vec<f64>> = BTreeMap::new();
    for s in &ds.samples {
        by.entry(s.id.scenario).or_default().push(s.features.frames_30hz as f64 / 30.0);
    }
    for (id, d) in by {
        let (mean, sd) = id.info().unwrap().duration_s.unwrap();
        let m = d.iter().sum::<f64>() / d.len() as f64;
        let s = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (d.len() - 1) as f64).sqrt();
        println!("{id}: {m:.2} ± {s:.2} s (paper {mean} ± {sd})");
        assert!((m - mean).abs() < 0.5 * sd + 0.3, "{id}: mean {m} vs {mean}");
        assert!(s < 2.0 * sd + 0.3, "{id}: sd {s} vs {sd}");
    }
}

#[test]
fn bows_lean_forward_and_blocks_raise_the_forearms() {
    let ds = embedded();
    for s in &ds.samples {
        let min_hip = s.features.robot.iter().map(|a| a.get(PepperJoint::HipPitch)).fold(f64::INFINITY, f64::min);
        let min_pitch = s.features.robot.iter().map(|a| a.get(PepperJoint::RShoulderPitch)).fold(f64::INFINITY, f64::min);
        // The right wrist's forward reach (body frame: forward is −z), by forward kinematics.
        let wrist_z: Vec<f64> = s.features.robot.iter().map(|a| a.forward_kinematics().get(PaperJoint::RWrist).z).collect();
        let reach = wrist_z[0] - wrist_z.iter().copied().fold(f64::INFINITY, f64::min);
        match s.id.scenario.0 {
            1 | 10 => assert!(min_hip < -0.25, "{}: a bow leans forward ({min_hip})", s.id),
            2 | 11 => assert!(min_hip > -0.2, "{}: a stare does not bow ({min_hip})", s.id),
            8 => assert!(min_pitch < 0.6, "{}: blocking lifts the arm ({min_pitch})", s.id),
            // Hands offered low (0.8 m) to a tall responder bring its hand forward least (the
            // least of the embedded set's 60: 4.1 cm, P029).
            5 => assert!(reach > 0.035, "{}: a handshake brings the right hand forward ({reach} m)", s.id),
            _ => {}
        }
    }
}

#[test]
fn synth_files_load_back_to_the_same_poses() {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig::new(9, 2, behave::data::scenario::PAPER_SCENARIOS.to_vec());
    synthetic::for_each_sample(&config, |s| -> Result<(), Box<dyn std::error::Error>> {
        synthetic::write_sample(&s, dir.path())?;
        Ok(())
    })
    .unwrap();
    let from_disk = Dataset::load_dir(dir.path()).unwrap();
    let in_memory = Dataset::synthetic(&config).unwrap();
    assert_eq!(from_disk.samples.len(), in_memory.samples.len());
    for (a, b) in from_disk.samples.iter().zip(&in_memory.samples) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.features, b.features, "{}", a.id);
    }
    // And the raw frames too, all three views.
    let raw = from_disk.raw_sample(0).unwrap().unwrap();
    let again = synthetic::generate(9, raw.id).unwrap();
    assert_eq!(raw.c001, again.c001);
    assert_eq!(raw.c002, again.c002);
    assert_eq!(raw.c003, again.c003);
}

#[test]
fn the_initiator_enters_and_leaves_the_view() {
    // A001: the user walks in from beyond the Kinect's range; A010: walks out of it.
    for (scenario, entering) in [(1u16, true), (10, false)] {
        let id = SampleId { performer: 1, scenario: ScenarioId(scenario), setup: 1 };
        let s = synthetic::generate(1, id).unwrap();
        let seen: Vec<bool> = s.c001.frames.iter().map(|f| f.body(1).is_some()).collect();
        let (first, last) = (seen[..10].iter().any(|&b| b), seen[seen.len() - 10..].iter().any(|&b| b));
        if entering {
            assert!(!first && seen.iter().any(|&b| b), "{id}: not visible at first, then visible");
        } else {
            assert!(seen[..10].iter().all(|&b| b) || first, "{id}: visible at first");
            assert!(!last, "{id}: gone at the end");
        }
    }
}

/// Where the initiator offers its hand must be visible in the user pose the network reads (the
/// direction vectors of Eq. 3 do not see where the body stands, only how its limbs point): a
/// hand offered further to the responder's right turns the initiator's right arm that way, and
/// a higher hand raises it.
#[test]
fn a_handshake_target_shows_in_the_direction_of_the_users_arm() {
    use behave::data::extraction::Features;
    use behave::data::synthetic::scenes::HandshakeTarget;
    let id = SampleId { performer: 1, scenario: ScenarioId(5), setup: 1 };
    // The right arm's directions v(7→8) + v(8→9) (values 18..24), summed, when the hand is
    // furthest out.
    let forearm = |right_m: f64, height_m: f64| {
        let f = Features::extract(&synthetic::handshake_sample(1, id, HandshakeTarget { right_m, height_m, forward_m: 0.4 })).unwrap();
        let reach = |u: &[f32; 25]| -u[23];
        let at = f.user.iter().max_by(|a, b| reach(a).total_cmp(&reach(b))).unwrap();
        [(at[18] + at[21]) as f64, (at[19] + at[22]) as f64, (at[20] + at[23]) as f64]
    };
    let (left, right) = (forearm(-0.1, 1.0), forearm(0.4, 1.0));
    let (low, high) = (forearm(0.15, 0.85), forearm(0.15, 1.2));
    println!("forearm: left {left:?} right {right:?} low {low:?} high {high:?}");
    let apart = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    let (sideways, upwards) = (apart(left, right), apart(low, high));
    println!("arm directions change by {sideways:.3} (sideways) and {upwards:.3} (upwards)");
    assert!(sideways > 0.8, "the arm turns with a target further right ({sideways})");
    assert!(upwards > 0.2, "the arm turns with a higher target ({upwards})");
}

/// The named sets' sides: the embedded set keeps the paper set's test samples on its test side
/// (so a model trained on it has not seen them), every scenario has a validation side, and the
/// benchmark is test throughout; `behave data stats` reads a set by its name.
#[test]
fn the_named_sets_keep_their_sides() {
    use behave::data::synthetic::NamedSet;
    use behave::data::windows::SplitSide;
    let side_of = |set: NamedSet| -> BTreeMap<SampleId, SplitSide> {
        let ds = Dataset::synthetic(&set.config()).unwrap();
        ds.samples.iter().map(|s| s.id).zip(ds.splits()).collect()
    };
    let (embedded, paper, benchmark) = (side_of(NamedSet::Embedded), side_of(NamedSet::Paper), side_of(NamedSet::Benchmark));
    for (id, side) in &paper {
        assert_eq!(embedded[id], *side, "{id}: the same side in both sets");
    }
    assert_eq!(paper.values().filter(|s| **s == SplitSide::Test).count(), 14, "the paper-sized split");
    for scenario in behave::data::scenario::PAPER_SCENARIOS {
        let count = |want| embedded.iter().filter(|(id, s)| id.scenario == scenario && **s == want).count();
        assert!(count(SplitSide::Validation) >= 5 && count(SplitSide::Test) >= 5 && count(SplitSide::Train) >= 45, "{scenario}");
    }
    assert!(benchmark.values().all(|s| *s == SplitSide::Test));
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_behave")).args(["data", "stats", "embedded:benchmark", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stats["total"]["test"]["samples"], 210);
    assert_eq!(stats["total"]["train"]["samples"], 0);
    assert!(stats["dataset"].as_str().unwrap().starts_with("embedded benchmark"));
}
