//! Training from the window: choose variant, preset, backend and epochs, train in a background
//! thread (the library's training loop, as `behave train` runs it) with live loss curves and
//! progress, cancel, and load the best checkpoint when it is done.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use crate::data::Dataset;
use crate::model::training::{self, Preset, Progress, TrainConfig};
use crate::model::{Backend, Variant};

use super::command::{Command, TrainRequest};

pub enum TrainMsg {
    Progress(Progress),
    Finished(anyhow::Result<PathBuf>),
}

/// The Training tab's form (the panel's own state).
pub struct TrainForm {
    pub variant: Variant,
    pub preset: Preset,
    pub backend: Backend,
    pub epochs: usize,
    pub out: Option<PathBuf>,
    /// Train at the lowest scheduling priority, so the window's frames come first (default;
    /// `BEHAVE_TRAIN_PRIORITY=normal` starts with it off, to measure the difference).
    pub background_priority: bool,
}

impl TrainForm {
    /// The form of a window on this adapter: training defaults to the wgpu backend on a GPU,
    /// to the CPU backend when the adapter is itself a CPU (burn's kernels on lavapipe run far
    /// slower than on the CPU backend, and the first step spends minutes compiling them).
    pub fn for_window(software_gpu: bool) -> TrainForm {
        TrainForm {
            variant: Variant::Full,
            preset: Preset::Quick,
            backend: if software_gpu { Backend::Cpu } else { Backend::Wgpu },
            epochs: TrainConfig::quick().epochs,
            out: None,
            background_priority: std::env::var("BEHAVE_TRAIN_PRIORITY").as_deref() != Ok("normal"),
        }
    }

    pub fn request(&self) -> TrainRequest {
        TrainRequest {
            variant: self.variant,
            preset: self.preset,
            backend: self.backend,
            epochs: self.epochs,
            out: self.out.clone(),
            background_priority: self.background_priority,
        }
    }

    /// The tab: the form, start/cancel, progress and the loss curves. `log`: the loaded
    /// checkpoint's own training log (name, epochs), shown beside a live run.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        run: &TrainingRun,
        has_data: bool,
        log: Option<(String, &[crate::compare::LogPoint])>,
        cmds: &mut Vec<Command>,
    ) {
        ui.horizontal_wrapped(|ui| {
            ui.add_enabled_ui(!run.running(), |ui| {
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
                ui.checkbox(&mut self.background_priority, "background").on_hover_text(
                    "Train at the lowest CPU priority: the window stays smooth and training takes what it leaves (on a small machine with a software GPU, little while the view plays). Off: both share the cores equally.",
                );
                if ui.button("Output folder…").clicked() {
                    cmds.push(Command::Ask(super::dialogs::Pick::TrainingFolder));
                }
            });
            ui.label(self.out.as_ref().map_or("(a new folder under the config dir)".to_string(), |p| p.display().to_string()));
            ui.separator();
            if run.running() {
                if ui.button("Cancel training").clicked() {
                    cmds.push(Command::CancelTraining);
                }
            } else if ui.add_enabled(has_data, egui::Button::new("Start training")).clicked() {
                cmds.push(Command::StartTraining(self.request()));
            }
        });
        run.ui(ui, log);
    }
}

/// A training run of the window (part of its state): the thread, its stop flag and what it
/// reported so far.
#[derive(Default)]
pub struct TrainingRun {
    stop: Option<Arc<AtomicBool>>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// (batch number over the run, L_G, L_D, MSE term).
    pub batches: Vec<[f64; 4]>,
    pub epochs_done: Vec<training::EpochRecord>,
    progress: Option<(usize, usize, usize, usize)>,
    status: String,
}

impl TrainingRun {
    pub fn running(&self) -> bool {
        self.stop.is_some()
    }

    pub fn cancel(&mut self) {
        if let Some(s) = &self.stop {
            s.store(true, Ordering::SeqCst);
            self.status = "cancelling after this step…".into();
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
                let d = r.discriminator_accuracy.map(|a| format!(", D right {:.0} %: 50 % is chance", 100.0 * a)).unwrap_or_default();
                self.status = format!("epoch {} done in {:.1} s (val mse {:.5}{d})", r.epoch, r.seconds, r.validation_mse);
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
                        self.status = format!("{e:#}");
                        None
                    }
                }
            }
        }
    }

    /// Starts a run of `req` on `dataset`; messages go to `send`.
    pub fn start(&mut self, req: &TrainRequest, dataset: Arc<Dataset>, send: impl Fn(TrainMsg) + Send + Sync + 'static) {
        if self.running() {
            return;
        }
        let out = req.out.clone().unwrap_or_else(|| default_out(req.variant));
        let stop = Arc::new(AtomicBool::new(false));
        self.stop = Some(stop.clone());
        self.batches.clear();
        self.epochs_done.clear();
        self.progress = None;
        self.status = format!("training {} into {}", req.variant, out.display());
        let (variant, backend, background) = (req.variant, req.backend, req.background_priority);
        let config = TrainConfig { epochs: req.epochs.max(1), ..TrainConfig::preset(req.preset) };
        self.thread = Some(std::thread::spawn(move || {
            // Background work: the window's frames come first. Set before anything below
            // starts threads, so the training pool and a software GPU's compute threads
            // (lavapipe starts them with burn's wgpu device) inherit it.
            let result = training_pool(background).and_then(|pool| {
                pool.install(|| -> anyhow::Result<PathBuf> {
                    // The same job `behave train` runs: run.json, checkpoints, selection.
                    let job = crate::model::job::TrainJob {
                        dataset: &dataset,
                        model: crate::model::ModelConfig::paper(variant),
                        backend,
                        out: out.clone(),
                        start: crate::model::job::Start::Fresh { config, init: None, fine_tune: None },
                        command: vec!["behave view".into(), "(Training tab)".into()],
                        keep_epochs: false,
                    };
                    crate::model::job::run(job, &stop, |event| {
                        if let crate::model::job::JobEvent::Progress(p) = event {
                            send(TrainMsg::Progress(p.clone()));
                        }
                    })?;
                    Ok(out.join("best.ckpt"))
                })
            });
            send(TrainMsg::Finished(result));
        }));
    }

    /// Progress, status and the loss curves.
    fn ui(&self, ui: &mut egui::Ui, log: Option<(String, &[crate::compare::LogPoint])>) {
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
                let s: PlotPoints =
                    self.epochs_done.iter().filter_map(|r| r.validation_s.map(|s| [r.epoch as f64, s.iter().sum()])).collect();
                p.line(Line::new("S1+S2+S3", s));
                if let Some((name, log)) = log {
                    let mse: PlotPoints = log.iter().map(|r| [r.epoch as f64, r.validation_mse]).collect();
                    p.line(Line::new(format!("{name}: validation MSE"), mse).style(egui_plot::LineStyle::dashed_loose()));
                    let s: PlotPoints = log.iter().filter_map(|r| r.validation_s.map(|s| [r.epoch as f64, s.iter().sum()])).collect();
                    p.line(Line::new(format!("{name}: S1+S2+S3"), s).style(egui_plot::LineStyle::dashed_loose()));
                }
            });
        });
    }
}

/// A new run folder under the config directory.
fn default_out(variant: Variant) -> PathBuf {
    let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let base =
        super::settings::Settings::default_path().and_then(|p| p.parent().map(|d| d.join("runs"))).unwrap_or_else(std::env::temp_dir);
    base.join(format!("{variant}-{stamp}"))
}

/// Lowers the calling thread's priority to the lowest (when `background`), then starts the pool a run's rayon work
/// (the host engine's shards, burn's CPU kernels) goes to, with as many threads as cores; its
/// threads inherit the priority. The default pool is shared with the window's own background
/// work and was started at normal priority.
fn training_pool(background: bool) -> anyhow::Result<rayon::ThreadPool> {
    if background {
        lower_this_threads_priority();
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(std::thread::available_parallelism().map_or(2, |n| n.get()))
        .thread_name(|i| format!("behave-train-{i}"))
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the training threads: {e}"))
}

/// Gives the calling thread the lowest scheduling priority (nice 19); threads it starts later
/// inherit it. On a 2-core machine with a software GPU, training at equal priority took half
/// of the cores the window's rasterizer needs (docs/PERFORMANCE.md, the workbench).
fn lower_this_threads_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority on this thread's own id only changes its scheduling weight.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19);
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    fn this_threads_nice() -> i32 {
        // SAFETY: reads this thread's own priority.
        unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) }
    }

    #[test]
    fn a_run_and_every_thread_of_its_pool_run_at_the_lowest_priority() {
        let before = this_threads_nice();
        let (run, pool) = std::thread::spawn(|| {
            let pool = super::training_pool(true).unwrap();
            let pool_threads = pool.broadcast(|_| this_threads_nice());
            // What the run starts later (a software GPU's threads) inherits it too.
            let started_later = std::thread::spawn(this_threads_nice).join().unwrap();
            (vec![this_threads_nice(), started_later], pool_threads)
        })
        .join()
        .unwrap();
        assert_eq!(run, vec![19, 19]);
        assert_eq!(pool.len(), std::thread::available_parallelism().map_or(2, |n| n.get()));
        assert!(pool.iter().all(|&n| n == 19), "{pool:?}");
        // Only the run's own threads: the caller keeps its priority.
        assert_eq!(this_threads_nice(), before);
    }
}
