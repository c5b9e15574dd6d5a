//! The recurrence in burn's own ops, for any backend (Cube's implementation, and the
//! reference the tests hold the others to).

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Slice, TensorMetadata};

use super::types::{DecodeStart, DecodeTape, DecoderMaps, RecurrenceGrads, RecurrenceTape};

/// A cell step forward: (activations [B, 4H], h_t, c_t) from the pre-activation gates and c_{t−1}.
type CellForward<B> = fn(FloatTensor<B>, FloatTensor<B>) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);
/// A cell step back: (the gradient on the gates, on c_{t−1}) from the activations, c_{t−1}, c_t, dh and dc.
type CellBackward<B> =
    fn(FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) -> (FloatTensor<B>, FloatTensor<B>);

/// The backend's own cell step and its backward (`LstmOps::lstm_cell` and
/// `lstm_cell_backward`: Cube's kernels on wgpu, [`gates`] elsewhere), which the compositions
/// here step through.
pub struct Cell<B: Backend> {
    pub forward: CellForward<B>,
    pub backward: CellBackward<B>,
}

impl<B: Backend> Clone for Cell<B> {
    fn clone(&self) -> Cell<B> {
        *self
    }
}

impl<B: Backend> Copy for Cell<B> {}

fn cols<B: Backend>(t: FloatTensor<B>, from: usize, to: usize) -> FloatTensor<B> {
    let [rows, _] = t.shape().dims::<2>();
    B::float_slice(t, &[Slice::from(0..rows), Slice::from(from..to)])
}

/// x [T, B, D] · w_in [D, 4H] + b_in [4H]: the input part of every step's gates.
pub fn project<B: Backend>(x: FloatTensor<B>, w_in: FloatTensor<B>, b_in: FloatTensor<B>) -> FloatTensor<B> {
    let [t, b, d] = x.shape().dims::<3>();
    let g4 = w_in.shape().dims::<2>()[1];
    let gx = B::float_matmul(B::float_reshape(x, [t * b, d].into()), w_in);
    let bias = B::float_expand(B::float_reshape(b_in, [1, g4].into()), [t * b, g4].into());
    B::float_reshape(B::float_add(gx, bias), [t, b, g4].into())
}

/// The gradients of [`project`] from the gates' gradient dgx [T, B, 4H]: on x (zeros
/// unless `need_dx`), w_in and b_in.
pub fn projection_backward<B: Backend>(
    x: FloatTensor<B>,
    w_in: FloatTensor<B>,
    dgx: FloatTensor<B>,
    need_dx: bool,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let [t, b, d] = x.shape().dims::<3>();
    let g4 = w_in.shape().dims::<2>()[1];
    let dgx = B::float_reshape(dgx, [t * b, g4].into());
    let dw_in = B::float_matmul(B::float_transpose(B::float_reshape(x.clone(), [t * b, d].into())), dgx.clone());
    let db_in = B::float_reshape(B::float_sum_dim(dgx.clone(), 0), [g4].into());
    let dx = if need_dx {
        B::float_reshape(B::float_matmul(dgx, B::float_transpose(w_in)), [t, b, d].into())
    } else {
        B::float_zeros([t, b, d].into(), &x.device(), burn::tensor::FloatDType::F32)
    };
    (dx, dw_in, db_in)
}

fn step<B: Backend>(t: FloatTensor<B>, s: usize) -> FloatTensor<B> {
    let [_, b, w] = t.shape().dims::<3>();
    B::float_reshape(B::float_slice(t, &[Slice::from(s..s + 1), Slice::from(0..b), Slice::from(0..w)]), [b, w].into())
}

fn stack<B: Backend>(steps: Vec<FloatTensor<B>>) -> FloatTensor<B> {
    let steps = steps
        .into_iter()
        .map(|t| {
            let [b, w] = t.shape().dims::<2>();
            B::float_reshape(t, [1, b, w].into())
        })
        .collect();
    B::float_cat(steps, 0)
}

/// 1 − x, elementwise.
fn one_minus<B: Backend>(x: FloatTensor<B>) -> FloatTensor<B> {
    B::float_add_scalar(B::float_neg(x), 1.0f32.into())
}

/// The gate arithmetic of one step in burn's ops (the default `LstmOps::lstm_cell`):
/// σ on the input, forget and output gates, tanh on the cell gate.
pub fn gates<B: Backend>(pre: FloatTensor<B>, c_prev: FloatTensor<B>) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let h = pre.shape().dims::<2>()[1] / 4;
    let (i, f) = (B::sigmoid(cols::<B>(pre.clone(), 0, h)), B::sigmoid(cols::<B>(pre.clone(), h, 2 * h)));
    let (g, o) = (B::float_tanh(cols::<B>(pre.clone(), 2 * h, 3 * h)), B::sigmoid(cols::<B>(pre, 3 * h, 4 * h)));
    let c = B::float_add(B::float_mul(f.clone(), c_prev), B::float_mul(i.clone(), g.clone()));
    let hs = B::float_mul(o.clone(), B::float_tanh(c.clone()));
    (B::float_cat(vec![i, f, g, o], 1), hs, c)
}

/// The backward of [`gates`] in burn's ops (the default `LstmOps::lstm_cell_backward`).
pub fn gates_backward<B: Backend>(
    a: FloatTensor<B>,
    c_prev: FloatTensor<B>,
    c_t: FloatTensor<B>,
    dh: FloatTensor<B>,
    dc: FloatTensor<B>,
) -> (FloatTensor<B>, FloatTensor<B>) {
    let h = a.shape().dims::<2>()[1] / 4;
    let (i, f, g, o) =
        (cols::<B>(a.clone(), 0, h), cols::<B>(a.clone(), h, 2 * h), cols::<B>(a.clone(), 2 * h, 3 * h), cols::<B>(a, 3 * h, 4 * h));
    let tanh_c = B::float_tanh(c_t);
    // dc_t = dc + dh · o · (1 − tanh² c_t)
    let dct =
        B::float_add(dc, B::float_mul(B::float_mul(dh.clone(), o.clone()), one_minus::<B>(B::float_mul(tanh_c.clone(), tanh_c.clone()))));
    let d_o = B::float_mul(B::float_mul(dh, tanh_c), B::float_mul(o.clone(), one_minus::<B>(o)));
    let di = B::float_mul(B::float_mul(dct.clone(), g.clone()), B::float_mul(i.clone(), one_minus::<B>(i.clone())));
    let dg = B::float_mul(B::float_mul(dct.clone(), i), one_minus::<B>(B::float_mul(g.clone(), g)));
    let df = B::float_mul(B::float_mul(dct.clone(), c_prev), B::float_mul(f.clone(), one_minus::<B>(f.clone())));
    (B::float_cat(vec![di, df, dg, d_o], 1), B::float_mul(dct, f))
}

/// One step: (activations [B, 4H], h, c).
fn cell<B: Backend>(
    ops: Cell<B>,
    gx: FloatTensor<B>,
    hs: FloatTensor<B>,
    c: FloatTensor<B>,
    w: FloatTensor<B>,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    (ops.forward)(B::float_add(gx, B::float_matmul(hs, w)), c)
}

/// T steps with the tape their backward needs: (hc_T, the tape).
pub fn forward<B: Backend>(
    ops: Cell<B>,
    gx: FloatTensor<B>,
    hc0: FloatTensor<B>,
    w: FloatTensor<B>,
) -> (FloatTensor<B>, RecurrenceTape<B>) {
    let [t, _, g4] = gx.shape().dims::<3>();
    let h = g4 / 4;
    let mut hs = cols::<B>(hc0.clone(), 0, h);
    let mut c = cols::<B>(hc0, h, 2 * h);
    let (mut acts, mut h_prev, mut cs) = (Vec::with_capacity(t), Vec::with_capacity(t), vec![c.clone()]);
    for s in 0..t {
        let (a, next_h, next_c) = cell::<B>(ops, step::<B>(gx.clone(), s), hs.clone(), c, w.clone());
        h_prev.push(hs);
        acts.push(a);
        (hs, c) = (next_h, next_c);
        cs.push(c.clone());
    }
    (B::float_cat(vec![hs, c], 1), RecurrenceTape { act: stack::<B>(acts), h_prev: stack::<B>(h_prev), c: stack::<B>(cs) })
}

/// The last state alone (inference: nothing kept for a backward).
pub fn last_state<B: Backend>(ops: Cell<B>, gx: FloatTensor<B>, hc0: FloatTensor<B>, w: FloatTensor<B>) -> FloatTensor<B> {
    let [t, _, g4] = gx.shape().dims::<3>();
    let h = g4 / 4;
    let mut hs = cols::<B>(hc0.clone(), 0, h);
    let mut c = cols::<B>(hc0, h, 2 * h);
    for s in 0..t {
        (_, hs, c) = cell::<B>(ops, step::<B>(gx.clone(), s), hs, c, w.clone());
    }
    B::float_cat(vec![hs, c], 1)
}

/// One step back: from dh on h_t and dc on c_t, the gradient on the step's
/// pre-activation gates, on h_{t−1} (through wᵀ, given as `w_t`) and on c_{t−1}.
fn cell_backward<B: Backend>(
    ops: Cell<B>,
    a: FloatTensor<B>,
    c_prev: FloatTensor<B>,
    c_t: FloatTensor<B>,
    dh: FloatTensor<B>,
    dc: FloatTensor<B>,
    w_t: &FloatTensor<B>,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let (d, dc) = (ops.backward)(a, c_prev, c_t, dh, dc);
    let dh = B::float_matmul(d.clone(), w_t.clone());
    (d, dh, dc)
}

/// Backpropagation through [`forward`] from the gradient `dhc` on hc_T.
pub fn backward<B: Backend>(ops: Cell<B>, w: FloatTensor<B>, tape: RecurrenceTape<B>, dhc: FloatTensor<B>) -> RecurrenceGrads<B> {
    let RecurrenceTape { act, h_prev, c } = tape;
    let [t, b, g4] = act.shape().dims::<3>();
    let h = g4 / 4;
    let mut dh = cols::<B>(dhc.clone(), 0, h);
    let mut dc = cols::<B>(dhc, h, 2 * h);
    let w_t = B::float_transpose(w);
    let mut dgates = vec![None; t];
    for s in (0..t).rev() {
        let d;
        (d, dh, dc) =
            cell_backward::<B>(ops, step::<B>(act.clone(), s), step::<B>(c.clone(), s), step::<B>(c.clone(), s + 1), dh, dc, &w_t);
        dgates[s] = Some(d);
    }
    let dgx = stack::<B>(dgates.into_iter().map(|d| d.expect("every step's gradient")).collect());
    // dW = Σ_t h_{t−1}ᵀ · dgates_t: one product over all steps.
    let hp = B::float_reshape(h_prev, [t * b, h].into());
    let dw = B::float_matmul(B::float_transpose(hp), B::float_reshape(dgx.clone(), [t * b, g4].into()));
    (dgx, B::float_cat(vec![dh, dc], 1), dw)
}
/// Pose s [B, R] of poses [B, T, R].
fn pose<B: Backend>(t: FloatTensor<B>, s: usize) -> FloatTensor<B> {
    let [b, _, r] = t.shape().dims::<3>();
    B::float_reshape(B::float_slice(t, &[Slice::from(0..b), Slice::from(s..s + 1), Slice::from(0..r)]), [b, r].into())
}

/// Poses [B, R] as [B, T, R].
fn poses<B: Backend>(each: Vec<FloatTensor<B>>) -> FloatTensor<B> {
    let each = each
        .into_iter()
        .map(|t| {
            let [b, r] = t.shape().dims::<2>();
            B::float_reshape(t, [b, 1, r].into())
        })
        .collect();
    B::float_cat(each, 1)
}

/// The decoder's pose input of step s from the poses fed so far (the seed's D first).
fn pose_input<B: Backend>(fed: &[FloatTensor<B>], s: usize, depth: usize) -> FloatTensor<B> {
    let newest = fed[s + depth - 1].clone();
    if depth == 1 {
        return newest;
    }
    let velocity =
        B::float_mul_scalar(B::float_sub(newest.clone(), fed[s].clone()), crate::model::kernels::decode::velocity_scale(depth).into());
    B::float_cat(vec![newest, velocity], 1)
}

/// The decoder window (see `LstmOps::lstm_decode`) in burn's ops: y and the tape.
pub fn decode<B: Backend>(ops: Cell<B>, start: DecodeStart<B>, maps: DecoderMaps<B>, force: u64) -> (FloatTensor<B>, DecodeTape<B>) {
    let DecodeStart { gz, hc0, seed, teacher } = start;
    let DecoderMaps { w_in, w_hh, w_out, b_out } = maps;
    let [b, depth, r] = seed.shape().dims::<3>();
    let steps = teacher.shape().dims::<3>()[1];
    let h = w_hh.shape().dims::<2>()[0];
    let shape = crate::model::kernels::DecodeShape { steps, rows: b, hidden: h, robot: r, depth };
    let b_out = B::float_expand(B::float_reshape(b_out, [1, r].into()), [b, r].into());
    let mut fed: Vec<FloatTensor<B>> = (0..depth).map(|i| pose::<B>(seed.clone(), i)).collect();
    let mut hs = cols::<B>(hc0.clone(), 0, h);
    let mut c = cols::<B>(hc0, h, 2 * h);
    let (mut ys, mut ps, mut acts, mut h_all, mut c_all) = (Vec::new(), Vec::new(), Vec::new(), vec![hs.clone()], vec![c.clone()]);
    for s in 0..steps {
        let p = pose_input::<B>(&fed, s, depth);
        let gx = B::float_add(gz.clone(), B::float_matmul(p.clone(), w_in.clone()));
        let a;
        (a, hs, c) = cell::<B>(ops, gx, hs, c, w_hh.clone());
        let y = B::float_add(B::float_matmul(hs.clone(), w_out.clone()), b_out.clone());
        fed.push(if shape.forced(force, s) { pose::<B>(teacher.clone(), s) } else { y.clone() });
        ys.push(y);
        ps.push(p);
        acts.push(a);
        h_all.push(hs.clone());
        c_all.push(c.clone());
    }
    (poses::<B>(ys), DecodeTape { p: stack::<B>(ps), act: stack::<B>(acts), h: stack::<B>(h_all), c: stack::<B>(c_all) })
}

/// The backward of [`decode`] in burn's ops: the gradients on gz, hc0, the seed, w_in,
/// w_hh, w_out and b_out.
pub fn decode_backward<B: Backend>(
    ops: Cell<B>,
    maps: DecoderMaps<B>,
    tape: DecodeTape<B>,
    dy: FloatTensor<B>,
    force: u64,
    depth: usize,
) -> Vec<FloatTensor<B>> {
    let DecoderMaps { w_in, w_hh, w_out, .. } = maps;
    let DecodeTape { p, act, h: h_all, c } = tape;
    let [steps, b, pin] = p.shape().dims::<3>();
    let h = w_hh.shape().dims::<2>()[0];
    let r = w_out.shape().dims::<2>()[1];
    let g4 = 4 * h;
    let shape = crate::model::kernels::DecodeShape { steps, rows: b, hidden: h, robot: r, depth };
    let device = dy.device();
    let zeros = |dims: [usize; 2]| B::float_zeros(dims.into(), &device, burn::tensor::FloatDType::F32);
    let (w_in_t, w_hh_t, w_out_t) = (B::float_transpose(w_in), B::float_transpose(w_hh), B::float_transpose(w_out));
    let v = crate::model::kernels::decode::velocity_scale(depth);
    let mut dfed: Vec<Option<FloatTensor<B>>> = vec![None; depth + steps];
    let add_to = |slot: &mut Option<FloatTensor<B>>, g: FloatTensor<B>| {
        *slot = Some(match slot.take() {
            Some(x) => B::float_add(x, g),
            None => g,
        })
    };
    let (mut dh_next, mut dc) = (zeros([b, h]), zeros([b, h]));
    let (mut dgates, mut dyt) = (vec![None; steps], vec![None; steps]);
    for s in (0..steps).rev() {
        let mut dys = pose::<B>(dy.clone(), s);
        if !shape.forced(force, s)
            && let Some(f) = dfed[s + depth].take()
        {
            dys = B::float_add(dys, f);
        }
        let dh = B::float_add(dh_next, B::float_matmul(dys.clone(), w_out_t.clone()));
        let d;
        (d, dh_next, dc) =
            cell_backward::<B>(ops, step::<B>(act.clone(), s), step::<B>(c.clone(), s), step::<B>(c.clone(), s + 1), dh, dc, &w_hh_t);
        let dp = B::float_matmul(d.clone(), w_in_t.clone());
        if depth > 1 {
            let dv = cols::<B>(dp.clone(), r, pin);
            add_to(&mut dfed[s + depth - 1], B::float_add(cols::<B>(dp, 0, r), B::float_mul_scalar(dv.clone(), v.into())));
            add_to(&mut dfed[s], B::float_mul_scalar(dv, (-v).into()));
        } else {
            add_to(&mut dfed[s + depth - 1], dp);
        }
        dgates[s] = Some(d);
        dyt[s] = Some(dys);
    }
    let every = |v: Vec<Option<FloatTensor<B>>>| v.into_iter().map(|t| t.expect("every step's gradient")).collect::<Vec<_>>();
    let dg = B::float_reshape(stack::<B>(every(dgates)), [steps * b, g4].into());
    let dyt = B::float_reshape(stack::<B>(every(dyt)), [steps * b, r].into());
    let rows = |t: FloatTensor<B>, from: usize, width: usize| {
        let [_, _, w] = t.shape().dims::<3>();
        B::float_reshape(
            B::float_slice(t, &[Slice::from(from..from + steps), Slice::from(0..b), Slice::from(0..w)]),
            [steps * b, width].into(),
        )
    };
    let dgz = B::float_reshape(B::float_sum_dim(B::float_reshape(dg.clone(), [steps, b * g4].into()), 0), [b, g4].into());
    let dw_in = B::float_matmul(B::float_transpose(B::float_reshape(p, [steps * b, pin].into())), dg.clone());
    let dw_hh = B::float_matmul(B::float_transpose(rows(h_all.clone(), 0, h)), dg);
    let dw_out = B::float_matmul(B::float_transpose(rows(h_all, 1, h)), dyt.clone());
    let db_out = B::float_reshape(B::float_sum_dim(dyt, 0), [r].into());
    let dseed = poses::<B>(dfed.into_iter().take(depth).map(|d| d.unwrap_or_else(|| zeros([b, r]))).collect());
    vec![dgz, B::float_cat(vec![dh_next, dc], 1), dseed, dw_in, dw_hh, dw_out, db_out]
}
