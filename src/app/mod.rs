//! The workbench window (eframe/egui on wgpu): sample browser, 3D viewport, timeline, plots
//! and training. It only shows and asks: loading, generation, metrics, rendering and training
//! are the library's; long work runs on threads that report back through one channel.

mod annotations;
mod browser;
pub mod handshake;
pub mod dialogs;
mod plots;
pub mod settings;
pub mod timeline;
mod train;
mod viewport;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use eframe::egui;

use crate::data::Dataset;
use crate::eval::{Evaluation, Stage};
use crate::generate::Behaviour;
use crate::inspect::{self, LoadedModel};
use crate::metrics::Scores;
use crate::render::scene::UserSkeleton;
use dialogs::{Dialogs, NativeDialogs, Pick};
use settings::Settings;
use timeline::Playback;

/// How the window starts.
#[derive(Default)]
pub struct Startup {
    /// A dataset folder; `None`: the embedded synthetic set.
    pub data: Option<PathBuf>,
    /// A checkpoint; `None`: the bundled one.
    pub checkpoint: Option<PathBuf>,
    /// Select this sample once loaded (its name, e.g. `P001A005S001`).
    pub sample: Option<String>,
    /// Then go to this frame (10 Hz); `None`: the generated key pose.
    pub frame: Option<usize>,
    /// Save a screenshot of the window here once everything is loaded and drawn, then close.
    pub screenshot: Option<PathBuf>,
    /// Where settings live; `None`: not remembered (tests).
    pub settings_path: Option<PathBuf>,
    /// File dialogs; `None`: the system's.
    pub dialogs: Option<Arc<dyn Dialogs>>,
    /// Do not compute the baselines after the evaluation (tests: they only cost time there).
    pub skip_baselines: bool,
    /// Start the live handshake toward this preset (left, right, high, low, middle) once the
    /// checkpoint is loaded.
    pub handshake: Option<String>,
    /// Where the embedded set's annotations are kept; `None`: the user's data folder.
    pub embedded_annotations: Option<PathBuf>,
    /// Once loaded, play for this many frames, print the frame times, and close.
    pub measure_frames: Option<usize>,
    /// ... while a training run goes on in the background (wgpu backend).
    pub measure_while_training: bool,
}

/// Frame-time measurement of `behave view --measure N`.
struct Measure {
    frames: usize,
    while_training: bool,
    /// Started (and warmed up) at.
    started: Option<std::time::Instant>,
    last: Option<std::time::Instant>,
    intervals_ms: Vec<f64>,
    cpu_ms: Vec<f64>,
    /// Training batches finished when the measured frames began, and when.
    training_from: Option<(usize, std::time::Instant)>,
    /// The viewport's offscreen renders when the measured frames began.
    renders_from: u64,
}

/// Everything background work reports.
enum Msg {
    Dataset(Result<Arc<Dataset>, String>),
    Model(Result<Arc<LoadedModel>, String>),
    Progress(u64, Stage),
    Evaluated(u64, Arc<Evaluation>),
    Baselines(u64, Arc<Evaluation>),
    User(u64, usize, Result<Vec<Option<UserSkeleton>>, String>),
    Picked(Pick, Option<PathBuf>),
    Train(train::TrainMsg),
    Screenshot(Arc<egui::ColorImage>),
}

/// `Current::index` of the live handshake (not a dataset sample).
pub const LIVE: usize = usize::MAX;

/// The sample on screen.
pub struct Current {
    pub index: usize,
    pub name: String,
    pub ground_truth: Behaviour,
    pub generated: Option<Behaviour>,
    pub scores: Option<Scores>,
    /// None until read (a folder's raw frames are read again in the background).
    pub user: Option<Vec<Option<UserSkeleton>>>,
}

/// The workbench app.
pub struct Workbench {
    tx: Sender<Msg>,
    rx: Receiver<Msg>,
    ctx: egui::Context,
    dialogs: Arc<dyn Dialogs>,
    settings: Settings,
    settings_path: Option<PathBuf>,

    pub dataset: Option<Arc<Dataset>>,
    dataset_loading: bool,
    pub model: Option<Arc<LoadedModel>>,
    /// The loaded checkpoint's training log, when it has one.
    model_log: Vec<crate::compare::LogPoint>,
    model_loading: bool,
    /// Bumped whenever the dataset or the model changes: results of older work are dropped.
    generation: u64,
    pub evaluation: Option<Arc<Evaluation>>,
    /// The evaluation again, with the baselines (slower; it follows the first).
    pub baselines: Option<Arc<Evaluation>>,
    eval_progress: Option<Stage>,
    /// Dataset sample index → index into the evaluation's results.
    result_of: Vec<Option<usize>>,

    pub current: Option<Current>,
    pub playback: Playback,
    /// The dataset's annotations (None: not loaded, or its file was refused).
    pub annotations: Option<crate::annotate::Store>,
    embedded_annotations: Option<PathBuf>,
    annotation_panel: annotations::AnnotationPanel,
    pub handshake: handshake::HandshakePanel,
    last_disk_check: std::time::Instant,
    browser: browser::Browser,
    pub viewport: viewport::Viewport,
    plots_tab: plots::Tab,
    training: train::TrainPanel,

    /// A live handshake to start once the model is there (`Startup::handshake`).
    pending_handshake: Option<crate::data::synthetic::scenes::HandshakeTarget>,
    /// The dataset sample shown before the live handshake took the view.
    browser_selection: Option<usize>,
    pending_sample: Option<String>,
    pending_frame: Option<usize>,
    screenshot: Option<PathBuf>,
    screenshot_requested: bool,
    skip_baselines: bool,
    measure: Option<Measure>,
    frames_drawn: u64,
    /// Errors and notes shown in the status bar (newest last).
    pub messages: Vec<String>,
}

impl Workbench {
    pub fn new(cc: &eframe::CreationContext<'_>, startup: Startup) -> Workbench {
        let (tx, rx) = channel();
        let (settings, note) = match &startup.settings_path {
            Some(p) => Settings::load(p),
            None => (Settings::default(), None),
        };
        let viewport = viewport::Viewport::new(cc.wgpu_render_state.as_ref(), &settings);
        let training = train::TrainPanel::for_window(viewport.software_gpu);
        let tab = settings.tab;
        let mut app = Workbench {
            tx,
            rx,
            ctx: cc.egui_ctx.clone(),
            dialogs: startup.dialogs.clone().unwrap_or_else(|| Arc::new(NativeDialogs)),
            playback: Playback::new(0, settings.speed, settings.looping),
            settings,
            settings_path: startup.settings_path.clone(),
            dataset: None,
            dataset_loading: false,
            model: None,
            model_log: Vec::new(),
            model_loading: false,
            generation: 0,
            evaluation: None,
            baselines: None,
            eval_progress: None,
            result_of: Vec::new(),
            current: None,
            annotations: None,
            embedded_annotations: startup.embedded_annotations.clone(),
            annotation_panel: annotations::AnnotationPanel::default(),
            handshake: handshake::HandshakePanel::default(),
            last_disk_check: std::time::Instant::now(),
            browser: browser::Browser::default(),
            viewport,
            plots_tab: tab,
            training,
            browser_selection: None,
            pending_handshake: startup.handshake.as_deref().and_then(crate::handshake::preset),
            pending_sample: startup.sample.clone(),
            pending_frame: startup.frame,
            screenshot: startup.screenshot.clone(),
            screenshot_requested: false,
            skip_baselines: startup.skip_baselines,
            measure: startup.measure_frames.map(|frames| Measure {
                frames,
                while_training: startup.measure_while_training,
                started: None,
                last: None,
                intervals_ms: Vec::new(),
                cpu_ms: Vec::new(),
                training_from: None,
                renders_from: 0,
            }),
            frames_drawn: 0,
            messages: note.into_iter().collect(),
        };
        if app.viewport.error.is_some() {
            app.messages.extend(app.viewport.error.clone());
        }
        app.open_data(startup.data.clone());
        let ck = startup.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path);
        app.open_checkpoint(ck);
        app
    }

    /// Nothing loading or evaluating (the baselines may still be running), no live handshake
    /// running: what tests and `--screenshot` wait for.
    pub fn is_ready(&self) -> bool {
        !self.handshake.running
            && self.pending_handshake.is_none()
            && !self.dataset_loading
            && !self.model_loading
            && self.eval_progress.is_none()
            && self.current.as_ref().is_none_or(|c| c.user.is_some())
            && (self.model.is_none() || self.evaluation.is_some())
    }

    pub fn sample_names(&self) -> Vec<String> {
        self.dataset.iter().flat_map(|d| d.samples.iter().map(|s| s.id.to_string())).collect()
    }

    fn spawn(&self, f: impl FnOnce(&Sender<Msg>) + Send + 'static) {
        let tx = self.tx.clone();
        let ctx = self.ctx.clone();
        std::thread::spawn(move || {
            f(&tx);
            ctx.request_repaint();
        });
    }

    fn ask(&self, what: Pick, start: Option<PathBuf>) {
        let dialogs = self.dialogs.clone();
        self.spawn(move |tx| {
            let answer = dialogs.pick(what, start);
            let _ = tx.send(Msg::Picked(what, answer));
        });
    }

    /// Loads a dataset folder (or the embedded set) in the background.
    pub fn open_data(&mut self, dir: Option<PathBuf>) {
        self.dataset_loading = true;
        if let Some(d) = &dir {
            Settings::remember(&mut self.settings.recent_data, d);
            self.save_settings();
        }
        self.spawn(move |tx| {
            let r = Dataset::open(dir.as_deref()).map(Arc::new).map_err(|e| e.to_string());
            let _ = tx.send(Msg::Dataset(r));
        });
    }

    /// Loads a checkpoint in the background (on the CPU backend: the window generates there).
    pub fn open_checkpoint(&mut self, path: PathBuf) {
        self.model_loading = true;
        if path != crate::model::checkpoint::bundled_path() {
            Settings::remember(&mut self.settings.recent_checkpoints, &path);
            self.save_settings();
        }
        self.spawn(move |tx| {
            let r = LoadedModel::load(&path, &burn::tensor::Device::flex()).map(Arc::new).map_err(|e| e.to_string());
            let _ = tx.send(Msg::Model(r));
        });
    }

    /// Annotates sample `index` over its whole length with `tag` (the browser's "Tag as
    /// misrecognised"), with the loaded checkpoint.
    fn tag_whole_sample(&mut self, index: usize, tag: &str) {
        let (Some(data), Some(store)) = (self.dataset.as_ref(), self.annotations.as_mut()) else { return };
        let Some(s) = data.samples.get(index) else { return };
        let checkpoint = self.model.as_ref().map(|m| m.path.display().to_string());
        if let Err(e) = store.add(&s.id.to_string(), (0, s.features.len().saturating_sub(1)), tag, "", checkpoint) {
            self.messages.push(e.to_string());
        }
        self.browser.invalidate();
    }

    /// Generation and metrics for every sample, then again with the baselines.
    fn evaluate(&mut self) {
        self.generation += 1;
        self.evaluation = None;
        self.baselines = None;
        self.result_of.clear();
        let (Some(model), Some(data)) = (self.model.clone(), self.dataset.clone()) else {
            self.eval_progress = None;
            return;
        };
        self.eval_progress = Some(Stage::Generating { done: 0, total: data.samples.len() });
        let generation = self.generation;
        let ctx = self.ctx.clone();
        let baselines = !self.skip_baselines;
        self.spawn(move |tx| {
            let device = burn::tensor::Device::flex();
            let req = crate::eval::EvalRequest { dataset: &data, split: crate::eval::SplitChoice::All, scenarios: Vec::new(), baselines: Vec::new(), reach: false, baselines_from: None };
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
            if let Ok(classifier) = crate::recognition::classifier::Classifier::bundled(&device) {
                crate::eval::add_recognition(&mut e, &data, &classifier);
            }
            let _ = tx.send(Msg::Evaluated(generation, Arc::new(e)));
            ctx.request_repaint();
            if !baselines {
                return;
            }
            let mut with = inspect::evaluate_all(&model, &data, &device, |_| {});
            if let Ok(classifier) = crate::recognition::classifier::Classifier::bundled(&device) {
                crate::eval::add_recognition(&mut with, &data, &classifier);
            }
            let _ = tx.send(Msg::Baselines(generation, Arc::new(with)));
        });
    }

    /// Shows the live handshake as the current "sample": the user reaching for the target,
    /// the recorded responder of that motion as ground truth, and what the robot did so far.
    fn show_live_handshake(&mut self) {
        let Some(live) = &self.handshake.live else { return };
        if self.current.as_ref().is_some_and(|c| c.index != LIVE) {
            self.browser_selection = self.current.as_ref().map(|c| c.index);
        }
        let generated = live.behaviour(self.handshake.reach);
        let now = generated.len().saturating_sub(1);
        self.current = Some(Current {
            index: LIVE,
            name: "live handshake".into(),
            ground_truth: Behaviour::ground_truth(&live.features),
            generated: Some(generated),
            scores: None,
            user: Some(live.user.clone()),
        });
        self.playback.frames = live.frames();
        self.playback.playing = false;
        self.playback.seek(now);
    }

    /// Shows sample `index` of the dataset.
    pub fn select(&mut self, index: usize) {
        if self.handshake.live.is_some() {
            self.handshake.live = None;
            self.handshake.running = false;
        }
        let Some(data) = self.dataset.clone() else { return };
        let Some(s) = data.samples.get(index) else { return };
        let result = self.result_of.get(index).copied().flatten().and_then(|r| self.evaluation.as_ref().map(|e| &e.results[r]));
        let current = Current {
            index,
            name: s.id.to_string(),
            ground_truth: result.map(|r| r.ground_truth.clone()).unwrap_or_else(|| Behaviour::ground_truth(&s.features)),
            generated: result.map(|r| r.generated.clone()),
            scores: result.map(|r| r.scores),
            user: None,
        };
        let frames = current.ground_truth.len();
        let same = self.current.as_ref().is_some_and(|c| c.index == index);
        let keep_time = same.then(|| self.playback.time);
        self.playback = Playback { time: keep_time.unwrap_or(0.0), frames, playing: self.playback.playing && same, ..self.playback.clone() };
        let user = if same { self.current.take().and_then(|c| c.user) } else { None };
        if !same {
            self.browser.scroll_to_selection = true;
        }
        self.current = Some(Current { user, ..current });
        if self.current.as_ref().is_some_and(|c| c.user.is_none()) {
            let generation = self.generation;
            self.spawn(move |tx| {
                let u = inspect::user_frames(&data, index, frames).map_err(|e| e.to_string());
                let _ = tx.send(Msg::User(generation, index, u));
            });
        }
    }

    pub fn select_by_name(&mut self, name: &str) -> bool {
        let found = self.dataset.as_ref().and_then(|d| d.samples.iter().position(|s| s.id.to_string() == name));
        if let Some(i) = found {
            self.select(i);
        }
        found.is_some()
    }

    pub fn key_poses(&self) -> (Option<usize>, Option<usize>) {
        match self.current.as_ref().and_then(|c| c.scores) {
            Some(s) => (Some(s.key_gt), Some(s.key_gen)),
            None => (self.current.as_ref().and_then(|c| crate::metrics::key_pose(&c.ground_truth.positions).ok()), None),
        }
    }

    fn save_settings(&mut self) {
        self.settings.view = self.viewport.options;
        self.settings.camera = self.viewport.camera.into();
        self.settings.speed = self.playback.speed;
        self.settings.looping = self.playback.looping;
        self.settings.tab = self.plots_tab;
        if let Some(p) = &self.settings_path {
            if let Err(e) = self.settings.save(p) {
                self.messages.push(format!("{}: cannot save the settings: {e}", p.display()));
            }
        }
    }

    fn handle(&mut self, msg: Msg) {
        match msg {
            Msg::Dataset(r) => {
                self.dataset_loading = false;
                match r {
                    Ok(d) => {
                        self.messages.extend(d.warnings.iter().cloned());
                        let path = match &d.origin {
                            crate::data::dataset::Origin::Folder(dir) => crate::annotate::path_for(Some(dir)),
                            crate::data::dataset::Origin::Synthetic(_) => {
                                self.embedded_annotations.clone().unwrap_or_else(|| crate::annotate::path_for(None))
                            }
                        };
                        self.annotations = match crate::annotate::Store::open(&path) {
                            Ok(s) => Some(s),
                            Err(e) => {
                                self.messages.push(e.to_string());
                                None
                            }
                        };
                        self.dataset = Some(d);
                        self.current = None;
                        self.browser.invalidate();
                        self.evaluate();
                        let first = self.pending_sample.clone().and_then(|n| self.dataset.as_ref()?.samples.iter().position(|s| s.id.to_string() == n));
                        if self.pending_sample.is_some() && first.is_none() {
                            self.messages.push(format!("no sample named {} in this dataset", self.pending_sample.take().unwrap_or_default()));
                        }
                        self.select(first.unwrap_or(0));
                    }
                    Err(e) => self.messages.push(e),
                }
            }
            Msg::Model(r) => {
                self.model_loading = false;
                match r {
                    Ok(m) => {
                        self.model_log = match m.training_log() {
                            Some(Ok(log)) => log,
                            Some(Err(e)) => {
                                self.messages.push(e);
                                Vec::new()
                            }
                            None => Vec::new(),
                        };
                        self.model = Some(m);
                        self.evaluate();
                    }
                    Err(e) => self.messages.push(e),
                }
            }
            Msg::Progress(g, s) if g == self.generation => self.eval_progress = Some(s),
            Msg::Evaluated(g, e) if g == self.generation => {
                self.eval_progress = None;
                let n = self.dataset.as_ref().map_or(0, |d| d.samples.len());
                self.result_of = vec![None; n];
                for (k, r) in e.results.iter().enumerate() {
                    if r.index < n {
                        self.result_of[r.index] = Some(k);
                    }
                }
                self.messages.extend(e.report.warnings.iter().cloned());
                self.evaluation = Some(e);
                self.browser.invalidate();
                if let Some(c) = &self.current {
                    let i = c.index;
                    self.select(i);
                }
                if let (Some(t), Some(m)) = (self.pending_handshake.take(), self.model.clone()) {
                    self.handshake.target = t;
                    self.handshake.start(&m);
                    self.plots_tab = plots::Tab::Handshake;
                    self.show_live_handshake();
                }
                if self.pending_sample.take().is_some() || self.screenshot.is_some() {
                    let (_, key_gen) = self.key_poses();
                    if let Some(f) = self.pending_frame.take().or(key_gen) {
                        self.playback.seek(f);
                    }
                }
            }
            Msg::Baselines(g, e) if g == self.generation => self.baselines = Some(e),
            Msg::User(g, index, r) if g == self.generation => match r {
                Ok(u) => {
                    if let Some(c) = self.current.as_mut().filter(|c| c.index == index) {
                        c.user = Some(u);
                    }
                }
                Err(e) => {
                    if let Some(c) = self.current.as_mut().filter(|c| c.index == index) {
                        c.user = Some(Vec::new());
                    }
                    self.messages.push(e);
                }
            },
            Msg::Picked(what, Some(path)) => match what {
                Pick::DataFolder => self.open_data(Some(path)),
                Pick::Checkpoint => self.open_checkpoint(path),
                Pick::SavePng => {
                    let msg = match self.viewport.save_png(&path) {
                        Ok(()) => format!("saved {}", path.display()),
                        Err(e) => e.to_string(),
                    };
                    self.messages.push(msg);
                }
                Pick::TrainingFolder => self.training.out = Some(path),
                Pick::Export => {
                    let msg = self.export(&path).unwrap_or_else(|e| e);
                    self.messages.push(msg);
                }
            },
            Msg::Picked(..) => {}
            Msg::Train(m) => {
                if let Some(best) = self.training.handle(m) {
                    self.open_checkpoint(best);
                }
            }
            Msg::Screenshot(image) => {
                if let Some(path) = self.screenshot.take() {
                    let [w, h] = image.size;
                    let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
                    match crate::render::write_png(&path, &rgba, [w as u32, h as u32]) {
                        Ok(()) => eprintln!("screenshot: {} ({w}×{h})", path.display()),
                        Err(e) => {
                            eprintln!("{e}");
                            SCREENSHOT_FAILED.store(true, std::sync::atomic::Ordering::SeqCst);
                        }
                    }
                    self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            }
            // Results of work for an older dataset or model.
            _ => {}
        }
    }

    /// Writes the shown sample's generated behaviour (or its ground truth, without a model) in
    /// the format its extension names.
    fn export(&self, path: &Path) -> Result<String, String> {
        let c = self.current.as_ref().ok_or("select a sample to export")?;
        let format = crate::export::Format::from_path(path).ok_or_else(|| format!("{}: name it .py (NAOqi), .csv or .json", path.display()))?;
        let (b, what) = match &c.generated {
            Some(g) => (g, "generated"),
            None => (&c.ground_truth, "ground truth"),
        };
        let source = vec![
            format!("behave {} workbench export: {what} behaviour of sample {}", env!("CARGO_PKG_VERSION"), c.name),
            format!("dataset: {}", self.dataset.as_ref().map(|d| d.describe()).unwrap_or_default()),
            format!("checkpoint: {}", self.model.as_ref().map(|m| m.path.display().to_string()).unwrap_or_else(|| "none".into())),
        ];
        let files = crate::export::write_behaviour(b, format, path, &source)?;
        Ok(format!("exported {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" and ")))
    }

    fn keyboard(&mut self, ui: &egui::Ui) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        let (space, left, right, home, end) = ui.input(|i| {
            use egui::Key;
            (i.key_pressed(Key::Space), i.key_pressed(Key::ArrowLeft), i.key_pressed(Key::ArrowRight), i.key_pressed(Key::Home), i.key_pressed(Key::End))
        });
        if space {
            self.playback.toggle();
        }
        if left {
            self.playback.step(-1);
        }
        if right {
            self.playback.step(1);
        }
        if home {
            self.playback.home();
        }
        if end {
            self.playback.end();
        }
    }

    fn dropped_files(&mut self, ui: &egui::Ui) {
        let dropped: Vec<PathBuf> = ui.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect());
        for p in dropped {
            if p.is_dir() {
                self.open_data(Some(p));
            } else if p.extension().is_some_and(|e| e == "ckpt") {
                self.open_checkpoint(p);
            } else if p.file_name().is_some_and(|n| n.to_string_lossy().ends_with(".joint")) {
                let dir = p.parent().map(Path::to_path_buf);
                self.open_data(dir);
            } else {
                self.messages.push(format!("{}: drop a dataset folder, a .joint file or a .ckpt checkpoint", p.display()));
            }
        }
    }

    fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            ui.strong("behave");
            ui.separator();
            if ui.button("Open data…").on_hover_text("An AIR-Act2Act folder (or any folder of .joint files in its layout)").clicked() {
                self.ask(Pick::DataFolder, self.settings.recent_data.first().cloned());
            }
            if ui.button("Embedded data").on_hover_text("The synthetic interactions built into behave").clicked() {
                self.open_data(None);
            }
            ui.menu_button("Recent", |ui| {
                let mut open_data = None;
                let mut open_ck = None;
                ui.label("Datasets");
                for p in &self.settings.recent_data {
                    if ui.button(p.display().to_string()).clicked() {
                        open_data = Some(p.clone());
                    }
                }
                ui.separator();
                ui.label("Checkpoints");
                for p in &self.settings.recent_checkpoints {
                    if ui.button(p.display().to_string()).clicked() {
                        open_ck = Some(p.clone());
                    }
                }
                if let Some(p) = open_data {
                    self.open_data(Some(p));
                }
                if let Some(p) = open_ck {
                    self.open_checkpoint(p);
                }
            });
            ui.separator();
            if ui.button("Open checkpoint…").clicked() {
                self.ask(Pick::Checkpoint, self.settings.recent_checkpoints.first().and_then(|p| p.parent().map(Path::to_path_buf)));
            }
            if ui.button("Bundled checkpoint").clicked() {
                self.open_checkpoint(crate::model::checkpoint::bundled_path());
            }
            ui.separator();
            match &self.dataset {
                Some(d) => ui.label(format!("data: {} ({} samples)", short(&d.describe()), d.samples.len())),
                None if self.dataset_loading => ui.label("loading data…"),
                None => ui.label("no data"),
            };
            match &self.model {
                Some(m) => ui.label(format!("model: {}", m.describe())),
                None if self.model_loading => ui.label("loading checkpoint…"),
                None => ui.label("no model"),
            };
            if let Some(stage) = self.eval_progress {
                let (what, done, total) = match stage {
                    Stage::Generating { done, total } => ("generating", done, total),
                    Stage::Scoring { done, total } => ("scoring", done, total),
                };
                ui.add(egui::ProgressBar::new(done as f32 / total.max(1) as f32).desired_width(160.0).text(format!("{what} {done}/{total}")));
            }
        });
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if let Some(m) = self.messages.last() {
                ui.colored_label(ui.visuals().warn_fg_color, m.as_str()).on_hover_text(self.messages.join("\n"));
                if ui.small_button("Dismiss").clicked() {
                    self.messages.pop();
                }
            } else {
                ui.weak("Space play/pause · Left/Right step · Home/End · drag to orbit, right-drag to pan, scroll to zoom · drop a folder or checkpoint on the window");
            }
        });
    }

    fn transport(&mut self, ui: &mut egui::Ui) {
        let (key_gt, key_gen) = self.key_poses();
        ui.horizontal(|ui| {
            let label = if self.playback.playing { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                self.playback.toggle();
            }
            if ui.button("Step back").clicked() {
                self.playback.step(-1);
            }
            if ui.button("Step forward").clicked() {
                self.playback.step(1);
            }
            ui.checkbox(&mut self.playback.looping, "Loop");
            egui::ComboBox::from_label("Speed").selected_text(format!("{}×", self.playback.speed)).width(60.0).show_ui(ui, |ui| {
                for s in timeline::SPEEDS {
                    ui.selectable_value(&mut self.playback.speed, s, format!("{s}×"));
                }
            });
            ui.separator();
            ui.monospace(format!("{:6.1} s  frame {:>3}/{}", self.playback.seconds(), self.playback.frame(), self.playback.frames.saturating_sub(1)));
            ui.separator();
            if ui.add_enabled(key_gt.is_some(), egui::Button::new("Key pose (ground truth)")).clicked() {
                self.playback.playing = false;
                self.playback.seek(key_gt.unwrap_or(0));
            }
            if ui.add_enabled(key_gen.is_some(), egui::Button::new("Key pose (generated)")).clicked() {
                self.playback.playing = false;
                self.playback.seek(key_gen.unwrap_or(0));
            }
            ui.separator();
            if ui
                .add_enabled(self.current.is_some(), egui::Button::new("Export…"))
                .on_hover_text("The generated behaviour as a NAOqi script for Pepper (.py, with a .json twin), or as .csv / .json")
                .clicked()
            {
                self.ask(Pick::Export, None);
            }
        });
        let ranges = match (&self.annotations, &self.current) {
            (Some(store), Some(c)) => store.for_sample(&c.name).map(|a| (a.start_frame, a.end_frame, egui::Color32::from_rgba_unmultiplied(200, 60, 200, 110))).collect(),
            _ => Vec::new(),
        };
        let markers = timeline::Markers { ground_truth: key_gt, generated: key_gen, ranges };
        let (_, picked) = timeline::scrub_bar(ui, &mut self.playback, &markers);
        if let Some((a, b)) = picked {
            self.annotation_panel.start = a;
            self.annotation_panel.end = b;
            self.plots_tab = plots::Tab::Annotations;
        }
    }
}

impl Workbench {
    /// `--measure`: once ready (and, with training, 20 s into the run) play the sample and
    /// record the interval between frames and eframe's CPU time per frame.
    fn measure_step(&mut self, ui: &egui::Ui, frame: &eframe::Frame) {
        if self.measure.is_none() {
            return;
        }
        ui.ctx().request_repaint();
        if !self.is_ready() || self.baselines.is_none() && !self.skip_baselines {
            return;
        }
        let Some(m) = self.measure.as_mut() else { return };
        let now = std::time::Instant::now();
        let Some(started) = m.started else {
            m.started = Some(now);
            if m.while_training {
                if let Some(d) = self.dataset.clone() {
                    let (tx, ctx) = (self.tx.clone(), self.ctx.clone());
                    self.training.start(d, move |msg| {
                        let _ = tx.send(Msg::Train(msg));
                        ctx.request_repaint();
                    });
                }
            }
            return;
        };
        let warm_up = if m.while_training { 20.0 } else { 1.0 };
        if now.duration_since(started).as_secs_f64() < warm_up {
            return;
        }
        if !self.playback.playing {
            self.playback.looping = true;
            self.playback.toggle();
        }
        if m.training_from.is_none() {
            m.training_from = Some((self.training.batches.len(), now));
            m.renders_from = self.viewport.renders;
        }
        if let Some(last) = m.last {
            m.intervals_ms.push(now.duration_since(last).as_secs_f64() * 1e3);
            m.cpu_ms.push(frame.info().cpu_usage.unwrap_or(0.0) as f64 * 1e3);
        }
        m.last = Some(now);
        if m.intervals_ms.len() >= m.frames {
            let stats = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                (v[v.len() / 2], v[(v.len() * 9 / 10).min(v.len() - 1)])
            };
            let (median, p90) = stats(&mut m.intervals_ms);
            let (cpu, cpu90) = stats(&mut m.cpu_ms);
            let vp: Vec<f64> = self.viewport.render_ms.iter().copied().collect();
            let (vp_median, _) = stats(&mut vp.clone());
            println!(
                "{}: {} frames, interval median {median:.1} ms (p90 {p90:.1}), eframe CPU per frame median {cpu:.1} ms (p90 {cpu90:.1}), viewport submission median {vp_median:.2} ms",
                if m.while_training { "while training" } else { "playing" },
                m.intervals_ms.len()
            );
            println!(
                "viewport: {:.2} offscreen renders per frame at {:?} px",
                (self.viewport.renders - m.renders_from) as f64 / (m.intervals_ms.len() + 1) as f64,
                self.viewport.size()
            );
            if let (true, Some((from, at))) = (m.while_training, m.training_from) {
                let steps = self.training.batches.len() - from;
                let seconds = now.duration_since(at).as_secs_f64();
                println!("training meanwhile: {steps} batches in {seconds:.1} s ({:.2} per second)", steps as f64 / seconds);
            }
            self.training.cancel();
            self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            self.measure = None;
        }
    }
}

/// Set when `--screenshot` could not write its file (the process then exits non-zero).
pub static SCREENSHOT_FAILED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn short(s: &str) -> String {
    if s.chars().count() <= 48 { s.to_string() } else { format!("…{}", s.chars().rev().take(47).collect::<Vec<_>>().into_iter().rev().collect::<String>()) }
}

impl eframe::App for Workbench {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.measure_step(ui, frame);
        while let Ok(m) = self.rx.try_recv() {
            self.handle(m);
        }
        let dt = ui.input(|i| i.stable_dt).min(0.25) as f64;
        let was_playing = self.playback.playing;
        if self.handshake.live.is_some() {
            // Live: time is the robot's steps, not playback.
            if self.handshake.advance(dt, self.playback.speed, self.model.as_deref()) {
                self.show_live_handshake();
            }
            if self.handshake.running {
                ui.ctx().request_repaint();
            }
        } else {
            self.playback.advance(dt.min(0.1));
        }
        self.keyboard(ui);
        self.dropped_files(ui);
        if self.last_disk_check.elapsed() > std::time::Duration::from_secs(1) {
            self.last_disk_check = std::time::Instant::now();
            if let Some(store) = self.annotations.as_mut().filter(|s| s.changed_on_disk()) {
                match store.reload() {
                    Ok(()) => self.messages.push(format!("{}: changed on disk (another window?), reloaded", store.path().display())),
                    Err(e) => self.messages.push(e.to_string()),
                }
                self.browser.invalidate();
            }
        }

        egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        // The scenario charts need room to be read: the panel grows to fit them on that tab.
        let min = if self.plots_tab == plots::Tab::Scenarios { 140.0 + plots::SCENARIO_CHART_MIN_HEIGHT } else { 0.0 };
        egui::Panel::bottom("timeline").resizable(true).default_size(330.0).min_size(min).show(ui, |ui| {
            self.transport(ui);
            ui.separator();
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.plots_tab, plots::Tab::Sample, "Sample curves");
                ui.selectable_value(&mut self.plots_tab, plots::Tab::Scenarios, "Scenario scores");
                ui.selectable_value(&mut self.plots_tab, plots::Tab::Annotations, "Annotations");
                ui.selectable_value(&mut self.plots_tab, plots::Tab::Handshake, "Handshake");
                ui.selectable_value(&mut self.plots_tab, plots::Tab::Training, "Training");
            });
            match self.plots_tab {
                plots::Tab::Sample => plots::sample_curves(ui, self.current.as_ref(), &mut self.playback),
                plots::Tab::Scenarios => plots::scenario_bars(ui, self.evaluation.as_deref(), self.baselines.as_deref()),
                plots::Tab::Annotations => {
                    let (key_gt, key_gen) = self.key_poses();
                    let sample = self.current.as_ref().map(|c| (c.name.as_str(), c.ground_truth.len()));
                    let checkpoint = self.model.as_ref().map(|m| m.path.display().to_string());
                    let on = annotations::Annotating { sample, now: self.playback.frame(), key: key_gen.or(key_gt), checkpoint };
                    let action = self.annotation_panel.ui(ui, self.annotations.as_mut(), on, &mut self.messages);
                    if let annotations::Action::Jump(name, frame) = action {
                        if self.select_by_name(&name) {
                            self.playback.playing = false;
                            self.playback.seek(frame);
                        }
                    }
                    self.browser.invalidate();
                }
                plots::Tab::Handshake => {
                    let had = self.handshake.live.is_some();
                    self.handshake.ui(ui, self.model.as_deref());
                    if self.handshake.live.is_some() {
                        self.show_live_handshake();
                    } else if had {
                        // Back to the dataset's sample.
                        let i = self.browser_selection.unwrap_or(0);
                        self.current = None;
                        self.select(i);
                    }
                }
                plots::Tab::Training => {
                    let (dataset, tx, ctx) = (self.dataset.clone(), self.tx.clone(), self.ctx.clone());
                    let log = (!self.model_log.is_empty()).then(|| (self.model.as_ref().map(|m| m.describe()).unwrap_or_default(), self.model_log.as_slice()));
                    let dialogs_wanted = self.training.ui(ui, dataset, log, move |m| {
                        let _ = tx.send(Msg::Train(m));
                        ctx.request_repaint();
                    });
                    if dialogs_wanted {
                        self.ask(Pick::TrainingFolder, None);
                    }
                }
            }
        });
        let mut picked = browser::Picked::default();
        egui::Panel::left("browser").resizable(true).default_size(self.settings.browser_width).min_size(460.0).show(ui, |ui| {
            picked = self.browser.ui(ui, self.dataset.as_deref(), self.evaluation.as_deref(), &self.result_of, self.annotations.as_ref(), self.current.as_ref().map(|c| c.index));
        });
        if let Some((i, tag)) = picked.tag {
            self.tag_whole_sample(i, &tag);
        }
        if let Some(i) = picked.sample {
            self.select(i);
        }
        // No panel fill under the viewport: the image covers it (one layer less to fill per pixel
        // on a software rasteriser).
        egui::CentralPanel::default().frame(egui::Frame::NONE.inner_margin(4.0)).show(ui, |ui| {
            let (key_gt, key_gen) = self.key_poses();
            let handle = self.handshake.live.is_some().then_some(&mut self.handshake.target);
            let asked = self.viewport.ui(ui, viewport::ViewInput { current: self.current.as_ref(), playback: &self.playback, keys: (key_gt, key_gen), handle });
            let (save, moved) = (asked.save, asked.handle_moved);
            if moved {
                self.handshake.retarget(self.model.as_deref());
            }
            if save {
                self.ask(Pick::SavePng, None);
            }
        });

        if self.playback.playing || was_playing {
            ui.ctx().request_repaint();
        }
        if self.training.running() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
        }
        self.frames_drawn += 1;
        // The screenshot waits until everything is loaded and a few frames have settled.
        if self.screenshot.is_some() && !self.screenshot_requested && self.is_ready() && self.frames_drawn > 5 {
            let tx = self.tx.clone();
            let ctx = ui.ctx().clone();
            ui.ctx().request_screenshot(move |image| {
                let _ = tx.send(Msg::Screenshot(image));
                ctx.request_repaint();
            });
            self.screenshot_requested = true;
        }
        if self.screenshot.is_some() && !self.is_ready() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        }
        if self.frames_drawn % 600 == 0 {
            self.save_settings();
        }
    }
}

impl Drop for Workbench {
    fn drop(&mut self) {
        self.save_settings();
        if !self.training.cancel_and_wait(std::time::Duration::from_secs(15)) {
            // Still in its first step (kernel compilation on a software GPU). Leave now rather
            // than tear the GPU down under it; the run's files of its last epoch are intact
            // (every write is atomic).
            eprintln!("training did not stop within 15 s; its last finished epoch is saved in its folder");
            std::process::exit(0);
        }
    }
}

/// `behave view`: opens the window and runs until it is closed.
pub fn run(startup: Startup) -> anyhow::Result<()> {
    let screenshot = startup.screenshot.is_some();
    let options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default().with_title("behave workbench").with_inner_size([1600.0, 1000.0]).with_drag_and_drop(true),
        ..Default::default()
    };
    let mut options = options;
    if std::env::var_os("BEHAVE_NO_VSYNC").is_some() {
        options.wgpu_options.surface.present_mode = eframe::egui_wgpu::wgpu::PresentMode::AutoNoVsync;
    }
    let startup = Startup { settings_path: startup.settings_path.or_else(Settings::default_path), ..startup };
    eframe::run_native("behave", options, Box::new(move |cc| Ok(Box::new(Workbench::new(cc, startup)))))
        .map_err(|e| anyhow::anyhow!("cannot open the workbench window: {e}"))?;
    if screenshot && SCREENSHOT_FAILED.load(std::sync::atomic::Ordering::SeqCst) {
        anyhow::bail!("the screenshot could not be written");
    }
    Ok(())
}
