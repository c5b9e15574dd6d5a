//! The op on Flex (the CPU): our own kernels ([`super::kernels`]) on the tensors' raw values.

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;

use super::{DecodeStart, DecodeTape, DecoderMaps, LstmOps, RecurrenceTape, dims};
use crate::model::kernels;
use burn::tensor::TensorData;

/// The values of a Flex tensor, row-major.
pub(super) fn flex_values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(v) => std::borrow::Cow::Borrowed(v),
        None => std::borrow::Cow::Owned(t.to_contiguous().as_slice::<f32>().expect("a contiguous f32 tensor").to_vec()),
    }
}

pub(super) fn flex_tensor(values: Vec<f32>, shape: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape.to_vec()))
}

/// The packed forms of the hidden maps in use, newest first, each with the storage it was
/// packed from. A decoder runs the op once a step with the same weight: packing it once per
/// weight, not per step, is what made the products fast (see [`crate::model::kernels::panels`]).
/// Holding the storage keeps its address from being reused for other values while cached, and Flex
/// never writes into shared storage (copy on write), so a hit is always the same values.
/// Four: an iteration uses the encoder's, the decoder's and the discriminator's map before
/// and after its update.
pub(super) fn step_weight(w: &FlexTensor, hidden: usize) -> std::sync::Arc<kernels::StepWeight> {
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

    fn lstm_recurrence_taped(gx: FlexTensor, hc0: FlexTensor, w: FlexTensor) -> (FlexTensor, RecurrenceTape<Self>) {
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
        (flex_tensor(hc, &[b, 2 * h]), recurrence_tape(tape, (t, b, h)))
    }

    fn lstm_recurrence_backward(w: FlexTensor, tape: RecurrenceTape<Self>, dhc: FlexTensor) -> (FlexTensor, FlexTensor, FlexTensor) {
        let [t, b, g4] = dims::<3>(&tape.act);
        let h = g4 / 4;
        let (dgx, dhc0, dw) = kernels::recurrence_backward(
            &step_weight(&w, h),
            &flex_values(&tape.act),
            &flex_values(&tape.h_prev),
            &flex_values(&tape.c),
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
    ) -> (FlexTensor, RecurrenceTape<Self>) {
        let ([t, b, d], h) = (dims::<3>(&x), dims::<2>(&w_hh)[0]);
        let (x, w_in, b_in) = (flex_values(&x), flex_values(&w_in), flex_values(&b_in));
        let input = kernels::GateInput::Project { x: &x, w_in: &w_in, b_in: &b_in, d };
        let mut tape = kernels::Tape::new(t, b, h);
        let hc = kernels::recurrence_forward(input, &flex_values(&hc0), &step_weight(&w_hh, h), (t, b, h), Some(&mut tape));
        (flex_tensor(hc, &[b, 2 * h]), recurrence_tape(tape, (t, b, h)))
    }

    fn lstm_sequence_backward(
        x: FlexTensor,
        w_in: FlexTensor,
        w_hh: FlexTensor,
        tape: RecurrenceTape<Self>,
        dhc: FlexTensor,
        need_dx: bool,
    ) -> Vec<FlexTensor> {
        let [t, b, g4] = dims::<3>(&tape.act);
        let (h, d) = (g4 / 4, dims::<3>(&x)[2]);
        let (dgx, dhc0, dw_hh) = kernels::recurrence_backward(
            &step_weight(&w_hh, h),
            &flex_values(&tape.act),
            &flex_values(&tape.h_prev),
            &flex_values(&tape.c),
            &flex_values(&dhc),
            (t, b, h),
        );
        let (dx, dw_in, db_in) = kernels::projection_backward(&flex_values(&x), &flex_values(&w_in), &dgx, (t * b, d, g4), need_dx);
        let dx = if need_dx { flex_tensor(dx, &[t, b, d]) } else { flex_tensor(vec![0.0; t * b * d], &[t, b, d]) };
        vec![dx, flex_tensor(dw_in, &[d, g4]), flex_tensor(db_in, &[g4]), flex_tensor(dhc0, &[b, 2 * h]), flex_tensor(dw_hh, &[h, g4])]
    }

    fn lstm_decode(start: DecodeStart<Self>, maps: DecoderMaps<Self>, force: u64) -> FlexTensor {
        decode(start, maps, force, false).0
    }

    fn lstm_decode_taped(start: DecodeStart<Self>, maps: DecoderMaps<Self>, force: u64) -> (FlexTensor, DecodeTape<Self>) {
        let (y, tape) = decode(start, maps, force, true);
        (y, tape.expect("a tape"))
    }

    fn lstm_decode_backward(maps: DecoderMaps<Self>, tape: DecodeTape<Self>, dy: FlexTensor, force: u64, depth: usize) -> Vec<FlexTensor> {
        let [steps, rows, _] = dims::<3>(&tape.p);
        let [hidden, robot] = dims::<2>(&maps.w_out);
        let shape = kernels::DecodeShape { steps, rows, hidden, robot, depth };
        let (w_in, w_out) = (flex_values(&maps.w_in), flex_values(&maps.w_out));
        let weights = kernels::DecodeWeights { w_in: &w_in, w_hh: &step_weight(&maps.w_hh, hidden), w_out: &w_out, b_out: &[] };
        let (p, act, h, c) = (flex_values(&tape.p), flex_values(&tape.act), flex_values(&tape.h), flex_values(&tape.c));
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

/// A recurrence's tape of T steps, B rows and H units as tensors.
fn recurrence_tape(tape: kernels::Tape, (t, b, h): (usize, usize, usize)) -> RecurrenceTape<Flex> {
    RecurrenceTape {
        act: flex_tensor(tape.act, &[t, b, 4 * h]),
        h_prev: flex_tensor(tape.h_prev, &[t, b, h]),
        c: flex_tensor(tape.c, &[t + 1, b, h]),
    }
}

/// One decoder window on the CPU kernels: y [B, T, R], and the tape when `taped`.
fn decode(start: DecodeStart<Flex>, maps: DecoderMaps<Flex>, force: u64, taped: bool) -> (FlexTensor, Option<DecodeTape<Flex>>) {
    let shape = decode_shape(&start.seed, &start.teacher, &maps.w_hh);
    let (w_in, w_out, b_out) = (flex_values(&maps.w_in), flex_values(&maps.w_out), flex_values(&maps.b_out));
    let weights = kernels::DecodeWeights { w_in: &w_in, w_hh: &step_weight(&maps.w_hh, shape.hidden), w_out: &w_out, b_out: &b_out };
    let (gz, hc0, seed, teacher) = (flex_values(&start.gz), flex_values(&start.hc0), flex_values(&start.seed), flex_values(&start.teacher));
    let inputs = kernels::DecodeInputs { gz: &gz, hc0: &hc0, seed: &seed, teacher: &teacher };
    let mut tape = taped.then(|| kernels::DecodeTape::new(shape));
    let y = kernels::decode_forward(inputs, force, &weights, shape, tape.as_mut());
    let (t, b, h) = (shape.steps, shape.rows, shape.hidden);
    let tape = tape.map(|tape| DecodeTape {
        p: flex_tensor(tape.p, &[t, b, shape.pose_input()]),
        act: flex_tensor(tape.act, &[t, b, 4 * h]),
        h: flex_tensor(tape.h, &[t + 1, b, h]),
        c: flex_tensor(tape.c, &[t + 1, b, h]),
    });
    (flex_tensor(y, &[b, t, shape.robot]), tape)
}

/// The sizes of a decoder window from its seed [B, D, R], teacher [B, T, R] and w_hh [H, 4H].
pub(super) fn decode_shape(seed: &FlexTensor, teacher: &FlexTensor, w_hh: &FlexTensor) -> kernels::DecodeShape {
    let [rows, depth, robot] = dims::<3>(seed);
    let steps = dims::<3>(teacher)[1];
    kernels::DecodeShape { steps, rows, hidden: dims::<2>(w_hh)[0], robot, depth }
}
