//! The integration tests that use the library and the binary from outside, as one test
//! binary: each of these modules was its own binary, and every binary links the whole of burn,
//! wgpu and eframe again (one binary builds and links once; docs/PERFORMANCE.md, "CI's time").
//! `tests/model.rs` stays a binary of its own: its trainers draw initial weights from the
//! device's generator, which is shared within a process, and it compares runs for equality.

mod support;

mod bad_input;
mod bundled_checkpoint;
mod bundled_eval;
mod checkpoint_integrity;
mod eval_cli;
mod export_cli;
mod handshake;
mod installed;
mod parser_fuzz;
mod render;
mod sweep;
mod synthetic;
mod train_cli;
mod window;
mod workbench;
