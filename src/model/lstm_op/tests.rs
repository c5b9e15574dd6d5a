//! The op against its references, on every backend here.

use super::flex::flex_values;
use super::*;
use crate::model::kernels;
use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::tensor::Device;

/// Cube's decoder window (the trait's default bodies) on Flex equals the CPU kernels.
#[test]
fn the_composed_decoder_window_equals_the_cpu_kernels() {
    use burn::tensor::Distribution;
    let dev = Device::flex();
    // (T steps, B rows, H units, R pose values, a seed of D poses): odd sizes, with the seed's motion.
    for size in [(5, 3, 7, 4, 1), (4, 5, 9, 3, 3), (3, 2, 33, 5, 4)] {
        let (steps, b, h, r, depth) = size;
        let pin = if depth > 1 { 2 * r } else { r };
        let f2 = |dims: [usize; 2]| flex_of(Tensor::<2>::random(dims, Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
        let f3 = |dims: [usize; 3]| flex_of(Tensor::<3>::random(dims, Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
        let (gz, hc0, seed, teacher) = (f2([b, 4 * h]), f2([b, 2 * h]), f3([b, depth, r]), f3([b, steps, r]));
        let (w_in, w_hh, w_out) = (f2([pin, 4 * h]), f2([h, 4 * h]), f2([h, r]));
        let b_out = flex_of(Tensor::<1>::random([r], Distribution::Uniform(-0.5, 0.5), &dev).into_dispatch());
        let dy = f3([b, steps, r]);
        let force = 0b10;
        let start = DecodeStart { gz, hc0, seed, teacher };
        let maps = DecoderMaps { w_in, w_hh, w_out, b_out };
        let (fast_y, fast_tape) = <Flex as LstmOps>::lstm_decode_taped(start.clone(), maps.clone(), force);
        let (y, tape) = composed::decode::<Flex>(cell_of::<Flex>(), start, maps.clone(), force);
        let close = |a: &FlexTensor, b: &FlexTensor, what: &str| {
            let (a, b) = (flex_values(a), flex_values(b));
            assert_eq!(a.len(), b.len(), "{what}");
            let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
            let diff = a.iter().zip(b.iter()).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
            assert!(diff / scale < 1e-5, "{what} {size:?}: {}", diff / scale);
        };
        close(&fast_y, &y, "y");
        for (what, a, b) in
            [("p", &fast_tape.p, &tape.p), ("act", &fast_tape.act, &tape.act), ("h", &fast_tape.h, &tape.h), ("c", &fast_tape.c, &tape.c)]
        {
            close(a, b, what);
        }
        let fast = <Flex as LstmOps>::lstm_decode_backward(maps.clone(), fast_tape, dy.clone(), force, depth);
        let slow = composed::decode_backward::<Flex>(cell_of::<Flex>(), maps, tape, dy, force, depth);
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
        let slow = composed::forward::<Flex>(cell_of::<Flex>(), gx, hc0, w.clone());
        let close = |a: &FlexTensor, b: &FlexTensor, what: &str| {
            let (a, b) = (flex_values(a), flex_values(b));
            assert_eq!(a.len(), b.len(), "{what}");
            let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
            let diff = a.iter().zip(b.iter()).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
            assert!(diff / scale < 1e-5, "{what} ({t}, {b:?}, {h}): {}", diff / scale);
        };
        close(&fast.0, &slow.0, "hc");
        close(&fast.1.act, &slow.1.act, "act");
        close(&fast.1.h_prev, &slow.1.h_prev, "h_prev");
        close(&fast.1.c, &slow.1.c, "c");
        let fast = <Flex as LstmOps>::lstm_recurrence_backward(w.clone(), fast.1, dhc.clone());
        let slow = composed::backward::<Flex>(cell_of::<Flex>(), w, slow.1, dhc);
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
