//! After each frame, what the command line asked for ([`super::hooks::Hooks`]): the sample and
//! frame to show once loaded, the screenshot, the frame-time measurement.

use super::Workbench;
use super::command::Command;
use eframe::egui;

impl Workbench {
    /// After the frame: the screenshot waits until everything is loaded and a few frames
    /// have settled.
    pub(super) fn screenshot_step(&mut self, ui: &egui::Ui) {
        self.hooks.frames_drawn += 1;
        if self.hooks.screenshot.is_none() {
            return;
        }
        if !self.is_ready() {
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(50));
        } else if !self.hooks.screenshot_requested && self.hooks.frames_drawn > 5 {
            let send = self.jobs.sender(super::jobs::Msg::Screenshot);
            ui.ctx().request_screenshot(send);
            self.hooks.screenshot_requested = true;
        }
    }

    /// `--measure`: once ready (and, with training, 20 s into the run) play the sample and
    /// record the interval between frames and eframe's CPU time per frame.
    pub(super) fn measure_step(&mut self, ui: &egui::Ui, frame: &eframe::Frame) {
        if self.hooks.measure.is_none() {
            return;
        }
        ui.ctx().request_repaint();
        if !self.is_ready() || self.state.baselines.is_none() && !self.jobs.skips_baselines() {
            return;
        }
        let Some(m) = self.hooks.measure.as_mut() else { return };
        let now = std::time::Instant::now();
        let Some(started) = m.started else {
            m.started = Some(now);
            if m.while_training {
                self.queue.push(Command::StartTraining(self.panels.training.request()));
            }
            return;
        };
        let warm_up = if m.while_training { 20.0 } else { 1.0 };
        if now.duration_since(started).as_secs_f64() < warm_up {
            return;
        }
        if !self.state.playback.playing {
            self.queue.extend([Command::SetLooping(true), Command::Play]);
        }
        let (training, viewport) = (&mut self.state.training, &self.panels.viewport);
        if m.training_from.is_none() {
            m.training_from = Some((training.batches.len(), now));
            m.renders_from = viewport.renders;
        }
        if let Some(last) = m.last {
            m.intervals_ms.push(now.duration_since(last).as_secs_f64() * 1e3);
            m.cpu_ms.push(frame.info().cpu_usage.unwrap_or(0.0) as f64 * 1e3);
        }
        m.last = Some(now);
        if m.intervals_ms.len() < m.frames {
            return;
        }
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2], v[(v.len() * 9 / 10).min(v.len() - 1)])
        };
        let (median, p90) = stats(&mut m.intervals_ms);
        let (cpu, cpu90) = stats(&mut m.cpu_ms);
        let (vp_median, _) = stats(&mut viewport.render_ms.iter().copied().collect());
        println!(
            "{}: {} frames, interval median {median:.1} ms (p90 {p90:.1}), eframe CPU per frame median {cpu:.1} ms (p90 {cpu90:.1}), viewport submission median {vp_median:.2} ms",
            if m.while_training { "while training" } else { "playing" },
            m.intervals_ms.len()
        );
        println!(
            "viewport: {:.2} offscreen renders per frame at {:?} px",
            (viewport.renders - m.renders_from) as f64 / (m.intervals_ms.len() + 1) as f64,
            viewport.size()
        );
        if let (true, Some((from, at))) = (m.while_training, m.training_from) {
            let steps = training.batches.len() - from;
            let seconds = now.duration_since(at).as_secs_f64();
            println!("training meanwhile: {steps} batches in {seconds:.1} s ({:.2} per second)", steps as f64 / seconds);
        }
        training.cancel();
        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        self.hooks.measure = None;
    }
}
