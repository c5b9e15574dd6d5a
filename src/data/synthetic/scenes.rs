//! The seven interaction scenarios of the paper as scripts: what the initiator does over time,
//! and how the responder reacts to it (after a human-like delay, and depending on what the
//! initiator does — where it arrives, where its hand is, when it turns away).
//!
//! Each script draws its timing and amplitudes from the sample's RNG, so every sample differs;
//! durations follow the paper's Table 1.

use std::f64::consts::{PI, TAU};

use glam::DVec3;

use super::human::{HumanPose, LegAngles, Proportions, Walk, bump, lerp_arm, min_jerk, turn};
use crate::data::ScenarioId;
use crate::data::format::KinectJoint;
use crate::rng::Rng;
use crate::robot::kinematics::{ArmAngles, Side};

/// How one performer moves: tempo, amplitude, reaction delay, idle sway, rest arms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Multiplies gesture durations (> 1 is slower).
    pub tempo: f64,
    /// Multiplies gesture amplitudes.
    pub amplitude: f64,
    /// Reaction delay of a responder (seconds, 0.3–1.0).
    pub delay_s: f64,
    /// Multiplies idle sway.
    pub sway: f64,
    phases: [f64; 6],
    pub rest_left: ArmAngles,
    pub rest_right: ArmAngles,
}

impl Style {
    pub fn draw(rng: &mut Rng) -> Style {
        let pitch = rng.uniform(1.42, 1.56);
        let roll = rng.uniform(0.14, 0.26);
        let yaw = rng.uniform(1.0, 1.45);
        let bend = rng.uniform(0.35, 0.6);
        let mut phases = [0.0; 6];
        for p in &mut phases {
            *p = rng.uniform(0.0, TAU);
        }
        Style {
            tempo: rng.uniform(0.85, 1.2),
            amplitude: rng.uniform(0.8, 1.2),
            delay_s: rng.uniform(0.3, 1.0),
            sway: rng.uniform(0.5, 1.5),
            phases,
            rest_left: ArmAngles { shoulder_pitch: pitch, shoulder_roll: roll, elbow_yaw: -yaw, elbow_roll: -bend },
            rest_right: ArmAngles {
                shoulder_pitch: pitch + rng.uniform(-0.04, 0.04),
                shoulder_roll: -roll - rng.uniform(-0.03, 0.03),
                elbow_yaw: yaw + rng.uniform(-0.1, 0.1),
                elbow_roll: bend + rng.uniform(-0.05, 0.05),
            },
        }
    }
}

/// A person in a scene: body and style.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actor {
    pub body: Proportions,
    pub style: Style,
}

impl Actor {
    /// Standing at rest on the floor at `at`, facing `yaw`.
    pub fn rest(&self, at: DVec3, yaw: f64) -> HumanPose {
        HumanPose {
            root: DVec3::new(at.x, self.body.pelvis_height, at.z),
            yaw,
            trunk_pitch: 0.0,
            trunk_roll: 0.0,
            head_pitch: 0.05,
            left_arm: self.style.rest_left,
            right_arm: self.style.rest_right,
            left_leg: LegAngles::default(),
            right_leg: LegAngles::default(),
        }
    }

    /// Breathing, sway and small arm motion of a person standing: never perfectly still.
    pub fn idle(&self, p: &mut HumanPose, t: f64) {
        let s = self.style.sway;
        let ph = self.style.phases;
        let wave = |f: f64, k: usize| (TAU * f * t + ph[k]).sin();
        p.trunk_pitch += s * 0.012 * wave(0.23, 0);
        p.trunk_roll += s * 0.01 * wave(0.17, 1);
        p.head_pitch += s * 0.03 * wave(0.31, 2);
        p.left_arm.shoulder_pitch += s * 0.025 * wave(0.27, 3);
        p.right_arm.shoulder_pitch += s * 0.025 * wave(0.29, 4);
        p.left_arm.elbow_roll -= s * 0.02 * (1.0 + wave(0.21, 5));
        p.right_arm.elbow_roll += s * 0.02 * (1.0 + wave(0.19, 3));
        let shift = s * 0.01 * wave(0.13, 5);
        let right = super::human::body_rotation(p.yaw) * DVec3::X;
        p.root += right * shift;
    }

    pub fn head(&self, p: &HumanPose) -> DVec3 {
        p.joints(&self.body)[KinectJoint::Head.index()]
    }

    /// Head pitch (relative to the trunk) that looks at `target`.
    pub fn look_at(&self, p: &HumanPose, target: DVec3) -> f64 {
        let head = self.head(p);
        let d = target - head;
        let down = (-d.y).atan2(d.x.hypot(d.z).max(0.2));
        (down + p.trunk_pitch).clamp(-0.5, 0.5)
    }
}

/// A scripted interaction: a duration and both people's poses at any time.
pub struct Scene {
    pub duration_s: f64,
    pub initiator: Actor,
    pub responder: Actor,
    /// (initiator, responder) at time t (seconds from the start).
    pub poses: Box<dyn Fn(f64) -> (HumanPose, HumanPose) + Send + Sync>,
}

/// Where the initiator's hand goes in a handshake, relative to the responder standing at the
/// origin facing +z: to its right (metres), above the floor, and in front of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandshakeTarget {
    pub right_m: f64,
    pub height_m: f64,
    pub forward_m: f64,
}

impl HandshakeTarget {
    /// The meeting point in the world (the responder's right is −x).
    pub fn world(&self) -> DVec3 {
        DVec3::new(-self.right_m, self.height_m, self.forward_m)
    }

    /// Where people offer their hand varies a lot: from in front of the responder's left
    /// shoulder to well outside its right one, from below the hip to the chest — the range the
    /// handshake sweep probes (`handshake::LATERAL_RANGE_M`, `HEIGHT_RANGE_M`), so that a
    /// model trained on the set has seen the hand anywhere it is asked to follow it (a narrow
    /// range lets a model ignore where the hand is). The distance between
    /// the two scales with the responder's size.
    pub fn draw(rng: &mut Rng, responder: &Proportions) -> HandshakeTarget {
        let h = responder.height / 1.7;
        HandshakeTarget { right_m: rng.uniform(-0.15, 0.45), height_m: rng.uniform(0.8, 1.25), forward_m: rng.uniform(0.34, 0.46) * h }
    }
}

/// A Table 1 duration: normal, within two standard deviations.
fn duration(rng: &mut Rng, id: ScenarioId) -> f64 {
    let (mean, sd) = id.info().and_then(|i| i.duration_s).unwrap_or((6.0, 1.0));
    rng.normal_clamped(mean, sd, 2.0).max(2.5)
}

/// The script of a scenario, or `None` for scenarios the generator does not know.
pub fn build(id: ScenarioId, init: Actor, resp: Actor, rng: &mut Rng) -> Option<Scene> {
    let duration = duration(rng, id);
    let scene = match id.0 {
        1 => enter_and_bow(init, resp, duration, rng),
        2 => stand_and_stare(init, resp, duration, rng),
        11 => walk_around_and_stare(init, resp, duration, rng),
        5 => {
            let target = HandshakeTarget::draw(rng, &resp.body);
            handshake(init, resp, duration, target, rng)
        }
        6 => cry_and_hug(init, resp, duration, rng),
        8 => threaten_and_block(init, resp, duration, rng),
        10 => leave_and_bow(init, resp, duration, rng),
        _ => return None,
    };
    Some(scene)
}

/// The scenarios [`build`] can generate.
pub fn supported(id: ScenarioId) -> bool {
    matches!(id.0, 1 | 2 | 5 | 6 | 8 | 10 | 11)
}

/// Facing the responder (−z).
const FACING_RESPONDER: f64 = PI;

/// A bow of the responder: trunk forward, head down, over [t0, t0 + down + hold + up].
#[derive(Clone, Copy)]
struct Bow {
    t0: f64,
    down: f64,
    hold: f64,
    up: f64,
    depth: f64,
    nod: f64,
}

impl Bow {
    fn draw(rng: &mut Rng, style: &Style, t0: f64) -> Bow {
        Bow {
            t0,
            down: rng.uniform(0.9, 1.3) * style.tempo,
            hold: rng.uniform(0.3, 0.8),
            up: rng.uniform(1.0, 1.4) * style.tempo,
            depth: (rng.uniform(0.35, 0.62) * style.amplitude).min(0.8),
            nod: rng.uniform(0.1, 0.28),
        }
    }

    fn total(&self) -> f64 {
        self.down + self.hold + self.up
    }

    /// Squeezes the bow to end by `end` if it would not.
    fn fit(mut self, end: f64) -> Bow {
        let room = end - self.t0;
        if room < self.total() && room > 0.5 {
            let k = room / self.total();
            self.down *= k;
            self.hold *= k;
            self.up *= k;
        }
        self
    }

    fn apply(&self, p: &mut HumanPose, t: f64) {
        let t1 = self.t0 + self.down;
        let t2 = t1 + self.hold;
        let s = bump(t, self.t0, t1, t2, t2 + self.up);
        p.trunk_pitch -= self.depth * s;
        p.head_pitch += self.nod * s;
        // Hands drift slightly forward with the bow.
        p.left_arm.shoulder_pitch -= 0.15 * s;
        p.right_arm.shoulder_pitch -= 0.15 * s;
    }
}

fn enter_and_bow(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let distance = rng.uniform(1.1, 1.5);
    let end = DVec3::new(rng.normal_clamped(0.0, 0.08, 2.0), 0.0, distance);
    let start = DVec3::new(rng.uniform(-1.0, 1.0), 0.0, rng.uniform(4.8, 6.0));
    let t_start = rng.uniform(0.2, 0.8);
    let mut bow = Bow::draw(rng, &resp.style, 0.0);
    let tail = rng.uniform(0.4, 1.0);
    let reaction = resp.style.delay_s;
    // The walk takes what the bow and the tail leave, at a human pace.
    let walk_time = (duration - t_start - reaction - bow.total() - tail).max(2.0);
    let walk = Walk { from: start, to: end, t0: t_start, t1: t_start + walk_time, stride: 1.3 * init.body.height / 1.7 };
    let arrival = walk.t1;
    bow.t0 = arrival + reaction;
    let duration = duration.max(bow.t0 + bow.total() + 0.3);
    let greet = rng.uniform(0.15, 0.3);
    let init_turn = rng.uniform(0.5, 0.8);
    let poses = move |t: f64| {
        let mut a = init.rest(walk.from, walk.heading());
        init.idle(&mut a, t);
        a.yaw = turn(t, arrival - 0.2, arrival + init_turn, walk.heading(), FACING_RESPONDER);
        walk.apply(&mut a, &init.body, t);
        // The initiator nods a greeting on arrival.
        let s = bump(t, arrival + 0.1, arrival + 0.8, arrival + 1.2, arrival + 2.0);
        a.head_pitch += greet * s;
        a.trunk_pitch -= 0.08 * s;

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        b.head_pitch = b.head_pitch * 0.3 + 0.7 * resp.look_at(&b, init.head(&a));
        bow.apply(&mut b, t);
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

fn leave_and_bow(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let distance = rng.uniform(1.1, 1.5);
    let stand = DVec3::new(rng.normal_clamped(0.0, 0.08, 2.0), 0.0, distance);
    let t_turn = rng.uniform(0.4, 1.0);
    let turn_time = rng.uniform(0.8, 1.2) * init.style.tempo;
    let away = stand + DVec3::new(rng.uniform(-0.6, 0.6), 0.0, rng.uniform(3.0, 4.0));
    let speed = rng.uniform(0.9, 1.2);
    let t_walk = t_turn + 0.6 * turn_time;
    let walk =
        Walk { from: stand, to: away, t0: t_walk, t1: t_walk + (away - stand).length() / speed, stride: 1.3 * init.body.height / 1.7 };
    let bow = Bow::draw(rng, &resp.style, t_walk + resp.style.delay_s).fit(duration - 0.2);
    let duration = duration.max(bow.t0 + bow.total() + 0.2);
    let poses = move |t: f64| {
        let mut a = init.rest(stand, FACING_RESPONDER);
        init.idle(&mut a, t);
        a.yaw = turn(t, t_turn, t_turn + turn_time, FACING_RESPONDER, walk.heading());
        // Small steps while turning on the spot.
        let stepping = bump(t, t_turn, t_turn + 0.3, t_turn + turn_time - 0.2, t_turn + turn_time);
        a.left_leg.hip += 0.15 * stepping * (TAU * 1.5 * t).sin();
        a.right_leg.hip -= 0.15 * stepping * (TAU * 1.5 * t).sin();
        walk.apply(&mut a, &init.body, t);

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        b.head_pitch = b.head_pitch * 0.3 + 0.7 * resp.look_at(&b, init.head(&a));
        bow.apply(&mut b, t);
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

fn stand_and_stare(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let at = DVec3::new(rng.normal_clamped(0.0, 0.15, 2.0), 0.0, rng.uniform(1.2, 2.0));
    let yaw = FACING_RESPONDER + rng.normal_clamped(0.0, 0.1, 2.0);
    let shift_t = rng.uniform(0.5, duration - 1.0);
    let shift = rng.uniform(-0.06, 0.06);
    let glance_t = rng.uniform(0.5, duration - 1.5);
    let glance = rng.uniform(-0.15, 0.25);
    let attention = rng.uniform(0.0, 0.06);
    let start = resp.style.delay_s;
    let poses = move |t: f64| {
        let mut a = init.rest(at, yaw);
        init.idle(&mut a, t);
        a.root.x += shift * min_jerk(t, shift_t, shift_t + 0.8);
        a.head_pitch += glance * bump(t, glance_t, glance_t + 0.4, glance_t + 0.9, glance_t + 1.3);

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        let s = min_jerk(t, start, start + 0.8);
        b.trunk_pitch -= attention * s;
        b.head_pitch = b.head_pitch * (1.0 - 0.7 * s) + 0.7 * s * resp.look_at(&b, init.head(&a));
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

fn walk_around_and_stare(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let from = DVec3::new(side * rng.uniform(1.3, 1.8), 0.0, rng.uniform(1.8, 2.6));
    let to = DVec3::new(-side * rng.uniform(1.0, 1.7), 0.0, rng.uniform(1.6, 2.8));
    let t0 = rng.uniform(0.0, 0.5);
    let t1 = duration - rng.uniform(0.3, 1.0);
    let walk = Walk { from, to, t0, t1, stride: 1.3 * init.body.height / 1.7 };
    let lag = resp.style.delay_s * 0.5;
    let poses = move |t: f64| {
        let mut a = init.rest(walk.from, walk.heading());
        init.idle(&mut a, t);
        a.yaw = turn(t, t1 - 0.3, t1 + 0.6, walk.heading(), FACING_RESPONDER);
        walk.apply(&mut a, &init.body, t);

        // The responder's gaze follows where the initiator was a moment ago.
        let mut seen = init.rest(walk.position(t - lag), walk.heading());
        walk.apply(&mut seen, &init.body, t - lag);
        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        b.head_pitch = b.head_pitch * 0.3 + 0.7 * resp.look_at(&b, init.head(&seen));
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

/// The initiator lifts its right hand to `target` and shakes; the responder's right wrist goes
/// to where the initiator's hand is (arm IK, solved every frame on the hand it sees).
pub fn handshake(init: Actor, resp: Actor, duration: f64, target: HandshakeTarget, rng: &mut Rng) -> Scene {
    // A responder does not step: a target beyond its comfortable reach is met where its arm
    // comfortably gets to.
    let shoulder = resp.rest(DVec3::ZERO, 0.0).shoulder(&resp.body, Side::Right);
    let mut meet = target.world();
    let comfortable = 0.92 * resp.body.reach();
    if (meet - shoulder).length() > comfortable {
        meet = shoulder + (meet - shoulder).normalize() * comfortable;
    }
    // The initiator steps up roughly in front of the responder and reaches the rest of the way
    // with the arm: where it stands follows the meeting point only partly (20-40 %), so that
    // where the hand goes shows in the direction of its arm — which the user pose encodes — and
    // not only in where its body is (the user pose's direction vectors do not see a sideways
    // step). It stands with that aim point comfortably within reach: its right shoulder a
    // little outside it, its wrist a hand short of it.
    let centre = HandshakeTarget { right_m: 0.15, height_m: 1.02, forward_m: target.forward_m }.world();
    let aim = centre + (meet - centre) * rng.uniform(0.2, 0.4);
    let reach_share = rng.uniform(0.75, 0.85);
    let stand = {
        let probe = init.rest(DVec3::ZERO, FACING_RESPONDER);
        let s = probe.shoulder(&init.body, Side::Right);
        let lateral = rng.uniform(0.0, 0.08);
        let wrist = aim + DVec3::Z * init.body.hand * 0.8;
        let drop = s.y - wrist.y;
        let ahead = ((reach_share * init.body.reach()).powi(2) - drop * drop - lateral * lateral).max(0.04).sqrt();
        DVec3::new(wrist.x - s.x - lateral, 0.0, wrist.z + ahead)
    };
    let t_lift = rng.uniform(0.5, 1.1);
    let lift = rng.uniform(0.9, 1.2) * init.style.tempo;
    let shake = rng.uniform(1.2, 1.8);
    let lower = rng.uniform(0.9, 1.2) * init.style.tempo;
    let t_lower = (t_lift + lift + shake).min(duration - lower - 0.2).max(t_lift + lift + 0.6);
    let duration = duration.max(t_lower + lower + 0.3);
    let shake_hz = rng.uniform(1.8, 2.6);
    let shake_amp = rng.uniform(0.02, 0.035);
    let lean = rng.uniform(0.04, 0.12);
    let reach_time = rng.uniform(0.9, 1.3) * resp.style.tempo;
    let r_start = t_lift + resp.style.delay_s;
    let r_lower = t_lower + 0.15;
    let poses = move |t: f64| {
        let hold = bump(t, t_lift, t_lift + lift, t_lower, t_lower + lower);
        let shaking = bump(t, t_lift + lift, t_lift + lift + 0.2, t_lower - 0.2, t_lower);
        let point = meet + DVec3::Y * shake_amp * shaking * (TAU * shake_hz * (t - t_lift - lift)).sin();
        let mut a = init.rest(stand, FACING_RESPONDER);
        init.idle(&mut a, t);
        a.trunk_pitch -= 0.06 * hold;
        // The initiator's wrist stops a hand's length short so that the hand itself meets.
        let wrist_goal = point + DVec3::Z * init.body.hand * 0.8;
        let reach = a.reach(&init.body, Side::Right, wrist_goal, false);
        a.right_arm = lerp_arm(&a.right_arm, &reach, hold);

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        let s = bump(t, r_start, r_start + reach_time, r_lower, r_lower + lower);
        b.trunk_pitch -= lean * s;
        b.head_pitch = b.head_pitch * (1.0 - 0.5 * s) + 0.5 * s * 0.3;
        let hand = a.joints(&init.body)[KinectJoint::HandRight.index()];
        let grip = hand - DVec3::Z * 0.03;
        let ik = b.reach(&resp.body, Side::Right, grip, true);
        b.right_arm = lerp_arm(&b.right_arm, &ik, s);
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

fn cry_and_hug(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let at = DVec3::new(rng.normal_clamped(0.0, 0.06, 2.0), 0.0, rng.uniform(0.9, 1.25));
    let t_cover = rng.uniform(0.4, 1.0);
    let cover = rng.uniform(0.8, 1.2) * init.style.tempo;
    let bowed = rng.uniform(0.3, 0.45) * init.style.amplitude;
    let sob_hz = rng.uniform(1.5, 2.5);
    let r_start = t_cover + 0.5 * cover + resp.style.delay_s + rng.uniform(0.2, 0.8);
    let stretch = rng.uniform(1.2, 1.8) * resp.style.tempo;
    let duration = duration.max(r_start + stretch + 0.5);
    let hug = |rng: &mut Rng, side: f64| ArmAngles {
        shoulder_pitch: rng.uniform(0.3, 0.65),
        shoulder_roll: side * rng.uniform(0.35, 0.7),
        elbow_yaw: -side * rng.uniform(0.1, 0.5),
        elbow_roll: -side * rng.uniform(0.5, 0.95),
    };
    let hug_left = hug(rng, 1.0);
    let hug_right = hug(rng, -1.0);
    let lean = rng.uniform(0.08, 0.2);
    let nod = rng.uniform(0.1, 0.25);
    let poses = move |t: f64| {
        let s = min_jerk(t, t_cover, t_cover + cover);
        let mut a = init.rest(at, FACING_RESPONDER);
        init.idle(&mut a, t);
        a.head_pitch += bowed * s;
        a.trunk_pitch -= 0.15 * s + 0.025 * s * (TAU * sob_hz * t).sin();
        let head = init.head(&a);
        let forward = super::human::body_rotation(a.yaw) * DVec3::NEG_Z;
        let right = super::human::body_rotation(a.yaw) * DVec3::X;
        for (side, lateral) in [(Side::Left, -0.05), (Side::Right, 0.05)] {
            let goal = head + forward * 0.12 + right * lateral - DVec3::Y * 0.08;
            let ik = a.reach(&init.body, side, goal, false);
            let rest = *a.arm(side);
            *a.arm_mut(side) = lerp_arm(&rest, &ik, s);
        }

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        let r = min_jerk(t, r_start, r_start + stretch);
        b.trunk_pitch -= lean * r;
        b.head_pitch += nod * r;
        b.left_arm = lerp_arm(&b.left_arm, &hug_left, r);
        b.right_arm = lerp_arm(&b.right_arm, &hug_right, r);
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}

fn threaten_and_block(init: Actor, resp: Actor, duration: f64, rng: &mut Rng) -> Scene {
    let at = DVec3::new(rng.normal_clamped(0.0, 0.06, 2.0), 0.0, rng.uniform(1.0, 1.4));
    let t_raise = rng.uniform(0.5, 1.1);
    let raise = rng.uniform(0.5, 0.8) * init.style.tempo;
    let hold = rng.uniform(0.3, 0.7);
    let t_strike = t_raise + raise + hold;
    let strike = rng.uniform(0.3, 0.45);
    let t_lower = t_strike + strike + rng.uniform(0.2, 0.4);
    let lower = rng.uniform(0.9, 1.3) * init.style.tempo;
    let threat = ArmAngles {
        shoulder_pitch: -rng.uniform(1.9, 2.4),
        shoulder_roll: -rng.uniform(0.1, 0.3),
        elbow_yaw: rng.uniform(1.2, 1.6),
        elbow_roll: rng.uniform(1.0, 1.4),
    };
    let struck = ArmAngles { shoulder_pitch: rng.uniform(-0.6, 0.0), elbow_roll: rng.uniform(0.2, 0.5), ..threat };
    let r_start = t_raise + (resp.style.delay_s * 0.6).max(0.3);
    let block_time = rng.uniform(0.4, 0.7) * resp.style.tempo;
    let r_lower = t_lower + rng.uniform(0.3, 0.6);
    let r_lower_time = rng.uniform(0.9, 1.2);
    let duration = duration.max(r_start + block_time + 0.8);
    let block = |rng: &mut Rng, side: f64| ArmAngles {
        shoulder_pitch: rng.uniform(0.0, 0.35),
        shoulder_roll: side * rng.uniform(0.15, 0.35),
        elbow_yaw: -side * rng.uniform(1.3, 1.6),
        elbow_roll: -side * rng.uniform(1.1, 1.35),
    };
    let block_left = block(rng, 1.0);
    let block_right = block(rng, -1.0);
    let back = rng.uniform(0.04, 0.12);
    let duck = rng.uniform(0.1, 0.3);
    let poses = move |t: f64| {
        let mut a = init.rest(at, FACING_RESPONDER);
        init.idle(&mut a, t);
        let up = min_jerk(t, t_raise, t_raise + raise);
        let down = min_jerk(t, t_strike, t_strike + strike);
        let rest = min_jerk(t, t_lower, t_lower + lower);
        let raised = lerp_arm(&lerp_arm(&a.right_arm, &threat, up), &struck, down);
        a.right_arm = lerp_arm(&raised, &a.right_arm, rest);
        a.trunk_pitch -= 0.1 * down * (1.0 - rest);

        let mut b = resp.rest(DVec3::ZERO, 0.0);
        resp.idle(&mut b, t);
        let s = bump(t, r_start, r_start + block_time, r_lower, r_lower + r_lower_time);
        b.trunk_pitch += back * s;
        b.head_pitch += duck * s;
        b.left_arm = lerp_arm(&b.left_arm, &block_left, s);
        b.right_arm = lerp_arm(&b.right_arm, &block_right, s);
        (a, b)
    };
    Scene { duration_s: duration, initiator: init, responder: resp, poses: Box::new(poses) }
}
