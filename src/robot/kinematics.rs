//! Pepper kinematics: the responder's skeleton → Pepper angles (the paper's robot pose), and
//! angles → joint positions with the paper's link lengths (for drawing and metrics).
//!
//! Frames. Everything here is in the responder's *body frame*, fixed at the first tracked frame:
//! y = up (torso → shoulder midpoint), x = the person's right (left → right shoulder, made
//! orthogonal to y), z = x × y (backward; the person faces −z). Arm angles are computed with
//! the NAOqi chain (ShoulderPitch about the lateral axis, ShoulderRoll about the pitched up
//! axis, ElbowYaw about the upper arm, ElbowRoll in the elbow plane); internally we switch to
//! NAOqi's own axes (X forward, Y left, Z up) so that each rotation is the textbook one.
//!
//! Degenerate poses have fixed answers (never NaN): a straight arm (elbow roll ≈ 0) has
//! ElbowYaw = 0; an arm along the lateral axis (shoulder pitch undefined) takes its pitch from
//! the forearm, or +π/2 (hanging) when the forearm is lateral too; coincident joints give the
//! bone's rest direction (see [`BONES`]).

use glam::{DMat3, DVec3};

use super::{PepperAngles, PepperJoint};
use crate::data::format::{Body, KinectJoint};

/// The nine upper-body joints of the paper (its Fig. 3), numbered 1..9 there, 0..8 here.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PaperJoint {
    Torso = 0,
    SpineShoulder = 1,
    Head = 2,
    LShoulder = 3,
    LElbow = 4,
    LWrist = 5,
    RShoulder = 6,
    RElbow = 7,
    RWrist = 8,
}

pub const PAPER_JOINTS: usize = 9;

impl PaperJoint {
    pub const ALL: [PaperJoint; PAPER_JOINTS] = {
        use PaperJoint::*;
        [Torso, SpineShoulder, Head, LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist]
    };

    /// The Kinect joint each paper joint is read from.
    pub const fn kinect(self) -> KinectJoint {
        use PaperJoint::*;
        match self {
            Torso => KinectJoint::SpineBase,
            SpineShoulder => KinectJoint::SpineShoulder,
            Head => KinectJoint::Head,
            LShoulder => KinectJoint::ShoulderLeft,
            LElbow => KinectJoint::ElbowLeft,
            LWrist => KinectJoint::WristLeft,
            RShoulder => KinectJoint::ShoulderRight,
            RElbow => KinectJoint::ElbowRight,
            RWrist => KinectJoint::WristRight,
        }
    }

    pub fn name(self) -> &'static str {
        ["torso", "spine shoulder", "head", "L shoulder", "L elbow", "L wrist", "R shoulder", "R elbow", "R wrist"][self as usize]
    }
}

/// The paper's link lengths (metres): d(1,2) = 0.30, d(2,4) = d(2,7) = 0.08, the others 0.15.
pub mod link {
    pub const TORSO_TO_SPINE_SHOULDER: f64 = 0.30;
    pub const SPINE_SHOULDER_TO_HEAD: f64 = 0.15;
    pub const SPINE_SHOULDER_TO_SHOULDER: f64 = 0.08;
    pub const UPPER_ARM: f64 = 0.15;
    pub const FOREARM: f64 = 0.15;
}

/// The eight bones of the paper's Eq. 3 (from, to), with the direction used when the two
/// joints coincide (body-frame axes: x right, y up, z back).
pub const BONES: [(PaperJoint, PaperJoint, DVec3); 8] = {
    use PaperJoint::*;
    const UP: DVec3 = DVec3::new(0.0, 1.0, 0.0);
    const DOWN: DVec3 = DVec3::new(0.0, -1.0, 0.0);
    [
        (Torso, SpineShoulder, UP),
        (SpineShoulder, Head, UP),
        (SpineShoulder, LShoulder, DVec3::new(-1.0, 0.0, 0.0)),
        (LShoulder, LElbow, DOWN),
        (LElbow, LWrist, DOWN),
        (SpineShoulder, RShoulder, DVec3::new(1.0, 0.0, 0.0)),
        (RShoulder, RElbow, DOWN),
        (RElbow, RWrist, DOWN),
    ]
};

/// The paper's nine joint positions (metres), in whatever frame they were read or computed in.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct UpperBody(pub [DVec3; PAPER_JOINTS]);

impl UpperBody {
    /// The nine joints of a Kinect body, or `None` when any of them is untracked.
    pub fn from_body(body: &Body) -> Option<UpperBody> {
        let mut p = [DVec3::ZERO; PAPER_JOINTS];
        for (slot, j) in p.iter_mut().zip(PaperJoint::ALL) {
            let joint = body.joint(j.kinect());
            if !joint.is_tracked() {
                return None;
            }
            *slot = joint.position();
        }
        Some(UpperBody(p))
    }

    pub fn get(&self, j: PaperJoint) -> DVec3 {
        self.0[j as usize]
    }

    pub fn shoulder_mid(&self) -> DVec3 {
        (self.get(PaperJoint::LShoulder) + self.get(PaperJoint::RShoulder)) * 0.5
    }

    /// The eight unit bone vectors of Eq. 3, in this body's frame.
    pub fn bone_directions(&self) -> [DVec3; 8] {
        BONES.map(|(a, b, rest)| unit_or(self.get(b) - self.get(a), rest))
    }
}

/// Below this length a vector has no direction (metres, or unit-vector components).
const EPS: f64 = 1e-9;

fn unit_or(v: DVec3, fallback: DVec3) -> DVec3 {
    let n = v.length();
    if n > EPS && n.is_finite() { v / n } else { fallback }
}

/// The responder's body frame (see the module doc), fixed at one frame of the recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyFrame {
    pub origin: DVec3,
    /// Rows are the frame's x (right), y (up), z (back) axes in camera coordinates.
    pub rotation: DMat3,
}

impl BodyFrame {
    pub const IDENTITY: BodyFrame = BodyFrame { origin: DVec3::ZERO, rotation: DMat3::IDENTITY };

    /// The frame of one pose. Degenerate shoulders fall back to the camera's axes (a person
    /// facing the camera has the camera's x as their right and y as up).
    pub fn from_upper_body(ub: &UpperBody) -> BodyFrame {
        let torso = ub.get(PaperJoint::Torso);
        let y = unit_or(ub.shoulder_mid() - torso, DVec3::Y);
        let across = ub.get(PaperJoint::RShoulder) - ub.get(PaperJoint::LShoulder);
        let mut x = across - y * across.dot(y);
        if x.length() <= 1e-6 {
            x = DVec3::X - y * y.x;
            if x.length() <= 1e-6 {
                x = DVec3::Z.cross(y);
            }
        }
        let x = x.normalize();
        let z = x.cross(y);
        BodyFrame { origin: torso, rotation: DMat3::from_cols(x, y, z).transpose() }
    }

    /// A camera-space direction in this frame.
    pub fn direction(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// A camera-space point in this frame (relative to the origin).
    pub fn point(&self, p: DVec3) -> DVec3 {
        self.rotation * (p - self.origin)
    }

    pub fn upper_body(&self, ub: &UpperBody) -> UpperBody {
        UpperBody(ub.0.map(|p| self.point(p)))
    }
}

/// Which arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// One arm's four angles (radians, NAOqi conventions).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ArmAngles {
    pub shoulder_pitch: f64,
    pub shoulder_roll: f64,
    pub elbow_yaw: f64,
    pub elbow_roll: f64,
}

/// Body frame (x right, y up, z back) → NAOqi axes (X forward, Y left, Z up).
fn to_naoqi(v: DVec3) -> DVec3 {
    DVec3::new(-v.z, -v.x, v.y)
}

fn from_naoqi(n: DVec3) -> DVec3 {
    DVec3::new(-n.y, n.z, -n.x)
}

/// The rotation of the shoulder (pitch about Y, then roll about the pitched Z), NAOqi axes.
fn shoulder_rotation(pitch: f64, roll: f64) -> DMat3 {
    DMat3::from_rotation_y(pitch) * DMat3::from_rotation_z(roll)
}

impl ArmAngles {
    /// Angles of an arm from its upper-arm and forearm directions (body frame; need not be
    /// unit). Unclamped: a human arm may leave Pepper's range.
    pub fn from_directions(upper: DVec3, fore: DVec3, side: Side) -> ArmAngles {
        let u = to_naoqi(unit_or(upper, DVec3::NEG_Y));
        let w = to_naoqi(unit_or(fore, DVec3::NEG_Y));
        let shoulder_roll = u.y.clamp(-1.0, 1.0).asin();
        let shoulder_pitch = if u.x.hypot(u.z) > 1e-6 {
            (-u.z).atan2(u.x)
        } else if w.x.hypot(w.z) > 1e-6 {
            // Arm along the lateral axis: pitch and elbow yaw turn about the same axis; let
            // the pitch carry the forearm's direction.
            (-w.z).atan2(w.x)
        } else {
            std::f64::consts::FRAC_PI_2
        };
        let local = shoulder_rotation(shoulder_pitch, shoulder_roll).transpose() * w;
        let bend = local.x.clamp(-1.0, 1.0).acos();
        let (elbow_roll, elbow_yaw) = match side {
            Side::Right => (bend, if local.y.hypot(local.z) > 1e-6 { local.z.atan2(local.y) } else { 0.0 }),
            Side::Left => (-bend, if local.y.hypot(local.z) > 1e-6 { (-local.z).atan2(-local.y) } else { 0.0 }),
        };
        ArmAngles { shoulder_pitch, shoulder_roll, elbow_yaw, elbow_roll }
    }

    /// Unit upper-arm and forearm directions (body frame) of these angles.
    pub fn directions(&self) -> (DVec3, DVec3) {
        let r = shoulder_rotation(self.shoulder_pitch, self.shoulder_roll);
        let upper = r * DVec3::X;
        let (s, c) = self.elbow_roll.sin_cos();
        let local = DVec3::new(c, s * self.elbow_yaw.cos(), s * self.elbow_yaw.sin());
        (from_naoqi(upper), from_naoqi(r * local))
    }
}

impl PepperAngles {
    pub fn arm(&self, side: Side) -> ArmAngles {
        let base = match side {
            Side::Left => PepperJoint::LShoulderPitch.index(),
            Side::Right => PepperJoint::RShoulderPitch.index(),
        };
        ArmAngles {
            shoulder_pitch: self.0[base],
            shoulder_roll: self.0[base + 1],
            elbow_yaw: self.0[base + 2],
            elbow_roll: self.0[base + 3],
        }
    }

    pub fn set_arm(&mut self, side: Side, arm: ArmAngles) {
        let base = match side {
            Side::Left => PepperJoint::LShoulderPitch.index(),
            Side::Right => PepperJoint::RShoulderPitch.index(),
        };
        self.0[base] = arm.shoulder_pitch;
        self.0[base + 1] = arm.shoulder_roll;
        self.0[base + 2] = arm.elbow_yaw;
        self.0[base + 3] = arm.elbow_roll;
    }

    /// The paper's robot pose of a responder skeleton (camera space) in a fixed body frame.
    /// Unclamped.
    pub fn from_upper_body(ub: &UpperBody, frame: &BodyFrame) -> PepperAngles {
        use PaperJoint::*;
        let d = |a: PaperJoint, b: PaperJoint| frame.direction(ub.get(b) - ub.get(a));
        let trunk = frame.direction(ub.shoulder_mid() - ub.get(Torso));
        // Lean in the sagittal (y–z) plane; forward (−z) is negative.
        let hip_pitch = trunk.z.atan2(trunk.y);
        let head = d(SpineShoulder, Head);
        let head_lean = head.z.atan2(head.y);
        let head_pitch = wrap(hip_pitch - head_lean);
        let mut out = PepperAngles::default();
        out.set(PepperJoint::HipPitch, hip_pitch);
        out.set(PepperJoint::HeadPitch, head_pitch);
        out.set_arm(Side::Left, ArmAngles::from_directions(d(LShoulder, LElbow), d(LElbow, LWrist), Side::Left));
        out.set_arm(Side::Right, ArmAngles::from_directions(d(RShoulder, RElbow), d(RElbow, RWrist), Side::Right));
        out
    }

    /// Forward kinematics with the paper's link lengths: the nine joint positions relative to
    /// the torso, in the body frame. The trunk leans by HipPitch, the head by HeadPitch relative
    /// to the trunk; the shoulders sit on the leaning trunk; arm directions follow the arm
    /// angles in the body frame (the frame they were measured in).
    pub fn forward_kinematics(&self) -> UpperBody {
        self.forward_kinematics_with(&Links::PAPER)
    }

    /// Forward kinematics with other link lengths (the workbench's Pepper body uses
    /// [`Links::PEPPER`]); the same chain as [`Self::forward_kinematics`].
    pub fn forward_kinematics_with(&self, links: &Links) -> UpperBody {
        let hip = self.get(PepperJoint::HipPitch);
        let trunk = DVec3::new(0.0, hip.cos(), hip.sin());
        let head_lean = hip - self.get(PepperJoint::HeadPitch);
        let head = DVec3::new(0.0, head_lean.cos(), head_lean.sin());
        let spine = trunk * links.trunk;
        let l_shoulder = spine - DVec3::X * links.shoulder;
        let r_shoulder = spine + DVec3::X * links.shoulder;
        let (lu, lf) = self.arm(Side::Left).directions();
        let (ru, rf) = self.arm(Side::Right).directions();
        let l_elbow = l_shoulder + lu * links.upper_arm;
        let r_elbow = r_shoulder + ru * links.upper_arm;
        UpperBody([
            DVec3::ZERO,
            spine,
            spine + head * links.head,
            l_shoulder,
            l_elbow,
            l_elbow + lf * links.forearm,
            r_shoulder,
            r_elbow,
            r_elbow + rf * links.forearm,
        ])
    }
}

/// Link lengths of a kinematic chain (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Links {
    /// Torso (hip) → spine shoulder (the neck joint).
    pub trunk: f64,
    /// Spine shoulder → head centre.
    pub head: f64,
    /// Spine shoulder → each shoulder, sideways.
    pub shoulder: f64,
    pub upper_arm: f64,
    /// Elbow → wrist.
    pub forearm: f64,
}

impl Links {
    /// The paper's lengths: what the metrics use.
    pub const PAPER: Links = Links {
        trunk: link::TORSO_TO_SPINE_SHOULDER,
        head: link::SPINE_SHOULDER_TO_HEAD,
        shoulder: link::SPINE_SHOULDER_TO_SHOULDER,
        upper_arm: link::UPPER_ARM,
        forearm: link::FOREARM,
    };

    /// Pepper's proportions, approximately, from the joint offsets of `ros-naoqi/pepper_robot`'s
    /// URDF (Apache-2.0): shoulder pitch 0.150 m to the side of the trunk axis, elbow 0.181 m
    /// down the upper arm, wrist 0.150 m down the forearm, the neck about 0.33 m above the hip
    /// pitch joint. For drawing only.
    pub const PEPPER: Links = Links { trunk: 0.33, head: 0.17, shoulder: 0.150, upper_arm: 0.181, forearm: 0.150 };
}

/// The *robot-3d* pose: the responder's eight unit bone vectors in its body frame (24 values).
pub fn robot_vectors(ub: &UpperBody, frame: &BodyFrame) -> [f32; 24] {
    let local = UpperBody(ub.0.map(|p| frame.direction(p)));
    flatten(&local.bone_directions())
}

/// Joint positions (torso at the origin) of a *robot-3d* pose, with the paper's link lengths.
pub fn positions_from_vectors(v: &[f32; 24]) -> UpperBody {
    use link::*;
    let dir = |i: usize| {
        let d = DVec3::new(v[3 * i] as f64, v[3 * i + 1] as f64, v[3 * i + 2] as f64);
        unit_or(d, BONES[i].2)
    };
    let spine = dir(0) * TORSO_TO_SPINE_SHOULDER;
    let l_shoulder = spine + dir(2) * SPINE_SHOULDER_TO_SHOULDER;
    let l_elbow = l_shoulder + dir(3) * UPPER_ARM;
    let r_shoulder = spine + dir(5) * SPINE_SHOULDER_TO_SHOULDER;
    let r_elbow = r_shoulder + dir(6) * UPPER_ARM;
    UpperBody([
        DVec3::ZERO,
        spine,
        spine + dir(1) * SPINE_SHOULDER_TO_HEAD,
        l_shoulder,
        l_elbow,
        l_elbow + dir(4) * FOREARM,
        r_shoulder,
        r_elbow,
        r_elbow + dir(7) * FOREARM,
    ])
}

pub(crate) fn flatten(dirs: &[DVec3; 8]) -> [f32; 24] {
    let mut out = [0.0f32; 24];
    for (i, d) in dirs.iter().enumerate() {
        out[3 * i] = d.x as f32;
        out[3 * i + 1] = d.y as f32;
        out[3 * i + 2] = d.z as f32;
    }
    out
}

/// An angle in (−π, π].
fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = a % two_pi;
    if a <= -std::f64::consts::PI {
        a += two_pi;
    } else if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use std::f64::consts::FRAC_PI_2;

    /// A standing person in their own body frame (x right, y up, z back), arms set by
    /// directions, so each test states a pose in words.
    fn person(l_upper: DVec3, l_fore: DVec3, r_upper: DVec3, r_fore: DVec3) -> UpperBody {
        let spine = DVec3::new(0.0, 0.5, 0.0);
        let ls = spine + DVec3::new(-0.18, -0.03, 0.0);
        let rs = spine + DVec3::new(0.18, -0.03, 0.0);
        let le = ls + l_upper.normalize() * 0.28;
        let re = rs + r_upper.normalize() * 0.28;
        UpperBody([
            DVec3::ZERO,
            spine,
            spine + DVec3::new(0.0, 0.25, 0.0),
            ls,
            le,
            le + l_fore.normalize() * 0.25,
            rs,
            re,
            re + r_fore.normalize() * 0.25,
        ])
    }

    const DOWN: DVec3 = DVec3::new(0.0, -1.0, 0.0);
    const FWD: DVec3 = DVec3::new(0.0, 0.0, -1.0);
    const UP: DVec3 = DVec3::new(0.0, 1.0, 0.0);
    const RIGHT: DVec3 = DVec3::new(1.0, 0.0, 0.0);
    const LEFT: DVec3 = DVec3::new(-1.0, 0.0, 0.0);

    fn angles(ub: &UpperBody) -> PepperAngles {
        PepperAngles::from_upper_body(ub, &BodyFrame::from_upper_body(ub))
    }

    fn bent(v: DVec3) -> DVec3 {
        // A forearm slightly bent forward, so elbow yaw is defined.
        (v + FWD * 0.3).normalize()
    }

    #[test]
    fn hanging_arms_give_pitch_half_pi_and_no_roll() {
        let a = angles(&person(DOWN, bent(DOWN), DOWN, bent(DOWN)));
        for j in [PepperJoint::LShoulderPitch, PepperJoint::RShoulderPitch] {
            assert!((a.get(j) - FRAC_PI_2).abs() < 1e-6, "{j}: {}", a.get(j));
        }
        for j in [PepperJoint::LShoulderRoll, PepperJoint::RShoulderRoll] {
            assert!(a.get(j).abs() < 1e-6, "{j}: {}", a.get(j));
        }
        // Forearms forward from hanging arms: Pepper's rest, elbow yaw ≈ ∓π/2.
        assert!((a.get(PepperJoint::RElbowYaw) - FRAC_PI_2).abs() < 1e-6);
        assert!((a.get(PepperJoint::LElbowYaw) + FRAC_PI_2).abs() < 1e-6);
        assert!(a.get(PepperJoint::LElbowRoll) < 0.0 && a.get(PepperJoint::RElbowRoll) > 0.0);
    }

    #[test]
    fn arms_straight_forward_give_zero_pitch() {
        let a = angles(&person(FWD, FWD, FWD, FWD));
        assert!(a.get(PepperJoint::LShoulderPitch).abs() < 1e-6);
        assert!(a.get(PepperJoint::RShoulderPitch).abs() < 1e-6);
        // Straight arm: elbow yaw has the documented value 0, never NaN.
        assert_eq!(a.get(PepperJoint::RElbowYaw), 0.0);
    }

    #[test]
    fn raised_arms_give_negative_pitch() {
        let a = angles(&person(UP + FWD * 0.2, UP, UP + FWD * 0.2, UP));
        assert!(a.get(PepperJoint::LShoulderPitch) < -1.0);
        assert!(a.get(PepperJoint::RShoulderPitch) < -1.0);
    }

    #[test]
    fn arms_out_to_the_side_give_plus_minus_half_pi_roll() {
        let a = angles(&person(LEFT, bent(LEFT), RIGHT, bent(RIGHT)));
        assert!((a.get(PepperJoint::LShoulderRoll) - FRAC_PI_2).abs() < 1e-6);
        assert!((a.get(PepperJoint::RShoulderRoll) + FRAC_PI_2).abs() < 1e-6);
        assert!(a.0.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn inward_bend_at_zero_yaw_matches_naoqi() {
        // Arm forward, forearm bent inward horizontally: ElbowYaw 0, ElbowRoll signed per side.
        let a = angles(&person(FWD, (FWD + RIGHT).normalize(), FWD, (FWD + LEFT).normalize()));
        assert!(a.get(PepperJoint::LElbowYaw).abs() < 1e-6);
        assert!(a.get(PepperJoint::RElbowYaw).abs() < 1e-6);
        assert!((a.get(PepperJoint::LElbowRoll) + std::f64::consts::FRAC_PI_4).abs() < 1e-6);
        assert!((a.get(PepperJoint::RElbowRoll) - std::f64::consts::FRAC_PI_4).abs() < 1e-6);
    }

    #[test]
    fn bow_gives_negative_hip_pitch_in_the_fixed_frame() {
        let upright = person(DOWN, bent(DOWN), DOWN, bent(DOWN));
        let frame = BodyFrame::from_upper_body(&upright);
        let lean = glam::DQuat::from_rotation_x(-0.5); // forward: y tilts toward −z
        let bowed = UpperBody(upright.0.map(|p| lean * p));
        let a = PepperAngles::from_upper_body(&bowed, &frame);
        assert!((a.get(PepperJoint::HipPitch) + 0.5).abs() < 1e-6, "{}", a.get(PepperJoint::HipPitch));
        // In its own frame the bowed pose would look upright: the fixed frame is what shows it.
        assert!(angles(&bowed).get(PepperJoint::HipPitch).abs() < 1e-6);
    }

    #[test]
    fn nod_gives_positive_head_pitch() {
        let mut ub = person(DOWN, bent(DOWN), DOWN, bent(DOWN));
        let spine = ub.get(PaperJoint::SpineShoulder);
        ub.0[PaperJoint::Head as usize] = spine + DVec3::new(0.0, 0.2, -0.1);
        let a = angles(&ub);
        assert!(a.get(PepperJoint::HeadPitch) > 0.3);
    }

    #[test]
    fn degenerate_poses_never_give_nan() {
        let collapsed = UpperBody([DVec3::ZERO; PAPER_JOINTS]);
        let a = angles(&collapsed);
        assert!(a.0.iter().all(|v| v.is_finite()), "{a:?}");
        let lateral = angles(&person(RIGHT, RIGHT, RIGHT, RIGHT));
        assert!(lateral.0.iter().all(|v| v.is_finite()));
        assert!(robot_vectors(&collapsed, &BodyFrame::IDENTITY).iter().all(|v| v.is_finite()));
    }

    /// A random pose inside Pepper's limits, kept away from the degenerate set (elbow nearly
    /// straight, arm nearly lateral) where angles are not unique.
    fn random_pose(rng: &mut Rng) -> PepperAngles {
        let mut a = PepperAngles::default();
        for j in PepperJoint::ALL {
            let (lo, hi) = j.limits();
            a.set(j, rng.uniform(lo, hi));
        }
        for side in [Side::Left, Side::Right] {
            let mut arm = a.arm(side);
            let sign = if side == Side::Left { 1.0 } else { -1.0 };
            arm.shoulder_roll = sign * rng.uniform(0.05, 1.3);
            arm.elbow_roll = -sign * rng.uniform(0.1, 1.5);
            a.set_arm(side, arm);
        }
        a
    }

    #[test]
    fn angles_to_fk_to_angles_round_trips() {
        let mut rng = Rng::new(7);
        for _ in 0..2000 {
            let a = random_pose(&mut rng);
            let ub = a.forward_kinematics();
            let back = PepperAngles::from_upper_body(&ub, &BodyFrame::IDENTITY);
            for j in PepperJoint::ALL {
                assert!((a.get(j) - back.get(j)).abs() < 1e-6, "{j}: {} vs {} in {a:?}", a.get(j), back.get(j));
            }
        }
    }

    #[test]
    fn fk_keeps_the_paper_link_lengths() {
        let mut rng = Rng::new(3);
        for _ in 0..200 {
            let ub = random_pose(&mut rng).forward_kinematics();
            for (a, b, _) in BONES {
                let len = (ub.get(b) - ub.get(a)).length();
                assert!([0.30, 0.15, 0.08].iter().any(|l| (len - l).abs() < 1e-9), "{len}");
            }
        }
    }

    #[test]
    fn robot_vectors_are_unit_and_rebuild_the_pose() {
        let mut rng = Rng::new(11);
        for _ in 0..200 {
            let ub = random_pose(&mut rng).forward_kinematics();
            let v = robot_vectors(&ub, &BodyFrame::IDENTITY);
            for i in 0..8 {
                let n = (v[3 * i] as f64).hypot(v[3 * i + 1] as f64).hypot(v[3 * i + 2] as f64);
                assert!((n - 1.0).abs() < 1e-5);
            }
            let rebuilt = positions_from_vectors(&v);
            for (p, q) in ub.0.iter().zip(rebuilt.0) {
                assert!((*p - q).length() < 1e-5);
            }
        }
    }

    #[test]
    fn body_frame_is_orthonormal_and_right_handed() {
        let ub = person(DOWN, DOWN, DOWN, DOWN);
        let tilted = UpperBody(ub.0.map(|p| glam::DQuat::from_rotation_y(0.7) * p + DVec3::new(0.3, 0.1, 2.0)));
        let f = BodyFrame::from_upper_body(&tilted);
        let r = f.rotation;
        assert!((r * r.transpose() - DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-9));
        assert!((r.determinant() - 1.0).abs() < 1e-9);
        // The tilted person's right shoulder lies along +x of their frame.
        assert!(f.point(tilted.get(PaperJoint::RShoulder)).x > 0.1);
    }
}
