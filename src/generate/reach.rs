//! Reach: the generated handshake retargeted to Pepper's own arm so that its hand meets the
//! user's. The paper turns the human responder's arm *directions* into Pepper's angles, and
//! Pepper's arm is much shorter than a human's, so a learned handshake ends tens of centimetres
//! short of the hand it answers (docs/handshake.md). Reach closes that gap on top of the
//! learned behaviour, step by step at 10 Hz as on the robot:
//!
//! 1. the *blend weight* says how far the generated behaviour is into a handshake reach — the
//!    generated right arm is out in front while the left one is not (a hug, a blocked face and a
//!    bow use both arms or none), and the user's hand is held out toward the robot, at a
//!    handshake's height and within a step of it. It is 0 unless every part says so;
//! 2. a hand beyond the arm's comfortable reach makes the robot *step*: its wheeled base
//!    ([`crate::robot::base`]) moves, in the floor plane, the shortest way that brings the hand
//!    within reach (at most half a metre, never nearer than 0.6 m to the user's body, within the
//!    base's speed and acceleration), and goes back where it started when the reach ends;
//! 3. the inverse kinematics of the real arm ([`crate::robot::arm::reach_right`]) puts the
//!    robot's hand at the user's from where the base is (leaning in if the arm alone is short, at
//!    full extension toward it when it is still out of reach);
//! 4. the command is the generated pose moved toward that solution by the weight, then
//!    rate-limited to Pepper's joint velocities from the previous command (never a jump), inside
//!    the joint limits. With a weight of 0 (and once the hand-back after a reach has caught up
//!    and the base is back) the command is exactly the generated pose: reach never alters a bow
//!    or a hug.
//!
//! The network's own loop is untouched: it keeps feeding back what it generated, so reach never
//! puts the learned model out of its distribution; it only changes what the robot is told.

use glam::DVec3;

use crate::data::format::KinectJoint;
use crate::data::placement::{FLOOR_Y, UserSkeleton};
use crate::generate::Behaviour;
use crate::robot::arm::{self, ArmPoints};
use crate::robot::base::{self, Base};
use crate::robot::kinematics::Side;
use crate::robot::{ANGLES, PepperAngles, PepperJoint};

/// Seconds per step of the closed loop (10 Hz).
pub const STEP_S: f64 = 0.1;

/// The user's hand as the robot sees it (its frame: x right, y up, z back, origin at its hip
/// pitch joint), and how far it is held out from the user's body toward the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UserHand {
    pub position: DVec3,
    /// Hand ahead of the user's spine toward the robot (metres).
    pub held_out_m: f64,
    /// The user's spine (mid, or base where that is not tracked): the body a step of the
    /// robot's base keeps clear of.
    pub spine: DVec3,
}

impl UserHand {
    /// The right hand (or wrist) of a tracked user skeleton, in the scene's frame (which is the
    /// robot's: the front camera stands where the robot does).
    pub fn from_skeleton(s: &UserSkeleton) -> Option<UserHand> {
        let hand = s[KinectJoint::HandRight.index()].or(s[KinectJoint::WristRight.index()])?;
        let spine = s[KinectJoint::SpineMid.index()].or(s[KinectJoint::SpineBase.index()])?;
        let position = hand.as_dvec3();
        let spine = spine.as_dvec3();
        // Toward the robot (the origin), in the floor plane.
        let toward = DVec3::new(-spine.x, 0.0, -spine.z).normalize_or_zero();
        Some(UserHand { position, held_out_m: (position - spine).dot(toward), spine })
    }

    /// Height above the floor (metres).
    pub fn height_m(&self) -> f64 {
        self.position.y - FLOOR_Y as f64
    }
}

/// Linear ramp from 0 at `lo` to 1 at `hi`.
fn ramp(x: f64, lo: f64, hi: f64) -> f64 {
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// What the blend weight is made of, per step (all in [0, 1]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReachCues {
    /// The generated right hand moved away from its rest position.
    pub right_arm_out: f64,
    /// The generated right hand below its shoulder (a blocked face raises it to the face).
    pub right_hand_low: f64,
    /// The generated left hand moved about as far as the right (a two-armed gesture: a hug, a
    /// blocked face).
    pub both_arms: f64,
    /// The user's hand held out toward the robot.
    pub user_offers: f64,
    /// The user's hand at a handshake's height and within a step of the robot.
    pub user_near: f64,
}

impl ReachCues {
    /// The weight to *start* a reach: every cue agrees.
    pub fn weight(&self) -> f64 {
        self.keep() * (1.0 - self.both_arms)
    }

    /// Whether a reach once started goes on: the one-armed cue is left out. A learned
    /// handshake's left arm drifts out and back while its right one holds (the bundled model's
    /// does by up to 0.2 of the reach), which would drop a reach in the middle of the hold; a
    /// hug or a blocked face never starts one, so it never gets here.
    pub fn keep(&self) -> f64 {
        self.right_arm_out * self.right_hand_low * self.user_offers * self.user_near
    }
}

/// How far a hand has moved from where it hangs at rest, as a share of the arm's reach (the
/// arm alone: a bow's lean does not count).
pub fn arm_out(a: &PepperAngles, side: Side) -> f64 {
    let rest = arm::arm_points(0.0, &PepperAngles::REST.arm(side), side).hand;
    arm::arm_points(0.0, &a.arm(side), side).hand.distance(rest) / arm::max_reach_m()
}

/// The cues of one step (the weight of a step also depends on the steps before it:
/// [`Reach::step`]).
pub fn cues(generated: &PepperAngles, user: Option<&UserHand>) -> ReachCues {
    // A bow's or a stare's hands move at most 0.39 of the reach from rest; a handshake's right
    // hand 0.5–1.3 with the left one far behind it; a hug and a blocked face move both alike
    // (measured on the embedded set, recorded and generated, and the sweep: docs/handshake.md).
    let (right, left) = (arm_out(generated, Side::Right), arm_out(generated, Side::Left));
    let right_arm_out = ramp(right, 0.42, 0.5);
    let both_arms = 1.0 - ramp(right - left, 0.15, 0.25);
    // A handshake's hand stays below the shoulder or a little above it for a high hand; a
    // blocking one rises to the face.
    let ArmPoints { shoulder, hand, .. } = arm::arm_points(0.0, &generated.arm(Side::Right), Side::Right);
    let right_hand_low = 1.0 - ramp(hand.y - shoulder.y, 0.08, 0.16);
    let (user_offers, user_near) = match user {
        Some(u) => {
            let d = u.position.distance(arm::shoulder(0.0, Side::Right));
            let height = u.height_m();
            let near = ramp(height, 0.6, 0.7) * (1.0 - ramp(height, 1.4, 1.5)) * (1.0 - ramp(d, 0.9, 1.1));
            (ramp(u.held_out_m, 0.08, 0.18), near)
        }
        None => (0.0, 0.0),
    };
    ReachCues { right_arm_out, right_hand_low, both_arms, user_offers, user_near }
}

/// One commanded step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachStep {
    /// What the robot is told (inside the limits, within the velocity limits of the last one).
    pub angles: PepperAngles,
    pub weight: f64,
    /// Where the base stands after this step, relative to where it started (floor plane).
    pub base: DVec3,
}

/// How far from the shoulder a hand counts as comfortably in reach (share of the arm's full
/// reach): beyond it the base steps in, so that the elbow stays bent as in a human handshake
/// and the arm has room to follow the hand.
pub const COMFORT_SHARE: f64 = 0.85;

/// The reach filter of one interaction: feed it each generated pose and the user's hand.
#[derive(Clone, Debug, Default)]
pub struct Reach {
    last: Option<PepperAngles>,
    /// The last command differed from the generated pose (reach was on, or is handing back).
    engaged: bool,
    base: Base,
    /// The last step's weight.
    weight: f64,
    /// A reach has started and its cues still hold.
    committed: bool,
}

/// Steps (10 Hz) from the start of a reach to its full weight.
pub const COMMIT_STEPS: usize = 3;

impl Reach {
    pub fn new() -> Reach {
        Reach::default()
    }

    /// The command for a generated pose (clamped into the limits first, as every generated pose
    /// is). The first command is the generated pose itself (the robot is where it is).
    pub fn step(&mut self, generated: &PepperAngles, user: Option<&UserHand>) -> ReachStep {
        let generated = generated.clamped();
        // A reach starts when every cue agrees (weight ≥ ½) and, once started, the robot commits:
        // the weight rises to 1 within [`COMMIT_STEPS`] while the hand is still offered and the
        // learned arm still out ([`ReachCues::keep`] ≥ ¼); when they end, the weight is the cues'
        // again (the joints' velocity limits make the hand-back smooth).
        let c = cues(&generated, user);
        self.committed = if self.committed { c.keep() >= 0.25 } else { c.weight() >= 0.5 };
        let weight = if self.committed { (self.weight + 1.0 / COMMIT_STEPS as f64).min(1.0).max(c.weight()) } else { c.weight() };
        self.weight = weight;
        // The base steps in while the reach is on and back home when it ends (it moves only
        // after the first command: the robot starts where it is).
        let step_in = match user {
            Some(u) if weight > 0.0 => {
                let shoulder = arm::shoulder(generated.get(PepperJoint::HipPitch), Side::Right);
                let step = base::step_toward(u.position, shoulder, arm::max_reach_m() * COMFORT_SHARE, arm::usable_reach_m());
                base::keep_clear(step, u.spine) * weight
            }
            _ => DVec3::ZERO,
        };
        if self.last.is_some() {
            self.base.step(step_in, STEP_S);
        }
        let mut wanted = generated;
        if weight > 0.0
            && let Some(u) = user
        {
            // Warm start from the last command: consecutive steps are near each other.
            let from = self.last.unwrap_or(generated);
            let mut start = generated;
            start.set_arm(Side::Right, from.arm(Side::Right));
            // The hand as seen from where the base now stands.
            let sol = arm::reach_right(u.position - self.base.offset, &start);
            let mut target = generated;
            target.set(PepperJoint::HipPitch, sol.hip_pitch);
            target.set_arm(Side::Right, sol.arm);
            for j in [
                PepperJoint::HipPitch,
                PepperJoint::RShoulderPitch,
                PepperJoint::RShoulderRoll,
                PepperJoint::RElbowYaw,
                PepperJoint::RElbowRoll,
            ] {
                let (g, t) = (generated.get(j), target.get(j));
                wanted.set(j, g + weight * (t - g));
            }
        }
        // Outside a reach the command is the generated pose itself (the learned behaviour is not
        // touched); a reach and the hand-back after it move at Pepper's joint velocities.
        let angles = match self.last {
            Some(last) if weight > 0.0 || self.engaged => rate_limited(&last, &wanted),
            _ => wanted,
        };
        self.engaged = angles != generated;
        self.last = Some(angles);
        ReachStep { angles, weight, base: self.base.offset }
    }
}

/// `wanted`, moved from `last` by no more than each joint's velocity limit allows in one step.
/// Both are inside the limits, so every point between them is.
pub fn rate_limited(last: &PepperAngles, wanted: &PepperAngles) -> PepperAngles {
    rate_limited_by(last, wanted, 1.0)
}

/// [`rate_limited`] at `share` of each joint's velocity limit (the live loop's commands).
pub fn rate_limited_by(last: &PepperAngles, wanted: &PepperAngles, share: f64) -> PepperAngles {
    let mut out = *wanted;
    for j in PepperJoint::ALL {
        let max = j.max_velocity() * share * STEP_S;
        out.set(j, last.get(j) + (wanted.get(j) - last.get(j)).clamp(-max, max));
    }
    out
}

/// A whole behaviour with reach, frame by frame (`user[i]` is the user's hand at frame i), and
/// the weight of each frame.
pub fn apply(behaviour: &Behaviour, user: &[Option<UserHand>]) -> (Behaviour, Vec<f64>) {
    let mut reach = Reach::new();
    let steps: Vec<ReachStep> =
        behaviour.angles.iter().enumerate().map(|(i, a)| reach.step(a, user.get(i).copied().flatten().as_ref())).collect();
    let mut out = Behaviour::from_raw_angles(steps.iter().map(|s| s.angles));
    out.set_base(steps.iter().map(|s| s.base).collect());
    // Whether the network's output had to be clamped stays what it was.
    out.outside_limits.clone_from(&behaviour.outside_limits);
    (out, steps.iter().map(|s| s.weight).collect())
}

/// The user's hand per frame of a user track.
pub fn user_hands(user: &[Option<UserSkeleton>]) -> Vec<Option<UserHand>> {
    user.iter().map(|s| s.as_ref().and_then(UserHand::from_skeleton)).collect()
}

/// Largest per-step change of each joint over a sequence of commands, as a share of its
/// velocity limit (≤ 1 when the limits hold).
pub fn velocity_use(angles: &[PepperAngles]) -> [f64; ANGLES] {
    let mut out = [0.0f64; ANGLES];
    for w in angles.windows(2) {
        for j in PepperJoint::ALL {
            let v = (w[1].get(j) - w[0].get(j)).abs() / STEP_S / j.max_velocity();
            out[j.index()] = out[j.index()].max(v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand held out 0.45 m ahead of a user standing 1.2 m in front of the robot.
    fn offered(at: DVec3) -> UserHand {
        UserHand { position: at, held_out_m: 0.45, spine: DVec3::new(at.x, 0.3, -1.2) }
    }

    /// A generated handshake: right forearm forward, left arm down.
    fn handshake_pose() -> PepperAngles {
        let mut a = PepperAngles::REST;
        a.set(PepperJoint::RShoulderPitch, 0.5);
        a.set(PepperJoint::RShoulderRoll, -0.2);
        a.set(PepperJoint::RElbowYaw, 1.2);
        a.set(PepperJoint::RElbowRoll, 0.4);
        a
    }

    #[test]
    fn reach_meets_a_hand_in_reach_and_keeps_to_the_velocity_limits() {
        // In the arm's comfortable reach (the base stays), and beyond it (the base steps in).
        for (hand, steps) in
            [(DVec3::new(0.2, 0.30, -0.18), false), (DVec3::new(0.2, 0.35, -0.30), true), (DVec3::new(0.35, 0.2, -0.55), true)]
        {
            let mut reach = Reach::new();
            let first = reach.step(&PepperAngles::REST, Some(&offered(hand)));
            let (mut sent, mut base) = (vec![first.angles], vec![first.base]);
            for _ in 0..30 {
                let s = reach.step(&handshake_pose(), Some(&offered(hand)));
                assert!(s.angles.in_limits());
                sent.push(s.angles);
                base.push(s.base);
            }
            assert!(velocity_use(&sent).iter().all(|&v| v <= 1.0 + 1e-9), "{:?}", velocity_use(&sent));
            let (speed, accel) = base::speed_and_acceleration(&base, STEP_S);
            assert!(speed <= base::MAX_SPEED_MPS + 1e-9 && accel <= base::MAX_ACCEL_MPS2 + 1e-9, "{speed} m/s, {accel} m/s²");
            let at = *base.last().unwrap();
            assert_eq!(at != DVec3::ZERO, steps, "{hand}: base at {at}");
            let gap = (arm::right_hand(sent.last().unwrap()) + at).distance(hand);
            assert!(gap < 0.01, "{hand}: gap {gap}");
        }
    }

    /// Once started, a reach goes on while the left arm drifts out (which alone would stop one
    /// from starting), and ends when the user withdraws the hand.
    #[test]
    fn a_started_reach_commits_until_the_hand_is_withdrawn() {
        let hand = DVec3::new(0.2, 0.30, -0.18);
        // The left arm most of the way from rest to the right arm's mirror image.
        let mut drifting = handshake_pose();
        let mirror = ArmAnglesExt::mirror(&drifting.arm(Side::Right));
        let rest = PepperAngles::REST.arm(Side::Left);
        let l = |a: f64, b: f64| a + 0.82 * (b - a);
        drifting.set_arm(
            Side::Left,
            crate::robot::kinematics::ArmAngles {
                shoulder_pitch: l(rest.shoulder_pitch, mirror.shoulder_pitch),
                shoulder_roll: l(rest.shoulder_roll, mirror.shoulder_roll),
                elbow_yaw: l(rest.elbow_yaw, mirror.elbow_yaw),
                elbow_roll: l(rest.elbow_roll, mirror.elbow_roll),
            },
        );
        assert!(cues(&drifting, Some(&offered(hand))).weight() < 0.5, "{:?}", cues(&drifting, Some(&offered(hand))));
        assert!(cues(&drifting, Some(&offered(hand))).keep() > 0.99);
        let mut never = Reach::new();
        never.step(&PepperAngles::REST, None);
        assert!((0..10).all(|_| never.step(&drifting, Some(&offered(hand))).weight < 0.5), "does not start");
        let mut reach = Reach::new();
        reach.step(&PepperAngles::REST, None);
        reach.step(&handshake_pose(), Some(&offered(hand)));
        let w: Vec<f64> = (0..COMMIT_STEPS + 4).map(|_| reach.step(&drifting, Some(&offered(hand))).weight).collect();
        assert!(w[COMMIT_STEPS..].iter().all(|&x| x == 1.0), "{w:?}");
        assert_eq!(reach.step(&drifting, Some(&UserHand { held_out_m: 0.0, ..offered(hand) })).weight, 0.0);
    }

    /// A user standing close with the hand far out to the side: the base steps toward it but
    /// stops 0.6 m from the user's body, on every step.
    #[test]
    fn the_base_keeps_clear_of_a_user_standing_close() {
        let hand = DVec3::new(0.55, 0.25, -0.45);
        let user = UserHand { spine: DVec3::new(0.45, 0.3, -0.78), ..offered(hand) };
        let mut reach = Reach::new();
        reach.step(&PepperAngles::REST, None);
        let mut nearest = f64::INFINITY;
        for _ in 0..40 {
            let s = reach.step(&handshake_pose(), Some(&user));
            nearest = nearest.min(DVec3::new(user.spine.x - s.base.x, 0.0, user.spine.z - s.base.z).length());
        }
        assert!(nearest >= base::MIN_CLEARANCE_M - 1e-9, "{nearest}");
        assert!(nearest < base::MIN_CLEARANCE_M + 0.01, "the clearance, not the hand, stopped it: {nearest}");
    }

    #[test]
    fn the_base_goes_home_when_the_hand_is_withdrawn() {
        let far = DVec3::new(0.35, 0.2, -0.55);
        let mut reach = Reach::new();
        reach.step(&PepperAngles::REST, Some(&offered(far)));
        for _ in 0..20 {
            reach.step(&handshake_pose(), Some(&offered(far)));
        }
        let mut last = reach.step(&handshake_pose(), Some(&offered(far)));
        assert!(last.base.length() > 0.1, "{}", last.base);
        for _ in 0..40 {
            last = reach.step(&PepperAngles::REST, None);
        }
        assert_eq!((last.base, last.angles, last.weight), (DVec3::ZERO, PepperAngles::REST, 0.0));
    }

    #[test]
    fn no_weight_without_an_offered_hand_or_with_both_arms_out() {
        let pose = handshake_pose();
        let hand = DVec3::new(0.2, 0.35, -0.35);
        assert!(cues(&pose, Some(&offered(hand))).weight() > 0.99);
        assert_eq!(cues(&pose, None).weight(), 0.0);
        assert_eq!(cues(&pose, Some(&UserHand { held_out_m: 0.05, ..offered(hand) })).weight(), 0.0);
        let mut hug = pose;
        hug.set_arm(Side::Left, ArmAnglesExt::mirror(&pose.arm(Side::Right)));
        assert_eq!(cues(&hug, Some(&offered(hand))).weight(), 0.0);
        assert_eq!(cues(&PepperAngles::REST, Some(&offered(hand))).weight(), 0.0);
        // A weight of 0 leaves the generated pose as it was.
        let mut reach = Reach::new();
        reach.step(&PepperAngles::REST, None);
        assert_eq!(reach.step(&PepperAngles::REST, Some(&offered(hand))).angles, PepperAngles::REST);
    }

    trait ArmAnglesExt {
        fn mirror(&self) -> Self;
    }
    impl ArmAnglesExt for crate::robot::kinematics::ArmAngles {
        fn mirror(&self) -> Self {
            crate::robot::kinematics::ArmAngles {
                shoulder_pitch: self.shoulder_pitch,
                shoulder_roll: -self.shoulder_roll,
                elbow_yaw: -self.elbow_yaw,
                elbow_roll: -self.elbow_roll,
            }
        }
    }

    #[test]
    fn rate_limiting_moves_at_most_the_velocity_limit_per_step() {
        let a = PepperAngles::REST;
        let mut b = a;
        b.set(PepperJoint::RShoulderPitch, -1.5);
        b.set(PepperJoint::HipPitch, -0.9);
        let r = rate_limited(&a, &b);
        assert!((r.get(PepperJoint::RShoulderPitch) - (1.58 - 0.734)).abs() < 1e-9);
        assert!((r.get(PepperJoint::HipPitch) + 0.293).abs() < 1e-9);
        assert_eq!(r.get(PepperJoint::HeadPitch), a.get(PepperJoint::HeadPitch));
    }
}
