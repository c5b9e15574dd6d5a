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
use crate::model::batch::WindowSet;
use crate::model::checkpoint::DataSummary;
use crate::model::training::{self, Preset, Progress, Run, TrainConfig, Trainer};
use crate::model::{Backend, ModelConfig, Variant};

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
    /// Train the behaviour generator (GAN training of the paper, §3.6).
    #[command(long_about = "Train the behaviour generator: the encoder/decoder and the discriminator of the paper, \
in alternation, with two Adam optimizers and global gradient-norm clipping. After every epoch it validates on the test \
split (closed-loop MSE of the next 5 poses), appends a line to OUT/train.jsonl and writes OUT/last.ckpt (to resume) \
and OUT/best.ckpt (the best generator so far), atomically. Ctrl-C finishes the current step, saves and exits 0.")]
    Train(TrainArgs),
    /// Time training and generation (the workload of shared/bench/pytorch_reference.py).
    Bench {
        #[arg(long, value_enum, default_value_t = Backend::Cpu)]
        backend: Backend,
        /// Timed training iterations (after one warm-up).
        #[arg(long, default_value_t = 5)]
        iters: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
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

/// Options of `behave train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// An AIR-Act2Act folder (default: the embedded synthetic set).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Architecture (the paper's §4.3 variants).
    #[arg(long, value_enum, default_value_t = Variant::Full)]
    variant: Variant,
    /// Training settings to start from: the paper's, or a quick run for a CPU.
    #[arg(long, value_enum, default_value_t = Preset::Quick)]
    preset: Preset,
    /// A TOML file overriding any training setting (e.g. `epochs = 50`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one training setting, e.g. `--set lr_generator=1e-4` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Where to train.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// Train on these scenarios only, comma-separated (the paper's single-behaviour runs).
    #[arg(long, value_delimiter = ',')]
    scenarios: Vec<ScenarioId>,
    /// Output folder: last.ckpt, best.ckpt, train.jsonl, run.json.
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Continue from OUT/last.ckpt (models, optimizer state, epoch).
    #[arg(long)]
    resume: bool,
    /// Number of epochs (overrides the preset).
    #[arg(long)]
    epochs: Option<usize>,
    /// Seed (overrides the preset).
    #[arg(long)]
    seed: Option<u64>,
    /// No progress bar (log lines only).
    #[arg(long)]
    quiet: bool,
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
        Command::Train(args) => train(args),
        Command::Bench { backend, iters, json } => bench(backend, iters, json),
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

/// Applies `key=value` overrides (TOML values) to a training configuration.
fn apply_overrides(config: TrainConfig, sets: &[String]) -> Result<TrainConfig> {
    if sets.is_empty() {
        return Ok(config);
    }
    let mut table = toml::Table::try_from(&config).context("cannot represent the training settings")?;
    for s in sets {
        let Some((key, value)) = s.split_once('=') else { bail!("--set {s}: expected KEY=VALUE") };
        let key = key.trim();
        if !table.contains_key(key) {
            let known: Vec<&str> = table.keys().map(String::as_str).collect();
            bail!("--set {s}: unknown setting `{key}` (known: {})", known.join(", "));
        }
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim())).with_context(|| format!("--set {s}: not a TOML value"))?;
        let v = parsed.get("v").cloned().context("--set: missing value")?;
        table.insert(key.to_string(), v);
    }
    toml::Value::Table(table).try_into::<TrainConfig>().map_err(|e| anyhow::anyhow!("--set: {}", e.message()))
}

fn train_config(args: &TrainArgs, base: TrainConfig) -> Result<TrainConfig> {
    let mut config = base;
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        // Values in the file replace those of the preset; the rest stay.
        let mut table = toml::Table::try_from(&config).context("cannot represent the training settings")?;
        let file: toml::Table = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))?;
        for (k, v) in file {
            if !table.contains_key(&k) {
                bail!("{}: unknown setting `{k}`", path.display());
            }
            table.insert(k, v);
        }
        config = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| anyhow::anyhow!("{}: {}", path.display(), e.message()))?;
    }
    config = apply_overrides(config, &args.set)?;
    if let Some(e) = args.epochs {
        config.epochs = e;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    Ok(config)
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// burn materialises loaded optimizer state on its default device, which prefers wgpu; on the
/// CPU backend that would start a GPU runtime for nothing (or fail without an adapter).
fn prefer_cpu_default(backend: Backend) {
    if backend == Backend::Cpu && std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: called before this process starts any other thread (the command line has just
        // been parsed; no dataset, device or progress bar exists yet).
        unsafe { std::env::set_var("BURN_DEVICE", "flex") };
    }
}

fn train(args: TrainArgs) -> Result<()> {
    prefer_cpu_default(args.backend);
    let model = ModelConfig::paper(args.variant);
    let device = args.backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let mut dataset = Dataset::open(args.data.as_deref())?;
    for w in &dataset.warnings {
        eprintln!("{w}");
    }
    if !args.scenarios.is_empty() {
        dataset.samples.retain(|s| args.scenarios.contains(&s.id.scenario));
        if dataset.samples.is_empty() {
            bail!("{}: no samples of scenario(s) {}", dataset.describe(), args.scenarios.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "));
        }
    }
    let sides = dataset.splits();
    let pick = |side| dataset.samples.iter().zip(&sides).filter(move |(_, s)| **s == side).map(|(d, _)| &d.features);
    let train_set = WindowSet::new(pick(crate::data::windows::SplitSide::Train), &model);
    let test_set = WindowSet::new(pick(crate::data::windows::SplitSide::Test), &model);
    let mut scenarios: Vec<String> = dataset.samples.iter().map(|s| s.id.scenario.to_string()).collect();
    scenarios.dedup();
    let data = DataSummary {
        dataset: dataset.describe(),
        scenarios,
        train_samples: train_set.samples(),
        train_windows: train_set.len(),
        test_samples: test_set.samples(),
        test_windows: test_set.len(),
    };
    let last = args.out.join("last.ckpt");
    let mut trainer = if args.resume {
        let header = crate::model::checkpoint::read_header(&last)?;
        let config = train_config(&args, header.train.clone())?;
        Trainer::resume(&last, config, device, &model)?
    } else {
        if last.exists() {
            bail!("{}: a run is already here (pass --resume to continue it, or choose another --out)", last.display());
        }
        Trainer::new(model, train_config(&args, TrainConfig::preset(args.preset))?, device)
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create folder", args.out.display()))?;
    let run_info = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "backend": args.backend.name(),
        "model": trainer.model,
        "train": trainer.config,
        "data": data,
        "resumed_at_epoch": args.resume.then_some(trainer.epoch),
    });
    crate::fsutil::write_atomically(&args.out.join("run.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &run_info).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .with_context(|| format!("{}: cannot write run.json", args.out.display()))?;
    eprintln!(
        "training {} on {} ({} train / {} test windows), {} backend, {} epochs, out {}",
        model.variant,
        data.dataset,
        data.train_windows,
        data.test_windows,
        args.backend.name(),
        trainer.config.epochs,
        args.out.display()
    );
    let _ = ctrlc::set_handler(|| {
        eprintln!("\nstopping after this step (Ctrl-C again to abort)…");
        if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
    });
    let bar = if args.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} batches {msg} | {per_sec} | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let epochs = trainer.config.epochs;
    let run = Run { train: &train_set, test: &test_set, data, out: &args.out, stop: &STOP };
    let result = training::train(&mut trainer, run, |p| match p {
        Progress::Start { epoch, epochs, batches } => {
            bar.set_length(((epochs - epoch.min(epochs)) * batches) as u64);
        }
        Progress::Batch { epoch, losses, .. } => {
            bar.set_prefix(format!("epoch {epoch}/{epochs}"));
            bar.set_message(format!("L_G {:.3} L_D {:.3} mse {:.4}", losses.generator, losses.discriminator, losses.mse));
            bar.inc(1);
        }
        // Printed through the bar (which hides itself when stderr is not a terminal).
        Progress::Epoch(r) => bar.suspend(|| {
            eprintln!(
                "epoch {:>3}: L_G {:.4}  L_D {:.4}  mse {:.5}  val {:.5}{}  {:.1} s",
                r.epoch,
                r.loss_generator,
                r.loss_discriminator,
                r.mse,
                r.validation_mse,
                if r.best { " (best)" } else { "" },
                r.seconds
            );
        }),
        Progress::Stopped { epoch } => bar.suspend(|| {
            eprintln!("stopped; saved {} at {epoch} complete epochs (resume with --resume)", last.display());
        }),
    });
    bar.finish_and_clear();
    result?;
    Ok(())
}

fn bench(backend: Backend, iters: usize, json: bool) -> Result<()> {
    prefer_cpu_default(backend);
    let device = backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let report = crate::model::bench::run(device, backend.name(), iters);
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &report)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "backend {}: train {:.1} ms/iteration (batch 100, {} iterations), generate {:.3} ms/step, peak RSS {:.0} MB",
            report.backend, report.train_ms_per_iter, report.iterations, report.generate_ms_per_step, report.peak_rss_mb
        )?;
    }
    Ok(())
}
