//! The evaluation report as people read it: the paper's Table 3 per scenario with intervals,
//! recognition and the other measures, as text or markdown, and every figure as CSV.

use std::io::Write;

use super::report::Report;
use crate::data::scenario::ScenarioId;
use crate::metrics::Summary;
use crate::recognition::Recognition;

pub(super) fn scenario_label(key: &str) -> String {
    match key.parse::<ScenarioId>().ok().and_then(ScenarioId::info) {
        Some(i) => format!("{key} {}", i.behaviour),
        None => key.to_string(),
    }
}

/// The columns of the paper's Table 3.
pub(super) const TABLE3: [&str; 9] = ["S1", "head", "L wrist", "R wrist", "S2", "head", "L wrist", "R wrist", "S3"];

pub(super) fn table3_values(s: &Summary) -> [f64; 9] {
    [s.s1, s.s2_head, s.s2_lwrist, s.s2_rwrist, s.s2, s.s3_head, s.s3_lwrist, s.s3_rwrist, s.s3]
}

/// Writes a table of rows (label, values) as aligned text or as markdown.
pub(super) fn write_rows(out: &mut dyn Write, header: &[&str], rows: &[(String, Vec<String>)], markdown: bool) -> std::io::Result<()> {
    if markdown {
        writeln!(out, "| | {} |", header.join(" | "))?;
        writeln!(out, "|---|{}", "---:|".repeat(header.len()))?;
        for (label, values) in rows {
            writeln!(out, "| {label} | {} |", values.join(" | "))?;
        }
    } else {
        let w = rows.iter().map(|r| r.0.chars().count()).max().unwrap_or(8).max(8);
        // Each column as wide as its widest cell (at least 9).
        let width = |k: usize| {
            let cells = rows.iter().filter_map(|r| r.1.get(k)).map(|v| v.chars().count());
            cells.chain(header.get(k).map(|h| h.chars().count())).max().unwrap_or(0).max(9)
        };
        let widths: Vec<usize> = (0..header.len().max(rows.iter().map(|r| r.1.len()).max().unwrap_or(0))).map(width).collect();
        write!(out, "{:<w$}", "")?;
        for (h, c) in header.iter().zip(&widths) {
            write!(out, " {h:>c$}")?;
        }
        writeln!(out)?;
        for (label, values) in rows {
            write!(out, "{label:<w$}")?;
            for (v, c) in values.iter().zip(&widths) {
                write!(out, " {v:>c$}")?;
            }
            writeln!(out)?;
        }
    }
    Ok(())
}

pub(super) fn f3(v: f64) -> String {
    format!("{v:.3}")
}

/// An interval as a table cell: `0.012–0.019`.
pub(super) fn interval_cell(i: crate::interval::Interval) -> String {
    format!("{:.3}–{:.3}", i[0], i[1])
}

pub(super) fn percent_interval(i: crate::interval::Interval) -> String {
    format!("{:.1}–{:.1}", 100.0 * i[0], 100.0 * i[1])
}

/// The report as tables: the model in the layout of Table 3, then the model against each
/// baseline (S1 / S2 / S3 per scenario), then the other measures.
pub fn write_tables(out: &mut dyn Write, r: &Report, markdown: bool) -> std::io::Result<()> {
    let title = |out: &mut dyn Write, t: &str| if markdown { writeln!(out, "\n**{t}**\n") } else { writeln!(out, "\n{t}") };
    let variant = r.checkpoint.variant.map(|v| v.to_string()).unwrap_or_default();
    title(
        out,
        &format!(
            "{} ({variant}, epoch {}{}) on {}, {} split: {} samples — metres, FK positions relative to the torso",
            r.checkpoint.path,
            r.checkpoint.epoch,
            if r.reach { ", with reach" } else { "" },
            r.dataset,
            r.split,
            r.overall.samples
        ),
    )?;
    let with_ci = |s: &Summary| -> Vec<String> {
        let mut v: Vec<String> = table3_values(s).iter().map(|v| f3(*v)).collect();
        if let Some(ci) = &s.ci {
            v.extend([ci.s1, ci.s2, ci.s3].map(interval_cell));
        }
        v
    };
    let mut rows: Vec<(String, Vec<String>)> = r.scenarios.iter().map(|(k, s)| (scenario_label(k), with_ci(s))).collect();
    rows.push(("mean".into(), with_ci(&r.overall)));
    let mut header = TABLE3.to_vec();
    if r.overall.ci.is_some() {
        header.extend(["S1 95 % CI", "S2 95 % CI", "S3 95 % CI"]);
    }
    write_rows(out, &header, &rows, markdown)?;
    if !r.baselines.is_empty() {
        title(out, "model vs baselines: S1 / S2 / S3")?;
        let mut header: Vec<String> = vec!["model".into()];
        header.extend(r.baselines.keys().cloned());
        let cell = |s: &Summary| format!("{:.3}/{:.3}/{:.3}", s.s1, s.s2, s.s3);
        let mut rows: Vec<(String, Vec<String>)> = r
            .scenarios
            .iter()
            .map(|(k, s)| {
                let mut v = vec![cell(s)];
                v.extend(r.baselines.values().map(|b| b.scenarios.get(k).map(cell).unwrap_or_default()));
                (scenario_label(k), v)
            })
            .collect();
        let mut mean = vec![cell(&r.overall)];
        mean.extend(r.baselines.values().map(|b| cell(&b.overall)));
        rows.push(("mean".into(), mean));
        // The overall rows' intervals, one line per figure (per scenario: the JSON).
        for (k, name) in ["S1", "S2", "S3"].into_iter().enumerate() {
            let pick = |s: &Summary| s.ci.map(|c| interval_cell([c.s1, c.s2, c.s3][k])).unwrap_or_default();
            if r.overall.ci.is_some() {
                let mut v = vec![pick(&r.overall)];
                v.extend(r.baselines.values().map(|b| pick(&b.overall)));
                rows.push((format!("mean {name} 95 % CI"), v));
            }
        }
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        write_rows(out, &header, &rows, markdown)?;
    }
    if !r.unrecognisable_scenarios.is_empty() {
        let left_out = r.unrecognisable_scenarios.join(", ");
        let scope = if r.recognition.is_some() { "their samples are left out of recognition" } else { "no recognition figures" };
        writeln!(
            out,
            "\nrecognition: the classifier does not know the behaviours of {left_out} ({scope}); train one on this data with `behave classifier train --data DIR` and pass it with --classifier"
        )?;
    }
    if let (Some(model), Some(truth)) = (&r.recognition, &r.ground_truth_recognition) {
        title(out, &format!("recognition: {}", r.classifier.as_deref().unwrap_or("behaviour classifier")))?;
        let row = |label: &str, x: &Recognition| {
            let per_class = x.per_class.iter().map(|(k, v)| format!("{k} {:.0}", 100.0 * v)).collect::<Vec<_>>().join(", ");
            let (acc_ci, fid_ci) = match &x.ci {
                Some(c) => (percent_interval(c.accuracy), interval_cell(c.fid)),
                None => (String::new(), String::new()),
            };
            (
                label.to_string(),
                vec![format!("{:.1}", 100.0 * x.accuracy), acc_ci, f3(x.fid), fid_ci, f3(x.diversity), f3(x.multimodality), per_class],
            )
        };
        let mut rows = vec![row("ground truth", truth), row("model", model)];
        rows.extend(r.baselines.iter().filter_map(|(k, b)| b.recognition.as_ref().map(|x| row(k, x))));
        write_rows(out, &["accuracy %", "95 % CI", "FID", "95 % CI", "diversity", "multimodality", "per class %"], &rows, markdown)?;
        if !model.per_scenario.is_empty() {
            title(out, "the model's behaviours recognised per scenario (%, 95 % CI)")?;
            let rows: Vec<(String, Vec<String>)> = model
                .per_scenario
                .iter()
                .map(|(k, v)| {
                    let ci = model.per_scenario_ci.get(k).map(|i| percent_interval(*i)).unwrap_or_default();
                    (scenario_label(k), vec![format!("{:.1}", 100.0 * v), ci])
                })
                .collect();
            write_rows(out, &["recognised %", "95 % CI"], &rows, markdown)?;
        }
        title(out, "the model's confusion matrix (rows: the sample's class, columns: recognised)")?;
        let mut classes: Vec<&String> = model.confusion.keys().chain(model.confusion.values().flat_map(|m| m.keys())).collect();
        classes.sort();
        classes.dedup();
        let rows: Vec<(String, Vec<String>)> = classes
            .iter()
            .map(|t| {
                (
                    t.to_string(),
                    classes.iter().map(|c| model.confusion.get(*t).and_then(|m| m.get(*c)).copied().unwrap_or(0).to_string()).collect(),
                )
            })
            .collect();
        let header: Vec<&str> = classes.iter().map(|c| c.as_str()).collect();
        write_rows(out, &header, &rows, markdown)?;
    }
    if let Some(sampling) = &r.sampling {
        write_sampling(out, sampling, markdown)?;
    }
    title(out, "other measures (mean of scenario rows)")?;
    let mut rows = vec![other_row("model", &r.overall)];
    rows.extend(r.baselines.iter().map(|(k, b)| other_row(k, &b.overall)));
    write_rows(out, &["angle RMSE", "limits %", "jerk", "jerk gt", "key ±0.5s"], &rows, markdown)?;
    for w in &r.warnings {
        writeln!(out, "warning: {w}")?;
    }
    Ok(())
}

/// A figure with its interval: `0.123 (0.110–0.135)`.
fn estimate_cell(e: &super::report::Estimate) -> String {
    format!("{} ({})", f3(e.value), interval_cell(e.ci))
}

/// `behave eval --samples K`: the energy score and spread of the model and each baseline,
/// overall and per scenario; S1–S3 of one draw and of the draws' mean; recognition over every
/// draw.
fn write_sampling(out: &mut dyn Write, s: &super::report::SamplingReport, markdown: bool) -> std::io::Result<()> {
    let title = |out: &mut dyn Write, t: &str| if markdown { writeln!(out, "\n**{t}**\n") } else { writeln!(out, "\n{t}") };
    title(
        out,
        &format!(
            "draws: energy score and spread (m, 95 % CI; lower energy is better; seed {}, {} draws a sample where a method samples)",
            s.seed,
            s.model.samples.max(s.baselines.values().map(|b| b.samples).max().unwrap_or(1))
        ),
    )?;
    let methods: Vec<(&str, &super::report::MethodSampling)> =
        std::iter::once(("model", &s.model)).chain(s.baselines.iter().map(|(k, b)| (k.as_str(), b))).collect();
    let mut rows: Vec<(String, Vec<String>)> = methods
        .iter()
        .map(|(name, m)| {
            (
                format!("{name} ({} draw{})", m.samples, if m.samples == 1 { "" } else { "s" }),
                vec![estimate_cell(&m.energy_score), estimate_cell(&m.spread)],
            )
        })
        .collect();
    if let Some(r) = &s.responder_spread {
        rows.push(("recorded responders".into(), vec![String::new(), estimate_cell(r)]));
    }
    write_rows(out, &["energy score", "spread"], &rows, markdown)?;
    title(out, "energy score / spread per scenario (m)")?;
    let mut header: Vec<String> = Vec::new();
    header.extend(methods.iter().map(|(n, _)| n.to_string()));
    let rows: Vec<(String, Vec<String>)> = s
        .model
        .scenarios
        .keys()
        .map(|k| {
            let cells = methods
                .iter()
                .map(|(_, m)| {
                    m.scenarios.get(k).map(|x| format!("{} / {}", f3(x.energy_score.value), f3(x.spread.value))).unwrap_or_default()
                })
                .collect();
            (scenario_label(k), cells)
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    write_rows(out, &header, &rows, markdown)?;
    title(out, "the model's S1 / S2 / S3: one draw (mean over draws) and the draws' mean")?;
    let cell = |x: &Summary| {
        let ci =
            x.ci.map(|c| format!(" ({} / {} / {})", interval_cell(c.s1), interval_cell(c.s2), interval_cell(c.s3))).unwrap_or_default();
        format!("{:.3} / {:.3} / {:.3}{ci}", x.s1, x.s2, x.s3)
    };
    let rows = vec![
        ("one draw".to_string(), vec![cell(&s.per_draw.overall)]),
        ("mean of the draws".to_string(), vec![cell(&s.draw_mean.overall)]),
    ];
    write_rows(out, &["S1 / S2 / S3 (95 % CI)"], &rows, markdown)?;
    let recognised: Vec<(&str, &Recognition)> = methods.iter().filter_map(|(n, m)| m.recognition.as_ref().map(|x| (*n, x))).collect();
    if !recognised.is_empty() {
        title(out, "recognition over every draw")?;
        let rows: Vec<(String, Vec<String>)> = recognised
            .iter()
            .map(|(n, x)| {
                let per_class = x.per_class.iter().map(|(k, v)| format!("{k} {:.0}", 100.0 * v)).collect::<Vec<_>>().join(", ");
                let (acc_ci, fid_ci) = match &x.ci {
                    Some(c) => (percent_interval(c.accuracy), interval_cell(c.fid)),
                    None => (String::new(), String::new()),
                };
                (n.to_string(), vec![format!("{:.1}", 100.0 * x.accuracy), acc_ci, f3(x.fid), fid_ci, x.count.to_string(), per_class])
            })
            .collect();
        write_rows(out, &["accuracy %", "95 % CI", "FID", "95 % CI", "behaviours", "per class %"], &rows, markdown)?;
    }
    Ok(())
}

pub(super) fn other_row(label: &str, s: &Summary) -> (String, Vec<String>) {
    (
        label.to_string(),
        vec![
            f3(s.angle_rmse),
            format!("{:.2}", 100.0 * s.limit_share),
            format!("{:.2}", s.jerk_gen),
            format!("{:.2}", s.jerk_gt),
            format!("{:.2}", s.key_within_half_second),
        ],
    )
}

/// Per-sample rows as CSV (the model's measures, then S1/S2/S3 of each baseline).
pub fn write_csv(out: &mut dyn Write, r: &Report) -> std::io::Result<()> {
    let names: Vec<&String> = r.baselines.keys().collect();
    write!(
        out,
        "name,scenario,performer,setup,split,frames,S1,S2_head,S2_lwrist,S2_rwrist,S2,S3_head,S3_lwrist,S3_rwrist,S3,key_gt,key_gen,angle_rmse,limit_share,jerk_gen,jerk_gt"
    )?;
    for n in &names {
        write!(out, ",{n}_S1,{n}_S2,{n}_S3")?;
    }
    write!(out, ",S1_lo,S1_hi,S2_lo,S2_hi,S3_lo,S3_hi")?;
    writeln!(out)?;
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.6}")).unwrap_or_default();
    for s in &r.samples {
        let c = &s.scores;
        write!(
            out,
            "{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{:.6},{:.6},{},{}",
            s.name,
            s.scenario,
            s.performer,
            s.setup,
            s.split,
            s.frames,
            c.s1,
            c.s2_head,
            c.s2_lwrist,
            c.s2_rwrist,
            c.s2,
            c.s3_head,
            c.s3_lwrist,
            c.s3_rwrist,
            c.s3,
            c.key_gt,
            c.key_gen,
            c.angle_rmse,
            c.limit_share,
            opt(c.jerk_gen),
            opt(c.jerk_gt)
        )?;
        for n in &names {
            match s.baselines.get(*n) {
                Some(b) => write!(out, ",{:.6},{:.6},{:.6}", b.s1, b.s2, b.s3)?,
                None => write!(out, ",,,")?,
            }
        }
        writeln!(out, ",,,,,,")?;
    }
    // The rows of the tables: each scenario's mean and the overall row (split `mean`), with the
    // intervals of their S1–S3 in the last six columns; a baseline's rows are named after it.
    let mut means: Vec<(String, &str, &Summary)> =
        r.scenarios.iter().map(|(k, s)| ("model".to_string(), k.as_str(), s)).chain([("model".to_string(), "all", &r.overall)]).collect();
    for (name, b) in &r.baselines {
        means.extend(b.scenarios.iter().map(|(k, s)| (name.clone(), k.as_str(), s)));
        means.push((name.clone(), "all", &b.overall));
    }
    for (method, scenario, s) in means {
        write!(
            out,
            "{method},{scenario},,,mean,,{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},,,{:.6},{:.6},{:.6},{:.6}",
            s.s1,
            s.s2_head,
            s.s2_lwrist,
            s.s2_rwrist,
            s.s2,
            s.s3_head,
            s.s3_lwrist,
            s.s3_rwrist,
            s.s3,
            s.angle_rmse,
            s.limit_share,
            s.jerk_gen,
            s.jerk_gt
        )?;
        write!(out, "{}", ",".repeat(3 * names.len()))?;
        match &s.ci {
            Some(c) => writeln!(out, ",{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}", c.s1[0], c.s1[1], c.s2[0], c.s2[1], c.s3[0], c.s3[1])?,
            None => writeln!(out, ",,,,,,")?,
        }
    }
    Ok(())
}
