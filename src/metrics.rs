//! The paper's measures of a generated behaviour against the ground truth (§4.1–4.3, SPEC §6),
//! as pure functions of FK joint positions (relative to the torso, metres) and Pepper angles.
//! Formulas, units and tie-breaking are written out in `docs/metrics.md`.
//!
//! - key pose k = argmax_i Σ_{j ∈ head, L wrist, R wrist} ‖p_j^i − p_j^0‖ (the first i on ties);
//! - S1: RMSE over all frames, the nine joints and the three coordinates;
//! - S2: Σ_j ‖p_j(gt, k_gt) − p_j(gen, k_gen)‖ over head and wrists, also per joint;
//! - S3: the same on the final poses;
//! - plus the angle RMSE, the share of generated frames whose raw output left Pepper's limits,
//!   and the mean jerk of head and wrists.

use serde::{Deserialize, Serialize};

use crate::data::extraction::MODEL_HZ;
use crate::robot::kinematics::{PaperJoint, UpperBody};
use crate::robot::{ANGLES, PepperAngles};

/// The joints of the key pose and of S2/S3: head, left wrist, right wrist (the paper's 3, 6, 9).
pub const KEY_JOINTS: [PaperJoint; 3] = [PaperJoint::Head, PaperJoint::LWrist, PaperJoint::RWrist];

/// Why a pair of behaviours cannot be scored.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MetricError {
    #[error("a behaviour needs at least 2 frames to be scored (this one has {0})")]
    TooShort(usize),
    #[error("the behaviours differ in length ({gt} ground-truth frames, {generated} generated)")]
    Lengths { gt: usize, generated: usize },
    #[error("a behaviour has a non-finite joint position at frame {0}")]
    NotFinite(usize),
}

/// A behaviour as the metrics see it: per 10 Hz frame, the commanded angles, their FK positions
/// and whether the raw output had to be clamped.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<'a> {
    pub positions: &'a [UpperBody],
    pub angles: &'a [PepperAngles],
    /// Per frame: the raw (network) output was outside Pepper's limits before clamping.
    pub outside_limits: &'a [bool],
}

/// The errors of a generated behaviour (or their mean over samples): S1–S3, S2 and S3 per key
/// joint (metres), the angle RMSE (radians) and the share of frames outside the limits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Errors {
    #[serde(rename = "S1")]
    pub s1: f64,
    #[serde(rename = "S2")]
    pub s2: f64,
    #[serde(rename = "S3")]
    pub s3: f64,
    /// S2 per key joint: head, L wrist, R wrist.
    #[serde(rename = "S2_head")]
    pub s2_head: f64,
    #[serde(rename = "S2_lwrist")]
    pub s2_lwrist: f64,
    #[serde(rename = "S2_rwrist")]
    pub s2_rwrist: f64,
    #[serde(rename = "S3_head")]
    pub s3_head: f64,
    #[serde(rename = "S3_lwrist")]
    pub s3_lwrist: f64,
    #[serde(rename = "S3_rwrist")]
    pub s3_rwrist: f64,
    /// RMSE of the ten angles (radians).
    pub angle_rmse: f64,
    /// Share of generated frames whose raw output was outside the limits (0..1).
    pub limit_share: f64,
}

impl Errors {
    const FIELDS: usize = 11;

    fn to_array(self) -> [f64; Errors::FIELDS] {
        [
            self.s1,
            self.s2,
            self.s3,
            self.s2_head,
            self.s2_lwrist,
            self.s2_rwrist,
            self.s3_head,
            self.s3_lwrist,
            self.s3_rwrist,
            self.angle_rmse,
            self.limit_share,
        ]
    }

    fn from_array(a: [f64; Errors::FIELDS]) -> Errors {
        let [s1, s2, s3, s2_head, s2_lwrist, s2_rwrist, s3_head, s3_lwrist, s3_rwrist, angle_rmse, limit_share] = a;
        Errors { s1, s2, s3, s2_head, s2_lwrist, s2_rwrist, s3_head, s3_lwrist, s3_rwrist, angle_rmse, limit_share }
    }

    /// The field-by-field mean (all zero for none).
    pub fn mean<'a>(all: impl IntoIterator<Item = &'a Errors>) -> Errors {
        let (mut sum, mut n) = ([0.0; Errors::FIELDS], 0usize);
        for e in all {
            for (s, v) in sum.iter_mut().zip(e.to_array()) {
                *s += v;
            }
            n += 1;
        }
        Errors::from_array(sum.map(|s| if n == 0 { 0.0 } else { s / n as f64 }))
    }

    /// S1 + S2 + S3, the paper's model-selection criterion.
    pub fn selection(&self) -> f64 {
        self.s1 + self.s2 + self.s3
    }
}

/// Every measure of one generated behaviour against its ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    #[serde(flatten)]
    pub errors: Errors,
    /// Key pose indices (10 Hz frames) of the ground truth and the generated behaviour.
    pub key_gt: usize,
    pub key_gen: usize,
    /// Mean jerk of head and wrists (m/s³); `None` below 4 frames.
    pub jerk_gen: Option<f64>,
    pub jerk_gt: Option<f64>,
}

/// `scores.s1` etc. read the errors directly.
impl std::ops::Deref for Scores {
    type Target = Errors;
    fn deref(&self) -> &Errors {
        &self.errors
    }
}

impl std::ops::DerefMut for Scores {
    fn deref_mut(&mut self) -> &mut Errors {
        &mut self.errors
    }
}

fn check(positions: &[UpperBody]) -> Result<(), MetricError> {
    if positions.len() < 2 {
        return Err(MetricError::TooShort(positions.len()));
    }
    match positions.iter().position(|ub| !ub.0.iter().all(|p| p.is_finite())) {
        Some(i) => Err(MetricError::NotFinite(i)),
        None => Ok(()),
    }
}

/// The key pose: the frame whose head and wrists are farthest (summed distances) from the first
/// frame's. Ties go to the earliest frame, so a behaviour that never moves has its key pose at 0.
pub fn key_pose(positions: &[UpperBody]) -> Result<usize, MetricError> {
    check(positions)?;
    let first = &positions[0];
    let displacement = |ub: &UpperBody| KEY_JOINTS.iter().map(|&j| (ub.get(j) - first.get(j)).length()).sum::<f64>();
    let mut best = (0, 0.0);
    for (i, ub) in positions.iter().enumerate().skip(1) {
        let d = displacement(ub);
        if d > best.1 {
            best = (i, d);
        }
    }
    Ok(best.0)
}

fn lengths(gt: &[UpperBody], generated: &[UpperBody]) -> Result<(), MetricError> {
    check(gt)?;
    check(generated)?;
    if gt.len() != generated.len() {
        return Err(MetricError::Lengths { gt: gt.len(), generated: generated.len() });
    }
    Ok(())
}

/// S1: the RMSE over all frames, the nine joints and x, y, z (metres).
pub fn s1(gt: &[UpperBody], generated: &[UpperBody]) -> Result<f64, MetricError> {
    lengths(gt, generated)?;
    let sum: f64 = gt.iter().zip(generated).flat_map(|(a, b)| a.0.iter().zip(&b.0).map(|(p, q)| (*p - *q).length_squared())).sum();
    Ok((sum / (gt.len() * 9 * 3) as f64).sqrt())
}

/// Distances of head, L wrist and R wrist between two poses.
pub fn key_joint_distances(a: &UpperBody, b: &UpperBody) -> [f64; 3] {
    KEY_JOINTS.map(|j| (a.get(j) - b.get(j)).length())
}

/// Mean jerk magnitude of head and wrists, from third differences at 10 Hz (m/s³); `None`
/// below four frames.
pub fn mean_jerk(positions: &[UpperBody]) -> Option<f64> {
    if positions.len() < 4 {
        return None;
    }
    let dt3 = (1.0 / MODEL_HZ as f64).powi(3);
    let mut sum = 0.0;
    for w in positions.windows(4) {
        for j in KEY_JOINTS {
            let d3 = w[3].get(j) - 3.0 * w[2].get(j) + 3.0 * w[1].get(j) - w[0].get(j);
            sum += d3.length() / dt3;
        }
    }
    Some(sum / ((positions.len() - 3) * KEY_JOINTS.len()) as f64)
}

/// RMSE of the ten angles over all frames (radians).
pub fn angle_rmse(gt: &[PepperAngles], generated: &[PepperAngles]) -> f64 {
    let n = gt.len().min(generated.len());
    if n == 0 {
        return 0.0;
    }
    let sum: f64 = gt.iter().zip(generated).flat_map(|(a, b)| a.0.iter().zip(&b.0).map(|(x, y)| (x - y).powi(2))).sum();
    (sum / (n * ANGLES) as f64).sqrt()
}

/// All measures of `generated` against `gt`.
pub fn score(gt: &Trajectory<'_>, generated: &Trajectory<'_>) -> Result<Scores, MetricError> {
    lengths(gt.positions, generated.positions)?;
    let key_gt = key_pose(gt.positions)?;
    let key_gen = key_pose(generated.positions)?;
    let key = key_joint_distances(&gt.positions[key_gt], &generated.positions[key_gen]);
    let last = gt.positions.len() - 1;
    let fin = key_joint_distances(&gt.positions[last], &generated.positions[last]);
    let frames = generated.outside_limits.len().max(1);
    Ok(Scores {
        errors: Errors {
            s1: s1(gt.positions, generated.positions)?,
            s2: key.iter().sum(),
            s3: fin.iter().sum(),
            s2_head: key[0],
            s2_lwrist: key[1],
            s2_rwrist: key[2],
            s3_head: fin[0],
            s3_lwrist: fin[1],
            s3_rwrist: fin[2],
            angle_rmse: angle_rmse(gt.angles, generated.angles),
            limit_share: generated.outside_limits.iter().filter(|o| **o).count() as f64 / frames as f64,
        },
        key_gt,
        key_gen,
        jerk_gen: mean_jerk(generated.positions),
        jerk_gt: mean_jerk(gt.positions),
    })
}

/// The mean of several samples' scores: one row of the paper's Table 3. Key pose indices are
/// not averaged (they are per sample); the jerk mean skips samples without one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    #[serde(flatten)]
    pub errors: Errors,
    pub jerk_gen: f64,
    pub jerk_gt: f64,
    /// Share of samples whose key pose index is within ±5 frames (0.5 s) of the ground truth's.
    pub key_within_half_second: f64,
    pub samples: usize,
    /// 95 % bootstrap intervals of S1–S3 over the samples ([`crate::interval`]), where the
    /// evaluation computed them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ci: Option<crate::interval::ScoreIntervals>,
}

impl std::ops::Deref for Summary {
    type Target = Errors;
    fn deref(&self) -> &Errors {
        &self.errors
    }
}

impl std::ops::DerefMut for Summary {
    fn deref_mut(&mut self) -> &mut Errors {
        &mut self.errors
    }
}

fn mean_of(values: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = values.into_iter().fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

impl Summary {
    /// The mean over samples' scores; all zero for none.
    pub fn mean<'a>(scores: impl IntoIterator<Item = &'a Scores>) -> Summary {
        let all: Vec<&Scores> = scores.into_iter().collect();
        Summary {
            errors: Errors::mean(all.iter().map(|s| &s.errors)),
            jerk_gen: mean_of(all.iter().filter_map(|s| s.jerk_gen)),
            jerk_gt: mean_of(all.iter().filter_map(|s| s.jerk_gt)),
            key_within_half_second: mean_of(all.iter().map(|s| if s.key_gt.abs_diff(s.key_gen) <= 5 { 1.0 } else { 0.0 })),
            samples: all.len(),
            ci: None,
        }
    }

    /// The mean of rows (the paper's overall row is the mean of its scenario rows).
    pub fn mean_of_rows<'a>(rows: impl IntoIterator<Item = &'a Summary>) -> Summary {
        let all: Vec<&Summary> = rows.into_iter().collect();
        Summary {
            errors: Errors::mean(all.iter().map(|s| &s.errors)),
            jerk_gen: mean_of(all.iter().map(|s| s.jerk_gen)),
            jerk_gt: mean_of(all.iter().map(|s| s.jerk_gt)),
            key_within_half_second: mean_of(all.iter().map(|s| s.key_within_half_second)),
            samples: all.iter().map(|s| s.samples).sum(),
            ci: None,
        }
    }
}

/// The distance between two behaviours of the same length (metres): the root of the mean over
/// frames of the summed squared distances of the nine joints, i.e. the L2 norm of the whole
/// trajectory's positions over √frames (an unsquared norm, so [`energy_score`] is strictly
/// proper; the √frames keeps a long sample from weighing more than a short one).
pub fn behaviour_distance(a: &[UpperBody], b: &[UpperBody]) -> f64 {
    let frames = a.len().min(b.len());
    if frames == 0 {
        return 0.0;
    }
    let sum: f64 = a.iter().zip(b).map(|(x, y)| x.0.iter().zip(&y.0).map(|(p, q)| p.distance_squared(*q)).sum::<f64>()).sum();
    (sum / frames as f64).sqrt()
}

/// The energy score (Gneiting & Raftery 2007) of draws of a behaviour against the recorded one,
/// in metres ([`behaviour_distance`]): mean_k d(x_k, y) − ½ mean_{j≠k} d(x_j, x_k). Lower is
/// better; its expectation is least when the draws come from the distribution the recording
/// came from. One draw scores its distance (a deterministic method's error). NaN for no draws.
pub fn energy_score(truth: &[UpperBody], draws: &[&[UpperBody]]) -> f64 {
    if draws.is_empty() {
        return f64::NAN;
    }
    let accuracy = draws.iter().map(|d| behaviour_distance(d, truth)).sum::<f64>() / draws.len() as f64;
    accuracy - 0.5 * spread(draws)
}

/// The mean distance between two different draws ([`behaviour_distance`], metres): how much a
/// method's behaviours for one input differ (InterGen's multimodality, in pose space); 0 for
/// fewer than two draws.
pub fn spread(draws: &[&[UpperBody]]) -> f64 {
    let k = draws.len();
    if k < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for j in 0..k {
        for l in j + 1..k {
            sum += behaviour_distance(draws[j], draws[l]);
        }
    }
    sum / (k * (k - 1) / 2) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PepperJoint;
    use glam::DVec3;

    fn rest() -> PepperAngles {
        let mut a = PepperAngles::default();
        for (j, v) in [
            (PepperJoint::LShoulderPitch, 1.5),
            (PepperJoint::RShoulderPitch, 1.5),
            (PepperJoint::LShoulderRoll, 0.1),
            (PepperJoint::RShoulderRoll, -0.1),
            (PepperJoint::LElbowRoll, -0.3),
            (PepperJoint::RElbowRoll, 0.3),
        ] {
            a.set(j, v);
        }
        a
    }

    /// A bow: HipPitch goes to −0.6 and back, peaking at frame `peak`.
    fn bow(frames: usize, peak: usize) -> Vec<PepperAngles> {
        (0..frames)
            .map(|i| {
                let mut a = rest();
                let x = 1.0 - (i as f64 - peak as f64).abs() / peak.max(1) as f64;
                a.set(PepperJoint::HipPitch, -0.6 * x.max(0.0));
                a
            })
            .collect()
    }

    fn fk(a: &[PepperAngles]) -> Vec<UpperBody> {
        a.iter().map(PepperAngles::forward_kinematics).collect()
    }

    fn traj<'a>(p: &'a [UpperBody], a: &'a [PepperAngles], o: &'a [bool]) -> Trajectory<'a> {
        Trajectory { positions: p, angles: a, outside_limits: o }
    }

    #[test]
    fn identical_behaviours_score_zero() {
        let a = bow(30, 12);
        let p = fk(&a);
        let o = vec![false; a.len()];
        let s = score(&traj(&p, &a, &o), &traj(&p, &a, &o)).unwrap();
        assert_eq!((s.s1, s.s2, s.s3, s.angle_rmse, s.limit_share), (0.0, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(s.key_gt, 12);
        assert_eq!(s.key_gen, 12);
        assert_eq!(s.jerk_gen, s.jerk_gt);
    }

    #[test]
    fn a_constant_offset_gives_known_scores() {
        // Every joint but the torso moved by the same vector: S1 = |d|·sqrt(8/27), S2 = S3 = 3|d|
        // (key poses unchanged: a rigid offset does not change displacements from frame 0).
        let p = fk(&bow(25, 10));
        let d = DVec3::new(0.03, -0.04, 0.0); // |d| = 0.05
        let q: Vec<UpperBody> = p
            .iter()
            .map(|ub| {
                let mut out = *ub;
                for x in out.0.iter_mut().skip(1) {
                    *x += d;
                }
                out
            })
            .collect();
        let a = vec![rest(); 25];
        let o = vec![false; 25];
        let s = score(&traj(&p, &a, &o), &traj(&q, &a, &o)).unwrap();
        assert!((s.s1 - 0.05 * (8.0f64 / 27.0).sqrt()).abs() < 1e-12, "{}", s.s1);
        assert!((s.s2 - 0.15).abs() < 1e-12);
        assert!((s.s3 - 0.15).abs() < 1e-12);
        assert!((s.s2_head - 0.05).abs() < 1e-12);
        assert_eq!(s.key_gen, s.key_gt);
    }

    #[test]
    fn a_late_key_pose_costs_nothing_in_s2_when_the_poses_match() {
        let a = bow(40, 10);
        let b = bow(40, 20);
        // Same peak pose, reached later: S2 = 0 up to the shape of the ramp, S1 > 0.
        let (p, q) = (fk(&a), fk(&b));
        let o = vec![false; 40];
        let s = score(&traj(&p, &a, &o), &traj(&q, &b, &o)).unwrap();
        assert_eq!((s.key_gt, s.key_gen), (10, 20));
        assert!(s.s2 < 1e-12, "{}", s.s2);
        assert!(s.s1 > 0.01);
    }

    #[test]
    fn key_pose_ties_go_to_the_earliest_frame() {
        let still = fk(&vec![rest(); 5]);
        assert_eq!(key_pose(&still).unwrap(), 0);
        // Two equal peaks at 2 and 4.
        let mut a = vec![rest(); 6];
        for i in [2, 4] {
            a[i].set(PepperJoint::HipPitch, -0.4);
        }
        assert_eq!(key_pose(&fk(&a)).unwrap(), 2);
    }

    #[test]
    fn short_or_mismatched_behaviours_are_errors_not_nan() {
        let one = fk(&[rest()]);
        assert_eq!(key_pose(&[]), Err(MetricError::TooShort(0)));
        assert_eq!(key_pose(&one), Err(MetricError::TooShort(1)));
        let a = vec![rest(); 1];
        let o = [false];
        assert_eq!(score(&traj(&one, &a, &o), &traj(&one, &a, &o)), Err(MetricError::TooShort(1)));
        let three = fk(&vec![rest(); 3]);
        let four = fk(&vec![rest(); 4]);
        assert_eq!(s1(&three, &four), Err(MetricError::Lengths { gt: 3, generated: 4 }));
        let mut bad = three.clone();
        bad[1].0[2].x = f64::NAN;
        assert_eq!(key_pose(&bad), Err(MetricError::NotFinite(1)));
        assert_eq!(mean_jerk(&three), None);
    }

    #[test]
    fn jerk_of_a_cubic_is_its_third_derivative() {
        // Head moving as x = t³ (t in s): jerk 6 m/s³ for the head; wrists still → mean 2.
        let base = rest().forward_kinematics();
        let p: Vec<UpperBody> = (0..12)
            .map(|i| {
                let t = i as f64 / MODEL_HZ as f64;
                let mut ub = base;
                ub.0[PaperJoint::Head as usize].x += t * t * t;
                ub
            })
            .collect();
        let j = mean_jerk(&p).unwrap();
        assert!((j - 2.0).abs() < 1e-9, "{j}");
    }

    #[test]
    fn limit_share_and_angle_rmse() {
        let a = vec![rest(); 4];
        let mut b = a.clone();
        for x in &mut b {
            x.set(PepperJoint::HeadPitch, 0.2);
        }
        let (p, q) = (fk(&a), fk(&b));
        let s = score(&traj(&p, &a, &[false; 4]), &traj(&q, &b, &[true, false, false, true])).unwrap();
        assert!((s.limit_share - 0.5).abs() < 1e-12);
        assert!((s.angle_rmse - (0.04f64 / 10.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn summaries_average_fields_and_rows() {
        let a = bow(20, 8);
        let p = fk(&a);
        let o = vec![false; 20];
        let zero = score(&traj(&p, &a, &o), &traj(&p, &a, &o)).unwrap();
        let mut other = zero;
        other.s1 = 0.2;
        other.key_gen = 19;
        let m = Summary::mean([&zero, &other]);
        assert!((m.s1 - 0.1).abs() < 1e-12);
        assert_eq!(m.samples, 2);
        assert!((m.key_within_half_second - 0.5).abs() < 1e-12);
        let rows =
            Summary::mean_of_rows([&m, &Summary { errors: Errors { s1: 0.3, ..Default::default() }, samples: 1, ..Default::default() }]);
        assert!((rows.s1 - 0.2).abs() < 1e-12);
        assert_eq!(rows.samples, 3);
        assert_eq!(Summary::mean([]), Summary::default());
    }

    /// The behaviour distance is a metric on trajectories (zero on itself, symmetric, the
    /// triangle inequality), and the energy score of one draw is that draw's distance; draws
    /// that spread around the truth score below their own mean when the truth is one of two.
    #[test]
    fn the_energy_score_and_the_spread_over_behaviours() {
        let shift = |frames: &[UpperBody], dy: f64| -> Vec<UpperBody> {
            frames.iter().map(|u| UpperBody(u.0.map(|p| p + DVec3::new(0.0, dy, 0.0)))).collect()
        };
        let base: Vec<UpperBody> = bow(30, 12).iter().map(PepperAngles::forward_kinematics).collect();
        let (up, down, far) = (shift(&base, 0.1), shift(&base, -0.1), shift(&base, 0.35));
        assert_eq!(behaviour_distance(&base, &base), 0.0);
        // Every joint moved 0.1 m: √9 · 0.1 per frame.
        assert!((behaviour_distance(&base, &up) - 0.3).abs() < 1e-9);
        assert_eq!(behaviour_distance(&up, &far), behaviour_distance(&far, &up));
        assert!(behaviour_distance(&down, &far) <= behaviour_distance(&down, &up) + behaviour_distance(&up, &far) + 1e-12);
        assert!((energy_score(&base, &[&up]) - 0.3).abs() < 1e-9);
        assert!(energy_score(&base, &[]).is_nan());
        assert_eq!(spread(&[&up]), 0.0);
        assert!((spread(&[&up, &down]) - 0.6).abs() < 1e-9);
        // The truth is `up` or `down` (one each): the sampler of those two scores
        // (0 + 0.6) / 2 − ½ · 0.6 = 0 against either, the mean (`base`) 0.3, though the mean's
        // squared error (0.09) is half the sampler's (0.18).
        let sampler = (energy_score(&up, &[&up, &down]) + energy_score(&down, &[&up, &down])) / 2.0;
        let mean = (energy_score(&up, &[&base, &base]) + energy_score(&down, &[&base, &base])) / 2.0;
        assert!(sampler.abs() < 1e-9 && (mean - 0.3).abs() < 1e-9, "sampler {sampler}, mean {mean}");
    }
}
