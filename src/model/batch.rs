//! Training windows as tensors: which windows exist, and batches of them for the rollout.

use burn::tensor::{Device, Tensor, TensorData};

use super::ModelConfig;
use crate::data::extraction::Features;
use crate::data::scenario::ScenarioId;
use crate::data::windows::Series;
use crate::model::network::Generator;

/// One batch of windows, each window t as the rollout needs it.
#[derive(Clone)]
pub struct Batch {
    /// User poses t−m+1 … t+l: [B, m + l, U].
    pub users: Tensor<3>,
    /// R_{t−k} … R_t: [B, 1 + k, R], k = [`ModelConfig::seed_motion`] (0: the paper's R_t).
    pub seed: Tensor<3>,
    /// R̄_t = t+1 … t+n: [B, n, R].
    pub target: Tensor<3>,
    /// R̄_{t+l} = t+l+1 … t+l+n: [B, n, R] (the discriminator's real window).
    pub future: Tensor<3>,
    /// The scenario of each window's sample (what a term limited to some scenarios asks).
    pub scenarios: Vec<ScenarioId>,
}

/// Every window of a set of samples, in one encoding.
pub struct WindowSet {
    series: Vec<Series>,
    /// (series index, t).
    windows: Vec<(u32, u32)>,
    config: ModelConfig,
}

impl Batch {
    /// Windows in the batch.
    pub fn len(&self) -> usize {
        self.seed.dims()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Cuts the batch into at most `parts` consecutive shards of near-equal size, none smaller
    /// than [`MIN_SHARD`] windows (a batch that small stays whole); each with its row count.
    pub fn shards(self, parts: usize) -> Vec<(usize, Batch)> {
        let rows = self.len();
        let parts = parts.min(rows / MIN_SHARD).max(1);
        if parts == 1 {
            return vec![(rows, self)];
        }
        (0..parts)
            .map(|p| {
                let (start, end) = (p * rows / parts, (p + 1) * rows / parts);
                let cut3 = |t: &Tensor<3>| {
                    let [_, a, b] = t.dims();
                    t.clone().slice([start..end, 0..a, 0..b])
                };
                let part = Batch {
                    users: cut3(&self.users),
                    seed: cut3(&self.seed),
                    target: cut3(&self.target),
                    future: cut3(&self.future),
                    scenarios: self.scenarios[start..end].to_vec(),
                };
                (end - start, part)
            })
            .collect()
    }
}

/// The smallest shard a batch is cut into: below it, a thread's share of work is too small.
pub const MIN_SHARD: usize = 25;

impl WindowSet {
    pub fn new<'a>(samples: impl IntoIterator<Item = &'a Features>, config: &ModelConfig) -> WindowSet {
        let series: Vec<Series> =
            samples.into_iter().map(|f| Series::new(f, config.variant.user_encoding(), config.variant.robot_encoding())).collect();
        let mut windows = Vec::new();
        for (i, s) in series.iter().enumerate() {
            for t in 0..s.windows() {
                windows.push((i as u32, t as u32));
            }
        }
        WindowSet { series, windows, config: *config }
    }

    pub fn len(&self) -> usize {
        self.windows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.windows.is_empty()
    }

    pub fn samples(&self) -> usize {
        self.series.len()
    }

    /// The windows of an epoch before shuffling: every window once, those of a scenario in
    /// `repeats` (`A005` → 2) that many times, and those overlapping an annotated range of
    /// `focus` that many times more again (`focus.1` times), in order.
    pub fn epoch_windows(
        &self,
        repeats: &std::collections::BTreeMap<String, usize>,
        focus: Option<(&crate::model::training::FineTune, usize)>,
    ) -> Vec<usize> {
        let times: Vec<usize> = self.series.iter().map(|s| repeats.get(&s.id.scenario.to_string()).copied().unwrap_or(1)).collect();
        let names: Vec<String> = if focus.is_some() { self.series.iter().map(|s| s.id.to_string()).collect() } else { Vec::new() };
        let mut out = Vec::with_capacity(self.windows.len());
        for (i, &(series, t)) in self.windows.iter().enumerate() {
            let mut n = times[series as usize];
            if let Some((f, more)) = focus
                && self.overlaps(f, &names[series as usize], t as usize)
            {
                n *= more;
            }
            out.extend(std::iter::repeat_n(i, n));
        }
        out
    }

    /// How many windows overlap `focus`'s ranges, and how many of its ranges no window of this
    /// set overlaps (ranges of samples it does not hold).
    pub fn overlapping(&self, focus: &crate::model::training::FineTune) -> (usize, usize) {
        let names: Vec<String> = self.series.iter().map(|s| s.id.to_string()).collect();
        let windows = self.windows.iter().filter(|&&(s, t)| self.overlaps(focus, &names[s as usize], t as usize)).count();
        let unmatched = focus
            .ranges
            .iter()
            .filter(|r| {
                let one = crate::model::training::FineTune { ranges: vec![(*r).clone()], ..focus.clone() };
                !self.windows.iter().any(|&(s, t)| self.overlaps(&one, &names[s as usize], t as usize))
            })
            .count();
        (windows, unmatched)
    }

    /// Whether the window at `t` of `sample` overlaps a range: its loss reads robot frames
    /// t+1 ..= t+l+n (the current window's targets to the future window D judges).
    fn overlaps(&self, focus: &crate::model::training::FineTune, sample: &str, t: usize) -> bool {
        let reach = self.config.variant.future_offset(&self.config.windows) + self.config.windows.n;
        focus.overlaps(sample, t + 1, t + reach)
    }

    /// The windows at `indices` (positions in this set) as tensors on `device`.
    pub fn batch(&self, indices: &[usize], device: &Device) -> Batch {
        self.batch_with_seeds(indices, &[], None, device)
    }

    /// As [`WindowSet::batch`], but window `k`'s seed is chosen by `seeds[k]` (a missing entry
    /// is the ground truth R_t): an earlier ground-truth pose, or the pose a closed-loop
    /// rollout of the window's sample had reached at t (`rollouts`, from
    /// [`WindowSet::rollouts`]; without them the ground truth). Users, targets and futures
    /// stay those of the window. A seed that reads its motion holds the poses before it from
    /// the same source (the first pose before a sample's start).
    pub fn batch_with_seeds(&self, indices: &[usize], seeds: &[Seed], rollouts: Option<&[Vec<f32>]>, device: &Device) -> Batch {
        let c = &self.config;
        let (m, n, l) = (c.windows.m, c.windows.n, c.variant.future_offset(&c.windows));
        let frames = m + l;
        let b = indices.len();
        let depth = c.seed_depth();
        let mut users = Vec::with_capacity(b * frames * c.user_dim);
        let mut seed = Vec::with_capacity(b * depth * c.robot_dim);
        let mut target = Vec::with_capacity(b * n * c.robot_dim);
        let mut future = Vec::with_capacity(b * n * c.robot_dim);
        let mut scenarios = Vec::with_capacity(b);
        let r = c.robot_dim;
        for (k, &i) in indices.iter().enumerate() {
            let (si, t) = self.windows[i % self.windows.len()];
            let (s, t) = (&self.series[si as usize], t as usize);
            scenarios.push(s.id.scenario);
            s.push_user_window(t + l, frames, &mut users);
            for back in (0..depth as isize).rev() {
                let at = t as isize - back;
                match (seeds.get(k).copied().unwrap_or(Seed::Truth), rollouts) {
                    (Seed::Lag(lag), _) => seed.extend_from_slice(s.robot_at(at - lag as isize)),
                    (Seed::Rollout, Some(poses)) => {
                        let j = at.max(0) as usize;
                        seed.extend_from_slice(&poses[si as usize][j * r..(j + 1) * r])
                    }
                    _ => seed.extend_from_slice(s.robot_at(at)),
                }
            }
            s.push_robot_window(t, 0, n, &mut target);
            s.push_robot_window(t, l, n, &mut future);
        }
        Batch {
            users: Tensor::from_data(TensorData::new(users, [b, frames, c.user_dim]), device),
            seed: Tensor::from_data(TensorData::new(seed, [b, depth, c.robot_dim]), device),
            target: Tensor::from_data(TensorData::new(target, [b, n, c.robot_dim]), device),
            future: Tensor::from_data(TensorData::new(future, [b, n, c.robot_dim]), device),
            scenarios,
        }
    }

    /// Every sample of the set generated in closed loop by `g` on `device`, as in operation
    /// (SPEC §5) and as evaluation generates ([`Generator::generate_series`]): the first pose
    /// is the ground truth's, each next one the generator's step from the last m user poses
    /// and the previous pose as fed back (angles clamped into the limits); the poses are those
    /// fed back. A sampling generator reads `noise[i]` all through sample i (one draw per
    /// sample). One flat [len · R] vector per sample, in the set's order.
    pub fn rollouts(&self, g: &Generator, noise: &[Vec<f32>], device: &Device) -> Vec<Vec<f32>> {
        let encoding = self.config.variant.robot_encoding();
        let series: Vec<&Series> = self.series.iter().collect();
        let mut poses = g.generate_series(&self.config, &series, noise, device);
        for p in poses.iter_mut() {
            encoding.feed_back(p);
        }
        poses
    }
}

/// Where a training window's seed comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Seed {
    /// The ground truth R_t (the paper).
    Truth,
    /// The ground truth this many steps earlier, R_{t−k} (the first pose before the start).
    Lag(usize),
    /// The pose a closed-loop rollout of the sample had reached at t.
    Rollout,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::SynthConfig;
    use crate::data::{Dataset, ScenarioId};
    use crate::model::Variant;

    /// An epoch holds every window once and a repeated scenario's windows that many times,
    /// whatever the order of the samples.
    #[test]
    fn an_epoch_repeats_the_windows_of_the_scenarios_asked() {
        let config = SynthConfig::new(2, 1, vec![ScenarioId(1), ScenarioId(5)]);
        let ds = Dataset::synthetic(&config).unwrap();
        let set = WindowSet::new(ds.samples.iter().map(|s| &s.features), &ModelConfig::paper(Variant::Full));
        let handshakes: usize = ds.samples.iter().filter(|s| s.id.scenario == ScenarioId(5)).map(|s| s.features.len() - 1).sum();
        assert!(handshakes > 0 && handshakes < set.len());
        let once = set.epoch_windows(&Default::default(), None);
        assert_eq!(once, (0..set.len()).collect::<Vec<_>>());
        for times in [1, 3] {
            let epoch = set.epoch_windows(&[("A005".to_string(), times), ("A099".to_string(), 4)].into(), None);
            assert_eq!(epoch.len(), set.len() + (times - 1) * handshakes);
            let mut count = vec![0; set.len()];
            for &w in &epoch {
                count[w] += 1;
            }
            assert!(count.iter().all(|&c| c == 1 || c == times));
            assert_eq!(count.iter().filter(|&&c| c == times).count(), if times == 1 { set.len() } else { handshakes });
        }
    }

    /// A lagged seed is the pose that many steps earlier (the first pose before the start);
    /// users, targets and futures are those of the unlagged window.
    #[test]
    fn a_lagged_seed_is_an_earlier_pose_of_the_same_window() {
        let config = SynthConfig::new(3, 1, vec![ScenarioId(1)]);
        let ds = Dataset::synthetic(&config).unwrap();
        let model = ModelConfig::paper(Variant::Full);
        let set = WindowSet::new(ds.samples.iter().map(|s| &s.features), &model);
        let device = Device::flex();
        let values = |b: &Batch| {
            let v = |t: Tensor<3>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
            (b.seed.clone().into_data().iter::<f32>().collect::<Vec<f32>>(), v(b.users.clone()), v(b.target.clone()), v(b.future.clone()))
        };
        let indices: Vec<usize> = vec![0, 1, 2, 10, 25, 26];
        let lags = [2, 3, 0, 4, 1, 25];
        let seeds: Vec<Seed> = lags.iter().map(|&k| Seed::Lag(k)).collect();
        let plain = values(&set.batch(&indices, &device));
        let lagged = values(&set.batch_with_seeds(&indices, &seeds, None, &device));
        assert_eq!((&plain.1, &plain.2, &plain.3), (&lagged.1, &lagged.2, &lagged.3));
        let r = model.robot_dim;
        let seed_of = |t: usize| values(&set.batch(&[t], &device)).0;
        for (k, (&i, &lag)) in indices.iter().zip(&lags).enumerate() {
            assert_eq!(lagged.0[k * r..(k + 1) * r], seed_of(i.saturating_sub(lag))[..], "window {i} lag {lag}");
        }
        let moved = (0..indices.len()).filter(|k| lagged.0[k * r..(k + 1) * r] != plain.0[k * r..(k + 1) * r]).count();
        assert!(moved >= 3, "lags change seeds where the pose moved ({moved})");
        assert_eq!(set.batch_with_seeds(&indices, &[], None, &device).seed.into_data().iter::<f32>().collect::<Vec<f32>>(), plain.0);
    }

    /// A seed that reads its motion holds the k poses before R_t, oldest first, from the same
    /// source as R_t (the first pose repeated before a sample's start; a lag shifts them all).
    #[test]
    fn a_seed_with_motion_holds_the_poses_before_it() {
        let config = SynthConfig::new(3, 1, vec![ScenarioId(1)]);
        let ds = Dataset::synthetic(&config).unwrap();
        let plain = ModelConfig::paper(Variant::Full);
        let model = plain.with_seed_motion(3);
        let (one, four) = (
            WindowSet::new(ds.samples.iter().map(|s| &s.features), &plain),
            WindowSet::new(ds.samples.iter().map(|s| &s.features), &model),
        );
        let device = Device::flex();
        let r = model.robot_dim;
        let seed_of = |set: &WindowSet, t: usize, lag: usize| -> Vec<f32> {
            set.batch_with_seeds(&[t], &[Seed::Lag(lag)], None, &device).seed.into_data().iter::<f32>().collect()
        };
        for (t, lag) in [(0, 0), (1, 0), (2, 1), (10, 0), (30, 2)] {
            let deep = seed_of(&four, t, lag);
            assert_eq!(deep.len(), 4 * r);
            for back in 0..4 {
                let at = (t as isize - lag as isize - (3 - back as isize)).max(0) as usize;
                assert_eq!(deep[back * r..(back + 1) * r], seed_of(&one, at, 0)[..], "window {t} lag {lag}, pose {back}");
            }
        }
        let b = four.batch(&[5, 6], &device);
        assert_eq!(b.seed.dims(), [2, 4, r]);
    }

    /// The rollouts are the evaluation's closed-loop generation, equal to the host's one step
    /// at a time (an independent forward), and a rollout seed is the rollout's pose at t.
    #[test]
    fn rollouts_are_closed_loop_generation_and_seed_windows() {
        let config = SynthConfig::new(4, 1, vec![ScenarioId(1), ScenarioId(5)]);
        let ds = Dataset::synthetic(&config).unwrap();
        let model = ModelConfig::paper(Variant::Full);
        let device = Device::flex();
        let features: Vec<&Features> = ds.samples.iter().map(|s| &s.features).collect();
        let set = WindowSet::new(features.iter().copied(), &model);
        let g = crate::model::network::Generator::new(&model, &device);
        let rollouts = set.rollouts(&g, &[], &device);
        let generated = crate::generate::generate(&g, &model, &features, crate::generate::Draw::default(), &device, |_, _| {});
        let r = model.robot_dim;
        let mut moved = 0.0f32;
        for (poses, behaviour) in rollouts.iter().zip(&generated) {
            assert_eq!(poses.len(), behaviour.len() * r);
            for (t, a) in behaviour.angles.iter().enumerate() {
                for (k, (x, y)) in poses[t * r..(t + 1) * r].iter().zip(a.scaled()).enumerate() {
                    assert!((x - y).abs() < 1e-4, "frame {t}: rollout {x} vs generation {y}");
                    moved = moved.max((x - poses[k]).abs());
                }
            }
        }
        assert!(moved > 1e-3, "an untrained generator moves away from the first pose ({moved})");
        let host = crate::model::host::HostGenerator::new(&g);
        let (s, m) = (&set.series[0], model.windows.m);
        let mut prev = s.robot_at(0).to_vec();
        let mut users = Vec::new();
        for t in 0..s.len - 1 {
            users.clear();
            s.push_user_window(t, m, &mut users);
            let mut y = host.step(&users, &prev, &[]);
            crate::data::windows::RobotEncoding::Angles.feed_back(&mut y);
            for (x, y) in rollouts[0][(t + 1) * r..(t + 2) * r].iter().zip(&y) {
                assert!((x - y).abs() < 1e-4, "frame {}: batched {x} vs host step {y}", t + 1);
            }
            prev = y;
        }
        // Window 7 of the first sample, seeded from its rollout.
        let b = set.batch_with_seeds(&[7], &[Seed::Rollout], Some(&rollouts), &device);
        assert_eq!(b.seed.into_data().iter::<f32>().collect::<Vec<f32>>(), rollouts[0][7 * r..8 * r]);
    }
}
