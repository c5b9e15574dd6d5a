//! The live handshake: place the user's hand (the paper's four presets or sliders), the user
//! reaches for it, and the loaded checkpoint answers one 10 Hz step at a time, as on a robot.
//! Moving the target mid-motion changes the user's motion from the next step on.

use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints, Points};

use crate::data::synthetic::scenes::HandshakeTarget;
use crate::handshake::{self, LiveHandshake};
use crate::inspect::LoadedModel;

pub struct HandshakePanel {
    pub target: HandshakeTarget,
    pub live: Option<LiveHandshake>,
    pub running: bool,
    /// Seconds of playback not yet turned into steps.
    pending_s: f64,
    pub error: Option<String>,
}

impl Default for HandshakePanel {
    fn default() -> Self {
        HandshakePanel { target: handshake::preset("middle").expect("a preset"), live: None, running: false, pending_s: 0.0, error: None }
    }
}

impl HandshakePanel {
    /// Starts again from the beginning toward the current target.
    pub fn start(&mut self, model: &LoadedModel) {
        let cfg = &model.checkpoint.header.model;
        match LiveHandshake::new(1, 1, self.target, cfg, &burn::tensor::Device::flex()) {
            Ok(l) => {
                self.live = Some(l);
                self.running = true;
                self.pending_s = 0.0;
                self.error = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    fn retarget(&mut self, model: Option<&LoadedModel>) {
        if let (Some(live), Some(m)) = (self.live.as_mut(), model) {
            if let Err(e) = live.set_target(self.target, &m.checkpoint.header.model) {
                self.error = Some(e.to_string());
            }
        }
    }

    /// Advances by `dt` seconds of real time at `speed`: one generated pose per 0.1 s. Returns
    /// whether a pose was added.
    pub fn advance(&mut self, dt: f64, speed: f64, model: Option<&LoadedModel>) -> bool {
        let (Some(live), Some(m), true) = (self.live.as_mut(), model, self.running) else { return false };
        self.pending_s += dt * speed;
        let mut stepped = false;
        while self.pending_s >= 0.1 {
            self.pending_s -= 0.1;
            if !live.step(&m.checkpoint.generator) {
                self.running = false;
                break;
            }
            stepped = true;
        }
        stepped
    }

    /// The controls and the plots.
    pub fn ui(&mut self, ui: &mut egui::Ui, model: Option<&LoadedModel>) {
        let mut moved = false;
        ui.horizontal_wrapped(|ui| {
            ui.label("User's hand:");
            for (label, name) in [("Left", "left"), ("Right", "right"), ("High", "high"), ("Low", "low")] {
                if ui.button(label).on_hover_text(format!("The paper's Fig. 6: {name}")).clicked() {
                    self.target = handshake::preset(name).expect("a preset");
                    moved = true;
                }
            }
            ui.separator();
            moved |= ui.add(egui::Slider::new(&mut self.target.right_m, -0.3..=0.6).text("to the robot's right (m)")).changed();
            moved |= ui.add(egui::Slider::new(&mut self.target.height_m, 0.7..=1.4).text("height (m)")).changed();
            moved |= ui.add(egui::Slider::new(&mut self.target.forward_m, 0.25..=0.7).text("distance (m)")).changed();
            ui.separator();
            let can = model.is_some();
            if ui.add_enabled(can, egui::Button::new(if self.live.is_some() { "Restart handshake" } else { "Start handshake" })).clicked() {
                if let Some(m) = model {
                    self.start(m);
                }
            }
            if self.live.is_some() && ui.button(if self.running { "Stop" } else { "Resume" }).clicked() {
                self.running = !self.running;
            }
            if self.live.is_some() && ui.button("Leave handshake").clicked() {
                self.live = None;
                self.running = false;
            }
        });
        if moved {
            self.retarget(model);
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().warn_fg_color, e);
        }
        let Some(live) = &self.live else {
            ui.label("Start the handshake: the user lifts an arm toward the target, and the loaded checkpoint answers at 10 Hz. Move the target while it runs.");
            return;
        };
        let h = (ui.available_height() - 4.0).max(60.0);
        let w = ui.available_width() / 2.0 - 6.0;
        ui.horizontal(|ui| {
            Plot::new("hand gap").width(w).height(h).legend(Legend::default()).include_y(0.0).x_axis_label("s").y_axis_label("m").show(ui, |p| {
                let pts: PlotPoints = live.hand_gap().iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(i, v)| [i as f64 / 10.0, *v]).collect();
                p.line(Line::new("distance between the hands", pts));
            });
            Plot::new("robot hand").width(w).height(h).legend(Legend::default()).data_aspect(1.0).x_axis_label("to the robot's right (m)").y_axis_label("height (m)").show(ui, |p| {
                let pts: PlotPoints = live.robot_hand().iter().map(|(x, y)| [*x, *y]).collect();
                p.line(Line::new("robot's right wrist", pts).color(egui::Color32::from_rgb(245, 120, 30)));
                let targets: PlotPoints = live.target_changes.iter().map(|(_, t)| [t.right_m, t.height_m]).collect();
                p.points(Points::new("user's hand target", targets).radius(5.0).color(egui::Color32::from_rgb(70, 130, 240)));
            });
        });
    }
}
