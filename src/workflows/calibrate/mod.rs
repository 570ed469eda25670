//! Calibration against measured firings (`pdd calibrate`): weighted least squares of the
//! model against one or several tests at once, with each test's trigger offset and channel
//! offsets estimated beside the parameters, the parameters' standard errors and correlations,
//! and a warning by name when the data cannot separate parameters.
//!
//! The parts:
//! - [`parameters`]: the fitted parameters, by dotted path, bounded by the schema's ranges;
//! - [`noise`]: each channel's noise level, estimated from the channel itself;
//! - [`problem`]: the residuals (with the event windows that keep the cost continuous) and
//!   their Jacobian;
//! - [`identifiability`]: covariance, correlations, the directions the data do not determine;
//! - [`output`]: the files a calibration writes.
//!
//! The optimiser is MINPACK's Levenberg-Marquardt (the `levenberg-marquardt` crate), with the
//! Jacobian from finite differences of full runs in parallel. docs/calibration.md gives the
//! method and what each output means.

pub mod command;
pub mod identifiability;
pub mod noise;
pub mod output;
pub mod parameters;
pub mod problem;
pub mod provenance;

use std::cell::{Cell, RefCell};
use std::fmt;
use std::time::Instant;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra_lm::{DMatrix, DVector, Dyn, Owned};

use crate::cancel::Cancel;
use crate::config::DeviceConfig;
use crate::io::measured::MeasuredRun;
use crate::model::events::EventKind;

pub use identifiability::{Identifiability, Unidentified};
pub use parameters::FitParameter;
pub use problem::{Evaluation, Problem, ResidualSettings, TestProblem};

/// An error of a calibration.
#[derive(Debug)]
pub enum CalibrationError {
    /// A `--fit` path that cannot be fitted.
    Parameter { path: String, reason: String },
    /// Measured data the fit cannot use.
    Data { file: String, reason: String },
    /// The model cannot be run at the start.
    Start { test: String, reason: String },
    /// A setting out of its range.
    Setting { name: &'static str, reason: String },
    /// The spec's cancellation token was set: the fit stopped after `iterations` iterations
    /// and gives no result.
    Cancelled { iterations: usize },
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parameter { path, reason } => write!(f, "--fit {path}: {reason}"),
            Self::Data { file, reason } => write!(f, "{file}: {reason}"),
            Self::Start { test, reason } => {
                write!(f, "the model of test {test} cannot be run at the starting parameters: {reason}")
            }
            Self::Setting { name, reason } => write!(f, "{name}: {reason}"),
            Self::Cancelled { iterations } => {
                write!(
                    f,
                    "interrupted after {iterations} iteration{} of the fit",
                    if *iterations == 1 { "" } else { "s" }
                )
            }
        }
    }
}

impl std::error::Error for CalibrationError {}

/// One test to fit: its data and the configuration at its conditions.
#[derive(Debug, Clone)]
pub struct TestInput {
    /// Name in tables (the file's stem).
    pub name: String,
    pub config: DeviceConfig,
    pub measured: MeasuredRun,
}

/// What to fit and how.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSpec {
    /// Dotted paths of the parameters fitted jointly over all tests.
    pub fit: Vec<String>,
    /// Measured channels to use (column names); `None`: every channel the model has.
    pub channels: Option<Vec<String>>,
    /// Estimate a trigger offset per test (measured data always carry one).
    pub fit_trigger_offset: bool,
    /// Estimate a constant offset per channel and test.
    pub fit_channel_offsets: bool,
    /// Relative tolerance of the model runs.
    pub rtol: f64,
    /// Most Levenberg-Marquardt iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// Event windows: margin and taper in sample intervals (see [`problem`]).
    pub window_margin_samples: f64,
    pub taper_samples: f64,
    /// Relative finite-difference step in the transformed parameters.
    pub fd_step: f64,
    /// Stops the fit from outside: checked between iterations and between two steps of every
    /// model run; a fit stopped so returns [`CalibrationError::Cancelled`].
    pub cancel: Cancel,
    /// How the measured files are read (`--columns`, `--fix-units`).
    pub read: crate::io::measured::ReadOptions,
}

impl Default for CalibrationSpec {
    fn default() -> Self {
        CalibrationSpec {
            fit: Vec::new(),
            channels: None,
            fit_trigger_offset: true,
            fit_channel_offsets: true,
            rtol: 1e-9,
            max_iterations: 40,
            window_margin_samples: 3.0,
            taper_samples: 3.0,
            fd_step: 1e-5,
            cancel: Cancel::new(),
            read: Default::default(),
        }
    }
}

/// Residual statistics of one channel, in units of its noise level.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualStats {
    /// Root mean square of the weighted residuals over the weighted samples.
    pub rms_sigma: f64,
    /// Weighted mean (the part an offset would remove).
    pub bias_sigma: f64,
    /// Samples with full weight.
    pub n_used: usize,
    /// Samples with zero weight (inside an event window).
    pub n_excluded: usize,
}

/// One channel of one test in the result.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelResult {
    pub name: String,
    pub unit: String,
    pub sigma: f64,
    pub baseline_sigma: Option<f64>,
    /// The channel offset at the start and after the fit, in the channel's unit.
    pub offset_start: f64,
    pub offset: f64,
    pub offset_se: Option<f64>,
    pub before: ResidualStats,
    pub after: ResidualStats,
}

/// An event whose jump in a channel was aligned with the data.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignedEvent {
    pub event: String,
    pub channel: String,
    /// Recorder time of the measured step, s.
    pub measured_s: f64,
    /// Recorder time of the modelled event before and after the fit, s.
    pub model_before_s: Option<f64>,
    pub model_after_s: Option<f64>,
}

/// One test in the result.
#[derive(Debug, Clone, PartialEq)]
pub struct TestResult {
    pub name: String,
    pub source: String,
    pub trigger_offset_start_s: f64,
    pub trigger_offset_s: f64,
    pub trigger_offset_se_s: Option<f64>,
    pub channels: Vec<ChannelResult>,
    pub events: Vec<AlignedEvent>,
}

/// One fitted parameter in the result.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedParameter {
    pub path: String,
    pub unit: String,
    pub start: f64,
    pub value: f64,
    /// None when the data do not determine it (see [`Identifiability`]).
    pub standard_error: Option<f64>,
    pub range: String,
}

/// One iteration, for the progress line and the record.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationRecord {
    pub iteration: usize,
    /// Sum of squared residuals.
    pub cost: f64,
    /// Largest change of a parameter since the previous iteration, relative.
    pub step: f64,
    pub values: Vec<f64>,
}

/// Everything a calibration found.
#[derive(Debug, Clone)]
pub struct CalibrationResult {
    pub parameters: Vec<FittedParameter>,
    /// Correlation matrix of the fitted parameters (rows and columns as `parameters`).
    pub correlation: Vec<Vec<f64>>,
    pub tests: Vec<TestResult>,
    pub identifiability: Identifiability,
    pub iterations: Vec<IterationRecord>,
    pub cost_start: f64,
    pub cost_end: f64,
    /// Weighted residuals used (the degrees of freedom plus the fitted count).
    pub n_residuals: usize,
    pub n_fitted: usize,
    /// χ² per degree of freedom at the end: near 1 when the model explains the data to the noise.
    pub reduced_chi2: f64,
    pub termination: String,
    pub model_runs: usize,
    pub wall_time_s: f64,
    /// The configuration with the fitted values (the first test's base, without its conditions).
    pub calibrated: DeviceConfig,
    /// Curves for plots and the record: per test, per channel, the model before and after.
    pub curves_before: Evaluation,
    pub curves_after: Evaluation,
    pub problem: Problem,
    pub start_vector: Vec<f64>,
    pub final_vector: Vec<f64>,
}

/// Sets up the problem: the tests' channels and noise, the trigger offsets to start from,
/// the jumps the event windows cover, and the layout of the fit vector.
pub fn setup(base: &DeviceConfig, tests: &[TestInput], spec: &CalibrationSpec) -> Result<Problem, CalibrationError> {
    if !(spec.rtol > 0.0 && spec.rtol <= 1e-4) {
        return Err(CalibrationError::Setting {
            name: "rtol",
            reason: format!(
                "{} is outside (0, 1e-4]: a fit needs model runs far more accurate than the data",
                spec.rtol
            ),
        });
    }
    if tests.is_empty() {
        return Err(CalibrationError::Setting { name: "measured", reason: "no measured file given".to_string() });
    }
    let mut parameters = Vec::new();
    for path in &spec.fit {
        if parameters.iter().any(|p: &FitParameter| p.path == path) {
            return Err(CalibrationError::Parameter { path: path.clone(), reason: "is given twice".to_string() });
        }
        parameters.push(FitParameter::new(base, path)?);
    }
    let mut test_problems = Vec::new();
    for t in tests {
        test_problems.push(TestProblem::new(t.name.clone(), t.config.clone(), &t.measured, spec.channels.as_deref())?);
    }
    let settings = ResidualSettings {
        rtol: spec.rtol,
        window_margin_samples: spec.window_margin_samples,
        taper_samples: spec.taper_samples,
    };
    // The layout: parameters, then per test its trigger offset and channel offsets.
    let mut n_fit = parameters.len();
    for t in &mut test_problems {
        if spec.fit_trigger_offset {
            t.trigger_index = Some(n_fit);
            n_fit += 1;
        }
        for c in 0..t.channels.len() {
            if spec.fit_channel_offsets {
                t.offset_index[c] = Some(n_fit);
                n_fit += 1;
            }
        }
    }
    let mut problem = Problem { parameters, tests: test_problems, settings, n_fit, cancel: spec.cancel.clone() };
    // Per test (each runs alone): the trigger offset, noise baseline, jumps and channel offsets
    // to start from.
    let start_x = problem.start();
    for k in 0..problem.tests.len() {
        let name = problem.tests[k].name.clone();
        let cancel = &spec.cancel;
        let start_err = |reason| {
            if cancel.is_cancelled() {
                CalibrationError::Cancelled { iterations: 0 }
            } else {
                CalibrationError::Start { test: name.clone(), reason }
            }
        };
        let probe = problem.evaluate_test(k, &start_x).map_err(start_err)?;
        let t = &problem.tests[k];
        let d0 = if spec.fit_trigger_offset { initial_trigger_offset(t, &probe.model, &probe.events) } else { 0.0 };
        problem.tests[k].trigger_start_s = d0;
        // The baseline is what the recorder saw before the firing command.
        for ch in &mut problem.tests[k].channels {
            ch.noise = noise::estimate(&ch.times_s, &ch.values, -d0);
        }
        let shifted = problem.evaluate_test(k, &start_x).map_err(start_err)?;
        let t = &mut problem.tests[k];
        let search_s = 1e-3;
        t.discontinuities = problem::find_discontinuities(t, &shifted.model, &shifted.events, d0, 8.0, search_s);
        // Channel offsets start at the pre-firing difference between data and model.
        for (c, ch) in t.channels.iter().enumerate() {
            let mut diffs: Vec<f64> = ch
                .times_s
                .iter()
                .zip(&ch.values)
                .zip(&shifted.model[c])
                .filter(|((tt, _), _)| **tt + d0 < 0.0)
                .map(|((_, y), m)| y - m)
                .collect();
            if diffs.len() >= noise::MIN_BASELINE_SAMPLES {
                t.offset_start[c] = noise::median(&mut diffs);
            }
        }
    }
    Ok(problem)
}

/// A trigger offset to start from. First the modelled against the measured pressure rise
/// (the first sample above a fifth of the rise); then, where a channel jumps at E2 (the tared
/// mount load), the modelled E2 against the measured step of that sign nearest to where the
/// pressure rise puts it (within [`E2_SEARCH_S`]). The largest step of the whole record is not
/// taken for E2: another jump (ice breaking loose, a vent) can be larger.
fn initial_trigger_offset(t: &TestProblem, model: &[Vec<f64>], events: &[(EventKind, f64)]) -> f64 {
    // The model was run with the recorder's zero at the firing command (d = 0).
    let d = t.trigger_start_s;
    let onset = |times: &[f64], v: &[f64]| -> Option<f64> {
        let base = v.first().copied()?;
        let peak = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let level = base + 0.2 * (peak - base);
        v.iter().position(|x| *x > level).map(|i| times[i])
    };
    let mut from_rise = None;
    for name in ["p_gg_pa", "p_pl_pa"] {
        if let Some(c) = t.channels.iter().position(|c| c.name == name) {
            let ch = &t.channels[c];
            // The measured baseline is noisy: its median, not its first sample.
            let mut pre: Vec<f64> = ch.values.iter().take(20).copied().collect();
            let base = noise::median(&mut pre);
            let mut y = ch.values.clone();
            y[0] = base;
            if let (Some(tm), Some(ty)) = (onset(&ch.times_s, &model[c]), onset(&ch.times_s, &y)) {
                from_rise = Some(d + tm - ty);
                break;
            }
        }
    }
    if let Some(te) = problem::event_time(events, EventKind::ShearPins) {
        for (c, ch) in t.channels.iter().enumerate() {
            let m = &model[c];
            let j = ch.times_s.partition_point(|x| *x <= te - d);
            if let Some(jump) = problem::model_jump(m, j, 8.0 * ch.noise.sigma()) {
                let near = from_rise.map(|dr| (te - dr, E2_SEARCH_S));
                if let Some(i) = problem::largest_step(&ch.times_s, &ch.values, jump.signum(), near) {
                    let measured = 0.5 * (ch.times_s[i - 1] + ch.times_s[i]);
                    return te - measured;
                }
            }
        }
    }
    from_rise.unwrap_or(d)
}

/// How far from where the pressure rise puts it the measured E2 step is looked for, s: an
/// effect that delays the stroke (ice, a slow ignition) moves E2 by a few milliseconds.
pub const E2_SEARCH_S: f64 = 3e-3;

struct LmAdapter<'a> {
    problem: &'a Problem,
    spec: &'a CalibrationSpec,
    x: DVector<f64>,
    eval: Option<Evaluation>,
    /// Residuals returned for a point where the model cannot run: far worse than any real
    /// point, so the step is refused and the trust region shrinks.
    penalty: f64,
    runs: Cell<usize>,
    iterations: RefCell<Vec<IterationRecord>>,
    progress: &'a dyn Fn(&IterationRecord, &Problem),
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for LmAdapter<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x = x.clone();
        // Stopped: no more model runs; the penalty residuals refuse the step and the Jacobian
        // below ends the minimisation.
        if self.spec.cancel.is_cancelled() {
            self.eval = None;
            return;
        }
        self.eval = self.problem.evaluate(x.as_slice()).ok();
        self.runs.set(self.runs.get() + self.problem.tests.len());
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let n = self.problem.n_residuals();
        Some(match &self.eval {
            Some(e) => DVector::from_column_slice(&e.residuals),
            None => DVector::from_element(n, self.penalty),
        })
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        if self.spec.cancel.is_cancelled() {
            return None;
        }
        let eval = self.eval.as_ref()?;
        let (jac, runs) = self.problem.jacobian(self.x.as_slice(), eval, self.spec.fd_step);
        self.runs.set(self.runs.get() + runs);
        // Set while the columns ran: they may hold abandoned runs.
        if self.spec.cancel.is_cancelled() {
            return None;
        }
        let cost: f64 = eval.residuals.iter().map(|r| r * r).sum();
        let (values, _, _) = self.problem.unpack(self.x.as_slice());
        let mut its = self.iterations.borrow_mut();
        let step = its.last().map_or(0.0, |prev: &IterationRecord| {
            prev.values.iter().zip(&values).map(|(a, b)| ((b - a) / a.abs().max(1e-300)).abs()).fold(0.0, f64::max)
        });
        let record = IterationRecord { iteration: its.len(), cost, step, values };
        (self.progress)(&record, self.problem);
        its.push(record);
        if its.len() > self.spec.max_iterations {
            // The crate stops on a Jacobian it cannot use.
            return None;
        }
        Some(DMatrix::from_column_slice(self.problem.n_residuals(), self.problem.n_fit, &jac))
    }
}

/// Fits `spec.fit` to the tests. `progress` is called once per iteration.
pub fn calibrate(
    base: &DeviceConfig,
    tests: &[TestInput],
    spec: &CalibrationSpec,
    progress: &dyn Fn(&IterationRecord, &Problem),
) -> Result<CalibrationResult, CalibrationError> {
    let started = Instant::now();
    let problem = setup(base, tests, spec)?;
    let x0 = problem.start();
    let cancelled = |iterations| CalibrationError::Cancelled { iterations };
    let before = problem.evaluate(&x0).map_err(|reason| match spec.cancel.check() {
        Err(_) => cancelled(0),
        Ok(()) => CalibrationError::Start { test: problem.tests[0].name.clone(), reason },
    })?;
    let cost_start: f64 = before.residuals.iter().map(|r| r * r).sum();
    let adapter = LmAdapter {
        problem: &problem,
        spec,
        x: DVector::from_column_slice(&x0),
        eval: Some(before.clone()),
        penalty: 1e3 * (cost_start / problem.n_residuals().max(1) as f64).sqrt().max(1.0),
        runs: Cell::new(problem.tests.len() * 2),
        iterations: RefCell::new(Vec::new()),
        progress,
    };
    // The model runs carry relative errors near rtol, so no change below ~1e-8 is real.
    let lm = LevenbergMarquardt::new().with_ftol(1e-8).with_xtol(1e-8).with_gtol(1e-10).with_patience(50);
    let (adapter, report) = lm.minimize(adapter);
    let termination = format!("{:?}", report.termination);
    let x = adapter.x.as_slice().to_vec();
    let iterations = adapter.iterations.into_inner();
    if spec.cancel.is_cancelled() {
        return Err(cancelled(iterations.len()));
    }
    let mut runs = adapter.runs.get();
    let after = match adapter.eval {
        Some(e) => e,
        None => problem.evaluate(&x).map_err(|reason| match spec.cancel.check() {
            Err(_) => cancelled(iterations.len()),
            Ok(()) => CalibrationError::Start { test: problem.tests[0].name.clone(), reason },
        })?,
    };
    let cost_end: f64 = after.residuals.iter().map(|r| r * r).sum();
    // The uncertainties, from the Jacobian at the end in the parameters' own units.
    let (jac, r) = problem.jacobian(&x, &after, spec.fd_step);
    runs += r + problem.tests.len();
    spec.cancel.check().map_err(|_| cancelled(iterations.len()))?;
    let ident = identifiability::analyse(&problem, &x, &jac, &after);
    let n_residuals = after.weights.iter().flatten().flatten().filter(|w| **w > 0.0).count()
        + problem.tests.iter().map(|t| t.discontinuities.len()).sum::<usize>();
    let dof = n_residuals.saturating_sub(problem.n_fit).max(1);
    let reduced_chi2 = cost_end / dof as f64;
    let (values, triggers, offsets) = problem.unpack(&x);
    let parameters: Vec<FittedParameter> = problem
        .parameters
        .iter()
        .enumerate()
        .map(|(k, p)| FittedParameter {
            path: p.path.to_string(),
            unit: p.unit.to_string(),
            start: p.start,
            value: values[k],
            standard_error: ident.standard_error[k],
            range: p.spec.range.describe(),
        })
        .collect();
    let np = problem.parameters.len();
    let correlation = (0..np).map(|i| (0..np).map(|j| ident.correlation[i][j]).collect()).collect();
    let mut calibrated = base.clone();
    for (p, v) in problem.parameters.iter().zip(&values) {
        calibrated
            .set(p.path, *v)
            .map_err(|e| CalibrationError::Parameter { path: p.path.to_string(), reason: e.to_string() })?;
    }
    let (_, triggers_start, offsets_start) = problem.unpack(&x0);
    let tests_out = problem
        .tests
        .iter()
        .enumerate()
        .map(|(ti, t)| TestResult {
            name: t.name.clone(),
            source: tests[ti].measured.source.clone(),
            trigger_offset_start_s: triggers_start[ti],
            trigger_offset_s: triggers[ti],
            trigger_offset_se_s: t.trigger_index.and_then(|k| ident.standard_error[k]),
            channels: t
                .channels
                .iter()
                .enumerate()
                .map(|(c, ch)| ChannelResult {
                    name: ch.name.clone(),
                    unit: ch.unit.clone(),
                    sigma: ch.noise.sigma(),
                    baseline_sigma: ch.noise.baseline,
                    offset_start: offsets_start[ti][c],
                    offset: offsets[ti][c],
                    offset_se: t.offset_index[c].and_then(|k| ident.standard_error[k]),
                    before: stats(ch, &before.model[ti][c], &before.weights[ti][c], offsets_start[ti][c]),
                    after: stats(ch, &after.model[ti][c], &after.weights[ti][c], offsets[ti][c]),
                })
                .collect(),
            events: t
                .discontinuities
                .iter()
                .map(|d| AlignedEvent {
                    event: d.event.name(),
                    channel: t.channels[d.channel].name.clone(),
                    measured_s: d.measured_time_s,
                    model_before_s: problem::event_time(&before.events[ti], d.event).map(|te| te - triggers_start[ti]),
                    model_after_s: problem::event_time(&after.events[ti], d.event).map(|te| te - triggers[ti]),
                })
                .collect(),
        })
        .collect();
    Ok(CalibrationResult {
        parameters,
        correlation,
        tests: tests_out,
        identifiability: ident,
        iterations,
        cost_start,
        cost_end,
        n_residuals,
        n_fitted: problem.n_fit,
        reduced_chi2,
        termination,
        model_runs: runs,
        wall_time_s: started.elapsed().as_secs_f64(),
        calibrated,
        curves_before: before,
        curves_after: after,
        problem,
        start_vector: x0,
        final_vector: x,
    })
}

/// Residual statistics of a channel with the model `m`, weights `w` and channel offset
/// `offset`, in noise units.
fn stats(ch: &problem::ChannelData, m: &[f64], w: &[f64], offset: f64) -> ResidualStats {
    let sigma = ch.noise.sigma();
    let (mut sw, mut s1, mut s2, mut used, mut excluded) = (0.0, 0.0, 0.0, 0, 0);
    for i in 0..ch.values.len() {
        let r = (m[i] + offset - ch.values[i]) / sigma;
        sw += w[i];
        s1 += w[i] * r;
        s2 += w[i] * r * r;
        if w[i] >= 1.0 {
            used += 1;
        } else if w[i] <= 0.0 {
            excluded += 1;
        }
    }
    let sw = sw.max(f64::MIN_POSITIVE);
    ResidualStats { rms_sigma: (s2 / sw).sqrt(), bias_sigma: s1 / sw, n_used: used, n_excluded: excluded }
}
