//! T steps of the LSTM on the CPU, forward (with the tape backpropagation needs) and back, from
//! gates given or projected a step at a time, with the recurrent map packed once per update.

use super::cell::{cell_backward, cell_forward, tanh_into};
use super::matmul::{matmul, transpose};
use super::panels::Panels;

/// What backpropagation through [`recurrence_forward`] needs, step-major.
pub(crate) struct Tape {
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
pub(crate) fn join_state(h: &[f32], c: &[f32], hidden: usize) -> Vec<f32> {
    let mut hc = Vec::with_capacity(2 * h.len());
    for (hr, cr) in h.chunks_exact(hidden).zip(c.chunks_exact(hidden)) {
        hc.extend_from_slice(hr);
        hc.extend_from_slice(cr);
    }
    hc
}

/// h and c [B, H] from [h, c] rows of width 2H.
pub(crate) fn split_state(hc: &[f32], hidden: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut h, mut c) = (Vec::with_capacity(hc.len() / 2), Vec::with_capacity(hc.len() / 2));
    for row in hc.chunks_exact(2 * hidden) {
        h.extend_from_slice(&row[..hidden]);
        c.extend_from_slice(&row[hidden..]);
    }
    (h, c)
}

/// The input part of each step's gates.
#[derive(Clone, Copy)]
pub(crate) enum GateInput<'a> {
    /// Given for all steps, [T, B, 4H].
    Gates(&'a [f32]),
    /// The input x [T, B, D] projected by w_in [D, 4H] with the bias b_in [4H], a step at a
    /// time (no [T, B, 4H] buffer of them).
    Project { x: &'a [f32], w_in: &'a [f32], b_in: &'a [f32], d: usize },
}

/// The gradients of the input projection of [`GateInput::Project`] from the gates' gradient
/// dgx [T·B, 4H]: on x [T·B, D] (empty unless `need_dx`), w_in [D, 4H] and b_in [4H].
pub(crate) fn projection_backward(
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
pub(crate) fn recurrence_forward(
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
pub(crate) fn recurrence_backward(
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
pub(crate) fn weight_gradient(h: &[f32], dgates: &[f32], depth: usize, hidden: usize, g4: usize) -> Vec<f32> {
    let mut dw = vec![0.0; hidden * g4];
    match super::panels::kernels().first() {
        // On AVX2 machines `gemm` built in the dev/test profile is far slower than the panel
        // kernel on these shapes (in release the two are even; docs/PERFORMANCE.md has the
        // rates): packing dgates and transposing h for this one product pays for itself there
        // and costs nothing in release. On AVX-512 `gemm` is faster.
        Some(&kernel @ super::panels::Kernel::Avx2) => {
            let packed = Panels::pack_for(dgates, depth, g4, kernel);
            packed.product(&transpose(h, depth, hidden), hidden, &mut dw, false);
        }
        _ => matmul(&mut dw, h, dgates, (hidden, depth, g4), true, false, false),
    }
    dw
}

/// A recurrent map W [H, 4H] ready for the products of every step: packed into panels for
/// h·W and its transpose for dgates·Wᵀ (on CPUs with AVX-512 or AVX2 + FMA; the general
/// product elsewhere, which repacks its right operand on every call).
pub(crate) struct StepWeight {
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
        let panels_t = panels.as_ref().and_then(|_| Panels::pack_transposed(w, hidden, g4));
        StepWeight { w: w.to_vec(), hidden, panels, panels_t }
    }

    /// gates [rows, 4H] += h [rows, H] · W.
    pub(crate) fn add_product(&self, h: &[f32], rows: usize, gates: &mut [f32]) {
        match &self.panels {
            Some(p) => p.product(h, rows, gates, true),
            None => matmul(gates, h, &self.w, (rows, self.hidden, 4 * self.hidden), false, false, true),
        }
    }

    /// dh [rows, H] = dgates [rows, 4H] · Wᵀ.
    pub(crate) fn product_t(&self, dgates: &[f32], rows: usize, dh: &mut [f32]) {
        match &self.panels_t {
            Some(p) => p.product(dgates, rows, dh, false),
            None => matmul(dh, dgates, &self.w, (rows, 4 * self.hidden, self.hidden), false, true, false),
        }
    }
}
