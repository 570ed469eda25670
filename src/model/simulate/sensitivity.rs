//! Forward sensitivities of a firing with respect to device parameters, on CVODES (the ODE
//! form), carried across every event. The derivation is in docs/sensitivities.md; in short:
//!
//! - between events CVODES integrates `s' = (df/dy) s + df/dp + (df/dq) dq/dp` with this
//!   module's right-hand side: `(df/dy) s` exact, from one evaluation of the model in dual
//!   numbers seeded with `s` (the same residual as every run); `df/dp` and `df/dq` from a
//!   fourth-order central difference in the parameter alone at the fixed state, with the model
//!   constants rebuilt at `p ± h` and `p ± 2h` once per run. `q` are the reals an event stores
//!   in the phase (the time of E1, the piston travel at E2, ...), whose sensitivities are
//!   carried with the states.
//! - at an event at `tau` with root function `g`: `dtau/dp = -(dg/dp + g_y s-) / (g_t + g_y f-)`;
//!   the state after the event `y+ = h(tau, y-, p, q)` has the total derivative
//!   `dy+/dp = d h / d(tau, y, p, q) . (dtau/dp, s- + f- dtau/dp, e_p, dq/dp)` (the event map
//!   and the cascade of events it sets off, differentiated along that direction), and the
//!   sensitivities restart from `s+ = dy+/dp - f+ dtau/dp` (for an event that changes no state,
//!   the textbook jump `s+ = s- + (f- - f+) dtau/dp`).
//! - a peak inside a step has `dM/dp = c_y s(t*) + c_p` (its time derivative vanishes there);
//!   a peak on an event has the one-sided total derivative along the event's direction.
//!
//! Where the event map is not smooth in the parameter (the perturbed firings take a different
//! branch at an event: a stick/slip decision, a cascade that differs), the sensitivities after
//! it are marked as not smooth rather than reported as if they were derivatives.

use std::sync::Arc;

use num_dual::Dual64;

use crate::solver::{AbsTol, CallbackError, Cvode, Integrator, OdeSystem, Outcome, SolverError, SolverOptions};

use super::super::assembly::{algebraic_from_gas, evaluate_with_gas, gas_volumes, Evaluation, OutOfDomain};
use super::super::events::{root, EventKind};
use super::super::forms::{ode_evaluation, OdeForm};
use super::super::params::ModelParams;
use super::super::phase::{BurstDisk, Event, Phase, EVENTS};
use super::super::state::*;
use super::peaks::curve_values;
use super::{fire, initial_state, settle, SimError, Summary, NEWTON_LINEAR_SOLVER};
use crate::physics::grain::GrainPhase;

/// Offsets of the parameter in units of its step h, and their weights: the fourth-order
/// central difference `f'(0) = (f(-2h) - 8 f(-h) + 8 f(h) - f(2h)) / (12 h) + O(h^4)`.
const STENCIL: [(f64, f64); 4] = [(-2.0, 1.0 / 12.0), (-1.0, -8.0 / 12.0), (1.0, 8.0 / 12.0), (2.0, -1.0 / 12.0)];

/// The reals an event stores in the phase, in a fixed order: the time of E1 (the post-combustion
/// volume's opening), the piston travel at E2, the time the orifice area started to grow.
const N_Q: usize = 3;

fn phase_reals(ph: &Phase) -> [Option<f64>; N_Q] {
    let t_open = match ph.burst {
        BurstDisk::Opening { t_open_s } => Some(t_open_s),
        _ => None,
    };
    [t_open, ph.pins_broken.then_some(ph.x_break_m), ph.orifice_opening_since_s]
}

/// `ph` with its stored reals moved by `dq * eps`.
fn shifted_phase(ph: &Phase, dq: &[f64; N_Q], eps: f64) -> Phase {
    let mut out = *ph;
    if let BurstDisk::Opening { t_open_s } = ph.burst {
        out.burst = BurstDisk::Opening { t_open_s: t_open_s + eps * dq[0] };
    }
    if ph.pins_broken {
        out.x_break_m = ph.x_break_m + eps * dq[1];
    }
    if let Some(t) = ph.orifice_opening_since_s {
        out.orifice_opening_since_s = Some(t + eps * dq[2]);
    }
    out
}

/// Two phases that differ at most in their stored reals.
fn same_branch(a: &Phase, b: &Phase) -> bool {
    *a == {
        let mut b2 = *b;
        b2.burst = match (a.burst, b.burst) {
            (BurstDisk::Opening { t_open_s }, BurstDisk::Opening { .. }) => BurstDisk::Opening { t_open_s },
            (_, other) => other,
        };
        if a.pins_broken && b.pins_broken {
            b2.x_break_m = a.x_break_m;
        }
        if let (Some(t), Some(_)) = (a.orifice_opening_since_s, b.orifice_opening_since_s) {
            b2.orifice_opening_since_s = Some(t);
        }
        b2
    }
}

/// One sensitivity parameter: its value, its step and the model constants at the stencil's
/// four offsets.
pub struct SensitivityParameter {
    /// Dotted path of the parameter in the device file.
    pub path: String,
    /// Its value, SI.
    pub value: f64,
    /// The step h of the difference in the parameter, SI.
    pub step: f64,
    /// The model constants at value + k h for the stencil's k.
    pub worlds: [Arc<ModelParams>; 4],
    /// The model constants at the value itself (the run's own).
    pub base: Arc<ModelParams>,
}

/// The ODE form with the sensitivity right-hand side of every parameter.
struct SensitiveForm {
    form: OdeForm,
    parameters: Arc<Vec<SensitivityParameter>>,
    /// d q / d p_i of the phase's stored reals, per parameter.
    dq: Vec<[f64; N_Q]>,
    /// CVODES carries the web-aligned variables of [`WebFrame`] (while the grain burns as
    /// slivers) instead of the sensitivities themselves.
    web_frame: bool,
}

/// The sensitivities at a fixed web instead of at a fixed time, while the grain burns as
/// slivers (docs/sensitivities.md §4): `D = -s_web / r` (the time by which the perturbed firing
/// reaches the same web later) in the web's slot and `sigma = s + f D` in the others. The
/// sliver surface's square-root onset and ends are in its explicit dependence on the web,
/// which the sensitivities at a fixed web never differentiate: their equations stay regular.
struct WebFrame;

impl WebFrame {
    /// The sensitivities from the web-aligned variables `z` at (t, x) with the rates `f`.
    fn to_s(f: &[f64; N_DIFF], z: &[f64]) -> Vec<f64> {
        let d = z[WEB];
        (0..N_DIFF).map(|j| if j == WEB { -f[WEB] * d } else { z[j] - f[j] * d }).collect()
    }
    /// The web-aligned variables from the sensitivities `s` at (t, x) with the rates `f`.
    fn from_s(f: &[f64; N_DIFF], s: &[f64]) -> Vec<f64> {
        let d = -s[WEB] / f[WEB];
        (0..N_DIFF).map(|j| if j == WEB { d } else { s[j] + f[j] * d }).collect()
    }
}

impl SensitiveForm {
    /// `sum_k w_k F(world k, phase shifted by k h dq) / h`: the derivative of `F` in the
    /// parameter (and the phase reals along it) at fixed t and state.
    fn in_parameter<const M: usize>(
        &self,
        i: usize,
        mut value: impl FnMut(&ModelParams, &Phase, f64) -> Result<[f64; M], OutOfDomain>,
    ) -> Result<[f64; M], OutOfDomain> {
        let par = &self.parameters[i];
        let mut out = [0.0; M];
        for ((k, w), world) in STENCIL.iter().zip(&par.worlds) {
            let ph = shifted_phase(&self.form.phase, &self.dq[i], k * par.step);
            let v = value(world, &ph, k * par.step)?;
            for (o, vi) in out.iter_mut().zip(v) {
                *o += w * vi;
            }
        }
        for o in &mut out {
            *o /= par.step;
        }
        Ok(out)
    }
}

fn rates(params: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> Result<[f64; N_DIFF], OutOfDomain> {
    Ok(ode_evaluation(params, ph, t, x)?.rates)
}

impl SensitiveForm {
    /// The right-hand side of the web-aligned variables `z` ([`WebFrame`]):
    /// `sigma' = f_y' s' + f_p + (f_y' f' + f_t) D + f D'` and
    /// `D' = -(s_web' + r' D) / r`, where `'` on `f_y` and on a vector means without the web's
    /// column or component (their products with the web's infinite slope cancel).
    fn web_frame_rhs(&self, t: f64, x: &[f64], i: usize, z: &[f64], z_dot: &mut [f64]) -> Result<(), OutOfDomain> {
        let f = rates(&self.form.params, &self.form.phase, t, x)?;
        let s = WebFrame::to_s(&f, z);
        let d = z[WEB];
        let mut dir = [0.0; N_DIFF];
        dir.copy_from_slice(&s);
        dir[WEB] = 0.0;
        // The web held inside its phase's interval: on a boundary the surface's infinite
        // slope times the zero web direction would be 0 * inf in the dual numbers.
        let a = self.directional(t, x, &dir, true)?;
        dir.copy_from_slice(&f);
        dir[WEB] = 0.0;
        let b = self.directional(t, x, &dir, true)?;
        let fp = self.in_parameter(i, |params, ph, _| rates(params, ph, t, x))?;
        // The explicit time dependence at the fixed state (initiators, the burst disk's ramps):
        // linear or constant in t inside a phase, so a central difference is exact.
        let dt = 1e-9 * t.max(1e-4);
        let (fa, fb) = (
            rates(&self.form.params, &self.form.phase, t + dt, x)?,
            rates(&self.form.params, &self.form.phase, t - dt, x)?,
        );
        let ft: Vec<f64> = fa.iter().zip(&fb).map(|(p, m)| (p - m) / (2.0 * dt)).collect();
        let r = f[WEB];
        let s_web_dot = a.rates[WEB].eps + fp[WEB];
        let r_dot = b.rates[WEB].eps + ft[WEB];
        let d_dot = -(s_web_dot + r_dot * d) / r;
        for j in 0..N_DIFF {
            z_dot[j] =
                if j == WEB { d_dot } else { a.rates[j].eps + fp[j] + (b.rates[j].eps + ft[j]) * d + f[j] * d_dot };
        }
        Ok(())
    }

    /// The model in dual numbers at x with derivative direction s; `phase_side` holds the web
    /// on the phase's side of its next grain boundary for the derivative's evaluation.
    fn directional(&self, t: f64, x: &[f64], s: &[f64], phase_side: bool) -> Result<Evaluation<Dual64>, OutOfDomain> {
        let mut xd = [Dual64::from(0.0); N_DIFF];
        for (d, (&v, &si)) in xd.iter_mut().zip(x.iter().zip(s)) {
            *d = Dual64::new(v, si);
        }
        if phase_side {
            let b = self.form.params.grain.phase_boundaries_m();
            // The phase's web interval, held a relative 1e-9 inside both ends: the sliver
            // surfaces have a square-root onset at burnthrough and a square-root end at
            // burnout, whose slopes are infinite on the boundary itself.
            let (lo, hi) = match self.form.phase.grain {
                GrainPhase::PreBurnthrough => (0.0, b[0]),
                GrainPhase::Slivers => (b[0], b[1]),
                GrainPhase::LastSlivers => (b[1], b[2]),
                GrainPhase::BurntOut => (b[2], f64::INFINITY),
            };
            let (lo, hi) = (lo * (1.0 + 1e-9), hi * (1.0 - 1e-9));
            let e = xd[WEB].re;
            if e > hi {
                xd[WEB] = Dual64::new(hi, s[WEB]);
            } else if e < lo {
                xd[WEB] = Dual64::new(lo, s[WEB]);
            }
        }
        let gas = gas_volumes(&self.form.params, &self.form.phase, t, &xd);
        let z = algebraic_from_gas(&gas, t, &xd)?;
        evaluate_with_gas(&self.form.params, &self.form.phase, t, &xd, &z, &gas)
    }
}

impl OdeSystem for SensitiveForm {
    fn rhs(&mut self, t: f64, x: &[f64], xdot: &mut [f64]) -> Result<(), CallbackError> {
        self.form.rhs(t, x, xdot)
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        t: f64,
        x: &[f64],
        fx: &[f64],
        jac: &mut crate::solver::DenseMatrixView<'_>,
    ) -> Result<(), CallbackError> {
        self.form.jacobian(t, x, fx, jac)
    }
    fn roots(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        self.form.roots(t, x, g)
    }
    fn state_name(&self, i: usize) -> Option<&str> {
        self.form.state_name(i)
    }
    fn has_sensitivity_rhs(&self) -> bool {
        true
    }
    fn sensitivity_rhs(
        &mut self,
        t: f64,
        x: &[f64],
        _xdot: &[f64],
        i: usize,
        s: &[f64],
        s_dot: &mut [f64],
    ) -> Result<(), CallbackError> {
        let bad = |e: OutOfDomain| CallbackError::Recoverable(e.0);
        if i >= self.parameters.len() {
            return Err(CallbackError::Fatal(format!("sensitivity {i} of {}", self.parameters.len())));
        }
        if self.web_frame {
            self.web_frame_rhs(t, x, i, s, s_dot).map_err(bad)?;
        } else {
            // (df/dy) s: the residual in dual numbers whose derivative part is the direction s.
            let mut ev = self.directional(t, x, s, false).map_err(bad)?;
            if ev.rates.iter().any(|r| !r.eps.is_finite()) {
                // A trial state past a grain boundary the phase has not yet crossed: the
                // grain's geometry is chosen by the web, and the sliver surface has an infinite
                // slope where it begins. The phase's own branch gives the derivative
                // (docs/sensitivities.md §4).
                ev = self.directional(t, x, s, true).map_err(bad)?;
            }
            // + df/dp + (df/dq) dq/dp at the fixed state.
            let fp = self.in_parameter(i, |params, ph, _| rates(params, ph, t, x)).map_err(bad)?;
            for (o, (r, p)) in s_dot.iter_mut().zip(ev.rates.iter().zip(fp)) {
                *o = r.eps + p;
            }
        }
        if let Some(j) = s_dot.iter().position(|v| !v.is_finite()) {
            return Err(CallbackError::Recoverable(format!(
                "sensitivity {i}: right-hand side of {} is not finite at t = {t:e} s",
                STATES[j].name
            )));
        }
        Ok(())
    }
}

/// A located maximum with its derivative in every parameter.
#[derive(Debug, Clone, Default)]
pub struct PeakSensitivity {
    pub value: f64,
    pub time_s: f64,
    pub gradient: Vec<f64>,
}

/// One event with the derivative of its time in every parameter.
#[derive(Debug, Clone)]
pub struct EventSensitivity {
    pub kind: EventKind,
    pub time_s: f64,
    pub gradient: Vec<f64>,
    /// The total derivative of the state just before the event, `s- + f- dtau/dp`, per
    /// parameter (the derivative of the event's recorded state).
    pub state_gradient: Vec<Vec<f64>>,
}

/// What a forward-sensitivity run gives.
#[derive(Debug, Clone)]
pub struct ForwardSensitivities {
    pub paths: Vec<String>,
    pub values: Vec<f64>,
    pub steps: Vec<f64>,
    pub events: Vec<EventSensitivity>,
    /// p_gg, p_pl, reaction force (kinematic), reaction force (pressure form), T_gg, T_pl.
    pub peaks: [PeakSensitivity; N_CURVES],
    /// Pack velocity at "pack out" with its gradient.
    pub v_exit: Option<(f64, Vec<f64>)>,
    /// Per parameter, the first time after which the sensitivities are not derivatives (an
    /// event the perturbed firings do not pass through the same way), if any.
    pub not_smooth_after_s: Vec<Option<f64>>,
    pub steps_taken: i64,
    pub completed: bool,
}

/// The curves whose maxima have sensitivities: those of the run's peak location.
pub const N_CURVES: usize = super::peaks::N_PEAKS;

/// The derivative along a direction of a quantity of (world, phase, t, x): `t = t0 + eps dt`,
/// `x = x0 + eps dx`, the parameter `+ eps`, the phase reals `+ eps dq`. It is linear in the
/// direction, so it is taken in two parts, each with the stencil: the parameter and the phase
/// reals at the fixed (t, x), with the parameter's own step; then (t, x) with the nominal
/// constants and a step that moves no state by more than [`STATE_STEP`] of its size, as the
/// state direction can be large (the bore's sensitivities at E4) where the parameter's step
/// would leave the model's linear range.
#[allow(clippy::too_many_arguments)]
fn along<const M: usize>(
    par: &SensitivityParameter,
    ph: &Phase,
    dq: &[f64; N_Q],
    t0: f64,
    dt: f64,
    x0: &[f64],
    dx: &[f64],
    mut value: impl FnMut(&ModelParams, &Phase, f64, &[f64]) -> Result<[f64; M], SimError>,
) -> Result<[f64; M], SimError> {
    let mut out = [0.0; M];
    for ((k, w), world) in STENCIL.iter().zip(&par.worlds) {
        let eps = k * par.step;
        let phk = shifted_phase(ph, dq, eps);
        let v = value(world, &phk, t0, x0)?;
        for (o, vi) in out.iter_mut().zip(v) {
            *o += w * vi / par.step;
        }
    }
    // The largest relative move of a state (or of t) per unit of eps.
    let mut rate = (dt / t0.abs().max(1e-4)).abs();
    for (j, (&xj, &dj)) in x0.iter().zip(dx).enumerate() {
        rate = rate.max((dj / xj.abs().max(STATES[j].typical)).abs());
    }
    if rate == 0.0 {
        return Ok(out);
    }
    let delta = STATE_STEP / rate;
    let mut x = [0.0; N_DIFF];
    for (k, w) in STENCIL {
        let eps = k * delta;
        for j in 0..N_DIFF {
            x[j] = x0[j] + eps * dx[j];
        }
        let v = value(par.base.as_ref(), ph, t0 + eps * dt, &x)?;
        for (o, vi) in out.iter_mut().zip(v) {
            *o += w * vi / delta;
        }
    }
    Ok(out)
}

/// The largest relative change of a state in the stencil's unit step along a state direction
/// (docs/sensitivities.md §3): the fourth-order difference's truncation is then of order
/// 1e-16 and its round-off 1e-12 of the derivative.
const STATE_STEP: f64 = 1e-4;

fn domain(t: f64, e: OutOfDomain) -> SimError {
    SimError::OutOfDomain { t_s: t, message: e.0 }
}

/// What an event map did: the state and phase after it, the events in the order they fired,
/// and whether the run ends there.
struct Mapped {
    x: FullStateVec,
    phase: Phase,
    fired: Vec<Event>,
    terminal: bool,
}

/// The events fired at (t, y) in `ph` by the root slots `flagged`, then the cascade `settle`
/// adds: what every run does at an event.
fn event_map(
    params: &ModelParams,
    ph: &Phase,
    flagged: &[Event],
    t: f64,
    x: &[f64],
    summary: &mut Summary,
    records: &mut Vec<super::EventRecord>,
) -> Result<Mapped, SimError> {
    let mut y = [0.0; N_DAE];
    super::engine::full_from_diff(params, ph, t, x, &mut y).map_err(|e| domain(t, e))?;
    let ev = ode_evaluation(params, ph, t, x).map_err(|e| domain(t, e))?;
    let mut phase = *ph;
    let mut terminal = false;
    let mut fired = Vec::new();
    for &event in flagged {
        terminal |= fire(params, &mut phase, event, t, &mut y, &ev, records, summary);
        fired.push(event);
    }
    terminal |= settle(params, &mut phase, t, &mut y, records, summary, &mut fired)?;
    let mut out = [0.0; N_DIFF];
    out.copy_from_slice(&y[..N_DIFF]);
    Ok(Mapped { x: out, phase, fired, terminal })
}

/// The same events as a nominal event map fired, in its order, applied at (t, x) in `ph`:
/// the event map of a perturbed firing, which passes the same thresholds. Its cascade is not
/// decided again, because a threshold the nominal state sits on exactly (the plenum at ambient
/// pressure at E1) is met by a perturbed state only to first order.
fn replay(
    params: &ModelParams,
    ph: &Phase,
    flagged: usize,
    events: &[Event],
    t: f64,
    x: &[f64],
) -> Result<(FullStateVec, Phase), SimError> {
    let mut y = [0.0; N_DAE];
    super::engine::full_from_diff(params, ph, t, x, &mut y).map_err(|e| domain(t, e))?;
    let mut ev = ode_evaluation(params, ph, t, x).map_err(|e| domain(t, e))?;
    let mut phase = *ph;
    let (mut summary, mut records) = (Summary::default(), Vec::new());
    for (k, &event) in events.iter().enumerate() {
        if k >= flagged {
            // settle evaluates the state after the events before it.
            ev = ode_evaluation(params, &phase, t, &y[..N_DIFF]).map_err(|e| domain(t, e))?;
        }
        fire(params, &mut phase, event, t, &mut y, &ev, &mut records, &mut summary);
    }
    let mut out = [0.0; N_DIFF];
    out.copy_from_slice(&y[..N_DIFF]);
    Ok((out, phase))
}

type FullStateVec = [f64; N_DIFF];

/// Runs the device with forward sensitivities in every parameter of `parameters` (built by
/// the caller from the device file at the stencil's offsets), on CVODES with the exact
/// Jacobian, to E4 (or the closed bomb's end) or `t_end_s`.
pub fn forward_sensitivities(
    params: Arc<ModelParams>,
    parameters: Vec<SensitivityParameter>,
    rtol: f64,
    t_end_s: f64,
    max_steps: i64,
) -> Result<ForwardSensitivities, SimError> {
    let np = parameters.len();
    if np == 0 {
        return Err(SimError::Options("forward sensitivities need at least one parameter".into()));
    }
    let parameters = Arc::new(parameters);
    let base = params.as_ref();
    let mut phase = base.initial_phase();
    let x0 = initial_state(base);
    // s(0) = dy0/dp: the initial fill at the stencil's offsets.
    let mut s: Vec<Vec<f64>> = parameters
        .iter()
        .map(|par| {
            let mut d = vec![0.0; N_DIFF];
            for ((_, w), world) in STENCIL.iter().zip(&par.worlds) {
                for (dj, xj) in d.iter_mut().zip(initial_state(world)) {
                    *dj += w * xj / par.step;
                }
            }
            d
        })
        .collect();
    let mut dq = vec![[0.0; N_Q]; np];

    let mut options = SolverOptions::new(rtol, AbsTol::Vector(abs_tolerances(rtol, N_DIFF)));
    options.max_steps = max_steps;
    options.max_step = Some((t_end_s / 50.0).max(1e-6));
    options.linear_solver = NEWTON_LINEAR_SOLVER;
    let solver_err = |e: SolverError| SimError::Solver { error: Box::new(e), phase: "sensitivity run".into() };

    let mut summary = Summary::default();
    let mut records = Vec::new();
    let mut result = ForwardSensitivities {
        paths: parameters.iter().map(|p| p.path.clone()).collect(),
        values: parameters.iter().map(|p| p.value).collect(),
        steps: parameters.iter().map(|p| p.step).collect(),
        events: Vec::new(),
        peaks: Default::default(),
        v_exit: None,
        not_smooth_after_s: vec![None; np],
        steps_taken: 0,
        completed: false,
    };
    for p in &mut result.peaks {
        p.value = f64::NEG_INFINITY;
        p.gradient = vec![0.0; np];
    }

    // Events already due at t = 0 (thresholds met by the initial state).
    let mut x = [0.0; N_DIFF];
    x.copy_from_slice(&x0);
    {
        let Mapped { x: x_after, phase: ph_after, .. } =
            event_map(base, &phase, &[], 0.0, &x, &mut summary, &mut records)?;
        if ph_after != phase {
            let zero = [0.0; N_DIFF];
            for i in 0..np {
                let (ds, dqi, smooth) = jump(&parameters[i], &phase, &dq[i], &[], 0.0, &x, &s[i], &zero, 0.0)?;
                s[i] = ds;
                dq[i] = dqi;
                if !smooth {
                    result.not_smooth_after_s[i].get_or_insert(0.0);
                }
            }
            x = x_after;
            phase = ph_after;
        }
        records.clear();
    }

    let form = SensitiveForm {
        form: OdeForm { params: params.clone(), phase },
        parameters: parameters.clone(),
        dq: dq.clone(),
        web_frame: false,
    };
    let mut cvode = Cvode::new(form, 0.0, &x, &options).map_err(solver_err)?;
    cvode.set_roots(&EVENTS.map(|e| e.direction())).map_err(solver_err)?;
    cvode.set_stop_time(t_end_s).map_err(solver_err)?;
    let pbar: Vec<f64> = parameters.iter().map(|p| p.value.abs().max(p.step)).collect();
    let values: Vec<f64> = parameters.iter().map(|p| p.value).collect();
    cvode.enable_sensitivities(&values, &pbar, &s, None).map_err(solver_err)?;

    let ev0 = ode_evaluation(base, &phase, 0.0, &x).map_err(|e| domain(0.0, e))?;
    let mut start = curve_values(&ev0);
    observe_peaks(&mut result.peaks, &start, 0.0, |m| peak_gradient(&parameters, &phase, &dq, 0.0, &x, &s, m, None))?;
    let mut t_prev = 0.0;
    let mut buffer = [0.0; N_DIFF];
    let mut s_at = vec![vec![0.0; N_DIFF]; np];
    loop {
        let outcome = cvode.step(t_end_s).map_err(solver_err)?;
        let t = cvode.t();
        x.copy_from_slice(cvode.state());
        let ev = ode_evaluation(base, &phase, t, &x).map_err(|e| domain(t, e))?;
        let web_frame = cvode.system().web_frame;
        for (i, si) in s.iter_mut().enumerate() {
            cvode.sensitivities_into(i, si).map_err(solver_err)?;
            if web_frame {
                *si = WebFrame::to_s(&ev.rates, si);
            }
        }
        let end = curve_values(&ev);
        // Interior maxima: golden section on the dense output where the step's three points
        // say the curve turns inside it, as the run's own peak location does.
        if t > t_prev {
            let tm = 0.5 * (t_prev + t);
            cvode.interpolate_into(tm, 0, &mut buffer).map_err(solver_err)?;
            let mid = curve_values(&ode_evaluation(base, &phase, tm, &buffer).map_err(|e| domain(tm, e))?);
            for m in 0..N_CURVES {
                let (a, c, b) = (start[m], mid[m], end[m]);
                let (sl, cu) = (0.5 * (b - a), 0.5 * (a + b) - c);
                let interior = c > a.max(b) || (cu < 0.0 && (sl / (2.0 * cu)).abs() < 1.0);
                if !interior {
                    continue;
                }
                let (t_star, v_star) = golden_section(&mut cvode, base, &phase, m, t_prev, t, &mut buffer)?;
                if v_star > result.peaks[m].value && v_star > b {
                    cvode.interpolate_into(t_star, 0, &mut buffer).map_err(solver_err)?;
                    let f_star = rates(base, &phase, t_star, &buffer).map_err(|e| domain(t_star, e))?;
                    for (i, si) in s_at.iter_mut().enumerate() {
                        cvode.sensitivity_at_into(t_star, 0, i, si).map_err(solver_err)?;
                        if web_frame {
                            *si = WebFrame::to_s(&f_star, si);
                        }
                    }
                    let g = peak_gradient(&parameters, &phase, &dq, t_star, &buffer, &s_at, m, None)?;
                    result.peaks[m] = PeakSensitivity { value: v_star, time_s: t_star, gradient: g };
                }
            }
        }
        let root_step = matches!(outcome, Outcome::Root(_));
        // A maximum at the step's end: on an event (pre-event side) it needs dtau first.
        let mut pending = [false; N_CURVES];
        for m in 0..N_CURVES {
            if end[m] > result.peaks[m].value {
                if root_step {
                    result.peaks[m].value = end[m];
                    result.peaks[m].time_s = t;
                    pending[m] = true;
                } else {
                    let g = peak_gradient(&parameters, &phase, &dq, t, &x, &s, m, None)?;
                    result.peaks[m] = PeakSensitivity { value: end[m], time_s: t, gradient: g };
                }
            }
        }
        start = end;
        t_prev = t;
        let Outcome::Root(info) = outcome else {
            if t >= t_end_s {
                break;
            }
            continue;
        };
        let flagged: Vec<Event> =
            info.iter().enumerate().filter(|(_, f)| **f != 0).map(|(slot, _)| EVENTS[slot]).collect();
        let f_minus = ev.rates;
        // dtau/dp for every parameter from the first root that fired.
        let trigger = flagged[0];
        let mut dtau = vec![0.0; np];
        for i in 0..np {
            dtau[i] = event_time_derivative(&parameters[i], &phase, &dq[i], trigger, t, &x, &s[i], &f_minus)?;
        }
        for (m, _) in pending.iter().enumerate().filter(|(_, p)| **p) {
            {
                let mut g = vec![0.0; np];
                for i in 0..np {
                    let w: Vec<f64> = (0..N_DIFF).map(|j| s[i][j] + f_minus[j] * dtau[i]).collect();
                    g[i] = along(&parameters[i], &phase, &dq[i], t, dtau[i], &x, &w, |pm, ph, tk, xk| {
                        Ok([curve_values(&ode_evaluation(pm, ph, tk, xk).map_err(|e| domain(tk, e))?)[m]])
                    })?[0];
                }
                result.peaks[m].gradient = g;
            }
        }
        records.clear();
        let Mapped { x: x_after, phase: ph_after, terminal: ended, .. } =
            event_map(base, &phase, &flagged, t, &x, &mut summary, &mut records)?;
        // The interior ballistics end at E4, as the reference run's do.
        let terminal = ended || ph_after.vent_complete;
        for r in &records {
            if !result.events.iter().any(|e| e.kind == r.kind) {
                let state_gradient =
                    (0..np).map(|i| (0..N_DIFF).map(|j| s[i][j] + f_minus[j] * dtau[i]).collect()).collect();
                result.events.push(EventSensitivity {
                    kind: r.kind,
                    time_s: t,
                    gradient: dtau.clone(),
                    state_gradient,
                });
            }
            if r.kind == EventKind::PackOut && result.v_exit.is_none() {
                let g = (0..np).map(|i| s[i][V_PACK] + f_minus[V_PACK] * dtau[i]).collect();
                result.v_exit = Some((r.state[V_PACK], g));
            }
        }
        if terminal || t >= t_end_s {
            // The run ends here: no trajectory after the event needs its sensitivities.
            result.completed = terminal;
            break;
        }
        // The sensitivities after the event.
        for i in 0..np {
            let (si, dqi, smooth) = jump(&parameters[i], &phase, &dq[i], &flagged, t, &x, &s[i], &f_minus, dtau[i])?;
            s[i] = si;
            dq[i] = dqi;
            if !smooth {
                result.not_smooth_after_s[i].get_or_insert(t);
            }
        }
        phase = ph_after;
        x = x_after;
        let ev_after = ode_evaluation(base, &phase, t, &x).map_err(|e| domain(t, e))?;
        let after = curve_values(&ev_after);
        for (m, &value) in after.iter().enumerate() {
            if value > result.peaks[m].value {
                let g = peak_gradient(&parameters, &phase, &dq, t, &x, &s, m, Some((&ev_after.rates, &dtau)))?;
                result.peaks[m] = PeakSensitivity { value, time_s: t, gradient: g };
            }
        }
        start = after;
        let web_frame = matches!(phase.grain, GrainPhase::Slivers | GrainPhase::LastSlivers);
        {
            let sys = cvode.system_mut();
            sys.form.phase = phase;
            sys.dq.clone_from(&dq);
            sys.web_frame = web_frame;
        }
        cvode.reinit(t, &x, None).map_err(solver_err)?;
        if web_frame {
            let z: Vec<Vec<f64>> = s.iter().map(|si| WebFrame::from_s(&ev_after.rates, si)).collect();
            cvode.reinit_sensitivities(&z, None).map_err(solver_err)?;
        } else {
            cvode.reinit_sensitivities(&s, None).map_err(solver_err)?;
        }
    }
    result.steps_taken = cvode.stats().steps;
    Ok(result)
}

/// The gradient of curve `m` at (t, x) with sensitivities `s`; `post_event` carries the rates
/// after an event and dtau, for a maximum the event itself sets (the curve jumps there).
#[allow(clippy::too_many_arguments)]
fn peak_gradient(
    parameters: &[SensitivityParameter],
    phase: &Phase,
    dq: &[[f64; N_Q]],
    t: f64,
    x: &[f64],
    s: &[Vec<f64>],
    m: usize,
    post_event: Option<(&[f64; N_DIFF], &[f64])>,
) -> Result<Vec<f64>, SimError> {
    let mut g = vec![0.0; parameters.len()];
    for (i, par) in parameters.iter().enumerate() {
        let (dt, w): (f64, Vec<f64>) = match post_event {
            Some((f_plus, dtau)) => (dtau[i], (0..N_DIFF).map(|j| s[i][j] + f_plus[j] * dtau[i]).collect()),
            None => (0.0, s[i].clone()),
        };
        g[i] = along(par, phase, &dq[i], t, dt, x, &w, |pm, ph, tk, xk| {
            Ok([curve_values(&ode_evaluation(pm, ph, tk, xk).map_err(|e| domain(tk, e))?)[m]])
        })?[0];
    }
    Ok(g)
}

fn observe_peaks(
    peaks: &mut [PeakSensitivity; N_CURVES],
    values: &[f64; N_CURVES],
    t: f64,
    mut gradient: impl FnMut(usize) -> Result<Vec<f64>, SimError>,
) -> Result<(), SimError> {
    for m in 0..N_CURVES {
        if values[m] > peaks[m].value {
            peaks[m] = PeakSensitivity { value: values[m], time_s: t, gradient: gradient(m)? };
        }
    }
    Ok(())
}

/// dtau/dp = -(dg/dp + g_y s) / (g_t + g_y f): the numerator along (s, e_p, dq) at fixed t,
/// the denominator along the trajectory's tangent (1, f), both from the stencil.
#[allow(clippy::too_many_arguments)]
fn event_time_derivative(
    par: &SensitivityParameter,
    phase: &Phase,
    dq: &[f64; N_Q],
    event: Event,
    t: f64,
    x: &[f64],
    s: &[f64],
    f: &[f64; N_DIFF],
) -> Result<f64, SimError> {
    let g = |pm: &ModelParams, ph: &Phase, tk: f64, xk: &[f64]| -> Result<[f64; 1], SimError> {
        let ev = ode_evaluation(pm, ph, tk, xk).map_err(|e| domain(tk, e))?;
        Ok([root(pm, ph, event, tk, xk, &ev).unwrap_or(0.0)])
    };
    let numerator = along(par, phase, dq, t, 0.0, x, s, g)?[0];
    // The tangent: a step delta in time with the state moved by delta f, the parameter fixed.
    let delta = 1e-6 * t.max(1e-4);
    let base = par.worlds_base();
    let mut xk = [0.0; N_DIFF];
    let mut denominator = 0.0;
    for (k, w) in STENCIL {
        for j in 0..N_DIFF {
            xk[j] = x[j] + k * delta * f[j];
        }
        denominator += w * g(base, phase, t + k * delta, &xk)?[0];
    }
    denominator /= delta;
    if denominator == 0.0 || !denominator.is_finite() {
        return Err(SimError::OutOfDomain {
            t_s: t,
            message: format!("event {event:?} is crossed tangentially: its time has no derivative"),
        });
    }
    Ok(-numerator / denominator)
}

/// The sensitivities and phase-real sensitivities after the events `flagged` at t (and their
/// cascade): the event map differentiated along (dtau, s + f dtau, e_p, dq), less f+ dtau.
/// Also says whether the perturbed firings take the same branch.
#[allow(clippy::too_many_arguments)]
fn jump(
    par: &SensitivityParameter,
    phase: &Phase,
    dq: &[f64; N_Q],
    flagged: &[Event],
    t: f64,
    x: &[f64],
    s: &[f64],
    f_minus: &[f64; N_DIFF],
    dtau: f64,
) -> Result<(Vec<f64>, [f64; N_Q], bool), SimError> {
    let mut scratch_summary = Summary::default();
    let mut scratch = Vec::new();
    let nominal = event_map(par.worlds_base(), phase, flagged, t, x, &mut scratch_summary, &mut scratch)?;
    let (x_base, ph_base) = (nominal.x, nominal.phase);
    let w: Vec<f64> = (0..N_DIFF).map(|j| s[j] + f_minus[j] * dtau).collect();
    let mut smooth = true;
    let mut dq_after = [0.0; N_Q];
    let q_base = phase_reals(&ph_base);
    let dy = along(par, phase, dq, t, dtau, x, &w, |pm, ph, tk, xk| {
        let (xa, pa) = replay(pm, ph, flagged.len(), &nominal.fired, tk, xk)?;
        if !same_branch(&ph_base, &pa) {
            // A decision inside an event (a body stopping or sliding on) that the perturbed
            // firings take otherwise.
            smooth = false;
        }
        let mut out = [0.0; N_DIFF + N_Q];
        out[..N_DIFF].copy_from_slice(&xa);
        for (o, (qa, qb)) in out[N_DIFF..].iter_mut().zip(phase_reals(&pa).iter().zip(&q_base)) {
            *o = match (qa, qb) {
                (Some(a), Some(_)) => *a,
                _ => 0.0,
            };
        }
        Ok(out)
    })?;
    dq_after.copy_from_slice(&dy[N_DIFF..]);
    let f_plus = rates(par.worlds_base(), &ph_base, t, &x_base).map_err(|e| domain(t, e))?;
    let s_after = (0..N_DIFF).map(|j| dy[j] - f_plus[j] * dtau).collect();
    Ok((s_after, dq_after, smooth))
}

impl SensitivityParameter {
    /// The model constants at the parameter's own value, which every parameter shares.
    fn worlds_base(&self) -> &ModelParams {
        self.base.as_ref()
    }
}

fn golden_section<S: OdeSystem>(
    cvode: &mut Cvode<S>,
    params: &ModelParams,
    phase: &Phase,
    m: usize,
    t0: f64,
    t1: f64,
    buffer: &mut [f64; N_DIFF],
) -> Result<(f64, f64), SimError> {
    let solver_err = |e: SolverError| SimError::Solver { error: Box::new(e), phase: "sensitivity run".into() };
    let mut last = [(0.0, f64::NEG_INFINITY); 2];
    super::peaks::golden_section_max(
        t0,
        t1,
        |t| {
            cvode.interpolate_into(t, 0, buffer).map_err(solver_err)?;
            Ok(curve_values(&ode_evaluation(params, phase, t, buffer).map_err(|e| domain(t, e))?)[m])
        },
        &mut last,
    )?;
    let [(c, fc), (d, fd)] = last;
    Ok(if fc > fd { (c, fc) } else { (d, fd) })
}
