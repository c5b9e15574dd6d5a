//! The generator for one sequence at a time, on the host: what a robot runs every 100 ms.
//!
//! At batch 1 every layer is a vector–matrix product, and a tensor library spends most of such
//! a step on dispatch and allocation rather than on its few million multiply–adds (burn's CPU
//! backend and PyTorch alike; docs/PERFORMANCE.md has the figures). This copies a [`Generator`]'s weights once and runs the
//! same arithmetic in plain loops: each product keeps a block of outputs in registers while it
//! walks the input, vectorised with AVX-512 or AVX2 + FMA when the CPU has them (checked at
//! run time); the cell's step is the CPU kernel training runs ([`super::kernels::cell`]).
//! Results agree with the burn forward pass to rounding (the summation order
//! differs); `tests` checks it on every variant.

use burn::nn::Linear;
use burn::tensor::Tensor;

use super::kernels::cell::{cell_forward, tanh_into};
use super::kernels::decode;
use super::kernels::simd::with_simd;
use super::lstm::FusedLstm;
use super::network::Generator;

/// A linear map y = b + x·W; W ([d_in, d_out] in burn) is kept packed (see [`pack`]).
#[derive(Clone, Debug)]
struct HostLinear {
    packed: Vec<f32>,
    bias: Option<Vec<f32>>,
    d_in: usize,
    d_out: usize,
}

fn host_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().iter::<f32>().collect()
}

impl HostLinear {
    fn new(l: &Linear) -> HostLinear {
        let [d_in, d_out] = l.weight.dims();
        HostLinear {
            packed: pack(&host_values(l.weight.val()), d_in, d_out),
            bias: l.bias.as_ref().map(|b| host_values(b.val())),
            d_in,
            d_out,
        }
    }

    /// y = b + x·W (b = 0 without a bias).
    fn apply(&self, x: &[f32], y: &mut [f32]) {
        match &self.bias {
            Some(b) => y.copy_from_slice(b),
            None => y.fill(0.0),
        }
        self.accumulate(x, y);
    }

    /// y += x·W.
    fn accumulate(&self, x: &[f32], y: &mut [f32]) {
        assert_eq!((x.len(), y.len()), (self.d_in, self.d_out), "host linear map: wrong sizes");
        add_xw(&self.packed, x, y);
    }
}

/// Outputs kept in registers at once: 4 AVX-512 or 8 AVX2 registers.
const BLOCK: usize = 64;

/// W [d_in, d_out] row-major → column blocks of [`BLOCK`], each stored row after row (then
/// the last d_out mod BLOCK columns the same way), so that a product walks memory in order.
/// Row-major, a block's rows lie 4–8 KB apart: every row is a new page for the prefetcher and
/// the same L1 set, and the product waited on memory three times as long.
fn pack(w: &[f32], d_in: usize, d_out: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(w.len());
    let mut start = 0;
    while start < d_out {
        let end = (start + BLOCK).min(d_out);
        for i in 0..d_in {
            out.extend_from_slice(&w[i * d_out + start..i * d_out + end]);
        }
        start = end;
    }
    out
}

/// y += x·W for W packed by [`pack`] ([x.len(), y.len()]). A block of outputs stays in an
/// accumulator (registers) while its rows stream past; `FMA` fuses each multiply–add (only
/// where the instruction exists: elsewhere `mul_add` is a slow library call).
#[inline(always)]
fn add_xw_blocked<const FMA: bool>(w: &[f32], x: &[f32], y: &mut [f32]) {
    let (d_in, n) = (x.len(), y.len());
    let mut start = 0;
    while start + BLOCK <= n {
        let block = &w[start * d_in..(start + BLOCK) * d_in];
        let mut acc: [f32; BLOCK] = y[start..start + BLOCK].try_into().expect("block");
        for (&xi, row) in x.iter().zip(block.chunks_exact(BLOCK)) {
            let row: &[f32; BLOCK] = row.try_into().expect("block");
            for k in 0..BLOCK {
                acc[k] = if FMA { xi.mul_add(row[k], acc[k]) } else { acc[k] + xi * row[k] };
            }
        }
        y[start..start + BLOCK].copy_from_slice(&acc);
        start += BLOCK;
    }
    let width = n - start;
    if width > 0 {
        let tail = &w[start * d_in..];
        for (&xi, row) in x.iter().zip(tail.chunks_exact(width)) {
            for (acc, &wv) in y[start..].iter_mut().zip(row) {
                *acc += xi * wv;
            }
        }
    }
}

with_simd! {
    fn add_xw(w: &[f32], x: &[f32], y: &mut [f32]) {
        add_xw_blocked::<FMA>(w, x, y)
    }
}

/// A [`FusedLstm`] on the host: gates in PyTorch's order (input, forget, cell, output).
#[derive(Clone, Debug)]
struct HostLstm {
    input: HostLinear,
    hidden: HostLinear,
    size: usize,
}

/// One sequence's LSTM state, and the step's scratch (the cell writes c_t beside c_{t−1}).
struct HostState {
    h: Vec<f32>,
    c: Vec<f32>,
    c_next: Vec<f32>,
    tanh_c: Vec<f32>,
}

impl HostState {
    fn new(h: Vec<f32>, c: Vec<f32>) -> HostState {
        let n = h.len();
        HostState { h, c, c_next: vec![0.0; n], tanh_c: vec![0.0; n] }
    }
}

impl HostLstm {
    fn new(l: &FusedLstm) -> HostLstm {
        HostLstm { input: HostLinear::new(&l.input), hidden: HostLinear::new(&l.hidden), size: l.hidden_size() }
    }

    /// One step: `gates` [4H] holds the input's part (with the bias); the state is updated by
    /// the CPU's cell kernel, the one training runs.
    fn cell(&self, gates: &mut [f32], s: &mut HostState) {
        self.hidden.accumulate(&s.h, gates);
        cell_forward(gates, &s.c, &mut s.c_next, &mut s.tanh_c, &mut s.h, self.size);
        std::mem::swap(&mut s.c, &mut s.c_next);
    }
}

/// A [`Generator`]'s weights on the host, for closed-loop generation of one sequence.
#[derive(Clone, Debug)]
pub struct HostGenerator {
    encoder: HostLstm,
    to_z: HostLinear,
    init: HostLinear,
    decoder: HostLstm,
    from_z: HostLinear,
    out: HostLinear,
    /// The latent noise's map onto z (a sampling generator).
    from_noise: Option<HostLinear>,
}

impl HostGenerator {
    /// Copies the weights (a few MB; milliseconds).
    pub fn new(g: &Generator) -> HostGenerator {
        HostGenerator {
            encoder: HostLstm::new(&g.encoder.lstm),
            to_z: HostLinear::new(&g.encoder.to_z),
            init: HostLinear::new(&g.decoder.init),
            decoder: HostLstm::new(&g.decoder.lstm),
            from_z: HostLinear::new(&g.decoder.from_z),
            out: HostLinear::new(&g.decoder.out),
            from_noise: g.decoder.from_noise.as_ref().map(HostLinear::new),
        }
    }

    /// The size of the latent noise the decoder reads (0: deterministic).
    pub fn noise_dim(&self) -> usize {
        self.from_noise.as_ref().map(|l| l.d_in).unwrap_or(0)
    }

    /// The user pose size the encoder reads.
    pub fn user_dim(&self) -> usize {
        self.encoder.input.d_in
    }

    /// The robot pose size the decoder writes.
    pub fn robot_dim(&self) -> usize {
        self.out.d_out
    }

    /// Whether the decoder reads its seed's motion ([`crate::model::ModelConfig::seed_motion`]):
    /// then [`HostGenerator::step`] needs the poses before the previous one as well.
    pub fn reads_seed_motion(&self) -> bool {
        self.decoder.input.d_in == 2 * self.robot_dim()
    }

    /// [`Generator::step`] for one sequence: the next pose after the last poses `recent`
    /// [(1 + k)·R] (oldest first; the previous pose alone for the paper's decoder) given the
    /// last m user poses `users` [m·U], step-major, and the episode's latent noise `latent`
    /// ([`HostGenerator::noise_dim`] values; empty reads as the latent's mean, 0).
    pub fn step(&self, users: &[f32], recent: &[f32], latent: &[f32]) -> Vec<f32> {
        let (u, r) = (self.user_dim(), self.robot_dim());
        assert!(
            u > 0 && users.len().is_multiple_of(u),
            "host generator: a user window of {} values is not whole poses of {u}",
            users.len()
        );
        assert!(
            recent.len() >= r && recent.len().is_multiple_of(r),
            "host generator: {} seed values are not whole poses of {r}",
            recent.len()
        );
        let newest = &recent[recent.len() - r..];
        let depth = recent.len() / r;
        let mut pose_input = vec![0.0; self.decoder.input.d_in];
        if self.reads_seed_motion() {
            assert!(depth > 1, "host generator: this decoder reads its seed's motion and needs the poses before the previous one");
        }
        decode::pose_input(newest, &recent[..r], decode::velocity_scale(depth), &mut pose_input);
        let (eh, dh) = (self.encoder.size, self.decoder.size);
        let mut state = HostState::new(vec![0.0; eh], vec![0.0; eh]);
        let mut gates = vec![0.0; 4 * eh];
        for x in users.chunks_exact(u) {
            self.encoder.input.apply(x, &mut gates);
            self.encoder.cell(&mut gates, &mut state);
        }
        let mut z = vec![0.0; self.to_z.d_out];
        self.to_z.apply(&state.h, &mut z);
        if let Some(a) = self.from_noise.as_ref().filter(|_| !latent.is_empty()) {
            a.accumulate(latent, &mut z);
        }
        let mut pre = vec![0.0; 2 * dh];
        self.init.apply(&z, &mut pre);
        let mut hc = vec![0.0; 2 * dh];
        tanh_into(&pre, &mut hc);
        let mut state = HostState::new(hc[..dh].to_vec(), hc[dh..].to_vec());
        let mut gates = vec![0.0; 4 * dh];
        self.decoder.input.apply(&pose_input, &mut gates);
        self.from_z.accumulate(&z, &mut gates);
        self.decoder.cell(&mut gates, &mut state);
        let mut y = vec![0.0; self.robot_dim()];
        self.out.apply(&state.h, &mut y);
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ModelConfig, Variant};
    use burn::tensor::{Device, Distribution};

    #[test]
    fn a_host_step_equals_the_burn_step_for_every_variant() {
        let dev = Device::flex();
        // Every variant, a decoder that reads its seed's motion over 3 steps, and a sampling one.
        let extra = [ModelConfig::paper(Variant::Full).with_seed_motion(3), ModelConfig::paper(Variant::Full).with_noise(8)];
        for c in Variant::ALL.map(ModelConfig::paper).into_iter().chain(extra) {
            let v = format!("{} (seed motion {})", c.variant, c.seed_motion);
            let g = Generator::new(&c, &dev);
            let host = HostGenerator::new(&g);
            assert_eq!((host.user_dim(), host.robot_dim()), (c.user_dim, c.robot_dim));
            assert_eq!(host.reads_seed_motion(), c.seed_motion > 0);
            let users = Tensor::<3>::random([1, c.windows.m, c.user_dim], Distribution::Uniform(-1.0, 1.0), &dev);
            let recent = Tensor::<3>::random([1, c.seed_depth(), c.robot_dim], Distribution::Uniform(-1.0, 1.0), &dev);
            let burn_y = host_values(g.step(users.clone(), recent.clone(), None));
            let host_y = host.step(&host_values(users.clone()), &host_values(recent.clone()), &[]);
            assert_eq!(host_y.len(), burn_y.len());
            let scale = burn_y.iter().fold(0f32, |a, v| a.max(v.abs()));
            assert!(scale > 1e-3, "{v}: outputs are not trivially zero");
            for (a, b) in host_y.iter().zip(&burn_y) {
                assert!((a - b).abs() <= 1e-5 + 1e-4 * scale, "{v}: host {a} vs burn {b}");
            }
            if c.samples() {
                // With a latent: the same as burn's step with it, and another output than without.
                let e = Tensor::<2>::random([1, c.noise_dim], Distribution::Normal(0.0, 1.0), &dev);
                let burn_e = host_values(g.step(users.clone(), recent.clone(), Some(&e)));
                let host_e = host.step(&host_values(users), &host_values(recent), &host_values(e));
                for (a, b) in host_e.iter().zip(&burn_e) {
                    assert!((a - b).abs() <= 1e-5 + 1e-4 * scale, "{v} with a latent: host {a} vs burn {b}");
                }
                let moved = host_e.iter().zip(&host_y).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
                assert!(moved > 1e-4, "{v}: the latent changes the step ({moved})");
            }
        }
    }

    #[test]
    fn the_blocked_product_equals_the_plain_one_at_every_size() {
        // Sizes around the block width, including none and a tail only.
        for (d_in, d_out) in [(1, 1), (3, 63), (5, 64), (7, 65), (2, 130), (0, 70)] {
            let w: Vec<f32> = (0..d_in * d_out).map(|k| ((k * 37 % 101) as f32 - 50.0) / 50.0).collect();
            let x: Vec<f32> = (0..d_in).map(|k| (k as f32 * 0.3).sin()).collect();
            let mut y: Vec<f32> = (0..d_out).map(|k| k as f32 * 0.01).collect();
            let mut expect = y.clone();
            for (i, &xi) in x.iter().enumerate() {
                for (j, e) in expect.iter_mut().enumerate() {
                    *e += xi * w[i * d_out + j];
                }
            }
            add_xw(&pack(&w, d_in, d_out), &x, &mut y);
            for (a, b) in y.iter().zip(&expect) {
                assert!((a - b).abs() < 1e-5, "{d_in}x{d_out}: {a} vs {b}");
            }
        }
    }
}
