//! The 3D viewport panel: the offscreen render of [`crate::render`] shown as an egui image,
//! orbit/pan/zoom with the mouse, and the view's options.

use std::path::Path;

use eframe::egui;
use eframe::egui_wgpu::{self, wgpu};

use super::command::Command;
use super::dialogs::Pick;
use super::settings::Settings;
use super::state::{Selection, State};
use super::view::View;
use crate::data::synthetic::scenes::HandshakeTarget;
use crate::inspect::Shown;
use crate::render::scene::{BodyStyle, Layout, Scene, ViewOptions, colors};
use crate::render::{Antialiasing, OrbitCamera, RenderError, Renderer};

/// What the viewport's camera is framed for: the free camera of a recorded sample (the
/// user's to move), one sample's filmstrip, or the live handshake (each framed when entered).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Framing {
    Free,
    Filmstrip(Selection),
    Handshake,
}

/// The viewport's camera, what it is framed for now, and the free camera kept while the
/// filmstrip or the live handshake has a camera of its own (given back when they are left).
struct CameraRig {
    camera: OrbitCamera,
    framing: Framing,
    free_camera: OrbitCamera,
}

impl CameraRig {
    /// Points the camera for `framing`: when it changes (into the filmstrip, to another
    /// sample's strip, into or out of the live handshake) or on `reset`. Leaving for a framed
    /// view keeps the free camera, and coming back gives it back.
    fn frame(
        &mut self,
        framing: Framing,
        reset: bool,
        bounds: Option<(glam::Vec3, glam::Vec3)>,
        handle: Option<&HandshakeTarget>,
        aspect: f32,
    ) {
        if framing == self.framing && !reset {
            return;
        }
        if self.framing == Framing::Free && framing != Framing::Free {
            self.free_camera = self.camera;
        }
        self.camera = match (framing, bounds) {
            (Framing::Free, _) if reset => OrbitCamera::default(),
            (Framing::Free, _) => self.free_camera,
            (Framing::Filmstrip(_), Some((lo, hi))) => OrbitCamera::filmstrip(lo, hi, aspect),
            (Framing::Handshake, Some((lo, hi))) => {
                // The target too, and the user's whole reach, whatever the first frame shows.
                let t = handle.map(super::handshake::handle_position).unwrap_or(lo);
                let (lo, hi) = (lo.min(t).min(glam::Vec3::new(-0.4, -0.85, -1.3)), hi.max(t).max(glam::Vec3::new(0.5, 0.9, 0.2)));
                OrbitCamera::handshake(lo, hi, aspect)
            }
            (_, None) => OrbitCamera::default(),
        };
        self.framing = framing;
    }
}

pub struct Viewport {
    renderer: Option<Renderer>,
    /// egui's device and queue, which the viewport shares.
    gpu: Option<(wgpu::Device, wgpu::Queue)>,
    /// 4× MSAA on a GPU; FXAA on a software (CPU) adapter, where MSAA is too slow for the window.
    pub antialiasing: Antialiasing,
    egui_renderer: Option<std::sync::Arc<egui::mutex::RwLock<egui_wgpu::Renderer>>>,
    texture: Option<(egui::TextureId, [u32; 2])>,
    /// The camera and what it is framed for.
    rig: CameraRig,
    /// The reached behaviour of the sample shown (its index and length), computed once.
    reached: Option<(usize, usize, crate::generate::Behaviour)>,
    /// The last scene drawn and its size (PNG export renders it again).
    last: Option<(Scene, [u32; 2])>,
    /// The captions drawn over it.
    labels: Vec<Label>,
    pub error: Option<String>,
    /// Median-able frame times of the offscreen render (ms, CPU side incl. submission).
    pub render_ms: std::collections::VecDeque<f64>,
    /// Offscreen renders so far (more than one per window frame would be wasted GPU time).
    pub renders: u64,
    /// The window's adapter is a CPU (a software rasterizer such as lavapipe).
    pub software_gpu: bool,
    /// The live camera's small image, uploaded once per new image.
    camera_image: Option<(std::sync::Arc<crate::live::camera::Thumb>, egui::TextureHandle)>,
}

impl Viewport {
    /// The offscreen texture's size in pixels (None before the first render).
    pub fn size(&self) -> Option<[u32; 2]> {
        self.texture.map(|(_, px)| px)
    }

    pub fn new(state: Option<&egui_wgpu::RenderState>, settings: &Settings) -> Viewport {
        let software = state.is_some_and(|s| s.adapter.get_info().device_type == wgpu::DeviceType::Cpu);
        let antialiasing = if software { Antialiasing::Fxaa } else { Antialiasing::Msaa4 };
        let (renderer, egui_renderer, error) = match state {
            Some(s) => (Some(Renderer::with_antialiasing(&s.device, &s.queue, antialiasing)), Some(s.renderer.clone()), None),
            None => (None, None, Some("the 3D view needs the wgpu renderer".to_string())),
        };
        Viewport {
            software_gpu: software,
            renders: 0,
            renderer,
            gpu: state.map(|s| (s.device.clone(), s.queue.clone())),
            antialiasing,
            egui_renderer,
            texture: None,
            rig: CameraRig { camera: settings.camera.camera(), framing: Framing::Free, free_camera: settings.camera.camera() },
            reached: None,
            last: None,
            labels: Vec::new(),
            error,
            render_ms: Default::default(),
            camera_image: None,
        }
    }

    /// The camera in use.
    pub fn camera(&self) -> OrbitCamera {
        self.rig.camera
    }

    /// What the camera is framed for now (tests read it).
    pub fn framing(&self) -> Framing {
        self.rig.framing
    }

    /// The camera a recorded sample is seen with: the one in use, or the one kept while the
    /// filmstrip or the live handshake frames its own (what the settings remember).
    pub fn free_camera(&self) -> OrbitCamera {
        if self.rig.framing == Framing::Free { self.rig.camera } else { self.rig.free_camera }
    }

    /// The scene drawn last (what the window shows; tests read it).
    pub fn last_scene(&self) -> Option<&Scene> {
        self.last.as_ref().map(|(s, _)| s)
    }

    pub fn save_png(&mut self, path: &Path) -> Result<(), RenderError> {
        let (Some(r), Some((scene, size))) = (self.renderer.as_mut(), self.last.as_ref()) else {
            return Err(RenderError::Readback("nothing drawn yet".into()));
        };
        r.render(scene, &self.rig.camera, *size);
        let (rgba, size) = r.read_rgba()?;
        crate::render::write_png(path, &rgba, size)
    }

    /// The view's toolbar: layout, figures, anti-aliasing, camera reset (the return value) and
    /// "Save PNG…"; view changes are pushed as one command.
    fn toolbar(&mut self, ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) -> bool {
        let mut view = state.view;
        let mut reframe = false;
        ui.horizontal_wrapped(|ui| {
            ui.selectable_value(&mut view.options.layout, Layout::Overlay, "Overlay");
            ui.selectable_value(&mut view.options.layout, Layout::SideBySide, "Side by side");
            ui.separator();
            ui.selectable_value(&mut view.options.style, BodyStyle::Pepper, "Pepper body");
            ui.selectable_value(&mut view.options.style, BodyStyle::Stick, "Stick figure");
            ui.separator();
            ui.toggle_value(&mut view.filmstrip, "Filmstrip").on_hover_text("Poses every 0.5 s, key poses thick (the paper's Fig. 5)");
            ui.separator();
            ui.checkbox(&mut view.options.show_user, egui::RichText::new("User").color(egui::Color32::from_rgb(70, 130, 240)));
            ui.checkbox(&mut view.options.show_ground_truth, egui::RichText::new("Ground truth").color(figure_color(colors::GROUND_TRUTH)));
            ui.checkbox(&mut view.options.show_generated, egui::RichText::new("Generated").color(figure_color(colors::GENERATED)));
            ui.checkbox(&mut view.reach, "+ reach").on_hover_text(
                "Draw the generated behaviour with reach: while it reaches for a handshake, Pepper's arm is retargeted so that its hand meets the user's (velocity-limited, as on the robot). Off: the learned poses alone.",
            );
            ui.checkbox(&mut view.options.grid, "Floor");
            if state.model.as_ref().is_some_and(|m| m.checkpoint.header.model.samples()) {
                ui.separator();
                let mut seed = state.draw_seed;
                ui.label("Seed").on_hover_text("The seed of the generator's draws: each sample's draw k is named by it, k and the sample");
                let field = ui.add(egui::DragValue::new(&mut seed).range(0..=u32::MAX as u64));
                if ui.button("Resample").on_hover_text("Draw every sample's behaviours again under the next seed").clicked() {
                    seed = state.draw_seed + 1;
                }
                if seed != state.draw_seed && !field.dragged() {
                    cmds.push(Command::Resample(seed));
                }
            }
            let before = self.antialiasing;
            egui::ComboBox::from_id_salt("antialiasing")
                .selected_text(format!("AA: {}", self.antialiasing.label()))
                .show_ui(ui, |ui| {
                    for aa in Antialiasing::ALL {
                        ui.selectable_value(&mut self.antialiasing, aa, aa.label());
                    }
                })
                .response
                .on_hover_text("Anti-aliasing: 4× multisampling (best; 3–4× the frame on a software GPU), FXAA (one post-process pass) or off");
            if self.antialiasing != before
                && let Some((device, queue)) = &self.gpu {
                self.renderer = Some(Renderer::with_antialiasing(device, queue, self.antialiasing));
                // A new texture object: tell egui on the next frame.
                self.texture = self.texture.map(|(id, _)| (id, [0, 0]));
            }
            ui.separator();
            if ui.button("Reset camera").clicked() {
                reframe = true;
            }
            if ui.button("Save PNG…").clicked() {
                cmds.push(Command::Ask(Pick::SavePng));
            }
        });
        if view != state.view {
            cmds.push(Command::SetView(view));
        }
        reframe
    }

    /// Drags, scrolls and double clicks on the view: a drag that starts on the handshake handle
    /// moves the handle (a command), other drags orbit or pan the camera, scrolling zooms; a
    /// double click asks to reframe (the return value).
    fn navigate(
        &mut self,
        ui: &mut egui::Ui,
        rect: egui::Rect,
        response: &egui::Response,
        handle: Option<&HandshakeTarget>,
        cmds: &mut Vec<Command>,
    ) -> bool {
        // A drag that starts on the handshake handle moves the handle, not the camera.
        let handle_id = response.id.with("handle drag");
        if let (Some(t), Some(pos)) = (handle, response.interact_pointer_pos())
            && response.drag_started_by(egui::PointerButton::Primary)
        {
            let at = self.rig.camera.project(super::handshake::handle_position(t), rect.width(), rect.height());
            let near = at.is_some_and(|[u, v]| (rect.min + egui::vec2(u, v)).distance(pos) < 24.0);
            ui.data_mut(|d| d.insert_temp(handle_id, near));
        }
        let dragging_handle =
            response.dragged_by(egui::PointerButton::Primary) && ui.data(|d| d.get_temp::<bool>(handle_id)).unwrap_or(false);
        if dragging_handle {
            if let (Some(t), Some(pos)) = (handle, response.interact_pointer_pos()) {
                let local = pos - rect.min;
                let (o, d) = self.rig.camera.ray(local.x, local.y, rect.width(), rect.height());
                if let Some(new) = super::handshake::target_on_ray(t, o, d).filter(|n| n != t) {
                    cmds.push(Command::SetHandTarget(new));
                }
            }
        } else if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            self.rig.camera.orbit(d.x, d.y);
        }
        if response.dragged_by(egui::PointerButton::Secondary) || response.dragged_by(egui::PointerButton::Middle) {
            let d = response.drag_delta();
            self.rig.camera.pan(d.x, d.y, rect.height());
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.rig.camera.zoom(scroll / 50.0);
            }
        }
        if response.double_clicked() {
            return true;
        }
        false
    }

    /// The captions drawn over the figures — in the filmstrip each row's name, each pose's time
    /// under the bottom row and "key" under a key pose in its own row; side by side, which side
    /// is which — placed so that none overlaps another ([`place_captions`]). Returns what it drew.
    fn figure_labels(
        &self,
        ui: &egui::Ui,
        rect: egui::Rect,
        shown: &Shown<'_>,
        opts: &ViewOptions,
        filmstrip: bool,
        taken: &[egui::Rect],
    ) -> Vec<Label> {
        let (key_gt, key_gen) = (shown.key_gt, shown.key_gen);
        let project = |p: glam::Vec3| self.rig.camera.project(p, rect.width(), rect.height()).map(|[u, v]| rect.min + egui::vec2(u, v));
        let mut captions = Vec::new();
        if filmstrip {
            use crate::data::placement::FLOOR_Y;
            use crate::render::scene::{FILM_SPACING_M, FilmRows, filmstrip_slot};
            let frames = shown.filmstrip_frames();
            let n = frames.len();
            let rows = FilmRows::new(opts, shown.generated.is_some());
            let grey = egui::Color32::from_gray(200);
            let slot = |i: usize| filmstrip_slot(i, n, &rows);
            // Each row's name above its first figure.
            for (name, lift, top) in rows.named() {
                if let Some(at) = project(slot(0) + glam::Vec3::new(FILM_SPACING_M * 0.45, FLOOR_Y + lift + top, 0.0)) {
                    captions.push(Caption {
                        text: name.to_string(),
                        anchor: at,
                        align: egui::Align2::LEFT_BOTTOM,
                        color: grey,
                        size: 12.0,
                    });
                }
            }
            // The key poses under their own figures, before the times, which give way to them.
            for (key, lift, text, color) in [
                (key_gt, rows.ground_truth, "key (ground truth)", colors::GROUND_TRUTH),
                (key_gen, rows.generated, "key (generated)", colors::GENERATED_KEY),
            ] {
                if let (Some(k), Some(lift)) = (key, lift)
                    && let Some(i) = frames.iter().position(|&f| f == k)
                    && let Some(at) = project(slot(i) + glam::Vec3::new(0.0, FLOOR_Y + lift, 0.0))
                {
                    captions.push(Caption {
                        text: text.to_string(),
                        anchor: at + egui::vec2(0.0, 3.0),
                        align: egui::Align2::CENTER_TOP,
                        color: figure_color(color),
                        size: 13.0,
                    });
                }
            }
            let bottom = rows.named().first().map_or(0.0, |&(_, lift, _)| lift);
            for (i, &f) in frames.iter().enumerate() {
                if let Some(at) = project(slot(i) + glam::Vec3::new(0.0, FLOOR_Y + bottom, 0.0)) {
                    captions.push(Caption {
                        text: format!("{:.1} s", f as f64 / 10.0),
                        anchor: at + egui::vec2(0.0, 3.0),
                        align: egui::Align2::CENTER_TOP,
                        color: grey,
                        size: 12.0,
                    });
                }
            }
        }
        if opts.layout == Layout::SideBySide && !filmstrip {
            for (x, text) in [(-crate::render::scene::SIDE_BY_SIDE_M, "generated"), (crate::render::scene::SIDE_BY_SIDE_M, "ground truth")]
            {
                if let Some(at) = project(glam::Vec3::new(x, 0.75, 0.0)) {
                    captions.push(Caption {
                        text: text.to_string(),
                        anchor: at,
                        align: egui::Align2::CENTER_BOTTOM,
                        color: egui::Color32::from_gray(220),
                        size: 14.0,
                    });
                }
            }
        }
        let painter = ui.painter();
        let laid: Vec<_> = captions
            .into_iter()
            .map(|c| {
                let galley = painter.layout_no_wrap(c.text.clone(), egui::FontId::proportional(c.size), c.color);
                let rect = c.align.anchor_size(c.anchor, galley.size());
                (c, galley, rect)
            })
            .collect();
        let rects = place_captions(taken, &laid.iter().map(|(_, _, r)| *r).collect::<Vec<_>>());
        laid.into_iter()
            .zip(rects)
            .map(|((c, galley, _), r)| {
                painter.galley(r.min, galley, c.color);
                Label { text: c.text, rect: r }
            })
            .collect()
    }

    /// The captions drawn over the view in the last frame, with where they went (tests read
    /// them: no two may overlap).
    pub fn labels(&self) -> &[Label] {
        &self.labels
    }

    /// The toolbar and the view of the shown sample at the playback's time; view changes,
    /// the handshake handle and "Save PNG…" are asked for as commands.
    pub fn ui(&mut self, ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) {
        let (current, playback) = (state.current.as_ref(), &state.playback);
        let (key_gt, key_gen) = state.key_poses();
        let live = state.handshake.live.is_some();
        let handle = live.then_some(state.handshake.target);
        let mut reframe = self.toolbar(ui, state, cmds);
        let size = ui.available_size().max(egui::vec2(64.0, 64.0));
        let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        reframe |= self.navigate(ui, rect, &response, handle.as_ref(), cmds);
        let Some(current) = current else {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Select a sample",
                egui::FontId::proportional(18.0),
                ui.visuals().weak_text_color(),
            );
            return;
        };
        let View { mut options, filmstrip, .. } = state.view;
        // A live person has no recorded responder: the robot's commands, and in the ground
        // truth's place the robot's own angles where it reads them back.
        let sensed_robot = matches!(current.selection, Selection::LiveStream { sensed: true, .. });
        if matches!(current.selection, Selection::LiveStream { sensed: false, .. }) {
            options.show_ground_truth = false;
        }
        let user = current.user.as_deref().unwrap_or(&[]);
        // Reach on a recorded sample (the live handshake has its own switch).
        let reach = state.view.reach && current.index().is_some();
        let generated = match (current.generated(), current.index()) {
            (Some(g), Some(index)) if reach && !user.is_empty() => {
                let fresh = self.reached.as_ref().is_some_and(|(i, n, _)| *i == index && *n == g.len());
                if !fresh {
                    let (b, _) = crate::generate::reach::apply(g, &crate::generate::reach::user_hands(user));
                    self.reached = Some((index, g.len(), b));
                }
                self.reached.as_ref().map(|r| &r.2)
            }
            (g, _) => g,
        };
        // A sampling generator's other draws as ghosts (not with reach: it retargets one draw).
        let draws = if reach { &[][..] } else { current.draws() };
        // Checkpoint B's behaviour of the same sample (the A/B view; not with reach, which
        // retargets A's alone).
        let checkpoint_b = state.versus.as_ref().zip(current.index()).filter(|_| !reach).and_then(|(v, i)| v.generated(i));
        let shown = Shown { user, ground_truth: current.ground_truth(), generated, draws, solid: 0, key_gt, key_gen, checkpoint_b };
        let mut scene = shown.scene(playback.frame(), &options, filmstrip);
        if let Some(t) = handle.as_ref() {
            scene.ball(super::handshake::handle_position(t), 0.045, [1.0, 0.85, 0.1, 1.0]);
        }
        let framing = match current.selection {
            Selection::LiveHandshake { .. } | Selection::LiveStream { .. } => Framing::Handshake,
            selection if filmstrip => Framing::Filmstrip(selection),
            Selection::Sample(_) => Framing::Free,
        };
        self.rig.frame(framing, reframe, scene.bounds(), handle.as_ref(), rect.width() / rect.height());
        let ppp = ui.ctx().pixels_per_point();
        let px = [(rect.width() * ppp).round() as u32, (rect.height() * ppp).round() as u32];
        let (Some(renderer), Some(egui_renderer)) = (self.renderer.as_mut(), self.egui_renderer.as_ref()) else {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                self.error.as_deref().unwrap_or(""),
                egui::FontId::proportional(16.0),
                ui.visuals().warn_fg_color,
            );
            return;
        };
        let started = std::time::Instant::now();
        renderer.render(&scene, &self.rig.camera, px);
        self.renders += 1;
        let Some(view) = renderer.texture_view() else { return };
        let id = match self.texture {
            Some((id, s)) if s == px => {
                // Same texture object, new contents: nothing to tell egui.
                id
            }
            Some((id, _)) => {
                egui_renderer.write().update_egui_texture_from_wgpu_texture(renderer.device(), view, wgpu::FilterMode::Linear, id);
                id
            }
            None => egui_renderer.write().register_native_texture(renderer.device(), view, wgpu::FilterMode::Linear),
        };
        self.texture = Some((id, px));
        self.render_ms.push_back(started.elapsed().as_secs_f64() * 1e3);
        if self.render_ms.len() > 240 {
            self.render_ms.pop_front();
        }
        ui.painter().image(id, rect, egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)), egui::Color32::WHITE);
        // Legend and key-pose note, drawn by egui over the image.
        let mut legend = format!("{}  t = {:.1} s", current.name, playback.seconds());
        if !filmstrip {
            if key_gen == Some(playback.frame()) {
                legend += "  · generated key pose";
            }
            if key_gt == Some(playback.frame()) {
                legend += "  · ground-truth key pose";
            }
        }
        let legend_rect = ui.painter().text(
            rect.left_top() + egui::vec2(10.0, 8.0),
            egui::Align2::LEFT_TOP,
            &legend,
            egui::FontId::proportional(15.0),
            egui::Color32::from_gray(230),
        );
        // Which figure is which, in the figures' own colours (top right).
        let mut entries: Vec<(&str, [f32; 4])> = Vec::new();
        if options.show_user && !user.is_empty() {
            entries.push(("user", colors::USER));
        }
        if options.show_generated && current.generated().is_some() {
            entries.push((
                if reach {
                    "generated + reach"
                } else if checkpoint_b.is_some() {
                    "A (generated)"
                } else {
                    "generated"
                },
                colors::GENERATED,
            ));
            if draws.len() > 1 {
                entries.push(("its other draws", colors::GENERATED_DRAW));
            }
            if checkpoint_b.is_some() {
                entries.push(("B (thin)", colors::CHECKPOINT_B));
            }
        }
        if options.show_ground_truth {
            entries.push((
                match (sensed_robot, options.layout == Layout::Overlay && !filmstrip) {
                    (true, _) => "the robot as it reads itself",
                    (false, true) => "ground truth (thin)",
                    (false, false) => "ground truth",
                },
                colors::GROUND_TRUTH,
            ));
        }
        let mut labels = vec![Label { text: legend, rect: legend_rect }];
        labels.extend(figure_legend(ui, rect, &entries));
        if matches!(current.selection, Selection::LiveStream { .. })
            && let Some(c) = &state.live.status.camera
            && let Some(l) = camera_corner(&mut self.camera_image, ui, rect, c)
        {
            labels.push(l);
        }
        let taken: Vec<egui::Rect> = labels.iter().map(|l| l.rect).collect();
        labels.extend(self.figure_labels(ui, rect, &shown, &options, filmstrip, &taken));
        self.labels = labels;
        self.last = Some((scene, px));
    }
}

/// The camera's view in the bottom-left corner, the user's joints on it (what MediaPipe
/// found, as the model gets it), and who the camera sees; returns its caption.
fn camera_corner(
    cache: &mut Option<(std::sync::Arc<crate::live::camera::Thumb>, egui::TextureHandle)>,
    ui: &egui::Ui,
    rect: egui::Rect,
    c: &crate::live::camera::CameraStatus,
) -> Option<Label> {
    let thumb = c.thumb.as_ref()?;
    let fresh = cache.as_ref().is_some_and(|(t, _)| std::sync::Arc::ptr_eq(t, thumb));
    if !fresh {
        let image = egui::ColorImage::from_rgb([thumb.width, thumb.height], &thumb.rgb);
        let texture = ui.ctx().load_texture("live camera", image, egui::TextureOptions::LINEAR);
        *cache = Some((thumb.clone(), texture));
    }
    let (_, texture) = cache.as_ref()?;

    let width = (rect.width() * 0.28).clamp(120.0, 360.0);
    let size = egui::vec2(width, width * thumb.height as f32 / thumb.width.max(1) as f32);
    let at = egui::Rect::from_min_size(rect.left_bottom() + egui::vec2(10.0, -10.0 - size.y), size);
    let painter = ui.painter();
    painter.image(texture.id(), at, egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)), egui::Color32::WHITE);
    painter.rect_stroke(at, 2.0, egui::Stroke::new(1.0, egui::Color32::from_gray(200)), egui::StrokeKind::Outside);
    if let Some(pixels) = &c.user_pixels
        && c.frame_size[0] > 0
        && c.frame_size[1] > 0
    {
        let scale = egui::vec2(size.x / c.frame_size[0] as f32, size.y / c.frame_size[1] as f32);
        let color = figure_color(colors::USER);
        // Untracked joints have no pixel (0, 0); the rest are drawn as the skeleton the model gets.
        let point = |j: crate::data::format::KinectJoint| {
            let p = pixels.get(j.index())?;
            (p[0] != 0.0 || p[1] != 0.0).then(|| at.min + egui::vec2(p[0] * scale.x, p[1] * scale.y))
        };
        let clip = painter.with_clip_rect(at);
        for (a, b) in crate::data::format::KinectJoint::BONES {
            if let (Some(p), Some(q)) = (point(a), point(b)) {
                clip.line_segment([p, q], egui::Stroke::new(2.0, color));
            }
        }
        for j in crate::data::format::KinectJoint::ALL {
            if let Some(p) = point(j) {
                clip.circle_filled(p, 2.5, color);
            }
        }
    }
    let text = match c.people {
        0 => "camera: nobody in view".to_string(),
        1 => c.distance_m.map_or("camera: 1 person".to_string(), |d| format!("camera: the user at {d:.1} m")),
        _ => format!("camera: 2 people, the {} is the user", c.chosen),
    };
    let r = painter.text(
        at.left_top() - egui::vec2(0.0, 4.0),
        egui::Align2::LEFT_BOTTOM,
        &text,
        egui::FontId::proportional(13.0),
        egui::Color32::from_gray(230),
    );
    Some(Label { text, rect: r })
}

/// A figure's colour as egui draws it (the renderer writes the scene's colours as they are).
pub(super) fn figure_color(c: [f32; 4]) -> egui::Color32 {
    let byte = |v: f32| (v * 255.0).round().clamp(0.0, 255.0) as u8;
    egui::Color32::from_rgb(byte(c[0]), byte(c[1]), byte(c[2]))
}

/// A caption drawn over the view: its text and where it went.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    pub text: String,
    pub rect: egui::Rect,
}

/// A caption to place: its text, the point it belongs to and how it sits there.
struct Caption {
    text: String,
    anchor: egui::Pos2,
    align: egui::Align2,
    color: egui::Color32,
    size: f32,
}

/// Where captions go so that none overlaps another nor what is `taken`: in order, each at its
/// own place, or moved down below the earlier ones it would overlap (up to eight times) —
/// earlier captions keep their places, so the important ones come first.
fn place_captions(taken: &[egui::Rect], wanted: &[egui::Rect]) -> Vec<egui::Rect> {
    let mut placed: Vec<egui::Rect> = taken.to_vec();
    for &r in wanted {
        let mut at = r;
        for _ in 0..8 {
            match placed.iter().filter(|p| p.intersects(at)).map(|p| p.bottom()).reduce(f32::max) {
                Some(below) => at = at.translate(egui::vec2(0.0, below - at.top() + 1.0)),
                None => break,
            }
        }
        placed.push(at);
    }
    placed.split_off(taken.len())
}

/// Which figure is which, in the figures' own colours, down the view's top right corner.
fn figure_legend(ui: &egui::Ui, rect: egui::Rect, entries: &[(&str, [f32; 4])]) -> Vec<Label> {
    let mut labels = Vec::new();
    let mut y = 8.0;
    for &(text, c) in entries {
        let color = figure_color(c);
        let at = egui::pos2(rect.right() - 12.0, rect.top() + y);
        let galley = ui.painter().layout_no_wrap(text.to_string(), egui::FontId::proportional(14.0), egui::Color32::from_gray(225));
        let w = galley.size().x;
        labels.push(Label { text: text.to_string(), rect: egui::Rect::from_min_size(at - egui::vec2(w, 0.0), galley.size()) });
        ui.painter().galley(at - egui::vec2(w, 0.0), galley, egui::Color32::from_gray(225));
        ui.painter().rect_filled(egui::Rect::from_min_size(at - egui::vec2(w + 16.0, -3.0), egui::vec2(10.0, 10.0)), 2.0, color);
        y += 18.0;
    }
    labels
}
