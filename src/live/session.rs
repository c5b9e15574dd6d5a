//! The live loop's logic, without sockets or clocks of its own: frames in (with the time they
//! arrived), 10 Hz steps of the generator out, every fault counted. The I/O around it is in
//! [`super::run`]; tests drive this directly.
//!
//! **Resampling.** The loop keeps the sender's clock: an *episode* starts at the first frame
//! with a tracked user (its time t₀ is step 0) and step k is due at t₀ + k·0.1 s. It runs when
//! the first frame at or past that time arrives (within half a 30 Hz frame), from that frame's
//! user — for a 30 Hz recording exactly the frames `behave generate` reads (every third) — so a
//! step costs no waiting. A frame whose user is not tracked holds the last step's user, as the
//! extraction holds untracked frames. A jump of the sender's clock by more than
//! [`MAX_CATCH_UP`] steps re-anchors the steps to the new frame instead of running the missed
//! ones at once.
//!
//! **Commands.** The generator runs as in `generate` (its own output fed back, clamped into the
//! limits), so what it generates is what `behave generate` gives for the same user. What the
//! robot is told is that pose (through reach, with `--reach`), moved from the last command by
//! no more than `speed_fraction` of each joint's velocity limit per step.
//!
//! **Silence.** Without a frame for `hold_s` (wall clock) the robot holds its last command; after
//! `rest_after_s` it goes back to the rest pose at the same velocity limits and the episode ends
//! (the next user starts a new one from where the robot is).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use glam::DVec3;

use super::wire::{BadLine, LiveFrame};
use crate::data::placement::{FLOOR_Y, UserSkeleton, scene_skeleton};
use crate::data::windows::RobotEncoding;
use crate::generate::Stepper;
use crate::generate::reach::{Reach, UserHand};
use crate::model::ModelConfig;
use crate::model::host::HostGenerator;
use crate::robot::PepperAngles;
use crate::robot::kinematics::{BodyFrame, UpperBody, robot_vectors};

/// Seconds per step (10 Hz).
pub const STEP_S: f64 = 0.1;
/// A frame counts for a step from half a 30 Hz frame before the step's time.
const TOLERANCE_S: f64 = 0.5 / 30.0;
/// Steps the loop runs at once after a gap in the sender's clock; a longer jump re-anchors.
pub const MAX_CATCH_UP: usize = 3;
/// A timestamp this far behind the last one is a sender that restarted its clock (a new
/// episode clock), not a frame out of order.
const CLOCK_RESET_S: f64 = 1.0;

/// What the loop is told to do (the command line's options).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveConfig {
    /// The user's body slot (the recordings' C001: slot 1).
    pub user_slot: usize,
    /// With reach: the handshake's hand retargeted to the user's (docs/handshake.md).
    pub reach: bool,
    /// Share of each joint's velocity limit a command may use per step (and NAOqi's speed).
    pub speed_fraction: f64,
    /// Wall-clock seconds without a frame after which the link counts as silent (the robot holds).
    pub hold_s: f64,
    /// Wall-clock seconds without a frame after which the robot returns to rest.
    pub rest_after_s: f64,
    /// The seed of a sampling generator's draws (`behave live --seed`): episode k answers with
    /// the latent of draw k under it, one draw for the whole episode.
    pub seed: u64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            user_slot: crate::data::USER_SLOT,
            reach: false,
            speed_fraction: crate::export::VELOCITY_SHARE,
            hold_s: 0.5,
            rest_after_s: 3.0,
            seed: 0,
        }
    }
}

/// One step of the loop: what the generator made of the user, and what the robot is told.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub episode: usize,
    /// Step within the episode: the user at step k gives the pose for step k + 1.
    pub index: usize,
    /// The sender's time of the user pose read (s).
    pub t: f64,
    /// The user's pose of this step was measured (not held from an earlier one).
    pub user_tracked: bool,
    /// The generator's pose for the next step, clamped into the limits (what `generate` records).
    pub generated: PepperAngles,
    /// The command sent (reach, velocity limits).
    pub commanded: PepperAngles,
    pub reach_weight: f64,
    /// Where the base stands (reach may step toward the hand), floor plane, robot frame.
    pub base: DVec3,
}

/// Something the loop noticed, for the link log and the window.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice {
    EpisodeStarted {
        episode: usize,
        t: f64,
    },
    BadLine(BadLine),
    OutOfOrder {
        t: f64,
        last: f64,
    },
    ClockReset {
        t: f64,
        last: f64,
    },
    Reanchored {
        t: f64,
        missed: usize,
    },
    Silent,
    /// Frames come, but without the user (a camera that sees nobody): holding as for silence.
    UserGone,
    Resumed {
        after_s: f64,
    },
    Resting,
    AtRest,
}

/// What one input gave.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outcome {
    pub steps: Vec<Step>,
    /// The user frame to record (accepted frames only).
    pub accepted: Option<LiveFrame>,
    pub notices: Vec<Notice>,
}

/// The link's counters (what the window and the link log show).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Counters {
    /// Lines or datagrams received.
    pub lines: u64,
    /// Frames accepted (parsed and in order).
    pub frames: u64,
    /// Refused lines, by kind (`json`, `too_long`, `joints`, …).
    pub bad: BTreeMap<&'static str, u64>,
    pub out_of_order: u64,
    pub clock_resets: u64,
    /// Frames without a tracked user in the user's slot.
    pub no_user: u64,
    /// Frames with another body beside the user.
    pub extra_bodies: u64,
    pub steps: u64,
    /// Steps that read a held user pose (no new tracked frame for them).
    pub held_steps: u64,
    pub reanchors: u64,
    pub silences: u64,
    /// Times frames kept coming without the user for the hold time (the robot held).
    pub user_gone: u64,
    pub rests: u64,
    pub episodes: u64,
}

impl Counters {
    pub fn bad_total(&self) -> u64 {
        self.bad.values().sum()
    }
}

/// Where the loop is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// No user yet, or after a rest.
    Waiting,
    Running,
    /// No frame for a while: holding the last command.
    Holding,
    /// Going back to the rest pose.
    Resting,
}

struct Episode {
    stepper: Stepper,
    reach: Reach,
    /// Time of step 0 and its index (after a re-anchor, the step that starts the new clock).
    anchor_t: f64,
    anchor_step: usize,
    next: usize,
    user: Vec<f32>,
    hand: Option<UserHand>,
}

/// The live loop's state.
pub struct LiveLoop {
    config: LiveConfig,
    model: ModelConfig,
    generator: HostGenerator,
    episode: Option<Episode>,
    phase: Phase,
    /// The last command (the robot starts at rest).
    commanded: PepperAngles,
    last_t: Option<f64>,
    last_frame_at: Option<Instant>,
    /// The last frame with the user in it: frames without one (a camera that sees nobody) hold
    /// and then rest the robot as silence does.
    last_user_at: Option<Instant>,
    /// The lowest foot seen (scene frame), to stand the user on the floor as the workbench does.
    lowest_foot: f32,
    next_rest_step: Option<Instant>,
    pub counters: Counters,
}

impl LiveLoop {
    pub fn new(model: ModelConfig, generator: HostGenerator, config: LiveConfig) -> LiveLoop {
        LiveLoop {
            config,
            model,
            generator,
            episode: None,
            phase: Phase::Waiting,
            commanded: PepperAngles::REST,
            last_t: None,
            last_frame_at: None,
            last_user_at: None,
            lowest_foot: f32::INFINITY,
            next_rest_step: None,
            counters: Counters::default(),
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The last command.
    pub fn commanded(&self) -> PepperAngles {
        self.commanded
    }

    pub fn config(&self) -> &LiveConfig {
        &self.config
    }

    /// A new sender connected: its clock starts the steps again (the episode goes on).
    pub fn sender_connected(&mut self) {
        self.last_t = None;
        if let Some(e) = &mut self.episode {
            e.anchor_t = f64::NAN;
        }
    }

    /// One line or datagram that arrived at `now`.
    pub fn on_line(&mut self, bytes: &[u8], now: Instant) -> Outcome {
        self.counters.lines += 1;
        match super::wire::parse_line(bytes) {
            Ok(frame) => self.on_frame(frame, now),
            Err(e) => self.bad(e),
        }
    }

    /// A line refused before parsing (e.g. too long to read whole).
    pub fn on_bad(&mut self, e: BadLine) -> Outcome {
        self.counters.lines += 1;
        self.bad(e)
    }

    fn bad(&mut self, e: BadLine) -> Outcome {
        *self.counters.bad.entry(e.kind()).or_default() += 1;
        Outcome { notices: vec![Notice::BadLine(e)], ..Outcome::default() }
    }

    /// One parsed frame.
    pub fn on_frame(&mut self, frame: LiveFrame, now: Instant) -> Outcome {
        let mut out = Outcome::default();
        let t = frame.t;
        if let Some(last) = self.last_t {
            if t < last - CLOCK_RESET_S {
                self.counters.clock_resets += 1;
                out.notices.push(Notice::ClockReset { t, last });
                if let Some(e) = &mut self.episode {
                    e.anchor_t = f64::NAN;
                }
            } else if t <= last {
                self.counters.out_of_order += 1;
                out.notices.push(Notice::OutOfOrder { t, last });
                return out;
            }
        }
        self.last_t = Some(t);
        self.counters.frames += 1;
        self.last_frame_at = Some(now);
        let bodies = frame.frame.bodies.iter().filter(|b| b.is_some()).count();
        let user_body = frame.frame.body(self.config.user_slot);
        if bodies > usize::from(user_body.is_some()) {
            self.counters.extra_bodies += 1;
        }
        let upper = user_body.and_then(UpperBody::from_body);
        if upper.is_none() {
            self.counters.no_user += 1;
            if self.phase == Phase::Holding {
                // Frames without the user keep the robot holding, as no frames do.
                out.accepted = Some(frame);
                return out;
            }
        } else {
            if let Some(at) = self.last_user_at
                && matches!(self.phase, Phase::Holding)
            {
                out.notices.push(Notice::Resumed { after_s: now.duration_since(at).as_secs_f64() });
                self.phase = if self.episode.is_some() { Phase::Running } else { Phase::Waiting };
            }
            self.last_user_at = Some(now);
        }
        // The user's hand in the robot's frame is only needed by reach.
        let skeleton = user_body.filter(|_| self.config.reach).map(scene_skeleton);
        if let Some(s) = &skeleton {
            use crate::data::format::KinectJoint;
            for j in [KinectJoint::FootLeft, KinectJoint::FootRight] {
                if let Some(p) = s[j.index()] {
                    self.lowest_foot = self.lowest_foot.min(p.y);
                }
            }
        }
        let hand = skeleton.as_ref().and_then(|s| self.hand(s));
        let user = upper.as_ref().map(|ub| self.encode_user(ub));
        if self.episode.is_none() || self.phase == Phase::Resting {
            let Some(user) = user.clone() else {
                out.accepted = Some(frame);
                return out;
            };
            self.start_episode(t, user, hand, &mut out);
        }
        let e = self.episode.as_mut().expect("an episode runs");
        if e.anchor_t.is_nan() {
            // A new sender clock: this frame is the next step.
            e.anchor_t = t;
            e.anchor_step = e.next;
        }
        let due = |k: usize, e: &Episode| e.anchor_t + (k - e.anchor_step) as f64 * STEP_S - TOLERANCE_S;
        // Steps now due (counted up to one past the catch-up limit: a clock far ahead is a jump).
        let mut ready = 0;
        while ready <= MAX_CATCH_UP && due(e.next + ready, e) <= t {
            ready += 1;
        }
        if ready > MAX_CATCH_UP {
            self.counters.reanchors += 1;
            out.notices.push(Notice::Reanchored { t, missed: ready - 1 });
            e.anchor_t = t;
            e.anchor_step = e.next;
            ready = 1;
        }
        for k in 0..ready {
            let last = k + 1 == ready;
            let tracked = last && user.is_some();
            let e = self.episode.as_mut().expect("an episode runs");
            if tracked {
                e.user = user.clone().expect("tracked");
                e.hand = hand;
            } else {
                self.counters.held_steps += 1;
            }
            let step_t = if last { t } else { e.anchor_t + (e.next - e.anchor_step) as f64 * STEP_S };
            let step = self.step(step_t, tracked);
            out.steps.push(step);
        }
        out.accepted = Some(frame);
        out
    }

    /// Time passes without input: holding, then back to rest at 10 Hz. Call it often (at least
    /// every step); returns the rest steps' commands.
    pub fn on_idle(&mut self, now: Instant) -> (Vec<PepperAngles>, Vec<Notice>) {
        let mut notices = Vec::new();
        let Some(at) = self.last_user_at else { return (Vec::new(), notices) };
        let quiet = now.duration_since(at).as_secs_f64();
        if self.phase == Phase::Running && quiet >= self.config.hold_s {
            self.phase = Phase::Holding;
            // Frames still coming, but none with the user: the user went (or the camera lost them).
            let frames_coming = self.last_frame_at.is_some_and(|f| now.duration_since(f).as_secs_f64() < self.config.hold_s);
            if frames_coming {
                self.counters.user_gone += 1;
                notices.push(Notice::UserGone);
            } else {
                self.counters.silences += 1;
                notices.push(Notice::Silent);
            }
        }
        if self.phase == Phase::Holding && quiet >= self.config.rest_after_s {
            self.phase = Phase::Resting;
            self.counters.rests += 1;
            self.next_rest_step = Some(now);
            notices.push(Notice::Resting);
        }
        let mut commands = Vec::new();
        if self.phase == Phase::Resting {
            while let Some(due) = self.next_rest_step
                && due <= now
            {
                self.commanded = self.limited(&self.commanded, &PepperAngles::REST);
                commands.push(self.commanded);
                self.next_rest_step = Some(due + Duration::from_secs_f64(STEP_S));
                if self.commanded == PepperAngles::REST {
                    self.next_rest_step = None;
                    self.episode = None;
                    self.phase = Phase::Waiting;
                    notices.push(Notice::AtRest);
                }
            }
        }
        (commands, notices)
    }

    /// Back to rest now (the session ends): the commands, 10 Hz apart.
    pub fn to_rest(&mut self) -> Vec<PepperAngles> {
        let mut out = Vec::new();
        while self.commanded != PepperAngles::REST && out.len() < 100 {
            self.commanded = self.limited(&self.commanded, &PepperAngles::REST);
            out.push(self.commanded);
        }
        self.episode = None;
        self.phase = Phase::Waiting;
        out
    }

    fn start_episode(&mut self, t: f64, user: Vec<f32>, hand: Option<UserHand>, out: &mut Outcome) {
        let start = self.commanded.clamped();
        let seed = match self.model.variant.robot_encoding() {
            RobotEncoding::Angles => start.scaled().to_vec(),
            RobotEncoding::Vectors => robot_vectors(&start.forward_kinematics(), &BodyFrame::IDENTITY).to_vec(),
        };
        let mut reach = Reach::new();
        // The reach filter's first command is where the robot is.
        reach.step(&start, None);
        // One latent for the whole episode (none for a deterministic generator).
        let latent = crate::model::latent::for_episode(self.model.noise_dim, self.config.seed, self.counters.episodes, 0);
        let stepper = Stepper::new(&self.model, &seed, latent);
        self.episode = Some(Episode { stepper, reach, anchor_t: t, anchor_step: 0, next: 0, user, hand });
        self.counters.episodes += 1;
        self.phase = Phase::Running;
        self.next_rest_step = None;
        out.notices.push(Notice::EpisodeStarted { episode: self.episode_index(), t });
    }

    fn step(&mut self, t: f64, user_tracked: bool) -> Step {
        let e = self.episode.as_mut().expect("an episode runs");
        let generated = e.stepper.step(&self.generator, &e.user).clamped();
        let (wanted, reach_weight, base) = if self.config.reach {
            let r = e.reach.step(&generated, e.hand.as_ref());
            (r.angles, r.weight, r.base)
        } else {
            (generated, 0.0, DVec3::ZERO)
        };
        let index = e.next;
        e.next += 1;
        self.commanded = self.limited(&self.commanded, &wanted);
        self.counters.steps += 1;
        Step { episode: self.episode_index(), index, t, user_tracked, generated, commanded: self.commanded, reach_weight, base }
    }

    /// `wanted` (clamped), moved from `last` by at most the speed fraction of each joint's limit.
    fn limited(&self, last: &PepperAngles, wanted: &PepperAngles) -> PepperAngles {
        crate::generate::reach::rate_limited_by(last, &wanted.clamped(), self.config.speed_fraction).clamped()
    }

    /// The running episode's number (0-based).
    fn episode_index(&self) -> usize {
        self.counters.episodes.saturating_sub(1) as usize
    }

    fn encode_user(&self, ub: &UpperBody) -> Vec<f32> {
        match self.model.variant.user_encoding() {
            crate::data::windows::UserEncoding::Vectors => crate::data::extraction::user_pose(ub).to_vec(),
            crate::data::windows::UserEncoding::Coords => crate::data::extraction::user_coords(ub).to_vec(),
        }
    }

    /// The user's hand in the robot's frame, the user stood on the floor by the lowest foot seen.
    fn hand(&self, s: &UserSkeleton) -> Option<UserHand> {
        let lift = if self.lowest_foot.is_finite() { FLOOR_Y - self.lowest_foot } else { 0.0 };
        let lifted: UserSkeleton = s.map(|p| p.map(|p| p + glam::Vec3::Y * lift));
        UserHand::from_skeleton(&lifted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;
    use crate::data::extraction::Features;
    use crate::data::format::JointFile;
    use crate::data::synthetic::SynthConfig;
    use crate::model::Variant;
    use crate::model::network::Generator;
    use crate::robot::PepperJoint;

    fn model() -> (ModelConfig, Generator) {
        let c = ModelConfig::paper(Variant::Full);
        (c, Generator::new(&c, &burn::tensor::Device::flex()))
    }

    fn recording() -> JointFile {
        let data = Dataset::synthetic(&SynthConfig::new(5, 1, vec![crate::data::scenario::ScenarioId(5)])).unwrap();
        data.raw_sample(0).unwrap().unwrap().c001
    }

    fn feed(l: &mut LiveLoop, file: &JointFile, t0: f64, now: Instant) -> Vec<Step> {
        let mut steps = Vec::new();
        for (i, f) in file.frames.iter().enumerate() {
            let line = super::super::wire::write_line(t0 + i as f64 / 30.0, f);
            steps.extend(l.on_line(line.as_bytes(), now).steps);
        }
        steps
    }

    #[test]
    fn a_recording_fed_at_30_hz_gives_what_generate_gives() {
        let (c, g) = model();
        let file = recording();
        let features = Features::user_only(
            &file,
            "test",
            crate::data::USER_SLOT,
            crate::data::SampleId { performer: 0, scenario: crate::data::scenario::ScenarioId(0), setup: 0 },
            PepperAngles::REST,
        )
        .unwrap();
        assert!(features.user_tracked[0], "the test wants a recording whose first frame is tracked");
        let batch =
            &crate::generate::generate(&g, &c, &[&features], crate::generate::Draw::default(), &burn::tensor::Device::flex(), |_, _| {})[0];
        let mut l = LiveLoop::new(c, HostGenerator::new(&g), LiveConfig::default());
        let steps = feed(&mut l, &file, 1000.0, Instant::now());
        assert_eq!(steps.len(), features.len(), "one step per 10 Hz frame");
        for (k, s) in steps.iter().take(features.len() - 1).enumerate() {
            assert_eq!(s.index, k);
            for (a, b) in s.generated.0.iter().zip(&batch.angles[k + 1].0) {
                assert!((a - b).abs() < 1e-4, "step {k}: {a} vs {b}");
            }
            assert!(s.commanded.in_limits());
        }
        // Commands stay within the velocity limits, from rest.
        let mut last = PepperAngles::REST;
        for s in &steps {
            for j in PepperJoint::ALL {
                let d = (s.commanded.get(j) - last.get(j)).abs();
                assert!(d <= j.max_velocity() * 0.8 * STEP_S + 1e-9, "{j:?} moved {d}");
            }
            last = s.commanded;
        }
        assert_eq!(l.counters.frames as usize, file.frames.len());
        assert_eq!(l.counters.bad_total(), 0);
    }

    #[test]
    fn faults_are_counted_and_never_stop_the_steps() {
        let (c, g) = model();
        let file = recording();
        let mut l = LiveLoop::new(c, HostGenerator::new(&g), LiveConfig::default());
        let now = Instant::now();
        let line = |i: usize| super::super::wire::write_line(i as f64 / 30.0, &file.frames[i]);
        let mut steps = 0;
        for i in 0..60 {
            steps += l.on_line(line(i).as_bytes(), now).steps.len();
            // Garbage, a repeat and an old frame between every two frames.
            assert!(l.on_line(b"{\"t\": 1, \"bodies\": [nul", now).steps.is_empty());
            assert!(l.on_line(line(i).as_bytes(), now).steps.is_empty());
            if i > 5 {
                assert!(l.on_line(line(i - 3).as_bytes(), now).steps.is_empty());
            }
        }
        assert_eq!(steps, 20);
        assert_eq!(l.counters.bad["json"], 60);
        assert_eq!(l.counters.out_of_order, 60 + 54);
        // The sender's clock jumps 10 s ahead: one step, re-anchored.
        let jumped = super::super::wire::write_line(12.0, &file.frames[60]);
        assert_eq!(l.on_line(jumped.as_bytes(), now).steps.len(), 1);
        assert_eq!(l.counters.reanchors, 1);
        // It restarts at 0: a clock reset, and the steps go on from the new clock.
        let restarted = super::super::wire::write_line(0.0, &file.frames[61]);
        assert_eq!(l.on_line(restarted.as_bytes(), now).steps.len(), 1);
        assert_eq!(l.counters.clock_resets, 1);
        // A second person beside the user: counted; the user is still slot 1.
        let with_user = (62..file.frames.len()).find(|&i| file.frames[i].body(1).is_some()).expect("a frame with the user");
        let mut two = file.frames[with_user].clone();
        two.bodies[0] = two.bodies[1].clone();
        let before = l.counters.no_user;
        l.on_line(super::super::wire::write_line(0.2, &two).as_bytes(), now);
        assert_eq!((l.counters.extra_bodies, l.counters.no_user), (1, before));
        // Only another person (slot 1 empty): no user, the robot holds the last one's step.
        let mut other = file.frames[with_user].clone();
        other.bodies.swap(0, 1);
        let out = l.on_line(super::super::wire::write_line(0.3, &other).as_bytes(), now);
        assert_eq!(l.counters.no_user, before + 1);
        assert!(out.steps.iter().all(|s| !s.user_tracked), "a step without its user holds the last one");
    }

    #[test]
    fn silence_holds_then_rests_and_a_new_user_starts_a_new_episode() {
        let (c, g) = model();
        let file = recording();
        let config = LiveConfig::default();
        let mut l = LiveLoop::new(c, HostGenerator::new(&g), config);
        let t0 = Instant::now();
        let steps = feed(&mut l, &file, 0.0, t0);
        assert!(!steps.is_empty());
        assert_eq!(l.phase(), Phase::Running);
        let after = |s: f64| t0 + Duration::from_secs_f64(s);
        let (cmds, notes) = l.on_idle(after(config.hold_s + 0.01));
        assert!(cmds.is_empty());
        assert_eq!(notes, [Notice::Silent]);
        assert_eq!(l.phase(), Phase::Holding);
        let mut rest = Vec::new();
        for k in 0..200 {
            rest.extend(l.on_idle(after(config.rest_after_s + k as f64 * STEP_S)).0);
        }
        assert_eq!(l.phase(), Phase::Waiting);
        assert_eq!(rest.last(), Some(&PepperAngles::REST));
        assert_eq!(l.counters.rests, 1);
        let again = feed(&mut l, &file, 100.0, after(30.0));
        assert_eq!(again[0].episode, 1);
        assert_eq!(again[0].index, 0);
        assert_eq!(l.counters.episodes, 2);
    }

    #[test]
    fn frames_without_the_user_hold_then_rest_the_robot_as_silence_does() {
        let (c, g) = model();
        let file = recording();
        let config = LiveConfig::default();
        let mut l = LiveLoop::new(c, HostGenerator::new(&g), config);
        let t0 = Instant::now();
        assert!(!feed(&mut l, &file, 0.0, t0).is_empty());
        let end = file.frames.len() as f64 / 30.0;
        // A camera that sees nobody: frames keep coming, empty.
        let nobody = |l: &mut LiveLoop, k: usize, at: Instant| {
            let line = super::super::wire::write_line(end + k as f64 / 30.0, &crate::data::format::Frame::default());
            l.on_line(line.as_bytes(), at)
        };
        let after = |s: f64| t0 + Duration::from_secs_f64(s);
        let (mut notes, mut rest) = (Vec::new(), Vec::new());
        let mut held = 0;
        for k in 0..150 {
            let at = after(k as f64 / 30.0);
            let out = nobody(&mut l, k, at);
            if l.phase() == Phase::Holding {
                held += out.steps.len();
            }
            let (cmds, n) = l.on_idle(at);
            rest.extend(cmds);
            notes.extend(n);
        }
        assert!(notes.contains(&Notice::UserGone) && !notes.contains(&Notice::Silent), "{notes:?}");
        assert_eq!(held, 0, "no steps while holding");
        assert_eq!((l.counters.user_gone, l.counters.silences), (1, 0));
        assert!(notes.contains(&Notice::Resting), "{notes:?}");
        for k in 0..200 {
            rest.extend(l.on_idle(after(5.0 + k as f64 * STEP_S)).0);
        }
        assert_eq!(rest.last(), Some(&PepperAngles::REST));
        assert_eq!(l.phase(), Phase::Waiting);
        // The user steps in again: a new episode.
        let again = feed(&mut l, &file, 100.0, after(30.0));
        assert_eq!(again[0].episode, 1);
    }
}
