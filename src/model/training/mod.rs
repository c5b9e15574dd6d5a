//! Training (paper §3.6): the generator G (encoder + decoder) and the discriminator D, trained in
//! alternation with two Adam optimizers.
//!
//! One iteration, reading like the paper:
//! 1. roll G out on a batch of windows: the current window R̄_t with teacher forcing
//!    (p = 0.5 per step, from a seeded host RNG), then closed-loop windows up to R̄_{t+l};
//! 2. D step: L_D = 0.5·BCE(D(R̄_{t+l} gt), 1) + 0.5·BCE(D(R̄_{t+l} gen, detached), 0);
//! 3. G step: L_G = 100·MSE(R̄_t gt, R̄_t gen) + 10·BCE(D(R̄_{t+l} gen), 1), with the updated D
//!    (and, beyond the paper, [`TrainConfig::position_weight`] times the joints' squared
//!    distance, `position.rs`).
//!
//! Each model's gradient is clipped to a global norm of 1.0 over all its parameters together
//! (like PyTorch's `clip_grad_norm_`; burn's built-in clipping works per tensor). `no-gan` has no
//! D and trains on the MSE term; `original-gan` lets D judge R̄_t itself (l = 0).
//!
//! One engine on every backend: burn's autodiff, with each LSTM's recurrence one fused op
//! ([`super::lstm_op`]: its own kernels on the CPU, burn's fused ops on wgpu, a hand-written
//! backward), `GradientsParams`, the global-norm clipping and burn's Adam. [`Trainer::engine`]
//! says what ran (recorded in `run.json` and in each checkpoint).
//!
//! On the CPU the batch is cut into shards that run on their own threads: each shard rolls out a
//! copy of G whose parameters are fresh autodiff leaves with the same ids (burn locks each graph
//! separately, so shards do not wait on each other), and the shards' gradients are summed by
//! parameter, weighted by shard size — the gradient of the whole batch's mean loss, as one
//! batch would give it, up to float rounding. It exists because burn's CPU backend runs its
//! elementwise ops on one thread: one graph keeps only the matmuls parallel.

mod annotated;
mod config;
mod position;
mod run;
mod trainer;
pub use annotated::*;
pub use config::*;
pub use run::*;
pub use trainer::*;

#[cfg(test)]
mod tests;
