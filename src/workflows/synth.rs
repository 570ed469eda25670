//! `pdd synth`: a synthetic firing of any configuration, written as a measured CSV: the model's
//! curves sampled as a recorder would, with its trigger offset, pre-trigger record, sensor
//! noise, offsets and the load cell's ringing (docs/synth.md gives the equations).
//!
//! What makes a record "measured" is never written into it: the noise, the offsets and the
//! trigger offset are what a calibration must find. The header carries only the test
//! conditions (docs/measured-data.md), which [`super::conditions::apply_conditions`] reads back
//! to the same configuration.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector2};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::{spec, Device, DeviceConfig, TestKind};
use crate::io::measured::{self, channel_info, Channel, MeasuredRun, Quantity, CHANNELS};
use crate::model::simulate::{simulate_at, simulate_metrics, MAX_GRID_POINTS};
use crate::model::{Formulation, RunOptions};

use super::conditions::{header_text, CONDITIONS};
use super::Error;

/// The load cell's mount as a second-order system (docs/synth.md §4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ringing {
    /// Undamped natural frequency f = w / (2 pi), Hz.
    pub frequency_hz: f64,
    /// Damping ratio zeta (0 undamped, 1 critical).
    pub damping_ratio: f64,
}

/// How to record a synthetic firing.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Sample rate of every channel but the pack velocity, Hz.
    pub rate_hz: f64,
    /// Sample rate of `v_pack_m_s` (the frame rate of the high-speed video), Hz.
    pub velocity_rate_hz: f64,
    /// Measured channel names (io::measured::CHANNELS); empty: [`default_channels`].
    pub channels: Vec<String>,
    /// Standard deviation of the Gaussian noise per channel, in the channel's SI unit; a channel
    /// not named gets [`default_sigma`].
    pub noise: BTreeMap<String, f64>,
    /// Constant offset added per channel, SI.
    pub offsets: BTreeMap<String, f64>,
    /// Model time at the recorder's zero, s: t = t_rec + trigger_offset_s.
    pub trigger_offset_s: f64,
    /// Record before the recorder's zero, s.
    pub pre_trigger_s: f64,
    /// The force channel's mount filter; `None`: the load cell reads the load as it is.
    pub ringing: Option<Ringing>,
    /// Seed of the noise.
    pub seed: u64,
    /// Relative tolerance of the run (absolute-tolerance scale the same).
    pub rtol: f64,
    /// Write the test conditions into the header (`# temperature_c:` and the others).
    pub conditions: bool,
    /// Significant digits of the written samples (a recorder's resolution, and a file a third
    /// the size); `None`: every digit of the `f64`.
    pub digits: Option<u32>,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            rate_hz: 100e3,
            velocity_rate_hz: 10e3,
            channels: Vec::new(),
            noise: BTreeMap::new(),
            offsets: BTreeMap::new(),
            trigger_offset_s: 0.0,
            pre_trigger_s: 2e-3,
            ringing: None,
            seed: 1,
            rtol: 1e-8,
            conditions: true,
            digits: None,
        }
    }
}

impl SynthOptions {
    /// Options without any noise (every channel's sigma 0).
    pub fn noise_free() -> Self {
        SynthOptions { noise: CHANNELS.iter().map(|c| (c.name.to_string(), 0.0)).collect(), ..Default::default() }
    }
}

/// The channels a test of kind `kind` records by default: both pressures, and for a device
/// with its mechanism the load cell and the pack velocity.
pub fn default_channels(kind: TestKind) -> Vec<String> {
    let names: &[&str] = match kind {
        TestKind::ClosedBomb => &["p_gg_pa", "p_pl_pa"],
        _ => &["p_gg_pa", "p_pl_pa", "force_n", "v_pack_m_s"],
    };
    names.iter().map(|s| s.to_string()).collect()
}

/// Fraction of the peak |value| of a pressure (and a displacement or temperature) channel
/// that is its default noise sigma.
pub const DEFAULT_PRESSURE_NOISE_FRACTION: f64 = 0.005;
/// Fraction of the peak |value| of the force channel that is its default noise sigma: a load
/// cell on a firing stand is noisier than a pressure transducer.
pub const DEFAULT_FORCE_NOISE_FRACTION: f64 = 0.02;
/// Default velocity noise sigma, m/s: the resolution of a velocity from video frames.
pub const DEFAULT_VELOCITY_NOISE_M_S: f64 = 0.5;

/// The default noise sigma of a channel whose noise-free record peaks at `peak_abs`.
pub fn default_sigma(channel: &str, peak_abs: f64) -> f64 {
    match channel_info(channel).map(|c| c.quantity) {
        Some(Quantity::Force) => DEFAULT_FORCE_NOISE_FRACTION * peak_abs,
        Some(Quantity::Velocity) => DEFAULT_VELOCITY_NOISE_M_S,
        _ => DEFAULT_PRESSURE_NOISE_FRACTION * peak_abs,
    }
}

/// A measured channel by name, or an error with the closest name.
pub fn known_channel(option: &'static str, name: &str) -> Result<&'static measured::ChannelInfo, Error> {
    channel_info(name).ok_or_else(|| {
        let names = CHANNELS.map(|c| c.name);
        let hint = crate::config::suggest(name, names).map(|s| format!("did you mean `{s}`? ")).unwrap_or_default();
        Error::BadOption {
            option,
            value: name.to_string(),
            reason: format!("unknown channel; {hint}known: {}", names.join(", ")),
        }
    })
}

/// The second-order mount filter y'' + 2 zeta w y' + w^2 y = w^2 u, discretised exactly for an
/// input held constant over each sample interval (zero-order hold, docs/synth.md §4).
#[derive(Debug, Clone, PartialEq)]
pub struct MountFilter {
    /// State transition over one interval, e^(A h).
    phi: [[f64; 2]; 2],
    /// Input gain over one interval, the integral of e^(A s) B over [0, h].
    gamma: [f64; 2],
}

impl MountFilter {
    /// The filter of `ringing` at the sample interval `dt_s`.
    pub fn new(ringing: &Ringing, dt_s: f64) -> Self {
        let w = 2.0 * std::f64::consts::PI * ringing.frequency_hz;
        let z = ringing.damping_ratio;
        // [x' ; u'] = [[A, B], [0, 0]] [x ; u]: one exponential of the augmented matrix gives
        // both e^(A h) and the held input's gain (Van Loan).
        #[rustfmt::skip]
        let m = Matrix3::new(
            0.0, 1.0, 0.0,
            -w * w, -2.0 * z * w, w * w,
            0.0, 0.0, 0.0,
        ) * dt_s;
        let e = m.exp();
        MountFilter { phi: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]], gamma: [e[(0, 2)], e[(1, 2)]] }
    }

    /// The filter's output at the samples of `u`, starting at rest at the first sample
    /// (`y = u[0]`, `y' = 0`).
    pub fn apply(&self, u: &[f64]) -> Vec<f64> {
        let Some(&u0) = u.first() else {
            return Vec::new();
        };
        // The deviation from the first sample is filtered: the filter's static gain is 1 only
        // to round-off, and a constant input (the rest before the firing) stays exactly itself.
        let mut x = Vector2::new(0.0, 0.0);
        let mut out = Vec::with_capacity(u.len());
        for &uk in u {
            out.push(u0 + x[0]);
            let du = uk - u0;
            x = Vector2::new(
                self.phi[0][0] * x[0] + self.phi[0][1] * x[1] + self.gamma[0] * du,
                self.phi[1][0] * x[0] + self.phi[1][1] * x[1] + self.gamma[1] * du,
            );
        }
        out
    }
}

fn bad(option: &'static str, value: impl ToString, reason: impl Into<String>) -> Error {
    Error::BadOption { option, value: value.to_string(), reason: reason.into() }
}

fn check_positive(option: &'static str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(option, v, "must be a positive number"))
    }
}

/// The channels to record, checked: known, not repeated, and measurable in this test.
fn channels(config: &DeviceConfig, options: &SynthOptions) -> Result<Vec<&'static measured::ChannelInfo>, Error> {
    let kind = config.test_kind();
    let names = if options.channels.is_empty() { default_channels(kind) } else { options.channels.clone() };
    let mut out: Vec<&'static measured::ChannelInfo> = Vec::new();
    for name in &names {
        let info = known_channel("--channels", name)?;
        if out.iter().any(|c| c.name == info.name) {
            return Err(bad("--channels", name, "named twice"));
        }
        let mechanism = !matches!(info.archive_channel, "p_gg" | "p_pl" | "t_gg" | "t_pl");
        if kind == TestKind::ClosedBomb && mechanism {
            return Err(bad("--channels", name, "a closed bomb has no piston, pack or load cell"));
        }
        out.push(info);
    }
    for (option, map) in [("--noise", &options.noise), ("--offset", &options.offsets)] {
        for (name, v) in map {
            known_channel(option, name)?;
            if !v.is_finite() || (option == "--noise" && *v < 0.0) {
                return Err(bad(option, format!("{name}={v}"), "must be a finite number (a sigma >= 0)"));
            }
        }
    }
    Ok(out)
}

fn check_options(options: &SynthOptions) -> Result<(), Error> {
    check_positive("--rate", options.rate_hz)?;
    check_positive("--velocity-rate", options.velocity_rate_hz)?;
    if !(options.pre_trigger_s.is_finite() && options.pre_trigger_s >= 0.0) {
        return Err(bad("--pre-trigger", options.pre_trigger_s, "must be a time >= 0 s"));
    }
    if !options.trigger_offset_s.is_finite() {
        return Err(bad("--trigger-offset", options.trigger_offset_s, "must be a finite time in s"));
    }
    // The pre-trigger record is known before the run: refused before it, as its samples alone
    // would not fit. Of the two flags the one further from its default is named first.
    let defaults = SynthOptions::default();
    for (option, rate_hz, default_hz) in [
        ("--rate", options.rate_hz, defaults.rate_hz),
        ("--velocity-rate", options.velocity_rate_hz, defaults.velocity_rate_hz),
    ] {
        let samples = options.pre_trigger_s * rate_hz;
        if samples > MAX_GRID_POINTS as f64 {
            let cap = MAX_GRID_POINTS as f64;
            let why = format!(
                "the record before the recorder's zero alone would hold {samples:.3e} samples (--pre-trigger {} s at {option} {rate_hz} Hz), more than {MAX_GRID_POINTS} (the cap of pdd run's output grid)",
                options.pre_trigger_s
            );
            return Err(if rate_hz / default_hz > options.pre_trigger_s / defaults.pre_trigger_s {
                bad(
                    option,
                    rate_hz,
                    format!("{why}; at this pre-trigger {option} can be at most {} Hz, less for the whole record", readable((cap / options.pre_trigger_s).floor())),
                )
            } else {
                bad(
                    "--pre-trigger",
                    options.pre_trigger_s,
                    format!("{why}; the largest pre-trigger at this rate is {} s", readable(cap / rate_hz)),
                )
            });
        }
    }
    if let Some(spec) = spec("numerics.rtol") {
        if !(options.rtol.is_finite() && spec.range.contains(options.rtol)) {
            return Err(bad("--rtol", options.rtol, format!("out of range (allowed: {})", spec.range.describe())));
        }
    }
    if let Some(r) = &options.ringing {
        let text = format!("{},{}", r.frequency_hz, r.damping_ratio);
        let nyquist = 0.5 * options.rate_hz;
        if !(r.frequency_hz.is_finite() && r.frequency_hz > 0.0 && r.frequency_hz < nyquist) {
            return Err(bad(
                "--ringing",
                text,
                format!("the frequency must be above 0 and below half the sample rate ({nyquist} Hz)"),
            ));
        }
        if !(r.damping_ratio.is_finite() && r.damping_ratio >= 0.0) {
            return Err(bad("--ringing", text, "the damping ratio must be >= 0"));
        }
    }
    Ok(())
}

/// A number as plain digits where that is short, else with an exponent (20, not 2e1; 1e-9).
fn readable(x: f64) -> String {
    if x == 0.0 || (1e-4..1e7).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// What a well-formed but unusual option means, for the command to print before the run: a
/// negative trigger offset is a recorder started before the firing command, which is meaningful
/// (the record then shows the device at rest from its zero to the firing) but is more often a
/// sign slip.
pub fn notes(options: &SynthOptions) -> Vec<String> {
    let mut notes = Vec::new();
    if options.trigger_offset_s < 0.0 {
        notes.push(format!(
            "--trigger-offset {}: negative, so the recorder's zero lies {} s before the firing command and the record shows the device at rest from 0 to {} s recorder time; a recorder triggered by the firing has a positive offset",
            options.trigger_offset_s, -options.trigger_offset_s, -options.trigger_offset_s
        ));
    }
    notes
}

/// The recorder times of a channel sampled at `rate_hz`: k / rate for whole k from the
/// pre-trigger start (rounded to a whole sample) to the last sample at or before `t_end_rec_s`.
fn recorder_times(rate_hz: f64, pre_trigger_s: f64, t_end_rec_s: f64) -> Vec<f64> {
    let k0 = -(pre_trigger_s * rate_hz).round() as i64;
    // A sample a round-off beyond the end still belongs to the record.
    let k1 = (t_end_rec_s * rate_hz * (1.0 + 1e-12)).floor() as i64;
    (k0..=k1).map(|k| k as f64 / rate_hz).collect()
}

/// The header: the test kind, its conditions (with `options.conditions`) and the source.
fn header(config: &DeviceConfig, options: &SynthOptions) -> Result<BTreeMap<String, String>, Error> {
    let mut meta = BTreeMap::new();
    meta.insert("test".to_string(), config.test_kind().name().to_string());
    meta.insert("source".to_string(), format!("pdd synth {}", config.name()));
    if !options.conditions {
        return Ok(meta);
    }
    for c in &CONDITIONS {
        if !spec(c.path).is_some_and(|s| s.when.applies(config.test_kind())) {
            continue;
        }
        let value = config.get(c.path).map_err(Error::Config)?;
        let text = header_text(c, value);
        measured::check_meta_value(c.key, &text).map_err(|expected| {
            bad("CONFIG", format!("{} = {value}", c.path), format!("gives `# {}: {text}`, not {expected}", c.key))
        })?;
        meta.insert(c.key.to_string(), text);
    }
    Ok(meta)
}

/// A synthetic firing of `config` as a measured record (see the module doc and docs/synth.md).
/// The run is made with IDA at `options.rtol`, to its terminal event.
pub fn synthesize(config: &DeviceConfig, options: &SynthOptions) -> Result<MeasuredRun, Error> {
    check_options(options)?;
    let infos = channels(config, options)?;
    let meta = header(config, options)?;
    let device = Device::from_config(config).map_err(Error::Config)?;
    let mut run_options = RunOptions::new(Formulation::Ida, options.rtol);
    run_options.record = false;
    // The end of the run first: the record stops there.
    let t_end_s = simulate_metrics(&device, &run_options).map_err(Error::Simulation)?.t_final_s;
    let t_end_rec_s = t_end_s - options.trigger_offset_s;
    if t_end_rec_s < -options.pre_trigger_s {
        return Err(bad(
            "--trigger-offset",
            options.trigger_offset_s,
            format!("the run ends at {t_end_s} s, before the record starts"),
        ));
    }
    let rate = |info: &measured::ChannelInfo| {
        if info.quantity == Quantity::Velocity {
            ("--velocity-rate", options.velocity_rate_hz)
        } else {
            ("--rate", options.rate_hz)
        }
    };
    // Before any sample is allocated: a rate of 1e12 Hz would abort on a failed allocation, and
    // one of 1e9 Hz would run for minutes. The cap is that of pdd run's output grid.
    let span_s = t_end_rec_s + options.pre_trigger_s;
    for info in &infos {
        let (option, rate_hz) = rate(info);
        let samples = span_s * rate_hz + 1.0;
        let rest_samples = -options.trigger_offset_s * rate_hz;
        if rest_samples > MAX_GRID_POINTS as f64 {
            return Err(bad(
                "--trigger-offset",
                options.trigger_offset_s,
                format!(
                    "the recorder's zero would lie {} s before the firing command, and the rest before the firing alone would hold {rest_samples:.3e} samples of {} at {option} {rate_hz} Hz, more than {MAX_GRID_POINTS}; the most negative offset at this rate is {} s (the offset is in s: 1.2 ms is 0.0012)",
                    readable(-options.trigger_offset_s),
                    info.name,
                    readable(-(MAX_GRID_POINTS as f64) / rate_hz)
                ),
            ));
        }
        if samples > MAX_GRID_POINTS as f64 {
            return Err(bad(
                option,
                rate_hz,
                format!(
                    "the record of {} ({} s, from the pre-trigger start to the run's end at {} s) would hold {samples:.3e} samples, more than {MAX_GRID_POINTS} (the cap of pdd run's output grid); the largest {option} for this record is {} Hz",
                    info.name,
                    format!("{span_s:.6}"),
                    format!("{t_end_s:.6}"),
                    readable(((MAX_GRID_POINTS - 1) as f64 / span_s).floor())
                ),
            ));
        }
    }
    let rec_times: Vec<Vec<f64>> =
        infos.iter().map(|c| recorder_times(rate(c).1, options.pre_trigger_s, t_end_rec_s)).collect();
    // Model times of every sample after the firing command, and t = 0 for the rest state.
    let mut model_times: Vec<f64> =
        rec_times.iter().flatten().map(|t| t + options.trigger_offset_s).filter(|t| *t >= 0.0).chain([0.0]).collect();
    model_times.sort_by(f64::total_cmp);
    model_times.dedup();
    run_options.record = true;
    let run = simulate_at(&device, &run_options, &model_times).map_err(Error::Simulation)?;
    let grid = &run.grid;
    let mut channels = Vec::with_capacity(infos.len());
    for (info, times) in infos.iter().zip(&rec_times) {
        let column = grid.channel(info.archive_channel).ok_or_else(|| {
            bad("--channels", info.name, format!("the model records no channel `{}`", info.archive_channel))
        })?;
        let rest = column.first().copied().unwrap_or(0.0);
        let mut kept_times = Vec::with_capacity(times.len());
        let mut clean = Vec::with_capacity(times.len());
        for &t_rec in times {
            let t = t_rec + options.trigger_offset_s;
            if t < 0.0 {
                kept_times.push(t_rec);
                clean.push(rest);
                continue;
            }
            // The run may end a round-off before the first pass did: its samples past the end
            // are not in the grid.
            let Ok(i) = grid.time_s.binary_search_by(|g| g.total_cmp(&t)) else {
                continue;
            };
            kept_times.push(t_rec);
            clean.push(column[i]);
        }
        let mut values = match (&options.ringing, info.quantity) {
            (Some(r), Quantity::Force) => MountFilter::new(r, 1.0 / options.rate_hz).apply(&clean),
            _ => clean.clone(),
        };
        let peak = clean.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let sigma = options.noise.get(info.name).copied().unwrap_or_else(|| default_sigma(info.name, peak));
        let offset = options.offsets.get(info.name).copied().unwrap_or(0.0);
        // One stream per channel (its index in the format's table): a channel's noise does not
        // depend on which other channels are recorded.
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        rng.set_stream(CHANNELS.iter().position(|c| c.name == info.name).unwrap_or(0) as u64);
        for v in &mut values {
            *v += offset;
            if sigma > 0.0 {
                let z: f64 = StandardNormal.sample(&mut rng);
                *v += sigma * z;
            }
        }
        if let Some(d) = options.digits {
            for v in &mut values {
                *v = round_significant(*v, d);
            }
        }
        channels.push(Channel {
            name: info.name.to_string(),
            unit: info.unit.to_string(),
            times_s: kept_times,
            values,
        });
    }
    Ok(MeasuredRun { source: format!("pdd synth {}", config.name()), meta, channels })
}

/// `v` rounded to `digits` significant digits (at least 1).
pub fn round_significant(v: f64, digits: u32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    // Through the decimal text, so the written value is exactly the rounded one.
    format!("{:.*e}", digits.max(1) as usize - 1, v).parse().unwrap_or(v)
}

/// Reads a `CHANNEL=VALUE[UNIT]` option (`--noise p_gg_pa=0.1MPa`, `--offset force_n=-50`): the
/// channel checked, the value converted to the channel's SI unit (without a unit it is in it).
pub fn parse_channel_value(option: &'static str, arg: &str) -> Result<(String, f64), Error> {
    let (name, text) =
        arg.split_once('=').ok_or_else(|| bad(option, arg, "expected CHANNEL=VALUE[UNIT], e.g. p_gg_pa=0.1MPa"))?;
    let info = known_channel(option, name.trim())?;
    let (value, unit) =
        super::check::split_number(text).ok_or_else(|| bad(option, arg, "the value is not a number"))?;
    let si = match unit {
        None => value,
        Some(u) => crate::config::units::to_si(value, u, info.unit).ok_or_else(|| {
            bad(
                option,
                arg,
                format!(
                    "`{u}` is not a unit of {} (accepted: {})",
                    info.unit,
                    crate::config::units::accepted(info.unit).join(", ")
                ),
            )
        })?,
    };
    if !si.is_finite() {
        return Err(bad(option, arg, "the value must be finite"));
    }
    Ok((info.name.to_string(), si))
}

/// Reads `--ringing FREQ_HZ,ZETA` (checked against the sample rate by [`synthesize`]).
pub fn parse_ringing(arg: &str) -> Result<Ringing, Error> {
    let usage = || bad("--ringing", arg, "expected FREQ_HZ,ZETA, e.g. 3000,0.05");
    let (f, z) = arg.split_once(',').ok_or_else(usage)?;
    let frequency_hz: f64 = f.trim().parse().map_err(|_| usage())?;
    let damping_ratio: f64 = z.trim().parse().map_err(|_| usage())?;
    Ok(Ringing { frequency_hz, damping_ratio })
}

/// Reads `--channels a,b,c`, each name checked.
pub fn parse_channels(arg: &str) -> Result<Vec<String>, Error> {
    arg.split(',').map(|n| known_channel("--channels", n.trim()).map(|c| c.name.to_string())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact step response of the continuous filter (docs/synth.md §4), 0 < zeta < 1.
    fn step_response(r: &Ringing, t: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * r.frequency_hz;
        let z = r.damping_ratio;
        let wd = w * (1.0 - z * z).sqrt();
        1.0 - (-z * w * t).exp() * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin())
    }

    #[test]
    fn the_filter_is_exact_at_the_samples_of_a_step() {
        let r = Ringing { frequency_hz: 2000.0, damping_ratio: 0.1 };
        let dt = 1e-5;
        let u: Vec<f64> = (0..2000).map(|k| if k == 0 { 0.0 } else { 1.0 }).collect();
        let y = MountFilter::new(&r, dt).apply(&u);
        // The step is held from sample 1 on: y_k is the response at (k - 1) dt; the exponential
        // is good to a few ulps of its entries, so 1e-12 bounds the sum of 2000 steps.
        for (k, yk) in y.iter().enumerate().skip(1) {
            let exact = step_response(&r, (k - 1) as f64 * dt);
            assert!((yk - exact).abs() < 1e-10, "k {k}: {yk} vs {exact}");
        }
    }

    #[test]
    fn the_filter_passes_a_constant_and_damps_to_it() {
        let r = Ringing { frequency_hz: 500.0, damping_ratio: 1.5 };
        let y = MountFilter::new(&r, 1e-4).apply(&[7.0; 200]);
        assert!(y.iter().all(|v| *v == 7.0), "{y:?}");
    }

    #[test]
    fn recorder_times_hold_zero_and_end_at_the_run() {
        let t = recorder_times(1e4, 2e-3, 5e-3);
        assert_eq!(t.first(), Some(&-2e-3));
        assert!(t.contains(&0.0));
        assert_eq!(t.last(), Some(&5e-3));
        assert_eq!(t.len(), 71);
    }

    #[test]
    fn channel_values_take_units_and_name_their_errors() {
        assert_eq!(parse_channel_value("--noise", "p_gg_pa=0.1MPa").unwrap(), ("p_gg_pa".into(), 1e5));
        assert_eq!(parse_channel_value("--offset", "force_n=-50").unwrap(), ("force_n".into(), -50.0));
        let e = parse_channel_value("--noise", "p_gg=1").unwrap_err().to_string();
        assert!(e.starts_with("--noise p_gg: unknown channel; did you mean `p_gg_pa`?"), "{e}");
        let e = parse_channel_value("--noise", "p_gg_pa=1furlong").unwrap_err().to_string();
        assert!(e.contains("`furlong` is not a unit of Pa"), "{e}");
        assert!(parse_channel_value("--noise", "p_gg_pa").is_err());
        assert_eq!(parse_ringing("3000, 0.05").unwrap(), Ringing { frequency_hz: 3000.0, damping_ratio: 0.05 });
        assert!(parse_ringing("3000").unwrap_err().to_string().contains("FREQ_HZ,ZETA"));
        assert_eq!(parse_channels("p_gg_pa, force_n").unwrap(), ["p_gg_pa", "force_n"]);
        assert!(parse_channels("p_gg_pa,v_pak_m_s").unwrap_err().to_string().contains("`v_pack_m_s`"));
    }

    #[test]
    fn options_are_checked_and_name_the_option() {
        let cfg = DeviceConfig::reference();
        let cases: [(SynthOptions, &str); 6] = [
            (SynthOptions { rate_hz: 0.0, ..Default::default() }, "--rate 0"),
            (SynthOptions { pre_trigger_s: -1.0, ..Default::default() }, "--pre-trigger -1"),
            (SynthOptions { channels: vec!["force_kn".into()], ..Default::default() }, "did you mean `force_n`?"),
            (SynthOptions { channels: vec!["p_gg_pa".into(), "p_gg_pa".into()], ..Default::default() }, "named twice"),
            (
                SynthOptions { noise: [("p_gg_pa".to_string(), -1.0)].into(), ..Default::default() },
                "--noise p_gg_pa=-1",
            ),
            (
                SynthOptions { ringing: Some(Ringing { frequency_hz: 6e4, damping_ratio: 0.1 }), ..Default::default() },
                "below half the sample rate (50000 Hz)",
            ),
        ];
        for (o, text) in cases {
            let e = synthesize(&cfg, &o).unwrap_err().to_string();
            assert!(e.contains(text), "{e} lacks {text}");
        }
    }
}
