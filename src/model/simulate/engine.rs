//! The two formulations behind one interface for the event loop: the integrator with its
//! model form, read and restarted in the model's full state (differential and algebraic).

use crate::solver::{Cvode, Ida, Outcome, SolverError, Stats};

use super::super::assembly::{algebraic_from_state, evaluate, Evaluation, OutOfDomain};
use super::super::forms::{DaeForm, OdeForm};
use super::super::params::ModelParams;
use super::super::phase::Phase;
use super::super::state::*;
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
    fn state_into(&self, params: &ModelParams, out: &mut FullState) -> Result<(), OutOfDomain>;
    /// The full state at `t` inside the last step (dense output).
    fn state_at_into(&mut self, params: &ModelParams, t: f64, out: &mut FullState) -> Result<(), SimError>;
    /// The balance equations at (t, full state).
    fn evaluate(&self, t: f64, y: &FullState) -> Result<Evaluation, OutOfDomain>;
    /// Restarts at (t, y) in phase `ph` with consistent initial conditions.
    fn restart(&mut self, params: &ModelParams, ph: Phase, t: f64, y: &FullState, t_next: f64) -> Result<(), SimError>;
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

fn solver_err(e: SolverError, ph: &Phase) -> SimError {
    SimError::Solver { error: Box::new(e), phase: super::describe_phase(ph) }
}

fn domain_err(t: f64, e: OutOfDomain) -> SimError {
    SimError::OutOfDomain { t_s: t, message: e.0 }
}

/// IDA on the DAE form: the algebraic states are the integrator's own.
pub(crate) struct IdaEngine {
    pub(crate) ida: Box<Ida<DaeForm>>,
}

impl Engine for IdaEngine {
    fn phase(&self) -> Phase {
        self.ida.system().phase
    }
    fn t(&self) -> f64 {
        self.ida.t()
    }
    fn step(&mut self, t_end: f64) -> Result<Outcome, SolverError> {
        self.ida.step(t_end)
    }
    fn stats(&self) -> Stats {
        self.ida.stats()
    }
    fn state_into(&self, _params: &ModelParams, out: &mut FullState) -> Result<(), OutOfDomain> {
        out.copy_from_slice(self.ida.y());
        Ok(())
    }
    fn state_at_into(&mut self, _params: &ModelParams, t: f64, out: &mut FullState) -> Result<(), SimError> {
        let ph = self.phase();
        let y = self.ida.dky(t, 0).map_err(|e| solver_err(e, &ph))?;
        out.copy_from_slice(&y);
        Ok(())
    }
    fn evaluate(&self, t: f64, y: &FullState) -> Result<Evaluation, OutOfDomain> {
        self.ida.system().evaluate(t, y)
    }
    fn restart(&mut self, params: &ModelParams, ph: Phase, t: f64, y: &FullState, t_next: f64) -> Result<(), SimError> {
        self.ida.system_mut().phase = ph;
        let (y0, yp0) = consistent_dae_start(params, &ph, t, y).map_err(|e| domain_err(t, e))?;
        self.ida.reinit(t, &y0, &yp0).map_err(|e| solver_err(e, &ph))?;
        self.ida.calc_ic(t_next).map_err(|e| solver_err(e, &ph))?;
        Ok(())
    }
}

/// CVODE on the ODE form: the algebraic states follow from the equation of state.
pub(crate) struct CvodeEngine {
    pub(crate) cvode: Box<Cvode<OdeForm>>,
}

impl Engine for CvodeEngine {
    fn phase(&self) -> Phase {
        self.cvode.system().phase
    }
    fn t(&self) -> f64 {
        self.cvode.t()
    }
    fn step(&mut self, t_end: f64) -> Result<Outcome, SolverError> {
        self.cvode.step(t_end)
    }
    fn stats(&self) -> Stats {
        self.cvode.stats()
    }
    fn state_into(&self, params: &ModelParams, out: &mut FullState) -> Result<(), OutOfDomain> {
        full_from_diff(params, &self.phase(), self.cvode.t(), self.cvode.y(), out)
    }
    fn state_at_into(&mut self, params: &ModelParams, t: f64, out: &mut FullState) -> Result<(), SimError> {
        let ph = self.phase();
        let x = self.cvode.dky(t, 0).map_err(|e| solver_err(e, &ph))?;
        full_from_diff(params, &ph, t, &x, out).map_err(|e| domain_err(t, e))
    }
    fn evaluate(&self, t: f64, y: &FullState) -> Result<Evaluation, OutOfDomain> {
        self.cvode.system().evaluate(t, &y[..N_DIFF])
    }
    fn restart(
        &mut self,
        _params: &ModelParams,
        ph: Phase,
        t: f64,
        y: &FullState,
        _t_next: f64,
    ) -> Result<(), SimError> {
        self.cvode.system_mut().phase = ph;
        self.cvode.reinit(t, &y[..N_DIFF]).map_err(|e| solver_err(e, &ph))
    }
}
