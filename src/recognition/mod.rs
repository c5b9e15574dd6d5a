//! Is the reaction recognisable? Behaviour classes, a small behaviour classifier on burn
//! ([`classifier`]), and the measures of the reaction-generation literature computed in its
//! feature space (Guo et al.'s Action2Motion protocol): recognition accuracy, the confusion
//! matrix, FID, diversity and multimodality.

pub mod classifier;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::data::scenario::ScenarioId;
use crate::rng::Rng;

/// The responder's behaviour of a scenario, as a class name: bow (A001, A010), stare (A002,
/// A011), handshake (A005), hug (A006), block face (A008), the other known scenarios' own
/// words, and a scenario the project does not know is its own class (its ID), so any dataset
/// folder can be used.
pub fn class_of(scenario: ScenarioId) -> String {
    scenario.info().map(|i| i.behaviour.to_string()).unwrap_or_else(|| scenario.to_string())
}

/// Pairs drawn for diversity, as in Action2Motion (S_d = 200), and per class for
/// multimodality (S_l = 20).
pub const DIVERSITY_PAIRS: usize = 200;
pub const MULTIMODALITY_PAIRS: usize = 20;

/// What recognition says about one set of behaviours (a method's, or the ground truth's).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Recognition {
    /// Share of behaviours whose recognised class is their sample's.
    pub accuracy: f64,
    /// Fréchet distance between the features of these behaviours and the ground truth's
    /// (0 for the ground truth itself).
    pub fid: f64,
    /// Mean feature distance between random pairs of these behaviours ([`DIVERSITY_PAIRS`]
    /// pairs drawn with a fixed seed; fewer when there are fewer pairs).
    pub diversity: f64,
    /// Mean feature distance between random pairs within a class ([`MULTIMODALITY_PAIRS`] per
    /// class), averaged over the classes with two or more behaviours.
    pub multimodality: f64,
    /// Accuracy per true class.
    pub per_class: BTreeMap<String, f64>,
    /// Accuracy per scenario ID.
    pub per_scenario: BTreeMap<String, f64>,
    /// Confusion counts: `confusion[true][recognised]`.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    /// The number of behaviours scored.
    pub count: usize,
    /// 95 % bootstrap intervals of the accuracy and FID ([`crate::interval`]: redrawn within
    /// each scenario; FID redraws a behaviour together with its ground truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ci: Option<RecognitionIntervals>,
    /// The same for the accuracy of each scenario.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub per_scenario_ci: BTreeMap<String, crate::interval::Interval>,
}

/// `"ci": {"accuracy": [lo, hi], "FID": [lo, hi]}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecognitionIntervals {
    pub accuracy: crate::interval::Interval,
    #[serde(rename = "FID")]
    pub fid: crate::interval::Interval,
}

/// One scored behaviour: its sample's scenario, its true class, the recognised class and the
/// classifier's features.
#[derive(Clone, Debug)]
pub struct Recognised {
    pub scenario: ScenarioId,
    pub truth: String,
    pub class: String,
    pub confidence: f64,
    pub features: Vec<f64>,
}

impl Recognition {
    /// The measures of `items` against the ground truth's `reference` features.
    pub fn of(items: &[Recognised], reference: &[Vec<f64>]) -> Recognition {
        let count = items.len();
        let share = |hits: usize, n: usize| if n == 0 { f64::NAN } else { hits as f64 / n as f64 };
        let hits = items.iter().filter(|r| r.class == r.truth).count();
        let mut per_class: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        let mut per_scenario: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
        for r in items {
            let hit = (r.class == r.truth) as usize;
            let c = per_class.entry(r.truth.clone()).or_default();
            *c = (c.0 + hit, c.1 + 1);
            let s = per_scenario.entry(r.scenario.to_string()).or_default();
            *s = (s.0 + hit, s.1 + 1);
            *confusion.entry(r.truth.clone()).or_default().entry(r.class.clone()).or_default() += 1;
        }
        let features: Vec<Vec<f64>> = items.iter().map(|r| r.features.clone()).collect();
        let labels: Vec<&str> = items.iter().map(|r| r.truth.as_str()).collect();
        let (ci, per_scenario_ci) = intervals(items, &features, reference);
        Recognition {
            ci,
            per_scenario_ci,
            accuracy: share(hits, count),
            fid: fid(&features, reference),
            diversity: diversity(&features, DIVERSITY_PAIRS, 1),
            multimodality: multimodality(&features, &labels, MULTIMODALITY_PAIRS, 2),
            per_class: per_class.into_iter().map(|(k, (h, n))| (k, share(h, n))).collect(),
            per_scenario: per_scenario.into_iter().map(|(k, (h, n))| (k, share(h, n))).collect(),
            confusion,
            count,
        }
    }
}

/// The accuracy's and FID's intervals, overall and per scenario: behaviours are redrawn within
/// their scenario, each with its own ground truth (where `reference` pairs with `items`).
fn intervals(
    items: &[Recognised],
    features: &[Vec<f64>],
    reference: &[Vec<f64>],
) -> (Option<RecognitionIntervals>, BTreeMap<String, crate::interval::Interval>) {
    if items.is_empty() {
        return (None, BTreeMap::new());
    }
    let mut by: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, r) in items.iter().enumerate() {
        by.entry(r.scenario.to_string()).or_default().push(i);
    }
    let groups: Vec<&Vec<usize>> = by.values().collect();
    let sizes: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    let hit = |i: usize| (items[i].class == items[i].truth) as usize as f64;
    let paired = reference.len() == items.len();
    let [accuracy, fid_ci] = crate::interval::stratified::<2>(&sizes, 0xF1D, |picked| {
        let chosen: Vec<usize> = groups.iter().zip(picked).flat_map(|(g, p)| p.iter().map(|&k| g[k])).collect();
        let acc = chosen.iter().map(|&i| hit(i)).sum::<f64>() / chosen.len().max(1) as f64;
        let f: Vec<Vec<f64>> = chosen.iter().map(|&i| features[i].clone()).collect();
        let r: Vec<Vec<f64>> = if paired { chosen.iter().map(|&i| reference[i].clone()).collect() } else { reference.to_vec() };
        [acc, fid(&f, &r)]
    });
    let per = by
        .iter()
        .map(|(k, g)| {
            let [i] = crate::interval::stratified::<1>(&[g.len()], 0xACC, |p| {
                [p[0].iter().map(|&k| hit(g[k])).sum::<f64>() / p[0].len().max(1) as f64]
            });
            (k.clone(), i)
        })
        .collect();
    (Some(RecognitionIntervals { accuracy, fid: fid_ci }), per)
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// Mean distance between `pairs` random pairs of different items (seeded); NaN with fewer
/// than two items.
pub fn diversity(features: &[Vec<f64>], pairs: usize, seed: u64) -> f64 {
    let n = features.len();
    if n < 2 || pairs == 0 {
        return f64::NAN;
    }
    let mut rng = Rng::new(seed);
    let mut sum = 0.0;
    for _ in 0..pairs {
        let i = rng.below(n);
        let j = (i + 1 + rng.below(n - 1)) % n;
        sum += distance(&features[i], &features[j]);
    }
    sum / pairs as f64
}

/// [`diversity`] within each label, averaged over the labels with two or more items.
pub fn multimodality(features: &[Vec<f64>], labels: &[&str], pairs: usize, seed: u64) -> f64 {
    let mut groups: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    for (f, l) in features.iter().zip(labels) {
        groups.entry(l).or_default().push(f.clone());
    }
    let values: Vec<f64> =
        groups.values().filter(|g| g.len() >= 2).enumerate().map(|(k, g)| diversity(g, pairs, seed + k as u64)).collect();
    if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 }
}

/// Mean and covariance (divided by n − 1) of the rows.
fn gaussian(rows: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let (n, d) = (rows.len(), rows.first().map(Vec::len).unwrap_or(0));
    let mut mean = vec![0.0; d];
    for r in rows {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += v / n as f64;
        }
    }
    let mut cov = vec![0.0; d * d];
    for r in rows {
        for i in 0..d {
            for j in 0..d {
                cov[i * d + j] += (r[i] - mean[i]) * (r[j] - mean[j]);
            }
        }
    }
    let denom = (n.max(2) - 1) as f64;
    cov.iter_mut().for_each(|c| *c /= denom);
    (mean, cov)
}

/// Eigenvalues and eigenvectors (columns of `v`) of a symmetric d × d matrix, by cyclic Jacobi
/// rotations (d is the classifier's feature size: tens).
fn symmetric_eigen(mut a: Vec<f64>, d: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0; d * d];
    for i in 0..d {
        v[i * d + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 =
            (0..d).flat_map(|i| (0..d).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| a[i * d + j] * a[i * d + j]).sum();
        if off < 1e-22 {
            break;
        }
        for p in 0..d {
            for q in p + 1..d {
                let apq = a[p * d + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * d + q] - a[p * d + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..d {
                    let (akp, akq) = (a[k * d + p], a[k * d + q]);
                    a[k * d + p] = c * akp - s * akq;
                    a[k * d + q] = s * akp + c * akq;
                }
                for k in 0..d {
                    let (apk, aqk) = (a[p * d + k], a[q * d + k]);
                    a[p * d + k] = c * apk - s * aqk;
                    a[q * d + k] = s * apk + c * aqk;
                }
                for k in 0..d {
                    let (vkp, vkq) = (v[k * d + p], v[k * d + q]);
                    v[k * d + p] = c * vkp - s * vkq;
                    v[k * d + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..d).map(|i| a[i * d + i]).collect(), v)
}

/// The symmetric square root of a symmetric positive semi-definite matrix.
fn sqrt_psd(m: &[f64], d: usize) -> Vec<f64> {
    let (values, v) = symmetric_eigen(m.to_vec(), d);
    let mut out = vec![0.0; d * d];
    for (k, &l) in values.iter().enumerate() {
        let s = l.max(0.0).sqrt();
        for i in 0..d {
            for j in 0..d {
                out[i * d + j] += s * v[i * d + k] * v[j * d + k];
            }
        }
    }
    out
}

fn matmul(a: &[f64], b: &[f64], d: usize) -> Vec<f64> {
    let mut out = vec![0.0; d * d];
    for i in 0..d {
        for k in 0..d {
            let aik = a[i * d + k];
            for j in 0..d {
                out[i * d + j] += aik * b[k * d + j];
            }
        }
    }
    out
}

/// Fréchet distance between Gaussians fitted to two sets of features:
/// ‖μ₁ − μ₂‖² + Tr(Σ₁ + Σ₂ − 2 (Σ₁^½ Σ₂ Σ₁^½)^½). NaN when either set has fewer than two rows.
pub fn fid(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    if a.len() < 2 || b.len() < 2 {
        return f64::NAN;
    }
    let d = a[0].len();
    let (ma, ca) = gaussian(a);
    let (mb, cb) = gaussian(b);
    let mean_term: f64 = ma.iter().zip(&mb).map(|(x, y)| (x - y) * (x - y)).sum();
    let sa = sqrt_psd(&ca, d);
    let inner = matmul(&matmul(&sa, &cb, d), &sa, d);
    // Symmetrise against rounding before the square root.
    let inner: Vec<f64> = (0..d * d).map(|k| 0.5 * (inner[k] + inner[(k % d) * d + k / d])).collect();
    let cross = sqrt_psd(&inner, d);
    let trace = |m: &[f64]| (0..d).map(|i| m[i * d + i]).sum::<f64>();
    (mean_term + trace(&ca) + trace(&cb) - 2.0 * trace(&cross)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, d: usize, shift: f64, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = Rng::new(seed);
        (0..n).map(|_| (0..d).map(|k| rng.normal() * (1.0 + 0.2 * k as f64) + shift).collect()).collect()
    }

    #[test]
    fn fid_of_a_set_with_itself_is_zero_and_grows_with_a_shift() {
        let a = cloud(300, 6, 0.0, 1);
        assert!(fid(&a, &a).abs() < 1e-6, "{}", fid(&a, &a));
        let mut last = 0.0;
        for shift in [0.5, 1.0, 2.0] {
            let b: Vec<Vec<f64>> = a.iter().map(|r| r.iter().map(|v| v + shift).collect()).collect();
            let f = fid(&a, &b);
            // A pure shift of every coordinate: exactly d · shift².
            assert!((f - 6.0 * shift * shift).abs() < 1e-6, "shift {shift}: {f}");
            assert!(f > last);
            last = f;
        }
        // Another draw of the same distribution is near, a wider one is not.
        let c = cloud(300, 6, 0.0, 2);
        let wide: Vec<Vec<f64>> = c.iter().map(|r| r.iter().map(|v| 3.0 * v).collect()).collect();
        assert!(fid(&a, &c) < 0.5 && fid(&a, &wide) > 5.0, "{} {}", fid(&a, &c), fid(&a, &wide));
    }

    #[test]
    fn diversity_of_identical_behaviours_is_zero() {
        let same = vec![vec![0.3, -1.0, 2.0]; 10];
        assert_eq!(diversity(&same, 200, 1), 0.0);
        assert_eq!(multimodality(&same, &["bow"; 10], 20, 1), 0.0);
        let spread = cloud(50, 3, 0.0, 3);
        assert!(diversity(&spread, 200, 1) > 1.0);
    }

    #[test]
    fn the_confusion_matrix_and_the_shares_count_every_behaviour() {
        let item = |s: u16, class: &str| Recognised {
            scenario: ScenarioId(s),
            truth: class_of(ScenarioId(s)),
            class: class.into(),
            confidence: 0.9,
            features: vec![s as f64, 0.0],
        };
        let items = vec![item(1, "bow"), item(10, "bow"), item(10, "stare"), item(5, "handshake"), item(99, "A099")];
        let r = Recognition::of(&items, &[vec![0.0, 0.0], vec![1.0, 1.0]]);
        assert_eq!(r.count, 5);
        assert!((r.accuracy - 0.8).abs() < 1e-12);
        assert_eq!(r.per_class["bow"], 2.0 / 3.0);
        assert_eq!(r.per_scenario["A010"], 0.5);
        assert_eq!(r.confusion["bow"]["stare"], 1);
        assert_eq!(r.confusion.values().flat_map(|m| m.values()).sum::<usize>(), 5);
        assert_eq!(class_of(ScenarioId(99)), "A099");
        assert_eq!(class_of(ScenarioId(11)), "stare");
    }
}
