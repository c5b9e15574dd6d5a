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
use crate::eval::{Evaluation, Stage};
use crate::inspect::LoadedModel;
use crate::model::checkpoint::CheckpointError;
use crate::render::scene::{self, UserSkeleton};

use super::Workbench;
use super::command::Command;
use super::dialogs::{Dialogs, Pick};
use super::settings::Settings;
use super::state::Notice;
use super::train::TrainMsg;

/// Everything background work reports.
pub enum Msg {
    Dataset(Result<Arc<Dataset>, DataError>),
    Model(Result<Arc<LoadedModel>, CheckpointError>),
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
    ctx: egui::Context,
    dialogs: Arc<dyn Dialogs>,
    /// Bumped whenever the dataset or the model changes: results of older work are dropped.
    generation: u64,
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

    fn spawn(&self, f: impl FnOnce(&Sender<Msg>) + Send + 'static) {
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
            let u = scene::user_frames(&data, index, frames);
            let _ = tx.send(Msg::User(generation, index, u));
        });
    }

    /// Generation, metrics and recognition for every sample, then again with the baselines.
    fn evaluate(&mut self, model: Arc<LoadedModel>, data: Arc<Dataset>) {
        let generation = self.generation;
        let ctx = self.ctx.clone();
        let baselines = !self.skip_baselines;
        self.spawn(move |tx| {
            let device = burn::tensor::Device::flex();
            let req = crate::eval::EvalRequest {
                dataset: &data,
                split: crate::eval::SplitChoice::All,
                scenarios: Vec::new(),
                baselines: Vec::new(),
                reach: false,
                baselines_from: None,
            };
            let ck = &model.checkpoint;
            let mut e = crate::eval::evaluate(&ck.generator, &ck.header.model, model.info(), &req, &device, |s| {
                let _ = tx.send(Msg::Progress(generation, s));
                ctx.request_repaint();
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
}

impl Workbench {
    /// Loads a dataset folder (or the embedded set) in the background.
    pub(super) fn open_data(&mut self, dir: Option<PathBuf>) {
        self.state.loading.data = true;
        // A named set has its own button; the recent list is for folders.
        if let Some(d) = dir.as_ref().filter(|d| crate::data::dataset::named(d).is_none()) {
            Settings::remember(&mut self.settings.recent_data, d);
            self.save_settings();
        }
        self.jobs.spawn(move |tx| {
            let _ = tx.send(Msg::Dataset(Dataset::open(dir.as_deref()).map(Arc::new)));
        });
    }

    /// Loads a checkpoint in the background (on the CPU backend: the window generates there).
    pub(super) fn open_checkpoint(&mut self, path: PathBuf) {
        self.state.loading.model = true;
        if path != crate::model::checkpoint::bundled_path() {
            Settings::remember(&mut self.settings.recent_checkpoints, &path);
            self.save_settings();
        }
        self.jobs.spawn(move |tx| {
            let _ = tx.send(Msg::Model(LoadedModel::load(&path, &burn::tensor::Device::flex()).map(Arc::new)));
        });
    }

    /// Evaluates the loaded model on the loaded dataset (when both are there).
    fn evaluate(&mut self) {
        self.jobs.generation += 1;
        self.state.clear_evaluation();
        let s = &mut self.state;
        let (Some(model), Some(data)) = (s.model.clone(), s.dataset.clone()) else {
            s.loading.evaluation = None;
            return;
        };
        s.loading.evaluation = Some(Stage::Generating { done: 0, total: data.samples.len() });
        self.jobs.evaluate(model, data);
    }

    /// Takes one report of background work into the state.
    pub(super) fn receive(&mut self, msg: Msg) {
        let current = self.jobs.generation;
        let s = &mut self.state;
        match msg {
            Msg::Dataset(r) => {
                s.loading.data = false;
                match r {
                    Ok(d) => {
                        s.messages.extend(d.skipped.iter().map(Notice::warning));
                        let path = match &d.origin {
                            crate::data::dataset::Origin::Folder(dir) => crate::annotate::path_for(Some(dir)),
                            crate::data::dataset::Origin::Synthetic(_) => {
                                self.embedded_annotations.clone().unwrap_or_else(|| crate::annotate::path_for(None))
                            }
                        };
                        s.annotations = crate::annotate::Store::open(&path).map_err(|e| s.messages.push(Notice::error(e))).ok();
                        s.dataset = Some(d);
                        s.current = None;
                        self.panels.browser.invalidate();
                        self.evaluate();
                        let first = self.hooks.sample.as_deref().and_then(|n| self.state.find(n));
                        if let (Some(n), None) = (&self.hooks.sample, first) {
                            let text = format!("no sample named {n} in this dataset");
                            self.state.messages.push(Notice::warning(text));
                            self.hooks.sample = None;
                        }
                        self.select(first.unwrap_or(0));
                    }
                    Err(e) => s.messages.push(Notice::error(e)),
                }
            }
            Msg::Model(r) => {
                s.loading.model = false;
                match r {
                    Ok(m) => {
                        s.model_log = match m.training_log() {
                            Some(Ok(log)) => log,
                            Some(Err(e)) => {
                                s.messages.push(Notice::warning(e));
                                Vec::new()
                            }
                            None => Vec::new(),
                        };
                        s.model = Some(m);
                        self.evaluate();
                    }
                    Err(e) => s.messages.push(Notice::error(e)),
                }
            }
            Msg::Progress(g, stage) if g == current => s.loading.evaluation = Some(stage),
            Msg::Evaluated(g, e) if g == current => {
                s.loading.evaluation = None;
                s.messages.extend(e.report.warnings.iter().map(Notice::warning));
                s.set_evaluation(e);
                self.panels.browser.invalidate();
                if let Some(i) = s.current.as_ref().and_then(|c| c.index()) {
                    self.select(i);
                }
                self.hooks.evaluated(&mut self.queue, &self.state);
            }
            Msg::Baselines(g, e) if g == current => s.baselines = Some(e),
            Msg::User(g, index, r) if g == current => {
                let user = r.unwrap_or_else(|e| {
                    s.messages.push(Notice::error(e));
                    Vec::new()
                });
                if let Some(c) = s.current.as_mut().filter(|c| c.index() == Some(index)) {
                    c.user = Some(user);
                }
            }
            Msg::Picked(what, Some(path)) => self.queue.push(match what {
                Pick::DataFolder => Command::OpenData(Some(path)),
                Pick::Checkpoint => Command::OpenCheckpoint(path),
                Pick::SavePng => Command::SavePng(path),
                Pick::TrainingFolder => Command::SetTrainingFolder(path),
                Pick::Export => Command::Export(path),
            }),
            Msg::Train(m) => {
                if let Some(best) = s.training.handle(m) {
                    self.open_checkpoint(best);
                }
            }
            Msg::Screenshot(image) => self.hooks.write_screenshot(&image, &self.jobs.ctx),
            // A dialog cancelled; results of work for an older dataset or model.
            _ => {}
        }
    }
}
