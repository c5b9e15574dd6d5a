//! What `behave eval` reports ([`Report`]: the JSON's shape for scripts), per method and per
//! sample, with each figure's interval.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::data::scenario::ScenarioId;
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
}
