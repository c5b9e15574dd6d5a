//! Targeted evaluation: the figures on annotated ranges only, per tag, beside the same figures
//! on the rest of the data (`behave eval --annotated`). A range is scored on its own frames —
//! S1 (the position RMSE), the angles' RMSE and the share of frames outside the limits — and
//! its sample's recognition; the rest is every evaluated sample without an annotation of that
//! tag, whole. Intervals are 95 % bootstrap intervals over the items (ranges, or samples).

use std::collections::BTreeMap;

use crate::annotate::Annotation;
use crate::interval::{Interval, stratified};

/// Why a targeted evaluation cannot be made (one line).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TargetError {
    #[error("{store}: none of its {count} annotations is of a sample of {dataset} (the annotations of another dataset?)")]
    OtherDataset { store: String, count: usize, dataset: String },
    #[error("{store}: no annotation is tagged `{tag}` (its tags: {tags})")]
    NoSuchTag { store: String, tag: String, tags: String },
    #[error("{store}: no reviewed annotations (rejected and unreviewed suggestions are left out)")]
    Empty { store: String },
}

/// One scored item: a range, or a whole sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Item {
    pub s1: f64,
    pub angle_rmse: f64,
    pub limit_share: f64,
    /// Its sample's generated behaviour is recognised as the scenario's (None: no recognition).
    pub recognised: Option<bool>,
}

/// The mean of some items and its interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Figure {
    pub mean: f64,
    pub ci: Interval,
}

/// A group's figures: annotated ranges of one tag, or the rest.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Figures {
    /// Ranges (annotated) or samples (rest), and the samples they are of.
    pub items: usize,
    pub samples: usize,
    #[serde(rename = "S1")]
    pub s1: Figure,
    pub angle_rmse: Figure,
    pub limit_share: Figure,
    /// Share of the group's samples recognised as their scenario's behaviour.
    pub recognised: Option<Figure>,
}

/// One tag's annotated ranges beside the rest.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TagReport {
    pub tag: String,
    pub annotated: Figures,
    pub rest: Figures,
}

/// One evaluated sample, as the targeted evaluation reads it.
pub struct Scored<'a> {
    pub name: &'a str,
    pub ground_truth: &'a crate::generate::Behaviour,
    pub generated: &'a crate::generate::Behaviour,
    pub recognised: Option<bool>,
}

/// The figures of `frames` (clipped to the behaviours) of one sample.
pub fn score_range(s: &Scored<'_>, frames: (usize, usize)) -> Option<Item> {
    let n = s.ground_truth.positions.len().min(s.generated.positions.len());
    if n == 0 || frames.0 >= n {
        return None;
    }
    let (a, b) = (frames.0, frames.1.min(n - 1));
    let gt = &s.ground_truth;
    let g = &s.generated;
    let s1 = crate::metrics::s1(&gt.positions[a..=b], &g.positions[a..=b]).ok()?;
    let angle_rmse = crate::metrics::angle_rmse(&gt.angles[a..=b], &g.angles[a..=b]);
    let outside = g.outside_limits.get(a..=b).map_or(0, |o| o.iter().filter(|x| **x).count());
    Some(Item { s1, angle_rmse, limit_share: outside as f64 / (b - a + 1) as f64, recognised: s.recognised })
}

/// The share of `true`, with its interval (None for none).
pub(crate) fn share(flags: &[bool], seed: u64) -> Option<Figure> {
    let known: Vec<f64> = flags.iter().map(|&r| if r { 1.0 } else { 0.0 }).collect();
    (!known.is_empty()).then(|| {
        let m = |idx: &[usize]| idx.iter().map(|&i| known[i]).sum::<f64>() / idx.len().max(1) as f64;
        let [ci] = stratified::<1>(&[known.len()], seed, |p| [m(&p[0])]);
        Figure { mean: known.iter().sum::<f64>() / known.len() as f64, ci }
    })
}

fn figures(items: &[Item], samples: usize, seed: u64) -> Figures {
    let mean = |idx: &[usize], f: &dyn Fn(&Item) -> f64| idx.iter().map(|&i| f(&items[i])).sum::<f64>() / idx.len().max(1) as f64;
    let all: Vec<usize> = (0..items.len()).collect();
    let fields: [&dyn Fn(&Item) -> f64; 3] = [&|i| i.s1, &|i| i.angle_rmse, &|i| i.limit_share];
    let ci = stratified::<3>(&[items.len()], seed, |p| std::array::from_fn(|k| mean(&p[0], fields[k])));
    let fig = |k: usize| Figure { mean: if items.is_empty() { f64::NAN } else { mean(&all, fields[k]) }, ci: ci[k] };
    let recognised = share(&items.iter().filter_map(|i| i.recognised).collect::<Vec<_>>(), seed);
    Figures { items: items.len(), samples, s1: fig(0), angle_rmse: fig(1), limit_share: fig(2), recognised }
}

/// Rejected and unreviewed suggestions are not annotations yet.
pub(crate) fn counts(a: &Annotation) -> bool {
    !a.is_suggested() && !a.is_rejected()
}

/// The tags to report (only `tag`, if given) of the annotations of the samples `names`, or why
/// there is nothing to score: no annotations, another dataset's, a tag none has.
pub fn check<'a>(
    names: &[&str],
    annotations: &'a [Annotation],
    tag: Option<&str>,
    store: &str,
    dataset: &str,
) -> Result<Vec<&'a str>, TargetError> {
    let counted: Vec<&Annotation> = annotations.iter().filter(|a| counts(a)).collect();
    if counted.is_empty() {
        return Err(TargetError::Empty { store: store.to_string() });
    }
    let ours: Vec<&Annotation> = counted.iter().copied().filter(|a| names.contains(&a.sample.as_str())).collect();
    if ours.is_empty() {
        return Err(TargetError::OtherDataset { store: store.to_string(), count: counted.len(), dataset: dataset.to_string() });
    }
    let mut tags: Vec<&str> = ours.iter().map(|a| a.tag.as_str()).collect();
    tags.sort();
    tags.dedup();
    match tag {
        Some(t) if !tags.contains(&t) => {
            Err(TargetError::NoSuchTag { store: store.to_string(), tag: t.to_string(), tags: tags.join(", ") })
        }
        Some(t) => Ok(tags.into_iter().filter(|x| *x == t).collect()),
        None => Ok(tags),
    }
}

/// The reviewed annotations of the samples `names` (of tag `tag`, if given), for a fine-tune
/// from them; refused as [`check`] refuses.
pub fn chosen<'a>(
    names: &[&str],
    annotations: &'a [Annotation],
    tag: Option<&str>,
    store: &str,
    dataset: &str,
) -> Result<Vec<&'a Annotation>, TargetError> {
    let tags = check(names, annotations, tag, store, dataset)?;
    Ok(annotations.iter().filter(|a| counts(a) && names.contains(&a.sample.as_str()) && tags.contains(&a.tag.as_str())).collect())
}

/// Per tag (only `tag`, if given): its ranges' figures beside the rest's; `store` names the
/// file in errors.
pub fn report(
    samples: &[Scored<'_>],
    annotations: &[Annotation],
    tag: Option<&str>,
    store: &str,
    dataset: &str,
    seed: u64,
) -> Result<Vec<TagReport>, TargetError> {
    let by_name: BTreeMap<&str, &Scored<'_>> = samples.iter().map(|s| (s.name, s)).collect();
    let names: Vec<&str> = by_name.keys().copied().collect();
    let tags = check(&names, annotations, tag, store, dataset)?;
    let ours: Vec<&Annotation> = annotations.iter().filter(|a| counts(a) && by_name.contains_key(a.sample.as_str())).collect();
    Ok(tags
        .into_iter()
        .map(|t| {
            let mine: Vec<&Annotation> = ours.iter().copied().filter(|a| a.tag == t).collect();
            let items: Vec<Item> =
                mine.iter().filter_map(|a| score_range(by_name[a.sample.as_str()], (a.start_frame, a.end_frame))).collect();
            let mut names: Vec<&str> = mine.iter().map(|a| a.sample.as_str()).collect();
            names.sort();
            names.dedup();
            // Recognition counts each annotated sample once.
            let mut annotated = figures(&items, names.len(), seed);
            let once: Vec<bool> = names.iter().filter_map(|n| by_name[n].recognised).collect();
            annotated.recognised = share(&once, seed);
            let rest: Vec<Item> =
                samples.iter().filter(|s| !names.contains(&s.name)).filter_map(|s| score_range(s, (0, usize::MAX))).collect();
            let rest_samples = rest.len();
            TagReport { tag: t.to_string(), annotated, rest: figures(&rest, rest_samples, seed) }
        })
        .collect())
}

/// [`report`] for an evaluation of `dataset` (its first draws; recognition where the evaluation
/// has it).
pub fn report_for(
    ev: &crate::eval::Evaluation,
    dataset: &crate::data::Dataset,
    annotations: &[Annotation],
    tag: Option<&str>,
    store: &str,
    seed: u64,
) -> Result<Vec<TagReport>, TargetError> {
    let names: Vec<String> = ev.results.iter().map(|r| dataset.samples[r.index].id.to_string()).collect();
    let scored: Vec<Scored<'_>> = ev
        .results
        .iter()
        .zip(&names)
        .enumerate()
        .map(|(k, (r, name))| {
            let due = crate::recognition::class_of(dataset.samples[r.index].id.scenario);
            let row = ev.row(k, name);
            Scored {
                name,
                ground_truth: &r.ground_truth,
                generated: &r.generated,
                recognised: row.and_then(|s| s.recognised.as_ref()).map(|c| *c == due),
            }
        })
        .collect();
    report(&scored, annotations, tag, store, &dataset.describe(), seed)
}

/// The report as a markdown table.
pub fn markdown(reports: &[TagReport]) -> String {
    let f = |x: &Figure, digits: usize| {
        if x.mean.is_nan() { "—".to_string() } else { format!("{:.d$} [{:.d$}, {:.d$}]", x.mean, x.ci[0], x.ci[1], d = digits) }
    };
    let pct = |x: &Option<Figure>| {
        x.as_ref().map_or("—".to_string(), |x| format!("{:.0} % [{:.0}, {:.0}]", 100.0 * x.mean, 100.0 * x.ci[0], 100.0 * x.ci[1]))
    };
    let mut out = String::from(
        "| tag | scored on | items | samples | S1 (m) | angle RMSE (rad) | outside limits | recognised |\n| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for r in reports {
        for (on, g) in [("annotated ranges", &r.annotated), ("the rest (whole samples)", &r.rest)] {
            out += &format!(
                "| {} | {on} | {} | {} | {} | {} | {} | {} |\n",
                r.tag.replace('|', "\\|"),
                g.items,
                g.samples,
                f(&g.s1, 3),
                f(&g.angle_rmse, 3),
                f(&g.limit_share, 3),
                pct(&g.recognised)
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::Behaviour;
    use crate::robot::{PepperAngles, PepperJoint};

    fn behaviour(offset: f64) -> Behaviour {
        Behaviour::from_raw_angles((0..20).map(|i| {
            let mut a = PepperAngles::REST;
            a.set(PepperJoint::RShoulderPitch, 1.58 - 0.05 * i as f64 + if i >= 10 { offset } else { 0.0 });
            a
        }))
    }

    fn note(sample: &str, range: (usize, usize), tag: &str) -> Annotation {
        Annotation::new(range.0 as u64 + 1, sample, range, tag, 0)
    }

    #[test]
    fn a_range_is_scored_on_its_own_frames_as_a_hand_computation_gives() {
        // The generated arm is 0.2 rad off from frame 10 on; the range 10..=14 sees only that.
        let (gt, gen_) = (behaviour(0.0), behaviour(0.2));
        let s = Scored { name: "P001A005S001", ground_truth: &gt, generated: &gen_, recognised: Some(false) };
        let item = score_range(&s, (10, 14)).unwrap();
        // By hand: the angles' RMSE over five frames of ten angles, one of them 0.2 off.
        assert!((item.angle_rmse - (0.2f64.powi(2) / 10.0).sqrt()).abs() < 1e-9, "{}", item.angle_rmse);
        // S1 by hand from the positions.
        let mut sum = 0.0;
        for i in 10..=14 {
            for (p, q) in gt.positions[i].0.iter().zip(&gen_.positions[i].0) {
                sum += (*p - *q).length_squared();
            }
        }
        assert!((item.s1 - (sum / (5.0 * 27.0)).sqrt()).abs() < 1e-12);
        // The range before the offset: nothing off; a range past the end is clipped.
        assert_eq!(score_range(&s, (0, 9)).unwrap().s1, 0.0);
        assert_eq!(score_range(&s, (15, 99)).unwrap().angle_rmse, item.angle_rmse);
        assert!(score_range(&s, (25, 30)).is_none());
    }

    #[test]
    fn tags_are_reported_beside_the_rest_and_bad_stores_are_refused() {
        let (gt, off, same) = (behaviour(0.0), behaviour(0.2), behaviour(0.0));
        let samples = [
            Scored { name: "P001A005S001", ground_truth: &gt, generated: &off, recognised: Some(false) },
            Scored { name: "P002A005S001", ground_truth: &gt, generated: &same, recognised: Some(true) },
            Scored { name: "P003A005S001", ground_truth: &gt, generated: &same, recognised: Some(true) },
        ];
        let notes = [note("P001A005S001", (10, 14), "too late"), note("P001A005S001", (15, 19), "too late")];
        let r = report(&samples, &notes, None, "a.json", "few", 1).unwrap();
        assert_eq!(r.len(), 1);
        let (a, rest) = (&r[0].annotated, &r[0].rest);
        assert_eq!((a.items, a.samples, rest.items, rest.samples), (2, 1, 2, 2));
        assert!((a.angle_rmse.mean - (0.2f64.powi(2) / 10.0).sqrt()).abs() < 1e-9);
        assert_eq!(rest.angle_rmse.mean, 0.0);
        assert_eq!(a.recognised.unwrap().mean, 0.0, "the annotated sample, counted once");
        assert_eq!(rest.recognised.unwrap().mean, 1.0);
        assert!(a.s1.ci[0] <= a.s1.mean && a.s1.mean <= a.s1.ci[1]);
        let md = markdown(&r);
        assert!(md.contains("| too late | annotated ranges | 2 | 1 |"), "{md}");
        // A tag nothing has, another dataset's store, only suggestions: one line each.
        assert!(matches!(report(&samples, &notes, Some("jitter"), "a.json", "few", 1), Err(TargetError::NoSuchTag { .. })));
        let other = [note("P900A001S001", (0, 3), "other")];
        let e = report(&samples, &other, None, "a.json", "few", 1).unwrap_err();
        assert!(e.to_string().contains("another dataset"), "{e}");
        let mut suggested = note("P001A005S001", (0, 3), "suggested:jerk-spike");
        assert!(matches!(report(&samples, &[suggested.clone()], None, "a.json", "few", 1), Err(TargetError::Empty { .. })));
        suggested.tag = "jerk-spike".into();
        assert_eq!(report(&samples, &[suggested], None, "a.json", "few", 1).unwrap()[0].tag, "jerk-spike");
    }
}
