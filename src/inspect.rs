//! What the workbench shows of a sample, computed without any GUI: the user skeleton at 10 Hz
//! placed in front of the robot, the behaviours and their scores from an evaluation, per-frame
//! error curves, and the poses of a filmstrip. The window only draws these.

use std::path::{Path, PathBuf};

use crate::data::placement::UserSkeleton;
use crate::eval::CheckpointInfo;
use crate::generate::Behaviour;
use crate::metrics::KEY_JOINTS;
use crate::model::checkpoint::{self, Checkpoint, CheckpointError};
use crate::model::host::HostGenerator;
use crate::render::scene::{self, FilmFrame, Moment, Scene, ViewOptions};

/// A checkpoint loaded for the workbench.
pub struct LoadedModel {
    pub path: PathBuf,
    pub checkpoint: Checkpoint,
    /// The generator's host copy, for live generation one step at a time.
    pub host: HostGenerator,
}

impl LoadedModel {
    pub fn load(path: &Path, device: &burn::tensor::Device) -> Result<LoadedModel, CheckpointError> {
        let checkpoint = checkpoint::load(path, device, None)?;
        let host = HostGenerator::new(&checkpoint.generator);
        Ok(LoadedModel { path: path.to_path_buf(), checkpoint, host })
    }

    pub fn info(&self) -> CheckpointInfo {
        let h = &self.checkpoint.header;
        CheckpointInfo {
            path: self.path.display().to_string(),
            variant: Some(h.model.variant),
            epoch: h.epoch,
            trained_on: h.data.scenarios.clone(),
        }
    }

    /// The training log of this checkpoint: `train.jsonl` beside it (the bundled one's too,
    /// see [`checkpoint::bundled_path`]).
    pub fn training_log(&self) -> Option<Result<Vec<crate::compare::LogPoint>, crate::compare::LogError>> {
        let path = crate::compare::log_beside(&self.path)?;
        Some(crate::compare::read_log(&path))
    }

    /// One line for the window's status bar.
    pub fn describe(&self) -> String {
        let h = &self.checkpoint.header;
        let name = self.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        format!("{name} ({}, epoch {})", h.model.variant, h.epoch)
    }
}

/// Per-frame distance (metres) between B_gt and B_gen for each key joint (head, L wrist,
/// R wrist), over the shorter of the two.
pub fn key_joint_errors(gt: &Behaviour, generated: &Behaviour) -> [Vec<f64>; 3] {
    let n = gt.len().min(generated.len());
    std::array::from_fn(|k| {
        let j = KEY_JOINTS[k] as usize;
        (0..n).map(|t| gt.positions[t].0[j].distance(generated.positions[t].0[j])).collect()
    })
}

/// Frames of a filmstrip: every `every_s` seconds from the start, plus both key poses (the
/// paper's Fig. 5 shows poses every 0.5 s), in time order without repeats.
pub fn filmstrip_frames(len: usize, every_s: f64, keys: &[usize]) -> Vec<usize> {
    let step = ((every_s * crate::data::extraction::MODEL_HZ as f64).round() as usize).max(1);
    let mut f: Vec<usize> = (0..len).step_by(step).chain(keys.iter().copied().filter(|&k| k < len)).collect();
    f.sort_unstable();
    f.dedup();
    f
}

/// One sample's figures, as the viewport and `behave render` draw them.
#[derive(Clone, Copy)]
pub struct Shown<'a> {
    /// The user at 10 Hz (may be empty: not read, or not tracked).
    pub user: &'a [Option<UserSkeleton>],
    pub ground_truth: &'a Behaviour,
    pub generated: Option<&'a Behaviour>,
    /// Every draw of a generator that samples (`generated` is one of them, drawn solid; the
    /// others are faint ghosts); empty for a deterministic one.
    pub draws: &'a [Behaviour],
    /// Which of `draws` is `generated`.
    pub solid: usize,
    pub key_gt: Option<usize>,
    pub key_gen: Option<usize>,
    /// Checkpoint B's behaviour on the same sample (the A/B view), drawn thin beside A's.
    pub checkpoint_b: Option<&'a Behaviour>,
}

/// Seconds between filmstrip poses (the paper's Fig. 5).
pub const FILMSTRIP_EVERY_S: f64 = 0.5;

impl<'a> Shown<'a> {
    pub fn frames(&self) -> usize {
        self.ground_truth.len()
    }

    pub fn moment(&self, frame: usize) -> Moment<'a> {
        Moment {
            user: self.user.get(frame).and_then(Option::as_ref),
            ground_truth: self.ground_truth.angles.get(frame),
            generated: self.generated.and_then(|g| g.angles.get(frame)),
            ground_truth_key: self.key_gt == Some(frame),
            generated_key: self.key_gen == Some(frame),
            generated_base: self.generated.map(|g| g.base_at(frame).as_vec3()).unwrap_or_default(),
            draws: scene::Ghosts { behaviours: self.draws, frame, solid: self.solid },
            checkpoint_b: self.checkpoint_b.and_then(|b| b.angles.get(frame)),
        }
    }

    /// The frames a filmstrip shows, left to right.
    pub fn filmstrip_frames(&self) -> Vec<usize> {
        let keys: Vec<usize> = self.key_gt.into_iter().chain(self.key_gen).collect();
        filmstrip_frames(self.frames(), FILMSTRIP_EVERY_S, &keys)
    }

    /// The scene at `frame`, or the whole filmstrip.
    pub fn scene(&self, frame: usize, opts: &ViewOptions, filmstrip: bool) -> Scene {
        if filmstrip {
            let frames: Vec<FilmFrame<'_>> = self.filmstrip_frames().into_iter().map(|f| FilmFrame { moment: self.moment(f) }).collect();
            scene::filmstrip_scene(&frames, opts)
        } else {
            scene::moment_scene(&self.moment(frame), opts)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::PepperAngles;

    #[test]
    fn filmstrip_frames_are_regular_sorted_and_include_the_key_poses() {
        let f = filmstrip_frames(23, 0.5, &[7, 0, 99]);
        assert_eq!(f, vec![0, 5, 7, 10, 15, 20]);
    }

    #[test]
    fn key_joint_errors_are_zero_for_identical_and_known_for_a_raised_arm() {
        let b = Behaviour::from_raw_angles(vec![PepperAngles::REST; 4]);
        assert!(key_joint_errors(&b, &b).iter().flatten().all(|&e| e == 0.0));
        let mut up = PepperAngles::REST;
        up.set(crate::robot::PepperJoint::RShoulderPitch, up.get(crate::robot::PepperJoint::RShoulderPitch) - 0.5);
        let c = Behaviour::from_raw_angles(vec![up; 4]);
        let e = key_joint_errors(&b, &c);
        assert!(e[0].iter().all(|&x| x < 1e-9), "the head did not move");
        assert!(e[1].iter().all(|&x| x < 1e-9), "the left wrist did not move");
        assert!(e[2].iter().all(|&x| x > 0.05), "the right wrist did");
    }
}
