//! Checkpoint files: one file holding the configuration (variant, sizes, pose scaling, window
//! sizes, training settings, data summary, epoch) as a JSON header, then the generator, the
//! discriminator and both optimizers' state as burnpack sections. Burnpack stores plain
//! tensors, so a checkpoint saved on one backend loads on any other.
//!
//! Layout: the magic line `BEHAVE-CHECKPOINT 2\n`, a u32 (little endian) header length, the
//! JSON header, the sections back to back with the lengths the header records, and last a u32
//! (little endian) CRC-32 of every byte before it. Files are written atomically (a temporary
//! file, then a rename); a truncated, corrupted (checksum) or foreign file is an error, so a byte flipped
//! by a bad disk or a partial copy is never loaded as changed weights. Format 1 (the same
//! without the checksum, what earlier versions wrote) is still read.

use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::ModelConfig;
use super::network::{Discriminator, Generator};
use super::training::TrainConfig;

const MAGIC: &[u8] = b"BEHAVE-CHECKPOINT 2\n";
/// Format 1: no checksum (read only).
const MAGIC_V1: &[u8] = b"BEHAVE-CHECKPOINT 1\n";
const CHECKSUM_LEN: usize = 4;

/// How the robot pose is scaled for the network (stored so that a reader knows how to undo it).
pub const ROBOT_SCALING: &str = "pepper angles clamped to the URDF limits, each limit range mapped linearly onto [-1, 1]";

/// What a model was trained on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    pub dataset: String,
    pub scenarios: Vec<String>,
    pub train_samples: usize,
    pub train_windows: usize,
    /// The held-out side training validated and selected on (`test` in checkpoints written
    /// before the validation side existed, whose fields had that name).
    #[serde(alias = "test_samples")]
    pub validation_samples: usize,
    #[serde(alias = "test_windows")]
    pub validation_windows: usize,
    #[serde(default = "test_side")]
    pub selected_on: String,
    /// The training samples, as [`crate::data::extraction::Features::recording_key`]s (empty in
    /// checkpoints written before this was recorded): evaluation refuses them unless told.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub train_recordings: Vec<String>,
}

fn test_side() -> String {
    "test".to_string()
}

/// The sizes of the binary sections (bytes; 0 = absent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sections {
    pub generator: u64,
    pub discriminator: u64,
    pub generator_optimizer: u64,
    pub discriminator_optimizer: u64,
}

impl Sections {
    fn total(&self) -> u64 {
        self.generator + self.discriminator + self.generator_optimizer + self.discriminator_optimizer
    }
}

/// Everything a checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointHeader {
    pub model: ModelConfig,
    /// Epochs completed.
    pub epoch: usize,
    /// The validation measure the run selects by (see `training`): S1 + S2 + S3 on the test
    /// samples when the run measured them, else the closed-loop MSE of the next 5 poses.
    pub validation: Option<f64>,
    pub train: TrainConfig,
    pub data: DataSummary,
    pub robot_scaling: String,
    pub created_by: String,
    /// What trained it (absent in checkpoints written before this was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<super::training::EngineInfo>,
    /// The checkpoints whose weights this one averages ([`average`]; empty for a trained one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub averaged_from: Vec<AveragedFrom>,
    /// The checkpoint and annotated ranges a fine-tune from annotations started from (absent
    /// for other runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fine_tuned_from: Option<super::training::FineTune>,
    pub sections: Sections,
}

/// A checkpoint that could not be read or does not fit; each message names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {what}; expected a checkpoint file (.ckpt)")]
    NotAFile { path: PathBuf, what: &'static str },
    #[error("{path}: not a behave checkpoint")]
    Foreign { path: PathBuf },
    #[error("{path}: truncated checkpoint ({found} bytes, the header promises {expected})")]
    Truncated { path: PathBuf, expected: u64, found: u64 },
    #[error("{path}: corrupted checkpoint (checksum {found:08x}, the file records {recorded:08x}): a damaged disk or an incomplete copy")]
    Corrupt { path: PathBuf, recorded: u32, found: u32 },
    #[error("{path}: unreadable checkpoint header: {message}")]
    Header { path: PathBuf, message: String },
    #[error("{path}: checkpoint does not match: {}", .differences.join("; "))]
    Mismatch { path: PathBuf, differences: Vec<String> },
    #[error("{path}: cannot read the {section}: {message}")]
    Section { path: PathBuf, section: &'static str, message: String },
    #[error("{path}: cannot write the {section}: {message}")]
    Encode { path: PathBuf, section: &'static str, message: String },
    #[error("no checkpoints to average")]
    NothingToAverage,
}

/// A loaded checkpoint.
pub struct Checkpoint {
    pub header: CheckpointHeader,
    pub generator: Generator,
    pub discriminator: Option<Discriminator>,
    /// Optimizer states, loaded by [`Checkpoint::restore_optimizers`].
    optimizer_bytes: [Option<Vec<u8>>; 2],
}

fn module_bytes<M: Module>(m: &M, path: &Path, section: &'static str) -> Result<Vec<u8>, CheckpointError> {
    let bytes =
        m.clone().into_record().into_bytes().map_err(|e| CheckpointError::Encode { path: path.into(), section, message: e.to_string() })?;
    Ok(bytes.to_vec())
}

fn optimizer_bytes(o: &ModuleOptimizer, path: &Path, section: &'static str) -> Result<Vec<u8>, CheckpointError> {
    let bytes = o.into_bytes().map_err(|e| CheckpointError::Encode { path: path.into(), section, message: e.to_string() })?;
    Ok(bytes.to_vec())
}

/// What to save: the header (its `sections` are filled in here) and the parts.
pub struct Parts<'a> {
    pub generator: &'a Generator,
    pub discriminator: Option<&'a Discriminator>,
    pub optimizers: Option<(&'a ModuleOptimizer, Option<&'a ModuleOptimizer>)>,
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, mut header: CheckpointHeader, parts: Parts<'_>) -> Result<(), CheckpointError> {
    let g = module_bytes(parts.generator, path, "generator")?;
    let d = match parts.discriminator {
        Some(d) => module_bytes(d, path, "discriminator")?,
        None => Vec::new(),
    };
    let (og, od) = match parts.optimizers {
        Some((og, od)) => (
            optimizer_bytes(og, path, "generator optimizer")?,
            match od {
                Some(od) => optimizer_bytes(od, path, "discriminator optimizer")?,
                None => Vec::new(),
            },
        ),
        None => (Vec::new(), Vec::new()),
    };
    header.sections = Sections {
        generator: g.len() as u64,
        discriminator: d.len() as u64,
        generator_optimizer: og.len() as u64,
        discriminator_optimizer: od.len() as u64,
    };
    let json = serde_json::to_vec(&header).map_err(|e| CheckpointError::Header { path: path.into(), message: e.to_string() })?;
    let mut crc = crc32fast::Hasher::new();
    crate::fsutil::write_atomically(path, |w| {
        let len = (json.len() as u32).to_le_bytes();
        for part in [MAGIC, &len[..], &json, &g, &d, &og, &od] {
            crc.update(part);
            w.write_all(part)?;
        }
        w.write_all(&crc.clone().finalize().to_le_bytes())
    })
    .map_err(|source| CheckpointError::Io { path: path.into(), source })
}

/// A checkpoint file's bytes; a folder or a missing file says what was expected.
fn read_file(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    if path.is_dir() {
        return Err(CheckpointError::NotAFile { path: path.into(), what: "is a folder" });
    }
    std::fs::read(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            CheckpointError::NotAFile { path: path.into(), what: "no such file" }
        } else {
            CheckpointError::Io { path: path.into(), source }
        }
    })
}

/// Reads only the header (cheap: for listings and compatibility checks).
pub fn read_header(path: &Path) -> Result<CheckpointHeader, CheckpointError> {
    let bytes = read_file(path)?;
    parse(path, &bytes).map(|(h, _)| h)
}

/// The header and the sections of a checkpoint file's bytes, after checking its size and (format
/// 2) its checksum: nothing of a file that fails either is used.
fn parse<'a>(path: &Path, bytes: &'a [u8]) -> Result<(CheckpointHeader, &'a [u8]), CheckpointError> {
    let (rest, trailer) = if let Some(rest) = bytes.strip_prefix(MAGIC) {
        (rest, CHECKSUM_LEN)
    } else if let Some(rest) = bytes.strip_prefix(MAGIC_V1) {
        (rest, 0)
    } else {
        return Err(CheckpointError::Foreign { path: path.into() });
    };
    let truncated = |expected: u64| CheckpointError::Truncated { path: path.into(), expected, found: bytes.len() as u64 };
    let Some(len) = rest.get(..4) else { return Err(truncated(MAGIC.len() as u64 + 4)) };
    let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
    let Some(json) = rest.get(4..4 + len) else { return Err(truncated((MAGIC.len() + 4 + len + trailer) as u64)) };
    let expected_total = |sections: u64| (MAGIC.len() + 4 + len + trailer) as u64 + sections;
    if trailer > 0 {
        // The checksum first: a damaged header must not be interpreted either.
        let Some(split) = bytes.len().checked_sub(trailer) else { return Err(truncated(expected_total(0))) };
        let (content, stored) = bytes.split_at(split);
        let recorded = u32::from_le_bytes([stored[0], stored[1], stored[2], stored[3]]);
        let found = crc32fast::hash(content);
        if recorded != found {
            // A file cut short reads as truncated when its header still says how long it was.
            if let Ok(h) = serde_json::from_slice::<CheckpointHeader>(json)
                && expected_total(h.sections.total()) != bytes.len() as u64
            {
                return Err(truncated(expected_total(h.sections.total())));
            }
            return Err(CheckpointError::Corrupt { path: path.into(), recorded, found });
        }
    }
    let header: CheckpointHeader =
        serde_json::from_slice(json).map_err(|e| CheckpointError::Header { path: path.into(), message: e.to_string() })?;
    if rest.len() < 4 + len + trailer {
        return Err(truncated(expected_total(header.sections.total())));
    }
    let body = &rest[4 + len..rest.len() - trailer];
    if (body.len() as u64) != header.sections.total() {
        return Err(truncated(expected_total(header.sections.total())));
    }
    Ok((header, body))
}

/// Loads a checkpoint onto `device`. With `expect`, a checkpoint of another variant or of other
/// sizes is refused with what differs.
pub fn load(path: &Path, device: &Device, expect: Option<&ModelConfig>) -> Result<Checkpoint, CheckpointError> {
    let bytes = read_file(path)?;
    let (header, body) = parse(path, &bytes)?;
    let code = ModelConfig::paper(header.model.variant)
        .with_seed_motion(header.model.seed_motion)
        .with_user_window(header.model.windows.m)
        .with_noise(header.model.noise_dim)
        .with_discriminator_velocities(header.model.discriminator_velocities);
    let mut differences = header.model.differences(&code);
    differences.extend(header.model.validate().err().map(|e| e.to_string()));
    if let Some(want) = expect {
        differences =
            want.differences(&header.model).into_iter().map(|d| format!("requested {d} (checkpoint)")).chain(differences).collect();
    }
    if !differences.is_empty() {
        return Err(CheckpointError::Mismatch { path: path.into(), differences });
    }
    let s = header.sections;
    let (g, rest) = body.split_at(s.generator as usize);
    let (d, rest) = rest.split_at(s.discriminator as usize);
    let (og, od) = rest.split_at(s.generator_optimizer as usize);
    let record = |section: &'static str, b: &[u8]| {
        ModuleRecord::from_bytes(Bytes::from_bytes_vec(b.to_vec())).map_err(|e| CheckpointError::Section {
            path: path.into(),
            section,
            message: e.to_string(),
        })
    };
    let generator = Generator::new(&header.model, device)
        .try_load_record(record("generator", g)?)
        .map_err(|e| CheckpointError::Section { path: path.into(), section: "generator", message: e.to_string() })?;
    let discriminator = if d.is_empty() {
        None
    } else {
        Some(
            Discriminator::new(&header.model, device)
                .try_load_record(record("discriminator", d)?)
                .map_err(|e| CheckpointError::Section { path: path.into(), section: "discriminator", message: e.to_string() })?,
        )
    };
    let keep = |b: &[u8]| (!b.is_empty()).then(|| b.to_vec());
    Ok(Checkpoint { header, generator, discriminator, optimizer_bytes: [keep(og), keep(od)] })
}

/// One of the checkpoints an averaged checkpoint was made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AveragedFrom {
    /// The file's name as given.
    pub file: String,
    pub epoch: usize,
    pub validation: Option<f64>,
}

/// Every float parameter of a module, in the order [`Module::visit`] meets them.
fn parameters<M: Module>(module: &M) -> Vec<TensorData> {
    struct Collect(Vec<TensorData>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.push(param.val().into_data());
        }
    }
    let mut c = Collect(Vec::new());
    module.visit(&mut c);
    c.0
}

/// `module` with its float parameters replaced, in visiting order, by the mean of each
/// parameter over `others` and itself (all of one structure: the caller checked their
/// configurations).
fn mean_of<M: Module>(module: M, others: &[Vec<TensorData>], device: &Device) -> M {
    struct Mean<'a> {
        index: usize,
        others: &'a [Vec<TensorData>],
        device: &'a Device,
    }
    impl ModuleMapper for Mean<'_> {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (index, others, device) = (self.index, self.others, self.device.clone());
            self.index += 1;
            param.map(|t| {
                let shape = t.shape();
                // Sums in f64: the mean of many near-equal f32 values keeps their digits.
                let mut sum: Vec<f64> = t.into_data().iter::<f32>().map(f64::from).collect();
                for other in others {
                    for (s, v) in sum.iter_mut().zip(other[index].iter::<f32>()) {
                        *s += f64::from(v);
                    }
                }
                let n = (others.len() + 1) as f64;
                let mean: Vec<f32> = sum.into_iter().map(|s| (s / n) as f32).collect();
                Tensor::<D>::from_data(TensorData::new(mean, shape), &device)
            })
        }
    }
    module.map(&mut Mean { index: 0, others, device })
}

/// The uniform average of several checkpoints' weights: each parameter of the generator (and of
/// the discriminator, where every file has one) is the mean of that parameter over the files.
/// Meant for the epochs of one run (`--keep-epochs`) near the selected one, whose weights lie
/// close together (stochastic weight averaging): the average sits between the epoch-to-epoch
/// swings of the closed-loop behaviour. Files of different variants or sizes are refused with
/// what differs. The result carries the first file's header, the latest epoch, no validation
/// score (the average was never validated as such), no optimizer state (it does not resume),
/// every file's training recordings (evaluation refuses what any of them saw) and the list of
/// files in `averaged_from`.
pub fn average(paths: &[PathBuf], device: &Device) -> Result<Checkpoint, CheckpointError> {
    let Some((first_path, rest)) = paths.split_first() else { return Err(CheckpointError::NothingToAverage) };
    let first = load(first_path, device, None)?;
    let mut header = first.header.clone();
    let mut from = vec![AveragedFrom { file: first_path.display().to_string(), epoch: header.epoch, validation: header.validation }];
    let (mut generators, mut discriminators) = (Vec::new(), Vec::new());
    for path in rest {
        let ck = load(path, device, Some(&first.header.model))?;
        from.push(AveragedFrom { file: path.display().to_string(), epoch: ck.header.epoch, validation: ck.header.validation });
        header.epoch = header.epoch.max(ck.header.epoch);
        for key in &ck.header.data.train_recordings {
            if !header.data.train_recordings.contains(key) {
                header.data.train_recordings.push(key.clone());
            }
        }
        generators.push(parameters(&ck.generator));
        discriminators.push(ck.discriminator.as_ref().map(parameters));
    }
    let generator = mean_of(first.generator, &generators, device);
    let discriminator = match (first.discriminator, discriminators.into_iter().collect::<Option<Vec<_>>>()) {
        (Some(d), Some(others)) => Some(mean_of(d, &others, device)),
        _ => None,
    };
    header.validation = None;
    header.averaged_from = from;
    Ok(Checkpoint { header, generator, discriminator, optimizer_bytes: [None, None] })
}

/// Writes `checkpoint` (its models, no optimizer state) atomically.
pub fn save_models(path: &Path, checkpoint: &Checkpoint) -> Result<(), CheckpointError> {
    let parts = Parts { generator: &checkpoint.generator, discriminator: checkpoint.discriminator.as_ref(), optimizers: None };
    save(path, checkpoint.header.clone(), parts)
}

impl Checkpoint {
    /// Whether the file carries optimizer state (a training checkpoint, not a bundled model).
    pub fn can_resume(&self) -> bool {
        self.optimizer_bytes[0].is_some()
    }

    /// Restores the optimizers' state into freshly configured optimizers.
    pub fn restore_optimizers(
        &self,
        path: &Path,
        generator: ModuleOptimizer,
        discriminator: Option<ModuleOptimizer>,
    ) -> Result<(ModuleOptimizer, Option<ModuleOptimizer>), CheckpointError> {
        let restore = |o: ModuleOptimizer, b: &Option<Vec<u8>>, section: &'static str| match b {
            Some(b) => o.from_bytes(Bytes::from_bytes_vec(b.clone())).map_err(|e| CheckpointError::Section {
                path: path.into(),
                section,
                message: e.to_string(),
            }),
            None => Ok(o),
        };
        let g = restore(generator, &self.optimizer_bytes[0], "generator optimizer")?;
        let d = match discriminator {
            Some(d) => Some(restore(d, &self.optimizer_bytes[1], "discriminator optimizer")?),
            None => None,
        };
        Ok((g, d))
    }
}

/// The checkpoint shipped with the project and its training log, inside the binary: an
/// installed (`cargo install`) or copied binary finds them without the source tree.
const BUNDLED: &[u8] = include_bytes!("../../assets/checkpoints/full.ckpt");
const BUNDLED_LOG: &str = include_str!("../../docs/training/bundled-train.jsonl");

/// The checkpoint shipped with the project (full variant, trained on the embedded synthetic set;
/// see docs/model.md): the copy in the binary, written (atomically) to
/// `$XDG_CACHE_HOME/behave/bundled-<crc>/full.ckpt` (else `~/.cache/…`) with its log beside it
/// as `train.jsonl`, where every other checkpoint keeps its log. The folder is named by the
/// contents' checksum, so a rebuilt binary with another bundled checkpoint never meets a stale
/// copy.
///
/// The copy is compared byte for byte with the binary's on every start and rewritten when it
/// differs (a damaged disk, an interrupted copy, an edit), so a bad copy never outlives one
/// run. Its folder must be a real folder (not a link) owned by this user and writable by no
/// one else; otherwise the next base is tried, and last a fresh private folder made here in the
/// temporary folder (made by this process, so no other user can have prepared it).
pub fn bundled_path() -> PathBuf {
    static PATH: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let name = format!("bundled-{:08x}", crc32fast::hash(BUNDLED));
        let home_cache = std::env::var_os("HOME").filter(|h| !h.is_empty()).map(|h| PathBuf::from(h).join(".cache"));
        let bases = std::env::var_os("XDG_CACHE_HOME").filter(|c| !c.is_empty()).map(PathBuf::from).into_iter().chain(home_cache);
        for base in bases {
            let dir = base.join("behave").join(&name);
            if private::make_dir_all(&dir).and_then(|()| materialise(&dir)).is_ok() {
                return dir.join("full.ckpt");
            }
        }
        match private::fresh_temp_dir(&name).and_then(|dir| materialise(&dir).map(|()| dir)) {
            Ok(dir) => dir.join("full.ckpt"),
            // Nowhere writable: loading then says which file is missing.
            Err(_) => PathBuf::from("full.ckpt"),
        }
    })
    .clone()
}

/// Writes the bundled checkpoint and its log into `dir` (already checked private) unless an
/// identical copy is there.
fn materialise(dir: &Path) -> std::io::Result<()> {
    for (file, bytes) in [("train.jsonl", BUNDLED_LOG.as_bytes()), ("full.ckpt", BUNDLED)] {
        let path = dir.join(file);
        if !private::holds(&path, bytes) {
            crate::fsutil::write_atomically(&path, |w| w.write_all(bytes))?;
        }
    }
    Ok(())
}

/// Folders only this user can have written to.
mod private {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    use std::path::{Path, PathBuf};

    fn refused(dir: &Path, why: &str) -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::PermissionDenied, format!("{}: {why}", dir.display()))
    }

    /// Whether `dir` is a folder (not a link to one) owned by this user that nobody else may
    /// write to.
    pub fn check(dir: &Path) -> std::io::Result<()> {
        let m = std::fs::symlink_metadata(dir)?;
        // SAFETY: geteuid has no preconditions and cannot fail.
        let me = unsafe { libc::geteuid() };
        if !m.file_type().is_dir() {
            Err(refused(dir, "not a folder"))
        } else if m.uid() != me {
            Err(refused(dir, "owned by another user"))
        } else if m.mode() & 0o022 != 0 {
            Err(refused(dir, "writable by other users"))
        } else {
            Ok(())
        }
    }

    /// Creates `dir` and its missing parents readable by this user only, then checks it.
    pub fn make_dir_all(dir: &Path) -> std::io::Result<()> {
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir)?;
        check(dir)
    }

    /// A new folder under the temporary folder, created by this call (it fails if the name
    /// exists, so a folder someone else made first is never used).
    pub fn fresh_temp_dir(name: &str) -> std::io::Result<PathBuf> {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
        let dir = std::env::temp_dir().join(format!("behave-{name}-{}-{nanos}", std::process::id()));
        std::fs::DirBuilder::new().mode(0o700).create(&dir)?;
        check(&dir)?;
        Ok(dir)
    }

    /// Whether `path` is a plain file (not a link) holding exactly `bytes`.
    pub fn holds(path: &Path, bytes: &[u8]) -> bool {
        let plain = std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_file() && m.len() == bytes.len() as u64);
        plain && std::fs::read(path).is_ok_and(|b| b == bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::training::{TrainConfig, Trainer};
    use crate::model::{ModelConfig, Variant};

    /// A training checkpoint of freshly initialised models (different weights for each seed).
    fn saved(dir: &Path, name: &str, variant: Variant, seed: u64, epoch: usize, recordings: &[&str]) -> PathBuf {
        let mut trainer = Trainer::new(ModelConfig::paper(variant), TrainConfig { seed, ..TrainConfig::quick() }, Device::flex());
        trainer.epoch = epoch;
        let data = DataSummary { train_recordings: recordings.iter().map(|r| r.to_string()).collect(), ..DataSummary::default() };
        let path = dir.join(name);
        trainer.save(&path, &data, Some(0.1 * seed as f64)).unwrap();
        path
    }

    fn values(parameters: &[TensorData]) -> Vec<Vec<f32>> {
        parameters.iter().map(|p| p.iter::<f32>().collect()).collect()
    }

    #[test]
    fn every_parameter_of_an_average_is_the_mean_of_the_files_and_survives_a_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let device = Device::flex();
        let paths: Vec<PathBuf> = [(1, 4, ["a:1"].as_slice()), (2, 6, &["a:1", "b:2"]), (3, 5, &["c:3"])]
            .into_iter()
            .map(|(seed, epoch, recordings)| saved(dir.path(), &format!("{seed}.ckpt"), Variant::Full, seed, epoch, recordings))
            .collect();
        let inputs: Vec<Checkpoint> = paths.iter().map(|p| load(p, &device, None).unwrap()).collect();
        let averaged = average(&paths, &device).unwrap();
        let generators: Vec<_> = inputs.iter().map(|c| values(&parameters(&c.generator))).collect();
        let discriminators: Vec<_> = inputs.iter().map(|c| values(&parameters(c.discriminator.as_ref().unwrap()))).collect();
        for (part, inputs, mean) in [
            ("generator", generators, values(&parameters(&averaged.generator))),
            ("discriminator", discriminators, values(&parameters(averaged.discriminator.as_ref().unwrap()))),
        ] {
            assert_eq!(mean.len(), inputs[0].len(), "{part}: every parameter");
            assert_ne!(inputs[0], inputs[1], "{part}: the files differ");
            for (k, m) in mean.iter().enumerate() {
                for (i, v) in m.iter().enumerate() {
                    let expected = inputs.iter().map(|p| f64::from(p[k][i])).sum::<f64>() / 3.0;
                    assert!((f64::from(*v) - expected).abs() < 1e-6, "{part} parameter {k}[{i}]: {v} vs {expected}");
                }
            }
        }
        let h = &averaged.header;
        assert_eq!((h.epoch, h.validation), (6, None), "the latest epoch; never validated as such");
        assert_eq!(h.averaged_from.iter().map(|f| f.epoch).collect::<Vec<_>>(), [4, 6, 5]);
        assert_eq!(h.averaged_from[1], AveragedFrom { file: paths[1].display().to_string(), epoch: 6, validation: Some(0.2) });
        assert_eq!(h.data.train_recordings, ["a:1", "b:2", "c:3"], "whatever any of them was trained on, once");
        assert!(!averaged.can_resume(), "no optimizer state");
        // Written and read back: the same weights, the same header.
        let out = dir.path().join("averaged.ckpt");
        save_models(&out, &averaged).unwrap();
        let back = load(&out, &device, None).unwrap();
        assert_eq!(values(&parameters(&back.generator)), values(&parameters(&averaged.generator)));
        assert_eq!(back.header.averaged_from, averaged.header.averaged_from);
        assert!(!back.can_resume());
        // One file averaged with itself is itself.
        let same = average(&[paths[0].clone(), paths[0].clone()], &device).unwrap();
        assert_eq!(values(&parameters(&same.generator)), values(&parameters(&inputs[0].generator)));
    }

    #[test]
    fn checkpoints_of_another_variant_are_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let full = saved(dir.path(), "full.ckpt", Variant::Full, 1, 1, &[]);
        let other = saved(dir.path(), "nogan.ckpt", Variant::NoGan, 1, 1, &[]);
        let e = average(&[full, other.clone()], &Device::flex()).err().expect("refused").to_string();
        assert!(e.starts_with(&other.display().to_string()) && e.contains("variant") && e.lines().count() == 1, "{e}");
        let missing = dir.path().join("missing.ckpt");
        let e = average(std::slice::from_ref(&missing), &Device::flex()).err().expect("refused").to_string();
        assert!(e.starts_with(&missing.display().to_string()), "{e}");
        assert_eq!(average(&[], &Device::flex()).err().expect("refused").to_string(), "no checkpoints to average");
    }

    /// A run whose D reads velocities, or that fine-tuned from annotations, writes checkpoints
    /// that load again (as a training state and as a generator) with what they record.
    #[test]
    fn a_velocity_reading_d_and_a_fine_tunes_ranges_survive_a_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let model = ModelConfig::paper(Variant::Full).with_noise(4).with_discriminator_velocities(true);
        let mut trainer = Trainer::new(model, TrainConfig::quick(), Device::flex());
        let ranges = vec![crate::model::training::AnnotatedRange {
            id: 7,
            sample: "P001A001S001".into(),
            start_frame: 3,
            end_frame: 9,
            tag: "stare-for-bow".into(),
        }];
        trainer.fine_tune = Some(crate::model::training::FineTune {
            checkpoint: "a.ckpt".into(),
            checkpoint_epoch: 6,
            store: "notes.json".into(),
            tag: None,
            ranges,
        });
        let (full, generator) = (dir.path().join("last.ckpt"), dir.path().join("best.ckpt"));
        trainer.save(&full, &DataSummary::default(), None).unwrap();
        trainer.save_generator(&generator, &DataSummary::default(), None).unwrap();
        for path in [&full, &generator] {
            let ck = load(path, &Device::flex(), None).unwrap_or_else(|e| panic!("{e}"));
            assert!(ck.header.model.discriminator_velocities);
            assert_eq!(ck.header.fine_tuned_from, trainer.fine_tune);
        }
        let resumed = Trainer::resume(&full, TrainConfig::quick(), Device::flex(), &model).unwrap();
        assert_eq!(resumed.fine_tune, trainer.fine_tune, "a resumed fine-tune keeps its ranges");
        let d = resumed.discriminator.as_ref().expect("a D");
        assert_eq!(d.lstm.input.weight.dims()[0], 2 * model.robot_dim, "D's input is poses and velocities");
    }
}
