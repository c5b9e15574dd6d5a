//! The workbench's one state: the dataset, the model and its evaluation, what is selected and
//! the time cursor, the view, the annotations, the live handshake and the training run. Panels
//! read it; only [`super::command`] (what the user asked) and [`super::jobs`] (what background
//! work reports) change it.

use std::sync::Arc;

use crate::data::Dataset;
use crate::data::placement::UserSkeleton;
use crate::eval::{Evaluation, Stage};
use crate::generate::Behaviour;
use crate::inspect::LoadedModel;
use crate::metrics::Scores;

use super::handshake::Session;
use super::timeline::Playback;
use super::train::TrainingRun;
use super::view::{Notice, Tab, View};

/// What the window shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection {
    /// Sample `index` of the dataset.
    Sample(usize),
    /// The live handshake; leaving it shows `back_to` again.
    LiveHandshake { back_to: Option<usize> },
    /// The live loop (`behave live` in the window): the incoming user and the robot's commands.
    /// The live loop's steps; `sensed`: the robot reads its angles back, drawn beside the commands.
    LiveStream { back_to: Option<usize>, sensed: bool },
}

/// Where the shown behaviours live: borrowed from the evaluation when it has the sample.
enum Behaviours {
    Evaluated {
        evaluation: Arc<Evaluation>,
        result: usize,
    },
    /// No model, or its evaluation is still running: the recording alone.
    Recorded(Behaviour),
    /// The live handshake's, as far as it went.
    Live {
        ground_truth: Behaviour,
        generated: Behaviour,
    },
}

/// The sample (or live handshake) on screen.
pub struct Current {
    pub selection: Selection,
    pub name: String,
    behaviours: Behaviours,
    /// The user's skeletons; None until read (a folder's raw frames are read in the background).
    pub user: Option<Vec<Option<UserSkeleton>>>,
}

impl Current {
    /// Sample `index` of `data`, with its evaluated result when `evaluated` has one.
    pub fn sample(data: &Dataset, index: usize, evaluated: Option<(&Arc<Evaluation>, usize)>) -> Option<Current> {
        let s = data.samples.get(index)?;
        let behaviours = match evaluated {
            Some((e, result)) => Behaviours::Evaluated { evaluation: e.clone(), result },
            None => Behaviours::Recorded(Behaviour::ground_truth(&s.features)),
        };
        Some(Current { selection: Selection::Sample(index), name: s.id.to_string(), behaviours, user: None })
    }

    pub fn live(back_to: Option<usize>, ground_truth: Behaviour, generated: Behaviour, user: Vec<Option<UserSkeleton>>) -> Current {
        Current {
            selection: Selection::LiveHandshake { back_to },
            name: "live handshake".into(),
            behaviours: Behaviours::Live { ground_truth, generated },
            user: Some(user),
        }
    }

    /// The live loop's steps so far: the user, the commands, and the robot's own angles as it
    /// read them back, where a robot is there (no ground truth: a live person has no recorded
    /// responder; the sensed robot takes its place in the view).
    pub fn live_stream(
        back_to: Option<usize>,
        commanded: Behaviour,
        sensed: Option<Behaviour>,
        user: Vec<Option<UserSkeleton>>,
    ) -> Current {
        Current {
            selection: Selection::LiveStream { back_to, sensed: sensed.is_some() },
            name: "live".into(),
            behaviours: Behaviours::Live { ground_truth: sensed.unwrap_or_else(|| commanded.clone()), generated: commanded },
            user: Some(user),
        }
    }

    /// The dataset sample shown (None for the live handshake and the live loop).
    pub fn index(&self) -> Option<usize> {
        match self.selection {
            Selection::Sample(i) => Some(i),
            Selection::LiveHandshake { .. } | Selection::LiveStream { .. } => None,
        }
    }

    pub fn ground_truth(&self) -> &Behaviour {
        match &self.behaviours {
            Behaviours::Evaluated { evaluation, result } => &evaluation.results[*result].ground_truth,
            Behaviours::Recorded(b) => b,
            Behaviours::Live { ground_truth, .. } => ground_truth,
        }
    }

    /// Every draw of a generator that samples (the first is [`Current::generated`]); empty for
    /// a deterministic one, a recording or the live views.
    pub fn draws(&self) -> &[Behaviour] {
        match &self.behaviours {
            Behaviours::Evaluated { evaluation, result } => &evaluation.results[*result].draws,
            _ => &[],
        }
    }

    pub fn generated(&self) -> Option<&Behaviour> {
        match &self.behaviours {
            Behaviours::Evaluated { evaluation, result } => Some(&evaluation.results[*result].generated),
            Behaviours::Recorded(_) => None,
            Behaviours::Live { generated, .. } => Some(generated),
        }
    }

    pub fn scores(&self) -> Option<Scores> {
        match &self.behaviours {
            Behaviours::Evaluated { evaluation, result } => Some(evaluation.results[*result].scores),
            _ => None,
        }
    }

    /// Its behaviours come from `evaluation` (not an older one).
    pub fn is_from(&self, evaluation: &Arc<Evaluation>) -> bool {
        matches!(&self.behaviours, Behaviours::Evaluated { evaluation: e, .. } if Arc::ptr_eq(e, evaluation))
    }
}

/// Checkpoint B beside the loaded one (the A/B view): its evaluation on the same dataset, what
/// the failure rules find under A and under B (B judged by A's thresholds), and the comparison
/// of the two on the dataset's annotations.
pub struct Versus {
    pub model: Arc<LoadedModel>,
    pub evaluation: Option<Arc<Evaluation>>,
    /// Dataset sample index → index into B's results.
    result_of: Vec<Option<usize>>,
    /// The rules' findings under A and B, once both evaluations are in.
    pub findings: Option<Arc<(Vec<crate::suggest::Suggestion>, Vec<crate::suggest::Suggestion>)>>,
    /// The comparison, and the annotations it was made with (remade when they change).
    pub report: Option<Arc<crate::ab::AbReport>>,
    report_key: Option<Vec<(u64, String)>>,
}

impl Versus {
    pub fn new(model: Arc<LoadedModel>) -> Versus {
        Versus { model, evaluation: None, result_of: Vec::new(), findings: None, report: None, report_key: None }
    }

    /// B's evaluation of a dataset of `samples` samples.
    pub fn set_evaluation(&mut self, e: Arc<Evaluation>, samples: usize) {
        self.result_of = vec![None; samples];
        for (k, r) in e.results.iter().enumerate() {
            if r.index < samples {
                self.result_of[r.index] = Some(k);
            }
        }
        self.evaluation = Some(e);
        self.findings = None;
        self.report = None;
        self.report_key = None;
    }

    /// B's generated behaviour (its first draw) of dataset sample `index`.
    pub fn generated(&self, index: usize) -> Option<&Behaviour> {
        let r = self.result_of.get(index).copied().flatten()?;
        self.evaluation.as_ref().map(|e| &e.results[r].generated)
    }

    /// Makes the comparison again when the findings are in and the annotations changed since;
    /// says whether it did.
    pub fn refresh(&mut self, a: Option<&Evaluation>, annotations: Option<&crate::annotate::Store>) -> bool {
        let (Some(findings), Some(a), Some(b)) = (&self.findings, a, &self.evaluation) else { return false };
        let all = annotations.map(|s| s.all()).unwrap_or(&[]);
        let key: Vec<(u64, String)> = all.iter().map(|x| (x.id, x.tag.clone())).collect();
        if self.report.is_some() && self.report_key.as_ref() == Some(&key) {
            return false;
        }
        let (label_a, label_b) = (a.report.checkpoint.path.clone(), self.model.describe());
        let report = crate::ab::compare(
            &crate::ab::Side { label: &label_a, findings: &findings.0, samples: &a.report.samples },
            &crate::ab::Side { label: &label_b, findings: &findings.1, samples: &b.report.samples },
            all,
            1,
        );
        self.report = Some(Arc::new(report));
        self.report_key = Some(key);
        true
    }
}

/// What is still loading.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Loading {
    pub data: bool,
    pub model: bool,
    /// The evaluation's progress while it runs.
    pub evaluation: Option<Stage>,
}

pub struct State {
    pub dataset: Option<Arc<Dataset>>,
    pub model: Option<Arc<LoadedModel>>,
    /// The loaded checkpoint's training log, when it has one.
    pub model_log: Vec<crate::compare::LogPoint>,
    pub evaluation: Option<Arc<Evaluation>>,
    /// The evaluation again, with the baselines (slower; it follows the first).
    pub baselines: Option<Arc<Evaluation>>,
    pub loading: Loading,
    /// Dataset sample index → index into the evaluation's results.
    result_of: Vec<Option<usize>>,
    pub current: Option<Current>,
    pub playback: Playback,
    pub view: View,
    pub tab: Tab,
    /// The dataset's annotations (None: not loaded, or its file was refused).
    pub annotations: Option<crate::annotate::Store>,
    pub handshake: Session,
    /// The live loop (the Live tab).
    pub live: super::live::LiveSource,
    pub training: TrainingRun,
    /// The status bar's lines (newest last).
    pub messages: Vec<Notice>,
    /// The seed of a sampling generator's draws (the viewport's seed field and Resample).
    pub draw_seed: u64,
    /// Checkpoint B, when one is compared with the loaded one.
    pub versus: Option<Versus>,
}

impl State {
    pub fn new(playback: Playback, view: View, tab: Tab) -> State {
        State {
            dataset: None,
            model: None,
            model_log: Vec::new(),
            evaluation: None,
            baselines: None,
            loading: Loading::default(),
            result_of: Vec::new(),
            current: None,
            playback,
            view,
            tab,
            annotations: None,
            handshake: Session::default(),
            live: super::live::LiveSource::default(),
            training: TrainingRun::default(),
            messages: Vec::new(),
            draw_seed: 0,
            versus: None,
        }
    }

    pub fn sample_names(&self) -> Vec<String> {
        self.dataset.iter().flat_map(|d| d.samples.iter().map(|s| s.id.to_string())).collect()
    }

    pub fn find(&self, name: &str) -> Option<usize> {
        self.dataset.as_ref()?.samples.iter().position(|s| s.id.to_string() == name)
    }

    /// The dataset sample selected (also while the live handshake is shown: the one it returns to).
    pub fn selected_sample(&self) -> Option<usize> {
        match self.current.as_ref()?.selection {
            Selection::Sample(i) => Some(i),
            Selection::LiveHandshake { back_to } | Selection::LiveStream { back_to, .. } => back_to,
        }
    }

    /// Sample `index`'s result in the evaluation.
    pub fn result_index(&self, index: usize) -> Option<usize> {
        self.result_of.get(index).copied().flatten()
    }

    /// Dataset sample index → result index, for every sample.
    pub fn results_by_sample(&self) -> &[Option<usize>] {
        &self.result_of
    }

    /// Takes a new evaluation of the loaded dataset.
    pub fn set_evaluation(&mut self, e: Arc<Evaluation>) {
        let n = self.dataset.as_ref().map_or(0, |d| d.samples.len());
        self.result_of = vec![None; n];
        for (k, r) in e.results.iter().enumerate() {
            if r.index < n {
                self.result_of[r.index] = Some(k);
            }
        }
        self.evaluation = Some(e);
    }

    /// Forgets the evaluation (the dataset or the model changed).
    pub fn clear_evaluation(&mut self) {
        self.evaluation = None;
        self.baselines = None;
        self.result_of.clear();
    }

    /// Key poses of the shown sample: (ground truth, generated).
    pub fn key_poses(&self) -> (Option<usize>, Option<usize>) {
        let Some(c) = &self.current else { return (None, None) };
        match c.scores() {
            Some(s) => (Some(s.key_gt), Some(s.key_gen)),
            None => (crate::metrics::key_pose(&c.ground_truth().positions).ok(), None),
        }
    }

    /// Nothing loading or evaluating (the baselines may still be running), no live handshake
    /// running, the shown sample's user read.
    pub fn is_settled(&self) -> bool {
        !self.handshake.running
            && !self.loading.data
            && !self.loading.model
            && self.loading.evaluation.is_none()
            && self.current.as_ref().is_none_or(|c| c.user.is_some())
            && (self.model.is_none() || self.evaluation.is_some())
            && self.versus.as_ref().is_none_or(|v| v.report.is_some())
    }

    /// The live handshake as the current "sample": the user reaching for the target, the
    /// recorded responder of that motion as ground truth, and what the robot did so far.
    /// Shows the live loop's steps, the newest on screen.
    pub fn show_live_stream(&mut self) {
        let back_to = self.selected_sample();
        let commanded = Behaviour::from_raw_angles(self.live.commanded.iter().copied());
        let sensed = self.live.sensed.iter().any(Option::is_some).then(|| {
            // A step before the first reading shows the command.
            Behaviour::from_raw_angles(self.live.sensed.iter().zip(&self.live.commanded).map(|(s, c)| s.unwrap_or(*c)))
        });
        let now = commanded.len().saturating_sub(1);
        self.current = Some(Current::live_stream(back_to, commanded, sensed, self.live.user.clone()));
        self.playback.frames = now + 1;
        self.playback.playing = false;
        self.playback.seek(now);
    }

    pub fn show_live_handshake(&mut self) {
        let Some(live) = &self.handshake.live else { return };
        let back_to = self.selected_sample();
        let generated = live.behaviour(self.handshake.reach);
        let now = generated.len().saturating_sub(1);
        self.current = Some(Current::live(back_to, Behaviour::ground_truth(&live.features), generated, live.user.clone()));
        self.playback.frames = live.frames();
        self.playback.playing = false;
        self.playback.seek(now);
    }
}
