//! The handshake sweep (the paper's Fig. 6 made a measured claim): for a grid of user hand
//! targets, synthesise the "lift arm to shake hands" user with the data's own generator, run
//! the closed-loop generation, and record where the robot's right wrist is at its key pose.
//! Least-squares slope and Pearson r of robot wrist vs user hand, per axis, and the gap between
//! the two hands.
//!
//! Frames: the robot stands at the origin of the responder's place, its torso (the hip pitch
//! joint) [`TORSO_HEIGHT_M`] above the floor as drawn in the viewport; *lateral* is to the
//! robot's right, *vertical* is height above the floor, both in metres.

use serde::Serialize;

use crate::data::extraction::Features;
use crate::data::synthetic::{self, scenes::HandshakeTarget};
use crate::data::{SampleId, ScenarioId};
use crate::generate::{self, Behaviour};
use crate::metrics::key_pose;
use crate::model::ModelConfig;
use crate::model::network::Generator;
use crate::robot::kinematics::PaperJoint;

/// The robot's torso above the floor (the viewport's floor sits this far below it).
pub const TORSO_HEIGHT_M: f64 = -crate::render::scene::FLOOR_Y as f64;
/// How far in front of the robot the user's hand goes (metres, fixed over the grid).
pub const FORWARD_M: f64 = 0.40;
/// The grid's span: to the robot's right (negative: its left) and above the floor.
pub const LATERAL_RANGE_M: (f64, f64) = (-0.15, 0.45);
pub const HEIGHT_RANGE_M: (f64, f64) = (0.80, 1.25);

/// One target of the grid and what the robot did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The user's hand target: lateral (to the robot's right) and height above the floor.
    pub target_lateral_m: f64,
    pub target_height_m: f64,
    /// The robot's right wrist at its key pose, same axes.
    pub robot_lateral_m: f64,
    pub robot_height_m: f64,
    /// Distance between the robot's right wrist and the user's hand target (3D).
    pub gap_m: f64,
    pub key_frame: usize,
}

/// Least-squares fit of y on x and the correlation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AxisFit {
    pub slope: f64,
    pub r: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepReport {
    pub lateral: AxisFit,
    pub vertical: AxisFit,
    pub gap_mean_m: f64,
    pub gap_max_m: f64,
    pub points: Vec<SweepPoint>,
}

/// Slope of the least-squares line of `y` on `x`, and Pearson's r (0 when either is constant).
pub fn fit(x: &[f64], y: &[f64]) -> AxisFit {
    let n = x.len().min(y.len()) as f64;
    if n < 2.0 {
        return AxisFit { slope: 0.0, r: 0.0 };
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let r = if sxx > 0.0 && syy > 0.0 { sxy / (sxx * syy).sqrt() } else { 0.0 };
    AxisFit { slope, r }
}

/// The grid's targets, `cols` lateral × `rows` heights.
pub fn grid(cols: usize, rows: usize) -> Vec<HandshakeTarget> {
    let at = |(a, b): (f64, f64), i: usize, n: usize| if n < 2 { (a + b) / 2.0 } else { a + (b - a) * i as f64 / (n - 1) as f64 };
    (0..rows)
        .flat_map(|j| (0..cols).map(move |i| HandshakeTarget { right_m: at(LATERAL_RANGE_M, i, cols), height_m: at(HEIGHT_RANGE_M, j, rows), forward_m: FORWARD_M }))
        .collect()
}

/// The handshake sample of `performer` reaching for each target (deterministic in `seed`).
pub fn samples(targets: &[HandshakeTarget], seed: u64, performer: u16) -> Result<Vec<Features>, crate::data::extraction::ExtractError> {
    targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let id = SampleId { performer, scenario: ScenarioId(5), setup: k as u16 + 1 };
            Features::extract(&synthetic::handshake_sample(seed, id, *t))
        })
        .collect()
}

/// Where a behaviour's right wrist is at its key pose: (lateral, height) and the 3D point in
/// the responder's world (x to the robot's left, y up, z forward), and the key frame.
fn wrist_at_key(b: &Behaviour) -> Option<(f64, f64, glam::DVec3, usize)> {
    let k = key_pose(&b.positions).ok()?;
    let w = b.positions[k].get(PaperJoint::RWrist);
    // Body frame (x right, y up, z back) → the world of the synthetic scene (robot faces +z).
    let world = glam::DVec3::new(-w.x, TORSO_HEIGHT_M + w.y, -w.z);
    Some((w.x, TORSO_HEIGHT_M + w.y, world, k))
}

/// Scores behaviours (one per target, in order).
pub fn report(targets: &[HandshakeTarget], behaviours: &[Behaviour]) -> SweepReport {
    let points: Vec<SweepPoint> = targets
        .iter()
        .zip(behaviours)
        .filter_map(|(t, b)| {
            let (lateral, height, world, key_frame) = wrist_at_key(b)?;
            Some(SweepPoint {
                target_lateral_m: t.right_m,
                target_height_m: t.height_m,
                robot_lateral_m: lateral,
                robot_height_m: height,
                gap_m: world.distance(t.world()),
                key_frame,
            })
        })
        .collect();
    let col = |f: fn(&SweepPoint) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let lateral = fit(&col(|p| p.target_lateral_m), &col(|p| p.robot_lateral_m));
    let vertical = fit(&col(|p| p.target_height_m), &col(|p| p.robot_height_m));
    let gaps = col(|p| p.gap_m);
    let gap_mean_m = if gaps.is_empty() { f64::NAN } else { gaps.iter().sum::<f64>() / gaps.len() as f64 };
    let gap_max_m = gaps.iter().copied().fold(f64::NAN, f64::max);
    SweepReport { lateral, vertical, gap_mean_m, gap_max_m, points }
}

/// The sweep with a generator: closed-loop generation of every target's sample.
pub fn sweep(g: &Generator, config: &ModelConfig, features: &[Features], targets: &[HandshakeTarget], device: &burn::tensor::Device) -> SweepReport {
    let refs: Vec<&Features> = features.iter().collect();
    let behaviours = generate::generate(g, config, &refs, device, |_, _| {});
    report(targets, &behaviours)
}

/// The same statistics for the recorded responders (what the data teaches: a ceiling).
pub fn ground_truth(features: &[Features], targets: &[HandshakeTarget]) -> SweepReport {
    let behaviours: Vec<Behaviour> = features.iter().map(Behaviour::ground_truth).collect();
    report(targets, &behaviours)
}

/// The sweep's chart: targets (grey) and reached wrist positions (orange), lateral × height,
/// each pair joined.
pub fn plot(path: &std::path::Path, model: &SweepReport, gt: Option<&SweepReport>, title: &str) -> Result<(), String> {
    let mut series = vec![crate::plot::PairSeries {
        name: "model".into(),
        pairs: model.points.iter().map(|p| ((p.target_lateral_m, p.target_height_m), (p.robot_lateral_m, p.robot_height_m))).collect(),
    }];
    if let Some(gt) = gt {
        series.push(crate::plot::PairSeries {
            name: "ground truth".into(),
            pairs: gt.points.iter().map(|p| ((p.target_lateral_m, p.target_height_m), (p.robot_lateral_m, p.robot_height_m))).collect(),
        });
    }
    crate::plot::pair_chart(path, title, "to the robot's right (m)", "height above the floor (m)", &series, (900, 720))
}

/// The live demonstration: a user reaching for a target that can move at any moment, and the
/// robot's response generated one 10 Hz step at a time, as on a robot.
pub struct LiveHandshake {
    pub seed: u64,
    pub performer: u16,
    pub target: HandshakeTarget,
    /// The user's motion toward the current target (and the recorded responder's reaction).
    pub features: Features,
    /// The user in the viewport's frame at 10 Hz.
    pub user: Vec<Option<crate::render::scene::UserSkeleton>>,
    /// What the robot did so far, one pose per step (unclamped, as generated).
    pub generated: Vec<crate::robot::PepperAngles>,
    stepper: generate::Stepper,
    series: crate::data::windows::Series,
    /// Targets the user was sent to, with the frame from which each held.
    pub target_changes: Vec<(usize, HandshakeTarget)>,
}

/// The presets of the paper's Fig. 6 (and the middle).
pub fn preset(name: &str) -> Option<HandshakeTarget> {
    let (right_m, height_m) = match name {
        "left" => (-0.10, 1.00),
        "right" => (0.40, 1.00),
        "high" => (0.15, 1.22),
        "low" => (0.15, 0.82),
        "middle" => (0.15, 1.00),
        _ => return None,
    };
    Some(HandshakeTarget { right_m, height_m, forward_m: FORWARD_M })
}

fn live_features(seed: u64, performer: u16, target: HandshakeTarget) -> Result<(Features, Vec<Option<crate::render::scene::UserSkeleton>>), crate::data::extraction::ExtractError> {
    let id = SampleId { performer, scenario: ScenarioId(5), setup: 1 };
    let sample = synthetic::handshake_sample(seed, id, target);
    let f = Features::extract(&sample)?;
    let track = crate::render::scene::user_track(&sample.c001, crate::data::USER_SLOT);
    let mut last = None;
    let user = (0..f.len())
        .map(|i| {
            if let Some(Some(s)) = track.get(i * crate::data::extraction::DOWNSAMPLE) {
                last = Some(*s);
            }
            last
        })
        .collect();
    Ok((f, user))
}

impl LiveHandshake {
    pub fn new(seed: u64, performer: u16, target: HandshakeTarget, config: &ModelConfig) -> Result<LiveHandshake, crate::data::extraction::ExtractError> {
        let (features, user) = live_features(seed, performer, target)?;
        let series = crate::data::windows::Series::new(&features, config.variant.user_encoding(), config.variant.robot_encoding());
        let stepper = generate::Stepper::new(config, series.robot_at(0));
        let first = features.robot.first().map(|a| a.clamped()).unwrap_or_default();
        Ok(LiveHandshake { seed, performer, target, features, user, generated: vec![first], stepper, series, target_changes: vec![(0, target)] })
    }

    pub fn frames(&self) -> usize {
        self.features.len()
    }

    /// Sends the user's hand somewhere else from now on: the rest of the user's motion is
    /// synthesised again toward `target`; what the robot did so far stays.
    pub fn set_target(&mut self, target: HandshakeTarget, config: &ModelConfig) -> Result<(), crate::data::extraction::ExtractError> {
        let (features, user) = live_features(self.seed, self.performer, target)?;
        let now = self.generated.len().saturating_sub(1);
        // The past stays as it was seen; the future follows the new target.
        let keep = now.min(self.user.len()).min(user.len());
        let mut merged = self.user[..keep].to_vec();
        merged.extend_from_slice(&user[keep..]);
        self.user = merged;
        let mut f = features;
        for k in 0..keep.min(f.user.len()).min(self.features.user.len()) {
            f.user[k] = self.features.user[k];
            f.user_3d[k] = self.features.user_3d[k];
        }
        self.series = crate::data::windows::Series::new(&f, config.variant.user_encoding(), config.variant.robot_encoding());
        self.features = f;
        self.target = target;
        self.target_changes.push((now, target));
        Ok(())
    }

    /// Generates the next robot pose (false at the end of the user's motion).
    pub fn step(&mut self, g: &crate::model::host::HostGenerator) -> bool {
        let t = self.generated.len() - 1;
        if t + 1 >= self.frames() {
            return false;
        }
        let next = self.stepper.step(g, self.series.user_at(t as isize));
        self.generated.push(next);
        true
    }

    /// The robot's behaviour so far (clamped, with FK).
    pub fn behaviour(&self) -> Behaviour {
        Behaviour::from_raw_angles(self.generated.iter().copied())
    }

    /// Per generated frame: the distance between the user's right hand and the robot's right
    /// wrist, both as the viewport places them (metres).
    pub fn hand_gap(&self) -> Vec<f64> {
        let b = self.behaviour();
        b.positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let w = p.get(PaperJoint::RWrist).as_vec3();
                match self.user.get(i).copied().flatten().and_then(|s| crate::inspect::right_hand(&s)) {
                    Some(h) => h.distance(w) as f64,
                    None => f64::NAN,
                }
            })
            .collect()
    }

    /// The robot's right wrist per generated frame: (to its right, height above the floor).
    pub fn robot_hand(&self) -> Vec<(f64, f64)> {
        self.behaviour().positions.iter().map(|p| {
            let w = p.get(PaperJoint::RWrist);
            (w.x, TORSO_HEIGHT_M + w.y)
        }).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_known_line_and_correlation() {
        let x: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
        let y: Vec<f64> = x.iter().map(|v| 0.7 * v + 0.2).collect();
        let f = fit(&x, &y);
        assert!((f.slope - 0.7).abs() < 1e-12 && (f.r - 1.0).abs() < 1e-12);
        let down: Vec<f64> = x.iter().map(|v| -2.0 * v).collect();
        let f = fit(&x, &down);
        assert!((f.slope + 2.0).abs() < 1e-12 && (f.r + 1.0).abs() < 1e-12);
        // A known r: y = x + e with e orthogonal to x and |e| chosen so r = 0.6.
        let xs = [-1.0, 0.0, 1.0, -1.0, 0.0, 1.0];
        let e = [1.0, -2.0, 1.0, -1.0, 2.0, -1.0];
        // Σx² = 4, Σe² = 12, Σxe = 0: r = 2 / sqrt(4 (4 + 12 a²)) with y = x + a e.
        let a = (1.0f64 / 0.36 - 1.0).sqrt() / 3.0f64.sqrt();
        let ys: Vec<f64> = xs.iter().zip(e).map(|(x, e)| x + a * e).collect();
        let f = fit(&xs, &ys);
        assert!((f.slope - 1.0).abs() < 1e-12 && (f.r - 0.6).abs() < 1e-9, "{f:?}");
        assert_eq!(fit(&[1.0, 1.0], &[2.0, 3.0]), AxisFit { slope: 0.0, r: 0.0 });
    }

    #[test]
    fn live_steps_to_the_end_and_a_moved_target_changes_only_the_future() {
        let dev = burn::tensor::Device::flex();
        let c = ModelConfig::paper(crate::model::Variant::Full);
        let g = crate::model::host::HostGenerator::new(&Generator::new(&c, &dev));
        let mut live = LiveHandshake::new(1, 1, preset("low").unwrap(), &c).unwrap();
        for _ in 0..5 {
            assert!(live.step(&g));
        }
        let before = live.user.clone();
        live.set_target(preset("high").unwrap(), &c).unwrap();
        assert_eq!(live.user[..5], before[..5], "the past is kept");
        // The hand's highest point (the handshake itself).
        let hand = |u: &[Option<crate::render::scene::UserSkeleton>]| u.iter().flatten().filter_map(crate::inspect::right_hand).map(|p| p.y).fold(f32::MIN, f32::max);
        assert!(hand(&live.user) > hand(&before) + 0.2, "the user's hand now goes higher");
        while live.step(&g) {}
        assert_eq!(live.generated.len(), live.frames());
        assert_eq!(live.hand_gap().len(), live.frames());
        assert_eq!(live.target_changes.len(), 2);
    }

    #[test]
    fn the_grid_spans_its_ranges() {
        let g = grid(5, 3);
        assert_eq!(g.len(), 15);
        assert!((g[0].right_m - LATERAL_RANGE_M.0).abs() < 1e-12);
        assert!((g[4].right_m - LATERAL_RANGE_M.1).abs() < 1e-12);
        assert!((g[14].height_m - HEIGHT_RANGE_M.1).abs() < 1e-12);
        assert!(g.iter().all(|t| t.forward_m == FORWARD_M));
    }

    #[test]
    fn the_ground_truth_follows_the_hand_and_the_sweep_is_deterministic() {
        let targets = grid(3, 3);
        let f = samples(&targets, 1, 1).unwrap();
        let a = ground_truth(&f, &targets);
        let b = ground_truth(&samples(&targets, 1, 1).unwrap(), &targets);
        assert_eq!(a, b);
        assert_eq!(a.points.len(), 9);
        assert!(a.lateral.r > 0.5 && a.vertical.r > 0.5, "the recorded responder's hand follows: {:?} {:?}", a.lateral, a.vertical);
    }
}
