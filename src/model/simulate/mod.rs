//! Runs one firing: integrates the model with IDA (DAE form) or CVODE (ODE form), stops at
//! every event to change phase and restart with consistent initial conditions, locates the
//! peaks on the dense output, checks the mass and energy balances at every step and, when asked,
//! records the curves.
//!
//! - [`simulate`]: a run with its curves (a uniform grid and every solver step), for archives
//!   and figures;
//! - [`simulate_metrics`]: the same run without any time series (events, peaks, exit velocity,
//!   balances, solver work): the path sweeps, fitting and Monte Carlo use.
//!
//! Every run says how it ended ([`RunOutcome`]): at its terminal event, or cut short by the
//! end time or the wall-clock limit with the events it did not reach; and whether its balances
//! stayed within [`balance_bound`] of the tolerance asked.
//!
//! The parts: `engine` (the two formulations behind one interface), `peaks` (maxima on the
//! dense output), `recording` (the channels and the output grid), `balances` (initial state,
//! mass and energy, and their bound).

mod balances;
mod engine;
mod peaks;
mod recording;
pub mod sensitivity;

use std::fmt;
use std::sync::Arc;
use std::time::Instant;

use crate::config::Device;
use crate::solver::{
    AbsTol, Cvode, Ida, Integrator, LinearSolverKind, Outcome, RootDirection, SolverError, SolverOptions, Stats,
    VariableKind,
};

use super::assembly::{algebraic_from_state, evaluate, Evaluation};
use super::events::{apply, root, EventKind};
use super::forms::{DaeForm, OdeForm};
use super::params::ModelParams;
use super::phase::{Event, Phase, EVENTS};
use super::state::*;

pub use balances::{balance_bound, balances, initial_state, BALANCE_BOUND_FACTOR, BALANCE_BOUND_FLOOR};
pub use peaks::Peak;
pub use recording::{ChannelSpec, Recording, TracePoint, CHANNELS, DT_FLIGHT_DEFAULT_S, MAX_GRID_POINTS};

use engine::{consistent_dae_start, full_from_diff, Engine, FullState, Layout, ModelForm, SolverEngine, SolverForm};
use peaks::PeakLocator;
use recording::Recorder;

/// The dense solver of both formulations' Newton iterations: the Rust LU gives SUNDIALS' dense
/// results to the bit at a fraction of its cost (`pdd bench`'s unit costs compare the two).
pub const NEWTON_LINEAR_SOLVER: LinearSolverKind = LinearSolverKind::Dense;

/// Which formulation integrates the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Index-1 DAE on IDA (the reference).
    Ida,
    /// Explicit ODE on CVODE (BDF, Newton, dense): the independent cross-check.
    Cvode,
}

impl Formulation {
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Ida => "ida",
            Formulation::Cvode => "cvode",
        }
    }
}

/// How to run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    pub formulation: Formulation,
    pub rtol: f64,
    /// Absolute tolerances are this times each state's typical magnitude (see [`STATES`]).
    pub atol_scale: f64,
    /// Spacing of the output grid through the interior ballistics (from the firing command to
    /// E4), s.
    pub dt_output_s: f64,
    /// Spacing of the output grid after E4, in the pack's flight (`stop_at_e4` false), s: the
    /// flight is slow beside the ballistics, and the fine spacing would hold a million points
    /// per 10 s of flight.
    pub dt_flight_s: f64,
    /// End of the run, s (default: the device's numerics.t_max).
    pub t_end_s: Option<f64>,
    pub max_steps: i64,
    /// End the run at E4 vent complete (the thesis' terminal event); false follows the pack's
    /// flight to E5 / E6 or the end time.
    pub stop_at_e4: bool,
    /// Locate the maxima of the summary's curves on the dense output. Off only to time the
    /// solve alone (`pdd bench`); the peaks are then those of the solver's step ends.
    pub locate_peaks: bool,
    /// Record the curves ([`simulate`] fills `grid` and `steps`); false leaves them empty and
    /// costs nothing beyond the metrics (a run whose curves nobody keeps).
    pub record: bool,
    /// Wall-clock limit, s: when it has passed, the run stops after the step in progress with
    /// the outcome [`RunOutcome::TimeLimit`], keeping what it has computed.
    pub time_limit_s: Option<f64>,
    /// Give the integrator the root function of every event, also of those that cannot happen
    /// in the phase (constant, never crossing). Off, it has only the phase's events
    /// ([`ActiveEvents`](super::events::ActiveEvents)), which gives the same results in less
    /// time; on only to show that.
    pub every_root_function: bool,
    /// Stops the run between two solver steps once set, with [`SimError::Cancelled`] (a run
    /// abandoned has no result). None: nothing outside can stop it.
    pub cancel: Option<crate::cancel::Cancel>,
}

impl RunOptions {
    pub fn new(formulation: Formulation, rtol: f64) -> Self {
        RunOptions {
            formulation,
            rtol,
            atol_scale: rtol,
            dt_output_s: 1e-5,
            dt_flight_s: DT_FLIGHT_DEFAULT_S,
            t_end_s: None,
            max_steps: 200_000,
            stop_at_e4: true,
            locate_peaks: true,
            record: true,
            time_limit_s: None,
            every_root_function: false,
            cancel: None,
        }
    }
}

/// A failure of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// The device cannot be modelled (e.g. a grain geometry the grain model rejects).
    Device(String),
    /// The initial state is outside the model's domain.
    InitialState(String),
    /// A state the integrator accepted is outside the model's domain (e.g. the covolume fills
    /// a volume at an event); `t_s` is the simulated time.
    OutOfDomain { t_s: f64, message: String },
    /// The solver failed; the message says at which time and in which phase.
    Solver { error: Box<SolverError>, phase: String },
    /// Invalid run options.
    Options(String),
    /// The run's cancellation token ([`RunOptions::cancel`]) was set before it ended.
    Cancelled,
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Device(m) => write!(f, "device: {m}"),
            SimError::InitialState(m) => write!(f, "initial state: {m}"),
            SimError::OutOfDomain { t_s, message } => {
                write!(f, "the model left its domain at t = {t_s:.9e} s: {message}")
            }
            SimError::Solver { error, phase } => write!(f, "{error} (phase: {phase})"),
            SimError::Options(m) => write!(f, "run options: {m}"),
            SimError::Cancelled => write!(f, "interrupted"),
        }
    }
}

impl std::error::Error for SimError {}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunOutcome {
    /// The terminal event ended the run: E4 vent complete, E6 ground (a flight followed to the
    /// ground), or the closed bomb's tank settled.
    Terminal(EventKind),
    /// A flight (`stop_at_e4` false) followed past E4 up to the end time the run was given.
    FlightToEndTime { t_end_s: f64 },
    /// The end time came before the terminal event: not a normal finish. `missing` are the
    /// events of the test kind's sequence the run did not reach.
    EndTime { t_end_s: f64, missing: Vec<EventKind> },
    /// The wall-clock limit stopped the run at the simulated time `t_s`.
    TimeLimit { limit_s: f64, t_s: f64, missing: Vec<EventKind> },
}

impl RunOutcome {
    /// True when the run finished normally (its terminal event, or a flight to its end time).
    pub fn complete(&self) -> bool {
        matches!(self, RunOutcome::Terminal(_) | RunOutcome::FlightToEndTime { .. })
    }

    /// The outcome's name in the JSON summary and the archive.
    pub fn kind_name(&self) -> &'static str {
        match self {
            RunOutcome::Terminal(_) => "terminal_event",
            RunOutcome::FlightToEndTime { .. } => "flight_to_end_time",
            RunOutcome::EndTime { .. } => "end_time",
            RunOutcome::TimeLimit { .. } => "time_limit",
        }
    }

    /// The events of the test kind's sequence the run did not reach.
    pub fn missing(&self) -> &[EventKind] {
        match self {
            RunOutcome::EndTime { missing, .. } | RunOutcome::TimeLimit { missing, .. } => missing,
            _ => &[],
        }
    }

    /// How the run ended, in words.
    pub fn reason(&self) -> String {
        let names = |missing: &[EventKind]| missing.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ");
        match self {
            RunOutcome::Terminal(kind) => format!("reached {}", kind.name()),
            RunOutcome::FlightToEndTime { t_end_s } => {
                format!("followed the flight past E4 to the end time {t_end_s} s")
            }
            RunOutcome::EndTime { t_end_s, missing } => {
                format!("the end time {t_end_s} s came before {}", names(missing))
            }
            RunOutcome::TimeLimit { limit_s, t_s, missing } => {
                let before = if missing.is_empty() { String::new() } else { format!(", before {}", names(missing)) };
                format!("the wall-clock limit of {limit_s} s stopped the run at t = {t_s:.6e} s{before}")
            }
        }
    }
}

/// The events a run of this device must reach, in order: E1 to E4, or for a closed bomb the
/// burst, the grain burnout and the settled tank.
fn expected_events(params: &ModelParams) -> &'static [EventKind] {
    if params.closed_bomb {
        &[EventKind::BurstDisk, EventKind::GrainBurnout, EventKind::TankSettled]
    } else {
        &[EventKind::BurstDisk, EventKind::ShearPins, EventKind::StrokeEnd, EventKind::VentComplete]
    }
}

/// One event of a run with the full state at its time (before the event changes it).
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecord {
    pub kind: EventKind,
    pub time_s: f64,
    pub state: Vec<f64>,
}

impl EventRecord {
    /// The name the outputs give the event (derived from its kind).
    pub fn name(&self) -> String {
        self.kind.name()
    }
}

/// Key metrics of a run (the summary of `pdd run`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    pub p_gg_max: Peak,
    pub p_pl_max: Peak,
    /// Peak reaction force, kinematic form (sum of m a of the ejected bodies).
    pub force_max: Peak,
    /// Peak reaction force, pressure form ((p_pl - p_env) A_bore less friction and pin load).
    pub force_pressure_max: Peak,
    /// Peak gas temperature in the gas generator and in the plenum (closed bomb: tank), K.
    pub t_gg_max: Peak,
    pub t_pl_max: Peak,
    /// Pack velocity as it leaves the tube, m/s.
    pub v_exit_m_s: Option<f64>,
    /// Pack compression when the shear pins break, m.
    pub compression_at_break_m: Option<f64>,
    /// Largest relative mass-balance residual over the run.
    pub mass_residual: f64,
    /// Largest relative energy-balance residual over the run.
    pub energy_residual: f64,
    /// Plenum (closed bomb: tank) pressure at the end of the run, Pa.
    pub p_pl_end_pa: f64,
}

/// What every run produces, with or without curves.
#[derive(Debug, Clone)]
pub struct RunMetrics {
    pub events: Vec<EventRecord>,
    pub summary: Summary,
    /// Solver work summed over the restarts after events.
    pub stats: Stats,
    /// Restarts after events.
    pub reinits: usize,
    /// Golden-section searches the peak location ran.
    pub peak_searches: usize,
    pub t_final_s: f64,
    pub outcome: RunOutcome,
}

impl RunMetrics {
    /// Time of the first event of this kind.
    pub fn event_time(&self, kind: EventKind) -> Option<f64> {
        event_time(&self.events, kind)
    }
    /// Time of the first event with the thesis' code `code` (1 for E1, ...).
    pub fn thesis_event_time(&self, code: u8) -> Option<f64> {
        thesis_event_time(&self.events, code)
    }
}

/// Everything a run produces.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub options: RunOptions,
    pub grid: Recording,
    pub steps: Recording,
    pub events: Vec<EventRecord>,
    pub summary: Summary,
    pub stats: Stats,
    pub reinits: usize,
    pub t_final_s: f64,
    pub outcome: RunOutcome,
    pub params: Arc<ModelParams>,
}

impl RunResult {
    fn new(options: &RunOptions, recorder: Recorder, metrics: RunMetrics, params: Arc<ModelParams>) -> Self {
        RunResult {
            options: options.clone(),
            grid: recorder.grid,
            steps: recorder.steps,
            events: metrics.events,
            summary: metrics.summary,
            stats: metrics.stats,
            reinits: metrics.reinits,
            t_final_s: metrics.t_final_s,
            outcome: metrics.outcome,
            params,
        }
    }
    /// The largest balance residual this run may have (see [`balance_bound`]).
    pub fn balance_bound(&self) -> f64 {
        balance_bound(self.options.rtol, self.options.atol_scale)
    }
    /// Both balance residuals are within [`RunResult::balance_bound`] (a NaN residual is not).
    pub fn balances_within_bound(&self) -> bool {
        let bound = self.balance_bound();
        self.summary.mass_residual <= bound && self.summary.energy_residual <= bound
    }
    /// Time of the first event of this kind.
    pub fn event_time(&self, kind: EventKind) -> Option<f64> {
        event_time(&self.events, kind)
    }
    /// Time of the first event with the thesis' code `code` (1 for E1, ...).
    pub fn thesis_event_time(&self, code: u8) -> Option<f64> {
        thesis_event_time(&self.events, code)
    }
}

fn event_time(events: &[EventRecord], kind: EventKind) -> Option<f64> {
    events.iter().find(|e| e.kind == kind).map(|e| e.time_s)
}

fn thesis_event_time(events: &[EventRecord], code: u8) -> Option<f64> {
    events.iter().find(|e| e.kind.thesis_code() == Some(code)).map(|e| e.time_s)
}

fn describe_phase(ph: &Phase) -> String {
    format!(
        "burst disk {:?}, pins {}, rings {}, {}, grain {:?}, initiators {:?}, piston {:?}, pack {:?}",
        ph.burst,
        if ph.pins_broken { "broken" } else { "intact" },
        ph.rings,
        if ph.venting { "venting" } else { "in stroke" },
        ph.grain,
        ph.initiator,
        ph.piston_slide,
        ph.pack_slide
    )
}

/// Runs a firing of `device` and records its curves (unless `options.record` is false).
pub fn simulate(device: &Device, options: &RunOptions) -> Result<RunResult, SimError> {
    let setup = Setup::new(device, options)?;
    if options.record && !options.stop_at_e4 {
        // The flight grid's size is known before the run: refuse it now rather than at the end.
        let points = setup.t_end_s / options.dt_flight_s;
        if points > MAX_GRID_POINTS as f64 {
            return Err(SimError::Options(format!(
                "the flight grid (dt_flight = {:e} s to the end time {} s) would hold {points:.3e} points, more than {MAX_GRID_POINTS}; choose a larger dt_flight or an earlier end time",
                options.dt_flight_s, setup.t_end_s
            )));
        }
    }
    let mut recorder = Recorder::new(options.dt_output_s, options.dt_flight_s, setup.t_end_s);
    let metrics = setup.run(options.record.then_some(&mut recorder))?;
    Ok(RunResult::new(options, recorder, metrics, setup.params))
}

/// Runs a firing of `device` without recording any curve: events, peaks, exit velocity,
/// balances and solver work only. `options.dt_output_s` is not used.
pub fn simulate_metrics(device: &Device, options: &RunOptions) -> Result<RunMetrics, SimError> {
    Setup::new(device, options)?.run(None)
}

/// Runs a firing of `device` and records its curves at the given times only (the sample
/// times of a measured firing; sorted, not decreasing, none negative), exactly from the dense
/// output: `grid` holds the points up to the end of the run, `steps` stays empty. A time
/// that coincides with an event is recorded before the event acts.
pub fn simulate_at(device: &Device, options: &RunOptions, times_s: &[f64]) -> Result<RunResult, SimError> {
    if let Some(bad) = times_s.windows(2).find(|w| w[1].is_nan() || w[1] < w[0]) {
        return Err(SimError::Options(format!("sample times must not decrease: {:e} s after {:e} s", bad[1], bad[0])));
    }
    if let Some(&first) = times_s.first() {
        if first.is_nan() || first < 0.0 {
            return Err(SimError::Options(format!("sample time {first:e} s is before the firing command (t = 0)")));
        }
    }
    let setup = Setup::new(device, options)?;
    let mut recorder = Recorder::at_times(times_s.to_vec(), setup.t_end_s);
    let metrics = setup.run(Some(&mut recorder))?;
    Ok(RunResult::new(options, recorder, metrics, setup.params))
}

/// The phase and full state at every solver step of a run (the states a Jacobian check or a
/// cost measurement evaluates the model at). No curves are recorded.
pub fn trace_states(device: &Device, options: &RunOptions) -> Result<Vec<TracePoint>, SimError> {
    let setup = Setup::new(device, options)?;
    let mut recorder = Recorder::new(setup.t_end_s, setup.t_end_s, setup.t_end_s);
    recorder.trace = Some(Vec::new());
    setup.run(Some(&mut recorder))?;
    Ok(recorder.trace.unwrap_or_default())
}

/// A validated run: options checked, model constants derived.
struct Setup<'a> {
    options: &'a RunOptions,
    params: Arc<ModelParams>,
    t_end_s: f64,
}

impl<'a> Setup<'a> {
    fn new(device: &Device, options: &'a RunOptions) -> Result<Self, SimError> {
        // The tolerances take the ranges of the file's numerics.rtol and numerics.atol.
        for (name, path, v) in [("rtol", "numerics.rtol", options.rtol), ("atol", "numerics.atol", options.atol_scale)]
        {
            if let Some(range) = crate::config::spec(path).map(|s| s.range) {
                if !range.contains(v) {
                    return Err(SimError::Options(format!(
                        "{name} = {v} is out of range (allowed: {}, as {path})",
                        range.describe()
                    )));
                }
            }
        }
        for (name, v) in
            [("output step dt", options.dt_output_s), ("flight output step dt_flight", options.dt_flight_s)]
        {
            if !(v > 0.0 && v.is_finite()) {
                return Err(SimError::Options(format!("{name} = {v} s must be > 0")));
            }
        }
        if let Some(limit) = options.time_limit_s {
            if !(limit > 0.0 && limit.is_finite()) {
                return Err(SimError::Options(format!("wall-clock limit {limit} s must be > 0")));
            }
        }
        let params = Arc::new(ModelParams::new(device).map_err(SimError::Device)?);
        let t_end_s = options.t_end_s.unwrap_or(device.numerics.t_max_s);
        if !(t_end_s > 0.0 && t_end_s.is_finite()) {
            return Err(SimError::Options(format!("end time {t_end_s} s must be > 0")));
        }
        Ok(Setup { options, params, t_end_s })
    }

    fn run(&self, recorder: Option<&mut Recorder>) -> Result<RunMetrics, SimError> {
        let params = self.params.as_ref();
        let phase = params.initial_phase();
        let x0 = initial_state(params);
        let layout = Layout::new(
            params,
            match self.options.formulation {
                Formulation::Ida => N_DAE,
                Formulation::Cvode => N_DIFF,
            },
        );
        let n = layout.len();
        let mut atol = [0.0; N_DAE];
        layout.compact(&abs_tolerances(self.options.atol_scale, N_DAE), &mut atol);
        let mut solver_options = SolverOptions::new(self.options.rtol, AbsTol::Vector(atol[..n].to_vec()));
        solver_options.max_steps = self.options.max_steps;
        solver_options.max_step = Some((self.t_end_s / 50.0).max(1e-6));
        solver_options.linear_solver = NEWTON_LINEAR_SOLVER;
        let t_first = self.first_output_time();
        let err = |e: SolverError| SimError::Solver { error: Box::new(e), phase: describe_phase(&phase) };
        let (mut y_solver, mut yp_solver) = ([0.0; N_DAE], [0.0; N_DAE]);
        match self.options.formulation {
            Formulation::Ida => {
                let (y0, yp0) =
                    consistent_dae_start(params, &phase, 0.0, &x0).map_err(|e| SimError::InitialState(e.0))?;
                layout.compact(&y0, &mut y_solver);
                layout.compact(&yp0, &mut yp_solver);
                let form = SolverForm::new(
                    DaeForm { params: self.params.clone(), phase },
                    layout,
                    self.options.every_root_function,
                );
                let directions = form.root_directions();
                let mut ida = Ida::new(form, 0.0, &y_solver[..n], &yp_solver[..n], &solver_options).map_err(err)?;
                let mut kinds = [VariableKind::Differential; N_DAE];
                kinds[N_DIFF..].fill(VariableKind::Algebraic);
                let mut solver_kinds = [VariableKind::Differential; N_DAE];
                layout.compact(&kinds, &mut solver_kinds);
                ida.set_variable_kinds(&solver_kinds[..n]).map_err(err)?;
                ida.set_roots(&directions).map_err(err)?;
                ida.set_stop_time(self.t_end_s).map_err(err)?;
                ida.make_consistent(t_first).map_err(err)?;
                let engine = SolverEngine::new(ida);
                EventLoop::new(self, engine).run(recorder)
            }
            Formulation::Cvode => {
                layout.compact(&x0, &mut y_solver);
                let form = SolverForm::new(
                    OdeForm { params: self.params.clone(), phase },
                    layout,
                    self.options.every_root_function,
                );
                let directions = form.root_directions();
                let mut cvode = Cvode::new(form, 0.0, &y_solver[..n], &solver_options).map_err(err)?;
                cvode.set_roots(&directions).map_err(err)?;
                cvode.set_stop_time(self.t_end_s).map_err(err)?;
                let engine = SolverEngine::new(cvode);
                EventLoop::new(self, engine).run(recorder)
            }
        }
    }

    fn first_output_time(&self) -> f64 {
        self.options.dt_output_s.min(self.t_end_s)
    }
}

/// The state of a run between solver steps.
struct EventLoop<'s, 'a, E: Engine> {
    setup: &'s Setup<'a>,
    engine: E,
    events: Vec<EventRecord>,
    summary: Summary,
    peaks: PeakLocator,
    stats: Stats,
    reinits: usize,
    mass0_kg: f64,
    /// The state at the current time, and a buffer for the dense output.
    y: FullState,
    y_dense: FullState,
}

impl<'s, 'a, E: Engine> EventLoop<'s, 'a, E> {
    fn new(setup: &'s Setup<'a>, engine: E) -> Self {
        EventLoop {
            setup,
            engine,
            events: Vec::new(),
            summary: Summary::default(),
            peaks: PeakLocator::new(),
            stats: Stats::default(),
            reinits: 0,
            mass0_kg: setup.params.initial_total_mass_kg(),
            y: [0.0; N_DAE],
            y_dense: [0.0; N_DAE],
        }
    }

    fn run(mut self, mut recorder: Option<&mut Recorder>) -> Result<RunMetrics, SimError> {
        let started = Instant::now();
        let params = self.setup.params.clone();
        let params = params.as_ref();
        let options = self.setup.options;
        let t_end = self.setup.t_end_s;
        let initial = |e: super::assembly::OutOfDomain| SimError::InitialState(e.0);

        // Record t = 0 and settle thresholds already met at the start.
        self.engine.state_into(&mut self.y).map_err(initial)?;
        let ev0 = self.engine.evaluate(0.0, &self.y).map_err(initial)?;
        if let Some(rec) = recorder.as_deref_mut().filter(|rec| rec.keeps_steps()) {
            rec.steps.push(0.0, &ev0, &self.y);
        }
        self.peaks.observe(0.0, peaks::curve_values(&ev0));
        self.summary.p_pl_end_pa = ev0.p_pl_pa;
        let mut phase = self.engine.phase();
        let mut y = self.y;
        // A terminal event at the start cannot happen with a validated device.
        settle(params, &mut phase, 0.0, &mut y, &mut self.events, &mut self.summary, &mut Vec::new())?;
        if phase != self.engine.phase() {
            self.restart(phase, 0.0, &y, self.setup.first_output_time())?;
        }
        let mut t_prev = 0.0;
        let mut terminal = false;
        let mut timed_out = false;
        loop {
            let outcome = self.engine.step(t_end).map_err(|e| self.solver_err(e))?;
            let t = self.engine.t();
            if let Some(rec) = recorder.as_deref_mut() {
                self.record_grid(rec, t)?;
            }
            self.engine.state_into(&mut self.y).map_err(|e| domain(t, e))?;
            // The curves' maxima need the pressures and forces only (the root functions'
            // evaluation at this state, kept by the form); the whole evaluation is made where a
            // step is recorded or an event fires.
            let curves = self.engine.curve_values(t, &self.y).map_err(|e| domain(t, e))?;
            if options.locate_peaks {
                self.peaks.step(&mut self.engine, t_prev, t, curves)?;
            } else {
                self.peaks.observe(t, curves);
            }
            if let Some(rec) = recorder.as_deref_mut().filter(|rec| rec.keeps_steps()) {
                let ev = self.engine.evaluate(t, &self.y).map_err(|e| domain(t, e))?;
                rec.steps.push(t, &ev, &self.y);
                if let Some(trace) = rec.trace.as_mut() {
                    trace.push(TracePoint { time_s: t, phase: self.engine.phase(), state: self.y.to_vec() });
                }
            }
            self.check_balances(params, t);
            self.summary.p_pl_end_pa = curves[peaks::CURVE_P_PL];
            t_prev = t;
            if let Outcome::Root(info) = outcome {
                let ev = self.engine.evaluate(t, &self.y).map_err(|e| domain(t, e))?;
                let mut ph = self.engine.phase();
                // IDA's algebraic states at a root are interpolated; the event records the
                // pressures and temperatures of the conserved states exactly.
                let mut y_ev = [0.0; N_DAE];
                full_from_diff(params, &ph, t, &self.y[..N_DIFF], &mut y_ev).map_err(|e| domain(t, e))?;
                let mut fired = Vec::new();
                for (slot, flag) in info.iter().enumerate() {
                    if *flag != 0 {
                        let event = self.engine.root_event(slot);
                        terminal |=
                            fire(params, &mut ph, event, t, &mut y_ev, &ev, &mut self.events, &mut self.summary);
                        fired.push(event);
                    }
                }
                terminal |= settle(params, &mut ph, t, &mut y_ev, &mut self.events, &mut self.summary, &mut fired)?;
                terminal |= options.stop_at_e4 && ph.vent_complete;
                if ph.vent_complete {
                    // Past the interior ballistics: the flight's coarser grid.
                    if let Some(rec) = recorder.as_deref_mut() {
                        rec.start_flight();
                    }
                }
                if terminal || t >= t_end {
                    break;
                }
                self.restart(ph, t, &y_ev, (t + options.dt_output_s).min(t_end))?;
                // The curves just after the event, in the new phase (a force jumps at E2).
                self.engine.state_into(&mut self.y).map_err(|e| domain(t, e))?;
                let after = self.engine.curve_values(t, &self.y).map_err(|e| domain(t, e))?;
                self.peaks.observe(t, after);
            } else if t >= t_end {
                break;
            }
            if options.time_limit_s.is_some_and(|limit| started.elapsed().as_secs_f64() > limit) {
                timed_out = true;
                break;
            }
            // One relaxed load a step: nothing beside a step's residuals and LU.
            if options.cancel.as_ref().is_some_and(crate::cancel::Cancel::is_cancelled) {
                return Err(SimError::Cancelled);
            }
        }
        let t_final_s = self.engine.t();
        let missing: Vec<EventKind> = expected_events(params)
            .iter()
            .copied()
            .filter(|kind| !self.events.iter().any(|e| e.kind == *kind))
            .collect();
        let outcome = if terminal {
            let ended_by = [EventKind::Ground, EventKind::TankSettled, EventKind::VentComplete]
                .into_iter()
                .find(|kind| self.events.iter().any(|e| e.kind == *kind))
                .unwrap_or(EventKind::VentComplete);
            RunOutcome::Terminal(ended_by)
        } else if timed_out {
            RunOutcome::TimeLimit { limit_s: options.time_limit_s.unwrap_or(0.0), t_s: t_final_s, missing }
        } else if missing.is_empty() && !options.stop_at_e4 {
            RunOutcome::FlightToEndTime { t_end_s: t_end }
        } else {
            RunOutcome::EndTime { t_end_s: t_end, missing }
        };
        self.stats.accumulate(&self.engine.stats());
        [
            self.summary.p_gg_max,
            self.summary.p_pl_max,
            self.summary.force_max,
            self.summary.force_pressure_max,
            self.summary.t_gg_max,
            self.summary.t_pl_max,
        ] = self.peaks.peaks;
        Ok(RunMetrics {
            events: self.events,
            summary: self.summary,
            stats: self.stats,
            reinits: self.reinits,
            peak_searches: self.peaks.searches,
            t_final_s,
            outcome,
        })
    }

    fn solver_err(&self, e: SolverError) -> SimError {
        SimError::Solver { error: Box::new(e), phase: describe_phase(&self.engine.phase()) }
    }

    /// Restarts after an event. IDAReInit and CVodeReInit reset SUNDIALS' counters: the work
    /// so far is summed first.
    fn restart(&mut self, ph: Phase, t: f64, y: &FullState, t_next: f64) -> Result<(), SimError> {
        self.stats.accumulate(&self.engine.stats());
        self.engine.restart(ph, t, y, t_next)?;
        self.reinits += 1;
        Ok(())
    }

    /// Output grid points inside the step just taken, from the dense output.
    fn record_grid(&mut self, rec: &mut Recorder, t: f64) -> Result<(), SimError> {
        while let Some(tg) = rec.next_time_until(t) {
            // The flight grid was bounded before the run; the fine one ends at E4, unknown then.
            if !rec.in_flight() && rec.grid.len() >= MAX_GRID_POINTS {
                return Err(SimError::Options(format!(
                    "the output grid (dt = {:e} s) passed {MAX_GRID_POINTS} points at t = {t:e} s, before E4; choose a larger dt",
                    rec.dt_s
                )));
            }
            if tg == t {
                self.engine.state_into(&mut self.y_dense).map_err(|e| domain(tg, e))?;
            } else {
                self.engine.state_at_into(tg, &mut self.y_dense)?;
            }
            let ev = self.engine.evaluate(tg, &self.y_dense).map_err(|e| domain(tg, e))?;
            rec.grid.push(tg, &ev, &self.y_dense);
            rec.advance();
        }
        Ok(())
    }

    fn check_balances(&mut self, params: &ModelParams, t: f64) {
        let (mass, accounted, supplied) = balances(params, &self.engine.phase(), t, &self.y);
        let s = &mut self.summary;
        s.mass_residual = s.mass_residual.max((mass - self.mass0_kg).abs() / self.mass0_kg);
        s.energy_residual = s.energy_residual.max((accounted - supplied).abs() / supplied);
    }
}

fn domain(t: f64, e: super::assembly::OutOfDomain) -> SimError {
    SimError::OutOfDomain { t_s: t, message: e.0 }
}

/// Applies one event and records it; returns true when the run ends.
#[allow(clippy::too_many_arguments)]
pub(super) fn fire(
    params: &ModelParams,
    ph: &mut Phase,
    event: Event,
    t: f64,
    y: &mut [f64],
    ev: &Evaluation,
    events: &mut Vec<EventRecord>,
    summary: &mut Summary,
) -> bool {
    let before = *ph;
    let state = y.to_vec();
    let terminal = apply(params, ph, event, t, y, ev);
    match event {
        Event::PackOut => summary.v_exit_m_s = Some(state[V_PACK]),
        Event::ShearPins => summary.compression_at_break_m = Some(ph.x_break_m),
        _ => {}
    }
    events.push(EventRecord { kind: EventKind::of(event, &before, ph), time_s: t, state });
    terminal
}

/// Root values this close to zero sit on their threshold: round-off decides their sign (p_pl(0)
/// = 600.0000000000001 Pa against P_op = 600 Pa), so the direction the state is about to move
/// decides instead. The root functions are of order one where they matter (relative pressures,
/// forces in kN, positions in m, velocities in m/s, times in s).
const ON_THRESHOLD: f64 = 1e-12;

/// The short step along the rates that tells where a state on a threshold is going, s: a
/// relative rate of 1 %/s moves a root by 1e-12 in it, far beyond round-off, while no other
/// threshold is reached.
const DIRECTION_STEP_S: f64 = 1e-10;

/// Whether `event` is due at (t, x): its threshold is passed in the event's direction, or the
/// state sits on it (within [`ON_THRESHOLD`]) and its rates carry it across.
fn is_due(params: &ModelParams, ph: &Phase, event: Event, t: f64, x: &[f64], ev: &Evaluation) -> bool {
    let Some(g) = root(params, ph, event, t, x, ev) else {
        return false;
    };
    let sign = match event.direction() {
        RootDirection::Falling => -1.0,
        _ => 1.0,
    };
    if g.abs() > ON_THRESHOLD {
        return sign * g > 0.0;
    }
    // On the threshold: the sign of the root's time derivative, from one short explicit step
    // with the rates of this evaluation (the phase's own equations).
    let h = DIRECTION_STEP_S;
    let mut ahead = [0.0; N_DIFF];
    for (a, (xi, ri)) in ahead.iter_mut().zip(x.iter().zip(&ev.rates)) {
        *a = xi + h * ri;
    }
    let Ok(z) = algebraic_from_state(params, ph, t + h, &ahead) else {
        return false;
    };
    let Ok(ev_ahead) = evaluate(params, ph, t + h, &ahead, &z) else {
        return false;
    };
    root(params, ph, event, t + h, &ahead, &ev_ahead).is_some_and(|g_ahead| sign * (g_ahead - g) > ON_THRESHOLD)
}

/// Fires every event whose threshold is already past after the events just applied (several
/// thresholds crossed at the same instant fire together instead of one being missed), and every
/// event whose threshold the state sits on and is about to cross ([`is_due`]): at t = 0 and at
/// an event, a threshold met exactly is decided by the direction of motion, not by the last
/// bit. An event fires at most once per instant, so toggles (contact, ignition) cannot chatter
/// on round-off.
pub(super) fn settle(
    params: &ModelParams,
    ph: &mut Phase,
    t: f64,
    y: &mut FullState,
    events: &mut Vec<EventRecord>,
    summary: &mut Summary,
    fired: &mut Vec<Event>,
) -> Result<bool, SimError> {
    let mut terminal = false;
    for _ in 0..4 * EVENTS.len() {
        let z = algebraic_from_state(params, ph, t, &y[..N_DIFF]).map_err(|e| domain(t, e))?;
        let ev = evaluate(params, ph, t, &y[..N_DIFF], &z).map_err(|e| domain(t, e))?;
        let due =
            EVENTS.iter().find(|event| !fired.contains(event) && is_due(params, ph, **event, t, &y[..N_DIFF], &ev));
        match due {
            Some(event) => {
                terminal |= fire(params, ph, *event, t, y, &ev, events, summary);
                fired.push(*event);
            }
            None => return Ok(terminal),
        }
    }
    Ok(terminal)
}
