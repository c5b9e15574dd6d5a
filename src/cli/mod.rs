//! The `behave` command line (SPEC §8): stable, scriptable, JSON on request. Errors are one line
//! naming the file and the place, with a non-zero exit code; never a panic.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

use crate::data::SampleId;
use crate::data::dataset::Strictness;
use crate::data::scenario::{PAPER_SCENARIOS, ScenarioId};
use crate::data::synthetic::{self, SynthConfig};
use crate::eval::SplitChoice;
use crate::generate::baselines::Baseline;
use crate::model::Backend;

mod ab;
mod annotations;
mod bench;
mod common;
mod data;
mod eval;
mod export;
mod generate;
mod handshake;
mod live;
mod sweep;
mod train;
mod view;

use bench::bench;
use data::{features, recorded_fid, stats, synth, train_classifier};
use eval::{CompareArgs, EvalArgs, compare, eval};
use generate::generate;
use train::{TrainArgs, average, train};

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
        #[arg(long, default_value_t = 20, value_parser = common::whole_in::<1, 10_000>)]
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
    /// Can a discriminator tell the generator's windows from the recordings at all? (G frozen, D alone)
    #[command(long_about = "The diagnosis of a discriminator at chance: the checkpoint's generator frozen, a fresh D (the \
paper's LSTM, its size) trained alone on the recorded future windows against the ones the generator's training rollouts \
reach, its accuracy printed per epoch on the validation side's windows (never trained on). --velocities, --user, \
--instance-noise and --lr measure the usual remedies: what D can see with velocities as inputs, conditioned on the \
user, with noise on both windows, at another learning rate (docs/model.md, \"Is D learning?\").")]
    DiscriminatorCheck(train::DiscriminatorArgs),
    /// Average the weights of several checkpoints of one run into one (stochastic weight averaging).
    #[command(long_about = "Average the weights of several checkpoints into one: each parameter of the generator (and of \
the discriminator where every file has one) becomes its mean over the files. Meant for neighbouring epochs of one run \
(`behave train --keep-epochs` writes OUT/epochs/NNN.ckpt), e.g. `behave average runs/r/epochs/00{8,9}.ckpt \
runs/r/epochs/01{0,1,2}.ckpt --out averaged.ckpt`: the average sits between the epoch-to-epoch swings of the generated \
behaviour (docs/model.md, \"Averaging epochs\"). Checkpoints of different variants or sizes are refused. The average is \
scored on the validation side of --data with training's selection score (S1 + S2 + S3, recognition, the selection \
sweep's handshake r), printed beside each file's own, and recorded as its validation score: choose which epochs to \
average by that, never by the benchmark. The result has no optimizer state (it evaluates, generates and exports; it \
does not resume) and lists its files in its header.")]
    Average {
        /// The checkpoints, at least two, of one variant and size.
        #[arg(required = true, num_args = 2..)]
        checkpoints: Vec<PathBuf>,
        /// Where to write the averaged checkpoint.
        #[arg(long)]
        out: PathBuf,
        /// The dataset whose validation side scores the average, as training selects epochs (default:
        /// `embedded`, what the bundled recipe trains on); cut to the checkpoints' scenarios.
        #[arg(long)]
        data: Option<PathBuf>,
    },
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
        /// Seed of a sampling checkpoint's draws (draw k is named by the seed, k and the sample).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Draws to generate (a checkpoint that samples; the JSON lists each, the CSV numbers
        /// them in a `draw` column).
        #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
        samples: u16,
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
        /// Draws per sample of a generator that samples (default 8; 1 for a deterministic one),
        /// and of the mean-plus-noise control: with more than one the report adds the energy
        /// score, the spread, S1–S3 per draw and of the draws' mean, recognition over every draw.
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u16).range(1..=64))]
        samples: Option<u16>,
        /// Seed of the draws (draw k of a sample is named by seed, k and the sample).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Score only the annotated ranges (the dataset's annotations file, accepted and hand-made
        /// ones), per tag, beside the rest of the data: S1, angle RMSE, limit share on the ranges'
        /// own frames, their samples' recognition, with intervals (--json writes this report).
        #[arg(long)]
        annotated: bool,
        /// With --annotated: only this tag.
        #[arg(long, requires = "annotated")]
        tag: Option<String>,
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
        /// The samples compared (default: test; with --annotated or --failures, all).
        #[arg(long, value_enum)]
        split: Option<SplitChoice>,
        /// Two checkpoints, A then B, on the dataset's annotated failures: each fixed, still
        /// failing or not failing under B by the rule that names it (B judged by A's
        /// thresholds), the failures only B shows, each rule's rate under both with intervals,
        /// every sample's S1–S3 side by side; OUT/annotated.md and OUT/annotated.csv.
        #[arg(long, conflicts_with = "failures")]
        annotated: bool,
        /// With --annotated: only the annotations of this tag.
        #[arg(long, requires = "annotated")]
        tag: Option<String>,
        /// As --annotated without annotations (e.g. on the benchmark, which nobody annotates):
        /// each rule's rate under A and B and the failures only B shows.
        #[arg(long)]
        failures: bool,
        /// With --annotated or --failures: judge the behaviours retargeted to the user's hand.
        #[arg(long)]
        reach: bool,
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
        #[arg(long, default_value_t = 5, value_parser = common::whole_in::<1, 10_000>)]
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
        /// With --live: a person on video through the camera path instead (MediaPipe on this
        /// machine's CPU): frame captured → angles out, p50/p99 (`scripts/astronaut-video` makes one).
        #[arg(long, requires = "live")]
        camera_video: Option<std::path::PathBuf>,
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
with --reach retargeted to the user's hand) goes to --to naoqi://IP[:PORT] (NAOqi 2.5) or naoqis://IP[:PORT] (2.8/2.9: TLS, the user and password from \
--credentials FILE or the environment) through a libqi bridge (python3 -m pip install qi). Silence: the robot holds after --hold-after s and returns to rest after --rest-after s. --record DIR saves the session \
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
        #[arg(long, default_value_t = 120, value_parser = common::whole_in::<1, 100_000>)]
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
        Command::Average { checkpoints, out, data } => average(&checkpoints, &out, data.as_deref(), strict),
        Command::DiscriminatorCheck(a) => train::discriminator_check(a, strict),
        Command::Bench { live: true, camera_video: Some(video), json, .. } => live::bench_camera(&video, json),
        Command::Bench { live: true, iters, json, .. } => live::bench(iters.max(100), json),
        Command::Bench { render: true, iters, json, .. } => view::bench_render(iters.max(10), [1280, 720], json),
        Command::Bench { backend, iters, json, .. } => bench(backend, iters, json),
        Command::Generate { checkpoint, sample, data, user, out, backend, seed, samples } => {
            generate(generate::GenerateArgs { checkpoint, sample, data, user, out, backend, seed, samples: usize::from(samples) })
        }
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
            samples,
            seed,
            annotated,
            tag,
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
                samples: samples.map(usize::from),
                seed,
                annotated: annotated.then_some(tag),
            };
            eval(opts)
        }
        Command::Compare { inputs, data, split, annotated, tag, failures, reach, out, logs, backend, quiet } => {
            if annotated || failures {
                ab::compare_failures(ab::AbArgs {
                    inputs,
                    data,
                    split: split.unwrap_or(SplitChoice::All),
                    annotated: annotated.then_some(tag),
                    reach,
                    out,
                    backend,
                    quiet,
                })
            } else {
                compare(CompareArgs { inputs, data, split: split.unwrap_or(SplitChoice::Test), out, logs, backend, quiet })
            }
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

fn parse_named_set(text: &str) -> Result<synthetic::NamedSet> {
    synthetic::NamedSet::parse(text).ok_or_else(|| {
        let names: Vec<&str> = synthetic::NamedSet::ALL.iter().map(|n| n.name()).collect();
        anyhow::anyhow!("{text}: not a named set (one of {})", names.join(", "))
    })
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
