//! `behave train`: the settings (preset, file, `--set`), the data, and the run with its progress;
//! `behave average`: several of a run's checkpoints made one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::data::Dataset;
use crate::data::dataset::Strictness;
use crate::data::scenario::ScenarioId;
use crate::data::synthetic::{self};
use crate::model::training::{self, AnnotatedRange, FineTune, Preset, Progress, TrainConfig};
use crate::model::{Backend, Variant};

use super::common::prefer_cpu_default;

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
    /// Beyond the paper: a generator that samples, its decoder reading this many dimensions of
    /// latent noise drawn once per episode (0: the paper's deterministic generator). Train it
    /// with the energy score (`--set energy_weight=…`); with `--init` a deterministic
    /// checkpoint starts it (docs/model.md, "A generator that samples").
    #[arg(long, default_value_t = 0, value_name = "D")]
    noise_dim: usize,
    /// Beyond the paper: D reads each pose's velocity beside it (what gives a generated window
    /// away: `behave discriminator-check --velocities`); a D of a checkpoint that did not starts fresh.
    #[arg(long)]
    discriminator_velocities: bool,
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
    #[arg(long, visible_alias = "from", conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Fine-tune from annotated failures (with --init): the training windows that overlap the
    /// reviewed annotations of this store (default: the dataset's own, as the window keeps it)
    /// appear `annotation_repeats` times as often (`--set annotation_repeats=N`, default 4); the
    /// rest of the data stays in every epoch. The new checkpoint records the store, the ranges
    /// and the checkpoint it came from.
    #[arg(long, value_name = "STORE", num_args = 0..=1, requires = "init")]
    annotations: Option<Option<PathBuf>>,
    /// With --annotations: only the annotations of this tag.
    #[arg(long, requires = "annotations")]
    tag: Option<String>,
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

/// Applies `key=value` overrides (TOML values) to a training configuration.
pub(super) fn apply_overrides(config: TrainConfig, sets: &[String]) -> Result<TrainConfig> {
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
        // Converted after each one, so that a value of the wrong type is named by its --set.
        toml::Value::Table(table.clone()).try_into::<TrainConfig>().map_err(|e| anyhow::anyhow!("--set {s}: {}", e.message()))?;
    }
    toml::Value::Table(table).try_into::<TrainConfig>().map_err(|e| anyhow::anyhow!("--set: {}", e.message()))
}

pub(super) fn train_config(args: &TrainArgs, base: TrainConfig) -> Result<TrainConfig> {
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

pub(super) static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

pub(super) fn train(args: TrainArgs, strict: Strictness) -> Result<()> {
    use crate::model::job::{self, JobEvent, Start, TrainJob};
    prefer_cpu_default(args.backend);
    // The settings first: nonsense is refused before the data is loaded.
    let start = if args.resume {
        // The checkpoint's own settings, with this command's overrides on top.
        let overrides = TrainArgs { data: None, scenarios: Vec::new(), out: PathBuf::new(), init: None, ..args.clone() };
        Start::Resume { configure: Box::new(move |base| train_config(&overrides, base).map_err(|e| format!("{e:#}").into())) }
    } else {
        Start::Fresh { config: train_config(&args, TrainConfig::preset(args.preset))?, init: args.init.clone(), fine_tune: None }
    };
    let dataset = open_training_data(args.data.as_deref(), &args.scenarios, strict)?;
    let mut start = start;
    if let (Some(store), Some(init), Start::Fresh { fine_tune, .. }) = (&args.annotations, &args.init, &mut start) {
        *fine_tune = Some(annotated_ranges(store.as_deref(), args.tag.as_deref(), init, args.variant, &dataset)?);
    }
    let last = args.out.join(training::LAST_CHECKPOINT);
    let model = crate::model::ModelConfig::paper(args.variant)
        .with_seed_motion(args.seed_motion)
        .with_user_window(args.user_window)
        .with_noise(args.noise_dim)
        .with_discriminator_velocities(args.discriminator_velocities);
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
/// The reviewed annotations of `store` (None: the dataset's own) a fine-tune from `init`
/// weights; refused in one line when the store is another dataset's, no annotation has `tag`,
/// or the checkpoint is of another variant than the run's.
fn annotated_ranges(store: Option<&Path>, tag: Option<&str>, init: &Path, variant: Variant, dataset: &Dataset) -> Result<FineTune> {
    let path = store.map(Path::to_path_buf).unwrap_or_else(|| super::annotations::store_path(dataset));
    let header = crate::model::checkpoint::read_header(init)?;
    if header.model.variant != variant {
        bail!(
            "{}: a {} checkpoint, and this fine-tune trains {variant} (pass --variant {})",
            init.display(),
            header.model.variant,
            header.model.variant
        );
    }
    let opened = crate::annotate::Store::open(&path)?;
    let names: Vec<String> = dataset.samples.iter().map(|s| s.id.to_string()).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let chosen = crate::targeted::chosen(&names, opened.all(), tag, &path.display().to_string(), &dataset.describe())?;
    Ok(FineTune {
        checkpoint: init.display().to_string(),
        checkpoint_epoch: header.epoch,
        store: path.display().to_string(),
        tag: tag.map(str::to_string),
        ranges: chosen
            .iter()
            .map(|a| AnnotatedRange {
                id: a.id,
                sample: a.sample.clone(),
                start_frame: a.start_frame,
                end_frame: a.end_frame,
                tag: a.tag.clone(),
            })
            .collect(),
    })
}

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

/// Options of `behave discriminator-check`.
#[derive(clap::Args, Debug, Clone)]
pub struct DiscriminatorArgs {
    /// The generator to freeze (default: the bundled checkpoint).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Training data (default: `embedded`); D trains on its training side and is measured on its
    /// validation side.
    #[arg(long)]
    data: Option<PathBuf>,
    #[arg(long, default_value_t = 4)]
    epochs: usize,
    /// Batches of 100 windows an epoch (0: every training window).
    #[arg(long, default_value_t = 60)]
    batches: usize,
    /// D's learning rate.
    #[arg(long, default_value_t = 2e-4)]
    lr: f64,
    /// D also reads each step's velocity.
    #[arg(long)]
    velocities: bool,
    /// D also reads the user's poses (a conditional D).
    #[arg(long)]
    user: bool,
    /// Instance noise: sd of Gaussian noise on both windows in training (scaled angles).
    #[arg(long, default_value_t = 0.0)]
    instance_noise: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the epochs as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// `behave discriminator-check`: the generator frozen, a fresh D trained alone on recorded vs
/// generated future windows, its accuracy on the validation side's windows per epoch
/// ([`crate::model::diagnose`]).
pub fn discriminator_check(a: DiscriminatorArgs, strict: Strictness) -> Result<()> {
    use crate::model::diagnose::{DiagnoseConfig, diagnose};
    let device = burn::tensor::Device::flex();
    let (path, ck) = super::common::load_checkpoint(a.checkpoint.as_deref(), &device)?;
    let model = ck.header.model;
    if !model.variant.has_discriminator() {
        bail!("{}: a {} checkpoint has no future window for a discriminator to judge", path.display(), model.variant);
    }
    if !(a.lr.is_finite() && a.lr > 0.0 && a.instance_noise.is_finite() && a.instance_noise >= 0.0) || a.epochs == 0 {
        bail!("--lr must be positive, --instance-noise zero or positive, --epochs at least 1");
    }
    let dataset = open_training_data(a.data.as_deref(), &[], strict)?;
    let data = crate::model::job::TrainingData::new(&dataset, &model);
    let c = DiagnoseConfig {
        epochs: a.epochs,
        batches: a.batches,
        lr: a.lr,
        velocities: a.velocities,
        user: a.user,
        instance_noise: a.instance_noise,
        seed: a.seed,
        ..DiagnoseConfig::default()
    };
    eprintln!(
        "{}: frozen; a fresh D ({}) trained on {} windows of {}, measured on its {} validation windows",
        path.display(),
        [("poses", true), ("velocities", c.velocities), ("user", c.user)]
            .iter()
            .filter(|x| x.1)
            .map(|x| x.0)
            .collect::<Vec<_>>()
            .join(" + "),
        data.train.len(),
        dataset.describe(),
        data.validation.len()
    );
    let epochs = diagnose(&ck.generator, &model, &data.train, &data.validation, &c, &device, |e| {
        println!(
            "epoch {}: L_D {:.4}  right {:.1} % in training, {:.1} % on validation windows",
            e.epoch,
            e.loss,
            100.0 * e.train_accuracy,
            100.0 * e.validation_accuracy
        );
    });
    if let Some(p) = &a.json {
        let doc = serde_json::json!({ "checkpoint": path.display().to_string(), "config": c, "epochs": epochs });
        super::common::write_file(p, |w| {
            serde_json::to_writer_pretty(&mut *w, &doc).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    Ok(())
}

/// `behave average`: the mean of the checkpoints' weights, scored on the validation side of
/// `data` as training selects epochs, written atomically to `out`.
pub fn average(checkpoints: &[PathBuf], out: &Path, data: Option<&Path>, strict: Strictness) -> Result<()> {
    use crate::model::checkpoint;
    use crate::model::job::{Selector, TrainingData};
    let device = burn::tensor::Device::flex();
    let mut averaged = checkpoint::average(checkpoints, &device)?;
    let scenarios: Vec<ScenarioId> = averaged.header.data.scenarios.iter().filter_map(|s| s.parse().ok()).collect();
    let dataset = open_training_data(data, &scenarios, strict)?;
    let model = averaged.header.model;
    let training_data = TrainingData::new(&dataset, &model);
    let score = Selector::new(&training_data, &model, &device).score(&averaged.generator);
    averaged.header.validation = Some(score.value());
    checkpoint::save_models(out, &averaged)?;
    let score_text = |v: Option<f64>| v.map_or("not recorded".to_string(), |v| format!("{v:.3}"));
    for from in &averaged.header.averaged_from {
        println!("{}: epoch {}, validation score {}", from.file, from.epoch, score_text(from.validation));
    }
    let [s1, s2, s3] = score.s;
    println!(
        "{}: the mean of {} checkpoints' weights, validation score {:.3} (S1 {s1:.3}, S2 {s2:.3}, S3 {s3:.3}, recognised {}, handshake r {}; {} of {})",
        out.display(),
        averaged.header.averaged_from.len(),
        score.value(),
        score.recognised.map_or("-".into(), |r| format!("{:.1} %", 100.0 * r)),
        score.handshake_r.map_or("-".into(), |r| format!("{r:.3}")),
        training_data.summary.selected_on,
        dataset.describe(),
    );
    Ok(())
}
