//! Runs one firing: integrates the model with IDA (DAE form) or CVODE (ODE form), stops at
//! every event to change phase and restart with consistent initial conditions, records the
//! curves on a uniform grid and at the solver's own steps, locates the peaks on the dense
//! output, and checks the mass and energy balances at every step.

use std::fmt;
use std::sync::Arc;

use crate::io::config::Device;
use crate::solver::{AbsTol, Cvode, Ida, Integrator, Outcome, SolverError, SolverOptions, Stats, VariableKind};

use super::assembly::{algebraic_from_state, Evaluation, OutOfDomain};
use super::events::{apply, event_name, root};
use super::forms::{DaeForm, OdeForm};
use super::params::ModelParams;
use super::phase::{Event, Phase, EVENTS};
use super::state::*;

/// Most points of the uniform output grid (each holds every channel: about 300 bytes).
pub const MAX_GRID_POINTS: usize = 2_000_000;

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
            SimError::Solver { error, phase } => write!(f, "{error} (phase: {phase})"),
            SimError::Options(m) => write!(f, "run options: {m}"),
        }
    }
}

impl std::error::Error for SimError {}

/// One event of a run with the full state at its time (before the event changes it).
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecord {
    pub name: String,
    pub time_s: f64,
    pub state: Vec<f64>,
}

/// A recorded channel: name, unit, description, and the archive group it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    pub group: &'static str,
}

macro_rules! channels {
    ($( $name:literal, $unit:literal, $group:literal, $desc:literal, |$ev:ident, $y:ident| $value:expr; )*) => {
        /// Every recorded channel.
        pub const CHANNELS: &[ChannelSpec] = &[$(ChannelSpec { name: $name, unit: $unit, description: $desc, group: $group }),*];
        fn channel_values(ev: &Evaluation, y: &[f64]) -> Vec<f64> {
            vec![$({ let $ev = ev; let $y = y; let _ = (&$ev, &$y); $value }),*]
        }
    };
}

channels! {
    "p_gg", "Pa", "timeseries", "gas-generator pressure (Noble-Abel)", |e, y| e.p_gg_pa;
    "p_pl", "Pa", "timeseries", "plenum (or closed-bomb tank) pressure", |e, y| e.p_pl_pa;
    "t_gg", "K", "timeseries", "gas-generator gas temperature", |e, y| e.t_gg_k;
    "t_pl", "K", "timeseries", "plenum gas temperature", |e, y| e.t_pl_k;
    "t_wall_gg", "K", "timeseries", "lumped gas-generator wall temperature", |e, y| e.t_wall_gg_k;
    "t_wall_pl", "K", "timeseries", "lumped plenum wall temperature", |e, y| e.t_wall_pl_k;
    "rho_gg", "kg/m3", "timeseries", "gas-generator gas density", |e, y| e.m_gg_kg / e.v_gg_m3;
    "rho_pl", "kg/m3", "timeseries", "plenum gas density", |e, y| e.m_pl_kg / e.v_pl_m3;
    "m_gas_gg", "kg", "timeseries", "gas mass in the gas generator", |e, y| e.m_gg_kg;
    "m_gas_pl", "kg", "timeseries", "gas mass in the plenum", |e, y| e.m_pl_kg;
    "x_piston", "m", "timeseries", "piston displacement from its initial position", |e, y| y[X_PISTON];
    "x_pack", "m", "timeseries", "pack displacement from its initial position", |e, y| y[X_PACK];
    "v_piston", "m/s", "timeseries", "piston velocity", |e, y| y[V_PISTON];
    "v_pack", "m/s", "timeseries", "pack velocity", |e, y| y[V_PACK];
    "compression", "m", "timeseries", "pack compression", |e, y| e.compression_m;
    "reaction_force", "N", "timeseries", "force on the mortar mount, kinematic form: sum of m a of the ejected bodies", |e, y| e.reaction_force_n;
    "reaction_force_pressure", "N", "timeseries", "force on the mortar mount, pressure form: (p_pl - p_env) A_bore less wall friction and pin load", |e, y| e.reaction_force_pressure_n;
    "web_regressed", "m", "timeseries", "distance each grain surface has regressed", |e, y| y[WEB];
    "propellant_mass", "kg", "timeseries", "unburnt propellant", |e, y| y[M_PROP];
    "force_gas", "N", "derived", "(p_pl - p_env) A_bore on the piston", |e, y| e.force_gas_n;
    "force_spring", "N", "derived", "pack spring force C exp(k x) (eq 2.85)", |e, y| e.force_spring_n;
    "force_damper", "N", "derived", "pack damper force c dx/dt (eq 2.86)", |e, y| e.force_damper_n;
    "friction_seals", "N", "derived", "O-ring friction on the piston (signed, along the axis)", |e, y| e.friction_seals_n;
    "friction_pack", "N", "derived", "pack-wall friction (signed, along the axis)", |e, y| e.friction_pack_n;
    "gravity_piston", "N", "derived", "weight along the axis of the piston (of the stack before E2)", |e, y| e.gravity_piston_n;
    "gravity_pack", "N", "derived", "weight along the axis of the pack and lid after E2", |e, y| e.gravity_pack_n;
    "drag_lid", "N", "derived", "aerodynamic drag of the lid (ambient density)", |e, y| e.drag_lid_n;
    "drag_piston", "N", "derived", "aerodynamic drag of the piston flying free of the tube and the pack", |e, y| e.drag_piston_n;
    "heat_gg", "W", "derived", "heat flow from the gas to the gas-generator walls", |e, y| e.heat_gg_w;
    "heat_pl", "W", "derived", "heat flow from the gas to the plenum walls", |e, y| e.heat_pl_w;
    "mdot_propellant", "kg/s", "derived", "propellant burning rate", |e, y| e.mdot_propellant_kg_s;
    "mdot_initiators", "kg/s", "derived", "initiator gas release rate", |e, y| e.mdot_initiators_kg_s;
    "mdot_orifices", "kg/s", "derived", "flow through the orifices, gas generator to plenum", |e, y| e.mdot_orifices_kg_s;
    "mdot_vent", "kg/s", "derived", "flow through the vent, plenum to surroundings", |e, y| e.mdot_vent_kg_s;
    "burning_surface", "m2", "derived", "total burning surface of the charge", |e, y| e.burning_surface_m2;
}

/// Curves at a set of times: `columns[k]` is channel `CHANNELS[k]`, `states` the full state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    pub time_s: Vec<f64>,
    pub columns: Vec<Vec<f64>>,
}

impl Recording {
    fn new() -> Self {
        Recording { time_s: Vec::new(), columns: vec![Vec::new(); CHANNELS.len()] }
    }
    fn push(&mut self, t: f64, ev: &Evaluation, y: &[f64]) {
        self.time_s.push(t);
        for (col, v) in self.columns.iter_mut().zip(channel_values(ev, y)) {
            col.push(v);
        }
    }
    /// The column of a channel by name.
    pub fn channel(&self, name: &str) -> Option<&[f64]> {
        CHANNELS.iter().position(|c| c.name == name).map(|k| self.columns[k].as_slice())
    }
}

/// A located maximum of a curve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Peak {
    pub value: f64,
    pub time_s: f64,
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
    /// Time of the first event whose name starts with `prefix` (e.g. "E1").
    pub fn event_time(&self, prefix: &str) -> Option<f64> {
        self.events.iter().find(|e| e.name.starts_with(prefix)).map(|e| e.time_s)
    }
}

enum Engine {
    Ida(Box<Ida<DaeForm>>),
    Cvode(Box<Cvode<OdeForm>>),
}

fn solver_err(e: SolverError, ph: &Phase) -> SimError {
    SimError::Solver { error: Box::new(e), phase: describe_phase(ph) }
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

impl Engine {
    fn phase(&self) -> Phase {
        match self {
            Engine::Ida(s) => s.system().phase,
            Engine::Cvode(s) => s.system().phase,
        }
    }
    fn t(&self) -> f64 {
        match self {
            Engine::Ida(s) => s.t(),
            Engine::Cvode(s) => s.t(),
        }
    }
    fn step(&mut self, t_end: f64) -> Result<Outcome, SolverError> {
        match self {
            Engine::Ida(s) => s.step(t_end),
            Engine::Cvode(s) => s.step(t_end),
        }
    }
    fn stats(&self) -> Stats {
        match self {
            Engine::Ida(s) => s.stats(),
            Engine::Cvode(s) => s.stats(),
        }
    }
    /// The full state (differential and algebraic) at the current time.
    fn full_state(&self, p: &ModelParams) -> Result<Vec<f64>, OutOfDomain> {
        match self {
            Engine::Ida(s) => Ok(s.state().to_vec()),
            Engine::Cvode(s) => full_from_diff(p, &s.system().phase, s.t(), s.state()),
        }
    }
    /// The full state at `t` inside the last step (dense output).
    fn full_state_at(&mut self, p: &ModelParams, t: f64) -> Result<Vec<f64>, SimError> {
        let ph = self.phase();
        match self {
            Engine::Ida(s) => {
                let mut y = vec![0.0; N_DAE];
                s.interpolate_into(t, 0, &mut y).map_err(|e| solver_err(e, &ph))?;
                Ok(y)
            }
            Engine::Cvode(s) => {
                let mut x = vec![0.0; N_DIFF];
                s.interpolate_into(t, 0, &mut x).map_err(|e| solver_err(e, &ph))?;
                full_from_diff(p, &ph, t, &x).map_err(|e| SimError::InitialState(e.0))
            }
        }
    }
    fn evaluate(&self, t: f64, y: &[f64]) -> Result<Evaluation, OutOfDomain> {
        match self {
            Engine::Ida(s) => s.system().evaluate(t, y),
            Engine::Cvode(s) => s.system().evaluate(t, &y[..N_DIFF]),
        }
    }
    /// Restarts at (t, y) in phase `ph` with consistent initial conditions.
    fn restart(&mut self, p: &ModelParams, ph: Phase, t: f64, y: &[f64], t_next: f64) -> Result<(), SimError> {
        match self {
            Engine::Ida(s) => {
                s.system_mut().phase = ph;
                let (y0, yp0) = consistent_dae_start(p, &ph, t, y)?;
                s.reinit(t, &y0, Some(&yp0)).map_err(|e| solver_err(e, &ph))?;
                s.make_consistent(t_next).map_err(|e| solver_err(e, &ph))?;
            }
            Engine::Cvode(s) => {
                s.system_mut().phase = ph;
                s.reinit(t, &y[..N_DIFF], None).map_err(|e| solver_err(e, &ph))?;
            }
        }
        Ok(())
    }
}

fn full_from_diff(p: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> Result<Vec<f64>, OutOfDomain> {
    let z = algebraic_from_state(p, ph, t, x)?;
    let mut y = vec![0.0; N_DAE];
    y[..N_DIFF].copy_from_slice(&x[..N_DIFF]);
    z.write_dae(&mut y);
    Ok(y)
}

/// Consistent (y, y') for IDA: algebraic states from the equation of state, derivatives of
/// the differential states from the balance equations (IDACalcIC then polishes them).
fn consistent_dae_start(p: &ModelParams, ph: &Phase, t: f64, y: &[f64]) -> Result<(Vec<f64>, Vec<f64>), SimError> {
    let y0 = full_from_diff(p, ph, t, &y[..N_DIFF]).map_err(|e| SimError::InitialState(e.0))?;
    let ev = super::assembly::evaluate(p, ph, t, &y0[..N_DIFF], &Algebraic::from_dae(&y0))
        .map_err(|e| SimError::InitialState(e.0))?;
    let mut yp0 = vec![0.0; N_DAE];
    yp0[..N_DIFF].copy_from_slice(&ev.rates);
    Ok((y0, yp0))
}

/// The initial differential state (thesis Table 14, Table 15 corrected).
pub fn initial_state(p: &ModelParams) -> Vec<f64> {
    let mut x = vec![0.0; N_DIFF];
    for i in 0..3 {
        x[M_GG[i]] = p.fill_cc.masses_kg[i];
        x[M_PL[i]] = p.fill_pl.masses_kg[i];
    }
    x[U_GG] = p.fill_cc.internal_energy_j;
    x[U_PL] = p.fill_pl.internal_energy_j;
    x[M_PROP] = p.device.gas_generator.propellant.load_mass_kg;
    x[M_INIT] = p.initiators.total_mass_kg();
    x
}

/// Mass and energy balances of a state: (total mass, energy accounted for, energy supplied).
pub fn balances(p: &ModelParams, ph: &Phase, t: f64, y: &[f64]) -> (f64, f64, f64) {
    let dev = &p.device;
    let ch = &dev.gas_generator.chamber;
    let (phi, _) = ph.burst_fraction(t, ch.burst_open_time_s);
    let pcc_mass: f64 = p.fill_pcc.masses_kg.iter().sum();
    let gas: f64 = M_GG.iter().chain(M_PL.iter()).map(|&i| y[i]).sum();
    let mass = gas + y[M_PROP] + y[M_INIT] + y[M_VENTED] + (1.0 - phi) * pcc_mass;
    let m0_prop = dev.gas_generator.propellant.load_mass_kg;
    let init = &p.initiators;
    let supplied = p.fill_cc.internal_energy_j
        + p.fill_pcc.internal_energy_j
        + p.fill_pl.internal_energy_j
        + (m0_prop - y[M_PROP]) * p.e_products_j_kg
        + if p.legacy_initiator_pressure {
            0.0
        } else {
            (init.total_mass_kg() - y[M_INIT]) * init.species.cv_j_kg_k * init.t_init_k
        };
    let g = p.g_axial_m_s2;
    let mp = dev.mortar.piston.mass_kg;
    let (kinetic, potential, spring) = if p.closed_bomb {
        (0.0, 0.0, 0.0)
    } else if !ph.pins_broken {
        let m = p.stack_mass_kg;
        (0.5 * m * y[V_PISTON].powi(2), m * g * y[X_PISTON], p.spring.energy_j(y[X_PISTON]))
    } else {
        let mk = p.pack_lid_mass_kg;
        let compression = ph.x_break_m + y[X_PISTON] - y[X_PACK];
        (
            0.5 * mp * y[V_PISTON].powi(2) + 0.5 * mk * y[V_PACK].powi(2),
            mp * g * y[X_PISTON] + mk * g * y[X_PACK],
            if ph.contact { p.spring.energy_j(compression) } else { 0.0 },
        )
    };
    let accounted = y[U_GG]
        + y[U_PL]
        + (1.0 - phi) * p.fill_pcc.internal_energy_j
        + y[Q_WALL_GG]
        + y[Q_WALL_PL]
        + y[H_VENTED]
        + y[W_FRICTION]
        + y[W_DAMPER]
        + y[W_DRAG]
        + y[W_AMBIENT]
        + kinetic
        + potential
        + spring;
    (mass, accounted, supplied)
}

struct PeakTracker {
    peaks: [Peak; N_PEAKS],
}

/// The curves whose maxima the summary reports.
const N_PEAKS: usize = 4;

fn peak_metrics(ev: &Evaluation) -> [f64; N_PEAKS] {
    [ev.p_gg_pa, ev.p_pl_pa, ev.reaction_force_n, ev.reaction_force_pressure_n]
}

/// Runs a firing of `device`.
pub fn simulate(device: &Device, options: &RunOptions) -> Result<RunResult, SimError> {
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
    let p = params.as_ref();
    let t_end = options.t_end_s.unwrap_or(device.numerics.t_max_s);
    if !(t_end > 0.0 && t_end.is_finite()) {
        return Err(SimError::Options(format!("end time {t_end} s must be > 0")));
    }
    let mut phase = Phase::initial(p.closed_bomb, p.initiators.phase_at(0.0));
    let x0 = initial_state(p);
    let y_start = full_from_diff(p, &phase, 0.0, &x0).map_err(|e| SimError::InitialState(e.0))?;

    let n = match options.formulation {
        Formulation::Ida => N_DAE,
        Formulation::Cvode => N_DIFF,
    };
    let mut solver_options = SolverOptions::new(options.rtol, AbsTol::Vector(abs_tolerances(options.atol_scale, n)));
    solver_options.max_steps = options.max_steps;
    solver_options.max_step = Some((t_end / 50.0).max(1e-6));
    let t_first = options.dt_output_s.min(t_end);
    let mut engine = match options.formulation {
        Formulation::Ida => {
            let (y0, yp0) = consistent_dae_start(p, &phase, 0.0, &y_start)?;
            let form = DaeForm { params: params.clone(), phase };
            let mut ida = Ida::new(form, 0.0, &y0, &yp0, &solver_options).map_err(|e| solver_err(e, &phase))?;
            let mut kinds = vec![VariableKind::Differential; N_DIFF];
            kinds.extend([VariableKind::Algebraic; 4]);
            ida.set_variable_kinds(&kinds).map_err(|e| solver_err(e, &phase))?;
            ida.set_roots(&EVENTS.map(|e| e.direction())).map_err(|e| solver_err(e, &phase))?;
            ida.set_stop_time(t_end).map_err(|e| solver_err(e, &phase))?;
            ida.make_consistent(t_first).map_err(|e| solver_err(e, &phase))?;
            Engine::Ida(Box::new(ida))
        }
        Formulation::Cvode => {
            let form = OdeForm { params: params.clone(), phase };
            let mut cv = Cvode::new(form, 0.0, &x0, &solver_options).map_err(|e| solver_err(e, &phase))?;
            cv.set_roots(&EVENTS.map(|e| e.direction())).map_err(|e| solver_err(e, &phase))?;
            cv.set_stop_time(t_end).map_err(|e| solver_err(e, &phase))?;
            Engine::Cvode(Box::new(cv))
        }
    };

    let mut grid = Recording::new();
    let mut steps = Recording::new();
    let mut events = Vec::new();
    let mut summary = Summary::default();
    let mut tracker = PeakTracker { peaks: [Peak { value: f64::NEG_INFINITY, time_s: 0.0 }; N_PEAKS] };
    let mass0 = p.initial_total_mass_kg();
    let mut reinits = 0usize;
    // IDAReInit and CVodeReInit reset SUNDIALS' counters: sum them over the segments.
    let mut stats = Stats::default();
    let mut next_grid = 0usize;
    let n_grid = (t_end / options.dt_output_s).floor() as usize;

    // Record t = 0 and settle thresholds already met at the start.
    let y = engine.full_state(p).map_err(|e| SimError::InitialState(e.0))?;
    let ev0 = engine.evaluate(0.0, &y).map_err(|e| SimError::InitialState(e.0))?;
    steps.push(0.0, &ev0, &y);
    update_peaks(&mut tracker, 0.0, &ev0);
    let mut y_now = y;
    // A terminal event at the start cannot happen with a validated device.
    settle(p, &mut phase, 0.0, &mut y_now, &mut events, &mut summary, &mut Vec::new())?;
    if phase != engine.phase() {
        stats.accumulate(&engine.stats());
        engine.restart(p, phase, 0.0, &y_now, t_first)?;
        reinits += 1;
    }
    let mut t_prev = 0.0;
    loop {
        let outcome = engine.step(t_end).map_err(|e| solver_err(e, &engine.phase()))?;
        let t = engine.t();
        // Uniform grid points inside this step, from the dense output.
        while next_grid <= n_grid && (next_grid as f64) * options.dt_output_s <= t {
            if next_grid >= MAX_GRID_POINTS {
                return Err(SimError::Options(format!(
                    "the output grid (dt = {:e} s) passed {MAX_GRID_POINTS} points at t = {t:e} s; choose a larger dt",
                    options.dt_output_s
                )));
            }
            let tg = next_grid as f64 * options.dt_output_s;
            let yg = if tg == t {
                engine.full_state(p).map_err(|e| SimError::InitialState(e.0))?
            } else {
                engine.full_state_at(p, tg)?
            };
            let evg = engine.evaluate(tg, &yg).map_err(|e| SimError::InitialState(e.0))?;
            grid.push(tg, &evg, &yg);
            next_grid += 1;
        }
        refine_peaks(&mut engine, p, &mut tracker, t_prev, t)?;
        let y = engine.full_state(p).map_err(|e| SimError::InitialState(e.0))?;
        let ev = engine.evaluate(t, &y).map_err(|e| SimError::InitialState(e.0))?;
        steps.push(t, &ev, &y);
        let (mass, accounted, supplied) = balances(p, &engine.phase(), t, &y);
        summary.mass_residual = summary.mass_residual.max((mass - mass0).abs() / mass0);
        summary.energy_residual = summary.energy_residual.max((accounted - supplied).abs() / supplied);
        t_prev = t;
        match outcome {
            Outcome::Root(info) => {
                let mut ph = engine.phase();
                // IDA's algebraic states at a root are interpolated; the event records the
                // pressures and temperatures of the conserved states exactly.
                let mut y_ev = full_from_diff(p, &ph, t, &y[..N_DIFF]).map_err(|e| SimError::InitialState(e.0))?;
                let mut terminal = false;
                let mut fired = Vec::new();
                for (slot, flag) in info.iter().enumerate() {
                    if *flag != 0 {
                        terminal |= fire(p, &mut ph, EVENTS[slot], t, &mut y_ev, &ev, &mut events, &mut summary);
                        fired.push(EVENTS[slot]);
                    }
                }
                terminal |= settle(p, &mut ph, t, &mut y_ev, &mut events, &mut summary, &mut fired)?;
                terminal |= options.stop_at_e4 && ph.vent_complete;
                if terminal || t >= t_end {
                    break;
                }
                stats.accumulate(&engine.stats());
                engine.restart(p, ph, t, &y_ev, (t + options.dt_output_s).min(t_end))?;
                reinits += 1;
            }
            _ => {
                if t >= t_end {
                    break;
                }
            }
        }
    }
    let t_final = engine.t();
    stats.accumulate(&engine.stats());
    [summary.p_gg_max, summary.p_pl_max, summary.force_max, summary.force_pressure_max] = tracker.peaks;
    Ok(RunResult { options: options.clone(), grid, steps, events, summary, stats, reinits, t_final_s: t_final, params })
}

/// Applies one event and records it; returns true when the run ends.
#[allow(clippy::too_many_arguments)]
fn fire(
    p: &ModelParams,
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
    let terminal = apply(p, ph, event, t, y, ev);
    match event {
        Event::PackOut => summary.v_exit_m_s = Some(state[V_PACK]),
        Event::ShearPins => summary.compression_at_break_m = Some(ph.x_break_m),
        _ => {}
    }
    events.push(EventRecord { name: event_name(event, &before, ph), time_s: t, state });
    terminal
}

/// Fires every event whose threshold is already past after the events just applied (several
/// thresholds crossed at the same instant fire together instead of one being missed). An event
/// fires at most once per instant, so toggles (contact, ignition) cannot chatter on round-off.
fn settle(
    p: &ModelParams,
    ph: &mut Phase,
    t: f64,
    y: &mut [f64],
    events: &mut Vec<EventRecord>,
    summary: &mut Summary,
    fired: &mut Vec<Event>,
) -> Result<bool, SimError> {
    let mut terminal = false;
    for _ in 0..4 * EVENTS.len() {
        let z = algebraic_from_state(p, ph, t, &y[..N_DIFF]).map_err(|e| SimError::InitialState(e.0))?;
        let ev = super::assembly::evaluate(p, ph, t, &y[..N_DIFF], &z).map_err(|e| SimError::InitialState(e.0))?;
        let due = EVENTS.iter().find(|event| {
            !fired.contains(event)
                && root(p, ph, **event, t, &y[..N_DIFF], &ev).is_some_and(|g| match event.direction() {
                    crate::solver::RootDirection::Falling => g < 0.0,
                    _ => g > 0.0,
                })
        });
        match due {
            Some(event) => {
                terminal |= fire(p, ph, *event, t, y, &ev, events, summary);
                fired.push(*event);
            }
            None => return Ok(terminal),
        }
    }
    Ok(terminal)
}

fn update_peaks(tracker: &mut PeakTracker, t: f64, ev: &Evaluation) {
    for (peak, v) in tracker.peaks.iter_mut().zip(peak_metrics(ev)) {
        if v > peak.value {
            *peak = Peak { value: v, time_s: t };
        }
    }
}

/// Locates the maxima inside the last step on the dense output: samples, then golden-section
/// search around the best sample when it beats the running maximum.
fn refine_peaks(
    engine: &mut Engine,
    p: &ModelParams,
    tracker: &mut PeakTracker,
    t0: f64,
    t1: f64,
) -> Result<(), SimError> {
    if t1 <= t0 {
        return Ok(());
    }
    const SAMPLES: usize = 8;
    let mut values = Vec::with_capacity(SAMPLES + 1);
    for k in 0..=SAMPLES {
        let t = t0 + (t1 - t0) * k as f64 / SAMPLES as f64;
        values.push((t, metrics_at(engine, p, t)?));
    }
    for m in 0..N_PEAKS {
        let k_best = (0..values.len()).max_by(|&a, &b| values[a].1[m].total_cmp(&values[b].1[m])).unwrap_or(0);
        let (t_best, v_best) = (values[k_best].0, values[k_best].1[m]);
        if v_best <= tracker.peaks[m].value {
            continue;
        }
        let mut peak = Peak { value: v_best, time_s: t_best };
        let (mut a, mut b) = (values[k_best.saturating_sub(1)].0, values[(k_best + 1).min(SAMPLES)].0);
        let gr = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut d) = (b - gr * (b - a), a + gr * (b - a));
        let (mut fc, mut fd) = (metrics_at(engine, p, c)?[m], metrics_at(engine, p, d)?[m]);
        for _ in 0..60 {
            if (b - a) <= 1e-15 * t1.max(1e-9) {
                break;
            }
            if fc > fd {
                b = d;
                d = c;
                fd = fc;
                c = b - gr * (b - a);
                fc = metrics_at(engine, p, c)?[m];
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + gr * (b - a);
                fd = metrics_at(engine, p, d)?[m];
            }
        }
        for (t, v) in [(c, fc), (d, fd)] {
            if v > peak.value {
                peak = Peak { value: v, time_s: t };
            }
        }
        tracker.peaks[m] = peak;
    }
    Ok(())
}

fn metrics_at(engine: &mut Engine, p: &ModelParams, t: f64) -> Result<[f64; N_PEAKS], SimError> {
    let y = engine.full_state_at(p, t)?;
    let ev = engine.evaluate(t, &y).map_err(|e| SimError::InitialState(e.0))?;
    Ok(peak_metrics(&ev))
}
