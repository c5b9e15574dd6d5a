//! The sample browser: every sample with its scenario, S1/S2/S3, the class the behaviour
//! classifier recognises in the generated behaviour, whether the loaded checkpoint was trained
//! on it, length, performer, setup and
//! annotation count, sortable by any column and filtered by scenario, text and "misrecognised"
//! (the failure candidates), with one click to tag the selected one. With a checkpoint B (the
//! A/B view) each row also has B's S1–S3 and B − A, and a filter lists the samples whose
//! annotated failures B fixed, still fails, or where B fails newly.

use eframe::egui;

use crate::data::{Dataset, ScenarioId};
use crate::eval::Evaluation;

use super::command::{Command, Edit};
use super::state::State;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Column {
    Name,
    Scenario,
    Performer,
    Setup,
    Length,
    S1,
    S2,
    S3,
}

pub struct Browser {
    pub filter: String,
    pub scenario: Option<ScenarioId>,
    pub sort: Column,
    pub ascending: bool,
    /// Only the samples whose generated behaviour is recognised as another class.
    pub misrecognised_only: bool,
    /// With a checkpoint B: only the samples with an annotated failure of this outcome under
    /// B (or a failure only B shows).
    pub versus: Option<VersusFilter>,
    /// Bring the selected row into view on the next frame (set when the selection changes).
    pub scroll_to_selection: bool,
    /// Rows in display order (dataset indices), rebuilt when something changes.
    rows: Option<Vec<usize>>,
    /// Each sample's side of the folder's own split (computed with the rows).
    sides: Vec<crate::data::windows::SplitSide>,
    key: (String, Option<ScenarioId>, Column, bool, bool, Option<VersusFilter>),
}

/// A checkpoint's file name from its description or path.
fn short_name(text: &str) -> &str {
    text.rsplit('/').next().unwrap_or(text)
}

/// The A/B view's filter of the browser.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VersusFilter {
    Fixed,
    StillFailing,
    NewlyFailing,
}

impl VersusFilter {
    pub const ALL: [VersusFilter; 3] = [VersusFilter::Fixed, VersusFilter::StillFailing, VersusFilter::NewlyFailing];

    pub fn name(self) -> &'static str {
        match self {
            VersusFilter::Fixed => "fixed",
            VersusFilter::StillFailing => "still failing",
            VersusFilter::NewlyFailing => "newly failing",
        }
    }

    /// Whether `sample` is listed under this filter by `report`.
    pub fn admits(self, report: &crate::ab::AbReport, sample: &str) -> bool {
        use crate::ab::Outcome;
        match self {
            VersusFilter::Fixed => report.annotated.iter().any(|r| r.sample == sample && r.outcome == Outcome::Fixed),
            VersusFilter::StillFailing => report.annotated.iter().any(|r| r.sample == sample && r.outcome == Outcome::StillFailing),
            VersusFilter::NewlyFailing => report.newly_failing.iter().any(|f| f.sample == sample),
        }
    }

    /// How many samples `report` lists under this filter.
    pub fn count(self, report: &crate::ab::AbReport) -> usize {
        let mut names: Vec<&str> = match self {
            VersusFilter::Fixed | VersusFilter::StillFailing => {
                report.annotated.iter().filter(|r| self.admits(report, &r.sample)).map(|r| r.sample.as_str()).collect()
            }
            VersusFilter::NewlyFailing => report.newly_failing.iter().map(|f| f.sample.as_str()).collect(),
        };
        names.sort_unstable();
        names.dedup();
        names.len()
    }
}

impl Default for Browser {
    fn default() -> Self {
        Browser {
            filter: String::new(),
            scenario: None,
            sort: Column::Name,
            ascending: true,
            misrecognised_only: false,
            versus: None,
            scroll_to_selection: false,
            rows: None,
            sides: Vec::new(),
            key: (String::new(), None, Column::Name, true, false, None),
        }
    }
}

/// The tag "Tag as misrecognised" writes for a behaviour recognised as `class`.
pub fn misrecognised_tag(class: &str) -> String {
    format!("misrecognised:{class}")
}

/// One row's values.
struct Row {
    name: String,
    scenario: ScenarioId,
    performer: u16,
    setup: u16,
    seconds: f64,
    split: &'static str,
    /// Whether the loaded checkpoint was trained on this recording (None: not evaluated yet).
    seen: Option<bool>,
    s: Option<[f64; 3]>,
    /// A generator that samples: S1–S3 are its draws' mean, and this their spread (m).
    spread: Option<f64>,
    /// The recognised class of the generated behaviour, its probability, and whether it is
    /// another class than the sample's.
    recognised: Option<(String, f64, bool)>,
    /// Checkpoint B's S1–S3 of the same sample (the A/B view).
    b: Option<[f64; 3]>,
}

fn row(
    data: &Dataset,
    eval: Option<&Evaluation>,
    result_of: &[Option<usize>],
    sides: &[crate::data::windows::SplitSide],
    versus: Option<&crate::ab::AbReport>,
    i: usize,
) -> Row {
    let s = &data.samples[i];
    let result = result_of.get(i).copied().flatten();
    let scores = result.and_then(|r| eval.map(|e| e.results[r].scores));
    let draws = result.and_then(|r| eval.and_then(|e| e.report.samples.get(r))).and_then(|sample| sample.draws);
    let recognised = result.and_then(|r| eval.and_then(|e| e.report.samples.get(r))).and_then(|sample| {
        let class = sample.recognised.clone()?;
        let other = class != crate::recognition::class_of(s.id.scenario);
        Some((class, sample.recognised_confidence.unwrap_or(f64::NAN), other))
    });
    Row {
        name: s.id.to_string(),
        scenario: s.id.scenario,
        performer: s.id.performer,
        setup: s.id.setup,
        seconds: s.features.len() as f64 / crate::data::extraction::MODEL_HZ as f64,
        split: sides.get(i).map_or("", |x| x.name()),
        seen: result.and_then(|r| eval.and_then(|e| e.report.samples.get(r))).map(|sample| sample.seen_by_checkpoint),
        s: draws.map(|d| d.s).or(scores.map(|x| [x.s1, x.s2, x.s3])),
        spread: draws.map(|d| d.spread),
        recognised,
        b: versus.and_then(|r| r.samples.iter().find(|x| x.sample == s.id.to_string())).map(|x| x.b.s),
    }
}

impl Browser {
    /// The data or the scores changed: rebuild the rows.
    pub fn invalidate(&mut self) {
        self.rows = None;
    }

    /// Draws the browser; a click selects, "Tag as" annotates.
    pub fn ui(&mut self, ui: &mut egui::Ui, state: &State, cmds: &mut Vec<Command>) {
        ui.heading("Samples");
        let Some(data) = state.dataset.as_deref() else {
            ui.label("No dataset loaded.");
            return;
        };
        let (eval, result_of, annotations) = (state.evaluation.as_deref(), state.results_by_sample(), state.annotations.as_ref());
        let versus = state.versus.as_ref().and_then(|v| v.report.as_deref());
        if versus.is_none() {
            self.versus = None;
        }
        let selected = state.selected_sample();
        // Samples that could not be read were skipped: say so where the samples are listed.
        if !data.skipped.is_empty() {
            let text = format!("{} sample(s) skipped: they cannot be read (hover for which)", data.skipped.len());
            let lines: Vec<String> = data.skipped.iter().map(|w| w.to_string()).collect();
            ui.colored_label(ui.visuals().warn_fg_color, text).on_hover_text(lines.join("\n"));
        }
        let mut scenarios: Vec<ScenarioId> = data.samples.iter().map(|s| s.id.scenario).collect();
        scenarios.sort();
        scenarios.dedup();
        ui.horizontal(|ui| {
            egui::ComboBox::from_label("Scenario").selected_text(self.scenario.map_or("all".to_string(), |s| s.to_string())).show_ui(
                ui,
                |ui| {
                    ui.selectable_value(&mut self.scenario, None, "all");
                    for s in &scenarios {
                        ui.selectable_value(&mut self.scenario, Some(*s), s.label());
                    }
                },
            );
            let recognition = eval.is_some_and(|e| e.report.recognition.is_some());
            ui.add_enabled(recognition, egui::Checkbox::new(&mut self.misrecognised_only, "misrecognised")).on_hover_text(
                "Only the samples whose generated behaviour the behaviour classifier recognises as another class: the failure candidates",
            );
            if self.rows.is_none() || self.sides.len() != data.samples.len() {
                self.sides = data.splits();
            }
            let current = selected.filter(|&i| i < data.samples.len()).map(|i| (i, row(data, eval, result_of, &self.sides, versus, i)));
            let wrong = current.as_ref().and_then(|(i, r)| r.recognised.as_ref().filter(|x| x.2).map(|x| (*i, x.0.clone())));
            let label =
                wrong.as_ref().map_or_else(|| "Tag as misrecognised".to_string(), |(_, c)| format!("Tag as {}", misrecognised_tag(c)));
            if ui
                .add_enabled(wrong.is_some() && annotations.is_some(), egui::Button::new(label))
                .on_hover_text("Annotate the selected sample, its whole length, with the class it was mistaken for")
                .clicked()
            {
                cmds.extend(wrong.map(|(index, c)| Command::Annotate(Edit::TagWholeSample { index, tag: misrecognised_tag(&c) })));
            }
        });
        if let Some(report) = versus {
            ui.horizontal(|ui| {
                let text = self.versus.map_or("every sample".to_string(), |f| format!("{} under B", f.name()));
                egui::ComboBox::from_label(format!("A/B (B: {})", short_name(&report.b))).selected_text(text).show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.versus, None, "every sample");
                    for f in VersusFilter::ALL {
                        ui.selectable_value(&mut self.versus, Some(f), format!("{} under B ({})", f.name(), f.count(report)));
                    }
                })
                .response
                .on_hover_text("Annotated failures (reviewed annotations whose tag or suggestion names a rule) that B fixed or still fails, judged by A's thresholds; or samples where B fails by a rule where A did not");
                if let Some(share) = report.fixed_share() {
                    ui.label(format!("{:.0} % of A's annotated failures fixed", 100.0 * share));
                }
            });
        }
        ui.horizontal(|ui| {
            ui.label("Find");
            ui.add(egui::TextEdit::singleline(&mut self.filter).hint_text("e.g. P003 or A005").desired_width(150.0));
            if !self.filter.is_empty() && ui.small_button("Clear").clicked() {
                self.filter.clear();
            }
        });
        let sides = std::mem::take(&mut self.sides);
        self.refresh_rows(data, eval, result_of, &sides, versus);
        let rows = self.rows.clone().unwrap_or_default();
        ui.label(format!("{} of {} samples", rows.len(), data.samples.len()));
        // Only the rows in view are laid out (the real dataset has 5,250 samples): one row
        // height for all, the header as row 0.
        let spacing = [10.0, ui.spacing().item_spacing.y];
        let row_height = ui.spacing().interact_size.y;
        let mut area = egui::ScrollArea::both().auto_shrink([false, false]);
        if let Some(k) = selected.filter(|_| self.scroll_to_selection).and_then(|i| rows.iter().position(|&r| r == i)) {
            self.scroll_to_selection = false;
            let y = (k + 1) as f32 * (row_height + spacing[1]) - ui.available_height() / 2.0;
            area = area.vertical_scroll_offset(y.max(0.0));
        }
        area.show_rows(ui, row_height, rows.len() + 1, |ui, range| {
            egui::Grid::new("samples")
                .striped(true)
                .num_columns(if versus.is_some() { 13 } else { 11 })
                .spacing(spacing)
                .min_row_height(row_height)
                .show(ui, |ui| {
                    if range.start == 0 {
                        self.columns(ui, versus.is_some());
                    }
                    for &i in &rows[range.start.saturating_sub(1)..range.end.saturating_sub(1)] {
                        let r = row(data, eval, result_of, &sides, versus, i);
                        if ui.selectable_label(selected == Some(i), r.name.as_str()).on_hover_text(r.scenario.label()).clicked() {
                            cmds.push(Command::Select(i));
                        }
                        row_cells(ui, &r, annotations, versus.is_some());
                        ui.end_row();
                    }
                });
        });
        self.sides = sides;
    }

    /// Rebuilds the shown rows' order when the data, the filter, the scenario, the sort or the
    /// "misrecognised" switch changed.
    fn refresh_rows(
        &mut self,
        data: &Dataset,
        eval: Option<&Evaluation>,
        result_of: &[Option<usize>],
        sides: &[crate::data::windows::SplitSide],
        versus: Option<&crate::ab::AbReport>,
    ) {
        let key = (self.filter.clone(), self.scenario, self.sort, self.ascending, self.misrecognised_only, self.versus);
        if self.rows.is_none() || key != self.key {
            self.key = key;
            let needle = self.filter.to_ascii_lowercase();
            let mut rows: Vec<(usize, Row)> = (0..data.samples.len())
                .map(|i| (i, row(data, eval, result_of, sides, versus, i)))
                .filter(|(_, r)| self.scenario.is_none_or(|s| s == r.scenario))
                .filter(|(_, r)| match (self.versus, versus) {
                    (Some(f), Some(report)) => f.admits(report, &r.name),
                    _ => true,
                })
                .filter(|(_, r)| !self.misrecognised_only || r.recognised.as_ref().is_some_and(|x| x.2))
                .filter(|(_, r)| {
                    needle.is_empty()
                        || r.name.to_ascii_lowercase().contains(&needle)
                        || r.scenario.label().to_ascii_lowercase().contains(&needle)
                })
                .collect();
            let f = |r: &Row| -> f64 {
                match self.sort {
                    Column::S1 => r.s.map_or(f64::INFINITY, |s| s[0]),
                    Column::S2 => r.s.map_or(f64::INFINITY, |s| s[1]),
                    Column::S3 => r.s.map_or(f64::INFINITY, |s| s[2]),
                    Column::Length => r.seconds,
                    Column::Performer => r.performer as f64,
                    Column::Setup => r.setup as f64,
                    Column::Scenario => r.scenario.0 as f64,
                    Column::Name => 0.0,
                }
            };
            rows.sort_by(|(ia, a), (ib, b)| {
                let o = f(a).total_cmp(&f(b)).then_with(|| data.samples[*ia].id.cmp(&data.samples[*ib].id));
                if self.ascending { o } else { o.reverse() }
            });
            self.rows = Some(rows.into_iter().map(|(i, _)| i).collect());
        }
    }

    /// The header row: the scores next to the name, so that they are in view at the default
    /// width; the rest (also in the name) after them.
    fn columns(&mut self, ui: &mut egui::Ui, versus: bool) {
        for (col, title) in
            [(Column::Name, "Sample"), (Column::Scenario, "Scen."), (Column::S1, "S1"), (Column::S2, "S2"), (Column::S3, "S3")]
        {
            self.header(ui, col, title);
        }
        if versus {
            ui.strong("B: S1 / S2 / S3").on_hover_text("Checkpoint B's scores of the same sample (its first draw)");
            ui.strong("B − A").on_hover_text("B's S1 + S2 + S3 less A's: negative (green) where B is closer to the recording");
        }
        ui.strong("Recognised").on_hover_text("The class the behaviour classifier recognises in the generated behaviour (docs/metrics.md)");
        ui.strong("Model").on_hover_text("Whether the loaded checkpoint was trained on the sample (\"trained\") or not (\"held out\"); hover a row for the folder's own split");
        for (col, title) in [(Column::Length, "Len s"), (Column::Performer, "Perf."), (Column::Setup, "Setup")] {
            self.header(ui, col, title);
        }
        ui.strong("Notes").on_hover_text("Annotations of the sample");
        ui.end_row();
    }

    fn header(&mut self, ui: &mut egui::Ui, col: Column, title: &str) {
        let arrow = if self.sort == col { if self.ascending { " ^" } else { " v" } } else { "" };
        if ui
            .add(egui::Button::new(egui::RichText::new(format!("{title}{arrow}")).strong()).frame(false))
            .on_hover_text("Sort by this column")
            .clicked()
        {
            if self.sort == col {
                self.ascending = !self.ascending;
            } else {
                self.sort = col;
                self.ascending = true;
            }
        }
    }
}

/// A sample's cells after its name: scenario, S1–S3, what it was recognised as, its split,
/// length, performer, setup and annotations.
fn row_cells(ui: &mut egui::Ui, r: &Row, annotations: Option<&crate::annotate::Store>, versus: bool) {
    ui.label(r.scenario.to_string());
    match r.s {
        Some(s) => {
            for v in s {
                let cell = ui.monospace(format!("{v:.3}"));
                if let Some(spread) = r.spread {
                    cell.on_hover_text(format!(
                        "the mean over the generator's draws; they spread {spread:.3} m (mean distance between two)"
                    ));
                }
            }
        }
        None => {
            for _ in 0..3 {
                ui.weak("–");
            }
        }
    }
    if versus && r.b.is_none() {
        ui.weak("–");
        ui.weak("–");
    }
    if let Some(b) = r.b.filter(|_| versus) {
        ui.monospace(format!("{:.3} / {:.3} / {:.3}", b[0], b[1], b[2]));
        match r.s {
            Some(a) => {
                let d = b.iter().sum::<f64>() - a.iter().sum::<f64>();
                let color = if d < 0.0 { egui::Color32::from_rgb(90, 190, 110) } else { ui.visuals().warn_fg_color };
                ui.colored_label(color, egui::RichText::new(format!("{d:+.3}")).monospace());
            }
            None => {
                ui.weak("–");
            }
        }
    }
    match &r.recognised {
        Some((class, p, wrong)) => {
            let text = format!("{class} {:.0}%", 100.0 * p);
            let hover = format!("recognised as {class} (p = {p:.2}); the sample's class: {}", crate::recognition::class_of(r.scenario));
            if *wrong {
                ui.colored_label(ui.visuals().warn_fg_color, text).on_hover_text(hover);
            } else {
                ui.label(text).on_hover_text(hover);
            }
        }
        None => {
            ui.weak("–");
        }
    }
    let split = format!("the folder's own split: {}", r.split);
    match r.seen {
        Some(true) => ui.label("trained").on_hover_text(split),
        Some(false) => ui.label("held out").on_hover_text(split),
        None => ui.weak(r.split).on_hover_text(split),
    };
    ui.label(format!("{:.1}", r.seconds));
    ui.label(format!("{}", r.performer));
    ui.label(format!("{}", r.setup));
    let notes = annotations.map_or(0, |a| a.for_sample(&r.name).count());
    if notes > 0 {
        ui.label(notes.to_string());
    } else {
        ui.label("");
    }
}
