//! The sweep file (TOML): a grid over variants, scenario sets, presets, seeds and named setting
//! overrides, the settings every run shares, and the evaluation after each training. Every
//! name in it is checked here, with one-line errors that name the file and the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::eval::SplitChoice;
use crate::generate::baselines::Baseline;
use crate::model::training::{Preset, TrainConfig};
use crate::model::{Backend, Variant};

/// A sweep file that cannot be used; the message names the file and the key.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {message}")]
pub struct SweepFileError {
    pub file: String,
    pub message: String,
}

/// One value of the scenario axis.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ScenarioSet {
    /// One model on every scenario of the data (the paper's multi-behaviour model).
    All,
    /// One model per scenario of the data (the paper's single-behaviour models).
    Each,
    /// One model on these scenarios (`"A005"`, or `"A001+A010"`).
    Only(Vec<crate::data::scenario::ScenarioId>),
}

/// Which checkpoint of a run is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CheckpointChoice {
    /// `best.ckpt`: the paper's selection (lowest S1 + S2 + S3 on the test samples).
    Best,
    /// `last.ckpt`: the last epoch.
    Last,
}

/// The evaluation after each training.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalPlan {
    pub split: SplitChoice,
    pub baselines: Vec<Baseline>,
    pub checkpoint: CheckpointChoice,
}

/// A parsed and checked sweep file.
#[derive(Clone, Debug)]
pub struct SweepFile {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    /// The dataset folder (relative paths are taken from the sweep file's folder) or a named set
    /// (`embedded:paper`); the embedded
    /// synthetic set when absent.
    pub data: Option<PathBuf>,
    pub backend: Backend,
    pub variants: Vec<Variant>,
    pub scenarios: Vec<ScenarioSet>,
    pub presets: Vec<Preset>,
    pub seeds: Vec<u64>,
    /// Named override tables, one grid value each (empty: no such axis).
    pub settings: BTreeMap<String, toml::Table>,
    /// Settings every run shares (`[set]`).
    pub set: toml::Table,
    pub eval: EvalPlan,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    name: Option<String>,
    #[serde(default)]
    description: String,
    data: Option<PathBuf>,
    backend: Option<String>,
    grid: RawGrid,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    eval: RawEval,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGrid {
    variants: Vec<String>,
    #[serde(default)]
    scenarios: Option<Vec<String>>,
    #[serde(default)]
    presets: Option<Vec<String>>,
    #[serde(default)]
    seeds: Option<Vec<u64>>,
    #[serde(default)]
    settings: BTreeMap<String, toml::Table>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawEval {
    split: Option<String>,
    baselines: Option<Vec<String>>,
    checkpoint: Option<String>,
}

/// A name that may go into a run folder's name and a Slurm job name as it is.
pub fn is_plain_name(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')) && !s.starts_with('.')
}

/// A training setting, an override or a named value that is not what it should be (the message
/// names the key).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SettingError(pub String);

fn one_of<T: Copy>(key: &str, value: &str, known: &[(&str, T)]) -> Result<T, SettingError> {
    known.iter().find(|(n, _)| *n == value).map(|(_, v)| *v).ok_or_else(|| {
        SettingError(format!("{key}: unknown value `{value}` (known: {})", known.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")))
    })
}

/// The 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Checks that every key of `table` is a training setting and that its value fits.
pub fn check_settings(key: &str, table: &toml::Table) -> Result<(), SettingError> {
    let base = toml::Table::try_from(TrainConfig::default()).map_err(|e| SettingError(e.to_string()))?;
    for (k, v) in table {
        if !base.contains_key(k) {
            let known: Vec<&str> = base.keys().map(String::as_str).collect();
            return Err(SettingError(format!("{key}.{k}: unknown training setting (known: {})", known.join(", "))));
        }
        let mut one = base.clone();
        one.insert(k.clone(), v.clone());
        let c = toml::Value::Table(one).try_into::<TrainConfig>().map_err(|e| SettingError(format!("{key}.{k}: {}", e.message())))?;
        c.validate().map_err(|e| SettingError(format!("{key}.{k}: {e}")))?;
    }
    Ok(())
}

/// `base` with the settings of `table` replaced (already checked by [`check_settings`]).
pub fn apply_settings(base: &TrainConfig, table: &toml::Table) -> Result<TrainConfig, SettingError> {
    let mut t = toml::Table::try_from(base).map_err(|e| SettingError(e.to_string()))?;
    for (k, v) in table {
        t.insert(k.clone(), v.clone());
    }
    toml::Value::Table(t).try_into::<TrainConfig>().map_err(|e| SettingError(e.message().to_string()))
}

/// Parses `KEY=VALUE` overrides (TOML values) into a table, as `behave train --set` takes them.
pub fn parse_sets(sets: &[String]) -> Result<toml::Table, SettingError> {
    let mut table = toml::Table::new();
    for s in sets {
        let Some((key, value)) = s.split_once('=') else { return Err(SettingError(format!("--set {s}: expected KEY=VALUE"))) };
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim()))
            .map_err(|_| SettingError(format!("--set {s}: `{}` is not a TOML value", value.trim())))?;
        let v = parsed.get("v").cloned().ok_or_else(|| SettingError(format!("--set {s}: missing value")))?;
        table.insert(key.trim().to_string(), v);
    }
    check_settings("--set", &table)?;
    Ok(table)
}

impl SweepFile {
    pub fn read(path: &Path) -> Result<SweepFile, SweepFileError> {
        let file = path.display().to_string();
        let err = |message: String| SweepFileError { file: file.clone(), message };
        let bad = |e: SettingError| err(e.0);
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let raw: Raw = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| format!("line {}: ", line_of(&text, s.start))).unwrap_or_default();
            err(format!("{line}{}", e.message().replace('\n', " ")))
        })?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let name = raw.name.unwrap_or(stem);
        if !is_plain_name(&name) {
            return Err(err(format!("name: `{name}` must be letters, digits, `-`, `_` or `.` (it names the runs and the Slurm job)")));
        }
        let backend = match raw.backend.as_deref() {
            None => Backend::Cpu,
            Some(b) => one_of("backend", b, &[("cpu", Backend::Cpu), ("wgpu", Backend::Wgpu)]).map_err(bad)?,
        };
        let variants_known: Vec<(&str, Variant)> = Variant::ALL.iter().map(|v| (v.name(), *v)).collect();
        let mut variants = Vec::new();
        for v in &raw.grid.variants {
            variants.push(one_of("grid.variants", v, &variants_known).map_err(bad)?);
        }
        if variants.is_empty() {
            return Err(err("grid.variants: give at least one variant".into()));
        }
        let mut scenarios = Vec::new();
        for s in raw.grid.scenarios.unwrap_or_else(|| vec!["all".into()]) {
            scenarios.push(match s.as_str() {
                "all" => ScenarioSet::All,
                "each" => ScenarioSet::Each,
                codes => {
                    let mut ids = Vec::new();
                    for c in codes.split('+') {
                        let id: crate::data::scenario::ScenarioId = c
                            .trim()
                            .parse()
                            .map_err(|e: crate::data::scenario::NotAScenarioId| err(format!("grid.scenarios: {e}, `all` or `each`")))?;
                        ids.push(id);
                    }
                    ids.sort();
                    ids.dedup();
                    ScenarioSet::Only(ids)
                }
            });
        }
        let presets_known = [("paper", Preset::Paper), ("quick", Preset::Quick), ("tiny", Preset::Tiny)];
        let mut presets = Vec::new();
        for p in raw.grid.presets.unwrap_or_else(|| vec!["quick".into()]) {
            presets.push(one_of("grid.presets", &p, &presets_known).map_err(bad)?);
        }
        let seeds = raw.grid.seeds.unwrap_or_else(|| vec![1]);
        for (axis, empty) in
            [("grid.scenarios", scenarios.is_empty()), ("grid.presets", presets.is_empty()), ("grid.seeds", seeds.is_empty())]
        {
            if empty {
                return Err(err(format!("{axis}: give at least one value (or leave the key out)")));
            }
        }
        for (k, table) in &raw.grid.settings {
            if !is_plain_name(k) {
                return Err(err(format!(
                    "grid.settings.{k}: a setting set's name must be letters, digits, `-`, `_` or `.` (it names the runs)"
                )));
            }
            check_settings(&format!("grid.settings.{k}"), table).map_err(bad)?;
            if table.contains_key("seed") {
                return Err(err(format!("grid.settings.{k}.seed: give seeds in grid.seeds")));
            }
        }
        check_settings("set", &raw.set).map_err(bad)?;
        if raw.set.contains_key("seed") {
            return Err(err("set.seed: give seeds in grid.seeds".into()));
        }
        let split = match raw.eval.split.as_deref() {
            None => SplitChoice::Test,
            Some(s) => one_of(
                "eval.split",
                s,
                &[
                    ("test", SplitChoice::Test),
                    ("validation", SplitChoice::Validation),
                    ("train", SplitChoice::Train),
                    ("all", SplitChoice::All),
                ],
            )
            .map_err(bad)?,
        };
        let baselines_known: Vec<(&str, Baseline)> = Baseline::ALL.iter().map(|b| (b.name(), *b)).collect();
        let baselines = match raw.eval.baselines {
            None => Baseline::ALL.to_vec(),
            Some(list) => list.iter().map(|b| one_of("eval.baselines", b, &baselines_known)).collect::<Result<_, _>>().map_err(bad)?,
        };
        let checkpoint = match raw.eval.checkpoint.as_deref() {
            None => CheckpointChoice::Best,
            Some(c) => one_of("eval.checkpoint", c, &[("best", CheckpointChoice::Best), ("last", CheckpointChoice::Last)]).map_err(bad)?,
        };
        let data = raw.data.map(|d| {
            if d.is_relative() && crate::data::dataset::named(&d).is_none() { path.parent().unwrap_or(Path::new(".")).join(d) } else { d }
        });
        Ok(SweepFile {
            path: path.to_path_buf(),
            name,
            description: raw.description,
            data,
            backend,
            variants,
            scenarios,
            presets,
            seeds,
            settings: raw.grid.settings,
            set: raw.set,
            eval: EvalPlan { split, baselines, checkpoint },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<SweepFile, SweepFileError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, text).unwrap();
        SweepFile::read(&p)
    }

    #[test]
    fn a_full_file_parses_with_defaults_filled_in() {
        let f = read(
            "name = \"t\"\n[grid]\nvariants = [\"full\", \"no-gan\"]\nscenarios = [\"all\", \"each\", \"A001+A010\"]\nseeds = [1, 2]\n\
             [grid.settings]\nbase = {}\nslow = { lr_generator = 1e-4 }\n[set]\nepochs = 2\n[eval]\nbaselines = [\"stand-still\"]\n",
        )
        .unwrap();
        assert_eq!(f.variants, [Variant::Full, Variant::NoGan]);
        assert_eq!(f.scenarios[2], ScenarioSet::Only(vec![crate::data::scenario::ScenarioId(1), crate::data::scenario::ScenarioId(10)]));
        assert_eq!(f.presets, [Preset::Quick]);
        assert_eq!(f.seeds, [1, 2]);
        assert_eq!(f.settings.len(), 2);
        assert_eq!(f.eval.baselines, [Baseline::StandStill]);
        assert_eq!(f.eval.checkpoint, CheckpointChoice::Best);
    }

    #[test]
    fn every_bad_name_is_one_line_naming_the_file_and_the_key() {
        for (text, key) in [
            ("[grid]\nvariants = [\"fulll\"]\n", "grid.variants: unknown value `fulll`"),
            ("[grid]\nvariants = [\"full\"]\nscenarios = [\"B7\"]\n", "grid.scenarios:"),
            ("[grid]\nvariants = [\"full\"]\npresets = [\"fast\"]\n", "grid.presets: unknown value `fast`"),
            ("[grid]\nvariants = [\"full\"]\n[set]\nepochz = 3\n", "set.epochz: unknown training setting"),
            ("[grid]\nvariants = [\"full\"]\n[set]\nepochs = \"many\"\n", "set.epochs:"),
            ("[grid]\nvariants = [\"full\"]\n[grid.settings]\nx = { lr = 1 }\n", "grid.settings.x.lr: unknown training setting"),
            ("[grid]\nvariants = [\"full\"]\nseedz = [1]\n", "unknown field `seedz`"),
            ("[grid]\nvariants = [\"full\"]\n[eval]\nsplit = \"val\"\n", "eval.split: unknown value `val`"),
            ("[grid]\nvariants = [\"full\"]\n[eval]\nbaselines = [\"oracle\"]\n", "eval.baselines: unknown value `oracle`"),
            ("name = \"a b\"\n[grid]\nvariants = [\"full\"]\n", "name:"),
            ("[grid]\nvariants = []\n", "grid.variants: give at least one"),
            ("[grid]\nvariants = [\"full\"]\n[set]\nseed = 3\n", "set.seed: give seeds in grid.seeds"),
            ("[grid]\nvariants = [\"full\"]\n[set]\nbatch_size = 0\n", "set.batch_size: batch_size = 0: must be at least 1"),
            (
                "[grid]\nvariants = [\"full\"]\n[grid.settings]\nx = { teacher_forcing = 2.0 }\n",
                "grid.settings.x.teacher_forcing: teacher_forcing = 2: must be a probability",
            ),
        ] {
            let e = read(text).unwrap_err().to_string();
            assert!(e.contains("s.toml: ") && e.contains(key), "{text:?}: {e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }

    #[test]
    fn overrides_are_checked_and_applied() {
        let t = parse_sets(&["epochs=1".into(), "lr_generator = 0.5".into()]).unwrap();
        let c = apply_settings(&TrainConfig::quick(), &t).unwrap();
        assert_eq!((c.epochs, c.lr_generator), (1, 0.5));
        assert!(parse_sets(&["epochz=1".into()]).unwrap_err().0.contains("--set.epochz: unknown training setting"));
        assert!(parse_sets(&["epochs".into()]).unwrap_err().0.contains("KEY=VALUE"));
        assert!(is_plain_name("full-A005-quick-s1") && !is_plain_name("a b") && !is_plain_name("..") && !is_plain_name("$(x)"));
    }
}
