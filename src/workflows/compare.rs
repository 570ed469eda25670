//! Comparison of a run archive with another run or with measured data (`pdd compare`).
//!
//! Definitions (also printed with the table):
//! - Common times: the reference's own time grid inside the overlap of the two time ranges.
//!   The other curve is linearly interpolated onto them (never extrapolated); if both
//!   archives have the very same grid, values are taken index by index, so that a run
//!   compared with itself gives exactly zero even at the duplicated event times of the
//!   grid (the left and right limits of a jump).
//! - diff(t) = other(t) - reference(t), in the channel's SI unit.
//! - peak_ref = max |reference(t)| over the common times.
//! - Relative difference = |diff| / peak_ref (not pointwise |diff|/|ref|, which explodes
//!   where a curve crosses zero); undefined ("n/a", JSON null) when peak_ref = 0.
//! - Tolerance: a channel passes when every common sample satisfies
//!   |diff| <= atol + rtol * peak_ref, and no sample is NaN or infinite.
//!   `atol` is per channel, in its SI unit: given by the user, else [`default_atol`].
//! - Events: each event name present in both runs (the k-th occurrence of a name matched
//!   with the k-th) passes when |t_other - t_ref| <= event_tol. Events found in only one
//!   of the runs are listed but do not decide pass/fail (measured CSVs carry no events).
//! - The comparison passes when every compared channel and every matched event passes, and
//!   both runs are complete (`/summary/complete`): a run that stopped before its terminal event
//!   (E2 or E4 never reached) is named and fails the comparison, unless
//!   [`CompareOptions::allow_incomplete`] is set, which still names it.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::io::measured::{self, archive_channel_for, MeasuredRun};
use crate::io::run_archive::{is_hdf5_file, RunData, RunStatus};
use crate::io::series;
use crate::workflows::plot::{self, display_unit, Axis, Figure, Level, LineStyle, Panel, Series, SeriesKind};
use crate::workflows::Error;

/// Default absolute tolerance of a channel by its SI unit, for channels the user set none for:
/// roughly the resolution of a good measurement of that quantity, so that `--rtol` alone is
/// not defeated by curves that sit at zero for part of the run. (unit, atol in that unit,
/// what has the unit); units not listed get 0.
pub const DEFAULT_ATOL: [(&str, f64, &str); 10] = [
    ("Pa", 1e3, "pressures"),
    ("K", 0.1, "temperatures"),
    ("kg/m3", 1e-3, "densities"),
    ("kg", 1e-9, "masses"),
    ("m", 1e-5, "displacements, compression, regressed web"),
    ("m/s", 1e-3, "velocities"),
    ("N", 1.0, "forces"),
    ("W", 1e-3, "heat flows"),
    ("kg/s", 1e-6, "mass flows"),
    ("m2", 1e-9, "burning surface"),
];

/// A tolerance as the user would type it: plain digits from 1e-3 to 1e5, else with an exponent.
fn tol_text(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The default absolute tolerance for a channel in `si_unit` ([`DEFAULT_ATOL`]; 0 if unlisted).
pub fn default_atol(si_unit: &str) -> f64 {
    DEFAULT_ATOL.iter().find(|(unit, _, _)| *unit == si_unit).map_or(0.0, |(_, atol, _)| *atol)
}

/// The default tolerances as the lines `pdd compare --help` shows under `--atol`.
pub fn default_atol_help() -> String {
    let mut s = String::from(
        "Absolute tolerance in each channel's SI unit: VALUE for all channels, or CHANNEL=VALUE[,...] \
         (repeatable; a channel is an archive name such as p_gg or a measured column such as p_gg_pa). \
         Channels without one get the default of their unit:",
    );
    for (unit, atol, what) in DEFAULT_ATOL {
        s.push_str(&format!("\n  {} {unit}  ({what})", tol_text(atol)));
    }
    s.push_str("\n  0 for any other unit");
    s
}

/// The default tolerances as the Markdown table of `docs/compare.md`.
pub fn default_atol_markdown() -> String {
    let mut s = String::from("| unit | default atol | channels |\n|---|---|---|\n");
    for (unit, atol, what) in DEFAULT_ATOL {
        s.push_str(&format!("| `{unit}` | {} | {what} |\n", tol_text(atol)));
    }
    s
}

/// Options of `pdd compare`.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Relative tolerance, as a fraction of the reference channel's peak |value|.
    pub rtol: f64,
    /// Absolute tolerance for every channel without its own entry, in that channel's SI
    /// unit; `None`: [`default_atol`].
    pub atol_all: Option<f64>,
    /// Absolute tolerance per channel name (archive name, e.g. `p_gg`), SI unit.
    pub atol: BTreeMap<String, f64>,
    /// Allowed event time difference, s.
    pub event_tol_s: f64,
    /// Where to write overlay figures; none if `None`.
    pub out_dir: Option<PathBuf>,
    /// Judge the curves even when a run is incomplete (it is still named).
    pub allow_incomplete: bool,
    /// How a measured OTHER is read (`--columns`, `--fix-units`).
    pub read: measured::ReadOptions,
}

impl Default for CompareOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-3,
            atol_all: None,
            atol: BTreeMap::new(),
            // One step of the default output grid.
            event_tol_s: 1e-5,
            out_dir: None,
            allow_incomplete: false,
            read: Default::default(),
        }
    }
}

impl CompareOptions {
    /// Takes one `--atol` argument: `VALUE` (all channels, each in its SI unit) or
    /// `CHANNEL=VALUE[,CHANNEL=VALUE...]`; measured column names (`p_gg_pa`) are accepted.
    pub fn add_atol_arg(&mut self, arg: &str) -> Result<(), Error> {
        let parse = |text: &str| -> Result<f64, Error> {
            text.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0).ok_or_else(|| Error::BadOption {
                option: "--atol",
                value: arg.to_string(),
                reason: "expected a finite number >= 0, or CHANNEL=VALUE".into(),
            })
        };
        if !arg.contains('=') {
            self.atol_all = Some(parse(arg)?);
            return Ok(());
        }
        for item in arg.split(',') {
            let Some((name, value)) = item.split_once('=') else {
                return Err(Error::BadOption {
                    option: "--atol",
                    value: arg.to_string(),
                    reason: format!("`{item}` is not CHANNEL=VALUE"),
                });
            };
            let name = name.trim();
            let name = archive_channel_for(name).unwrap_or(name);
            self.atol.insert(name.to_string(), parse(value)?);
        }
        Ok(())
    }

    /// Refuses an `--atol CHANNEL=VALUE` whose channel neither input has, with the closest
    /// name: a misspelled channel would otherwise keep its default tolerance unnoticed.
    fn check_channels<'a>(&self, file: &Path, known: impl Iterator<Item = &'a str> + Clone) -> Result<(), Error> {
        for (name, value) in &self.atol {
            if known.clone().any(|k| k == name) {
                continue;
            }
            let candidates = known.clone().chain(measured::CHANNELS.iter().map(|c| c.name));
            let mut reason = format!("no channel `{name}` in {}", file.display());
            if let Some(s) = crate::config::suggest(name, candidates) {
                reason.push_str(&format!("; did you mean `{s}`?"));
            }
            return Err(Error::BadOption { option: "--atol", value: format!("{name}={value}"), reason });
        }
        Ok(())
    }

    fn atol_for(&self, channel: &str, unit: &str) -> f64 {
        self.atol.get(channel).copied().or(self.atol_all).unwrap_or_else(|| default_atol(unit))
    }

    fn check(&self) -> Result<(), Error> {
        let bad = |option: &'static str, v: f64| Error::BadOption {
            option,
            value: tol_text(v),
            reason: "expected a finite number >= 0".into(),
        };
        if !(self.rtol.is_finite() && self.rtol >= 0.0) {
            return Err(bad("--rtol", self.rtol));
        }
        if !(self.event_tol_s.is_finite() && self.event_tol_s >= 0.0) {
            return Err(bad("--event-tol", self.event_tol_s));
        }
        for v in self.atol_all.iter().chain(self.atol.values()) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(bad("--atol", *v));
            }
        }
        Ok(())
    }
}

/// What OTHER was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OtherKind {
    Archive,
    Measured,
}

/// Differences of one channel over the common times, in its SI unit.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelDiff {
    /// Archive channel name (`p_gg`).
    pub name: String,
    /// Name in OTHER (`p_gg_pa` for a CSV, else the same).
    pub other_name: String,
    pub units: String,
    /// Common samples compared.
    pub samples: usize,
    /// Common samples where either value (or the difference) is NaN or infinite.
    pub non_finite: usize,
    pub peak_ref: f64,
    pub max_abs: f64,
    pub rms_abs: f64,
    /// `max_abs / peak_ref`; NaN when `peak_ref` is 0.
    pub max_rel: f64,
    pub rms_rel: f64,
    /// Time of the largest |diff|, s.
    pub t_max_abs_s: f64,
    pub atol: f64,
    pub rtol: f64,
    /// `atol + rtol * peak_ref`.
    pub bound: f64,
    pub passed: bool,
}

/// Time difference of one event present in both runs.
#[derive(Debug, Clone, PartialEq)]
pub struct EventDiff {
    pub name: String,
    pub t_ref_s: f64,
    pub t_other_s: f64,
    /// `t_other - t_ref`, s.
    pub dt_s: f64,
    pub tol_s: f64,
    pub passed: bool,
}

/// A compared run archive that ended before its terminal event.
#[derive(Debug, Clone, PartialEq)]
pub struct IncompleteRun {
    pub file: PathBuf,
    /// `/summary/reason` (or the missing events) in words.
    pub reason: String,
    pub missing_events: Vec<String>,
}

/// The result of `pdd compare`.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub reference: PathBuf,
    pub other: PathBuf,
    pub other_kind: OtherKind,
    pub rtol: f64,
    pub event_tol_s: f64,
    /// Overlap of the two time ranges, s.
    pub overlap_s: (f64, f64),
    pub channels: Vec<ChannelDiff>,
    pub events: Vec<EventDiff>,
    /// Channels of the reference that OTHER lacks (for a CSV: mapped channels only).
    pub only_in_reference: Vec<String>,
    pub only_in_other: Vec<String>,
    pub events_only_in_reference: Vec<String>,
    pub events_only_in_other: Vec<String>,
    /// Figures written (PNG and SVG per channel).
    pub figures: Vec<PathBuf>,
    /// The inputs (reference first) that are incomplete runs.
    pub incomplete: Vec<IncompleteRun>,
    /// Whether incomplete runs were allowed ([`CompareOptions::allow_incomplete`]).
    pub allow_incomplete: bool,
}

impl Comparison {
    /// Every compared channel and every matched event within tolerance, and no incomplete run
    /// (unless allowed).
    pub fn passed(&self) -> bool {
        self.curves_passed() && !self.refused_incomplete()
    }

    /// Every compared channel and every matched event within tolerance.
    pub fn curves_passed(&self) -> bool {
        self.channels.iter().all(|c| c.passed) && self.events.iter().all(|e| e.passed)
    }

    /// An input is an incomplete run and incomplete runs were not allowed.
    pub fn refused_incomplete(&self) -> bool {
        !self.incomplete.is_empty() && !self.allow_incomplete
    }

    /// Machine-readable form; NaN (undefined relative differences) becomes `null`.
    pub fn to_json(&self) -> Value {
        let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        let channels: Vec<Value> = self
            .channels
            .iter()
            .map(|c| {
                json!({
                    "name": c.name,
                    "other_name": c.other_name,
                    "units": c.units,
                    "samples": c.samples,
                    "non_finite": c.non_finite,
                    "peak_ref": num(c.peak_ref),
                    "max_abs_diff": num(c.max_abs),
                    "rms_abs_diff": num(c.rms_abs),
                    "max_rel_diff": num(c.max_rel),
                    "rms_rel_diff": num(c.rms_rel),
                    "t_max_abs_diff_s": num(c.t_max_abs_s),
                    "atol": num(c.atol),
                    "rtol": num(c.rtol),
                    "bound": num(c.bound),
                    "passed": c.passed,
                })
            })
            .collect();
        let events: Vec<Value> = self
            .events
            .iter()
            .map(|e| {
                json!({
                    "name": e.name,
                    "t_ref_s": num(e.t_ref_s),
                    "t_other_s": num(e.t_other_s),
                    "dt_s": num(e.dt_s),
                    "tol_s": num(e.tol_s),
                    "passed": e.passed,
                })
            })
            .collect();
        json!({
            "reference": self.reference.display().to_string(),
            "other": self.other.display().to_string(),
            "other_kind": match self.other_kind {
                OtherKind::Archive => "archive",
                OtherKind::Measured => "measured",
            },
            "definitions": {
                "diff": "other - reference on the reference grid inside the time overlap",
                "relative": "|diff| / peak_ref, peak_ref = max |reference| over the overlap",
                "pass": "|diff| <= atol + rtol * peak_ref at every common time, no NaN",
                "events": "|t_other - t_ref| <= event_tol_s for names in both runs",
            },
            "rtol": self.rtol,
            "event_tol_s": self.event_tol_s,
            "overlap_s": [num(self.overlap_s.0), num(self.overlap_s.1)],
            "channels": channels,
            "events": events,
            "only_in_reference": self.only_in_reference,
            "only_in_other": self.only_in_other,
            "events_only_in_reference": self.events_only_in_reference,
            "events_only_in_other": self.events_only_in_other,
            "figures": self.figures.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "incomplete": self.incomplete.iter().map(|r| json!({
                "file": r.file.display().to_string(),
                "reason": r.reason,
                "missing_events": r.missing_events,
            })).collect::<Vec<_>>(),
            "allow_incomplete": self.allow_incomplete,
            "curves_passed": self.curves_passed(),
            "passed": self.passed(),
        })
    }
}

/// A number for the table: 4 significant digits, `n/a` for NaN.
fn g(v: f64) -> String {
    if v.is_nan() {
        return "n/a".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.3e}")
    }
}

impl Comparison {
    /// The warning lines about incomplete runs, for the top and the end of the table.
    fn incomplete_lines(&self) -> Vec<String> {
        self.incomplete
            .iter()
            .map(|r| format!("WARNING: {} is an INCOMPLETE run: {}", r.file.display(), r.reason))
            .collect()
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // First, where it cannot be missed: curves of a run that stopped early may agree
        // where they overlap and still say nothing about the firing.
        for line in self.incomplete_lines() {
            writeln!(f, "{line}")?;
        }
        if !self.incomplete.is_empty() {
            writeln!(f)?;
        }
        writeln!(
            f,
            "reference: {}\nother:     {} ({})",
            self.reference.display(),
            self.other.display(),
            match self.other_kind {
                OtherKind::Archive => "run archive",
                OtherKind::Measured => "measured CSV",
            }
        )?;
        writeln!(
            f,
            "common times: reference grid from {} ms to {} ms; diff = other - reference, in the channel's unit; \
             rel = |diff| / peak |reference|, a fraction like rtol; pass: |diff| <= atol + rtol * peak_ref \
             (rtol {})",
            g(self.overlap_s.0 * 1e3),
            g(self.overlap_s.1 * 1e3),
            g(self.rtol)
        )?;
        let display_name = |c: &ChannelDiff| {
            if c.name == c.other_name {
                c.name.clone()
            } else {
                format!("{} ({})", c.name, c.other_name)
            }
        };
        let w = self.channels.iter().map(|c| display_name(c).chars().count()).max().unwrap_or(0).max(7);
        writeln!(
            f,
            "{:<w$} {:>6} {:>11} {:>11} {:>11} {:>12} {:>12} {:>11} {:>11}  result",
            "channel", "unit", "peak ref", "max |diff|", "rms diff", "max rel frac", "rms rel frac", "atol", "bound"
        )?;
        for c in &self.channels {
            let name = display_name(c);
            let mut result = if c.passed { "ok" } else { "FAIL" }.to_string();
            if c.non_finite > 0 {
                result.push_str(&format!(" ({} non-finite samples)", c.non_finite));
            }
            writeln!(
                f,
                "{:<w$} {:>6} {:>11} {:>11} {:>11} {:>12} {:>12} {:>11} {:>11}  {result}",
                name,
                c.units,
                g(c.peak_ref),
                g(c.max_abs),
                g(c.rms_abs),
                g(c.max_rel),
                g(c.rms_rel),
                g(c.atol),
                g(c.bound),
            )?;
        }
        if !self.events.is_empty() {
            let w = self.events.iter().map(|e| e.name.chars().count()).max().unwrap_or(0).max(5);
            writeln!(
                f,
                "\n{:<w$} {:>12} {:>12} {:>12} {:>10}  result",
                "event", "t ref (ms)", "t other (ms)", "diff (ms)", "tol (ms)"
            )?;
            for e in &self.events {
                writeln!(
                    f,
                    "{:<w$} {:>12} {:>12} {:>12} {:>10}  {}",
                    e.name,
                    g(e.t_ref_s * 1e3),
                    g(e.t_other_s * 1e3),
                    g(e.dt_s * 1e3),
                    g(e.tol_s * 1e3),
                    if e.passed { "ok" } else { "FAIL" }
                )?;
            }
        }
        let list = |v: &[String]| v.join(", ");
        if !self.only_in_reference.is_empty() {
            writeln!(f, "channels only in the reference: {}", list(&self.only_in_reference))?;
        }
        if !self.only_in_other.is_empty() {
            writeln!(f, "channels only in other: {}", list(&self.only_in_other))?;
        }
        if !self.events_only_in_reference.is_empty() {
            writeln!(f, "events only in the reference (not judged): {}", list(&self.events_only_in_reference))?;
        }
        if !self.events_only_in_other.is_empty() {
            writeln!(f, "events only in other (not judged): {}", list(&self.events_only_in_other))?;
        }
        for line in self.incomplete_lines() {
            writeln!(f, "{line}")?;
        }
        if self.refused_incomplete() {
            let curves =
                if self.curves_passed() { "the curves agree within tolerance" } else { "the curves differ too" };
            writeln!(
                f,
                "FAILED: an incomplete run is not compared ({curves}; --allow-incomplete judges the curves alone)"
            )
        } else {
            writeln!(f, "{}", if self.passed() { "PASSED" } else { "FAILED" })
        }
    }
}

/// A curve to compare: sample times (s) and values.
struct Curve {
    /// Archive channel name.
    name: String,
    /// Name in OTHER (the CSV column).
    other_name: String,
    units: String,
    times: Vec<f64>,
    values: Vec<f64>,
}

fn check_time(file: &Path, channel: &str, t: &[f64]) -> Result<(), Error> {
    if let Some(i) = t.iter().position(|v| !v.is_finite()) {
        return Err(Error::BadTime {
            file: file.to_path_buf(),
            channel: channel.to_string(),
            reason: format!("time sample {i} is {}", t[i]),
        });
    }
    if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
        return Err(Error::BadTime {
            file: file.to_path_buf(),
            channel: channel.to_string(),
            reason: format!("time decreases at sample {}: {} s after {} s", i + 1, t[i + 1], t[i]),
        });
    }
    Ok(())
}

/// OTHER's curves by archive channel name, and its events (none for a CSV).
struct OtherData {
    kind: OtherKind,
    curves: Vec<Curve>,
    events: Vec<(String, f64)>,
    /// How the run ended (none for a CSV).
    status: Option<RunStatus>,
}

fn other_curves(other: &Path, reference: &RunData, read: &measured::ReadOptions) -> Result<OtherData, Error> {
    if is_hdf5_file(other)? {
        let run = RunData::load(other)?;
        check_time(other, "/timeseries/time", &run.time)?;
        let curves = run
            .channels
            .iter()
            .map(|(name, ch)| Curve {
                name: name.clone(),
                other_name: name.clone(),
                units: ch.series.units.clone(),
                times: run.time.clone(),
                values: ch.series.values.clone(),
            })
            .collect();
        return Ok(OtherData { kind: OtherKind::Archive, curves, events: run.events, status: run.status });
    }
    let expectation = crate::workflows::measured_checks::Expectation::of_run(reference);
    let (m, notes): (MeasuredRun, _) = crate::workflows::measured_checks::load(other, &expectation, read)
        .map_err(|e| export_table_hint(other).unwrap_or(Error::Measured(e)))?;
    crate::workflows::measured_checks::say(&notes);
    let mut curves = Vec::new();
    for ch in &m.channels {
        let Some(name) = archive_channel_for(&ch.name) else {
            continue;
        };
        check_time(other, &ch.name, &ch.times_s)?;
        curves.push(Curve {
            name: name.to_string(),
            other_name: ch.name.clone(),
            units: ch.unit.clone(),
            times: ch.times_s.clone(),
            values: ch.values.clone(),
        });
    }
    Ok(OtherData { kind: OtherKind::Measured, curves, events: Vec::new(), status: None })
}

/// The error for a `pdd export` table given as OTHER: it is not measured data, and the reader's
/// "first column must be `time_s`" would not say what to do instead.
fn export_table_hint(file: &Path) -> Option<Error> {
    let text = std::fs::read_to_string(file).ok()?;
    let header = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#'))?;
    header.starts_with("time (").then(|| Error::BadOption {
        option: "OTHER",
        value: file.display().to_string(),
        reason: "a `pdd export` table (`time (s)`, `p_gg (Pa)`, ...), not measured data; `pdd export RUN.h5 --csv \
                 OUT.csv --format measured` writes the measured-data CSV (docs/measured-data.md)"
            .to_string(),
    })
}

/// OTHER's times moved onto the reference's where they lie within 1e-9 of a reference
/// step of one: a CSV prints its times at the grid's resolution (`pdd export --format
/// measured`), which drops only float noise, and a sample at the same time is compared as
/// such instead of through an interpolation that would turn the noise into a difference.
fn snap_to_grid(times: &[f64], grid: &[f64]) -> Vec<f64> {
    let mut steps: Vec<f64> = grid.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if steps.is_empty() {
        return times.to_vec();
    }
    steps.sort_by(f64::total_cmp);
    let tol = 1e-9 * steps[steps.len() / 2];
    times
        .iter()
        .map(|&t| {
            let i = grid.partition_point(|g| *g < t);
            [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|j| grid.get(j))
                .find(|g| (**g - t).abs() <= tol)
                .copied()
                .unwrap_or(t)
        })
        .collect()
}

fn span(t: &[f64]) -> (f64, f64) {
    (t.first().copied().unwrap_or(f64::NAN), t.last().copied().unwrap_or(f64::NAN))
}

/// `pdd compare REF OTHER`: OTHER is a run archive (recognised by the HDF5 signature) or a
/// measured-format CSV.
pub fn compare(reference: &Path, other: &Path, opts: &CompareOptions) -> Result<Comparison, Error> {
    opts.check()?;
    if let Some(dir) = &opts.out_dir {
        crate::io::output_path::check_folder("-o", dir)?;
    }
    let run = RunData::load(reference)?;
    check_time(reference, "/timeseries/time", &run.time)?;
    let OtherData { kind: other_kind, curves, events: other_events, status: other_status } = other_curves(other, &run, &opts.read)?;
    opts.check_channels(
        reference,
        run.channels.keys().map(String::as_str).chain(curves.iter().map(|c| c.name.as_str())),
    )?;

    let ref_span = span(&run.time);
    let mut channels = Vec::new();
    let mut only_in_other = Vec::new();
    let mut figures = Vec::new();
    let mut overlap_all: Option<(f64, f64)> = None;
    let mut any_overlap = false;
    let mut other_span_all = (f64::INFINITY, f64::NEG_INFINITY);
    for curve in &curves {
        let (name, other_name) = (curve.name.as_str(), curve.other_name.as_str());
        let Some(rc) = run.channel(name) else {
            only_in_other.push(other_name.to_string());
            continue;
        };
        if rc.series.units != curve.units {
            return Err(Error::UnitMismatch {
                file: other.to_path_buf(),
                channel: other_name.to_string(),
                reference_unit: rc.series.units.clone(),
                other_unit: curve.units.clone(),
            });
        }
        let os = span(&curve.times);
        other_span_all = (other_span_all.0.min(os.0), other_span_all.1.max(os.1));
        let (lo, hi) = (ref_span.0.max(os.0), ref_span.1.min(os.1));
        let snapped = snap_to_grid(&curve.times, &run.time);
        let curve = &Curve {
            name: curve.name.clone(),
            other_name: curve.other_name.clone(),
            units: curve.units.clone(),
            times: snapped,
            values: curve.values.clone(),
        };
        let same_grid = curve.times == run.time;
        let mut common_t = Vec::new();
        let mut ref_v = Vec::new();
        let mut oth_v = Vec::new();
        for (i, (&t, &r)) in run.time.iter().zip(&rc.series.values).enumerate() {
            if !(lo..=hi).contains(&t) {
                continue;
            }
            let o = if same_grid { Some(curve.values[i]) } else { series::interpolate(&curve.times, &curve.values, t) };
            if let Some(o) = o {
                common_t.push(t);
                ref_v.push(r);
                oth_v.push(o);
            }
        }
        if common_t.is_empty() {
            continue;
        }
        any_overlap = true;
        overlap_all = Some(match overlap_all {
            None => (lo, hi),
            Some((a, b)) => (a.min(lo), b.max(hi)),
        });
        let atol = opts.atol_for(name, &rc.series.units);
        let d = channel_diff(name, other_name, &rc.series.units, &common_t, &ref_v, &oth_v, atol, opts.rtol);
        if let Some(dir) = &opts.out_dir {
            let mut fig = overlay_figure(&d, &run.label, &file_label(other), &common_t, &ref_v, &oth_v);
            // Both runs' events (a CSV has none): where they differ, each has its marker, named
            // by its file.
            let other_label = file_label(other);
            let mut sets = vec![(run.label.as_str(), run.events.as_slice())];
            if other_kind == OtherKind::Archive {
                sets.push((other_label.as_str(), other_events.as_slice()));
            }
            let marks = plot::merged_event_marks(&sets, 2e-3 * (ref_span.1 - ref_span.0) * 1e3);
            for panel in &mut fig.panels {
                panel.markers = marks.clone();
            }
            figures.extend(plot::write_figure(&fig, dir, &format!("compare_{name}"))?);
        }
        channels.push(d);
    }
    if !any_overlap {
        let compared_any = curves.iter().any(|c| run.channel(&c.name).is_some());
        if compared_any {
            return Err(Error::NoOverlap {
                reference: reference.to_path_buf(),
                other: other.to_path_buf(),
                reference_range_s: ref_span,
                other_range_s: other_span_all,
            });
        }
        return Err(Error::NoCommonChannel { reference: reference.to_path_buf(), other: other.to_path_buf() });
    }
    let compared: Vec<&str> = curves.iter().map(|c| c.name.as_str()).collect();
    let only_in_reference: Vec<String> = run
        .channels
        .keys()
        .filter(|n| !compared.contains(&n.as_str()))
        // Against a CSV only the channels the format can carry are worth listing.
        .filter(|n| other_kind == OtherKind::Archive || measured::measured_channel_for(n).is_some())
        .cloned()
        .collect();

    let (events, events_only_in_reference, events_only_in_other) =
        match_events(&run.events, &other_events, opts.event_tol_s);
    // A run compared with itself is named once.
    let other_status = other_status.filter(|_| other != reference);
    let incomplete = [(reference, run.status.as_ref()), (other, other_status.as_ref())]
        .into_iter()
        .filter_map(|(file, status)| {
            let status = status.filter(|s| !s.complete)?;
            Some(IncompleteRun {
                file: file.to_path_buf(),
                reason: status.describe(),
                missing_events: status.missing_events.clone(),
            })
        })
        .collect();
    Ok(Comparison {
        reference: reference.to_path_buf(),
        other: other.to_path_buf(),
        other_kind,
        rtol: opts.rtol,
        event_tol_s: opts.event_tol_s,
        overlap_s: overlap_all.unwrap_or((f64::NAN, f64::NAN)),
        channels,
        events,
        only_in_reference,
        only_in_other,
        events_only_in_reference,
        events_only_in_other,
        figures,
        incomplete,
        allow_incomplete: opts.allow_incomplete,
    })
}

fn file_label(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

#[allow(clippy::too_many_arguments)]
fn channel_diff(
    name: &str,
    other_name: &str,
    units: &str,
    t: &[f64],
    r: &[f64],
    o: &[f64],
    atol: f64,
    rtol: f64,
) -> ChannelDiff {
    let peak_ref = r.iter().filter(|v| v.is_finite()).fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut non_finite = 0;
    let mut max_abs = 0.0_f64;
    let mut t_max = t.first().copied().unwrap_or(f64::NAN);
    let mut sum_sq = 0.0;
    let mut n_finite = 0usize;
    for i in 0..t.len() {
        let d = o[i] - r[i];
        if !d.is_finite() {
            non_finite += 1;
            continue;
        }
        n_finite += 1;
        sum_sq += d * d;
        if d.abs() > max_abs {
            max_abs = d.abs();
            t_max = t[i];
        }
    }
    let rms_abs = if n_finite > 0 { (sum_sq / n_finite as f64).sqrt() } else { f64::NAN };
    if n_finite == 0 {
        max_abs = f64::NAN;
    }
    let rel = |v: f64| {
        if peak_ref > 0.0 {
            v / peak_ref
        } else {
            f64::NAN
        }
    };
    let bound = atol + rtol * peak_ref;
    ChannelDiff {
        name: name.to_string(),
        other_name: other_name.to_string(),
        units: units.to_string(),
        samples: t.len(),
        non_finite,
        peak_ref,
        max_abs,
        rms_abs,
        max_rel: rel(max_abs),
        rms_rel: rel(rms_abs),
        t_max_abs_s: t_max,
        atol,
        rtol,
        bound,
        passed: non_finite == 0 && n_finite > 0 && max_abs <= bound,
    }
}

/// Matches the k-th occurrence of a name in one run with the k-th in the other.
fn match_events(
    reference: &[(String, f64)],
    other: &[(String, f64)],
    tol: f64,
) -> (Vec<EventDiff>, Vec<String>, Vec<String>) {
    let mut used = vec![false; other.len()];
    let mut matched = Vec::new();
    let mut only_ref = Vec::new();
    for (name, t_ref) in reference {
        let hit = other.iter().enumerate().find(|(j, (n, _))| !used[*j] && n == name);
        match hit {
            Some((j, (_, t_other))) => {
                used[j] = true;
                let dt = t_other - t_ref;
                matched.push(EventDiff {
                    name: name.clone(),
                    t_ref_s: *t_ref,
                    t_other_s: *t_other,
                    dt_s: dt,
                    tol_s: tol,
                    // NaN fails: the comparison cannot vouch for an event time it cannot read.
                    passed: dt.abs() <= tol,
                });
            }
            None => only_ref.push(name.clone()),
        }
    }
    let only_other = other.iter().zip(&used).filter(|(_, u)| !**u).map(|((n, _), _)| n.clone()).collect();
    (matched, only_ref, only_other)
}

fn overlay_figure(d: &ChannelDiff, ref_label: &str, other_label: &str, t: &[f64], r: &[f64], o: &[f64]) -> Figure {
    let (k, unit) = display_unit(&d.units);
    let pts = |v: &[f64]| -> Vec<(f64, f64)> { t.iter().zip(v).map(|(t, v)| (t * 1e3, v * k)).collect() };
    let diff: Vec<f64> = o.iter().zip(r).map(|(o, r)| o - r).collect();
    let x_label = "time since firing (ms)".to_string();
    let top = Panel {
        title: format!("{}: reference vs other", d.name),
        x_label: x_label.clone(),
        y_label: format!("{} ({unit})", d.name),
        series: vec![
            Series {
                label: format!("reference ({ref_label})"),
                points: pts(r),
                color: 0,
                kind: SeriesKind::Line,
                style: LineStyle::Solid,
                axis: Axis::Left,
            },
            Series {
                label: format!("other ({other_label})"),
                points: pts(o),
                color: 1,
                kind: SeriesKind::Line,
                style: LineStyle::Solid,
                axis: Axis::Left,
            },
        ],
        ..Default::default()
    };
    let bottom = Panel {
        title: format!(
            "difference other - reference (max |diff| {} {unit}, bound {} {unit})",
            g(d.max_abs * k),
            g(d.bound * k)
        ),
        x_label,
        y_label: format!("diff ({unit})"),
        series: vec![Series {
            label: String::new(),
            points: pts(&diff),
            color: 2,
            kind: SeriesKind::Line,
            style: LineStyle::Solid,
            axis: Axis::Left,
        }],
        levels: vec![
            Level { at: d.bound * k, label: "+bound".into(), axis: Axis::Left },
            Level { at: -d.bound * k, label: "-bound".into(), axis: Axis::Left },
        ],
        ..Default::default()
    };
    Figure { title: String::new(), rows: 2, cols: 1, size: (1100, 900), panels: vec![top, bottom] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::measured::Channel;
    use crate::io::run_archive::test_support::*;

    #[test]
    fn the_docs_list_the_default_tolerance_of_every_unit() {
        let doc = include_str!("../../docs/compare.md");
        assert!(
            doc.contains(&default_atol_markdown()),
            "docs/compare.md is out of date; its table of default tolerances should read:\n{}",
            default_atol_markdown()
        );
        assert_eq!(default_atol("Pa"), 1e3);
        assert_eq!(default_atol("1"), 0.0);
    }

    #[test]
    fn run_against_itself_is_exactly_zero() {
        let dir = tmp_dir("cmp-self");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let c = compare(&a, &a, &CompareOptions::default()).unwrap();
        assert_eq!(c.other_kind, OtherKind::Archive);
        assert_eq!(c.channels.len(), 15, "{c}");
        for ch in &c.channels {
            assert_eq!(ch.max_abs, 0.0, "{}", ch.name);
            assert_eq!(ch.rms_abs, 0.0, "{}", ch.name);
            assert!(ch.passed);
        }
        assert_eq!(c.events.len(), 3);
        assert!(c.events.iter().all(|e| e.dt_s == 0.0 && e.passed));
        assert!(c.passed());
        assert!(c.only_in_reference.is_empty() && c.only_in_other.is_empty());
        let text = c.to_string();
        assert!(text.contains("p_gg") && text.contains("Pa") && text.trim_end().ends_with("PASSED"));
        assert_eq!(c.to_json()["passed"], true);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn perturbed_coarse_run_fails_tight_passes_loose() {
        let dir = tmp_dir("cmp-pert");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let b = write_run(
            &dir.join("b.h5"),
            &FakeRun { dt: 5e-5, p_scale: 1.01, event_shift: 2e-5, t_end: 0.015, ..Default::default() },
        );
        let tight =
            CompareOptions { rtol: 1e-4, event_tol_s: 1e-6, out_dir: Some(dir.join("fig")), ..Default::default() };
        let c = compare(&a, &b, &tight).unwrap();
        assert!(!c.passed(), "{c}");
        assert_eq!(c.overlap_s.0, 0.0);
        assert!((c.overlap_s.1 - 0.015).abs() < 1e-12, "{:?}", c.overlap_s);
        let p = c.channels.iter().find(|c| c.name == "p_gg").unwrap();
        // 1 % of a 32 MPa pulse, plus a little interpolation error on the coarse grid.
        let peak = 3.2e7 + 101_325.0;
        assert!((p.peak_ref - peak).abs() < 1e3, "{}", p.peak_ref);
        assert!((p.max_rel - 0.01).abs() < 1e-3, "{}", p.max_rel);
        assert!(p.rms_abs > 0.0 && p.rms_abs < p.max_abs);
        assert!(!p.passed);
        assert_eq!(p.atol, 1e3);
        for e in &c.events {
            assert!((e.dt_s - 2e-5).abs() < 1e-12, "{e:?}");
            assert!(!e.passed);
        }
        assert!(c.to_string().contains("FAIL"));
        let j = c.to_json();
        assert_eq!(j["passed"], false);
        assert!(!j["channels"][0]["units"].as_str().unwrap().is_empty());
        // Figures: PNG + SVG per channel.
        assert_eq!(c.figures.len(), 2 * c.channels.len());
        let png = std::fs::read(dir.join("fig/compare_p_gg.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG"));
        assert!(std::fs::read_to_string(dir.join("fig/compare_p_gg.svg")).unwrap().contains("<svg"));

        let mut loose = CompareOptions { rtol: 0.02, event_tol_s: 5e-5, ..Default::default() };
        // Coarse grid on the displacement ramp: a few µm of interpolation error.
        loose.add_atol_arg("x_piston=1e-4,x_pack_m=1e-4").unwrap();
        let c = compare(&a, &b, &loose).unwrap();
        assert!(c.passed(), "{c}");
        assert!(c.figures.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn against_measured_csv_with_noise() {
        let dir = tmp_dir("cmp-csv");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        // Deterministic pseudo-noise of +-0.5 % of each channel's scale.
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut m = MeasuredRun { source: "synthetic".into(), ..Default::default() };
        for (col, ch, unit, scale) in [
            ("p_gg_pa", "p_gg", "Pa", 3.2e7),
            ("force_n", "mount_load", "N", 25_000.0),
            ("v_pack_m_s", "v_pack", "m/s", 64.0),
        ] {
            // 20 kHz recorder starting before the firing command and ending early.
            let times: Vec<f64> = (0..300).map(|i| -1e-3 + i as f64 * 5e-5).collect();
            let values = times.iter().map(|&t| curve(ch, t.max(0.0)) + 0.01 * scale * noise()).collect();
            m.channels.push(Channel { name: col.into(), unit: unit.into(), times_s: times, values });
        }
        let csv = dir.join("shot.csv");
        std::fs::write(&csv, m.to_csv().unwrap()).unwrap();
        let c = compare(&a, &csv, &CompareOptions { rtol: 0.01, ..Default::default() }).unwrap();
        assert_eq!(c.other_kind, OtherKind::Measured);
        let names: Vec<&str> = c.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["p_gg", "mount_load", "v_pack"]);
        assert_eq!(c.channels[0].other_name, "p_gg_pa");
        // Overlap: reference from 0, CSV to 1e-3 * (-1 + 299 * 0.05) = 13.95 ms.
        assert!((c.overlap_s.1 - 0.01395).abs() < 1e-9, "{:?}", c.overlap_s);
        for ch in &c.channels {
            assert!(ch.max_abs > 0.0 && ch.max_rel < 0.01, "{ch:?}");
        }
        assert!(c.passed(), "{c}");
        assert!(c.events.is_empty());
        assert_eq!(c.events_only_in_reference.len(), 3);
        assert!(c.only_in_reference.contains(&"p_pl".to_string()));
        assert!(c.to_string().contains("p_gg (p_gg_pa)"));
        let strict = compare(&a, &csv, &CompareOptions { rtol: 1e-3, ..Default::default() }).unwrap();
        assert!(!strict.passed());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn event_time_differences() {
        let dir = tmp_dir("cmp-ev");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let b = write_run(
            &dir.join("b.h5"),
            &FakeRun {
                events: vec![("E1 burst disk", 0.00203), ("E2 pin break", 0.00399), ("E4 pack stops", 0.015)],
                ..Default::default()
            },
        );
        let opts = CompareOptions { rtol: 1.0, event_tol_s: 2e-5, ..Default::default() };
        let c = compare(&a, &b, &opts).unwrap();
        let e1 = &c.events[0];
        assert_eq!(e1.name, "E1 burst disk");
        assert!((e1.dt_s - 3e-5).abs() < 1e-12 && !e1.passed);
        let e2 = &c.events[1];
        assert!((e2.dt_s + 1e-5).abs() < 1e-12 && e2.passed);
        assert_eq!(c.events_only_in_reference, ["E3 piston exit"]);
        assert_eq!(c.events_only_in_other, ["E4 pack stops"]);
        assert!(!c.passed());
        let text = c.to_string();
        assert!(text.contains("E1 burst disk") && text.contains("0.03000"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_input_gives_errors_not_panics() {
        let dir = tmp_dir("cmp-err");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        // No overlap: a CSV entirely after the run.
        let csv = dir.join("late.csv");
        std::fs::write(&csv, "time_s,p_gg_pa\n1.0,1e6\n1.1,2e6\n").unwrap();
        let e = compare(&a, &csv, &CompareOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NoOverlap { .. }), "{e}");
        assert!(e.to_string().contains("late.csv") && e.to_string().contains("a.h5"));
        // No common channel: a CSV with temperatures only vs an archive lacking them is
        // impossible here, so use a bare archive with one unrelated channel.
        let bare = dir.join("bare.h5");
        {
            let mut w = crate::io::archive::ArchiveWriter::create(&bare).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 1.0], "s", "t").unwrap();
            w.write_f64_1d("/timeseries/other", &[0.0, f64::NAN], "1", "x").unwrap();
            w.finish().unwrap();
        }
        let e = compare(&a, &bare, &CompareOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NoCommonChannel { .. }), "{e}");
        // Missing file, unit mismatch, bad CSV, bad options.
        let e = compare(&a, &dir.join("nope.csv"), &CompareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("nope.csv"), "{e}");
        let e = compare(&dir.join("nope.h5"), &a, &CompareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("nope.h5"), "{e}");
        let bad = dir.join("bad.csv");
        std::fs::write(&bad, "time_s,p_gg_pa\n0,NaN\n").unwrap();
        let e = compare(&a, &bad, &CompareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("bad.csv") && e.to_string().contains("p_gg_pa"));
        let mut o = CompareOptions::default();
        assert!(o.add_atol_arg("abc").is_err());
        // A channel name without `=VALUE` is read as the value for all channels and refused.
        let e = o.add_atol_arg("p_gg").unwrap_err();
        assert!(matches!(e, Error::BadOption { option: "--atol", ref value, .. } if value == "p_gg"), "{e}");
        assert_eq!(e.to_string(), "--atol p_gg: expected a finite number >= 0, or CHANNEL=VALUE");
        assert_eq!(o.atol_all, None, "a refused argument sets nothing");
        let e = o.add_atol_arg("p_gg=-1").unwrap_err();
        assert!(matches!(e, Error::BadOption { option: "--atol", .. }), "{e}");
        assert!(o.atol.is_empty(), "{:?}", o.atol);
        let e = o.add_atol_arg("p_gg=1,t_gg").unwrap_err();
        assert!(e.to_string().contains("`t_gg` is not CHANNEL=VALUE"), "{e}");
        // Measured column names set the tolerance of the archive channel they measure.
        o.add_atol_arg("p_gg_pa=5").unwrap();
        assert_eq!(o.atol.get("p_gg"), Some(&5.0));
        assert_eq!(o.atol_for("p_gg", "Pa"), 5.0);
        assert_eq!(o.atol_for("p_pl", "Pa"), default_atol("Pa"));
        o.add_atol_arg("0.5").unwrap();
        assert_eq!((o.atol_all, o.atol_for("p_pl", "Pa"), o.atol_for("p_gg", "Pa")), (Some(0.5), 0.5, 5.0));
        o.atol.clear();
        o.atol_all = None;
        o.rtol = f64::NAN;
        let e = compare(&a, &a, &o).unwrap_err();
        assert!(e.to_string().contains("--rtol"), "{e}");
        // NaN in the other run's curve: reported as failing, no panic.
        let nan = dir.join("nan.h5");
        {
            let mut w = crate::io::archive::ArchiveWriter::create(&nan).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 0.01], "s", "t").unwrap();
            w.write_f64_1d("/timeseries/p_gg", &[1e5, f64::NAN], "Pa", "p").unwrap();
            w.write_f64_1d("/timeseries/t_gg", &[300.0, 300.0], "degC", "t").unwrap();
            w.finish().unwrap();
        }
        let e = compare(&a, &nan, &CompareOptions::default()).unwrap_err();
        assert!(matches!(e, Error::UnitMismatch { ref channel, .. } if channel == "t_gg"), "{e}");
        let e = compare(&nan, &a, &CompareOptions::default()).unwrap_err();
        assert!(e.to_string().contains("t_gg"), "{e}");
        let nan2 = dir.join("nan2.h5");
        {
            let mut w = crate::io::archive::ArchiveWriter::create(&nan2).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 0.005, 0.01], "s", "t").unwrap();
            w.write_f64_1d("/timeseries/p_gg", &[1e5, f64::NAN, 2e5], "Pa", "p").unwrap();
            w.finish().unwrap();
        }
        let c = compare(&a, &nan2, &CompareOptions::default()).unwrap();
        let p = &c.channels[0];
        assert!(p.non_finite > 0 && !p.passed, "{p:?}");
        assert!(!c.passed());
        let _ = c.to_json().to_string();
        let _ = c.to_string();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
