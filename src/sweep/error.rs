//! What can go wrong in a sweep, as one error type for the whole module.

use std::path::{Path, PathBuf};

use super::file;

/// Why a sweep could not be planned, run, submitted or collected (one line, naming the file).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep's own rules (a duplicate run, a locked run, nothing to evaluate, …).
    #[error("{0}")]
    Invalid(String),
    #[error("{}: {what}: {source}", path.display())]
    Io { path: PathBuf, what: &'static str, source: std::io::Error },
    #[error(transparent)]
    File(#[from] file::SweepFileError),
    #[error(transparent)]
    Data(#[from] crate::data::dataset::DataError),
    #[error(transparent)]
    Job(#[from] crate::model::job::JobError),
    #[error(transparent)]
    Log(#[from] crate::compare::LogError),
    #[error(transparent)]
    Checkpoint(#[from] crate::model::checkpoint::CheckpointError),
    #[error(transparent)]
    Compare(#[from] crate::compare::WriteError),
}

impl SweepError {
    pub(super) fn io(path: impl AsRef<Path>, what: &'static str, source: std::io::Error) -> SweepError {
        SweepError::Io { path: path.as_ref().to_path_buf(), what, source }
    }
}

pub type Result<T> = std::result::Result<T, SweepError>;

/// A [`SweepError::Invalid`] from a format string.
macro_rules! invalid {
    ($($arg:tt)*) => { $crate::sweep::SweepError::Invalid(format!($($arg)*)) };
}
pub(crate) use invalid;
