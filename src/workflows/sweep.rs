//! `pdd sweep`: the key metrics of a device over a grid of parameter values.
//!
//! Each `--vary PATH=FROM:TO:N` (N evenly spaced values from FROM to TO, both included) or
//! `--vary PATH=V1,V2,...` (the values as listed) is one axis; several axes make the grid
//! their product, the last axis varying fastest. Every point is the device with the base
//! `--set` edits and then the point's values applied as `--set PATH=VALUE[UNIT]` edits would be
//! by `pdd run`, so that a point gives, to the bit, what `pdd run --set ...` of it gives. Every
//! value is checked against its parameter's allowed range, and every point's device validated,
//! before any run. The runs go through [`super::batch`] on every core; a failed or incomplete
//! point is a row of the result, not an error. The output: a table ([`Sweep::table`]), JSON
//! ([`Sweep::to_json`]), an HDF5 file ([`Sweep::write_archive`], format `pddsim-sweep/1`,
//! docs/sweep.md) and one figure per metric ([`Sweep::plot`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::cancel::Cancel;
use crate::config::{option_spec, spec, units, Device, DeviceConfig, TestKind, When};
use crate::io::archive::{ArchiveError, ArchiveWriter};
use crate::model::simulate::RunOutcome;
use crate::workflows::batch::{self, BatchResult, RunSpec};
use crate::workflows::check::{load_edited, split_number, EditedInput};
use crate::workflows::metrics::{Metric, ALL};
use crate::workflows::plot::{write_figure, Figure, LineStyle, Panel, Series, SeriesKind};
use crate::workflows::Error;

/// The `format` attribute of a sweep's HDF5 file.
pub const FORMAT: &str = "pddsim-sweep/1";

/// Most points of one sweep: a grid beyond it is a typing slip more often than a plan (at
/// tens of milliseconds a run it would take hours).
pub const MAX_POINTS: usize = 100_000;

/// One varied parameter and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Dotted path of the parameter.
    pub path: String,
    /// The unit the values were given in (the parameter's SI unit when none was written).
    pub unit: String,
    /// Whether `unit` was written (the edits then carry it, as `--set` would).
    unit_given: bool,
    /// The parameter's SI unit.
    pub si_unit: &'static str,
    /// The values in `unit`, in the order they run.
    pub values: Vec<f64>,
    /// The same values in the SI unit.
    pub values_si: Vec<f64>,
    /// A count (n_orifices, n_init): whole numbers only.
    pub integer: bool,
}

fn usage(arg: &str) -> String {
    format!("--vary {arg}: expected PATH=FROM:TO:N or PATH=V1,V2,..., e.g. gas_generator.orifices.D_orifice=2mm:3mm:5")
}

/// A number with an optional unit, converted: (value as written, unit as written, SI value).
fn number(arg: &str, path: &str, si_unit: &str, text: &str) -> Result<(f64, Option<String>, f64), String> {
    let (value, unit) = split_number(text)
        .ok_or_else(|| format!("--vary {arg}: `{text}` is not a number with an optional unit (e.g. 2.5mm)"))?;
    if !value.is_finite() {
        return Err(format!("--vary {arg}: `{text}` is not a finite number"));
    }
    let si = match unit {
        None => value,
        Some(u) => units::to_si(value, u, si_unit).ok_or_else(|| {
            format!(
                "--vary {arg}: `{u}` is not a unit of {path} (SI unit {si_unit}; accepted: {})",
                units::accepted(si_unit).join(", ")
            )
        })?,
    };
    Ok((value, unit.map(str::to_string), si))
}

/// `si` in `unit` (the inverse of the affine conversion to SI).
fn from_si(si: f64, unit: &str, si_unit: &str) -> f64 {
    let (Some(zero), Some(one)) = (units::to_si(0.0, unit, si_unit), units::to_si(1.0, unit, si_unit)) else {
        return si;
    };
    (si - zero) / (one - zero)
}

impl Axis {
    /// Reads one `--vary` argument against the base device `base` (the paths it has). Every
    /// value is checked: a number, in a unit of the parameter, whole for a count, inside the
    /// parameter's allowed range; the message names the argument, the value and the range.
    pub fn parse(arg: &str, base: &DeviceConfig) -> Result<Axis, String> {
        let (path, text) = arg.split_once('=').ok_or_else(|| usage(arg))?;
        let (path, text) = (path.trim(), text.trim());
        if path.is_empty() || text.is_empty() {
            return Err(usage(arg));
        }
        let Some(s) = spec(path) else {
            if option_spec(path).is_some() {
                return Err(format!("--vary {arg}: `{path}` is a switch, not a parameter; a sweep varies numbers (set a switch with --set)"));
            }
            return Err(match base.get(path) {
                Err(e) => format!("--vary {arg}: {e}"),
                Ok(_) => usage(arg),
            });
        };
        // A parameter this device does not hold (a closed bomb's tank on a deployment device, an
        // effect that is off).
        if let Err(e) = base.get(path) {
            if let Some(effect) = path.strip_prefix("effects.").and_then(|rest| rest.split('.').next()) {
                return Err(format!(
                    "--vary {arg}: the effect `{effect}` is not on in the base device; switch it on first with --set {path}=VALUE (docs/effects.md)"
                ));
            }
            if s.when == When::ClosedBomb {
                return Err(format!(
                    "--vary {arg}: {e}; {path} is a parameter of a closed bomb only (--set test.kind=closed_bomb and its tank first)"
                ));
            }
            return Err(format!("--vary {arg}: {e}"));
        }
        let mut written: Vec<(f64, Option<String>, f64)> = Vec::new();
        let range_parts: Vec<&str> = text.split(':').collect();
        let is_range = range_parts.len() > 1;
        if is_range {
            let [from, to, n] = range_parts[..] else {
                return Err(usage(arg));
            };
            let n: usize = n.trim().parse().map_err(|_| {
                format!(
                    "--vary {arg}: the number of values `{}` is not a whole number from 2 to {MAX_POINTS} (FROM:TO:N)",
                    n.trim()
                )
            })?;
            if !(2..=MAX_POINTS).contains(&n) {
                return Err(format!(
                    "--vary {arg}: N = {n}: a range needs 2 to {MAX_POINTS} values (a single value is --set)"
                ));
            }
            let from = number(arg, path, s.unit, from)?;
            let to = number(arg, path, s.unit, to)?;
            let unit = from.1.clone().or_else(|| to.1.clone());
            // Both ends in the unit of the axis, then evenly spaced in it.
            let end = |x: &(f64, Option<String>, f64)| match (&unit, &x.1) {
                (Some(u), Some(w)) if u == w => x.0,
                (Some(u), _) => from_si(x.2, u, s.unit),
                (None, _) => x.2,
            };
            let (a, b) = (end(&from), end(&to));
            if s.range.integer {
                let steps = (n - 1) as f64;
                if a.fract() != 0.0 || b.fract() != 0.0 || ((b - a) / steps).fract() != 0.0 {
                    return Err(format!(
                        "--vary {arg}: {path} is a count (allowed: {}): FROM and TO must be whole numbers and (TO - FROM)/(N - 1) = {} a whole step",
                        s.range.describe(),
                        (b - a) / steps
                    ));
                }
            }
            for k in 0..n {
                // The last value is TO itself, not TO plus round-off.
                let v = if k == n - 1 { b } else { a + (b - a) * k as f64 / (n - 1) as f64 };
                let si = match &unit {
                    Some(u) => units::to_si(v, u, s.unit).unwrap_or(v),
                    None => v,
                };
                written.push((v, unit.clone(), si));
            }
        } else {
            for item in text.split(',') {
                written.push(number(arg, path, s.unit, item)?);
            }
        }
        let unit = written.iter().find_map(|w| w.1.clone());
        let unit_given = unit.is_some();
        let unit = unit.unwrap_or_else(|| s.unit.to_string());
        let mut values = Vec::with_capacity(written.len());
        let mut values_si = Vec::with_capacity(written.len());
        for (v, u, si) in written {
            let shown = if u.as_deref() == Some(unit.as_str()) || (!unit_given && u.is_none()) {
                v
            } else {
                from_si(si, &unit, s.unit)
            };
            // What the edit applies: the value as written in the axis' unit.
            let si = if unit_given { units::to_si(shown, &unit, s.unit).unwrap_or(si) } else { shown };
            if s.range.integer && shown.fract() != 0.0 {
                return Err(format!(
                    "--vary {arg}: {shown} is not a whole number; {path} is a count (allowed: {})",
                    s.range.describe()
                ));
            }
            if !(si.is_finite() && s.range.contains(si)) {
                let with_unit = |u: &str| if u == "-" { String::new() } else { format!(" {u}") };
                let si_note = if unit == s.unit {
                    String::new()
                } else {
                    format!(" = {}{}", significant(si, 6), with_unit(s.unit))
                };
                return Err(format!(
                    "--vary {arg}: {shown}{}{si_note} is out of range for {path} (allowed: {}{})",
                    with_unit(&unit),
                    s.range.describe(),
                    with_unit(s.unit)
                ));
            }
            values.push(shown);
            values_si.push(si);
        }
        if values.len() > MAX_POINTS {
            return Err(format!("--vary {arg}: {} values, more than {MAX_POINTS}", values.len()));
        }
        Ok(Axis {
            path: path.to_string(),
            unit,
            unit_given,
            si_unit: s.unit,
            values,
            values_si,
            integer: s.range.integer,
        })
    }

    /// The `--set` edit that gives the `k`-th value (the value as written, in the axis' unit).
    pub fn set_arg(&self, k: usize) -> String {
        let unit = if self.unit_given { self.unit.as_str() } else { "" };
        format!("{}={}{unit}", self.path, self.values[k])
    }

    /// The last segment of the path with the unit, for a table's head (`D_orifice [mm]`).
    fn head(&self) -> String {
        let name = self.path.rsplit('.').next().unwrap_or(&self.path);
        format!("{name} [{}]", self.unit)
    }

    /// The path with the unit, for an axis label.
    fn label(&self) -> String {
        format!("{} ({})", self.path, self.unit)
    }
}

/// The key metrics of one run of a batch, or why there are none.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRun {
    /// Every metric of [`ALL`], in its order and SI unit; `None` where the run did not get there.
    pub metrics: Vec<Option<f64>>,
    /// How the run ended.
    pub outcome: RunOutcome,
    /// Both balance residuals within the run's bound.
    pub balances_within_bound: bool,
    pub mass_residual: f64,
    pub energy_residual: f64,
}

/// A point's result: its run, or the message of its failure.
pub type PointResult = Result<PointRun, String>;

impl PointRun {
    /// The metrics of a batch's result.
    pub fn from_batch(result: &BatchResult) -> PointResult {
        match result {
            Ok(run) => Ok(PointRun {
                metrics: ALL.iter().map(|m| m.of_result(run)).collect(),
                outcome: run.outcome.clone(),
                balances_within_bound: run.balances_within_bound(),
                mass_residual: run.summary.mass_residual,
                energy_residual: run.summary.energy_residual,
            }),
            Err(e) => Err(e.to_string()),
        }
    }

    /// A metric's value.
    pub fn get(&self, metric: Metric) -> Option<f64> {
        ALL.iter().position(|m| *m == metric).and_then(|i| self.metrics[i])
    }
}

/// How a point ended, in a few words: `complete`, the outcome's reason, or the failure.
pub fn outcome_text(result: &PointResult) -> String {
    match result {
        Ok(r) => {
            let mut text = if r.outcome.complete() { "complete".to_string() } else { r.outcome.reason() };
            if !r.balances_within_bound {
                let _ =
                    write!(text, "; BALANCE FAILED (mass {:.1e}, energy {:.1e})", r.mass_residual, r.energy_residual);
            }
            text
        }
        Err(e) => format!("FAILED: {e}"),
    }
}

/// The outcome's machine name: that of [`RunOutcome::kind_name`], or `failed`.
pub fn outcome_kind(result: &PointResult) -> &'static str {
    match result {
        Ok(r) => r.outcome.kind_name(),
        Err(_) => "failed",
    }
}

/// `value` with `digits` significant digits (at least none after the point).
pub fn significant(value: f64, digits: i32) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let magnitude = value.abs().log10().floor() as i32;
    let decimals = (digits - 1 - magnitude).max(0) as usize;
    format!("{value:.decimals$}")
}

/// A metric's table cell: its value in display units, `not reached`, `n/a` (the test has no
/// such quantity) or `-` (the run failed).
pub fn metric_cell(result: &PointResult, metric: Metric, closed_bomb: bool) -> String {
    match result {
        Err(_) => "-".to_string(),
        Ok(_) if closed_bomb && !metric.in_closed_bomb() => "n/a".to_string(),
        Ok(r) => match r.get(metric) {
            Some(v) => significant(v * metric.display_unit().1, 6),
            None => "not reached".to_string(),
        },
    }
}

/// The head of a metric's column: `E1 [ms]`.
pub fn metric_head(metric: Metric) -> String {
    format!("{} [{}]", metric.short_label(), metric.display_unit().0)
}

/// Lays out rows of cells in columns, each as wide as its widest cell: numbers right-aligned,
/// the columns in `left` (names) left-aligned, the last (free text) as it is.
pub fn columns(head: &[String], rows: &[Vec<String>], left: &[usize]) -> String {
    table(head, rows, left, true)
}

/// As [`columns`], with the last column aligned like the others (a table of numbers to its end).
pub fn aligned_columns(head: &[String], rows: &[Vec<String>], left: &[usize]) -> String {
    table(head, rows, left, false)
}

/// `last_free`: the last column is written as it is (a free-text outcome), not padded.
fn table(head: &[String], rows: &[Vec<String>], left: &[usize], last_free: bool) -> String {
    let n = head.len();
    let mut width: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in width.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    for row in std::iter::once(head).chain(rows.iter().map(Vec::as_slice)) {
        let mut line = String::from(" ");
        for (i, cell) in row.iter().enumerate() {
            if i + 1 == n && last_free {
                let _ = write!(line, " {cell}");
            } else if left.contains(&i) {
                let _ = write!(line, " {cell:<w$}", w = width[i]);
            } else {
                let _ = write!(line, " {cell:>w$}", w = width[i]);
            }
        }
        let _ = writeln!(out, "{}", line.trim_end());
    }
    out
}

/// A sweep ready to run: every point's device validated.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    /// The base device with the `--set` edits.
    pub base: EditedInput,
    /// The `--set` edits of the base.
    pub sets: Vec<String>,
    pub axes: Vec<Axis>,
    /// Per point: the index of its value on each axis, and its device.
    pub points: Vec<(Vec<usize>, Device)>,
}

/// The grid's points in order, the last axis fastest.
fn grid(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut points = vec![Vec::new()];
    for axis in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                (0..axis.values.len()).map(move |k| {
                    let mut q = p.clone();
                    q.push(k);
                    q
                })
            })
            .collect();
    }
    points
}

impl SweepPlan {
    /// Reads the base document `text` (named `source`) with the `sets` edits, the `vary`
    /// axes, and builds and validates every point's device (a point's values come after the
    /// `sets`, so they replace a `--set` of the same path: the base a group needs, such as a
    /// closed bomb's tank, can be set and varied). Any error (a bad path, value,
    /// unit, range, a point the device checks refuse) is returned here, before any run.
    pub fn new(text: &str, source: &str, sets: &[String], vary: &[String]) -> Result<SweepPlan, String> {
        let base = load_edited(text, source, sets)?;
        if vary.is_empty() {
            return Err("pdd sweep needs at least one --vary PATH=FROM:TO:N or PATH=V1,V2,...".to_string());
        }
        let axes = vary.iter().map(|v| Axis::parse(v, &base.config)).collect::<Result<Vec<_>, _>>()?;
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.path == a.path) {
                return Err(format!("--vary {}: the path is varied twice", a.path));
            }
        }
        let count = axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.values.len()).filter(|&n| n <= MAX_POINTS));
        let Some(_) = count else {
            let sizes: Vec<String> = axes.iter().map(|a| a.values.len().to_string()).collect();
            return Err(format!("the grid of {} points is larger than {MAX_POINTS}", sizes.join(" x ")));
        };
        let mut points = Vec::new();
        for index in grid(&axes) {
            let mut edits = sets.to_vec();
            edits.extend(axes.iter().zip(&index).map(|(a, &k)| a.set_arg(k)));
            let point = |e: String| {
                let values: Vec<String> = axes.iter().zip(&index).map(|(a, &k)| a.set_arg(k)).collect();
                format!("sweep point {}: {e}", values.join(", "))
            };
            let input = load_edited(text, source, &edits).map_err(point)?;
            let device = Device::from_config(&input.config).map_err(|e| point(e.to_string()))?;
            points.push((index, device));
        }
        Ok(SweepPlan { base, sets: sets.to_vec(), axes, points })
    }

    /// Runs every point on every core with `pdd run`'s default options of its device
    /// ([`batch::default_options`]) and the wall-clock limit per run. A sweep stopped by
    /// `cancel` keeps nothing (its table and archive hold the whole grid): [`batch::Stopped`]
    /// counts the points that had finished.
    pub fn run(self, time_limit_s: Option<f64>, cancel: &Cancel) -> Result<Sweep, batch::Stopped> {
        let runs: Vec<RunSpec> = self
            .points
            .iter()
            .map(|(_, device)| {
                let mut options = batch::default_options(device);
                options.time_limit_s = time_limit_s;
                RunSpec { device: device.clone(), options }
            })
            .collect();
        let results = batch::run_batch(&runs, "sweep", cancel).map_err(|stopped| stopped.stopped())?;
        let closed_bomb = self.points.first().is_some_and(|(_, d)| d.test.kind == TestKind::ClosedBomb);
        let points = self
            .points
            .into_iter()
            .zip(&results)
            .map(|((index, _), r)| SweepPoint { index, result: PointRun::from_batch(r) })
            .collect();
        Ok(Sweep { base: self.base, sets: self.sets, axes: self.axes, closed_bomb, points })
    }
}

/// One point of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// The index of its value on each axis.
    pub index: Vec<usize>,
    pub result: PointResult,
}

/// A sweep's results.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub base: EditedInput,
    pub sets: Vec<String>,
    pub axes: Vec<Axis>,
    /// The device is a closed bomb (it has no mechanism metrics).
    pub closed_bomb: bool,
    pub points: Vec<SweepPoint>,
}

impl Sweep {
    /// The value of axis `a` at point `p`, in the axis' unit.
    pub fn value(&self, p: &SweepPoint, a: usize) -> f64 {
        self.axes[a].values[p.index[a]]
    }

    /// Whether every point reached its terminal event with its balances within bound.
    pub fn all_complete(&self) -> bool {
        self.points.iter().all(|p| p.result.as_ref().is_ok_and(|r| r.outcome.complete() && r.balances_within_bound))
    }

    /// The table `pdd sweep` prints.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "pddsim sweep: {}, {} points", self.base.source, self.points.len());
        for a in &self.axes {
            let values: Vec<String> = a.values.iter().map(|v| format!("{v}")).collect();
            let _ = writeln!(out, "  {} [{}]: {}", a.path, a.unit, values.join(", "));
        }
        let _ = writeln!(out);
        let mut head: Vec<String> = self.axes.iter().map(Axis::head).collect();
        head.extend(ALL.iter().map(|m| metric_head(*m)));
        head.push("outcome".to_string());
        let rows: Vec<Vec<String>> = self
            .points
            .iter()
            .map(|p| {
                let mut row: Vec<String> = (0..self.axes.len()).map(|a| format!("{}", self.value(p, a))).collect();
                row.extend(ALL.iter().map(|m| metric_cell(&p.result, *m, self.closed_bomb)));
                row.push(outcome_text(&p.result));
                row
            })
            .collect();
        out.push_str(&columns(&head, &rows, &[]));
        let _ = writeln!(
            out,
            "\nnot reached: the run ended before that event or quantity (see its outcome); n/a: the test has no such quantity; -: the run failed"
        );
        out
    }

    /// The sweep as JSON (keys in docs/sweep.md).
    pub fn to_json(&self) -> Value {
        json!({
            "format": FORMAT,
            "source": self.base.source,
            "set": self.sets,
            "axes": self.axes.iter().map(|a| json!({
                "path": a.path, "unit": a.unit, "si_unit": a.si_unit, "values": a.values, "values_si": a.values_si,
            })).collect::<Vec<_>>(),
            "metrics": ALL.iter().map(|m| json!({"key": m.key(), "label": m.label(), "unit": m.unit()})).collect::<Vec<_>>(),
            "points": self.points.iter().map(|p| {
                let mut o = point_json(&p.result);
                o["values"] = self.axes.iter().enumerate().map(|(a, axis)| (axis.path.clone(), json!(self.value(p, a)))).collect::<serde_json::Map<_, _>>().into();
                o["values_si"] = self.axes.iter().zip(&p.index).map(|(axis, &k)| (axis.path.clone(), json!(axis.values_si[k]))).collect::<serde_json::Map<_, _>>().into();
                o
            }).collect::<Vec<_>>(),
        })
    }

    /// Writes the sweep as an HDF5 file (`pddsim-sweep/1`, docs/sweep.md), whole or not at
    /// all. `command_line` is recorded.
    pub fn write_archive(&self, path: &Path, command_line: &str) -> Result<PathBuf, ArchiveError> {
        let mut w = crate::io::run_archive::create_study_archive(path, FORMAT, command_line)?;
        write_input(&mut w, &self.base, &self.sets)?;
        let paths: Vec<&str> = self.axes.iter().map(|a| a.path.as_str()).collect();
        w.write_str_1d("/axes/path", &paths, "-", "dotted path of each varied parameter, in --vary order")?;
        let units: Vec<&str> = self.axes.iter().map(|a| a.unit.as_str()).collect();
        w.write_str_1d("/axes/unit", &units, "-", "unit each varied parameter was given in")?;
        for a in &self.axes {
            w.write_f64_1d(
                &format!("/axes/values/{}", a.path),
                &a.values_si,
                a.si_unit,
                "the values of this parameter, in the order they run",
            )?;
        }
        for (i, a) in self.axes.iter().enumerate() {
            let column: Vec<f64> = self.points.iter().map(|p| a.values_si[p.index[i]]).collect();
            w.write_f64_1d(
                &format!("/points/values/{}", a.path),
                &column,
                a.si_unit,
                "this parameter's value at each point",
            )?;
            let index: Vec<f64> = self.points.iter().map(|p| p.index[i] as f64).collect();
            w.write_f64_1d(
                &format!("/points/index/{}", a.path),
                &index,
                "1",
                "index of the point's value in /axes/values (from 0)",
            )?;
        }
        let results: Vec<&PointResult> = self.points.iter().map(|p| &p.result).collect();
        write_results(&mut w, &results)?;
        w.finish()
    }

    /// One figure per metric against the first axis, one curve per combination of the other
    /// axes' values, as `DIR/sweep_KEY.png` and `.svg` (a closed bomb: only the metrics it
    /// has). Returns the files written.
    pub fn plot(&self, dir: &Path) -> Result<Vec<PathBuf>, Error> {
        let mut written = Vec::new();
        // A closed bomb's figures of the pack and the forces would be empty.
        for metric in ALL.into_iter().filter(|m| !self.closed_bomb || m.in_closed_bomb()) {
            written.extend(write_figure(&self.figure(metric), dir, &format!("sweep_{}", metric.key()))?);
        }
        Ok(written)
    }

    /// The figure of one metric (see [`Sweep::plot`]).
    pub fn figure(&self, metric: Metric) -> Figure {
        let (unit, factor) = metric.display_unit();
        let x = &self.axes[0];
        // Points that share the values of every other axis form one curve.
        let mut curves: Vec<Curve> = Vec::new();
        for p in &self.points {
            let rest = p.index[1..].to_vec();
            let y = p.result.as_ref().ok().and_then(|r| r.get(metric)).map_or(f64::NAN, |v| v * factor);
            let xy = (x.values[p.index[0]], y);
            match curves.iter_mut().find(|c| c.0 == rest) {
                Some(c) => c.1.push(xy),
                None => curves.push((rest, vec![xy])),
            }
        }
        let series = curves
            .into_iter()
            .enumerate()
            .map(|(i, (rest, points))| {
                let label = self.axes[1..]
                    .iter()
                    .zip(&rest)
                    .map(|(a, &k)| {
                        let name = a.path.rsplit('.').next().unwrap_or(&a.path);
                        let unit = if a.unit == "-" { String::new() } else { format!(" {}", a.unit) };
                        format!("{name} = {}{unit}", a.values[k])
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                Series {
                    label,
                    points,
                    color: i,
                    kind: SeriesKind::Points,
                    style: LineStyle::Solid,
                    axis: Default::default(),
                }
            })
            .collect();
        let panel = Panel {
            title: format!("{} against {}", metric.label(), x.path),
            x_label: x.label(),
            y_label: format!("{} ({unit})", metric.label()),
            series,
            ..Panel::default()
        };
        Figure {
            title: format!("pddsim sweep: {}", self.base.config.name()),
            rows: 1,
            cols: 1,
            size: (1000, 700),
            panels: vec![panel],
        }
    }
}

/// The points of one curve of a sweep's figure, keyed by the indices of the other axes.
type Curve = (Vec<usize>, Vec<(f64, f64)>);

/// A point's outcome and metrics as JSON.
pub fn point_json(result: &PointResult) -> Value {
    let metrics: serde_json::Map<String, Value> = ALL
        .iter()
        .map(|m| {
            let v = result.as_ref().ok().and_then(|r| r.get(*m));
            (m.key().to_string(), json!(v))
        })
        .collect();
    let (complete, balances, missing, error) = match result {
        Ok(r) => (
            r.outcome.complete(),
            Some(r.balances_within_bound),
            r.outcome.missing().iter().map(|k| k.name()).collect::<Vec<_>>(),
            None,
        ),
        Err(e) => (false, None, Vec::new(), Some(e.clone())),
    };
    json!({
        "outcome": outcome_kind(result),
        "reason": outcome_text(result),
        "complete": complete,
        "balances_within_bound": balances,
        "missing_events": missing,
        "error": error,
        "metrics": metrics,
    })
}

/// The base device and its edits: `/input`.
pub(crate) fn write_input(w: &mut ArchiveWriter, base: &EditedInput, sets: &[String]) -> Result<(), ArchiveError> {
    w.write_scalar_str(
        "/input/device_json",
        &base.config.to_json(),
        "-",
        "the base device (pddsim-device/1), with the --set edits applied",
    )?;
    w.write_scalar_str("/input/source", &base.source, "-", "where the base device came from, and its edits")?;
    // Only when there are edits: a list of length 0 is an empty dataspace, which h5diff
    // cannot compare.
    if !sets.is_empty() {
        w.write_str_1d("/input/set", sets, "-", "the --set edits of the base device, in order")?;
    }
    Ok(())
}

/// Every point's outcome (`/points`) and metrics (`/metrics`, NaN where not reached).
pub(crate) fn write_results(w: &mut ArchiveWriter, results: &[&PointResult]) -> Result<(), ArchiveError> {
    let kinds: Vec<&str> = results.iter().map(|r| outcome_kind(r)).collect();
    w.write_str_1d(
        "/points/outcome",
        &kinds,
        "-",
        "how each run ended: terminal_event, end_time, time_limit, flight_to_end_time or failed",
    )?;
    let reasons: Vec<String> = results.iter().map(|r| outcome_text(r)).collect();
    w.write_str_1d(
        "/points/reason",
        &reasons,
        "-",
        "how each run ended, in words (the failure's message for a failed run)",
    )?;
    let complete: Vec<f64> =
        results.iter().map(|r| f64::from(u8::from(r.as_ref().is_ok_and(|r| r.outcome.complete())))).collect();
    w.write_f64_1d("/points/complete", &complete, "1", "1 where the run reached its terminal event, else 0")?;
    let balances: Vec<f64> =
        results.iter().map(|r| f64::from(u8::from(r.as_ref().is_ok_and(|r| r.balances_within_bound)))).collect();
    w.write_f64_1d(
        "/points/balances_within_bound",
        &balances,
        "1",
        "1 where both balance residuals are within the run's bound, else 0",
    )?;
    for (i, m) in ALL.iter().enumerate() {
        let values: Vec<f64> =
            results.iter().map(|r| r.as_ref().ok().and_then(|r| r.metrics[i]).unwrap_or(f64::NAN)).collect();
        w.write_f64_1d(
            &format!("/metrics/{}", m.key()),
            &values,
            m.unit(),
            &format!(
                "{} of each point; NaN where the run did not get there or failed (see /points/outcome)",
                m.label()
            ),
        )?;
    }
    Ok(())
}
