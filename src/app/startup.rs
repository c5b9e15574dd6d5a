//! How the window starts ([`Startup`]): what `behave view` and the tests ask of it.

use std::path::PathBuf;
use std::sync::Arc;

use super::dialogs::Dialogs;

/// How the window starts.
#[derive(Default)]
pub struct Startup {
    /// A dataset folder; `None`: the embedded synthetic set.
    pub data: Option<PathBuf>,
    /// A checkpoint; `None`: the bundled one.
    pub checkpoint: Option<PathBuf>,
    /// Checkpoint B, compared with the first (the A/B view).
    pub checkpoint_b: Option<PathBuf>,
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
