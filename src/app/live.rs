//! The Live source: `behave live` inside the window. Where the stream comes from, where the
//! robot is, reach and the recording folder; start and stop; the incoming user and the robot's
//! answer in the view, the link's health here. The loop is the library's ([`crate::live`]) on
//! a thread of its own; this only starts it, reads its status and shows it.

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use eframe::egui;

use crate::data::placement::UserSkeleton;
use crate::inspect::LoadedModel;
use crate::live::record::{Finished, SessionFiles};
use crate::live::session::{LiveConfig, LiveLoop};
use crate::live::{Endpoint, LiveHandle, LiveOptions, LiveStatus, RobotTarget};
use crate::robot::PepperAngles;

use super::command::Command;

/// The most steps the view keeps (10 minutes at 10 Hz); older ones scroll out.
pub const KEPT_STEPS: usize = 6000;

/// How the last run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Stopped; what was recorded, if anything (one line).
    Stopped(String),
    /// The loop failed (why, one line).
    Failed(String),
}

/// What the Live tab asks for (the form) and what the running loop has shown so far.
pub struct LiveSource {
    pub from: String,
    pub to: String,
    pub reach: bool,
    pub record: String,
    handle: Option<LiveHandle>,
    thread: Option<std::thread::JoinHandle<Result<Option<Finished>, crate::live::LiveError>>>,
    /// The latest status read from the loop.
    pub status: LiveStatus,
    /// Per step shown: the user and the command.
    pub user: Vec<Option<UserSkeleton>>,
    pub commanded: Vec<PepperAngles>,
    /// The robot's own angles read back at each step (None: none read yet, or no robot).
    pub sensed: Vec<Option<PepperAngles>>,
    seen_steps: u64,
    /// The last run's end: where it was recorded, or why it stopped.
    pub outcome: Option<Outcome>,
}

impl Default for LiveSource {
    fn default() -> Self {
        LiveSource {
            from: "tcp://127.0.0.1:5800".into(),
            to: String::new(),
            reach: true,
            record: String::new(),
            handle: None,
            thread: None,
            status: LiveStatus::default(),
            user: Vec::new(),
            commanded: Vec::new(),
            sensed: Vec::new(),
            seen_steps: 0,
            outcome: None,
        }
    }
}

impl LiveSource {
    pub fn running(&self) -> bool {
        self.thread.is_some()
    }

    /// Starts the loop with the form's settings and `model` (an error says which field is wrong).
    pub fn start(&mut self, model: &LoadedModel) -> anyhow::Result<()> {
        if self.running() {
            return Ok(());
        }
        let from = Endpoint::parse(self.from.trim())?;
        let to = if self.to.trim().is_empty() { RobotTarget::None } else { RobotTarget::parse(self.to.trim(), None)? };
        if let RobotTarget::Naoqi(link) = &to {
            crate::live::naoqi::check(&link.url)?;
        }
        let record = match self.record.trim() {
            "" => None,
            dir => {
                let dir = PathBuf::from(dir);
                std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
                Some(SessionFiles::next_free(&dir, 900, crate::data::scenario::ScenarioId(0)))
            }
        };
        let session = LiveConfig { reach: self.reach, ..LiveConfig::default() };
        let link_log = record.as_ref().map(SessionFiles::link_log);
        let opts = LiveOptions {
            from,
            to,
            session,
            record,
            link_log,
            exit_on_disconnect: false,
            max_seconds: None,
            arms_protection: true,
            motion: crate::live::MotionMode::default(),
        };
        let ck = &model.checkpoint;
        let live = LiveLoop::new(ck.header.model, crate::model::host::HostGenerator::new(&ck.generator), session);
        let handle = LiveHandle::default();
        let h = handle.clone();
        let thread = std::thread::Builder::new()
            .name("live".into())
            .spawn(move || crate::live::run(live, &opts, &h, |_| {}))
            .map_err(|e| anyhow::anyhow!("cannot start the live loop: {e}"))?;
        self.handle = Some(handle);
        self.thread = Some(thread);
        self.user.clear();
        self.commanded.clear();
        self.sensed.clear();
        self.seen_steps = 0;
        self.outcome = None;
        self.status = LiveStatus::default();
        Ok(())
    }

    /// Asks the loop to stop (it returns the robot to rest and finishes the recording).
    pub fn stop(&mut self) {
        if let Some(h) = &self.handle {
            h.stop.store(true, Ordering::Relaxed);
        }
    }

    /// Reads the loop's status; returns whether a new step came in.
    pub fn poll(&mut self) -> bool {
        let Some(h) = &self.handle else { return false };
        self.status = h.snapshot();
        let mut stepped = false;
        if self.status.counters.steps > self.seen_steps
            && let Some(c) = self.status.commanded
        {
            self.seen_steps = self.status.counters.steps;
            self.user.push(self.status.user);
            self.commanded.push(c);
            self.sensed.push(self.status.sensed);
            if self.commanded.len() > KEPT_STEPS {
                self.user.remove(0);
                self.commanded.remove(0);
                self.sensed.remove(0);
            }
            stepped = true;
        }
        if self.thread.as_ref().is_some_and(|t| t.is_finished()) {
            let outcome = match self.thread.take().map(|t| t.join()) {
                Some(Ok(Ok(Some(f)))) => Outcome::Stopped(format!(
                    "recorded {} in {} ({} frames, {} steps)",
                    f.files.id,
                    f.files.dir.display(),
                    f.frames,
                    f.steps
                )),
                Some(Ok(Ok(None))) => Outcome::Stopped("stopped".to_string()),
                Some(Ok(Err(e))) => Outcome::Failed(e.to_string()),
                Some(Err(_)) | None => Outcome::Failed("the live loop stopped unexpectedly".to_string()),
            };
            self.outcome = Some(outcome);
            self.handle = None;
        }
        stepped
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        self.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The Live tab: the form, start/stop, and the link's health.
pub fn ui(ui: &mut egui::Ui, live: &LiveSource, has_model: bool, cmds: &mut Vec<Command>) {
    let running = live.running();
    let mut form = (live.from.clone(), live.to.clone(), live.reach, live.record.clone());
    let mut changed = false;
    egui::Grid::new("live form").num_columns(2).show(ui, |ui| {
        ui.label("Skeleton stream");
        changed |= ui
            .add_enabled(!running, egui::TextEdit::singleline(&mut form.0).desired_width(260.0))
            .on_hover_text("tcp://HOST:PORT (one JSON frame a line), udp://HOST:PORT (one a datagram), lsl://NAME, or a camera: camera://N, video://FILE, image://FILE")
            .changed();
        ui.end_row();
        ui.label("Camera");
        ui.horizontal(|ui| {
            let current = match crate::live::camera::CameraSource::parse(form.0.trim()) {
                Some(Ok(crate::live::camera::CameraSource::Camera(n))) => n,
                _ => 0,
            };
            let mut index = current;
            ui.add_enabled(!running, egui::DragValue::new(&mut index).range(0..=9).prefix("camera "))
                .on_hover_text("OpenCV's camera number: 0 is the laptop's own");
            if ui
                .add_enabled(!running, egui::Button::new("Use camera"))
                .on_hover_text("The person in front of this camera is the user (MediaPipe Pose; docs/live.md, \"A laptop camera\")")
                .clicked()
                || index != current
            {
                cmds.push(Command::SetLiveSource(crate::live::camera::CameraSource::Camera(index).url()));
            }
            if ui
                .add_enabled(!running, egui::Button::new("Video or photo…"))
                .on_hover_text("A recorded person instead of a camera: a video file, or a photograph shown again and again")
                .clicked()
            {
                cmds.push(Command::Ask(super::dialogs::Pick::CameraFile));
            }
        });
        ui.end_row();
        ui.label("Robot");
        changed |= ui
            .add_enabled(
                !running,
                egui::TextEdit::singleline(&mut form.1).hint_text("naoqi://IP[:PORT] (empty: none)").desired_width(260.0),
            )
            .changed();
        ui.end_row();
        ui.label("Record into");
        changed |= ui
            .add_enabled(
                !running,
                egui::TextEdit::singleline(&mut form.3).hint_text("a dataset folder (empty: not recorded)").desired_width(260.0),
            )
            .changed();
        ui.end_row();
    });
    ui.horizontal(|ui| {
        changed |= ui
            .add_enabled(!running, egui::Checkbox::new(&mut form.2, "Reach"))
            .on_hover_text("Retarget the handshake to the user's hand")
            .changed();
        if running {
            if ui.button("Stop live").clicked() {
                cmds.push(Command::StopLive);
            }
            if ui.button("Show live").on_hover_text("Back to the live view after looking at a sample").clicked() {
                cmds.push(Command::ShowLive);
            }
        } else if ui.add_enabled(has_model, egui::Button::new("Start live")).clicked() {
            cmds.push(Command::StartLive);
        }
    });
    if changed {
        cmds.push(Command::SetLiveForm { from: form.0, to: form.1, reach: form.2, record: form.3 });
    }
    match &live.outcome {
        Some(Outcome::Stopped(text)) => {
            ui.label(text);
        }
        Some(Outcome::Failed(why)) => {
            ui.colored_label(ui.visuals().warn_fg_color, why);
        }
        None => {}
    }
    if !running {
        ui.weak("Start: the loop listens for a skeleton stream (`behave stream FILE.joint --to URL` sends a recording), answers at 10 Hz and drives the robot if one is given.");
        return;
    }
    let s = &live.status;
    ui.separator();
    egui::Grid::new("live health").num_columns(4).spacing([24.0, 4.0]).show(ui, |ui| {
        ui.label("Listening");
        ui.monospace(&s.listening);
        ui.label("Sender");
        ui.label(s.sender.as_deref().unwrap_or("none"));
        ui.end_row();
        ui.label("State");
        ui.label(format!("{:?}", s.phase.unwrap_or(crate::live::session::Phase::Waiting)));
        ui.label("Robot");
        ui.label(format!("{} ({} sent, {} lost)", s.robot, s.robot_commands, s.robot_errors));
        ui.end_row();
        ui.label("Rate");
        ui.label(format!("{:.0} frames/s, {:.0} steps/s", s.frame_hz, s.step_hz));
        ui.label("Lag");
        ui.label(format!("{:.1} ms (max {:.1})", s.lag_ms_p50, s.lag_ms_max));
        ui.end_row();
        ui.label("Frames");
        ui.label(format!("{} ({} steps, {} episodes)", s.counters.frames, s.counters.steps, s.counters.episodes));
        ui.label("Dropped");
        ui.label(format!(
            "{} bad, {} out of order, {} without a user, {} held steps",
            s.counters.bad_total(),
            s.counters.out_of_order,
            s.counters.no_user,
            s.counters.held_steps
        ));
        ui.end_row();
        if let Some(c) = &s.camera {
            ui.label("Camera");
            ui.label(crate::live::camera_summary(c));
            ui.end_row();
        }
    });
}
