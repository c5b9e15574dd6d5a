//! The pieces of a training step, timed: the fused LSTM op (recurrence and decoder window,
//! forward and backward) at the paper's shapes, a whole generator rollout, and the recurrent
//! products on our panel kernels against `gemm`. These were `#[ignore]`d "tests"; a timing is
//! not a check, so they live here (docs/PERFORMANCE.md quotes them).
//!
//! `cargo bench --bench ops` (release profile; `BEHAVE_BENCH_REPS` products a shape, default 100).

use std::time::Instant;

use behave::model::lstm_op::{DecodeArgs, decode_window, recurrence};
use behave::model::network::Generator;
use behave::model::{ModelConfig, Variant};
use burn::tensor::{Device, Distribution, Tensor};

/// Runs `f` once to warm up, then three times; prints the mean.
fn time(label: &str, f: impl Fn()) {
    f();
    let t = Instant::now();
    for _ in 0..3 {
        f();
    }
    println!("{label}: {:.1} ms", t.elapsed().as_secs_f64() * 1000.0 / 3.0);
}

fn main() {
    let reps = std::env::var("BEHAVE_BENCH_REPS").ok().and_then(|r| r.parse().ok()).unwrap_or(100);
    for p in behave::model::bench::time_products(reps) {
        let (m, k, n) = p.shape;
        let g = (m * n * k) as f64 / 1e6;
        println!(
            "x·W {m}x{k}x{n}: panels ({}) {:.3} ms ({:.0} GFMA/s), gemm {:.3} ms ({:.0} GFMA/s)",
            p.kernel,
            p.panels_ms,
            g / p.panels_ms,
            p.gemm_ms,
            g / p.gemm_ms
        );
    }

    let ad = Device::flex().autodiff();
    // (steps, rows, units, repetitions): the encoder's 7 windows batched, the decoder's 35
    // steps one at a time, the discriminator's real and generated halves.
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

    // The decoder's 35 steps as 7 windows of 5 (the rollout's), fused.
    let u = Distribution::Uniform(-0.5, 0.5);
    let (b, h, r) = (100, 512, 10);
    let gz = Tensor::<2>::random([b, 4 * h], u, &ad);
    let hc0 = Tensor::<2>::random([b, 2 * h], u, &ad);
    let seed = Tensor::<3>::random([b, 1, r], u, &ad);
    let teacher = Tensor::<3>::random([b, 5, r], u, &ad);
    let ws: Vec<Tensor<2>> = [[r, 4 * h], [h, 4 * h], [h, r]]
        .into_iter()
        .map(|d| Tensor::<2>::random(d, Distribution::Uniform(-0.05, 0.05), &ad).require_grad())
        .collect();
    let b_out = Tensor::<1>::random([r], u, &ad).require_grad();
    time("decode window fwd+bwd 5x100x512 x7", || {
        for _ in 0..7 {
            let (w_in, w_hh, w_out) = (ws[0].clone(), ws[1].clone(), ws[2].clone());
            let args = DecodeArgs {
                gz: gz.clone().require_grad(),
                hc0: hc0.clone().require_grad(),
                seed: seed.clone().require_grad(),
                teacher: teacher.clone(),
                w_in,
                w_hh,
                w_out,
                b_out: b_out.clone(),
            };
            let y = decode_window(args, 0b1010);
            let g = y.sum().backward();
            let _ = ws[1].grad(&g).unwrap().into_data();
        }
    });

    // A whole rollout of the generator (7 windows, teacher forcing on the first and third).
    let c = ModelConfig::paper(Variant::Full);
    let g = Generator::new(&c, &ad);
    let users = Tensor::<3>::random([100, c.rollout_user_frames(), c.user_dim], Distribution::Uniform(0.0, 1.0), &ad);
    let seed = Tensor::<3>::random([100, 1, c.robot_dim], Distribution::Uniform(0.0, 1.0), &ad);
    let target = Tensor::<3>::random([100, 5, c.robot_dim], Distribution::Uniform(0.0, 1.0), &ad);
    time("rollout fwd", || {
        let (a, b) = g.rollout(&c, users.clone(), seed.clone(), &target, &[true, false, true, false], None);
        let _ = (a.sum() + b.sum()).into_data();
    });
    time("rollout fwd+bwd", || {
        let (a, b) = g.rollout(&c, users.clone(), seed.clone(), &target, &[true, false, true, false], None);
        let grads = (a.sum() + b.sum()).backward();
        let _ = g.decoder.out.weight.grad(&grads).unwrap().into_data();
    });
}
