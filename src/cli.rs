//! The `behave` command line (SPEC §8): stable, scriptable, JSON on request. Errors are one line
//! naming the file and the place, with a non-zero exit code; never a panic.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use crate::data::dataset::DatasetStats;
use crate::data::extraction;
use crate::data::format::{JointFile, SLOTS};
use crate::data::scenario::{PAPER_SCENARIOS, ScenarioId};
use crate::data::synthetic::{self, SynthConfig};
use crate::data::{Dataset, RESPONDER_SLOT, USER_SLOT};

#[derive(Parser, Debug)]
#[command(
    name = "behave",
    version,
    about = "Learn and inspect a humanoid robot's nonverbal social behaviours from human-human interaction recordings",
    long_about = "behave reads human-human interaction recordings in the AIR-Act2Act format (Kinect v2 .joint files), \
turns them into the user and Pepper robot poses of Ko et al. (2022), and generates synthetic interactions in the same \
format so that everything works without the (non-redistributable) dataset.\n\n\
Without a DATA folder, commands use the embedded synthetic set: 20 samples of each of the paper's seven scenarios."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Write synthetic interactions as AIR-Act2Act .joint files (three views per sample).
    #[command(long_about = "Write synthetic interactions as AIR-Act2Act .joint files: for every sample, \
CcccPpppAaaaSsss.joint for the cameras C001 (films the initiator, slot 1), C002 (films the responder, slot 0) and \
C003 (both). Samples are generated and written one at a time, so large sets stream to disk. The same seed always \
gives the same files.")]
    Synth {
        /// Folder to write into (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Samples per scenario (the paper has 250).
        #[arg(long, default_value_t = 20)]
        per_scenario: usize,
        /// Seed of the generator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Scenarios to generate, comma-separated (default: the paper's seven).
        #[arg(long, value_delimiter = ',')]
        scenarios: Vec<ScenarioId>,
    },
    /// Inspect a dataset.
    Data {
        #[command(subcommand)]
        command: DataCommand,
    },
    /// Print per-frame user poses or robot angles of one .joint file as JSON.
    #[command(long_about = "Print per-frame poses of one .joint file as JSON {\"frames\": [[..] | null, ..]}, every frame \
at the file's own rate, null where the body is not tracked.\n\n\
--user: the 25-value user pose of the paper's Eq. 3 (eight unit bone vectors in the camera frame, then the torso \
distance / 5 m), from body slot 1 unless --body is given.\n\
--robot: the ten Pepper angles in radians (HipPitch, HeadPitch, LShoulderPitch, LShoulderRoll, LElbowYaw, LElbowRoll, \
RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll), unclamped, in the body frame fixed at the first tracked frame, \
from body slot 0 unless --body is given.")]
    Features {
        /// A C001 file: user poses.
        #[arg(long, conflicts_with = "robot", required_unless_present = "robot")]
        user: Option<PathBuf>,
        /// A C002 file: robot angles.
        #[arg(long)]
        robot: Option<PathBuf>,
        /// Body slot (0-5) to read.
        #[arg(long)]
        body: Option<usize>,
    },
}

#[derive(Subcommand, Debug)]
pub enum DataCommand {
    /// Samples, frames and training windows per scenario and split.
    Stats {
        /// An AIR-Act2Act folder (default: the embedded synthetic set).
        data: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the command line and turns any error into one line on stderr and exit code 1.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version are not errors.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`behave features … | head`) is the reader's choice, not an error.
        Err(e) if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)) => {
            ExitCode::SUCCESS
        }
        Err(e) => {
            let line = format!("{e:#}").replace('\n', " ");
            let _ = writeln!(std::io::stderr(), "error: {line}");
            ExitCode::FAILURE
        }
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Synth { out, per_scenario, seed, scenarios } => {
            let scenarios = if scenarios.is_empty() { PAPER_SCENARIOS.to_vec() } else { scenarios };
            synth(&out, SynthConfig { seed, per_scenario, scenarios })
        }
        Command::Data { command: DataCommand::Stats { data, json } } => stats(data.as_deref(), json),
        Command::Features { user, robot, body } => features(user, robot, body),
    }
}

fn synth(out: &Path, config: SynthConfig) -> Result<()> {
    for s in &config.scenarios {
        if !synthetic::scenes::supported(*s) {
            bail!("{}", synthetic::UnsupportedScenario(*s));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create folder", out.display()))?;
    let total = config.per_scenario * config.scenarios.len();
    let mut written = 0usize;
    synthetic::for_each_sample(&config, |sample| -> Result<()> {
        synthetic::write_sample(&sample, out).with_context(|| format!("{}: cannot write sample {}", out.display(), sample.id))?;
        written += 1;
        if written % 50 == 0 || written == total {
            eprintln!("wrote {written}/{total} samples");
        }
        Ok(())
    })?;
    println!("{} samples ({} files) in {}", written, written * 3, out.display());
    Ok(())
}

fn stats(data: Option<&Path>, json: bool) -> Result<()> {
    let dataset = Dataset::open(data)?;
    for w in &dataset.warnings {
        eprintln!("{w}");
    }
    let stats = dataset.stats();
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer_pretty(&mut out, &stats)?;
        writeln!(out)?;
    } else {
        write_stats_table(&mut out, &stats)?;
    }
    Ok(())
}

fn write_stats_table(out: &mut impl Write, s: &DatasetStats) -> std::io::Result<()> {
    writeln!(out, "dataset: {}", s.dataset)?;
    writeln!(out, "{:<58} {:<6} {:>8} {:>12} {:>12} {:>9}", "scenario", "split", "samples", "frames@30Hz", "frames@10Hz", "windows")?;
    let row = |out: &mut dyn Write, name: &str, split: &str, c: &crate::data::dataset::Counts| {
        writeln!(out, "{:<58} {:<6} {:>8} {:>12} {:>12} {:>9}", name, split, c.samples, c.frames_30hz, c.frames_10hz, c.windows)
    };
    for sc in s.scenarios.values() {
        row(out, &sc.label, "train", &sc.train)?;
        row(out, "", "test", &sc.test)?;
    }
    row(out, "total", "train", &s.total.train)?;
    row(out, "", "test", &s.total.test)?;
    Ok(())
}

fn features(user: Option<PathBuf>, robot: Option<PathBuf>, body: Option<usize>) -> Result<()> {
    let (path, is_user) = match (user, robot) {
        (Some(p), _) => (p, true),
        (None, Some(p)) => (p, false),
        (None, None) => bail!("give --user FILE or --robot FILE"),
    };
    let slot = body.unwrap_or(if is_user { USER_SLOT } else { RESPONDER_SLOT });
    if slot >= SLOTS {
        bail!("--body {slot}: a Kinect frame has body slots 0 to {}", SLOTS - 1);
    }
    let file = JointFile::read(&path)?;
    let frames: Vec<serde_json::Value> = if is_user {
        extraction::user_poses(&file, slot).into_iter().map(|f| serde_json::json!(f.map(|v| v.to_vec()))).collect()
    } else {
        let Some(angles) = extraction::robot_angles(&file, slot) else {
            bail!("{}: body slot {slot} is never tracked (no frame has all nine upper-body joints)", path.display());
        };
        angles.into_iter().map(|f| serde_json::json!(f.map(|a| a.0.to_vec()))).collect()
    };
    let mut out = std::io::stdout().lock();
    serde_json::to_writer(&mut out, &serde_json::json!({ "frames": frames }))?;
    writeln!(out)?;
    Ok(())
}
