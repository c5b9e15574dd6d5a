//! The LSTM recurrence as one burn operation (a backend extension) with its own backward.
//!
//! `lstm_recurrence(gx, hc0, w)` runs T steps of the cell from the state hc0 = [h0, c0]
//! ([B, 2H]) given each step's input part of the gates, gx [T, B, 4H] (step-major: the input
//! map of a whole sequence is one product before the recurrence), and the hidden map
//! w [H, 4H]; it returns the last state [h_T, c_T] ([B, 2H]). Gates in PyTorch's order
//! (input, forget, cell, output). The encoder and the discriminator call it once per sequence,
//! generation in operation once per closed-loop step (T = 1).
//!
//! `lstm_decode` is the decoder's whole window of closed-loop steps (input map, recurrence,
//! output layer, each pose fed back to the next step) as one op, for training's rollouts and
//! `Generator::step`: its backward takes each weight's gradient over all the window's steps
//! in one product.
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
//! through burn's fusion) the trait's default bodies: burn's matmul for the products, and each
//! step's gate arithmetic through `lstm_cell` / `lstm_cell_backward`, which on Cube are one
//! hand-written cubecl kernel each (`cube_cell`), opaque operations in burn's fusion stream.
//! Every op's default body steps through those two, so the one-step cell is written once for
//! every backend without kernels of its own (the default cell is burn's ops).

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, backend_extension};
use burn::tensor::{Tensor, TensorData};

use super::kernels;

/// What [`LstmOps::lstm_recurrence_taped`] returns: the last state and what the backward needs.
pub type Taped<B> = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);
/// What [`LstmOps::lstm_recurrence_backward`] returns: the gradients on gx, hc0 and w.
pub type RecurrenceGrads<B> = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);

#[backend_extension(Flex, Cube, Fusion, Autodiff)]
pub trait LstmOps: Backend {
    /// One step's gate arithmetic: from the pre-activation gates `pre` [B, 4H] (x·W_in + b +
    /// h_{t−1}·W_hh) and c_{t−1} [B, H], (the gates after σ / tanh [B, 4H], h_t, c_t). Every
    /// op's composition (the default bodies) steps through it; Cube's is one cubecl kernel
    /// (`cube_cell`).
    #[fusion(meta = |pre, c_prev| (pre.clone(), c_prev.clone(), c_prev.clone()))]
    fn lstm_cell(pre: FloatTensor<Self>, c_prev: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::gates::<Self>(pre, c_prev)
    }

    /// One step of [`LstmOps::lstm_cell`] back: from its activations, c_{t−1}, c_t and the
    /// gradients dh on h_t and dc on c_t, (the gradient on `pre` [B, 4H], on c_{t−1}).
    #[fusion(meta = |act, c_prev, _c_t, _dh, _dc| (act.clone(), c_prev.clone()))]
    fn lstm_cell_backward(
        act: FloatTensor<Self>,
        c_prev: FloatTensor<Self>,
        c_t: FloatTensor<Self>,
        dh: FloatTensor<Self>,
        dc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        composed::gates_backward::<Self>(act, c_prev, c_t, dh, dc)
    }

    /// The last state [h_T, c_T] ([B, 2H]) of T steps from hc0 [B, 2H], given gx [T, B, 4H]
    /// and w [H, 4H].
    #[fusion(default)]
    fn lstm_recurrence(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        composed::last_state::<Self>(gx, hc0, w)
    }

    /// [`LstmOps::lstm_recurrence`] with what its backward needs: (hc_T [B, 2H], the gates
    /// after σ / tanh [T, B, 4H], h_{t−1} [T, B, H], c_t for t = 0..T [T + 1, B, H]).
    #[fusion(default)]
    fn lstm_recurrence_taped(
        gx: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::forward::<Self>(gx, hc0, w)
    }

    /// The gradients (on gx, hc0, w) of a loss whose gradient on hc_T is `dhc` [B, 2H].
    #[fusion(default)]
    fn lstm_recurrence_backward(
        w: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h_prev: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dhc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::backward::<Self>(w, act, h_prev, c, dhc)
    }

    /// A whole sequence: the input x [T, B, D] projected by w_in [D, 4H] with the gates' bias
    /// b_in [4H], then T steps of the recurrence from hc0 [B, 2H] with the hidden map w_hh
    /// [H, 4H]; the last state [h_T, c_T] ([B, 2H]). The encoder and the discriminator.
    #[fusion(default)]
    fn lstm_sequence(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        b_in: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        Self::lstm_recurrence(composed::project::<Self>(x, w_in, b_in), hc0, w_hh)
    }

    /// [`LstmOps::lstm_sequence`] with what its backward needs, as
    /// [`LstmOps::lstm_recurrence_taped`] gives it.
    #[fusion(default)]
    fn lstm_sequence_taped(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        b_in: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        Self::lstm_recurrence_taped(composed::project::<Self>(x, w_in, b_in), hc0, w_hh)
    }

    /// The gradients on x (zeros unless `need_dx`), w_in, b_in, hc0 and w_hh, in that order, of
    /// a loss whose gradient on hc_T is `dhc`.
    #[fusion(default)]
    #[allow(clippy::too_many_arguments)]
    fn lstm_sequence_backward(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h_prev: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dhc: FloatTensor<Self>,
        need_dx: bool,
    ) -> Vec<FloatTensor<Self>> {
        let (dgx, dhc0, dw_hh) = Self::lstm_recurrence_backward(w_hh, act, h_prev, c, dhc);
        let (dx, dw_in, db_in) = composed::projection_backward::<Self>(x, w_in, dgx, need_dx);
        vec![dx, dw_in, db_in, dhc0, dw_hh]
    }

    /// One window of the decoder's closed loop, `T` poses [B, T, R]: from the state hc0
    /// [B, 2H], each step's gates are gz [B, 4H] (z's part and the bias) + p·w_in + h·w_hh,
    /// p the pose input from the last D poses fed (the newest, and its velocity where D > 1;
    /// `seed` [B, D, R] is the first D), the pose y = h·w_out + b_out, fed back to the next step,
    /// or the teacher's pose s ([B, T, R]) where `force` has bit s set. See
    /// `kernels::decode_forward`.
    #[fusion(default)]
    #[allow(clippy::too_many_arguments)]
    fn lstm_decode(
        gz: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        seed: FloatTensor<Self>,
        teacher: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        b_out: FloatTensor<Self>,
        force: u64,
    ) -> FloatTensor<Self> {
        composed::decode::<Self>(gz, hc0, seed, teacher, [w_in, w_hh, w_out, b_out], force).0
    }

    /// [`LstmOps::lstm_decode`] with what its backward needs: (y, the pose inputs [T, B, P],
    /// the gates after σ / tanh [T, B, 4H], h_t and c_t for t = 0..T [T + 1, B, H]).
    #[fusion(default)]
    #[allow(clippy::too_many_arguments)]
    // The extension macro reads the tuple as written (a type alias is not an `ExtensionType`).
    #[allow(clippy::type_complexity)]
    fn lstm_decode_taped(
        gz: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        seed: FloatTensor<Self>,
        teacher: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        b_out: FloatTensor<Self>,
        force: u64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (y, [p, act, h, c]) = composed::decode::<Self>(gz, hc0, seed, teacher, [w_in, w_hh, w_out, b_out], force);
        (y, p, act, h, c)
    }

    /// The gradients (on gz, hc0, the seed, w_in, w_hh, w_out, b_out) of a loss whose gradient
    /// on y is `dy` [B, T, R], in that order; `tape` is what [`LstmOps::lstm_decode_taped`]
    /// returned after y (p, act, h, c), `depth` the seed's D.
    #[fusion(default)]
    #[allow(clippy::too_many_arguments)]
    fn lstm_decode_backward(
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        p: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dy: FloatTensor<Self>,
        force: u64,
        depth: usize,
    ) -> Vec<FloatTensor<Self>> {
        composed::decode_backward::<Self>([w_in, w_hh, w_out], [p, act, h, c], dy, force, depth)
    }
}

/// The recurrence from `Tensor` code: see the module.
pub fn recurrence(gx: Tensor<3>, hc0: Tensor<2>, w: Tensor<2>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_recurrence(gx.into_dispatch(), hc0.into_dispatch(), w.into_dispatch()))
}

/// One step's gate arithmetic from `Tensor` code (see [`LstmOps::lstm_cell`]): (the
/// activations [B, 4H], h_t, c_t) from the pre-activation gates [B, 4H] and c_{t−1} [B, H].
pub fn cell(pre: Tensor<2>, c_prev: Tensor<2>) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let (a, h, c) = <Dispatch as LstmOps>::lstm_cell(pre.into_dispatch(), c_prev.into_dispatch());
    (Tensor::from_dispatch(a), Tensor::from_dispatch(h), Tensor::from_dispatch(c))
}

/// [`cell`]'s step back from `Tensor` code (see [`LstmOps::lstm_cell_backward`]): the
/// gradients on the pre-activation gates and on c_{t−1}.
pub fn cell_backward(act: Tensor<2>, c_prev: Tensor<2>, c_t: Tensor<2>, dh: Tensor<2>, dc: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let d = |t: Tensor<2>| t.into_dispatch();
    let (dpre, dc_prev) = <Dispatch as LstmOps>::lstm_cell_backward(d(act), d(c_prev), d(c_t), d(dh), d(dc));
    (Tensor::from_dispatch(dpre), Tensor::from_dispatch(dc_prev))
}

/// A whole sequence from `Tensor` code (see [`LstmOps::lstm_sequence`]): x [T, B, D], step-major.
pub fn sequence(x: Tensor<3>, w_in: Tensor<2>, b_in: Tensor<1>, hc0: Tensor<2>, w_hh: Tensor<2>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_sequence(
        x.into_dispatch(),
        w_in.into_dispatch(),
        b_in.into_dispatch(),
        hc0.into_dispatch(),
        w_hh.into_dispatch(),
    ))
}

/// One window of the decoder's closed loop from `Tensor` code (see [`LstmOps::lstm_decode`]):
/// y [B, T, R]. `teacher` [B, T, R] is data (no gradient flows into it).
#[allow(clippy::too_many_arguments)]
pub fn decode_window(
    gz: Tensor<2>,
    hc0: Tensor<2>,
    seed: Tensor<3>,
    teacher: Tensor<3>,
    w_in: Tensor<2>,
    w_hh: Tensor<2>,
    w_out: Tensor<2>,
    b_out: Tensor<1>,
    force: u64,
) -> Tensor<3> {
    let d = |t: Tensor<2>| t.into_dispatch();
    Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_decode(
        d(gz),
        d(hc0),
        seed.into_dispatch(),
        teacher.into_dispatch(),
        d(w_in),
        d(w_hh),
        d(w_out),
        b_out.into_dispatch(),
        force,
    ))
}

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
    fn lstm_recurrence_taped(
        gx: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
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
        let (dgx, dhc0, dw) =
            B::lstm_recurrence_backward(Self::inner(w), Self::inner(act), Self::inner(h_prev), Self::inner(c), Self::inner(dhc));
        (Self::from_inner(dgx), Self::from_inner(dhc0), Self::from_inner(dw))
    }

    fn lstm_sequence(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        b_in: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct SequenceBackward;

        impl<B: LstmOps> Backward<B, 5> for SequenceBackward {
            /// x, w_in, w_hh and the recurrence's tape.
            type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>);

            fn backward(self, ops: Ops<Self::State, 5>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let dhc = grads.consume::<B>(&ops.node);
                let (x, w_in, w_hh, act, h_prev, c) = ops.state;
                let need_dx = ops.parents[0].is_some();
                let each = B::lstm_sequence_backward(x, w_in, w_hh, act, h_prev, c, dhc, need_dx);
                for (node, grad) in ops.parents.into_iter().zip(each) {
                    if let Some(node) = node {
                        grads.register::<B>(node.id, grad);
                    }
                }
            }
        }

        let (x, x_node) = x.into_parts();
        let (w_in, w_in_node) = w_in.into_parts();
        let (b_in, b_in_node) = b_in.into_parts();
        let (hc0, hc0_node) = hc0.into_parts();
        let (w_hh, w_hh_node) = w_hh.into_parts();
        match SequenceBackward.prepare::<C>([x_node, w_in_node, b_in_node, hc0_node, w_hh_node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (hc, act, h_prev, c) = B::lstm_sequence_taped(x.clone(), w_in.clone(), b_in, hc0, w_hh.clone());
                prep.finish((x, w_in, w_hh, act, h_prev, c), hc)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::lstm_sequence(x, w_in, b_in, hc0, w_hh)),
        }
    }

    fn lstm_sequence_taped(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        b_in: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let i = Self::inner;
        let (hc, act, h_prev, c) = B::lstm_sequence_taped(i(x), i(w_in), i(b_in), i(hc0), i(w_hh));
        (Self::from_inner(hc), Self::from_inner(act), Self::from_inner(h_prev), Self::from_inner(c))
    }

    fn lstm_sequence_backward(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h_prev: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dhc: FloatTensor<Self>,
        need_dx: bool,
    ) -> Vec<FloatTensor<Self>> {
        let i = Self::inner;
        B::lstm_sequence_backward(i(x), i(w_in), i(w_hh), i(act), i(h_prev), i(c), i(dhc), need_dx)
            .into_iter()
            .map(Self::from_inner)
            .collect()
    }

    fn lstm_decode(
        gz: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        seed: FloatTensor<Self>,
        teacher: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        b_out: FloatTensor<Self>,
        force: u64,
    ) -> FloatTensor<Self> {
        decode_node::<B, C>(gz, hc0, seed, teacher, w_in, w_hh, w_out, b_out, force)
    }

    fn lstm_decode_taped(
        gz: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        seed: FloatTensor<Self>,
        teacher: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        b_out: FloatTensor<Self>,
        force: u64,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let i = Self::inner;
        let (y, p, act, h, c) = B::lstm_decode_taped(i(gz), i(hc0), i(seed), i(teacher), i(w_in), i(w_hh), i(w_out), i(b_out), force);
        (Self::from_inner(y), Self::from_inner(p), Self::from_inner(act), Self::from_inner(h), Self::from_inner(c))
    }

    fn lstm_decode_backward(
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        w_out: FloatTensor<Self>,
        p: FloatTensor<Self>,
        act: FloatTensor<Self>,
        h: FloatTensor<Self>,
        c: FloatTensor<Self>,
        dy: FloatTensor<Self>,
        force: u64,
        depth: usize,
    ) -> Vec<FloatTensor<Self>> {
        let i = Self::inner;
        B::lstm_decode_backward(i(w_in), i(w_hh), i(w_out), i(p), i(act), i(h), i(c), i(dy), force, depth)
            .into_iter()
            .map(Self::from_inner)
            .collect()
    }
}

/// The decoder window under autodiff: one graph node for all its steps.
#[allow(clippy::too_many_arguments)]
fn decode_node<B: LstmOps, C: CheckpointStrategy>(
    gz: FloatTensor<Autodiff<B, C>>,
    hc0: FloatTensor<Autodiff<B, C>>,
    seed: FloatTensor<Autodiff<B, C>>,
    teacher: FloatTensor<Autodiff<B, C>>,
    w_in: FloatTensor<Autodiff<B, C>>,
    w_hh: FloatTensor<Autodiff<B, C>>,
    w_out: FloatTensor<Autodiff<B, C>>,
    b_out: FloatTensor<Autodiff<B, C>>,
    force: u64,
) -> FloatTensor<Autodiff<B, C>> {
    {
        #[derive(Debug)]
        struct DecodeBackward;

        impl<B: LstmOps> Backward<B, 7> for DecodeBackward {
            /// w_in, w_hh, w_out, the tape, the teacher's steps and the seed's depth.
            type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, [FloatTensor<B>; 4], u64, usize);

            fn backward(self, ops: Ops<Self::State, 7>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let dy = grads.consume::<B>(&ops.node);
                let (w_in, w_hh, w_out, [p, act, h, c], force, depth) = ops.state;
                let each = B::lstm_decode_backward(w_in, w_hh, w_out, p, act, h, c, dy, force, depth);
                for (node, grad) in ops.parents.into_iter().zip(each) {
                    if let Some(node) = node {
                        grads.register::<B>(node.id, grad);
                    }
                }
            }
        }

        let depth = dims::<3>(&seed)[1];
        let (gz, gz_node) = gz.into_parts();
        let (hc0, hc0_node) = hc0.into_parts();
        let (seed, seed_node) = seed.into_parts();
        let (teacher, _) = teacher.into_parts();
        let (w_in, w_in_node) = w_in.into_parts();
        let (w_hh, w_hh_node) = w_hh.into_parts();
        let (w_out, w_out_node) = w_out.into_parts();
        let (b_out, b_out_node) = b_out.into_parts();
        let nodes = [gz_node, hc0_node, seed_node, w_in_node, w_hh_node, w_out_node, b_out_node];
        match DecodeBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (y, p, act, h, c) =
                    B::lstm_decode_taped(gz, hc0, seed, teacher, w_in.clone(), w_hh.clone(), w_out.clone(), b_out, force);
                prep.finish((w_in, w_hh, w_out, [p, act, h, c], force, depth), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::lstm_decode(gz, hc0, seed, teacher, w_in, w_hh, w_out, b_out, force)),
        }
    }
}

mod composed;
mod flex;
mod oracle;
use flex::dims;
pub use oracle::*;

#[cfg(test)]
mod tests;
