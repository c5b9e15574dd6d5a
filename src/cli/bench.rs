//! `behave bench`: the training and generation workload of the PyTorch reference.

use std::io::Write;

use anyhow::Result;

use crate::model::Backend;

use super::common::prefer_cpu_default;

pub(super) fn bench(backend: Backend, iters: usize, json: bool) -> Result<()> {
    prefer_cpu_default(backend);
    let device = backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let report = crate::model::bench::run(device, backend.name(), iters);
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &report)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "backend {} ({}, {} on {} threads, {}): train {:.1} ms/iteration (batch 100, {} iterations, warm-up {:.0} ms), generate {:.3} ms/step (burn on the device: {:.3}), peak RSS {:.0} MB",
            report.backend,
            report.engine.engine,
            report.engine.backend,
            report.engine.threads,
            report.engine.precision,
            report.train_ms_per_iter,
            report.iterations,
            report.warm_up_ms,
            report.generate_ms_per_step,
            report.generate_device_ms_per_step,
            report.peak_rss_mb
        )?;
    }
    Ok(())
}
