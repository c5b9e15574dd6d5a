//! The user placed in the robot's frame: the recorded (or streamed) Kinect skeleton where it
//! stands in front of the robot, as the viewport draws it, reach aims at it and the handshake
//! measures it. Data, not drawing: the renderer, the evaluation and the live loop read it here.

use std::path::PathBuf;

use glam::{DVec3, Vec3};

use super::dataset::DataError;
use super::extraction::DOWNSAMPLE;
use super::format::{Body, JOINTS, JointFile, KinectJoint};
use super::{Dataset, USER_SLOT};

/// Height of the robot's torso (the hip pitch joint) above the floor, metres: the frames of
/// the scene put that torso at the origin (x right, y up, z back; the robot faces −z).
pub const FLOOR_Y: f32 = -0.62;

/// A user skeleton in the scene's frame: the 25 Kinect joints (None: not tracked).
pub type UserSkeleton = [Option<Vec3>; JOINTS];

/// The user (a body slot of a C001 file) in the scene's frame at every 30 Hz frame. C001
/// stands beside the responder and films the user, so the camera's frame (x the sensor's left,
/// y up, z away) turned half a turn about y is the robot's (x right, y up, z back, facing −z);
/// the skeleton is then lifted so that its lowest tracked foot stands on the floor. A file
/// from elsewhere is placed by the same rule: what a camera at the robot would see.
pub fn user_track(file: &JointFile, slot: usize) -> Vec<Option<UserSkeleton>> {
    let bodies = placed_track(file, slot, c001_to_scene);
    // The floor under the user: the lowest foot over the recording (a foot of a person who
    // sits or jumps is still near it most of the time).
    let feet = bodies.iter().flatten().flat_map(|s| [s[KinectJoint::FootLeft.index()], s[KinectJoint::FootRight.index()]]).flatten();
    let lowest = feet.map(|p| p.y).fold(f32::INFINITY, f32::min);
    let lift = if lowest.is_finite() { FLOOR_Y - lowest } else { 0.0 };
    bodies.into_iter().map(|b| b.map(|s| s.map(|p| p.map(|p| p + Vec3::Y * lift)))).collect()
}

/// A point of C001's camera space in the scene (half a turn about y; see [`user_track`]).
fn c001_to_scene(p: DVec3) -> Vec3 {
    Vec3::new(-p.x as f32, p.y as f32, -p.z as f32)
}

/// One body C001 sees, in the scene's frame, not yet stood on the floor (a live frame: the
/// loop lifts it by the lowest foot seen so far).
pub fn scene_skeleton(body: &Body) -> UserSkeleton {
    placed_body(body, c001_to_scene)
}

fn placed_body(b: &Body, to_scene: impl Fn(DVec3) -> Vec3) -> UserSkeleton {
    let mut s: UserSkeleton = [None; JOINTS];
    for j in KinectJoint::ALL {
        let joint = b.joint(j);
        s[j.index()] = joint.is_tracked().then(|| to_scene(joint.position()));
    }
    s
}

/// A body slot of a file with every tracked joint placed in the scene by `to_scene` (camera
/// space → scene), at every 30 Hz frame.
pub fn placed_track(file: &JointFile, slot: usize, to_scene: impl Fn(DVec3) -> Vec3) -> Vec<Option<UserSkeleton>> {
    file.frames.iter().map(|f| f.body(slot).map(|b| placed_body(b, &to_scene))).collect()
}

/// The user of sample `index` at the model's 10 Hz (every third Kinect frame, as the poses are
/// extracted), `frames` long; an untracked frame shows the last tracked skeleton.
pub fn user_frames(dataset: &Dataset, index: usize, frames: usize) -> Result<Vec<Option<UserSkeleton>>, DataError> {
    let raw = dataset.raw_sample(index).ok_or_else(|| DataError::Empty { path: PathBuf::from(dataset.describe()) })??;
    let track = user_track(&raw.c001, USER_SLOT);
    let mut last = None;
    let mut out = Vec::with_capacity(frames);
    for i in 0..frames {
        if let Some(Some(s)) = track.get(i * DOWNSAMPLE) {
            last = Some(*s);
        }
        out.push(last);
    }
    Ok(out)
}

/// The user's right hand in a skeleton (the wrist where the hand is not tracked): where the
/// handshake aims and what tests check moved.
pub fn right_hand(s: &UserSkeleton) -> Option<Vec3> {
    s[KinectJoint::HandRight.index()].or(s[KinectJoint::WristRight.index()])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic;
    use crate::data::{SampleId, ScenarioId};

    #[test]
    fn the_synthetic_user_stands_on_the_floor_in_front_of_the_robot() {
        let id = SampleId { performer: 1, scenario: ScenarioId(5), setup: 1 };
        let sample = synthetic::generate(7, id).unwrap();
        let track = user_track(&sample.c001, USER_SLOT);
        let last = track.iter().rev().flatten().next().expect("the user is tracked");
        let torso = last[KinectJoint::SpineBase.index()].unwrap();
        let head = last[KinectJoint::Head.index()].unwrap();
        // A handshake happens at arm's length in front of the robot (−z), upright.
        assert!((-2.0..-0.5).contains(&torso.z), "torso at {torso}");
        assert!(torso.x.abs() < 0.6, "torso at {torso}");
        assert!(head.y > torso.y + 0.4);
        let feet = [last[KinectJoint::FootLeft.index()], last[KinectJoint::FootRight.index()]];
        let low = feet.iter().flatten().map(|p| p.y).fold(f32::INFINITY, f32::min);
        assert!((low - FLOOR_Y).abs() < 0.1, "feet at {low}");
    }

    #[test]
    fn user_frames_follow_the_features_length() {
        let data = Dataset::synthetic(&crate::data::synthetic::SynthConfig::new(2, 1, vec![crate::data::ScenarioId(5)])).unwrap();
        let n = data.samples[0].features.len();
        let u = user_frames(&data, 0, n).unwrap();
        assert_eq!(u.len(), n);
        assert!(u.iter().filter(|s| s.is_some()).count() > n / 2);
    }
}
