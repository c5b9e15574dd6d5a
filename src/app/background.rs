//! The workbench's side of its background jobs ([`super::jobs`]): starting them, and taking
//! their reports into the state ([`Workbench::receive`]), dropping those of work for an older
//! dataset or model.

use super::Workbench;
use super::command::Command;
use super::dialogs::Pick;
use super::jobs::Msg;
use super::settings::Settings;
use super::view::Notice;
use crate::data::Dataset;
use crate::eval::Stage;
use crate::inspect::LoadedModel;
use std::path::PathBuf;
use std::sync::Arc;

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

    /// Evaluates the loaded model on the loaded dataset (when both are there), with
    /// [`crate::eval::sampling::DEFAULT_SAMPLES`] draws under the state's seed for a generator
    /// that samples.
    pub(super) fn evaluate(&mut self) {
        self.jobs.generation += 1;
        self.state.clear_evaluation();
        let s = &mut self.state;
        let (Some(model), Some(data)) = (s.model.clone(), s.dataset.clone()) else {
            s.loading.evaluation = None;
            return;
        };
        s.loading.evaluation = Some(Stage::Generating { done: 0, total: data.samples.len() });
        let samples = if model.checkpoint.header.model.samples() { crate::eval::sampling::DEFAULT_SAMPLES } else { 1 };
        self.jobs.evaluate(model, data, crate::eval::DrawPlan { seed: s.draw_seed, samples }, false);
        self.evaluate_b();
    }

    /// Loads checkpoint B of the A/B view in the background.
    pub(super) fn open_checkpoint_b(&mut self, path: PathBuf) {
        self.state.loading.model = true;
        self.jobs.spawn(move |tx| {
            let _ = tx.send(Msg::ModelB(LoadedModel::load(&path, &burn::tensor::Device::flex()).map(Arc::new)));
        });
    }

    /// Evaluates checkpoint B on the loaded dataset (its first draws: what the comparison scores).
    fn evaluate_b(&mut self) {
        let s = &mut self.state;
        let (Some(v), Some(data)) = (s.versus.as_mut(), s.dataset.clone()) else { return };
        v.evaluation = None;
        v.findings = None;
        v.report = None;
        self.jobs.evaluate(v.model.clone(), data, crate::eval::DrawPlan { seed: s.draw_seed, samples: 1 }, true);
    }

    /// Both evaluations in: what the failure rules find under each.
    fn judge(&mut self) {
        let s = &self.state;
        if let (Some(a), Some(b), Some(data)) =
            (s.evaluation.clone(), s.versus.as_ref().and_then(|v| v.evaluation.clone()), s.dataset.clone())
        {
            self.jobs.judge(a, b, data);
        }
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
            Msg::ModelB(r) => {
                s.loading.model = false;
                match r {
                    Ok(m) => {
                        s.versus = Some(crate::app::state::Versus::new(m));
                        self.evaluate_b();
                    }
                    Err(e) => s.messages.push(Notice::error(e)),
                }
            }
            Msg::EvaluatedB(g, e) if g == current => {
                let n = s.dataset.as_ref().map_or(0, |d| d.samples.len());
                if let Some(v) = s.versus.as_mut().filter(|v| v.model.path.display().to_string() == e.report.checkpoint.path) {
                    v.set_evaluation(e, n);
                    self.judge();
                }
            }
            Msg::Judged(g, found) if g == current => {
                if let Some(v) = s.versus.as_mut() {
                    v.findings = Some(found);
                    self.panels.browser.invalidate();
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
                self.judge();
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
                Pick::CheckpointB => Command::OpenCheckpointB(path),
                Pick::SavePng => Command::SavePng(path),
                Pick::TrainingFolder => Command::SetTrainingFolder(path),
                Pick::Export => Command::Export(path),
                Pick::CameraFile => Command::SetLiveSource(crate::live::camera::CameraSource::of_file(path).url()),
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
