//! The gradients of one training iteration, computed on the host: the CPU engine of
//! [`super::training`].
//!
//! burn's autodiff on its CPU backend spent more than half of an iteration outside the matrix
//! products: a libm call per value for every σ and tanh, a graph node and a fresh tensor per
//! operation, zero-filled gradient buffers, copies. This computes the same gradients by hand.
//! The rollout keeps what backpropagation needs (inputs, gate activations, cell states); the
//! products run through the `gemm` crate burn's CPU backend uses itself (row-major, transposes
//! by strides, on both cores); the gates through the vectorised exp of [`super::host`]; and
//! each weight gradient is one product over all steps of a sequence at once instead of one
//! per step. burn still does the rest: the Adam update, the optimizer state and checkpoints,
//! so a run may move between engines. `tests` checks every gradient against burn's autodiff.
//!
//! Layouts: every matrix is row-major; a sequence over T steps of N rows is stored step-major
//! ([T·N, D]: rows t·N .. t·N + N are step t); a linear map's weight is burn's [d_in, d_out].

use burn::nn::Linear;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};

use super::ModelConfig;
use super::batch::Batch;
use super::host::tanh;
use super::kernels::{cell_backward, cell_forward, matmul, transpose};
use super::lstm::FusedLstm;
use super::network::{Discriminator, Generator};
use super::panels::Panels;

/// Makes glibc's allocator keep freed memory for reuse instead of returning it to the system.
///
/// An iteration allocates about 250 MB of tapes and gradients and frees them at its end. By
/// default glibc maps large blocks afresh (mmap) and unmaps them on free, and trims the heap
/// top after a free, so the next iteration met those pages new: each one a page fault and a
/// zeroed page, an eighth of the iteration's time. With no mmap blocks (large ones come from
/// the heap too) and no trimming, the pages stay. One arena for all threads, too: the step runs
/// on whichever worker of the thread pool takes it, and with an arena per thread the memory of
/// each arena it landed on was kept (peak RSS of the benchmark 360 or 435 MB by the draw; one
/// arena: 348–364 MB). Process-wide and idempotent; other allocators and systems:
/// nothing.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // SAFETY: mallopt only changes allocator thresholds; any value is valid for these.
            unsafe {
                libc::mallopt(libc::M_MMAP_MAX, 0);
                libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
                libc::mallopt(libc::M_ARENA_MAX, 1);
            }
        });
    }
}


/// sums[j] += Σ_i a[i, j] for a [rows, sums.len()].
fn add_column_sums(sums: &mut [f32], a: &[f32]) {
    if sums.is_empty() {
        return;
    }
    for row in a.chunks_exact(sums.len()) {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
}

fn add_into(acc: &mut [f32], v: &[f32]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += b;
    }
}

/// A buffer of values taken from (and given back on drop to) the process's pool of freed
/// ones. An iteration needs ~250 MB of tapes and gradients; fresh zeroed memory for all of it
/// cost a memset (or a page fault) per page each time, and most of it is written in full
/// before it is read. One pool, not one per thread: the step runs on whichever worker of the
/// thread pool takes it, and per-thread pools then held two sets (twice the memory, and the
/// iterations that changed threads met cold pages: 350 or 460 ms by the luck of the draw).
struct Buf(Vec<f32>);

static POOL: std::sync::Mutex<Vec<Vec<f32>>> = std::sync::Mutex::new(Vec::new());

/// Freed buffers the pool keeps at most (an iteration uses about 40 large ones).
const POOL_SIZE: usize = 96;

impl Buf {
    /// `len` values left from an earlier use: only for buffers written in full before read.
    fn stale(len: usize) -> Buf {
        let reused = {
            let mut p = POOL.lock().unwrap_or_else(|e| e.into_inner());
            // The smallest free buffer that is large enough.
            let best = p.iter().enumerate().filter(|(_, v)| v.capacity() >= len).min_by_key(|(_, v)| v.capacity()).map(|(i, _)| i);
            best.map(|i| p.swap_remove(i))
        };
        let mut v = reused.unwrap_or_default();
        if v.len() >= len {
            v.truncate(len);
        } else {
            v.resize(len, 0.0);
        }
        Buf(v)
    }

    fn zeroed(len: usize) -> Buf {
        let mut b = Buf::stale(len);
        b.fill(0.0);
        b
    }
}

impl Drop for Buf {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.0);
        if v.capacity() >= 1024 {
            let mut p = POOL.lock().unwrap_or_else(|e| e.into_inner());
            if p.len() < POOL_SIZE {
                p.push(v);
            }
        }
    }
}

impl std::ops::Deref for Buf {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.0
    }
}

impl std::ops::DerefMut for Buf {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.0
    }
}


/// A linear map's values (or their gradients): weight [d_in, d_out] and bias (empty without).
#[derive(Clone, Debug, PartialEq)]
pub struct HostLinear {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub d_in: usize,
    pub d_out: usize,
    /// Wᵀ [d_out, d_in] for the input's gradient dy·Wᵀ (values only, empty for gradients):
    /// given W itself, gemm repacked it transposed on every call, a tenth of an iteration.
    wt: Vec<f32>,
    /// W and Wᵀ packed for the maps multiplied at every step of a sequence ([`Panels`]; the
    /// general product repacks its right operand per call). `None`: the general product.
    panels: Option<Panels>,
    panels_t: Option<Panels>,
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    let data = t.into_data();
    if data.dtype() == burn::tensor::DType::F32 {
        data.try_into_vec::<f32>().expect("f32 data reads as f32")
    } else {
        // Another float type (not what training uses): convert value by value.
        data.iter::<f32>().collect()
    }
}

impl HostLinear {
    fn of(l: &Linear) -> HostLinear {
        let [d_in, d_out] = l.weight.dims();
        HostLinear { w: values(l.weight.val()), b: l.bias.as_ref().map(|b| values(b.val())).unwrap_or_default(), d_in, d_out, wt: Vec::new(), panels: None, panels_t: None }
    }

    /// With Wᵀ, for the maps whose input gradient backpropagation needs.
    fn transposed(mut self) -> HostLinear {
        self.wt = transpose(&self.w, self.d_in, self.d_out);
        self
    }

    /// With W (and Wᵀ, when present) packed: for the recurrent maps, multiplied once a step.
    fn packed(mut self) -> HostLinear {
        self.panels = Panels::pack(&self.w, self.d_in, self.d_out);
        if self.wt.len() == self.w.len() {
            self.panels_t = Panels::pack(&self.wt, self.d_out, self.d_in);
        }
        self
    }

    fn zeros_like(&self) -> HostLinear {
        HostLinear { w: vec![0.0; self.w.len()], b: vec![0.0; self.b.len()], d_in: self.d_in, d_out: self.d_out, wt: Vec::new(), panels: None, panels_t: None }
    }

    /// y [rows, d_out] = x·W + b (+= without the bias when `accumulate`).
    fn forward(&self, x: &[f32], rows: usize, y: &mut [f32], accumulate: bool) {
        let accumulate = if !accumulate && !self.b.is_empty() {
            for row in y.chunks_exact_mut(self.d_out) {
                row.copy_from_slice(&self.b);
            }
            true
        } else {
            accumulate
        };
        match &self.panels {
            Some(p) => p.product(x, rows, y, accumulate),
            None => matmul(y, x, &self.w, (rows, self.d_in, self.d_out), false, false, accumulate),
        }
    }

    /// dx [rows, d_in] = dy·Wᵀ (+= with `accumulate`).
    fn backward_input(&self, dy: &[f32], rows: usize, dx: &mut [f32], accumulate: bool) {
        if let Some(p) = &self.panels_t {
            p.product(dy, rows, dx, accumulate);
        } else if self.wt.len() == self.w.len() {
            matmul(dx, dy, &self.wt, (rows, self.d_out, self.d_in), false, false, accumulate);
        } else {
            matmul(dx, dy, &self.w, (rows, self.d_out, self.d_in), false, true, accumulate);
        }
    }

    /// This gradient += xᵀ·dy (and the bias's += Σ dy) over `rows` rows.
    fn accumulate_gradient(&mut self, x: &[f32], dy: &[f32], rows: usize) {
        matmul(&mut self.w, x, dy, (self.d_in, rows, self.d_out), true, false, true);
        add_column_sums(&mut self.b, dy);
    }

    fn squared_norm(&self) -> f64 {
        self.w.iter().chain(&self.b).map(|v| (*v as f64) * (*v as f64)).sum()
    }

    fn scale(&mut self, factor: f32) {
        self.w.iter_mut().chain(self.b.iter_mut()).for_each(|v| *v *= factor);
    }

    fn register(self, l: &Linear, grads: &mut GradientsParams, device: &Device) {
        grads.register(l.weight.id, Tensor::<2>::from_data(TensorData::new(self.w, [self.d_in, self.d_out]), device));
        if let Some(bias) = &l.bias {
            grads.register(bias.id, Tensor::<1>::from_data(TensorData::new(self.b, [self.d_out]), device));
        }
    }
}

/// A [`FusedLstm`]'s values (or gradients).
#[derive(Clone, Debug, PartialEq)]
pub struct HostLstm {
    pub input: HostLinear,
    pub hidden: HostLinear,
}

impl HostLstm {
    fn of(l: &FusedLstm) -> HostLstm {
        HostLstm { input: HostLinear::of(&l.input), hidden: HostLinear::of(&l.hidden) }
    }

    /// With Wᵀ of the hidden map (and of the input map when `input`), the hidden map packed.
    fn transposed(self, input: bool) -> HostLstm {
        HostLstm { input: if input { self.input.transposed() } else { self.input }, hidden: self.hidden.transposed().packed() }
    }

    fn size(&self) -> usize {
        self.hidden.d_in
    }
}

/// What backpropagation through an LSTM over a sequence needs (step-major, see the module).
struct LstmTape {
    steps: usize,
    rows: usize,
    x: Buf,
    /// h_{t−1} (zeros at t = 0) [T·N, H].
    h_prev: Buf,
    /// c_t [T·N, H].
    c: Buf,
    tanh_c: Buf,
    /// Gates after σ / tanh [T·N, 4H].
    act: Buf,
    /// h of the last step [N, H].
    h_last: Vec<f32>,
}

/// An LSTM from zeros over `x` [T·N, D] (step-major).
fn lstm_forward(p: &HostLstm, x: Buf, steps: usize, rows: usize) -> LstmTape {
    let (h, g4) = (p.size(), 4 * p.size());
    let block = rows * h;
    let mut act = Buf::stale(steps * rows * g4);
    // The input's part of every step's gates in one product.
    p.input.forward(&x, steps * rows, &mut act, false);
    let (mut h_prev, mut c, mut tanh_c) = (Buf::stale(steps * block), Buf::stale(steps * block), Buf::stale(steps * block));
    h_prev[..block].fill(0.0);
    let zeros = vec![0.0; block];
    let mut h_cur = vec![0.0; block];
    for t in 0..steps {
        let gates = &mut act[t * rows * g4..(t + 1) * rows * g4];
        if t > 0 {
            h_prev[t * block..(t + 1) * block].copy_from_slice(&h_cur);
            p.hidden.forward(&h_cur, rows, gates, true);
        }
        let (before, rest) = c.split_at_mut(t * block);
        let c_prev = if t > 0 { &before[(t - 1) * block..] } else { &zeros[..] };
        cell_forward(gates, c_prev, &mut rest[..block], &mut tanh_c[t * block..(t + 1) * block], &mut h_cur, h);
    }
    LstmTape { steps, rows, x, h_prev, c, tanh_c, act, h_last: h_cur }
}

/// Backpropagation through [`lstm_forward`] from the gradient on the last hidden state. Adds
/// the weights' gradients into `grad` (when given); returns the input's gradient [T·N, D] when
/// `want_dx`.
fn lstm_backward(p: &HostLstm, tape: &LstmTape, dh_last: Vec<f32>, grad: Option<&mut HostLstm>, want_dx: bool) -> Option<Vec<f32>> {
    let (h, g4, n, steps) = (p.size(), 4 * p.size(), tape.rows, tape.steps);
    let block = n * h;
    let zeros = vec![0.0; block];
    let mut dg = Buf::stale(steps * n * g4);
    let mut dh = dh_last;
    let mut dc = vec![0.0; block];
    for t in (0..steps).rev() {
        let c_prev = if t > 0 { &tape.c[(t - 1) * block..t * block] } else { &zeros[..] };
        let gates = t * n * g4..(t + 1) * n * g4;
        cell_backward(&tape.act[gates.clone()], c_prev, &tape.tanh_c[t * block..(t + 1) * block], &dh, &mut dc, &mut dg[gates.clone()], h);
        if t > 0 {
            p.hidden.backward_input(&dg[gates], n, &mut dh, false);
        }
    }
    if let Some(grad) = grad {
        // h_{−1} = 0: step 0 adds nothing to the hidden map's gradient.
        if steps > 1 {
            grad.hidden.accumulate_gradient(&tape.h_prev[block..], &dg[n * g4..], (steps - 1) * n);
        }
        grad.input.accumulate_gradient(&tape.x, &dg, steps * n);
    }
    want_dx.then(|| {
        let mut dx = vec![0.0; tape.x.len()];
        p.input.backward_input(&dg, steps * n, &mut dx, false);
        dx
    })
}

/// The generator's values (or gradients), layer by layer as in [`Generator`].
#[derive(Clone, Debug, PartialEq)]
pub struct HostGeneratorParams {
    pub encoder: HostLstm,
    pub to_z: HostLinear,
    pub init: HostLinear,
    pub decoder: HostLstm,
    pub from_z: HostLinear,
    pub out: HostLinear,
    /// The decoder's input and hidden maps stacked ([R + H, 4H], with the input's bias): a
    /// step's gates from [previous pose, h] in one product, and its backward in one (values
    /// only; empty for gradients). Two products a step, one of them 10 wide, cost more.
    stacked: Option<HostLinear>,
}

/// The discriminator's values (or gradients).
#[derive(Clone, Debug, PartialEq)]
pub struct HostDiscriminatorParams {
    pub lstm: HostLstm,
    pub fc: HostLinear,
}

fn generator_linears(g: &Generator) -> [&Linear; 8] {
    let (e, d) = (&g.encoder, &g.decoder);
    [&e.lstm.input, &e.lstm.hidden, &e.to_z, &d.init, &d.lstm.input, &d.lstm.hidden, &d.from_z, &d.out]
}

fn discriminator_linears(d: &Discriminator) -> [&Linear; 3] {
    [&d.lstm.input, &d.lstm.hidden, &d.fc]
}

/// A set of linear maps' gradients: their global norm, clipping, and handing them to burn.
pub trait HostGradients: Sized {
    fn linears_mut(&mut self) -> Vec<&mut HostLinear>;

    /// Scales all gradients together to a global L2 norm of at most `max_norm` (as
    /// [`super::training::clip_global_norm`]); returns the norm before.
    fn clip_global_norm(&mut self, max_norm: f64) -> f64 {
        let total = self.linears_mut().iter().map(|l| l.squared_norm()).sum::<f64>().sqrt();
        if total > max_norm && total.is_finite() {
            let factor = (max_norm / (total + 1e-6)) as f32;
            self.linears_mut().into_iter().for_each(|l| l.scale(factor));
        }
        total
    }
}

impl HostGradients for HostGeneratorParams {
    fn linears_mut(&mut self) -> Vec<&mut HostLinear> {
        let HostGeneratorParams { encoder, to_z, init, decoder, from_z, out, .. } = self;
        vec![&mut encoder.input, &mut encoder.hidden, to_z, init, &mut decoder.input, &mut decoder.hidden, from_z, out]
    }
}

impl HostGradients for HostDiscriminatorParams {
    fn linears_mut(&mut self) -> Vec<&mut HostLinear> {
        vec![&mut self.lstm.input, &mut self.lstm.hidden, &mut self.fc]
    }
}

impl HostGeneratorParams {
    pub fn of(g: &Generator) -> HostGeneratorParams {
        HostGeneratorParams {
            // The encoder's input gradient is never needed; the decoder's maps are transposed
            // stacked (`with_stacked`).
            encoder: HostLstm::of(&g.encoder.lstm).transposed(false),
            to_z: HostLinear::of(&g.encoder.to_z).transposed(),
            init: HostLinear::of(&g.decoder.init).transposed(),
            decoder: HostLstm::of(&g.decoder.lstm),
            from_z: HostLinear::of(&g.decoder.from_z).transposed(),
            out: HostLinear::of(&g.decoder.out).transposed(),
            stacked: None,
        }
        .with_stacked()
    }

    fn with_stacked(mut self) -> HostGeneratorParams {
        let (x, h) = (&self.decoder.input, &self.decoder.hidden);
        let w: Vec<f32> = x.w.iter().chain(&h.w).copied().collect();
        let d_in = x.d_in + h.d_in;
        let wt = transpose(&w, d_in, x.d_out);
        self.stacked = Some(HostLinear { w, b: x.b.clone(), d_in, d_out: x.d_out, wt, panels: None, panels_t: None }.packed());
        self
    }

    fn zeros_like(&self) -> HostGeneratorParams {
        HostGeneratorParams {
            encoder: HostLstm { input: self.encoder.input.zeros_like(), hidden: self.encoder.hidden.zeros_like() },
            to_z: self.to_z.zeros_like(),
            init: self.init.zeros_like(),
            decoder: HostLstm { input: self.decoder.input.zeros_like(), hidden: self.decoder.hidden.zeros_like() },
            from_z: self.from_z.zeros_like(),
            out: self.out.zeros_like(),
            stacked: None,
        }
    }

    /// As burn gradients of `g`'s parameters, on `device` (the plain device of `g`'s autodiff one).
    pub fn into_gradients(mut self, g: &Generator, device: &Device) -> GradientsParams {
        let mut grads = GradientsParams::new();
        for (mine, theirs) in self.linears_mut().into_iter().zip(generator_linears(g)) {
            std::mem::replace(mine, HostLinear { w: Vec::new(), b: Vec::new(), d_in: 0, d_out: 0, wt: Vec::new(), panels: None, panels_t: None }).register(theirs, &mut grads, device);
        }
        grads
    }
}

impl HostDiscriminatorParams {
    pub fn of(d: &Discriminator) -> HostDiscriminatorParams {
        HostDiscriminatorParams { lstm: HostLstm::of(&d.lstm).transposed(true), fc: HostLinear::of(&d.fc).transposed() }
    }

    fn zeros_like(&self) -> HostDiscriminatorParams {
        HostDiscriminatorParams { lstm: HostLstm { input: self.lstm.input.zeros_like(), hidden: self.lstm.hidden.zeros_like() }, fc: self.fc.zeros_like() }
    }

    pub fn into_gradients(mut self, d: &Discriminator, device: &Device) -> GradientsParams {
        let mut grads = GradientsParams::new();
        for (mine, theirs) in self.linears_mut().into_iter().zip(discriminator_linears(d)) {
            std::mem::replace(mine, HostLinear { w: Vec::new(), b: Vec::new(), d_in: 0, d_out: 0, wt: Vec::new(), panels: None, panels_t: None }).register(theirs, &mut grads, device);
        }
        grads
    }
}

/// A training batch's values, in the layouts of [`Batch`] ([B, frames, D] row-major).
pub struct HostBatch {
    pub rows: usize,
    pub frames: usize,
    pub users: Vec<f32>,
    pub seed: Vec<f32>,
    pub target: Vec<f32>,
    pub future: Vec<f32>,
}

impl HostBatch {
    pub fn of(b: &Batch) -> HostBatch {
        let [rows, frames, _] = b.users.dims();
        HostBatch { rows, frames, users: values(b.users.clone()), seed: values(b.seed.clone()), target: values(b.target.clone()), future: values(b.future.clone()) }
    }
}

/// [B, n, R] (batch-major) → [n, B, R] (step-major).
fn step_major(x: &[f32], rows: usize, steps: usize, width: usize) -> Vec<f32> {
    let mut out = vec![0.0; x.len()];
    for b in 0..rows {
        for s in 0..steps {
            out[(s * rows + b) * width..(s * rows + b + 1) * width].copy_from_slice(&x[(b * steps + s) * width..(b * steps + s + 1) * width]);
        }
    }
    out
}

/// One rollout of G (as [`Generator::rollout`]) with what its backward pass needs.
pub struct HostRollout {
    windows: usize,
    steps: usize,
    rows: usize,
    robot_dim: usize,
    force: Vec<bool>,
    encoder: LstmTape,
    /// z of every window [K·B, Z] (window-major rows w·B + b).
    z: Vec<f32>,
    /// tanh(init(z)) = (h0, c0) of every window [K·B, 2H].
    hc: Vec<f32>,
    /// Per decoder step, rows (w·n + s)·B + b: its input, [pose | h before it] [.., R + H], c
    /// before it, the gates after σ / tanh, tanh c after it, h after it and its output pose.
    ph: Buf,
    c_prev: Buf,
    act: Buf,
    tanh_c: Buf,
    h: Buf,
    y: Buf,
}

impl HostRollout {
    /// The poses generated in window `w`, step-major [n·B, R].
    fn window(&self, w: usize) -> &[f32] {
        let size = self.steps * self.rows * self.robot_dim;
        &self.y[w * size..(w + 1) * size]
    }

    /// R̄_{t+l} as generated (the last window), step-major [n·B, R].
    fn future(&self) -> &[f32] {
        self.window(self.windows - 1)
    }

    /// Whether the input of step s in window w was a generated pose (else the seed R_t or a
    /// teacher-forced target, neither of which carries a gradient).
    fn generated_input(&self, w: usize, s: usize) -> bool {
        if s == 0 { w > 0 } else { !(w == 0 && self.force.get(s - 1).copied().unwrap_or(false)) }
    }
}

/// [`Generator::rollout`] on the host: the current window (teacher forced where `force` says),
/// then the closed-loop windows up to l ahead.
pub fn rollout(g: &HostGeneratorParams, model: &ModelConfig, batch: &HostBatch, force: &[bool]) -> HostRollout {
    let (m, n, k, b) = (model.windows.m, model.windows.n, model.rollout_windows(), batch.rows);
    let (u, r, hd, zd) = (g.encoder.input.d_in, g.out.d_out, g.decoder.size(), g.to_z.d_out);
    assert!(batch.frames >= n * (k - 1) + m, "host rollout: {} user frames, the rollout reads {}", batch.frames, n * (k - 1) + m);
    // Encoder input: step t of sequence w·B + b is user frame n·w + t of window b.
    let kb = k * b;
    let mut x = Buf::stale(m * kb * u);
    for t in 0..m {
        for w in 0..k {
            for row in 0..b {
                let from = (row * batch.frames + n * w + t) * u;
                let to = (t * kb + w * b + row) * u;
                x[to..to + u].copy_from_slice(&batch.users[from..from + u]);
            }
        }
    }
    let encoder = lstm_forward(&g.encoder, x, m, kb);
    let mut z = vec![0.0; kb * zd];
    g.to_z.forward(&encoder.h_last, kb, &mut z, false);
    let mut zx = vec![0.0; kb * 4 * hd];
    g.from_z.forward(&z, kb, &mut zx, false);
    let mut hc = vec![0.0; kb * 2 * hd];
    g.init.forward(&z, kb, &mut hc, false);
    hc.iter_mut().for_each(|v| *v = tanh(*v));

    let total = k * n * b;
    let mut t = HostRollout {
        windows: k,
        steps: n,
        rows: b,
        robot_dim: r,
        force: force.to_vec(),
        encoder,
        z,
        hc,
        ph: Buf::stale(total * (r + hd)),
        c_prev: Buf::stale(total * hd),
        act: Buf::stale(total * 4 * hd),
        tanh_c: Buf::stale(total * hd),
        h: Buf::stale(total * hd),
        y: Buf::stale(total * r),
    };
    let (bh, br) = (b * hd, b * r);
    let stacked = g.stacked.as_ref().expect("generator values carry the stacked decoder map");
    let mut c = vec![0.0; bh];
    let mut prev = batch.seed.clone();
    for w in 0..k {
        let mut h_cur = vec![0.0; bh];
        for row in 0..b {
            let src = &t.hc[(w * b + row) * 2 * hd..(w * b + row + 1) * 2 * hd];
            h_cur[row * hd..(row + 1) * hd].copy_from_slice(&src[..hd]);
            c[row * hd..(row + 1) * hd].copy_from_slice(&src[hd..]);
        }
        if w > 0 {
            prev = t.y[((w - 1) * n + n - 1) * br..((w - 1) * n + n) * br].to_vec();
        }
        for s in 0..n {
            let q = w * n + s;
            let ph = &mut t.ph[q * b * (r + hd)..(q + 1) * b * (r + hd)];
            for ((row, p), h) in ph.chunks_exact_mut(r + hd).zip(prev.chunks_exact(r)).zip(h_cur.chunks_exact(hd)) {
                row[..r].copy_from_slice(p);
                row[r..].copy_from_slice(h);
            }
            t.c_prev[q * bh..(q + 1) * bh].copy_from_slice(&c);
            let gates = &mut t.act[q * b * 4 * hd..(q + 1) * b * 4 * hd];
            gates.copy_from_slice(&zx[w * b * 4 * hd..(w + 1) * b * 4 * hd]);
            // + b (row by row) + [prev, h]·[W_x; W_h].
            for row in gates.chunks_exact_mut(4 * hd) {
                add_into(row, &stacked.b);
            }
            stacked.forward(ph, b, gates, true);
            cell_forward(gates, &t.c_prev[q * bh..(q + 1) * bh], &mut c, &mut t.tanh_c[q * bh..(q + 1) * bh], &mut h_cur, hd);
            t.h[q * bh..(q + 1) * bh].copy_from_slice(&h_cur);
            let y = &mut t.y[q * br..(q + 1) * br];
            g.out.forward(&h_cur, b, y, false);
            prev = if w == 0 && s + 1 < n && force.get(s).copied().unwrap_or(false) {
                (0..b).flat_map(|row| batch.target[(row * n + s) * r..(row * n + s + 1) * r].iter().copied()).collect()
            } else {
                y.to_vec()
            };
        }
    }
    t
}

/// Gradients of the generator from the gradient on every generated pose `dy` [K·n·B, R]
/// (rows as [`HostRollout::y`]).
fn generator_backward(g: &HostGeneratorParams, t: &HostRollout, mut dy: Buf) -> HostGeneratorParams {
    let mut grad = g.zeros_like();
    let (k, n, b, r, hd) = (t.windows, t.steps, t.rows, t.robot_dim, g.decoder.size());
    let (bh, br, g4) = (b * hd, b * r, 4 * hd);
    let mut dgates = Buf::stale(k * n * b * g4);
    let mut dzx = Buf::zeroed(k * b * g4);
    let mut dpre = Buf::stale(k * b * 2 * hd);
    let mut carry: Option<Vec<f32>> = None;
    let stacked = g.stacked.as_ref().expect("generator values carry the stacked decoder map");
    let mut dph = vec![0.0; b * (r + hd)];
    for w in (0..k).rev() {
        let (mut dh, mut dc) = (vec![0.0; bh], vec![0.0; bh]);
        for s in (0..n).rev() {
            let q = w * n + s;
            let dy_q = &mut dy[q * br..(q + 1) * br];
            if let Some(c) = carry.take() {
                add_into(dy_q, &c);
            }
            g.out.backward_input(dy_q, b, &mut dh, true);
            let dg = &mut dgates[q * b * g4..(q + 1) * b * g4];
            cell_backward(&t.act[q * b * g4..(q + 1) * b * g4], &t.c_prev[q * bh..(q + 1) * bh], &t.tanh_c[q * bh..(q + 1) * bh], &dh, &mut dc, dg, hd);
            add_into(&mut dzx[w * b * g4..(w + 1) * b * g4], dg);
            // d[prev, h] in one product, then split.
            stacked.backward_input(dg, b, &mut dph, false);
            let generated = t.generated_input(w, s);
            let mut dprev = if generated { vec![0.0; br] } else { Vec::new() };
            for (row, d) in dph.chunks_exact(r + hd).enumerate() {
                if generated {
                    dprev[row * r..(row + 1) * r].copy_from_slice(&d[..r]);
                }
                dh[row * hd..(row + 1) * hd].copy_from_slice(&d[r..]);
            }
            if generated {
                carry = Some(dprev);
            }
        }
        // (h0, c0) = tanh(init(z)).
        for row in 0..b {
            let at = (w * b + row) * 2 * hd;
            let hc = &t.hc[at..at + 2 * hd];
            let d = &mut dpre[at..at + 2 * hd];
            for j in 0..hd {
                d[j] = dh[row * hd + j] * (1.0 - hc[j] * hc[j]);
                d[hd + j] = dc[row * hd + j] * (1.0 - hc[hd + j] * hc[hd + j]);
            }
        }
    }
    let rows = k * n * b;
    // [W_x; W_h]'s gradient in one product, split into the two maps'.
    let mut stacked_grad = stacked.zeros_like();
    stacked_grad.accumulate_gradient(&t.ph, &dgates, rows);
    let (gx, gh) = stacked_grad.w.split_at(r * g4);
    add_into(&mut grad.decoder.input.w, gx);
    add_into(&mut grad.decoder.hidden.w, gh);
    add_into(&mut grad.decoder.input.b, &stacked_grad.b);
    grad.out.accumulate_gradient(&t.h, &dy, rows);
    let kb = k * b;
    grad.from_z.accumulate_gradient(&t.z, &dzx, kb);
    grad.init.accumulate_gradient(&t.z, &dpre, kb);
    let mut dz = vec![0.0; kb * g.to_z.d_out];
    g.from_z.backward_input(&dzx, kb, &mut dz, false);
    g.init.backward_input(&dpre, kb, &mut dz, true);
    grad.to_z.accumulate_gradient(&t.encoder.h_last, &dz, kb);
    let mut dh_enc = vec![0.0; kb * g.encoder.size()];
    g.to_z.backward_input(&dz, kb, &mut dh_enc, false);
    lstm_backward(&g.encoder, &t.encoder, dh_enc, Some(&mut grad.encoder), false);
    grad
}

/// D over `rows` windows of `steps` poses (step-major [steps·rows, R]): the tape and the logits.
fn discriminator_forward(d: &HostDiscriminatorParams, x: Buf, steps: usize, rows: usize) -> (LstmTape, Vec<f32>) {
    let tape = lstm_forward(&d.lstm, x, steps, rows);
    let mut logits = vec![0.0; rows];
    d.fc.forward(&tape.h_last, rows, &mut logits, false);
    (tape, logits)
}

/// Backpropagation through [`discriminator_forward`] from the logits' gradient.
fn discriminator_backward(d: &HostDiscriminatorParams, tape: &LstmTape, dlogits: &[f32], grad: Option<&mut HostDiscriminatorParams>, want_dx: bool) -> Option<Vec<f32>> {
    let rows = tape.rows;
    let mut dh = vec![0.0; rows * d.lstm.size()];
    d.fc.backward_input(dlogits, rows, &mut dh, false);
    match grad {
        Some(grad) => {
            grad.fc.accumulate_gradient(&tape.h_last, dlogits, rows);
            lstm_backward(&d.lstm, tape, dh, Some(&mut grad.lstm), want_dx)
        }
        None => lstm_backward(&d.lstm, tape, dh, None, want_dx),
    }
}

/// softplus(x) = ln(1 + eˣ), stable for any x.
fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

fn sigmoid64(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// D's gradient and L_D = w·(BCE(D(ground-truth future), 1) + BCE(D(generated future), 0)),
/// the generated future detached (as in the burn engine).
pub fn discriminator_gradient(d: &HostDiscriminatorParams, batch: &HostBatch, t: &HostRollout, weight: f64) -> (HostDiscriminatorParams, f64) {
    let (b, n, r) = (t.rows, t.steps, t.robot_dim);
    let real = step_major(&batch.future, b, n, r);
    let fake = t.future();
    // One pass over 2B windows: rows 0..B of every step are real, B..2B generated.
    let mut x = Buf::stale(n * 2 * b * r);
    for s in 0..n {
        x[(s * 2 * b) * r..(s * 2 * b + b) * r].copy_from_slice(&real[s * b * r..(s + 1) * b * r]);
        x[(s * 2 * b + b) * r..(s + 1) * 2 * b * r].copy_from_slice(&fake[s * b * r..(s + 1) * b * r]);
    }
    let (tape, logits) = discriminator_forward(d, x, n, 2 * b);
    let (mut loss, mut dlogits) = (0.0, vec![0.0; 2 * b]);
    for (i, &l) in logits.iter().enumerate() {
        let l = l as f64;
        let real = i < b;
        loss += if real { softplus(-l) } else { softplus(l) } / b as f64;
        dlogits[i] = (weight * (sigmoid64(l) - if real { 1.0 } else { 0.0 }) / b as f64) as f32;
    }
    let mut grad = d.zeros_like();
    discriminator_backward(d, &tape, &dlogits, Some(&mut grad), false);
    (grad, weight * loss)
}

/// The generator's gradient of L_G = α1·MSE(R̄_t gen, R̄_t gt) + α2·BCE(D(R̄_{t+l} gen), 1)
/// (the second term only with a D), and [MSE, BCE, L_G].
pub fn generator_gradient(g: &HostGeneratorParams, d: Option<&HostDiscriminatorParams>, batch: &HostBatch, t: &HostRollout, mse_weight: f64, adversarial_weight: f64) -> (HostGeneratorParams, [f64; 3]) {
    let (k, n, b, r) = (t.windows, t.steps, t.rows, t.robot_dim);
    let mut dy = Buf::zeroed(k * n * b * r);
    let first = t.window(0);
    let count = (b * n * r) as f64;
    let mut mse = 0.0;
    for row in 0..b {
        for s in 0..n {
            for j in 0..r {
                let at = (s * b + row) * r + j;
                let diff = first[at] as f64 - batch.target[(row * n + s) * r + j] as f64;
                mse += diff * diff / count;
                dy[at] = (mse_weight * 2.0 * diff / count) as f32;
            }
        }
    }
    let mut values = [mse, 0.0, mse_weight * mse];
    if let Some(d) = d {
        let mut x = Buf::stale(n * b * r);
        x.copy_from_slice(t.future());
        let (tape, logits) = discriminator_forward(d, x, n, b);
        let mut bce = 0.0;
        let dlogits: Vec<f32> = logits
            .iter()
            .map(|&l| {
                bce += softplus(-(l as f64)) / b as f64;
                (adversarial_weight * (sigmoid64(l as f64) - 1.0) / b as f64) as f32
            })
            .collect();
        let dx = discriminator_backward(d, &tape, &dlogits, None, true).expect("asked for the input's gradient");
        add_into(&mut dy[(k - 1) * n * b * r..], &dx);
        values[1] = bce;
        values[2] += adversarial_weight * bce;
    }
    (generator_backward(g, t, dy), values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Variant;
    use burn::tensor::Distribution;

    fn naive(a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize), ta: bool, tb: bool) -> Vec<f32> {
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                for p in 0..k {
                    let av = if ta { a[p * m + i] } else { a[i * k + p] };
                    let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                    out[i * n + j] += av * bv;
                }
            }
        }
        out
    }

    #[test]
    fn matmul_equals_the_plain_product_for_every_transpose() {
        for (m, k, n) in [(1, 1, 1), (3, 5, 7), (17, 1, 9), (70, 40, 130), (0, 3, 2), (4, 0, 3)] {
            let a: Vec<f32> = (0..m * k).map(|v| ((v * 29 % 97) as f32 - 48.0) / 48.0).collect();
            let b: Vec<f32> = (0..k * n).map(|v| ((v * 53 % 89) as f32 - 44.0) / 44.0).collect();
            for (ta, tb, acc) in [(false, false, false), (true, false, true), (false, true, false), (true, true, true)] {
                let start: Vec<f32> = (0..m * n).map(|v| v as f32 * 0.5).collect();
                let mut out = start.clone();
                matmul(&mut out, &a, &b, (m, k, n), ta, tb, acc);
                let want = naive(&a, &b, (m, k, n), ta, tb);
                for ((o, w), s) in out.iter().zip(&want).zip(&start) {
                    let w = if acc { w + s } else { *w };
                    assert!((o - w).abs() < 1e-4, "{m}x{k}x{n} ta {ta} tb {tb} acc {acc}: {o} vs {w}");
                }
            }
        }
    }

    fn flat<const D: usize>(grads: &GradientsParams, p: &burn::module::Param<Tensor<D>>) -> Vec<f32> {
        grads.get::<D>(p.id).map(values).unwrap_or_default()
    }

    /// The host gradient of each linear map agrees with burn's to float rounding.
    fn assert_close(what: &str, host: &[&HostLinear], linears: &[&Linear], burn: &GradientsParams) {
        for (k, (h, l)) in host.iter().zip(linears).enumerate() {
            let mut pairs = vec![(h.w.as_slice(), flat(burn, &l.weight))];
            if let Some(b) = &l.bias {
                pairs.push((h.b.as_slice(), flat(burn, b)));
            }
            for (mine, theirs) in pairs {
                assert_eq!(mine.len(), theirs.len(), "{what} map {k}: sizes");
                let scale = theirs.iter().fold(0f32, |a, v| a.max(v.abs()));
                assert!(scale > 0.0, "{what} map {k}: burn's gradient is zero (nothing to compare)");
                let diff = mine.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
                assert!(diff <= 1e-7 + 2e-4 * scale, "{what} map {k}: host and burn gradients differ by {diff} (scale {scale})");
            }
        }
    }

    /// Against burn's autodiff, on every variant: L_D's gradient on D and L_G's on G, with
    /// teacher forcing on some steps, on a small batch at the paper's sizes.
    #[test]
    fn gradients_equal_burns_autodiff_for_every_variant() {
        let plain = Device::flex();
        let ad = plain.clone().autodiff();
        let u = Distribution::Uniform(-1.0, 1.0);
        for v in Variant::ALL {
            let model = ModelConfig::paper(v);
            let (b, n) = (3, model.windows.n);
            let batch = Batch {
                users: Tensor::random([b, model.rollout_user_frames(), model.user_dim], u, &ad),
                seed: Tensor::random([b, model.robot_dim], u, &ad),
                target: Tensor::random([b, n, model.robot_dim], u, &ad),
                future: Tensor::random([b, n, model.robot_dim], u, &ad),
            };
            let force = [true, false, true, false];
            let g = Generator::new(&model, &ad);
            let d = model.variant.has_discriminator().then(|| Discriminator::new(&model, &ad));
            let (first, last) = g.rollout(&model, batch.users.clone(), batch.seed.clone(), &batch.target, &force);

            let host_batch = HostBatch::of(&batch);
            let gp = HostGeneratorParams::of(&g);
            let t = rollout(&gp, &model, &host_batch, &force);
            // Forward: the host rollout's windows are burn's.
            let burn_last = values(step_major_tensor(last.clone()));
            let scale = burn_last.iter().fold(0f32, |a, v| a.max(v.abs()));
            assert!(t.future().iter().zip(&burn_last).all(|(a, b)| (a - b).abs() <= 1e-5 + 1e-4 * scale), "{v}: rollouts differ");

            let mut adv_values = None;
            if let Some(d) = &d {
                let dp = HostDiscriminatorParams::of(d);
                let real = bce(d.forward(batch.future.clone()), true);
                let fake = bce(d.forward(last.clone().detach()), false);
                let loss = (real + fake).mul_scalar(0.5);
                let want = values(loss.clone())[0] as f64;
                let burn_grads = GradientsParams::from_grads(loss.backward(), d);
                let (mine, value) = discriminator_gradient(&dp, &host_batch, &t, 0.5);
                assert!((value - want).abs() < 1e-5, "{v}: L_D {value} vs {want}");
                assert_close(&format!("{v} D"), &[&mine.lstm.input, &mine.lstm.hidden, &mine.fc], &discriminator_linears(d), &burn_grads);
                adv_values = Some(dp);
            }
            let mse = (first.clone() - batch.target.clone()).square().mean();
            let mut loss = mse.clone().mul_scalar(100.0);
            if let Some(d) = &d {
                loss = loss + bce(d.forward(last.clone()), true).mul_scalar(10.0);
            }
            let want = values(loss.clone())[0] as f64;
            let burn_grads = GradientsParams::from_grads(loss.backward(), &g);
            let (mine, vals) = generator_gradient(&gp, adv_values.as_ref(), &host_batch, &t, 100.0, 10.0);
            assert!((vals[2] - want).abs() < 1e-4 * want.max(1.0), "{v}: L_G {} vs {want}", vals[2]);
            assert!((vals[0] - values(mse)[0] as f64).abs() < 1e-6, "{v}: MSE");
            let m_ = &mine;
            let host = [&m_.encoder.input, &m_.encoder.hidden, &m_.to_z, &m_.init, &m_.decoder.input, &m_.decoder.hidden, &m_.from_z, &m_.out];
            assert_close(&format!("{v} G"), &host, &generator_linears(&g), &burn_grads);
        }
    }

    fn bce(logits: Tensor<2>, real: bool) -> Tensor<1> {
        let x = if real { logits.neg() } else { logits };
        (x.clone().clamp_min(0.0) + x.abs().neg().exp().log1p()).mean()
    }

    fn step_major_tensor(x: Tensor<3>) -> Tensor<3> {
        x.swap_dims(0, 1)
    }

    #[test]
    fn transpose_moves_every_value() {
        for (rows, cols) in [(1, 1), (3, 70), (65, 33), (0, 4)] {
            let w: Vec<f32> = (0..rows * cols).map(|v| v as f32).collect();
            let t = transpose(&w, rows, cols);
            for i in 0..rows {
                for j in 0..cols {
                    assert_eq!(t[j * rows + i], w[i * cols + j]);
                }
            }
            assert_eq!(transpose(&t, cols, rows), w, "twice is the identity");
        }
    }

    #[test]
    fn clipping_scales_to_the_limit_and_leaves_small_gradients_alone() {
        let lin = |v: f32| HostLinear { w: vec![v; 4], b: vec![v], d_in: 2, d_out: 2, wt: Vec::new(), panels: None, panels_t: None };
        let mut d = HostDiscriminatorParams { lstm: HostLstm { input: lin(1.0), hidden: lin(2.0) }, fc: lin(0.0) };
        let before = d.clip_global_norm(1.0);
        assert!((before - (5.0f64 + 20.0).sqrt()).abs() < 1e-9);
        let after = d.clip_global_norm(10.0);
        assert!((after - 1.0).abs() < 1e-5, "clipped to the limit: {after}");
        let again = d.clip_global_norm(10.0);
        assert!((again - after).abs() < 1e-12, "under the limit nothing changes");
    }
}
