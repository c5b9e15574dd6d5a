//! Playback of a sample at the model's 10 Hz: play/pause, step, speed, loop, scrubbing, and
//! the timeline widget with the key-pose markers of B_gt and B_gen.

use eframe::egui;

use crate::data::extraction::MODEL_HZ;

/// Where playback is. `time` is in frames (fractional while playing); the shown frame is its
/// floor.
#[derive(Clone, Debug, PartialEq)]
pub struct Playback {
    pub time: f64,
    pub frames: usize,
    pub playing: bool,
    pub speed: f64,
    pub looping: bool,
}

pub const SPEEDS: [f64; 6] = [0.1, 0.25, 0.5, 1.0, 2.0, 4.0];

impl Playback {
    pub fn new(frames: usize, speed: f64, looping: bool) -> Playback {
        Playback { time: 0.0, frames, playing: false, speed, looping }
    }

    pub fn frame(&self) -> usize {
        (self.time.max(0.0) as usize).min(self.frames.saturating_sub(1))
    }

    pub fn seconds(&self) -> f64 {
        self.frame() as f64 / MODEL_HZ as f64
    }

    fn last(&self) -> f64 {
        self.frames.saturating_sub(1) as f64
    }

    /// Advances by `dt` seconds of wall time while playing; at the end it loops or stops.
    pub fn advance(&mut self, dt: f64) {
        if !self.playing || self.frames < 2 {
            return;
        }
        self.time += dt.max(0.0) * self.speed * MODEL_HZ as f64;
        if self.time > self.last() + 0.999 {
            if self.looping {
                self.time %= self.frames as f64;
            } else {
                self.time = self.last();
                self.playing = false;
            }
        }
    }

    pub fn toggle(&mut self) {
        if !self.playing && self.frame() + 1 >= self.frames && !self.looping {
            self.time = 0.0;
        }
        self.playing = !self.playing;
    }

    /// Moves by `by` whole frames (pauses).
    pub fn step(&mut self, by: i64) {
        self.playing = false;
        let f = (self.frame() as i64 + by).clamp(0, self.last() as i64);
        self.time = f as f64;
    }

    pub fn seek(&mut self, frame: usize) {
        self.time = frame.min(self.frames.saturating_sub(1)) as f64;
    }

    pub fn home(&mut self) {
        self.playing = false;
        self.seek(0);
    }

    pub fn end(&mut self) {
        self.playing = false;
        self.time = self.last();
    }
}

/// Key-pose markers drawn on the timeline.
pub struct Markers {
    pub ground_truth: Option<usize>,
    pub generated: Option<usize>,
    /// Annotated or highlighted ranges (frames), drawn under the track.
    pub ranges: Vec<(usize, usize, egui::Color32)>,
}

/// The scrub bar: a track with the key-pose markers and annotated ranges; drag or click to
/// seek, shift-drag to mark a range. Returns the frame to seek to, and a range just marked.
pub fn scrub_bar(ui: &mut egui::Ui, p: &Playback, markers: &Markers) -> (Option<usize>, Option<(usize, usize)>) {
    let width = ui.available_width();
    let (rect, response) = ui.allocate_exact_size(egui::vec2(width, 30.0), egui::Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals();
    let track = rect.shrink2(egui::vec2(6.0, 11.0));
    painter.rect_filled(track, 3.0, visuals.extreme_bg_color);
    let n = p.frames.max(2) - 1;
    let x_of = |f: usize| track.left() + track.width() * f as f32 / n as f32;
    for &(a, b, color) in &markers.ranges {
        let r = egui::Rect::from_x_y_ranges(x_of(a)..=x_of(b.max(a)), track.y_range());
        painter.rect_filled(r, 2.0, color);
    }
    // Ticks every second.
    for s in (0..p.frames).step_by(MODEL_HZ) {
        painter.line_segment(
            [egui::pos2(x_of(s), track.bottom()), egui::pos2(x_of(s), track.bottom() + 4.0)],
            (1.0, visuals.weak_text_color()),
        );
    }
    let marker = |f: usize, color: egui::Color32, top: bool| {
        let x = x_of(f);
        let (y0, y1) = if top { (rect.top(), track.center().y) } else { (track.center().y, rect.bottom()) };
        painter.line_segment([egui::pos2(x, y0), egui::pos2(x, y1)], (3.0, color));
    };
    if let Some(k) = markers.ground_truth {
        marker(k, GT_MARKER, false);
    }
    if let Some(k) = markers.generated {
        marker(k, GEN_MARKER, true);
    }
    let cursor = x_of(p.frame());
    painter.circle_filled(egui::pos2(cursor, track.center().y), 6.0, visuals.strong_text_color());
    let mut seek = None;
    let mut range = None;
    let frame_at = |x: f32| (((x - track.left()) / track.width()).clamp(0.0, 1.0) * n as f32).round() as usize;
    let shift = ui.input(|i| i.modifiers.shift);
    let id = response.id.with("range start");
    if shift
        && response.drag_started()
        && let Some(pos) = response.interact_pointer_pos()
    {
        ui.data_mut(|d| d.insert_temp(id, frame_at(pos.x)));
    }
    let start: Option<usize> = ui.data(|d| d.get_temp(id));
    if let (Some(s), Some(pos)) = (start, response.interact_pointer_pos()) {
        let e = frame_at(pos.x);
        let r = egui::Rect::from_x_y_ranges(x_of(s.min(e))..=x_of(s.max(e)), track.y_range());
        painter.rect_stroke(r, 2.0, (1.5, egui::Color32::from_rgb(220, 90, 220)), egui::StrokeKind::Outside);
        if response.drag_stopped() {
            range = Some((s.min(e), s.max(e)));
            ui.data_mut(|d| d.remove::<usize>(id));
        }
    } else if let Some(pos) = response.interact_pointer_pos()
        && (response.dragged() || response.clicked())
    {
        seek = Some(frame_at(pos.x));
    }
    response.on_hover_text("Drag to scrub, shift-drag to mark a range for an annotation. Markers: key pose of the ground truth (below, grey) and of the generated behaviour (above, orange); annotated ranges in purple, suggested failures in amber (A accepts the one at the playhead, R rejects it, Ctrl+Z undoes).");
    (seek, range)
}

/// An annotated range, and one a rule suggested that is not reviewed yet.
pub const ANNOTATED: egui::Color32 = egui::Color32::from_rgba_unmultiplied_const(200, 60, 200, 110);
pub const SUGGESTED: egui::Color32 = egui::Color32::from_rgba_unmultiplied_const(240, 180, 30, 150);

pub const GT_MARKER: egui::Color32 = egui::Color32::from_rgb(150, 152, 160);
pub const GEN_MARKER: egui::Color32 = egui::Color32::from_rgb(245, 115, 20);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn playing_at_real_time_advances_ten_frames_a_second() {
        let mut p = Playback::new(50, 1.0, false);
        p.toggle();
        p.advance(1.0);
        assert_eq!(p.frame(), 10);
        p.speed = 0.5;
        p.advance(1.0);
        assert_eq!(p.frame(), 15);
    }

    #[test]
    fn the_end_loops_or_stops() {
        let mut p = Playback::new(20, 1.0, true);
        p.toggle();
        p.advance(2.5);
        assert!(p.playing && p.frame() == 5, "{p:?}");
        let mut q = Playback::new(20, 1.0, false);
        q.toggle();
        q.advance(5.0);
        assert!(!q.playing && q.frame() == 19);
        q.toggle();
        assert_eq!(q.frame(), 0, "play at the end starts over");
    }

    #[test]
    fn frame_stays_in_range_whatever_happens() {
        let mut p = Playback::new(7, 4.0, true);
        for i in 0..200 {
            match i % 5 {
                0 => p.step(-3),
                1 => p.step(5),
                2 => p.advance(0.37),
                3 => p.toggle(),
                _ => p.seek(i),
            }
            assert!(p.frame() < 7);
        }
        let empty = Playback::new(0, 1.0, true);
        assert_eq!(empty.frame(), 0);
    }
}
