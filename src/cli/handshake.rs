//! `behave handshake-sweep`: does the generated handshake follow the user's hand?

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::handshake;

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// A checkpoint (default: the bundled one).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Targets: LATERALxHEIGHT (to the robot's right −0.15…0.45 m × 0.80…1.25 m above the floor).
    #[arg(long, default_value = "5x5", value_parser = parse_grid)]
    pub grid: (usize, usize),
    /// Seed of the synthetic users (the same seed gives the same sweep).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The performer pair whose bodies are used.
    #[arg(long, default_value_t = 1)]
    pub performer: u16,
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Targets vs reached positions, for the model and the recorded responders.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

fn parse_grid(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once(['x', 'X']).ok_or_else(|| format!("{s}: expected COLSxROWS, e.g. 5x5"))?;
    let n = |v: &str| v.trim().parse::<usize>().ok().filter(|n| (2..=50).contains(n));
    match (n(a), n(b)) {
        (Some(a), Some(b)) => Ok((a, b)),
        _ => Err(format!("{s}: each side of the grid is 2 to 50")),
    }
}

pub fn sweep(a: SweepArgs) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let path = a.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path);
    let model = crate::inspect::LoadedModel::load(&path, &device)?;
    let targets = handshake::grid(a.grid.0, a.grid.1);
    let features = handshake::samples(&targets, a.seed, a.performer)?;
    let ck = &model.checkpoint;
    let report = handshake::sweep(&ck.generator, &ck.header.model, &features, &targets, &device);
    let gt = handshake::ground_truth(&features, &targets);
    let mut out = std::io::stdout().lock();
    writeln!(out, "handshake sweep, {} targets ({}×{}), {}", targets.len(), a.grid.0, a.grid.1, model.describe())?;
    writeln!(out, "{:<16} {:>15} {:>9} {:>16} {:>10} {:>11} {:>10}", "", "lateral slope", "r", "vertical slope", "r", "gap mean m", "gap max m")?;
    for (name, r) in [("model", &report), ("ground truth", &gt)] {
        writeln!(
            out,
            "{name:<16} {:>15.3} {:>9.3} {:>16.3} {:>10.3} {:>11.3} {:>10.3}",
            r.lateral.slope, r.lateral.r, r.vertical.slope, r.vertical.r, r.gap_mean_m, r.gap_max_m
        )?;
    }
    if let Some(p) = &a.json {
        let json = serde_json::json!({
            "checkpoint": path.display().to_string(),
            "grid": [a.grid.0, a.grid.1],
            "seed": a.seed,
            "performer": a.performer,
            "forward_m": handshake::FORWARD_M,
            "lateral": report.lateral,
            "vertical": report.vertical,
            "gap_mean_m": report.gap_mean_m,
            "gap_max_m": report.gap_max_m,
            "points": report.points,
            "ground_truth": gt,
        });
        crate::fsutil::write_atomically(p, |w| {
            serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)?;
            writeln!(w)
        })
        .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &a.plot {
        handshake::plot(p, &report, Some(&gt), &format!("Handshake sweep: {}", model.describe())).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    Ok(())
}
