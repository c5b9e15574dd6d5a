//! The LSTM recurrence as one burn operation (a backend extension) with its own backward.
//!
//! `lstm_recurrence(gx, hc0, w)` runs T steps of the cell from the state hc0 = [h0, c0]
//! ([B, 2H]) given each step's input part of the gates, gx [T, B, 4H] (step-major: the input
//! map of a whole sequence is one product before the recurrence), and the hidden map
//! w [H, 4H]; it returns the last state [h_T, c_T] ([B, 2H]). Gates in PyTorch's order
//! (input, forget, cell, output). The encoder and the discriminator call it once per sequence,
//! and the tests a single step (T = 1).
//!
//! `lstm_decode` is the decoder's whole window of closed-loop steps (input map, recurrence,
//! output layer, each pose fed back to the next step) as one op, for training's rollouts and
//! generation (`Generator::step`, `Generator::closed_loop`): its backward takes each weight's
//! gradient over all the window's steps in one product.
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
use burn::tensor::Tensor;

mod types;
pub use types::{DecodeStart, DecodeTape, DecoderMaps, RecurrenceGrads, RecurrenceTape};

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
        composed::last_state::<Self>(cell_of::<Self>(), gx, hc0, w)
    }

    /// [`LstmOps::lstm_recurrence`] with what its backward needs: (hc_T [B, 2H], the tape).
    #[fusion(default)]
    fn lstm_recurrence_taped(
        gx: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, RecurrenceTape<Self>) {
        composed::forward::<Self>(cell_of::<Self>(), gx, hc0, w)
    }

    /// The gradients (on gx, hc0, w) of a loss whose gradient on hc_T is `dhc` [B, 2H].
    #[fusion(default)]
    fn lstm_recurrence_backward(
        w: FloatTensor<Self>,
        #[extension_type] tape: RecurrenceTape<Self>,
        dhc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed::backward::<Self>(cell_of::<Self>(), w, tape, dhc)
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
    ) -> (FloatTensor<Self>, RecurrenceTape<Self>) {
        Self::lstm_recurrence_taped(composed::project::<Self>(x, w_in, b_in), hc0, w_hh)
    }

    /// The gradients on x (zeros unless `need_dx`), w_in, b_in, hc0 and w_hh, in that order, of
    /// a loss whose gradient on hc_T is `dhc`.
    #[fusion(default)]
    fn lstm_sequence_backward(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        #[extension_type] tape: RecurrenceTape<Self>,
        dhc: FloatTensor<Self>,
        need_dx: bool,
    ) -> Vec<FloatTensor<Self>> {
        let (dgx, dhc0, dw_hh) = Self::lstm_recurrence_backward(w_hh, tape, dhc);
        let (dx, dw_in, db_in) = composed::projection_backward::<Self>(x, w_in, dgx, need_dx);
        vec![dx, dw_in, db_in, dhc0, dw_hh]
    }

    /// One window of the decoder's closed loop, `T` poses [B, T, R]: from the state hc0
    /// [B, 2H], each step's gates are gz [B, 4H] (z's part and the bias) + p·w_in + h·w_hh,
    /// p the pose input from the last D poses fed (the newest, and its velocity where D > 1;
    /// the seed [B, D, R] is the first D), the pose y = h·w_out + b_out, fed back to the next
    /// step, or the teacher's pose s ([B, T, R]) where `force` has bit s set. See
    /// `kernels::decode::decode_forward`.
    #[fusion(default)]
    fn lstm_decode(#[extension_type] start: DecodeStart<Self>, #[extension_type] maps: DecoderMaps<Self>, force: u64) -> FloatTensor<Self> {
        composed::decode::<Self>(cell_of::<Self>(), start, maps, force).0
    }

    /// [`LstmOps::lstm_decode`] with what its backward needs: (y, the tape).
    #[fusion(default)]
    fn lstm_decode_taped(
        #[extension_type] start: DecodeStart<Self>,
        #[extension_type] maps: DecoderMaps<Self>,
        force: u64,
    ) -> (FloatTensor<Self>, DecodeTape<Self>) {
        composed::decode::<Self>(cell_of::<Self>(), start, maps, force)
    }

    /// The gradients (on gz, hc0, the seed, w_in, w_hh, w_out, b_out) of a loss whose gradient
    /// on y is `dy` [B, T, R], in that order; `tape` is what [`LstmOps::lstm_decode_taped`]
    /// returned beside y, `depth` the seed's D.
    #[fusion(default)]
    fn lstm_decode_backward(
        #[extension_type] maps: DecoderMaps<Self>,
        #[extension_type] tape: DecodeTape<Self>,
        dy: FloatTensor<Self>,
        force: u64,
        depth: usize,
    ) -> Vec<FloatTensor<Self>> {
        composed::decode_backward::<Self>(cell_of::<Self>(), maps, tape, dy, force, depth)
    }
}

/// This backend's cell step and its backward, for the composed default bodies to step through.
fn cell_of<B: LstmOps>() -> composed::Cell<B> {
    composed::Cell { forward: B::lstm_cell, backward: B::lstm_cell_backward }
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

/// One window of the decoder, as `Tensor`s (see [`decode_window`] and [`LstmOps::lstm_decode`]).
#[derive(Clone, Debug)]
pub struct DecodeArgs {
    /// z's part of the gates and the bias [B, 4H].
    pub gz: Tensor<2>,
    /// The first state [h, c] [B, 2H].
    pub hc0: Tensor<2>,
    /// The last D poses [B, D, R], oldest first.
    pub seed: Tensor<3>,
    /// The teacher's poses [B, T, R] (data: no gradient flows into them).
    pub teacher: Tensor<3>,
    pub w_in: Tensor<2>,
    pub w_hh: Tensor<2>,
    pub w_out: Tensor<2>,
    pub b_out: Tensor<1>,
}

/// One window of the decoder's closed loop from `Tensor` code (see [`LstmOps::lstm_decode`]):
/// y [B, T, R].
pub fn decode_window(args: DecodeArgs, force: u64) -> Tensor<3> {
    let DecodeArgs { gz, hc0, seed, teacher, w_in, w_hh, w_out, b_out } = args;
    let start =
        DecodeStart { gz: gz.into_dispatch(), hc0: hc0.into_dispatch(), seed: seed.into_dispatch(), teacher: teacher.into_dispatch() };
    let maps =
        DecoderMaps { w_in: w_in.into_dispatch(), w_hh: w_hh.into_dispatch(), w_out: w_out.into_dispatch(), b_out: b_out.into_dispatch() };
    Tensor::from_dispatch(<Dispatch as LstmOps>::lstm_decode(start, maps, force))
}

impl<B: LstmOps, C: CheckpointStrategy> LstmOps for Autodiff<B, C> {
    fn lstm_recurrence(gx: FloatTensor<Self>, hc0: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct RecurrenceBackward;

        impl<B: LstmOps> Backward<B, 3> for RecurrenceBackward {
            /// w and the tape: what the forward computed.
            type State = (FloatTensor<B>, RecurrenceTape<B>);

            fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let [node_gx, node_hc0, node_w] = ops.parents;
                let dhc = grads.consume::<B>(&ops.node);
                let (w, tape) = ops.state;
                let (dgx, dhc0, dw) = B::lstm_recurrence_backward(w, tape, dhc);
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
                let (hc, tape) = B::lstm_recurrence_taped(gx, hc0, w.clone());
                prep.finish((w, tape), hc)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::lstm_recurrence(gx, hc0, w)),
        }
    }

    // The tape and the backward are the inner backend's business: as constants here.
    fn lstm_recurrence_taped(
        gx: FloatTensor<Self>,
        hc0: FloatTensor<Self>,
        w: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, RecurrenceTape<Self>) {
        let (hc, tape) = B::lstm_recurrence_taped(Self::inner(gx), Self::inner(hc0), Self::inner(w));
        (Self::from_inner(hc), recurrence_tape_from_inner::<B, C>(tape))
    }

    fn lstm_recurrence_backward(
        w: FloatTensor<Self>,
        tape: RecurrenceTape<Self>,
        dhc: FloatTensor<Self>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let (dgx, dhc0, dw) = B::lstm_recurrence_backward(Self::inner(w), recurrence_tape_inner::<B, C>(tape), Self::inner(dhc));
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
            type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, RecurrenceTape<B>);

            fn backward(self, ops: Ops<Self::State, 5>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
                let dhc = grads.consume::<B>(&ops.node);
                let (x, w_in, w_hh, tape) = ops.state;
                let need_dx = ops.parents[0].is_some();
                let each = B::lstm_sequence_backward(x, w_in, w_hh, tape, dhc, need_dx);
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
                let (hc, tape) = B::lstm_sequence_taped(x.clone(), w_in.clone(), b_in, hc0, w_hh.clone());
                prep.finish((x, w_in, w_hh, tape), hc)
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
    ) -> (FloatTensor<Self>, RecurrenceTape<Self>) {
        let i = Self::inner;
        let (hc, tape) = B::lstm_sequence_taped(i(x), i(w_in), i(b_in), i(hc0), i(w_hh));
        (Self::from_inner(hc), recurrence_tape_from_inner::<B, C>(tape))
    }

    fn lstm_sequence_backward(
        x: FloatTensor<Self>,
        w_in: FloatTensor<Self>,
        w_hh: FloatTensor<Self>,
        tape: RecurrenceTape<Self>,
        dhc: FloatTensor<Self>,
        need_dx: bool,
    ) -> Vec<FloatTensor<Self>> {
        let i = Self::inner;
        B::lstm_sequence_backward(i(x), i(w_in), i(w_hh), recurrence_tape_inner::<B, C>(tape), i(dhc), need_dx)
            .into_iter()
            .map(Self::from_inner)
            .collect()
    }

    fn lstm_decode(start: DecodeStart<Self>, maps: DecoderMaps<Self>, force: u64) -> FloatTensor<Self> {
        decode_node::<B, C>(start, maps, force)
    }

    fn lstm_decode_taped(start: DecodeStart<Self>, maps: DecoderMaps<Self>, force: u64) -> (FloatTensor<Self>, DecodeTape<Self>) {
        let i = Self::inner;
        let start = DecodeStart { gz: i(start.gz), hc0: i(start.hc0), seed: i(start.seed), teacher: i(start.teacher) };
        let (y, t) = B::lstm_decode_taped(start, maps_inner::<B, C>(maps), force);
        let o = Self::from_inner;
        (o(y), DecodeTape { p: o(t.p), act: o(t.act), h: o(t.h), c: o(t.c) })
    }

    fn lstm_decode_backward(
        maps: DecoderMaps<Self>,
        tape: DecodeTape<Self>,
        dy: FloatTensor<Self>,
        force: u64,
        depth: usize,
    ) -> Vec<FloatTensor<Self>> {
        let i = Self::inner;
        let tape = DecodeTape { p: i(tape.p), act: i(tape.act), h: i(tape.h), c: i(tape.c) };
        B::lstm_decode_backward(maps_inner::<B, C>(maps), tape, i(dy), force, depth).into_iter().map(Self::from_inner).collect()
    }
}

/// A tape of the inner backend's, as constants of the autodiff one.
fn recurrence_tape_from_inner<B: LstmOps, C: CheckpointStrategy>(t: RecurrenceTape<B>) -> RecurrenceTape<Autodiff<B, C>> {
    let o = <Autodiff<B, C> as AutodiffBackend>::from_inner;
    RecurrenceTape { act: o(t.act), h_prev: o(t.h_prev), c: o(t.c) }
}

/// An autodiff tape's values on the inner backend.
fn recurrence_tape_inner<B: LstmOps, C: CheckpointStrategy>(t: RecurrenceTape<Autodiff<B, C>>) -> RecurrenceTape<B> {
    let i = <Autodiff<B, C> as AutodiffBackend>::inner;
    RecurrenceTape { act: i(t.act), h_prev: i(t.h_prev), c: i(t.c) }
}

/// The decoder's maps' values on the inner backend.
fn maps_inner<B: LstmOps, C: CheckpointStrategy>(m: DecoderMaps<Autodiff<B, C>>) -> DecoderMaps<B> {
    let i = <Autodiff<B, C> as AutodiffBackend>::inner;
    DecoderMaps { w_in: i(m.w_in), w_hh: i(m.w_hh), w_out: i(m.w_out), b_out: i(m.b_out) }
}

/// The decoder window under autodiff: one graph node for all its steps.
fn decode_node<B: LstmOps, C: CheckpointStrategy>(
    start: DecodeStart<Autodiff<B, C>>,
    maps: DecoderMaps<Autodiff<B, C>>,
    force: u64,
) -> FloatTensor<Autodiff<B, C>> {
    #[derive(Debug)]
    struct DecodeBackward;

    impl<B: LstmOps> Backward<B, 7> for DecodeBackward {
        /// The maps, the tape, the teacher's steps and the seed's depth.
        type State = (DecoderMaps<B>, DecodeTape<B>, u64, usize);

        fn backward(self, ops: Ops<Self::State, 7>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
            let dy = grads.consume::<B>(&ops.node);
            let (maps, tape, force, depth) = ops.state;
            let each = B::lstm_decode_backward(maps, tape, dy, force, depth);
            for (node, grad) in ops.parents.into_iter().zip(each) {
                if let Some(node) = node {
                    grads.register::<B>(node.id, grad);
                }
            }
        }
    }

    let depth = dims::<3>(&start.seed)[1];
    let (gz, gz_node) = start.gz.into_parts();
    let (hc0, hc0_node) = start.hc0.into_parts();
    let (seed, seed_node) = start.seed.into_parts();
    let (teacher, _) = start.teacher.into_parts();
    let (w_in, w_in_node) = maps.w_in.into_parts();
    let (w_hh, w_hh_node) = maps.w_hh.into_parts();
    let (w_out, w_out_node) = maps.w_out.into_parts();
    let (b_out, b_out_node) = maps.b_out.into_parts();
    let (start, maps) = (DecodeStart { gz, hc0, seed, teacher }, DecoderMaps { w_in, w_hh, w_out, b_out });
    let nodes = [gz_node, hc0_node, seed_node, w_in_node, w_hh_node, w_out_node, b_out_node];
    match DecodeBackward.prepare::<C>(nodes).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            let (y, tape) = B::lstm_decode_taped(start, maps.clone(), force);
            prep.finish((maps, tape, force, depth), y)
        }
        OpsKind::UnTracked(prep) => prep.finish(B::lstm_decode(start, maps, force)),
    }
}

mod composed;
mod flex;

fn dims<const D: usize>(t: &impl burn::backend::TensorMetadata) -> [usize; D] {
    t.shape().dims::<D>()
}

#[cfg(test)]
mod tests;
