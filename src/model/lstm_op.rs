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
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, Flex, TensorMetadata, backend_extension};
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
        let hc = kernels::recurrence_forward(
            kernels::GateInput::Gates(&flex_values(&gx)),
            &flex_values(&hc0),
            &step_weight(&w, g4 / 4),
            (t, b, g4 / 4),
            None,
        );
        flex_tensor(hc, &[b, g4 / 2])
    }

    fn lstm_recurrence_taped(
        gx: FlexTensor,
        hc0: FlexTensor,
        w: FlexTensor,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let [t, b, g4] = dims::<3>(&gx);
        let h = g4 / 4;
        let mut tape = kernels::Tape::new(t, b, h);
        let hc = kernels::recurrence_forward(
            kernels::GateInput::Gates(&flex_values(&gx)),
            &flex_values(&hc0),
            &step_weight(&w, h),
            (t, b, h),
            Some(&mut tape),
        );
        (
            flex_tensor(hc, &[b, 2 * h]),
            flex_tensor(tape.act, &[t, b, g4]),
            flex_tensor(tape.h_prev, &[t, b, h]),
            flex_tensor(tape.c, &[t + 1, b, h]),
        )
    }

    fn lstm_recurrence_backward(
        w: FlexTensor,
        act: FlexTensor,
        h_prev: FlexTensor,
        c: FlexTensor,
        dhc: FlexTensor,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let [t, b, g4] = dims::<3>(&act);
        let h = g4 / 4;
        let (dgx, dhc0, dw) = kernels::recurrence_backward(
            &step_weight(&w, h),
            &flex_values(&act),
            &flex_values(&h_prev),
            &flex_values(&c),
            &flex_values(&dhc),
            (t, b, h),
        );
        (flex_tensor(dgx, &[t, b, g4]), flex_tensor(dhc0, &[b, 2 * h]), flex_tensor(dw, &[h, g4]))
    }

    fn lstm_sequence(x: FlexTensor, w_in: FlexTensor, b_in: FlexTensor, hc0: FlexTensor, w_hh: FlexTensor) -> FlexTensor {
        let ([t, b, d], h) = (dims::<3>(&x), dims::<2>(&w_hh)[0]);
        let (x, w_in, b_in) = (flex_values(&x), flex_values(&w_in), flex_values(&b_in));
        let input = kernels::GateInput::Project { x: &x, w_in: &w_in, b_in: &b_in, d };
        let hc = kernels::recurrence_forward(input, &flex_values(&hc0), &step_weight(&w_hh, h), (t, b, h), None);
        flex_tensor(hc, &[b, 2 * h])
    }

    fn lstm_sequence_taped(
        x: FlexTensor,
        w_in: FlexTensor,
        b_in: FlexTensor,
        hc0: FlexTensor,
        w_hh: FlexTensor,
    ) -> (FlexTensor, FlexTensor, FlexTensor, FlexTensor) {
        let ([t, b, d], h) = (dims::<3>(&x), dims::<2>(&w_hh)[0]);
        let (x, w_in, b_in) = (flex_values(&x), flex_values(&w_in), flex_values(&b_in));
        let input = kernels::GateInput::Project { x: &x, w_in: &w_in, b_in: &b_in, d };
        let mut tape = kernels::Tape::new(t, b, h);
        let hc = kernels::recurrence_forward(input, &flex_values(&hc0), &step_weight(&w_hh, h), (t, b, h), Some(&mut tape));
        (
            flex_tensor(hc, &[b, 2 * h]),
            flex_tensor(tape.act, &[t, b, 4 * h]),
            flex_tensor(tape.h_prev, &[t, b, h]),
            flex_tensor(tape.c, &[t + 1, b, h]),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn lstm_sequence_backward(
        x: FlexTensor,
        w_in: FlexTensor,
        w_hh: FlexTensor,
        act: FlexTensor,
        h_prev: FlexTensor,
        c: FlexTensor,
        dhc: FlexTensor,
        need_dx: bool,
    ) -> Vec<FlexTensor> {
        let [t, b, g4] = dims::<3>(&act);
        let (h, d) = (g4 / 4, dims::<3>(&x)[2]);
        let (dgx, dhc0, dw_hh) = kernels::recurrence_backward(
            &step_weight(&w_hh, h),
            &flex_values(&act),
            &flex_values(&h_prev),
            &flex_values(&c),
            &flex_values(&dhc),
            (t, b, h),
        );
        let (dx, dw_in, db_in) = kernels::projection_backward(&flex_values(&x), &flex_values(&w_in), &dgx, (t * b, d, g4), need_dx);
        let dx = if need_dx { flex_tensor(dx, &[t, b, d]) } else { flex_tensor(vec![0.0; t * b * d], &[t, b, d]) };
        vec![dx, flex_tensor(dw_in, &[d, g4]), flex_tensor(db_in, &[g4]), flex_tensor(dhc0, &[b, 2 * h]), flex_tensor(dw_hh, &[h, g4])]
    }

    fn lstm_decode(
        gz: FlexTensor,
        hc0: FlexTensor,
        seed: FlexTensor,
        teacher: FlexTensor,
        w_in: FlexTensor,
        w_hh: FlexTensor,
        w_out: FlexTensor,
        b_out: FlexTensor,
        force: u64,
    ) -> FlexTensor {
        let shape = decode_shape(&seed, &teacher, &w_hh);
        let (w_in, w_out, b_out) = (flex_values(&w_in), flex_values(&w_out), flex_values(&b_out));
        let weights = kernels::DecodeWeights { w_in: &w_in, w_hh: &step_weight(&w_hh, shape.hidden), w_out: &w_out, b_out: &b_out };
        let (gz, hc0, seed, teacher) = (flex_values(&gz), flex_values(&hc0), flex_values(&seed), flex_values(&teacher));
        let inputs = kernels::DecodeInputs { gz: &gz, hc0: &hc0, seed: &seed, teacher: &teacher };
        let y = kernels::decode_forward(inputs, force, &weights, shape, None);
        flex_tensor(y, &[shape.rows, shape.steps, shape.robot])
    }

    fn lstm_decode_taped(
        gz: FlexTensor,
        hc0: FlexTensor,
        seed: FlexTensor,
        teacher: FlexTensor,
        w_in: FlexTensor,
        w_hh: FlexTensor,
        w_out: FlexTensor,
        b_out: FlexTensor,
        force: u64,
    ) -> (FlexTensor, FlexTensor, FlexTensor, FlexTensor, FlexTensor) {
        let shape = decode_shape(&seed, &teacher, &w_hh);
        let (w_in, w_out, b_out) = (flex_values(&w_in), flex_values(&w_out), flex_values(&b_out));
        let weights = kernels::DecodeWeights { w_in: &w_in, w_hh: &step_weight(&w_hh, shape.hidden), w_out: &w_out, b_out: &b_out };
        let mut tape = kernels::DecodeTape::new(shape);
        let (gz, hc0, seed, teacher) = (flex_values(&gz), flex_values(&hc0), flex_values(&seed), flex_values(&teacher));
        let inputs = kernels::DecodeInputs { gz: &gz, hc0: &hc0, seed: &seed, teacher: &teacher };
        let y = kernels::decode_forward(inputs, force, &weights, shape, Some(&mut tape));
        let (t, b, h) = (shape.steps, shape.rows, shape.hidden);
        (
            flex_tensor(y, &[b, t, shape.robot]),
            flex_tensor(tape.p, &[t, b, shape.pose_input()]),
            flex_tensor(tape.act, &[t, b, 4 * h]),
            flex_tensor(tape.h, &[t + 1, b, h]),
            flex_tensor(tape.c, &[t + 1, b, h]),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn lstm_decode_backward(
        w_in: FlexTensor,
        w_hh: FlexTensor,
        w_out: FlexTensor,
        p: FlexTensor,
        act: FlexTensor,
        h: FlexTensor,
        c: FlexTensor,
        dy: FlexTensor,
        force: u64,
        depth: usize,
    ) -> Vec<FlexTensor> {
        let [steps, rows, _] = dims::<3>(&p);
        let [hidden, robot] = dims::<2>(&w_out);
        let shape = kernels::DecodeShape { steps, rows, hidden, robot, depth };
        let (w_in_v, w_out_v) = (flex_values(&w_in), flex_values(&w_out));
        let weights = kernels::DecodeWeights { w_in: &w_in_v, w_hh: &step_weight(&w_hh, hidden), w_out: &w_out_v, b_out: &[] };
        let (p, act, h, c) = (flex_values(&p), flex_values(&act), flex_values(&h), flex_values(&c));
        let g =
            kernels::decode_backward(&weights, kernels::DecodeTapeRef { p: &p, act: &act, h: &h, c: &c }, force, &flex_values(&dy), shape);
        let pin = shape.pose_input();
        vec![
            flex_tensor(g.gz, &[rows, 4 * hidden]),
            flex_tensor(g.hc0, &[rows, 2 * hidden]),
            flex_tensor(g.seed, &[rows, depth, robot]),
            flex_tensor(g.w_in, &[pin, 4 * hidden]),
            flex_tensor(g.w_hh, &[hidden, 4 * hidden]),
            flex_tensor(g.w_out, &[hidden, robot]),
            flex_tensor(g.b_out, &[robot]),
        ]
    }
}

/// The sizes of a decoder window from its seed [B, D, R], teacher [B, T, R] and w_hh [H, 4H].
fn decode_shape(seed: &FlexTensor, teacher: &FlexTensor, w_hh: &FlexTensor) -> kernels::DecodeShape {
    let [rows, depth, robot] = dims::<3>(seed);
    let steps = dims::<3>(teacher)[1];
    kernels::DecodeShape { steps, rows, hidden: dims::<2>(w_hh)[0], robot, depth }
}

/// The recurrence in burn's own ops, for any backend (Cube's implementation, and the
/// reference the tests hold the others to).
mod composed {
    use burn::backend::tensor::FloatTensor;
    use burn::backend::{Backend, Slice, TensorMetadata};

    use super::LstmOps;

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

    /// The gate arithmetic of one step in burn's ops (the default [`LstmOps::lstm_cell`]):
    /// σ on the input, forget and output gates, tanh on the cell gate.
    pub fn gates<B: Backend>(pre: FloatTensor<B>, c_prev: FloatTensor<B>) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
        let h = pre.shape().dims::<2>()[1] / 4;
        let (i, f) = (B::sigmoid(cols::<B>(pre.clone(), 0, h)), B::sigmoid(cols::<B>(pre.clone(), h, 2 * h)));
        let (g, o) = (B::float_tanh(cols::<B>(pre.clone(), 2 * h, 3 * h)), B::sigmoid(cols::<B>(pre, 3 * h, 4 * h)));
        let c = B::float_add(B::float_mul(f.clone(), c_prev), B::float_mul(i.clone(), g.clone()));
        let hs = B::float_mul(o.clone(), B::float_tanh(c.clone()));
        (B::float_cat(vec![i, f, g, o], 1), hs, c)
    }

    /// The backward of [`gates`] in burn's ops (the default [`LstmOps::lstm_cell_backward`]).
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
        let dct = B::float_add(
            dc,
            B::float_mul(B::float_mul(dh.clone(), o.clone()), one_minus::<B>(B::float_mul(tanh_c.clone(), tanh_c.clone()))),
        );
        let d_o = B::float_mul(B::float_mul(dh, tanh_c), B::float_mul(o.clone(), one_minus::<B>(o)));
        let di = B::float_mul(B::float_mul(dct.clone(), g.clone()), B::float_mul(i.clone(), one_minus::<B>(i.clone())));
        let dg = B::float_mul(B::float_mul(dct.clone(), i), one_minus::<B>(B::float_mul(g.clone(), g)));
        let df = B::float_mul(B::float_mul(dct.clone(), c_prev), B::float_mul(f.clone(), one_minus::<B>(f.clone())));
        (B::float_cat(vec![di, df, dg, d_o], 1), B::float_mul(dct, f))
    }

    /// One step: (activations [B, 4H], h, c).
    fn cell<B: LstmOps>(
        gx: FloatTensor<B>,
        hs: FloatTensor<B>,
        c: FloatTensor<B>,
        w: FloatTensor<B>,
    ) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
        B::lstm_cell(B::float_add(gx, B::float_matmul(hs, w)), c)
    }

    pub fn forward<B: LstmOps>(gx: FloatTensor<B>, hc0: FloatTensor<B>, w: FloatTensor<B>) -> super::Taped<B> {
        let [t, _, g4] = gx.shape().dims::<3>();
        let h = g4 / 4;
        let mut hs = cols::<B>(hc0.clone(), 0, h);
        let mut c = cols::<B>(hc0, h, 2 * h);
        let (mut acts, mut h_prev, mut cs) = (Vec::with_capacity(t), Vec::with_capacity(t), vec![c.clone()]);
        for s in 0..t {
            let (a, next_h, next_c) = cell::<B>(step::<B>(gx.clone(), s), hs.clone(), c, w.clone());
            h_prev.push(hs);
            acts.push(a);
            (hs, c) = (next_h, next_c);
            cs.push(c.clone());
        }
        (B::float_cat(vec![hs, c], 1), stack::<B>(acts), stack::<B>(h_prev), stack::<B>(cs))
    }

    /// The last state alone (inference: nothing kept for a backward).
    pub fn last_state<B: LstmOps>(gx: FloatTensor<B>, hc0: FloatTensor<B>, w: FloatTensor<B>) -> FloatTensor<B> {
        let [t, _, g4] = gx.shape().dims::<3>();
        let h = g4 / 4;
        let mut hs = cols::<B>(hc0.clone(), 0, h);
        let mut c = cols::<B>(hc0, h, 2 * h);
        for s in 0..t {
            (_, hs, c) = cell::<B>(step::<B>(gx.clone(), s), hs, c, w.clone());
        }
        B::float_cat(vec![hs, c], 1)
    }

    /// One step back: from dh on h_t and dc on c_t, the gradient on the step's
    /// pre-activation gates, on h_{t−1} (through wᵀ, given as `w_t`) and on c_{t−1}.
    fn cell_backward<B: LstmOps>(
        a: FloatTensor<B>,
        c_prev: FloatTensor<B>,
        c_t: FloatTensor<B>,
        dh: FloatTensor<B>,
        dc: FloatTensor<B>,
        w_t: &FloatTensor<B>,
    ) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
        let (d, dc) = B::lstm_cell_backward(a, c_prev, c_t, dh, dc);
        let dh = B::float_matmul(d.clone(), w_t.clone());
        (d, dh, dc)
    }

    pub fn backward<B: LstmOps>(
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
            let d;
            (d, dh, dc) = cell_backward::<B>(step::<B>(act.clone(), s), step::<B>(c.clone(), s), step::<B>(c.clone(), s + 1), dh, dc, &w_t);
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

    fn velocity_scale(depth: usize) -> f32 {
        crate::model::network::STEPS_PER_SECOND / depth.saturating_sub(1).max(1) as f32
    }

    /// The decoder's pose input of step s from the poses fed so far (the seed's D first).
    fn pose_input<B: Backend>(fed: &[FloatTensor<B>], s: usize, depth: usize) -> FloatTensor<B> {
        let newest = fed[s + depth - 1].clone();
        if depth == 1 {
            return newest;
        }
        let velocity = B::float_mul_scalar(B::float_sub(newest.clone(), fed[s].clone()), velocity_scale(depth).into());
        B::float_cat(vec![newest, velocity], 1)
    }

    /// The decoder window (see `LstmOps::lstm_decode`) in burn's ops: y and the tape
    /// [p, act, h, c].
    pub fn decode<B: LstmOps>(
        gz: FloatTensor<B>,
        hc0: FloatTensor<B>,
        seed: FloatTensor<B>,
        teacher: FloatTensor<B>,
        [w_in, w_hh, w_out, b_out]: [FloatTensor<B>; 4],
        force: u64,
    ) -> (FloatTensor<B>, [FloatTensor<B>; 4]) {
        let [b, depth, r] = seed.shape().dims::<3>();
        let steps = teacher.shape().dims::<3>()[1];
        let h = w_hh.shape().dims::<2>()[0];
        let shape = super::kernels::DecodeShape { steps, rows: b, hidden: h, robot: r, depth };
        let b_out = B::float_expand(B::float_reshape(b_out, [1, r].into()), [b, r].into());
        let mut fed: Vec<FloatTensor<B>> = (0..depth).map(|i| pose::<B>(seed.clone(), i)).collect();
        let mut hs = cols::<B>(hc0.clone(), 0, h);
        let mut c = cols::<B>(hc0, h, 2 * h);
        let (mut ys, mut ps, mut acts, mut h_all, mut c_all) = (Vec::new(), Vec::new(), Vec::new(), vec![hs.clone()], vec![c.clone()]);
        for s in 0..steps {
            let p = pose_input::<B>(&fed, s, depth);
            let gx = B::float_add(gz.clone(), B::float_matmul(p.clone(), w_in.clone()));
            let a;
            (a, hs, c) = cell::<B>(gx, hs, c, w_hh.clone());
            let y = B::float_add(B::float_matmul(hs.clone(), w_out.clone()), b_out.clone());
            fed.push(if shape.forced(force, s) { pose::<B>(teacher.clone(), s) } else { y.clone() });
            ys.push(y);
            ps.push(p);
            acts.push(a);
            h_all.push(hs.clone());
            c_all.push(c.clone());
        }
        (poses::<B>(ys), [stack::<B>(ps), stack::<B>(acts), stack::<B>(h_all), stack::<B>(c_all)])
    }

    /// The backward of [`decode`] in burn's ops: the gradients on gz, hc0, the seed, w_in,
    /// w_hh, w_out and b_out.
    pub fn decode_backward<B: LstmOps>(
        [w_in, w_hh, w_out]: [FloatTensor<B>; 3],
        [p, act, h_all, c]: [FloatTensor<B>; 4],
        dy: FloatTensor<B>,
        force: u64,
        depth: usize,
    ) -> Vec<FloatTensor<B>> {
        let [steps, b, pin] = p.shape().dims::<3>();
        let h = w_hh.shape().dims::<2>()[0];
        let r = w_out.shape().dims::<2>()[1];
        let g4 = 4 * h;
        let shape = super::kernels::DecodeShape { steps, rows: b, hidden: h, robot: r, depth };
        let device = dy.device();
        let zeros = |dims: [usize; 2]| B::float_zeros(dims.into(), &device, burn::tensor::FloatDType::F32);
        let (w_in_t, w_hh_t, w_out_t) = (B::float_transpose(w_in), B::float_transpose(w_hh), B::float_transpose(w_out));
        let v = velocity_scale(depth);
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
                cell_backward::<B>(step::<B>(act.clone(), s), step::<B>(c.clone(), s), step::<B>(c.clone(), s + 1), dh, dc, &w_hh_t);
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

/// A whole sequence in plain burn `Tensor` ops (the input map for all steps, then
/// [`plain_recurrence`]): what [`sequence`] must equal.
pub fn plain_sequence(x: Tensor<3>, w_in: Tensor<2>, b_in: Tensor<1>, hc0: Tensor<2>, w_hh: Tensor<2>) -> Tensor<2> {
    let gx = x.matmul(w_in.unsqueeze_dim(0)) + b_in.unsqueeze_dim::<2>(0).unsqueeze_dim(0);
    plain_recurrence(gx, hc0, w_hh)
}

/// How far [`sequence`] is from [`plain_sequence`] for T steps of B rows, H units and D input
/// values: the largest relative error over the last state and the gradients of Σ r ⊙ hc_T on
/// x, w_in, b_in, hc0 and w_hh.
pub fn sequence_agreement(device: &burn::tensor::Device, (t, b, h, d): (usize, usize, usize, usize), seed: u64) -> f64 {
    let ad = device.clone().autodiff();
    let mut rng = crate::rng::Rng::new(seed);
    let k = 1.0 / (h as f64).sqrt();
    let x = uniform::<3>(&mut rng, [t, b, d], (-1.0, 1.0), &ad);
    let w_in = uniform::<2>(&mut rng, [d, 4 * h], (-0.5, 0.5), &ad);
    let b_in = uniform::<1>(&mut rng, [4 * h], (-0.5, 0.5), &ad);
    let hc0 = uniform::<2>(&mut rng, [b, 2 * h], (-1.0, 1.0), &ad);
    let w_hh = uniform::<2>(&mut rng, [h, 4 * h], (-k, k), &ad);
    let r = uniform::<2>(&mut rng, [b, 2 * h], (-1.0, 1.0), &ad);
    let run = |f: fn(Tensor<3>, Tensor<2>, Tensor<1>, Tensor<2>, Tensor<2>) -> Tensor<2>| {
        let (x, b_in) = (x.clone().detach().require_grad(), b_in.clone().detach().require_grad());
        let (w_in, hc0, w_hh) =
            (w_in.clone().detach().require_grad(), hc0.clone().detach().require_grad(), w_hh.clone().detach().require_grad());
        let hc = f(x.clone(), w_in.clone(), b_in.clone(), hc0.clone(), w_hh.clone());
        let grads = (hc.clone() * r.clone()).sum().backward();
        let g2 = |t: &Tensor<2>| t.grad(&grads).expect("a gradient").into_data();
        vec![
            hc.inner().into_data(),
            x.grad(&grads).expect("a gradient on x").into_data(),
            g2(&w_in),
            b_in.grad(&grads).expect("a gradient on b_in").into_data(),
            g2(&hc0),
            g2(&w_hh),
        ]
    };
    let (fused, plain) = (run(sequence), run(plain_sequence));
    fused.iter().zip(&plain).map(|(a, b)| relative_error_data(a, b)).fold(0.0, f64::max)
}

/// The largest difference between two tensors' values relative to the second's largest magnitude.
fn relative_error_data(a: &burn::tensor::TensorData, b: &burn::tensor::TensorData) -> f64 {
    let (a, b): (Vec<f32>, Vec<f32>) = (a.iter::<f32>().collect(), b.iter::<f32>().collect());
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12) as f64;
    a.iter().zip(&b).fold(0f64, |m, (x, y)| m.max((x - y).abs() as f64)) / scale
}

/// The decoder window in plain burn `Tensor` ops, a step at a time (each step's cell
/// through [`plain_recurrence`]) under burn's own autodiff: what [`decode_window`] must equal.
#[allow(clippy::too_many_arguments)]
pub fn plain_decode(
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
    let [b, depth, r] = seed.dims();
    let [_, steps, _] = teacher.dims();
    let shape = kernels::DecodeShape { steps, rows: b, hidden: w_hh.dims()[0], robot: r, depth };
    let pose = |t: &Tensor<3>, s: usize| t.clone().slice([0..b, s..s + 1, 0..r]).reshape([b, r]);
    let mut fed: Vec<Tensor<2>> = (0..depth).map(|i| pose(&seed, i)).collect();
    let mut state = hc0;
    let mut ys = Vec::new();
    for s in 0..steps {
        let newest = fed[s + depth - 1].clone();
        let p = if depth > 1 {
            let velocity = (newest.clone() - fed[s].clone()).mul_scalar(super::network::STEPS_PER_SECOND / (depth - 1) as f32);
            Tensor::cat(vec![newest, velocity], 1)
        } else {
            newest
        };
        let gx = gz.clone() + p.matmul(w_in.clone());
        state = plain_recurrence(gx.unsqueeze_dim(0), state, w_hh.clone());
        let h = shape.hidden;
        let y = state.clone().slice([0..b, 0..h]).matmul(w_out.clone()) + b_out.clone().unsqueeze_dim(0);
        fed.push(if shape.forced(force, s) { pose(&teacher, s) } else { y.clone() });
        ys.push(y);
    }
    Tensor::stack(ys, 1)
}

/// The sizes of a decoder window to compare: T steps, B rows, H units, R pose values, a seed
/// of D poses.
#[derive(Clone, Copy, Debug)]
pub struct DecodeSize {
    pub steps: usize,
    pub rows: usize,
    pub hidden: usize,
    pub robot: usize,
    pub depth: usize,
}

/// How far [`decode_window`] is from [`plain_decode`] on random inputs of one size with the
/// teacher forcing `force`: the largest relative error over the output and the gradients of
/// Σ r ⊙ y on gz, hc0, the seed and the four weights.
pub fn decode_agreement(device: &burn::tensor::Device, size: DecodeSize, force: u64, seed: u64) -> f64 {
    let DecodeSize { steps, rows: b, hidden: h, robot: r, depth } = size;
    let ad = device.clone().autodiff();
    let mut rng = crate::rng::Rng::new(seed);
    let k = 1.0 / (h as f64).sqrt();
    let pin = if depth > 1 { 2 * r } else { r };
    let gz = uniform::<2>(&mut rng, [b, 4 * h], (-1.0, 1.0), &ad);
    let hc0 = uniform::<2>(&mut rng, [b, 2 * h], (-1.0, 1.0), &ad);
    let pose_seed = uniform::<3>(&mut rng, [b, depth, r], (-1.0, 1.0), &ad);
    let teacher = uniform::<3>(&mut rng, [b, steps, r], (-1.0, 1.0), &ad);
    // The velocity enters ×10 / k: smaller weights on it keep the gates out of saturation.
    let w_in = uniform::<2>(&mut rng, [pin, 4 * h], (-0.3, 0.3), &ad);
    let w_hh = uniform::<2>(&mut rng, [h, 4 * h], (-k, k), &ad);
    let w_out = uniform::<2>(&mut rng, [h, r], (-k, k), &ad);
    let b_out = uniform::<1>(&mut rng, [r], (-0.5, 0.5), &ad);
    let weight = uniform::<3>(&mut rng, [b, steps, r], (-1.0, 1.0), &ad);
    type Decode = fn(Tensor<2>, Tensor<2>, Tensor<3>, Tensor<3>, Tensor<2>, Tensor<2>, Tensor<2>, Tensor<1>, u64) -> Tensor<3>;
    let run = |f: Decode| {
        let leaf2 = |t: &Tensor<2>| t.clone().detach().require_grad();
        let (gz, hc0, w_in, w_hh, w_out) = (leaf2(&gz), leaf2(&hc0), leaf2(&w_in), leaf2(&w_hh), leaf2(&w_out));
        let pose_seed = pose_seed.clone().detach().require_grad();
        let b_out = b_out.clone().detach().require_grad();
        let y =
            f(gz.clone(), hc0.clone(), pose_seed.clone(), teacher.clone(), w_in.clone(), w_hh.clone(), w_out.clone(), b_out.clone(), force);
        let grads = (y.clone() * weight.clone()).sum().backward();
        let g2 = |t: &Tensor<2>| t.grad(&grads).expect("a gradient").into_data();
        (
            vec![
                y.inner().into_data(),
                g2(&gz),
                g2(&hc0),
                pose_seed.grad(&grads).expect("a gradient on the seed").into_data(),
                g2(&w_in),
                g2(&w_hh),
                g2(&w_out),
            ],
            b_out.grad(&grads).expect("a gradient on b_out").into_data(),
        )
    };
    let (fused, fused_b) = run(decode_window);
    let (plain, plain_b) = run(plain_decode);
    fused.iter().zip(&plain).map(|(a, b)| relative_error_data(a, b)).fold(relative_error_data(&fused_b, &plain_b), f64::max)
}

/// Sizes of decoder windows: a single unit and step, odd ones, a seed with its motion, and the
/// paper's window (5 steps of 100 rows, 512 units, 10 pose values) with and without it.
pub const DECODE_SIZES: [DecodeSize; 6] = [
    DecodeSize { steps: 1, rows: 1, hidden: 1, robot: 1, depth: 1 },
    DecodeSize { steps: 5, rows: 3, hidden: 7, robot: 4, depth: 1 },
    DecodeSize { steps: 4, rows: 5, hidden: 9, robot: 3, depth: 3 },
    DecodeSize { steps: 3, rows: 2, hidden: 33, robot: 5, depth: 4 },
    DecodeSize { steps: 5, rows: 100, hidden: 512, robot: 10, depth: 1 },
    DecodeSize { steps: 5, rows: 50, hidden: 512, robot: 10, depth: 3 },
];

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

/// Values uniform in [lo, hi) from our own seeded stream: the comparisons below do not reseed
/// the device's generator, which tests running beside them (on other threads of the same
/// process) draw their models' weights from.
fn uniform<const D: usize>(rng: &mut crate::rng::Rng, dims: [usize; D], (lo, hi): (f64, f64), device: &burn::tensor::Device) -> Tensor<D> {
    let values: Vec<f32> = (0..dims.iter().product::<usize>()).map(|_| rng.uniform(lo, hi) as f32).collect();
    Tensor::from_data(TensorData::new(values, dims), device)
}

/// (B, H) of the cell checks: odd sizes, and the paper's 100 rows of the encoder's 256, the
/// discriminator's 512 and the decoder's 1,024 units.
pub const CELL_SIZES: [(usize, usize); 5] = [(1, 1), (3, 7), (100, 256), (100, 512), (100, 1024)];

/// How far one step of [`cell`] and [`cell_backward`] on `device` (no autodiff: the
/// backend's own implementation, Cube's kernels on wgpu) is from the same step in plain burn
/// ops under burn's autodiff, for B rows and H units: the largest relative error over the
/// activations, h_t, c_t and the gradients of Σ (r_h ⊙ h_t + r_c ⊙ c_t) on the pre-activation
/// gates and on c_{t−1}.
pub fn cell_agreement(device: &burn::tensor::Device, (b, h): (usize, usize), seed: u64) -> f64 {
    use burn::tensor::activation::{sigmoid, tanh};
    let mut rng = crate::rng::Rng::new(seed);
    // Wide enough that σ and tanh saturate for some units.
    let pre = uniform::<2>(&mut rng, [b, 4 * h], (-6.0, 6.0), device);
    let c_prev = uniform::<2>(&mut rng, [b, h], (-2.0, 2.0), device);
    let (rh, rc) = (uniform::<2>(&mut rng, [b, h], (-1.0, 1.0), device), uniform::<2>(&mut rng, [b, h], (-1.0, 1.0), device));
    let (act, h_t, c_t) = cell(pre.clone(), c_prev.clone());
    let (dpre, dc_prev) = cell_backward(act.clone(), c_prev.clone(), c_t.clone(), rh.clone(), rc.clone());
    let ad = device.clone().autodiff();
    let (pre_ad, c_ad) =
        (Tensor::<2>::from_data(pre.into_data(), &ad).require_grad(), Tensor::<2>::from_data(c_prev.into_data(), &ad).require_grad());
    let gate = |from: usize| pre_ad.clone().slice([0..b, from * h..(from + 1) * h]);
    let (i, f, g, o) = (sigmoid(gate(0)), sigmoid(gate(1)), tanh(gate(2)), sigmoid(gate(3)));
    let plain_act = Tensor::cat(vec![i.clone(), f.clone(), g.clone(), o.clone()], 1);
    let plain_c = f * c_ad.clone() + i * g;
    let plain_h = o * tanh(plain_c.clone());
    let on = |t: Tensor<2>| Tensor::<2>::from_data(t.into_data(), &ad);
    let grads = (plain_h.clone() * on(rh) + plain_c.clone() * on(rc)).sum().backward();
    let pairs = [
        (act.into_data(), plain_act.inner().into_data()),
        (h_t.into_data(), plain_h.inner().into_data()),
        (c_t.into_data(), plain_c.inner().into_data()),
        (dpre.into_data(), pre_ad.grad(&grads).expect("a gradient on pre").into_data()),
        (dc_prev.into_data(), c_ad.grad(&grads).expect("a gradient on c_prev").into_data()),
    ];
    pairs.iter().map(|(a, b)| relative_error_data(a, b)).fold(0.0, f64::max)
}

/// Runs both on `device` (the plain one under autodiff) for T steps of B rows, H hidden units,
/// and compares the last state and the gradients of Σ r ⊙ hc_T on gx, hc0 and w.
pub fn agreement(device: &burn::tensor::Device, (t, b, h): (usize, usize, usize), seed: u64) -> Agreement {
    let ad = device.clone().autodiff();
    let mut rng = crate::rng::Rng::new(seed);
    let k = 1.0 / (h as f64).sqrt();
    let gx = uniform::<3>(&mut rng, [t, b, 4 * h], (-1.5, 1.5), &ad);
    let hc0 = uniform::<2>(&mut rng, [b, 2 * h], (-1.0, 1.0), &ad);
    let w = uniform::<2>(&mut rng, [h, 4 * h], (-k, k), &ad);
    let r = uniform::<2>(&mut rng, [b, 2 * h], (-1.0, 1.0), &ad);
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

    /// A whole sequence with its input map on the CPU equals the composition in plain burn ops
    /// (values and the gradients on x, w_in, b_in, hc0, w_hh), at odd sizes and the paper's
    /// encoder (15 steps of 100 windows, 25 → 256) and discriminator (5 steps, 10 → 512).
    #[test]
    fn the_flex_sequence_equals_plain_burn_ops_in_values_and_gradients() {
        for (i, size) in [(1, 1, 1, 1), (3, 5, 7, 2), (4, 3, 33, 10), (15, 100, 256, 25), (5, 100, 512, 10)].into_iter().enumerate() {
            let worst = sequence_agreement(&Device::flex(), size, 51 + i as u64);
            assert!(worst < 1e-4, "{size:?}: {worst}");
        }
    }

    /// The default gate arithmetic (burn's ops; what every backend without its own cell
    /// runs) equals the step in plain burn ops under autodiff, at odd sizes and the paper's
    /// (100 rows of 256, 512 and 1,024 units).
    #[test]
    fn the_default_cell_equals_plain_burn_ops_in_values_and_gradients() {
        for (i, size) in CELL_SIZES.into_iter().enumerate() {
            let worst = cell_agreement(&Device::flex(), size, 71 + i as u64);
            assert!(worst < 1e-5, "{size:?}: {worst}");
        }
    }

    /// The decoder window on the CPU equals the step-by-step composition in plain burn ops,
    /// in its output and every input's gradient, with and without teacher forcing.
    #[test]
    fn the_flex_decoder_window_equals_plain_burn_ops_in_values_and_gradients() {
        for (i, size) in DECODE_SIZES.into_iter().enumerate() {
            for force in [0, 0b0101, u64::MAX] {
                let worst = decode_agreement(&Device::flex(), size, force, 31 + i as u64);
                assert!(worst < 1e-4, "{size:?} force {force:b}: {worst}");
            }
        }
    }

    /// Cube's decoder window (the trait's default bodies) on Flex equals the CPU kernels.
    #[test]
    fn the_composed_decoder_window_equals_the_cpu_kernels() {
        use burn::tensor::Distribution;
        let dev = Device::flex();
        for size in [DECODE_SIZES[1], DECODE_SIZES[2], DECODE_SIZES[3]] {
            let DecodeSize { steps, rows: b, hidden: h, robot: r, depth } = size;
            let pin = if depth > 1 { 2 * r } else { r };
            let f2 = |dims: [usize; 2]| flex_of(Tensor::<2>::random(dims, Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
            let f3 = |dims: [usize; 3]| flex_of(Tensor::<3>::random(dims, Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
            let (gz, hc0, seed, teacher) = (f2([b, 4 * h]), f2([b, 2 * h]), f3([b, depth, r]), f3([b, steps, r]));
            let (w_in, w_hh, w_out) = (f2([pin, 4 * h]), f2([h, 4 * h]), f2([h, r]));
            let b_out = flex_of(Tensor::<1>::random([r], Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
            let dy = f3([b, steps, r]);
            let force = 0b10;
            let fast = <Flex as LstmOps>::lstm_decode_taped(
                gz.clone(),
                hc0.clone(),
                seed.clone(),
                teacher.clone(),
                w_in.clone(),
                w_hh.clone(),
                w_out.clone(),
                b_out.clone(),
                force,
            );
            let (y, tape) = composed::decode::<Flex>(gz, hc0, seed, teacher, [w_in.clone(), w_hh.clone(), w_out.clone(), b_out], force);
            let close = |a: &FlexTensor, b: &FlexTensor, what: &str| {
                let (a, b) = (flex_values(a), flex_values(b));
                assert_eq!(a.len(), b.len(), "{what}");
                let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
                let diff = a.iter().zip(b.iter()).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
                assert!(diff / scale < 1e-5, "{what} {size:?}: {}", diff / scale);
            };
            close(&fast.0, &y, "y");
            for (what, (a, b)) in ["p", "act", "h", "c"].into_iter().zip([&fast.1, &fast.2, &fast.3, &fast.4].into_iter().zip(&tape)) {
                close(a, b, what);
            }
            let fast = <Flex as LstmOps>::lstm_decode_backward(
                w_in.clone(),
                w_hh.clone(),
                w_out.clone(),
                fast.1,
                fast.2,
                fast.3,
                fast.4,
                dy.clone(),
                force,
                depth,
            );
            let slow = composed::decode_backward::<Flex>([w_in, w_hh, w_out], tape, dy, force, depth);
            for (what, (a, b)) in ["gz", "hc0", "seed", "w_in", "w_hh", "w_out", "b_out"].into_iter().zip(fast.iter().zip(&slow)) {
                close(a, b, what);
            }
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
    /// wgpu device runs, against the CPU kernels, at odd sizes and the paper's encoder and
    /// discriminator shapes (the wgpu test runs the decoder's step there).
    #[test]
    fn the_composed_implementation_equals_the_cpu_kernels() {
        use burn::tensor::Distribution;
        let dev = Device::flex();
        for (t, b, h) in [(1, 2, 3), (4, 5, 9), (15, 20, 64), (15, 100, 256), (5, 100, 512)] {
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
