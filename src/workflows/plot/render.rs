//! How a [`Figure`] is drawn: plotters, to PNG files, SVG files and SVG text for HTML.
//!
//! Rendering needs no system font: DejaVu Sans is compiled in (`data/fonts/`, license beside
//! it) and registered with plotters' `ab_glyph` text layout. SVG files keep their text as
//! `<text>` elements (font family `sans-serif`), so a viewer may substitute its own sans font;
//! the layout was measured with DejaVu Sans.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::figure::{least_covered, tick_label, Axis, Figure, LineStyle, Panel, Rect, SeriesKind};
use crate::workflows::Error;

static FONT_BYTES: &[u8] = include_bytes!("../../../data/fonts/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
];

fn ensure_font() -> Result<(), Error> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(Error::Font)
    }
}

type DrawResult = Result<(), String>;

/// Pixel size of a text in the font of `size`, as the backend will lay it out.
fn text_size<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str, size: u32) -> (f64, f64) {
    match area.estimate_text_size(text, &(FONT, size).into_font().into()) {
        Ok((w, h)) => (f64::from(w), f64::from(h)),
        // The font is compiled in; a failure here only makes the guess coarser.
        Err(_) => (0.6 * f64::from(size) * text.chars().count() as f64, f64::from(size)),
    }
}

/// Where the labels of a panel go, in the unit square of its plotting area: the legend
/// first, then the level labels, then the event codes, each where it covers the fewest
/// curve points and no label placed before it.
struct Layout {
    /// Pixel size of the plotting area.
    px: (f64, f64),
    points: Vec<(f64, f64)>,
    taken: Vec<Rect>,
}

impl Layout {
    /// A box of `w` x `h` pixels with its lower-left corner at (x, y) in the unit square.
    fn rect(&self, x: f64, y: f64, (w, h): (f64, f64)) -> Rect {
        Rect { x0: x, y0: y, x1: x + w / self.px.0, y1: y + h / self.px.1 }
    }

    /// The least covered of `candidates`, marked as taken; the first if none is inside.
    fn take(&mut self, candidates: &[Rect]) -> Rect {
        let i = least_covered(&self.points, &self.taken, candidates).unwrap_or(0);
        let r = candidates[i];
        self.taken.push(r);
        r
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> DrawResult {
    let err = |e: &dyn fmt::Display| e.to_string();
    let limits = panel.limits();
    let ((x0, x1), (y0, y1)) = (limits.x, limits.y);
    let (y20, y21) = limits.y2.unwrap_or((y0, y1));
    let right = limits.y2.is_some();

    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 18))
        .margin(10)
        .x_label_area_size(42)
        .y_label_area_size(72)
        .right_y_label_area_size(if right { 72 } else { 0 })
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?
        .set_secondary_coord(x0..x1, y20..y21);
    let (xs, ys, y2s) = (x1 - x0, y1 - y0, y21 - y20);
    let x_tick = |v: &f64| tick_label(*v, xs);
    let y_tick = |v: &f64| tick_label(*v, ys);
    let y2_tick = |v: &f64| tick_label(*v, y2s);
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&x_tick)
        .y_label_formatter(&y_tick)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;
    if right {
        chart
            .configure_secondary_axes()
            .y_desc(&panel.y2_label)
            .y_label_formatter(&y2_tick)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()
            .map_err(|e| err(&e))?;
    }

    let plot_px = chart.plotting_area().dim_in_pixel();
    let mut layout = Layout {
        px: (f64::from(plot_px.0.max(1)), f64::from(plot_px.1.max(1))),
        points: panel.covered_points(&limits),
        taken: Vec::new(),
    };
    // From the unit square back to data coordinates of the left axis, where text is drawn.
    let at = |x: f64, y: f64| (x0 + x * xs, y0 + y * ys);

    let mut labels: Vec<String> = Vec::new();
    for s in &panel.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let finite: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
        if finite.is_empty() {
            continue;
        }
        match s.kind {
            SeriesKind::Line => {
                // Break the line at non-finite samples rather than bridging the gap.
                let mut first = true;
                let dash = match s.style {
                    LineStyle::Solid => None,
                    LineStyle::Dashed => Some((8, 4)),
                    LineStyle::Dotted => Some((2, 3)),
                };
                for segment in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())).filter(|seg| !seg.is_empty()) {
                    let points = segment.iter().copied();
                    let style = color.stroke_width(2);
                    let anno = match (s.axis, dash) {
                        (Axis::Left, None) => chart.draw_series(LineSeries::new(points, style)),
                        (Axis::Right, None) => chart.draw_secondary_series(LineSeries::new(points, style)),
                        (Axis::Left, Some((on, off))) => {
                            chart.draw_series(DashedLineSeries::new(points, on, off, style))
                        }
                        (Axis::Right, Some((on, off))) => {
                            chart.draw_secondary_series(DashedLineSeries::new(points, on, off, style))
                        }
                    }
                    .map_err(|e| err(&e))?;
                    if first && !s.label.is_empty() {
                        // Four pieces in the 20 px sample, relative to its left end: the dash
                        // pattern as the curve has it.
                        let pieces: [(i32, i32); 4] = match s.style {
                            LineStyle::Solid => [(0, 20); 4],
                            LineStyle::Dashed => [(0, 8), (12, 20), (12, 20), (12, 20)],
                            LineStyle::Dotted => [(0, 2), (5, 7), (10, 12), (15, 17)],
                        };
                        anno.label(s.label.clone()).legend(move |(x, y)| {
                            let piece =
                                |(a, b): (i32, i32)| PathElement::new(vec![(a, 0), (b, 0)], color.stroke_width(2));
                            EmptyElement::at((x, y))
                                + piece(pieces[0])
                                + piece(pieces[1])
                                + piece(pieces[2])
                                + piece(pieces[3])
                        });
                        labels.push(s.label.clone());
                    }
                    first = false;
                }
            }
            SeriesKind::Dots => {
                let dots = finite.iter().map(|&p| Circle::new(p, 1, color.mix(0.3).filled()));
                let anno = match s.axis {
                    Axis::Left => chart.draw_series(dots),
                    Axis::Right => chart.draw_secondary_series(dots),
                }
                .map_err(|e| err(&e))?;
                if !s.label.is_empty() {
                    anno.label(s.label.clone())
                        .legend(move |(x, y)| Circle::new((x + 10, y), 2, color.mix(0.5).filled()));
                    labels.push(s.label.clone());
                }
            }
            SeriesKind::Band => {
                let band = std::iter::once(Polygon::new(finite.clone(), color.mix(0.2).filled()));
                let anno = match s.axis {
                    Axis::Left => chart.draw_series(band),
                    Axis::Right => chart.draw_secondary_series(band),
                }
                .map_err(|e| err(&e))?;
                if !s.label.is_empty() {
                    anno.label(s.label.clone()).legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.mix(0.2).filled())
                    });
                    labels.push(s.label.clone());
                }
            }
            SeriesKind::Points => {
                let line = LineSeries::new(finite.iter().copied(), color.mix(0.5));
                let dots = finite.iter().map(|&p| Circle::new(p, 2, color.filled()));
                let anno = match s.axis {
                    Axis::Left => {
                        chart.draw_series(line).map_err(|e| err(&e))?;
                        chart.draw_series(dots)
                    }
                    Axis::Right => {
                        chart.draw_secondary_series(line).map_err(|e| err(&e))?;
                        chart.draw_secondary_series(dots)
                    }
                }
                .map_err(|e| err(&e))?;
                if !s.label.is_empty() {
                    anno.label(s.label.clone()).legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
                    labels.push(s.label.clone());
                }
            }
        }
    }

    // The legend's box as plotters lays it out: the lines of text, 30 px for the sample and
    // a 10 px margin all round.
    let legend = if labels.is_empty() {
        None
    } else {
        let font: TextStyle = (FONT, 12).into_font().into();
        let mut text = MultiLineText::<_, &str>::new((0, 0), &font);
        for l in &labels {
            text.push_line(l.as_str());
        }
        let (w, h) = text.estimate_dimension().unwrap_or((200, 16 * labels.len() as i32));
        let size = (f64::from(w + 50), f64::from(h + 20));
        let (bw, bh) = (size.0 / layout.px.0, size.1 / layout.px.1);
        let pad = (5.0 / layout.px.0, 5.0 / layout.px.1);
        let corners = [
            (1.0 - pad.0 - bw, 1.0 - pad.1 - bh),
            (pad.0, 1.0 - pad.1 - bh),
            (1.0 - pad.0 - bw, pad.1),
            (pad.0, pad.1),
            (0.5 - bw / 2.0, 1.0 - pad.1 - bh),
        ];
        let candidates: Vec<Rect> = corners.iter().map(|&(x, y)| layout.rect(x, y, size)).collect();
        Some(layout.take(&candidates))
    };

    let grey = RGBColor(90, 90, 90);
    for level in panel.levels.iter().filter(|l| l.at.is_finite()) {
        // In the colour of the first curve on its axis, so that a level of the right axis is
        // not read against the left one where the two lines come close.
        let color = if right {
            panel.series.iter().find(|s| s.axis == level.axis).map_or(grey, |s| PALETTE[s.color % PALETTE.len()])
        } else {
            grey
        };
        let (l0, l1) = if level.axis == Axis::Right { (y20, y21) } else { (y0, y1) };
        let ny = (level.at - l0) / (l1 - l0);
        let line = DashedLineSeries::new(vec![(x0, level.at), (x1, level.at)], 8, 5, color.stroke_width(1));
        match level.axis {
            Axis::Left => chart.draw_series(line),
            Axis::Right => chart.draw_secondary_series(line),
        }
        .map_err(|e| err(&e))?;
        let size = text_size(area, &level.label, 12);
        let (w, h) = (size.0 / layout.px.0, size.1 / layout.px.1);
        let gap = 3.0 / layout.px.1;
        let mut candidates = Vec::new();
        // Along the line, above and below it, from the left.
        for k in 0..=20 {
            let fx = 0.01 + (0.98 - w) * f64::from(k) / 20.0;
            candidates.push(layout.rect(fx, ny + gap, size));
            candidates.push(layout.rect(fx, ny - gap - h, size));
        }
        let r = layout.take(&candidates);
        chart
            .draw_series(std::iter::once(Text::new(
                level.label.clone(),
                at(r.x0, r.y1),
                (FONT, 12).into_font().color(&color).pos(Pos::new(HPos::Left, VPos::Top)),
            )))
            .map_err(|e| err(&e))?;
    }

    let marker_color = RGBColor(60, 60, 60);
    for m in panel.visible_markers() {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(m.at, y0), (m.at, y1)],
                5,
                4,
                marker_color.mix(0.7).stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
        let size = text_size(area, &m.label, 12);
        let (w, h) = (size.0 / layout.px.0, size.1 / layout.px.1);
        let nx = (m.at - x0) / xs;
        let gap = 3.0 / layout.px.0;
        // Right of the line, or left of it where the text would leave the area (E4 at the end).
        let x = if nx + gap + w <= 1.0 { nx + gap } else { nx - gap - w };
        let candidates: Vec<Rect> =
            (0..24).map(|k| layout.rect(x, 0.99 - h - 0.04 * f64::from(k), size)).filter(|r| r.y0 >= 0.0).collect();
        let r = if candidates.is_empty() { layout.rect(x, 0.0, size) } else { layout.take(&candidates) };
        chart
            .draw_series(std::iter::once(Text::new(
                m.label.clone(),
                at(r.x0, r.y1),
                (FONT, 12).into_font().color(&marker_color).pos(Pos::new(HPos::Left, VPos::Top)),
            )))
            .map_err(|e| err(&e))?;
    }
    if !limits.has_data {
        chart
            .draw_series(std::iter::once(Text::new(
                "no data".to_string(),
                ((x0 + x1) / 2.0, (y0 + y1) / 2.0),
                (FONT, 16).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Center)),
            )))
            .map_err(|e| err(&e))?;
    }
    if let Some(r) = legend {
        let (lx, ly) = ((r.x0 * layout.px.0).round() as i32, ((1.0 - r.y1) * layout.px.1).round() as i32);
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::Coordinate(lx, ly))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 12))
            .draw()
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> DrawResult {
    let err = |e: &dyn fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let body =
        if fig.title.is_empty() { root.clone() } else { root.titled(&fig.title, (FONT, 22)).map_err(|e| err(&e))? };
    let areas = body.split_evenly((fig.rows.max(1), fig.cols.max(1)));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| err(&e))
}

/// Renders `fig` as an SVG document in memory (for inline use in HTML).
pub fn figure_svg(fig: &Figure) -> Result<String, Error> {
    ensure_font()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, fig.size).into_drawing_area();
        draw_figure(root, fig).map_err(|message| Error::Render { file: PathBuf::from("<inline svg>"), message })?;
    }
    Ok(out)
}

/// Writes `fig` as `DIR/STEM.png` and `DIR/STEM.svg`; returns both paths. Each file appears
/// whole or not at all: it is drawn under a temporary name beside it and renamed.
pub fn write_figure(fig: &Figure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, Error> {
    ensure_font()?;
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        file: dir.to_path_buf(),
        action: "create output directory",
        source,
    })?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    crate::io::archive::remove_stale_temporaries(&png);
    crate::io::archive::remove_stale_temporaries(&svg);
    // The bitmap backend picks the encoder by the extension, so the temporary name keeps it;
    // it starts with the final name, as every temporary file does, for the cleaning above.
    let png_tmp = dir.join(format!("{stem}.png.tmp-{}.png", std::process::id()));
    let drawn = draw_figure(BitMapBackend::new(&png_tmp, fig.size).into_drawing_area(), fig)
        .map_err(|message| Error::Render { file: png.clone(), message })
        .and_then(|()| {
            std::fs::rename(&png_tmp, &png).map_err(|source| Error::Io { file: png.clone(), action: "write", source })
        });
    if drawn.is_err() {
        let _ = std::fs::remove_file(&png_tmp);
    }
    drawn?;
    let text = figure_svg(fig).map_err(|e| match e {
        Error::Render { message, .. } => Error::Render { file: svg.clone(), message },
        other => other,
    })?;
    crate::io::write_atomically(&svg, text.as_bytes()).map_err(|source| Error::Io {
        file: svg.clone(),
        action: "write",
        source,
    })?;
    Ok(vec![png, svg])
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::io::archive::SeriesF64;
    use crate::io::run_archive::test_support::*;
    use crate::io::run_archive::{RunChannel, RunData};
    use crate::workflows::plot::figure::overview_figure;

    /// The text of every `<text>` element, trimmed, in document order.
    fn svg_texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim().to_string()))
            .collect()
    }

    #[test]
    fn nan_and_missing_channels_do_not_panic() {
        let mut run = RunData {
            path: "x.h5".into(),
            label: "x.h5".into(),
            title: String::new(),
            time: vec![0.0, 1e-3, 2e-3],
            channels: BTreeMap::new(),
            events: vec![("E1 burst disk".into(), f64::NAN)],
            parameters: Vec::new(),
            options: Vec::new(),
            status: None,
        };
        run.channels.insert(
            "p_gg".into(),
            RunChannel {
                group: "timeseries",
                series: SeriesF64 { values: vec![1e5, f64::NAN, 2e5], units: "Pa".into(), description: "p".into() },
            },
        );
        let svg = figure_svg(&overview_figure(&[run], &[])).unwrap();
        assert!(svg.contains("no data"));
    }

    #[test]
    fn the_svg_shows_every_panel_title_and_each_event_marker_on_every_panel() {
        let dir = tmp_dir("render");
        let run = RunData::load(write_run(&dir.join("a.h5"), &FakeRun::default())).unwrap();
        let fig = overview_figure(std::slice::from_ref(&run), &[]);
        let svg = figure_svg(&fig).unwrap();
        assert!(svg.starts_with("<svg width=\"1600\" height=\"1500\""), "{}", &svg[..80]);
        let texts = svg_texts(&svg);
        let count = |s: &str| texts.iter().filter(|t| *t == s).count();
        assert_eq!(count("reference (deployment)"), 1);
        for panel in &fig.panels {
            assert_eq!(count(&panel.title), 1, "{}", panel.title);
            assert_eq!(count(&panel.y_label), 1, "{}", panel.y_label);
        }
        assert_eq!(count("time since firing (ms)"), fig.panels.len());
        for code in ["E1", "E2", "E3"] {
            assert_eq!(count(code), fig.panels.len(), "{code}");
        }
        assert_eq!(count("P_burst 30.000 MPa"), 1);
        // The plenum's own axis, and tick labels without a spurious `.0` or a `-0`.
        assert_eq!(count("p_pl, plenum (MPa)"), 1);
        assert_eq!(count("rho_pl, plenum (kg/m3)"), 1);
        let ticks: Vec<&String> = texts.iter().filter(|t| t.parse::<f64>().is_ok()).collect();
        assert!(ticks.len() > 60, "{ticks:?}");
        for t in &ticks {
            assert!(!t.ends_with(".0") && t.as_str() != "-0", "tick label {t}");
        }
        // The file written is the document rendered in memory.
        let files = write_figure(&fig, &dir, "overview").unwrap();
        assert_eq!(std::fs::read_to_string(&files[1]).unwrap().trim_end(), svg.trim_end());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
