//! What several subcommands share: the CPU as burn's default device, the checkpoint to use,
//! and writing a result file atomically in the format its name asks for.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::eval::CheckpointInfo;
use crate::model::Backend;
use crate::model::checkpoint::{self, Checkpoint};

/// burn materialises loaded optimizer state on its default device, which prefers wgpu; on the
/// CPU backend that would start a GPU runtime for nothing (or fail without an adapter).
pub(super) fn prefer_cpu_default(backend: Backend) {
    if backend == Backend::Cpu && std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: called before this process starts any other thread (the command line has just
        // been parsed; no dataset, device or progress bar exists yet).
        unsafe { std::env::set_var("BURN_DEVICE", "flex") };
    }
}

/// The checkpoint to use: the given one, or the bundled one.
pub(super) fn load_checkpoint(path: Option<&Path>, device: &burn::tensor::Device) -> Result<(PathBuf, Checkpoint)> {
    let path = path.map(Path::to_path_buf).unwrap_or_else(checkpoint::bundled_path);
    let ck = checkpoint::load(&path, device, None)?;
    Ok((path, ck))
}

pub(super) fn checkpoint_info(path: &Path, ck: &Checkpoint) -> CheckpointInfo {
    CheckpointInfo {
        path: path.display().to_string(),
        variant: Some(ck.header.model.variant),
        epoch: ck.header.epoch,
        trained_on: ck.header.data.scenarios.clone(),
    }
}

/// Writes `fill` to `path` atomically, with the file named in any error.
pub(super) fn write_file(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    crate::fsutil::write_atomically(path, |w| fill(w)).with_context(|| format!("{}: cannot write", path.display()))
}

pub(super) fn output_kind(path: &Path) -> Result<&'static str> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("json") => Ok("json"),
        Some("csv") => Ok("csv"),
        _ => bail!("{}: the output format is chosen by the extension: .json or .csv", path.display()),
    }
}

/// A whole number in `LO..=HI` for a command-line option (clap's ranged parsers stop at u64;
/// a typo's 10¹¹ should be refused at once, not run out of memory later).
pub(super) fn whole_in<const LO: usize, const HI: usize>(s: &str) -> Result<usize> {
    let v: usize = s.trim().parse().map_err(|e| anyhow::anyhow!("{s}: {e}"))?;
    if (LO..=HI).contains(&v) { Ok(v) } else { bail!("{v}: must be {LO} to {HI}") }
}
