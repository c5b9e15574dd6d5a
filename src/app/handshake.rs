//! The live handshake: place the user's hand (the paper's four presets or sliders), the user
//! reaches for it, and the loaded checkpoint answers one 10 Hz step at a time, as on a robot.
//! Moving the target mid-motion changes the user's motion from the next step on.

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints, Points};

use crate::data::synthetic::scenes::HandshakeTarget;
use crate::handshake::{self, LiveHandshake};
use crate::inspect::LoadedModel;

use super::command::Command;

/// The ranges the user's hand can be placed in (sliders and the handle).
pub const RIGHT_RANGE: (f64, f64) = (-0.3, 0.6);
pub const HEIGHT_RANGE: (f64, f64) = (0.7, 1.4);

/// Where the target is drawn in the viewport's frame (x right, y up from the robot's torso,
/// z back: the user is in front, at −z).
pub fn handle_position(t: &HandshakeTarget) -> glam::Vec3 {
    glam::Vec3::new(t.right_m as f32, (t.height_m - handshake::TORSO_HEIGHT_M) as f32, -t.forward_m as f32)
}

/// The target under a view ray, on the vertical plane at the target's distance (clamped to
/// the ranges); None when the ray runs parallel to that plane.
pub fn target_on_ray(t: &HandshakeTarget, origin: glam::Vec3, dir: glam::Vec3) -> Option<HandshakeTarget> {
    let z = -t.forward_m as f32;
    if dir.z.abs() < 1e-6 {
        return None;
    }
    let s = (z - origin.z) / dir.z;
    (s > 0.0).then(|| {
        let p = origin + dir * s;
        HandshakeTarget {
            right_m: (p.x as f64).clamp(RIGHT_RANGE.0, RIGHT_RANGE.1),
            height_m: (p.y as f64 + handshake::TORSO_HEIGHT_M).clamp(HEIGHT_RANGE.0, HEIGHT_RANGE.1),
            forward_m: t.forward_m,
        }
    })
}

/// The live handshake (part of the window's state; the tab only shows it and asks).
pub struct Session {
    pub target: HandshakeTarget,
    pub live: Option<LiveHandshake>,
    pub running: bool,
    /// Show and measure the commands with reach (Pepper's arm meets the hand) instead of the
    /// learned poses alone.
    pub reach: bool,
    /// Seconds of playback not yet turned into steps.
    pending_s: f64,
    pub error: Option<String>,
}

impl Default for Session {
    fn default() -> Self {
        Session {
            target: handshake::preset("middle").expect("a preset"),
            live: None,
            running: false,
            reach: true,
            pending_s: 0.0,
            error: None,
        }
    }
}

impl Session {
    /// Starts again from the beginning toward the current target.
    pub fn start(&mut self, model: &LoadedModel) {
        let cfg = &model.checkpoint.header.model;
        match LiveHandshake::new(1, 1, self.target, cfg) {
            Ok(l) => {
                self.live = Some(l);
                self.running = true;
                self.pending_s = 0.0;
                self.error = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// The user's hand target changed (sliders, presets, the handle in the view): the user's
    /// motion from the next step on goes there.
    pub fn retarget(&mut self, model: Option<&LoadedModel>) {
        if let (Some(live), Some(m)) = (self.live.as_mut(), model)
            && let Err(e) = live.set_target(self.target, &m.checkpoint.header.model)
        {
            self.error = Some(e.to_string());
        }
    }

    /// Stops and forgets the live handshake.
    pub fn leave(&mut self) {
        self.live = None;
        self.running = false;
    }

    /// Advances by `dt` seconds of real time at `speed`: one generated pose per 0.1 s. Returns
    /// whether a pose was added.
    pub fn advance(&mut self, dt: f64, speed: f64, model: Option<&LoadedModel>) -> bool {
        let (Some(live), Some(m), true) = (self.live.as_mut(), model, self.running) else { return false };
        self.pending_s += dt * speed;
        let mut stepped = false;
        while self.pending_s >= 0.1 {
            self.pending_s -= 0.1;
            if !live.step(&m.host) {
                self.running = false;
                break;
            }
            stepped = true;
        }
        stepped
    }
}

/// The Handshake tab: presets, sliders, reach, start/stop; the plots of the hands.
pub fn ui(ui: &mut egui::Ui, session: &Session, has_model: bool, cmds: &mut Vec<Command>) {
    let mut target = session.target;
    let mut moved = false;
    ui.horizontal_wrapped(|ui| {
        ui.label("User's hand:");
        for (label, name) in [("Left", "left"), ("Right", "right"), ("High", "high"), ("Low", "low")] {
            if ui.button(label).on_hover_text(format!("The paper's Fig. 6: {name}")).clicked() {
                target = handshake::preset(name).expect("a preset");
                moved = true;
            }
        }
        ui.separator();
        moved |= ui.add(egui::Slider::new(&mut target.right_m, RIGHT_RANGE.0..=RIGHT_RANGE.1).text("to the robot's right (m)")).changed();
        moved |= ui.add(egui::Slider::new(&mut target.height_m, HEIGHT_RANGE.0..=HEIGHT_RANGE.1).text("height (m)")).changed();
        moved |= ui.add(egui::Slider::new(&mut target.forward_m, 0.25..=0.7).text("distance (m)")).changed();
        ui.weak("(or drag the yellow handle in the view)");
        ui.separator();
        let mut reach = session.reach;
        let r = ui.checkbox(&mut reach, "Reach").on_hover_text(
            "Meet the user's hand with Pepper's own arm: the learned handshake, retargeted by the arm's inverse kinematics while it reaches (velocity-limited, as on the robot). Off: the learned poses alone.",
        );
        if r.changed() {
            cmds.push(Command::SetHandshakeReach(reach));
        }
        let live = session.live.is_some();
        if ui.add_enabled(has_model, egui::Button::new(if live { "Restart handshake" } else { "Start handshake" })).clicked() {
            cmds.push(Command::StartHandshake);
        }
        if live && ui.button(if session.running { "Stop" } else { "Resume" }).clicked() {
            cmds.push(Command::SetHandshakeRunning(!session.running));
        }
        if live && ui.button("Leave handshake").clicked() {
            cmds.push(Command::LeaveHandshake);
        }
    });
    if moved {
        cmds.push(Command::SetHandTarget(target));
    }
    if let Some(e) = &session.error {
        ui.colored_label(ui.visuals().warn_fg_color, e);
    }
    let Some(live) = &session.live else {
        ui.label("Start the handshake: the user lifts an arm toward the target, and the loaded checkpoint answers at 10 Hz. Move the target while it runs.");
        return;
    };
    plots(ui, live);
}

fn plots(ui: &mut egui::Ui, live: &LiveHandshake) {
    let h = (ui.available_height() - 4.0).max(110.0);
    let w = ui.available_width() / 2.0 - 6.0;
    let learned = egui::Color32::from_rgb(245, 120, 30);
    let reached = egui::Color32::from_rgb(40, 190, 120);
    ui.horizontal(|ui| {
        Plot::new("hand gap")
            .width(w)
            .height(h)
            .legend(Legend::default())
            .include_y(0.0)
            .x_axis_label("s")
            .y_axis_label("distance (m)")
            .show(ui, |p| {
                for (name, with_reach, color) in
                    [("between the hands, learned", false, learned), ("between the hands, + reach", true, reached)]
                {
                    let pts: PlotPoints = live
                        .hand_gap(with_reach)
                        .iter()
                        .enumerate()
                        .filter(|(_, v)| v.is_finite())
                        .map(|(i, v)| [i as f64 / 10.0, *v])
                        .collect();
                    p.line(Line::new(name, pts).color(color));
                }
                // How far reach has stepped the base toward the user's hand (0 when the arm suffices).
                let step: PlotPoints = live.reach_base.iter().enumerate().map(|(i, b)| [i as f64 / 10.0, b.length()]).collect();
                p.line(
                    Line::new("the base's step (reach)", step)
                        .color(egui::Color32::from_gray(150))
                        .style(egui_plot::LineStyle::dashed_loose()),
                );
            });
        // Frame the targets as well as both paths (with a margin for the markers).
        let targets: Vec<[f64; 2]> = live.target_changes.iter().map(|(_, t)| [t.right_m, t.height_m]).collect();
        let paths = [live.robot_hand(false), live.robot_hand(true)];
        let all = targets.iter().copied().chain(paths.iter().flatten().map(|&(x, y)| [x, y]));
        let (lo, hi) = all
            .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])]));
        let plot = Plot::new("robot hand")
            .width(w)
            .height(h)
            .legend(Legend::default())
            .x_axis_label("to the robot's right (m)")
            .y_axis_label("height (m)");
        let plot = if lo[0] <= hi[0] {
            plot.include_x(lo[0] - 0.05).include_x(hi[0] + 0.05).include_y(lo[1] - 0.05).include_y(hi[1] + 0.05)
        } else {
            plot
        };
        plot.show(ui, |p| {
            for ((name, color), path) in [("robot's hand, learned", learned), ("robot's hand with reach", reached)].into_iter().zip(&paths)
            {
                let pts: PlotPoints = path.iter().map(|(x, y)| [*x, *y]).collect();
                p.line(Line::new(name, pts).color(color));
            }
            p.points(
                Points::new("user's hand target", PlotPoints::from(targets.clone()))
                    .radius(5.0)
                    .color(egui::Color32::from_rgb(70, 130, 240)),
            );
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_handle_follows_the_ray_it_is_dragged_along() {
        let cam = crate::render::OrbitCamera::default();
        let t = handshake::preset("middle").unwrap();
        let goal = HandshakeTarget { right_m: 0.3, height_m: 1.1, ..t };
        let [u, v] = cam.project(handle_position(&goal), 900.0, 600.0).unwrap();
        let (o, d) = cam.ray(u, v, 900.0, 600.0);
        let got = target_on_ray(&t, o, d).unwrap();
        assert!((got.right_m - 0.3).abs() < 1e-3 && (got.height_m - 1.1).abs() < 1e-3, "{got:?}");
        // Far outside: clamped to the ranges.
        let (o, d) = cam.ray(0.0, 0.0, 900.0, 600.0);
        if let Some(c) = target_on_ray(&t, o, d) {
            assert!((RIGHT_RANGE.0..=RIGHT_RANGE.1).contains(&c.right_m) && (HEIGHT_RANGE.0..=HEIGHT_RANGE.1).contains(&c.height_m));
        }
    }
}
