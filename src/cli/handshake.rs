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
    /// Targets vs reached hand positions: recorded responders, learned, learned + reach.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Draws a target of a checkpoint that samples (default 8): the learned row is their mean,
    /// and the weakest draw's r is printed.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u16).range(1..=64))]
    pub samples: Option<u16>,
    /// Seed of those draws.
    #[arg(long, default_value_t = 0)]
    pub draw_seed: u64,
}

fn parse_grid(s: &str) -> Result<(usize, usize)> {
    let (a, b) = s.split_once(['x', 'X']).ok_or_else(|| anyhow::anyhow!("{s}: expected COLSxROWS, e.g. 5x5"))?;
    let n = |v: &str| v.trim().parse::<usize>().ok().filter(|n| (2..=50).contains(n));
    match (n(a), n(b)) {
        (Some(a), Some(b)) => Ok((a, b)),
        _ => anyhow::bail!("{s}: each side of the grid is 2 to 50"),
    }
}

pub fn sweep(a: SweepArgs) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let path = a.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path);
    let model = crate::inspect::LoadedModel::load(&path, &device)?;
    let targets = handshake::grid(a.grid.0, a.grid.1);
    let users = handshake::samples(&targets, a.seed, a.performer)?;
    let ck = &model.checkpoint;
    let default = if ck.header.model.samples() { crate::eval::sampling::DEFAULT_SAMPLES } else { 1 };
    let draws = crate::eval::DrawPlan { seed: a.draw_seed, samples: a.samples.map_or(default, usize::from) };
    let rows = handshake::sweep(&ck.generator, &ck.header.model, &users, &targets, draws, &device);
    let mut out = std::io::stdout().lock();
    writeln!(out, "handshake sweep, {} targets ({}×{}), {}", targets.len(), a.grid.0, a.grid.1, model.describe())?;
    writeln!(
        out,
        "{:<20} {:>14} {:>7} {:>15} {:>7} {:>11} {:>10}",
        "", "lateral slope", "r", "vertical slope", "r", "gap mean m", "gap max m"
    )?;
    for (name, r) in [("recorded responders", &rows.recorded), ("learned", &rows.learned), ("learned + reach", &rows.reach)] {
        writeln!(
            out,
            "{name:<20} {:>14.3} {:>7.3} {:>15.3} {:>7.3} {:>11.3} {:>10.3}",
            r.lateral.slope, r.lateral.r, r.vertical.slope, r.vertical.r, r.gap_mean_m, r.gap_max_m
        )?;
    }
    if let Some((lateral, vertical)) = rows.weakest_draw() {
        writeln!(
            out,
            "(learned: the mean of {} draws a target; the weakest single draw: lateral r {lateral:.3}, vertical r {vertical:.3})",
            rows.draws.len()
        )?;
    }
    let (ul, uv) = handshake::user_hand_fit(&rows.learned);
    writeln!(out, "{:<20} {:>14.3} {:>7.3} {:>15.3} {:>7.3}", "the user's hand", ul.slope, ul.r, uv.slope, uv.r)?;
    writeln!(out, "against the user's hand (robot hand vs the user's hand at the same moment):")?;
    for (name, r) in [("recorded responders", &rows.recorded), ("learned", &rows.learned), ("learned + reach", &rows.reach)] {
        writeln!(
            out,
            "{name:<20} {:>14.3} {:>7.3} {:>15.3} {:>7.3}",
            r.hand_lateral.slope, r.hand_lateral.r, r.hand_vertical.slope, r.hand_vertical.r
        )?;
    }
    if let Some(p) = &a.json {
        let json = serde_json::json!({
            "checkpoint": path.display().to_string(),
            "grid": [a.grid.0, a.grid.1],
            "seed": a.seed,
            "performer": a.performer,
            "forward_m": handshake::FORWARD_M,
            "hand": "the robot's right gripper as Pepper's URDF places it",
            "lateral": rows.learned.lateral,
            "vertical": rows.learned.vertical,
            "gap_mean_m": rows.learned.gap_mean_m,
            "gap_max_m": rows.learned.gap_max_m,
            "points": rows.learned.points,
            "ground_truth": rows.recorded,
            "rows": rows,
            "user_hand": { "lateral": ul, "vertical": uv },
        });
        crate::fsutil::write_atomically(p, |w| {
            serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)?;
            writeln!(w)
        })
        .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if let Some(p) = &a.plot {
        handshake::plot(p, &rows, &format!("Handshake sweep: {}", model.describe()))?;
    }
    Ok(())
}
