//! `pdd sensitivity`: which device parameters matter for which metric, computed two ways and
//! set beside the thesis' Tables 20-23 (docs/sensitivities.md derives the method,
//! docs/validation.md compares the numbers).
//!
//! - **Finite differences of full runs**: the IDA reference run at `p (1 ± delta)`, central,
//!   with the step reported;
//! - **forward sensitivities** through CVODES with this crate's sensitivity right-hand side and
//!   the jumps at every event (`model::simulate::sensitivity`);
//! - the **thesis' steps** (±10 % on Cd and the heat-transfer coefficients, ±20 % on the
//!   volumes, ±2 orifices, ...): full runs, as percent changes like the thesis' tables, beside
//!   the linear prediction of the forward sensitivity;
//! - the **normalised sensitivity** `d ln M / d ln p` of every metric to every numeric
//!   parameter of the device (finite differences of full runs), ranked.

use std::sync::Arc;

use rayon::prelude::*;

use crate::config::{spec, Device, DeviceConfig};
use crate::model::params::ModelParams;
use crate::model::simulate::sensitivity::{forward_sensitivities, ForwardSensitivities, SensitivityParameter};
use crate::model::simulate::{simulate_metrics, RunMetrics};
use crate::model::{Formulation, RunOptions};

use super::metrics::{Metric, ALL};

/// One parameter of the thesis' sensitivity study (Tables 20-23) with its steps, as fractions
/// of its value (an orifice count in orifices).
#[derive(Debug, Clone, Copy)]
pub struct ThesisParameter {
    pub path: &'static str,
    /// The thesis' name in its tables.
    pub thesis_name: &'static str,
    pub steps: [f64; 2],
    /// The steps are in the parameter's own unit (orifices), not fractions.
    pub absolute: bool,
}

/// The parameters and steps of thesis Tables 20-23 (section 5.4.1), in their order. The
/// thesis prints "-10 %" twice for F_shear; we take the second as +10 % (a copy error: every
/// other row is a pair of opposite steps, and its two rows differ in sign).
pub const THESIS_PARAMETERS: [ThesisParameter; 10] = [
    ThesisParameter { path: "gas_generator.orifices.Cd", thesis_name: "Cd", steps: [-0.10, 0.10], absolute: false },
    ThesisParameter { path: "gas_generator.heat.hc_GG", thesis_name: "hc_GG", steps: [-0.10, 0.10], absolute: false },
    ThesisParameter { path: "mortar.heat.hc_PL", thesis_name: "hc_PL", steps: [-0.10, 0.10], absolute: false },
    ThesisParameter {
        path: "gas_generator.chamber.P_burst",
        thesis_name: "P_Burst",
        steps: [-0.10, 0.10],
        absolute: false,
    },
    ThesisParameter { path: "mortar.shear_pins.F_pin", thesis_name: "F_shear", steps: [-0.10, 0.10], absolute: false },
    ThesisParameter { path: "gas_generator.chamber.V_cc", thesis_name: "V_cc", steps: [-0.20, 0.20], absolute: false },
    ThesisParameter {
        path: "gas_generator.chamber.V_pcc",
        thesis_name: "V_pcc",
        steps: [-0.20, 0.20],
        absolute: false,
    },
    ThesisParameter {
        path: "gas_generator.orifices.n_orifices",
        thesis_name: "n_orifices",
        steps: [-2.0, 2.0],
        absolute: true,
    },
    ThesisParameter { path: "mortar.tube.L_PL0", thesis_name: "L_pl", steps: [-0.20, 0.20], absolute: false },
    ThesisParameter { path: "mortar.tube.D_bore", thesis_name: "D_pl", steps: [-0.15, 0.20], absolute: false },
];

/// The format name of the HDF5 file `pdd sensitivity -o` writes (root attribute `format`).
pub const FORMAT: &str = "pddsim-sensitivity/1";

/// Relative step of the parameter inside the forward sensitivities' fourth-order difference
/// in the parameter alone (docs/sensitivities.md §3: its truncation error is of order 1e-12).
pub const FORWARD_PARAMETER_STEP: f64 = 1e-5;

/// Relative step of the central finite differences of full runs (docs/sensitivities.md §5).
pub const FD_STEP: f64 = 1e-4;

/// Where the two methods must agree: relative 1e-4 or, on the normalised value, absolute 1e-6.
pub const AGREEMENT_RTOL: f64 = 1e-4;
pub const AGREEMENT_ATOL_NORMALISED: f64 = 1e-6;

/// An integer parameter that enters the model only through a product with a continuous one:
/// its derivative is that of the product, so it is varied through the continuous partner
/// (n_orifices only in the effective area Cd n A; N_pins only in the pin load N F_pin).
pub fn relaxation(path: &str) -> Option<&'static str> {
    match path {
        "gas_generator.orifices.n_orifices" => Some("gas_generator.orifices.Cd"),
        "mortar.shear_pins.N_pins" => Some("mortar.shear_pins.F_pin"),
        _ => None,
    }
}

/// `cfg` with parameter `path` at `value` (SI); an integer parameter with a relaxation is set
/// through its partner scaled by value / its own value, so fractional counts are allowed.
pub fn with_value(cfg: &DeviceConfig, path: &str, value: f64) -> Result<DeviceConfig, String> {
    let mut c = cfg.clone();
    match relaxation(path) {
        Some(partner) if value.fract() != 0.0 => {
            let n = cfg.get(path).map_err(|e| e.to_string())?;
            let q = cfg.get(partner).map_err(|e| e.to_string())?;
            c.set(partner, q * value / n).map_err(|e| format!("{path} = {value} (through {partner}): {e}"))?;
        }
        _ => c.set(path, value).map_err(|e| format!("{path} = {value}: {e}"))?,
    }
    Ok(c)
}

fn device(cfg: &DeviceConfig) -> Result<Device, String> {
    Device::from_config(cfg).map_err(|e| e.to_string())
}

/// The parameter as the forward sensitivities need it: the model constants at the stencil's
/// offsets `value + k h`, k = -2, -1, 1, 2, with h = [`FORWARD_PARAMETER_STEP`] |value|.
pub fn sensitivity_parameter(cfg: &DeviceConfig, path: &str) -> Result<SensitivityParameter, String> {
    let value = cfg.get(path).map_err(|e| e.to_string())?;
    if value == 0.0 {
        return Err(format!("{path} is 0: a relative step and a normalised sensitivity need a value other than 0"));
    }
    let integer = spec(path).is_some_and(|s| s.range.integer);
    if integer && relaxation(path).is_none() {
        return Err(format!(
            "{path} is a count that enters the model in more than one place: it has no continuous derivative (the finite differences of full runs at ±1 give its effect)"
        ));
    }
    let step = FORWARD_PARAMETER_STEP * value.abs();
    let build = |v: f64| -> Result<Arc<ModelParams>, String> {
        let c = with_value(cfg, path, v)?;
        Ok(Arc::new(ModelParams::new(&device(&c)?)?))
    };
    let worlds = [build(value - 2.0 * step)?, build(value - step)?, build(value + step)?, build(value + 2.0 * step)?];
    let base = Arc::new(ModelParams::new(&device(cfg)?)?);
    Ok(SensitivityParameter { path: path.to_string(), value, step, worlds, base })
}

/// Forward sensitivities of the device `cfg` in `paths`, at `rtol`.
pub fn forward(cfg: &DeviceConfig, paths: &[&str], rtol: f64) -> Result<ForwardSensitivities, String> {
    let dev = device(cfg)?;
    let params = Arc::new(ModelParams::new(&dev)?);
    let parameters = paths.iter().map(|p| sensitivity_parameter(cfg, p)).collect::<Result<Vec<_>, _>>()?;
    let o = RunOptions::new(Formulation::Cvode, rtol);
    forward_sensitivities(params, parameters, rtol, dev.numerics.t_max_s, o.max_steps).map_err(|e| e.to_string())
}

/// Where a forward-sensitivity run holds a metric: an event, a located peak, or the exit
/// velocity's gradient at "pack out" (with that event's time).
enum Held<'a> {
    Event(&'a crate::model::simulate::sensitivity::EventSensitivity),
    Peak(&'a crate::model::simulate::sensitivity::PeakSensitivity),
    Exit(&'a [f64], Option<f64>),
}

fn held(fs: &ForwardSensitivities, metric: Metric, closed_bomb: bool) -> Option<Held<'_>> {
    if closed_bomb && !metric.in_closed_bomb() {
        return None;
    }
    if let Some(kind) = metric.event() {
        return fs.events.iter().find(|e| e.kind == kind).map(Held::Event);
    }
    let peak = |m: usize| Some(Held::Peak(&fs.peaks[m]));
    match metric {
        Metric::PggMax => peak(0),
        Metric::PplMax => peak(1),
        Metric::ForceMax => peak(2),
        Metric::ForcePressureMax => peak(3),
        Metric::TggMax => peak(4),
        Metric::TplMax => peak(5),
        Metric::VExit => fs.v_exit.as_ref().map(|(_, g)| {
            let t = fs.events.iter().find(|e| e.kind == crate::model::events::EventKind::PackOut).map(|e| e.time_s);
            Held::Exit(g, t)
        }),
        _ => None,
    }
}

/// The metric's derivative in parameter `i` from a forward-sensitivity run, `None` where the
/// run has no such metric.
pub fn forward_derivative(fs: &ForwardSensitivities, metric: Metric, i: usize, closed_bomb: bool) -> Option<f64> {
    Some(match held(fs, metric, closed_bomb)? {
        Held::Event(e) => e.gradient[i],
        Held::Peak(p) => p.gradient[i],
        Held::Exit(g, _) => g[i],
    })
}

/// The time of the metric in a forward-sensitivity run (an event's, a peak's, the pack out's).
pub fn forward_metric_time(fs: &ForwardSensitivities, metric: Metric) -> Option<f64> {
    match held(fs, metric, false)? {
        Held::Event(e) => Some(e.time_s),
        Held::Peak(p) => Some(p.time_s),
        Held::Exit(_, t) => t,
    }
}

/// One run's metrics at the reference options (IDA, `rtol`, no curves).
pub fn run_metrics(cfg: &DeviceConfig, rtol: f64) -> Result<RunMetrics, String> {
    let dev = device(cfg)?;
    let mut o = RunOptions::new(Formulation::Ida, rtol);
    o.record = false;
    simulate_metrics(&dev, &o).map_err(|e| e.to_string())
}

/// Central finite differences of full runs: for each path, the derivative of every metric in
/// [`ALL`] order (`None` where either run lacks the metric), with the step used.
pub struct FiniteDifferences {
    pub paths: Vec<String>,
    pub values: Vec<f64>,
    pub steps: Vec<f64>,
    /// Indexed `[parameter][metric]`.
    pub derivatives: Vec<Vec<Option<f64>>>,
    /// A run failed for this parameter (its message).
    pub errors: Vec<Option<String>>,
}

/// A parameter's value, step and derivatives (or why a run failed).
type FdRow = (f64, f64, Result<Vec<Option<f64>>, String>);

/// A parameter's thesis steps, whether they are absolute, and the percent changes at each.
type StepRow = ([f64; 2], bool, [Vec<Option<f64>>; 2]);

pub fn finite_differences(cfg: &DeviceConfig, paths: &[String], rel_step: f64, rtol: f64) -> FiniteDifferences {
    let closed_bomb = cfg.test_kind() == crate::config::TestKind::ClosedBomb;
    let rows: Vec<FdRow> = paths
        .par_iter()
        .map(|path| {
            let value = match cfg.get(path) {
                Ok(v) => v,
                Err(e) => return (f64::NAN, f64::NAN, Err(e.to_string())),
            };
            let h = rel_step * value.abs();
            let at = |v: f64| with_value(cfg, path, v).and_then(|c| run_metrics(&c, rtol));
            let result = at(value + h).and_then(|plus| {
                let minus = at(value - h)?;
                Ok(ALL
                    .iter()
                    .map(|m| match (m.value(&plus, closed_bomb), m.value(&minus, closed_bomb)) {
                        (Some(a), Some(b)) => Some((a - b) / (2.0 * h)),
                        _ => None,
                    })
                    .collect())
            });
            (value, h, result)
        })
        .collect();
    let mut fd = FiniteDifferences {
        paths: paths.to_vec(),
        values: Vec::new(),
        steps: Vec::new(),
        derivatives: Vec::new(),
        errors: Vec::new(),
    };
    for (value, h, r) in rows {
        fd.values.push(value);
        fd.steps.push(h);
        match r {
            Ok(d) => {
                fd.derivatives.push(d);
                fd.errors.push(None);
            }
            Err(e) => {
                fd.derivatives.push(vec![None; ALL.len()]);
                fd.errors.push(Some(e));
            }
        }
    }
    fd
}

/// Everything `pdd sensitivity` computes.
pub struct SensitivityStudy {
    pub device_name: String,
    pub closed_bomb: bool,
    pub rtol: f64,
    pub rtol_forward: f64,
    pub fd_step: f64,
    /// The parameters of the comparison, with their values (SI) and units.
    pub paths: Vec<String>,
    pub values: Vec<f64>,
    pub units: Vec<&'static str>,
    /// Metrics of the nominal run, [`ALL`] order.
    pub nominal: Vec<Option<f64>>,
    /// Derivatives indexed `[parameter][metric]`, SI per SI.
    pub fd: FiniteDifferences,
    pub forward: Vec<Result<ForwardSensitivities, String>>,
    /// Indexed `[parameter][step][metric]`: percent change at the thesis' steps (full runs).
    pub steps: Vec<[f64; 2]>,
    pub step_absolute: Vec<bool>,
    pub step_changes: Vec<[Vec<Option<f64>>; 2]>,
    /// Every numeric parameter's normalised sensitivity (finite differences), when asked.
    pub all: Option<FiniteDifferences>,
}

/// The thesis' steps of a path (Tables 20-23), or ±10 % for a parameter the thesis did not vary.
pub fn thesis_steps(path: &str) -> ([f64; 2], bool) {
    THESIS_PARAMETERS.iter().find(|p| p.path == path).map_or(([-0.10, 0.10], false), |p| (p.steps, p.absolute))
}

/// Relative difference of two derivatives, and whether they agree: to [`AGREEMENT_RTOL`]
/// relative, or to [`AGREEMENT_ATOL_NORMALISED`] on the normalised sensitivity `(p / M) dM/dp`.
pub fn agreement(forward: f64, fd: f64, value: f64, metric_value: f64) -> (f64, bool) {
    let rel = (forward - fd).abs() / forward.abs().max(fd.abs()).max(f64::MIN_POSITIVE);
    let norm =
        if metric_value != 0.0 { (forward - fd).abs() * value.abs() / metric_value.abs() } else { f64::INFINITY };
    (rel, rel <= AGREEMENT_RTOL || norm <= AGREEMENT_ATOL_NORMALISED)
}

/// Every numeric parameter of the device that a normalised sensitivity can be taken of:
/// real-valued, non-zero, and not a setting of the run (`numerics.*`).
pub fn numeric_parameters(cfg: &DeviceConfig) -> Vec<String> {
    cfg.paths()
        .into_iter()
        .filter(|s| !s.path.starts_with("numerics.") && !s.range.integer)
        .filter(|s| cfg.get(s.path).is_ok_and(|v| v != 0.0))
        .map(|s| s.path.to_string())
        .collect()
}

/// Runs the study: the nominal run, finite differences, forward sensitivities (one CVODES run
/// per parameter, in parallel) and the thesis' steps; with `all`, every numeric parameter's
/// normalised sensitivity.
pub fn study(
    cfg: &DeviceConfig,
    paths: &[String],
    rtol: f64,
    rtol_forward: f64,
    fd_step: f64,
    all: bool,
) -> Result<SensitivityStudy, String> {
    for p in paths {
        let s = spec(p).ok_or_else(|| {
            let suggestion = crate::config::suggest_path(p, crate::config::SCHEMA.iter().map(|s| s.path));
            let hint = suggestion.map_or_else(String::new, |s| format!("; did you mean `{s}`?"));
            format!("--params: unknown parameter {p}{hint} (parameters are full dotted paths, as in --set)")
        })?;
        cfg.get(p).map_err(|e| format!("--params {p}: {e}"))?;
        if s.range.integer && relaxation(p).is_none() {
            return Err(format!(
                "--params {p}: a count that enters the model in more than one place has no derivative; the counts with one are {}",
                ["gas_generator.orifices.n_orifices", "mortar.shear_pins.N_pins"].join(", ")
            ));
        }
    }
    let closed_bomb = cfg.test_kind() == crate::config::TestKind::ClosedBomb;
    let nominal_run = run_metrics(cfg, rtol).map_err(|e| format!("the nominal run failed: {e}"))?;
    let nominal: Vec<Option<f64>> = ALL.iter().map(|m| m.value(&nominal_run, closed_bomb)).collect();
    let fd = finite_differences(cfg, paths, fd_step, rtol);
    let forward: Vec<Result<ForwardSensitivities, String>> =
        paths.par_iter().map(|p| forward(cfg, &[p.as_str()], rtol_forward)).collect();
    let step_rows: Vec<StepRow> = paths
        .par_iter()
        .map(|p| {
            let (steps, absolute) = thesis_steps(p);
            let value = cfg.get(p).unwrap_or(f64::NAN);
            let change = |step: f64| -> Vec<Option<f64>> {
                let v = if absolute { value + step } else { value * (1.0 + step) };
                let run = with_value(cfg, p, v).and_then(|c| run_metrics(&c, rtol));
                ALL.iter()
                    .zip(&nominal)
                    .map(|(m, base)| {
                        let r = run.as_ref().ok()?;
                        let (a, b) = (m.value(r, closed_bomb)?, (*base)?);
                        (b != 0.0).then(|| 100.0 * (a - b) / b)
                    })
                    .collect()
            };
            (steps, absolute, [change(steps[0]), change(steps[1])])
        })
        .collect();
    let all = all.then(|| finite_differences(cfg, &numeric_parameters(cfg), fd_step, rtol));
    Ok(SensitivityStudy {
        device_name: cfg.name().to_string(),
        closed_bomb,
        rtol,
        rtol_forward,
        fd_step,
        paths: paths.to_vec(),
        values: paths.iter().map(|p| cfg.get(p).unwrap_or(f64::NAN)).collect(),
        units: paths.iter().map(|p| spec(p).map_or("", |s| s.unit)).collect(),
        nominal,
        fd,
        forward,
        steps: step_rows.iter().map(|r| r.0).collect(),
        step_absolute: step_rows.iter().map(|r| r.1).collect(),
        step_changes: step_rows.into_iter().map(|r| r.2).collect(),
        all,
    })
}

/// The metrics the tables show (a closed bomb has no mechanism).
fn shown(study: &SensitivityStudy) -> Vec<(usize, Metric)> {
    ALL.iter().copied().enumerate().filter(|(_, m)| !study.closed_bomb || m.in_closed_bomb()).collect()
}

/// The normalised sensitivity `(p / M) dM/dp` from a derivative.
fn normalised(d: f64, p: f64, m: Option<f64>) -> Option<f64> {
    m.filter(|m| *m != 0.0).map(|m| d * p / m)
}

/// The tables `pdd sensitivity` prints.
pub fn text(study: &SensitivityStudy) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let metrics = shown(study);
    let _ = writeln!(
        out,
        "pddsim sensitivity: {} (IDA rtol {:.0e} for full runs; CVODES rtol {:.0e} for forward sensitivities)\n",
        study.device_name, study.rtol, study.rtol_forward
    );
    let _ = writeln!(out, "Nominal");
    for &(k, m) in &metrics {
        let (u, f) = m.display_unit();
        match study.nominal[k] {
            Some(v) => {
                let _ = writeln!(out, "  {:<28} {:>14.6} {u}", m.label(), v * f);
            }
            None => {
                let _ = writeln!(out, "  {:<28} {:>14}", m.label(), "not reached");
            }
        }
    }
    let _ = writeln!(out, "\nPercent change at the thesis' steps (full runs; thesis Tables 20-23)");
    let _ = write!(out, "  {:<36} {:>7}", "parameter", "step");
    for &(_, m) in &metrics {
        let _ = write!(out, " {:>11}", m.short_label());
    }
    let _ = writeln!(out);
    for (i, p) in study.paths.iter().enumerate() {
        for j in 0..2 {
            let step = study.steps[i][j];
            let label = if study.step_absolute[i] { format!("{step:+}") } else { format!("{:+.0}%", step * 100.0) };
            let _ = write!(out, "  {:<36} {:>7}", if j == 0 { p.as_str() } else { "" }, label);
            for &(k, _) in &metrics {
                let _ = match study.step_changes[i][j][k] {
                    Some(c) => write!(out, " {:>10.3}%", c),
                    None => write!(out, " {:>11}", "-"),
                };
            }
            let _ = writeln!(out);
        }
    }
    let _ = writeln!(
        out,
        "\nNormalised sensitivity d ln M / d ln p: forward (CVODES) and central finite differences (step {:.0e} p), relative difference; '!' where they differ by more than {:.0e} (and by more than {:.0e} normalised)",
        study.fd_step, AGREEMENT_RTOL, AGREEMENT_ATOL_NORMALISED
    );
    for (i, p) in study.paths.iter().enumerate() {
        let _ = writeln!(out, "  {p} = {:.6e} {}", study.values[i], study.units[i]);
        let fw = study.forward[i].as_ref();
        if let Err(e) = fw {
            let _ = writeln!(out, "    forward sensitivities failed: {e}");
        }
        if let Some(e) = &study.fd.errors[i] {
            let _ = writeln!(out, "    finite differences failed: {e}");
        }
        for &(k, m) in &metrics {
            let fd = study.fd.derivatives[i][k];
            let fwd = fw.ok().and_then(|f| forward_derivative(f, m, 0, study.closed_bomb));
            let not_smooth =
                fw.ok().and_then(|f| f.not_smooth_after_s[0]).zip(fw.ok().and_then(|f| forward_metric_time(f, m)));
            let nm = study.nominal[k];
            let cell = |d: Option<f64>| {
                d.and_then(|d| normalised(d, study.values[i], nm))
                    .map_or(format!("{:>13}", "-"), |v| format!("{v:>13.6e}"))
            };
            let verdict = match (fwd, fd, nm) {
                (Some(a), Some(b), Some(mv)) => {
                    let (rel, ok) = agreement(a, b, study.values[i], mv);
                    let mark = if ok { " " } else { "!" };
                    match not_smooth {
                        Some((t_ns, t_m)) if t_m > t_ns => {
                            format!("{rel:>9.1e}{mark} not smooth after {:.3} ms", t_ns * 1e3)
                        }
                        _ => format!("{rel:>9.1e}{mark}"),
                    }
                }
                _ => String::new(),
            };
            let _ = writeln!(out, "    {:<28} {} {} {verdict}", m.label(), cell(fwd), cell(fd));
        }
    }
    if let Some(all) = &study.all {
        let _ = writeln!(out, "\nWhich parameters matter: the five largest |d ln M / d ln p| of every numeric parameter (finite differences)");
        for &(k, m) in &metrics {
            let mut ranked: Vec<(f64, &str)> = all
                .paths
                .iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    let d = all.derivatives[i][k]?;
                    Some((normalised(d, all.values[i], study.nominal[k])?, p.as_str()))
                })
                .collect();
            ranked.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
            let top: Vec<String> = ranked.iter().take(5).map(|(v, p)| format!("{p} {v:+.3}")).collect();
            let _ = writeln!(out, "  {:<28} {}", m.label(), top.join(", "));
        }
    }
    out
}

/// Writes the study as HDF5 (format `pddsim-sensitivity/1`, docs/sensitivities.md §6).
pub fn write_hdf5(
    study: &SensitivityStudy,
    path: &std::path::Path,
    device_json: &str,
    command_line: &str,
) -> Result<(), String> {
    let e = |x: crate::io::archive::ArchiveError| x.to_string();
    let mut w = crate::io::run_archive::create_study_archive(path, FORMAT, command_line).map_err(e)?;
    let np = study.paths.len();
    let nm = ALL.len();
    w.write_scalar_str("/device", device_json, "-", "the device file the study ran (JSON)").map_err(e)?;
    w.write_str_1d("/parameters", &study.paths, "-", "dotted paths of the parameters").map_err(e)?;
    w.write_str_1d("/parameter_units", &study.units, "-", "SI unit of each parameter").map_err(e)?;
    w.write_f64_1d("/parameter_values", &study.values, "SI (see parameter_units)", "value of each parameter")
        .map_err(e)?;
    let keys: Vec<&str> = ALL.iter().map(|m| m.key()).collect();
    let units: Vec<&str> = ALL.iter().map(|m| m.unit()).collect();
    w.write_str_1d("/metrics", &keys, "-", "metric names, the columns of every table").map_err(e)?;
    w.write_str_1d("/metric_units", &units, "-", "SI unit of each metric").map_err(e)?;
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    w.write_f64_1d(
        "/nominal",
        &study.nominal.iter().map(|v| nan(*v)).collect::<Vec<_>>(),
        "SI (see metric_units)",
        "metrics of the nominal run (NaN: not reached)",
    )
    .map_err(e)?;
    let mut fd = Vec::with_capacity(np * nm);
    let mut fw = Vec::with_capacity(np * nm);
    for i in 0..np {
        for (k, m) in ALL.iter().enumerate() {
            fd.push(nan(study.fd.derivatives[i][k]));
            fw.push(nan(study.forward[i].as_ref().ok().and_then(|f| forward_derivative(f, *m, 0, study.closed_bomb))));
        }
    }
    w.write_f64_2d(
        "/finite_difference",
        &fd,
        np,
        nm,
        "metric unit per parameter unit",
        "dM/dp by central finite differences of full IDA runs, [parameter][metric]",
    )
    .map_err(e)?;
    w.write_f64_2d(
        "/forward",
        &fw,
        np,
        nm,
        "metric unit per parameter unit",
        "dM/dp by forward sensitivities on CVODES, [parameter][metric] (NaN: not available)",
    )
    .map_err(e)?;
    w.set_attr_f64("/finite_difference", "relative_step", study.fd_step).map_err(e)?;
    w.set_attr_f64("/forward", "rtol", study.rtol_forward).map_err(e)?;
    let mut steps = Vec::new();
    let mut changes = Vec::new();
    for i in 0..np {
        for j in 0..2 {
            steps.push(study.steps[i][j]);
            changes.extend(study.step_changes[i][j].iter().map(|v| nan(*v)));
        }
    }
    w.write_f64_2d(
        "/thesis_steps",
        &steps,
        np,
        2,
        "1 (fraction) or parameter unit for counts",
        "the two steps of each parameter (thesis Tables 20-23)",
    )
    .map_err(e)?;
    w.write_f64_2d(
        "/thesis_step_changes",
        &changes,
        np * 2,
        nm,
        "%",
        "percent change of each metric at each step, rows parameter-major",
    )
    .map_err(e)?;
    if let Some(all) = &study.all {
        w.write_str_1d("/all/parameters", &all.paths, "-", "every numeric parameter").map_err(e)?;
        let mut norm = Vec::new();
        for i in 0..all.paths.len() {
            for k in 0..nm {
                norm.push(nan(all.derivatives[i][k].and_then(|d| normalised(d, all.values[i], study.nominal[k]))));
            }
        }
        w.write_f64_2d(
            "/all/normalised",
            &norm,
            all.paths.len(),
            nm,
            "1",
            "d ln M / d ln p by central finite differences, [parameter][metric]",
        )
        .map_err(e)?;
    }
    w.finish().map_err(e)?;
    Ok(())
}
