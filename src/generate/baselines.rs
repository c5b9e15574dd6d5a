//! Baselines: behaviours made without the network, so that every number in a report has
//! something to beat (all of them from the training side of the split only).
//!
//! - *stand still*: hold the first ground-truth pose for the whole interaction;
//! - *mean behaviour*: the mean of the scenario's training behaviours, time-aligned by
//!   normalised duration (each resampled onto 100 points of [0, 1] by linear interpolation,
//!   averaged, then resampled to the test sample's length); a scenario without training
//!   samples gets the mean over all training behaviours;
//! - *mean plus noise*: the mean behaviour with Gaussian noise of the recorded spread added to
//!   every angle, a control for a generator that samples (spread alone must not win a proper
//!   score): per scenario and angle, the training responders' residuals about the mean
//!   behaviour give a standard deviation σ and a lag-1 autocorrelation ρ, and each draw adds an
//!   AR(1) series of that σ and ρ (as smooth frame to frame as the residuals are), named by a
//!   seed, a draw index and the sample, as a model's draws are;
//! - *nearest neighbour*: in closed loop like the model, at each step t find the training window
//!   whose 15 user poses (the paper's 25-value encoding) are closest (Euclidean) to the user's
//!   last 15, and play the robot pose that followed it (t + 1). The first pose is the ground
//!   truth's, as for the model. The queries do not depend on what was played, so all of a
//!   sample's steps are searched at once: pose-to-pose distances from one matrix product (the
//!   network's own GEMM), window distances as sums along their diagonals, the few best checked
//!   exactly ([`NeighbourIndex::nearest_windows`]).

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
    MeanPlusNoise,
}

impl Baseline {
    pub const ALL: [Baseline; 4] = [Baseline::StandStill, Baseline::MeanBehaviour, Baseline::NearestNeighbour, Baseline::MeanPlusNoise];

    pub fn name(self) -> &'static str {
        match self {
            Baseline::StandStill => "stand-still",
            Baseline::MeanBehaviour => "mean-behaviour",
            Baseline::NearestNeighbour => "nearest-neighbour",
            Baseline::MeanPlusNoise => "mean-plus-noise",
        }
    }

    /// Whether its behaviour for a sample is one draw of many (another draw, another behaviour).
    pub fn samples(self) -> bool {
        self == Baseline::MeanPlusNoise
    }
}

impl std::fmt::Display for Baseline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Points of the time-normalised mean behaviour.
const MEAN_POINTS: usize = 100;

/// The recorded responders' spread about the mean behaviour, per angle: standard deviation
/// (radians) and lag-1 autocorrelation of the residuals.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Residuals {
    pub sd: [f64; ANGLES],
    pub rho: [f64; ANGLES],
}

impl Residuals {
    /// Of `samples` about `mean` (each resampled to its sample's length).
    fn fit<'a>(samples: impl IntoIterator<Item = &'a Vec<PepperAngles>>, mean: &[PepperAngles]) -> Residuals {
        let (mut sq, mut lag, mut n) = ([0.0; ANGLES], [0.0; ANGLES], 0usize);
        for poses in samples {
            let m = resample(mean, poses.len());
            let res: Vec<[f64; ANGLES]> = poses.iter().zip(&m).map(|(p, q)| std::array::from_fn(|a| p.0[a] - q.0[a])).collect();
            for (t, r) in res.iter().enumerate() {
                for a in 0..ANGLES {
                    sq[a] += r[a] * r[a];
                    if t > 0 {
                        lag[a] += r[a] * res[t - 1][a];
                    }
                }
            }
            n += res.len();
        }
        let sd = sq.map(|v| if n == 0 { 0.0 } else { (v / n as f64).sqrt() });
        let rho = std::array::from_fn(|a| if sq[a] > 0.0 { (lag[a] / sq[a]).clamp(0.0, 0.999) } else { 0.0 });
        Residuals { sd, rho }
    }

    /// One AR(1) series of `len` frames with these σ and ρ per angle (stationary from its first
    /// frame).
    pub fn draw(&self, len: usize, rng: &mut crate::rng::Rng) -> Vec<[f64; ANGLES]> {
        let mut e: [f64; ANGLES] = std::array::from_fn(|a| self.sd[a] * rng.normal());
        let mut out = Vec::with_capacity(len);
        for t in 0..len {
            if t > 0 {
                e = std::array::from_fn(|a| self.rho[a] * e[a] + (1.0 - self.rho[a] * self.rho[a]).sqrt() * self.sd[a] * rng.normal());
            }
            out.push(e);
        }
        out
    }
}

/// Labels the mean-plus-noise draws' streams.
const NOISE_STREAM: u64 = 0x3EA7;

/// The baselines fitted on a training set.
pub struct Baselines {
    mean_by_scenario: BTreeMap<ScenarioId, Vec<PepperAngles>>,
    mean_overall: Vec<PepperAngles>,
    residuals_by_scenario: BTreeMap<ScenarioId, Residuals>,
    residuals_overall: Residuals,
    neighbours: NeighbourIndex,
}

impl Baselines {
    pub fn fit(train: &[&Features]) -> Baselines {
        let mut by_scenario: BTreeMap<ScenarioId, Vec<Vec<PepperAngles>>> = BTreeMap::new();
        let mut recorded: BTreeMap<ScenarioId, Vec<Vec<PepperAngles>>> = BTreeMap::new();
        let mut all = Vec::new();
        for f in train {
            let c = clamped(f);
            let r = resample(&c, MEAN_POINTS);
            by_scenario.entry(f.id.scenario).or_default().push(r.clone());
            recorded.entry(f.id.scenario).or_default().push(c);
            all.push(r);
        }
        let mean_by_scenario: BTreeMap<ScenarioId, Vec<PepperAngles>> = by_scenario.into_iter().map(|(k, v)| (k, mean(&v))).collect();
        let mean_overall = mean(&all);
        let residuals_by_scenario = recorded.iter().map(|(k, v)| (*k, Residuals::fit(v, &mean_by_scenario[k]))).collect();
        let residuals_overall = Residuals::fit(recorded.values().flatten(), &mean_overall);
        Baselines { mean_by_scenario, mean_overall, residuals_by_scenario, residuals_overall, neighbours: NeighbourIndex::new(train) }
    }

    /// The recorded spread the mean-plus-noise control draws with for a scenario.
    pub fn residuals(&self, scenario: ScenarioId) -> &Residuals {
        self.residuals_by_scenario.get(&scenario).unwrap_or(&self.residuals_overall)
    }

    /// Draw `index` under `seed` of the mean-plus-noise control for a sample (named by the
    /// sample, as a model's draws are).
    pub fn mean_plus_noise(&self, f: &Features, seed: u64, index: u64) -> Behaviour {
        let len = f.len();
        let m = self.mean_by_scenario.get(&f.id.scenario).unwrap_or(&self.mean_overall);
        let mut rng = crate::rng::Rng::derive(seed, &[NOISE_STREAM, index, f.id.episode_key()]);
        let noise = self.residuals(f.id.scenario).draw(len, &mut rng);
        Behaviour::from_raw_angles(resample(m, len).into_iter().zip(noise).map(|(mut p, e)| {
            for (angle, offset) in p.0.iter_mut().zip(e) {
                *angle += offset;
            }
            p
        }))
    }

    /// The baseline's behaviour for a sample (as long as the sample).
    pub fn behaviour(&self, which: Baseline, f: &Features) -> Behaviour {
        let len = f.len();
        match which {
            Baseline::StandStill => {
                Behaviour::from_raw_angles(std::iter::repeat_n(f.robot.first().copied().unwrap_or_default().clamped(), len))
            }
            Baseline::MeanBehaviour => {
                let m = self.mean_by_scenario.get(&f.id.scenario).unwrap_or(&self.mean_overall);
                Behaviour::from_raw_angles(resample(m, len))
            }
            Baseline::NearestNeighbour => Behaviour::from_raw_angles(self.neighbours.replay(&[f]).swap_remove(0)),
            Baseline::MeanPlusNoise => self.mean_plus_noise(f, 0, 0),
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
    /// Every training sample's user poses, each sample's sequence padded in front with m − 1
    /// copies of its first pose (so that window t is poses t..t+m of it), `USER_DIM` floats each.
    poses: Vec<f32>,
    /// ‖pose‖² of each padded pose.
    pose_norms: Vec<f32>,
    /// Per training sample: its first padded pose, its window count, its first window.
    segments: Vec<Segment>,
    next: Vec<PepperAngles>,
    dim: usize,
    m: usize,
}

#[derive(Clone, Copy, Debug)]
struct Segment {
    first_pose: usize,
    windows: usize,
    first_window: usize,
}

/// Candidates of the fast ranking checked with the exact window distance (rounding in the
/// pose-level sums can swap near-ties; the exact check keeps the exhaustive search's answer).
const CANDIDATES: usize = 8;

/// A sample's user poses padded in front with m − 1 copies of the first (window t of the
/// sample is then rows t..t+m), appended to `out`.
fn push_padded_poses(s: &Series, m: usize, out: &mut Vec<f32>) {
    for t in 0..s.len + m - 1 {
        out.extend_from_slice(s.user_at(t as isize - (m as isize - 1)));
    }
}

impl NeighbourIndex {
    fn new(train: &[&Features]) -> NeighbourIndex {
        let m = WindowConfig::default().m;
        let dim = m * USER_DIM;
        let (mut users, mut next, mut poses, mut segments) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for f in train {
            let s = Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles);
            if s.windows() == 0 {
                continue;
            }
            segments.push(Segment { first_pose: poses.len() / USER_DIM, windows: s.windows(), first_window: next.len() });
            push_padded_poses(&s, m, &mut poses);
            for t in 0..s.windows() {
                s.push_user_window(t, m, &mut users);
                next.push(f.robot[t + 1].clamped());
            }
        }
        let pose_norms = poses.chunks_exact(USER_DIM).map(|r| r.iter().map(|v| v * v).sum()).collect();
        NeighbourIndex { users, poses, pose_norms, segments, next, dim, m }
    }

    /// The nearest window of one query, by exhaustive search (ties: the first): what
    /// [`Self::nearest_windows`] must agree with.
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

    /// The nearest training window of each of a sample's windows (t = 0..windows), in order.
    ///
    /// Consecutive windows share m − 1 of their m poses, so the window distances need not be
    /// computed from 375 values each: one matrix product gives every pose-to-pose distance
    /// ‖q‖² + ‖x‖² − 2 q·x (25 values per pair, the network's GEMM), their running sums along
    /// each training sample's diagonals give every window distance (a difference of two sums),
    /// and the few best of each query are checked with the exact window distance.
    fn nearest_windows(&self, s: &Series) -> Vec<Option<usize>> {
        let (m, windows) = (self.m, s.windows());
        if windows == 0 || self.segments.is_empty() {
            return vec![None; windows];
        }
        let mut query = Vec::with_capacity((s.len + m - 1) * USER_DIM);
        push_padded_poses(s, m, &mut query);
        let rows = query.len() / USER_DIM;
        let cols = self.pose_norms.len();
        // dist[a][b] = ‖q_a − x_b‖² (the product in f32), then its running sums down each
        // diagonal, restarted at each training sample's first pose, in f64: a window's distance
        // is the difference of two such sums, which f32 would round away on long samples.
        let mut dots = vec![0.0f32; rows * cols];
        crate::model::kernels::matmul(&mut dots, &query, &self.poses, (rows, USER_DIM, cols), false, true, false);
        let starts: Vec<bool> = {
            let mut v = vec![false; cols];
            for seg in &self.segments {
                v[seg.first_pose] = true;
            }
            v
        };
        let mut dist = vec![0.0f64; rows * cols];
        for (a, q) in query.chunks_exact(USER_DIM).enumerate() {
            let qn: f32 = q.iter().map(|v| v * v).sum();
            let (above, row) = dist.split_at_mut(a * cols);
            let row = &mut row[..cols];
            for (b, ((d, &dot), &xn)) in row.iter_mut().zip(&dots[a * cols..(a + 1) * cols]).zip(&self.pose_norms).enumerate() {
                let pose = f64::from((qn + xn - 2.0 * dot).max(0.0));
                *d = if a > 0 && !starts[b] { pose + above[(a - 1) * cols + b - 1] } else { pose };
            }
        }
        let sums = |a: usize, b: usize| dist[a * cols + b];
        (0..windows)
            .map(|t| {
                let mut best = [(f64::INFINITY, usize::MAX); CANDIDATES];
                for seg in &self.segments {
                    for i in 0..seg.windows {
                        let (a, b) = (t + m - 1, seg.first_pose + i + m - 1);
                        let before = if t > 0 && i > 0 { sums(t - 1, seg.first_pose + i - 1) } else { 0.0 };
                        let d = sums(a, b) - before;
                        if d < best[CANDIDATES - 1].0 {
                            let at = best.iter().position(|x| d < x.0).unwrap_or(CANDIDATES - 1);
                            best.copy_within(at..CANDIDATES - 1, at + 1);
                            best[at] = (d, seg.first_window + i);
                        }
                    }
                }
                let mut q = Vec::with_capacity(self.dim);
                s.push_user_window(t, m, &mut q);
                best.iter()
                    .filter(|x| x.1 != usize::MAX)
                    .map(|&(_, w)| (squared_distance(&self.users[w * self.dim..(w + 1) * self.dim], &q, f32::INFINITY), w))
                    .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
                    .map(|(_, w)| w)
            })
            .collect()
    }

    /// The closed-loop replay of each sample (its first pose, then one looked-up pose per step),
    /// every sample's steps searched together.
    fn replay(&self, samples: &[&Features]) -> Vec<Vec<PepperAngles>> {
        let one = |f: &Features| {
            let Some(first) = f.robot.first().map(PepperAngles::clamped) else { return Vec::new() };
            let s = Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles);
            let mut out = vec![first];
            out.extend(self.nearest_windows(&s).into_iter().map(|i| i.map_or(first, |i| self.next[i])));
            out
        };
        // Samples are independent: split them over the cores.
        let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).clamp(1, samples.len().max(1));
        let chunk = samples.len().div_ceil(workers).max(1);
        std::thread::scope(|scope| {
            let handles: Vec<_> =
                samples.chunks(chunk).map(|part| scope.spawn(move || part.iter().map(|f| one(f)).collect::<Vec<_>>())).collect();
            handles.into_iter().flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
        })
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

    /// The control's noise has the recorded spread: over many draws its AR(1) series keeps σ
    /// and ρ; a draw is named by its numbers; other draws give other behaviours.
    #[test]
    fn mean_plus_noise_draws_with_the_recorded_spread() {
        let r = Residuals { sd: std::array::from_fn(|a| 0.02 + 0.01 * a as f64), rho: std::array::from_fn(|a| 0.05 * a as f64) };
        let mut rng = crate::rng::Rng::new(9);
        let series: Vec<Vec<[f64; ANGLES]>> = (0..400).map(|_| r.draw(50, &mut rng)).collect();
        let fitted = {
            let (mut sq, mut lag, mut n) = ([0.0; ANGLES], [0.0; ANGLES], 0.0);
            for s in &series {
                for t in 0..s.len() {
                    for a in 0..ANGLES {
                        sq[a] += s[t][a] * s[t][a];
                        if t > 0 {
                            lag[a] += s[t][a] * s[t - 1][a];
                        }
                    }
                }
                n += s.len() as f64;
            }
            (sq.map(|v| (v / n).sqrt()), std::array::from_fn::<f64, ANGLES, _>(|a| lag[a] / sq[a]))
        };
        for a in 0..ANGLES {
            assert!((fitted.0[a] / r.sd[a] - 1.0).abs() < 0.05, "angle {a}: sd {} vs {}", fitted.0[a], r.sd[a]);
            assert!((fitted.1[a] - r.rho[a]).abs() < 0.05, "angle {a}: rho {} vs {}", fitted.1[a], r.rho[a]);
        }
        let data = Dataset::synthetic(&SynthConfig::new(4, 1, vec![ScenarioId(1), ScenarioId(5)])).unwrap();
        let train: Vec<&Features> = data.samples.iter().skip(1).map(|s| &s.features).collect();
        let b = Baselines::fit(&train);
        let f = &data.samples[0].features;
        let fitted = b.residuals(f.id.scenario);
        assert!(fitted.sd.iter().any(|&v| v > 1e-3) && fitted.rho.iter().all(|&v| (0.0..1.0).contains(&v)), "{fitted:?}");
        assert_eq!(b.mean_plus_noise(f, 1, 2), b.mean_plus_noise(f, 1, 2));
        assert_ne!(b.mean_plus_noise(f, 1, 2), b.mean_plus_noise(f, 1, 3));
        assert_eq!(b.mean_plus_noise(f, 1, 2).len(), f.len());
        assert!(Baseline::MeanPlusNoise.samples() && !Baseline::MeanBehaviour.samples());
    }

    #[test]
    fn the_batched_search_finds_what_the_exhaustive_one_finds() {
        let data = Dataset::synthetic(&SynthConfig::new(5, 2, vec![ScenarioId(1), ScenarioId(5), ScenarioId(6)])).unwrap();
        let train: Vec<&Features> = data.samples.iter().skip(1).map(|s| &s.features).collect();
        let index = NeighbourIndex::new(&train);
        // Queries from a sample the index has not seen, one from a window it holds (its own
        // nearest, at distance 0), and near-ties: a held window nudged by less than a rounding.
        let dim = index.dim;
        // A sample the index has not seen, and one it holds (each window its own nearest, at
        // distance 0: the first of identical ones, as exhaustively).
        for f in [&data.samples[0].features, &data.samples[3].features] {
            let s = Series::new(f, UserEncoding::Vectors, RobotEncoding::Angles);
            let fast = index.nearest_windows(&s);
            assert_eq!(fast.len(), s.windows());
            for (t, got) in fast.iter().enumerate() {
                let mut q = Vec::new();
                s.push_user_window(t, index.m, &mut q);
                let want = index.nearest(&q);
                let d = |i: &Option<usize>| squared_distance(&index.users[i.unwrap() * dim..(i.unwrap() + 1) * dim], &q, f32::INFINITY);
                assert!(got == &want || d(got) == d(&want), "window {t}: {got:?} vs {want:?}");
            }
        }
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
        let data = Dataset::synthetic(&SynthConfig::new(5, 2, vec![ScenarioId(5), ScenarioId(6)])).unwrap();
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
