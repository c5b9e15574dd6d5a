//! The plots under the timeline (egui_plot): a sample's curves over time, linked to the
//! timeline cursor; S1–S3 per scenario for the model and its baselines.

use eframe::egui;
use egui_plot::{Bar, BarChart, Legend, Line, Plot, PlotPoints, VLine};

use super::command::Command;
use super::state::Current;
use super::timeline::Playback;
use crate::data::extraction::MODEL_HZ;
use crate::eval::Evaluation;
use crate::inspect::key_joint_errors;
use crate::robot::PepperJoint;

const GT: egui::Color32 = egui::Color32::from_rgb(160, 162, 170);
const GEN: egui::Color32 = egui::Color32::from_rgb(245, 120, 30);
/// The intervals' whiskers: near white, so they read on the dark plot over the orange and the greys.
const WHISKER: egui::Color32 = egui::Color32::from_rgb(235, 235, 240);

/// The band of a sampling generator's draws: the generated orange, dimmed.
const BAND: egui::Color32 = egui::Color32::from_rgb(130, 80, 40);

fn seconds(i: usize) -> f64 {
    i as f64 / MODEL_HZ as f64
}

/// The lowest and highest of angle `k` over the draws at each step (None for fewer than two).
fn draw_band(draws: &[crate::generate::Behaviour], k: usize) -> Option<(PlotPoints<'static>, PlotPoints<'static>)> {
    if draws.len() < 2 {
        return None;
    }
    let len = draws.iter().map(|b| b.len()).min().unwrap_or(0);
    let at = |i: usize| draws.iter().map(move |b| b.angles[i].0[k]);
    let low: PlotPoints = (0..len).map(|i| [seconds(i), at(i).fold(f64::INFINITY, f64::min)]).collect();
    let high: PlotPoints = (0..len).map(|i| [seconds(i), at(i).fold(f64::NEG_INFINITY, f64::max)]).collect();
    Some((low, high))
}

/// Per-joint error of head and wrists, and each angle of B_gt vs B_gen, over time; a click on
/// a plot moves the timeline there.
pub fn sample_curves(ui: &mut egui::Ui, current: Option<&Current>, playback: &Playback, cmds: &mut Vec<Command>) {
    let Some(c) = current else {
        ui.label("Select a sample.");
        return;
    };
    let cursor = seconds(playback.frame());
    let strong = ui.visuals().strong_text_color();
    let height = (ui.available_height() - 8.0).max(80.0);
    let width = ui.available_width();
    let mut seek = None;
    ui.horizontal(|ui| {
        ui.vertical(|ui| {
            ui.set_width(width * 0.42);
            ui.label("Distance between ground truth and generated (m)");
            let plot = Plot::new("key joint errors")
                .height(height - 20.0)
                .legend(Legend::default())
                .allow_scroll(false)
                .include_y(0.0)
                .x_axis_label("s");
            let r = plot.show(ui, |p| {
                if let Some(generated) = c.generated() {
                    let names = ["head", "L wrist", "R wrist"];
                    let colors = [
                        egui::Color32::from_rgb(90, 200, 120),
                        egui::Color32::from_rgb(90, 150, 250),
                        egui::Color32::from_rgb(240, 90, 90),
                    ];
                    for ((e, name), color) in key_joint_errors(c.ground_truth(), generated).iter().zip(names).zip(colors) {
                        let pts: PlotPoints = e.iter().enumerate().map(|(i, v)| [seconds(i), *v]).collect();
                        p.line(Line::new(name, pts).color(color));
                    }
                }
                p.vline(VLine::new("now", cursor).color(strong));
                p.pointer_coordinate()
            });
            if r.response.clicked() {
                seek = r.inner.map(|pt| pt.x);
            }
        });
        ui.vertical(|ui| {
            ui.label(if c.draws().len() > 1 {
                "Angles (rad): ground truth grey, generated orange, the draws' range brown"
            } else {
                "Angles (rad): ground truth grey, generated orange"
            });
            let joints = PepperJoint::ALL;
            let columns = 5;
            let small_h = ((height - 20.0) / 2.0 - 14.0).max(40.0);
            let small_w = ((ui.available_width() - 4.0 * columns as f32) / columns as f32).max(60.0);
            egui::Grid::new("angle plots").num_columns(columns).spacing([4.0, 2.0]).show(ui, |ui| {
                for (k, j) in joints.iter().enumerate() {
                    ui.vertical(|ui| {
                        ui.small(j.name());
                        let (lo, hi) = j.limits();
                        let plot = Plot::new(("angle", k))
                            .height(small_h)
                            .width(small_w)
                            .show_axes([false, true])
                            .allow_drag(false)
                            .allow_zoom(false)
                            .allow_scroll(false)
                            .include_y(lo)
                            .include_y(hi);
                        let r = plot.show(ui, |p| {
                            let series = |b: &crate::generate::Behaviour| -> PlotPoints {
                                b.angles.iter().enumerate().map(|(i, a)| [seconds(i), a.0[k]]).collect()
                            };
                            // A sampling generator's draws: their band (lowest to highest draw
                            // at each step), faint, around the ground truth.
                            if let Some((low, high)) = draw_band(c.draws(), k) {
                                p.line(Line::new("draws (band)", low).color(BAND));
                                p.line(Line::new("draws (band)", high).color(BAND));
                            }
                            p.line(Line::new("ground truth", series(c.ground_truth())).color(GT));
                            if let Some(g) = c.generated() {
                                p.line(Line::new("generated", series(g)).color(GEN));
                            }
                            p.vline(VLine::new("now", cursor).color(strong));
                            p.pointer_coordinate()
                        });
                        if r.response.clicked() {
                            seek = r.inner.map(|pt| pt.x);
                        }
                    });
                    if k % columns == columns - 1 {
                        ui.end_row();
                    }
                }
            });
        });
    });
    if let Some(x) = seek {
        cmds.push(Command::Seek((x.max(0.0) * MODEL_HZ as f64).round() as usize));
    }
}

/// S1, S2, S3 per scenario: the model in colour, each baseline in grey beside it, one legend
/// of the methods above the three charts, values on hover. The charts keep a readable height
/// (the panel scrolls when it is shorter).
/// The Scenario scores tab's own state: whether it shows the annotated ranges only, and that
/// report, computed once per evaluation and version of the annotations.
#[derive(Default)]
pub struct ScoresPanel {
    pub annotated_only: bool,
    cache: Option<(ScoresKey, Result<Vec<crate::targeted::TagReport>, String>)>,
}

/// What the annotated report was computed from.
type ScoresKey = (usize, usize, u64, String);

impl ScoresPanel {
    /// The tab: the switch, then the bars per scenario or the annotated ranges per tag.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        eval: Option<&std::sync::Arc<Evaluation>>,
        baselines: Option<&Evaluation>,
        dataset: Option<&crate::data::Dataset>,
        store: Option<&crate::annotate::Store>,
    ) {
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.annotated_only, "Annotated only").on_hover_text(
                "The annotated ranges per tag, scored on their own frames, beside the rest of the data (behave eval --annotated)",
            );
        });
        if !self.annotated_only {
            scenario_bars(ui, eval.map(|e| e.as_ref()), baselines);
            return;
        }
        let (Some(e), Some(d), Some(store)) = (eval, dataset, store) else {
            ui.label("The annotated ranges need an evaluation and the dataset's annotations.");
            return;
        };
        let newest = store.all().iter().map(|a| a.modified_unix).max().unwrap_or(0);
        let tags: String = store.all().iter().map(|a| a.tag.as_str()).collect::<Vec<_>>().join("\u{1}");
        let key: ScoresKey = (std::sync::Arc::as_ptr(e) as usize, store.all().len(), newest, tags);
        if self.cache.as_ref().is_none_or(|(k, _)| *k != key) {
            let r = crate::targeted::report_for(e, d, store.all(), None, &store.path().display().to_string(), 0).map_err(|x| x.to_string());
            self.cache = Some((key, r));
        }
        match &self.cache.as_ref().expect("computed").1 {
            Err(why) => {
                ui.label(why);
            }
            Ok(reports) => annotated_table(ui, reports),
        }
    }
}

/// The annotated ranges per tag beside the rest, with their intervals.
fn annotated_table(ui: &mut egui::Ui, reports: &[crate::targeted::TagReport]) {
    use crate::targeted::Figure;
    let f = |x: &Figure| if x.mean.is_nan() { "—".to_string() } else { format!("{:.3}  [{:.3}, {:.3}]", x.mean, x.ci[0], x.ci[1]) };
    let pct = |x: &Option<Figure>| {
        x.as_ref().map_or("—".to_string(), |x| format!("{:.0} %  [{:.0}, {:.0}]", 100.0 * x.mean, 100.0 * x.ci[0], 100.0 * x.ci[1]))
    };
    ui.weak("Each annotated range scored on its own frames, its sample's recognition once; the rest: every sample without that tag, whole. 95 % intervals over the items.");
    egui::ScrollArea::vertical().id_salt("annotated scores").show(ui, |ui| {
        egui::Grid::new("annotated scores grid").striped(true).num_columns(7).show(ui, |ui| {
            for h in ["tag", "scored on", "items", "S1 (m)", "angle RMSE (rad)", "outside limits", "recognised"] {
                ui.strong(h);
            }
            ui.end_row();
            for r in reports {
                for (on, g) in [("annotated ranges", &r.annotated), ("the rest", &r.rest)] {
                    ui.label(&r.tag);
                    ui.label(on);
                    ui.label(g.items.to_string());
                    ui.monospace(f(&g.s1));
                    ui.monospace(f(&g.angle_rmse));
                    ui.monospace(f(&g.limit_share));
                    ui.monospace(pct(&g.recognised));
                    ui.end_row();
                }
            }
        });
    });
}

pub fn scenario_bars(ui: &mut egui::Ui, eval: Option<&Evaluation>, baselines: Option<&Evaluation>) {
    let Some(e) = eval else {
        ui.label("No evaluation yet: open a checkpoint (generation and metrics run in the background).");
        return;
    };
    let report = baselines.map_or(&e.report, |b| &b.report);
    let scenarios: Vec<&String> = report.scenarios.keys().collect();
    let methods: Vec<(String, egui::Color32, &std::collections::BTreeMap<String, crate::metrics::Summary>)> =
        std::iter::once(("model".to_string(), GEN, &report.scenarios))
            .chain(report.baselines.iter().enumerate().map(|(i, (name, m))| (format!("baseline: {name}"), baseline_gray(i), &m.scenarios)))
            .collect();
    ui.horizontal_wrapped(|ui| {
        ui.label("Bars per scenario, left to right:");
        for (name, color, _) in &methods {
            let (rect, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
            ui.painter().rect_filled(rect, 2.0, *color);
            ui.label(name.as_str());
        }
        if baselines.is_none() {
            ui.weak("(baselines are being computed…)");
        }
        ui.weak("· lower is better · whiskers: 95 % intervals over samples · hover a bar for its value");
    });
    let width = (ui.available_width() / 3.0 - 8.0).max(160.0);
    let height = (ui.available_height() - 40.0).max(SCENARIO_CHART_MIN_HEIGHT);
    egui::ScrollArea::vertical().id_salt("scenario bars").show(ui, |ui| {
        ui.horizontal(|ui| {
            for (k, measure) in ["S1", "S2", "S3"].iter().enumerate() {
                ui.vertical(|ui| {
                    ui.label(format!("{measure} per scenario (m)"));
                    let group = methods.len() as f64 + 1.0;
                    let formatter = |bar: &Bar, _: &BarChart| format!("{}\n{:.3} m", bar.name, bar.value);
                    Plot::new(("scenario bars", k))
                        .width(width)
                        .height(height)
                        .allow_drag(false)
                        .allow_scroll(false)
                        .allow_zoom(false)
                        .include_y(0.0)
                        .show_axes([false, true])
                        .show(ui, |p| {
                            for (m, (name, color, rows)) in methods.iter().enumerate() {
                                let bars: Vec<Bar> = scenarios
                                    .iter()
                                    .enumerate()
                                    .filter_map(|(i, sc)| {
                                        let s = rows.get(*sc)?;
                                        let v = [s.errors.s1, s.errors.s2, s.errors.s3][k];
                                        Some(Bar::new(i as f64 * group + m as f64, v).width(0.9).name(format!("{sc}, {name}")))
                                    })
                                    .collect();
                                p.bar_chart(BarChart::new(name.as_str(), bars).color(*color).element_formatter(Box::new(formatter)));
                                // The 95 % interval over samples as a whisker with caps.
                                for (i, sc) in scenarios.iter().enumerate() {
                                    let Some(ci) = rows.get(*sc).and_then(|s| s.ci) else { continue };
                                    let [lo, hi] = [ci.s1, ci.s2, ci.s3][k];
                                    if !(lo.is_finite() && hi.is_finite()) {
                                        continue;
                                    }
                                    let x = i as f64 * group + m as f64;
                                    let whisker = vec![[x - 0.2, lo], [x + 0.2, lo], [x, lo], [x, hi], [x - 0.2, hi], [x + 0.2, hi]];
                                    p.line(
                                        Line::new(format!("{sc}, {name}: 95 % interval {lo:.3}–{hi:.3} m"), PlotPoints::from(whisker))
                                            .color(WHISKER)
                                            .width(1.5),
                                    );
                                }
                            }
                            for (i, sc) in scenarios.iter().enumerate() {
                                p.text(
                                    egui_plot::Text::new(
                                        sc.as_str(),
                                        egui_plot::PlotPoint::new(i as f64 * group + (group - 2.0) / 2.0, 0.0),
                                        sc.as_str(),
                                    )
                                    .anchor(egui::Align2::CENTER_TOP),
                                );
                            }
                        });
                });
            }
        });
        recognition_tables(ui, report);
    });
}

/// Recognition per scenario for the ground truth, the model and each baseline, and the
/// model's confusion matrix (docs/metrics.md).
fn recognition_tables(ui: &mut egui::Ui, report: &crate::eval::Report) {
    let (Some(model), Some(truth)) = (&report.recognition, &report.ground_truth_recognition) else { return };
    ui.separator();
    ui.strong("Recognised by the behaviour classifier (%)").on_hover_text(report.classifier.clone().unwrap_or_default());
    // Row names differ from the legend's ("model", "baseline: …"): one name, one widget.
    let rows: Vec<(String, &crate::recognition::Recognition)> =
        [("ground truth".to_string(), truth), ("model's behaviours".to_string(), model)]
            .into_iter()
            .chain(report.baselines.iter().filter_map(|(k, b)| b.recognition.as_ref().map(|r| (k.clone(), r))))
            .collect();
    let scenarios: Vec<&String> = truth.per_scenario.keys().collect();
    egui::Grid::new("recognition per scenario").striped(true).spacing([12.0, 2.0]).show(ui, |ui| {
        ui.strong("");
        ui.strong("all");
        for sc in &scenarios {
            ui.strong(sc.as_str());
        }
        ui.strong("FID").on_hover_text("Fréchet distance to the ground truth's features (lower is closer)");
        ui.strong("diversity");
        ui.end_row();
        for (name, r) in &rows {
            ui.label(name.as_str());
            ui.monospace(format!("{:.0}", 100.0 * r.accuracy));
            for sc in &scenarios {
                match r.per_scenario.get(*sc) {
                    Some(v) => ui.monospace(format!("{:.0}", 100.0 * v)),
                    None => ui.weak("–"),
                };
            }
            ui.monospace(format!("{:.2}", r.fid));
            ui.monospace(format!("{:.2}", r.diversity));
            ui.end_row();
        }
    });
    ui.add_space(4.0);
    ui.strong("The model's confusion matrix (rows: the sample's class, columns: recognised)");
    let classes: Vec<&String> = {
        let mut c: Vec<&String> = model.confusion.keys().chain(model.confusion.values().flat_map(|m| m.keys())).collect();
        c.sort();
        c.dedup();
        c
    };
    egui::Grid::new("confusion").striped(true).spacing([12.0, 2.0]).show(ui, |ui| {
        ui.strong("");
        for c in &classes {
            ui.strong(c.as_str());
        }
        ui.end_row();
        for t in &classes {
            ui.label(t.as_str());
            for c in &classes {
                let n = model.confusion.get(*t).and_then(|m| m.get(*c)).copied().unwrap_or(0);
                if n == 0 {
                    ui.weak("·");
                } else if t != c {
                    ui.colored_label(ui.visuals().warn_fg_color, n.to_string());
                } else {
                    ui.monospace(n.to_string());
                }
            }
            ui.end_row();
        }
    });
}

/// The height below which the scenario charts stop shrinking (the panel scrolls instead).
pub const SCENARIO_CHART_MIN_HEIGHT: f32 = 180.0;

/// The grey of baseline `i` (lighter for each next one).
fn baseline_gray(i: usize) -> egui::Color32 {
    egui::Color32::from_gray(110u8.saturating_add(40 * i as u8))
}
