//! What `behave eval` reports ([`Report`]: the JSON's shape for scripts), per method and per
//! sample, with each figure's interval.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::data::scenario::ScenarioId;
use crate::interval::Interval;
use crate::metrics::{Scores, Summary};
use crate::model::Variant;
use crate::recognition::Recognition;

/// The bootstrap's seed: an evaluation's intervals are the same each time it is run.
pub(super) const INTERVAL_SEED: u64 = 0x0C1;

/// The checkpoint a report is about.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckpointInfo {
    pub path: String,
    pub variant: Option<Variant>,
    pub epoch: usize,
    /// The scenarios it was trained on.
    pub trained_on: Vec<String>,
}

/// One method's table: per-scenario rows and the overall row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MethodReport {
    pub scenarios: BTreeMap<String, Summary>,
    pub overall: Summary,
    /// Recognition of this method's behaviours ([`add_recognition`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recognition: Option<Recognition>,
}

impl MethodReport {
    pub(super) fn from_scores<'a>(scores: impl IntoIterator<Item = (ScenarioId, &'a Scores)>) -> MethodReport {
        let mut by: BTreeMap<ScenarioId, Vec<&Scores>> = BTreeMap::new();
        for (sc, s) in scores {
            by.entry(sc).or_default().push(s);
        }
        let values: BTreeMap<String, Vec<[f64; 3]>> =
            by.iter().map(|(k, v)| (k.to_string(), v.iter().map(|s| [s.s1, s.s2, s.s3]).collect())).collect();
        let (per, all) = crate::interval::score_intervals(&values, INTERVAL_SEED);
        let rows: BTreeMap<String, Summary> = by
            .into_iter()
            .map(|(k, v)| {
                let key = k.to_string();
                let ci = per.get(&key).copied();
                (key, Summary { ci, ..Summary::mean(v) })
            })
            .collect();
        let overall = Summary { ci: Some(all), ..Summary::mean_of_rows(rows.values()) };
        MethodReport { scenarios: rows, overall, recognition: None }
    }
}

/// One sample's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleReport {
    pub name: String,
    pub scenario: String,
    pub performer: u16,
    pub setup: u16,
    pub split: String,
    /// Frames at 10 Hz.
    pub frames: usize,
    #[serde(flatten)]
    pub scores: Scores,
    /// The baselines' scores on this sample.
    pub baselines: BTreeMap<String, Scores>,
    /// The baselines were fitted on this very recording (`--allow-seen`): their scores on it
    /// are not a held-out measure.
    #[serde(default)]
    pub seen: bool,
    /// The checkpoint was trained on this recording (`--allow-seen`): the model's scores on
    /// it are not a held-out measure either.
    #[serde(default)]
    pub seen_by_checkpoint: bool,
    /// The class the behaviour classifier recognises in the generated behaviour, and its
    /// probability ([`add_recognition`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recognised: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recognised_confidence: Option<f64>,
    /// The class recognised in the sample's ground truth (where it is not the sample's own,
    /// the classifier, not the model, is wrong about this sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_recognised: Option<String>,
    /// A generator that samples: its draws of this sample ([`SampleDraws`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub draws: Option<SampleDraws>,
}

/// Everything `behave eval` reports. The JSON keeps this shape for scripts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub checkpoint: CheckpointInfo,
    pub dataset: String,
    pub split: String,
    /// The model's rows.
    pub scenarios: BTreeMap<String, Summary>,
    pub overall: Summary,
    pub baselines: BTreeMap<String, MethodReport>,
    pub samples: Vec<SampleReport>,
    /// Samples that could not be scored, one line each.
    pub warnings: Vec<String>,
    /// Wall time of the evaluation (s).
    pub seconds: f64,
    /// The model's behaviours were scored with reach (`behave eval --reach`).
    #[serde(default)]
    pub reach: bool,
    /// Recognition of the model's behaviours by the behaviour classifier: accuracy, FID
    /// against the ground truth, diversity, multimodality, per scenario, confusion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recognition: Option<Recognition>,
    /// The same for the ground truth itself: the reference (its FID is 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_recognition: Option<Recognition>,
    /// What recognised them (the classifier's classes and training data).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classifier: Option<String>,
    /// Scenarios of the evaluated samples whose behaviour class the classifier does not know:
    /// their samples are left out of recognition (a classifier cannot recognise a class it
    /// was never shown), and the report says so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unrecognisable_scenarios: Vec<String>,
    /// K draws per sample judged by the energy score, their spread, S1–S3 per draw and of the
    /// draws' mean, recognition over every draw (`behave eval --samples K`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampling: Option<SamplingReport>,
}

/// A figure and its 95 % bootstrap interval (samples redrawn within their scenario).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub value: f64,
    pub ci: Interval,
}

/// One scenario's proper-score figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSampling {
    pub energy_score: Estimate,
    pub spread: Estimate,
    pub count: usize,
}

/// One method's proper-score figures: the overall value is the mean of the scenario rows, as
/// the paper's overall row is.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MethodSampling {
    /// Draws per sample this method made (1: it is deterministic).
    pub samples: usize,
    /// The energy score (m; lower is better): the headline of a method that samples.
    pub energy_score: Estimate,
    /// Mean distance between two of its draws for one input (m; 0 for one draw).
    pub spread: Estimate,
    pub scenarios: BTreeMap<String, ScenarioSampling>,
    /// Recognition and FID over every draw of every sample ([`super::add_recognition`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recognition: Option<Recognition>,
}

/// What `behave eval --samples K` adds to a report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SamplingReport {
    pub seed: u64,
    /// The model's figures (its `samples` is K for a generator that samples, 1 otherwise).
    #[serde(flatten)]
    pub model: MethodSampling,
    /// The recorded responders' spread for one input, where the data knows it (several
    /// responders to the same user's behaviour); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub responder_spread: Option<Estimate>,
    /// Each baseline's figures (the mean-plus-noise control draws K times).
    pub baselines: BTreeMap<String, MethodSampling>,
    /// S1–S3 of one draw, averaged over the K draws of each sample.
    pub per_draw: MethodReport,
    /// S1–S3 of the mean of each sample's K draws (its angles averaged frame by frame).
    pub draw_mean: MethodReport,
}

/// One sample's draws: how many, S1–S3 averaged over them, their spread and energy score (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SampleDraws {
    pub samples: usize,
    #[serde(rename = "S")]
    pub s: [f64; 3],
    pub spread: f64,
    pub energy_score: f64,
}
