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

use super::figure::{Figure, Panel, SeriesKind};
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

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> DrawResult {
    let err = |e: &dyn fmt::Display| e.to_string();
    let limits = panel.limits();
    let ((x0, x1), (y0, y1)) = (limits.x, limits.y);

    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 18))
        .margin(10)
        .x_label_area_size(42)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;

    let mut labelled = 0;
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
                for segment in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())).filter(|seg| !seg.is_empty()) {
                    let anno = chart
                        .draw_series(LineSeries::new(segment.iter().copied(), color.stroke_width(2)))
                        .map_err(|e| err(&e))?;
                    if first && !s.label.is_empty() {
                        anno.label(s.label.clone())
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                        labelled += 1;
                    }
                    first = false;
                }
            }
            SeriesKind::Points => {
                chart.draw_series(LineSeries::new(finite.iter().copied(), color.mix(0.5))).map_err(|e| err(&e))?;
                let anno = chart
                    .draw_series(finite.iter().map(|&p| Circle::new(p, 2, color.filled())))
                    .map_err(|e| err(&e))?;
                if !s.label.is_empty() {
                    anno.label(s.label.clone()).legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
                    labelled += 1;
                }
            }
        }
    }

    let grey = RGBColor(90, 90, 90);
    for level in panel.levels.iter().filter(|l| l.at.is_finite()) {
        chart
            .draw_series(DashedLineSeries::new(vec![(x0, level.at), (x1, level.at)], 8, 5, grey.stroke_width(1)))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(std::iter::once(Text::new(
                level.label.clone(),
                (x0 + 0.01 * (x1 - x0), level.at),
                (FONT, 12).into_font().color(&grey).pos(Pos::new(HPos::Left, VPos::Bottom)),
            )))
            .map_err(|e| err(&e))?;
    }
    let marker_color = RGBColor(60, 60, 60);
    for (k, m) in panel.visible_markers().enumerate() {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(m.at, y0), (m.at, y1)],
                5,
                4,
                marker_color.mix(0.7).stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
        // Staggered so that the codes of events close in time stay readable.
        let y = y1 - (0.02 + 0.06 * (k % 3) as f64) * (y1 - y0);
        chart
            .draw_series(std::iter::once(Text::new(
                m.label.clone(),
                (m.at, y),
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
    if labelled > 0 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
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

/// Writes `fig` as `DIR/STEM.png` and `DIR/STEM.svg`; returns both paths.
pub fn write_figure(fig: &Figure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, Error> {
    ensure_font()?;
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        file: dir.to_path_buf(),
        action: "create output directory",
        source,
    })?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw_figure(BitMapBackend::new(&png, fig.size).into_drawing_area(), fig)
        .map_err(|message| Error::Render { file: png.clone(), message })?;
    draw_figure(SVGBackend::new(&svg, fig.size).into_drawing_area(), fig)
        .map_err(|message| Error::Render { file: svg.clone(), message })?;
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
        // The file written is the document rendered in memory.
        let files = write_figure(&fig, &dir, "overview").unwrap();
        assert_eq!(std::fs::read_to_string(&files[1]).unwrap().trim_end(), svg.trim_end());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
