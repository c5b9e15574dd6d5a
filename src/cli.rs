//! The `behave` command line (SPEC §8): stable, scriptable, JSON on request. Errors are one line
//! naming the file and the place, with a non-zero exit code; never a panic.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use crate::data::SampleId;
use crate::data::dataset::{DatasetStats, Strictness};
use crate::data::extraction;
use crate::data::format::{JointFile, SLOTS};
use crate::data::scenario::{PAPER_SCENARIOS, ScenarioId};
use crate::data::synthetic::{self, SynthConfig};
use crate::data::{Dataset, RESPONDER_SLOT, USER_SLOT};
use crate::eval::{CheckpointInfo, EvalRequest, SplitChoice, Stage};
use crate::generate::Behaviour;
use crate::generate::baselines::Baseline;
use crate::model::checkpoint::{self, Checkpoint};
use crate::model::training::{self, Preset, Progress, TrainConfig};
use crate::model::{Backend, Variant};

mod annotations;
mod export;
mod handshake;
mod live;
mod sweep;
mod view;

#[derive(Parser, Debug)]
#[command(
    name = "behave",
    version,
    about = "Learn and inspect a humanoid robot's nonverbal social behaviours from human-human interaction recordings",
    long_about = "behave reads human-human interaction recordings in the AIR-Act2Act format (Kinect v2 .joint files), \
turns them into the user and Pepper robot poses of Ko et al. (2022), and generates synthetic interactions in the same \
format so that everything works without the (non-redistributable) dataset.\n\n\
Without a DATA folder, commands use the embedded synthetic set (`embedded`: 60 samples of each of the paper's seven \
scenarios) and `behave eval` the benchmark (`embedded:benchmark`: 30 of each, held out from training); \
`embedded:paper` is the 20-per-scenario set of earlier versions with the paper-sized test split."
)]
pub struct Cli {
    /// Refuse a dataset folder with any sample that cannot be read (by default such a sample is
    /// skipped with a warning naming it and why, and the rest is used).
    #[arg(long, global = true)]
    pub strict: bool,
    #[command(subcommand)]
    pub command: Command,
}

/// A whole number in `LO..=HI` for a command-line option (clap's ranged parsers stop at u64;
/// a typo's 10¹¹ should be refused at once, not run out of memory later).
fn whole_in<const LO: usize, const HI: usize>(s: &str) -> Result<usize> {
    let v: usize = s.trim().parse().map_err(|e| anyhow::anyhow!("{s}: {e}"))?;
    if (LO..=HI).contains(&v) { Ok(v) } else { bail!("{v}: must be {LO} to {HI}") }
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
        /// Write one of the sets the binary rebuilds, as files: `embedded`, `embedded:paper` or
        /// `embedded:benchmark` (instead of --per-scenario, --seed, --first-performer, --scenarios).
        #[arg(long, value_parser = parse_named_set, conflicts_with_all = ["per_scenario", "seed", "first_performer", "scenarios"])]
        named: Option<synthetic::NamedSet>,
        /// Samples per scenario (the paper has 250; at most 10,000).
        #[arg(long, default_value_t = 20, value_parser = whole_in::<1, 10_000>)]
        per_scenario: usize,
        /// Seed of the generator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The first performer's number (sets with different ones share no performer).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=900))]
        first_performer: u16,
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
    /// Generate the robot's behaviour for one interaction in closed loop (10 Hz, as on the robot).
    #[command(long_about = "Generate the robot's behaviour for one interaction in closed loop, as on the robot: at \
every 10 Hz step the encoder reads the user's last 15 poses, the decoder is seeded with the previously generated pose \
(the first seed is the ground truth's first pose) and outputs the next one, clamped into Pepper's limits.\n\n\
--sample NAME takes a sample of the dataset (and also writes its ground truth and the S1-S3 measures); --user FILE \
takes a C001 .joint file alone (the first seed is the responder's first pose from the C002 file beside it, or Pepper's \
rest pose). --out F.json writes the angles, FK positions and per-frame flags; --out F.csv one row per step.")]
    Generate {
        /// Checkpoint (default: the bundled one).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// A sample of the dataset, e.g. P001A005S001.
        #[arg(long, conflicts_with = "user", required_unless_present = "user")]
        sample: Option<SampleId>,
        /// An AIR-Act2Act folder holding the sample (default: the embedded synthetic set).
        #[arg(long, conflicts_with = "user")]
        data: Option<PathBuf>,
        /// A C001 .joint file: generate for this user alone.
        #[arg(long)]
        user: Option<PathBuf>,
        /// Output file: .json or .csv.
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value_t = Backend::Cpu)]
        backend: Backend,
    },
    /// Evaluate a checkpoint the way the paper does: S1-S3 per scenario (Table 3), with baselines.
    #[command(long_about = "Evaluate a checkpoint the way the paper does (section 4): generate every sample of the \
split in closed loop, compute the key poses and S1 (RMSE of all joints over all frames), S2 (key-pose error of head and \
wrists) and S3 (final-pose error) on FK positions relative to the torso, and print them per scenario in the layout of \
the paper's Table 3 with the overall mean (the mean of the scenario rows). The baselines stand-still, mean-behaviour \
and nearest-neighbour (fitted on what the checkpoint was trained on) are scored the same way. Without --data it \
scores the benchmark (embedded:benchmark, 210 samples held out from training and model selection); --data embedded:paper \
--split test is the paper-sized test split of 14 samples. Every figure carries a 95 % bootstrap interval over samples. \
--json and --csv add the per-sample results. See docs/metrics.md.")]
    Eval {
        /// Checkpoint (default: the bundled one).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// An AIR-Act2Act folder or a named set: embedded, embedded:paper, embedded:benchmark
        /// (default: embedded:benchmark).
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = SplitChoice::Test)]
        split: SplitChoice,
        /// Only these scenarios, comma-separated.
        #[arg(long, value_delimiter = ',')]
        scenarios: Vec<ScenarioId>,
        /// Baselines to include (repeatable; default: all three).
        #[arg(long, value_enum)]
        baseline: Vec<Baseline>,
        /// No baselines.
        #[arg(long, conflicts_with = "baseline")]
        no_baselines: bool,
        /// Write the whole report (tables and per-sample results) as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the per-sample results as CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Print the tables as markdown.
        #[arg(long)]
        markdown: bool,
        #[arg(long, value_enum, default_value_t = Backend::Cpu)]
        backend: Backend,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Score the model's behaviours with reach (their hand retargeted to the user's during a
        /// handshake reach; docs/handshake.md). Off by default: the paper's metrics are of the
        /// learned model.
        #[arg(long)]
        reach: bool,
        /// Fit the baselines on every sample of this folder instead of the evaluated data's
        /// training side (e.g. the recordings a checkpoint was trained on, to score a held-out
        /// folder).
        #[arg(long)]
        baselines_from: Option<PathBuf>,
        /// Evaluate samples the baselines were fitted on (their rows are marked `seen`);
        /// refused otherwise.
        #[arg(long)]
        allow_seen: bool,
        /// The behaviour classifier for recognition accuracy, FID and diversity (default: the
        /// bundled one, trained on the embedded set; `behave classifier train` makes others).
        #[arg(long)]
        classifier: Option<PathBuf>,
        /// Leave recognition out.
        #[arg(long, conflicts_with = "classifier")]
        no_recognition: bool,
    },
    /// Compare checkpoints: the paper's variant comparison (Fig. 7) and single- vs multi-behaviour
    /// training (Table 3), as markdown tables and PNG charts.
    #[command(long_about = "Compare checkpoints the way the paper does: its Fig. 7 (the variants full, original-gan, \
no-gan, user-3d, robot-3d) and its Table 3 (one model per scenario vs one model for all). Each input is a checkpoint \
(evaluated here on the test split, on the scenarios it was trained on) or a report written by `behave eval --json`. \
Writes OUT/compare.md (tables), OUT/compare.json (the reports), OUT/metrics.png (S1-S3 per input, with the baselines \
in grey) and, when training logs exist (the train.jsonl beside each checkpoint, or --log), OUT/training.png \
(validation per epoch). The markdown is also printed.")]
    Compare {
        /// Checkpoints (.ckpt) or evaluation reports (.json).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// An AIR-Act2Act folder (default: the embedded synthetic set).
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = SplitChoice::Test)]
        split: SplitChoice,
        /// Output folder.
        #[arg(long, default_value = "runs/compare")]
        out: PathBuf,
        /// Training logs, one per input in the same order (default: train.jsonl beside each).
        #[arg(long = "log")]
        logs: Vec<PathBuf>,
        #[arg(long, value_enum, default_value_t = Backend::Cpu)]
        backend: Backend,
        #[arg(long)]
        quiet: bool,
    },
    /// Time training and generation (the workload of shared/bench/pytorch_reference.py).
    Bench {
        #[arg(long, value_enum, default_value_t = Backend::Cpu)]
        backend: Backend,
        /// Timed training iterations (after one warm-up; at most 10,000).
        #[arg(long, default_value_t = 5, value_parser = whole_in::<1, 10_000>)]
        iters: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Time the 3D viewport's offscreen render instead (1280×720, all three figures).
        #[arg(long)]
        render: bool,
        /// Time the live loop instead: packet in → angles out over loopback TCP at 30 Hz, with
        /// and without reach (ITERS steps each, at least 100: ITERS / 10 seconds).
        #[arg(long, conflicts_with = "render")]
        live: bool,
    },
    /// Open the workbench window: samples, 3D viewport, timeline, plots, training.
    #[command(long_about = "Open the workbench window on a dataset folder (default: the embedded synthetic set) with a \
checkpoint (default: the bundled one): sample browser with S1-S3 per sample, 3D viewport of the user, the ground-truth \
and the generated Pepper behaviour, timeline with key poses, plots, and training on the GPU.\n\n\
--screenshot F.png saves the window once everything is loaded and drawn, then exits (works under Xvfb).")]
    View(view::ViewArgs),
    /// Render the 3D viewport of one sample to PNG, headless (offscreen wgpu).
    Render(view::RenderArgs),
    /// Export a generated (or ground-truth) behaviour: a NAOqi script for a real Pepper, CSV or JSON.
    #[command(long_about = "Export the generated (or, with --ground-truth, the recorded) behaviour of one sample.\n\n\
--format naoqi writes a Python script that plays it on a Pepper through ALMotion.angleInterpolation(names, angleLists, \
timeLists, True), and a JSON file with the same content beside it: NAOqi joint names, angles clamped to Pepper's limits, \
key times at 10 Hz stretched wherever a joint would exceed 80 % of its URDF velocity limit (the script's header says \
how many steps), starting from and ending at the rest pose. --format csv|json: time, the ten angles, the FK positions.")]
    Export(export::ExportArgs),
    /// Does the generated handshake follow the user's hand? A grid of hand targets, closed-loop generation, slope and r per axis.
    #[command(long_about = "For a grid of user hand targets (to the robot's right x height above the floor, 0.40 m in front \
of it), synthesise the 'lift arm to shake hands' user with the embedded data's generator, generate the robot's response \
in closed loop, and record its right wrist at its key pose. Prints the least-squares slope and Pearson r of robot wrist \
vs user hand for the lateral and the vertical axis and the mean and max distance between the hands, for the model and \
for the recorded responders (what the data teaches). --json keeps {lateral:{slope,r}, vertical:{slope,r}, gap_mean_m, \
gap_max_m, points:[...]}.")]
    HandshakeSweep(handshake::SweepArgs),
    /// Run the model live: a skeleton stream in (TCP/UDP JSON lines), Pepper's answer at 10 Hz out over NAOqi, the session recorded.
    #[command(long_about = "Run the checkpoint's generator live, as on the robot (docs/workflows.md, \"Live\"): frames of a \
skeleton stream come in on --from tcp://HOST:PORT or udp://HOST:PORT (one JSON object a line or datagram: {\"t\": seconds, \
\"bodies\": [six body slots in the AIR-Act2Act schema]}, the user in slot 1); every 100 ms of the sender's clock the \
generator answers in closed loop, as `behave generate` does; the command (clamped into Pepper's limits, velocity-limited, \
with --reach retargeted to the user's hand) goes to --to naoqi://IP[:PORT] through a libqi bridge (python3 -m pip install \
qi). Silence: the robot holds after --hold-after s and returns to rest after --rest-after s. --record DIR saves the session \
as a sample of a dataset folder. Bad lines are counted, logged and skipped; Ctrl-C returns the robot to rest and finishes \
the recording.")]
    Live(live::LiveArgs),
    /// Send a .joint recording as a live skeleton stream at its own 30 Hz (for demos and tests).
    Stream(live::StreamArgs),
    /// The paper's experiments as sweeps: plan a grid of trainings and evaluations from a TOML
    /// file, run it here or on Slurm, and collect the tables.
    #[command(long_about = "The paper's experiments as sweeps (docs/sweeps.md). `plan FILE.toml --out DIR` makes one run \
folder per combination of the file's grid (variants x scenario sets x presets x seeds x setting sets) and DIR/sweep.json; \
`run DIR [--jobs N]` runs the unfinished runs here (finished runs are skipped, interrupted ones resume from their last \
checkpoint); `submit DIR` writes a Slurm job array (one task per unfinished run) and submits it with sbatch; `status DIR` \
shows each run's state and the queue's; `collect DIR` writes the paper's tables and charts from the finished runs and names \
the others. The shipped sweeps are assets/sweeps/fig7.toml (the variants) and assets/sweeps/table3.toml (single- vs \
multi-behaviour training).")]
    Sweep {
        #[command(subcommand)]
        command: sweep::SweepCommand,
    },
    /// List or export the failure-case annotations of a dataset.
    Annotations {
        #[command(subcommand)]
        command: annotations::AnnotationsCommand,
    },
    /// Inspect a dataset.
    Data {
        #[command(subcommand)]
        command: DataCommand,
    },
    /// The behaviour classifier that recognition accuracy, FID and diversity are measured with.
    Classifier {
        #[command(subcommand)]
        command: ClassifierCommand,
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
#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// An AIR-Act2Act folder or a named set (default: `embedded`, the embedded training set).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Architecture (the paper's §4.3 variants).
    #[arg(long, value_enum, default_value_t = Variant::Full)]
    variant: Variant,
    /// Beyond the paper: the decoder also reads its seed's motion over this many 10 Hz steps
    /// (its velocity; 0: the paper's one-pose seed; at most n − 1 = 4).
    #[arg(long, default_value_t = 0)]
    seed_motion: usize,
    /// Beyond the paper: user poses per window, the encoder's view of the past at 10 Hz (the
    /// paper's m = 15, 1.5 s; at most 100).
    #[arg(long, default_value_t = 15, value_name = "M")]
    user_window: usize,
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
    /// Also keep every epoch's generator as OUT/epochs/NNN.ckpt (7 MB each).
    #[arg(long)]
    keep_epochs: bool,
    /// Start from the weights of this checkpoint (fresh optimizers, epoch 0): fine-tuning, e.g. a
    /// multi-behaviour model on one scenario.
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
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
pub enum ClassifierCommand {
    /// Train it on the ground-truth behaviours of a dataset's training split (one class per
    /// responder behaviour: bow, stare, handshake, hug, block face; an unknown scenario is its
    /// own class) and write it; prints its accuracy on the test split's ground truth.
    Train {
        /// An AIR-Act2Act folder (default: the embedded synthetic set).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Where to write it.
        #[arg(long, default_value = "classifier.bin")]
        out: PathBuf,
        #[arg(long, default_value_t = 120, value_parser = whole_in::<1, 100_000>)]
        epochs: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// FID between the recorded responders' behaviours of two datasets, in the classifier's
    /// features: what two sets of real recordings score against each other (the floor for a
    /// model's FID in `behave eval`).
    Fid {
        /// One AIR-Act2Act folder (default: the embedded synthetic set).
        #[arg(long)]
        data: Option<PathBuf>,
        /// The other (default: the embedded synthetic set).
        #[arg(long)]
        other: Option<PathBuf>,
        /// Which samples of each.
        #[arg(long, value_enum, default_value_t = SplitChoice::All)]
        split: SplitChoice,
        /// The classifier whose features FID is measured in (default: the bundled one).
        #[arg(long)]
        classifier: Option<PathBuf>,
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
            let _ = writeln!(std::io::stderr(), "error: {}", error_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, each cause once: a message that already says its
/// cause (`/tmp: Is a directory (os error 21)`) is not followed by it again.
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line.replace(['\n', '\r'], " ")
}

pub fn run(cli: Cli) -> Result<()> {
    let strict = if cli.strict { Strictness::Strict } else { Strictness::Skip };
    match cli.command {
        Command::Synth { out, named: Some(set), .. } => synth(&out, set.config()),
        Command::Synth { out, named: None, per_scenario, seed, first_performer, scenarios } => {
            let scenarios = if scenarios.is_empty() { PAPER_SCENARIOS.to_vec() } else { scenarios };
            synth(&out, SynthConfig { first_performer, ..SynthConfig::new(seed, per_scenario, scenarios) })
        }
        Command::Data { command: DataCommand::Stats { data, json } } => stats(data.as_deref(), json, strict),
        Command::Classifier { command: ClassifierCommand::Train { data, out, epochs, seed } } => {
            train_classifier(data.as_deref(), &out, epochs, seed, strict)
        }
        Command::Classifier { command: ClassifierCommand::Fid { data, other, split, classifier } } => {
            recorded_fid(data.as_deref(), other.as_deref(), split, classifier.as_deref(), strict)
        }
        Command::Features { user, robot, body } => features(user, robot, body),
        Command::Train(args) => train(args, strict),
        Command::Bench { live: true, iters, json, .. } => live::bench(iters.max(100), json),
        Command::Bench { render: true, iters, json, .. } => view::bench_render(iters.max(10), [1280, 720], json),
        Command::Bench { backend, iters, json, .. } => bench(backend, iters, json),
        Command::Generate { checkpoint, sample, data, user, out, backend } => generate(checkpoint, sample, data, user, &out, backend),
        Command::Eval {
            checkpoint,
            data,
            split,
            scenarios,
            baseline,
            no_baselines,
            json,
            csv,
            markdown,
            backend,
            quiet,
            reach,
            baselines_from,
            allow_seen,
            classifier,
            no_recognition,
        } => {
            let baselines = if no_baselines {
                Vec::new()
            } else if baseline.is_empty() {
                Baseline::ALL.to_vec()
            } else {
                baseline
            };
            let opts = EvalArgs {
                checkpoint,
                data,
                split,
                scenarios,
                baselines,
                json,
                csv,
                markdown,
                backend,
                quiet,
                reach,
                strict,
                baselines_from,
                allow_seen,
                classifier,
                no_recognition,
            };
            eval(opts)
        }
        Command::Compare { inputs, data, split, out, logs, backend, quiet } => {
            compare(CompareArgs { inputs, data, split, out, logs, backend, quiet })
        }
        Command::View(a) => view::view(a),
        Command::Render(a) => view::render(a),
        Command::Export(a) => export::export(a),
        Command::Annotations { command } => annotations::run(command),
        Command::HandshakeSweep(a) => handshake::sweep(a),
        Command::Sweep { command } => sweep::run(command),
        Command::Live(a) => live::live(a),
        Command::Stream(a) => live::stream(a),
    }
}

fn recorded_fid(
    data: Option<&Path>,
    other: Option<&Path>,
    split: SplitChoice,
    classifier: Option<&Path>,
    strict: Strictness,
) -> Result<()> {
    use crate::recognition::classifier::Classifier;
    let (a, b) = (Dataset::open_with(data, strict)?, Dataset::open_with(other, strict)?);
    for w in a.skipped.iter().chain(&b.skipped) {
        eprintln!("warning: {w}");
    }
    let cpu = burn::tensor::Device::flex();
    let classifier = match classifier {
        Some(p) => Classifier::load(p, &cpu)?,
        None => Classifier::bundled(&cpu)?,
    };
    let (fid, na, nb) = crate::eval::recorded_fid(&a, &b, split, &classifier);
    if na < 2 || nb < 2 {
        bail!(
            "{}: too few recorded behaviours for FID ({na} and {nb} in the {} split; at least 2 each)",
            if na < 2 { a.describe() } else { b.describe() },
            split.name()
        );
    }
    println!("FID {fid:.3} between the recorded behaviours of {} ({na}) and {} ({nb}), {} split", a.describe(), b.describe(), split.name());
    Ok(())
}

fn train_classifier(data: Option<&Path>, out: &Path, epochs: usize, seed: u64, strict: Strictness) -> Result<()> {
    use crate::recognition::classifier::{Classifier, ClassifierTraining};
    let dataset = Dataset::open_with(data, strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    let sides = dataset.splits();
    use crate::data::windows::SplitSide;
    let side_of = |want: SplitSide| -> Vec<(&[crate::robot::PepperAngles], ScenarioId)> {
        dataset.samples.iter().zip(&sides).filter(|(_, s)| **s == want).map(|(d, _)| (d.features.robot.as_slice(), d.id.scenario)).collect()
    };
    let (train, test) = (side_of(SplitSide::Train), side_of(SplitSide::Test));
    if train.is_empty() {
        bail!("{}: no training samples to learn from", dataset.describe());
    }
    let started = std::time::Instant::now();
    let device = burn::tensor::Device::flex();
    let settings = ClassifierTraining { epochs: epochs.max(1), seed, ..Default::default() };
    let c = Classifier::train(&train, &dataset.describe(), settings, &device, |epoch, loss, accuracy| {
        eprintln!("epoch {epoch}: loss {loss:.4}, training accuracy {:.1} %", 100.0 * accuracy);
    });
    c.save(out)?;
    let right = test.iter().filter(|(a, s)| c.recognised(a, *s).class == crate::recognition::class_of(*s)).count();
    println!(
        "classifier ({}) trained on {} behaviours in {:.1} s: training accuracy {:.1} %, test ground truth {right} of {} recognised; written to {}",
        c.header.classes.join(", "),
        train.len(),
        started.elapsed().as_secs_f64(),
        100.0 * c.header.training_accuracy,
        test.len(),
        out.display()
    );
    Ok(())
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
        if written.is_multiple_of(50) || written == total {
            eprintln!("wrote {written}/{total} samples");
        }
        Ok(())
    })?;
    println!("{} samples ({} files) in {}", written, written * 3, out.display());
    Ok(())
}

fn stats(data: Option<&Path>, json: bool, strict: Strictness) -> Result<()> {
    let dataset = Dataset::open_with(data, strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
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
    writeln!(out, "{:<58} {:<10} {:>8} {:>12} {:>12} {:>9}", "scenario", "split", "samples", "frames@30Hz", "frames@10Hz", "windows")?;
    let row = |out: &mut dyn Write, name: &str, split: &str, c: &crate::data::dataset::Counts| {
        writeln!(out, "{:<58} {:<10} {:>8} {:>12} {:>12} {:>9}", name, split, c.samples, c.frames_30hz, c.frames_10hz, c.windows)
    };
    for sc in s.scenarios.values() {
        row(out, &sc.label, "train", &sc.train)?;
        row(out, "", "validation", &sc.validation)?;
        row(out, "", "test", &sc.test)?;
    }
    row(out, "total", "train", &s.total.train)?;
    row(out, "", "validation", &s.total.validation)?;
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

fn parse_named_set(text: &str) -> Result<synthetic::NamedSet> {
    synthetic::NamedSet::parse(text).ok_or_else(|| {
        let names: Vec<&str> = synthetic::NamedSet::ALL.iter().map(|n| n.name()).collect();
        anyhow::anyhow!("{text}: not a named set (one of {})", names.join(", "))
    })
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
        let parsed: toml::Table =
            toml::from_str(&format!("v = {}", value.trim())).with_context(|| format!("--set {s}: not a TOML value"))?;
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
        config =
            toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| anyhow::anyhow!("{}: {}", path.display(), e.message()))?;
    }
    config = apply_overrides(config, &args.set)?;
    if let Some(e) = args.epochs {
        config.epochs = e;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    config.validate().map_err(|e| anyhow::anyhow!("training setting {e}"))?;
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

fn train(args: TrainArgs, strict: Strictness) -> Result<()> {
    use crate::model::job::{self, JobEvent, Start, TrainJob};
    prefer_cpu_default(args.backend);
    // The settings first: nonsense is refused before the data is loaded.
    let start = if args.resume {
        // The checkpoint's own settings, with this command's overrides on top.
        let overrides = TrainArgs { data: None, scenarios: Vec::new(), out: PathBuf::new(), init: None, ..args.clone() };
        Start::Resume { configure: Box::new(move |base| train_config(&overrides, base).map_err(|e| format!("{e:#}"))) }
    } else {
        Start::Fresh { config: train_config(&args, TrainConfig::preset(args.preset))?, init: args.init.clone() }
    };
    let dataset = open_training_data(args.data.as_deref(), &args.scenarios, strict)?;
    let last = args.out.join(training::LAST_CHECKPOINT);
    let model = crate::model::ModelConfig::paper(args.variant).with_seed_motion(args.seed_motion).with_user_window(args.user_window);
    let job = TrainJob {
        dataset: &dataset,
        model,
        backend: args.backend,
        out: args.out.clone(),
        start,
        command: std::env::args().collect(),
        keep_epochs: args.keep_epochs,
    };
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
    let result = job::run(job, &STOP, |event| match event {
        JobEvent::Note(line) => bar.suspend(|| eprintln!("{line}")),
        JobEvent::Progress(p) => match p {
            Progress::Start { epoch, epochs, batches } => {
                bar.set_length(((epochs - epoch.min(epochs)) * batches) as u64);
            }
            Progress::Batch { epoch, losses, .. } => {
                bar.set_prefix(format!("epoch {epoch}"));
                bar.set_message(format!("L_G {:.3} L_D {:.3} mse {:.4}", losses.generator, losses.discriminator, losses.mse));
                bar.inc(1);
            }
            // Printed through the bar (which hides itself when stderr is not a terminal).
            Progress::Epoch(r) => bar.suspend(|| eprintln!("{}", r.line())),
            Progress::Stopped { epoch } => bar.suspend(|| {
                eprintln!("stopped; saved {} at {epoch} complete epochs (resume with --resume)", last.display());
            }),
        },
    });
    bar.finish_and_clear();
    Ok(result?)
}

/// A dataset for training, cut to `scenarios` when any are given (the paper's
/// single-behaviour runs); its loading warnings are printed.
pub(crate) fn open_training_data(data: Option<&Path>, scenarios: &[ScenarioId], strict: Strictness) -> Result<Dataset> {
    let mut dataset = Dataset::open_with(data, strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    if dataset.named_set() == Some(synthetic::NamedSet::Benchmark) {
        bail!(
            "{}: the benchmark is held out from training and model selection (train on `embedded` or a folder; `behave eval` scores on the benchmark)",
            synthetic::NamedSet::Benchmark.name()
        );
    }
    if !scenarios.is_empty() {
        dataset.samples.retain(|s| scenarios.contains(&s.id.scenario));
        if dataset.samples.is_empty() {
            bail!(
                "{}: no samples of scenario(s) {}",
                dataset.describe(),
                scenarios.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")
            );
        }
    }
    Ok(dataset)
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
            "backend {} ({}, {} on {} threads, {}): train {:.1} ms/iteration (batch 100, {} iterations, warm-up {:.0} ms), generate {:.3} ms/step (burn on the device: {:.3}), peak RSS {:.0} MB",
            report.backend,
            report.engine.engine,
            report.engine.backend,
            report.engine.threads,
            report.engine.precision,
            report.train_ms_per_iter,
            report.iterations,
            report.warm_up_ms,
            report.generate_ms_per_step,
            report.generate_device_ms_per_step,
            report.peak_rss_mb
        )?;
    }
    Ok(())
}

/// The checkpoint to use: the given one, or the bundled one.
fn load_checkpoint(path: Option<&Path>, device: &burn::tensor::Device) -> Result<(PathBuf, Checkpoint)> {
    let path = path.map(Path::to_path_buf).unwrap_or_else(checkpoint::bundled_path);
    let ck = checkpoint::load(&path, device, None)?;
    Ok((path, ck))
}

fn checkpoint_info(path: &Path, ck: &Checkpoint) -> CheckpointInfo {
    CheckpointInfo {
        path: path.display().to_string(),
        variant: Some(ck.header.model.variant),
        epoch: ck.header.epoch,
        trained_on: ck.header.data.scenarios.clone(),
    }
}

/// Writes `fill` to `path` atomically, with the file named in any error.
fn write_file(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    crate::fsutil::write_atomically(path, |w| fill(w)).with_context(|| format!("{}: cannot write", path.display()))
}

fn output_kind(path: &Path) -> Result<&'static str> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("json") => Ok("json"),
        Some("csv") => Ok("csv"),
        _ => bail!("{}: the output format is chosen by the extension: .json or .csv", path.display()),
    }
}

fn generate(
    checkpoint: Option<PathBuf>,
    sample: Option<SampleId>,
    data: Option<PathBuf>,
    user: Option<PathBuf>,
    out: &Path,
    backend: Backend,
) -> Result<()> {
    let kind = output_kind(out)?;
    prefer_cpu_default(backend);
    let device = backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let (ck_path, ck) = load_checkpoint(checkpoint.as_deref(), &device)?;
    let model = ck.header.model;
    // The interaction: a dataset sample (with its ground truth) or a user file alone.
    let (features, source, with_truth) = if let Some(user) = &user {
        let file = JointFile::read(user)?;
        let name = user.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let id = crate::data::Camera::parse_file_name(&name).map(|(_, id)| id).unwrap_or(SampleId {
            performer: 0,
            scenario: ScenarioId(0),
            setup: 0,
        });
        let start = responder_start(user).unwrap_or(crate::robot::PepperAngles::REST);
        let f = extraction::Features::user_only(&file, &user.display().to_string(), USER_SLOT, id, start)?;
        (f, serde_json::json!({ "user": user.display().to_string() }), false)
    } else {
        let Some(name) = sample else { bail!("give --sample NAME or --user FILE") };
        let dataset = Dataset::open(data.as_deref())?;
        let Some(i) = dataset.find(name) else {
            bail!("{}: no sample {name} (see `behave data stats --json` for the names)", dataset.describe());
        };
        (dataset.samples[i].features.clone(), serde_json::json!({ "dataset": dataset.describe(), "sample": name.to_string() }), true)
    };
    let started = std::time::Instant::now();
    let generated = crate::generate::generate(&ck.generator, &model, &[&features], &device, |_, _| {}).remove(0);
    let seconds = started.elapsed().as_secs_f64();
    let truth = with_truth.then(|| Behaviour::ground_truth(&features));
    let scores = truth.as_ref().and_then(|t| crate::metrics::score(&t.trajectory(), &generated.trajectory()).ok());
    match kind {
        "csv" => write_file(out, |w| generated.write_csv(w))?,
        _ => {
            let doc = serde_json::json!({
                "checkpoint": checkpoint_info(&ck_path, &ck),
                "source": source,
                "layout": crate::generate::layout_json(),
                "frames": generated.frames_json(),
                "ground_truth": truth.as_ref().map(Behaviour::frames_json),
                "scores": scores,
            });
            write_file(out, |w| {
                serde_json::to_writer(&mut *w, &doc).map_err(std::io::Error::other)?;
                writeln!(w)
            })?;
        }
    }
    let realtime = generated.len() as f64 / crate::data::extraction::MODEL_HZ as f64 / seconds.max(1e-9);
    eprintln!(
        "{} steps ({:.1} s of interaction) generated in {:.3} s ({:.0}x real time){}; wrote {}",
        generated.len(),
        Behaviour::seconds(generated.len()),
        seconds,
        realtime,
        scores.map(|s| format!("; S1 {:.3} S2 {:.3} S3 {:.3}", s.s1, s.s2, s.s3)).unwrap_or_default(),
        out.display()
    );
    Ok(())
}

/// The responder's first pose from the C002 file beside a C001 file, if there is one.
fn responder_start(user: &Path) -> Option<crate::robot::PepperAngles> {
    let name = user.file_name()?.to_str()?;
    let (cam, id) = crate::data::Camera::parse_file_name(name)?;
    if cam != crate::data::Camera::C001 {
        return None;
    }
    let c002 = user.with_file_name(crate::data::Camera::C002.file_name(id));
    let file = JointFile::read(&c002).ok()?;
    extraction::robot_angles(&file, RESPONDER_SLOT)?.into_iter().flatten().next()
}

struct EvalArgs {
    checkpoint: Option<PathBuf>,
    data: Option<PathBuf>,
    split: SplitChoice,
    scenarios: Vec<ScenarioId>,
    baselines: Vec<Baseline>,
    json: Option<PathBuf>,
    csv: Option<PathBuf>,
    markdown: bool,
    backend: Backend,
    quiet: bool,
    reach: bool,
    strict: Strictness,
    baselines_from: Option<PathBuf>,
    allow_seen: bool,
    classifier: Option<PathBuf>,
    no_recognition: bool,
}

/// The recordings a checkpoint was trained on, where they can be found here: the embedded set
/// or the folder its header names, cut to the recordings it lists (or, for older checkpoints,
/// to the training split). `None` when that is the evaluated dataset itself (whose training
/// side the baselines then learn from, as the checkpoint did) or when it is not here.
fn checkpoint_training_data(data: &crate::model::checkpoint::DataSummary, evaluated: &Dataset) -> Option<Dataset> {
    use crate::data::windows::SplitSide;
    if data.dataset == evaluated.describe() {
        return None;
    }
    let mut ds = if let Some(config) = SynthConfig::from_description(&data.dataset) {
        Dataset::synthetic(&config).ok()?
    } else {
        let p = Path::new(&data.dataset);
        if !p.is_dir() {
            return None;
        }
        Dataset::open(Some(p)).ok()?
    };
    if data.train_recordings.is_empty() {
        let sides = ds.splits();
        let mut side = sides.into_iter();
        // Before the validation side existed, everything not in test was trained on.
        ds.samples.retain(|_| side.next() != Some(SplitSide::Test));
    } else {
        let keys: std::collections::HashSet<&str> = data.train_recordings.iter().map(String::as_str).collect();
        ds.samples.retain(|s| keys.contains(s.features.recording_key().as_str()));
    }
    (!ds.samples.is_empty()).then_some(ds)
}

fn eval(a: EvalArgs) -> Result<()> {
    prefer_cpu_default(a.backend);
    let device = a.backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let (ck_path, ck) = load_checkpoint(a.checkpoint.as_deref(), &device)?;
    let benchmark = PathBuf::from(synthetic::NamedSet::Benchmark.name());
    let dataset = Dataset::open_with(Some(a.data.as_deref().unwrap_or(&benchmark)), a.strict)?;
    for w in &dataset.skipped {
        eprintln!("warning: {w}");
    }
    // Everything that can refuse the command comes before any note: an error is one line.
    let classifier = match (a.no_recognition, &a.classifier) {
        (true, _) => None,
        (false, Some(p)) => Some(crate::recognition::classifier::Classifier::load(p, &burn::tensor::Device::flex())?),
        (false, None) => Some(crate::recognition::classifier::Classifier::bundled(&burn::tensor::Device::flex())?),
    };
    let mut baselines_note = None;
    let baseline_data = match &a.baselines_from {
        Some(dir) => Some(Dataset::open_with(Some(dir), a.strict)?),
        None if a.baselines.iter().any(|b| *b != Baseline::StandStill) => {
            let found = checkpoint_training_data(&ck.header.data, &dataset);
            baselines_note = found.as_ref().map(|d| {
                format!(
                    "note: the baselines are fitted on what the checkpoint was trained on: {} samples of {}",
                    d.samples.len(),
                    d.describe()
                )
            });
            found
        }
        None => None,
    };
    let req = EvalRequest {
        dataset: &dataset,
        split: a.split,
        scenarios: a.scenarios.clone(),
        baselines: a.baselines.clone(),
        reach: a.reach,
        baselines_from: baseline_data.as_ref(),
    };
    if crate::eval::select(&req).is_empty() {
        bail!(
            "{}: no samples in the {} split{}",
            dataset.describe(),
            a.split.name(),
            if a.scenarios.is_empty() { String::new() } else { " of the chosen scenarios".into() }
        );
    }
    let seen = crate::eval::seen_by_baselines(&req);
    if !seen.is_empty() && a.allow_seen {
        eprintln!("note: {} evaluated sample(s) are in the baselines' training data; their rows are marked `seen`", seen.len());
    }
    if !seen.is_empty() && !a.allow_seen {
        let fitted = baseline_data.as_ref().map_or_else(|| format!("the training side of {}", dataset.describe()), |d| d.describe());
        bail!(
            "{} of the evaluated samples ({}{}) are in the data the baselines are fitted on ({fitted}): evaluate the test split, fit them elsewhere with --baselines-from DIR, or pass --allow-seen to mark those rows `seen`",
            seen.len(),
            seen.iter().take(3).map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
            if seen.len() > 3 { ", …" } else { "" }
        );
    }
    let trained_on = crate::eval::seen_by_checkpoint(&ck.header.data, &req);
    if !trained_on.is_empty() && a.allow_seen {
        eprintln!(
            "note: the checkpoint was trained on {} evaluated sample(s); their rows are marked `seen_by_checkpoint`",
            trained_on.len()
        );
    }
    if !trained_on.is_empty() && !a.allow_seen {
        bail!(
            "{} of the evaluated samples ({}{}) are in the checkpoint's training data ({}): evaluate the test split or other recordings, or pass --allow-seen to mark those rows `seen_by_checkpoint`",
            trained_on.len(),
            trained_on.iter().take(3).map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
            if trained_on.len() > 3 { ", …" } else { "" },
            ck.header.data.dataset
        );
    }
    let trained: Vec<String> = ck.header.data.scenarios.clone();
    let unseen: std::collections::BTreeSet<String> =
        dataset.samples.iter().map(|s| s.id.scenario.to_string()).filter(|s| !trained.is_empty() && !trained.contains(s)).collect();
    if !unseen.is_empty() && a.scenarios.is_empty() {
        eprintln!(
            "note: the checkpoint was not trained on {} (use --scenarios to leave them out)",
            unseen.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    if let Some(note) = baselines_note {
        eprintln!("{note}");
    }
    let bar = if a.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} samples | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let evaluation = crate::eval::evaluate(&ck.generator, &ck.header.model, checkpoint_info(&ck_path, &ck), &req, &device, |stage| {
        let (msg, done, total) = match stage {
            Stage::Generating { done, total } => ("generating", done, total),
            Stage::Scoring { done, total } => ("scoring", done, total),
        };
        bar.set_message(msg);
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    });
    bar.finish_and_clear();
    let mut evaluation = evaluation;
    for s in &mut evaluation.report.samples {
        s.seen_by_checkpoint = trained_on.iter().any(|id| id.to_string() == s.name);
    }
    if let Some(classifier) = &classifier {
        crate::eval::add_recognition(&mut evaluation, &dataset, classifier);
    }
    // The report names what loading skipped, as well as what could not be scored.
    let mut report = evaluation.report;
    report.warnings.splice(0..0, dataset.skipped.iter().map(|w| format!("warning: {w}")));
    let report = &report;
    if let Some(path) = &a.json {
        write_file(path, |w| {
            serde_json::to_writer_pretty(&mut *w, report).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    if let Some(path) = &a.csv {
        write_file(path, |w| crate::eval::write_csv(w, report))?;
    }
    let mut out = std::io::stdout().lock();
    crate::eval::write_tables(&mut out, report, a.markdown)?;
    writeln!(out, "\n{} samples evaluated in {:.2} s", report.samples.len(), report.seconds)?;
    if !dataset.skipped.is_empty() {
        writeln!(
            out,
            "{} sample(s) of the folder skipped: they cannot be read (named above; --strict refuses such a folder)",
            dataset.skipped.len()
        )?;
    }
    Ok(())
}

struct CompareArgs {
    inputs: Vec<PathBuf>,
    data: Option<PathBuf>,
    split: SplitChoice,
    out: PathBuf,
    logs: Vec<PathBuf>,
    backend: Backend,
    quiet: bool,
}

/// Compares checkpoints (evaluated here) and `behave eval --json` reports (read as they are).
fn compare(a: CompareArgs) -> Result<()> {
    use crate::compare::{Entry, label_for, log_beside, read_log};
    if a.inputs.is_empty() {
        bail!("give at least one checkpoint (.ckpt) or evaluation report (.json)");
    }
    if !a.logs.is_empty() && a.logs.len() != a.inputs.len() {
        bail!(
            "--log: give one training log per input ({} inputs, {} logs), or none to use the train.jsonl beside each checkpoint",
            a.inputs.len(),
            a.logs.len()
        );
    }
    prefer_cpu_default(a.backend);
    let needs_model = a.inputs.iter().any(|p| p.extension().and_then(|e| e.to_str()) != Some("json"));
    let device = if needs_model { Some(a.backend.device().map_err(|e| anyhow::anyhow!(e))?) } else { None };
    let dataset = if needs_model { Some(Dataset::open(a.data.as_deref())?) } else { None };
    let mut entries = Vec::new();
    for (k, input) in a.inputs.iter().enumerate() {
        let report: crate::eval::Report = if input.extension().and_then(|e| e.to_str()) == Some("json") {
            let text = std::fs::read_to_string(input).with_context(|| format!("{}: cannot read", input.display()))?;
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: not a `behave eval --json` report: {e}", input.display()))?
        } else {
            let (Some(device), Some(dataset)) = (&device, &dataset) else { bail!("internal: no device") };
            let ck = checkpoint::load(input, device, None)?;
            // Each run is evaluated on the scenarios it was trained on (a single-behaviour run on its own,
            // as in the paper's Table 3).
            let trained: Vec<ScenarioId> = ck.header.data.scenarios.iter().filter_map(|s| s.parse().ok()).collect();
            let present: Vec<ScenarioId> =
                trained.iter().copied().filter(|s| dataset.samples.iter().any(|d| d.id.scenario == *s)).collect();
            let scenarios = if !present.is_empty() && present.len() == trained.len() { present } else { Vec::new() };
            let req =
                EvalRequest { dataset, split: a.split, scenarios, baselines: Baseline::ALL.to_vec(), reach: false, baselines_from: None };
            if !a.quiet {
                eprintln!("evaluating {} …", input.display());
            }
            crate::eval::evaluate(&ck.generator, &ck.header.model, checkpoint_info(input, &ck), &req, device, |_| {}).report
        };
        let log_path = a.logs.get(k).cloned().or_else(|| log_beside(input));
        let log = match &log_path {
            Some(p) => read_log(p).map_err(anyhow::Error::msg)?,
            None => Vec::new(),
        };
        entries.push(Entry { label: label_for(input), report, log });
    }
    // Labels must tell the entries apart.
    let mut seen = std::collections::HashMap::new();
    for e in &mut entries {
        let n = seen.entry(e.label.clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            e.label = format!("{} ({})", e.label, n);
        }
    }
    let files = crate::compare::write(&a.out, &entries)?;
    print!("{}", crate::compare::markdown(&entries));
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[derive(Debug, thiserror::Error)]
    #[error("x.ckpt: {source}")]
    struct WithCause {
        source: std::io::Error,
    }

    #[test]
    fn each_cause_is_said_once_on_one_line() {
        let e = anyhow::Error::new(WithCause { source: std::io::Error::other("disk\non fire") }).context("loading");
        assert_eq!(super::error_line(&e), "loading: x.ckpt: disk on fire");
        let e = anyhow::anyhow!("plain").context("outer");
        assert_eq!(super::error_line(&e), "outer: plain");
    }
}
