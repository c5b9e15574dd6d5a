//! The integration tests that use the library and the binary from outside, as one test
//! binary: each of these modules was its own binary, each linking the whole of burn, wgpu and
//! eframe again, and `cargo test` ran them one after another, each leaving a core idle at its
//! end; in one binary they link once and share the test threads (docs/PERFORMANCE.md, "CI
//! time").
//!
//! Tests in one process share burn's device generators: a trainer draws its initial weights
//! from the device's, which another test may seed or draw from at the same moment. So no test
//! here expects two trainers made apart to start from the same weights; where two must, one is
//! saved and the other resumed from it (`model::training_steps_on_wgpu_equal_the_steps_on_the_cpu`,
//! `model::resume_continues_from_the_saved_epoch_with_the_same_optimizer_state`).

mod support;

mod bad_input;
mod bundled_checkpoint;
mod bundled_eval;
mod camera;
mod checkpoint_integrity;
mod eval_cli;
mod export_cli;
mod handshake;
mod import_check;
mod installed;
mod live;
mod lstm_op;
mod model;
mod parser_fuzz;
mod render;
mod sweep;
mod synthetic;
mod train_cli;
mod window;
mod workbench;
