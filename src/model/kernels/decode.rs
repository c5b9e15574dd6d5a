//! The decoder's window on the CPU: T closed-loop steps (pose input, gates, cell, output pose
//! fed back or the teacher's), forward with its tape and back; and the decoder's pose input
//! (the newest pose and, with a seed of several poses, its velocity), built here once for the
//! CPU.

use super::cell::{cell_backward, cell_forward, tanh_into};
use super::matmul::matmul;
use super::recurrence::{StepWeight, join_state, split_state, weight_gradient};

/// Poses are 10 Hz steps; the seed's velocity is per second.
const STEPS_PER_SECOND: f32 = 10.0;

/// The scale of the seed's velocity for a seed of `depth` poses (oldest first): per second over
/// the depth − 1 steps between its oldest and newest pose; 0 for a seed of one pose (no
/// velocity is read then).
pub(crate) fn velocity_scale(depth: usize) -> f32 {
    if depth > 1 { STEPS_PER_SECOND / (depth - 1) as f32 } else { 0.0 }
}

/// One row of the decoder's pose input into `out`: the newest pose, then — where `out` has room
/// for it (a decoder that reads its seed's motion) — the velocity (newest − oldest) · `scale`.
pub(crate) fn pose_input(newest: &[f32], oldest: &[f32], scale: f32, out: &mut [f32]) {
    let r = newest.len();
    out[..r].copy_from_slice(newest);
    for ((pv, &n), &o) in out[r..].iter_mut().zip(newest).zip(oldest) {
        *pv = (n - o) * scale;
    }
}

/// The sizes of one decoded window (see [`decode_forward`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct DecodeShape {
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

    /// Whether step s + 1 is fed the teacher's pose s instead of the generated one.
    pub fn forced(&self, force: u64, s: usize) -> bool {
        s + 1 < self.steps && s < 64 && force >> s & 1 == 1
    }
}

/// The decoder's maps: the pose input's [P, 4H], the recurrent one (packed), the output's
/// [H, R] and its bias [R].
pub(crate) struct DecodeWeights<'a> {
    pub w_in: &'a [f32],
    pub w_hh: &'a StepWeight,
    pub w_out: &'a [f32],
    pub b_out: &'a [f32],
}

/// What backpropagation through [`decode_forward`] needs, step-major.
pub(crate) struct DecodeTape {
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
pub(crate) struct DecodeTapeRef<'a> {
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
pub(crate) struct DecodeInputs<'a> {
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
pub(crate) fn decode_forward(
    inputs: DecodeInputs<'_>,
    force: u64,
    w: &DecodeWeights,
    shape: DecodeShape,
    mut tape: Option<&mut DecodeTape>,
) -> Vec<f32> {
    let DecodeInputs { gz, hc0, seed, teacher } = inputs;
    let DecodeShape { steps, rows: b, hidden, robot: r, depth: d } = shape;
    let (g4, pin, v) = (4 * hidden, shape.pose_input(), velocity_scale(shape.depth));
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
            pose_input(&newest[row * r..(row + 1) * r], &oldest[row * r..(row + 1) * r], v, &mut p[row * pin..(row + 1) * pin]);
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
pub(crate) struct DecodeGrads {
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
pub(crate) fn decode_backward(w: &DecodeWeights, tape: DecodeTapeRef, force: u64, dy: &[f32], shape: DecodeShape) -> DecodeGrads {
    let DecodeShape { steps, rows: b, hidden, robot: r, depth: d } = shape;
    let (g4, pin, v) = (4 * hidden, shape.pose_input(), velocity_scale(shape.depth));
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
