//! The two formulations behind one interface for the event loop: any integrator of the solver
//! layer's [`Integrator`] trait, with a model form as its system, read and restarted in the
//! model's full state (differential and algebraic).

use crate::solver::{
    CallbackError, DaeSystem, DenseMatrixView, Integrator, OdeSystem, Outcome, RootDirection, SolverError, Stats,
};

use super::super::assembly::{
    algebraic_from_state, evaluate, gas_volumes, pressures_and_forces_into, Evaluation, OutOfDomain,
};
use super::super::events::ActiveEvents;
use super::super::forms::{DaeForm, OdeForm};
use super::super::params::ModelParams;
use super::super::phase::{Event, Phase, EVENTS};
use super::super::state::*;
use super::peaks::{curve_values, CurveValues};
use super::SimError;

/// The full state of the model: the differential states and the pressures and temperatures.
pub(crate) type FullState = [f64; N_DAE];

/// What the event loop needs of an integrator and its form.
pub(crate) trait Engine {
    fn phase(&self) -> Phase;
    fn t(&self) -> f64;
    /// One internal step towards `t_end`.
    fn step(&mut self, t_end: f64) -> Result<Outcome, SolverError>;
    fn stats(&self) -> Stats;
    /// The full state at the current time.
    fn state_into(&self, out: &mut FullState) -> Result<(), OutOfDomain>;
    /// The full state at `t` inside the last step (dense output).
    fn state_at_into(&mut self, t: f64, out: &mut FullState) -> Result<(), SimError>;
    /// The balance equations at (t, full state).
    fn evaluate(&self, t: f64, y: &FullState) -> Result<Evaluation, OutOfDomain>;
    /// The values of the curves whose maxima the summary reports at (t, full state), from the
    /// pressures, temperatures and forces ([`pressures_and_forces`](super::super::assembly::pressures_and_forces)).
    fn curve_values(&self, t: f64, y: &FullState) -> Result<CurveValues, OutOfDomain>;
    /// [`Engine::curve_values`] at `t` inside the last step, on the dense output (the gas
    /// volumes computed once for the equation of state and the forces).
    fn curve_values_at(&mut self, t: f64) -> Result<CurveValues, SimError>;
    /// Restarts at (t, y) in phase `ph` with consistent initial conditions, with the root
    /// functions of the events that can happen in `ph`.
    fn restart(&mut self, ph: Phase, t: f64, y: &FullState, t_next: f64) -> Result<(), SimError>;
    /// The event of the integrator's root function `i` (of an [`Outcome::Root`]).
    fn root_event(&self, i: usize) -> Event;
}

/// A model form as the event loop sees it: how its integrator's state maps to the full state,
/// and how a full state becomes the integrator's starting point.
pub(crate) trait ModelForm {
    fn phase(&self) -> Phase;
    fn set_phase(&mut self, ph: Phase);
    /// The full state from the integrator's state `y` at `t`.
    fn full_state(&self, t: f64, y: &[f64], out: &mut FullState) -> Result<(), OutOfDomain>;
    /// The curve values at (t, the integrator's state `y`): the full state's pressures and
    /// temperatures and the pressures and forces, as `full_state` and then `curve_values` on
    /// it give them.
    fn curves(&self, t: f64, y: &[f64]) -> Result<CurveValues, OutOfDomain>;
    fn params(&self) -> &ModelParams;
    /// The integrator's (y, y') for a restart from the full state `y`; y' only where the
    /// integrator needs it.
    fn restart_point(&self, t: f64, y: &FullState) -> Result<(FullState, Option<FullState>), OutOfDomain>;
    /// The pressures and forces at (t, full state `y`) in the current phase, if the form still
    /// holds them from a callback at exactly that point (see [`LastEvaluation`]).
    fn forces_at(&self, _t: f64, _y: &FullState) -> Option<&Evaluation> {
        None
    }
    /// The directions of the form's root functions, to register with its integrator: one per
    /// event of [`EVENTS`].
    fn root_directions(&self) -> Vec<RootDirection> {
        EVENTS.iter().map(|e| e.direction()).collect()
    }
    /// The event of root function `i`.
    fn root_event(&self, i: usize) -> Event {
        EVENTS[i]
    }
}

/// Completes a differential state with its pressures and temperatures from the equation of
/// state.
pub(crate) fn full_from_diff(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[f64],
    out: &mut FullState,
) -> Result<(), OutOfDomain> {
    let z = algebraic_from_state(params, ph, t, x)?;
    out[..N_DIFF].copy_from_slice(&x[..N_DIFF]);
    z.write_dae(out);
    Ok(())
}

/// Consistent (y, y') for IDA: algebraic states from the equation of state, derivatives of
/// the differential states from the balance equations (IDACalcIC then polishes them).
pub(crate) fn consistent_dae_start(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    y: &[f64],
) -> Result<(FullState, FullState), OutOfDomain> {
    let mut y0 = [0.0; N_DAE];
    full_from_diff(params, ph, t, &y[..N_DIFF], &mut y0)?;
    let ev = evaluate(params, ph, t, &y0[..N_DIFF], &Algebraic::from_dae(&y0))?;
    let mut yp0 = [0.0; N_DAE];
    yp0[..N_DIFF].copy_from_slice(&ev.rates);
    Ok((y0, yp0))
}

impl ModelForm for DaeForm {
    fn phase(&self) -> Phase {
        self.phase
    }
    fn set_phase(&mut self, ph: Phase) {
        self.phase = ph;
    }
    // The DAE's algebraic states are the integrator's own.
    fn full_state(&self, _t: f64, y: &[f64], out: &mut FullState) -> Result<(), OutOfDomain> {
        out.copy_from_slice(&y[..N_DAE]);
        Ok(())
    }
    fn curves(&self, t: f64, y: &[f64]) -> Result<CurveValues, OutOfDomain> {
        let mut ev = Evaluation::zero();
        self.forces_into(t, y, &mut ev)?;
        Ok(curve_values(&ev))
    }
    fn params(&self) -> &ModelParams {
        &self.params
    }
    fn restart_point(&self, t: f64, y: &FullState) -> Result<(FullState, Option<FullState>), OutOfDomain> {
        let (y0, yp0) = consistent_dae_start(&self.params, &self.phase, t, y)?;
        Ok((y0, Some(yp0)))
    }
}

impl ModelForm for OdeForm {
    fn phase(&self) -> Phase {
        self.phase
    }
    fn set_phase(&mut self, ph: Phase) {
        self.phase = ph;
    }
    // The ODE's state is the differential part; the equation of state gives the rest.
    fn full_state(&self, t: f64, y: &[f64], out: &mut FullState) -> Result<(), OutOfDomain> {
        full_from_diff(&self.params, &self.phase, t, y, out)
    }
    fn curves(&self, t: f64, y: &[f64]) -> Result<CurveValues, OutOfDomain> {
        let mut ev = Evaluation::zero();
        self.forces_into(t, &y[..N_DIFF], &mut ev)?;
        Ok(curve_values(&ev))
    }
    fn params(&self) -> &ModelParams {
        &self.params
    }
    fn restart_point(&self, _t: f64, y: &FullState) -> Result<(FullState, Option<FullState>), OutOfDomain> {
        Ok((*y, None))
    }
}

/// Which of a form's states its integrator holds: all of them, less the load cell's two
/// (`Y_MOUNT`, `YDOT_MOUNT`) when the effect `mount_compliance` is off. Off, they stay 0 with
/// rate 0, but the solver's weighted root-mean-square error norm divides by the number of
/// states it holds: left in, they would change every step size, and a run without the effect
/// would not be the model without it bit for bit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    /// The model index of each solver state, in order (the first `len` entries).
    keep: [usize; N_DAE],
    len: usize,
    /// The number of the form's own states.
    n_model: usize,
    /// The solver index of each model state, None for a state left out.
    solver_index: [Option<usize>; N_DAE],
}

impl Layout {
    /// The layout of a form with `n_model` states (N_DAE for the DAE, N_DIFF for the ODE).
    pub(crate) fn new(params: &ModelParams, n_model: usize) -> Self {
        let mut layout = Layout { keep: [0; N_DAE], len: 0, n_model, solver_index: [None; N_DAE] };
        for i in 0..n_model {
            if params.mount_filter.is_none() && (i == Y_MOUNT || i == YDOT_MOUNT) {
                continue;
            }
            layout.keep[layout.len] = i;
            layout.solver_index[i] = Some(layout.len);
            layout.len += 1;
        }
        layout
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The solver's states of the model vector `model`, into `out[..len]`.
    pub(crate) fn compact<T: Copy>(&self, model: &[T], out: &mut [T]) {
        for (o, &i) in out.iter_mut().zip(&self.keep[..self.len]) {
            *o = model[i];
        }
    }

    /// The solver's states `solver` into their places of the model vector `out`; the states
    /// left out keep the value `out` holds (0).
    pub(crate) fn expand(&self, solver: &[f64], out: &mut [f64]) {
        for (&v, &i) in solver.iter().zip(&self.keep[..self.len]) {
            out[i] = v;
        }
    }
}

/// The point and result of the root functions' last evaluation (their pressures and forces).
/// The integrators evaluate the root functions at the end of every step, at the state they then
/// return, and the event loop needs the full state and the pressures and forces there again:
/// it takes them from here when the time, the phase and every bit of the state match, which
/// makes them the same computation on the same operands (the same bits) done once.
/// Filled in place by the root callbacks (an evaluation is some 500 bytes, and they run at
/// every step).
#[derive(Debug, Clone, Copy)]
struct LastEvaluation {
    /// Whether the rest holds a complete evaluation.
    valid: bool,
    t: f64,
    phase: Phase,
    full: FullState,
    ev: Evaluation,
}

/// The same bits (a compare of f64 would take -0 for 0, and the model may tell them apart).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// A model form as its integrator sees it: the states of its [`Layout`]. The callbacks work
/// in the form's own vectors (buffers held here, so they allocate nothing).
pub(crate) struct SolverForm<F> {
    pub(crate) form: F,
    layout: Layout,
    /// The events of the phase, one root function each (see [`ActiveEvents`]), or every event
    /// (`every_root_function`).
    active: ActiveEvents,
    every_root_function: bool,
    y: FullState,
    yp: FullState,
    r: FullState,
    last: LastEvaluation,
}

impl<F: ModelForm> SolverForm<F> {
    pub(crate) fn new(form: F, layout: Layout, every_root_function: bool) -> Self {
        let active = active_events(&form, every_root_function);
        let phase = form.phase();
        SolverForm {
            form,
            layout,
            active,
            every_root_function,
            y: [0.0; N_DAE],
            yp: [0.0; N_DAE],
            r: [0.0; N_DAE],
            last: LastEvaluation { valid: false, t: 0.0, phase, full: [0.0; N_DAE], ev: Evaluation::zero() },
        }
    }

    /// The last evaluation if it was at `t` in the current phase with the first `model.len()`
    /// entries of its full state equal to `model` to the bit.
    fn last_at(&self, t: f64, model: &[f64]) -> Option<&LastEvaluation> {
        Some(&self.last).filter(|last| {
            last.valid
                && last.t.to_bits() == t.to_bits()
                && last.phase == self.form.phase()
                && same_bits(&last.full[..model.len()], model)
        })
    }
}

fn active_events<F: ModelForm>(form: &F, every_root_function: bool) -> ActiveEvents {
    if every_root_function {
        ActiveEvents::every()
    } else {
        ActiveEvents::new(form.params(), &form.phase())
    }
}

fn recoverable(e: OutOfDomain) -> CallbackError {
    CallbackError::Recoverable(e.0)
}

impl DaeSystem for SolverForm<DaeForm> {
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        self.layout.expand(y, &mut self.y);
        self.layout.expand(yp, &mut self.yp);
        self.form.residual(t, &self.y, &self.yp, &mut self.r)?;
        self.layout.compact(&self.r, r);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        self.form.state_name(*self.layout.keep[..self.layout.len].get(i)?)
    }

    fn has_jacobian(&self) -> bool {
        true
    }

    fn jacobian(
        &mut self,
        t: f64,
        cj: f64,
        y: &[f64],
        _yp: &[f64],
        _r: &[f64],
        jac: &mut DenseMatrixView<'_>,
    ) -> Result<(), CallbackError> {
        self.layout.expand(y, &mut self.y);
        let at = self.layout.solver_index;
        self.form
            .jacobian_entries(t, cj, &self.y, |i, j, v| {
                if let (Some(a), Some(b)) = (at[i], at[j]) {
                    jac.set(a, b, v);
                }
            })
            .map_err(recoverable)
    }

    // The root functions of the phase's events, keeping the pressures and forces.
    fn roots(&mut self, t: f64, y: &[f64], _yp: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        self.layout.expand(y, &mut self.y);
        let last = &mut self.last;
        last.valid = false;
        self.form.forces_into(t, &self.y, &mut last.ev).map_err(recoverable)?;
        self.active.values_into(&self.form.params, &self.form.phase, t, &self.y[..N_DIFF], &last.ev, g);
        (last.t, last.phase, last.full, last.valid) = (t, self.form.phase, self.y, true);
        Ok(())
    }
}

impl OdeSystem for SolverForm<OdeForm> {
    fn rhs(&mut self, t: f64, x: &[f64], xdot: &mut [f64]) -> Result<(), CallbackError> {
        self.layout.expand(x, &mut self.y[..N_DIFF]);
        self.form.rhs(t, &self.y[..N_DIFF], &mut self.r[..N_DIFF])?;
        self.layout.compact(&self.r[..N_DIFF], xdot);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        self.form.state_name(*self.layout.keep[..self.layout.len].get(i)?)
    }

    fn has_jacobian(&self) -> bool {
        true
    }

    fn jacobian(&mut self, t: f64, x: &[f64], _fx: &[f64], jac: &mut DenseMatrixView<'_>) -> Result<(), CallbackError> {
        self.layout.expand(x, &mut self.y[..N_DIFF]);
        let at = self.layout.solver_index;
        self.form
            .jacobian_entries(t, &self.y[..N_DIFF], |i, j, v| {
                if let (Some(a), Some(b)) = (at[i], at[j]) {
                    jac.set(a, b, v);
                }
            })
            .map_err(recoverable)
    }

    // The root functions of the phase's events, keeping the pressures and forces and the full
    // state of the equation of state (as full_from_diff completes it).
    fn roots(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        self.layout.expand(x, &mut self.y[..N_DIFF]);
        let x = &self.y[..N_DIFF];
        let last = &mut self.last;
        last.valid = false;
        let z = self.form.forces_into(t, x, &mut last.ev).map_err(recoverable)?;
        self.active.values_into(&self.form.params, &self.form.phase, t, x, &last.ev, g);
        last.full[..N_DIFF].copy_from_slice(x);
        z.write_dae(&mut last.full);
        (last.t, last.phase, last.valid) = (t, self.form.phase, true);
        Ok(())
    }
}

impl<F: ModelForm> ModelForm for SolverForm<F> {
    fn phase(&self) -> Phase {
        self.form.phase()
    }
    fn set_phase(&mut self, ph: Phase) {
        self.last.valid = false;
        self.form.set_phase(ph);
        self.active = active_events(&self.form, self.every_root_function);
    }
    fn full_state(&self, t: f64, y: &[f64], out: &mut FullState) -> Result<(), OutOfDomain> {
        let mut model = [0.0; N_DAE];
        self.layout.expand(y, &mut model);
        let model = &model[..self.layout.n_model];
        if let Some(last) = self.last_at(t, model) {
            *out = last.full;
            return Ok(());
        }
        self.form.full_state(t, model, out)
    }
    fn curves(&self, t: f64, y: &[f64]) -> Result<CurveValues, OutOfDomain> {
        let mut model = [0.0; N_DAE];
        self.layout.expand(y, &mut model);
        let model = &model[..self.layout.n_model];
        if let Some(last) = self.last_at(t, model) {
            return Ok(curve_values(&last.ev));
        }
        self.form.curves(t, model)
    }
    fn forces_at(&self, t: f64, y: &FullState) -> Option<&Evaluation> {
        self.last_at(t, y).map(|last| &last.ev)
    }
    // Only the events that can happen in the phase (see ActiveEvents).
    fn root_directions(&self) -> Vec<RootDirection> {
        self.active.events().map(|e| e.direction()).collect()
    }
    fn root_event(&self, i: usize) -> Event {
        self.active.event(i)
    }
    fn params(&self) -> &ModelParams {
        self.form.params()
    }
    // The integrator's (y, y') in its own layout, in the first `len` entries.
    fn restart_point(&self, t: f64, y: &FullState) -> Result<(FullState, Option<FullState>), OutOfDomain> {
        let (y0, yp0) = self.form.restart_point(t, y)?;
        let mut y_solver = [0.0; N_DAE];
        self.layout.compact(&y0, &mut y_solver);
        let yp_solver = yp0.map(|yp0| {
            let mut out = [0.0; N_DAE];
            self.layout.compact(&yp0, &mut out);
            out
        });
        Ok((y_solver, yp_solver))
    }
}

/// An integrator of the solver layer driving a model form.
pub(crate) struct SolverEngine<I> {
    pub(crate) integrator: I,
    /// Dense output of the integrator's own state (N_DAE for IDA, N_DIFF for CVODE).
    dense: FullState,
}

impl<I: Integrator> SolverEngine<I> {
    pub(crate) fn new(integrator: I) -> Self {
        SolverEngine { integrator, dense: [0.0; N_DAE] }
    }
    fn solver_err(&self, e: SolverError) -> SimError
    where
        I::System: ModelForm,
    {
        SimError::Solver { error: Box::new(e), phase: super::describe_phase(&self.integrator.system().phase()) }
    }
}

impl<I> Engine for SolverEngine<I>
where
    I: Integrator,
    I::System: ModelForm,
{
    fn phase(&self) -> Phase {
        self.integrator.system().phase()
    }
    fn t(&self) -> f64 {
        self.integrator.t()
    }
    fn step(&mut self, t_end: f64) -> Result<Outcome, SolverError> {
        self.integrator.step(t_end)
    }
    fn stats(&self) -> Stats {
        self.integrator.stats()
    }
    fn state_into(&self, out: &mut FullState) -> Result<(), OutOfDomain> {
        self.integrator.system().full_state(self.integrator.t(), self.integrator.state(), out)
    }
    fn state_at_into(&mut self, t: f64, out: &mut FullState) -> Result<(), SimError> {
        let n = self.integrator.len();
        if let Err(e) = self.integrator.interpolate_into(t, 0, &mut self.dense[..n]) {
            return Err(self.solver_err(e));
        }
        self.integrator
            .system()
            .full_state(t, &self.dense[..n], out)
            .map_err(|e| SimError::OutOfDomain { t_s: t, message: e.0 })
    }
    fn curve_values_at(&mut self, t: f64) -> Result<CurveValues, SimError> {
        let n = self.integrator.len();
        if let Err(e) = self.integrator.interpolate_into(t, 0, &mut self.dense[..n]) {
            return Err(self.solver_err(e));
        }
        self.integrator.system().curves(t, &self.dense[..n]).map_err(|e| SimError::OutOfDomain { t_s: t, message: e.0 })
    }
    // The full state already holds the pressures and temperatures (the integrator's own for
    // IDA, the equation of state's for CVODE, solved in `full_state`): not solved again here.
    fn evaluate(&self, t: f64, y: &FullState) -> Result<Evaluation, OutOfDomain> {
        let form = self.integrator.system();
        evaluate(form.params(), &form.phase(), t, &y[..N_DIFF], &Algebraic::from_dae(y))
    }
    fn curve_values(&self, t: f64, y: &FullState) -> Result<CurveValues, OutOfDomain> {
        let form = self.integrator.system();
        if let Some(ev) = form.forces_at(t, y) {
            return Ok(curve_values(ev));
        }
        let mut ev = Evaluation::zero();
        let x = &y[..N_DIFF];
        let gas = gas_volumes(form.params(), &form.phase(), t, x);
        pressures_and_forces_into(form.params(), &form.phase(), t, x, &Algebraic::from_dae(y), &gas, &mut ev)?;
        Ok(curve_values(&ev))
    }
    fn restart(&mut self, ph: Phase, t: f64, y: &FullState, t_next: f64) -> Result<(), SimError> {
        self.integrator.system_mut().set_phase(ph);
        let (y0, yp0) =
            self.integrator.system().restart_point(t, y).map_err(|e| SimError::OutOfDomain { t_s: t, message: e.0 })?;
        let n = self.integrator.len();
        let directions = self.integrator.system().root_directions();
        let result = self
            .integrator
            .reinit(t, &y0[..n], yp0.as_ref().map(|v| &v[..n]))
            .and_then(|()| self.integrator.set_roots(&directions))
            .and_then(|()| self.integrator.make_consistent(t_next));
        result.map_err(|e| self.solver_err(e))
    }
    fn root_event(&self, i: usize) -> Event {
        self.integrator.system().root_event(i)
    }
}
