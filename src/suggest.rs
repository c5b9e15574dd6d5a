//! Suggested failures: where a generated behaviour fails by a measured rule, as time ranges a
//! researcher accepts (an annotation like any other) or rejects (kept, so it is not proposed
//! again for the same checkpoint). Each rule is a [`FailureKind`]; the note says what was
//! measured against what (docs/workflows.md, "Suggested failures").

use std::collections::BTreeMap;

use glam::DVec3;

use crate::data::scenario::ScenarioId;
use crate::generate::Behaviour;
use crate::metrics::Scores;
use crate::robot::PepperJoint;

/// The tag a suggestion carries until it is accepted or rejected: `suggested:<kind>`.
pub const SUGGESTED: &str = "suggested:";
/// The tag of a rejected suggestion: `rejected:<kind>`.
pub const REJECTED: &str = "rejected:";

/// A joint this close to a limit (radians) is at it.
pub const AT_LIMIT_RAD: f64 = 0.005;
/// Frames at a limit, in a row, before it is a failure (0.3 s: a pose pinned at the limit, not
/// a joint passing by it).
pub const AT_LIMIT_FRAMES: usize = 3;
/// A jerk this many times the recorded behaviours' 99th percentile is a spike.
pub const JERK_SPIKE_FACTOR: f64 = 2.0;
/// With reach (the robot's hand retargeted to the user's), the hands further apart than this at
/// the generated key pose of a handshake (metres): they do not meet.
pub const HANDS_APART_M: f64 = 0.25;
/// Without reach, the robot's hand further from the user's than the recorded responder's was
/// (scaled to Pepper, it never meets a grown-up's: 0.5–0.9 m on the benchmark) by more than this.
pub const HANDS_FURTHER_M: f64 = 0.15;
/// Fewer samples of a scenario than this, and its key-pose threshold is not estimated.
pub const MIN_FOR_PERCENTILE: usize = 5;
/// The share of a scenario's samples whose key pose error marks the failing ones.
pub const KEY_POSE_PERCENTILE: f64 = 0.9;

const DT: f64 = 0.1;

/// The measured rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FailureKind {
    /// The classifier recognises another behaviour than the scenario's.
    Misrecognised,
    /// A bow is due and the classifier sees a stare (the earlier bundled model's failure).
    StareForBow,
    /// S2 (the key pose's error: head and wrists apart at the two key poses) above the
    /// scenario's 90th percentile.
    KeyPoseOff,
    /// A joint held at its position limit.
    JointLimit,
    /// A joint faster than its velocity limit between two frames.
    VelocityLimit,
    /// The wrists' or the head's jerk far above anything recorded.
    JerkSpike,
    /// A handshake whose hands do not meet.
    HandsApart,
}

impl FailureKind {
    pub const ALL: [FailureKind; 7] = [
        FailureKind::Misrecognised,
        FailureKind::StareForBow,
        FailureKind::KeyPoseOff,
        FailureKind::JointLimit,
        FailureKind::VelocityLimit,
        FailureKind::JerkSpike,
        FailureKind::HandsApart,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FailureKind::Misrecognised => "misrecognised",
            FailureKind::StareForBow => "stare-for-bow",
            FailureKind::KeyPoseOff => "key-pose-off",
            FailureKind::JointLimit => "joint-limit",
            FailureKind::VelocityLimit => "velocity-limit",
            FailureKind::JerkSpike => "jerk-spike",
            FailureKind::HandsApart => "hands-apart",
        }
    }

    pub fn from_name(name: &str) -> Option<FailureKind> {
        FailureKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// `suggested:<kind>`.
    pub fn tag(self) -> String {
        format!("{SUGGESTED}{}", self.name())
    }
}

/// One sample's behaviours and what was measured on them.
pub struct Case<'a> {
    pub sample: &'a str,
    pub scenario: ScenarioId,
    pub ground_truth: &'a Behaviour,
    pub generated: &'a Behaviour,
    pub scores: &'a Scores,
    /// The class the classifier recognises in the generated behaviour, and its probability.
    pub recognised: Option<(&'a str, f64)>,
    /// The user's right hand in the robot's frame, per 10 Hz frame (empty: not known).
    pub user_hand: &'a [Option<DVec3>],
    /// The generated behaviour was retargeted to the user's hand (reach).
    pub reached: bool,
}

/// A proposed annotation.
#[derive(Clone, Debug, PartialEq)]
pub struct Suggestion {
    pub sample: String,
    pub kind: FailureKind,
    /// First and last frame (10 Hz), inclusive.
    pub start_frame: usize,
    pub end_frame: usize,
    /// What was measured, against what.
    pub note: String,
}

/// What the rules compare with, estimated from all the cases at once.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thresholds {
    /// Per scenario: S2 (the key pose's error) at its 90th percentile.
    pub key_pose: BTreeMap<ScenarioId, f64>,
    /// Per-frame jerk (m/s³) of the recorded behaviours at their 99th percentile.
    pub recorded_jerk_p99: Option<f64>,
}

fn percentile(mut v: Vec<f64>, p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[((v.len() - 1) as f64 * p).round() as usize])
}

/// Per frame (from the fourth): the largest of the head's and the wrists' jerk (m/s³).
pub fn frame_jerk(b: &Behaviour) -> Vec<f64> {
    use crate::robot::kinematics::PaperJoint as J;
    let p = &b.positions;
    (3..p.len())
        .map(|i| {
            [J::Head, J::LWrist, J::RWrist]
                .iter()
                .map(|&j| (p[i].get(j) - 3.0 * p[i - 1].get(j) + 3.0 * p[i - 2].get(j) - p[i - 3].get(j)).length() / DT.powi(3))
                .fold(0.0, f64::max)
        })
        .collect()
}

impl Thresholds {
    pub fn estimate(cases: &[Case<'_>]) -> Thresholds {
        let mut by_scenario: BTreeMap<ScenarioId, Vec<f64>> = BTreeMap::new();
        for c in cases {
            by_scenario.entry(c.scenario).or_default().push(c.scores.s2);
        }
        let key_pose = by_scenario
            .into_iter()
            .filter(|(_, v)| v.len() >= MIN_FOR_PERCENTILE)
            .filter_map(|(s, v)| Some((s, percentile(v, KEY_POSE_PERCENTILE)?)))
            .collect();
        let recorded_jerk_p99 = percentile(cases.iter().flat_map(|c| frame_jerk(c.ground_truth)).collect(), 0.99);
        Thresholds { key_pose, recorded_jerk_p99 }
    }
}

/// Runs of `true` at least `min` long, as inclusive ranges.
fn runs(flags: &[bool], min: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &f) in flags.iter().chain(std::iter::once(&false)).enumerate() {
        match (f, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s >= min {
                    out.push((s, i - 1));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

fn seconds(frame: usize) -> f64 {
    frame as f64 * DT
}

/// Every rule on one case.
pub fn suggest(case: &Case<'_>, th: &Thresholds) -> Vec<Suggestion> {
    let mut out = Vec::new();
    let g = case.generated;
    let last = g.angles.len().saturating_sub(1);
    let mut push = |kind: FailureKind, (start, end): (usize, usize), note: String| {
        out.push(Suggestion { sample: case.sample.to_string(), kind, start_frame: start, end_frame: end.min(last), note });
    };
    let due = crate::recognition::class_of(case.scenario);
    if let Some((class, confidence)) = case.recognised
        && class != due
        && !g.angles.is_empty()
    {
        let kind = if due == "bow" && class == "stare" { FailureKind::StareForBow } else { FailureKind::Misrecognised };
        push(kind, (0, last), format!("recognised as {class} ({:.0} %), a {due} is due", confidence * 100.0));
    }
    if let Some(&limit) = th.key_pose.get(&case.scenario)
        && case.scores.s2 > limit
    {
        let k = case.scores.key_gt;
        push(
            FailureKind::KeyPoseOff,
            (k.saturating_sub(3), k + 3),
            format!(
                "key pose off by S2 = {:.3} m (head and wrists; the scenario's 90th percentile: {limit:.3}); generated key pose at {:.1} s, recorded at {:.1} s",
                case.scores.s2,
                seconds(case.scores.key_gen),
                seconds(k)
            ),
        );
    }
    for j in PepperJoint::ALL {
        let (lo, hi) = j.limits();
        let at: Vec<bool> = g.angles.iter().map(|a| a.get(j) <= lo + AT_LIMIT_RAD || a.get(j) >= hi - AT_LIMIT_RAD).collect();
        for (s, e) in runs(&at, AT_LIMIT_FRAMES) {
            let v = g.angles[s].get(j);
            let which = if v <= lo + AT_LIMIT_RAD { lo } else { hi };
            push(
                FailureKind::JointLimit,
                (s, e),
                format!("{j} held at its limit {which:.3} rad for {:.1} s ({:.1}-{:.1} s)", seconds(e - s + 1), seconds(s), seconds(e)),
            );
        }
        let fast: Vec<bool> =
            std::iter::once(false).chain(g.angles.windows(2).map(|w| (w[1].get(j) - w[0].get(j)).abs() / DT > j.max_velocity())).collect();
        for (s, e) in runs(&fast, 1) {
            let peak = (s..=e).map(|i| (g.angles[i].get(j) - g.angles[i - 1].get(j)).abs() / DT).fold(0.0, f64::max);
            push(
                FailureKind::VelocityLimit,
                (s - 1, e),
                format!("{j} at {peak:.2} rad/s (its limit {:.2}) at {:.1} s", j.max_velocity(), seconds(s)),
            );
        }
    }
    if let Some(p99) = th.recorded_jerk_p99 {
        let jerk = frame_jerk(g);
        let spikes: Vec<bool> = jerk.iter().map(|&x| x > JERK_SPIKE_FACTOR * p99).collect();
        for (s, e) in runs(&spikes, 1) {
            let peak = jerk[s..=e].iter().copied().fold(0.0, f64::max);
            // Frame i of `jerk` is frame i + 3 of the behaviour (it spans i..i+3).
            push(
                FailureKind::JerkSpike,
                (s, e + 3),
                format!("jerk {peak:.0} m/s³ at {:.1} s (the recordings' 99th percentile: {p99:.0})", seconds(s + 3)),
            );
        }
    }
    if case.scenario == ScenarioId(5)
        && let Some(a) = g.angles.get(case.scores.key_gen)
        && let Some(Some(hand)) = case.user_hand.get(case.scores.key_gen)
    {
        let gap = crate::robot::arm::right_hand(a).distance(*hand);
        let k = case.scores.key_gen;
        let recorded = case.ground_truth.angles.get(case.scores.key_gt).zip(case.user_hand.get(case.scores.key_gt).copied().flatten());
        let (limit, against) = match (case.reached, recorded) {
            (true, _) => (HANDS_APART_M, format!("with reach they meet within {HANDS_APART_M} m")),
            (false, Some((a, h))) => {
                let was = crate::robot::arm::right_hand(a).distance(h);
                (was + HANDS_FURTHER_M, format!("the recorded responder's were {was:.2} m apart"))
            }
            (false, None) => (f64::INFINITY, String::new()),
        };
        if gap > limit {
            push(
                FailureKind::HandsApart,
                (k.saturating_sub(3), k + 3),
                format!("the hands {gap:.2} m apart at the generated key pose ({:.1} s; {against})", seconds(k)),
            );
        }
    }
    out
}

/// Every rule on every case, against `given` thresholds or, without them, those estimated
/// from all the cases (a comparison judges a second checkpoint by the first's).
pub fn suggest_all(cases: &[Case<'_>], given: Option<&Thresholds>) -> (Thresholds, Vec<Suggestion>) {
    let th = given.cloned().unwrap_or_else(|| Thresholds::estimate(cases));
    let all = cases.iter().flat_map(|c| suggest(c, &th)).collect();
    (th, all)
}

/// The suggestions for an evaluation of `dataset` (its first draws; recognition, when the
/// evaluation has it, for the recognition rules; the users' hands from the samples' C001 for the
/// handshake's). Samples whose user cannot be read are judged without the hands' rule.
pub fn from_evaluation(
    ev: &crate::eval::Evaluation,
    dataset: &crate::data::Dataset,
    reached: bool,
    given: Option<&Thresholds>,
) -> (Thresholds, Vec<Suggestion>) {
    let names: Vec<String> = ev.results.iter().map(|r| dataset.samples[r.index].id.to_string()).collect();
    let hands: Vec<Vec<Option<DVec3>>> = ev
        .results
        .iter()
        .map(|r| {
            if dataset.samples[r.index].id.scenario != ScenarioId(5) {
                return Vec::new();
            }
            crate::data::placement::user_frames(dataset, r.index, r.generated.angles.len())
                .map(|u| crate::generate::reach::user_hands(&u).into_iter().map(|h| h.map(|h| h.position)).collect())
                .unwrap_or_default()
        })
        .collect();
    let cases: Vec<Case<'_>> = ev
        .results
        .iter()
        .zip(&names)
        .zip(&hands)
        .enumerate()
        .map(|(k, ((r, name), hands))| {
            let row = ev.row(k, name);
            Case {
                sample: name,
                scenario: dataset.samples[r.index].id.scenario,
                ground_truth: &r.ground_truth,
                generated: &r.generated,
                scores: &r.scores,
                recognised: row.and_then(|s| Some((s.recognised.as_deref()?, s.recognised_confidence.unwrap_or(0.0)))),
                user_hand: hands,
                reached,
            }
        })
        .collect();
    suggest_all(&cases, given)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PepperAngles;

    /// A smooth behaviour: the right arm raised slowly and lowered, 50 frames.
    fn smooth() -> Vec<PepperAngles> {
        (0..50)
            .map(|i| {
                let mut a = PepperAngles::REST;
                let s = (i as f64 / 49.0 * std::f64::consts::PI).sin();
                a.set(PepperJoint::RShoulderPitch, 1.58 - 1.0 * s);
                a.set(PepperJoint::RElbowRoll, 0.1 + 0.6 * s);
                a
            })
            .collect()
    }

    fn scores(s2: f64, key: usize) -> Scores {
        let mut s = Scores { errors: Default::default(), key_gt: key, key_gen: key, jerk_gen: None, jerk_gt: None };
        s.errors.s2 = s2;
        s
    }

    /// The kinds suggested for one generated behaviour beside the smooth recorded one.
    fn kinds(generated: Vec<PepperAngles>, scenario: u16, recognised: &str, s2: f64, hand: Option<DVec3>) -> Vec<FailureKind> {
        kinds_with(generated, scenario, recognised, s2, hand, false)
    }

    fn kinds_with(
        generated: Vec<PepperAngles>,
        scenario: u16,
        recognised: &str,
        s2: f64,
        hand: Option<DVec3>,
        reached: bool,
    ) -> Vec<FailureKind> {
        // The recording: the same motion with a real sensor's few milliradians of noise.
        let mut rng = crate::rng::Rng::new(5);
        let truth = Behaviour::from_raw_angles(smooth().into_iter().map(|mut a| {
            for j in PepperJoint::ALL {
                a.set(j, a.get(j) + 0.004 * rng.normal());
            }
            a
        }));
        let generated = Behaviour::from_raw_angles(generated);
        let s = scores(s2, 25);
        let hands: Vec<Option<DVec3>> = vec![hand; 50];
        let case = Case {
            sample: "P001A001S001",
            scenario: ScenarioId(scenario),
            ground_truth: &truth,
            generated: &generated,
            scores: &s,
            recognised: Some((recognised, 0.9)),
            user_hand: &hands,
            reached,
        };
        // Others of the scenario set its key-pose threshold: S2 0.01..0.10.
        let others: Vec<Scores> = (1..=10).map(|k| scores(k as f64 / 100.0, 25)).collect();
        let mut cases: Vec<Case<'_>> = others
            .iter()
            .map(|s| Case { sample: "other", scores: s, generated: &truth, recognised: None, user_hand: &[], ..case })
            .collect();
        cases.push(Case { ..case });
        let th = Thresholds::estimate(&cases);
        let mut k: Vec<FailureKind> = suggest(&case, &th).into_iter().map(|s| s.kind).collect();
        k.sort();
        k.dedup();
        k
    }

    #[test]
    fn a_behaviour_without_failures_gets_no_suggestion() {
        assert_eq!(kinds(smooth(), 1, "bow", 0.02, None), []);
    }

    #[test]
    fn misrecognised_and_a_stare_for_a_bow() {
        assert_eq!(kinds(smooth(), 5, "bow", 0.02, None), [FailureKind::Misrecognised]);
        assert_eq!(kinds(smooth(), 1, "stare", 0.02, None), [FailureKind::StareForBow]);
        assert_eq!(kinds(smooth(), 5, "handshake", 0.02, None), []);
    }

    #[test]
    fn a_key_pose_beyond_the_scenarios_90th_percentile() {
        assert_eq!(kinds(smooth(), 1, "bow", 0.5, None), [FailureKind::KeyPoseOff]);
        assert_eq!(kinds(smooth(), 1, "bow", 0.05, None), []);
    }

    #[test]
    fn a_joint_held_at_its_limit_and_one_passing_it() {
        let (lo, _) = PepperJoint::LShoulderRoll.limits();
        // Eased to the limit, held `hold` frames, eased back (no jerk to speak of).
        let eased = |hold: usize| -> Vec<PepperAngles> {
            let mut b = smooth();
            for (i, a) in b.iter_mut().enumerate() {
                let w = if i < 5 {
                    0.0
                } else if i < 10 {
                    (1.0 - ((i - 4) as f64 / 5.0 * std::f64::consts::PI).cos()) / 2.0
                } else if i < 10 + hold {
                    1.0
                } else if i < 15 + hold {
                    (1.0 + ((i + 1 - 10 - hold) as f64 / 5.0 * std::f64::consts::PI).cos()) / 2.0
                } else {
                    0.0
                };
                a.set(PepperJoint::LShoulderRoll, 0.11 + (lo - 0.11) * w);
            }
            b
        };
        assert_eq!(kinds(eased(3), 1, "bow", 0.02, None), [FailureKind::JointLimit]);
        // A frame at the limit is a joint passing by it (approached and left at its speed).
        assert_eq!(kinds(eased(0), 1, "bow", 0.02, None), []);
    }

    #[test]
    fn a_step_faster_than_the_velocity_limit() {
        let mut fast = smooth();
        // HipPitch 0 → −0.4 in one step: 4 rad/s, its limit 2.93; back over four.
        for (i, v) in [(20, -0.4), (21, -0.3), (22, -0.2), (23, -0.1)] {
            fast[i].set(PepperJoint::HipPitch, v);
        }
        let k = kinds(fast.clone(), 1, "bow", 0.02, None);
        assert!(k.contains(&FailureKind::VelocityLimit), "{k:?}");
        // The same motion at 2.5 rad/s: none.
        for (i, v) in [(20, -0.25), (21, -0.2), (22, -0.15), (23, -0.1)] {
            fast[i].set(PepperJoint::HipPitch, v);
        }
        assert!(!kinds(fast, 1, "bow", 0.02, None).contains(&FailureKind::VelocityLimit));
    }

    #[test]
    fn a_jerk_spike() {
        let mut jerky = smooth();
        // A 0.25-rad flick of the right shoulder for one frame, within the velocity limit.
        let v = jerky[30].get(PepperJoint::RShoulderPitch);
        jerky[30].set(PepperJoint::RShoulderPitch, v - 0.25);
        assert_eq!(kinds(jerky, 1, "bow", 0.02, None), [FailureKind::JerkSpike]);
    }

    #[test]
    fn a_handshake_whose_hands_do_not_meet() {
        let at_key = crate::robot::arm::right_hand(&smooth()[25]);
        let near = Some(at_key + DVec3::new(0.0, 0.05, 0.05));
        let far = Some(at_key + DVec3::new(0.0, 0.3, 0.0));
        // With reach: the hands meet within 0.25 m, or not.
        assert_eq!(kinds_with(smooth(), 5, "handshake", 0.02, near, true), []);
        assert_eq!(kinds_with(smooth(), 5, "handshake", 0.02, far, true), [FailureKind::HandsApart]);
        // Without: against the recorded responder's hand (raised to the user's), the robot's
        // left at rest is far further; the recorded motion itself is not.
        assert_eq!(kinds(smooth(), 5, "handshake", 0.02, near), []);
        let mut low = smooth();
        for a in &mut low[20..31] {
            a.set(PepperJoint::RShoulderPitch, 1.58);
            a.set(PepperJoint::RElbowRoll, 0.1);
        }
        let k = kinds(low, 5, "handshake", 0.02, near);
        assert!(k.contains(&FailureKind::HandsApart), "{k:?}");
        // Only a handshake is judged by the hands.
        assert_eq!(kinds_with(smooth(), 6, "hug", 0.02, far, true), []);
    }

    #[test]
    fn ranges_stay_inside_the_behaviour_and_kinds_name_themselves() {
        for k in FailureKind::ALL {
            assert_eq!(FailureKind::from_name(k.name()), Some(k));
            assert!(k.tag().starts_with(SUGGESTED));
        }
        assert_eq!(runs(&[true, true, false, true, true, true], 3), [(3, 5)]);
        assert_eq!(runs(&[true, false, true], 1), [(0, 0), (2, 2)]);
    }
}
