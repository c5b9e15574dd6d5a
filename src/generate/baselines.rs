//! Baselines: behaviours made without the network, so that every number in a report has
//! something to beat (all of them from the training side of the split only).
//!
//! - *stand still*: hold the first ground-truth pose for the whole interaction;
//! - *mean behaviour*: the mean of the scenario's training behaviours, time-aligned by
//!   normalised duration (each resampled onto 100 points of [0, 1] by linear interpolation,
//!   averaged, then resampled to the test sample's length); a scenario without training
//!   samples gets the mean over all training behaviours;
//! - *nearest neighbour*: in closed loop like the model, at each step t find the training window
//!   whose 15 user poses (the paper's 25-value encoding) are closest (Euclidean) to the user's
//!   last 15, and play the robot pose that followed it (t + 1). The first pose is the ground
//!   truth's, as for the model.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::Behaviour;
use crate::data::extraction::{Features, USER_DIM};
use crate::data::scenario::ScenarioId;
use crate::data::windows::{RobotEncoding, Series, UserEncoding, WindowConfig};
use crate::robot::{ANGLES, PepperAngles};

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    StandStill,
    MeanBehaviour,
    NearestNeighbour,
}

impl Baseline {
    pub const ALL: [Baseline; 3] = [Baseline::StandStill, Baseline::MeanBehaviour, Baseline::NearestNeighbour];

    pub fn name(self) -> &'static str {
        match self {
            Baseline::StandStill => "stand-still",
            Baseline::MeanBehaviour => "mean-behaviour",
            Baseline::NearestNeighbour => "nearest-neighbour",
        }
    }
}

impl std::fmt::Display for Baseline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Points of the time-normalised mean behaviour.
const MEAN_POINTS: usize = 100;

/// The baselines fitted on a training set.
pub struct Baselines {
    mean_by_scenario: BTreeMap<ScenarioId, Vec<PepperAngles>>,
    mean_overall: Vec<PepperAngles>,
    neighbours: NeighbourIndex,
}

impl Baselines {
    pub fn fit(train: &[&Features]) -> Baselines {
        let mut by_scenario: BTreeMap<ScenarioId, Vec<Vec<PepperAngles>>> = BTreeMap::new();
        let mut all = Vec::new();
        for f in train {
            let r = resample(&clamped(f), MEAN_POINTS);
            by_scenario.entry(f.id.scenario).or_default().push(r.clone());
            all.push(r);
        }
        Baselines {
            mean_by_scenario: by_scenario.into_iter().map(|(k, v)| (k, mean(&v))).collect(),
            mean_overall: mean(&all),
            neighbours: NeighbourIndex::new(train),
        }
    }

    /// The baseline's behaviour for a sample (as long as the sample).
    pub fn behaviour(&self, which: Baseline, f: &Features) -> Behaviour {
        let len = f.len();
        match which {
            Baseline::StandStill => Behaviour::from_raw_angles(std::iter::repeat_n(f.robot.first().copied().unwrap_or_default().clamped(), len)),
            Baseline::MeanBehaviour => {
                let m = self.mean_by_scenario.get(&f.id.scenario).unwrap_or(&self.mean_overall);
                Behaviour::from_raw_angles(resample(m, len))
            }
            Baseline::NearestNeighbour => Behaviour::from_raw_angles(self.neighbours.replay(f)),
        }
    }
}

fn clamped(f: &Features) -> Vec<PepperAngles> {
    f.robot.iter().map(PepperAngles::clamped).collect()
}

/// `poses` resampled onto `points` equally spaced points of normalised time (linear
/// interpolation per angle).
pub fn resample(poses: &[PepperAngles], points: usize) -> Vec<PepperAngles> {
    match poses.len() {
        0 => vec![PepperAngles::default(); points],
        1 => vec![poses[0]; points],
        n => (0..points)
            .map(|i| {
                let u = if points > 1 { i as f64 / (points - 1) as f64 } else { 0.0 } * (n - 1) as f64;
                let k = (u.floor() as usize).min(n - 2);
                let w = u - k as f64;
                let mut out = PepperAngles::default();
                for a in 0..ANGLES {
                    out.0[a] = poses[k].0[a] * (1.0 - w) + poses[k + 1].0[a] * w;
                }
                out
            })
            .collect(),
    }
}

fn mean(all: &[Vec<PepperAngles>]) -> Vec<PepperAngles> {
    if all.is_empty() {
        return vec![PepperAngles::default(); MEAN_POINTS];
    }
    (0..MEAN_POINTS)
        .map(|i| {
            let mut out = PepperAngles::default();
            for b in all {
                for a in 0..ANGLES {
                    out.0[a] += b[i].0[a] / all.len() as f64;
                }
            }
            out
        })
        .collect()
}

/// Every training window's user poses and the robot pose that followed.
struct NeighbourIndex {
    /// Row-major, `dim` floats per window.
    users: Vec<f32>,
    next: Vec<PepperAngles>,
    dim: usize,
    m: usize,
}

impl NeighbourIndex {
    fn new(train: &[&Features]) -> NeighbourIndex {
        let m = WindowConfig::default().m;
        let dim = m * USER_DIM;
        let (mut users, mut next) = (Vec::new(), Vec::new());
        for f in train {
            let s = Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles);
            for t in 0..s.windows() {
                s.push_user_window(t, m, &mut users);
                next.push(f.robot[t + 1].clamped());
            }
        }
        NeighbourIndex { users, next, dim, m }
    }

    fn nearest(&self, query: &[f32]) -> Option<usize> {
        let mut best = (None, f32::INFINITY);
        for (i, row) in self.users.chunks_exact(self.dim).enumerate() {
            let d = squared_distance(row, query, best.1);
            if d < best.1 {
                best = (Some(i), d);
            }
        }
        best.0
    }

    /// The closed-loop replay for a sample (its first pose, then one looked-up pose per step).
    fn replay(&self, f: &Features) -> Vec<PepperAngles> {
        let Some(first) = f.robot.first() else { return Vec::new() };
        let s = Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles);
        let queries: Vec<Vec<f32>> = (0..s.windows())
            .map(|t| {
                let mut q = Vec::with_capacity(self.dim);
                s.push_user_window(t, self.m, &mut q);
                q
            })
            .collect();
        // Queries are independent: split them over the cores.
        let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, queries.len().max(1));
        let chunk = queries.len().div_ceil(workers).max(1);
        let found: Vec<Option<usize>> = std::thread::scope(|scope| {
            let handles: Vec<_> = queries.chunks(chunk).map(|qs| scope.spawn(move || qs.iter().map(|q| self.nearest(q)).collect::<Vec<_>>())).collect();
            handles.into_iter().flat_map(|h| h.join().unwrap_or_default()).collect()
        });
        let mut out = vec![first.clamped()];
        out.extend(found.into_iter().map(|i| i.map_or(first.clamped(), |i| self.next[i])));
        out
    }
}

/// ‖a − b‖², stopping early once it exceeds `bound` (the best so far). Eight lanes so that the
/// compiler vectorises it.
fn squared_distance(a: &[f32], b: &[f32], bound: f32) -> f32 {
    let mut total = 0.0f32;
    for (ca, cb) in a.chunks(USER_DIM * 3).zip(b.chunks(USER_DIM * 3)) {
        let mut lanes = [0.0f32; 8];
        let (ha, ta) = ca.split_at(ca.len() / 8 * 8);
        let (hb, tb) = cb.split_at(cb.len() / 8 * 8);
        for (xa, xb) in ha.chunks_exact(8).zip(hb.chunks_exact(8)) {
            for k in 0..8 {
                let d = xa[k] - xb[k];
                lanes[k] += d * d;
            }
        }
        total += lanes.iter().sum::<f32>() + ta.iter().zip(tb).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
        if total > bound {
            return total;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Dataset;
    use crate::data::synthetic::SynthConfig;
    use crate::robot::PepperJoint;

    #[test]
    fn resampling_keeps_the_ends_and_interpolates() {
        let mut a = PepperAngles::default();
        let mut b = PepperAngles::default();
        a.set(PepperJoint::HipPitch, 0.0);
        b.set(PepperJoint::HipPitch, -1.0);
        let r = resample(&[a, b], 5);
        let hips: Vec<f64> = r.iter().map(|p| p.get(PepperJoint::HipPitch)).collect();
        assert_eq!(hips, [0.0, -0.25, -0.5, -0.75, -1.0]);
        assert_eq!(resample(&[a], 3), vec![a; 3]);
        let back = resample(&resample(&[a, b, a], 101), 3);
        assert!((back[1].get(PepperJoint::HipPitch) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn distances_are_exact_and_stop_early() {
        let a: Vec<f32> = (0..375).map(|i| i as f32 * 0.01).collect();
        let b: Vec<f32> = a.iter().map(|x| x + 0.1).collect();
        let d = squared_distance(&a, &b, f32::INFINITY);
        assert!((d - 375.0 * 0.01).abs() < 1e-3, "{d}");
        assert!(squared_distance(&a, &b, 0.5) > 0.5);
    }

    #[test]
    fn baselines_have_the_samples_length_and_stay_in_limits() {
        let data = Dataset::synthetic(&SynthConfig { seed: 5, per_scenario: 2, scenarios: vec![ScenarioId(5), ScenarioId(6)] }).unwrap();
        let features: Vec<&Features> = data.samples.iter().map(|s| &s.features).collect();
        let fitted = Baselines::fit(&features[1..]);
        for which in Baseline::ALL {
            let b = fitted.behaviour(which, features[0]);
            assert_eq!(b.len(), features[0].len(), "{which}");
            assert!(b.angles.iter().all(PepperAngles::in_limits));
            assert_eq!(b.angles[0].0.len(), ANGLES);
        }
        // A training sample replayed by its own nearest neighbours is itself.
        let own = fitted.behaviour(Baseline::NearestNeighbour, features[1]);
        let gt = Behaviour::ground_truth(features[1]);
        assert_eq!(own.angles, gt.angles);
        let still = fitted.behaviour(Baseline::StandStill, features[0]);
        assert!(still.angles.iter().all(|a| *a == still.angles[0]));
    }
}
