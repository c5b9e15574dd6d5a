//! The workbench window (eframe/egui on wgpu): sample browser, 3D viewport, timeline, plots
//! and training. It only shows and asks: loading, generation, metrics, rendering and training
//! are the library's. One [`State`] holds what is shown; panels read it and push
//! [`Command`]s, which this shell applies in order once per frame; long work runs on threads
//! that report back through one channel ([`jobs`]).

mod annotations;
mod apply;
mod background;
mod bars;
mod browser;
pub mod command;
pub mod dialogs;
mod frame_hooks;
pub mod handshake;
mod hooks;
mod jobs;
pub mod live;
mod plots;
pub mod settings;
mod startup;
pub mod state;
pub mod timeline;
mod train;
mod view;
mod viewport;

use std::path::PathBuf;
use std::sync::Arc;

use eframe::egui;

pub use browser::VersusFilter;
pub use command::{Command, Edit, KeyPose};
use dialogs::NativeDialogs;
pub use hooks::SCREENSHOT_FAILED;
use settings::Settings;
pub use startup::Startup;
pub use state::{Current, Selection, State};
use timeline::Playback;
pub use view::{Level, Notice, Tab, View};
pub use viewport::{Framing, Label};

/// Each panel's own state (what the user is typing, sorting, the camera and the GPU side of
/// the view), none of it the domain's.
struct Panels {
    browser: browser::Browser,
    viewport: viewport::Viewport,
    annotations: annotations::AnnotationPanel,
    scores: plots::ScoresPanel,
    training: train::TrainForm,
}

/// The workbench app.
pub struct Workbench {
    pub state: State,
    /// Commands pushed this frame, applied at its end.
    queue: Vec<Command>,
    panels: Panels,
    jobs: jobs::Jobs,
    hooks: hooks::Hooks,
    settings: Settings,
    settings_path: Option<PathBuf>,
    embedded_annotations: Option<PathBuf>,
    last_disk_check: std::time::Instant,
}

impl Workbench {
    pub fn new(cc: &eframe::CreationContext<'_>, startup: Startup) -> Workbench {
        let (settings, note) = match &startup.settings_path {
            Some(p) => Settings::load(p),
            None => (Settings::default(), None),
        };
        let viewport = viewport::Viewport::new(cc.wgpu_render_state.as_ref(), &settings);
        let view = View { options: settings.view, filmstrip: false, reach: false };
        let mut state = State::new(Playback::new(0, settings.speed, settings.looping), view, settings.tab);
        state.messages.extend(note.map(Notice::warning));
        state.messages.extend(viewport.error.clone().map(Notice::error));
        let dialogs = startup.dialogs.clone().unwrap_or_else(|| Arc::new(NativeDialogs));
        // One pass more than egui's default: a frame that applies commands is drawn again
        // (`apply_queued`), and that pass may still need egui's own sizing pass (a grid shown
        // for the first time).
        cc.egui_ctx.options_mut(|o| o.max_passes = std::num::NonZeroUsize::new(3).expect("3 > 0"));
        let mut app = Workbench {
            state,
            queue: Vec::new(),
            panels: Panels {
                browser: browser::Browser::default(),
                training: train::TrainForm::for_window(viewport.software_gpu),
                viewport,
                annotations: annotations::AnnotationPanel::default(),
                scores: plots::ScoresPanel::default(),
            },
            jobs: jobs::Jobs::new(cc.egui_ctx.clone(), dialogs, startup.skip_baselines),
            hooks: hooks::Hooks::new(&startup),
            settings,
            settings_path: startup.settings_path.clone(),
            embedded_annotations: startup.embedded_annotations.clone(),
            last_disk_check: std::time::Instant::now(),
        };
        app.queue.push(Command::OpenData(startup.data.clone()));
        app.queue.push(Command::OpenCheckpoint(startup.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path)));
        if let Some(b) = &startup.checkpoint_b {
            app.queue.push(Command::OpenCheckpointB(b.clone()));
        }
        app
    }

    /// Nothing loading, evaluating or queued (the baselines may still be running), no live
    /// handshake running or asked for: what tests and `--screenshot` wait for.
    pub fn is_ready(&self) -> bool {
        self.queue.is_empty() && self.hooks.handshake.is_none() && self.state.is_settled()
    }

    /// The 3D view (tests read the scene it drew).
    pub fn viewport(&self) -> &viewport::Viewport {
        &self.panels.viewport
    }

    fn save_settings(&mut self) {
        let s = &mut self.settings;
        s.view = self.state.view.options;
        s.camera = self.panels.viewport.free_camera().into();
        s.speed = self.state.playback.speed;
        s.looping = self.state.playback.looping;
        s.tab = self.state.tab;
        if let Some(p) = &self.settings_path
            && let Err(e) = s.save(p)
        {
            self.state.messages.push(Notice::error(format!("{}: cannot save the settings: {e}", p.display())));
        }
    }

    /// Time moves: playback, or the live handshake's steps (one per 0.1 s at the speed).
    fn advance(&mut self, ui: &egui::Ui) {
        let dt = ui.input(|i| i.stable_dt).min(0.25) as f64;
        let s = &mut self.state;
        if s.live.running() {
            // The view follows the loop while it shows it (another sample may be selected meanwhile).
            if s.live.poll() && matches!(s.current.as_ref().map(|c| c.selection), Some(Selection::LiveStream { .. })) {
                s.show_live_stream();
            }
            // The loop runs on its own thread: look again soon.
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        } else if s.handshake.live.is_some() {
            if s.handshake.advance(dt, s.playback.speed, s.model.as_deref()) {
                s.show_live_handshake();
            }
            if s.handshake.running {
                ui.ctx().request_repaint();
            }
        } else {
            s.playback.advance(dt.min(0.1));
        }
    }

    /// Another window (or an editor) changed the annotations file: take its version.
    fn check_annotations_on_disk(&mut self) {
        if self.last_disk_check.elapsed() < std::time::Duration::from_secs(1) {
            return;
        }
        self.last_disk_check = std::time::Instant::now();
        if let Some(store) = self.state.annotations.as_mut().filter(|s| s.changed_on_disk()) {
            let notice = match store.reload() {
                Ok(()) => Notice::info(format!("{}: changed on disk (another window?), reloaded", store.path().display())),
                Err(e) => Notice::error(e),
            };
            self.state.messages.push(notice);
            self.panels.browser.invalidate();
        }
    }

    /// The tabs under the timeline.
    fn tab(&mut self, ui: &mut egui::Ui, cmds: &mut Vec<Command>) {
        let s = &self.state;
        match s.tab {
            Tab::Sample => plots::sample_curves(ui, s.current.as_ref(), &s.playback, cmds),
            Tab::Scenarios => {
                self.panels.scores.ui(ui, s.evaluation.as_ref(), s.baselines.as_deref(), s.dataset.as_deref(), s.annotations.as_ref())
            }
            Tab::Annotations => {
                let (key_gt, key_gen) = s.key_poses();
                let sample = s.current.as_ref().map(|c| (c.name.as_str(), c.ground_truth().len()));
                let on = annotations::Annotating { sample, now: s.playback.frame(), key: key_gen.or(key_gt) };
                self.panels.annotations.ui(ui, s.annotations.as_ref(), on, cmds);
            }
            Tab::Handshake => handshake::ui(ui, &s.handshake, s.model.is_some(), cmds),
            Tab::Live => live::ui(ui, &s.live, s.model.is_some(), cmds),
            Tab::Training => {
                let log =
                    (!s.model_log.is_empty()).then(|| (s.model.as_ref().map(|m| m.describe()).unwrap_or_default(), s.model_log.as_slice()));
                self.panels.training.ui(ui, &s.training, s.dataset.is_some(), log, cmds);
            }
        }
    }
}

impl eframe::App for Workbench {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        // A pass drawn again after commands (see `apply_queued`) has no input and takes no time.
        let first_pass = ui.ctx().current_pass_index() == 0;
        let was_playing = self.state.playback.playing;
        if first_pass {
            self.measure_step(ui, frame);
            while let Ok(m) = self.jobs.rx.try_recv() {
                self.receive(m);
            }
            self.advance(ui);
            self.check_annotations_on_disk();
            let s = &mut self.state;
            if let Some(v) = s.versus.as_mut()
                && v.refresh(s.evaluation.as_deref(), s.annotations.as_ref())
            {
                self.panels.browser.invalidate();
            }
        }

        let mut cmds = std::mem::take(&mut self.queue);
        bars::keyboard(ui, &mut cmds);
        bars::dropped_files(ui, &mut cmds);
        egui::Panel::top("top").show(ui, |ui| bars::top_bar(ui, &self.state, &self.settings, &mut cmds));
        egui::Panel::bottom("status").show(ui, |ui| bars::status_bar(ui, &self.state, &mut cmds));
        // The scenario charts need room to be read: the panel grows to fit them on that tab.
        let min = if self.state.tab == Tab::Scenarios { 140.0 + plots::SCENARIO_CHART_MIN_HEIGHT } else { 0.0 };
        egui::Panel::bottom("timeline").resizable(true).default_size(330.0).min_size(min).show(ui, |ui| {
            bars::transport(ui, &self.state, &mut cmds);
            ui.separator();
            bars::tabs(ui, &self.state, &mut cmds);
            self.tab(ui, &mut cmds);
        });
        egui::Panel::left("browser").resizable(true).default_size(self.settings.browser_width).min_size(460.0).show(ui, |ui| {
            self.panels.browser.ui(ui, &self.state, &mut cmds);
        });
        // No panel fill under the viewport: the image covers it (one layer less to fill per pixel
        // on a software rasteriser).
        egui::CentralPanel::default().frame(egui::Frame::NONE.inner_margin(4.0)).show(ui, |ui| {
            self.panels.viewport.ui(ui, &self.state, &mut cmds);
        });
        self.queue = cmds;
        let applied = !self.queue.is_empty();
        if self.apply_queued() {
            ui.ctx().request_discard("commands applied: draw what they changed");
        } else if applied {
            ui.ctx().request_repaint();
        }

        if self.state.playback.playing || was_playing {
            ui.ctx().request_repaint();
        }
        if self.state.training.running() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
        }
        if !first_pass {
            return;
        }
        self.screenshot_step(ui);
        if self.hooks.frames_drawn.is_multiple_of(600) {
            self.save_settings();
        }
    }
}

impl Drop for Workbench {
    fn drop(&mut self) {
        self.save_settings();
        if !self.state.training.cancel_and_wait(std::time::Duration::from_secs(15)) {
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
    let mut options = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default()
            .with_title("behave workbench")
            .with_inner_size([1600.0, 1000.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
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
