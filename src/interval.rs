//! Uncertainty of the evaluation's figures: 95 % bootstrap intervals over samples.
//!
//! A figure such as overall S1 is a mean over scenario rows of means over samples; which
//! samples a set happens to hold moves it. The bootstrap redraws the samples with replacement
//! *within each scenario* (so every resample has the scenario mix of the evaluated set, as the
//! overall row's mean of rows assumes), recomputes the figure, and reports the 2.5th and 97.5th
//! percentiles of [`RESAMPLES`] redraws. The draws are seeded: the same evaluation gives the
//! same intervals. Intervals say how far a figure would move on another set of the same size
//! from the same population; two methods evaluated on the same samples are also correlated, so
//! intervals that overlap do not prove two methods equal (docs/metrics.md).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// A confidence interval, `[low, high]`.
pub type Interval = [f64; 2];

/// Redraws per interval.
pub const RESAMPLES: usize = 1000;
/// The intervals' coverage.
pub const LEVEL: f64 = 0.95;

/// The intervals of one row's S1–S3 (`"ci": {"S1": [lo, hi], …}` in the JSON).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScoreIntervals {
    #[serde(rename = "S1")]
    pub s1: Interval,
    #[serde(rename = "S2")]
    pub s2: Interval,
    #[serde(rename = "S3")]
    pub s3: Interval,
}

/// Percentile intervals of `K` statistics over stratified redraws: `groups[g]` is the number
/// of items in group g; `stat` gets, per group, the indices of one redraw (with replacement,
/// as many as the group has) and returns the `K` figures. NaN where a group is empty or a
/// figure is not finite in most redraws.
pub fn stratified<const K: usize>(groups: &[usize], seed: u64, mut stat: impl FnMut(&[Vec<usize>]) -> [f64; K]) -> [Interval; K] {
    let mut rng = Rng::derive(seed, &[0xB007]);
    let mut draws: Vec<[f64; K]> = Vec::with_capacity(RESAMPLES);
    let mut picked: Vec<Vec<usize>> = groups.iter().map(|&n| Vec::with_capacity(n)).collect();
    for _ in 0..RESAMPLES {
        for (g, &n) in groups.iter().enumerate() {
            picked[g].clear();
            picked[g].extend((0..n).map(|_| rng.below(n)));
        }
        draws.push(stat(&picked));
    }
    std::array::from_fn(|k| percentiles(draws.iter().map(|d| d[k])))
}

/// The central [`LEVEL`] range of `values` (NaN when fewer than half are finite).
fn percentiles(values: impl Iterator<Item = f64>) -> Interval {
    let mut v: Vec<f64> = values.collect();
    let total = v.len();
    v.retain(|x| x.is_finite());
    if v.is_empty() || v.len() * 2 < total {
        return [f64::NAN, f64::NAN];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        // Linear interpolation between order statistics.
        let pos = q * (v.len() - 1) as f64;
        let (i, frac) = (pos.floor() as usize, pos.fract());
        let j = (i + 1).min(v.len() - 1);
        v[i] + frac * (v[j] - v[i])
    };
    let tail = (1.0 - LEVEL) / 2.0;
    [at(tail), at(1.0 - tail)]
}

/// S1–S3 intervals of a method: per scenario (redraws within it) and for the overall row (the
/// mean of scenario rows, redrawn within every scenario at once). `rows` holds each scenario's
/// per-sample (S1, S2, S3).
pub fn score_intervals(rows: &BTreeMap<String, Vec<[f64; 3]>>, seed: u64) -> (BTreeMap<String, ScoreIntervals>, ScoreIntervals) {
    let mean = |items: &[[f64; 3]], idx: &[usize], k: usize| idx.iter().map(|&i| items[i][k]).sum::<f64>() / idx.len().max(1) as f64;
    let to = |i: [Interval; 3]| ScoreIntervals { s1: i[0], s2: i[1], s3: i[2] };
    let per: BTreeMap<String, ScoreIntervals> = rows
        .iter()
        .map(|(name, items)| {
            let i = stratified::<3>(&[items.len()], seed, |p| std::array::from_fn(|k| mean(items, &p[0], k)));
            (name.clone(), to(i))
        })
        .collect();
    let groups: Vec<&Vec<[f64; 3]>> = rows.values().collect();
    let sizes: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    let overall = stratified::<3>(&sizes, seed, |p| {
        std::array::from_fn(|k| groups.iter().zip(p).map(|(g, idx)| mean(g, idx, k)).sum::<f64>() / groups.len().max(1) as f64)
    });
    (per, to(overall))
}

/// Whether two intervals share any value.
pub fn overlap(a: Interval, b: Interval) -> bool {
    a[0] <= b[1] && b[0] <= a[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_a_mean_holds_it_and_narrows_with_more_samples() {
        let mut rng = Rng::new(3);
        let mut widths = Vec::new();
        for n in [10usize, 40, 160] {
            let items: Vec<[f64; 3]> = (0..n).map(|_| [rng.normal(), 1.0 + rng.normal(), 5.0]).collect();
            let rows = BTreeMap::from([("A001".to_string(), items.clone())]);
            let (per, overall) = score_intervals(&rows, 1);
            let m = items.iter().map(|x| x[0]).sum::<f64>() / n as f64;
            let i = overall.s1;
            assert!(i[0] < m && m < i[1], "n {n}: {m} outside {i:?}");
            assert_eq!(per["A001"], overall, "one scenario: its row is the overall row");
            // A constant has a zero-width interval.
            assert_eq!(overall.s3, [5.0, 5.0]);
            widths.push(i[1] - i[0]);
        }
        // The width shrinks about as 1/√n (×2 per ×4 samples).
        assert!(widths[0] > 1.5 * widths[1] && widths[1] > 1.5 * widths[2], "{widths:?}");
    }

    #[test]
    fn the_interval_covers_the_true_mean_about_as_often_as_it_says() {
        // 200 sets of 30 draws from N(0, 1): the true mean 0 inside the interval ~95 % of the time.
        let mut rng = Rng::new(11);
        let mut hits = 0;
        for set in 0..200u64 {
            let items: Vec<[f64; 3]> = (0..30).map(|_| [rng.normal(), 0.0, 0.0]).collect();
            let (_, o) = score_intervals(&BTreeMap::from([("x".to_string(), items)]), set);
            hits += (o.s1[0] <= 0.0 && 0.0 <= o.s1[1]) as usize;
        }
        // The percentile bootstrap undercovers a little at n = 30; 88–99 % is its range here.
        assert!((176..=198).contains(&hits), "{hits} of 200");
    }

    #[test]
    fn stratified_redraws_keep_each_group_apart_and_are_repeatable() {
        // Two groups of constants: every redraw's mean of group means is the same.
        let groups = [vec![[1.0, 0.0, 0.0]; 5], vec![[3.0, 0.0, 0.0]; 50]];
        let rows: BTreeMap<String, Vec<[f64; 3]>> = groups.iter().enumerate().map(|(i, g)| (format!("g{i}"), g.clone())).collect();
        let (_, o) = score_intervals(&rows, 7);
        assert_eq!(o.s1, [2.0, 2.0], "stratified: the mean of rows never moves");
        assert_eq!(score_intervals(&rows, 7), score_intervals(&rows, 7));
        assert!(overlap([0.0, 1.0], [1.0, 2.0]) && !overlap([0.0, 1.0], [1.1, 2.0]) && overlap([0.0, 3.0], [1.0, 2.0]));
        // An empty group gives no interval, not a number.
        let i = stratified::<1>(&[0], 1, |p| [p[0].len() as f64 / 0.0 * 0.0]);
        assert!(i[0][0].is_nan());
    }
}
