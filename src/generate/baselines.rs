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
//!   truth's, as for the model. The queries do not depend on what was played, so all of a
//!   sample's steps are one batched distance computation: ‖x‖² − 2 q·x from one matrix product
//!   (the network's own GEMM), and the few best candidates checked exactly.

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
            Baseline::NearestNeighbour => Behaviour::from_raw_angles(self.neighbours.replay(&[f]).swap_remove(0)),
        }
    }

    /// The nearest-neighbour behaviour of every sample: all their steps' queries in one batched
    /// search (what an evaluation of a whole split does).
    pub fn nearest_neighbour_all(&self, samples: &[&Features]) -> Vec<Behaviour> {
        self.neighbours.replay(samples).into_iter().map(Behaviour::from_raw_angles).collect()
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
    /// ‖row‖² of each window.
    norms: Vec<f32>,
    next: Vec<PepperAngles>,
    dim: usize,
    m: usize,
}

/// Queries per matrix product (bounds the product's memory: this many rows × every window).
const QUERY_BLOCK: usize = 128;
/// Candidates of the product's ranking checked with the exact distance (rounding in
/// ‖x‖² − 2 q·x can swap near-ties; the exact check keeps the scalar search's answer).
const CANDIDATES: usize = 4;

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
        let norms = users.chunks_exact(dim.max(1)).map(|r| r.iter().map(|v| v * v).sum()).collect();
        NeighbourIndex { users, norms, next, dim, m }
    }

    /// The nearest window of one query, by exhaustive search (ties: the first).
    #[cfg(test)]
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

    /// The nearest window of each query (`queries`: row-major, `dim` floats each).
    fn nearest_all(&self, queries: &[f32]) -> Vec<Option<usize>> {
        let (dim, windows) = (self.dim, self.next.len());
        let count = queries.len() / dim.max(1);
        if windows == 0 || dim == 0 {
            return vec![None; count];
        }
        let mut out = Vec::with_capacity(count);
        let mut products = vec![0.0f32; QUERY_BLOCK.min(count) * windows];
        for block in queries.chunks(QUERY_BLOCK * dim) {
            let rows = block.len() / dim;
            let products = &mut products[..rows * windows];
            // q · xᵀ for every query of the block and every window.
            crate::model::host_train::matmul(products, block, &self.users, (rows, dim, windows), false, true, false);
            for (q, dots) in block.chunks_exact(dim).zip(products.chunks_exact(windows)) {
                // ‖q − x‖² = ‖q‖² + ‖x‖² − 2 q·x; ‖q‖² is the same for every x.
                let mut best = [(f32::INFINITY, usize::MAX); CANDIDATES];
                for (i, (&dot, &norm)) in dots.iter().zip(&self.norms).enumerate() {
                    let d = norm - 2.0 * dot;
                    if d < best[CANDIDATES - 1].0 {
                        let at = best.iter().position(|b| d < b.0).unwrap_or(CANDIDATES - 1);
                        best.copy_within(at..CANDIDATES - 1, at + 1);
                        best[at] = (d, i);
                    }
                }
                let exact = best
                    .iter()
                    .filter(|b| b.1 != usize::MAX)
                    .map(|&(_, i)| (squared_distance(&self.users[i * dim..(i + 1) * dim], q, f32::INFINITY), i))
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                out.push(exact.map(|(_, i)| i));
            }
        }
        out
    }

    /// The closed-loop replay of each sample (its first pose, then one looked-up pose per step),
    /// every sample's steps searched together.
    fn replay(&self, samples: &[&Features]) -> Vec<Vec<PepperAngles>> {
        let series: Vec<Series> = samples.iter().map(|f| Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles)).collect();
        let mut queries = Vec::with_capacity(series.iter().map(|s| s.windows()).sum::<usize>() * self.dim);
        for s in &series {
            for t in 0..s.windows() {
                s.push_user_window(t, self.m, &mut queries);
            }
        }
        let mut found = self.nearest_all(&queries).into_iter();
        samples
            .iter()
            .zip(&series)
            .map(|(f, s)| {
                let Some(first) = f.robot.first().map(PepperAngles::clamped) else { return Vec::new() };
                let mut out = vec![first];
                out.extend(found.by_ref().take(s.windows()).map(|i| i.map_or(first, |i| self.next[i])));
                out
            })
            .collect()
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
    fn the_batched_search_finds_what_the_exhaustive_one_finds() {
        let data = Dataset::synthetic(&SynthConfig { seed: 5, per_scenario: 2, scenarios: vec![ScenarioId(1), ScenarioId(5), ScenarioId(6)] }).unwrap();
        let train: Vec<&Features> = data.samples.iter().skip(1).map(|s| &s.features).collect();
        let index = NeighbourIndex::new(&train);
        // Queries from a sample the index has not seen, one from a window it holds (its own
        // nearest, at distance 0), and near-ties: a held window nudged by less than a rounding.
        let s = Series::new(&data.samples[0].features, UserEncoding::Vectors, RobotEncoding::Angles);
        let mut queries = Vec::new();
        for t in 0..s.windows() {
            s.push_user_window(t, index.m, &mut queries);
        }
        let dim = index.dim;
        queries.extend_from_slice(&index.users[7 * dim..8 * dim]);
        let mut nudged = index.users[30 * dim..31 * dim].to_vec();
        nudged[0] += 1e-7;
        queries.extend_from_slice(&nudged);
        let batched = index.nearest_all(&queries);
        let exhaustive: Vec<Option<usize>> = queries.chunks_exact(dim).map(|q| index.nearest(q)).collect();
        assert_eq!(batched.len(), s.windows() + 2);
        for (k, (b, e)) in batched.iter().zip(&exhaustive).enumerate() {
            let d = |i: &Option<usize>| squared_distance(&index.users[i.unwrap() * dim..(i.unwrap() + 1) * dim], &queries[k * dim..(k + 1) * dim], f32::INFINITY);
            assert!(b == e || d(b) == d(e), "query {k}: {b:?} vs {e:?}");
        }
        // The held window is found at distance 0 (the first of identical ones, as exhaustively:
        // a sample's first windows repeat its first pose).
        assert_eq!(batched[s.windows()], exhaustive[s.windows()]);
        let i = batched[s.windows()].unwrap();
        assert_eq!(squared_distance(&index.users[i * dim..(i + 1) * dim], &index.users[7 * dim..8 * dim], f32::INFINITY), 0.0);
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
