//! The annotations panel: mark a time range of the shown sample with a tag and a note, list
//! and filter all annotations, jump to one, delete, undo; review suggested failures (accept,
//! reject). Storage is [`crate::annotate::Store`]
//! (every change saved atomically, concurrent windows merged).

use eframe::egui;

use crate::annotate::{Annotation, Store};

use super::command::{Command, Edit};

/// The list filter that shows the suggestions not reviewed yet.
pub const TO_REVIEW: &str = "suggested (to review)";

#[derive(Default)]
pub struct AnnotationPanel {
    pub start: usize,
    pub end: usize,
    pub tag: String,
    pub note: String,
    /// List filters.
    pub filter_tag: Option<String>,
    pub filter_text: String,
    /// The annotation being edited (its note), if any.
    editing: Option<(u64, String)>,
}

/// What is being annotated: the shown sample (its name and frames), the time and its key pose.
pub struct Annotating<'a> {
    pub sample: Option<(&'a str, usize)>,
    pub now: usize,
    pub key: Option<usize>,
}

impl AnnotationPanel {
    /// A range marked on the timeline.
    pub fn mark(&mut self, a: usize, b: usize) {
        (self.start, self.end) = (a.min(b), a.max(b));
    }

    /// Shows the panel for the shown sample; changes are asked for as commands.
    pub fn ui(&mut self, ui: &mut egui::Ui, store: Option<&Store>, on: Annotating<'_>, cmds: &mut Vec<Command>) {
        let Annotating { sample, now, key } = on;
        let Some(store) = store else {
            ui.label("Annotations are not available (see the status bar).");
            return;
        };
        if self.tag.is_empty() {
            self.tag = store.tags().first().cloned().unwrap_or_else(|| "other".into());
        }
        ui.horizontal_wrapped(|ui| {
            let frames = sample.map_or(1, |s| s.1).max(1);
            ui.label(format!("Range of {}:", sample.map_or("(no sample)", |s| s.0)));
            ui.add(egui::DragValue::new(&mut self.start).range(0..=frames - 1).prefix("from frame "));
            ui.add(egui::DragValue::new(&mut self.end).range(0..=frames - 1).prefix("to frame "));
            if ui.button("Start here").clicked() {
                self.start = now;
                self.end = self.end.max(now);
            }
            if ui.button("End here").clicked() {
                self.end = now;
                self.start = self.start.min(now);
            }
            if ui.add_enabled(key.is_some(), egui::Button::new("Around the key pose")).clicked() {
                let k = key.unwrap_or(0);
                self.start = k.saturating_sub(3);
                self.end = (k + 3).min(frames - 1);
            }
            ui.weak("(or shift-drag on the timeline)");
        });
        ui.horizontal(|ui| {
            egui::ComboBox::from_label("Tag").selected_text(self.tag.clone()).show_ui(ui, |ui| {
                for t in store.tags() {
                    ui.selectable_value(&mut self.tag, t.clone(), t.as_str());
                }
            });
            ui.add(egui::TextEdit::singleline(&mut self.note).hint_text("note").desired_width(260.0));
            if ui.add_enabled(sample.is_some(), egui::Button::new("Add annotation")).clicked()
                && let Some((name, _)) = sample
            {
                let range = (self.start.min(self.end), self.start.max(self.end));
                cmds.push(Command::Annotate(Edit::Add {
                    sample: name.to_string(),
                    range,
                    tag: self.tag.clone(),
                    note: std::mem::take(&mut self.note),
                }));
            }
            if ui.add_enabled(store.can_undo(), egui::Button::new("Undo")).clicked() {
                cmds.push(Command::Annotate(Edit::Undo));
            }
        });
        ui.separator();
        ui.horizontal(|ui| {
            egui::ComboBox::from_label("Show tag").selected_text(self.filter_tag.clone().unwrap_or_else(|| "all".into())).show_ui(
                ui,
                |ui| {
                    ui.selectable_value(&mut self.filter_tag, None, "all");
                    ui.selectable_value(&mut self.filter_tag, Some(TO_REVIEW.to_string()), TO_REVIEW);
                    for t in store.tags() {
                        ui.selectable_value(&mut self.filter_tag, Some(t.clone()), t.as_str());
                    }
                },
            );
            ui.add(egui::TextEdit::singleline(&mut self.filter_text).hint_text("sample or note contains").desired_width(160.0));
            let open = store.all().iter().filter(|a| a.is_suggested()).count();
            // The file's name (the whole path on hover: a temporary folder's would make every
            // screenshot differ).
            let name = store.path().file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            ui.weak(format!("{} in {name} ({open} suggested, to review)", store.all().len()))
                .on_hover_text(store.path().display().to_string());
        });
        let needle = self.filter_text.to_lowercase();
        let shown: Vec<Annotation> = store
            .all()
            .iter()
            .filter(|a| match self.filter_tag.as_deref() {
                None => true,
                Some(TO_REVIEW) => a.is_suggested(),
                Some(t) => a.tag == t,
            })
            .filter(|a| needle.is_empty() || a.sample.to_lowercase().contains(&needle) || a.note.to_lowercase().contains(&needle))
            .cloned()
            .collect();
        egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
            egui::Grid::new("annotations").striped(true).num_columns(6).show(ui, |ui| {
                for a in &shown {
                    if ui.button("Go").on_hover_text("Show this sample and range").clicked() {
                        cmds.extend([Command::SelectByName(a.sample.clone()), Command::Seek(a.start_frame)]);
                    }
                    ui.label(&a.sample);
                    ui.label(format!("{:.1}-{:.1} s", a.start_frame as f64 / 10.0, a.end_frame as f64 / 10.0));
                    if a.is_suggested() {
                        ui.colored_label(egui::Color32::from_rgb(240, 180, 30), &a.tag);
                    } else {
                        ui.label(&a.tag);
                    }
                    match &mut self.editing {
                        Some((id, text)) if *id == a.id => {
                            let r = ui.text_edit_singleline(text);
                            if r.lost_focus() {
                                cmds.push(Command::Annotate(Edit::Note { id: a.id, note: text.clone() }));
                            }
                        }
                        _ => {
                            let note = if a.note.is_empty() { "(no note)" } else { a.note.as_str() };
                            if ui.add(egui::Label::new(note).sense(egui::Sense::click())).on_hover_text("Click to edit the note").clicked()
                            {
                                self.editing = Some((a.id, a.note.clone()));
                            }
                        }
                    }
                    ui.horizontal(|ui| {
                        if a.is_suggested() {
                            if ui
                                .button("Accept")
                                .on_hover_text("A normal annotation, tagged with the rule's name (A: the one at the playhead)")
                                .clicked()
                            {
                                cmds.push(Command::Annotate(Edit::Accept(a.id)));
                            }
                            if ui.button("Reject").on_hover_text("Kept as rejected: not proposed again for this checkpoint (R)").clicked() {
                                cmds.push(Command::Annotate(Edit::Reject(a.id)));
                            }
                        }
                        if ui.button("Delete").clicked() {
                            cmds.push(Command::Annotate(Edit::Delete(a.id)));
                        }
                    });
                    ui.end_row();
                }
            });
        });
        if cmds.iter().any(|c| matches!(c, Command::Annotate(Edit::Note { .. }))) {
            self.editing = None;
        }
    }
}
