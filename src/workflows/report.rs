//! Qualification summary of one run (`pdd report`): `index.html`, one self-contained file
//! with the figures as inline SVG, and `report.md` beside it, which links the figure files
//! `overview.svg` / `overview.png` written into the same directory.
//!
//! Everything shown comes from the archive, so a reviewer needs neither the input file nor
//! pddsim. With measured data the thesis' percent-difference table is added per CSV, with
//! difference = (simulated - measured) / measured * 100 %.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::io::archive::{ArchiveError, ArchiveReader};
use crate::io::measured::MeasuredError;
use crate::io::run_archive::{event_code, RunData};
use crate::io::series::interpolate;
use crate::model::events::EventKind;
use crate::workflows::plot::{self, display_unit, figure_svg, overview_figure, MeasuredData};
use crate::workflows::Error;

/// Options of `pdd report`.
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    pub measured: Vec<PathBuf>,
    pub out_dir: PathBuf,
    /// How the measured files are read (`--columns`, `--fix-units`).
    pub read: crate::io::measured::ReadOptions,
    /// The recorders' trigger offsets Delta, s (docs/synth.md §1: model time = recorder time +
    /// Delta), e.g. as `pdd calibrate` fitted them: none, one for every measured file, or one
    /// per file in the order of `measured`. Each file's times are moved onto the model's clock
    /// before any comparison or figure.
    pub trigger_offsets_s: Vec<f64>,
}

/// The trigger offset of the `index`-th measured file: none given is 0, one given holds for all.
fn trigger_offset_for(offsets: &[f64], index: usize) -> f64 {
    match offsets {
        [] => 0.0,
        [one] => *one,
        many => many[index],
    }
}

/// Moves a measured record onto the model's clock: t = t_rec + Delta (docs/synth.md §1).
fn align_to_model_clock(m: &mut MeasuredData, trigger_offset_s: f64) {
    if trigger_offset_s == 0.0 {
        return;
    }
    for c in &mut m.run.channels {
        for t in &mut c.times_s {
            *t += trigger_offset_s;
        }
    }
}

/// The files `pdd report` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOutput {
    pub html: PathBuf,
    pub markdown: PathBuf,
    /// Figure files referenced by the Markdown version.
    pub figures: Vec<PathBuf>,
    /// The warning at the top of the report when the run is incomplete.
    pub warning: Option<String>,
}

/// A scalar of `/summary`, `/solver` or `/provenance`, as text for the tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub name: String,
    /// Number in SI, if the dataset is numeric.
    pub number: Option<f64>,
    /// Shown value: SI number, with a readable conversion (MPa, ms) in parentheses.
    pub text: String,
    pub units: String,
    pub description: String,
}

/// One row of the percent-difference table; values in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct PercentRow {
    pub quantity: &'static str,
    /// SI unit of `simulated` and `measured`.
    pub unit: &'static str,
    pub simulated: Option<f64>,
    pub measured: Option<f64>,
    /// Standard error of `measured` where it is a fitted peak ([`fitted_peak`]), SI.
    pub measured_se: Option<f64>,
    /// (simulated - measured) / measured * 100.
    pub diff_percent: Option<f64>,
    /// How the values were obtained, or why a value is n/a.
    pub note: String,
}

/// A number with 5 significant digits; exponent form outside 1e-3..1e6.
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e6).contains(&a) {
        let decimals = (4 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        // Trailing zeros after the point say nothing here.
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.4e}");
        match s.split_once('e') {
            Some((mantissa, exp)) if mantissa.contains('.') => {
                let m = mantissa.trim_end_matches('0').trim_end_matches('.');
                format!("{m}e{exp}")
            }
            _ => s,
        }
    }
}

fn with_display(v: f64, units: &str) -> String {
    let (k, shown) = display_unit(units);
    if k == 1.0 {
        fmt_num(v)
    } else {
        format!("{} ({} {shown})", fmt_num(v), fmt_num(v * k))
    }
}

/// Every scalar dataset of `group`, numeric or text, in name order.
fn read_scalars(r: &ArchiveReader, group: &str) -> Result<Vec<Entry>, ArchiveError> {
    if !r.exists(group)? {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for name in r.list_datasets(group)? {
        let path = format!("{group}/{name}");
        let units = r.attr_str(&path, "units").unwrap_or_else(|_| "-".into());
        let description = r.attr_str(&path, "description").unwrap_or_default();
        // Floats first: the float reader refuses integers, and the integer reader would
        // truncate floats.
        let (number, text) = match r.read_scalar_f64(&path) {
            Ok(v) => (Some(v), with_display(v, &units)),
            Err(_) => match r.read_scalar_str(&path) {
                Ok(s) => (None, s),
                Err(_) => match r.read_scalar_i64(&path) {
                    Ok(v) => (Some(v as f64), v.to_string()),
                    // A list of names (an older archive's missing_events) reads as a list.
                    Err(_) => match r.read_str_1d(&path) {
                        Ok(list) => (None, list.join("; ")),
                        Err(_) => (None, "(not a scalar)".into()),
                    },
                },
            },
        };
        // An empty list of names says "none" rather than showing an empty cell.
        let text = if text.is_empty() && name == "missing_events" { "none".to_string() } else { text };
        out.push(Entry { name, number, text, units, description });
    }
    Ok(out)
}

/// Half-width, in samples, of the window the measured peak is fitted over.
pub const PEAK_FIT_HALF_WIDTH: usize = 15;
/// The parabola's residual RMS may reach this many noise sigmas before the maximum is taken
/// as not smooth: for white noise the RMS of 28 residuals lies within 1 +- 0.14 sigma, so 2
/// is far outside chance and far below a step's residuals.
pub const PEAK_FIT_MAX_RESIDUAL: f64 = 2.0;

/// The noise sigma of a sampled curve estimated from the data: the median absolute second
/// difference y[i+1] - 2 y[i] + y[i-1] over 0.6745 sqrt 6 (for white noise its sigma is
/// sqrt 6 sigma; a smooth curve's is its curvature times dt^2, far below the noise, and the
/// median ignores the few samples of the firing's jumps).
pub fn noise_sigma(values: &[f64]) -> f64 {
    let mut d: Vec<f64> =
        values.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).filter(|x| x.is_finite()).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2] / (0.674_489_750_196_081_7 * 6f64.sqrt())
}

/// The peak of a noisy measured curve and its standard error: a least-squares parabola
/// through the samples within [`PEAK_FIT_HALF_WIDTH`] of the raw maximum, whose vertex is the
/// peak. The raw maximum of noisy samples is biased high (it picks the largest noise); the
/// fit's vertex is not, and its error follows from the noise sigma estimated from the data
/// ([`noise_sigma`]) through the fit's covariance sigma^2 (X^T X)^-1. Noise-free data, a
/// record without a full window around its maximum, or a vertex outside the window (no maximum
/// there) give the raw maximum, with a standard error of 0 (noise free) or `None`.
pub fn fitted_peak(times_s: &[f64], values: &[f64]) -> Option<(f64, Option<f64>)> {
    let (i_max, raw) =
        values.iter().copied().enumerate().filter(|(_, v)| v.is_finite()).max_by(|a, b| a.1.total_cmp(&b.1))?;
    let sigma = noise_sigma(values);
    if sigma == 0.0 {
        return Some((raw, Some(0.0)));
    }
    let lo = i_max.saturating_sub(PEAK_FIT_HALF_WIDTH);
    let hi = (i_max + PEAK_FIT_HALF_WIDTH + 1).min(values.len());
    // A record too coarse for a full window around its maximum (a hand-made table of a few
    // rows) has no noise to fit away: its maximum is what it says.
    if hi - lo < 2 * PEAK_FIT_HALF_WIDTH + 1 {
        return Some((raw, None));
    }
    let t0 = times_s[i_max];
    let span = (times_s[hi - 1] - times_s[lo]).max(f64::MIN_POSITIVE);
    // y = a + b u + c u^2 with u = (t - t0)/span, for a well-conditioned 3 x 3 system.
    let mut xtx = nalgebra::Matrix3::<f64>::zeros();
    let mut xty = nalgebra::Vector3::<f64>::zeros();
    for i in lo..hi {
        let u = (times_s[i] - t0) / span;
        let row = nalgebra::Vector3::new(1.0, u, u * u);
        xtx += row * row.transpose();
        xty += row * values[i];
    }
    let inv = xtx.try_inverse()?;
    let coef = inv * xty;
    let (a, b, c) = (coef[0], coef[1], coef[2]);
    let u_vertex = -b / (2.0 * c);
    let (u_lo, u_hi) = ((times_s[lo] - t0) / span, (times_s[hi - 1] - t0) / span);
    if !(c < 0.0 && u_vertex >= u_lo && u_vertex <= u_hi) {
        return Some((raw, None));
    }
    // A parabola is the shape of a smooth maximum only: across a kink or a step (the mount
    // load at the pin break) it leaves residuals far above the noise and its vertex is no peak
    // of the curve. Then the largest sample is the better estimate.
    let rss: f64 = (lo..hi)
        .map(|i| {
            let u = (times_s[i] - t0) / span;
            (values[i] - (a + b * u + c * u * u)).powi(2)
        })
        .sum();
    let residual_rms = (rss / (hi - lo - 3) as f64).sqrt();
    if residual_rms > PEAK_FIT_MAX_RESIDUAL * sigma {
        return Some((raw, None));
    }
    let peak = a - b * b / (4.0 * c);
    let grad = nalgebra::Vector3::new(1.0, -b / (2.0 * c), b * b / (4.0 * c * c));
    let var = sigma * sigma * (grad.transpose() * inv * grad)[(0, 0)];
    Some((peak, Some(var.max(0.0).sqrt())))
}

fn max_of(values: &[f64]) -> Option<f64> {
    values.iter().copied().filter(|v| v.is_finite()).fold(None, |m, v| Some(m.map_or(v, |m: f64| m.max(v))))
}

fn summary_value(summary: &[Entry], name: &str) -> Option<f64> {
    summary.iter().find(|e| e.name == name).and_then(|e| e.number).filter(|v| v.is_finite())
}

fn percent(sim: Option<f64>, meas: Option<f64>) -> Option<f64> {
    match (sim, meas) {
        (Some(s), Some(m)) if m != 0.0 => Some((s - m) / m * 100.0),
        _ => None,
    }
}

/// The thesis' comparison of a run with one measured test.
///
/// - Peak pressures and force: `/summary` (`p_gg_max`, `p_pl_max`, `force_max`), else the
///   curve maximum, vs the maximum of the measured column.
/// - Ejection velocity: the pack's exit velocity at pack-out in both columns, see
///   `exit_velocity_row`.
/// - Compressibility: `/summary/compression_at_break` vs the measured pack compression at
///   the simulated pin-break time E2 (a CSV has no events): x_piston_m(t_E2), minus
///   x_pack_m(t_E2) if that column exists (until E2 the pins hold the pack, so the piston's
///   travel is compression).
pub fn percent_table(run: &RunData, summary: &[Entry], m: &MeasuredData) -> Vec<PercentRow> {
    let meas_peak = |col: &str| m.run.channel(col).and_then(|c| fitted_peak(&c.times_s, &c.values));
    let sim_peak = |summary_name: &str, channel: &str| {
        summary_value(summary, summary_name).or_else(|| run.channel(channel).and_then(|c| max_of(&c.series.values)))
    };
    let row = |quantity, unit, sim: Option<f64>, col: &str, how: &str| {
        let fitted = meas_peak(col);
        let (meas, meas_se) = (fitted.map(|f| f.0), fitted.and_then(|f| f.1));
        let mut note = how.to_string();
        if meas.is_none() {
            note = format!("n/a: {} has no `{col}` column", m.label);
        } else if sim.is_none() {
            note = "n/a: the archive has no such value".into();
        }
        PercentRow {
            quantity,
            unit,
            simulated: sim,
            measured: meas,
            measured_se: meas_se,
            diff_percent: percent(sim, meas),
            note,
        }
    };
    // The load cell reads the tared mount load (docs/measured-data.md), not the kinematic
    // reaction force /summary/force_max is the peak of: the simulated peak is that channel's.
    let force_channel = crate::io::measured::archive_channel_for("force_n").unwrap_or("mount_load");
    let curve_peak = |channel: &str| run.channel(channel).and_then(|c| max_of(&c.series.values));
    let mut rows = vec![
        row("GG peak pressure", "Pa", sim_peak("p_gg_max", "p_gg"), "p_gg_pa", "maximum of p_gg / fitted peak of p_gg_pa"),
        row("Plenum peak pressure", "Pa", sim_peak("p_pl_max", "p_pl"), "p_pl_pa", "maximum of p_pl / fitted peak of p_pl_pa"),
        row(
            "Maximum mount load",
            "N",
            curve_peak(force_channel),
            "force_n",
            &format!("maximum of {force_channel} (the tared mount load) / fitted peak of force_n"),
        ),
    ];

    let sim_c = summary_value(summary, "compression_at_break");
    let t_break = run.event_time("E2");
    let (meas_c, note) = match (t_break, m.run.channel("x_piston_m")) {
        (None, _) => (None, "n/a: the run has no pin-break event E2".to_string()),
        (_, None) => (None, format!("n/a: {} has no `x_piston_m` column to estimate it from", m.label)),
        (Some(t), Some(xp)) => match interpolate(&xp.times_s, &xp.values, t) {
            None => (None, format!("n/a: x_piston_m does not cover the pin-break time {} ms", fmt_num(t * 1e3))),
            Some(x) => match m.run.channel("x_pack_m") {
                Some(xk) => match interpolate(&xk.times_s, &xk.values, t) {
                    Some(y) => {
                        (Some(x - y), format!("x_piston_m - x_pack_m at the simulated E2, {} ms", fmt_num(t * 1e3)))
                    }
                    None => (None, format!("n/a: x_pack_m does not cover the pin-break time {} ms", fmt_num(t * 1e3))),
                },
                None => (
                    Some(x),
                    format!(
                        "x_piston_m at the simulated E2, {} ms (pack held by the pins until then)",
                        fmt_num(t * 1e3)
                    ),
                ),
            },
        },
    };
    rows.push(PercentRow {
        quantity: "Compressibility (pack compression at pin break)",
        unit: "m",
        simulated: sim_c,
        measured: meas_c,
        measured_se: None,
        diff_percent: percent(sim_c, meas_c),
        note: if sim_c.is_none() { "n/a: the archive has no /summary/compression_at_break".into() } else { note },
    });

    rows.push(exit_velocity_row(run, summary, m));
    rows
}

/// The ejection velocity of the thesis' tables, one definition for both columns: the pack's
/// velocity as it leaves the tube (the "pack out of the tube" event, x_pack = L_pack).
///
/// Simulated: `/summary/v_exit`. Measured: `v_pack_m_s` where the measured `x_pack_m` reaches
/// `mortar.pack.L_pack` (the measured pack-out), else at the simulated pack-out time (a CSV has
/// no events). Not the peak of v_pack, which comes after the pack has left when the gas keeps
/// pushing, and is another quantity.
fn exit_velocity_row(run: &RunData, summary: &[Entry], m: &MeasuredData) -> PercentRow {
    let quantity = "Ejection velocity (pack exit velocity, at pack-out)";
    let simulated = summary_value(summary, "v_exit");
    let t_out_sim = run.events.iter().find(|(n, _)| *n == EventKind::PackOut.name()).map(|(_, t)| *t);
    let measured_out = match (m.run.channel("x_pack_m"), run.parameter("mortar.pack.L_pack")) {
        (Some(x), Some(l_pack)) => first_crossing(&x.times_s, &x.values, l_pack).map(|t| (t, l_pack)),
        _ => None,
    };
    let (measured, how) = match (m.run.channel("v_pack_m_s"), measured_out, t_out_sim) {
        (None, _, _) => (None, format!("n/a: {} has no `v_pack_m_s` column", m.label)),
        (Some(v), Some((t, l_pack)), _) => match interpolate(&v.times_s, &v.values, t) {
            Some(v) => (
                Some(v),
                format!(
                    "/summary/v_exit vs v_pack_m_s where x_pack_m reaches L_pack = {} mm, {} ms (measured pack-out)",
                    fmt_num(l_pack * 1e3),
                    fmt_num(t * 1e3)
                ),
            ),
            None => (None, format!("n/a: v_pack_m_s does not cover the measured pack-out, {} ms", fmt_num(t * 1e3))),
        },
        (Some(_), None, None) => {
            (None, "n/a: neither the CSV's x_pack_m nor the run shows the pack leave the tube".into())
        }
        (Some(v), None, Some(t)) => match interpolate(&v.times_s, &v.values, t) {
            Some(v) => {
                (Some(v), format!("/summary/v_exit vs v_pack_m_s at the simulated pack-out, {} ms", fmt_num(t * 1e3)))
            }
            None => (None, format!("n/a: v_pack_m_s does not cover the simulated pack-out, {} ms", fmt_num(t * 1e3))),
        },
    };
    let note = if simulated.is_none() { "n/a: in the run the pack did not leave the tube".to_string() } else { how };
    PercentRow {
        quantity,
        unit: "m/s",
        simulated,
        measured,
        measured_se: None,
        diff_percent: percent(simulated, measured),
        note,
    }
}

/// The first time the sampled curve reaches `level` from below, linearly interpolated.
fn first_crossing(times_s: &[f64], values: &[f64], level: f64) -> Option<f64> {
    let i = values.iter().position(|v| *v >= level)?;
    if i == 0 {
        return times_s.first().copied();
    }
    let (t0, t1, v0, v1) = (times_s[i - 1], times_s[i], values[i - 1], values[i]);
    Some(t0 + (t1 - t0) * (level - v0) / (v1 - v0))
}

/// Unit and factor the percent table shows a quantity in.
fn table_unit(si: &str) -> (f64, &'static str) {
    match si {
        "Pa" => (1e-6, "MPa"),
        "m" => (1e3, "mm"),
        "N" => (1.0, "N"),
        "m/s" => (1.0, "m/s"),
        _ => (1.0, ""),
    }
}

fn opt_num(v: Option<f64>, k: f64) -> String {
    v.map_or("n/a".into(), |v| fmt_num(v * k))
}

fn opt_pct(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{v:+.2} %"))
}

/// Everything the report shows, read once.
struct Contents {
    run: RunData,
    title: String,
    device_name: String,
    device_description: String,
    test_kind: String,
    created: String,
    format: String,
    input_json: String,
    input_source: String,
    options: Vec<(String, String)>,
    summary: Vec<Entry>,
    solver: Vec<Entry>,
    provenance: Vec<Entry>,
    measured: Vec<(MeasuredData, Vec<PercentRow>)>,
}

fn read_contents(path: &Path, opts: &ReportOptions) -> Result<Contents, Error> {
    let (measured, read) = (&opts.measured, &opts.read);
    if opts.trigger_offsets_s.len() > 1 && opts.trigger_offsets_s.len() != measured.len() {
        return Err(Error::BadOption {
            option: "--trigger-offset",
            value: format!("given {} times", opts.trigger_offsets_s.len()),
            reason: format!(
                "there are {} --measured files: give one offset for all files or one per file, in their order",
                measured.len()
            ),
        });
    }
    if let Some(bad) = opts.trigger_offsets_s.iter().find(|d| !d.is_finite()) {
        return Err(Error::BadOption {
            option: "--trigger-offset",
            value: bad.to_string(),
            reason: "must be a finite number of seconds".into(),
        });
    }
    let run = RunData::load(path)?;
    let r = ArchiveReader::open(path)?;
    let opt_str = |p: &str| -> String {
        if r.exists(p).unwrap_or(false) {
            r.read_scalar_str(p).unwrap_or_default()
        } else {
            String::new()
        }
    };
    let input_json = opt_str("/config/input_json");
    let input_source = opt_str("/config/input_source");
    let input: serde_json::Value = serde_json::from_str(&input_json).unwrap_or_default();
    let text = |v: &serde_json::Value| v.as_str().unwrap_or_default().to_string();
    let mut options = Vec::new();
    if r.exists("/config/options/name")? && r.exists("/config/options/value")? {
        let names = r.read_str_1d("/config/options/name")?;
        let values = r.read_str_1d("/config/options/value")?;
        options = names.into_iter().zip(values).collect();
    }
    let test_kind = match text(&input["test"]["kind"]) {
        s if !s.is_empty() => s,
        _ => options.iter().find(|(n, _)| n == "test.kind" || n == "kind").map(|(_, v)| v.clone()).unwrap_or_default(),
    };
    let summary = read_scalars(&r, "/summary")?;
    let measured = measured
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut m = MeasuredData::load_for(p, &run, read)?;
            align_to_model_clock(&mut m, trigger_offset_for(&opts.trigger_offsets_s, i));
            let rows = percent_table(&run, &summary, &m);
            Ok((m, rows))
        })
        .collect::<Result<Vec<_>, MeasuredError>>()?;
    Ok(Contents {
        title: r.attr_str("/", "title").unwrap_or_default(),
        device_name: text(&input["name"]),
        device_description: text(&input["description"]),
        test_kind,
        created: r.attr_str("/", "created_utc").unwrap_or_default(),
        format: r.attr_str("/", "format").unwrap_or_default(),
        input_json,
        input_source,
        options,
        summary,
        solver: read_scalars(&r, "/solver")?,
        provenance: read_scalars(&r, "/provenance")?,
        measured,
        run,
    })
}

pub(crate) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Markdown table cells: pipes and line breaks would break the row.
pub(crate) fn md(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

/// A table in both formats from one description.
pub(crate) struct Table {
    pub(crate) head: Vec<&'static str>,
    pub(crate) rows: Vec<Vec<String>>,
}

impl Table {
    pub(crate) fn html(&self) -> String {
        let mut s = String::from("<table>\n<thead><tr>");
        for h in &self.head {
            let _ = write!(s, "<th>{}</th>", esc(h));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for row in &self.rows {
            s.push_str("<tr>");
            for cell in row {
                let _ = write!(s, "<td>{}</td>", esc(cell));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody>\n</table>\n");
        s
    }

    pub(crate) fn markdown(&self) -> String {
        let mut s = format!("| {} |\n", self.head.join(" | "));
        let _ = writeln!(s, "|{}", "---|".repeat(self.head.len()));
        for row in &self.rows {
            let cells: Vec<String> = row.iter().map(|c| md(c)).collect();
            let _ = writeln!(s, "| {} |", cells.join(" | "));
        }
        s
    }
}

fn entries_table(entries: &[Entry]) -> Table {
    Table {
        head: vec!["name", "value", "unit", "description"],
        rows: entries
            .iter()
            .map(|e| vec![e.name.clone(), e.text.clone(), e.units.clone(), e.description.clone()])
            .collect(),
    }
}

fn sections(c: &Contents) -> Vec<(String, String, Table)> {
    let mut out = Vec::new();
    let mut info = vec![
        vec!["device".into(), c.device_name.clone()],
        vec!["description".into(), c.device_description.clone()],
        vec!["test kind".into(), c.test_kind.clone()],
        vec!["archive".into(), c.run.path.display().to_string()],
        vec!["archive title".into(), c.title.clone()],
        vec!["archive format".into(), c.format.clone()],
        vec!["created (UTC)".into(), c.created.clone()],
        vec!["input source".into(), c.input_source.clone()],
    ];
    info.retain(|r| !r[1].is_empty());
    out.push(("Run".into(), String::new(), Table { head: vec!["item", "value"], rows: info }));
    out.push((
        "Key metrics".into(),
        "From /summary; values in SI, with MPa and ms in parentheses.".into(),
        entries_table(&c.summary),
    ));
    out.push((
        "Events".into(),
        "From /events; the vertical dashed lines in the figure.".into(),
        Table {
            head: vec!["code", "event", "time (ms)", "time (s)"],
            rows: c
                .run
                .events
                .iter()
                .map(|(n, t)| vec![event_code(n).to_string(), n.clone(), fmt_num(t * 1e3), fmt_num(*t)])
                .collect(),
        },
    ));
    for (m, rows) in &c.measured {
        out.push((
            format!("Simulation vs measurement: {}", m.label),
            "Difference = (simulated - measured) / measured * 100 %. Measured peaks are the vertex of a least-squares parabola over the 31 samples around the raw maximum, ± its standard error from the noise estimated from the data.".into(),
            Table {
                head: vec!["quantity", "unit", "simulated", "measured", "difference", "how"],
                rows: rows
                    .iter()
                    .map(|r| {
                        let (k, unit) = table_unit(r.unit);
                        vec![
                            r.quantity.to_string(),
                            unit.to_string(),
                            opt_num(r.simulated, k),
                            match (r.measured, r.measured_se) {
                                (Some(v), Some(se)) if se > 0.0 => format!("{} ± {}", fmt_num(v * k), fmt_num(se * k)),
                                _ => opt_num(r.measured, k),
                            },
                            opt_pct(r.diff_percent),
                            r.note.clone(),
                        ]
                    })
                    .collect(),
            },
        ));
    }
    out.push((
        "Resolved parameters".into(),
        "Every parameter of the run as resolved (SI), from /config/parameters.".into(),
        Table {
            head: vec!["path", "value", "unit", "description", "source"],
            rows: c
                .run
                .parameters
                .iter()
                .map(|p| {
                    vec![p.path.clone(), fmt_num(p.value), p.unit.clone(), p.description.clone(), p.source.clone()]
                })
                .collect(),
        },
    ));
    if !c.options.is_empty() {
        out.push((
            "Model and test switches".into(),
            "From /config/options.".into(),
            Table {
                head: vec!["switch", "value"],
                rows: c.options.iter().map(|(n, v)| vec![n.clone(), v.clone()]).collect(),
            },
        ));
    }
    out.push(("Solver settings and statistics".into(), "From /solver.".into(), entries_table(&c.solver)));
    out.push(("Provenance".into(), "From /provenance.".into(), entries_table(&c.provenance)));
    out
}

pub(crate) const CSS: &str = "body{font-family:sans-serif;max-width:1700px;margin:1em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em}th,td{border:1px solid #bbb;padding:3px 8px;\
text-align:left;vertical-align:top;font-size:14px}th{background:#eee}figure{margin:0}\
figure svg{max-width:100%;height:auto}pre{background:#f6f6f6;padding:0.5em;overflow-x:auto;font-size:12px}";

fn figure_caption(c: &Contents) -> String {
    let mut s = String::from(
        "Time in ms since the firing command, pressures in MPa. Densities and pressures: the gas \
         generator on the left axis, the plenum (a closed bomb's tank) on the right axis, each in \
         its own scale. Dashed vertical lines: events. Dashed horizontal lines in the pressure \
         panel: the burst pressure gas_generator.chamber.P_burst (left axis), and the \
         quasi-static pin-break level p_op + (N_pins F_pin - F_preload) / A_bore (right axis; \
         seal friction and piston inertia left out).",
    );
    if !c.measured.is_empty() {
        s.push_str(" Points: measured data.");
    }
    s
}

/// The warning that heads a report of an incomplete run: its metrics and figures stop where
/// the run stopped, and a reader must know before reading them.
fn incomplete_warning(c: &Contents) -> Option<String> {
    let status = c.run.status.as_ref().filter(|s| !s.complete)?;
    let mut s = format!("WARNING: INCOMPLETE RUN: {}.", status.describe().trim_end_matches('.'));
    if !status.missing_events.is_empty() {
        s.push_str(&format!(" Events not reached: {}.", status.missing_events.join("; ")));
    }
    s.push_str(" The key metrics, events and figures cover only the part of the firing that was simulated.");
    Some(s)
}

pub(crate) const WARNING_STYLE: &str =
    "border:3px solid #c00;background:#fee;color:#900;padding:0.6em 1em;font-weight:bold";

fn html(c: &Contents, svg: &str) -> String {
    let title = if c.title.is_empty() {
        format!("pddsim report: {}", c.run.label)
    } else {
        format!("pddsim report: {}", c.title)
    };
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n\
         <style>{CSS}</style>\n</head>\n<body>\n<h1>{}</h1>\n",
        esc(&title),
        esc(&title)
    );
    if let Some(w) = incomplete_warning(c) {
        let _ = writeln!(s, "<p class=\"warning\" style=\"{WARNING_STYLE}\">{}</p>", esc(&w));
    }
    let secs = sections(c);
    for (i, (heading, note, table)) in secs.iter().enumerate() {
        let _ = writeln!(s, "<h2>{}</h2>", esc(heading));
        if !note.is_empty() {
            let _ = writeln!(s, "<p>{}</p>", esc(note));
        }
        s.push_str(&table.html());
        // The figure right after the events, where a reader looks for the curves.
        if i == 2 {
            let _ = write!(
                s,
                "<h2>Figures</h2>\n<figure>\n{svg}\n<figcaption>{}</figcaption>\n</figure>\n",
                esc(&figure_caption(c))
            );
        }
    }
    if !c.input_json.is_empty() {
        let _ = write!(
            s,
            "<h2>Input file as given</h2>\n<details><summary>{}</summary>\n<pre>{}</pre>\n</details>\n",
            esc(&c.input_source),
            esc(&c.input_json)
        );
    }
    s.push_str("</body>\n</html>\n");
    s
}

fn markdown(c: &Contents) -> String {
    let title = if c.title.is_empty() { c.run.label.clone() } else { c.title.clone() };
    let mut s = format!("# pddsim report: {}\n\n", md(&title));
    if let Some(w) = incomplete_warning(c) {
        let _ = writeln!(s, "> **{}**\n", md(&w));
    }
    for (i, (heading, note, table)) in sections(c).iter().enumerate() {
        let _ = writeln!(s, "## {heading}\n");
        if !note.is_empty() {
            let _ = writeln!(s, "{note}\n");
        }
        s.push_str(&table.markdown());
        s.push('\n');
        if i == 2 {
            let _ = writeln!(
                s,
                "## Figures\n\n![overview](overview.svg)\n\n{} (PNG: [overview.png](overview.png))\n",
                figure_caption(c)
            );
        }
    }
    if !c.input_json.is_empty() {
        let _ = writeln!(s, "## Input file as given\n\n```json\n{}\n```", c.input_json);
    }
    s
}

/// `pdd report RUN -o DIR`: writes `DIR/index.html`, `DIR/report.md` and the figure files.
pub fn report(run: &Path, opts: &ReportOptions) -> Result<ReportOutput, Error> {
    crate::io::output_path::check_folder("-o", &opts.out_dir)?;
    let c = read_contents(run, opts)?;
    let measured: Vec<MeasuredData> = c.measured.iter().map(|(m, _)| m.clone()).collect();
    let fig = overview_figure(std::slice::from_ref(&c.run), &measured);
    let svg = figure_svg(&fig)?;
    let figures = plot::write_figure(&fig, &opts.out_dir, "overview")?;
    let html_path = opts.out_dir.join("index.html");
    let md_path = opts.out_dir.join("report.md");
    let write = |path: &Path, text: String| {
        crate::io::write_atomically(path, text.as_bytes()).map_err(|source| Error::Io {
            file: path.to_path_buf(),
            action: "write report",
            source,
        })
    };
    crate::io::archive::remove_stale_temporaries(&html_path);
    crate::io::archive::remove_stale_temporaries(&md_path);
    write(&html_path, html(&c, &svg))?;
    write(&md_path, markdown(&c))?;
    Ok(ReportOutput { html: html_path, markdown: md_path, figures, warning: incomplete_warning(&c) })
}

/// Convenience for callers that want the table without writing a report.
pub fn percent_table_for(run: &Path, measured: &Path) -> Result<Vec<PercentRow>, Error> {
    let opts = ReportOptions { measured: vec![measured.to_path_buf()], ..Default::default() };
    let c = read_contents(run, &opts)?;
    Ok(c.measured.into_iter().next().map(|(_, rows)| rows).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::measured::MeasuredRun;
    use crate::io::run_archive::test_support::*;

    fn shot_csv(dir: &Path) -> PathBuf {
        // Peaks: p_gg 30 MPa, force 20 kN, v_pack 50 m/s; x_piston 2.5 mm at 4 ms (E2).
        let csv = dir.join("shot.csv");
        std::fs::write(
            &csv,
            "# test: deployment\n\
             time_s,p_gg_pa,force_n,v_pack_m_s,x_piston_m\n\
             0.000,101325,0,0,0\n\
             0.002,2.0e7,5000,0,0.00125\n\
             0.003,3.0e7,12000,,\n\
             0.004,2.5e7,15000,1,0.0025\n\
             0.006,1.5e7,20000,20,0.01\n\
             0.016,2.0e6,3000,50,0.3\n",
        )
        .unwrap();
        csv
    }

    /// `shot_csv` as a recorder whose zero lies 1 ms after the firing command writes it:
    /// every time 1 ms earlier (t_rec = t - Delta, docs/synth.md §1).
    fn shot_csv_late_trigger(dir: &Path) -> PathBuf {
        let text = std::fs::read_to_string(shot_csv(dir)).unwrap();
        let shifted: Vec<String> = text
            .lines()
            .map(|line| match line.split_once(',') {
                Some((t, rest)) if t.parse::<f64>().is_ok() => {
                    format!("{:.3},{rest}", t.parse::<f64>().unwrap() - 0.001)
                }
                _ => line.to_string(),
            })
            .collect();
        let csv = dir.join("shot-late-trigger.csv");
        std::fs::write(&csv, shifted.join("\n") + "\n").unwrap();
        csv
    }

    #[test]
    fn a_trigger_offset_moves_the_record_onto_the_models_clock() {
        let dir = tmp_dir("report-trigger-offset");
        let run = run_with_pack_out(&dir.join("run.h5"));
        let table = |csv: &Path, offsets: Vec<f64>| {
            let opts = ReportOptions { measured: vec![csv.to_path_buf()], trigger_offsets_s: offsets, ..Default::default() };
            read_contents(&run, &opts).unwrap().measured.into_iter().next().unwrap().1
        };
        let aligned = table(&shot_csv(&dir), vec![]);
        let late = shot_csv_late_trigger(&dir);
        let compression = |rows: &[PercentRow]| rows.iter().find(|r| r.quantity.starts_with("Compressibility")).unwrap().measured;
        // Read on the recorder's clock, the piston travel at the simulated E2 (4 ms) is the
        // one of 5 ms; moved by the offset, it is the aligned record's again.
        assert!((compression(&table(&late, vec![])).unwrap() - 0.0025).abs() > 1e-4);
        let moved = table(&late, vec![0.001]);
        assert_eq!(moved.len(), aligned.len());
        for (a, b) in aligned.iter().zip(&moved) {
            let same = |x: Option<f64>, y: Option<f64>| match (x, y) {
                (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * x.abs().max(1e-9),
                (x, y) => x == y,
            };
            assert!(same(a.measured, b.measured) && same(a.diff_percent, b.diff_percent), "{}: {:?} vs {:?}", a.quantity, a, b);
        }
        // One offset for each file or one for all: two for one file is refused by name.
        let opts = ReportOptions { measured: vec![late.clone()], trigger_offsets_s: vec![0.001, 0.002], ..Default::default() };
        let e = read_contents(&run, &opts).err().unwrap().to_string();
        assert!(e.starts_with("--trigger-offset given 2 times: there are 1 --measured files"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The fake run with the pack leaving the tube at 11 ms.
    fn run_with_pack_out(path: &Path) -> PathBuf {
        let mut spec = FakeRun::default();
        spec.events.push(("pack out of the tube", 0.011));
        write_run(path, &spec)
    }

    #[test]
    fn html_has_metrics_events_parameters_and_percent_table() {
        let dir = tmp_dir("report");
        let run = run_with_pack_out(&dir.join("run.h5"));
        let csv = shot_csv(&dir);
        let out_dir = dir.join("out");
        let out = report(&run, &ReportOptions { measured: vec![csv.clone()], out_dir: out_dir.clone(), ..Default::default() }).unwrap();
        assert_eq!(out.html, out_dir.join("index.html"));
        let html = std::fs::read_to_string(&out.html).unwrap();
        assert!(html.starts_with("<!DOCTYPE html>"));
        assert!(html.contains("<svg"), "inline figure");
        for needle in [
            "p_gg_max",
            "3.2101e7 (32.101 MPa)",
            "compression_at_break",
            "E1 burst disk",
            "E2 pin break",
            "E3 piston exit",
            "mortar.shear_pins.F_preload",
            "description of mortar.tube.D_bore &lt;&amp;&gt;",
            "thesis",
            "ida",
            "4321",
            "abc1234",
            "Simulation vs measurement: shot.csv",
        ] {
            assert!(html.contains(needle), "missing {needle}");
        }
        // (32.101325 - 30) / 30 * 100 = +7.00 %; force (25000 - 20000) / 20000 = +25 %;
        // compression (2 mm - 2.5 mm) / 2.5 mm = -20 %; exit velocity: /summary/v_exit 32 m/s
        // vs the measured v_pack at the pack-out event, 11 ms, halfway from 20 to 50 m/s:
        // (32 - 35) / 35 = -8.57 %; no plenum column.
        for needle in ["+7.00 %", "+25.00 %", "-20.00 %", "-8.57 %"] {
            assert!(html.contains(needle), "missing {needle}");
        }
        assert!(html.contains("has no `p_pl_pa` column"));
        let md = std::fs::read_to_string(&out.markdown).unwrap();
        assert!(md.contains("| GG peak pressure | MPa | 32.101 | 30 | +7.00 % |"), "{md}");
        assert!(md.contains("![overview](overview.svg)"));
        for f in &out.figures {
            assert!(f.exists() && f.starts_with(&out_dir));
        }

        let rows = percent_table_for(&run, &csv).unwrap();
        let by = |q: &str| rows.iter().find(|r| r.quantity.starts_with(q)).unwrap();
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-9 * b.abs().max(1.0);
        assert!(close(by("GG peak").diff_percent, 7.004416666666667));
        // The load cell's column against the run's tared mount load, not the reaction force.
        assert!(close(by("Maximum mount load").diff_percent, 25.0));
        assert!(by("Maximum mount load").note.contains("maximum of mount_load (the tared mount load)"));
        assert!(close(by("Compressibility").measured, 0.0025));
        assert!(close(by("Compressibility").diff_percent, -20.0));
        assert!(close(by("Ejection").simulated, 32.0));
        assert!(close(by("Ejection").measured, 35.0));
        assert!(close(by("Ejection").diff_percent, -300.0 / 35.0));
        assert_eq!(by("Ejection").quantity, "Ejection velocity (pack exit velocity, at pack-out)");
        assert!(by("Ejection").note.contains("at the simulated pack-out, 11 ms"), "{}", by("Ejection").note);
        assert_eq!(by("Plenum").diff_percent, None);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn report_without_measured_data_and_errors() {
        let dir = tmp_dir("report-plain");
        let run = write_run(&dir.join("run.h5"), &FakeRun::default());
        let out = report(&run, &ReportOptions { measured: vec![], out_dir: dir.join("out"), ..Default::default() }).unwrap();
        let html = std::fs::read_to_string(&out.html).unwrap();
        assert!(!html.contains("Simulation vs measurement"));
        assert!(html.contains("Resolved parameters"));
        // Compression n/a without an x_piston_m column.
        let csv = dir.join("p.csv");
        std::fs::write(&csv, "time_s,p_gg_pa\n0,1e5\n0.003,3e7\n").unwrap();
        let rows = percent_table_for(&run, &csv).unwrap();
        let c = rows.iter().find(|r| r.quantity.starts_with("Compress")).unwrap();
        assert!(c.diff_percent.is_none() && c.note.contains("x_piston_m"), "{c:?}");
        let e = report(&dir.join("none.h5"), &ReportOptions::default()).unwrap_err();
        assert!(e.to_string().contains("none.h5"), "{e}");
        let e = percent_table_for(&run, &dir.join("none.csv")).unwrap_err();
        assert!(e.to_string().contains("none.csv"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_ejection_velocity_is_the_exit_velocity_at_pack_out_in_both_columns() {
        let dir = tmp_dir("report-exit");
        let mut run = RunData::load(run_with_pack_out(&dir.join("run.h5"))).unwrap();
        let summary = [Entry {
            name: "v_exit".into(),
            number: Some(32.0),
            text: "32".into(),
            units: "m/s".into(),
            description: String::new(),
        }];
        // The video sees the pack pass x = 0.1 m at 9 ms, earlier than the simulation's 11 ms;
        // its peak velocity (60 m/s, after the pack left) is not the exit velocity.
        let csv = "time_s,v_pack_m_s,x_pack_m\n0,0,0\n0.008,20,0.05\n0.010,40,0.15\n0.014,60,0.3\n";
        let shot = || MeasuredData { label: "shot.csv".into(), run: MeasuredRun::parse(csv, "shot.csv").unwrap() };
        let exit = |run: &RunData| {
            percent_table(run, &summary, &shot()).into_iter().find(|r| r.quantity.starts_with("Ejection")).unwrap()
        };
        // Without L_pack in the archive: at the simulated pack-out time, 11 ms: 45 m/s.
        // Linear interpolation: exact up to round-off.
        let near = |v: Option<f64>, want: f64| v.is_some_and(|v| (v - want).abs() < 1e-12 * want);
        let row = exit(&run);
        assert!(row.simulated == Some(32.0) && near(row.measured, 45.0), "{row:?}");
        // With it: where the measured x_pack reaches L_pack (9 ms), 30 m/s.
        run.parameters.push(crate::io::run_archive::Parameter {
            path: "mortar.pack.L_pack".into(),
            value: 0.1,
            unit: "m".into(),
            description: String::new(),
            source: String::new(),
        });
        let row = exit(&run);
        assert!(row.simulated == Some(32.0) && near(row.measured, 30.0), "{row:?}");
        assert!(row.note.contains("x_pack_m reaches L_pack = 100 mm, 9 ms"), "{}", row.note);
        // A run whose pack never left the tube has no exit velocity: n/a, not a peak.
        let never = [Entry { number: Some(f64::NAN), ..summary[0].clone() }];
        let row =
            percent_table(&run, &never, &shot()).into_iter().find(|r| r.quantity.starts_with("Ejection")).unwrap();
        assert_eq!((row.simulated, row.diff_percent), (None, None), "{row:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn numbers_are_formatted_readably() {
        assert_eq!(fmt_num(32_101_325.0), "3.2101e7");
        assert_eq!(fmt_num(0.0025), "0.0025");
        assert_eq!(fmt_num(25_000.0), "25000");
        assert_eq!(fmt_num(1.23456), "1.2346");
        assert_eq!(fmt_num(1e-9), "1e-9");
        assert_eq!(fmt_num(-1.5e-7), "-1.5e-7");
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(with_display(3.0e7, "Pa"), "3e7 (30 MPa)");
    }

    #[test]
    fn force_n_is_held_against_the_mount_load() {
        assert_eq!(crate::io::measured::archive_channel_for("force_n"), Some("mount_load"));
    }

    /// A noisy parabolic peak sampled at 100 kHz: its raw maximum is biased high by the noise,
    /// the local fit recovers the true peak within its standard error.
    #[test]
    fn a_noisy_peak_is_fitted_not_taken_at_its_largest_sample() {
        use rand_chacha::rand_core::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let (true_peak, t_peak, sigma) = (30e6, 5.003e-3, 0.3e6);
        let mut raw_bias = 0.0;
        let mut within = 0;
        let seeds = 20;
        for seed in 0..seeds {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let times: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-5).collect();
            // A Gaussian pulse 1 ms wide: parabolic within the 0.3 ms window around its top.
            let values: Vec<f64> = times
                .iter()
                .map(|t| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    true_peak * (-((t - t_peak) / 1e-3).powi(2)).exp() + sigma * z
                })
                .collect();
            let raw = values.iter().copied().fold(f64::MIN, f64::max);
            let (peak, se) = fitted_peak(&times, &values).unwrap();
            let se = se.expect("a standard error for noisy data");
            // The noise estimate from the data is the noise put in, to 10 %.
            assert!((noise_sigma(&values) / sigma - 1.0).abs() < 0.1, "{}", noise_sigma(&values));
            raw_bias += (raw - true_peak) / seeds as f64;
            if (peak - true_peak).abs() <= 2.0 * se {
                within += 1;
            }
            assert!(se < sigma, "the fit averages the noise: {se} vs {sigma}");
        }
        // The largest of ~30 noisy samples near the top is about 2 sigma high.
        assert!(raw_bias > 1.5 * sigma, "raw maxima biased by {raw_bias} Pa");
        assert!(within >= 17, "fitted within 2 standard errors in {within} of {seeds}");
        // Noise-free data: the vertex itself, with no error to speak of.
        let times: Vec<f64> = (0..100).map(|k| k as f64 * 1e-5).collect();
        let clean: Vec<f64> = times.iter().map(|t| 1.0 - 1e6 * (t - 5.03e-4).powi(2)).collect();
        let (peak, se) = fitted_peak(&times, &clean).unwrap();
        // (The sigma estimate of a noise-free curve is its curvature times dt^2: small, not 0.)
        assert!((peak - 1.0).abs() < 1e-9 && se.unwrap() < 1e-4, "{peak} ± {se:?}");
        assert!(clean.iter().copied().fold(f64::MIN, f64::max) < 1.0 - 1e-6, "the samples miss the vertex");
    }
}
