//! What panels ask for. A panel never changes the [`State`]: it pushes [`Command`]s, and the
//! shell applies them in order, once per frame, after every panel has drawn (as rerun's viewer
//! does). Tests push the same commands.

use std::path::PathBuf;

use crate::data::synthetic::scenes::HandshakeTarget;
use crate::model::training::Preset;
use crate::model::{Backend, Variant};

use super::dialogs::Pick;
use super::view::{Notice, Tab, View};

/// Which key pose to jump to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyPose {
    GroundTruth,
    Generated,
}

/// A change to the annotations (each saved at once by the store).
#[derive(Clone, Debug, PartialEq)]
pub enum Edit {
    Add {
        sample: String,
        range: (usize, usize),
        tag: String,
        note: String,
    },
    /// Sample `index`, its whole length, with a tag (the browser's "Tag as misrecognised").
    TagWholeSample {
        index: usize,
        tag: String,
    },
    Note {
        id: u64,
        note: String,
    },
    Delete(u64),
    Undo,
    /// A suggested failure accepted (a normal annotation with its rule's name as the tag) or
    /// rejected (kept as `rejected:<rule>`, not proposed again for this checkpoint).
    Accept(u64),
    Reject(u64),
    /// The shown sample's suggestion at the playhead (or its first), accepted or rejected: keys A, R.
    AcceptHere,
    RejectHere,
}

/// A training run the window starts: what the Training tab's form says.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainRequest {
    pub variant: Variant,
    pub preset: Preset,
    pub backend: Backend,
    pub epochs: usize,
    /// None: a new folder under the config directory.
    pub out: Option<PathBuf>,
    /// At the lowest scheduling priority (the window's frames first).
    pub background_priority: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// A dataset folder; None: the embedded set.
    OpenData(Option<PathBuf>),
    OpenCheckpoint(PathBuf),
    /// Checkpoint B, drawn and scored beside the loaded one (the A/B view).
    OpenCheckpointB(PathBuf),
    CloseCheckpointB,
    /// A file dialog (on its own thread); its answer comes back as the command it is for.
    Ask(Pick),
    Select(usize),
    SelectByName(String),
    Play,
    Pause,
    TogglePlay,
    Step(i64),
    Seek(usize),
    Home,
    End,
    JumpTo(KeyPose),
    SetSpeed(f64),
    SetLooping(bool),
    SetTab(Tab),
    SetView(View),
    /// A range marked on the timeline: the annotation form takes it.
    MarkRange(usize, usize),
    Annotate(Edit),
    SavePng(PathBuf),
    /// The shown behaviour, in the format the extension names.
    Export(PathBuf),
    /// (Re)starts the live handshake toward the current target.
    StartHandshake,
    SetHandshakeRunning(bool),
    SetHandTarget(HandshakeTarget),
    SetHandshakeReach(bool),
    LeaveHandshake,
    /// The Live tab's form.
    /// The Live tab's stream address set to a camera source (`camera://N`, `video://…`, `image://…`).
    SetLiveSource(String),
    SetLiveForm {
        from: String,
        to: String,
        reach: bool,
        record: String,
    },
    /// Starts the live loop with the form's settings and shows it.
    StartLive,
    /// Stops it: the robot back to rest, the recording finished.
    StopLive,
    /// Shows the running loop again (after another sample was selected).
    ShowLive,
    StartTraining(TrainRequest),
    CancelTraining,
    SetTrainingFolder(PathBuf),
    /// Draws a sampling generator's behaviours again under this seed (the evaluation reruns).
    Resample(u64),
    /// A line for the status bar.
    Report(Notice),
    /// Drops the newest status-bar line.
    Dismiss,
}

impl Command {
    /// Moves only the time or the hand target: the next frame shows it (a drag on the scrub
    /// bar sends one per frame). Anything else may change what is laid out, so the frame that
    /// applies it is drawn again at once (egui's discarded pass: no frame shows the old layout
    /// under the new state, and no click lands on a widget that moved).
    pub(super) fn moves_time_only(&self) -> bool {
        matches!(self, Command::Seek(_) | Command::Step(_) | Command::Home | Command::End | Command::JumpTo(_) | Command::SetHandTarget(_))
    }
}
