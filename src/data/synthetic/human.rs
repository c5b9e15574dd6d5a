//! A parametric human body for the synthetic interactions: proportions from a performer's
//! height, a pose (root, facing, trunk and head lean, arm angles in NAOqi conventions, legs),
//! forward kinematics to the 25 Kinect joints, two-link arm IK, and motion helpers.
//!
//! World frame: metres, y up, floor at y = 0; the responder stands at the origin facing +z.

use glam::{DMat3, DVec3};

use crate::data::format::{JOINTS, KinectJoint};
use crate::rng::Rng;
use crate::robot::kinematics::{ArmAngles, Side};

/// Segment lengths (metres) of one person, from anthropometric ratios of body height
/// (Drillis & Contini / Winter) with a few percent of individual variation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proportions {
    pub height: f64,
    /// SpineBase above the floor when standing.
    pub pelvis_height: f64,
    pub spine_lower: f64,
    pub spine_upper: f64,
    pub neck: f64,
    pub head: f64,
    pub shoulder_half: f64,
    pub shoulder_drop: f64,
    pub upper_arm: f64,
    pub forearm: f64,
    pub hand: f64,
    pub hand_tip: f64,
    pub thumb: f64,
    pub hip_half: f64,
    pub thigh: f64,
    pub shin: f64,
    pub foot: f64,
}

impl Proportions {
    pub fn from_height(height: f64, rng: &mut Rng) -> Proportions {
        let mut v = |ratio: f64| ratio * height * (1.0 + 0.03 * rng.normal().clamp(-2.0, 2.0));
        let thigh = v(0.245);
        let shin = v(0.246);
        Proportions {
            height,
            pelvis_height: thigh + shin + 0.039 * height,
            spine_lower: v(0.145),
            spine_upper: v(0.143),
            neck: v(0.045),
            head: v(0.065),
            shoulder_half: v(0.105),
            shoulder_drop: v(0.012),
            upper_arm: v(0.186),
            forearm: v(0.146),
            hand: v(0.048),
            hand_tip: v(0.04),
            thumb: v(0.03),
            hip_half: v(0.055),
            thigh,
            shin,
            foot: v(0.09),
        }
    }

    /// How far the wrist can reach from the shoulder.
    pub fn reach(&self) -> f64 {
        self.upper_arm + self.forearm
    }
}

/// One leg: hip flexion (forward positive) and knee flexion (positive bends), radians.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct LegAngles {
    pub hip: f64,
    pub knee: f64,
}

/// A whole-body configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HumanPose {
    /// SpineBase, world.
    pub root: DVec3,
    /// Facing direction about world y: 0 faces +z.
    pub yaw: f64,
    /// Trunk lean about the body's lateral axis, Pepper's sign (negative = forward).
    pub trunk_pitch: f64,
    /// Sideways lean (positive = toward the person's left).
    pub trunk_roll: f64,
    /// Head relative to trunk, Pepper's sign (positive = down).
    pub head_pitch: f64,
    /// Arm angles relative to the trunk, in Pepper's conventions.
    pub left_arm: ArmAngles,
    pub right_arm: ArmAngles,
    pub left_leg: LegAngles,
    pub right_leg: LegAngles,
}

/// The person's own axes in the world: x right, y up, z back (faces −z), turned by `yaw`.
pub fn body_rotation(yaw: f64) -> DMat3 {
    let forward = DVec3::new(yaw.sin(), 0.0, yaw.cos());
    let back = -forward;
    let right = DVec3::Y.cross(back);
    DMat3::from_cols(right, DVec3::Y, back)
}

impl HumanPose {
    pub fn arm(&self, side: Side) -> &ArmAngles {
        match side {
            Side::Left => &self.left_arm,
            Side::Right => &self.right_arm,
        }
    }

    pub fn arm_mut(&mut self, side: Side) -> &mut ArmAngles {
        match side {
            Side::Left => &mut self.left_arm,
            Side::Right => &mut self.right_arm,
        }
    }

    /// Trunk rotation (world from trunk axes).
    pub fn trunk_rotation(&self) -> DMat3 {
        body_rotation(self.yaw) * DMat3::from_rotation_x(self.trunk_pitch) * DMat3::from_rotation_z(self.trunk_roll)
    }

    /// Shoulder position of one side, world.
    pub fn shoulder(&self, body: &Proportions, side: Side) -> DVec3 {
        let trunk = self.trunk_rotation();
        let spine_shoulder = self.root + trunk * DVec3::new(0.0, body.spine_lower + body.spine_upper, 0.0);
        let lateral = match side {
            Side::Left => -body.shoulder_half,
            Side::Right => body.shoulder_half,
        };
        spine_shoulder + trunk * DVec3::new(lateral, -body.shoulder_drop, 0.0)
    }

    /// The 25 Kinect joints (world).
    pub fn joints(&self, body: &Proportions) -> [DVec3; JOINTS] {
        use KinectJoint as K;
        let mut p = [DVec3::ZERO; JOINTS];
        let set = |p: &mut [DVec3; JOINTS], j: K, v: DVec3| p[j.index()] = v;
        let base = body_rotation(self.yaw);
        let trunk = self.trunk_rotation();
        let head_rot = trunk * DMat3::from_rotation_x(-self.head_pitch);
        let root = self.root;
        let spine_mid = root + trunk * DVec3::new(0.0, body.spine_lower, 0.0);
        let spine_shoulder = spine_mid + trunk * DVec3::new(0.0, body.spine_upper, 0.0);
        let neck = spine_shoulder + head_rot * DVec3::new(0.0, body.neck, 0.0);
        let head = neck + head_rot * DVec3::new(0.0, body.head, 0.0);
        set(&mut p, K::SpineBase, root);
        set(&mut p, K::SpineMid, spine_mid);
        set(&mut p, K::SpineShoulder, spine_shoulder);
        set(&mut p, K::Neck, neck);
        set(&mut p, K::Head, head);
        for side in [Side::Left, Side::Right] {
            let (u, w) = self.arm(side).directions();
            let (u, w) = (trunk * u, trunk * w);
            let shoulder = self.shoulder(body, side);
            let elbow = shoulder + u * body.upper_arm;
            let wrist = elbow + w * body.forearm;
            let hand = wrist + w * body.hand;
            let tip = hand + w * body.hand_tip;
            // The thumb points off the forearm toward the bend (or forward on a straight arm).
            let bend = u.cross(w);
            let across = if bend.length() > 1e-3 { w.cross(bend).normalize() * -1.0 } else { trunk * DVec3::NEG_Z };
            let thumb = wrist + (w * 0.6 + across * 0.8).normalize() * body.thumb;
            let [s, e, wr, h, t, th] = match side {
                Side::Left => [K::ShoulderLeft, K::ElbowLeft, K::WristLeft, K::HandLeft, K::HandTipLeft, K::ThumbLeft],
                Side::Right => [K::ShoulderRight, K::ElbowRight, K::WristRight, K::HandRight, K::HandTipRight, K::ThumbRight],
            };
            for (j, v) in [(s, shoulder), (e, elbow), (wr, wrist), (h, hand), (t, tip), (th, thumb)] {
                set(&mut p, j, v);
            }
        }
        for (side, leg) in [(Side::Left, self.left_leg), (Side::Right, self.right_leg)] {
            let lateral = if side == Side::Left { -body.hip_half } else { body.hip_half };
            let hip = root + base * DVec3::new(lateral, -0.02 * body.height, 0.0);
            let thigh_dir = DVec3::new(0.0, -leg.hip.cos(), -leg.hip.sin());
            let shin_angle = leg.hip - leg.knee;
            let shin_dir = DVec3::new(0.0, -shin_angle.cos(), -shin_angle.sin());
            let knee = hip + base * thigh_dir * body.thigh;
            let ankle = knee + base * shin_dir * body.shin;
            let foot = ankle + base * DVec3::new(0.0, -0.35, -1.0).normalize() * body.foot;
            let [h, k, a, f] = match side {
                Side::Left => [K::HipLeft, K::KneeLeft, K::AnkleLeft, K::FootLeft],
                Side::Right => [K::HipRight, K::KneeRight, K::AnkleRight, K::FootRight],
            };
            for (j, v) in [(h, hip), (k, knee), (a, ankle), (f, foot)] {
                set(&mut p, j, v);
            }
        }
        p
    }

    /// Arm angles (trunk frame) that put this side's wrist at `target` (world), by two-link IK
    /// with the elbow hanging down and out; out-of-reach targets are approached as far as the
    /// arm goes. With `pepper_range`, the elbow is turned about the shoulder–wrist axis as
    /// little as needed to keep the angles inside Pepper's limits (for the responder, whose
    /// motion becomes the robot's).
    pub fn reach(&self, body: &Proportions, side: Side, target: DVec3, pepper_range: bool) -> ArmAngles {
        let trunk = self.trunk_rotation();
        let to_trunk = trunk.transpose();
        let shoulder = self.shoulder(body, side);
        let (a, b) = (body.upper_arm, body.forearm);
        let delta = target - shoulder;
        let axis = if delta.length() > 1e-6 { delta.normalize() } else { trunk * DVec3::NEG_Z };
        // Neither straight (elbow yaw undefined) nor folded past what an elbow comfortably does.
        let folded = (a * a + b * b + 2.0 * a * b * MAX_ELBOW_BEND.cos()).sqrt();
        let d = delta.length().clamp(folded, a + b - 0.005);
        let along = (a * a - b * b + d * d) / (2.0 * d);
        let radius = (a * a - along * along).max(0.0).sqrt();
        let outward = match side {
            Side::Left => trunk * DVec3::NEG_X,
            Side::Right => trunk * DVec3::X,
        };
        // Elbow down and out: the upper arm stays outside the shoulder, the forearm comes in.
        let hint = DVec3::NEG_Y + outward * 1.0;
        let mut base = hint - axis * hint.dot(axis);
        if base.length() < 1e-6 {
            base = trunk * DVec3::Z - axis * axis.z;
        }
        let base = base.normalize();
        let wrist = shoulder + axis * d;
        // Of the elbow positions on the circle around the shoulder–wrist axis, take the most
        // natural one whose angles stay well inside Pepper's range (the data is for Pepper).
        let mut best = (f64::INFINITY, ArmAngles::default());
        let turns = if pepper_range { 72 } else { 1 };
        for k in 0..turns {
            let swivel = if pepper_range { (k as f64 - 36.0) * std::f64::consts::PI / 36.0 } else { 0.0 };
            let dir = glam::DQuat::from_axis_angle(axis, swivel) * base;
            let elbow = shoulder + axis * along + dir * radius;
            let angles = ArmAngles::from_directions(to_trunk * (elbow - shoulder), to_trunk * (wrist - elbow), side);
            let cost = limit_excess(&angles, side) + 0.02 * swivel.abs();
            if cost < best.0 {
                best = (cost, angles);
            }
        }
        best.1
    }
}

/// How far (radians, summed) an arm pose is beyond Pepper's limits less a safety margin.
fn limit_excess(a: &ArmAngles, side: Side) -> f64 {
    use crate::robot::PepperJoint as J;
    const MARGIN: f64 = 0.08;
    let joints = match side {
        Side::Left => [J::LShoulderPitch, J::LShoulderRoll, J::LElbowYaw, J::LElbowRoll],
        Side::Right => [J::RShoulderPitch, J::RShoulderRoll, J::RElbowYaw, J::RElbowRoll],
    };
    let values = [a.shoulder_pitch, a.shoulder_roll, a.elbow_yaw, a.elbow_roll];
    joints
        .iter()
        .zip(values)
        .map(|(j, v)| {
            let (lo, hi) = j.limits();
            (lo + MARGIN - v).max(0.0) + (v - (hi - MARGIN)).max(0.0)
        })
        .sum()
}

/// The most an IK solution bends the elbow (radians between upper arm and forearm).
const MAX_ELBOW_BEND: f64 = 1.35;

/// Minimum-jerk progress from 0 to 1 as `t` goes from `t0` to `t1` (0 before, 1 after).
pub fn min_jerk(t: f64, t0: f64, t1: f64) -> f64 {
    if t1 <= t0 {
        return if t >= t1 { 1.0 } else { 0.0 };
    }
    let x = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// Up over [t0, t1], held, down over [t2, t3]: a minimum-jerk bump in [0, 1].
pub fn bump(t: f64, t0: f64, t1: f64, t2: f64, t3: f64) -> f64 {
    min_jerk(t, t0, t1) * (1.0 - min_jerk(t, t2, t3))
}

pub fn lerp_arm(a: &ArmAngles, b: &ArmAngles, s: f64) -> ArmAngles {
    let l = |x: f64, y: f64| x + (y - x) * s;
    ArmAngles {
        shoulder_pitch: l(a.shoulder_pitch, b.shoulder_pitch),
        shoulder_roll: l(a.shoulder_roll, b.shoulder_roll),
        elbow_yaw: l(a.elbow_yaw, b.elbow_yaw),
        elbow_roll: l(a.elbow_roll, b.elbow_roll),
    }
}

/// A walk along a straight line from `from` to `to` (floor positions) over [t0, t1], with a
/// minimum-jerk speed profile, legs and arms swinging with the gait.
#[derive(Clone, Copy, Debug)]
pub struct Walk {
    pub from: DVec3,
    pub to: DVec3,
    pub t0: f64,
    pub t1: f64,
    /// Distance covered by one full gait cycle (two steps), metres.
    pub stride: f64,
}

impl Walk {
    pub fn length(&self) -> f64 {
        (self.to - self.from).length()
    }

    pub fn heading(&self) -> f64 {
        let d = self.to - self.from;
        d.x.atan2(d.z)
    }

    pub fn position(&self, t: f64) -> DVec3 {
        self.from + (self.to - self.from) * min_jerk(t, self.t0, self.t1)
    }

    /// Speed relative to the walk's mean speed (0 standing, ~1.9 at the peak of the profile).
    fn speed_ratio(&self, t: f64) -> f64 {
        if t <= self.t0 || t >= self.t1 {
            return 0.0;
        }
        let x = (t - self.t0) / (self.t1 - self.t0);
        30.0 * x * x * (1.0 - x) * (1.0 - x)
    }

    /// Applies the walk to a pose at time t: root position, gait of legs and arms, a slight bob.
    pub fn apply(&self, pose: &mut HumanPose, body: &Proportions, t: f64) {
        let p = self.position(t);
        let travelled = (p - self.from).length();
        let phase = std::f64::consts::TAU * travelled / self.stride;
        let amp = (self.speed_ratio(t) / 1.2).min(1.0);
        pose.root.x = p.x;
        pose.root.z = p.z;
        pose.root.y = body.pelvis_height - 0.015 * amp * (2.0 * phase).cos().abs() - 0.01 * amp;
        let swing = 0.38 * amp * phase.sin();
        pose.left_leg = LegAngles { hip: swing, knee: 0.1 + 0.55 * amp * (phase + 1.2).sin().max(0.0) };
        pose.right_leg = LegAngles { hip: -swing, knee: 0.1 + 0.55 * amp * (phase + 1.2 + std::f64::consts::PI).sin().max(0.0) };
        // Arms swing against the legs.
        pose.left_arm.shoulder_pitch += 0.22 * amp * phase.sin();
        pose.right_arm.shoulder_pitch -= 0.22 * amp * phase.sin();
        pose.trunk_pitch -= 0.05 * amp;
    }
}

/// Smoothly turning from one heading to another over [t0, t1] (shortest way).
pub fn turn(t: f64, t0: f64, t1: f64, from: f64, to: f64) -> f64 {
    let mut d = (to - from) % std::f64::consts::TAU;
    if d > std::f64::consts::PI {
        d -= std::f64::consts::TAU;
    } else if d < -std::f64::consts::PI {
        d += std::f64::consts::TAU;
    }
    from + d * min_jerk(t, t0, t1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::kinematics::UpperBody;
    use crate::robot::{PepperAngles, PepperJoint};

    fn standing(body: &Proportions) -> HumanPose {
        let arm = ArmAngles { shoulder_pitch: 1.5, shoulder_roll: 0.15, elbow_yaw: -1.4, elbow_roll: -0.35 };
        let right = ArmAngles { shoulder_roll: -0.15, elbow_yaw: 1.4, elbow_roll: 0.35, ..arm };
        HumanPose {
            root: DVec3::new(0.0, body.pelvis_height, 0.0),
            yaw: 0.0,
            trunk_pitch: 0.0,
            trunk_roll: 0.0,
            head_pitch: 0.0,
            left_arm: arm,
            right_arm: right,
            left_leg: LegAngles::default(),
            right_leg: LegAngles::default(),
        }
    }

    fn body() -> Proportions {
        Proportions::from_height(1.7, &mut Rng::new(1))
    }

    #[test]
    fn standing_person_has_feet_on_the_floor_and_head_near_height() {
        let b = body();
        let p = standing(&b).joints(&b);
        assert!(p[KinectJoint::AnkleLeft.index()].y.abs() < 0.1);
        let head = p[KinectJoint::Head.index()].y;
        assert!((head - 0.93 * b.height).abs() < 0.1, "{head}");
    }

    #[test]
    fn facing_plus_z_puts_the_right_shoulder_at_minus_x() {
        let b = body();
        let p = standing(&b).joints(&b);
        assert!(p[KinectJoint::ShoulderRight.index()].x < -0.1);
        assert!(p[KinectJoint::ShoulderLeft.index()].x > 0.1);
    }

    #[test]
    fn arm_angles_survive_the_body_and_come_back_from_the_skeleton() {
        // The body's arm angles (trunk frame) are what the robot extraction measures on an
        // upright person: the generator and the extraction agree on conventions.
        let b = body();
        let pose = standing(&b);
        let joints =
            pose.joints(&b).map(|p| crate::data::format::Joint { x: p.x as f32, y: p.y as f32, z: p.z as f32, ..Default::default() });
        let body = crate::data::format::Body { body_type: None, joints };
        let ub = UpperBody::from_body(&body).unwrap();
        let frame = crate::robot::kinematics::BodyFrame::from_upper_body(&ub);
        let a = PepperAngles::from_upper_body(&ub, &frame);
        assert!((a.get(PepperJoint::LShoulderPitch) - 1.5).abs() < 0.02, "{a:?}");
        assert!((a.get(PepperJoint::RElbowYaw) - 1.4).abs() < 0.02, "{a:?}");
        assert!((a.get(PepperJoint::RElbowRoll) - 0.35).abs() < 0.02, "{a:?}");
    }

    #[test]
    fn reach_puts_the_wrist_on_a_reachable_target() {
        let b = body();
        let mut pose = standing(&b);
        let target = pose.shoulder(&b, Side::Right) + DVec3::new(0.05, -0.2, 0.4);
        pose.right_arm = pose.reach(&b, Side::Right, target, false);
        let wrist = pose.joints(&b)[KinectJoint::WristRight.index()];
        assert!((wrist - target).length() < 1e-6, "{}", (wrist - target).length());
    }

    #[test]
    fn min_jerk_starts_and_ends_at_rest() {
        assert_eq!(min_jerk(0.0, 0.0, 1.0), 0.0);
        assert_eq!(min_jerk(1.0, 0.0, 1.0), 1.0);
        assert!((min_jerk(0.5, 0.0, 1.0) - 0.5).abs() < 1e-12);
        assert!(min_jerk(0.01, 0.0, 1.0) < 1e-4);
    }
}
