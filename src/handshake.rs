//! The handshake sweep (the paper's Fig. 6 made a measured claim): for a grid of user hand
//! targets, synthesise the "lift arm to shake hands" user with the data's own generator, run
//! the closed-loop generation, and record where the robot's right wrist is at its key pose.
//! Least-squares slope and Pearson r of robot wrist vs user hand, per axis, and the gap between
//! the two hands.
//!
//! Three rows: the recorded responders (what the data teaches), the learned model alone, and
//! the learned model with [`crate::generate::reach`] (its hand retargeted to the user's with
//! Pepper's own arm).
//!
//! Frames: the robot stands at the origin of the responder's place, its torso (the hip pitch
//! joint) [`TORSO_HEIGHT_M`] above the floor as drawn in the viewport; *lateral* is to the
//! robot's right, *vertical* is height above the floor, both in metres. The robot's hand is
//! where the real robot's would be ([`crate::robot::arm::right_hand`], the URDF's arm and
//! gripper), for every row.

use serde::Serialize;

use crate::data::extraction::Features;
use crate::data::placement::UserSkeleton;
use crate::data::synthetic::{self, scenes::HandshakeTarget};
use crate::data::{SampleId, ScenarioId};
use crate::generate::reach::{self, UserHand};
use crate::generate::{self, Behaviour};
use crate::metrics::key_pose;
use crate::model::ModelConfig;
use crate::model::network::Generator;

/// The robot's torso above the floor (the viewport's floor sits this far below it).
pub const TORSO_HEIGHT_M: f64 = -crate::data::placement::FLOOR_Y as f64;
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
    /// The robot's right hand at its key pose, same axes.
    pub robot_lateral_m: f64,
    pub robot_height_m: f64,
    /// The user's tracked right hand at that frame, same axes (the target where it is not
    /// tracked). The synthetic user does not put its hand exactly on the target: it offers it
    /// where a human responder, who does not step, can comfortably take it (low targets end
    /// higher), so this is what a robot meeting the hand has to follow.
    pub user_lateral_m: f64,
    pub user_height_m: f64,
    /// Distance between the robot's right hand and the user's tracked right hand at that frame
    /// (3D; the target where the hand is not tracked).
    pub gap_m: f64,
    /// The frame read: the moment of the handshake ([`handshake_frame`]).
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
    /// The robot's hand against the targets.
    pub lateral: AxisFit,
    pub vertical: AxisFit,
    /// The robot's hand against the user's hand at the same moment (does it follow the hand?).
    pub hand_lateral: AxisFit,
    pub hand_vertical: AxisFit,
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
        .flat_map(|j| {
            (0..cols).map(move |i| HandshakeTarget {
                right_m: at(LATERAL_RANGE_M, i, cols),
                height_m: at(HEIGHT_RANGE_M, j, rows),
                forward_m: FORWARD_M,
            })
        })
        .collect()
}

/// One user of the sweep: the sample's features and the user as the robot sees them.
pub struct SweepUser {
    pub features: Features,
    /// The user's right hand per 10 Hz frame (robot frame).
    pub hands: Vec<Option<UserHand>>,
}

/// The handshake sample of `performer` reaching for each target (deterministic in `seed`).
pub fn samples(targets: &[HandshakeTarget], seed: u64, performer: u16) -> Result<Vec<SweepUser>, crate::data::extraction::ExtractError> {
    targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let id = SampleId { performer, scenario: ScenarioId(5), setup: k as u16 + 1 };
            let (features, user) = user_of(seed, id, *t)?;
            Ok(SweepUser { features, hands: reach::user_hands(&user) })
        })
        .collect()
}

/// A handshake sample's features and its user at 10 Hz in the robot's frame, placed where the
/// user really stood relative to the responder (not where the front camera beside it saw it:
/// the robot's own sensor is at the robot) — the last tracked skeleton held over untracked
/// frames.
fn user_of(
    seed: u64,
    id: SampleId,
    target: HandshakeTarget,
) -> Result<(Features, Vec<Option<UserSkeleton>>), crate::data::extraction::ExtractError> {
    let (sample, camera) = synthetic::handshake_sample_filmed(seed, id, target);
    let f = Features::extract(&sample)?;
    // World (responder at the origin facing +z, y up from the floor) → the robot's frame
    // (x right, y up from the hip pitch joint, z back).
    let track = crate::data::placement::placed_track(&sample.c001, crate::data::USER_SLOT, |p| {
        let w = camera.to_world(p);
        glam::Vec3::new(-w.x as f32, (w.y - TORSO_HEIGHT_M) as f32, -w.z as f32)
    });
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

/// The moment of the handshake: the middle of the user's hold. Of the frames where the user's
/// hand is held out toward the robot (within [`OUT_M`] of its farthest: not the way up), those
/// within [`HOLD_M`] of its nearest approach to the target; the middle one. The same frame for
/// every row. None where the hand is never tracked (the robot's key pose is read then).
pub fn handshake_frame(hands: &[Option<UserHand>], target: &HandshakeTarget) -> Option<usize> {
    let t = glam::DVec3::new(target.right_m, target.height_m - TORSO_HEIGHT_M, -target.forward_m);
    let hands: Vec<(usize, UserHand)> = hands.iter().enumerate().filter_map(|(i, h)| h.map(|h| (i, h))).collect();
    let farthest = hands.iter().map(|x| x.1.held_out_m).fold(f64::NEG_INFINITY, f64::max);
    let out: Vec<(usize, f64)> =
        hands.iter().filter(|x| x.1.held_out_m >= farthest - OUT_M).map(|x| (x.0, x.1.position.distance(t))).collect();
    let nearest = out.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    let hold: Vec<usize> = out.iter().filter(|x| x.1 <= nearest + HOLD_M).map(|x| x.0).collect();
    hold.get(hold.len() / 2).copied()
}

/// How far short of its farthest the user's hand still counts as held out (metres).
pub const OUT_M: f64 = 0.10;
/// How close to its nearest approach to the target the held-out hand counts as holding.
pub const HOLD_M: f64 = 0.03;

/// Where a behaviour's right hand is at frame `at` (its key pose when None): (lateral, height)
/// and the 3D point in the responder's world (x to the robot's left, y up, z forward), and the
/// frame.
fn hand_at(b: &Behaviour, at: Option<usize>) -> Option<(f64, f64, glam::DVec3, usize)> {
    let k = match at {
        Some(k) => k.min(b.len().checked_sub(1)?),
        None => key_pose(&b.positions).ok()?,
    };
    let w = b.right_hand(k);
    // Body frame (x right, y up, z back) → the world of the synthetic scene (robot faces +z).
    let world = glam::DVec3::new(-w.x, TORSO_HEIGHT_M + w.y, -w.z);
    Some((w.x, TORSO_HEIGHT_M + w.y, world, k))
}

/// Scores behaviours (one per target, in order).
/// Scores behaviours (one per target and user, in order), each read at the moment of the
/// handshake ([`handshake_frame`]).
pub fn report(targets: &[HandshakeTarget], users: &[SweepUser], behaviours: &[Behaviour]) -> SweepReport {
    let points: Vec<SweepPoint> = targets
        .iter()
        .zip(users)
        .zip(behaviours)
        .filter_map(|((t, u), b)| {
            let (lateral, height, world, key_frame) = hand_at(b, handshake_frame(&u.hands, t))?;
            // The hands meet or not: the user's tracked hand then (the target where untracked).
            let robot = b.right_hand(key_frame);
            let (gap_m, user_lateral_m, user_height_m) = match u.hands.get(key_frame).copied().flatten() {
                Some(h) => (robot.distance(h.position), h.position.x, TORSO_HEIGHT_M + h.position.y),
                None => (world.distance(t.world()), t.right_m, t.height_m),
            };
            Some(SweepPoint {
                target_lateral_m: t.right_m,
                target_height_m: t.height_m,
                robot_lateral_m: lateral,
                robot_height_m: height,
                user_lateral_m,
                user_height_m,
                gap_m,
                key_frame,
            })
        })
        .collect();
    let col = |f: fn(&SweepPoint) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let lateral = fit(&col(|p| p.target_lateral_m), &col(|p| p.robot_lateral_m));
    let vertical = fit(&col(|p| p.target_height_m), &col(|p| p.robot_height_m));
    let hand_lateral = fit(&col(|p| p.user_lateral_m), &col(|p| p.robot_lateral_m));
    let hand_vertical = fit(&col(|p| p.user_height_m), &col(|p| p.robot_height_m));
    let gaps = col(|p| p.gap_m);
    let gap_mean_m = if gaps.is_empty() { f64::NAN } else { gaps.iter().sum::<f64>() / gaps.len() as f64 };
    let gap_max_m = gaps.iter().copied().fold(f64::NAN, f64::max);
    SweepReport { lateral, vertical, hand_lateral, hand_vertical, gap_mean_m, gap_max_m, points }
}

/// The user's own hand at the moment of the handshake against the targets (lateral, vertical):
/// how far the hand a robot has to meet follows the grid.
pub fn user_hand_fit(report: &SweepReport) -> (AxisFit, AxisFit) {
    let col = |f: fn(&SweepPoint) -> f64| report.points.iter().map(f).collect::<Vec<f64>>();
    (fit(&col(|p| p.target_lateral_m), &col(|p| p.user_lateral_m)), fit(&col(|p| p.target_height_m), &col(|p| p.user_height_m)))
}

/// The sweep's three rows (and, for a generator that samples, each draw's).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepRows {
    pub recorded: SweepReport,
    /// The learned handshake: for a generator that samples, the mean of its draws per target.
    pub learned: SweepReport,
    pub reach: SweepReport,
    /// A generator that samples: every draw's own sweep (draw k of every target).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub draws: Vec<SweepReport>,
}

impl SweepRows {
    /// The smallest r over the draws on each axis (lateral, vertical), where there are draws.
    pub fn weakest_draw(&self) -> Option<(f64, f64)> {
        let min = |f: fn(&SweepReport) -> f64| self.draws.iter().map(f).fold(f64::INFINITY, f64::min);
        (!self.draws.is_empty()).then(|| (min(|r| r.lateral.r), min(|r| r.vertical.r)))
    }
}

/// The sweep with a generator: closed-loop generation of every target's sample, alone and
/// with reach, beside the recorded responders. A generator that samples makes `draws.samples`
/// draws a target (under `draws.seed`): the learned row is their mean, `draws` each one.
pub fn sweep(
    g: &Generator,
    config: &ModelConfig,
    users: &[SweepUser],
    targets: &[HandshakeTarget],
    draws: crate::eval::DrawPlan,
    device: &burn::tensor::Device,
) -> SweepRows {
    let refs: Vec<&Features> = users.iter().map(|u| &u.features).collect();
    let k = draws.for_method(config.samples());
    let by_draw: Vec<Vec<Behaviour>> = (0..k as u64)
        .map(|index| generate::generate(g, config, &refs, generate::Draw { seed: draws.seed, index }, device, |_, _| {}))
        .collect();
    let learned: Vec<Behaviour> = if k > 1 {
        (0..refs.len()).map(|i| crate::eval::sampling::draw_mean(&by_draw.iter().map(|d| &d[i]).collect::<Vec<_>>())).collect()
    } else {
        by_draw[0].clone()
    };
    let reached: Vec<Behaviour> = learned.iter().zip(users).map(|(b, u)| reach::apply(b, &u.hands).0).collect();
    let per_draw = if k > 1 { by_draw.iter().map(|d| report(targets, users, d)).collect() } else { Vec::new() };
    SweepRows {
        recorded: ground_truth(users, targets),
        learned: report(targets, users, &learned),
        reach: report(targets, users, &reached),
        draws: per_draw,
    }
}

/// The same statistics for the recorded responders (what the data teaches: a ceiling).
pub fn ground_truth(users: &[SweepUser], targets: &[HandshakeTarget]) -> SweepReport {
    let behaviours: Vec<Behaviour> = users.iter().map(|u| Behaviour::ground_truth(&u.features)).collect();
    report(targets, users, &behaviours)
}

/// The sweep's chart: each row's reached hand positions joined to their targets, lateral ×
/// height, and where the user's own hand was at that moment.
pub fn plot(path: &std::path::Path, rows: &SweepRows, title: &str) -> Result<(), crate::plot::PlotError> {
    let mut series: Vec<crate::plot::PairSeries> =
        [("recorded responders", &rows.recorded), ("learned", &rows.learned), ("learned + reach", &rows.reach)]
            .into_iter()
            .map(|(name, r)| crate::plot::PairSeries {
                name: format!("robot's right hand: {name}"),
                pairs: r.points.iter().map(|p| ((p.target_lateral_m, p.target_height_m), (p.robot_lateral_m, p.robot_height_m))).collect(),
            })
            .collect();
    series.push(crate::plot::PairSeries {
        name: "the user's right hand then".into(),
        pairs: rows.learned.points.iter().map(|p| ((p.target_lateral_m, p.target_height_m), (p.user_lateral_m, p.user_height_m))).collect(),
    });
    crate::plot::pair_chart(path, title, "to the robot's right (m)", "height above the floor (m)", &series, (900, 720))
}

/// The live demonstration: a user reaching for a target that can move at any moment, and the
/// robot's response generated one 10 Hz step at a time, as on a robot — the learned pose and,
/// beside it, the command with reach (both kept, so the window can show either).
pub struct LiveHandshake {
    pub seed: u64,
    pub performer: u16,
    pub target: HandshakeTarget,
    /// The user's motion toward the current target (and the recorded responder's reaction).
    pub features: Features,
    /// The user in the viewport's frame at 10 Hz.
    pub user: Vec<Option<UserSkeleton>>,
    /// What the robot did so far, one pose per step (unclamped, as generated).
    pub generated: Vec<crate::robot::PepperAngles>,
    /// The commands with reach, one per generated pose (inside the limits), their weights and
    /// where the base stood.
    pub reached: Vec<crate::robot::PepperAngles>,
    pub reach_weight: Vec<f64>,
    pub reach_base: Vec<glam::DVec3>,
    stepper: generate::Stepper,
    reach: reach::Reach,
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

fn live_features(
    seed: u64,
    performer: u16,
    target: HandshakeTarget,
) -> Result<(Features, Vec<Option<UserSkeleton>>), crate::data::extraction::ExtractError> {
    user_of(seed, SampleId { performer, scenario: ScenarioId(5), setup: 1 }, target)
}

impl LiveHandshake {
    pub fn new(
        seed: u64,
        performer: u16,
        target: HandshakeTarget,
        config: &ModelConfig,
    ) -> Result<LiveHandshake, crate::data::extraction::ExtractError> {
        let (features, user) = live_features(seed, performer, target)?;
        let series = crate::data::windows::Series::new(&features, config.variant.user_encoding(), config.variant.robot_encoding());
        let stepper = generate::Stepper::new(config, series.robot_at(0), generate::Draw::nth(0).latent(config, features.id));
        let first = features.robot.first().map(|a| a.clamped()).unwrap_or_default();
        let mut reach = reach::Reach::new();
        let hand = user.first().copied().flatten().as_ref().and_then(UserHand::from_skeleton);
        let command = reach.step(&first, hand.as_ref());
        Ok(LiveHandshake {
            seed,
            performer,
            target,
            features,
            user,
            generated: vec![first],
            reached: vec![command.angles],
            reach_weight: vec![command.weight],
            reach_base: vec![command.base],
            stepper,
            reach,
            series,
            target_changes: vec![(0, target)],
        })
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

    /// Generates the next robot pose and its command with reach (false at the end of the
    /// user's motion). Both see only the user up to now.
    pub fn step(&mut self, g: &crate::model::host::HostGenerator) -> bool {
        let t = self.generated.len() - 1;
        if t + 1 >= self.frames() {
            return false;
        }
        let next = self.stepper.step(g, self.series.user_at(t as isize));
        let hand = self.user.get(t).copied().flatten().as_ref().and_then(UserHand::from_skeleton);
        let command = self.reach.step(&next, hand.as_ref());
        self.generated.push(next);
        self.reached.push(command.angles);
        self.reach_weight.push(command.weight);
        self.reach_base.push(command.base);
        true
    }

    /// The robot's behaviour so far (clamped, with FK): learned alone, or the commands with
    /// reach.
    pub fn behaviour(&self, with_reach: bool) -> Behaviour {
        if with_reach {
            let mut b = Behaviour::from_raw_angles(self.reached.iter().copied());
            b.set_base(self.reach_base.clone());
            b
        } else {
            Behaviour::from_raw_angles(self.generated.iter().copied())
        }
    }

    /// Per generated frame: the distance between the user's right hand and the robot's right
    /// hand (where the real robot's would be), both as the viewport places them (metres).
    pub fn hand_gap(&self, with_reach: bool) -> Vec<f64> {
        let b = self.behaviour(with_reach);
        (0..b.len())
            .map(|i| {
                let w = b.right_hand(i).as_vec3();
                match self.user.get(i).copied().flatten().and_then(|s| crate::data::placement::right_hand(&s)) {
                    Some(h) => h.distance(w) as f64,
                    None => f64::NAN,
                }
            })
            .collect()
    }

    /// The moment of the handshake so far ([`handshake_frame`] toward the current target).
    pub fn handshake_frame(&self) -> Option<usize> {
        let n = self.generated.len().min(self.user.len());
        handshake_frame(&reach::user_hands(&self.user[..n]), &self.target)
    }

    /// The robot's right hand per generated frame: (to its right, height above the floor).
    pub fn robot_hand(&self, with_reach: bool) -> Vec<(f64, f64)> {
        let b = self.behaviour(with_reach);
        (0..b.len())
            .map(|i| {
                let w = b.right_hand(i);
                (w.x, TORSO_HEIGHT_M + w.y)
            })
            .collect()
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
        let hand = |u: &[Option<UserSkeleton>]| {
            u.iter().flatten().filter_map(crate::data::placement::right_hand).map(|p| p.y).fold(f32::MIN, f32::max)
        };
        assert!(hand(&live.user) > hand(&before) + 0.2, "the user's hand now goes higher");
        while live.step(&g) {}
        assert_eq!(live.generated.len(), live.frames());
        assert_eq!(live.hand_gap(false).len(), live.frames());
        assert_eq!(live.reached.len(), live.frames());
        // Where reach changed the command, it moved within the velocity limits (an untrained
        // network's own poses may jump: outside a reach the command is the generated pose).
        for i in 1..live.reached.len() {
            if live.reached[i] != live.generated[i].clamped() {
                assert!(reach::velocity_use(&live.reached[i - 1..=i]).iter().all(|&v| v <= 1.0 + 1e-9), "step {i}");
            }
        }
        assert_eq!(live.target_changes.len(), 2);
        assert!(live.handshake_frame().is_some_and(|f| f < live.frames()));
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
        assert!(f.iter().all(|u| u.hands.len() == u.features.len()));
        let a = ground_truth(&f, &targets);
        let b = ground_truth(&samples(&targets, 1, 1).unwrap(), &targets);
        assert_eq!(a, b);
        assert_eq!(a.points.len(), 9);
        assert!(a.lateral.r > 0.5 && a.vertical.r > 0.5, "the recorded responder's hand follows: {:?} {:?}", a.lateral, a.vertical);
    }
}
