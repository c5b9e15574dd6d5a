//! What the command line asks of a window beyond the user's clicks, kept out of the state:
//! the sample, frame and live handshake to show once loaded (`behave view --sample --frame
//! --handshake`), the screenshot (`--screenshot`) and the frame-time measurement (`--measure`).

use std::path::PathBuf;

use eframe::egui;

use super::command::Command;
use super::state::State;
use super::view::Tab;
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
    pub(super) screenshot_requested: bool,
    pub(super) measure: Option<Measure>,
    pub frames_drawn: u64,
}

/// Frame-time measurement of `behave view --measure N`.
pub(super) struct Measure {
    pub(super) frames: usize,
    pub(super) while_training: bool,
    /// Started (and warmed up) at.
    pub(super) started: Option<std::time::Instant>,
    pub(super) last: Option<std::time::Instant>,
    pub(super) intervals_ms: Vec<f64>,
    pub(super) cpu_ms: Vec<f64>,
    /// Training batches finished when the measured frames began, and when.
    pub(super) training_from: Option<(usize, std::time::Instant)>,
    /// The viewport's offscreen renders when the measured frames began.
    pub(super) renders_from: u64,
}

impl Hooks {
    pub fn new(startup: &super::startup::Startup) -> Hooks {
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
