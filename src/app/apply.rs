//! How the shell applies the panels' [`Command`]s to the [`State`], in order, once per frame.

use super::Workbench;
use super::command::{Command, Edit, KeyPose};
use super::dialogs::Pick;
use super::state::{Current, Selection, State};
use super::view::{Notice, Tab};
use std::path::{Path, PathBuf};

impl Workbench {
    /// Queues a command for the end of this frame (tests: for the next step).
    pub fn command(&mut self, c: Command) {
        self.queue.push(c);
    }

    /// Applies the queued commands, in order; says whether the frame must be drawn again.
    pub(super) fn apply_queued(&mut self) -> bool {
        let mut redraw = false;
        for c in std::mem::take(&mut self.queue) {
            redraw |= !c.moves_time_only();
            self.apply(c);
        }
        redraw
    }

    fn apply(&mut self, c: Command) {
        let Some(c) = self.apply_run(c) else { return };
        let s = &mut self.state;
        match c {
            Command::OpenData(dir) => self.open_data(dir),
            Command::OpenCheckpoint(path) => self.open_checkpoint(path),
            Command::OpenCheckpointB(path) => self.open_checkpoint_b(path),
            Command::CloseCheckpointB => {
                s.versus = None;
                self.panels.browser.invalidate();
            }
            Command::Ask(what) => {
                let start = match what {
                    Pick::DataFolder => self.settings.recent_data.first().cloned(),
                    Pick::Checkpoint | Pick::CheckpointB => {
                        self.settings.recent_checkpoints.first().and_then(|p| p.parent().map(Path::to_path_buf))
                    }
                    _ => None,
                };
                self.jobs.ask(what, start);
            }
            Command::Select(i) => self.select(i),
            Command::SelectByName(name) => match s.find(&name) {
                Some(i) => self.select(i),
                None => s.messages.push(Notice::warning(format!("no sample named {name} in this dataset"))),
            },
            Command::Play => {
                if !s.playback.playing {
                    s.playback.toggle();
                }
            }
            Command::Pause => s.playback.playing = false,
            Command::TogglePlay => s.playback.toggle(),
            Command::Step(by) => s.playback.step(by),
            Command::Seek(f) => {
                s.playback.playing = false;
                s.playback.seek(f);
            }
            Command::Home => s.playback.home(),
            Command::End => s.playback.end(),
            Command::JumpTo(which) => {
                let (gt, generated) = s.key_poses();
                if let Some(f) = if which == KeyPose::GroundTruth { gt } else { generated } {
                    s.playback.playing = false;
                    s.playback.seek(f);
                }
            }
            Command::SetSpeed(v) => s.playback.speed = v,
            Command::SetLooping(on) => s.playback.looping = on,
            Command::SetTab(t) => s.tab = t,
            Command::Resample(seed) => {
                if s.draw_seed != seed {
                    s.draw_seed = seed;
                    self.evaluate();
                }
            }
            Command::SetView(v) => s.view = v,
            Command::MarkRange(a, b) => {
                self.panels.annotations.mark(a, b);
                s.tab = Tab::Annotations;
            }
            Command::Annotate(edit) => {
                annotate(s, edit);
                self.panels.browser.invalidate();
            }
            Command::SavePng(path) => {
                let notice = match self.panels.viewport.save_png(&path) {
                    Ok(()) => Notice::info(format!("saved {}", path.display())),
                    Err(e) => Notice::error(e),
                };
                s.messages.push(notice);
            }
            Command::Export(path) => {
                let notice = match export(s, &path) {
                    Some(Ok(files)) => Notice::info(format!(
                        "exported {}",
                        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" and ")
                    )),
                    Some(Err(e)) => Notice::error(e),
                    None => Notice::warning("select a sample to export"),
                };
                s.messages.push(notice);
            }
            // Applied by `apply_run`, listed so that a new command must be placed.
            Command::StartHandshake
            | Command::SetHandshakeRunning(_)
            | Command::SetHandTarget(_)
            | Command::SetHandshakeReach(_)
            | Command::LeaveHandshake
            | Command::SetLiveForm { .. }
            | Command::SetLiveSource(_)
            | Command::StartLive
            | Command::StopLive
            | Command::ShowLive
            | Command::StartTraining(_)
            | Command::CancelTraining
            | Command::SetTrainingFolder(_) => {}
            Command::Report(n) => s.messages.push(n),
            Command::Dismiss => {
                s.messages.pop();
            }
        }
    }

    /// The commands of what runs beside the samples — the live handshake, the live stream,
    /// training; any other command is handed back.
    fn apply_run(&mut self, c: Command) -> Option<Command> {
        let s = &mut self.state;
        match c {
            Command::StartHandshake => {
                if let Some(m) = s.model.clone() {
                    s.handshake.start(&m);
                    s.show_live_handshake();
                }
            }
            Command::SetHandshakeRunning(on) => s.handshake.running = on && s.handshake.live.is_some(),
            Command::SetHandTarget(t) => {
                s.handshake.target = t;
                s.handshake.retarget(s.model.as_deref());
            }
            Command::SetHandshakeReach(on) => {
                s.handshake.reach = on;
                s.show_live_handshake();
            }
            Command::LeaveHandshake => {
                let back_to = match s.current.as_ref().map(|c| c.selection) {
                    Some(Selection::LiveHandshake { back_to }) => back_to,
                    _ => s.selected_sample(),
                };
                s.handshake.leave();
                s.current = None;
                self.select(back_to.unwrap_or(0));
            }
            Command::SetLiveForm { from, to, reach, record } => {
                let l = &mut s.live;
                (l.from, l.to, l.reach, l.record) = (from, to, reach, record);
            }
            Command::SetLiveSource(url) => s.live.from = url,
            Command::StartLive => {
                if let Some(m) = s.model.clone() {
                    s.handshake.leave();
                    match s.live.start(&m) {
                        Ok(()) => s.show_live_stream(),
                        Err(e) => s.messages.push(Notice::error(format!("{e:#}"))),
                    }
                }
            }
            Command::StopLive => s.live.stop(),
            Command::ShowLive => s.show_live_stream(),
            Command::StartTraining(req) => {
                if let Some(d) = s.dataset.clone() {
                    let send = self.jobs.training_sender();
                    s.training.start(&req, d, send);
                }
            }
            Command::CancelTraining => s.training.cancel(),
            Command::SetTrainingFolder(p) => self.panels.training.out = Some(p),
            other => return Some(other),
        }
        None
    }

    /// Shows sample `index` of the dataset (leaving the live handshake); the user's skeletons
    /// are read in the background.
    pub(super) fn select(&mut self, index: usize) {
        let s = &mut self.state;
        s.handshake.leave();
        let Some(data) = s.dataset.clone() else { return };
        let evaluated = s.result_index(index).and_then(|r| s.evaluation.as_ref().map(|e| (e, r)));
        let Some(mut current) = Current::sample(&data, index, evaluated) else { return };
        let frames = current.ground_truth().len();
        let same = s.current.as_ref().is_some_and(|c| c.selection == Selection::Sample(index));
        let time = if same { s.playback.time } else { 0.0 };
        s.playback = super::timeline::Playback { time, frames, playing: s.playback.playing && same, ..s.playback.clone() };
        if same {
            current.user = s.current.take().and_then(|c| c.user);
        } else {
            self.panels.browser.scroll_to_selection = true;
        }
        let needs_user = current.user.is_none();
        s.current = Some(current);
        if needs_user {
            self.jobs.user_frames(data, index, frames);
        }
    }
}

/// The sample's suggestion whose range holds `frame`, else its first one.
fn suggestion_at(store: &crate::annotate::Store, sample: &str, frame: usize) -> Option<u64> {
    let mut open = store.for_sample(sample).filter(|a| a.is_suggested()).peekable();
    let first = open.peek().map(|a| a.id);
    open.find(|a| (a.start_frame..=a.end_frame).contains(&frame)).map(|a| a.id).or(first)
}

fn annotate(s: &mut State, edit: Edit) {
    let Some(store) = s.annotations.as_mut() else { return };
    let checkpoint = s.model.as_ref().map(|m| m.path.display().to_string());
    let done = match edit {
        Edit::Add { sample, range, tag, note } => store.add(&sample, range, &tag, &note, checkpoint).map(drop),
        Edit::TagWholeSample { index, tag } => match s.dataset.as_ref().and_then(|d| d.samples.get(index)) {
            Some(x) => store.add(&x.id.to_string(), (0, x.features.len().saturating_sub(1)), &tag, "", checkpoint).map(drop),
            None => Ok(()),
        },
        Edit::Note { id, note } => store.edit(id, |a| a.note = note),
        Edit::Delete(id) => store.delete(id),
        Edit::Undo => store.undo().map(drop),
        Edit::Accept(id) => store.accept(id, None),
        Edit::Reject(id) => store.reject(id),
        Edit::AcceptHere | Edit::RejectHere => {
            let accept = matches!(edit, Edit::AcceptHere);
            let here = s.current.as_ref().and_then(|c| suggestion_at(store, &c.name, s.playback.frame()));
            match (here, accept) {
                (Some(id), true) => store.accept(id, None),
                (Some(id), false) => store.reject(id),
                (None, _) => Ok(()),
            }
        }
    };
    if let Err(e) = done {
        s.messages.push(Notice::error(e));
    }
}

/// Writes the shown sample's generated behaviour (or its ground truth, without a model) in
/// the format its extension names; None without a sample.
fn export(s: &State, path: &Path) -> Option<Result<Vec<PathBuf>, crate::export::ExportError>> {
    let c = s.current.as_ref()?;
    let Some(format) = crate::export::Format::from_path(path) else {
        return Some(Err(crate::export::ExportError::UnknownFormat { path: path.to_path_buf() }));
    };
    let (b, what) = match c.generated() {
        Some(g) => (g, "generated"),
        None => (c.ground_truth(), "ground truth"),
    };
    let source = vec![
        format!("behave {} workbench export: {what} behaviour of sample {}", env!("CARGO_PKG_VERSION"), c.name),
        format!("dataset: {}", s.dataset.as_ref().map(|d| d.describe()).unwrap_or_default()),
        format!("checkpoint: {}", s.model.as_ref().map(|m| m.path.display().to_string()).unwrap_or_else(|| "none".into())),
    ];
    Some(crate::export::write_behaviour(b, format, path, &source))
}
