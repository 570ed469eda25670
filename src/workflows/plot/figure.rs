//! What is drawn, as plain data: the panels of a figure with their titles, axis labels and
//! units, the curves of every run and measured file, the event markers and level lines, and
//! the axis limits. Nothing here knows plotters; [`super::render`] draws a [`Figure`].
//!
//! Display units: time in ms and pressures in MPa (the SI values of pascal-sized pressures
//! and second-sized times are unreadable on an axis); every other channel in its SI unit.

use std::path::Path;

use crate::io::measured::{archive_channel_for, measured_channel_for, MeasuredError, MeasuredRun};
use crate::io::run_archive::{event_code, RunData};
use crate::workflows::Error;

/// Factor and unit to show an SI channel with: Pa as MPa, s as ms, others unchanged.
pub fn display_unit(si_unit: &str) -> (f64, String) {
    match si_unit {
        "Pa" => (1e-6, "MPa".into()),
        "s" => (1e3, "ms".into()),
        other => (1.0, other.to_string()),
    }
}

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

/// Axis ranges of a panel, in display units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub x: (f64, f64),
    pub y: (f64, f64),
    /// False when no point has both coordinates finite; the panel then says "no data".
    pub has_data: bool,
}

impl Panel {
    /// The axis ranges the panel is drawn with: x spans the curves exactly, y spans the
    /// curves and the levels with a 6 % margin, so that no curve touches the frame and a
    /// level line stays visible.
    pub fn limits(&self) -> Limits {
        let xs = self.series.iter().flat_map(|s| s.points.iter().filter(|p| p.1.is_finite()).map(|p| p.0));
        let x_range = finite_range(xs);
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().filter(|p| p.0.is_finite()).map(|p| p.1))
            .chain(self.levels.iter().map(|l| l.at));
        Limits { x: padded(x_range, 0.0), y: padded(finite_range(ys), 0.06), has_data: x_range.is_some() }
    }

    /// The event markers inside the x range, in the order they are labelled.
    pub fn visible_markers(&self) -> impl Iterator<Item = &Mark> {
        let (x0, x1) = self.limits().x;
        self.markers.iter().filter(move |m| m.at.is_finite() && (x0..=x1).contains(&m.at))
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
/// breaks the pins (event E2, thesis eq 3.25): p_op + (N_pins F_pin - F_preload) /
/// (pi D_bore^2 / 4), in Pa.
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
pub(super) fn resolve_channel(runs: &[RunData], name: &str) -> Result<String, Error> {
    let candidate = archive_channel_for(name).unwrap_or(name);
    if runs.iter().any(|r| r.channel(candidate).is_some()) {
        let bare = candidate.rsplit('/').next().unwrap_or(candidate);
        return Ok(bare.to_string());
    }
    let first = runs.first().ok_or(Error::NoRuns)?;
    let names = first.channels.keys().map(String::as_str).chain(crate::io::measured::CHANNELS.iter().map(|c| c.name));
    Err(Error::UnknownChannel {
        channel: name.to_string(),
        file: first.path.clone(),
        suggestion: crate::config::suggest(name.trim_start_matches('/').rsplit('/').next().unwrap_or(name), names),
        available: first.channels.iter().map(|(n, c)| format!("{}/{n}", c.group)).collect(),
    })
}

/// One figure of one channel from every run that has it, with the measured column if any.
pub fn channel_figure(runs: &[RunData], measured: &[MeasuredData], name: &str) -> Result<Figure, Error> {
    let channel = resolve_channel(runs, name)?;
    let ch = runs.iter().find_map(|r| r.channel(&channel)).ok_or_else(|| Error::UnknownChannel {
        channel: name.to_string(),
        file: runs.first().map(|r| r.path.clone()).unwrap_or_default(),
        suggestion: None,
        available: Vec::new(),
    })?;
    let (_, unit) = display_unit(&ch.series.units);
    let title = format!("{}/{channel}: {}", ch.group, ch.series.description);
    let panel = channel_panel(&title, &format!("{channel} ({unit})"), &[channel.as_str()], runs, measured);
    Ok(Figure { title: String::new(), rows: 1, cols: 1, size: (1200, 700), panels: vec![panel] })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::run_archive::test_support::*;

    fn fake(dir: &Path, name: &str, spec: &FakeRun) -> RunData {
        RunData::load(write_run(&dir.join(name), spec)).unwrap()
    }

    fn shot() -> MeasuredData {
        let text = "# test: deployment\ntime_s,p_gg_pa,force_n\n0,101325,0\n0.003,3.0e7,9000\n0.006,1.5e7,24000\n";
        MeasuredData { label: "shot.csv".into(), run: MeasuredRun::parse(text, "shot.csv").unwrap() }
    }

    fn labels(panel: &Panel) -> Vec<&str> {
        panel.series.iter().map(|s| s.label.as_str()).collect()
    }

    #[test]
    fn the_overview_has_the_thesis_six_panels_with_their_channels_units_and_events() {
        let dir = tmp_dir("figure");
        let run = fake(&dir, "a.h5", &FakeRun::default());
        let fig = overview_figure(std::slice::from_ref(&run), &[]);
        assert_eq!(fig.title, "reference (deployment)");
        assert_eq!((fig.rows, fig.cols, fig.size), (3, 2, (1600, 1500)));
        let expected: [(&str, &str, &[&str]); 6] = [
            ("Gas densities", "density (kg/m3)", &["rho_gg", "rho_pl"]),
            ("Pressures", "pressure (MPa)", &["p_gg", "p_pl"]),
            ("Temperatures", "temperature (K)", &["t_gg", "t_pl", "t_wall_gg", "t_wall_pl"]),
            ("Velocities", "velocity (m/s)", &["v_piston", "v_pack"]),
            ("Displacements", "displacement (m)", &["x_piston", "x_pack"]),
            ("Reaction force", "force (N)", &["reaction_force"]),
        ];
        assert_eq!(fig.panels.len(), expected.len());
        let events = [
            Mark { at: 2.0, label: "E1".into() },
            Mark { at: 4.0, label: "E2".into() },
            Mark { at: 12.0, label: "E3".into() },
        ];
        for (panel, (title, y_label, channels)) in fig.panels.iter().zip(expected) {
            assert_eq!(panel.title, title);
            assert_eq!(panel.y_label, y_label, "{title}");
            assert_eq!(panel.x_label, "time since firing (ms)", "{title}");
            assert_eq!(labels(panel), channels, "{title}");
            assert!(panel.series.iter().all(|s| s.kind == SeriesKind::Line && s.points.len() == run.time.len()));
            assert_eq!(panel.markers.len(), 3, "{title}");
            for (m, e) in panel.markers.iter().zip(&events) {
                assert_eq!(m.label, e.label);
                assert!((m.at - e.at).abs() < 1e-12, "{title}: {m:?}");
            }
            if title != "Pressures" {
                assert!(panel.levels.is_empty(), "{title}");
            }
        }
        // Display units: ms on x, MPa for pressures, SI for the rest.
        let k = run.time.iter().position(|&t| t == 0.003).unwrap();
        let (t_ms, p_mpa) = fig.panels[1].series[0].points[k];
        assert_eq!(t_ms, 3.0);
        assert!((p_mpa - curve("p_gg", 0.003) * 1e-6).abs() < 1e-12, "{p_mpa}");
        assert_eq!(fig.panels[3].series[1].points[k].1, curve("v_pack", 0.003));
        // The burst level (thesis eq 3.24) and the quasi-static pin-break level (eq 3.25):
        // p_op + (4 * 1250 N - 300 N) / (pi 0.09^2 / 4 m2) = 0.101325 + 0.738787 MPa.
        let levels = &fig.panels[1].levels;
        assert_eq!(levels.len(), 2);
        assert_eq!(levels[0].label, "P_burst 30.000 MPa");
        assert!((levels[0].at - 30.0).abs() < 1e-12);
        let pin = 0.101325 + 4700.0 / (std::f64::consts::PI * 0.09 * 0.09 / 4.0) * 1e-6;
        assert!((levels[1].at - pin).abs() < 1e-12, "{}", levels[1].at);
        assert_eq!(levels[1].label, "pin break p_op + (N F_pin - F_preload)/A_bore 0.840 MPa");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn several_runs_are_labelled_by_file_and_measured_points_take_their_channel_colour() {
        let dir = tmp_dir("figure-runs");
        let a = fake(&dir, "a.h5", &FakeRun::default());
        let b = fake(&dir, "b.h5", &FakeRun { event_shift: 1e-3, ..Default::default() });
        let fig = overview_figure(&[a, b], &[shot()]);
        let p = &fig.panels[1];
        assert_eq!(labels(p), ["p_gg (a.h5)", "p_pl (a.h5)", "p_gg (b.h5)", "p_pl (b.h5)", "p_gg measured (shot.csv)"]);
        let colors: Vec<usize> = p.series.iter().map(|s| s.color).collect();
        assert_eq!(colors, [0, 1, 2, 3, 0]);
        let measured = &p.series[4];
        assert_eq!(measured.kind, SeriesKind::Points);
        assert_eq!(measured.points, [(0.0, 0.101325), (3.0, 30.0), (6.0, 15.0)]);
        assert_eq!(
            labels(&fig.panels[5]),
            ["reaction_force (a.h5)", "reaction_force (b.h5)", "reaction_force measured (shot.csv)"]
        );
        // Markers are the first run's events only.
        assert_eq!(p.markers[0].at, 2.0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn channel_figures_resolve_archive_paths_and_measured_column_names() {
        let dir = tmp_dir("figure-channel");
        let runs = [fake(&dir, "a.h5", &FakeRun::default())];
        let fig = channel_figure(&runs, &[shot()], "p_gg_pa").unwrap();
        assert_eq!((fig.rows, fig.cols, fig.panels.len()), (1, 1, 1));
        let panel = &fig.panels[0];
        assert_eq!(panel.title, "timeseries/p_gg: gas-generator pressure");
        assert_eq!(panel.y_label, "p_gg (MPa)");
        assert_eq!(labels(panel), ["p_gg", "p_gg measured (shot.csv)"]);
        assert_eq!(panel.markers.len(), 3);
        let fig = channel_figure(&runs, &[], "/derived/force_gas").unwrap();
        assert_eq!(fig.panels[0].title, "derived/force_gas: gas force on the piston");
        assert_eq!(fig.panels[0].y_label, "force_gas (N)");
        assert_eq!(resolve_channel(&runs, "force_n").unwrap(), "reaction_force");
        let e = channel_figure(&runs, &[], "p_nope").unwrap_err();
        assert!(matches!(e, Error::UnknownChannel { ref channel, .. } if channel == "p_nope"), "{e}");
        assert!(matches!(resolve_channel(&[], "p_gg"), Err(Error::NoRuns)));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn limits_span_the_finite_points_and_the_levels() {
        let line = |points: Vec<(f64, f64)>| Series { label: String::new(), points, color: 0, kind: SeriesKind::Line };
        let mut panel = Panel {
            series: vec![line(vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (f64::NAN, 100.0)])],
            ..Default::default()
        };
        let l = panel.limits();
        assert!(l.has_data);
        assert_eq!(l.x, (0.0, 2.0));
        assert_eq!(l.y, (1.0 - 0.06 * 2.0, 3.0 + 0.06 * 2.0));
        panel.levels.push(Mark { at: 5.0, label: "level".into() });
        assert_eq!(panel.limits().y, (1.0 - 0.06 * 4.0, 5.0 + 0.06 * 4.0));
        panel.markers = vec![
            Mark { at: 1.5, label: "E1".into() },
            Mark { at: 2.5, label: "E2".into() },
            Mark { at: f64::NAN, label: "E3".into() },
        ];
        let shown: Vec<&str> = panel.visible_markers().map(|m| m.label.as_str()).collect();
        assert_eq!(shown, ["E1"]);
        // A flat curve and an empty panel still get a non-empty range.
        let flat = Panel { series: vec![line(vec![(0.0, 2.0), (1.0, 2.0)])], ..Default::default() };
        assert_eq!(flat.limits().y, (2.0 - 0.1, 2.0 + 0.1));
        let empty = Panel { series: vec![line(vec![(0.0, f64::NAN)])], ..Default::default() };
        assert_eq!(empty.limits(), Limits { x: (0.0, 1.0), y: (0.0 - 0.06, 1.0 + 0.06), has_data: false });
    }

    #[test]
    fn pin_break_level_needs_the_pin_and_bore_parameters() {
        let dir = tmp_dir("figure-pins");
        let mut run = fake(&dir, "a.h5", &FakeRun::default());
        assert!(pin_break_pressure(&run).is_some());
        run.parameters.retain(|p| p.path != "mortar.tube.D_bore");
        assert_eq!(pin_break_pressure(&run), None);
        assert_eq!(display_unit("Pa"), (1e-6, "MPa".to_string()));
        assert_eq!(display_unit("s"), (1e3, "ms".to_string()));
        assert_eq!(display_unit("kg/m3"), (1.0, "kg/m3".to_string()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
