//! behave: learn a humanoid robot's nonverbal social behaviours (bow, stare, handshake, hug,
//! block face) end to end from human–human interaction recordings, after Ko et al.,
//! "Nonverbal Social Behavior Generation for Social Robots Using End-to-End Learning".
//!
//! Modules, in the direction data flows:
//! - [`data`]: the AIR-Act2Act format, dataset folders, synthetic interactions, pose extraction
//!   and training windows;
//! - [`robot`]: Pepper's joint angles, limits and kinematics;
//! - [`model`]: the paper's network on burn, its GAN training and checkpoints;
//! - [`generate`]: closed-loop generation of whole behaviours, and the baselines;
//! - [`metrics`]: key poses, S1–S3 and the other measures, as pure functions;
//! - [`interval`]: 95 % bootstrap intervals of the evaluation's figures over samples;
//! - [`handshake`]: the handshake sweep (robot wrist vs user hand, the paper's Fig. 6);
//! - [`eval`]: a checkpoint evaluated on a dataset (the paper's Table 3, with baselines);
//! - [`annotate`]: failure-case annotations, stored safely beside the dataset;
//! - [`suggest`]: suggested failures, where a generated behaviour fails by a measured rule;
//! - [`targeted`]: the figures on annotated ranges only, beside the rest (`eval --annotated`);
//! - [`ab`]: two checkpoints on the same annotated failures: fixed, still and newly failing;
//! - [`export`]: a behaviour as a NAOqi `angleInterpolation` script for a real Pepper;
//! - [`live`]: the loop on a robot: a skeleton stream in, the generator at 10 Hz, Pepper over
//!   NAOqi out, the session recorded as a sample;
//! - [`compare`] and [`plot`]: comparisons of several checkpoints, as markdown and PNG charts;
//! - [`sweep`]: the paper's experiments as grids of trainings and evaluations, run here or on
//!   Slurm, resumable, collected into its tables;
//! - [`inspect`]: what the workbench shows of a sample (user skeleton, behaviours, curves);
//! - [`render`]: the 3D viewport, rendered offscreen with wgpu (window, tests and PNG alike);
//! - [`app`]: the workbench window (egui), which only shows and asks;
//! - [`cli`]: the `behave` command line.

pub mod ab;
pub mod annotate;
pub mod app;
pub mod cli;
pub mod compare;
pub mod data;
pub mod eval;
pub mod export;
pub mod fsutil;
pub mod generate;
pub mod handshake;
pub mod inspect;
pub mod interval;
pub mod live;
pub mod metrics;
pub mod model;
pub mod plot;
pub mod recognition;
pub mod render;
pub mod rng;
pub mod robot;
pub mod suggest;
pub mod sweep;
pub mod targeted;
