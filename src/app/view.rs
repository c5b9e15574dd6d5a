//! The small values a [`super::command::Command`] carries about what is shown — the tab, how the
//! 3D view draws, a status-bar notice — below both the commands and the state that holds them.

use crate::render::scene::ViewOptions;

/// The tabs under the timeline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Tab {
    #[default]
    Sample,
    Scenarios,
    Annotations,
    Handshake,
    Live,
    Training,
}

/// How the 3D view draws (the camera and the GPU side are the viewport's own).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub options: ViewOptions,
    /// Poses every 0.5 s side by side (the paper's Fig. 5).
    pub filmstrip: bool,
    /// Draw a recorded sample's generated behaviour with reach (its hand retargeted to the
    /// user's with Pepper's arm). The live handshake has its own switch.
    pub reach: bool,
}

/// How serious a status-bar line is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// One line of the status bar, made from a typed error or result where it reaches the window.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notice {
    pub level: Level,
    pub text: String,
}

impl Notice {
    pub fn error(e: impl std::fmt::Display) -> Notice {
        Notice { level: Level::Error, text: e.to_string() }
    }

    pub fn warning(w: impl std::fmt::Display) -> Notice {
        Notice { level: Level::Warning, text: w.to_string() }
    }

    pub fn info(text: impl Into<String>) -> Notice {
        Notice { level: Level::Info, text: text.into() }
    }
}
