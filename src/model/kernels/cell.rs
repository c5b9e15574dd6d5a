//! The LSTM cell's elementwise step on the CPU, forward and back, and the activations it is made
//! of: the one place on the CPU where the gate arithmetic is written (training's recurrence and
//! decoder window, and generation at batch 1, all call it). Gates are in PyTorch's order (input,
//! forget, cell, output).

use rayon::prelude::*;

use super::simd::with_simd;

/// e^x to within 2e-7 relative for |x| ≤ 87 (clamped beyond), branch-free so that a loop of it
/// vectorises: x = k ln 2 + r with |r| ≤ ln 2 / 2, e^r by its Taylor series to r⁶ (error
/// r⁷/7! ≤ 1.3e-7), 2^k by the exponent bits. k is rounded by adding 1.5·2²³ (the integer
/// lands in the low mantissa bits), not by a float → int cast, whose saturation rules kept the
/// loops scalar. libm's expf is a call per value, and the gates' σ and tanh were a fifth of a
/// generation step.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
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
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// tanh x = 1 − 2 / (e^{2x} + 1): within 3e-7 absolute (the metrics' scale is metres).
#[inline(always)]
pub(crate) fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

with_simd! {
    pub(crate) fn cell_forward_rows(gates: &mut [f32], c_prev: &[f32], c: &mut [f32], tanh_c: &mut [f32], h: &mut [f32], n: usize) {
    for ((((g, cp), c), tc), h) in gates.chunks_exact_mut(4 * n).zip(c_prev.chunks_exact(n)).zip(c.chunks_exact_mut(n)).zip(tanh_c.chunks_exact_mut(n)).zip(h.chunks_exact_mut(n)) {
        // The activations first, one slice per loop (loops over four parts of one row at once
        // stayed scalar), then the update from them.
        let (ifg, o) = g.split_at_mut(3 * n);
        let (if_, gg) = ifg.split_at_mut(2 * n);
        for v in if_.iter_mut() {
            *v = sigmoid(*v);
        }
        for v in o.iter_mut() {
            *v = sigmoid(*v);
        }
        for v in gg.iter_mut() {
            *v = tanh(*v);
        }
        let (i, f, gg, o) = (&g[..n], &g[n..2 * n], &g[2 * n..3 * n], &g[3 * n..]);
        for ((((((&i, &f), &gv), &o), &cp), c), (tc, h)) in i.iter().zip(f).zip(gg).zip(o).zip(cp).zip(c.iter_mut()).zip(tc.iter_mut().zip(h.iter_mut())) {
            let cv = f * cp + i * gv;
            let t = tanh(cv);
            *c = cv;
            *tc = t;
            *h = o * t;
        }
    }
    }
}

with_simd! {
    pub(crate) fn cell_backward_rows(act: &[f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32], dgates: &mut [f32], n: usize) {
    let rows = act.chunks_exact(4 * n).zip(c_prev.chunks_exact(n)).zip(tanh_c.chunks_exact(n)).zip(dh.chunks_exact(n)).zip(dc.chunks_exact_mut(n)).zip(dgates.chunks_exact_mut(4 * n));
    for (((((a, cp), tc), dh), dc), dg) in rows {
        let (i, rest) = a.split_at(n);
        let (f, rest) = rest.split_at(n);
        let (g, o) = rest.split_at(n);
        let (di, rest) = dg.split_at_mut(n);
        let (df, rest) = rest.split_at_mut(n);
        let (dgg, d_o) = rest.split_at_mut(n);
        let (o, d_o, cp, tc, dh, dc) = (&o[..n], &mut d_o[..n], &cp[..n], &tc[..n], &dh[..n], &mut dc[..n]);
        for k in 0..n {
            let dct = dc[k] + dh[k] * o[k] * (1.0 - tc[k] * tc[k]);
            d_o[k] = dh[k] * tc[k] * o[k] * (1.0 - o[k]);
            di[k] = dct * g[k] * i[k] * (1.0 - i[k]);
            dgg[k] = dct * i[k] * (1.0 - g[k] * g[k]);
            df[k] = dct * cp[k] * f[k] * (1.0 - f[k]);
            dc[k] = dct * f[k];
        }
    }
    }
}

/// Rows per parallel chunk of the elementwise gate work.
const ROWS_PER_TASK: usize = 16;

/// Below this many cell values a step's elementwise work stays on one thread: waking the
/// other costs more than it saves (the decoder's 100 × 512).
const PARALLEL_CELLS: usize = 1 << 17;

/// The cell update of `rows` rows: `gates` [rows, 4H] holds the pre-activations and is
/// overwritten with (i, f, g, o) after σ / tanh; c, tanh c and h [rows, H] are written.
pub(crate) fn cell_forward(gates: &mut [f32], c_prev: &[f32], c: &mut [f32], tanh_c: &mut [f32], h: &mut [f32], n: usize) {
    if c.len() < PARALLEL_CELLS {
        return cell_forward_rows(gates, c_prev, c, tanh_c, h, n);
    }
    let r = ROWS_PER_TASK;
    gates
        .par_chunks_mut(r * 4 * n)
        .zip(c_prev.par_chunks(r * n))
        .zip(c.par_chunks_mut(r * n))
        .zip(tanh_c.par_chunks_mut(r * n))
        .zip(h.par_chunks_mut(r * n))
        .for_each(|((((g, cp), c), tc), h)| cell_forward_rows(g, cp, c, tc, h, n));
}

/// The cell's backward step: from dh (on h_t) and dc (on c_t, from step t + 1) the gradient
/// on the pre-activation gates (written to `dgates`) and on c_{t−1} (written over `dc`).
pub(crate) fn cell_backward(act: &[f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32], dgates: &mut [f32], n: usize) {
    if dc.len() < PARALLEL_CELLS {
        return cell_backward_rows(act, c_prev, tanh_c, dh, dc, dgates, n);
    }
    let r = ROWS_PER_TASK;
    act.par_chunks(r * 4 * n)
        .zip(c_prev.par_chunks(r * n))
        .zip(tanh_c.par_chunks(r * n))
        .zip(dh.par_chunks(r * n))
        .zip(dc.par_chunks_mut(r * n))
        .zip(dgates.par_chunks_mut(r * 4 * n))
        .for_each(|(((((a, cp), tc), dh), dc), dg)| cell_backward_rows(a, cp, tc, dh, dc, dg, n));
}

with_simd! {
    pub(crate) fn tanh_into(src: &[f32], dst: &mut [f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = tanh(s);
    }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn one_row_and_many_rows_give_the_same_step() {
        // The serial and the parallel paths, against a row computed alone.
        let (rows, n) = (PARALLEL_CELLS / 64 + 3, 64);
        let pre: Vec<f32> = (0..rows * 4 * n).map(|k| ((k * 37 % 101) as f32 - 50.0) / 10.0).collect();
        let c_prev: Vec<f32> = (0..rows * n).map(|k| ((k * 13 % 17) as f32 - 8.0) / 4.0).collect();
        let (mut g, mut c, mut tc, mut h) = (pre.clone(), vec![0.0; rows * n], vec![0.0; rows * n], vec![0.0; rows * n]);
        cell_forward(&mut g, &c_prev, &mut c, &mut tc, &mut h, n);
        for row in [0, rows / 2, rows - 1] {
            let (mut g1, mut c1, mut tc1, mut h1) =
                (pre[row * 4 * n..(row + 1) * 4 * n].to_vec(), vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            cell_forward(&mut g1, &c_prev[row * n..(row + 1) * n], &mut c1, &mut tc1, &mut h1, n);
            assert_eq!(h1, h[row * n..(row + 1) * n], "row {row}");
            assert_eq!(c1, c[row * n..(row + 1) * n], "row {row}");
            let (i, f, gg, o) = (
                sigmoid(pre[row * 4 * n]),
                sigmoid(pre[row * 4 * n + n]),
                tanh(pre[row * 4 * n + 2 * n]),
                sigmoid(pre[row * 4 * n + 3 * n]),
            );
            let c0 = f * c_prev[row * n] + i * gg;
            assert!((c[row * n] - c0).abs() < 1e-6 && (h[row * n] - o * tanh(c0)).abs() < 1e-6);
        }
    }
}
