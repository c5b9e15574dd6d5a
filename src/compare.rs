//! Comparisons of several evaluated checkpoints, as in the paper's Fig. 7 (the variants) and
//! Table 3 (single- vs multi-behaviour training): markdown tables, and PNG charts of S1–S3 per
//! checkpoint and, from training logs, per epoch.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::eval::Report;
use crate::metrics::Summary;
use crate::plot::{self, BarPanel, LinePanel};

/// One compared run: its label, its evaluation and (optionally) its training log.
pub struct Entry {
    pub label: String,
    pub report: Report,
    pub log: Vec<LogPoint>,
}

/// What a training log says about one epoch (the fields of `train.jsonl` that are compared).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct LogPoint {
    pub epoch: usize,
    pub validation_mse: f64,
    #[serde(default)]
    pub validation_s: Option<[f64; 3]>,
    /// L_D (0 for a run without D; absent in very old logs).
    #[serde(default)]
    pub loss_discriminator: Option<f64>,
    /// Share of futures D told apart (absent without D, and in logs of earlier versions).
    #[serde(default)]
    pub discriminator_accuracy: Option<f64>,
}

/// Why a training log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{}: line {line}: not a training log record: {source}", path.display())]
    Record { path: PathBuf, line: usize, source: serde_json::Error },
}

/// Why a comparison could not be written (each names the file).
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{}: cannot create folder: {source}", path.display())]
    Folder { path: PathBuf, source: std::io::Error },
    #[error("{}: {source}", path.display())]
    File { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Chart(#[from] crate::plot::PlotError),
}

/// Reads a `train.jsonl`; a line that is not a log record is an error naming the line.
pub fn read_log(path: &Path) -> Result<Vec<LogPoint>, LogError> {
    let text = std::fs::read_to_string(path).map_err(|source| LogError::Read { path: path.to_path_buf(), source })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| serde_json::from_str(l).map_err(|source| LogError::Record { path: path.to_path_buf(), line: i + 1, source }))
        .collect()
}

/// A short label for a checkpoint file: the run folder for `best.ckpt` / `last.ckpt`
/// (`runs/no-gan/best.ckpt` → `no-gan`), else the file stem.
pub fn label_for(path: &Path) -> String {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    if matches!(stem.as_str(), "best" | "last")
        && let Some(dir) = path.parent().and_then(Path::file_name)
    {
        return dir.to_string_lossy().into_owned();
    }
    stem
}

/// The training log beside a checkpoint, if any.
pub fn log_beside(path: &Path) -> Option<PathBuf> {
    let p = path.parent()?.join("train.jsonl");
    p.exists().then_some(p)
}

/// Whether a run was trained on a single scenario (the paper's single-behaviour runs).
fn single_scenario(e: &Entry) -> Option<&str> {
    match e.report.checkpoint.trained_on.as_slice() {
        [one] => Some(one.as_str()),
        _ => None,
    }
}

fn row(label: &str, s: &Summary) -> String {
    format!(
        "| {label} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
        s.s1, s.s2_head, s.s2_lwrist, s.s2_rwrist, s.s2, s.s3_head, s.s3_lwrist, s.s3_rwrist, s.s3
    )
}

const TABLE3_HEADER: &str =
    "| | S1 | head | L wrist | R wrist | S2 | head | L wrist | R wrist | S3 |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";

fn scenario_name(key: &str) -> String {
    match key.parse::<crate::data::scenario::ScenarioId>().ok().and_then(|s| s.info()) {
        Some(i) => format!("{key} {}", i.behaviour),
        None => key.to_string(),
    }
}

/// The entry whose baselines stand for all: the one evaluated on the most scenarios.
fn reference(entries: &[Entry]) -> Option<&Entry> {
    entries.iter().filter(|e| !e.report.baselines.is_empty()).max_by_key(|e| e.report.scenarios.len())
}

/// The comparison as markdown.
pub fn markdown(entries: &[Entry]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Comparison\n");
    for e in entries {
        let r = &e.report;
        let _ = writeln!(
            md,
            "- **{}**: `{}` ({}, epoch {}), trained on {}; evaluated on {}, {} split, {} samples",
            e.label,
            r.checkpoint.path,
            r.checkpoint.variant.map(|v| v.to_string()).unwrap_or_else(|| "?".into()),
            r.checkpoint.epoch,
            if r.checkpoint.trained_on.is_empty() { "?".into() } else { r.checkpoint.trained_on.join(", ") },
            r.dataset,
            r.split,
            r.overall.samples
        );
    }
    let _ = writeln!(md, "\n## Overall (mean of the scenario rows; metres)\n");
    md.push_str(TABLE3_HEADER);
    for e in entries {
        md.push_str(&row(&e.label, &e.report.overall));
    }
    if let Some(first) = reference(entries) {
        for (name, b) in &first.report.baselines {
            md.push_str(&row(&format!("*{name}* (baseline)"), &b.overall));
        }
    }
    intervals(&mut md, entries);
    let _ = writeln!(md, "\n| | angle RMSE (rad) | outside limits (%) | jerk (m/s³) | key pose within 0.5 s |\n|---|---:|---:|---:|---:|");
    for e in entries {
        let s = &e.report.overall;
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.2} | {:.2} | {:.2} |",
            e.label,
            s.angle_rmse,
            100.0 * s.limit_share,
            s.jerk_gen,
            s.key_within_half_second
        );
    }
    // Whether each run's D learned anything (0.5 and ln 2 are chance: docs/results.md).
    let logged: Vec<(&Entry, &LogPoint)> = entries.iter().filter_map(|e| e.log.last().map(|p| (e, p))).collect();
    if logged.iter().any(|(_, p)| p.loss_discriminator.is_some_and(|l| l > 0.0)) {
        let _ = writeln!(
            md,
            "\n| the discriminator, last logged epoch | epoch | L_D (chance: 0.693) | D right (chance: 50 %) |\n|---|---:|---:|---:|"
        );
        for (e, p) in &logged {
            let l = p.loss_discriminator.filter(|&l| l > 0.0).map(|l| format!("{l:.4}")).unwrap_or_else(|| "no D".into());
            let a = p.discriminator_accuracy.map(|a| format!("{:.0} %", 100.0 * a)).unwrap_or_else(|| "–".into());
            let _ = writeln!(md, "| {} | {} | {l} | {a} |", e.label, p.epoch);
        }
    }
    // Per scenario: S1 / S2 / S3 of each entry.
    let scenarios: std::collections::BTreeSet<&String> = entries.iter().flat_map(|e| e.report.scenarios.keys()).collect();
    let _ = writeln!(md, "\n## Per scenario: S1 / S2 / S3\n");
    let _ = writeln!(md, "| scenario | {} |", entries.iter().map(|e| e.label.as_str()).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(md, "|---|{}", "---:|".repeat(entries.len()));
    for sc in &scenarios {
        let cells: Vec<String> = entries
            .iter()
            .map(|e| e.report.scenarios.get(*sc).map(|s| format!("{:.3} / {:.3} / {:.3}", s.s1, s.s2, s.s3)).unwrap_or_else(|| "–".into()))
            .collect();
        let _ = writeln!(md, "| {} | {} |", scenario_name(sc), cells.join(" | "));
    }
    // Table 3: single-behaviour runs beside a multi-behaviour run.
    let singles: Vec<(&str, &Entry)> = entries.iter().filter_map(|e| single_scenario(e).map(|s| (s, e))).collect();
    let multi = entries.iter().find(|e| e.report.checkpoint.trained_on.len() > 1);
    if !singles.is_empty() {
        let _ = writeln!(md, "\n## Learning a single behaviour vs all behaviours (the paper's Table 3)\n");
        md.push_str(TABLE3_HEADER);
        let _ = writeln!(md, "| **single behaviour** | | | | | | | | | |");
        let mut single_rows = Vec::new();
        for (sc, e) in &singles {
            if let Some(s) = e.report.scenarios.get(*sc) {
                md.push_str(&row(&format!("{} ({})", scenario_name(sc), e.label), s));
                single_rows.push(*s);
            }
        }
        md.push_str(&row("mean", &Summary::mean_of_rows(&single_rows)));
        if let Some(m) = multi {
            let _ = writeln!(md, "| **all behaviours ({})** | | | | | | | | | |", m.label);
            let mut rows = Vec::new();
            for (sc, _) in &singles {
                if let Some(s) = m.report.scenarios.get(*sc) {
                    md.push_str(&row(&scenario_name(sc), s));
                    rows.push(*s);
                }
            }
            md.push_str(&row("mean", &Summary::mean_of_rows(&rows)));
        }
    }
    md
}

/// The overall rows' 95 % intervals, and for every pair of rows (runs, then the reference's
/// baselines) whether their intervals overlap in S1, S2 and S3: where they do not, the lower
/// one is named.
fn intervals(md: &mut String, entries: &[Entry]) {
    let mut rows: Vec<(String, &Summary)> = entries.iter().map(|e| (e.label.clone(), &e.report.overall)).collect();
    if let Some(first) = reference(entries) {
        rows.extend(first.report.baselines.iter().map(|(k, b)| (format!("*{k}*"), &b.overall)));
    }
    let with: Vec<(String, crate::interval::ScoreIntervals, &Summary)> =
        rows.into_iter().filter_map(|(l, s)| s.ci.map(|c| (l, c, s))).collect();
    if with.is_empty() {
        return;
    }
    let _ = writeln!(md, "\n95 % intervals of the overall rows (bootstrap over samples, docs/metrics.md):\n");
    let _ = writeln!(md, "| | S1 | S2 | S3 |\n|---|---:|---:|---:|");
    let cell = |i: crate::interval::Interval| format!("{:.3}–{:.3}", i[0], i[1]);
    for (l, c, _) in &with {
        let _ = writeln!(md, "| {l} | {} | {} | {} |", cell(c.s1), cell(c.s2), cell(c.s3));
    }
    if with.len() < 2 {
        return;
    }
    let _ = writeln!(md, "\nWhere two rows' intervals overlap (*overlap*: the samples cannot tell them apart at 95 %):\n");
    let _ = writeln!(md, "| rows | S1 | S2 | S3 |\n|---|---|---|---|");
    for (i, (la, ca, sa)) in with.iter().enumerate() {
        for (lb, cb, sb) in with.iter().skip(i + 1) {
            let say = |a: crate::interval::Interval, b: crate::interval::Interval, va: f64, vb: f64| {
                if crate::interval::overlap(a, b) {
                    "overlap".to_string()
                } else {
                    format!("apart: {} lower", if va < vb { la } else { lb })
                }
            };
            let _ = writeln!(
                md,
                "| {la} vs {lb} | {} | {} | {} |",
                say(ca.s1, cb.s1, sa.s1, sb.s1),
                say(ca.s2, cb.s2, sa.s2, sb.s2),
                say(ca.s3, cb.s3, sa.s3, sb.s3)
            );
        }
    }
}

/// Writes `compare.md`, `compare.json` (the reports), `metrics.png` and, when any entry has a
/// training log, `training.png` into `out`. Returns the files written.
pub fn write(out: &Path, entries: &[Entry]) -> Result<Vec<PathBuf>, WriteError> {
    write_with_notes(out, entries, "")
}

/// [`write`], with `notes` (markdown) under the title of `compare.md` (e.g. a sweep's
/// unfinished runs).
pub fn write_with_notes(out: &Path, entries: &[Entry], notes: &str) -> Result<Vec<PathBuf>, WriteError> {
    std::fs::create_dir_all(out).map_err(|source| WriteError::Folder { path: out.to_path_buf(), source })?;
    let mut written = Vec::new();
    let md_path = out.join("compare.md");
    let mut md = markdown(entries);
    if !notes.is_empty() {
        md = md.replacen("# Comparison\n\n", &format!("# Comparison\n\n{notes}\n\n"), 1);
    }
    md.push_str("\n![S1, S2, S3 per checkpoint](metrics.png)\n");
    let has_logs = entries.iter().any(|e| !e.log.is_empty());
    if has_logs {
        md.push_str("\n![validation per epoch](training.png)\n");
    }
    crate::fsutil::write_atomically(&md_path, |w| std::io::Write::write_all(w, md.as_bytes()))
        .map_err(|source| WriteError::File { path: md_path.clone(), source })?;
    written.push(md_path);
    let json_path = out.join("compare.json");
    let reports: BTreeMap<&str, &Report> = entries.iter().map(|e| (e.label.as_str(), &e.report)).collect();
    crate::fsutil::write_atomically(&json_path, |w| serde_json::to_writer_pretty(&mut *w, &reports).map_err(std::io::Error::other))
        .map_err(|source| WriteError::File { path: json_path.clone(), source })?;
    written.push(json_path);

    let bars = |title: &str, f: fn(&Summary) -> f64| {
        let mut bars: Vec<(String, f64, bool)> = entries.iter().map(|e| (e.label.clone(), f(&e.report.overall), false)).collect();
        if let Some(first) = reference(entries) {
            bars.extend(first.report.baselines.iter().map(|(k, b)| (k.clone(), f(&b.overall), true)));
        }
        BarPanel { title: title.into(), y_label: "metres".into(), bars }
    };
    let panels = [bars("S1 (entire behaviour)", |s| s.s1), bars("S2 (key pose)", |s| s.s2), bars("S3 (final pose)", |s| s.s3)];
    let png = out.join("metrics.png");
    plot::bar_panels(&png, &panels, (560, 60 + 44 * (entries.len() as u32 + 3)))?;
    written.push(png);

    if has_logs {
        let series = |k: Option<usize>| -> Vec<(String, Vec<(f64, f64)>)> {
            entries
                .iter()
                .filter(|e| !e.log.is_empty())
                .map(|e| {
                    let pts = e
                        .log
                        .iter()
                        .filter_map(|p| match k {
                            Some(k) => p.validation_s.map(|s| (p.epoch as f64, s[k])),
                            None => Some((p.epoch as f64, p.validation_mse)),
                        })
                        .collect();
                    (e.label.clone(), pts)
                })
                .collect()
        };
        let mut panels = vec![LinePanel {
            title: "validation MSE (next 5 poses)".into(),
            x_label: "epoch".into(),
            y_label: "MSE (network units)".into(),
            lines: series(None),
        }];
        if entries.iter().any(|e| e.log.iter().any(|p| p.validation_s.is_some())) {
            for (k, name) in ["S1", "S2", "S3"].iter().enumerate() {
                panels.push(LinePanel {
                    title: format!("{name} on the test split"),
                    x_label: "epoch".into(),
                    y_label: "metres".into(),
                    lines: series(Some(k)),
                });
            }
        }
        let png = out.join("training.png");
        plot::line_panels(&png, &panels, (460, 380))?;
        written.push(png);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::CheckpointInfo;
    use crate::metrics::Errors;

    fn entry(label: &str, trained_on: &[&str], s1: f64) -> Entry {
        let mut report = Report {
            checkpoint: CheckpointInfo { trained_on: trained_on.iter().map(|s| s.to_string()).collect(), ..Default::default() },
            ..Default::default()
        };
        for sc in trained_on {
            report.scenarios.insert(
                sc.to_string(),
                Summary { errors: Errors { s1, s2: 2.0 * s1, s3: 3.0 * s1, ..Default::default() }, samples: 1, ..Default::default() },
            );
        }
        report.overall = Summary::mean_of_rows(report.scenarios.values());
        Entry {
            label: label.into(),
            report,
            log: vec![LogPoint {
                epoch: 1,
                validation_mse: 0.1,
                validation_s: Some([s1, 2.0 * s1, 3.0 * s1]),
                loss_discriminator: Some(0.6925),
                discriminator_accuracy: Some(0.5),
            }],
        }
    }

    #[test]
    fn markdown_says_where_two_rows_intervals_overlap() {
        let with_ci = |label: &str, s1: f64, [lo, hi]: [f64; 2]| {
            let mut e = entry(label, &["A001"], s1);
            let ci = crate::interval::ScoreIntervals { s1: [lo, hi], s2: [2.0 * lo, 2.0 * hi], s3: [0.0, 1.0] };
            e.report.overall.ci = Some(ci);
            e
        };
        let md = markdown(&[with_ci("a", 0.010, [0.008, 0.012]), with_ci("b", 0.020, [0.018, 0.022]), with_ci("c", 0.011, [0.009, 0.019])]);
        for want in [
            "| a | 0.008–0.012 | 0.016–0.024 | 0.000–1.000 |",
            "| a vs b | apart: a lower | apart: a lower | overlap |",
            "| a vs c | overlap |",
            "| b vs c | overlap |",
        ] {
            assert!(md.contains(want), "missing {want:?} in\n{md}");
        }
        // Without intervals (reports of earlier versions) there is no such section.
        assert!(!markdown(&[entry("a", &["A001"], 0.01), entry("b", &["A001"], 0.02)]).contains("intervals overlap"));
    }

    #[test]
    fn markdown_has_every_entry_and_the_table3_blocks() {
        let entries = [entry("all", &["A001", "A005"], 0.02), entry("A001-only", &["A001"], 0.01), entry("A005-only", &["A005"], 0.03)];
        let md = markdown(&entries);
        for want in ["| all | 0.020", "| A001-only | 0.010", "single behaviour", "all behaviours (all)", "A005 handshake (A005-only)"] {
            assert!(md.contains(want), "missing {want:?} in\n{md}");
        }
        // The single-behaviour mean row is the mean of the two single runs' own rows.
        assert!(md.contains("| mean | 0.020 |"), "{md}");
        // Each run's discriminator at its last logged epoch; a run without D says so.
        assert!(md.contains("| all | 1 | 0.6925 | 50 % |"), "{md}");
        let mut no_d = entry("no-gan", &["A001"], 0.02);
        no_d.log[0].loss_discriminator = Some(0.0);
        no_d.log[0].discriminator_accuracy = None;
        let md = markdown(&[entry("all", &["A001", "A005"], 0.02), no_d]);
        assert!(md.contains("| no-gan | 1 | no D | – |"), "{md}");
        let dir = tempfile::tempdir().unwrap();
        let files = write(dir.path(), &entries).unwrap();
        let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(names, ["compare.md", "compare.json", "metrics.png", "training.png"]);
    }

    #[test]
    fn labels_and_logs() {
        assert_eq!(label_for(Path::new("runs/no-gan/best.ckpt")), "no-gan");
        assert_eq!(label_for(Path::new("assets/checkpoints/full.ckpt")), "full");
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.jsonl");
        std::fs::write(&p, "{\"epoch\":1,\"validation_mse\":0.5}\n{\"epoch\":2,\"validation_mse\":0.4,\"validation_s\":[0.1,0.2,0.3]}\n")
            .unwrap();
        let log = read_log(&p).unwrap();
        assert_eq!(log.len(), 2);
        assert_eq!(log[1].validation_s, Some([0.1, 0.2, 0.3]));
        assert_eq!((log[1].loss_discriminator, log[1].discriminator_accuracy), (None, None), "older logs still read");
        std::fs::write(&p, "{\"epoch\":1}\nnot json\n").unwrap();
        let err = read_log(&p).unwrap_err();
        assert!(matches!(err, LogError::Record { line: 1, .. }) && err.to_string().contains("line 1"), "{err}");
    }
}
