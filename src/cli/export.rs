//! `behave export`: a generated (or ground-truth) behaviour as a NAOqi script for a real Pepper,
//! or as CSV / JSON.

use std::path::PathBuf;

use anyhow::Result;

use crate::export::{Format, write_behaviour};

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// A checkpoint (default: the bundled one).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// An AIR-Act2Act folder (default: the embedded synthetic set).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// The sample, e.g. P001A005S001.
    #[arg(long)]
    pub sample: String,
    /// Export the ground truth (the human responder's behaviour as Pepper angles) instead.
    #[arg(long)]
    pub ground_truth: bool,
    /// Export the generated behaviour with reach: while it reaches for a handshake, Pepper's
    /// arm is retargeted so that its hand meets the user's (docs/handshake.md).
    #[arg(long, conflicts_with = "ground_truth")]
    pub reach: bool,
    #[arg(long, value_enum)]
    pub format: Format,
    /// The file to write (for naoqi: the .py; the .json twin goes beside it).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn export(a: ExportArgs) -> Result<()> {
    let mut p = super::view::prepare(a.data.as_deref(), a.checkpoint.as_deref(), a.ground_truth, &a.sample)?;
    if a.reach {
        p = p.with_reach();
    }
    let (behaviour, what) = match (&p.generated, a.ground_truth, a.reach) {
        (Some(g), false, true) => (g, "generated with reach"),
        (Some(g), false, false) => (g, "generated"),
        _ => (&p.ground_truth, "ground truth"),
    };
    let checkpoint = a.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path);
    let source = vec![
        format!("behave {} export: {what} behaviour of sample {}", env!("CARGO_PKG_VERSION"), p.name),
        format!("dataset: {}", a.data.as_ref().map_or("embedded synthetic set".to_string(), |d| d.display().to_string())),
        if a.ground_truth { "checkpoint: none (ground truth)".to_string() } else { format!("checkpoint: {}", checkpoint.display()) },
    ];
    for f in write_behaviour(behaviour, a.format, &a.out, &source).map_err(anyhow::Error::msg)? {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
