//! The products a training iteration is made of, timed on each backend: the throughput that
//! bounds `behave bench`'s iteration from below. A training iteration of the bench workload
//! (batch 100, full variant, 7 windows) does about 52 GFLOP of products (docs/PERFORMANCE.md
//! counts them); divided by the best throughput here, that is the fastest any kernel for the
//! gates could make it on this device.
//!
//! `cargo bench --bench matmul` (wgpu: the default adapter, e.g. Mesa's lavapipe with
//! `VK_DRIVER_FILES=…/lvp_icd.x86_64.json`; `BEHAVE_BENCH_BACKENDS=cpu` for the CPU only).

use std::time::Instant;

use behave::model::Backend;
use burn::tensor::{Distribution, Tensor};

/// (rows, inner, columns): the decoder's step ([r, z] and h → 4H at H = 512, as one product),
/// the encoder's step (25 + 256 → 4 · 256, its 7 windows batched: 700 rows), a square one.
const SHAPES: [(usize, usize, usize); 3] = [(100, 650, 2048), (700, 281, 1024), (1024, 1024, 1024)];

fn main() {
    let wanted = std::env::var("BEHAVE_BENCH_BACKENDS").unwrap_or_else(|_| "cpu,wgpu".into());
    for backend in [Backend::Cpu, Backend::Wgpu] {
        if !wanted.split(',').any(|w| w.trim() == backend.name()) {
            continue;
        }
        let device = match backend.device() {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{}: {e}", backend.name());
                continue;
            }
        };
        for (m, k, n) in SHAPES {
            let a = Tensor::<2>::random([m, k], Distribution::Uniform(-1.0, 1.0), &device);
            let b = Tensor::<2>::random([k, n], Distribution::Uniform(-1.0, 1.0), &device);
            // Warm-up: kernel compilation and autotuning.
            for _ in 0..5 {
                let _ = a.clone().matmul(b.clone()).into_data().as_slice::<f32>().map(|v| v[0]);
            }
            let reps = 10;
            let mut ms = Vec::with_capacity(reps);
            for r in 0..reps {
                // A new operand each time (nothing reused: the add is m·k flops, nothing beside
                // the product), and the whole product read back.
                let started = Instant::now();
                let c = (a.clone() + r as f32).matmul(b.clone()).into_data();
                // Reading the values is what waits for them.
                let values = c.as_slice::<f32>().expect("f32 values");
                ms.push(started.elapsed().as_secs_f64() * 1e3);
                assert!(values.len() == m * n && values.iter().all(|v| v.is_finite()));
            }
            ms.sort_by(f64::total_cmp);
            let median = ms[reps / 2];
            let gflop = 2.0 * (m * k * n) as f64 / 1e9;
            println!("{:>4} {m:>5}×{k:>4}×{n:>5}: median {median:8.2} ms, {:7.1} GFLOP/s", backend.name(), gflop / (median / 1e3));
        }
    }
}
