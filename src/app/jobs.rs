//! Background work of the window: loading a dataset or a checkpoint, the evaluation (then
//! again with the baselines), reading a sample's user, file dialogs and training. Each runs on
//! its own thread and reports through one channel; [`Workbench::receive`] takes the reports
//! into the state, dropping those of work for an older dataset or model.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use eframe::egui;

use crate::data::Dataset;
use crate::data::dataset::DataError;
use crate::data::placement::{self, UserSkeleton};
use crate::eval::{Evaluation, Stage};
use crate::inspect::LoadedModel;
use crate::model::checkpoint::CheckpointError;

use super::dialogs::{Dialogs, Pick};
use super::train::TrainMsg;

/// Everything background work reports.
pub enum Msg {
    Dataset(Result<Arc<Dataset>, DataError>),
    Model(Result<Arc<LoadedModel>, CheckpointError>),
    /// Checkpoint B of the A/B view, its evaluation, and the rules' findings under A and B.
    ModelB(Result<Arc<LoadedModel>, CheckpointError>),
    EvaluatedB(u64, Arc<Evaluation>),
    Judged(u64, Arc<(Vec<crate::suggest::Suggestion>, Vec<crate::suggest::Suggestion>)>),
    Progress(u64, Stage),
    Evaluated(u64, Arc<Evaluation>),
    Baselines(u64, Arc<Evaluation>),
    User(u64, usize, Result<Vec<Option<UserSkeleton>>, DataError>),
    Picked(Pick, Option<PathBuf>),
    Train(TrainMsg),
    Screenshot(Arc<egui::ColorImage>),
}

pub struct Jobs {
    tx: Sender<Msg>,
    pub(super) rx: Receiver<Msg>,
    pub(super) ctx: egui::Context,
    dialogs: Arc<dyn Dialogs>,
    /// Bumped whenever the dataset or the model changes: results of older work are dropped.
    pub(super) generation: u64,
    /// Skip the baselines after the evaluation (tests: they only cost time there).
    skip_baselines: bool,
}

impl Jobs {
    pub fn new(ctx: egui::Context, dialogs: Arc<dyn Dialogs>, skip_baselines: bool) -> Jobs {
        let (tx, rx) = channel();
        Jobs { tx, rx, ctx, dialogs, generation: 0, skip_baselines }
    }

    pub fn skips_baselines(&self) -> bool {
        self.skip_baselines
    }

    pub(super) fn spawn(&self, f: impl FnOnce(&Sender<Msg>) + Send + 'static) {
        let tx = self.tx.clone();
        let ctx = self.ctx.clone();
        std::thread::spawn(move || {
            f(&tx);
            ctx.request_repaint();
        });
    }

    /// A function that reports `wrap(message)` from any thread and wakes the window.
    /// Where a training run sends its progress.
    pub fn training_sender(&self) -> impl Fn(TrainMsg) + Send + Sync + 'static {
        self.sender(Msg::Train)
    }

    pub fn sender<T: 'static>(&self, wrap: fn(T) -> Msg) -> impl Fn(T) + Send + Sync + 'static {
        let (tx, ctx) = (std::sync::Mutex::new(self.tx.clone()), self.ctx.clone());
        move |m| {
            if let Ok(tx) = tx.lock() {
                let _ = tx.send(wrap(m));
            }
            ctx.request_repaint();
        }
    }

    pub fn ask(&self, what: Pick, start: Option<PathBuf>) {
        let dialogs = self.dialogs.clone();
        self.spawn(move |tx| {
            let answer = dialogs.pick(what, start);
            let _ = tx.send(Msg::Picked(what, answer));
        });
    }

    pub fn user_frames(&self, data: Arc<Dataset>, index: usize, frames: usize) {
        let generation = self.generation;
        self.spawn(move |tx| {
            let u = placement::user_frames(&data, index, frames);
            let _ = tx.send(Msg::User(generation, index, u));
        });
    }

    /// Generation, metrics and recognition for every sample, then again with the baselines
    /// (checkpoint B of the A/B view: without them, reported as B's).
    pub(super) fn evaluate(&mut self, model: Arc<LoadedModel>, data: Arc<Dataset>, draws: crate::eval::DrawPlan, b: bool) {
        let generation = self.generation;
        let ctx = self.ctx.clone();
        let baselines = !self.skip_baselines && !b;
        self.spawn(move |tx| {
            let device = burn::tensor::Device::flex();
            let req = crate::eval::EvalRequest {
                dataset: &data,
                split: crate::eval::SplitChoice::All,
                scenarios: Vec::new(),
                baselines: Vec::new(),
                reach: false,
                baselines_from: None,
                draws,
            };
            let ck = &model.checkpoint;
            let mut e = crate::eval::evaluate(&ck.generator, &ck.header.model, model.info(), &req, &device, |s| {
                if !b {
                    let _ = tx.send(Msg::Progress(generation, s));
                    ctx.request_repaint();
                }
            });
            // Which samples this checkpoint was trained on (the browser's "Model" column).
            let trained_on = crate::eval::seen_by_checkpoint(&ck.header.data, &req);
            for s in &mut e.report.samples {
                s.seen_by_checkpoint = trained_on.iter().any(|id| id.to_string() == s.name);
            }
            // Which class each generated behaviour is recognised as (the browser's column and
            // its "misrecognised" filter).
            let classifier = crate::recognition::classifier::Classifier::bundled(&device).ok();
            if let Some(c) = &classifier {
                crate::eval::add_recognition(&mut e, &data, c);
            }
            let e = Arc::new(e);
            if b {
                let _ = tx.send(Msg::EvaluatedB(generation, e));
                return;
            }
            let _ = tx.send(Msg::Evaluated(generation, e.clone()));
            ctx.request_repaint();
            if !baselines {
                return;
            }
            // The model's behaviours as they are; only the baselines are new.
            let req = crate::eval::EvalRequest { baselines: crate::generate::baselines::Baseline::ALL.to_vec(), ..req };
            let mut with = crate::eval::add_baselines(&e, model.info(), &req);
            if let Some(c) = &classifier {
                crate::eval::add_recognition(&mut with, &data, c);
            }
            let _ = tx.send(Msg::Baselines(generation, Arc::new(with)));
        });
    }

    /// What the failure rules find in A's and B's behaviours (B by A's thresholds), for the A/B view.
    pub(super) fn judge(&self, a: Arc<Evaluation>, b: Arc<Evaluation>, data: Arc<Dataset>) {
        let generation = self.generation;
        self.spawn(move |tx| {
            let (th, found_a) = crate::suggest::from_evaluation(&a, &data, false, None);
            let (_, found_b) = crate::suggest::from_evaluation(&b, &data, false, Some(&th));
            let _ = tx.send(Msg::Judged(generation, Arc::new((found_a, found_b))));
        });
    }
}
