//! `behave compare --annotated A B` and `--failures`: two checkpoints on the same samples,
//! judged by the failure rules (the report is `crate::ab`'s).

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::data::Dataset;
use crate::eval::SplitChoice;
use crate::model::{Backend, checkpoint};

use super::common::{prefer_cpu_default, write_file};

pub(super) struct AbArgs {
    pub(super) inputs: Vec<PathBuf>,
    pub(super) data: Option<PathBuf>,
    pub(super) split: SplitChoice,
    /// `Some(tag)`: on the annotated failures (of that tag); None: the rules' rates only.
    pub(super) annotated: Option<Option<String>>,
    pub(super) reach: bool,
    pub(super) out: PathBuf,
    pub(super) backend: Backend,
    pub(super) quiet: bool,
}

pub(super) fn compare_failures(a: AbArgs) -> Result<()> {
    let [path_a, path_b] = a.inputs.as_slice() else {
        bail!("give two checkpoints, A then B ({} given)", a.inputs.len());
    };
    prefer_cpu_default(a.backend);
    let device = a.backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let dataset = Dataset::open(a.data.as_deref())?;
    let ck_a = checkpoint::load(path_a, &device, None)?;
    let ck_b = checkpoint::load(path_b, &device, None)?;
    if ck_a.header.model.variant != ck_b.header.model.variant || ck_a.header.model.robot_dim != ck_b.header.model.robot_dim {
        bail!(
            "{}: a {} checkpoint, and {} is {}: compare checkpoints of one variant",
            path_b.display(),
            ck_b.header.model.variant,
            path_a.display(),
            ck_a.header.model.variant
        );
    }
    // The annotations first: a store that cannot be used is refused before minutes of generation.
    let store_path = super::annotations::store_path(&dataset);
    let annotations = match &a.annotated {
        None => Vec::new(),
        Some(tag) => {
            let store = crate::annotate::Store::open(&store_path)?;
            let names: Vec<String> = dataset.samples.iter().map(|s| s.id.to_string()).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            let chosen =
                crate::targeted::chosen(&names, store.all(), tag.as_deref(), &store_path.display().to_string(), &dataset.describe())?;
            chosen.into_iter().cloned().collect()
        }
    };
    let mut evaluated = Vec::new();
    for (path, ck) in [(path_a, &ck_a), (path_b, &ck_b)] {
        if !a.quiet {
            eprintln!("evaluating {} on {} ({}) …", path.display(), dataset.describe(), a.split.name());
        }
        evaluated.push(super::annotations::judged(path, ck, &dataset, a.split, a.reach, &device)?);
    }
    let (th, found_a) = crate::suggest::from_evaluation(&evaluated[0], &dataset, a.reach, None);
    let (_, found_b) = crate::suggest::from_evaluation(&evaluated[1], &dataset, a.reach, Some(&th));
    let (label_a, label_b) = (path_a.display().to_string(), path_b.display().to_string());
    let report = crate::ab::compare(
        &crate::ab::Side { label: &label_a, findings: &found_a, samples: &evaluated[0].report.samples },
        &crate::ab::Side { label: &label_b, findings: &found_b, samples: &evaluated[1].report.samples },
        &annotations,
        1,
    );
    if a.annotated.is_some() && report.annotated.is_empty() {
        bail!("{}: none of the chosen annotations is of a sample of the {} split (try --split all)", store_path.display(), a.split.name());
    }
    let md = crate::ab::markdown(&report);
    std::fs::create_dir_all(&a.out).map_err(|e| anyhow::anyhow!("{}: cannot create folder: {e}", a.out.display()))?;
    let name = if a.annotated.is_some() { "annotated" } else { "failures" };
    let (md_path, csv_path) = (a.out.join(format!("{name}.md")), a.out.join(format!("{name}.csv")));
    write_file(&md_path, |w| w.write_all(md.as_bytes()))?;
    write_file(&csv_path, |w| crate::ab::write_csv(w, &report))?;
    print!("{md}");
    eprintln!("wrote {} and {}", md_path.display(), csv_path.display());
    Ok(())
}
