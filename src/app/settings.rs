//! What the workbench remembers between runs: recent datasets and checkpoints, and the layout
//! (panels shown, view options, camera, playback speed). A small JSON file in the user's
//! config folder, written atomically; an unreadable one is reported and left alone.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::render::OrbitCamera;
use crate::render::scene::ViewOptions;

const RECENT: usize = 8;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    pub recent_data: Vec<PathBuf>,
    pub recent_checkpoints: Vec<PathBuf>,
    pub view: ViewOptions,
    pub camera: CameraSettings,
    pub speed: f64,
    pub looping: bool,
    pub show_browser: bool,
    pub show_plots: bool,
    pub browser_width: f32,
    /// The tab under the timeline.
    pub tab: super::view::Tab,
}

/// The camera, as stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraSettings {
    pub target: [f32; 3],
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
}

impl From<OrbitCamera> for CameraSettings {
    fn from(c: OrbitCamera) -> Self {
        CameraSettings { target: c.target.to_array(), yaw: c.yaw, pitch: c.pitch, distance: c.distance }
    }
}

impl CameraSettings {
    pub fn camera(&self) -> OrbitCamera {
        let finite = self.target.iter().chain([&self.yaw, &self.pitch, &self.distance]).all(|v| v.is_finite());
        if !finite {
            return OrbitCamera::default();
        }
        OrbitCamera {
            target: self.target.into(),
            yaw: self.yaw,
            pitch: self.pitch.clamp(-1.45, 1.45),
            distance: self.distance.clamp(OrbitCamera::MIN_DISTANCE, OrbitCamera::MAX_DISTANCE),
            ..OrbitCamera::default()
        }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            recent_data: Vec::new(),
            recent_checkpoints: Vec::new(),
            view: ViewOptions::default(),
            camera: OrbitCamera::default().into(),
            speed: 1.0,
            looping: true,
            show_browser: true,
            show_plots: true,
            browser_width: 520.0,
            tab: super::view::Tab::Sample,
        }
    }
}

impl Settings {
    /// `$BEHAVE_CONFIG_DIR`, else `$XDG_CONFIG_HOME/behave`, else `~/.config/behave`.
    pub fn default_path() -> Option<PathBuf> {
        crate::fsutil::config_dir().map(|d| d.join("workbench.json"))
    }

    /// Reads the settings; a missing file gives the defaults, a bad one the defaults and a
    /// message (the file is not touched).
    pub fn load(path: &Path) -> (Settings, Option<String>) {
        match std::fs::read(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (Settings::default(), None),
            Err(e) => (Settings::default(), Some(format!("{}: cannot read the settings: {e}", path.display()))),
            Ok(bytes) => match serde_json::from_slice(&bytes) {
                Ok(s) => (s, None),
                Err(e) => (Settings::default(), Some(format!("{}: settings ignored: {e}", path.display()))),
            },
        }
    }

    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        crate::fsutil::write_atomically(path, |w| serde_json::to_writer_pretty(w, self).map_err(std::io::Error::other))
    }

    /// Puts `path` first in `list`, without repeats, at most [`RECENT`] long.
    pub fn remember(list: &mut Vec<PathBuf>, path: &Path) {
        list.retain(|p| p != path);
        list.insert(0, path.to_path_buf());
        list.truncate(RECENT);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_and_bad_files_are_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("workbench.json");
        let mut s = Settings::default();
        Settings::remember(&mut s.recent_data, Path::new("/data/a"));
        Settings::remember(&mut s.recent_data, Path::new("/data/b"));
        Settings::remember(&mut s.recent_data, Path::new("/data/a"));
        assert_eq!(s.recent_data, vec![PathBuf::from("/data/a"), PathBuf::from("/data/b")]);
        s.speed = 0.5;
        s.save(&path).unwrap();
        assert_eq!(Settings::load(&path), (s, None));
        std::fs::write(&path, b"{ not json").unwrap();
        let (loaded, msg) = Settings::load(&path);
        assert_eq!(loaded, Settings::default());
        assert!(msg.unwrap().contains("workbench.json"));
        assert_eq!(std::fs::read(&path).unwrap(), b"{ not json");
    }

    #[test]
    fn a_camera_with_nonsense_values_is_reset() {
        let c = CameraSettings { target: [f32::NAN, 0.0, 0.0], yaw: 0.0, pitch: 0.0, distance: 1.0 };
        assert_eq!(c.camera(), OrbitCamera::default());
        let far = CameraSettings { target: [0.0; 3], yaw: 0.0, pitch: 9.0, distance: 1e9 };
        assert!(far.camera().distance <= OrbitCamera::MAX_DISTANCE && far.camera().pitch <= 1.45);
    }
}
