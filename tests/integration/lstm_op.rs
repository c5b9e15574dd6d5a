//! The LSTM op (`behave::model::lstm_op`) against references written here in plain burn `Tensor`
//! ops under burn's own autodiff — the recurrence, the whole sequence, one cell step and the
//! decoder's window — in values and every input's gradient: on the CPU (Flex, our kernels) at
//! odd sizes and the paper's, and on wgpu (Cube's kernels and default bodies, through fusion).
//! The references live in the tests, not in the library: nothing else runs them.

use behave::model::lstm_op::{DecodeArgs, cell, cell_backward, decode_window, recurrence, sequence};
use behave::rng::Rng;
use burn::tensor::{Device, Tensor, TensorData};

use crate::support;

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

/// The fused LSTM op on wgpu (Cube, through burn's fusion) equals the same recurrence in plain
/// burn ops, in values and in every input's gradient, at odd sizes and the paper's decoder step
/// (1 step of 100 windows, 512 units). The paper's encoder (15, 100, 256) and discriminator
/// (5, 100, 512) shapes are checked where the same code runs in a second — Cube's default bodies
/// on Flex (`lstm_op::tests`) — and Cube's own kernels at every paper width on wgpu
/// (`the_cell_kernels_on_wgpu_equal_plain_burn_ops`); here they took 3 of CI's minutes.
#[test]
fn the_fused_lstm_op_on_wgpu_equals_plain_burn_ops() {
    let Some(device) = support::wgpu() else { return };
    for (i, size) in [(1, 1, 1), (3, 5, 7), (1, 100, 512)].into_iter().enumerate() {
        let a = agreement(&device, size, 21 + i as u64);
        assert!(a.worst() < 1e-4, "{size:?}: {a:?}");
    }
}

/// The fused decoder window on wgpu (Cube: the trait's default bodies in burn's ops) equals the
/// step-by-step composition in plain burn ops, in its output and every input's gradient, at odd
/// sizes and with the seed's motion. (The paper's window is checked on Flex, where the same
/// comparison takes a second; on lavapipe it took minutes, and the recurrence test above
/// already runs the paper's decoder shapes through Cube's code.)
#[test]
fn the_fused_decoder_window_on_wgpu_equals_plain_burn_ops() {
    let Some(device) = support::wgpu() else { return };
    for (i, size) in [DECODE_SIZES[1], DECODE_SIZES[2], DECODE_SIZES[3]].into_iter().enumerate() {
        let worst = decode_agreement(&device, size, 0b0101, 41 + i as u64);
        assert!(worst < 1e-4, "{size:?}: {worst}");
    }
}

/// Cube's own cell kernels (one launch for a step's gates forward, one back) on wgpu equal the
/// step in plain burn ops, at odd sizes and the paper's (100 rows of 256, 512, 1,024 units).
#[test]
fn the_cell_kernels_on_wgpu_equal_plain_burn_ops() {
    let Some(device) = support::wgpu() else { return };
    for (i, size) in CELL_SIZES.into_iter().enumerate() {
        let worst = cell_agreement(&device, size, 81 + i as u64);
        assert!(worst < 1e-4, "{size:?}: {worst}");
    }
}

/// The whole-sequence op (input map inside) on wgpu equals the composition in plain burn ops.
#[test]
fn the_fused_sequence_on_wgpu_equals_plain_burn_ops() {
    let Some(device) = support::wgpu() else { return };
    for (i, size) in [(3, 5, 7, 2), (4, 3, 33, 10)].into_iter().enumerate() {
        let worst = sequence_agreement(&device, size, 61 + i as u64);
        assert!(worst < 1e-4, "{size:?}: {worst}");
    }
}

/// The recurrence in plain burn `Tensor` ops (slices, matmul, σ, tanh) under burn's own
/// autodiff: what [`recurrence`] must equal.
fn plain_recurrence(gx: Tensor<3>, hc0: Tensor<2>, w: Tensor<2>) -> Tensor<2> {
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
fn plain_sequence(x: Tensor<3>, w_in: Tensor<2>, b_in: Tensor<1>, hc0: Tensor<2>, w_hh: Tensor<2>) -> Tensor<2> {
    let gx = x.matmul(w_in.unsqueeze_dim(0)) + b_in.unsqueeze_dim::<2>(0).unsqueeze_dim(0);
    plain_recurrence(gx, hc0, w_hh)
}

/// How far [`sequence`] is from [`plain_sequence`] for T steps of B rows, H units and D input
/// values: the largest relative error over the last state and the gradients of Σ r ⊙ hc_T on
/// x, w_in, b_in, hc0 and w_hh.
fn sequence_agreement(device: &burn::tensor::Device, (t, b, h, d): (usize, usize, usize, usize), seed: u64) -> f64 {
    let ad = device.clone().autodiff();
    let mut rng = Rng::new(seed);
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
fn plain_decode(args: DecodeArgs, force: u64) -> Tensor<3> {
    let DecodeArgs { gz, hc0, seed, teacher, w_in, w_hh, w_out, b_out } = args;
    let [b, depth, r] = seed.dims();
    let [_, steps, _] = teacher.dims();
    let h = w_hh.dims()[0];
    let pose = |t: &Tensor<3>, s: usize| t.clone().slice([0..b, s..s + 1, 0..r]).reshape([b, r]);
    let mut fed: Vec<Tensor<2>> = (0..depth).map(|i| pose(&seed, i)).collect();
    let mut state = hc0;
    let mut ys = Vec::new();
    for s in 0..steps {
        let newest = fed[s + depth - 1].clone();
        let p = if depth > 1 {
            let velocity = (newest.clone() - fed[s].clone()).mul_scalar(10.0 / (depth - 1) as f32);
            Tensor::cat(vec![newest, velocity], 1)
        } else {
            newest
        };
        let gx = gz.clone() + p.matmul(w_in.clone());
        state = plain_recurrence(gx.unsqueeze_dim(0), state, w_hh.clone());
        let y = state.clone().slice([0..b, 0..h]).matmul(w_out.clone()) + b_out.clone().unsqueeze_dim(0);
        fed.push(if s + 1 < steps && s < 64 && force >> s & 1 == 1 { pose(&teacher, s) } else { y.clone() });
        ys.push(y);
    }
    Tensor::stack(ys, 1)
}

/// The sizes of a decoder window to compare: T steps, B rows, H units, R pose values, a seed
/// of D poses.
#[derive(Clone, Copy, Debug)]
struct DecodeSize {
    steps: usize,
    rows: usize,
    hidden: usize,
    robot: usize,
    depth: usize,
}

/// How far [`decode_window`] is from [`plain_decode`] on random inputs of one size with the
/// teacher forcing `force`: the largest relative error over the output and the gradients of
/// Σ r ⊙ y on gz, hc0, the seed and the four weights.
fn decode_agreement(device: &burn::tensor::Device, size: DecodeSize, force: u64, seed: u64) -> f64 {
    let DecodeSize { steps, rows: b, hidden: h, robot: r, depth } = size;
    let ad = device.clone().autodiff();
    let mut rng = Rng::new(seed);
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
    let run = |f: fn(DecodeArgs, u64) -> Tensor<3>| {
        let leaf2 = |t: &Tensor<2>| t.clone().detach().require_grad();
        let args = DecodeArgs {
            gz: leaf2(&gz),
            hc0: leaf2(&hc0),
            seed: pose_seed.clone().detach().require_grad(),
            teacher: teacher.clone(),
            w_in: leaf2(&w_in),
            w_hh: leaf2(&w_hh),
            w_out: leaf2(&w_out),
            b_out: b_out.clone().detach().require_grad(),
        };
        let y = f(args.clone(), force);
        let grads = (y.clone() * weight.clone()).sum().backward();
        let g2 = |t: &Tensor<2>| t.grad(&grads).expect("a gradient").into_data();
        (
            vec![
                y.inner().into_data(),
                g2(&args.gz),
                g2(&args.hc0),
                args.seed.grad(&grads).expect("a gradient on the seed").into_data(),
                g2(&args.w_in),
                g2(&args.w_hh),
                g2(&args.w_out),
            ],
            args.b_out.grad(&grads).expect("a gradient on b_out").into_data(),
        )
    };
    let (fused, fused_b) = run(decode_window);
    let (plain, plain_b) = run(plain_decode);
    fused.iter().zip(&plain).map(|(a, b)| relative_error_data(a, b)).fold(relative_error_data(&fused_b, &plain_b), f64::max)
}

/// Sizes of decoder windows: a single unit and step, odd ones, a seed with its motion, and the
/// paper's window (5 steps of 100 rows, 512 units, 10 pose values) with and without it.
const DECODE_SIZES: [DecodeSize; 6] = [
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
struct Agreement {
    value: f64,
    grad_gx: f64,
    grad_hc0: f64,
    grad_w: f64,
}

impl Agreement {
    fn worst(&self) -> f64 {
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
fn uniform<const D: usize>(rng: &mut Rng, dims: [usize; D], (lo, hi): (f64, f64), device: &burn::tensor::Device) -> Tensor<D> {
    let values: Vec<f32> = (0..dims.iter().product::<usize>()).map(|_| rng.uniform(lo, hi) as f32).collect();
    Tensor::from_data(TensorData::new(values, dims), device)
}

/// (B, H) of the cell checks: odd sizes, and the paper's 100 rows of the encoder's 256, the
/// discriminator's 512 and the decoder's 1,024 units.
const CELL_SIZES: [(usize, usize); 5] = [(1, 1), (3, 7), (100, 256), (100, 512), (100, 1024)];

/// How far one step of [`cell`] and [`cell_backward`] on `device` (no autodiff: the
/// backend's own implementation, Cube's kernels on wgpu) is from the same step in plain burn
/// ops under burn's autodiff, for B rows and H units: the largest relative error over the
/// activations, h_t, c_t and the gradients of Σ (r_h ⊙ h_t + r_c ⊙ c_t) on the pre-activation
/// gates and on c_{t−1}.
fn cell_agreement(device: &burn::tensor::Device, (b, h): (usize, usize), seed: u64) -> f64 {
    use burn::tensor::activation::{sigmoid, tanh};
    let mut rng = Rng::new(seed);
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
fn agreement(device: &burn::tensor::Device, (t, b, h): (usize, usize, usize), seed: u64) -> Agreement {
    let ad = device.clone().autodiff();
    let mut rng = Rng::new(seed);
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
