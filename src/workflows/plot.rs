//! Figures of run archives (`pdd plot`): the thesis' six-panel overview and one figure per
//! requested channel, as PNG and SVG, with measured CSV data overlaid.
//!
//! Rendering needs no system font: DejaVu Sans is compiled in (`data/fonts/`, license beside
//! it) and registered with plotters' `ab_glyph` text layout. SVG files keep their text as
//! `<text>` elements (font family `sans-serif`), so a viewer may substitute its own sans font;
//! the layout was measured with DejaVu Sans.
//!
//! Display units: time in ms and pressures in MPa (the SI values of pascal-sized pressures
//! and second-sized times are unreadable on an axis); every other channel in its SI unit.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::io::measured::{archive_channel_for, measured_channel_for, MeasuredError, MeasuredRun};
use crate::io::run_archive::{event_code, RunData};
use crate::workflows::Error;

static FONT_BYTES: &[u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

/// Factor and unit to show an SI channel with: Pa as MPa, s as ms, others unchanged.
pub fn display_unit(si_unit: &str) -> (f64, String) {
    match si_unit {
        "Pa" => (1e-6, "MPa".into()),
        "s" => (1e3, "ms".into()),
        other => (1.0, other.to_string()),
    }
}

// ---------------------------------------------------------------------------------------
// Figure description and rendering
// ---------------------------------------------------------------------------------------

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesKind {
    /// A line, broken at non-finite values.
    Line,
    /// A thin line with small markers (measured data).
    Points,
}

/// One curve in display units.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Index into the palette.
    pub color: usize,
    pub kind: SeriesKind,
}

/// A labelled level or instant drawn as a dashed line.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub at: f64,
    pub label: String,
}

/// One chart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Horizontal dashed lines at y.
    pub levels: Vec<Mark>,
    /// Vertical dashed lines at x (events).
    pub markers: Vec<Mark>,
}

/// Panels on a grid, filled row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub title: String,
    pub rows: usize,
    pub cols: usize,
    /// Pixels (PNG) or user units (SVG).
    pub size: (u32, u32),
    pub panels: Vec<Panel>,
}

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

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Widens a degenerate range and adds a margin so curves do not touch the frame.
fn padded(range: Option<(f64, f64)>, pad: f64) -> (f64, f64) {
    let (lo, hi) = range.unwrap_or((0.0, 1.0));
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        let half = if lo == 0.0 { 1.0 } else { lo.abs() * 0.05 };
        return (lo - half, hi + half);
    }
    (lo - pad * span, hi + pad * span)
}

type DrawResult = Result<(), String>;

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> DrawResult {
    let err = |e: &dyn fmt::Display| e.to_string();
    let xs = panel.series.iter().flat_map(|s| s.points.iter().filter(|p| p.1.is_finite()).map(|p| p.0));
    let x_range = finite_range(xs);
    let (x0, x1) = padded(x_range, 0.0);
    let ys = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().filter(|p| p.0.is_finite()).map(|p| p.1))
        .chain(panel.levels.iter().map(|l| l.at));
    let (y0, y1) = padded(finite_range(ys), 0.06);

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
    for (k, m) in panel.markers.iter().filter(|m| m.at.is_finite() && (x0..=x1).contains(&m.at)).enumerate() {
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
    if x_range.is_none() {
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

// ---------------------------------------------------------------------------------------
// The figures of `pdd plot`
// ---------------------------------------------------------------------------------------

/// Options of `pdd plot`.
#[derive(Debug, Clone, Default)]
pub struct PlotOptions {
    /// Measured CSV files to overlay.
    pub measured: Vec<PathBuf>,
    /// Extra channels, one figure each (`/timeseries` or `/derived` names, or measured
    /// column names such as `p_gg_pa`).
    pub channels: Vec<String>,
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
}

/// A measured run with the label used in legends.
#[derive(Debug, Clone)]
pub struct MeasuredData {
    pub label: String,
    pub run: MeasuredRun,
}

impl MeasuredData {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, MeasuredError> {
        let path = path.as_ref();
        let run = MeasuredRun::read(path)?;
        let label =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Ok(Self { label, run })
    }
}

/// Pressure level at which the gas force on the piston equals the shear-pin load that
/// breaks the pins (event E2): p_op + (N_pins F_pin - F_preload) / (pi D_bore^2 / 4), in Pa.
/// Quasi-static: seal friction and the inertia of the piston are left out, so the plenum
/// pressure at E2 is somewhat above this line. `None` if a parameter is missing.
pub fn pin_break_pressure(run: &RunData) -> Option<f64> {
    let n = run.parameter("mortar.shear_pins.N_pins")?;
    let f_pin = run.parameter("mortar.shear_pins.F_pin")?;
    let f_pre = run.parameter("mortar.shear_pins.F_preload").unwrap_or(0.0);
    let d = run.parameter("mortar.tube.D_bore")?;
    let p_op = run.parameter("environment.operation.P_op").unwrap_or(0.0);
    let area = std::f64::consts::PI * d * d / 4.0;
    let p = p_op + (n * f_pin - f_pre) / area;
    (area > 0.0 && p.is_finite()).then_some(p)
}

/// Dashed markers for the coded events (E1, E2, ...) of a run, at times in ms.
pub fn event_marks(run: &RunData) -> Vec<Mark> {
    run.events
        .iter()
        .filter(|(name, _)| !event_code(name).is_empty())
        .map(|(name, t)| Mark { at: t * 1e3, label: event_code(name).to_string() })
        .collect()
}

fn run_series(run: &RunData, channel: &str, label: String, color: usize) -> Option<Series> {
    let ch = run.channel(channel)?;
    let (k, _) = display_unit(&ch.series.units);
    Some(Series {
        label,
        points: run.time.iter().zip(&ch.series.values).map(|(t, v)| (t * 1e3, v * k)).collect(),
        color,
        kind: SeriesKind::Line,
    })
}

fn measured_series(m: &MeasuredData, archive_channel: &str, color: usize) -> Option<Series> {
    let col = measured_channel_for(archive_channel)?;
    let ch = m.run.channel(col)?;
    let (k, _) = display_unit(&ch.unit);
    Some(Series {
        label: format!("{archive_channel} measured ({})", m.label),
        points: ch.times_s.iter().zip(&ch.values).map(|(t, v)| (t * 1e3, v * k)).collect(),
        color,
        kind: SeriesKind::Points,
    })
}

/// A panel of `channels` (same unit) from every run and matching measured column.
fn channel_panel(title: &str, y_label: &str, channels: &[&str], runs: &[RunData], measured: &[MeasuredData]) -> Panel {
    let several = runs.len() > 1;
    let mut panel = Panel {
        title: title.into(),
        x_label: "time since firing (ms)".into(),
        y_label: y_label.into(),
        ..Default::default()
    };
    let mut color = 0;
    for run in runs {
        for ch in channels {
            let label = if several { format!("{ch} ({})", run.label) } else { (*ch).to_string() };
            if let Some(s) = run_series(run, ch, label, color) {
                panel.series.push(s);
            }
            color += 1;
        }
    }
    // Measured points take the colour of the simulated channel they measure (of the first
    // run), so that the eye pairs them; the legend tells the files apart.
    for m in measured {
        for (i, ch) in channels.iter().enumerate() {
            if let Some(s) = measured_series(m, ch, i) {
                panel.series.push(s);
            }
        }
    }
    if let Some(first) = runs.first() {
        panel.markers = event_marks(first);
    }
    panel
}

/// The thesis' six panels: densities, pressures (with burst and pin-break levels),
/// temperatures, velocities, displacements, reaction force. Events of the first run are
/// marked on every panel.
pub fn overview_figure(runs: &[RunData], measured: &[MeasuredData]) -> Figure {
    let mut pressures = channel_panel("Pressures", "pressure (MPa)", &["p_gg", "p_pl"], runs, measured);
    if let Some(first) = runs.first() {
        if let Some(p) = first.parameter("gas_generator.chamber.P_burst") {
            pressures.levels.push(Mark { at: p * 1e-6, label: format!("P_burst {:.3} MPa", p * 1e-6) });
        }
        if let Some(p) = pin_break_pressure(first) {
            pressures.levels.push(Mark {
                at: p * 1e-6,
                label: format!("pin break p_op + (N F_pin - F_preload)/A_bore {:.3} MPa", p * 1e-6),
            });
        }
    }
    let panels = vec![
        channel_panel("Gas densities", "density (kg/m3)", &["rho_gg", "rho_pl"], runs, measured),
        pressures,
        channel_panel("Temperatures", "temperature (K)", &["t_gg", "t_pl", "t_wall_gg", "t_wall_pl"], runs, measured),
        channel_panel("Velocities", "velocity (m/s)", &["v_piston", "v_pack"], runs, measured),
        channel_panel("Displacements", "displacement (m)", &["x_piston", "x_pack"], runs, measured),
        channel_panel("Reaction force", "force (N)", &["reaction_force"], runs, measured),
    ];
    let title =
        runs.first().map(|r| if r.title.is_empty() { r.label.clone() } else { r.title.clone() }).unwrap_or_default();
    Figure { title, rows: 3, cols: 2, size: (1600, 1500), panels }
}

/// Resolves a `--channel` argument to an archive channel name, accepting measured column
/// names (`p_gg_pa`) as well.
fn resolve_channel(runs: &[RunData], name: &str) -> Result<String, Error> {
    let candidate = archive_channel_for(name).unwrap_or(name);
    if runs.iter().any(|r| r.channel(candidate).is_some()) {
        let bare = candidate.rsplit('/').next().unwrap_or(candidate);
        return Ok(bare.to_string());
    }
    let first = runs.first().ok_or(Error::NoRuns)?;
    Err(Error::UnknownChannel {
        channel: name.to_string(),
        file: first.path.clone(),
        available: first.channels.iter().map(|(n, c)| format!("{}/{n}", c.group)).collect(),
    })
}

/// One figure of one channel from every run that has it, with the measured column if any.
pub fn channel_figure(runs: &[RunData], measured: &[MeasuredData], name: &str) -> Result<Figure, Error> {
    let channel = resolve_channel(runs, name)?;
    let ch = runs.iter().find_map(|r| r.channel(&channel)).ok_or_else(|| Error::UnknownChannel {
        channel: name.to_string(),
        file: runs.first().map(|r| r.path.clone()).unwrap_or_default(),
        available: Vec::new(),
    })?;
    let (_, unit) = display_unit(&ch.series.units);
    let title = format!("{}/{channel}: {}", ch.group, ch.series.description);
    let panel = channel_panel(&title, &format!("{channel} ({unit})"), &[channel.as_str()], runs, measured);
    Ok(Figure { title: String::new(), rows: 1, cols: 1, size: (1200, 700), panels: vec![panel] })
}

/// `pdd plot`: writes `overview.png/.svg` and `channel_NAME.png/.svg` per `--channel` into
/// `opts.out_dir`; returns the written files.
pub fn plot(runs: &[PathBuf], opts: &PlotOptions) -> Result<Vec<PathBuf>, Error> {
    if runs.is_empty() {
        return Err(Error::NoRuns);
    }
    let runs = runs.iter().map(RunData::load).collect::<Result<Vec<_>, _>>()?;
    let measured = opts.measured.iter().map(MeasuredData::load).collect::<Result<Vec<_>, _>>()?;
    // Check every channel name before drawing anything, so a typo costs no waiting.
    let figures = opts
        .channels
        .iter()
        .map(|name| {
            let fig = channel_figure(&runs, &measured, name)?;
            let stem = format!("channel_{}", resolve_channel(&runs, name)?);
            Ok((stem, fig))
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let mut written = write_figure(&overview_figure(&runs, &measured), &opts.out_dir, "overview")?;
    for (stem, fig) in figures {
        written.extend(write_figure(&fig, &opts.out_dir, &stem)?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::io::archive::SeriesF64;
    use crate::io::run_archive::test_support::*;
    use crate::io::run_archive::RunChannel;

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{}", path.display());
        assert!(bytes.len() > 20_000, "{}: {} bytes", path.display(), bytes.len());
    }

    fn assert_svg(path: &Path) {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(text.contains("<svg"), "{}", path.display());
        assert!(text.len() > 20_000, "{}: {} bytes", path.display(), text.len());
    }

    #[test]
    fn overview_and_channel_figures_are_written() {
        let dir = tmp_dir("plot");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let b = write_run(&dir.join("b.h5"), &FakeRun { p_scale: 1.1, ..Default::default() });
        let csv = dir.join("shot.csv");
        std::fs::write(
            &csv,
            "# test: deployment\ntime_s,p_gg_pa,force_n\n0,101325,0\n0.003,3.0e7,9000\n0.006,1.5e7,24000\n",
        )
        .unwrap();
        let out = dir.join("fig");
        let files = plot(
            &[a, b],
            &PlotOptions {
                measured: vec![csv],
                channels: vec!["p_gg".into(), "/derived/force_gas".into(), "force_n".into()],
                out_dir: out.clone(),
            },
        )
        .unwrap();
        let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            [
                "overview.png",
                "overview.svg",
                "channel_p_gg.png",
                "channel_p_gg.svg",
                "channel_force_gas.png",
                "channel_force_gas.svg",
                "channel_reaction_force.png",
                "channel_reaction_force.svg",
            ]
        );
        for f in &files {
            assert!(f.starts_with(&out));
            if f.extension().unwrap() == "png" {
                assert_png(f);
            } else {
                assert_svg(f);
            }
        }
        let svg = std::fs::read_to_string(out.join("overview.svg")).unwrap();
        for needle in ["E1", "E2", "E3", "pressure (MPa)", "time since firing (ms)", "a.h5"] {
            assert!(svg.contains(needle), "{needle}");
        }
        assert!(svg.contains("P_burst 30.000 MPa"));
        // p_op + (4 * 1250 N - 300 N) / (pi 0.09^2 / 4 m2) = 0.1013 + 0.7388 MPa.
        assert!(svg.contains("0.840 MPa"), "pin-break level");
        if std::env::var_os("PDDSIM_KEEP_FIGURES").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn unknown_channel_is_named() {
        let dir = tmp_dir("plot-unknown");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let e = plot(
            &[a],
            &PlotOptions { channels: vec!["p_nope".into()], out_dir: dir.join("fig"), ..Default::default() },
        )
        .unwrap_err();
        assert!(matches!(e, Error::UnknownChannel { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("p_nope") && msg.contains("a.h5"), "{msg}");
        assert!(msg.contains("timeseries/p_gg"), "{msg}");
        // Nothing drawn before the check.
        assert!(!dir.join("fig").exists());
        let e = plot(&[], &PlotOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NoRuns));
        let e = plot(&[dir.join("absent.h5")], &PlotOptions::default()).unwrap_err();
        assert!(e.to_string().contains("absent.h5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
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
}
