//! Training data extraction (paper §3.2–3.4): the user pose from C001, the robot pose from C002,
//! downsampled from the Kinect's 30 Hz to the model's 10 Hz.
//!
//! The user pose (25 values, Eq. 3) is eight unit bone vectors and the torso's distance from the
//! camera over 5 m, in the C001 camera frame as recorded; the *user-3d* variant is the raw 27
//! coordinates. The robot pose is the ten Pepper angles of the responder (see
//! [`crate::robot::kinematics`]), or for *robot-3d* its eight bone vectors in its body frame.
//!
//! Untracked frames (empty slot, or any of the nine joints at the origin) are `None` per frame;
//! in [`Features`] they hold the last tracked pose (the first tracked pose before it), and the
//! `*_tracked` flags say which frames were measured.

use super::format::JointFile;
use super::{Camera, RESPONDER_SLOT, Sample, SampleId, USER_SLOT};
use crate::robot::PepperAngles;
use crate::robot::kinematics::{BodyFrame, UpperBody, flatten, robot_vectors};

/// The Kinect's frame rate.
pub const SOURCE_HZ: usize = 30;
/// The model's frame rate.
pub const MODEL_HZ: usize = 10;
/// Keep every third frame (t1, t4, t7, …).
pub const DOWNSAMPLE: usize = SOURCE_HZ / MODEL_HZ;
/// d_max of Eq. 3: the largest torso distance in the dataset.
pub const DISTANCE_MAX_M: f64 = 5.0;

pub const USER_DIM: usize = 25;
pub const USER_3D_DIM: usize = 27;
pub const ROBOT_3D_DIM: usize = 24;

/// Two views of one sample may differ by a few frames (use the shortest); a view shorter than
/// this share of the other is not the same recording.
const MIN_VIEW_OVERLAP: f64 = 0.5;

/// Why a sample's poses cannot be extracted. Each message names the file.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExtractError {
    #[error("{file}: has no frames")]
    NoFrames { file: String },
    #[error("{file}: the {who} (body slot {slot}) is never tracked (no frame has all nine upper-body joints)")]
    NeverTracked { file: String, who: &'static str, slot: usize },
    #[error(
        "{file}: has {frames} frames but {other} has {other_frames}: the views do not cover the same recording (frame {frames} onward is missing)"
    )]
    FrameCounts { file: String, frames: usize, other: String, other_frames: usize },
}

/// The user pose of Eq. 3 (camera frame): eight unit bone vectors and d = ‖torso‖ / 5 m.
pub fn user_pose(ub: &UpperBody) -> [f32; USER_DIM] {
    let v = flatten(&ub.bone_directions());
    let mut out = [0.0f32; USER_DIM];
    out[..24].copy_from_slice(&v);
    out[24] = (ub.get(crate::robot::kinematics::PaperJoint::Torso).length() / DISTANCE_MAX_M) as f32;
    out
}

/// The *user-3d* pose: the nine joints' raw camera coordinates.
pub fn user_coords(ub: &UpperBody) -> [f32; USER_3D_DIM] {
    let mut out = [0.0f32; USER_3D_DIM];
    for (i, p) in ub.0.iter().enumerate() {
        out[3 * i] = p.x as f32;
        out[3 * i + 1] = p.y as f32;
        out[3 * i + 2] = p.z as f32;
    }
    out
}

/// The nine upper-body joints of one slot, per frame (`None` where untracked).
pub fn track(file: &JointFile, slot: usize) -> Vec<Option<UpperBody>> {
    file.frames.iter().map(|f| f.body(slot).and_then(UpperBody::from_body)).collect()
}

/// The responder's body frame: fixed at its first tracked frame.
pub fn first_body_frame(track: &[Option<UpperBody>]) -> Option<BodyFrame> {
    track.iter().flatten().next().map(BodyFrame::from_upper_body)
}

/// User poses per frame at the file's rate (`behave features --user`).
pub fn user_poses(file: &JointFile, slot: usize) -> Vec<Option<[f32; USER_DIM]>> {
    track(file, slot).iter().map(|ub| ub.as_ref().map(user_pose)).collect()
}

/// Unclamped robot angles per frame at the file's rate (`behave features --robot`), in the body
/// frame of the first tracked frame; `None` when the body is never tracked.
pub fn robot_angles(file: &JointFile, slot: usize) -> Option<Vec<Option<PepperAngles>>> {
    let tr = track(file, slot);
    let frame = first_body_frame(&tr)?;
    Some(tr.iter().map(|ub| ub.as_ref().map(|ub| PepperAngles::from_upper_body(ub, &frame))).collect())
}

/// One sample's poses at 10 Hz, every representation the variants use.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    pub id: SampleId,
    /// Frames at the Kinect's rate used (the shorter of C001 and C002).
    pub frames_30hz: usize,
    pub user: Vec<[f32; USER_DIM]>,
    pub user_3d: Vec<[f32; USER_3D_DIM]>,
    /// Unclamped; the training target is `.clamped()`.
    pub robot: Vec<PepperAngles>,
    pub robot_3d: Vec<[f32; ROBOT_3D_DIM]>,
    pub user_tracked: Vec<bool>,
    pub robot_tracked: Vec<bool>,
}

impl Features {
    /// Frames at 10 Hz.
    pub fn len(&self) -> usize {
        self.robot.len()
    }

    /// Which recording this is: its name and a checksum of its user poses and robot angles
    /// (two synthetic sets of different seeds share names and nothing else), e.g.
    /// `P001A005S001:3fa2c901`. What a checkpoint records of its training samples.
    pub fn recording_key(&self) -> String {
        let mut crc = crc32fast::Hasher::new();
        for u in &self.user {
            for v in u {
                crc.update(&v.to_le_bytes());
            }
        }
        for a in &self.robot {
            for v in a.scaled() {
                crc.update(&v.to_le_bytes());
            }
        }
        format!("{}:{:08x}", self.id, crc.finalize())
    }

    pub fn is_empty(&self) -> bool {
        self.robot.is_empty()
    }

    pub fn extract(sample: &Sample) -> Result<Features, ExtractError> {
        let (n1, n2) = (sample.c001.frames.len(), sample.c002.frames.len());
        for (cam, n) in [(Camera::C001, n1), (Camera::C002, n2)] {
            if n == 0 {
                return Err(ExtractError::NoFrames { file: sample.source(cam).to_string() });
            }
        }
        let frames = n1.min(n2);
        if (frames as f64) < MIN_VIEW_OVERLAP * n1.max(n2) as f64 {
            let (short, long) = if n1 < n2 { (Camera::C001, Camera::C002) } else { (Camera::C002, Camera::C001) };
            return Err(ExtractError::FrameCounts {
                file: sample.source(short).to_string(),
                frames,
                other: sample.source(long).to_string(),
                other_frames: n1.max(n2),
            });
        }
        let user_track = track(&sample.c001, USER_SLOT);
        let robot_track = track(&sample.c002, RESPONDER_SLOT);
        let never = |cam: Camera, who, slot| ExtractError::NeverTracked { file: sample.source(cam).to_string(), who, slot };
        let body_frame = first_body_frame(&robot_track[..frames]).ok_or_else(|| never(Camera::C002, "responder", RESPONDER_SLOT))?;
        if user_track[..frames].iter().all(Option::is_none) {
            return Err(never(Camera::C001, "user", USER_SLOT));
        }
        let picks: Vec<usize> = (0..frames).step_by(DOWNSAMPLE).collect();
        let user_held = hold(picks.iter().map(|&i| user_track[i]));
        let robot_held = hold(picks.iter().map(|&i| robot_track[i]));
        Ok(Features {
            id: sample.id,
            frames_30hz: frames,
            user: user_held.iter().map(|(ub, _)| user_pose(ub)).collect(),
            user_3d: user_held.iter().map(|(ub, _)| user_coords(ub)).collect(),
            robot: robot_held.iter().map(|(ub, _)| PepperAngles::from_upper_body(ub, &body_frame)).collect(),
            robot_3d: robot_held.iter().map(|(ub, _)| robot_vectors(ub, &body_frame)).collect(),
            user_tracked: user_held.iter().map(|(_, t)| *t).collect(),
            robot_tracked: robot_held.iter().map(|(_, t)| *t).collect(),
        })
    }
}

impl Features {
    /// The user's side of an interaction alone (generation from a C001 file without its
    /// responder): user poses from `slot` of `file`, and `robot_start` — the robot's pose before
    /// the interaction — at every robot frame (only the first is read, as the seed).
    pub fn user_only(
        file: &JointFile,
        source: &str,
        slot: usize,
        id: SampleId,
        robot_start: PepperAngles,
    ) -> Result<Features, ExtractError> {
        if file.frames.is_empty() {
            return Err(ExtractError::NoFrames { file: source.to_string() });
        }
        let user_track = track(file, slot);
        let picks = (0..file.frames.len()).step_by(DOWNSAMPLE).map(|i| user_track[i]);
        let user_held = hold(picks);
        if user_held.is_empty() {
            return Err(ExtractError::NeverTracked { file: source.to_string(), who: "user", slot });
        }
        let n = user_held.len();
        let robot_3d = robot_vectors(&robot_start.forward_kinematics(), &BodyFrame::IDENTITY);
        Ok(Features {
            id,
            frames_30hz: file.frames.len(),
            user: user_held.iter().map(|(ub, _)| user_pose(ub)).collect(),
            user_3d: user_held.iter().map(|(ub, _)| user_coords(ub)).collect(),
            robot: vec![robot_start; n],
            robot_3d: vec![robot_3d; n],
            user_tracked: user_held.iter().map(|(_, t)| *t).collect(),
            robot_tracked: vec![false; n],
        })
    }
}

/// Fills untracked frames with the last tracked pose (leading ones with the first tracked
/// pose); the flag says whether the frame was measured. Empty if nothing is tracked.
fn hold(track: impl Iterator<Item = Option<UpperBody>>) -> Vec<(UpperBody, bool)> {
    let track: Vec<Option<UpperBody>> = track.collect();
    let Some(first) = track.iter().flatten().next().copied() else {
        return Vec::new();
    };
    let mut last = first;
    track
        .into_iter()
        .map(|ub| match ub {
            Some(ub) => {
                last = ub;
                (ub, true)
            }
            None => (last, false),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn user_pose_is_unit_vectors_and_scaled_distance() {
        let mut ub = UpperBody::default();
        for (i, p) in ub.0.iter_mut().enumerate() {
            *p = DVec3::new(0.1 * i as f64, 0.05 * (i * i) as f64, 2.5 + 0.01 * i as f64);
        }
        let u = user_pose(&ub);
        for k in 0..8 {
            let n = (u[3 * k] as f64).hypot(u[3 * k + 1] as f64).hypot(u[3 * k + 2] as f64);
            assert!((n - 1.0).abs() < 1e-6);
        }
        assert!((u[24] as f64 - 2.5 / 5.0).abs() < 1e-6);
    }

    #[test]
    fn hold_fills_gaps_from_both_ends() {
        let a = UpperBody([DVec3::X; 9]);
        let b = UpperBody([DVec3::Y; 9]);
        let held = hold([None, Some(a), None, Some(b), None].into_iter());
        let flags: Vec<bool> = held.iter().map(|h| h.1).collect();
        assert_eq!(flags, [false, true, false, true, false]);
        assert_eq!(held[0].0, a);
        assert_eq!(held[2].0, a);
        assert_eq!(held[4].0, b);
        assert!(hold([None, None].into_iter()).is_empty());
    }
}
