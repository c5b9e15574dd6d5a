//! Pepper's arms as its URDF builds them (`ros-naoqi/pepper_robot`, Apache-2.0): where the real
//! robot's hands are for a pose, and an inverse kinematics that puts the right hand at a point.
//!
//! The paper's forward kinematics ([`super::kinematics`]) draws every pose with human-like link
//! lengths from one origin and is what the metrics read; the real robot is shorter and its arm
//! hangs off a trunk that leans with HipPitch. Here the chain is the URDF's: HipPitch (the trunk
//! leans about the hip pitch joint, which is the scene's torso point), the shoulder 0.057 m
//! behind, 0.150 m beside and 0.305 m above it, ShoulderPitch (about the lateral axis),
//! ShoulderRoll, the elbow 0.1812 m down the upper arm (and 0.015 m in) with the URDF's
//! −0.157 rad pitch of the elbow frame, ElbowYaw (about the upper arm), ElbowRoll, the wrist
//! 0.150 m down the forearm and the gripper 0.025 m beyond it (the point that meets a hand).
//!
//! Points are in the project's body frame (x right, y up, z back; the robot faces −z) with the
//! origin at the hip pitch joint. Angles are NAOqi's, as everywhere in the project.

use glam::{DMat3, DVec3};

use super::kinematics::{ArmAngles, Side};
use super::{PepperAngles, PepperJoint};

/// The torso link's origin above the hip pitch joint (HipRoll 0.139 m + HipPitch 0.079 m).
pub const TORSO_ABOVE_HIP_PITCH_M: f64 = 0.139 + 0.079;
/// ShoulderPitch joint from the torso origin, right arm (NAOqi axes: X forward, Y left, Z up).
const R_SHOULDER: DVec3 = DVec3::new(-0.057, -0.14974, 0.08682);
/// ElbowYaw joint in the upper arm's frame, right arm.
const R_ELBOW: DVec3 = DVec3::new(0.1812, -0.015, 0.00013);
/// The elbow frame's pitch relative to the upper arm (URDF `rpy="0 -0.157079 0"`).
const ELBOW_FRAME_PITCH: f64 = -0.157079;
/// Elbow → wrist (RWristYaw) and wrist → gripper, along the forearm.
const FOREARM_M: f64 = 0.15;
const GRIPPER_M: f64 = 0.025;

/// NAOqi axes (X forward, Y left, Z up) → body frame (x right, y up, z back).
fn from_naoqi(n: DVec3) -> DVec3 {
    DVec3::new(-n.y, n.z, -n.x)
}

/// The trunk's rotation for a HipPitch (negative leans forward, as in the project's poses).
fn lean(hip_pitch: f64) -> DMat3 {
    DMat3::from_rotation_y(-hip_pitch)
}

/// One arm's joints (body frame, origin at the hip pitch joint).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPoints {
    pub shoulder: DVec3,
    pub elbow: DVec3,
    pub wrist: DVec3,
    /// The gripper: where the hand meets another hand.
    pub hand: DVec3,
}

fn mirror(v: DVec3, side: Side) -> DVec3 {
    match side {
        Side::Right => v,
        Side::Left => DVec3::new(v.x, -v.y, v.z),
    }
}

/// The shoulder joint for a HipPitch.
pub fn shoulder(hip_pitch: f64, side: Side) -> DVec3 {
    from_naoqi(lean(hip_pitch) * (DVec3::Z * TORSO_ABOVE_HIP_PITCH_M + mirror(R_SHOULDER, side)))
}

/// Forward kinematics of one arm of the real robot.
pub fn arm_points(hip_pitch: f64, arm: &ArmAngles, side: Side) -> ArmPoints {
    let trunk = lean(hip_pitch);
    let s = DVec3::Z * TORSO_ABOVE_HIP_PITCH_M + mirror(R_SHOULDER, side);
    let upper = DMat3::from_rotation_y(arm.shoulder_pitch) * DMat3::from_rotation_z(arm.shoulder_roll);
    let e = s + upper * mirror(R_ELBOW, side);
    let fore =
        upper * DMat3::from_rotation_y(ELBOW_FRAME_PITCH) * DMat3::from_rotation_x(arm.elbow_yaw) * DMat3::from_rotation_z(arm.elbow_roll);
    let w = e + fore * DVec3::X * FOREARM_M;
    let h = w + fore * DVec3::X * GRIPPER_M;
    let p = |v: DVec3| from_naoqi(trunk * v);
    ArmPoints { shoulder: p(s), elbow: p(e), wrist: p(w), hand: p(h) }
}

/// Where the real robot's right hand is for a pose.
pub fn right_hand(angles: &PepperAngles) -> DVec3 {
    arm_points(angles.get(PepperJoint::HipPitch), &angles.arm(Side::Right), Side::Right).hand
}

/// The farthest the gripper gets from the shoulder (the arm straight: ElbowRoll at the limit
/// nearest 0).
pub fn max_reach_m() -> f64 {
    let straight = ArmAngles { shoulder_pitch: 0.0, shoulder_roll: 0.0, elbow_yaw: 0.0, elbow_roll: PepperJoint::RElbowRoll.limits().0 };
    let p = arm_points(0.0, &straight, Side::Right);
    p.hand.distance(p.shoulder)
}

/// The farthest from the shoulder the inverse kinematics puts the gripper: a hair short of the
/// straight arm ([`REACH_SHARE`] of [`max_reach_m`]); beyond it a target is out of reach.
pub fn usable_reach_m() -> f64 {
    max_reach_m() * REACH_SHARE
}

/// What the inverse kinematics found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachSolution {
    pub hip_pitch: f64,
    pub arm: ArmAngles,
    /// The gripper's distance to the target (0 within the tolerance when reachable).
    pub gap_m: f64,
    /// The gripper is at the target (within [`REACHED_M`]).
    pub reachable: bool,
}

/// How far the trunk may lean forward beyond the generated pose to bring the shoulder toward
/// a hand out of the arm's reach (radians; Pepper's own limit is 1.04).
pub const MAX_EXTRA_LEAN: f64 = 0.45;
/// Targets farther than this share of the full reach count as out of reach: the arm stops
/// short of locking straight (a straight arm has no way left to follow).
const REACH_SHARE: f64 = 0.97;
/// A target this close counts as reached.
pub const REACHED_M: f64 = 0.01;
const ARM: [PepperJoint; 4] = [PepperJoint::RShoulderPitch, PepperJoint::RShoulderRoll, PepperJoint::RElbowYaw, PepperJoint::RElbowRoll];

fn arm_vec(a: &ArmAngles) -> [f64; 4] {
    [a.shoulder_pitch, a.shoulder_roll, a.elbow_yaw, a.elbow_roll]
}

fn arm_of(q: [f64; 4]) -> ArmAngles {
    ArmAngles { shoulder_pitch: q[0], shoulder_roll: q[1], elbow_yaw: q[2], elbow_roll: q[3] }
}

fn clamp_arm(mut q: [f64; 4]) -> [f64; 4] {
    for (v, j) in q.iter_mut().zip(ARM) {
        let (lo, hi) = j.limits();
        *v = v.clamp(lo, hi);
    }
    q
}

/// The least forward lean (from `hip_pitch`, at most [`MAX_EXTRA_LEAN`] more) that brings
/// `target` within reach of the right shoulder, or the lean that brings it nearest.
fn lean_for(target: DVec3, hip_pitch: f64, reach: f64) -> f64 {
    let lowest = (hip_pitch - MAX_EXTRA_LEAN).max(PepperJoint::HipPitch.limits().0);
    let far = |h: f64| shoulder(h, Side::Right).distance(target) - reach;
    if far(hip_pitch) <= 0.0 || lowest >= hip_pitch {
        return hip_pitch;
    }
    const STEPS: usize = 24;
    let at = |i: usize| hip_pitch + (lowest - hip_pitch) * i as f64 / STEPS as f64;
    let mut best = (far(hip_pitch), hip_pitch);
    for i in 1..=STEPS {
        let h = at(i);
        let d = far(h);
        if d <= 0.0 {
            // Bisect between the last lean short of it and this one.
            let (mut a, mut b) = (at(i - 1), h);
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if far(m) <= 0.0 { b = m } else { a = m }
            }
            return b;
        }
        if d < best.0 {
            best = (d, h);
        }
    }
    best.1
}

/// Damped least squares on the four arm angles toward `goal`, kept inside the limits. The
/// hand's position leaves one freedom (the elbow's swivel); in that null space the solver
/// moves toward `rest` (the generated arm), so the arm keeps the generated style.
fn solve_arm(hip: f64, goal: DVec3, start: [f64; 4], rest: [f64; 4]) -> ([f64; 4], f64) {
    let hand = |q: [f64; 4]| arm_points(hip, &arm_of(q), Side::Right).hand;
    let mut q = clamp_arm(start);
    let mut err = hand(q) - goal;
    let mut mu = 1e-4;
    for _ in 0..80 {
        if err.length() < 1e-6 {
            break;
        }
        // Jacobian columns by central differences (the chain is a handful of rotations).
        let cols: [DVec3; 4] = std::array::from_fn(|k| {
            let (mut a, mut b) = (q, q);
            a[k] += 1e-6;
            b[k] -= 1e-6;
            (hand(a) - hand(b)) / 2e-6
        });
        // A joint held at a limit by the step leaves the problem (active set), so the others
        // make up for it instead of the whole step being cut off.
        let mut held = [false; 4];
        let mut step = [0.0; 4];
        for _ in 0..3 {
            step = null_space_step(&cols, &held, err, &q, &rest, mu);
            let mut changed = false;
            for k in 0..4 {
                let (lo, hi) = ARM[k].limits();
                if !held[k] && ((q[k] <= lo + 1e-9 && step[k] < 0.0) || (q[k] >= hi - 1e-9 && step[k] > 0.0)) {
                    held[k] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let next = clamp_arm(std::array::from_fn(|i| q[i] + step[i]));
        let next_err = hand(next) - goal;
        if next_err.length() < err.length().max(1e-6) {
            q = next;
            err = next_err;
            mu = (mu * 0.3).max(1e-9);
        } else {
            mu *= 10.0;
            if mu > 10.0 {
                break;
            }
        }
    }
    (q, err.length())
}

/// One damped least-squares step toward the goal (`err` = hand − goal) with the joints in
/// `held` fixed, plus the pull toward `rest` projected on the null space of the rest:
/// Δ = J⁺(−err) + (I − J⁺J) pull, J⁺ = Jᵀ (J Jᵀ + μ I)⁻¹.
fn null_space_step(cols: &[DVec3; 4], held: &[bool; 4], err: DVec3, q: &[f64; 4], rest: &[f64; 4], mu: f64) -> [f64; 4] {
    const TOWARD_REST: f64 = 0.2;
    let cols: [DVec3; 4] = std::array::from_fn(|k| if held[k] { DVec3::ZERO } else { cols[k] });
    let mut jjt = DMat3::ZERO;
    for c in &cols {
        jjt += DMat3::from_cols(*c * c.x, *c * c.y, *c * c.z);
    }
    // Row k of J⁺ is (J Jᵀ + μ I)⁻¹ times column k of J (the matrix is symmetric).
    let inv = (jjt + DMat3::IDENTITY * mu).inverse();
    let pinv: [DVec3; 4] = std::array::from_fn(|k| inv * cols[k]);
    let pull: [f64; 4] = std::array::from_fn(|k| if held[k] { 0.0 } else { -TOWARD_REST * (q[k] - rest[k]) });
    let jp = cols.iter().zip(pull).fold(DVec3::ZERO, |acc, (c, v)| acc + *c * v);
    std::array::from_fn(|k| if held[k] { 0.0 } else { -pinv[k].dot(err) + pull[k] - pinv[k].dot(jp) })
}

/// Starting arms for the solver when the generated one stalls against a limit: the arm
/// forward, raised, lowered, out to the side, across, with the elbow yawed both ways.
const SEEDS: [[f64; 4]; 8] = [
    [0.2, -0.3, 1.2, 0.5],
    [0.6, -0.1, 1.6, 0.9],
    [-0.4, -0.6, 0.8, 0.3],
    [0.0, -0.05, 0.0, 0.01],
    [1.2, -0.8, 1.0, 1.2],
    [-1.0, -1.2, -1.0, 0.8],
    [0.8, -1.4, -1.6, 1.0],
    [-0.2, -0.02, 1.9, 1.3],
];

/// Puts the right gripper at `target` (body frame, origin at the hip pitch joint), starting
/// from a pose (its HipPitch and right arm; the result stays near it where the target leaves
/// freedom). A target out of the arm's reach first leans the trunk forward (at most
/// [`MAX_EXTRA_LEAN`] more); one still out of reach gets the arm at full extension on the line
/// from the shoulder toward it. Always inside Pepper's limits.
pub fn reach_right(target: DVec3, from: &PepperAngles) -> ReachSolution {
    let reach = usable_reach_m();
    let hip =
        lean_for(target, from.get(PepperJoint::HipPitch), reach).clamp(PepperJoint::HipPitch.limits().0, PepperJoint::HipPitch.limits().1);
    let s = shoulder(hip, Side::Right);
    let to = target - s;
    // Out of reach: the nearest point the arm gets to on the line toward the target (a hair
    // short of locking straight, where the solver has no direction left).
    let goal = if to.length() <= reach { target } else { s + to.normalize_or_zero() * max_reach_m() * 0.998 };
    let rest = clamp_arm(arm_vec(&from.arm(Side::Right)));
    // The generated arm first; then poses a handshake passes through, in case the projected
    // solver stalls against a limit.
    let mut best = solve_arm(hip, goal, rest, rest);
    for seed in SEEDS {
        if best.1 < 1e-4 {
            break;
        }
        let other = solve_arm(hip, goal, seed, rest);
        if other.1 < best.1 - 1e-9 {
            best = other;
        }
    }
    let arm = arm_of(best.0);
    let gap_m = arm_points(hip, &arm, Side::Right).hand.distance(target);
    ReachSolution { hip_pitch: hip, arm, gap_m, reachable: gap_m <= REACHED_M }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A pose with the right arm in front of the robot (from raised to lowered, straight out
    /// to the side to across its chest), bent at least `bend` at the elbow.
    fn random_pose(rng: &mut Rng, bend: f64) -> PepperAngles {
        let mut a = PepperAngles::REST;
        a.set(PepperJoint::HipPitch, rng.uniform(-0.4, 0.0));
        a.set(PepperJoint::RShoulderPitch, rng.uniform(-1.0, 1.6));
        a.set(PepperJoint::RShoulderRoll, rng.uniform(-1.3, -0.0087));
        a.set(PepperJoint::RElbowYaw, rng.uniform(-0.5, 2.08));
        a.set(PepperJoint::RElbowRoll, rng.uniform(bend, 1.5621));
        a
    }

    #[test]
    fn the_zero_pose_matches_the_urdf() {
        let p = arm_points(0.0, &ArmAngles::default(), Side::Right);
        // Shoulder: 0.057 behind (z back), 0.14974 to the right, 0.305 above the hip joint.
        assert!((p.shoulder - DVec3::new(0.14974, 0.218 + 0.08682, 0.057)).length() < 1e-9, "{}", p.shoulder);
        // The arm points forward (−z); the forearm slightly up (the elbow frame's pitch).
        assert!(p.hand.z < p.shoulder.z - 0.33 && p.hand.y > p.elbow.y);
        assert!((max_reach_m() - 0.3556).abs() < 2e-3, "{}", max_reach_m());
        // Left is the mirror image.
        let l = arm_points(0.0, &ArmAngles::default(), Side::Left);
        assert!((l.hand - DVec3::new(-p.hand.x, p.hand.y, p.hand.z)).length() < 1e-12);
    }

    #[test]
    fn leaning_forward_moves_the_shoulder_forward() {
        let upright = shoulder(0.0, Side::Right);
        let bowed = shoulder(-0.4, Side::Right);
        assert!(bowed.z < upright.z - 0.1, "{bowed} vs {upright}");
        assert!((bowed.length() - upright.length()).abs() < 1e-9, "a rotation about the hip joint");
    }

    #[test]
    fn reachable_targets_are_reached_within_a_centimetre_inside_the_limits() {
        let mut rng = Rng::new(11);
        let mut worst: f64 = 0.0;
        for _ in 0..300 {
            // Within reach without leaning: from a random arm at the target pose's lean.
            let truth = random_pose(&mut rng, 0.3);
            let target = right_hand(&truth);
            let mut from = random_pose(&mut rng, 0.0);
            from.set(PepperJoint::HipPitch, truth.get(PepperJoint::HipPitch));
            let sol = reach_right(target, &from);
            let mut out = from;
            out.set(PepperJoint::HipPitch, sol.hip_pitch);
            out.set_arm(Side::Right, sol.arm);
            assert!(out.in_limits(), "{:?}", out.violations());
            let gap = right_hand(&out).distance(target);
            assert!((gap - sol.gap_m).abs() < 1e-12 && sol.reachable == (gap <= REACHED_M));
            worst = worst.max(gap);
        }
        assert!(worst < 0.01, "worst gap {worst} m");
    }

    #[test]
    fn an_unreachable_target_gets_the_arm_straight_toward_it() {
        let from = PepperAngles::REST;
        for target in [DVec3::new(0.2, 0.35, -1.2), DVec3::new(0.9, 0.3, -0.2), DVec3::new(0.1, 1.2, -0.5)] {
            let sol = reach_right(target, &from);
            assert!(!sol.reachable);
            assert!(sol.hip_pitch >= from.get(PepperJoint::HipPitch) - MAX_EXTRA_LEAN - 1e-9);
            let p = arm_points(sol.hip_pitch, &sol.arm, Side::Right);
            let extension = p.hand.distance(p.shoulder) / max_reach_m();
            let angle = (p.hand - p.shoulder).angle_between(target - p.shoulder);
            assert!(extension > 0.99, "{target}: extension {extension}");
            assert!(angle < 0.05, "{target}: {angle} rad off the line");
        }
    }
}
