//! PNG charts for reports (plotters on a pixel buffer, encoded with png, written atomically):
//! panels of bars (one bar per method) and panels of lines (one line per run over epochs).

use std::path::Path;

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

/// One panel of bars: a bar per label.
pub struct BarPanel {
    pub title: String,
    pub y_label: String,
    /// (label, value, grey = a baseline).
    pub bars: Vec<(String, f64, bool)>,
}

/// One panel of lines: a line per series over x.
pub struct LinePanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<(String, Vec<(f64, f64)>)>,
}

/// Colours of the methods, in order (a colour-blind-safe palette, Okabe–Ito).
const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(240, 228, 66),
];
const GREY: RGBColor = RGBColor(170, 170, 170);

/// The font plotters draws text with (the one the workbench uses too), registered once.
fn ensure_font() {
    static FONT: std::sync::Once = std::sync::Once::new();
    FONT.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary; an error here would be a
        // build problem, and the charts would only lack text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// Why a chart could not be made (each names the file).
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{}: cannot draw the chart: {message}", path.display())]
    Draw { path: std::path::PathBuf, message: String },
    #[error("{}: cannot write: {source}", path.display())]
    Write { path: std::path::PathBuf, source: std::io::Error },
}

/// What plotters said while drawing (the file is named by [`render`]).
struct DrawFailed(String);

fn draw_err<E: std::fmt::Display>(e: E) -> DrawFailed {
    DrawFailed(e.to_string())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// `panels` areas side by side, `panel_size` each, filled by `draw`, written to `path` as PNG.
fn render(
    path: &Path,
    panels: usize,
    panel_size: (u32, u32),
    draw: impl FnOnce(&[Area<'_>]) -> Result<(), DrawFailed>,
) -> Result<(), PlotError> {
    ensure_font();
    let (w, h) = (panel_size.0 * panels.max(1) as u32, panel_size.1);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let at = |DrawFailed(message)| PlotError::Draw { path: path.to_path_buf(), message };
        draw(&root.split_evenly((1, panels.max(1)))).map_err(at)?;
        root.present().map_err(draw_err).map_err(at)?;
    }
    write_png(path, &buf, w, h)
}

/// Panels side by side, `panel_size` each, written to `path` as PNG.
pub fn bar_panels(path: &Path, panels: &[BarPanel], panel_size: (u32, u32)) -> Result<(), PlotError> {
    render(path, panels.len(), panel_size, |areas| {
        for (panel, area) in panels.iter().zip(areas) {
            // Horizontal bars, the first label on top: long labels fit on the left.
            let n = panel.bars.len().max(1);
            let right = panel.bars.iter().map(|b| b.1).fold(0.0f64, f64::max).max(1e-6) * 1.2;
            let row = |i: usize| (n - 1 - i) as i32;
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(130)
                .build_cartesian_2d(0.0..right, (0..n as i32 - 1).into_segmented())
                .map_err(draw_err)?;
            let labels: Vec<String> = panel.bars.iter().map(|b| b.0.clone()).collect();
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(n)
                .y_label_style(("sans-serif", 15))
                .y_label_formatter(&|v| match v {
                    SegmentValue::CenterOf(r) => labels.get(n - 1 - *r as usize).cloned().unwrap_or_default(),
                    _ => String::new(),
                })
                .x_desc(&panel.y_label)
                .x_label_formatter(&|v| format!("{v:.3}"))
                .draw()
                .map_err(draw_err)?;
            let mut colour = 0;
            for (i, (_, v, grey)) in panel.bars.iter().enumerate() {
                let c = if *grey {
                    GREY
                } else {
                    colour += 1;
                    PALETTE[(colour - 1) % PALETTE.len()]
                };
                let mut bar = Rectangle::new([(0.0, SegmentValue::Exact(row(i))), (*v, SegmentValue::Exact(row(i) + 1))], c.filled());
                bar.set_margin(5, 5, 0, 0);
                chart.draw_series(std::iter::once(bar)).map_err(draw_err)?;
                chart
                    .draw_series(std::iter::once(Text::new(format!(" {v:.3}"), (*v, SegmentValue::CenterOf(row(i))), ("sans-serif", 14))))
                    .map_err(draw_err)?;
            }
        }
        Ok(())
    })
}

/// Panels side by side, `panel_size` each, written to `path` as PNG.
pub fn line_panels(path: &Path, panels: &[LinePanel], panel_size: (u32, u32)) -> Result<(), PlotError> {
    render(path, panels.len(), panel_size, |areas| {
        for (panel, area) in panels.iter().zip(areas) {
            let points = panel.lines.iter().flat_map(|l| l.1.iter());
            let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
            for &(x, y) in points {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
            if !x0.is_finite() {
                (x0, x1) = (0.0, 1.0);
            }
            if x1 <= x0 {
                x1 = x0 + 1.0;
            }
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, 0.0..(y1.max(1e-6) * 1.1))
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .x_desc(&panel.x_label)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_desc(&panel.y_label)
                .y_label_formatter(&|v| format!("{v:.3}"))
                .draw()
                .map_err(draw_err)?;
            for (k, (name, pts)) in panel.lines.iter().enumerate() {
                let c = PALETTE[k % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(draw_err)?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            }
            if !panel.lines.is_empty() {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 14))
                    .draw()
                    .map_err(draw_err)?;
            }
        }
        Ok(())
    })
}

/// Pairs of points: where something was asked to go and where it went.
pub struct PairSeries {
    pub name: String,
    /// (target, reached), each (x, y).
    pub pairs: Vec<((f64, f64), (f64, f64))>,
}

/// One chart of targets (grey rings) and reached points (filled, a colour per series), each
/// pair joined by a thin line.
pub fn pair_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[PairSeries],
    size: (u32, u32),
) -> Result<(), PlotError> {
    render(path, 1, size, |areas| {
        let all = series.iter().flat_map(|s| s.pairs.iter().flat_map(|(a, b)| [*a, *b]));
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (x, y) in all {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = |a: f64, b: f64| ((b - a).max(0.05)) * 0.08;
        let (px, py) = (pad(x0, x1), pad(y0, y1));
        let mut chart = ChartBuilder::on(&areas[0])
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.2}"))
            .draw()
            .map_err(draw_err)?;
        if let Some(first) = series.first() {
            chart
                .draw_series(first.pairs.iter().map(|(t, _)| Circle::new(*t, 6, GREY.stroke_width(2))))
                .map_err(draw_err)?
                .label("user's hand target")
                .legend(|(x, y)| Circle::new((x + 10, y), 5, GREY.stroke_width(2)));
        }
        for (k, s) in series.iter().enumerate() {
            let c = [PALETTE[5], PALETTE[0], PALETTE[2], RGBColor(60, 60, 60)][k % 4];
            // A fourth series (a reference, e.g. where the user's hand really was) is drawn small.
            let r_px = if k == 3 { 3 } else { 5 };
            chart
                .draw_series(s.pairs.iter().map(|(t, r)| PathElement::new(vec![*t, *r], c.mix(0.35).stroke_width(1))))
                .map_err(draw_err)?;
            chart
                .draw_series(s.pairs.iter().map(|(_, r)| Circle::new(*r, r_px, c.filled())))
                .map_err(draw_err)?
                .label(s.name.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), r_px, c.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
        Ok(())
    })
}

/// Encodes an RGB buffer as PNG, atomically.
pub fn write_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<(), PlotError> {
    crate::fsutil::write_atomically(path, |out| {
        let mut enc = png::Encoder::new(out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer.write_image_data(rgb).map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
    .map_err(|source| PlotError::Write { path: path.to_path_buf(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        (info.width, info.height, buf)
    }

    #[test]
    fn bar_and_line_charts_are_pngs_with_ink() {
        let dir = tempfile::tempdir().unwrap();
        let bars = dir.path().join("bars.png");
        let panel = BarPanel {
            title: "S1".into(),
            y_label: "m".into(),
            bars: vec![("full".into(), 0.02, false), ("stand-still".into(), 0.05, true)],
        };
        bar_panels(&bars, &[panel], (300, 240)).unwrap();
        let (w, h, px) = decode(&bars);
        assert_eq!((w, h), (300, 240));
        // Some pixels are the first palette colour (the bar), some grey (the baseline).
        let has = |c: RGBColor| px.chunks(3).any(|p| p == [c.0, c.1, c.2]);
        assert!(has(PALETTE[0]) && has(GREY));
        let lines = dir.path().join("lines.png");
        let panel = LinePanel {
            title: "val".into(),
            x_label: "epoch".into(),
            y_label: "S".into(),
            lines: vec![("a".into(), vec![(1.0, 0.3), (2.0, 0.2)])],
        };
        line_panels(&lines, &[panel], (320, 200)).unwrap();
        let (_, _, px) = decode(&lines);
        assert!(px.chunks(3).any(|p| p == [PALETTE[0].0, PALETTE[0].1, PALETTE[0].2]));
        // Nothing but the two charts is left in the folder (no temporary file of any name).
        let mut left: Vec<String> =
            std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        assert_eq!(left, ["bars.png", "lines.png"]);
    }
}
