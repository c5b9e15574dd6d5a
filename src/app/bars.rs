//! The window's bars: the top bar (data, checkpoint, progress), the transport under the view
//! (play, step, speed, key poses, export, the scrub bar), the tab row, the status bar, and the
//! keyboard and dropped files. Each reads the state and asks by pushing commands.

use std::path::{Path, PathBuf};

use eframe::egui;

use super::command::{Command, Edit, KeyPose};
use super::dialogs::Pick;
use super::settings::Settings;
use super::state::State;
use super::timeline;
use super::view::{Level, Notice, Tab};
use crate::eval::Stage;

pub fn top_bar(ui: &mut egui::Ui, state: &State, settings: &Settings, cmds: &mut Vec<Command>) {
    ui.horizontal_wrapped(|ui| {
        ui.strong("behave");
        ui.separator();
        if ui.button("Open data…").on_hover_text("An AIR-Act2Act folder (or any folder of .joint files in its layout)").clicked() {
            cmds.push(Command::Ask(Pick::DataFolder));
        }
        if ui.button("Training set").on_hover_text("The synthetic interactions the bundled model was trained on (embedded)").clicked() {
            cmds.push(Command::OpenData(None));
        }
        if ui
            .button("Benchmark")
            .on_hover_text("The held-out benchmark (embedded:benchmark): 30 interactions per scenario nothing was trained or selected on")
            .clicked()
        {
            cmds.push(Command::OpenData(Some(PathBuf::from(crate::data::synthetic::NamedSet::Benchmark.name()))));
        }
        ui.menu_button("Recent", |ui| {
            ui.label("Datasets");
            for p in &settings.recent_data {
                if ui.button(p.display().to_string()).clicked() {
                    cmds.push(Command::OpenData(Some(p.clone())));
                }
            }
            ui.separator();
            ui.label("Checkpoints");
            for p in &settings.recent_checkpoints {
                if ui.button(p.display().to_string()).clicked() {
                    cmds.push(Command::OpenCheckpoint(p.clone()));
                }
            }
        });
        ui.separator();
        if ui.button("Open checkpoint…").clicked() {
            cmds.push(Command::Ask(Pick::Checkpoint));
        }
        if ui.button("Bundled checkpoint").clicked() {
            cmds.push(Command::OpenCheckpoint(crate::model::checkpoint::bundled_path()));
        }
        ui.separator();
        match &state.dataset {
            // A named set by its name (its description ends in its seed and performers).
            Some(d) => match d.named_set() {
                Some(set) => ui.label(format!("data: {} ({} samples)", set.name(), d.samples.len())).on_hover_text(format!(
                    "{}; {}",
                    d.describe(),
                    set.role()
                )),
                None => ui.label(format!("data: {} ({} samples)", short(&d.describe()), d.samples.len())),
            },
            None if state.loading.data => ui.label("loading data…"),
            None => ui.label("no data"),
        };
        match &state.model {
            Some(m) => {
                let label = ui.label(format!("model: {}", m.describe()));
                match m.checkpoint.header.fine_tuned_from.as_ref() {
                    Some(f) => label.on_hover_text(f.describe()),
                    None => label,
                }
            }
            None if state.loading.model => ui.label("loading checkpoint…"),
            None => ui.label("no model"),
        };
        match &state.versus {
            Some(v) => {
                let text = egui::RichText::new(format!("B: {}", v.model.describe())).color(super::viewport::figure_color(crate::render::scene::colors::CHECKPOINT_B));
                let hover = v.model.checkpoint.header.fine_tuned_from.as_ref().map(|f| f.describe()).unwrap_or_else(|| v.model.path.display().to_string());
                ui.label(text).on_hover_text(hover);
                if v.report.is_none() {
                    ui.spinner();
                }
                if ui.small_button("Close B").on_hover_text("Stop comparing: the loaded checkpoint alone again").clicked() {
                    cmds.push(Command::CloseCheckpointB);
                }
            }
            None => {
                if ui
                    .add_enabled(state.model.is_some(), egui::Button::new("Compare with…"))
                    .on_hover_text("Checkpoint B beside the loaded one (A): both behaviours drawn, both rows' figures and their difference, the annotated failures fixed, still or newly failing under B")
                    .clicked()
                {
                    cmds.push(Command::Ask(Pick::CheckpointB));
                }
            }
        }
        if let Some(stage) = state.loading.evaluation {
            let (what, done, total) = match stage {
                Stage::Generating { done, total } => ("generating", done, total),
                Stage::Scoring { done, total } => ("scoring", done, total),
            };
            ui.add(egui::ProgressBar::new(done as f32 / total.max(1) as f32).desired_width(160.0).text(format!("{what} {done}/{total}")));
        }
    });
}

pub fn status_bar(ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        if let Some(m) = state.messages.last() {
            let color = match m.level {
                Level::Info => ui.visuals().text_color(),
                Level::Warning => ui.visuals().warn_fg_color,
                Level::Error => ui.visuals().error_fg_color,
            };
            let all: Vec<&str> = state.messages.iter().map(|m| m.text.as_str()).collect();
            ui.colored_label(color, m.text.as_str()).on_hover_text(all.join("\n"));
            if ui.small_button("Dismiss").clicked() {
                cmds.push(Command::Dismiss);
            }
        } else {
            ui.weak("Space play/pause · Left/Right step · Home/End · drag to orbit, right-drag to pan, scroll to zoom · drop a folder or checkpoint on the window");
        }
    });
}

/// Play, step, loop, speed, time, key-pose jumps, export; then the scrub bar.
pub fn transport(ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) {
    let p = &state.playback;
    let (key_gt, key_gen) = state.key_poses();
    ui.horizontal(|ui| {
        if ui.button(if p.playing { "Pause" } else { "Play" }).clicked() {
            cmds.push(Command::TogglePlay);
        }
        if ui.button("Step back").clicked() {
            cmds.push(Command::Step(-1));
        }
        if ui.button("Step forward").clicked() {
            cmds.push(Command::Step(1));
        }
        let mut looping = p.looping;
        if ui.checkbox(&mut looping, "Loop").changed() {
            cmds.push(Command::SetLooping(looping));
        }
        egui::ComboBox::from_label("Speed").selected_text(format!("{}×", p.speed)).width(60.0).show_ui(ui, |ui| {
            for s in timeline::SPEEDS {
                if ui.selectable_label(p.speed == s, format!("{s}×")).clicked() {
                    cmds.push(Command::SetSpeed(s));
                }
            }
        });
        ui.separator();
        ui.monospace(format!("{:6.1} s  frame {:>3}/{}", p.seconds(), p.frame(), p.frames.saturating_sub(1)));
        ui.separator();
        if ui.add_enabled(key_gt.is_some(), egui::Button::new("Key pose (ground truth)")).clicked() {
            cmds.push(Command::JumpTo(KeyPose::GroundTruth));
        }
        if ui.add_enabled(key_gen.is_some(), egui::Button::new("Key pose (generated)")).clicked() {
            cmds.push(Command::JumpTo(KeyPose::Generated));
        }
        ui.separator();
        if ui
            .add_enabled(state.current.is_some(), egui::Button::new("Export…"))
            .on_hover_text("The generated behaviour as a NAOqi script for Pepper (.py, with a .json twin), or as .csv / .json")
            .clicked()
        {
            cmds.push(Command::Ask(Pick::Export));
        }
    });
    let ranges = match (&state.annotations, &state.current) {
        (Some(store), Some(c)) => store
            .for_sample(&c.name)
            .filter(|a| !a.is_rejected())
            .map(|a| (a.start_frame, a.end_frame, if a.is_suggested() { timeline::SUGGESTED } else { timeline::ANNOTATED }))
            .collect(),
        _ => Vec::new(),
    };
    let markers = timeline::Markers { ground_truth: key_gt, generated: key_gen, ranges };
    let (seek, picked) = timeline::scrub_bar(ui, p, &markers);
    cmds.extend(seek.map(Command::Seek));
    cmds.extend(picked.map(|(a, b)| Command::MarkRange(a, b)));
}

pub fn tabs(ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        for (tab, label) in [
            (Tab::Sample, "Sample curves"),
            (Tab::Scenarios, "Scenario scores"),
            (Tab::Annotations, "Annotations"),
            (Tab::Handshake, "Handshake"),
            (Tab::Live, "Live"),
            (Tab::Training, "Training"),
        ] {
            if ui.selectable_label(state.tab == tab, label).clicked() {
                cmds.push(Command::SetTab(tab));
            }
        }
    });
}

/// Space, arrows, Home/End (unless a text field has the keyboard).
pub fn keyboard(ui: &egui::Ui, cmds: &mut Vec<Command>) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    use egui::Key;
    for (key, c) in [
        (Key::Space, Command::TogglePlay),
        (Key::ArrowLeft, Command::Step(-1)),
        (Key::ArrowRight, Command::Step(1)),
        (Key::Home, Command::Home),
        (Key::End, Command::End),
        (Key::A, Command::Annotate(Edit::AcceptHere)),
        (Key::R, Command::Annotate(Edit::RejectHere)),
    ] {
        if ui.input(|i| i.key_pressed(key) && !i.modifiers.any()) {
            cmds.push(c);
        }
    }
    if ui.input(|i| i.modifiers.command && i.key_pressed(Key::Z)) {
        cmds.push(Command::Annotate(Edit::Undo));
    }
}

/// A folder or a `.joint` file opens its dataset, a `.ckpt` its checkpoint.
pub fn dropped_files(ui: &egui::Ui, cmds: &mut Vec<Command>) {
    let dropped: Vec<PathBuf> =
        ui.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty()).collect());
    for p in dropped {
        cmds.push(if p.is_dir() {
            Command::OpenData(Some(p))
        } else if p.extension().is_some_and(|e| e == "ckpt") {
            Command::OpenCheckpoint(p)
        } else if p.file_name().is_some_and(|n| n.to_string_lossy().ends_with(".joint")) {
            Command::OpenData(p.parent().map(Path::to_path_buf))
        } else {
            Command::Report(Notice::warning(format!("{}: drop a dataset folder, a .joint file or a .ckpt checkpoint", p.display())))
        });
    }
}

fn short(s: &str) -> String {
    if s.chars().count() <= 48 {
        s.to_string()
    } else {
        format!("…{}", s.chars().rev().take(47).collect::<Vec<_>>().into_iter().rev().collect::<String>())
    }
}
