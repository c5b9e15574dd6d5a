//! Evaluation of a generator on a dataset the way the paper reports it (§4.2–4.3, SPEC §6):
//! closed-loop generation for every sample of a split, the metrics against the ground truth,
//! per-scenario means in the layout of the paper's Table 3 with an overall row (the mean of the
//! scenario rows, as the paper's), the same for each baseline, and per-sample results.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::recognition::classifier::Classifier;
use crate::recognition::{Recognised, Recognition};

use crate::data::Dataset;
use crate::data::extraction::Features;
use crate::data::scenario::ScenarioId;
use crate::data::windows::SplitSide;
use crate::generate::baselines::{Baseline, Baselines};
use crate::generate::{self, Behaviour};
use crate::metrics::{self, Scores, Summary};
use crate::model::ModelConfig;
use crate::model::network::Generator;

mod report;
pub mod sampling;
mod tables;
pub use report::{CheckpointInfo, MethodReport, Report, SampleReport, SamplingReport};
pub use sampling::DrawPlan;
pub use tables::{write_csv, write_tables};

/// Which samples to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SplitChoice {
    Test,
    Validation,
    Train,
    All,
}

impl SplitChoice {
    pub fn name(self) -> &'static str {
        match self {
            SplitChoice::Test => "test",
            SplitChoice::Validation => "validation",
            SplitChoice::Train => "train",
            SplitChoice::All => "all",
        }
    }

    pub fn admits(self, side: SplitSide) -> bool {
        match self {
            SplitChoice::All => true,
            SplitChoice::Test => side == SplitSide::Test,
            SplitChoice::Validation => side == SplitSide::Validation,
            SplitChoice::Train => side == SplitSide::Train,
        }
    }
}

/// What to evaluate on.
pub struct EvalRequest<'a> {
    pub dataset: &'a Dataset,
    pub split: SplitChoice,
    /// Only these scenarios (all when empty).
    pub scenarios: Vec<ScenarioId>,
    pub baselines: Vec<Baseline>,
    /// Score the model's behaviours with reach ([`crate::generate::reach`]): each is retargeted
    /// step by step to the user's tracked hand, read from the sample's front view.
    pub reach: bool,
    /// Fit the baselines on every sample of this dataset instead of the evaluated one's
    /// training side (`behave eval --baselines-from DIR`).
    pub baselines_from: Option<&'a Dataset>,
    /// Which draws of a generator that samples (and of the mean-plus-noise control) are made:
    /// with more than one, the report has its [`SamplingReport`].
    pub draws: DrawPlan,
}

/// Where an evaluation is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stage {
    Generating {
        done: usize,
        total: usize,
    },
    /// Ground truth, baselines and metrics for sample `done` of `total`.
    Scoring {
        done: usize,
        total: usize,
    },
}

/// One evaluated sample with its behaviours (what the workbench draws).
pub struct SampleResult {
    /// Index into the dataset's samples.
    pub index: usize,
    pub side: SplitSide,
    pub ground_truth: Behaviour,
    /// The first draw (a deterministic generator's one behaviour): what the main table scores.
    pub generated: Behaviour,
    /// Every draw of a generator that samples, the first being `generated` (empty for one draw).
    pub draws: Vec<Behaviour>,
    pub scores: Scores,
    pub baselines: Vec<(Baseline, Behaviour, Scores)>,
    /// Every draw of each baseline that samples (the mean-plus-noise control), where more than
    /// one is asked for.
    pub baseline_draws: Vec<(Baseline, Vec<Behaviour>)>,
}

/// A finished evaluation: the report and every sample's behaviours.
pub struct Evaluation {
    pub report: Report,
    pub results: Vec<SampleResult>,
}

impl Evaluation {
    /// The report's row of result `k`, sample `name` (the rows follow the results; a report
    /// put together otherwise is searched).
    pub fn row(&self, k: usize, name: &str) -> Option<&SampleReport> {
        self.report.samples.get(k).filter(|s| s.name == name).or_else(|| self.report.samples.iter().find(|s| s.name == name))
    }
}

/// The indices of the dataset's samples that the request selects, with their split side.
pub fn select(req: &EvalRequest<'_>) -> Vec<(usize, SplitSide)> {
    let sides = req.dataset.splits();
    (0..req.dataset.samples.len())
        .filter(|&i| req.split.admits(sides[i]))
        .filter(|&i| req.scenarios.is_empty() || req.scenarios.contains(&req.dataset.samples[i].id.scenario))
        .map(|i| (i, sides[i]))
        .collect()
}

/// What the baselines learn from: every sample of `--baselines-from`, or else the training side
/// of the request's scenarios.
fn training_features<'a>(req: &EvalRequest<'a>) -> Vec<&'a Features> {
    if let Some(other) = req.baselines_from {
        return other.samples.iter().map(|s| &s.features).collect();
    }
    let sides = req.dataset.splits();
    req.dataset
        .samples
        .iter()
        .zip(sides)
        .filter(|(s, side)| *side == SplitSide::Train && (req.scenarios.is_empty() || req.scenarios.contains(&s.id.scenario)))
        .map(|(s, _)| &s.features)
        .collect()
}

/// The selected samples that the learning baselines (mean behaviour, nearest neighbour) would be
/// fitted on: the same recording (its name and
/// its user's poses), not only the same name — two synthetic sets of different seeds share
/// names and nothing else.
pub fn seen_by_baselines(req: &EvalRequest<'_>) -> Vec<crate::data::SampleId> {
    // Standing still learns nothing from the training data.
    if !req.baselines.iter().any(|b| *b != Baseline::StandStill) {
        return Vec::new();
    }
    let fitted = training_features(req);
    select(req)
        .into_iter()
        .map(|(i, _)| &req.dataset.samples[i].features)
        .filter(|f| fitted.iter().any(|t| t.id == f.id && t.user == f.user))
        .map(|f| f.id)
        .collect()
}

/// The selected samples the checkpoint was trained on: the recordings its header lists, or,
/// for a checkpoint written before it listed them, the training side of the dataset it names
/// when that is the evaluated one (the split is deterministic).
pub fn seen_by_checkpoint(data: &crate::model::checkpoint::DataSummary, req: &EvalRequest<'_>) -> Vec<crate::data::SampleId> {
    let picked = select(req);
    if !data.train_recordings.is_empty() {
        let trained: std::collections::HashSet<&str> = data.train_recordings.iter().map(String::as_str).collect();
        return picked
            .into_iter()
            .map(|(i, _)| &req.dataset.samples[i].features)
            .filter(|f| trained.contains(f.recording_key().as_str()))
            .map(|f| f.id)
            .collect();
    }
    if data.dataset == req.dataset.describe() {
        // Before the validation side existed, everything not in test was trained on.
        return picked.into_iter().filter(|(_, side)| *side != SplitSide::Test).map(|(i, _)| req.dataset.samples[i].id).collect();
    }
    Vec::new()
}

/// Evaluates `generator` on the request's samples; `progress` hears each stage.
pub fn evaluate(
    generator: &Generator,
    model: &ModelConfig,
    checkpoint: CheckpointInfo,
    req: &EvalRequest<'_>,
    device: &Device,
    mut progress: impl FnMut(Stage),
) -> Evaluation {
    let started = std::time::Instant::now();
    let picked = select(req);
    let mut warnings = Vec::new();
    // Samples the metrics cannot score are reported, not generated.
    let scorable: Vec<(usize, SplitSide)> = picked
        .into_iter()
        .filter(|&(i, _)| {
            let s = &req.dataset.samples[i];
            let ok = s.features.len() >= 2;
            if !ok {
                warnings.push(format!("{}: skipped: {}", s.id, metrics::MetricError::TooShort(s.features.len())));
            }
            ok
        })
        .collect();
    let features: Vec<&Features> = scorable.iter().map(|&(i, _)| &req.dataset.samples[i].features).collect();
    let total = features.len();
    // Draw-major: every sample's draw 0, then every sample's draw 1, …
    let k = req.draws.for_method(model.samples());
    let mut by_draw: Vec<Vec<Behaviour>> = (0..k as u64)
        .map(|index| {
            let draw = generate::Draw { seed: req.draws.seed, index };
            generate::generate(generator, model, &features, draw, device, |done, all| {
                progress(Stage::Generating { done: done + index as usize * all, total: all * k })
            })
        })
        .collect();
    if req.reach {
        for ((&(index, _), f), s) in scorable.iter().zip(&features).zip(0..) {
            match crate::data::placement::user_frames(req.dataset, index, f.len()) {
                Ok(user) => {
                    let hands = generate::reach::user_hands(&user);
                    for draw in by_draw.iter_mut() {
                        draw[s] = generate::reach::apply(&draw[s], &hands).0;
                    }
                }
                Err(e) => warnings.push(format!("{}: scored without reach: its user cannot be read: {e}", f.id)),
            }
        }
    }
    let mut per_sample: Vec<Vec<Behaviour>> = vec![Vec::with_capacity(k); total];
    for draw in by_draw {
        for (s, b) in draw.into_iter().enumerate() {
            per_sample[s].push(b);
        }
    }
    let mut fitted = FittedBaselines::new(req, &features);
    let mut results = Vec::with_capacity(total);
    for (k, ((&(index, side), f), mut draws)) in scorable.iter().zip(&features).zip(per_sample).enumerate() {
        let generated = draws[0].clone();
        if draws.len() < 2 {
            draws.clear();
        }
        let ground_truth = Behaviour::ground_truth(f);
        let scores = match metrics::score(&ground_truth.trajectory(), &generated.trajectory()) {
            Ok(s) => s,
            Err(e) => {
                warnings.push(format!("{}: skipped: {e}", f.id));
                continue;
            }
        };
        let baselines = fitted.for_sample(k, f, &ground_truth);
        let baseline_draws = fitted.draws(f);
        results.push(SampleResult { index, side, ground_truth, generated, draws, scores, baselines, baseline_draws });
        progress(Stage::Scoring { done: k + 1, total });
    }
    let seen = seen_by_baselines(req);
    let mut report = build_report(checkpoint, req, &results, warnings, started.elapsed().as_secs_f64());
    if req.draws.samples > 1 {
        report.sampling = Some(sampling_report(req, &results, k));
    }
    for s in &mut report.samples {
        s.seen = seen.iter().any(|id| id.to_string() == s.name);
    }
    Evaluation { report, results }
}

/// The request's baselines, fitted, with the nearest neighbour's behaviours for all of the
/// evaluated samples: its queries are the users' windows, whatever was generated, so one
/// batched search serves the whole selection.
struct FittedBaselines {
    which: Vec<Baseline>,
    fitted: Option<Baselines>,
    neighbours: Vec<Option<Behaviour>>,
    draws: DrawPlan,
}

impl FittedBaselines {
    fn new(req: &EvalRequest<'_>, features: &[&Features]) -> FittedBaselines {
        let fitted = (!req.baselines.is_empty()).then(|| Baselines::fit(&training_features(req)));
        let neighbours = match &fitted {
            Some(b) if req.baselines.contains(&Baseline::NearestNeighbour) => {
                b.nearest_neighbour_all(features).into_iter().map(Some).collect()
            }
            _ => Vec::new(),
        };
        FittedBaselines { which: req.baselines.clone(), fitted, neighbours, draws: req.draws }
    }

    /// Every draw of the sampling baselines for a sample, where the plan asks for several.
    fn draws(&self, f: &Features) -> Vec<(Baseline, Vec<Behaviour>)> {
        match &self.fitted {
            Some(fitted) => sampling::baseline_draws(fitted, &self.which, f, self.draws),
            None => Vec::new(),
        }
    }

    /// The baselines' behaviours and scores for sample `k` of the features given to `new`
    /// (a baseline whose behaviour cannot be scored is left out).
    fn for_sample(&mut self, k: usize, f: &Features, ground_truth: &Behaviour) -> Vec<(Baseline, Behaviour, Scores)> {
        let Some(fitted) = &self.fitted else { return Vec::new() };
        let truth = ground_truth.trajectory();
        let mut out = Vec::with_capacity(self.which.len());
        for &b in &self.which {
            let behaviour = match b {
                Baseline::NearestNeighbour => self.neighbours.get_mut(k).and_then(Option::take).unwrap_or_else(|| fitted.behaviour(b, f)),
                Baseline::MeanPlusNoise => fitted.mean_plus_noise(f, self.draws.seed, 0),
                _ => fitted.behaviour(b, f),
            };
            if let Ok(s) = metrics::score(&truth, &behaviour.trajectory()) {
                out.push((b, behaviour, s));
            }
        }
        out
    }
}

/// `first` (an evaluation of the same selection without baselines) with the request's
/// baselines added, the model's behaviours taken from it rather than generated again (the
/// window's second pass).
pub fn add_baselines(first: &Evaluation, checkpoint: CheckpointInfo, req: &EvalRequest<'_>) -> Evaluation {
    let started = std::time::Instant::now();
    let features: Vec<&Features> = first.results.iter().map(|r| &req.dataset.samples[r.index].features).collect();
    let mut fitted = FittedBaselines::new(req, &features);
    let results: Vec<SampleResult> = first
        .results
        .iter()
        .zip(&features)
        .enumerate()
        .map(|(k, (r, f))| {
            let baselines = fitted.for_sample(k, f, &r.ground_truth);
            SampleResult {
                index: r.index,
                side: r.side,
                ground_truth: r.ground_truth.clone(),
                generated: r.generated.clone(),
                draws: r.draws.clone(),
                scores: r.scores,
                baselines,
                baseline_draws: fitted.draws(f),
            }
        })
        .collect();
    let seen = seen_by_baselines(req);
    let seconds = first.report.seconds + started.elapsed().as_secs_f64();
    let mut report = build_report(checkpoint, req, &results, first.report.warnings.clone(), seconds);
    report.sampling = first.report.sampling.as_ref().map(|s| sampling_report(req, &results, s.model.samples));
    for s in &mut report.samples {
        s.seen = seen.iter().any(|id| id.to_string() == s.name);
    }
    Evaluation { report, results }
}

/// The model's draws of a result: all of them where it sampled, else its one behaviour.
fn model_draws(r: &SampleResult) -> Vec<&Behaviour> {
    if r.draws.is_empty() { vec![&r.generated] } else { r.draws.iter().collect() }
}

/// The sampling figures of `results` ([`sampling::report`]), every baseline's draws where it
/// made several, else its one behaviour.
fn sampling_report(req: &EvalRequest<'_>, results: &[SampleResult], model_samples: usize) -> SamplingReport {
    let rows: Vec<sampling::Drawn<'_>> = results
        .iter()
        .map(|r| sampling::Drawn {
            scenario: req.dataset.samples[r.index].id.scenario,
            truth: &r.ground_truth,
            model: model_draws(r),
            baselines: r
                .baselines
                .iter()
                .map(|(b, one, _)| {
                    let draws: Vec<&Behaviour> = match r.baseline_draws.iter().find(|(x, _)| x == b) {
                        Some((_, d)) if !d.is_empty() => d.iter().collect(),
                        _ => vec![one],
                    };
                    (*b, draws)
                })
                .collect(),
        })
        .collect();
    sampling::report(&rows, req.draws, model_samples, &req.baselines)
}

fn build_report(
    checkpoint: CheckpointInfo,
    req: &EvalRequest<'_>,
    results: &[SampleResult],
    warnings: Vec<String>,
    seconds: f64,
) -> Report {
    let id = |r: &SampleResult| req.dataset.samples[r.index].id;
    let model = MethodReport::from_scores(results.iter().map(|r| (id(r).scenario, &r.scores)));
    let baselines = req
        .baselines
        .iter()
        .map(|&b| {
            let scores = results.iter().filter_map(|r| r.baselines.iter().find(|x| x.0 == b).map(|x| (id(r).scenario, &x.2)));
            (b.name().to_string(), MethodReport::from_scores(scores))
        })
        .collect();
    let samples = results
        .iter()
        .map(|r| {
            let sid = id(r);
            SampleReport {
                name: sid.to_string(),
                scenario: sid.scenario.to_string(),
                performer: sid.performer,
                setup: sid.setup,
                split: r.side.name().to_string(),
                frames: r.generated.len(),
                scores: r.scores,
                baselines: r.baselines.iter().map(|(b, _, s)| (b.name().to_string(), *s)).collect(),
                seen: false,
                seen_by_checkpoint: false,
                recognised: None,
                recognised_confidence: None,
                ground_truth_recognised: None,
                draws: sampling::sample_draws(&r.ground_truth, &model_draws(r)),
            }
        })
        .collect();
    Report {
        checkpoint,
        dataset: req.dataset.describe(),
        split: req.split.name().to_string(),
        scenarios: model.scenarios,
        overall: model.overall,
        baselines,
        samples,
        warnings,
        seconds,
        reach: req.reach,
        recognition: None,
        ground_truth_recognition: None,
        classifier: None,
        unrecognisable_scenarios: Vec::new(),
        sampling: None,
    }
}

/// Adds recognition to an evaluation's report: every behaviour (the model's, each baseline's,
/// the ground truth's) through `classifier`, measured against the ground truth's features.
/// Only samples whose class the classifier knows take part; the scenarios of the others are
/// listed in [`Report::unrecognisable_scenarios`], and where no sample is left there are no
/// recognition figures at all (not a row of zeros).
pub fn add_recognition(ev: &mut Evaluation, dataset: &Dataset, classifier: &Classifier) {
    let h = &classifier.header;
    let scenario = |r: &SampleResult| dataset.samples[r.index].id.scenario;
    let known = |r: &SampleResult| h.classes.contains(&crate::recognition::class_of(scenario(r)));
    let mut unknown: Vec<String> = ev.results.iter().filter(|r| !known(r)).map(|r| scenario(r).to_string()).collect();
    unknown.sort();
    unknown.dedup();
    ev.report.unrecognisable_scenarios = unknown;
    ev.report.classifier = Some(format!(
        "{} classes ({}), trained on {} behaviours of {}",
        h.classes.len(),
        h.classes.join(", "),
        h.training_behaviours,
        h.trained_on
    ));
    let results: Vec<&SampleResult> = ev.results.iter().filter(|r| known(r)).collect();
    if results.is_empty() {
        return;
    }
    let truth: Vec<Recognised> = results.iter().map(|r| classifier.recognised(&r.ground_truth.angles, scenario(r))).collect();
    let reference: Vec<Vec<f64>> = truth.iter().map(|g| g.features.clone()).collect();
    let model: Vec<Recognised> = results.iter().map(|r| classifier.recognised(&r.generated.angles, scenario(r))).collect();
    for ((r, m), t) in results.iter().zip(&model).zip(&truth) {
        // Results and report rows share their order; find the row by the sample's name.
        let name = dataset.samples[r.index].id.to_string();
        if let Some(sample) = ev.report.samples.iter_mut().find(|s| s.name == name) {
            sample.recognised = Some(m.class.clone());
            sample.recognised_confidence = Some(m.confidence);
            sample.ground_truth_recognised = Some(t.class.clone());
        }
    }
    for (name, method) in ev.report.baselines.iter_mut() {
        let items: Vec<Recognised> = results
            .iter()
            .filter_map(|r| {
                r.baselines.iter().find(|(b, _, _)| b.name() == name).map(|(_, b, _)| classifier.recognised(&b.angles, scenario(r)))
            })
            .collect();
        method.recognition = Some(Recognition::of(&items, &reference));
    }
    ev.report.recognition = Some(Recognition::of(&model, &reference));
    // Over every draw (the model's, the sampling baselines'), against each draw's own ground
    // truth's features.
    if let Some(s) = ev.report.sampling.as_mut() {
        let over = |draws: &dyn Fn(&SampleResult) -> Vec<&Behaviour>| {
            let (mut items, mut paired) = (Vec::new(), Vec::new());
            for (r, t) in results.iter().zip(&truth) {
                for b in draws(r) {
                    items.push(classifier.recognised(&b.angles, scenario(r)));
                    paired.push(t.features.clone());
                }
            }
            Recognition::of(&items, &paired)
        };
        s.model.recognition = Some(over(&|r| model_draws(r)));
        for (name, method) in s.baselines.iter_mut() {
            let Some(b) = Baseline::ALL.into_iter().find(|b| b.name() == name && b.samples()) else { continue };
            method.recognition = Some(over(&|r| r.baseline_draws.iter().filter(|(x, _)| *x == b).flat_map(|(_, d)| d.iter()).collect()));
        }
    }
    ev.report.ground_truth_recognition = Some(Recognition::of(&truth, &reference));
}

/// FID between the recorded responders' behaviours of two datasets (each cut to `split`), in
/// the classifier's features: what two sets of real recordings score against each other, the
/// floor against which a model's FID (and nearest-neighbour's, which replays recordings) reads.
/// Returns the FID and the two counts; NaN when either side has fewer than two behaviours.
pub fn recorded_fid(a: &Dataset, b: &Dataset, split: SplitChoice, classifier: &Classifier) -> (f64, usize, usize) {
    let features = |d: &Dataset| -> Vec<Vec<f64>> {
        d.samples
            .iter()
            .zip(d.splits())
            .filter(|(s, side)| split.admits(*side) && s.features.len() >= 2)
            .map(|(s, _)| classifier.recognise(&Behaviour::ground_truth(&s.features).angles).2)
            .collect()
    };
    let (fa, fb) = (features(a), features(b));
    (crate::recognition::fid(&fa, &fb), fa.len(), fb.len())
}

/// Closed-loop generation of a set of samples with the paper's model-selection measure (mean
/// of the scenario rows of S1, S2, S3) and the behaviours it scored: what training selects by.
pub struct SelectionRun<'a> {
    pub summary: Summary,
    pub behaviours: Vec<(&'a Features, Behaviour)>,
}

pub fn selection_summary<'a>(generator: &Generator, model: &ModelConfig, samples: &[&'a Features], device: &Device) -> SelectionRun<'a> {
    let scorable: Vec<&Features> = samples.iter().copied().filter(|f| f.len() >= 2).collect();
    let generated = generate::generate(generator, model, &scorable, generate::Draw::default(), device, |_, _| {});
    let scores: Vec<(ScenarioId, Scores)> = scorable
        .iter()
        .zip(&generated)
        .filter_map(|(f, g)| metrics::score(&Behaviour::ground_truth(f).trajectory(), &g.trajectory()).ok().map(|s| (f.id.scenario, s)))
        .collect();
    let summary = MethodReport::from_scores(scores.iter().map(|(k, s)| (*k, s))).overall;
    SelectionRun { summary, behaviours: scorable.into_iter().zip(generated).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::SynthConfig;
    use crate::model::Variant;

    /// The window's two passes (the model, then its behaviours with the baselines added) give
    /// what one evaluation with the baselines gives.
    #[test]
    fn adding_the_baselines_to_an_evaluation_equals_evaluating_with_them() {
        let dev = Device::flex();
        let data = Dataset::synthetic(&SynthConfig::new(4, 6, vec![ScenarioId(1), ScenarioId(5)])).unwrap();
        let c = ModelConfig::paper(Variant::Full);
        let g = Generator::new(&c, &dev);
        let with = EvalRequest {
            dataset: &data,
            split: SplitChoice::All,
            scenarios: vec![],
            baselines: Baseline::ALL.to_vec(),
            reach: false,
            baselines_from: None,
            draws: crate::eval::DrawPlan::default(),
        };
        let without = EvalRequest {
            dataset: &data,
            split: SplitChoice::All,
            scenarios: vec![],
            baselines: Vec::new(),
            reach: false,
            baselines_from: None,
            draws: crate::eval::DrawPlan::default(),
        };
        let whole = evaluate(&g, &c, CheckpointInfo::default(), &with, &dev, |_| {});
        let first = evaluate(&g, &c, CheckpointInfo::default(), &without, &dev, |_| {});
        assert!(first.results.iter().all(|r| r.baselines.is_empty()));
        let added = add_baselines(&first, CheckpointInfo::default(), &with);
        assert_eq!(added.results.len(), whole.results.len());
        for (a, b) in added.results.iter().zip(&whole.results) {
            assert_eq!((a.index, a.scores), (b.index, b.scores));
            assert_eq!(
                a.baselines.iter().map(|x| (x.0, x.2)).collect::<Vec<_>>(),
                b.baselines.iter().map(|x| (x.0, x.2)).collect::<Vec<_>>()
            );
        }
        let strip = |r: &Report| Report { seconds: 0.0, ..r.clone() };
        assert_eq!(strip(&added.report), strip(&whole.report));
    }

    #[test]
    fn a_report_has_rows_per_scenario_and_baselines_and_writes_tables() {
        let dev = Device::flex();
        let data = Dataset::synthetic(&SynthConfig::new(9, 10, vec![ScenarioId(1), ScenarioId(5)])).unwrap();
        let c = ModelConfig::paper(Variant::Full);
        let g = Generator::new(&c, &dev);
        let req = EvalRequest {
            dataset: &data,
            split: SplitChoice::Test,
            scenarios: vec![],
            baselines: Baseline::ALL.to_vec(),
            reach: false,
            baselines_from: None,
            draws: crate::eval::DrawPlan::default(),
        };
        let mut stages = 0;
        let ev = evaluate(&g, &c, CheckpointInfo::default(), &req, &dev, |_| stages += 1);
        let r = &ev.report;
        assert!(stages > 0);
        assert_eq!(r.scenarios.keys().cloned().collect::<Vec<_>>(), ["A001", "A005"]);
        assert_eq!(r.baselines.len(), 4);
        assert_eq!(r.samples.len(), select(&req).len());
        assert!(r.samples.iter().all(|s| s.split == "test" && s.baselines.len() == 4));
        let rows: Vec<&Summary> = r.scenarios.values().collect();
        assert!((r.overall.s1 - (rows[0].s1 + rows[1].s1) / 2.0).abs() < 1e-12);
        // Stand still scores S2 = S3 = 0 exactly where the ground truth does not move.
        let still = &r.baselines["stand-still"].overall;
        assert!(still.s1 > 0.0);
        let json = serde_json::to_value(r).unwrap();
        for key in ["S1", "S2", "S3", "S2_head", "S3_rwrist"] {
            assert!(json["scenarios"]["A005"][key].is_number(), "{key}");
            assert!(json["baselines"]["nearest-neighbour"]["overall"][key].is_number());
        }
        assert!(json["samples"][0]["name"].is_string());
        assert!(json["samples"][0]["S1"].is_number());
        let back: Report = serde_json::from_value(json).unwrap();
        assert_eq!(&back, r);
        let mut text = Vec::new();
        write_tables(&mut text, r, false).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert!(text.contains("A005 handshake") && text.contains("mean"), "{text}");
        let mut csv = Vec::new();
        write_csv(&mut csv, r).unwrap();
        let csv = String::from_utf8(csv).unwrap();
        // The header, the samples, then a mean row per method × (scenario, all) with intervals.
        assert_eq!(csv.lines().count(), 1 + r.samples.len() + 5 * 3);
        let cols = csv.lines().next().unwrap().split(',').count();
        assert!(csv.lines().all(|l| l.split(',').count() == cols));
        // Every row's intervals hold its figure: the model's, each baseline's, per scenario.
        for m in std::iter::once((&r.scenarios, &r.overall)).chain(r.baselines.values().map(|b| (&b.scenarios, &b.overall))) {
            for s in m.0.values().chain([m.1]) {
                let ci = s.ci.expect("an interval");
                for ([lo, hi], v) in [(ci.s1, s.s1), (ci.s2, s.s2), (ci.s3, s.s3)] {
                    assert!(lo <= v + 1e-12 && v <= hi + 1e-12, "{v} outside [{lo}, {hi}]");
                }
            }
        }
        assert!(text.contains("S1 95 % CI") && text.contains("mean S3 95 % CI"), "{text}");
    }

    /// K draws of a sampling generator: the report's energy score and spread for the model and
    /// every baseline (a deterministic one spreads 0 and scores its error; the mean-plus-noise
    /// control spreads), draw 0 is what the main table scores, the same plan gives the same
    /// report, and the JSON and the tables carry the figures.
    #[test]
    fn draws_are_scored_by_the_energy_score_beside_every_baseline() {
        let dev = Device::flex();
        let data = Dataset::synthetic(&SynthConfig::new(4, 4, vec![ScenarioId(1), ScenarioId(5)])).unwrap();
        let c = ModelConfig::paper(Variant::Full).with_noise(4);
        let g = Generator::new(&c, &dev);
        let req = EvalRequest {
            dataset: &data,
            split: SplitChoice::All,
            scenarios: vec![],
            baselines: Baseline::ALL.to_vec(),
            reach: false,
            baselines_from: None,
            draws: DrawPlan { seed: 3, samples: 3 },
        };
        let ev = evaluate(&g, &c, CheckpointInfo::default(), &req, &dev, |_| {});
        let s = ev.report.sampling.as_ref().expect("a sampling report");
        assert_eq!((s.seed, s.model.samples), (3, 3));
        for r in &ev.results {
            assert_eq!(r.draws.len(), 3);
            assert_eq!(r.draws[0], r.generated, "draw 0 is the one the main table scores");
            assert_ne!(r.draws[1], r.draws[2], "draws differ");
            let control = &r.baseline_draws.iter().find(|(b, _)| *b == Baseline::MeanPlusNoise).expect("the control's draws").1;
            assert_eq!(control.len(), 3);
        }
        assert!(s.model.spread.value > 0.0 && s.model.energy_score.value.is_finite());
        assert!(s.baselines["mean-plus-noise"].spread.value > 0.0);
        for b in ["stand-still", "mean-behaviour", "nearest-neighbour"] {
            let m = &s.baselines[b];
            assert_eq!((m.samples, m.spread.value), (1, 0.0), "{b}");
            // One draw: the energy score is the mean over scenarios of its mean distance.
            let by: Vec<f64> = ["A001", "A005"]
                .iter()
                .map(|k| {
                    let rows: Vec<f64> = ev
                        .results
                        .iter()
                        .filter(|r| data.samples[r.index].id.scenario.to_string() == *k)
                        .map(|r| {
                            let beh = &r.baselines.iter().find(|x| x.0.name() == b).unwrap().1;
                            metrics::behaviour_distance(&beh.positions, &r.ground_truth.positions)
                        })
                        .collect();
                    rows.iter().sum::<f64>() / rows.len() as f64
                })
                .collect();
            assert!((m.energy_score.value - (by[0] + by[1]) / 2.0).abs() < 1e-9, "{b}");
            assert!(m.energy_score.ci[0] <= m.energy_score.value && m.energy_score.value <= m.energy_score.ci[1]);
        }
        assert!(ev.report.samples.iter().all(|x| x.draws.is_some_and(|d| d.samples == 3 && d.spread > 0.0)));
        let again = evaluate(&g, &c, CheckpointInfo::default(), &req, &dev, |_| {});
        assert_eq!(again.report.sampling, ev.report.sampling, "the same plan, the same draws");
        let json = serde_json::to_value(&ev.report).unwrap();
        for key in ["energy_score", "spread", "samples"] {
            assert!(!json["sampling"][key].is_null(), "{key}");
        }
        assert!(json["sampling"]["energy_score"]["ci"].is_array());
        let mut text = Vec::new();
        write_tables(&mut text, &ev.report, true).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert!(
            text.contains("energy score") && text.contains("mean-plus-noise (3 draws)") && text.contains("mean of the draws"),
            "{text}"
        );
        // A deterministic generator under the same plan: one draw, the control still three.
        let paper = ModelConfig::paper(Variant::Full);
        let det = evaluate(&Generator::new(&paper, &dev), &paper, CheckpointInfo::default(), &req, &dev, |_| {});
        let s = det.report.sampling.as_ref().unwrap();
        assert_eq!((s.model.samples, s.model.spread.value, s.baselines["mean-plus-noise"].samples), (1, 0.0, 3));
        assert!(det.results.iter().all(|r| r.draws.is_empty()));
    }
}
