//! The LSTM recurrence as one burn operation (a backend extension) with its own backward.
//!
//! `lstm_recurrence(gx, hc0, w)` runs T steps of the cell from the state hc0 = [h0, c0]
//! ([B, 2H]) given each step's input part of the gates, gx [T, B, 4H] (step-major: the input
//! map of a whole sequence is one product before the recurrence), and the hidden map
//! w [H, 4H]; it returns the last state [h_T, c_T] ([B, 2H]). Gates in PyTorch's order
//! (input, forget, cell, output). The encoder and the discriminator call it once per sequence,
//! the decoder once per closed-loop step (T = 1).
//!
//! Under autodiff the whole recurrence is one graph node: its forward keeps the gate
//! activations and the states as the backward's state, and the backward is backpropagation
//! through time by hand (one product for the hidden map's gradient over all steps). Without
//! it, every step was a dozen nodes (products, slices, σ, tanh, their gradients), and burn's
//! slice gradients each allocated a zero tensor of the whole input.
//!
//! Implementations: on Flex (the CPU) our own loops on the raw values: the products through
//! the `gemm` crate burn's CPU backend uses, the gates vectorised (branch-free exp compiled for
//! AVX-512 / AVX2 + FMA, picked at run time). On Cube (wgpu, and the other cubecl runtimes,
//! through burn's fusion) the trait's default bodies: burn's matmul for the products and its
//! elementwise ops for the gates, written so that burn's fusion compiles all four gates of a
//! step into one kernel (one activation pass over [B, 4H]; docs/model.md).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension};
use burn::tensor::{Tensor, TensorData};

use super::kernels;

/// What [`LstmOps::lstm_recurrence_taped`] returns: the last state and what the backward needs.
pub type Taped<B> = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);
/// What [`LstmOps::lstm_recurrence_backward`] returns: the gradients on gx, hc0 and w.
pub type RecurrenceGrads<B> = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);

#[backend_extension(Flex, Cube, Autodiff)]
pub trait LstmOps: Backend {
    /// The last state [h_T, c_T] ([B, 2H]) of T steps from hc0 [B, 2H], given gx [T, B, 4H]
    /// and w [H, 4H].
    fn lstm_recurrence(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        composed::last_state::<Self>(gx, hc0, w)
    }

    /// [`LstmOps::lstm_recurrence`] with what its backward needs: (hc_T [B, 2H], the gates
    /// after σ / tanh [T, B, 4H], h_{t−1} [T, B, H], c_t for t = 0..T [T + 1, B, H]).
    fn lstm_recurrence_taped(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::forward::<Self>(gx, hc0, w)
    }

    /// The gradients (on gx, hc0, w) of a loss whose gradient on hc_T is `dhc` [B, 2H].
    fn lstm_recurrence_backward(
        w: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h_prev: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dhc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::backward::<Self>(w, act, h_prev, c, dhc)
    }
}

/// The recurrence from `Tensor` code: see the module.
pub fn recurrence(gx: Tensor<3>, hc0: Tensor<2>, w: Tensor<2>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_recurrence(gx.into_dispatch(), hc0.into_dispatch(), w.into_dispatch()))
}

/// Cube's implementation is the trait's default (burn's ops, fused by burn).
impl LstmOps for burn::backend::Cube {}

impl<B: LstmOps, C: CheckpointStrategy> LstmOps for Autodiff<B, C> {
    fn lstm_recurrence(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct RecurrenceBackward;

        impl<B: LstmOps> Backward<B, 3> for RecurrenceBackward {
            /// w, gate activations, h_{t−1}, c_t: what the forward computed.
            type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);

            fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let [node_gx, node_hc0, node_w] = ops.parents;
                let dhc = grads.consume::<B>(&ops.node);
                let (w, act, h_prev, c) = ops.state;
                let (dgx, dhc0, dw) = B::lstm_recurrence_backward(w, act, h_prev, c, dhc);
                for (node, grad) in [(node_gx, dgx), (node_hc0, dhc0), (node_w, dw)] {
                    if let Some(node) = node {
                        grads.register::<B>(node.id, grad);
                    }
                }
            }
        }

        let (gx, gx_node) = gx.into_parts();
        let (hc0, hc0_node) = hc0.into_parts();
        let (w, w_node) = w.into_parts();
        match RecurrenceBackward.prepare::<C>([gx_node, hc0_node, w_node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (hc, act, h_prev, c) = B::lstm_recurrence_taped(gx, hc0, w.clone());
                prep.finish((w, act, h_prev, c), hc)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::lstm_recurrence(gx, hc0, w)),
        }
    }

    // The tape and the backward are the inner backend's business: as constants here.
    fn lstm_recurrence_taped(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (hc, act, h_prev, c) = B::lstm_recurrence_taped(Self::inner(gx), Self::inner(hc0), Self::inner(w));
        (Self::from_inner(hc), Self::from_inner(act), Self::from_inner(h_prev), Self::from_inner(c))
    }

    fn lstm_recurrence_backward(
        w: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h_prev: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dhc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (dgx, dhc0, dw) = B::lstm_recurrence_backward(Self::inner(w), Self::inner(act), Self::inner(h_prev), Self::inner(c), Self::inner(dhc));
        (Self::from_inner(dgx), Self::from_inner(dhc0), Self::from_inner(dw))
    }
}

/// The values of a Flex tensor, row-major.
fn flex_values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(v) => std::borrow::Cow::Borrowed(v),
        None => std::borrow::Cow::Owned(t.to_contiguous().as_slice::<f32>().expect("a contiguous f32 tensor").to_vec()),
    }
}

fn flex_tensor(values: Vec<f32>, shape: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape.to_vec()))
}

fn dims<const D: usize>(t: &impl TensorMetadata) -> [usize; D] {
    t.shape().dims::<D>()
}

/// The packed forms of the hidden maps in use, newest first, each with the storage it was
/// packed from. A decoder runs the op once a step with the same weight: packing it once per
/// weight, not per step, is what made the products fast (see [`super::panels`]). Holding the
/// storage keeps its address from being reused for other values while cached, and Flex
/// never writes into shared storage (copy on write), so a hit is always the same values.
/// Four: an iteration uses the encoder's, the decoder's and the discriminator's map before
/// and after its update.
fn step_weight(w: &FlexTensor, hidden: usize) -> std::sync::Arc<kernels::StepWeight> {
    use std::sync::{Arc, Mutex};
    type Entry = (Arc<burn::tensor::Bytes>, usize, Arc<kernels::StepWeight>);
    static CACHE: Mutex<Vec<Entry>> = Mutex::new(Vec::new());
    const KEEP: usize = 4;
    let (data, start) = (w.data_arc(), w.layout().start_offset());
    let contiguous = w.is_contiguous();
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if contiguous && let Some(i) = cache.iter().position(|(d, s, p)| Arc::ptr_eq(d, &data) && *s == start && p.hidden == hidden) {
        let entry = cache.remove(i);
        let packed = entry.2.clone();
        cache.insert(0, entry);
        return packed;
    }
    let packed = Arc::new(kernels::StepWeight::new(&flex_values(w), hidden));
    if contiguous {
        cache.insert(0, (data, start, packed.clone()));
        cache.truncate(KEEP);
    }
    packed
}

impl LstmOps for Flex {
    fn lstm_recurrence(gx: FlexTensor, hc0: FlexTensor, w: FlexTensor) -> FlexTensor {
        let [t, b, g4] = dims::<3>(&gx);
        let hc = kernels::recurrence_forward(&flex_values(&gx), &flex_values(&hc0), &step_weight(&w, g4 / 4), (t, b, g4 / 4), None);
        flex_tensor(hc, &[b, g4 / 2])
    }

    fn lstm_recurrence_taped(gx: FlexTensor, hc0: FlexTensor, w: FlexTensor) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let [t, b, g4] = dims::<3>(&gx);
        let h = g4 / 4;
        let mut tape = kernels::Tape::new(t, b, h);
        let hc = kernels::recurrence_forward(&flex_values(&gx), &flex_values(&hc0), &step_weight(&w, h), (t, b, h), Some(&mut tape));
        (flex_tensor(hc, &[b, 2 * h]), flex_tensor(tape.act, &[t, b, g4]), flex_tensor(tape.h_prev, &[t, b, h]), flex_tensor(tape.c, &[t + 1, b, h]))
    }

    fn lstm_recurrence_backward(w: FlexTensor, act: FlexTensor, h_prev: FlexTensor, c: FlexTensor, dhc: FlexTensor) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let [t, b, g4] = dims::<3>(&act);
        let h = g4 / 4;
        let (dgx, dhc0, dw) =
            kernels::recurrence_backward(&step_weight(&w, h), &flex_values(&act), &flex_values(&h_prev), &flex_values(&c), &flex_values(&dhc), (t, b, h));
        (flex_tensor(dgx, &[t, b, g4]), flex_tensor(dhc0, &[b, 2 * h]), flex_tensor(dw, &[h, g4]))
    }
}

/// The recurrence in burn's own ops, for any backend (Cube's implementation, and the
/// reference the tests hold the others to).
mod composed {
    use burn::backend::tensor::FloatTensor;
    use burn::backend::{Backend, Slice, TensorMetadata};

    fn cols<B: Backend>(t: FloatTensor<B>, from: usize, to: usize) -> FloatTensor<B> {
        let [rows, _] = t.shape().dims::<2>();
        B::float_slice(t, &[Slice::from(0..rows), Slice::from(from..to)])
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

    /// The four gates' activations of one step in one elementwise pass over [B, 4H]: σ on the
    /// input, forget and output gates, tanh on the cell gate as 2σ(2x) − 1, by a per-column
    /// scale (1, 1, 2, 1 per block) before σ and a scale and shift (2 and −1 on the cell block)
    /// after it. Slicing the gates into blocks first would cut burn's fusion into one kernel
    /// per block and one more to put them back together.
    struct Activation<B: Backend> {
        pre: FloatTensor<B>,
        post: FloatTensor<B>,
        shift: FloatTensor<B>,
    }

    impl<B: Backend> Activation<B> {
        fn new(h: usize, device: &B::Device) -> Self {
            let block = |i: f32, f: f32, g: f32, o: f32| {
                let v: Vec<f32> = [i, f, g, o].iter().flat_map(|&x| std::iter::repeat_n(x, h)).collect();
                B::float_from_data(burn::tensor::TensorData::new(v, [1, 4 * h]), device)
            };
            Activation { pre: block(1.0, 1.0, 2.0, 1.0), post: block(1.0, 1.0, 2.0, 1.0), shift: block(0.0, 0.0, -1.0, 0.0) }
        }

        fn apply(&self, gates: FloatTensor<B>) -> FloatTensor<B> {
            let s = B::sigmoid(B::float_mul(gates, self.pre.clone()));
            B::float_add(B::float_mul(s, self.post.clone()), self.shift.clone())
        }
    }

    /// One step: (activations [B, 4H], h, c).
    fn cell<B: Backend>(act: &Activation<B>, gx: FloatTensor<B>, hs: FloatTensor<B>, c: FloatTensor<B>, w: FloatTensor<B>, h: usize) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
        let a = act.apply(B::float_add(gx, B::float_matmul(hs, w)));
        let (i, f, g, o) = (cols::<B>(a.clone(), 0, h), cols::<B>(a.clone(), h, 2 * h), cols::<B>(a.clone(), 2 * h, 3 * h), cols::<B>(a.clone(), 3 * h, 4 * h));
        let c = B::float_add(B::float_mul(f, c), B::float_mul(i, g));
        let hs = B::float_mul(o, B::float_tanh(c.clone()));
        (a, hs, c)
    }

    pub fn forward<B: Backend>(gx: FloatTensor<B>, hc0: FloatTensor<B>, w: FloatTensor<B>) -> super::Taped<B> {
        let [t, _, g4] = gx.shape().dims::<3>();
        let h = g4 / 4;
        let act = Activation::<B>::new(h, &gx.device());
        let mut hs = cols::<B>(hc0.clone(), 0, h);
        let mut c = cols::<B>(hc0, h, 2 * h);
        let (mut acts, mut h_prev, mut cs) = (Vec::with_capacity(t), Vec::with_capacity(t), vec![c.clone()]);
        for s in 0..t {
            let (a, next_h, next_c) = cell::<B>(&act, step::<B>(gx.clone(), s), hs.clone(), c, w.clone(), h);
            h_prev.push(hs);
            acts.push(a);
            (hs, c) = (next_h, next_c);
            cs.push(c.clone());
        }
        (B::float_cat(vec![hs, c], 1), stack::<B>(acts), stack::<B>(h_prev), stack::<B>(cs))
    }

    /// The last state alone (inference: nothing kept for a backward).
    pub fn last_state<B: Backend>(gx: FloatTensor<B>, hc0: FloatTensor<B>, w: FloatTensor<B>) -> FloatTensor<B> {
        let [t, _, g4] = gx.shape().dims::<3>();
        let h = g4 / 4;
        let act = Activation::<B>::new(h, &gx.device());
        let mut hs = cols::<B>(hc0.clone(), 0, h);
        let mut c = cols::<B>(hc0, h, 2 * h);
        for s in 0..t {
            (_, hs, c) = cell::<B>(&act, step::<B>(gx.clone(), s), hs, c, w.clone(), h);
        }
        B::float_cat(vec![hs, c], 1)
    }

    pub fn backward<B: Backend>(
        w: FloatTensor<B>,
        act: FloatTensor<B>,
        h_prev: FloatTensor<B>,
        c: FloatTensor<B>,
        dhc: FloatTensor<B>,
    ) -> super::RecurrenceGrads<B> {
        let [t, b, g4] = act.shape().dims::<3>();
        let h = g4 / 4;
        let mut dh = cols::<B>(dhc.clone(), 0, h);
        let mut dc = cols::<B>(dhc, h, 2 * h);
        let w_t = B::float_transpose(w);
        let mut dgates = vec![None; t];
        for s in (0..t).rev() {
            let a = step::<B>(act.clone(), s);
            let (i, f, g, o) = (cols::<B>(a.clone(), 0, h), cols::<B>(a.clone(), h, 2 * h), cols::<B>(a.clone(), 2 * h, 3 * h), cols::<B>(a, 3 * h, g4));
            let tanh_c = B::float_tanh(step::<B>(c.clone(), s + 1));
            let c_prev = step::<B>(c.clone(), s);
            // dc_t = dc + dh · o · (1 − tanh² c_t)
            let dct = B::float_add(dc, B::float_mul(B::float_mul(dh.clone(), o.clone()), one_minus::<B>(B::float_mul(tanh_c.clone(), tanh_c.clone()))));
            let d_o = B::float_mul(B::float_mul(dh, tanh_c), B::float_mul(o.clone(), one_minus::<B>(o)));
            let di = B::float_mul(B::float_mul(dct.clone(), g.clone()), B::float_mul(i.clone(), one_minus::<B>(i.clone())));
            let dg = B::float_mul(B::float_mul(dct.clone(), i), one_minus::<B>(B::float_mul(g.clone(), g)));
            let df = B::float_mul(B::float_mul(dct.clone(), c_prev), B::float_mul(f.clone(), one_minus::<B>(f.clone())));
            dc = B::float_mul(dct, f);
            let d = B::float_cat(vec![di, df, dg, d_o], 1);
            dh = B::float_matmul(d.clone(), w_t.clone());
            dgates[s] = Some(d);
        }
        let dgx = stack::<B>(dgates.into_iter().map(|d| d.expect("every step's gradient")).collect());
        // dW = Σ_t h_{t−1}ᵀ · dgates_t: one product over all steps.
        let hp = B::float_reshape(h_prev, [t * b, h].into());
        let dw = B::float_matmul(B::float_transpose(hp), B::float_reshape(dgx.clone(), [t * b, g4].into()));
        (dgx, B::float_cat(vec![dh, dc], 1), dw)
    }
}

/// The recurrence in plain burn `Tensor` ops (slices, matmul, σ, tanh) under burn's own
/// autodiff: what [`recurrence`] must equal.
pub fn plain_recurrence(gx: Tensor<3>, hc0: Tensor<2>, w: Tensor<2>) -> Tensor<2> {
    use burn::tensor::activation::{sigmoid, tanh};
    let [t, b, g4] = gx.dims();
    let h = g4 / 4;
    let mut hs = hc0.clone().slice([0..b, 0..h]);
    let mut c = hc0.slice([0..b, h..2 * h]);
    for s in 0..t {
        let gates = gx.clone().slice([s..s + 1, 0..b, 0..g4]).reshape([b, g4]) + hs.matmul(w.clone());
        let i = sigmoid(gates.clone().slice([0..b, 0..h]));
        let f = sigmoid(gates.clone().slice([0..b, h..2 * h]));
        let g = tanh(gates.clone().slice([0..b, 2 * h..3 * h]));
        let o = sigmoid(gates.slice([0..b, 3 * h..4 * h]));
        c = f * c + i * g;
        hs = o * tanh(c.clone());
    }
    Tensor::cat(vec![hs, c], 1)
}

/// How far [`recurrence`] is from [`plain_recurrence`] on random inputs of one size, as the
/// largest error relative to the largest magnitude of each compared quantity.
#[derive(Clone, Copy, Debug)]
pub struct Agreement {
    pub value: f64,
    pub grad_gx: f64,
    pub grad_hc0: f64,
    pub grad_w: f64,
}

impl Agreement {
    pub fn worst(&self) -> f64 {
        self.value.max(self.grad_gx).max(self.grad_hc0).max(self.grad_w)
    }
}

fn relative_error<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f64 {
    let scale = b.clone().abs().max().into_scalar::<f32>() as f64;
    let diff = (a - b).abs().max().into_scalar::<f32>() as f64;
    diff / scale.max(1e-12)
}

/// Runs both on `device` (the plain one under autodiff) for T steps of B rows, H hidden units,
/// and compares the last state and the gradients of Σ r ⊙ hc_T on gx, hc0 and w.
pub fn agreement(device: &burn::tensor::Device, (t, b, h): (usize, usize, usize), seed: u64) -> Agreement {
    use burn::tensor::Distribution;
    let ad = device.clone().autodiff();
    ad.seed(seed);
    let k = 1.0 / (h as f64).sqrt();
    let gx = Tensor::<3>::random([t, b, 4 * h], Distribution::Uniform(-1.5, 1.5), &ad);
    let hc0 = Tensor::<2>::random([b, 2 * h], Distribution::Uniform(-1.0, 1.0), &ad);
    let w = Tensor::<2>::random([h, 4 * h], Distribution::Uniform(-k, k), &ad);
    let r = Tensor::<2>::random([b, 2 * h], Distribution::Uniform(-1.0, 1.0), &ad);
    let run = |f: fn(Tensor<3>, Tensor<2>, Tensor<2>) -> Tensor<2>| {
        let (gx, hc0, w) = (gx.clone().detach().require_grad(), hc0.clone().detach().require_grad(), w.clone().detach().require_grad());
        let hc = f(gx.clone(), hc0.clone(), w.clone());
        let grads = (hc.clone() * r.clone()).sum().backward();
        let grad = |t: &Tensor<2>| t.grad(&grads).expect("a gradient");
        (hc.inner(), gx.grad(&grads).expect("a gradient on gx"), grad(&hc0), grad(&w))
    };
    let (hc, dgx, dhc0, dw) = run(recurrence);
    let (hc_ref, dgx_ref, dhc0_ref, dw_ref) = run(plain_recurrence);
    Agreement {
        value: relative_error(hc, hc_ref),
        grad_gx: relative_error(dgx, dgx_ref),
        grad_hc0: relative_error(dhc0, dhc0_ref),
        grad_w: relative_error(dw, dw_ref),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

    /// Sizes: a single unit and step, odd ones, and the paper's encoder (15 steps of 100
    /// windows, 256 units), decoder step (1 step, 512) and discriminator (5 steps, 512).
    const SIZES: [(usize, usize, usize); 6] = [(1, 1, 1), (3, 5, 7), (4, 3, 33), (15, 100, 256), (1, 100, 512), (5, 100, 512)];

    #[test]
    fn the_flex_recurrence_equals_plain_burn_ops_in_values_and_gradients() {
        for (i, size) in SIZES.into_iter().enumerate() {
            let a = agreement(&Device::flex(), size, 11 + i as u64);
            assert!(a.worst() < 1e-4, "{size:?}: {a:?}");
        }
    }

    /// The CPU kernels run the vector code this CPU has (AVX-512 or AVX2 where present): the
    /// comparison above then tested that code, not a scalar fallback.
    #[test]
    fn the_kernels_say_which_vector_code_they_run() {
        let isa = kernels::vector_isa();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                assert_eq!(isa, "avx512");
            } else if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                assert_eq!(isa, "avx2");
            }
        }
        assert!(!isa.is_empty());
    }

    /// Cube's implementation (the trait's default bodies) checked on Flex: the same code the
    /// wgpu device runs, against the CPU kernels.
    #[test]
    fn the_composed_implementation_equals_the_cpu_kernels() {
        use burn::tensor::Distribution;
        let dev = Device::flex();
        for (t, b, h) in [(1, 2, 3), (4, 5, 9), (15, 20, 64)] {
            let prim = |t: Tensor<3>| -> FlexTensor { flex_of(t.into_dispatch()) };
            let prim2 = |t: Tensor<2>| -> FlexTensor { flex_of(t.into_dispatch()) };
            let gx = prim(Tensor::random([t, b, 4 * h], Distribution::Uniform(-1.0, 1.0), &dev));
            let hc0 = prim2(Tensor::random([b, 2 * h], Distribution::Uniform(-1.0, 1.0), &dev));
            let w = prim2(Tensor::random([h, 4 * h], Distribution::Uniform(-0.3, 0.3), &dev));
            let dhc = prim2(Tensor::random([b, 2 * h], Distribution::Uniform(-1.0, 1.0), &dev));
            let fast = <Flex as LstmOps>::lstm_recurrence_taped(gx.clone(), hc0.clone(), w.clone());
            let slow = composed::forward::<Flex>(gx, hc0, w.clone());
            let close = |a: &FlexTensor, b: &FlexTensor, what: &str| {
                let (a, b) = (flex_values(a), flex_values(b));
                assert_eq!(a.len(), b.len(), "{what}");
                let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
                let diff = a.iter().zip(b.iter()).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
                assert!(diff / scale < 1e-5, "{what} ({t}, {b:?}, {h}): {}", diff / scale);
            };
            close(&fast.0, &slow.0, "hc");
            close(&fast.1, &slow.1, "act");
            close(&fast.2, &slow.2, "h_prev");
            close(&fast.3, &slow.3, "c");
            let fast = <Flex as LstmOps>::lstm_recurrence_backward(w.clone(), fast.1, fast.2, fast.3, dhc.clone());
            let slow = composed::backward::<Flex>(w, slow.1, slow.2, slow.3, dhc);
            close(&fast.0, &slow.0, "dgx");
            close(&fast.1, &slow.1, "dhc0");
            close(&fast.2, &slow.2, "dw");
        }
    }

    fn flex_of(t: burn::backend::DispatchTensor) -> FlexTensor {
        match t.kind {
            burn::backend::DispatchTensorKind::Flex(t) => t.float(),
            _ => panic!("not a Flex tensor"),
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    use burn::tensor::{Device, Distribution};
    use std::time::Instant;

    fn time(label: &str, f: impl Fn()) {
        f();
        let t = Instant::now();
        for _ in 0..3 {
            f();
        }
        eprintln!("{label}: {:.1} ms", t.elapsed().as_secs_f64() * 1000.0 / 3.0);
    }

    #[test]
    #[ignore = "timing, not a check"]
    fn pieces_of_a_training_step() {
        let ad = Device::flex().autodiff();
        for (t, b, h, reps) in [(15, 700, 256, 1), (1, 100, 512, 35), (5, 200, 512, 1)] {
            let gx = Tensor::<3>::random([t, b, 4 * h], Distribution::Uniform(-1.0, 1.0), &ad);
            let hc0 = Tensor::<2>::random([b, 2 * h], Distribution::Uniform(-1.0, 1.0), &ad);
            let w = Tensor::<2>::random([h, 4 * h], Distribution::Uniform(-0.05, 0.05), &ad).require_grad();
            time(&format!("op fwd {t}x{b}x{h} x{reps}"), || {
                for _ in 0..reps {
                    let _ = recurrence(gx.clone().detach(), hc0.clone().detach(), w.clone().detach()).into_data();
                }
            });
            time(&format!("op fwd+bwd {t}x{b}x{h} x{reps}"), || {
                for _ in 0..reps {
                    let gx = gx.clone().detach().require_grad();
                    let hc = recurrence(gx.clone(), hc0.clone().detach().require_grad(), w.clone());
                    let g = hc.sum().backward();
                    let _ = w.grad(&g).unwrap().into_data();
                }
            });
        }
        let c = crate::model::ModelConfig::paper(crate::model::Variant::Full);
        let g = crate::model::network::Generator::new(&c, &ad);
        let users = Tensor::<3>::random([100, c.rollout_user_frames(), c.user_dim], Distribution::Uniform(0.0, 1.0), &ad);
        let seed = Tensor::<3>::random([100, 1, c.robot_dim], Distribution::Uniform(0.0, 1.0), &ad);
        let target = Tensor::<3>::random([100, 5, c.robot_dim], Distribution::Uniform(0.0, 1.0), &ad);
        time("rollout fwd", || {
            let (a, b) = g.rollout(&c, users.clone(), seed.clone(), &target, &[true, false, true, false]);
            let _ = (a.sum() + b.sum()).into_data();
        });
        time("rollout fwd+bwd", || {
            let (a, b) = g.rollout(&c, users.clone(), seed.clone(), &target, &[true, false, true, false]);
            let grads = (a.sum() + b.sum()).backward();
            let _ = g.decoder.out.weight.grad(&grads).unwrap().into_data();
        });
    }
}
