//! What is drawn, as plain data: the panels of a figure with their titles, axis labels and
//! units, the curves of every run and measured file, the event markers and level lines, and
//! the axis limits; and the rules that keep labels off the curves and tick labels short.
//! Nothing here knows plotters; [`super::render`] draws a [`Figure`].
//!
//! Display units: time in ms and pressures in MPa (the SI values of pascal-sized pressures
//! and second-sized times are unreadable on an axis); every other channel in its SI unit.
//! A panel has a right-hand axis where two curves differ by tens of times in size (the plenum
//! beside the gas generator): on one linear axis the smaller one is a flat line.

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
    /// Faint dots without a line: many noisy samples drawn under a summary of them, which a
    /// line through them would hide (and whose zigzag a wide line draws as spikes).
    Dots,
    /// A filled band, faint: the points go along its upper edge and back along its lower edge
    /// (see [`band_outline`]).
    Band,
}

/// The outline of a band between `lower` and `upper` at `x`, for a [`SeriesKind::Band`]:
/// along the upper edge, then back along the lower one; non-finite entries are left out.
pub fn band_outline(x: &[f64], lower: &[f64], upper: &[f64]) -> Vec<(f64, f64)> {
    let ok = |i: &usize| x[*i].is_finite() && lower[*i].is_finite() && upper[*i].is_finite();
    let idx: Vec<usize> = (0..x.len().min(lower.len()).min(upper.len())).filter(ok).collect();
    idx.iter().map(|&i| (x[i], upper[i])).chain(idx.iter().rev().map(|&i| (x[i], lower[i]))).collect()
}

/// The dash pattern of a line: one per overlaid run, so that a run lying on top of another
/// leaves the other visible.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    #[default]
    Solid,
    Dashed,
    Dotted,
}

impl LineStyle {
    /// The style of the `run`-th overlaid run.
    pub fn of_run(run: usize) -> Self {
        [LineStyle::Solid, LineStyle::Dashed, LineStyle::Dotted][run % 3]
    }
}

/// The y axis a series or level is drawn against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Axis {
    #[default]
    Left,
    Right,
}

/// One curve in display units.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Index into the palette.
    pub color: usize,
    pub kind: SeriesKind,
    /// Dash pattern of a [`SeriesKind::Line`].
    pub style: LineStyle,
    pub axis: Axis,
}

/// A labelled instant drawn as a vertical dashed line (an event).
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub at: f64,
    pub label: String,
}

/// A labelled level drawn as a horizontal dashed line against one of the y axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    pub at: f64,
    pub label: String,
    pub axis: Axis,
}

/// One chart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Label of the right-hand axis; drawn when a series or level is on it.
    pub y2_label: String,
    pub series: Vec<Series>,
    /// Horizontal dashed lines.
    pub levels: Vec<Level>,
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
    /// The right-hand axis, if the panel has one.
    pub y2: Option<(f64, f64)>,
    /// False when no point has both coordinates finite; the panel then says "no data".
    pub has_data: bool,
}

impl Limits {
    fn y_of(&self, axis: Axis) -> (f64, f64) {
        match axis {
            Axis::Left => self.y,
            Axis::Right => self.y2.unwrap_or(self.y),
        }
    }

    /// A point of a curve on `axis` in the unit square of the plotting area (x to the
    /// right, y up).
    pub fn normalize(&self, axis: Axis, (x, y): (f64, f64)) -> (f64, f64) {
        let (y0, y1) = self.y_of(axis);
        ((x - self.x.0) / (self.x.1 - self.x.0), (y - y0) / (y1 - y0))
    }
}

impl Panel {
    /// Whether anything is drawn against the right-hand axis.
    pub fn has_right_axis(&self) -> bool {
        self.series.iter().any(|s| s.axis == Axis::Right) || self.levels.iter().any(|l| l.axis == Axis::Right)
    }

    /// The axis ranges the panel is drawn with: x spans the curves, and an event just past
    /// their end (E4 falls between the last two samples of the output grid, within 1 % of the
    /// span); each y axis spans its curves and levels with a 6 % margin, so that no curve
    /// touches the frame and a level line stays visible.
    pub fn limits(&self) -> Limits {
        let xs = self.series.iter().flat_map(|s| s.points.iter().filter(|p| p.1.is_finite()).map(|p| p.0));
        let x_range = finite_range(xs).map(|(lo, hi)| {
            let reach = 0.01 * (hi - lo);
            let near = |m: &&Mark| m.at.is_finite() && m.at >= lo - reach && m.at <= hi + reach;
            self.markers.iter().filter(near).fold((lo, hi), |(a, b), m| (a.min(m.at), b.max(m.at)))
        });
        let ys = |axis: Axis| {
            let curves = self
                .series
                .iter()
                .filter(move |s| s.axis == axis)
                .flat_map(|s| s.points.iter().filter(|p| p.0.is_finite()).map(|p| p.1));
            finite_range(curves.chain(self.levels.iter().filter(move |l| l.axis == axis).map(|l| l.at)))
        };
        let y2 = self.has_right_axis().then(|| padded(ys(Axis::Right), 0.06));
        Limits { x: padded(x_range, 0.0), y: padded(ys(Axis::Left), 0.06), y2, has_data: x_range.is_some() }
    }

    /// The event markers inside the x range, in the order they are labelled.
    pub fn visible_markers(&self) -> impl Iterator<Item = &Mark> {
        let (x0, x1) = self.limits().x;
        self.markers.iter().filter(move |m| m.at.is_finite() && (x0..=x1).contains(&m.at))
    }

    /// Every curve as points in the unit square of the plotting area (see
    /// [`Limits::normalize`]), lines filled in every 1/200 of the square, so that a line that
    /// crosses a label's box between two samples (a step) still counts as covering it.
    pub fn covered_points(&self, limits: &Limits) -> Vec<(f64, f64)> {
        const STEP: f64 = 0.005;
        let mut out = Vec::new();
        for s in &self.series {
            let mut previous: Option<(f64, f64)> = None;
            for &p in &s.points {
                let q = limits.normalize(s.axis, p);
                if !(q.0.is_finite() && q.1.is_finite()) {
                    previous = None;
                    continue;
                }
                if let (Some(a), SeriesKind::Line | SeriesKind::Points) = (previous, s.kind) {
                    let gap = (q.0 - a.0).abs().max((q.1 - a.1).abs());
                    let n = (gap / STEP).ceil().min(400.0) as usize;
                    out.extend((1..n).map(|k| {
                        let f = k as f64 / n as f64;
                        (a.0 + f * (q.0 - a.0), a.1 + f * (q.1 - a.1))
                    }));
                }
                out.push(q);
                previous = Some(q);
            }
        }
        out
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

/// A tick label on an axis spanning `span`: as many decimals as a tick step of about a tenth
/// of the span needs and no trailing zeros (`14000`, `0.2`, not `14000.0`), never `-0`, and
/// an exponent for axes of very small or very large numbers (`1.5e-9`).
pub fn tick_label(value: f64, span: f64) -> String {
    if !value.is_finite() {
        return format!("{value}");
    }
    let step = (span.abs() / 10.0).max(f64::MIN_POSITIVE);
    // A value that is zero up to the step's round-off is zero (plotters' ticks are sums).
    if value.abs() < step * 1e-6 {
        return "0".into();
    }
    let step_exp = step.log10().floor() as i32;
    // The fewest digits that show the value to a millionth of the step (a tick at 37.5 on
    // an axis stepped by 2.5 keeps its decimal).
    let exact = |text: &str| text.parse::<f64>().is_ok_and(|t| (t - value).abs() <= step * 1e-6);
    let text = if span.abs() < 1e-3 || value.abs() >= 1e6 || (value.abs() < 1e-3 && step_exp < -4) {
        let first = (value.abs().log10().floor() as i32 - step_exp).clamp(0, 12) as usize;
        let s =
            (first..=15).map(|d| format!("{value:.d$e}")).find(|s| exact(s)).unwrap_or_else(|| format!("{value:e}"));
        match s.split_once('e') {
            Some((m, e)) if m.contains('.') => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
            _ => s,
        }
    } else {
        let first = (-step_exp).clamp(0, 12) as usize;
        let s = (first..=15).map(|d| format!("{value:.d$}")).find(|s| exact(s)).unwrap_or_else(|| format!("{value}"));
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if text.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        "0".into()
    } else {
        text
    }
}

/// A rectangle in the unit square of a plotting area (x to the right, y up): where a label,
/// the legend or any other box is put.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn contains(&self, (x, y): (f64, f64)) -> bool {
        (self.x0..=self.x1).contains(&x) && (self.y0..=self.y1).contains(&y)
    }

    pub fn overlaps(&self, other: &Rect) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }

    /// Inside the unit square (the plotting area).
    pub fn inside(&self) -> bool {
        self.x0 >= 0.0 && self.y0 >= 0.0 && self.x1 <= 1.0 && self.y1 <= 1.0
    }
}

/// The candidate box a label covers the least with: inside the plotting area, the fewest curve
/// points under it, and no box already taken by another label if that can be had; the first
/// of equal candidates (they come in order of preference). `None` only for no candidate
/// inside the area.
pub fn least_covered(points: &[(f64, f64)], taken: &[Rect], candidates: &[Rect]) -> Option<usize> {
    candidates
        .iter()
        .enumerate()
        .filter(|(_, r)| r.inside())
        .map(|(i, r)| {
            let clashes = taken.iter().filter(|t| t.overlaps(r)).count();
            let covered = points.iter().filter(|p| r.contains(**p)).count();
            (i, (clashes, covered))
        })
        .min_by_key(|(i, cost)| (*cost, *i))
        .map(|(i, _)| i)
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

    /// Reads a measured file for the device of `run`: the column map, header units and
    /// the checks against the device (`workflows::measured_checks`); the notes on stderr.
    pub fn load_for(
        path: impl AsRef<Path>,
        run: &RunData,
        read: &crate::io::measured::ReadOptions,
    ) -> Result<Self, MeasuredError> {
        let path = path.as_ref();
        let expectation = crate::workflows::measured_checks::Expectation::of_run(run);
        let (run, notes) = crate::workflows::measured_checks::load(path, &expectation, read)?;
        crate::workflows::measured_checks::say(&notes);
        let label =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Ok(Self { label, run })
    }
}

/// Pressure level at which the gas force on the piston equals the shear-pin load that
/// breaks the pins (event E2, thesis eq 3.25): p_op + (N_pins F_pin - F_preload) /
/// (pi D_bore^2 / 4), in Pa.
/// Quasi-static: seal friction and the inertia of the piston are left out, so the plenum
/// pressure at E2 is somewhat above this line. `None` if a parameter is missing, and for a
/// closed bomb, which has no pins.
pub fn pin_break_pressure(run: &RunData) -> Option<f64> {
    if is_closed_bomb(run) {
        return None;
    }
    let n = run.parameter("mortar.shear_pins.N_pins")?;
    let f_pin = run.parameter("mortar.shear_pins.F_pin")?;
    let f_pre = run.parameter("mortar.shear_pins.F_preload").unwrap_or(0.0);
    let d = run.parameter("mortar.tube.D_bore")?;
    let p_op = run.parameter("environment.operation.P_op").unwrap_or(0.0);
    let area = std::f64::consts::PI * d * d / 4.0;
    let p = p_op + (n * f_pin - f_pre) / area;
    (area > 0.0 && p.is_finite()).then_some(p)
}

/// A closed-bomb test (the gas generator fired into a tank: no piston, pack or pins).
fn is_closed_bomb(run: &RunData) -> bool {
    run.option("test.kind") == Some(crate::config::TestKind::ClosedBomb.name())
}

/// Dashed markers for the coded events (E1, E2, ...) of a run, at times in ms.
pub fn event_marks(run: &RunData) -> Vec<Mark> {
    merged_event_marks(&[(run.label.as_str(), run.events.as_slice())], 0.0)
}

/// The coded events of several runs (label, events in s) as markers in ms. The k-th
/// occurrence of a code is one marker labelled by the code when every run has it within
/// `tol_ms` of the first run's; otherwise each run's gets its own marker, labelled
/// `E2 (b.h5)`, so that no run's events are silently left out.
pub fn merged_event_marks(runs: &[(&str, &[(String, f64)])], tol_ms: f64) -> Vec<Mark> {
    let coded: Vec<Vec<(&str, f64)>> = runs
        .iter()
        .map(|(_, events)| {
            events.iter().map(|(n, t)| (event_code(n), t * 1e3)).filter(|(c, _)| !c.is_empty()).collect()
        })
        .collect();
    let mut out = Vec::new();
    let mut done: Vec<(usize, usize)> = Vec::new();
    for (r, events) in coded.iter().enumerate() {
        for (i, &(code, t)) in events.iter().enumerate() {
            if done.contains(&(r, i)) {
                continue;
            }
            let k = events[..i].iter().filter(|(c, _)| *c == code).count();
            // The same occurrence of the code in every run.
            let same: Vec<Option<(usize, usize, f64)>> = coded
                .iter()
                .enumerate()
                .map(|(q, ev)| {
                    ev.iter().enumerate().filter(|(_, (c, _))| *c == code).nth(k).map(|(j, (_, tq))| (q, j, *tq))
                })
                .collect();
            let together = same.iter().all(|m| m.is_some_and(|(_, _, tq)| (tq - t).abs() <= tol_ms));
            if together || runs.len() == 1 {
                done.extend(same.iter().flatten().map(|(q, j, _)| (*q, *j)));
                out.push(Mark { at: t, label: code.to_string() });
            } else {
                done.push((r, i));
                out.push(Mark { at: t, label: format!("{code} ({})", runs[r].0) });
            }
        }
    }
    out.sort_by(|a, b| a.at.total_cmp(&b.at));
    out
}

/// The markers of every run of a figure: events within 0.2 % of the runs' common time span
/// are one marker.
fn runs_event_marks(runs: &[RunData]) -> Vec<Mark> {
    let span_ms = runs.iter().flat_map(|r| r.time.last()).fold(0.0_f64, |a, t| a.max(t * 1e3))
        - runs.iter().flat_map(|r| r.time.first()).fold(f64::INFINITY, |a, t| a.min(t * 1e3));
    let sets: Vec<(&str, &[(String, f64)])> = runs.iter().map(|r| (r.label.as_str(), r.events.as_slice())).collect();
    merged_event_marks(&sets, 2e-3 * span_ms.max(0.0))
}

/// A legend label: the channel, then the file when runs are overlaid and the axis when it is
/// the right-hand one.
fn series_label(base: &str, file: Option<&str>, axis: Axis) -> String {
    let mut notes: Vec<&str> = file.into_iter().collect();
    if axis == Axis::Right {
        notes.push("right axis");
    }
    if notes.is_empty() {
        base.to_string()
    } else {
        format!("{base} ({})", notes.join(", "))
    }
}

fn run_series(
    run: &RunData,
    channel: &str,
    label: String,
    color: usize,
    style: LineStyle,
    axis: Axis,
) -> Option<Series> {
    let ch = run.channel(channel)?;
    let (k, _) = display_unit(&ch.series.units);
    Some(Series {
        label,
        points: run.time.iter().zip(&ch.series.values).map(|(t, v)| (t * 1e3, v * k)).collect(),
        color,
        kind: SeriesKind::Line,
        style,
        axis,
    })
}

fn measured_series(m: &MeasuredData, archive_channel: &str, color: usize, axis: Axis) -> Option<Series> {
    let col = measured_channel_for(archive_channel)?;
    let ch = m.run.channel(col)?;
    let (k, _) = display_unit(&ch.unit);
    Some(Series {
        label: series_label(&format!("{archive_channel} measured"), Some(&m.label), axis),
        points: ch.times_s.iter().zip(&ch.values).map(|(t, v)| (t * 1e3, v * k)).collect(),
        color,
        kind: SeriesKind::Points,
        style: LineStyle::Solid,
        axis,
    })
}

/// What one panel shows: its channels on the left axis and, optionally, on the right.
struct PanelSpec<'a> {
    title: &'a str,
    y_label: String,
    left: &'a [&'a str],
    y2_label: String,
    right: &'a [&'a str],
}

/// A panel of `spec`'s channels from every run, and the matching measured columns. A channel
/// has one colour in every run, each run its own dash pattern; measured points have colours
/// of their own: sharing one with the simulated curve made the two hard to tell apart where
/// they meet.
fn channel_panel(spec: &PanelSpec<'_>, runs: &[RunData], measured: &[MeasuredData]) -> Panel {
    let several = runs.len() > 1;
    let mut panel = Panel {
        title: spec.title.into(),
        x_label: "time since firing (ms)".into(),
        y_label: spec.y_label.clone(),
        y2_label: spec.y2_label.clone(),
        ..Default::default()
    };
    let channels: Vec<(&str, Axis)> =
        spec.left.iter().map(|c| (*c, Axis::Left)).chain(spec.right.iter().map(|c| (*c, Axis::Right))).collect();
    for (r, run) in runs.iter().enumerate() {
        for (color, &(ch, axis)) in channels.iter().enumerate() {
            let label = series_label(ch, several.then_some(run.label.as_str()), axis);
            if let Some(s) = run_series(run, ch, label, color, LineStyle::of_run(r), axis) {
                panel.series.push(s);
            }
        }
    }
    let mut color = channels.len();
    for m in measured {
        for &(ch, axis) in &channels {
            if let Some(s) = measured_series(m, ch, color, axis) {
                panel.series.push(s);
                color += 1;
            }
        }
    }
    panel.markers = runs_event_marks(runs);
    panel
}

/// The figure title: the run's title, or for several runs their files (and titles, when they
/// differ), so that an overlay does not look like the first run alone.
fn figure_title(runs: &[RunData]) -> String {
    let title = |r: &RunData| if r.title.is_empty() { r.label.clone() } else { r.title.clone() };
    match runs {
        [] => String::new(),
        [one] => title(one),
        [first, rest @ ..] if rest.iter().all(|r| r.title == first.title) && !first.title.is_empty() => {
            format!("{}: {}", first.title, runs.iter().map(|r| r.label.as_str()).collect::<Vec<_>>().join(" vs "))
        }
        _ => runs.iter().map(|r| format!("{}: {}", r.label, title(r))).collect::<Vec<_>>().join(" | "),
    }
}

/// The overview: the thesis' six panels for a device with a mortar (densities, pressures with
/// the burst and pin-break levels, temperatures, velocities, displacements, reaction force),
/// or for a closed bomb the six that it has (densities, pressures, temperatures, mass flows,
/// propellant, heat flows). The gas generator is on the left axis and the plenum (the tank)
/// on the right, each in its own scale. Events of every run are marked on every panel.
pub fn overview_figure(runs: &[RunData], measured: &[MeasuredData]) -> Figure {
    let closed_bomb = runs.first().is_some_and(is_closed_bomb);
    let volume = if closed_bomb { "tank" } else { "plenum" };
    let mut panels = vec![
        channel_panel(
            &PanelSpec {
                title: "Gas densities",
                y_label: "rho_gg, gas generator (kg/m3)".into(),
                left: &["rho_gg"],
                y2_label: format!("rho_pl, {volume} (kg/m3)"),
                right: &["rho_pl"],
            },
            runs,
            measured,
        ),
        channel_panel(
            &PanelSpec {
                title: "Pressures",
                y_label: "p_gg, gas generator (MPa)".into(),
                left: &["p_gg"],
                y2_label: format!("p_pl, {volume} (MPa)"),
                right: &["p_pl"],
            },
            runs,
            measured,
        ),
        channel_panel(
            &PanelSpec {
                title: "Temperatures",
                y_label: "temperature (K)".into(),
                left: &["t_gg", "t_pl", "t_wall_gg", "t_wall_pl"],
                y2_label: String::new(),
                right: &[],
            },
            runs,
            measured,
        ),
    ];
    let single = |title: &'static str, y_label: &str, left: &'static [&'static str]| {
        channel_panel(
            &PanelSpec { title, y_label: y_label.into(), left, y2_label: String::new(), right: &[] },
            runs,
            measured,
        )
    };
    if closed_bomb {
        panels.push(single("Mass flows", "mass flow (kg/s)", &["mdot_propellant", "mdot_orifices"]));
        panels.push(channel_panel(
            &PanelSpec {
                title: "Propellant",
                y_label: "propellant_mass, unburnt (kg)".into(),
                left: &["propellant_mass"],
                y2_label: "burning_surface (m2)".into(),
                right: &["burning_surface"],
            },
            runs,
            measured,
        ));
        panels.push(single("Heat flows to the walls", "heat flow (W)", &["heat_gg", "heat_pl"]));
    } else {
        panels.push(single("Velocities", "velocity (m/s)", &["v_piston", "v_pack"]));
        panels.push(single("Displacements", "displacement (m)", &["x_piston", "x_pack"]));
        // mount_load is what a load cell reads (a measured force_n is drawn with it).
        panels.push(single("Reaction force", "force (N)", &["reaction_force", "mount_load"]));
    }
    if let Some(first) = runs.first() {
        let pressures = &mut panels[1];
        // E1 opens the disk at a difference p_gg - p_pl = P_burst, p_pl still near ambient:
        // a gas-generator level.
        if let Some(p) = first.parameter("gas_generator.chamber.P_burst") {
            pressures.levels.push(Level {
                at: p * 1e-6,
                label: format!("P_burst {:.3} MPa", p * 1e-6),
                axis: Axis::Left,
            });
        }
        if let Some(p) = pin_break_pressure(first) {
            pressures.levels.push(Level {
                at: p * 1e-6,
                label: format!("pin break {:.3} MPa", p * 1e-6),
                axis: Axis::Right,
            });
        }
    }
    Figure { title: figure_title(runs), rows: 3, cols: 2, size: (1600, 1500), panels }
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
    let spec = PanelSpec {
        title: &title,
        y_label: format!("{channel} ({unit})"),
        left: &[channel.as_str()],
        y2_label: String::new(),
        right: &[],
    };
    let panel = channel_panel(&spec, runs, measured);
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
        type Expected<'a> = (&'a str, &'a str, &'a [&'a str], &'a str, &'a [&'a str]);
        let expected: [Expected; 6] = [
            (
                "Gas densities",
                "rho_gg, gas generator (kg/m3)",
                &["rho_gg"],
                "rho_pl, plenum (kg/m3)",
                &["rho_pl (right axis)"],
            ),
            ("Pressures", "p_gg, gas generator (MPa)", &["p_gg"], "p_pl, plenum (MPa)", &["p_pl (right axis)"]),
            ("Temperatures", "temperature (K)", &["t_gg", "t_pl", "t_wall_gg", "t_wall_pl"], "", &[]),
            ("Velocities", "velocity (m/s)", &["v_piston", "v_pack"], "", &[]),
            ("Displacements", "displacement (m)", &["x_piston", "x_pack"], "", &[]),
            ("Reaction force", "force (N)", &["reaction_force", "mount_load"], "", &[]),
        ];
        assert_eq!(fig.panels.len(), expected.len());
        let events = [
            Mark { at: 2.0, label: "E1".into() },
            Mark { at: 4.0, label: "E2".into() },
            Mark { at: 12.0, label: "E3".into() },
        ];
        for (panel, (title, y_label, left, y2_label, right)) in fig.panels.iter().zip(expected) {
            assert_eq!(panel.title, title);
            assert_eq!((panel.y_label.as_str(), panel.y2_label.as_str()), (y_label, y2_label), "{title}");
            assert_eq!(panel.x_label, "time since firing (ms)", "{title}");
            let on =
                |axis| panel.series.iter().filter(|s| s.axis == axis).map(|s| s.label.as_str()).collect::<Vec<_>>();
            assert_eq!((on(Axis::Left), on(Axis::Right)), (left.to_vec(), right.to_vec()), "{title}");
            assert_eq!(panel.has_right_axis(), !right.is_empty(), "{title}");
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
        // The burst level (thesis eq 3.24) against the gas generator, the quasi-static
        // pin-break level (eq 3.25) against the plenum: p_op + (4 * 1250 N - 300 N) /
        // (pi 0.09^2 / 4 m2) = 0.101325 + 0.738787 MPa.
        let levels = &fig.panels[1].levels;
        assert_eq!(levels.len(), 2);
        assert_eq!((levels[0].label.as_str(), levels[0].axis), ("P_burst 30.000 MPa", Axis::Left));
        assert!((levels[0].at - 30.0).abs() < 1e-12);
        let pin = 0.101325 + 4700.0 / (std::f64::consts::PI * 0.09 * 0.09 / 4.0) * 1e-6;
        assert!((levels[1].at - pin).abs() < 1e-12, "{}", levels[1].at);
        assert_eq!((levels[1].label.as_str(), levels[1].axis), ("pin break 0.840 MPa", Axis::Right));
        // The plenum pulse (4 MPa) is a flat line on the gas generator's 32 MPa axis; on its
        // own it spans its axis.
        let limits = fig.panels[1].limits();
        let y2 = limits.y2.expect("a right axis");
        assert!(y2.1 < 0.2 * limits.y.1, "{limits:?}");
        assert!(y2.1 > 4.0, "{limits:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_closed_bomb_gets_panels_of_its_own_channels_and_no_pin_level() {
        let dir = tmp_dir("figure-bomb");
        let mut run = fake(&dir, "a.h5", &FakeRun::default());
        run.options.push(("test.kind".into(), "closed_bomb".into()));
        let fig = overview_figure(std::slice::from_ref(&run), &[]);
        let titles: Vec<&str> = fig.panels.iter().map(|p| p.title.as_str()).collect();
        assert_eq!(
            titles,
            ["Gas densities", "Pressures", "Temperatures", "Mass flows", "Propellant", "Heat flows to the walls"]
        );
        assert_eq!(fig.panels[1].y2_label, "p_pl, tank (MPa)");
        let levels: Vec<&str> = fig.panels[1].levels.iter().map(|l| l.label.as_str()).collect();
        assert_eq!(levels, ["P_burst 30.000 MPa"]);
        assert_eq!(pin_break_pressure(&run), None);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn overlaid_runs_share_channel_colours_differ_in_dashes_and_measured_points_have_colours_of_their_own() {
        let dir = tmp_dir("figure-runs");
        let a = fake(&dir, "a.h5", &FakeRun::default());
        let b = fake(&dir, "b.h5", &FakeRun { event_shift: 1e-3, ..Default::default() });
        let fig = overview_figure(&[a, b], &[shot()]);
        assert_eq!(fig.title, "reference (deployment): a.h5 vs b.h5");
        let p = &fig.panels[1];
        assert_eq!(
            labels(p),
            [
                "p_gg (a.h5)",
                "p_pl (a.h5, right axis)",
                "p_gg (b.h5)",
                "p_pl (b.h5, right axis)",
                "p_gg measured (shot.csv)"
            ]
        );
        let colors: Vec<usize> = p.series.iter().map(|s| s.color).collect();
        assert_eq!(colors, [0, 1, 0, 1, 2]);
        let styles: Vec<LineStyle> = p.series[..4].iter().map(|s| s.style).collect();
        assert_eq!(styles, [LineStyle::Solid, LineStyle::Solid, LineStyle::Dashed, LineStyle::Dashed]);
        let measured = &p.series[4];
        assert_eq!(measured.kind, SeriesKind::Points);
        assert_eq!(measured.points, [(0.0, 0.101325), (3.0, 30.0), (6.0, 15.0)]);
        assert_eq!(
            labels(&fig.panels[5]),
            [
                "reaction_force (a.h5)",
                "mount_load (a.h5)",
                "reaction_force (b.h5)",
                "mount_load (b.h5)",
                "mount_load measured (shot.csv)"
            ]
        );
        assert_eq!(fig.panels[5].series.iter().map(|s| s.color).collect::<Vec<_>>(), [0, 1, 0, 1, 2]);
        // Every run's events: b's are 1 ms later, so each run has its own, named by its file.
        let marks: Vec<(f64, &str)> = p.markers.iter().map(|m| (m.at, m.label.as_str())).collect();
        let expected = [
            (2.0, "E1 (a.h5)"),
            (3.0, "E1 (b.h5)"),
            (4.0, "E2 (a.h5)"),
            (5.0, "E2 (b.h5)"),
            (12.0, "E3 (a.h5)"),
            (13.0, "E3 (b.h5)"),
        ];
        assert_eq!(marks.len(), expected.len(), "{marks:?}");
        for ((at, label), (want_at, want_label)) in marks.iter().zip(expected) {
            assert!((at - want_at).abs() < 1e-9 && *label == want_label, "{marks:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn events_of_overlaid_runs_that_coincide_are_one_marker() {
        let ev = |t: &[f64]| -> Vec<(String, f64)> {
            ["E1 burst disk", "web burnthrough", "E2 shear pins"]
                .iter()
                .zip(t)
                .map(|(n, t)| (n.to_string(), *t))
                .collect()
        };
        let (a, b) = (ev(&[0.002, 0.003, 0.004]), ev(&[0.002_000_1, 0.0031, 0.0045]));
        let marks = merged_event_marks(&[("a.h5", &a), ("b.h5", &b)], 1e-3);
        let got: Vec<(f64, &str)> = marks.iter().map(|m| (m.at, m.label.as_str())).collect();
        assert_eq!(got, [(2.0, "E1"), (4.0, "E2 (a.h5)"), (4.5, "E2 (b.h5)")]);
        // An event that one run lacks is that run's own.
        let c: Vec<(String, f64)> = a[..1].to_vec();
        let marks = merged_event_marks(&[("a.h5", &a), ("c.h5", &c)], 1e-3);
        let got: Vec<&str> = marks.iter().map(|m| m.label.as_str()).collect();
        assert_eq!(got, ["E1", "E2 (a.h5)"]);
    }

    #[test]
    fn tick_labels_carry_no_spurious_decimals_and_no_negative_zero() {
        assert_eq!(tick_label(14000.0, 14000.0), "14000");
        assert_eq!(tick_label(2000.0, 14000.0), "2000");
        assert_eq!(tick_label(-0.0, 14000.0), "0");
        assert_eq!(tick_label(-1e-17, 1.2), "0");
        assert_eq!(tick_label(0.2, 1.2), "0.2");
        assert_eq!(tick_label(1.0, 1.2), "1");
        assert_eq!(tick_label(0.0015, 0.004), "0.0015");
        assert_eq!(tick_label(-0.003, 0.007), "-0.003");
        assert_eq!(tick_label(37.5, 37.0), "37.5");
        assert_eq!(tick_label(1.5e-9, 2e-9), "1.5e-9");
        assert_eq!(tick_label(2.5e6, 5e6), "2.5e6");
    }

    #[test]
    fn a_label_goes_where_it_covers_the_fewest_points_and_no_other_label() {
        let square = |x0: f64, y0: f64| Rect { x0, y0, x1: x0 + 0.2, y1: y0 + 0.1 };
        // A curve along the bottom left.
        let points: Vec<(f64, f64)> = (0..50).map(|i| (i as f64 / 100.0, 0.05)).collect();
        let candidates = [square(0.0, 0.0), square(0.7, 0.0), square(0.0, 0.8), square(1.5, 0.0)];
        assert_eq!(least_covered(&points, &[], &candidates), Some(1));
        // The clear spot is taken by another label: the next clear one.
        assert_eq!(least_covered(&points, &[square(0.75, 0.02)], &candidates), Some(2));
        // A box outside the plotting area is never chosen.
        assert_eq!(least_covered(&points, &[], &candidates[3..]), None);
        // Between two samples far apart a step still covers the box it crosses.
        let panel = Panel {
            series: vec![Series {
                label: String::new(),
                points: vec![(0.0, 0.0), (0.5, 0.0), (0.5, 10.0), (1.0, 10.0)],
                color: 0,
                kind: SeriesKind::Line,
                style: LineStyle::Solid,
                axis: Axis::Left,
            }],
            ..Default::default()
        };
        let covered = panel.covered_points(&panel.limits());
        assert!(Rect { x0: 0.45, y0: 0.4, x1: 0.55, y1: 0.6 }
            .contains(*covered.iter().find(|p| p.1 > 0.4 && p.1 < 0.6).unwrap()));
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
        assert_eq!(resolve_channel(&runs, "force_n").unwrap(), "mount_load");
        let e = channel_figure(&runs, &[], "p_nope").unwrap_err();
        assert!(matches!(e, Error::UnknownChannel { ref channel, .. } if channel == "p_nope"), "{e}");
        assert!(matches!(resolve_channel(&[], "p_gg"), Err(Error::NoRuns)));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn limits_span_the_finite_points_and_the_levels() {
        let line = |points: Vec<(f64, f64)>| Series {
            label: String::new(),
            points,
            color: 0,
            kind: SeriesKind::Line,
            style: LineStyle::Solid,
            axis: Axis::Left,
        };
        let mut panel = Panel {
            series: vec![line(vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (f64::NAN, 100.0)])],
            ..Default::default()
        };
        let l = panel.limits();
        assert!(l.has_data);
        assert_eq!(l.x, (0.0, 2.0));
        assert_eq!(l.y, (1.0 - 0.06 * 2.0, 3.0 + 0.06 * 2.0));
        panel.levels.push(Level { at: 5.0, label: "level".into(), axis: Axis::Left });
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
        assert_eq!(empty.limits(), Limits { x: (0.0, 1.0), y: (0.0 - 0.06, 1.0 + 0.06), y2: None, has_data: false });
        // A marker just past the last sample (E4 between two grid points) widens the time axis
        // to show it; one far past does not.
        let mut ending = Panel { series: vec![line(vec![(0.0, 1.0), (10.0, 2.0)])], ..Default::default() };
        ending.markers = vec![Mark { at: 10.05, label: "E4".into() }, Mark { at: 30.0, label: "E5".into() }];
        assert_eq!(ending.limits().x, (0.0, 10.05));
        assert_eq!(ending.visible_markers().map(|m| m.label.as_str()).collect::<Vec<_>>(), ["E4"]);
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
