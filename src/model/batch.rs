//! Training windows as tensors: which windows exist, and batches of them for the rollout.

use burn::tensor::{Device, Tensor, TensorData};

use super::ModelConfig;
use crate::data::extraction::Features;
use crate::data::windows::Series;

/// One batch of windows, each window t as the rollout needs it.
#[derive(Clone)]
pub struct Batch {
    /// User poses t−m+1 … t+l: [B, m + l, U].
    pub users: Tensor<3>,
    /// R_t: [B, R].
    pub seed: Tensor<2>,
    /// R̄_t = t+1 … t+n: [B, n, R].
    pub target: Tensor<3>,
    /// R̄_{t+l} = t+l+1 … t+l+n: [B, n, R] (the discriminator's real window).
    pub future: Tensor<3>,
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
                let [_, r] = self.seed.dims();
                let part = Batch {
                    users: cut3(&self.users),
                    seed: self.seed.clone().slice([start..end, 0..r]),
                    target: cut3(&self.target),
                    future: cut3(&self.future),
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

    /// The windows at `indices` (positions in this set) as tensors on `device`.
    pub fn batch(&self, indices: &[usize], device: &Device) -> Batch {
        let c = &self.config;
        let (m, n, l) = (c.windows.m, c.windows.n, c.variant.future_offset(&c.windows));
        let frames = m + l;
        let b = indices.len();
        let mut users = Vec::with_capacity(b * frames * c.user_dim);
        let mut seed = Vec::with_capacity(b * c.robot_dim);
        let mut target = Vec::with_capacity(b * n * c.robot_dim);
        let mut future = Vec::with_capacity(b * n * c.robot_dim);
        for &i in indices {
            let (s, t) = self.windows[i % self.windows.len()];
            let (s, t) = (&self.series[s as usize], t as usize);
            s.push_user_window(t + l, frames, &mut users);
            seed.extend_from_slice(s.robot_at(t as isize));
            s.push_robot_window(t, 0, n, &mut target);
            s.push_robot_window(t, l, n, &mut future);
        }
        Batch {
            users: Tensor::from_data(TensorData::new(users, [b, frames, c.user_dim]), device),
            seed: Tensor::from_data(TensorData::new(seed, [b, c.robot_dim]), device),
            target: Tensor::from_data(TensorData::new(target, [b, n, c.robot_dim]), device),
            future: Tensor::from_data(TensorData::new(future, [b, n, c.robot_dim]), device),
        }
    }
}
