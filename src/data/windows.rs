//! Training windows (paper §3.2, SPEC §3) and the train/test split.
//!
//! At 10 Hz, the window at time t is U_t = user poses t−m+1..t (m = 15), R_t = robot pose t, and
//! the target R̄_t = robot poses t+1..t+n (n = 5); the discriminator's future window is
//! R̄_{t+l} = t+l+1..t+l+n (l = 30). Indices before the first frame repeat the first frame and
//! indices after the last repeat the last (the paper's padding). A sample of T frames has a
//! window at every t = 0..T−2: each target then holds at least one measured future pose.
//! (The paper reports 116,462 windows for 1,575 samples of 62.5 frames on average at 10 Hz —
//! more windows than frames — so its exact counting is unknown; this is our reading.)

use std::collections::BTreeMap;

use super::extraction::{Features, ROBOT_3D_DIM, USER_3D_DIM, USER_DIM};
use super::{SampleId, ScenarioId};
use crate::robot::ANGLES;

/// Sizes of a window (SPEC §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct WindowConfig {
    /// User poses per window (m).
    pub m: usize,
    /// Robot poses per target (n).
    pub n: usize,
    /// Offset of the discriminator's future window (l = n + 25).
    pub l: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig { m: 15, n: 5, l: 30 }
    }
}

/// Which user pose the network sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UserEncoding {
    /// Eq. 3: bone directions + distance (25).
    Vectors,
    /// *user-3d*: raw coordinates (27).
    Coords,
}

/// Which robot pose the network produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotEncoding {
    /// Pepper angles, clamped to the limits and scaled to [−1, 1] (10).
    Angles,
    /// *robot-3d*: bone directions in the body frame (24).
    Vectors,
}

impl UserEncoding {
    pub fn dim(self) -> usize {
        match self {
            UserEncoding::Vectors => USER_DIM,
            UserEncoding::Coords => USER_3D_DIM,
        }
    }
}

impl RobotEncoding {
    /// A generated pose as closed-loop generation feeds it back to the decoder: angles
    /// clamped into the scaled limits (the pose the robot can take), bone vectors as they are.
    pub fn feed_back(self, pose: &mut [f32]) {
        if self == RobotEncoding::Angles {
            pose.iter_mut().for_each(|v| *v = v.clamp(-1.0, 1.0));
        }
    }

    pub fn dim(self) -> usize {
        match self {
            RobotEncoding::Angles => ANGLES,
            RobotEncoding::Vectors => ROBOT_3D_DIM,
        }
    }
}

/// One sample's poses as flat rows in the chosen encodings, ready to cut windows from.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub id: SampleId,
    pub len: usize,
    pub user_dim: usize,
    pub robot_dim: usize,
    user: Vec<f32>,
    robot: Vec<f32>,
}

impl Series {
    pub fn new(f: &Features, user: UserEncoding, robot: RobotEncoding) -> Series {
        let user_rows: Vec<f32> = match user {
            UserEncoding::Vectors => f.user.iter().flatten().copied().collect(),
            UserEncoding::Coords => f.user_3d.iter().flatten().copied().collect(),
        };
        let robot_rows: Vec<f32> = match robot {
            RobotEncoding::Angles => f.robot.iter().flat_map(|a| a.clamped().scaled()).collect(),
            RobotEncoding::Vectors => f.robot_3d.iter().flatten().copied().collect(),
        };
        Series { id: f.id, len: f.len(), user_dim: user.dim(), robot_dim: robot.dim(), user: user_rows, robot: robot_rows }
    }

    fn clamp(&self, t: isize) -> usize {
        t.clamp(0, self.len as isize - 1) as usize
    }

    /// The user pose at t (padded at both ends).
    pub fn user_at(&self, t: isize) -> &[f32] {
        let i = self.clamp(t);
        &self.user[i * self.user_dim..(i + 1) * self.user_dim]
    }

    /// The robot pose at t (padded at both ends).
    pub fn robot_at(&self, t: isize) -> &[f32] {
        let i = self.clamp(t);
        &self.robot[i * self.robot_dim..(i + 1) * self.robot_dim]
    }

    /// Appends U_t = user poses t−m+1..=t.
    pub fn push_user_window(&self, t: usize, m: usize, out: &mut Vec<f32>) {
        for k in 0..m {
            out.extend_from_slice(self.user_at(t as isize + 1 - m as isize + k as isize));
        }
    }

    /// Appends the robot poses t+offset+1 ..= t+offset+n (R̄_t for offset 0, R̄_{t+l} for l).
    pub fn push_robot_window(&self, t: usize, offset: usize, n: usize, out: &mut Vec<f32>) {
        for k in 1..=n {
            out.extend_from_slice(self.robot_at((t + offset + k) as isize));
        }
    }

    /// Number of windows of this sample.
    pub fn windows(&self) -> usize {
        window_count(self.len)
    }
}

/// Windows of a sample of `frames` frames at 10 Hz: t = 0..frames−2.
pub fn window_count(frames: usize) -> usize {
    frames.saturating_sub(1)
}

/// Which side of the split a sample is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SplitSide {
    Train,
    /// Held out from training for choosing the epoch (model selection); never evaluated by
    /// default, so the test and benchmark figures are not flattered by the choice.
    Validation,
    Test,
}

impl SplitSide {
    pub fn name(self) -> &'static str {
        match self {
            SplitSide::Train => "train",
            SplitSide::Validation => "validation",
            SplitSide::Test => "test",
        }
    }
}

/// Performers per cohort of the split: a set that grows by whole cohorts keeps the sides its
/// first cohorts had (the embedded set's first 20 performers are the 20-per-scenario set of
/// earlier versions, with the same 14 test samples).
pub const SPLIT_COHORT: u16 = 20;

/// The shares of [`split_by_identity`]: the paper's 90/10 test split, and a validation side of
/// the same size taken from what would otherwise be training.
pub const TEST_SHARE: f64 = 0.1;
pub const VALIDATION_SHARE: f64 = 0.1;

/// The split by sample identity: all samples of one performer × scenario go to the same side.
/// Within each scenario, the performers are taken in cohorts by number (P001–P020, P021–P040,
/// …); of each cohort's n, round(share × n) go to the test side (at least one when it has two
/// or more), then as many by the validation share to the validation side, chosen by a fixed
/// hash of the identity — so a sample's side depends only on its performer, scenario and
/// cohort, not on which other samples are present.
pub fn split_by_identity(ids: &[SampleId], test_share: f64, validation_share: f64) -> Vec<SplitSide> {
    let mut groups: BTreeMap<(ScenarioId, u16), Vec<u16>> = BTreeMap::new();
    for id in ids {
        let g = groups.entry((id.scenario, (id.performer.max(1) - 1) / SPLIT_COHORT)).or_default();
        if !g.contains(&id.performer) {
            g.push(id.performer);
        }
    }
    let share = |s: f64, n: usize| {
        let k = (s * n as f64).round() as usize;
        if k == 0 && n >= 2 && s > 0.0 { 1 } else { k }
    };
    let mut sides: BTreeMap<(ScenarioId, u16), SplitSide> = BTreeMap::new();
    for ((scenario, _), mut performers) in groups {
        performers.sort_by_key(|&p| (identity_hash(scenario, p), p));
        let n = performers.len();
        let test = share(test_share, n).min(n);
        let validation = share(validation_share, n).min(n - test);
        for (rank, &p) in performers.iter().enumerate() {
            let side = if rank < test {
                SplitSide::Test
            } else if rank < test + validation && n - test - validation >= 1 {
                SplitSide::Validation
            } else {
                SplitSide::Train
            };
            sides.insert((scenario, p), side);
        }
    }
    ids.iter().map(|id| sides[&(id.scenario, id.performer)]).collect()
}

fn identity_hash(scenario: ScenarioId, performer: u16) -> u64 {
    crate::rng::Rng::derive(0x5EED_5917, &[scenario.0 as u64, performer as u64]).next_u64()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PepperAngles;

    fn features(len: usize) -> Features {
        Features {
            id: SampleId { performer: 1, scenario: ScenarioId(5), setup: 1 },
            frames_30hz: len * 3,
            user: (0..len).map(|t| [t as f32; USER_DIM]).collect(),
            user_3d: (0..len).map(|t| [t as f32; USER_3D_DIM]).collect(),
            robot: (0..len).map(|t| PepperAngles([0.01 * t as f64; ANGLES])).collect(),
            robot_3d: (0..len).map(|t| [t as f32; ROBOT_3D_DIM]).collect(),
            user_tracked: vec![true; len],
            robot_tracked: vec![true; len],
        }
    }

    #[test]
    fn first_window_repeats_the_first_frame() {
        let s = Series::new(&features(20), UserEncoding::Vectors, RobotEncoding::Vectors);
        let mut u = Vec::new();
        s.push_user_window(0, 15, &mut u);
        assert_eq!(u.len(), 15 * USER_DIM);
        assert!(u.iter().all(|&v| v == 0.0));
        u.clear();
        s.push_user_window(16, 15, &mut u);
        assert_eq!(u[0], 2.0);
        assert_eq!(u[u.len() - 1], 16.0);
    }

    #[test]
    fn future_windows_repeat_the_last_frame() {
        let s = Series::new(&features(20), UserEncoding::Vectors, RobotEncoding::Vectors);
        let mut r = Vec::new();
        s.push_robot_window(3, 0, 5, &mut r);
        let firsts: Vec<f32> = r.chunks(ROBOT_3D_DIM).map(|c| c[0]).collect();
        assert_eq!(firsts, [4.0, 5.0, 6.0, 7.0, 8.0]);
        r.clear();
        s.push_robot_window(3, 30, 5, &mut r);
        assert!(r.iter().all(|&v| v == 19.0));
        assert_eq!(s.windows(), 19);
    }

    #[test]
    fn angle_encoding_is_clamped_and_scaled() {
        let mut f = features(3);
        f.robot[0] = PepperAngles([9.0; ANGLES]);
        let s = Series::new(&f, UserEncoding::Coords, RobotEncoding::Angles);
        assert_eq!(s.user_dim, USER_3D_DIM);
        assert!(s.robot_at(0).iter().all(|&v| (v - 1.0).abs() < 1e-6));
        for t in 0..3 {
            assert!(s.robot_at(t).iter().all(|v| (-1.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn split_keeps_performer_and_scenario_on_one_side() {
        let mut ids = Vec::new();
        for scenario in [1u16, 5, 8] {
            for performer in 1..=20u16 {
                for setup in 1..=3u16 {
                    ids.push(SampleId { performer, scenario: ScenarioId(scenario), setup });
                }
            }
        }
        let sides = split_by_identity(&ids, 0.1, 0.1);
        let mut seen: BTreeMap<(u16, u16), SplitSide> = BTreeMap::new();
        for (id, side) in ids.iter().zip(&sides) {
            let prev = seen.insert((id.scenario.0, id.performer), *side);
            assert!(prev.is_none() || prev == Some(*side));
        }
        let count = |want| sides.iter().filter(|s| **s == want).count();
        assert_eq!(count(SplitSide::Test), 3 * 2 * 3, "two of twenty performers per scenario, three setups each");
        assert_eq!(count(SplitSide::Validation), 3 * 2 * 3);
        // Adding other samples does not move these.
        let mut more = ids.clone();
        more.push(SampleId { performer: 99, scenario: ScenarioId(2), setup: 1 });
        assert_eq!(&split_by_identity(&more, 0.1, 0.1)[..ids.len()], &sides[..]);
    }

    #[test]
    fn a_set_grown_by_cohorts_keeps_its_test_side_and_without_validation_it_is_the_old_split() {
        let ids = |performers: u16| -> Vec<SampleId> {
            [1u16, 2, 5, 6, 8, 10, 11]
                .into_iter()
                .flat_map(|s| (1..=performers).map(move |p| SampleId { performer: p, scenario: ScenarioId(s), setup: 1 }))
                .collect()
        };
        let (small, large) = (ids(20), ids(60));
        let (a, b) = (split_by_identity(&small, 0.1, 0.1), split_by_identity(&large, 0.1, 0.1));
        let side_of = |ids: &[SampleId], sides: &[SplitSide], id: SampleId| sides[ids.iter().position(|&x| x == id).unwrap()];
        for (&id, &side) in small.iter().zip(&a) {
            assert_eq!(side_of(&large, &b, id), side, "{id}");
        }
        // The test side of the first cohort is what a split without validation sends to test.
        let old = split_by_identity(&small, 0.1, 0.0);
        for ((&id, &new), &was) in small.iter().zip(&a).zip(&old) {
            assert_eq!(new == SplitSide::Test, was == SplitSide::Test, "{id}");
            assert_ne!(was, SplitSide::Validation);
        }
        // Every scenario of the large set: 2 + 2 + 2 test, as many validation, the rest train.
        for s in [1u16, 2, 5, 6, 8, 10, 11] {
            let of = |want| large.iter().zip(&b).filter(|(id, side)| id.scenario.0 == s && **side == want).count();
            assert_eq!((of(SplitSide::Test), of(SplitSide::Validation), of(SplitSide::Train)), (6, 6, 48), "A{s:03}");
        }
        // A scenario of one performer keeps it for training.
        let one = [SampleId { performer: 3, scenario: ScenarioId(1), setup: 1 }];
        assert_eq!(split_by_identity(&one, 0.1, 0.1), vec![SplitSide::Train]);
    }
}
