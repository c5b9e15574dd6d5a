//! behave: learn a humanoid robot's nonverbal social behaviours (bow, stare, handshake, hug,
//! block face) end to end from human–human interaction recordings, after Ko et al.,
//! "Nonverbal Social Behavior Generation for Social Robots Using End-to-End Learning".
//!
//! Modules, in the direction data flows:
//! - [`data`]: the AIR-Act2Act format, dataset folders, synthetic interactions, pose extraction
//!   and training windows;
//! - [`robot`]: Pepper's joint angles, limits and kinematics;
//! - [`model`]: the paper's network on burn, its GAN training and checkpoints;
//! - [`cli`]: the `behave` command line.

pub mod cli;
pub mod data;
pub mod fsutil;
pub mod model;
pub mod rng;
pub mod robot;
