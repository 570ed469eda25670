//! The weighted least-squares problem of a calibration: the model sampled at the measured
//! times of every test, less the measurements, in units of each channel's noise.
//!
//! For test k, channel c and sample i at recorder time t_i the residual is
//!
//! ```text
//! r_i = sqrt(w_i) (m_c(t_i + d_k; θ) + o_kc - y_i) / σ_c
//! ```
//!
//! with θ the fitted parameters, d_k the trigger offset (the recorder's zero lies d_k after
//! the firing command), o_kc the channel's constant offset and σ_c its noise level. Before the
//! firing command (t_i + d_k < 0) the model is the device at rest.
//!
//! **Events.** A channel that jumps at an event (the tared mount load at E2, by the pins'
//! load) would make the cost a staircase in θ: every sample the modelled jump crosses
//! switches a residual of tens of σ on or off. The weight w_i is therefore zero between the
//! modelled and the measured jump (plus a margin) and rises linearly to one over a taper, so
//! the cost is continuous in θ and d; the information of the jump's time is kept by one
//! residual per such event, `(t_e(θ) - d_k - t_e,meas) / σ_t`, with the measured time the
//! middle of the sample interval holding the measured step and σ_t = Δt/√12 (a time known to
//! one sample interval, uniformly). docs/calibration.md derives it.

use rayon::prelude::*;

use crate::cancel::Cancel;
use crate::config::{Device, DeviceConfig};
use crate::io::measured::{archive_channel_for, MeasuredRun};
use crate::model::events::EventKind;
use crate::model::simulate::{simulate_at, Formulation, RunOptions, RunOutcome, CHANNELS};

use super::noise::{self, NoiseEstimate};
use super::parameters::FitParameter;
use super::CalibrationError;

/// One measured channel as the fit sees it.
#[derive(Debug, Clone)]
pub struct ChannelData {
    /// Measured column name (`p_gg_pa`).
    pub name: String,
    pub unit: String,
    /// Index of the model channel in [`CHANNELS`].
    pub model_channel: usize,
    pub times_s: Vec<f64>,
    pub values: Vec<f64>,
    pub noise: NoiseEstimate,
    /// Index of each sample's time in the test's union of sample times.
    union_index: Vec<usize>,
    /// Median sample interval, s.
    pub dt_s: f64,
}

/// A modelled jump of a channel at an event, and where the data show it.
#[derive(Debug, Clone)]
pub struct Discontinuity {
    pub channel: usize,
    pub event: EventKind,
    /// Recorder time of the measured step (middle of its sample interval), s.
    pub measured_time_s: f64,
    /// Size of the modelled jump at the start, in the channel's unit.
    pub jump: f64,
}

/// One test: its data, the configuration at its conditions, its discontinuities.
#[derive(Debug, Clone)]
pub struct TestProblem {
    pub name: String,
    pub config: DeviceConfig,
    pub channels: Vec<ChannelData>,
    /// Sorted union of every channel's sample times (recorder time), s.
    union_times_s: Vec<f64>,
    pub discontinuities: Vec<Discontinuity>,
    /// Index of this test's trigger offset in the fit vector, if fitted.
    pub trigger_index: Option<usize>,
    /// Index of each channel's offset in the fit vector, if fitted.
    pub offset_index: Vec<Option<usize>>,
    /// The trigger offset the fit starts from, s.
    pub trigger_start_s: f64,
    /// The channel offsets the fit starts from, in each channel's unit.
    pub offset_start: Vec<f64>,
}

/// A test's model at its samples: per channel the curve, and the event times.
type ModelAtSamples = (Vec<Vec<f64>>, Vec<(EventKind, f64)>);

/// Wall-clock limit of one model run in a fit, s: a hundred times a slow run of the reference
/// device.
pub const MODEL_RUN_TIME_LIMIT_S: f64 = 5.0;

/// Scale of the trigger offset in the fit vector: one unit is 0.1 ms.
pub const TRIGGER_SCALE_S: f64 = 1e-4;

/// Settings of the residual model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualSettings {
    pub rtol: f64,
    /// Zero weight this many sample intervals beyond a jump's window.
    pub window_margin_samples: f64,
    /// Then the weight rises to one over this many sample intervals.
    pub taper_samples: f64,
}

/// The model of every test at one point of the fit vector.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub residuals: Vec<f64>,
    /// Per test, per channel: the model at the samples (without offsets).
    pub model: Vec<Vec<Vec<f64>>>,
    /// Per test, per channel: the weights w_i.
    pub weights: Vec<Vec<Vec<f64>>>,
    /// Per test: the model's event times (model time), s.
    pub events: Vec<Vec<(EventKind, f64)>>,
}

/// One test's part of an [`Evaluation`].
pub(super) struct TestEvaluation {
    pub(super) residuals: Vec<f64>,
    pub(super) model: Vec<Vec<f64>>,
    pub(super) weights: Vec<Vec<f64>>,
    pub(super) events: Vec<(EventKind, f64)>,
}

/// Everything the fit varies: the parameters, then per test its trigger offset and channel
/// offsets (those fitted).
#[derive(Debug, Clone)]
pub struct Problem {
    pub parameters: Vec<FitParameter>,
    pub tests: Vec<TestProblem>,
    pub settings: ResidualSettings,
    /// Length of the fit vector.
    pub n_fit: usize,
    /// Stops every model run between two solver steps once set (the fit then ends with
    /// [`CalibrationError::Cancelled`](super::CalibrationError::Cancelled)).
    pub cancel: Cancel,
}

fn median_interval(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    noise::median(&mut d)
}

impl TestProblem {
    /// The channels of `measured` that the fit uses (all the model has, or those named), with
    /// their noise estimated.
    pub fn new(
        name: String,
        config: DeviceConfig,
        measured: &MeasuredRun,
        channels: Option<&[String]>,
    ) -> Result<TestProblem, CalibrationError> {
        let mut out = Vec::new();
        for ch in &measured.channels {
            if let Some(wanted) = channels {
                if !wanted.iter().any(|w| w == &ch.name) {
                    continue;
                }
            }
            let Some(model_name) = archive_channel_for(&ch.name) else { continue };
            let Some(model_channel) = CHANNELS.iter().position(|c| c.name == model_name) else { continue };
            if ch.values.len() < 10 {
                return Err(CalibrationError::Data {
                    file: measured.source.clone(),
                    reason: format!("channel `{}` has {} samples; a fit needs at least 10", ch.name, ch.values.len()),
                });
            }
            let noise = noise::estimate(&ch.times_s, &ch.values, 0.0);
            if noise.sigma().is_nan() || noise.sigma() <= 0.0 {
                return Err(CalibrationError::Data {
                    file: measured.source.clone(),
                    reason: format!(
                        "channel `{}` shows no noise (its second differences are zero): the residuals cannot be weighted; add the sensor's noise or resample",
                        ch.name
                    ),
                });
            }
            out.push(ChannelData {
                name: ch.name.clone(),
                unit: ch.unit.clone(),
                model_channel,
                dt_s: median_interval(&ch.times_s),
                times_s: ch.times_s.clone(),
                values: ch.values.clone(),
                noise,
                union_index: Vec::new(),
            });
        }
        if let Some(wanted) = channels {
            for w in wanted {
                if !out.iter().any(|c| &c.name == w) {
                    return Err(CalibrationError::Data {
                        file: measured.source.clone(),
                        reason: format!("has no channel `{w}` that the model can be compared with"),
                    });
                }
            }
        }
        if out.is_empty() {
            return Err(CalibrationError::Data {
                file: measured.source.clone(),
                reason: "has no channel the model can be compared with".to_string(),
            });
        }
        let mut union: Vec<f64> = out.iter().flat_map(|c| c.times_s.iter().copied()).collect();
        union.sort_by(f64::total_cmp);
        union.dedup();
        for c in &mut out {
            c.union_index =
                c.times_s.iter().map(|t| union.binary_search_by(|u| u.total_cmp(t)).unwrap_or_default()).collect();
        }
        let n = out.len();
        Ok(TestProblem {
            name,
            config,
            channels: out,
            union_times_s: union,
            discontinuities: Vec::new(),
            trigger_index: None,
            offset_index: vec![None; n],
            trigger_start_s: 0.0,
            offset_start: vec![0.0; n],
        })
    }

    /// Runs the model of this test with `values` for the fitted parameters and the trigger
    /// offset `d_s`: each channel at its samples, and the event times.
    fn run_model(
        &self,
        parameters: &[FitParameter],
        values: &[f64],
        d_s: f64,
        rtol: f64,
        cancel: &Cancel,
    ) -> Result<ModelAtSamples, String> {
        let mut cfg = self.config.clone();
        for (p, v) in parameters.iter().zip(values) {
            cfg.set(p.path, *v).map_err(|e| e.to_string())?;
        }
        let device = Device::from_config(&cfg).map_err(|e| e.to_string())?;
        let model_times: Vec<f64> = self.union_times_s.iter().map(|t| (t + d_s).max(0.0)).collect();
        let mut options = RunOptions::new(Formulation::Ida, rtol);
        options.stop_at_e4 = false;
        let t_last = model_times.last().copied().unwrap_or(0.0);
        // Just past the last sample, so that the run covers every one.
        options.t_end_s = Some(t_last * (1.0 + 1e-9) + 1e-9);
        // A trial point far from the data can make the model very slow (a mount resonance
        // far above the sampling rate, resolved in microsecond steps): it is refused like a
        // point the model cannot run, and the optimiser steps back.
        options.time_limit_s = Some(MODEL_RUN_TIME_LIMIT_S);
        options.cancel = Some(cancel.clone());
        let run = simulate_at(&device, &options, &model_times).map_err(|e| e.to_string())?;
        if let RunOutcome::TimeLimit { t_s, .. } = run.outcome {
            return Err(format!(
                "the model run took longer than {MODEL_RUN_TIME_LIMIT_S} s (stopped at {:.4} ms of the firing)",
                t_s * 1e3
            ));
        }
        let grid = &run.grid;
        if grid.is_empty() {
            return Err("the run recorded no sample".to_string());
        }
        let curves = self
            .channels
            .iter()
            .map(|c| {
                let col = &grid.columns[c.model_channel];
                // Past the end of the run (a terminal event before the last sample) the last
                // value holds.
                c.union_index.iter().map(|&j| col[j.min(col.len() - 1)]).collect()
            })
            .collect();
        let events = run.events.iter().map(|e| (e.kind, e.time_s)).collect();
        Ok((curves, events))
    }
}

impl Problem {
    /// The parameter values, trigger offsets and channel offsets of fit vector `x`.
    pub fn unpack(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
        let values = self.parameters.iter().zip(x).map(|(p, u)| p.from_internal(*u)).collect();
        let triggers = self.tests.iter().map(|t| self.trigger_s(t, x)).collect();
        let offsets = self
            .tests
            .iter()
            .map(|t| t.channels.iter().enumerate().map(|(c, ch)| self.offset(t, c, ch, x)).collect())
            .collect();
        (values, triggers, offsets)
    }

    fn trigger_s(&self, t: &TestProblem, x: &[f64]) -> f64 {
        t.trigger_index.map_or(t.trigger_start_s, |k| t.trigger_start_s + x[k] * TRIGGER_SCALE_S)
    }

    fn offset(&self, t: &TestProblem, c: usize, ch: &ChannelData, x: &[f64]) -> f64 {
        t.offset_index[c].map_or(0.0, |k| x[k] * ch.noise.sigma())
    }

    /// The fit vector at the start.
    pub fn start(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.n_fit];
        for (k, p) in self.parameters.iter().enumerate() {
            x[k] = p.to_internal(p.start);
        }
        for t in &self.tests {
            for (c, ch) in t.channels.iter().enumerate() {
                if let Some(k) = t.offset_index[c] {
                    x[k] = t.offset_start[c] / ch.noise.sigma();
                }
            }
        }
        x
    }

    /// Number of residuals.
    pub fn n_residuals(&self) -> usize {
        (0..self.tests.len()).map(|ti| self.test_rows(ti)).sum()
    }

    /// The residuals and model curves at fit vector `x`.
    pub fn evaluate(&self, x: &[f64]) -> Result<Evaluation, String> {
        let tests: Vec<_> = (0..self.tests.len()).into_par_iter().map(|ti| self.evaluate_test(ti, x)).collect();
        let mut ev = Evaluation {
            residuals: Vec::with_capacity(self.n_residuals()),
            model: Vec::new(),
            weights: Vec::new(),
            events: Vec::new(),
        };
        for t in tests {
            let t = t?;
            ev.residuals.extend(t.residuals);
            ev.model.push(t.model);
            ev.weights.push(t.weights);
            ev.events.push(t.events);
        }
        Ok(ev)
    }

    /// Test `ti` alone at fit vector `x`: its rows of the residuals, its curves.
    pub(super) fn evaluate_test(&self, ti: usize, x: &[f64]) -> Result<TestEvaluation, String> {
        let t = &self.tests[ti];
        let values: Vec<f64> = self.parameters.iter().zip(x).map(|(p, u)| p.from_internal(*u)).collect();
        let d = self.trigger_s(t, x);
        let (curves, events) = t
            .run_model(&self.parameters, &values, d, self.settings.rtol, &self.cancel)
            .map_err(|e| format!("test {}: {e}", t.name))?;
        let mut residuals = Vec::with_capacity(self.test_rows(ti));
        let mut weights = Vec::new();
        for (c, ch) in t.channels.iter().enumerate() {
            let w = self.weights(t, c, ch, &events, d);
            let sigma = ch.noise.sigma();
            let offset = self.offset(t, c, ch, x);
            for ((m, y), wi) in curves[c].iter().zip(&ch.values).zip(&w) {
                residuals.push(wi.sqrt() * (m + offset - y) / sigma);
            }
            weights.push(w);
        }
        for disc in &t.discontinuities {
            let sigma_t = t.channels[disc.channel].dt_s / 12f64.sqrt();
            let r = match event_time(&events, disc.event) {
                Some(te) => (te - d - disc.measured_time_s) / sigma_t,
                // The event no longer happens: as far off as the record is long.
                None => (t.union_times_s.last().copied().unwrap_or(0.0) - disc.measured_time_s) / sigma_t,
            };
            residuals.push(r);
        }
        Ok(TestEvaluation { residuals, model: curves, weights, events })
    }

    /// Number of residual rows of test `ti`.
    fn test_rows(&self, ti: usize) -> usize {
        let t = &self.tests[ti];
        t.channels.iter().map(|c| c.values.len()).sum::<usize>() + t.discontinuities.len()
    }

    /// The weights of channel `c`'s samples: zero between a modelled and a measured jump
    /// (plus a margin), rising linearly to one over the taper.
    fn weights(&self, t: &TestProblem, c: usize, ch: &ChannelData, events: &[(EventKind, f64)], d: f64) -> Vec<f64> {
        let mut w: Vec<f64> = vec![1.0; ch.values.len()];
        let margin = self.settings.window_margin_samples * ch.dt_s;
        let taper = (self.settings.taper_samples * ch.dt_s).max(f64::MIN_POSITIVE);
        for disc in t.discontinuities.iter().filter(|disc| disc.channel == c) {
            let modelled = event_time(events, disc.event).map_or(disc.measured_time_s, |te| te - d);
            let (a, b) = (modelled.min(disc.measured_time_s) - margin, modelled.max(disc.measured_time_s) + margin);
            for (wi, &ti) in w.iter_mut().zip(&ch.times_s) {
                let outside = (a - ti).max(ti - b).max(0.0);
                *wi = (*wi).min((outside / taper).min(1.0));
            }
        }
        w
    }

    /// The Jacobian of the residuals at `x` (column-major, `n_residuals` rows), given the
    /// evaluation there: forward differences of full runs for the parameters and for each
    /// test's trigger offset (in parallel; a trigger offset moves only its test's rows, and
    /// its difference includes the event windows' movement), exact for the channel offsets.
    /// Returns the number of model runs it made.
    pub fn jacobian(&self, x: &[f64], at: &Evaluation, step: f64) -> (Vec<f64>, usize) {
        let m = at.residuals.len();
        let mut jac = vec![0.0; m * self.n_fit];
        let mut row0 = Vec::with_capacity(self.tests.len());
        let mut r = 0;
        for ti in 0..self.tests.len() {
            row0.push(r);
            r += self.test_rows(ti);
        }
        // (column, test or all) to difference.
        let mut jobs: Vec<(usize, Option<usize>)> = (0..self.parameters.len()).map(|k| (k, None)).collect();
        for (ti, t) in self.tests.iter().enumerate() {
            if let Some(k) = t.trigger_index {
                jobs.push((k, Some(ti)));
            }
        }
        let columns: Vec<(usize, usize, Vec<f64>)> = jobs
            .par_iter()
            .map(|&(k, test)| {
                // Steps in the transformed variable are relative for log-transformed
                // parameters; a trigger offset's unit is 0.1 ms, so its step is 1 us or less.
                let h = step * (1.0 + x[k].abs()) * if test.is_some() { 100.0 } else { 1.0 };
                let (first, base): (usize, &[f64]) = match test {
                    None => (0, &at.residuals),
                    Some(ti) => (row0[ti], &at.residuals[row0[ti]..row0[ti] + self.test_rows(ti)]),
                };
                let eval = |xh: &[f64]| -> Option<Vec<f64>> {
                    match test {
                        None => self.evaluate(xh).ok().map(|e| e.residuals),
                        Some(ti) => self.evaluate_test(ti, xh).ok().map(|e| e.residuals),
                    }
                };
                let mut xh = x.to_vec();
                xh[k] += h;
                let col = match eval(&xh) {
                    Some(e) => e.iter().zip(base).map(|(a, b)| (a - b) / h).collect(),
                    None => {
                        // A failed run a small step away: the one-sided difference the other way.
                        xh[k] = x[k] - h;
                        match eval(&xh) {
                            Some(e) => base.iter().zip(&e).map(|(a, b)| (a - b) / h).collect(),
                            None => vec![0.0; base.len()],
                        }
                    }
                };
                (k, first, col)
            })
            .collect();
        let runs =
            self.parameters.len() * self.tests.len() + self.tests.iter().filter(|t| t.trigger_index.is_some()).count();
        for (k, first, col) in columns {
            jac[k * m + first..k * m + first + col.len()].copy_from_slice(&col);
        }
        for (ti, t) in self.tests.iter().enumerate() {
            let mut row = row0[ti];
            for (c, ch) in t.channels.iter().enumerate() {
                let n = ch.values.len();
                if let Some(k) = t.offset_index[c] {
                    let w = &at.weights[ti][c];
                    for i in 0..n {
                        jac[k * m + row + i] = w[i].sqrt();
                    }
                }
                row += n;
            }
        }
        (jac, runs)
    }
}

/// Time of the first event of a kind.
pub fn event_time(events: &[(EventKind, f64)], kind: EventKind) -> Option<f64> {
    events.iter().find(|(k, _)| *k == kind).map(|(_, t)| *t)
}

/// The jump of a model curve between samples `j - 1` and `j`, if it is one: larger than
/// `min_size` and five times every change between the four samples on either side, so that a
/// kink (a slope that changes at an event) or a steep but smooth stretch is not taken for it.
pub fn model_jump(m: &[f64], j: usize, min_size: f64) -> Option<f64> {
    if j < 1 || j >= m.len() {
        return None;
    }
    let jump = m[j] - m[j - 1];
    let around = (j.saturating_sub(4).max(1)..j).chain(j + 1..(j + 5).min(m.len()));
    let neighbours = around.map(|i| (m[i] - m[i - 1]).abs()).fold(0.0, f64::max);
    (jump.abs() > min_size && jump.abs() > 5.0 * neighbours).then_some(jump)
}

/// The sample `i` whose first difference `y_i - y_{i-1}` is the largest in the direction
/// `sign` (the first of equals), among the samples within `near = (t, half_width)` of a time
/// or among all; None when there is no such sample.
pub fn largest_step(times: &[f64], values: &[f64], sign: f64, near: Option<(f64, f64)>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for i in 1..values.len() {
        if near.is_some_and(|(t, half)| (times[i] - t).abs() > half) {
            continue;
        }
        let step = (values[i] - values[i - 1]) * sign;
        if best.is_none_or(|(_, s)| step > s) {
            best = Some((i, step));
        }
    }
    best.map(|(i, _)| i)
}

/// Finds the discontinuities of the model curves at the start (`at`, trigger offset `d`) and
/// where the data show each: the largest step of the same sign within `search_s` of the
/// modelled one. A modelled jump counts when [`model_jump`] finds one of at least
/// `threshold_sigma` noise levels.
pub fn find_discontinuities(
    test: &TestProblem,
    model: &[Vec<f64>],
    events: &[(EventKind, f64)],
    d: f64,
    threshold_sigma: f64,
    search_s: f64,
) -> Vec<Discontinuity> {
    let mut out = Vec::new();
    for (c, ch) in test.channels.iter().enumerate() {
        let sigma = ch.noise.sigma();
        let m = &model[c];
        for &(kind, te) in events {
            if out.iter().any(|x: &Discontinuity| x.channel == c && x.event == kind) {
                continue;
            }
            let t_rec = te - d;
            let j = ch.times_s.partition_point(|t| *t <= t_rec);
            if j < 2 || j + 1 >= m.len() {
                continue;
            }
            let Some(jump) = model_jump(m, j, threshold_sigma * sigma) else { continue };
            // The measured step: the largest first difference of the same sign nearby.
            if let Some(i) = largest_step(&ch.times_s, &ch.values, jump.signum(), Some((t_rec, search_s))) {
                if (ch.values[i] - ch.values[i - 1]) * jump.signum() > 0.5 * jump.abs() {
                    out.push(Discontinuity {
                        channel: c,
                        event: kind,
                        measured_time_s: 0.5 * (ch.times_s[i - 1] + ch.times_s[i]),
                        jump,
                    });
                }
            }
        }
    }
    out
}
