//! The generator for one sequence at a time, on the host: what a robot runs every 100 ms.
//!
//! At batch 1 every layer is a vector–matrix product, and a tensor library spends most of such
//! a step on dispatch and allocation rather than on its few million multiply–adds (burn's CPU
//! backend and PyTorch alike; docs/PERFORMANCE.md has the figures). This copies a [`Generator`]'s weights once and runs the
//! same arithmetic in plain loops: each product keeps a block of outputs in registers while it
//! walks the input, vectorised with AVX-512 or AVX2 + FMA when the CPU has them (checked at
//! run time). Results agree with the burn forward pass to rounding (the summation order
//! differs); `tests` checks it on every variant.

use burn::nn::Linear;
use burn::tensor::Tensor;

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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn add_xw_avx512(w: &[f32], x: &[f32], y: &mut [f32]) {
    add_xw_blocked::<true>(w, x, y)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn add_xw_avx2(w: &[f32], x: &[f32], y: &mut [f32]) {
    add_xw_blocked::<true>(w, x, y)
}

fn add_xw(w: &[f32], x: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { add_xw_avx512(w, x, y) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: as above.
            return unsafe { add_xw_avx2(w, x, y) };
        }
    }
    add_xw_blocked::<false>(w, x, y)
}

/// e^x to within 2e-7 relative for |x| ≤ 87 (clamped beyond), branch-free so that a loop of it
/// vectorises: x = k ln 2 + r with |r| ≤ ln 2 / 2, e^r by its Taylor series to r⁶ (error
/// r⁷/7! ≤ 1.3e-7), 2^k by the exponent bits. k is rounded by adding 1.5·2²³ (the integer
/// lands in the low mantissa bits), not by a float → int cast, whose saturation rules kept the
/// loops scalar. libm's expf is a call per value, and the gates' σ and tanh were a fifth of a
/// generation step.
#[inline(always)]
pub(super) fn exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const SHIFT: f32 = 12_582_912.0;
    // max/min as before, not clamp (which would propagate a NaN where this returns a bound):
    // the kernels' numbers stay bit for bit what the tests and the golden file recorded.
    #[allow(clippy::manual_clamp)]
    let x = x.max(-87.0).min(87.0);
    let t = x * std::f32::consts::LOG2_E + SHIFT;
    let k = t - SHIFT;
    let r = x - k * LN2_HI - k * LN2_LO;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // k + 127 in the exponent field: 2^k.
    let two_k = t.to_bits().wrapping_sub(SHIFT.to_bits()).wrapping_add(127) << 23;
    f32::from_bits(two_k) * p
}

#[inline(always)]
pub(super) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// tanh x = 1 − 2 / (e^{2x} + 1): within 3e-7 absolute (the metrics' scale is metres).
#[inline(always)]
pub(super) fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// The LSTM cell's update from its gates (i, f, g, o blocks of n).
#[inline(always)]
fn lstm_update(gates: &[f32], h: &mut [f32], c: &mut [f32]) {
    let n = h.len();
    let (i, rest) = gates.split_at(n);
    let (f, rest) = rest.split_at(n);
    let (g, o) = rest.split_at(n);
    for k in 0..n {
        let ck = sigmoid(f[k]) * c[k] + sigmoid(i[k]) * tanh(g[k]);
        c[k] = ck;
        h[k] = sigmoid(o[k]) * tanh(ck);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn lstm_update_avx512(gates: &[f32], h: &mut [f32], c: &mut [f32]) {
    lstm_update(gates, h, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn lstm_update_avx2(gates: &[f32], h: &mut [f32], c: &mut [f32]) {
    lstm_update(gates, h, c)
}

fn lstm_update_dispatch(gates: &[f32], h: &mut [f32], c: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            return unsafe { lstm_update_avx512(gates, h, c) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: as above.
            return unsafe { lstm_update_avx2(gates, h, c) };
        }
    }
    lstm_update(gates, h, c)
}

/// A [`FusedLstm`] on the host: gates in PyTorch's order (input, forget, cell, output).
#[derive(Clone, Debug)]
struct HostLstm {
    input: HostLinear,
    hidden: HostLinear,
    size: usize,
}

impl HostLstm {
    fn new(l: &FusedLstm) -> HostLstm {
        HostLstm { input: HostLinear::new(&l.input), hidden: HostLinear::new(&l.hidden), size: l.hidden_size() }
    }

    /// One step: `gates` [4H] holds the input's part (with the bias); h and c are updated.
    fn cell(&self, gates: &mut [f32], h: &mut [f32], c: &mut [f32]) {
        self.hidden.accumulate(h, gates);
        lstm_update_dispatch(gates, h, c);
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
        }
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
    /// last m user poses `users` [m·U], step-major.
    pub fn step(&self, users: &[f32], recent: &[f32]) -> Vec<f32> {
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
        let pose_input: Vec<f32> = if self.reads_seed_motion() {
            let k = recent.len() / r - 1;
            assert!(k > 0, "host generator: this decoder reads its seed's motion and needs the poses before the previous one");
            let scale = super::network::STEPS_PER_SECOND / k as f32;
            newest.iter().copied().chain(newest.iter().zip(&recent[..r]).map(|(a, b)| (a - b) * scale)).collect()
        } else {
            newest.to_vec()
        };
        let (eh, dh) = (self.encoder.size, self.decoder.size);
        let (mut h, mut c, mut gates) = (vec![0.0; eh], vec![0.0; eh], vec![0.0; 4 * eh]);
        for x in users.chunks_exact(u) {
            self.encoder.input.apply(x, &mut gates);
            self.encoder.cell(&mut gates, &mut h, &mut c);
        }
        let mut z = vec![0.0; self.to_z.d_out];
        self.to_z.apply(&h, &mut z);
        let mut hc = vec![0.0; 2 * dh];
        self.init.apply(&z, &mut hc);
        hc.iter_mut().for_each(|v| *v = tanh(*v));
        let (mut h, mut c) = (hc[..dh].to_vec(), hc[dh..].to_vec());
        let mut gates = vec![0.0; 4 * dh];
        self.decoder.input.apply(&pose_input, &mut gates);
        self.from_z.accumulate(&z, &mut gates);
        self.decoder.cell(&mut gates, &mut h, &mut c);
        let mut y = vec![0.0; self.robot_dim()];
        self.out.apply(&h, &mut y);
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
        // Every variant, and a decoder that reads its seed's motion over 3 steps.
        for c in Variant::ALL.map(ModelConfig::paper).into_iter().chain([ModelConfig::paper(Variant::Full).with_seed_motion(3)]) {
            let v = format!("{} (seed motion {})", c.variant, c.seed_motion);
            let g = Generator::new(&c, &dev);
            let host = HostGenerator::new(&g);
            assert_eq!((host.user_dim(), host.robot_dim()), (c.user_dim, c.robot_dim));
            assert_eq!(host.reads_seed_motion(), c.seed_motion > 0);
            let users = Tensor::<3>::random([1, c.windows.m, c.user_dim], Distribution::Uniform(-1.0, 1.0), &dev);
            let recent = Tensor::<3>::random([1, c.seed_depth(), c.robot_dim], Distribution::Uniform(-1.0, 1.0), &dev);
            let burn_y = host_values(g.step(users.clone(), recent.clone()));
            let host_y = host.step(&host_values(users), &host_values(recent));
            assert_eq!(host_y.len(), burn_y.len());
            let scale = burn_y.iter().fold(0f32, |a, v| a.max(v.abs()));
            assert!(scale > 1e-3, "{v}: outputs are not trivially zero");
            for (a, b) in host_y.iter().zip(&burn_y) {
                assert!((a - b).abs() <= 1e-5 + 1e-4 * scale, "{v}: host {a} vs burn {b}");
            }
        }
    }

    #[test]
    fn exp_sigmoid_and_tanh_are_accurate_everywhere() {
        let mut x = -100.0f32;
        while x <= 100.0 {
            let e = (x as f64).exp();
            if x.abs() <= 87.0 {
                assert!(((exp(x) as f64) - e).abs() <= 3e-7 * e, "exp({x}) = {} vs {e}", exp(x));
            }
            let s = 1.0 / (1.0 + (-x as f64).exp());
            assert!((sigmoid(x) as f64 - s).abs() < 3e-7, "sigmoid({x})");
            assert!((tanh(x) as f64 - (x as f64).tanh()).abs() < 5e-7, "tanh({x})");
            assert!(sigmoid(x).is_finite() && tanh(x).abs() <= 1.0);
            x += 0.0137;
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
