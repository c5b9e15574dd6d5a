//! File dialogs, off the UI thread: a request goes to a thread, the answer comes back as a
//! message and a repaint. Behind a trait so tests answer without a real dialog (under Xvfb a
//! real portal could hang, and zenity would open a window).

use std::path::PathBuf;

/// What a dialog is for; the answer comes back with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    DataFolder,
    Checkpoint,
    /// Checkpoint B of the A/B view.
    CheckpointB,
    SavePng,
    TrainingFolder,
    /// Export the shown behaviour: `.py` (NAOqi), `.csv` or `.json`.
    Export,
    /// A video or a photograph of a person for the Live tab's camera source.
    CameraFile,
}

/// Shows dialogs. Runs on a worker thread: it may block.
pub trait Dialogs: Send + Sync {
    fn pick(&self, what: Pick, start: Option<PathBuf>) -> Option<PathBuf>;
}

/// The system's dialogs (xdg portal on Linux) through rfd.
pub struct NativeDialogs;

impl Dialogs for NativeDialogs {
    fn pick(&self, what: Pick, start: Option<PathBuf>) -> Option<PathBuf> {
        let mut d = rfd::AsyncFileDialog::new();
        if let Some(dir) = start {
            d = d.set_directory(dir);
        }
        let f = async move {
            match what {
                Pick::DataFolder => d.set_title("Open an AIR-Act2Act folder").pick_folder().await,
                Pick::TrainingFolder => d.set_title("Folder for the training run").pick_folder().await,
                Pick::CameraFile => {
                    d.set_title("A video or a photograph of a person")
                        .add_filter("video or photograph", &["mp4", "avi", "mov", "mkv", "webm", "png", "jpg", "jpeg", "bmp"])
                        .pick_file()
                        .await
                }
                Pick::Checkpoint => d.set_title("Open a checkpoint").add_filter("behave checkpoint", &["ckpt"]).pick_file().await,
                Pick::CheckpointB => {
                    d.set_title("Checkpoint B, to compare with the loaded one").add_filter("behave checkpoint", &["ckpt"]).pick_file().await
                }
                Pick::SavePng => {
                    d.set_title("Save the viewport as PNG").add_filter("PNG", &["png"]).set_file_name("viewport.png").save_file().await
                }
                Pick::Export => {
                    d.set_title("Export the behaviour (.py: NAOqi script for Pepper, .csv, .json)")
                        .add_filter("NAOqi script", &["py"])
                        .add_filter("CSV", &["csv"])
                        .add_filter("JSON", &["json"])
                        .set_file_name("behaviour.py")
                        .save_file()
                        .await
                }
            }
        };
        crate::render::block_on(f).map(|h| h.path().to_path_buf())
    }
}

/// Answers every dialog from a list set in advance (tests).
pub struct ScriptedDialogs(pub std::sync::Mutex<Vec<(Pick, Option<PathBuf>)>>);

impl Dialogs for ScriptedDialogs {
    fn pick(&self, what: Pick, _start: Option<PathBuf>) -> Option<PathBuf> {
        let mut answers = self.0.lock().ok()?;
        let i = answers.iter().position(|(w, _)| *w == what)?;
        answers.remove(i).1
    }
}
