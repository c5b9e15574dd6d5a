//! Fine-tuning from annotated failures (`behave train --init CKPT --annotations`): the ranges a
//! fine-tune weights, which training windows overlap them, and what the new checkpoint records
//! of where it came from.

use serde::{Deserialize, Serialize};

/// One annotated range a fine-tune learned from (a copy: the store may change later).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AnnotatedRange {
    /// The annotation's id in its store.
    pub id: u64,
    pub sample: String,
    /// First and last frame (10 Hz), inclusive.
    pub start_frame: usize,
    pub end_frame: usize,
    pub tag: String,
}

/// Where a fine-tuned checkpoint came from: recorded in its header and shown by `behave view`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FineTune {
    /// The checkpoint it started from, as given, and that checkpoint's epoch.
    pub checkpoint: String,
    pub checkpoint_epoch: usize,
    /// The annotation store, and the tag the ranges were chosen by (None: every reviewed tag).
    pub store: String,
    pub tag: Option<String>,
    /// The ranges whose windows were weighted ([`super::TrainConfig::annotation_repeats`]).
    pub ranges: Vec<AnnotatedRange>,
}

impl FineTune {
    /// Whether robot frames `first..=last` of `sample` overlap one of the ranges.
    pub fn overlaps(&self, sample: &str, first: usize, last: usize) -> bool {
        self.ranges.iter().any(|r| r.sample == sample && r.start_frame <= last && first <= r.end_frame)
    }

    /// One line: what it was fine-tuned from.
    pub fn describe(&self) -> String {
        let samples: std::collections::BTreeSet<&str> = self.ranges.iter().map(|r| r.sample.as_str()).collect();
        format!(
            "fine-tuned from {} (epoch {}) on {} annotated range{} of {} sample{}{} in {}",
            self.checkpoint,
            self.checkpoint_epoch,
            self.ranges.len(),
            if self.ranges.len() == 1 { "" } else { "s" },
            samples.len(),
            if samples.len() == 1 { "" } else { "s" },
            self.tag.as_ref().map(|t| format!(" tagged `{t}`")).unwrap_or_default(),
            self.store
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(sample: &str, a: usize, b: usize) -> AnnotatedRange {
        AnnotatedRange { id: 1, sample: sample.into(), start_frame: a, end_frame: b, tag: "t".into() }
    }

    #[test]
    fn a_window_overlaps_a_range_when_they_share_a_frame() {
        let f = FineTune { checkpoint: "c".into(), checkpoint_epoch: 3, store: "s".into(), tag: None, ranges: vec![range("P1", 10, 20)] };
        // Every window span against the range, by brute force over frames.
        for first in 0..30 {
            for last in first..35 {
                let shared = (first..=last).any(|t| (10..=20).contains(&t));
                assert_eq!(f.overlaps("P1", first, last), shared, "{first}..={last}");
                assert!(!f.overlaps("P2", first, last), "another sample never overlaps");
            }
        }
        assert!(f.describe().contains("1 annotated range of 1 sample in s"), "{}", f.describe());
    }
}
