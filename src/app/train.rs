//! Training from the window: choose variant, preset, backend and epochs, train in a background
//! thread (the library's training loop, as `behave train` runs it) with live loss curves and
//! progress, cancel, and load the best checkpoint when it is done.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use crate::data::Dataset;
use crate::model::training::{self, Preset, Progress, Run, TrainConfig, Trainer};
use crate::model::{Backend, ModelConfig, Variant};

pub enum TrainMsg {
    Progress(Progress),
    Finished(Result<PathBuf, String>),
}

pub struct TrainPanel {
    pub variant: Variant,
    pub preset: Preset,
    pub backend: Backend,
    pub epochs: usize,
    pub out: Option<PathBuf>,
    stop: Option<Arc<AtomicBool>>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// (batch number over the run, L_G, L_D, MSE term).
    pub batches: Vec<[f64; 4]>,
    pub epochs_done: Vec<training::EpochRecord>,
    progress: Option<(usize, usize, usize, usize)>,
    status: String,
}

impl Default for TrainPanel {
    fn default() -> Self {
        TrainPanel {
            variant: Variant::Full,
            preset: Preset::Quick,
            backend: Backend::Wgpu,
            epochs: TrainConfig::quick().epochs,
            out: None,
            stop: None,
            thread: None,
            batches: Vec::new(),
            epochs_done: Vec::new(),
            progress: None,
            status: String::new(),
        }
    }
}

impl TrainPanel {
    pub fn running(&self) -> bool {
        self.stop.is_some()
    }

    pub fn cancel(&self) {
        if let Some(s) = &self.stop {
            s.store(true, Ordering::SeqCst);
        }
    }

    /// Cancels a run and waits up to `limit` for its thread to finish the step, save and end
    /// (the window is closing: the GPU device must not go away under a training step). Returns
    /// whether it ended; a first step on a software GPU can take minutes compiling kernels.
    pub fn cancel_and_wait(&mut self, limit: std::time::Duration) -> bool {
        self.cancel();
        let Some(t) = self.thread.take() else { return true };
        let started = std::time::Instant::now();
        while !t.is_finished() {
            if started.elapsed() > limit {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let _ = t.join();
        true
    }

    /// Takes a message from the training thread; returns the checkpoint to load when done.
    pub fn handle(&mut self, m: TrainMsg) -> Option<PathBuf> {
        match m {
            TrainMsg::Progress(Progress::Start { epoch, epochs, batches }) => {
                self.progress = Some((epoch, epochs, 0, batches));
                None
            }
            TrainMsg::Progress(Progress::Batch { epoch, batch, batches, losses }) => {
                let n = self.batches.len() as f64;
                self.batches.push([n, losses.generator, losses.discriminator, losses.mse]);
                if let Some(p) = &mut self.progress {
                    *p = (epoch, p.1, batch, batches);
                }
                None
            }
            TrainMsg::Progress(Progress::Epoch(r)) => {
                self.status = format!("epoch {} done in {:.1} s (val mse {:.5})", r.epoch, r.seconds, r.validation_mse);
                self.epochs_done.push(r);
                None
            }
            TrainMsg::Progress(Progress::Stopped { epoch }) => {
                self.status = format!("cancelled during epoch {}", epoch + 1);
                None
            }
            TrainMsg::Finished(r) => {
                self.stop = None;
                match r {
                    Ok(best) if best.exists() => {
                        self.status = format!("{}; loading {}", self.status, best.display());
                        Some(best)
                    }
                    Ok(_) => None,
                    Err(e) => {
                        self.status = e;
                        None
                    }
                }
            }
        }
    }

    fn default_out(&self) -> PathBuf {
        let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        let base = super::settings::Settings::default_path().and_then(|p| p.parent().map(|d| d.join("runs"))).unwrap_or_else(std::env::temp_dir);
        base.join(format!("{}-{stamp}", self.variant))
    }

    /// Starts a run on `dataset`; messages go to `send`.
    pub fn start(&mut self, dataset: Arc<Dataset>, send: impl Fn(TrainMsg) + Send + 'static) {
        let out = self.out.clone().unwrap_or_else(|| self.default_out());
        let stop = Arc::new(AtomicBool::new(false));
        self.stop = Some(stop.clone());
        self.batches.clear();
        self.epochs_done.clear();
        self.progress = None;
        self.status = format!("training {} into {}", self.variant, out.display());
        let (variant, backend) = (self.variant, self.backend);
        let config = TrainConfig { epochs: self.epochs.max(1), ..TrainConfig::preset(self.preset) };
        self.thread = Some(std::thread::spawn(move || {
            let result = (|| -> Result<PathBuf, String> {
                let model = ModelConfig::paper(variant);
                let device = backend.device()?;
                let data = crate::model::job::TrainingData::new(&dataset, &model);
                let mut trainer = Trainer::new(model, config, device.clone());
                let select = |g: &crate::model::network::Generator| data.selection(g, &model, &device);
                let run = Run {
                    train: &data.train,
                    test: &data.test,
                    data: data.summary.clone(),
                    out: &out,
                    stop: &stop,
                    select: (!data.test_features.is_empty()).then_some(&select as &dyn Fn(&crate::model::network::Generator) -> [f64; 3]),
                };
                training::train(&mut trainer, run, |p| send(TrainMsg::Progress(p))).map_err(|e| e.to_string())?;
                Ok(out.join("best.ckpt"))
            })();
            send(TrainMsg::Finished(result));
        }));
    }

    /// The panel; returns whether the user asked to choose the output folder.
    /// `log`: the loaded checkpoint's own training log (name, epochs), shown beside a live run.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        dataset: Option<Arc<Dataset>>,
        log: Option<(String, &[crate::compare::LogPoint])>,
        send: impl Fn(TrainMsg) + Send + 'static,
    ) -> bool {
        let mut choose = false;
        ui.horizontal_wrapped(|ui| {
            ui.add_enabled_ui(!self.running(), |ui| {
                egui::ComboBox::from_label("variant").selected_text(self.variant.name()).show_ui(ui, |ui| {
                    for v in Variant::ALL {
                        ui.selectable_value(&mut self.variant, v, v.name());
                    }
                });
                let before = self.preset;
                egui::ComboBox::from_label("preset").selected_text(format!("{:?}", self.preset).to_lowercase()).show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.preset, Preset::Quick, "quick");
                    ui.selectable_value(&mut self.preset, Preset::Paper, "paper");
                });
                if before != self.preset {
                    self.epochs = TrainConfig::preset(self.preset).epochs;
                }
                ui.add(egui::DragValue::new(&mut self.epochs).range(1..=1000).prefix("epochs "));
                egui::ComboBox::from_label("backend").selected_text(self.backend.name()).show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.backend, Backend::Wgpu, Backend::Wgpu.name());
                    ui.selectable_value(&mut self.backend, Backend::Cpu, Backend::Cpu.name());
                });
                if ui.button("Output folder…").clicked() {
                    choose = true;
                }
            });
            ui.label(self.out.as_ref().map_or("(a new folder under the config dir)".to_string(), |p| p.display().to_string()));
            ui.separator();
            if self.running() {
                if ui.button("Cancel training").clicked() {
                    self.cancel();
                    self.status = "cancelling after this step…".into();
                }
            } else if ui.add_enabled(dataset.is_some(), egui::Button::new("Start training")).clicked() {
                if let Some(d) = dataset {
                    self.start(d, send);
                }
            }
        });
        if let Some((epoch, epochs, batch, batches)) = self.progress {
            let done = (epoch.saturating_sub(1) * batches + batch) as f32 / (epochs * batches).max(1) as f32;
            ui.add(egui::ProgressBar::new(done).text(format!("epoch {epoch}/{epochs}, batch {batch}/{batches}")));
        }
        if !self.status.is_empty() {
            ui.label(&self.status);
        }
        let h = (ui.available_height() - 4.0).max(60.0);
        ui.horizontal(|ui| {
            let w = ui.available_width() / 2.0 - 6.0;
            Plot::new("batch losses").width(w).height(h).legend(Legend::default()).x_axis_label("batch").show(ui, |p| {
                for (k, name) in [(1, "L_G"), (2, "L_D"), (3, "MSE term")] {
                    let pts: PlotPoints = self.batches.iter().map(|b| [b[0], b[k]]).collect();
                    p.line(Line::new(name, pts));
                }
            });
            Plot::new("epoch validation").width(w).height(h).legend(Legend::default()).x_axis_label("epoch").show(ui, |p| {
                let pts: PlotPoints = self.epochs_done.iter().map(|r| [r.epoch as f64, r.validation_mse]).collect();
                p.line(Line::new("validation MSE", pts));
                let s: PlotPoints = self.epochs_done.iter().filter_map(|r| r.validation_s.map(|s| [r.epoch as f64, s.iter().sum()])).collect();
                p.line(Line::new("S1+S2+S3", s));
                if let Some((name, log)) = log {
                    let mse: PlotPoints = log.iter().map(|r| [r.epoch as f64, r.validation_mse]).collect();
                    p.line(Line::new(format!("{name}: validation MSE"), mse).style(egui_plot::LineStyle::dashed_loose()));
                    let s: PlotPoints = log.iter().filter_map(|r| r.validation_s.map(|s| [r.epoch as f64, s.iter().sum()])).collect();
                    p.line(Line::new(format!("{name}: S1+S2+S3"), s).style(egui_plot::LineStyle::dashed_loose()));
                }
            });
        });
        choose
    }
}
