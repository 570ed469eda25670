//! The checks of a measured file against the device it is held against, in one place for
//! every command that reads measured CSVs (compare, plot --measured, report --measured,
//! calibrate, discrepancy, run --conditions-from).
//!
//! They need no model run: the expectation is derived analytically from the device's
//! parameters (docs/measured-data.md, "Checks against the device"), so a file in the wrong
//! unit or on the wrong clock is refused before any fit starts. [`check`] is a pure function
//! of the file and the expectation; [`load`] reads, checks and, with `--fix-units`, mends.

use std::path::Path;

use crate::config::{DeviceConfig, TestKind};
use crate::io::measured::{self, Channel, ErrorKind, MeasuredError, MeasuredRun, Quantity, ReadOptions, PSI_PA};

/// A measured peak may lie this far below the lower bound (the bound is a level the device
/// must pass for the firing to happen at all; a burst disk or pins weaker by half than
/// specified are the most a real device departs from its file).
pub const LOW_MARGIN: f64 = 2.0;
/// ... and this far above the upper bound (a rigorous bound; 10 % for a device file whose
/// propellant or chamber is a little off and for the noise at the peak).
pub const HIGH_MARGIN: f64 = 1.1;
/// At least this many samples per burn time `T` (the rise must be resolved to be fitted).
pub const SAMPLES_PER_BURN: f64 = 4.0;
/// The rise (10 % of the peak to the peak) lasts between `T / RISE_FACTOR` and `T * RISE_FACTOR`.
pub const RISE_FACTOR: f64 = 30.0;
/// The rise's half-peak crossing lies within this many burn times of the ignition.
pub const POSITION_FACTOR: f64 = 10.0;

/// What the device leads one to expect of one channel's peak, with where each bound comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakBound {
    pub column: &'static str,
    pub lo: f64,
    pub lo_what: &'static str,
    pub hi: f64,
    pub hi_what: &'static str,
}

/// What a firing of the device must look like, derived from its parameters without a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    /// Burn time scale T, s: the half web burnt at the burst pressure's rate.
    pub burn_time_s: f64,
    /// Start of the initiators' output (the ignition delay), s after the firing command.
    pub t_fire_s: f64,
    /// The initiators' function time, s.
    pub t_init_s: f64,
    pub peaks: Vec<PeakBound>,
}

impl Expectation {
    /// From the device's parameters by dotted path (SI), for a device file or an archive's
    /// `/parameters`; a bound whose parameters are missing is left out.
    pub fn from_parameters(kind: TestKind, get: impl Fn(&str) -> Option<f64>) -> Self {
        const RU: f64 = 8.314_462_618;
        let g = |p: &str| get(p).filter(|v| v.is_finite());
        let gp = |p: &str| g(&format!("gas_generator.{p}"));
        let mut peaks = Vec::new();
        let p_burst = gp("chamber.P_burst").filter(|p| *p > 0.0);
        // Closed-vessel Noble-Abel pressure of the whole charge and the initiators in the
        // chamber (docs/measured-data.md, eq. (CV)).
        let p_cv = (|| {
            let m = gp("propellant.m_load")?;
            let f = RU / gp("propellant.M_prop")? * gp("propellant.T_v")?;
            let b = gp("propellant.b_prop")?;
            let v = gp("chamber.V_cc")?;
            let n = gp("initiators.n_init").unwrap_or(0.0);
            let (mi, fi, bi) = match (gp("initiators.m_init_gas"), gp("initiators.M_init"), gp("initiators.T_init")) {
                (Some(mi), Some(mm), Some(t)) => (mi, RU / mm * t, gp("initiators.b_init").unwrap_or(0.0)),
                _ => (0.0, 0.0, 0.0),
            };
            let free = v - b * m - n * mi * bi;
            (free > 0.0).then(|| (m * f + n * mi * fi) / free)
        })();
        let p_op = g("environment.operation.P_op").unwrap_or(101_325.0);
        if let (Some(lo), Some(hi)) = (p_burst, p_cv) {
            peaks.push(PeakBound {
                column: "p_gg_pa",
                lo,
                lo_what: "the burst pressure",
                hi,
                hi_what: "the closed-vessel bound",
            });
        }
        let area = g("mortar.tube.D_bore").map(|d| std::f64::consts::PI * d * d / 4.0);
        let pins = match (g("mortar.shear_pins.N_pins"), g("mortar.shear_pins.F_pin")) {
            (Some(n), Some(f)) => Some(n * f - g("mortar.shear_pins.F_preload").unwrap_or(0.0)),
            _ => None,
        };
        match kind {
            TestKind::ClosedBomb => {
                if let (Some(hi), Some(v_tank)) = (p_cv, g("test.closed_bomb.V_tank")) {
                    let v = gp("chamber.V_cc").unwrap_or(0.0);
                    let free_gg = (|| Some(v - gp("propellant.b_prop")? * gp("propellant.m_load")?))().unwrap_or(v);
                    let hi_tank = hi * free_gg / (free_gg + v_tank);
                    peaks.push(PeakBound {
                        column: "p_pl_pa",
                        lo: hi_tank / 20.0,
                        lo_what: "a twentieth of the tank's closed-vessel bound (heat loss)",
                        hi: hi_tank,
                        hi_what: "the tank's closed-vessel bound",
                    });
                }
            }
            _ => {
                if let (Some(a), Some(pins), Some(hi)) = (area, pins, p_cv) {
                    if a > 0.0 && pins > 0.0 {
                        peaks.push(PeakBound {
                            column: "p_pl_pa",
                            lo: p_op + pins / a,
                            lo_what: "the pin-break pressure",
                            hi,
                            hi_what: "the closed-vessel bound",
                        });
                        peaks.push(PeakBound {
                            column: "force_n",
                            lo: pins,
                            lo_what: "the shear pins' break load",
                            hi: (hi - p_op) * a,
                            hi_what: "the closed-vessel bound on the bore",
                        });
                    }
                }
            }
        }
        let burn_time_s = (|| {
            let (d, dp) = (gp("grain.D_grain")?, gp("grain.d_perf")?);
            let web = (d - 3.0 * dp) / 4.0;
            let beta0 = gp("propellant.beta0")?;
            let sigma = gp("propellant.sigma_T").unwrap_or(0.0);
            let t_op = g("environment.operation.T_op")?;
            let t0 = gp("propellant.T0_burn").unwrap_or(t_op);
            let beta = beta0 * (1.0 + sigma * (t_op - t0));
            let p = p_burst.or(p_cv)?;
            let rate = beta * (p / gp("propellant.P_ref")?).powf(gp("propellant.alpha_burn")?);
            let t = 0.5 * web / rate;
            (t.is_finite() && t > 0.0).then_some(t)
        })()
        .unwrap_or(f64::NAN);
        Expectation {
            burn_time_s,
            t_fire_s: gp("initiators.t_delay").unwrap_or(0.0),
            t_init_s: gp("initiators.t_init").unwrap_or(0.0),
            peaks,
        }
    }

    /// From a device file (after `--set` and the test's conditions).
    pub fn of_config(config: &DeviceConfig) -> Self {
        Self::from_parameters(config.test_kind(), |p| config.get(p).ok())
    }

    /// From a run archive's resolved parameters.
    pub fn of_run(run: &crate::io::run_archive::RunData) -> Self {
        let kind = run.option("test.kind").and_then(TestKind::from_name).unwrap_or(TestKind::Deployment);
        Self::from_parameters(kind, |p| run.parameter(p))
    }
}

/// A fix that makes a finding go away, applied only with `--fix-units`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fix {
    /// Multiply the time column by this (ms read as s: 1e-3).
    Time { factor: f64, unit: &'static str },
    /// Multiply a channel by this (kPa read as Pa: 1e3).
    Scale { column: &'static str, factor: f64, unit: &'static str },
}

/// What is wrong with a file: the column, the message, and the fix where it is certain.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub column: String,
    pub message: String,
    pub fix: Option<Fix>,
}

const PRESSURE_UNITS: [(&str, f64); 4] = [("kPa", 1e3), ("psi", PSI_PA), ("bar", 1e5), ("MPa", 1e6)];
const FORCE_UNITS: [(&str, f64); 1] = [("kN", 1e3)];
const TIME_UNITS: [(&str, f64); 2] = [("ms", 1e-3), ("µs", 1e-6)];

fn si(v: f64, unit: &str) -> String {
    match unit {
        "Pa" if v.abs() >= 1e6 => format!("{:.4} MPa", v / 1e6),
        "N" if v.abs() >= 1e3 => format!("{:.4} kN", v / 1e3),
        _ => format!("{v:.4e} {unit}"),
    }
}

/// The firing seen in one channel: sample interval, rise and its position.
struct Firing {
    column: String,
    dt_s: f64,
    t10_s: f64,
    t50_s: f64,
    t_peak_s: f64,
    span_s: f64,
}

fn firing(ch: &Channel) -> Option<Firing> {
    let (t, v) = (&ch.times_s, &ch.values);
    if t.len() < 3 {
        return None;
    }
    let mut dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if dts.is_empty() {
        return None;
    }
    dts.sort_by(f64::total_cmp);
    let dt_s = dts[dts.len() / 2];
    let head = (v.len() / 10).max(1);
    let mut first: Vec<f64> = v[..head].to_vec();
    first.sort_by(f64::total_cmp);
    let base = first[first.len() / 2];
    let (i_peak, peak) = v.iter().copied().enumerate().max_by(|a, b| a.1.total_cmp(&b.1))?;
    if !(peak > base) {
        return None;
    }
    let cross = |frac: f64| v.iter().position(|x| *x >= base + frac * (peak - base)).map(|i| t[i]);
    Some(Firing {
        column: ch.name.clone(),
        dt_s,
        t10_s: cross(0.1)?,
        t50_s: cross(0.5)?,
        t_peak_s: t[i_peak],
        span_s: t[t.len() - 1] - t[0],
    })
}

/// The first thing wrong with `run` as a firing of the device `exp` describes; `None` when
/// nothing is. Pure: reads nothing, runs no model.
pub fn check(run: &MeasuredRun, exp: &Expectation) -> Option<Finding> {
    let big_t = exp.burn_time_s;
    let firing = ["p_gg_pa", "p_pl_pa", "force_n"].iter().find_map(|c| run.channel(c).and_then(firing));
    if let (Some(f), true) = (&firing, big_t.is_finite()) {
        let window = (exp.t_fire_s - POSITION_FACTOR * big_t, exp.t_fire_s + exp.t_init_s + POSITION_FACTOR * big_t);
        let fits = |k: f64| {
            let rise = (f.t_peak_s - f.t10_s) * k;
            f.dt_s * k <= big_t / SAMPLES_PER_BURN && rise >= big_t / RISE_FACTOR && rise <= big_t * RISE_FACTOR
        };
        if !fits(1.0) {
            let rate = 1.0 / f.dt_s;
            let what = format!(
                "the record is {:.4} s long, sampled every {:.3e} s ({rate:.4} Hz), and the firing's rise in `{}` \
                 (10 % of its peak to the peak) takes {:.4e} s, where the device's burn time is {:.3} ms (a rise of \
                 {:.3} to {:.0} ms and at least {SAMPLES_PER_BURN} samples per burn time are expected)",
                f.span_s,
                f.dt_s,
                f.column,
                f.t_peak_s - f.t10_s,
                big_t * 1e3,
                big_t * 1e3 / RISE_FACTOR,
                big_t * 1e3 * RISE_FACTOR
            );
            let candidates: Vec<(&str, f64)> = TIME_UNITS.iter().copied().filter(|(_, k)| fits(*k)).collect();
            return Some(match candidates.as_slice() {
                [(unit, factor)] => Finding {
                    column: measured::TIME_COLUMN.into(),
                    message: format!(
                        "{what}: the time column looks like {unit}, not s; give its unit in the header (`time [{unit}]`) \
                         or with --columns time_s=NAME[{unit}], or add --fix-units"
                    ),
                    fix: Some(Fix::Time { factor: *factor, unit }),
                },
                _ => Finding {
                    column: measured::TIME_COLUMN.into(),
                    message: format!("{what}: the record does not resolve a firing of this device"),
                    fix: None,
                },
            });
        }
        if f.t50_s < window.0 || f.t50_s > window.1 {
            return Some(Finding {
                column: measured::TIME_COLUMN.into(),
                message: format!(
                    "the firing (the rise of `{}` through half its peak) is at {:.6} s, but the device fires at {:.4} s \
                     after the firing command and its rise comes within {:.4} s (ten burn times of {:.3} ms): the time \
                     column looks shifted, e.g. on the recorder's clock; subtract the firing command's time so that \
                     time_s = 0 is the firing command",
                    f.column,
                    f.t50_s,
                    exp.t_fire_s,
                    window.1,
                    big_t * 1e3
                ),
                fix: None,
            });
        }
    }
    for b in &exp.peaks {
        let Some(ch) = run.channel(b.column) else { continue };
        let Some(info) = measured::channel_info(b.column) else { continue };
        let peak = ch.values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let (lo, hi) = (b.lo / LOW_MARGIN, b.hi * HIGH_MARGIN);
        if (lo..=hi).contains(&peak) {
            continue;
        }
        let expected = format!(
            "between {} ({}, less a factor {LOW_MARGIN}) and {} ({}, plus {:.0} %)",
            si(lo, info.unit),
            b.lo_what,
            si(hi, info.unit),
            b.hi_what,
            (HIGH_MARGIN - 1.0) * 100.0
        );
        let head = format!("peak |value| {peak} {}; this device's peak is {expected}", info.unit);
        if peak > hi {
            return Some(Finding {
                column: b.column.into(),
                message: format!("{head}: implausibly large for {} (another device, or another unit?)", info.unit),
                fix: None,
            });
        }
        let units: &[(&str, f64)] = match info.quantity {
            Quantity::Pressure => &PRESSURE_UNITS,
            Quantity::Force => &FORCE_UNITS,
            _ => &[],
        };
        // Nearest the lower bound first: a device's peaks lie a few times above its burst and
        // pin-break levels (reference: 2.4 to 3.7 times), far below the closed-vessel bound.
        let mut candidates: Vec<(&str, f64)> = units.iter().copied().filter(|(_, k)| (lo..=hi).contains(&(peak * k))).collect();
        candidates.sort_by(|a, b| a.1.total_cmp(&b.1));
        let short = b.column.rsplit_once('_').map_or(b.column, |(s, _)| s);
        let names: Vec<String> = candidates.iter().map(|(u, k)| format!("{u} (it would peak at {})", si(peak * k, info.unit))).collect();
        let message = match candidates.as_slice() {
            [] => format!("{head}: no unit puts it there; is this the right device, and the channel a firing's?"),
            [(unit, _)] => format!(
                "{head}: looks like {}, expected {}; give its unit in the header (`{short} [{unit}]`) or with --columns \
                 {}=NAME[{unit}], or add --fix-units",
                names[0],
                info.unit,
                b.column
            ),
            [(unit, _), ..] => format!(
                "{head}: looks like {}, expected {}; which one cannot be told from the peak, so say it in the header \
                 (`{short} [{unit}]`) or with --columns {}=NAME[{unit}]",
                names.join(" or "),
                info.unit,
                b.column
            ),
        };
        let fix = match candidates.as_slice() {
            [(unit, factor)] => Some(Fix::Scale { column: info.name, factor: *factor, unit }),
            _ => None,
        };
        return Some(Finding { column: b.column.into(), message, fix });
    }
    None
}

/// Applies a fix to the run; returns the line that says what was done.
pub fn apply(run: &mut MeasuredRun, fix: Fix) -> String {
    match fix {
        Fix::Time { factor, unit } => {
            for ch in &mut run.channels {
                ch.times_s.iter_mut().for_each(|t| *t *= factor);
            }
            format!("{}: --fix-units: column `time_s` read in {unit}, converted to s", run.source)
        }
        Fix::Scale { column, factor, unit } => {
            if let Some(ch) = run.channels.iter_mut().find(|c| c.name == column) {
                ch.values.iter_mut().for_each(|v| *v *= factor);
            }
            let si = measured::channel_info(column).map_or("", |c| c.unit);
            format!("{}: --fix-units: column `{column}` read in {unit}, converted to {si}", run.source)
        }
    }
}

/// Checks `run` against `exp`: with `fix_units`, mends what is certain (each fix a line in
/// `notes`); otherwise, or when a finding has no certain fix, the error that names the file,
/// the column, the likely cause and the fix.
pub fn check_and_mend(run: &mut MeasuredRun, exp: &Expectation, fix_units: bool, notes: &mut Vec<String>) -> Result<(), MeasuredError> {
    // Each fix removes its finding; the bound stops a fix that would not.
    for _ in 0..=run.channels.len() + 1 {
        let Some(f) = check(run, exp) else { return Ok(()) };
        match f.fix {
            Some(fix) if fix_units => notes.push(apply(run, fix)),
            _ => {
                return Err(MeasuredError {
                    file: run.source.clone(),
                    line: None,
                    column: Some(f.column),
                    kind: Box::new(ErrorKind::Device { message: f.message }),
                })
            }
        }
    }
    Ok(())
}

/// Reads a measured file for a device: the column map and header units, then the checks
/// against the device (before any model run), then the plausibility ranges of every column.
/// Returns the run and the lines that say what was converted or mended.
pub fn load(path: &Path, exp: &Expectation, options: &ReadOptions) -> Result<(MeasuredRun, Vec<String>), MeasuredError> {
    let (text, name) = measured::read_text(path)?;
    let (mut run, lines, mut notes) = MeasuredRun::parse_raw(&text, &name, options)?;
    check_and_mend(&mut run, exp, options.fix_units, &mut notes)?;
    measured::check_units(&run, &lines)?;
    Ok((run, notes))
}

/// Prints what was converted or mended in a user's data to stderr: a change to measured
/// data must never be silent, and the commands that call this return only their results.
pub fn say(notes: &[String]) {
    for n in notes {
        eprintln!("note: {n}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A firing-shaped p_gg record: ambient, a rise over 8 ms to 88 MPa, a fall; 100 kHz.
    fn firing_run(time_factor: f64, shift_s: f64, p_factor: f64) -> MeasuredRun {
        let times: Vec<f64> = (-500..4000).map(|i| i as f64 * 1e-5).collect();
        let p = |t: f64| {
            let rise = (t / 0.009).clamp(0.0, 1.0);
            let fall = (-(t - 0.009).max(0.0) / 0.004).exp();
            101_325.0 + 88e6 * rise * rise * fall
        };
        let channel = Channel {
            name: "p_gg_pa".into(),
            unit: "Pa".into(),
            times_s: times.iter().map(|t| (t + shift_s) * time_factor).collect(),
            values: times.iter().map(|t| p(*t) / p_factor).collect(),
        };
        MeasuredRun { source: "shot.csv".into(), channels: vec![channel], ..Default::default() }
    }

    #[test]
    fn the_reference_devices_expectation_follows_from_its_parameters() {
        let e = Expectation::of_config(&DeviceConfig::reference());
        let gg = e.peaks.iter().find(|b| b.column == "p_gg_pa").unwrap();
        assert_eq!(gg.lo, 30e6);
        // Eq. (CV): (8.01 g * 0.984 MJ/kg + 2 * 54 mg * 0.831 MJ/kg) / (18.8 - 8.01 - 0.108) cm3.
        assert!((gg.hi / 746e6 - 1.0).abs() < 0.01, "{}", gg.hi);
        // Half the 0.5 mm web at 2.3 mm/s * 30^0.78.
        assert!((e.burn_time_s / 7.66e-3 - 1.0).abs() < 0.01, "{}", e.burn_time_s);
        let pl = e.peaks.iter().find(|b| b.column == "p_pl_pa").unwrap();
        assert!((pl.lo - (101_325.0 + 4700.0 / (std::f64::consts::PI * 0.09f64.powi(2) / 4.0))).abs() < 1.0);
    }

    #[test]
    fn check_finds_the_unit_and_the_clock_without_a_run() {
        let e = Expectation::of_config(&DeviceConfig::reference());
        assert_eq!(check(&firing_run(1.0, 0.0, 1.0), &e), None);
        let f = check(&firing_run(1e3, 0.0, 1.0), &e).unwrap();
        assert_eq!(f.fix, Some(Fix::Time { factor: 1e-3, unit: "ms" }), "{}", f.message);
        let f = check(&firing_run(1.0, 5.0, 1.0), &e).unwrap();
        assert!(f.fix.is_none() && f.message.contains("looks shifted"), "{}", f.message);
        let f = check(&firing_run(1.0, 0.0, PSI_PA), &e).unwrap();
        assert_eq!(f.fix, Some(Fix::Scale { column: "p_gg_pa", factor: PSI_PA, unit: "psi" }), "{}", f.message);
        let f = check(&firing_run(1.0, 0.0, 1e3), &e).unwrap();
        assert!(f.fix.is_none() && f.message.contains("kPa") && f.message.contains("psi"), "{}", f.message);
        // Mended: each certain fix applied and said, then nothing is left to find.
        let mut run = firing_run(1e3, 0.0, 1e6);
        let mut notes = Vec::new();
        check_and_mend(&mut run, &e, true, &mut notes).unwrap();
        assert_eq!(notes.len(), 2, "{notes:?}");
        assert_eq!(check(&run, &e), None);
        // Without the flag: refused, naming the file and the column.
        let err = check_and_mend(&mut firing_run(1.0, 0.0, 1e6), &e, false, &mut notes).unwrap_err();
        assert!(err.to_string().starts_with("shot.csv: column `p_gg_pa`: "), "{err}");
    }
}
