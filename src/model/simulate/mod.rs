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
//! The parts: `engine` (the two formulations behind one interface), `peaks` (maxima on the
//! dense output), `recording` (the channels), `balances` (initial state, mass and energy).

mod balances;
mod engine;
mod peaks;
mod recording;

use std::fmt;
use std::sync::Arc;

use crate::config::Device;
use crate::solver::{
    AbsTol, Cvode, Ida, Integrator, LinearSolverKind, Outcome, RootDirection, SolverError, SolverOptions, Stats,
    VariableKind,
};

use super::assembly::{evaluate, Evaluation};
use super::events::{apply, root, EventKind};
use super::forms::{DaeForm, OdeForm};
use super::params::ModelParams;
use super::phase::{Event, Phase, EVENTS};
use super::state::*;

pub use balances::{balances, initial_state};
pub use peaks::Peak;
pub use recording::{ChannelSpec, Recording, TracePoint, CHANNELS, MAX_GRID_POINTS};

use engine::{consistent_dae_start, full_from_diff, Engine, FullState, SolverEngine};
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
    /// Spacing of the uniform output grid, s.
    pub dt_output_s: f64,
    /// End of the run, s (default: the device's numerics.t_max).
    pub t_end_s: Option<f64>,
    pub max_steps: i64,
    /// End the run at E4 vent complete (the thesis' terminal event); false follows the pack's
    /// flight to E5 / E6 or the end time.
    pub stop_at_e4: bool,
    /// Locate the maxima of the summary's curves on the dense output. Off only to time the
    /// solve alone (`pdd bench`); the peaks are then those of the solver's step ends.
    pub locate_peaks: bool,
}

impl RunOptions {
    pub fn new(formulation: Formulation, rtol: f64) -> Self {
        RunOptions {
            formulation,
            rtol,
            atol_scale: rtol,
            dt_output_s: 1e-5,
            t_end_s: None,
            max_steps: 200_000,
            stop_at_e4: true,
            locate_peaks: true,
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
        }
    }
}

impl std::error::Error for SimError {}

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
    /// Pack velocity as it leaves the tube, m/s.
    pub v_exit_m_s: Option<f64>,
    /// Pack compression when the shear pins break, m.
    pub compression_at_break_m: Option<f64>,
    /// Largest relative mass-balance residual over the run.
    pub mass_residual: f64,
    /// Largest relative energy-balance residual over the run.
    pub energy_residual: f64,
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
    pub params: Arc<ModelParams>,
}

impl RunResult {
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

/// Runs a firing of `device` and records its curves.
pub fn simulate(device: &Device, options: &RunOptions) -> Result<RunResult, SimError> {
    let setup = Setup::new(device, options)?;
    let mut recorder = Recorder::new(options.dt_output_s, setup.t_end_s);
    let metrics = setup.run(Some(&mut recorder))?;
    Ok(RunResult {
        options: options.clone(),
        grid: recorder.grid,
        steps: recorder.steps,
        events: metrics.events,
        summary: metrics.summary,
        stats: metrics.stats,
        reinits: metrics.reinits,
        t_final_s: metrics.t_final_s,
        params: setup.params,
    })
}

/// Runs a firing of `device` without recording any curve: events, peaks, exit velocity,
/// balances and solver work only. `options.dt_output_s` is not used.
pub fn simulate_metrics(device: &Device, options: &RunOptions) -> Result<RunMetrics, SimError> {
    Setup::new(device, options)?.run(None)
}

/// The phase and full state at every solver step of a run (the states a Jacobian check or a
/// cost measurement evaluates the model at). No curves are recorded.
pub fn trace_states(device: &Device, options: &RunOptions) -> Result<Vec<TracePoint>, SimError> {
    let setup = Setup::new(device, options)?;
    let mut recorder = Recorder::new(setup.t_end_s, setup.t_end_s);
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
        if !(options.rtol > 0.0 && options.rtol < 1.0 && options.atol_scale > 0.0) {
            return Err(SimError::Options(format!(
                "rtol = {} and atol = {} must be in (0, 1) and > 0",
                options.rtol, options.atol_scale
            )));
        }
        if !(options.dt_output_s > 0.0 && options.dt_output_s.is_finite()) {
            return Err(SimError::Options(format!("output step dt = {} s must be > 0", options.dt_output_s)));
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
        let phase = Phase::initial(params.closed_bomb, params.initiators.phase_at(0.0));
        let x0 = initial_state(params);
        let n = match self.options.formulation {
            Formulation::Ida => N_DAE,
            Formulation::Cvode => N_DIFF,
        };
        let mut solver_options =
            SolverOptions::new(self.options.rtol, AbsTol::Vector(abs_tolerances(self.options.atol_scale, n)));
        solver_options.max_steps = self.options.max_steps;
        solver_options.max_step = Some((self.t_end_s / 50.0).max(1e-6));
        solver_options.linear_solver = NEWTON_LINEAR_SOLVER;
        let t_first = self.first_output_time();
        let err = |e: SolverError| SimError::Solver { error: Box::new(e), phase: describe_phase(&phase) };
        let directions = EVENTS.map(|e| e.direction());
        match self.options.formulation {
            Formulation::Ida => {
                let (y0, yp0) =
                    consistent_dae_start(params, &phase, 0.0, &x0).map_err(|e| SimError::InitialState(e.0))?;
                let form = DaeForm { params: self.params.clone(), phase };
                let mut ida = Ida::new(form, 0.0, &y0, &yp0, &solver_options).map_err(err)?;
                let mut kinds = vec![VariableKind::Differential; N_DIFF];
                kinds.extend([VariableKind::Algebraic; N_DAE - N_DIFF]);
                ida.set_variable_kinds(&kinds).map_err(err)?;
                ida.set_roots(&directions).map_err(err)?;
                ida.set_stop_time(self.t_end_s).map_err(err)?;
                ida.make_consistent(t_first).map_err(err)?;
                let engine = SolverEngine::new(ida);
                EventLoop::new(self, engine, phase).run(recorder)
            }
            Formulation::Cvode => {
                let form = OdeForm { params: self.params.clone(), phase };
                let mut cvode = Cvode::new(form, 0.0, &x0, &solver_options).map_err(err)?;
                cvode.set_roots(&directions).map_err(err)?;
                cvode.set_stop_time(self.t_end_s).map_err(err)?;
                let engine = SolverEngine::new(cvode);
                EventLoop::new(self, engine, phase).run(recorder)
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
    phase: Phase,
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
    fn new(setup: &'s Setup<'a>, engine: E, phase: Phase) -> Self {
        EventLoop {
            setup,
            engine,
            phase,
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
        let params = self.setup.params.clone();
        let params = params.as_ref();
        let options = self.setup.options;
        let t_end = self.setup.t_end_s;
        let initial = |e: super::assembly::OutOfDomain| SimError::InitialState(e.0);

        // Record t = 0 and settle thresholds already met at the start.
        self.engine.state_into(&mut self.y).map_err(initial)?;
        let ev0 = self.engine.evaluate(0.0, &self.y).map_err(initial)?;
        if let Some(rec) = recorder.as_deref_mut() {
            rec.steps.push(0.0, &ev0, &self.y);
        }
        self.peaks.observe(0.0, &ev0);
        let mut phase = self.phase;
        let mut y = self.y;
        // A terminal event at the start cannot happen with a validated device.
        settle(params, &mut phase, 0.0, &mut y, &mut self.events, &mut self.summary, &mut Vec::new())?;
        if phase != self.engine.phase() {
            self.restart(phase, 0.0, &y, self.setup.first_output_time())?;
        }
        let mut t_prev = 0.0;
        loop {
            let outcome = self.engine.step(t_end).map_err(|e| self.solver_err(e))?;
            let t = self.engine.t();
            if let Some(rec) = recorder.as_deref_mut() {
                self.record_grid(rec, t)?;
            }
            self.engine.state_into(&mut self.y).map_err(|e| domain(t, e))?;
            let ev = self.engine.evaluate(t, &self.y).map_err(|e| domain(t, e))?;
            if options.locate_peaks {
                self.peaks.step(&mut self.engine, t_prev, t, &ev)?;
            } else {
                self.peaks.observe(t, &ev);
            }
            if let Some(rec) = recorder.as_deref_mut() {
                rec.steps.push(t, &ev, &self.y);
                if let Some(trace) = rec.trace.as_mut() {
                    trace.push(TracePoint { time_s: t, phase: self.engine.phase(), state: self.y.to_vec() });
                }
            }
            self.check_balances(params, t);
            t_prev = t;
            if let Outcome::Root(info) = outcome {
                let mut ph = self.engine.phase();
                // IDA's algebraic states at a root are interpolated; the event records the
                // pressures and temperatures of the conserved states exactly.
                let mut y_ev = [0.0; N_DAE];
                full_from_diff(params, &ph, t, &self.y[..N_DIFF], &mut y_ev).map_err(|e| domain(t, e))?;
                let mut terminal = false;
                let mut fired = Vec::new();
                for (slot, flag) in info.iter().enumerate() {
                    if *flag != 0 {
                        terminal |=
                            fire(params, &mut ph, EVENTS[slot], t, &mut y_ev, &ev, &mut self.events, &mut self.summary);
                        fired.push(EVENTS[slot]);
                    }
                }
                terminal |= settle(params, &mut ph, t, &mut y_ev, &mut self.events, &mut self.summary, &mut fired)?;
                terminal |= options.stop_at_e4 && ph.vent_complete;
                if terminal || t >= t_end {
                    break;
                }
                self.restart(ph, t, &y_ev, (t + options.dt_output_s).min(t_end))?;
                // The curves just after the event, in the new phase (a force jumps at E2).
                self.engine.state_into(&mut self.y).map_err(|e| domain(t, e))?;
                let ev_after = self.engine.evaluate(t, &self.y).map_err(|e| domain(t, e))?;
                self.peaks.observe(t, &ev_after);
            } else if t >= t_end {
                break;
            }
        }
        let t_final_s = self.engine.t();
        self.stats.accumulate(&self.engine.stats());
        [self.summary.p_gg_max, self.summary.p_pl_max, self.summary.force_max, self.summary.force_pressure_max] =
            self.peaks.peaks;
        Ok(RunMetrics {
            events: self.events,
            summary: self.summary,
            stats: self.stats,
            reinits: self.reinits,
            peak_searches: self.peaks.searches,
            t_final_s,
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

    /// Uniform grid points inside the step just taken, from the dense output.
    fn record_grid(&mut self, rec: &mut Recorder, t: f64) -> Result<(), SimError> {
        while let Some(tg) = rec.next_time_until(t) {
            if rec.next_index >= MAX_GRID_POINTS {
                return Err(SimError::Options(format!(
                    "the output grid (dt = {:e} s) passed {MAX_GRID_POINTS} points at t = {t:e} s; choose a larger dt",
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
            rec.next_index += 1;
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
fn fire(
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

/// Fires every event whose threshold is already past after the events just applied (several
/// thresholds crossed at the same instant fire together instead of one being missed). An event
/// fires at most once per instant, so toggles (contact, ignition) cannot chatter on round-off.
fn settle(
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
        let z = super::assembly::algebraic_from_state(params, ph, t, &y[..N_DIFF]).map_err(|e| domain(t, e))?;
        let ev = evaluate(params, ph, t, &y[..N_DIFF], &z).map_err(|e| domain(t, e))?;
        let due = EVENTS.iter().find(|event| {
            !fired.contains(event)
                && root(params, ph, **event, t, &y[..N_DIFF], &ev).is_some_and(|g| match event.direction() {
                    RootDirection::Falling => g < 0.0,
                    _ => g > 0.0,
                })
        });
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
