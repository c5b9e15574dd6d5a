//! The Pepper robot: its ten upper-body joint angles in NAOqi conventions, their limits and
//! velocity limits (from the URDF), and the scaling the network works in.
//!
//! Kinematics — angles from a human skeleton and positions from angles, with the paper's link
//! lengths — live in [`kinematics`]; the real robot's arms (URDF geometry, the right hand's
//! inverse kinematics) in [`arm`]; the wheeled base that steps toward a hand out of the arm's
//! reach in [`base`].

pub mod arm;
pub mod base;
pub mod kinematics;

use std::fmt;

/// The ten joints the paper drives, in the order of every angle vector in this project.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PepperJoint {
    HipPitch = 0,
    HeadPitch = 1,
    LShoulderPitch = 2,
    LShoulderRoll = 3,
    LElbowYaw = 4,
    LElbowRoll = 5,
    RShoulderPitch = 6,
    RShoulderRoll = 7,
    RElbowYaw = 8,
    RElbowRoll = 9,
}

/// Number of Pepper angles in a robot pose.
pub const ANGLES: usize = 10;

impl PepperJoint {
    pub const ALL: [PepperJoint; ANGLES] = {
        use PepperJoint::*;
        [HipPitch, HeadPitch, LShoulderPitch, LShoulderRoll, LElbowYaw, LElbowRoll, RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll]
    };

    pub const fn index(self) -> usize {
        self as usize
    }

    /// The NAOqi joint name (as `ALMotion` expects it).
    pub fn name(self) -> &'static str {
        [
            "HipPitch",
            "HeadPitch",
            "LShoulderPitch",
            "LShoulderRoll",
            "LElbowYaw",
            "LElbowRoll",
            "RShoulderPitch",
            "RShoulderRoll",
            "RElbowYaw",
            "RElbowRoll",
        ][self as usize]
    }

    /// Position limits (radians) from Pepper's URDF (`ros-naoqi/pepper_robot`).
    pub fn limits(self) -> (f64, f64) {
        LIMITS[self as usize]
    }

    /// Velocity limit (rad/s) from Pepper's URDF.
    pub fn max_velocity(self) -> f64 {
        use PepperJoint::*;
        match self {
            HipPitch => 2.93,
            HeadPitch => 9.23,
            LShoulderPitch | RShoulderPitch | LElbowYaw | RElbowYaw => 7.34,
            LShoulderRoll | RShoulderRoll | LElbowRoll | RElbowRoll => 9.23,
        }
    }
}

impl fmt::Display for PepperJoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

const LIMITS: [(f64, f64); ANGLES] = [
    (-1.0385, 1.0385),  // HipPitch
    (-0.7069, 0.6370),  // HeadPitch
    (-2.0857, 2.0857),  // LShoulderPitch
    (0.0087, 1.5621),   // LShoulderRoll
    (-2.0857, 2.0857),  // LElbowYaw
    (-1.5621, -0.0087), // LElbowRoll
    (-2.0857, 2.0857),  // RShoulderPitch
    (-1.5621, -0.0087), // RShoulderRoll
    (-2.0857, 2.0857),  // RElbowYaw
    (0.0087, 1.5621),   // RElbowRoll
];

/// A robot pose: the ten Pepper angles in radians, NAOqi sign conventions, in the order of
/// [`PepperJoint::ALL`]. Values may lie outside the limits (as measured from a human);
/// [`PepperAngles::clamped`] makes a valid robot command.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PepperAngles(pub [f64; ANGLES]);

impl PepperAngles {
    /// Pepper standing at rest: upright, head level, arms hanging with the forearms slightly
    /// forward (close to NAOqi's "StandInit" posture).
    pub const REST: PepperAngles = PepperAngles([0.0, 0.0, 1.58, 0.11, -1.71, -0.1, 1.58, -0.11, 1.71, 0.1]);

    pub fn get(&self, joint: PepperJoint) -> f64 {
        self.0[joint.index()]
    }

    pub fn set(&mut self, joint: PepperJoint, value: f64) {
        self.0[joint.index()] = value;
    }

    /// Every angle clamped into Pepper's limits.
    pub fn clamped(&self) -> PepperAngles {
        let mut out = *self;
        for j in PepperJoint::ALL {
            let (lo, hi) = j.limits();
            out.0[j.index()] = out.0[j.index()].clamp(lo, hi);
        }
        out
    }

    /// The joints outside Pepper's limits.
    pub fn violations(&self) -> Vec<PepperJoint> {
        PepperJoint::ALL
            .into_iter()
            .filter(|j| {
                let (lo, hi) = j.limits();
                !(lo..=hi).contains(&self.get(*j))
            })
            .collect()
    }

    pub fn in_limits(&self) -> bool {
        self.violations().is_empty()
    }

    /// The network's representation: each joint's limit range mapped linearly onto [−1, 1]
    /// (so a clamped pose is exactly inside [−1, 1]).
    pub fn scaled(&self) -> [f32; ANGLES] {
        let mut out = [0.0f32; ANGLES];
        for j in PepperJoint::ALL {
            let (lo, hi) = j.limits();
            out[j.index()] = (2.0 * (self.get(j) - lo) / (hi - lo) - 1.0) as f32;
        }
        out
    }

    /// Inverse of [`PepperAngles::scaled`].
    pub fn from_scaled(scaled: &[f32; ANGLES]) -> PepperAngles {
        let mut out = PepperAngles::default();
        for j in PepperJoint::ALL {
            let (lo, hi) = j.limits();
            out.0[j.index()] = lo + (scaled[j.index()] as f64 + 1.0) * 0.5 * (hi - lo);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_maps_limits_to_unit_range_and_back() {
        let mut lo = PepperAngles::default();
        let mut hi = PepperAngles::default();
        for j in PepperJoint::ALL {
            lo.set(j, j.limits().0);
            hi.set(j, j.limits().1);
        }
        assert!(lo.scaled().iter().all(|v| (v + 1.0).abs() < 1e-6));
        assert!(hi.scaled().iter().all(|v| (v - 1.0).abs() < 1e-6));
        let mid = PepperAngles([0.1, 0.2, 1.0, 0.3, -1.2, -0.4, 1.4, -0.2, 1.3, 0.5]);
        let back = PepperAngles::from_scaled(&mid.scaled());
        for (a, b) in mid.0.iter().zip(back.0) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    #[test]
    fn clamping_removes_every_violation() {
        let wild = PepperAngles([3.0, -3.0, 3.0, -3.0, 3.0, 3.0, -3.0, 3.0, -3.0, -3.0]);
        assert_eq!(wild.violations().len(), ANGLES);
        assert!(wild.clamped().in_limits());
    }

    #[test]
    fn names_are_naoqi_names() {
        assert_eq!(PepperJoint::RElbowYaw.name(), "RElbowYaw");
        assert_eq!(PepperJoint::ALL.len(), ANGLES);
    }
}
