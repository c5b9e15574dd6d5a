//! Interaction data: the AIR-Act2Act file format, dataset folders, synthetic interactions, and
//! the extraction of the paper's user and robot poses and training windows.
//!
//! Data flows one way: `.joint` files (or the synthetic generator) → [`Sample`] (raw Kinect
//! frames of one interaction) → [`extraction::Features`] (poses at 10 Hz) →
//! [`windows`] (training windows).

pub mod dataset;
pub mod extraction;
pub mod format;
pub mod placement;
pub mod sample;
pub mod scenario;
pub mod synthetic;
pub mod windows;

pub use dataset::{Dataset, DatasetSample, Strictness};
pub use format::{Body, Frame, JointFile, KinectJoint};
pub use sample::{Camera, NotASampleId, RESPONDER_SLOT, Sample, SampleId, USER_SLOT};
pub use scenario::ScenarioId;
