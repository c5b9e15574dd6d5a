//! Datasets: a folder of AIR-Act2Act `.joint` files, or the embedded synthetic set, as a list of
//! samples with their poses extracted (raw frames are reloaded on demand, so a paper-sized
//! dataset fits in memory).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::extraction::{ExtractError, Features};
use super::format::{FormatError, JointFile};
use super::synthetic::{self, NamedSet, SynthConfig, UnsupportedScenario};
use super::windows::{SplitSide, TEST_SHARE, VALIDATION_SHARE, split_by_identity};
use super::{Camera, Sample, SampleId};

/// Anything that stops a dataset from loading; each message names the file (and the place).
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(transparent)]
    Extract(#[from] ExtractError),
    #[error(transparent)]
    Synthetic(#[from] UnsupportedScenario),
    #[error("{path}: cannot read folder: {source}")]
    Folder { path: PathBuf, source: std::io::Error },
    #[error("{path}: no samples found (expected C001/C002 files named CcccPpppAaaaSsss.joint)")]
    Empty { path: PathBuf },
}

/// The files of one sample on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleFiles {
    pub id: SampleId,
    pub c001: PathBuf,
    pub c002: PathBuf,
    pub c003: Option<PathBuf>,
}

impl SampleFiles {
    /// Reads the views (C003 only when asked: the poses do not need it).
    pub fn load(&self, with_c003: bool) -> Result<Sample, DataError> {
        let c001 = JointFile::read(&self.c001)?;
        let c002 = JointFile::read(&self.c002)?;
        let c003 = match (&self.c003, with_c003) {
            (Some(p), true) => Some(JointFile::read(p)?),
            _ => None,
        };
        let name = |p: Option<&PathBuf>| p.map(|p| p.display().to_string()).unwrap_or_default();
        Ok(Sample { id: self.id, c001, c002, c003, sources: [name(Some(&self.c001)), name(Some(&self.c002)), name(self.c003.as_ref())] })
    }
}

/// What a folder holds: complete samples, and the incomplete ones.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Discovery {
    pub samples: Vec<SampleFiles>,
    pub skipped: Vec<Skipped>,
}

/// A sample left out while loading, and why (shown as a warning line; the window lists them).
#[derive(Clone, Debug, thiserror::Error)]
pub enum Skipped {
    #[error("skipping sample {id}: {missing} is missing in {}", dir.display())]
    Incomplete { id: SampleId, missing: String, dir: PathBuf },
    #[error("skipping sample {id}: {why}")]
    Unreadable { id: SampleId, why: std::sync::Arc<DataError> },
}

impl Skipped {
    pub fn id(&self) -> SampleId {
        match self {
            Skipped::Incomplete { id, .. } | Skipped::Unreadable { id, .. } => *id,
        }
    }
}

impl PartialEq for Skipped {
    /// The same sample skipped for the same reason (errors compare by their message).
    fn eq(&self, other: &Skipped) -> bool {
        self.id() == other.id() && self.to_string() == other.to_string()
    }
}

/// Finds the samples under `dir` (recursively) by their `CcccPpppAaaaSsss.joint` names. A sample
/// without C001 or C002 is skipped with a warning naming it; C003 is optional.
pub fn discover(dir: &Path) -> Result<Discovery, DataError> {
    let mut found: BTreeMap<SampleId, [Option<PathBuf>; 3]> = BTreeMap::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        let entries = std::fs::read_dir(&d).map_err(|source| DataError::Folder { path: d.clone(), source })?;
        for entry in entries {
            let entry = entry.map_err(|source| DataError::Folder { path: d.clone(), source })?;
            let path = entry.path();
            if path.is_dir() {
                pending.push(path);
                continue;
            }
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else { continue };
            if let Some((cam, id)) = Camera::parse_file_name(name) {
                found.entry(id).or_default()[cam as usize - 1] = Some(path);
            }
        }
    }
    let mut out = Discovery::default();
    for (id, [c001, c002, c003]) in found {
        match (c001, c002) {
            (Some(c001), Some(c002)) => out.samples.push(SampleFiles { id, c001, c002, c003 }),
            (c001, _) => {
                let missing = if c001.is_none() { Camera::C001.file_name(id) } else { Camera::C002.file_name(id) };
                out.skipped.push(Skipped::Incomplete { id, missing: missing.to_string(), dir: dir.to_path_buf() });
            }
        }
    }
    Ok(out)
}

/// What loading does with a sample it cannot read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Strictness {
    /// Skip it with a warning naming it and why (the default).
    #[default]
    Skip,
    /// Refuse the whole folder with its error (`--strict`).
    Strict,
}

/// Where a dataset came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    Folder(PathBuf),
    Synthetic(SynthConfig),
}

/// One sample of a dataset: its identity, extracted poses, and where to get the raw frames.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetSample {
    pub id: SampleId,
    pub features: Features,
    pub files: Option<SampleFiles>,
}

/// A loaded dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub origin: Origin,
    pub samples: Vec<DatasetSample>,
    /// Samples skipped while loading.
    pub skipped: Vec<Skipped>,
}

impl Dataset {
    /// The embedded default: the synthetic set of [`SynthConfig::embedded`].
    pub fn embedded() -> Result<Dataset, DataError> {
        Dataset::synthetic(&SynthConfig::embedded())
    }

    /// A synthetic dataset generated in memory (in parallel; the result does not depend on it).
    pub fn synthetic(config: &SynthConfig) -> Result<Dataset, DataError> {
        let ids = config.ids();
        let samples = parallel_map(&ids, |&id| {
            let sample = synthetic::generate(config.seed, id)?;
            Ok(DatasetSample { id, features: Features::extract(&sample)?, files: None })
        })
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
        Ok(Dataset { origin: Origin::Synthetic(config.clone()), samples, skipped: Vec::new() })
    }

    /// Loads every complete sample under `dir`. Incomplete samples are skipped with a warning;
    /// so is a sample that cannot be read (a truncated or foreign file: the real dataset has
    /// thousands of files, and one bad copy must not make it unusable), naming the sample and
    /// the error — unless `strict`, where it stops the load with that error. A folder where no
    /// sample can be read is an error either way.
    pub fn load_dir_with(dir: &Path, strict: Strictness) -> Result<Dataset, DataError> {
        let found = discover(dir)?;
        if found.samples.is_empty() {
            return Err(DataError::Empty { path: dir.to_path_buf() });
        }
        let loaded = parallel_map(&found.samples, |files| {
            let sample = files.load(false)?;
            Ok(DatasetSample { id: files.id, features: Features::extract(&sample)?, files: Some(files.clone()) })
        });
        let mut skipped = found.skipped;
        let mut samples = Vec::with_capacity(loaded.len());
        for (files, r) in found.samples.iter().zip(loaded) {
            match r {
                Ok(s) => samples.push(s),
                Err(e) if strict == Strictness::Strict => return Err(e),
                Err(e) => skipped.push(Skipped::Unreadable { id: files.id, why: std::sync::Arc::new(e) }),
            }
        }
        if samples.is_empty() {
            // Nothing could be read: the first sample's error is the folder's.
            let first = skipped.into_iter().find_map(|s| match s {
                Skipped::Unreadable { why, .. } => std::sync::Arc::into_inner(why),
                Skipped::Incomplete { .. } => None,
            });
            return Err(first.unwrap_or(DataError::Empty { path: dir.to_path_buf() }));
        }
        Ok(Dataset { origin: Origin::Folder(dir.to_path_buf()), samples, skipped })
    }

    /// [`Dataset::load_dir_with`], skipping unreadable samples.
    pub fn load_dir(dir: &Path) -> Result<Dataset, DataError> {
        Dataset::load_dir_with(dir, Strictness::Skip)
    }

    /// A folder, or a set the binary rebuilds when `dir` names one (`embedded`,
    /// `embedded:paper`, `embedded:benchmark`: [`NamedSet`]), or the embedded set when `dir`
    /// is `None`; unreadable samples skipped. (A folder called `embedded` is `./embedded`.)
    pub fn open(dir: Option<&Path>) -> Result<Dataset, DataError> {
        Dataset::open_with(dir, Strictness::Skip)
    }

    pub fn open_with(dir: Option<&Path>, strict: Strictness) -> Result<Dataset, DataError> {
        match dir {
            Some(d) => match named(d) {
                Some(set) => Dataset::synthetic(&set.config()),
                None => Dataset::load_dir_with(d, strict),
            },
            None => Dataset::embedded(),
        }
    }

    /// The named set this dataset is, if it is one.
    pub fn named_set(&self) -> Option<NamedSet> {
        match &self.origin {
            Origin::Synthetic(c) => NamedSet::of(c),
            Origin::Folder(_) => None,
        }
    }

    pub fn describe(&self) -> String {
        match &self.origin {
            Origin::Folder(p) => p.display().to_string(),
            Origin::Synthetic(c) => c.describe(),
        }
    }

    /// The raw frames of sample `index` (read again from disk, or generated again).
    pub fn raw_sample(&self, index: usize) -> Option<Result<Sample, DataError>> {
        let s = self.samples.get(index)?;
        Some(match (&s.files, &self.origin) {
            (Some(files), _) => files.load(true),
            (None, Origin::Synthetic(c)) => synthetic::generate(c.seed, s.id).map_err(DataError::from),
            (None, Origin::Folder(p)) => Err(DataError::Empty { path: p.clone() }),
        })
    }

    pub fn find(&self, id: SampleId) -> Option<usize> {
        self.samples.iter().position(|s| s.id == id)
    }

    /// The split by performer × scenario ([`split_by_identity`]: 10 % test, 10 % validation,
    /// in cohorts of 20 performers), one side per sample. The benchmark is test throughout: it
    /// is held out from everything and evaluated whole.
    pub fn splits(&self) -> Vec<SplitSide> {
        if self.named_set() == Some(NamedSet::Benchmark) {
            return vec![SplitSide::Test; self.samples.len()];
        }
        let ids: Vec<SampleId> = self.samples.iter().map(|s| s.id).collect();
        split_by_identity(&ids, TEST_SHARE, VALIDATION_SHARE)
    }
}

/// The named set a data path stands for (only its exact name: see [`Dataset::open`]).
pub fn named(path: &Path) -> Option<NamedSet> {
    path.to_str().and_then(NamedSet::parse)
}

/// `f` over `items` on every core, each item's result in order.
fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> Result<R, DataError> + Sync) -> Vec<Result<R, DataError>> {
    let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(items.len().max(1));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<R, DataError>>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    if let Ok(mut all) = results.lock() {
                        all[i] = Some(r);
                    }
                }
            });
        }
    });
    let all = results.into_inner().unwrap_or_else(|poisoned| poisoned.into_inner());
    all.into_iter().map(|r| r.unwrap_or_else(|| Err(DataError::Empty { path: PathBuf::from("(worker stopped)") }))).collect()
}

/// Counts of one scenario × split.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    pub samples: usize,
    pub frames_30hz: usize,
    pub frames_10hz: usize,
    pub windows: usize,
}

impl Counts {
    fn add(&mut self, f: &Features) {
        self.samples += 1;
        self.frames_30hz += f.frames_30hz;
        self.frames_10hz += f.len();
        self.windows += super::windows::window_count(f.len());
    }
}

/// Per-scenario, per-split counts of a dataset (`behave data stats`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DatasetStats {
    pub dataset: String,
    pub scenarios: BTreeMap<String, ScenarioStats>,
    pub total: SplitCounts,
    /// Sample names, sorted.
    pub samples: Vec<String>,
    /// The same names by side of the split.
    pub split: BTreeMap<&'static str, Vec<String>>,
    pub warnings: Vec<String>,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SplitCounts {
    pub train: Counts,
    pub validation: Counts,
    pub test: Counts,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScenarioStats {
    pub label: String,
    pub train: Counts,
    pub validation: Counts,
    pub test: Counts,
}

impl Dataset {
    pub fn stats(&self) -> DatasetStats {
        let sides = self.splits();
        let mut scenarios: BTreeMap<String, ScenarioStats> = BTreeMap::new();
        let mut total = SplitCounts::default();
        let mut split: BTreeMap<&'static str, Vec<String>> =
            BTreeMap::from([("train", Vec::new()), ("validation", Vec::new()), ("test", Vec::new())]);
        for (s, side) in self.samples.iter().zip(&sides) {
            let entry = scenarios.entry(s.id.scenario.to_string()).or_insert_with(|| ScenarioStats {
                label: s.id.scenario.label(),
                train: Counts::default(),
                validation: Counts::default(),
                test: Counts::default(),
            });
            let (e, t) = match side {
                SplitSide::Train => (&mut entry.train, &mut total.train),
                SplitSide::Validation => (&mut entry.validation, &mut total.validation),
                SplitSide::Test => (&mut entry.test, &mut total.test),
            };
            e.add(&s.features);
            t.add(&s.features);
            split.entry(side.name()).or_default().push(s.id.to_string());
        }
        let mut samples: Vec<String> = self.samples.iter().map(|s| s.id.to_string()).collect();
        samples.sort();
        for names in split.values_mut() {
            names.sort();
        }
        DatasetStats {
            dataset: self.describe(),
            scenarios,
            total,
            samples,
            split,
            warnings: self.skipped.iter().map(|w| format!("warning: {w}")).collect(),
        }
    }
}
