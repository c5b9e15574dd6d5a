//! The figures of behaviours that are draws of many (a generator that samples, the
//! mean-plus-noise control): K draws per sample judged by a proper score, the energy score in
//! metres ([`metrics::energy_score`]), with how far the draws spread, S1–S3 of a single draw and
//! of the K draws' mean, and (with [`super::add_recognition`]) recognition and FID over every
//! draw. A deterministic method has one behaviour per input: its energy score is its error and
//! its spread 0, so every method is on the same scale.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::report::{Estimate, INTERVAL_SEED, MethodReport, MethodSampling, SampleDraws, SamplingReport, ScenarioSampling};
use crate::data::scenario::ScenarioId;
use crate::generate::Behaviour;
use crate::generate::baselines::Baseline;
use crate::metrics::{self, Errors, Scores};
use crate::robot::{ANGLES, PepperAngles};

/// Draws per sample `behave eval` makes of a generator that samples when `--samples` is not
/// given.
pub const DEFAULT_SAMPLES: usize = 8;

/// Which draws an evaluation makes: draws 0..samples under `seed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DrawPlan {
    pub seed: u64,
    pub samples: usize,
}

impl Default for DrawPlan {
    fn default() -> Self {
        DrawPlan { seed: 0, samples: 1 }
    }
}

impl DrawPlan {
    /// The draws a method makes under this plan: all of them where it samples, else one.
    pub fn for_method(&self, samples: bool) -> usize {
        if samples { self.samples.max(1) } else { 1 }
    }
}

/// Per sample: its scenario, energy score and spread; summarised per scenario and overall.
fn summarise(rows: &[(String, f64, f64)], samples: usize) -> MethodSampling {
    let mut by: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for (scenario, es, spread) in rows {
        by.entry(scenario.clone()).or_default().push((*es, *spread));
    }
    let mean = |v: &[(f64, f64)], idx: &[usize], k: usize| {
        idx.iter().map(|&i| if k == 0 { v[i].0 } else { v[i].1 }).sum::<f64>() / idx.len().max(1) as f64
    };
    let scenarios: BTreeMap<String, ScenarioSampling> = by
        .iter()
        .map(|(k, v)| {
            let idx: Vec<usize> = (0..v.len()).collect();
            let [es, sp] = crate::interval::stratified::<2>(&[v.len()], INTERVAL_SEED, |p| [mean(v, &p[0], 0), mean(v, &p[0], 1)]);
            let row = ScenarioSampling {
                energy_score: Estimate { value: mean(v, &idx, 0), ci: es },
                spread: Estimate { value: mean(v, &idx, 1), ci: sp },
                count: v.len(),
            };
            (k.clone(), row)
        })
        .collect();
    let groups: Vec<&Vec<(f64, f64)>> = by.values().collect();
    let sizes: Vec<usize> = groups.iter().map(|g| g.len()).collect();
    let of_rows = |k: usize, picked: Option<&[Vec<usize>]>| -> f64 {
        let n = groups.len().max(1) as f64;
        groups
            .iter()
            .enumerate()
            .map(|(g, v)| match picked {
                Some(p) => mean(v, &p[g], k),
                None => mean(v, &(0..v.len()).collect::<Vec<_>>(), k),
            })
            .sum::<f64>()
            / n
    };
    let [es, sp] = crate::interval::stratified::<2>(&sizes, INTERVAL_SEED, |p| [of_rows(0, Some(p)), of_rows(1, Some(p))]);
    MethodSampling {
        samples,
        energy_score: Estimate { value: of_rows(0, None), ci: es },
        spread: Estimate { value: of_rows(1, None), ci: sp },
        scenarios,
        recognition: None,
    }
}

/// The energy score and spread of `draws` of one sample against its ground truth.
fn proper(truth: &Behaviour, draws: &[&Behaviour]) -> (f64, f64) {
    let d: Vec<&[crate::robot::kinematics::UpperBody]> = draws.iter().map(|b| b.positions.as_slice()).collect();
    (metrics::energy_score(&truth.positions, &d), metrics::spread(&d))
}

/// The mean of several draws: their angles averaged frame by frame.
pub fn draw_mean(draws: &[&Behaviour]) -> Behaviour {
    let len = draws.iter().map(|b| b.len()).min().unwrap_or(0);
    let k = draws.len().max(1) as f64;
    Behaviour::from_raw_angles((0..len).map(|t| {
        let mut p = PepperAngles::default();
        for b in draws {
            for a in 0..ANGLES {
                p.0[a] += b.angles[t].0[a] / k;
            }
        }
        p
    }))
}

/// Each draw scored against `truth`, averaged ([`mean_scores`]); None where none can be scored.
fn draw_scores(truth: &Behaviour, draws: &[&Behaviour]) -> Option<Scores> {
    let scores: Vec<Scores> = draws.iter().filter_map(|b| metrics::score(&truth.trajectory(), &b.trajectory()).ok()).collect();
    (!scores.is_empty()).then(|| mean_scores(&scores))
}

/// One sample's scores over its draws: the errors averaged, the first draw's key pose.
fn mean_scores(all: &[Scores]) -> Scores {
    let first = all[0];
    let jerks: Vec<f64> = all.iter().filter_map(|s| s.jerk_gen).collect();
    Scores {
        errors: Errors::mean(all.iter().map(|s| &s.errors)),
        jerk_gen: (!jerks.is_empty()).then(|| jerks.iter().sum::<f64>() / jerks.len() as f64),
        ..first
    }
}

/// One evaluated sample as the sampling figures read it.
pub struct Drawn<'a> {
    pub scenario: ScenarioId,
    pub truth: &'a Behaviour,
    /// The model's draws (its one behaviour for a deterministic generator).
    pub model: Vec<&'a Behaviour>,
    /// Each baseline's draws (its one behaviour for a deterministic baseline).
    pub baselines: Vec<(Baseline, Vec<&'a Behaviour>)>,
}

/// One sample's [`SampleDraws`] (None for fewer than two draws).
pub fn sample_draws(truth: &Behaviour, draws: &[&Behaviour]) -> Option<SampleDraws> {
    if draws.len() < 2 {
        return None;
    }
    let m = draw_scores(truth, draws)?;
    let (energy_score, spread) = proper(truth, draws);
    Some(SampleDraws { samples: draws.len(), s: [m.s1, m.s2, m.s3], spread, energy_score })
}

/// The sampling figures of an evaluation's samples (recognition is added by
/// [`super::add_recognition`]): the model's (`model_samples` draws a sample) and those of each
/// of `baselines`.
pub fn report(rows: &[Drawn<'_>], plan: DrawPlan, model_samples: usize, baselines: &[Baseline]) -> SamplingReport {
    let mut model_rows = Vec::with_capacity(rows.len());
    let (mut per_draw, mut of_mean) = (Vec::new(), Vec::new());
    for r in rows {
        let (es, sp) = proper(r.truth, &r.model);
        model_rows.push((r.scenario.to_string(), es, sp));
        if let Some(s) = draw_scores(r.truth, &r.model) {
            per_draw.push((r.scenario, s));
        }
        let mean = draw_mean(&r.model);
        if let Ok(s) = metrics::score(&r.truth.trajectory(), &mean.trajectory()) {
            of_mean.push((r.scenario, s));
        }
    }
    let mut methods = BTreeMap::new();
    for &b in baselines {
        let scored: Vec<(String, f64, f64)> = rows
            .iter()
            .filter_map(|r| {
                let draws = &r.baselines.iter().find(|(x, _)| *x == b)?.1;
                let (es, sp) = proper(r.truth, draws);
                Some((r.scenario.to_string(), es, sp))
            })
            .collect();
        methods.insert(b.name().to_string(), summarise(&scored, plan.for_method(b.samples())));
    }
    SamplingReport {
        seed: plan.seed,
        model: summarise(&model_rows, model_samples),
        responder_spread: None,
        baselines: methods,
        per_draw: MethodReport::from_scores(per_draw.iter().map(|(k, s)| (*k, s))),
        draw_mean: MethodReport::from_scores(of_mean.iter().map(|(k, s)| (*k, s))),
    }
}

/// The draws of a sampling baseline for one sample (draw 0 first), where the plan asks for
/// more than one.
pub(super) fn baseline_draws(
    fitted: &crate::generate::baselines::Baselines,
    which: &[Baseline],
    f: &crate::data::extraction::Features,
    plan: DrawPlan,
) -> Vec<(Baseline, Vec<Behaviour>)> {
    which
        .iter()
        .filter(|b| b.samples() && plan.samples > 1)
        .map(|&b| (b, (0..plan.samples as u64).map(|k| fitted.mean_plus_noise(f, plan.seed, k)).collect()))
        .collect()
}
