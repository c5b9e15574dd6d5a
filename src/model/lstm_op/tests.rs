//! The op against its references, on every backend here.

use super::flex::flex_values;
use super::*;
use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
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
