//! Checkpoint A against checkpoint B on the same samples (`behave compare --annotated`, the
//! window's A/B view): each annotated failure *fixed*, *still failing* or *not failing* under B
//! by the rule that names it; the failures only B shows (*newly failing*); each failure kind's
//! rate under both with 95 % intervals; every sample's scores side by side with their
//! difference. B is judged by A's thresholds (a key pose "off" is off against A's 90th
//! percentile), so a fix is not a moved goalpost.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::annotate::Annotation;
use crate::eval::SampleReport;
use crate::interval::{Interval, stratified};
use crate::suggest::{FailureKind, Suggestion};

/// One checkpoint's side: its label, what the rules found in its behaviours, its sample rows.
pub struct Side<'a> {
    pub label: &'a str,
    pub findings: &'a [Suggestion],
    pub samples: &'a [SampleReport],
}

/// What became of an annotated failure under B.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Its rule fires on the range under A and not under B.
    Fixed,
    /// Its rule still fires on the range under B.
    StillFailing,
    /// Its rule fires under neither (e.g. a threshold it was suggested with no longer holds).
    NotFailing,
    /// Annotated by hand with a tag no rule measures: judged by eye (the scores are beside it).
    ByHand,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Fixed => "fixed",
            Outcome::StillFailing => "still failing",
            Outcome::NotFailing => "not failing",
            Outcome::ByHand => "by hand",
        }
    }
}

/// S1–S3 of one sample under one checkpoint, and whether it is recognised as its scenario's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Figures {
    pub s: [f64; 3],
    pub recognised: Option<bool>,
}

/// One annotated failure, under A and B.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AnnotatedRow {
    pub id: u64,
    pub sample: String,
    pub start_frame: usize,
    pub end_frame: usize,
    pub tag: String,
    /// The rule that judges it (None: a tag no rule measures).
    pub kind: Option<&'static str>,
    pub outcome: Outcome,
    pub a: Option<Figures>,
    pub b: Option<Figures>,
}

/// A failure B shows where A showed none of its kind (the range B's rule found).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NewFailure {
    pub sample: String,
    pub kind: &'static str,
    pub start_frame: usize,
    pub end_frame: usize,
    pub note: String,
}

/// A share with its 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Share {
    pub mean: f64,
    pub ci: Interval,
}

/// One failure kind: the share of samples it is found in under A and B, and B − A (paired over
/// the same samples).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KindRate {
    pub kind: &'static str,
    pub a: Share,
    pub b: Share,
    pub difference: Share,
}

impl KindRate {
    /// B's rate differs from A's beyond the interval of the difference.
    pub fn changed(&self) -> bool {
        self.difference.ci[0] > 0.0 || self.difference.ci[1] < 0.0
    }
}

/// One sample under A and B.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SampleRow {
    pub sample: String,
    pub scenario: String,
    pub a: Figures,
    pub b: Figures,
}

impl SampleRow {
    /// B − A of S1, S2, S3.
    pub fn difference(&self) -> [f64; 3] {
        std::array::from_fn(|k| self.b.s[k] - self.a.s[k])
    }
}

/// Everything compared.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AbReport {
    pub a: String,
    pub b: String,
    pub annotated: Vec<AnnotatedRow>,
    pub newly_failing: Vec<NewFailure>,
    pub rates: Vec<KindRate>,
    pub samples: Vec<SampleRow>,
}

impl AbReport {
    /// How many annotated failures came out as `outcome`.
    pub fn count(&self, outcome: Outcome) -> usize {
        self.annotated.iter().filter(|r| r.outcome == outcome).count()
    }

    /// Fixed among those A's rules showed failing (fixed + still failing), None without any.
    pub fn fixed_share(&self) -> Option<f64> {
        let (fixed, still) = (self.count(Outcome::Fixed), self.count(Outcome::StillFailing));
        (fixed + still > 0).then(|| fixed as f64 / (fixed + still) as f64)
    }

    /// The outcome of the annotation `id`, if it is compared.
    pub fn outcome_of(&self, id: u64) -> Option<Outcome> {
        self.annotated.iter().find(|r| r.id == id).map(|r| r.outcome)
    }
}

/// The rule that judges an annotation: the one that suggested it, or the one its tag names.
pub fn kind_of(a: &Annotation) -> Option<FailureKind> {
    a.suggestion.as_deref().and_then(FailureKind::from_name).or_else(|| FailureKind::from_name(&a.tag))
}

fn fires(findings: &[Suggestion], sample: &str, kind: FailureKind, range: (usize, usize)) -> bool {
    findings.iter().any(|f| f.sample == sample && f.kind == kind && f.start_frame <= range.1 && range.0 <= f.end_frame)
}

fn figures(row: &SampleReport) -> Figures {
    let e = &row.scores.errors;
    let recognised = row.recognised.as_deref().and_then(|class| {
        let scenario: crate::data::scenario::ScenarioId = row.scenario.parse().ok()?;
        Some(class == crate::recognition::class_of(scenario))
    });
    Figures { s: [e.s1, e.s2, e.s3], recognised }
}

/// Compares A with B on `annotations` (the reviewed ones of the compared samples; rejected and
/// unreviewed suggestions are left out) and on every sample both evaluated.
pub fn compare(a: &Side<'_>, b: &Side<'_>, annotations: &[Annotation], seed: u64) -> AbReport {
    let rows_a: BTreeMap<&str, &SampleReport> = a.samples.iter().map(|s| (s.name.as_str(), s)).collect();
    let rows_b: BTreeMap<&str, &SampleReport> = b.samples.iter().map(|s| (s.name.as_str(), s)).collect();
    let annotated = annotations
        .iter()
        .filter(|x| crate::targeted::counts(x) && rows_a.contains_key(x.sample.as_str()))
        .map(|x| {
            let kind = kind_of(x);
            let range = (x.start_frame, x.end_frame);
            let outcome = match kind {
                None => Outcome::ByHand,
                Some(k) => match (fires(a.findings, &x.sample, k, range), fires(b.findings, &x.sample, k, range)) {
                    (_, true) => Outcome::StillFailing,
                    (true, false) => Outcome::Fixed,
                    (false, false) => Outcome::NotFailing,
                },
            };
            AnnotatedRow {
                id: x.id,
                sample: x.sample.clone(),
                start_frame: x.start_frame,
                end_frame: x.end_frame,
                tag: x.tag.clone(),
                kind: kind.map(FailureKind::name),
                outcome,
                a: rows_a.get(x.sample.as_str()).map(|r| figures(r)),
                b: rows_b.get(x.sample.as_str()).map(|r| figures(r)),
            }
        })
        .collect();
    let newly_failing = b
        .findings
        .iter()
        .filter(|f| rows_a.contains_key(f.sample.as_str()) && !fires(a.findings, &f.sample, f.kind, (f.start_frame, f.end_frame)))
        .map(|f| NewFailure {
            sample: f.sample.clone(),
            kind: f.kind.name(),
            start_frame: f.start_frame,
            end_frame: f.end_frame,
            note: f.note.clone(),
        })
        .collect();
    let names: Vec<&str> = rows_a.keys().copied().filter(|n| rows_b.contains_key(n)).collect();
    let rates = FailureKind::ALL
        .iter()
        .filter_map(|&kind| {
            let has = |findings: &[Suggestion]| -> Vec<f64> {
                names.iter().map(|n| if findings.iter().any(|f| f.sample == *n && f.kind == kind) { 1.0 } else { 0.0 }).collect()
            };
            let (ha, hb) = (has(a.findings), has(b.findings));
            if ha.iter().chain(&hb).all(|&v| v == 0.0) {
                return None;
            }
            let mean = |v: &[f64], idx: &[usize]| idx.iter().map(|&i| v[i]).sum::<f64>() / idx.len().max(1) as f64;
            let diff: Vec<f64> = hb.iter().zip(&ha).map(|(b, a)| b - a).collect();
            let all: Vec<usize> = (0..names.len()).collect();
            let ci = stratified::<3>(&[names.len()], seed, |p| [mean(&ha, &p[0]), mean(&hb, &p[0]), mean(&diff, &p[0])]);
            Some(KindRate {
                kind: kind.name(),
                a: Share { mean: mean(&ha, &all), ci: ci[0] },
                b: Share { mean: mean(&hb, &all), ci: ci[1] },
                difference: Share { mean: mean(&diff, &all), ci: ci[2] },
            })
        })
        .collect();
    let samples = names
        .iter()
        .map(|n| SampleRow { sample: n.to_string(), scenario: rows_a[n].scenario.clone(), a: figures(rows_a[n]), b: figures(rows_b[n]) })
        .collect();
    AbReport { a: a.label.to_string(), b: b.label.to_string(), annotated, newly_failing, rates, samples }
}

fn percent(s: &Share) -> String {
    format!("{:.1} % ({:.1}–{:.1})", 100.0 * s.mean, 100.0 * s.ci[0], 100.0 * s.ci[1])
}

/// The report as markdown: the outcomes' counts, the annotated failures, the newly failing,
/// the rates per kind.
pub fn markdown(r: &AbReport) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "A: {}\nB: {}\n", r.a, r.b);
    let share = r.fixed_share().map(|s| format!(" — {:.0} % of those failing under A fixed", 100.0 * s)).unwrap_or_default();
    let _ = writeln!(
        out,
        "Annotated failures: {} fixed, {} still failing, {} not failing under either, {} judged by hand{share}; {} newly failing under B.\n",
        r.count(Outcome::Fixed),
        r.count(Outcome::StillFailing),
        r.count(Outcome::NotFailing),
        r.count(Outcome::ByHand),
        r.newly_failing.len()
    );
    if !r.annotated.is_empty() {
        out.push_str(
            "| sample | frames | tag | under B | S1+S2+S3 A | B | recognised A / B |\n| --- | --- | --- | --- | ---: | ---: | --- |\n",
        );
        let sum = |f: &Option<Figures>| f.map(|f| format!("{:.3}", f.s.iter().sum::<f64>())).unwrap_or_else(|| "–".into());
        let rec = |f: &Option<Figures>| match f.and_then(|f| f.recognised) {
            Some(true) => "yes",
            Some(false) => "no",
            None => "–",
        };
        for x in &r.annotated {
            let _ = writeln!(
                out,
                "| {} | {}–{} | {} | {} | {} | {} | {} / {} |",
                x.sample,
                x.start_frame,
                x.end_frame,
                x.tag,
                x.outcome.name(),
                sum(&x.a),
                sum(&x.b),
                rec(&x.a),
                rec(&x.b)
            );
        }
        out.push('\n');
    }
    if !r.newly_failing.is_empty() {
        out.push_str("Newly failing under B:\n\n| sample | frames | rule | measured |\n| --- | --- | --- | --- |\n");
        for f in &r.newly_failing {
            let _ = writeln!(out, "| {} | {}–{} | {} | {} |", f.sample, f.start_frame, f.end_frame, f.kind, f.note.replace('|', "\\|"));
        }
        out.push('\n');
    }
    let _ = writeln!(out, "Failures per kind over the {} samples both evaluated (share of samples, 95 % intervals):\n", r.samples.len());
    out.push_str("| rule | A | B | B − A | beyond the interval |\n| --- | ---: | ---: | ---: | --- |\n");
    for k in &r.rates {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} |",
            k.kind,
            percent(&k.a),
            percent(&k.b),
            percent(&k.difference),
            if k.changed() { "yes" } else { "no" }
        );
    }
    out
}

/// The annotated failures as CSV, one row each (then the newly failing, outcome `newly failing`).
pub fn write_csv(out: &mut dyn std::io::Write, r: &AbReport) -> std::io::Result<()> {
    use crate::annotate::csv_text;
    writeln!(out, "id,sample,start_frame,end_frame,tag,rule,outcome,a_S1,a_S2,a_S3,b_S1,b_S2,b_S3,a_recognised,b_recognised")?;
    let s = |f: &Option<Figures>, k: usize| f.map(|f| format!("{:.6}", f.s[k])).unwrap_or_default();
    let rec = |f: &Option<Figures>| f.and_then(|f| f.recognised).map(|b| b.to_string()).unwrap_or_default();
    for x in &r.annotated {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            x.id,
            csv_text(&x.sample),
            x.start_frame,
            x.end_frame,
            csv_text(&x.tag),
            x.kind.unwrap_or(""),
            x.outcome.name(),
            s(&x.a, 0),
            s(&x.a, 1),
            s(&x.a, 2),
            s(&x.b, 0),
            s(&x.b, 1),
            s(&x.b, 2),
            rec(&x.a),
            rec(&x.b)
        )?;
    }
    for f in &r.newly_failing {
        writeln!(out, ",{},{},{},,{},newly failing,,,,,,,,,", csv_text(&f.sample), f.start_frame, f.end_frame, f.kind)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finding(sample: &str, kind: FailureKind, a: usize, b: usize) -> Suggestion {
        Suggestion { sample: sample.into(), kind, start_frame: a, end_frame: b, note: "n".into() }
    }

    fn row(name: &str, s: [f64; 3], recognised: &str) -> SampleReport {
        let errors = crate::metrics::Errors { s1: s[0], s2: s[1], s3: s[2], ..Default::default() };
        let mut v = serde_json::to_value(crate::metrics::Scores { errors, key_gt: 0, key_gen: 0, jerk_gen: None, jerk_gt: None })
            .expect("scores as JSON");
        let fields = serde_json::json!({
            "name": name, "scenario": "A001", "performer": 1, "setup": 1, "split": "train", "frames": 40,
            "baselines": {}, "recognised": recognised
        });
        v.as_object_mut().expect("an object").extend(fields.as_object().expect("an object").clone());
        serde_json::from_value(v).expect("a sample row")
    }

    fn note(id: u64, sample: &str, range: (usize, usize), tag: &str, suggestion: Option<&str>) -> Annotation {
        Annotation { suggestion: suggestion.map(str::to_string), ..Annotation::new(id, sample, range, tag, 0) }
    }

    #[test]
    fn outcomes_new_failures_and_rates_are_what_a_hand_count_gives() {
        use FailureKind::*;
        // Four samples. A: P1 a stare for a bow, P2 a joint limit at 10–14, P3 a stare for a
        // bow. B: P1 fixed, P2's limit still there (12–16 overlaps), P3 still a stare, and a
        // new jerk spike in P4.
        let names = ["P1", "P2", "P3", "P4"];
        let a_found = vec![finding("P1", StareForBow, 0, 39), finding("P2", JointLimit, 10, 14), finding("P3", StareForBow, 0, 39)];
        let b_found = vec![finding("P2", JointLimit, 12, 16), finding("P3", StareForBow, 0, 39), finding("P4", JerkSpike, 5, 6)];
        let a_rows: Vec<SampleReport> = names.iter().map(|n| row(n, [0.02, 0.2, 0.1], if *n == "P1" { "stare" } else { "bow" })).collect();
        let b_rows: Vec<SampleReport> = names.iter().map(|n| row(n, [0.01, 0.1, 0.1], "bow")).collect();
        let store = vec![
            note(1, "P1", (0, 39), "stare-for-bow", Some("stare-for-bow")),
            note(2, "P2", (10, 14), "too stiff", Some("joint-limit")),
            note(3, "P3", (0, 39), "stare-for-bow", None),
            note(4, "P4", (0, 3), "looks odd", None),
            note(5, "P4", (0, 3), "suggested:jerk-spike", Some("jerk-spike")),
            note(6, "P1", (0, 3), "rejected:jerk-spike", Some("jerk-spike")),
            note(7, "Q9", (0, 3), "stare-for-bow", None),
        ];
        let r = compare(
            &Side { label: "A", findings: &a_found, samples: &a_rows },
            &Side { label: "B", findings: &b_found, samples: &b_rows },
            &store,
            1,
        );
        let outcomes: Vec<(u64, Outcome)> = r.annotated.iter().map(|x| (x.id, x.outcome)).collect();
        assert_eq!(
            outcomes,
            [(1, Outcome::Fixed), (2, Outcome::StillFailing), (3, Outcome::StillFailing), (4, Outcome::ByHand)],
            "unreviewed, rejected and other samples' annotations are left out"
        );
        assert_eq!(r.fixed_share(), Some(1.0 / 3.0));
        assert_eq!(r.newly_failing.len(), 1);
        assert_eq!((r.newly_failing[0].sample.as_str(), r.newly_failing[0].kind), ("P4", "jerk-spike"));
        let rate = |k: &str| r.rates.iter().find(|x| x.kind == k).expect("a rate");
        let stare = rate("stare-for-bow");
        assert_eq!((stare.a.mean, stare.b.mean, stare.difference.mean), (0.5, 0.25, -0.25));
        assert!(stare.difference.ci[0] <= -0.25 && -0.25 <= stare.difference.ci[1]);
        assert_eq!((rate("jerk-spike").a.mean, rate("jerk-spike").b.mean), (0.0, 0.25));
        assert!(r.rates.iter().all(|k| k.kind != "misrecognised"), "a kind found under neither is not listed");
        assert_eq!(r.samples.len(), 4);
        let d = r.samples[0].difference();
        assert!((d[0] + 0.01).abs() < 1e-12 && (d[1] + 0.1).abs() < 1e-12 && d[2].abs() < 1e-12);
        assert_eq!((r.samples[0].a.recognised, r.samples[0].b.recognised), (Some(false), Some(true)));
        let md = markdown(&r);
        assert!(md.contains("1 fixed, 2 still failing, 0 not failing under either, 1 judged by hand — 33 % of those failing under A fixed; 1 newly failing"), "{md}");
        assert!(md.contains("| stare-for-bow | 50.0 % ("), "{md}");
        let mut csv = Vec::new();
        write_csv(&mut csv, &r).expect("csv");
        let csv = String::from_utf8(csv).expect("utf-8");
        assert_eq!(csv.lines().count(), 1 + 4 + 1, "{csv}");
        assert!(
            csv.lines().nth(1).is_some_and(|l| l.starts_with("1,\"P1\",0,39,\"stare-for-bow\",stare-for-bow,fixed,0.020000,0.200000")),
            "{csv}"
        );
    }
}
