//! Whole UI frames of the workbench (egui pass with the 3D viewport and the plots, then egui's
//! wgpu render of the window), driven by egui_kittest on whatever adapter it picks (lavapipe on
//! a machine without a GPU): while playing a sample, then while training runs in the
//! background. `cargo bench --bench workbench`; prints medians in ms.

use std::time::{Duration, Instant};

use behave::app::{Startup, Workbench};
use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

/// Median and p90 of whole frames, and the median of the egui pass alone (ms).
fn frames(h: &mut Harness<'static, Workbench>, n: usize) -> (f64, f64, f64) {
    let mut pass = Vec::with_capacity(n);
    let mut t: Vec<f64> = (0..n)
        .map(|_| {
            let s = Instant::now();
            h.step();
            pass.push(s.elapsed().as_secs_f64() * 1e3);
            h.render().expect("render");
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    pass.sort_by(f64::total_cmp);
    (t[n / 2], t[n * 9 / 10], pass[n / 2])
}

fn main() {
    let frames_n: usize = std::env::var("BEHAVE_BENCH_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    let size: Vec<f32> =
        std::env::var("BEHAVE_BENCH_SIZE").unwrap_or_else(|_| "1600x1000".into()).split('x').filter_map(|v| v.parse().ok()).collect();
    let (width, height) = (size.first().copied().unwrap_or(1600.0), size.get(1).copied().unwrap_or(1000.0));
    let mut h = Harness::builder().with_size(egui::vec2(width, height)).wgpu().build_eframe(|cc| Workbench::new(cc, Startup::default()));
    let started = Instant::now();
    // Everything loaded, including the baselines (their thread would take a core).
    while !(h.state().is_ready() && h.state().state.evaluation.is_some() && h.state().state.baselines.is_some()) {
        assert!(started.elapsed() < Duration::from_secs(300), "not ready: {:?}", h.state().state.messages);
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.get_by_label("Play").click();
    h.step();
    let (median, p90, pass) = frames(&mut h, frames_n);
    let viewport: Vec<f64> = {
        let mut v: Vec<f64> = h.state().viewport().render_ms.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        v
    };
    println!(
        "ui frame while playing ({width}×{height}): median {median:.1} ms, p90 {p90:.1} ms over {frames_n} frames (egui pass alone: median {pass:.1} ms)"
    );
    println!("  of which the viewport's render submission: median {:.1} ms", viewport[viewport.len() / 2]);

    h.get_by_label("Training").click();
    h.step();
    h.get_by_label("Start training").click();
    h.step();
    // Let the training thread get going (first batches, wgpu warm-up).
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_secs(20) {
        h.step();
    }
    let (median, p90, pass) = frames(&mut h, frames_n);
    println!(
        "ui frame while training in the background: median {median:.1} ms, p90 {p90:.1} ms over {frames_n} frames (egui pass alone: median {pass:.1} ms)"
    );
    h.get_by_label("Cancel training").click();
    h.step();
}
