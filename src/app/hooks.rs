//! What the command line asks of a window beyond the user's clicks, kept out of the state:
//! the sample, frame and live handshake to show once loaded (`behave view --sample --frame
//! --handshake`), the screenshot (`--screenshot`) and the frame-time measurement (`--measure`).

use std::path::PathBuf;

use eframe::egui;

use super::Workbench;
use super::command::Command;
use super::state::State;
use super::state::Tab;
use crate::data::synthetic::scenes::HandshakeTarget;

/// Set when `--screenshot` could not write its file (the process then exits non-zero).
pub static SCREENSHOT_FAILED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

#[derive(Default)]
pub struct Hooks {
    /// Select this sample once loaded (its name)...
    pub sample: Option<String>,
    /// ... and go to this frame; None: its generated key pose.
    pub frame: Option<usize>,
    /// Start the live handshake toward this target once the checkpoint is evaluated.
    pub handshake: Option<HandshakeTarget>,
    pub screenshot: Option<PathBuf>,
    screenshot_requested: bool,
    measure: Option<Measure>,
    pub frames_drawn: u64,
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

impl Hooks {
    pub fn new(startup: &super::Startup) -> Hooks {
        Hooks {
            sample: startup.sample.clone(),
            frame: startup.frame,
            handshake: startup.handshake.as_deref().and_then(crate::handshake::preset),
            screenshot: startup.screenshot.clone(),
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
            ..Hooks::default()
        }
    }

    /// The first evaluation is in: go to the asked frame (or the generated key pose), start
    /// the asked live handshake.
    pub fn evaluated(&mut self, queue: &mut Vec<Command>, state: &State) {
        if (self.sample.take().is_some() || self.screenshot.is_some())
            && let Some(f) = self.frame.take().or(state.key_poses().1)
        {
            queue.push(Command::Seek(f));
        }
        if let (Some(t), true) = (self.handshake.take(), state.model.is_some()) {
            queue.extend([Command::SetHandTarget(t), Command::StartHandshake, Command::SetTab(Tab::Handshake)]);
        }
    }

    pub fn write_screenshot(&mut self, image: &egui::ColorImage, ctx: &egui::Context) {
        let Some(path) = self.screenshot.take() else { return };
        let [w, h] = image.size;
        let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
        match crate::render::write_png(&path, &rgba, [w as u32, h as u32]) {
            Ok(()) => eprintln!("screenshot: {} ({w}×{h})", path.display()),
            Err(e) => {
                eprintln!("{e}");
                SCREENSHOT_FAILED.store(true, std::sync::atomic::Ordering::SeqCst);
            }
        }
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }
}

impl Workbench {
    /// After the frame: the screenshot waits until everything is loaded and a few frames
    /// have settled.
    pub(super) fn screenshot_step(&mut self, ui: &egui::Ui) {
        self.hooks.frames_drawn += 1;
        if self.hooks.screenshot.is_none() {
            return;
        }
        if !self.is_ready() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        } else if !self.hooks.screenshot_requested && self.hooks.frames_drawn > 5 {
            let send = self.jobs.sender(super::jobs::Msg::Screenshot);
            ui.ctx().request_screenshot(send);
            self.hooks.screenshot_requested = true;
        }
    }

    /// `--measure`: once ready (and, with training, 20 s into the run) play the sample and
    /// record the interval between frames and eframe's CPU time per frame.
    pub(super) fn measure_step(&mut self, ui: &egui::Ui, frame: &eframe::Frame) {
        if self.hooks.measure.is_none() {
            return;
        }
        ui.ctx().request_repaint();
        if !self.is_ready() || self.state.baselines.is_none() && !self.jobs.skips_baselines() {
            return;
        }
        let Some(m) = self.hooks.measure.as_mut() else { return };
        let now = std::time::Instant::now();
        let Some(started) = m.started else {
            m.started = Some(now);
            if m.while_training {
                self.queue.push(Command::StartTraining(self.panels.training.request()));
            }
            return;
        };
        let warm_up = if m.while_training { 20.0 } else { 1.0 };
        if now.duration_since(started).as_secs_f64() < warm_up {
            return;
        }
        if !self.state.playback.playing {
            self.queue.extend([Command::SetLooping(true), Command::Play]);
        }
        let (training, viewport) = (&mut self.state.training, &self.panels.viewport);
        if m.training_from.is_none() {
            m.training_from = Some((training.batches.len(), now));
            m.renders_from = viewport.renders;
        }
        if let Some(last) = m.last {
            m.intervals_ms.push(now.duration_since(last).as_secs_f64() * 1e3);
            m.cpu_ms.push(frame.info().cpu_usage.unwrap_or(0.0) as f64 * 1e3);
        }
        m.last = Some(now);
        if m.intervals_ms.len() < m.frames {
            return;
        }
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2], v[(v.len() * 9 / 10).min(v.len() - 1)])
        };
        let (median, p90) = stats(&mut m.intervals_ms);
        let (cpu, cpu90) = stats(&mut m.cpu_ms);
        let (vp_median, _) = stats(&mut viewport.render_ms.iter().copied().collect());
        println!(
            "{}: {} frames, interval median {median:.1} ms (p90 {p90:.1}), eframe CPU per frame median {cpu:.1} ms (p90 {cpu90:.1}), viewport submission median {vp_median:.2} ms",
            if m.while_training { "while training" } else { "playing" },
            m.intervals_ms.len()
        );
        println!(
            "viewport: {:.2} offscreen renders per frame at {:?} px",
            (viewport.renders - m.renders_from) as f64 / (m.intervals_ms.len() + 1) as f64,
            viewport.size()
        );
        if let (true, Some((from, at))) = (m.while_training, m.training_from) {
            let steps = training.batches.len() - from;
            let seconds = now.duration_since(at).as_secs_f64();
            println!("training meanwhile: {steps} batches in {seconds:.1} s ({:.2} per second)", steps as f64 / seconds);
        }
        training.cancel();
        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        self.hooks.measure = None;
    }
}
