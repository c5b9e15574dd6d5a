//! The CPU's numeric kernels: matrix products on row-major slices and the LSTM cell's
//! elementwise work, forward and backward, vectorised for the CPU it runs on. The Flex
//! implementation of [`super::lstm_op`] is built from these.

use rayon::prelude::*;

use super::host::{sigmoid, tanh};
use super::panels::Panels;

/// Products smaller than this many multiply–adds run on one thread (splitting costs more).
const PARALLEL_WORK: usize = 1 << 18;

/// out [m, n] = op(a)·op(b), or += with `accumulate`; op(a) is [m, k] (a is stored [k, m]
/// when `ta`), op(b) is [k, n] (b is stored [n, k] when `tb`).
pub(crate) fn matmul(out: &mut [f32], a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize), ta: bool, tb: bool, accumulate: bool) {
    assert!(out.len() == m * n && a.len() == m * k && b.len() == k * n, "host matmul: sizes {m}x{k}x{n} do not fit the buffers");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    let (lhs_cs, lhs_rs) = if ta { (m as isize, 1) } else { (1, k as isize) };
    let (rhs_cs, rhs_rs) = if tb { (k as isize, 1) } else { (1, n as isize) };
    let parallelism = if m * n * k >= PARALLEL_WORK { gemm::Parallelism::Rayon(0) } else { gemm::Parallelism::None };
    // SAFETY: the buffers hold m·n, m·k and k·n values (asserted above) and the strides address
    // exactly those (row-major, or its transpose); `out` does not alias the inputs (&mut).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            lhs_cs,
            lhs_rs,
            b.as_ptr(),
            rhs_cs,
            rhs_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// Runs `$body` compiled for AVX-512, for AVX2 + FMA or portably, whichever the CPU has, so that
/// the loops over gate values vectorise (with the branch-free exp they are plain arithmetic).
macro_rules! with_simd {
    ($name:ident, ($($arg:ident : $ty:ty),*), $body:block) => {
        fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                fn avx512($($arg: $ty),*) { body($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) { body($($arg),*) }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has the features `avx512` is compiled for (checked).
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

with_simd!(cell_forward_rows, (gates: &mut [f32], c_prev: &[f32], c: &mut [f32], tanh_c: &mut [f32], h: &mut [f32], n: usize), {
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
});

with_simd!(cell_backward_rows, (act: &[f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32], dgates: &mut [f32], n: usize), {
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
});

/// Rows per parallel chunk of the elementwise gate work.
const ROWS_PER_TASK: usize = 16;

/// Below this many cell values a step's elementwise work stays on one thread: waking the
/// other costs more than it saves (the decoder's 100 × 512).
const PARALLEL_CELLS: usize = 1 << 17;

/// The cell update of `rows` rows: `gates` [rows, 4H] holds the pre-activations and is
/// overwritten with (i, f, g, o) after σ / tanh; c, tanh c and h [rows, H] are written.
pub(super) fn cell_forward(gates: &mut [f32], c_prev: &[f32], c: &mut [f32], tanh_c: &mut [f32], h: &mut [f32], n: usize) {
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
pub(super) fn cell_backward(act: &[f32], c_prev: &[f32], tanh_c: &[f32], dh: &[f32], dc: &mut [f32], dgates: &mut [f32], n: usize) {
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

with_simd!(tanh_into, (src: &[f32], dst: &mut [f32]), {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = tanh(s);
    }
});

/// What backpropagation through [`recurrence_forward`] needs, step-major.
pub(super) struct Tape {
    /// The gates after σ / tanh [T, B, 4H].
    pub act: Vec<f32>,
    /// h_{t−1} [T, B, H] (h0 first).
    pub h_prev: Vec<f32>,
    /// c_t for t = 0..T [T + 1, B, H] (c0 first).
    pub c: Vec<f32>,
}

impl Tape {
    pub fn new(steps: usize, rows: usize, hidden: usize) -> Tape {
        Tape {
            act: vec![0.0; steps * rows * 4 * hidden],
            h_prev: vec![0.0; steps * rows * hidden],
            c: vec![0.0; (steps + 1) * rows * hidden],
        }
    }
}

/// [h, c] rows of width 2H from h and c [B, H].
fn join_state(h: &[f32], c: &[f32], hidden: usize) -> Vec<f32> {
    let mut hc = Vec::with_capacity(2 * h.len());
    for (hr, cr) in h.chunks_exact(hidden).zip(c.chunks_exact(hidden)) {
        hc.extend_from_slice(hr);
        hc.extend_from_slice(cr);
    }
    hc
}

/// h and c [B, H] from [h, c] rows of width 2H.
fn split_state(hc: &[f32], hidden: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut h, mut c) = (Vec::with_capacity(hc.len() / 2), Vec::with_capacity(hc.len() / 2));
    for row in hc.chunks_exact(2 * hidden) {
        h.extend_from_slice(&row[..hidden]);
        c.extend_from_slice(&row[hidden..]);
    }
    (h, c)
}

/// The input part of each step's gates.
#[derive(Clone, Copy)]
pub(super) enum GateInput<'a> {
    /// Given for all steps, [T, B, 4H].
    Gates(&'a [f32]),
    /// The input x [T, B, D] projected by w_in [D, 4H] with the bias b_in [4H], a step at a
    /// time (no [T, B, 4H] buffer of them).
    Project { x: &'a [f32], w_in: &'a [f32], b_in: &'a [f32], d: usize },
}

/// The gradients of the input projection of [`GateInput::Project`] from the gates' gradient
/// dgx [T·B, 4H]: on x [T·B, D] (empty unless `need_dx`), w_in [D, 4H] and b_in [4H].
pub(super) fn projection_backward(
    x: &[f32],
    w_in: &[f32],
    dgx: &[f32],
    (depth, d, g4): (usize, usize, usize),
    need_dx: bool,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut dw_in = vec![0.0; d * g4];
    matmul(&mut dw_in, x, dgx, (d, depth, g4), true, false, false);
    let mut db_in = vec![0.0; g4];
    for row in dgx.chunks_exact(g4) {
        for (a, &g) in db_in.iter_mut().zip(row) {
            *a += g;
        }
    }
    let mut dx = Vec::new();
    if need_dx {
        dx = vec![0.0; depth * d];
        matmul(&mut dx, dgx, w_in, (depth, g4, d), false, true, false);
    }
    (dx, dw_in, db_in)
}

/// T steps of the LSTM from hc0 [B, 2H] given gx [T, B, 4H] and w [H, 4H]: the last state
/// [B, 2H]; the tape filled when given.
pub(super) fn recurrence_forward(
    gx: GateInput,
    hc0: &[f32],
    w: &StepWeight,
    (steps, rows, hidden): (usize, usize, usize),
    mut tape: Option<&mut Tape>,
) -> Vec<f32> {
    let (block, g4) = (rows * hidden, 4 * hidden);
    let fits = match gx {
        GateInput::Gates(gx) => gx.len() == steps * rows * g4,
        GateInput::Project { x, w_in, b_in, d } => x.len() == steps * rows * d && w_in.len() == d * g4 && b_in.len() == g4,
    };
    assert!(fits && hc0.len() == 2 * block && w.hidden == hidden, "lstm recurrence: sizes do not fit");
    let (mut h, mut c) = split_state(hc0, hidden);
    let mut c_next = vec![0.0; block];
    let mut tanh_c = vec![0.0; block];
    let mut gates = vec![0.0; rows * g4];
    if let Some(tape) = tape.as_deref_mut() {
        tape.c[..block].copy_from_slice(&c);
    }
    for t in 0..steps {
        match gx {
            GateInput::Gates(gx) => gates.copy_from_slice(&gx[t * rows * g4..(t + 1) * rows * g4]),
            GateInput::Project { x, w_in, b_in, d } => {
                for row in gates.chunks_exact_mut(g4) {
                    row.copy_from_slice(b_in);
                }
                matmul(&mut gates, &x[t * rows * d..(t + 1) * rows * d], w_in, (rows, d, g4), false, false, true);
            }
        }
        w.add_product(&h, rows, &mut gates);
        if let Some(tape) = tape.as_deref_mut() {
            tape.h_prev[t * block..(t + 1) * block].copy_from_slice(&h);
        }
        cell_forward(&mut gates, &c, &mut c_next, &mut tanh_c, &mut h, hidden);
        std::mem::swap(&mut c, &mut c_next);
        if let Some(tape) = tape.as_deref_mut() {
            tape.act[t * rows * g4..(t + 1) * rows * g4].copy_from_slice(&gates);
            tape.c[(t + 1) * block..(t + 2) * block].copy_from_slice(&c);
        }
    }
    join_state(&h, &c, hidden)
}

/// Backpropagation through [`recurrence_forward`] from the gradient on the last state `dhc`
/// [B, 2H]: the gradients on gx [T, B, 4H], hc0 [B, 2H] and w [H, 4H].
pub(super) fn recurrence_backward(
    w: &StepWeight,
    act: &[f32],
    h_prev: &[f32],
    c: &[f32],
    dhc: &[f32],
    (steps, rows, hidden): (usize, usize, usize),
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (block, g4) = (rows * hidden, 4 * hidden);
    assert!(
        act.len() == steps * rows * g4 && h_prev.len() == steps * block && c.len() == (steps + 1) * block && dhc.len() == 2 * block,
        "lstm recurrence backward: sizes do not fit"
    );
    let (mut dh, mut dc) = split_state(dhc, hidden);
    let mut dgx = vec![0.0; steps * rows * g4];
    let mut tanh_c = vec![0.0; block];
    for t in (0..steps).rev() {
        tanh_into(&c[(t + 1) * block..(t + 2) * block], &mut tanh_c);
        let gates = t * rows * g4..(t + 1) * rows * g4;
        cell_backward(&act[gates.clone()], &c[t * block..(t + 1) * block], &tanh_c, &dh, &mut dc, &mut dgx[gates.clone()], hidden);
        // dh_{t−1} = dgates_t · wᵀ
        w.product_t(&dgx[gates], rows, &mut dh);
    }
    // dw = Σ_t h_{t−1}ᵀ · dgates_t, one product over all steps.
    let dw = weight_gradient(h_prev, &dgx, steps * rows, hidden, g4);
    (dgx, join_state(&dh, &dc, hidden), dw)
}

/// hᵀ · dgates [H, 4H] over `depth` rows of h [depth, H] and dgates [depth, 4H]: a recurrent
/// map's gradient over all steps.
fn weight_gradient(h: &[f32], dgates: &[f32], depth: usize, hidden: usize, g4: usize) -> Vec<f32> {
    let mut dw = vec![0.0; hidden * g4];
    match super::panels::kernels().first() {
        // On AVX2 machines `gemm` built in the dev/test profile runs at a quarter of the panel
        // kernel's rate (18 against 70 GFMA/s on these shapes; in a release build the two are
        // even, docs/PERFORMANCE.md): packing dgates and transposing h for this one product
        // pays for itself there and costs nothing in release. On AVX-512 `gemm` is faster.
        Some(&kernel @ super::panels::Kernel::Avx2) => {
            let packed = Panels::pack_for(dgates, depth, g4, kernel);
            packed.product(&transpose(h, depth, hidden), hidden, &mut dw, false);
        }
        _ => matmul(&mut dw, h, dgates, (hidden, depth, g4), true, false, false),
    }
    dw
}

/// Which vector code the gate loops run on this CPU ("avx512", "avx2" or "portable"), the
/// same test [`with_simd`] makes.
pub fn vector_isa() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return "avx2";
        }
    }
    "portable"
}

/// w [rows, cols] → wᵀ [cols, rows], in tiles that stay in cache (a column walk over a large
/// matrix touches a new cache line per value).
pub(super) fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    const TILE: usize = 32;
    let mut t = vec![0.0; w.len()];
    for i0 in (0..rows).step_by(TILE) {
        for j0 in (0..cols).step_by(TILE) {
            for i in i0..(i0 + TILE).min(rows) {
                for j in j0..(j0 + TILE).min(cols) {
                    t[j * rows + i] = w[i * cols + j];
                }
            }
        }
    }
    t
}

/// A recurrent map W [H, 4H] ready for the products of every step: packed into panels for
/// h·W and its transpose for dgates·Wᵀ (on CPUs with AVX-512 or AVX2 + FMA; the general
/// product elsewhere, which repacks its right operand on every call).
pub(super) struct StepWeight {
    w: Vec<f32>,
    pub hidden: usize,
    panels: Option<Panels>,
    panels_t: Option<Panels>,
}

impl StepWeight {
    pub fn new(w: &[f32], hidden: usize) -> StepWeight {
        let g4 = 4 * hidden;
        assert_eq!(w.len(), hidden * g4, "lstm: the hidden map holds {} values, not {hidden}·{g4}", w.len());
        let panels = Panels::pack(w, hidden, g4);
        let panels_t = panels.as_ref().and_then(|_| Panels::pack(&transpose(w, hidden, g4), g4, hidden));
        StepWeight { w: w.to_vec(), hidden, panels, panels_t }
    }

    /// gates [rows, 4H] += h [rows, H] · W.
    fn add_product(&self, h: &[f32], rows: usize, gates: &mut [f32]) {
        match &self.panels {
            Some(p) => p.product(h, rows, gates, true),
            None => matmul(gates, h, &self.w, (rows, self.hidden, 4 * self.hidden), false, false, true),
        }
    }

    /// dh [rows, H] = dgates [rows, 4H] · Wᵀ.
    fn product_t(&self, dgates: &[f32], rows: usize, dh: &mut [f32]) {
        match &self.panels_t {
            Some(p) => p.product(dgates, rows, dh, false),
            None => matmul(dh, dgates, &self.w, (rows, 4 * self.hidden, self.hidden), false, true, false),
        }
    }
}

/// The sizes of one decoded window (see [`decode_forward`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct DecodeShape {
    /// Poses decoded (the window's n).
    pub steps: usize,
    pub rows: usize,
    pub hidden: usize,
    /// Values of a robot pose.
    pub robot: usize,
    /// Poses in the seed, 1 + k (k = the seed motion's span; see `network::pose_input`).
    pub depth: usize,
}

impl DecodeShape {
    /// Columns of the decoder's pose input: the newest pose, and its velocity where the seed
    /// holds more than one pose.
    pub fn pose_input(&self) -> usize {
        if self.depth > 1 { 2 * self.robot } else { self.robot }
    }

    /// The velocity's scale, STEPS_PER_SECOND / k.
    fn velocity_scale(&self) -> f32 {
        if self.depth > 1 { super::network::STEPS_PER_SECOND / (self.depth - 1) as f32 } else { 0.0 }
    }

    /// Whether step s + 1 is fed the teacher's pose s instead of the generated one.
    pub fn forced(&self, force: u64, s: usize) -> bool {
        s + 1 < self.steps && s < 64 && force >> s & 1 == 1
    }
}

/// The decoder's maps: the pose input's [P, 4H], the recurrent one (packed), the output's
/// [H, R] and its bias [R].
pub(super) struct DecodeWeights<'a> {
    pub w_in: &'a [f32],
    pub w_hh: &'a StepWeight,
    pub w_out: &'a [f32],
    pub b_out: &'a [f32],
}

/// What backpropagation through [`decode_forward`] needs, step-major.
pub(super) struct DecodeTape {
    /// Each step's pose input [T, B, P].
    pub p: Vec<f32>,
    /// The gates after σ / tanh [T, B, 4H].
    pub act: Vec<f32>,
    /// h_t for t = 0..T [T + 1, B, H] (h0 first).
    pub h: Vec<f32>,
    /// c_t for t = 0..T [T + 1, B, H] (c0 first).
    pub c: Vec<f32>,
}

impl DecodeTape {
    pub fn new(shape: DecodeShape) -> DecodeTape {
        let (t, b, h) = (shape.steps, shape.rows, shape.hidden);
        DecodeTape {
            p: vec![0.0; t * b * shape.pose_input()],
            act: vec![0.0; t * b * 4 * h],
            h: vec![0.0; (t + 1) * b * h],
            c: vec![0.0; (t + 1) * b * h],
        }
    }
}

/// A [`DecodeTape`]'s values, borrowed.
pub(super) struct DecodeTapeRef<'a> {
    pub p: &'a [f32],
    pub act: &'a [f32],
    pub h: &'a [f32],
    pub c: &'a [f32],
}

/// The poses fed to the decoder, step-major [D + T, B, R]: the seed's D poses, then the pose
/// fed after each step. Step s reads the newest, index s + D − 1, and the oldest, index s.
fn fed_poses(seed: &[f32], shape: &DecodeShape) -> Vec<f32> {
    let (b, d, r) = (shape.rows, shape.depth, shape.robot);
    let mut fed = vec![0.0; (d + shape.steps) * b * r];
    for row in 0..b {
        for i in 0..d {
            fed[(i * b + row) * r..(i * b + row + 1) * r].copy_from_slice(&seed[(row * d + i) * r..(row * d + i + 1) * r]);
        }
    }
    fed
}

/// What one window of the decoder reads (see [`decode_forward`]).
#[derive(Clone, Copy)]
pub(super) struct DecodeInputs<'a> {
    pub gz: &'a [f32],
    pub hc0: &'a [f32],
    pub seed: &'a [f32],
    pub teacher: &'a [f32],
}

/// One window of the decoder's closed loop: `steps` poses from the state hc0 [B, 2H], each
/// step's gates gz [B, 4H] (z's part and the bias) + p·W_in + h·W_hh with p the pose input from
/// the last D poses fed, the pose y = h·W_out + b_out, fed back — or, where `force` has bit s
/// set, the teacher's pose s [B, T, R] instead. `seed` [B, D, R], oldest first. Returns y
/// [B, T, R]; the tape is filled when given.
pub(super) fn decode_forward(
    inputs: DecodeInputs<'_>,
    force: u64,
    w: &DecodeWeights,
    shape: DecodeShape,
    mut tape: Option<&mut DecodeTape>,
) -> Vec<f32> {
    let DecodeInputs { gz, hc0, seed, teacher } = inputs;
    let DecodeShape { steps, rows: b, hidden, robot: r, depth: d } = shape;
    let (g4, pin, v) = (4 * hidden, shape.pose_input(), shape.velocity_scale());
    assert!(
        gz.len() == b * g4
            && hc0.len() == 2 * b * hidden
            && seed.len() == b * d * r
            && teacher.len() == b * steps * r
            && w.w_in.len() == pin * g4
            && w.w_hh.hidden == hidden
            && w.w_out.len() == hidden * r
            && w.b_out.len() == r,
        "lstm decode: sizes do not fit"
    );
    let mut fed = fed_poses(seed, &shape);
    let (mut h, mut c) = split_state(hc0, hidden);
    let block = b * hidden;
    let (mut c_next, mut tanh_c) = (vec![0.0; block], vec![0.0; block]);
    let mut gates = vec![0.0; b * g4];
    let mut p = vec![0.0; b * pin];
    let mut y = vec![0.0; b * r];
    let mut out = vec![0.0; b * steps * r];
    if let Some(tape) = tape.as_deref_mut() {
        tape.h[..block].copy_from_slice(&h);
        tape.c[..block].copy_from_slice(&c);
    }
    for s in 0..steps {
        let newest = &fed[(s + d - 1) * b * r..(s + d) * b * r];
        let oldest = &fed[s * b * r..(s + 1) * b * r];
        for row in 0..b {
            let (nw, od) = (&newest[row * r..(row + 1) * r], &oldest[row * r..(row + 1) * r]);
            let pr = &mut p[row * pin..(row + 1) * pin];
            pr[..r].copy_from_slice(nw);
            if d > 1 {
                for ((pv, &n), &o) in pr[r..].iter_mut().zip(nw).zip(od) {
                    *pv = (n - o) * v;
                }
            }
        }
        gates.copy_from_slice(gz);
        matmul(&mut gates, &p, w.w_in, (b, pin, g4), false, false, true);
        w.w_hh.add_product(&h, b, &mut gates);
        cell_forward(&mut gates, &c, &mut c_next, &mut tanh_c, &mut h, hidden);
        std::mem::swap(&mut c, &mut c_next);
        for row in y.chunks_exact_mut(r) {
            row.copy_from_slice(w.b_out);
        }
        matmul(&mut y, &h, w.w_out, (b, hidden, r), false, false, true);
        for row in 0..b {
            out[(row * steps + s) * r..(row * steps + s + 1) * r].copy_from_slice(&y[row * r..(row + 1) * r]);
        }
        let next = &mut fed[(s + d) * b * r..(s + d + 1) * b * r];
        if shape.forced(force, s) {
            for row in 0..b {
                next[row * r..(row + 1) * r].copy_from_slice(&teacher[(row * steps + s) * r..(row * steps + s + 1) * r]);
            }
        } else {
            next.copy_from_slice(&y);
        }
        if let Some(tape) = tape.as_deref_mut() {
            tape.p[s * b * pin..(s + 1) * b * pin].copy_from_slice(&p);
            tape.act[s * b * g4..(s + 1) * b * g4].copy_from_slice(&gates);
            tape.h[(s + 1) * block..(s + 2) * block].copy_from_slice(&h);
            tape.c[(s + 1) * block..(s + 2) * block].copy_from_slice(&c);
        }
    }
    out
}

/// The gradients of [`decode_forward`] given the gradient `dy` on its output [B, T, R].
pub(super) struct DecodeGrads {
    /// On gz [B, 4H], hc0 [B, 2H] and the seed [B, D, R].
    pub gz: Vec<f32>,
    pub hc0: Vec<f32>,
    pub seed: Vec<f32>,
    /// On W_in [P, 4H], W_hh [H, 4H], W_out [H, R], b_out [R].
    pub w_in: Vec<f32>,
    pub w_hh: Vec<f32>,
    pub w_out: Vec<f32>,
    pub b_out: Vec<f32>,
}

/// Backpropagation through [`decode_forward`] (the teacher's poses are data: no gradient).
/// The weight gradients are one product each over all steps.
pub(super) fn decode_backward(w: &DecodeWeights, tape: DecodeTapeRef, force: u64, dy: &[f32], shape: DecodeShape) -> DecodeGrads {
    let DecodeShape { steps, rows: b, hidden, robot: r, depth: d } = shape;
    let (g4, pin, v) = (4 * hidden, shape.pose_input(), shape.velocity_scale());
    let block = b * hidden;
    assert!(
        dy.len() == b * steps * r
            && tape.p.len() == steps * b * pin
            && tape.act.len() == steps * b * g4
            && tape.h.len() == (steps + 1) * block
            && tape.c.len() == (steps + 1) * block,
        "lstm decode backward: sizes do not fit"
    );
    // The gradient on each pose fed, step-major as in `fed_poses`, gathered from the steps
    // that read it (all later than the one that made it).
    let mut dfed = vec![0.0; (d + steps) * b * r];
    // The gradient on each step's output, its own and that of its pose fed back, [T, B, R].
    let mut dyt = vec![0.0; steps * b * r];
    let mut dgates = vec![0.0; steps * b * g4];
    let (mut dh_next, mut dc) = (vec![0.0; block], vec![0.0; block]);
    let mut dh = vec![0.0; block];
    let mut tanh_c = vec![0.0; block];
    let mut dp = vec![0.0; b * pin];
    for s in (0..steps).rev() {
        let dys = &mut dyt[s * b * r..(s + 1) * b * r];
        for row in 0..b {
            dys[row * r..(row + 1) * r].copy_from_slice(&dy[(row * steps + s) * r..(row * steps + s + 1) * r]);
        }
        if !shape.forced(force, s) {
            for (a, &f) in dys.iter_mut().zip(&dfed[(s + d) * b * r..(s + d + 1) * b * r]) {
                *a += f;
            }
        }
        dh.copy_from_slice(&dh_next);
        matmul(&mut dh, dys, w.w_out, (b, r, hidden), false, true, true);
        tanh_into(&tape.c[(s + 1) * block..(s + 2) * block], &mut tanh_c);
        let gates = s * b * g4..(s + 1) * b * g4;
        cell_backward(
            &tape.act[gates.clone()],
            &tape.c[s * block..(s + 1) * block],
            &tanh_c,
            &dh,
            &mut dc,
            &mut dgates[gates.clone()],
            hidden,
        );
        matmul(&mut dp, &dgates[gates.clone()], w.w_in, (b, g4, pin), false, true, false);
        let (before, after) = dfed.split_at_mut((s + d - 1) * b * r);
        let newest = &mut after[..b * r];
        for row in 0..b {
            let dpr = &dp[row * pin..(row + 1) * pin];
            let nw = &mut newest[row * r..(row + 1) * r];
            for (k, n) in nw.iter_mut().enumerate() {
                *n += dpr[k] + if d > 1 { v * dpr[r + k] } else { 0.0 };
            }
            if d > 1 {
                let od = &mut before[(s * b + row) * r..(s * b + row + 1) * r];
                for (k, o) in od.iter_mut().enumerate() {
                    *o -= v * dpr[r + k];
                }
            }
        }
        w.w_hh.product_t(&dgates[gates], b, &mut dh_next);
    }
    let mut gz = vec![0.0; b * g4];
    for step in dgates.chunks_exact(b * g4) {
        for (a, &g) in gz.iter_mut().zip(step) {
            *a += g;
        }
    }
    let mut seed = vec![0.0; b * d * r];
    for row in 0..b {
        for i in 0..d {
            seed[(row * d + i) * r..(row * d + i + 1) * r].copy_from_slice(&dfed[(i * b + row) * r..(i * b + row + 1) * r]);
        }
    }
    let depth = steps * b;
    let mut w_in = vec![0.0; pin * g4];
    matmul(&mut w_in, tape.p, &dgates, (pin, depth, g4), true, false, false);
    let w_hh = weight_gradient(&tape.h[..depth * hidden], &dgates, depth, hidden, g4);
    let mut w_out = vec![0.0; hidden * r];
    matmul(&mut w_out, &tape.h[block..], &dyt, (hidden, depth, r), true, false, false);
    let mut b_out = vec![0.0; r];
    for row in dyt.chunks_exact(r) {
        for (a, &g) in b_out.iter_mut().zip(row) {
            *a += g;
        }
    }
    DecodeGrads { gz, hc0: join_state(&dh_next, &dc, hidden), seed, w_in, w_hh, w_out, b_out }
}
