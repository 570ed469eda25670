//! The two formulations of the one model. Both call [`evaluate_with_gas_into`] for every rate
//! and [`root_values`] for every event, on
//! [`pressures_and_forces`](super::assembly::pressures_and_forces) (the part of the evaluation
//! the root functions read): there is no second copy of the physics.
//! - [`DaeForm`]: index-1 DAE in residual form for IDA, with the pressures and temperatures of
//!   both gas volumes as algebraic states tied by the Noble-Abel equation of state;
//! - [`OdeForm`]: the explicit ODE in the conserved states for CVODE, with the equation of
//!   state solved explicitly inside the right-hand side.
//!
//! Both give the solver an exact Jacobian: the same residual evaluated once in dual numbers
//! seeded on every state (forward-mode automatic differentiation, docs/model.md §18), in
//! place of SUNDIALS' difference quotients. The dual numbers have a static size, so they live
//! on the stack and the callbacks allocate nothing.

use std::sync::Arc;

use num_dual::DualSVec64;

use crate::solver::{CallbackError, DaeSystem, DenseMatrixView, OdeSystem};

use super::assembly::{
    algebraic_from_gas, algebraic_residuals, evaluate, evaluate_with_gas_into, gas_volumes, pressures_and_forces_into,
    Evaluation, OutOfDomain,
};
use super::events::root_values;
use super::params::ModelParams;
use super::phase::Phase;
use super::state::{Algebraic, N_DAE, N_DIFF, STATES};

fn recoverable(e: OutOfDomain) -> CallbackError {
    CallbackError::Recoverable(e.0)
}

/// A dual number carrying the derivatives with respect to all `N` states.
type Seeded<const N: usize> = DualSVec64<N>;

/// The state `y` as dual numbers, state `j` seeded with the unit vector `e_j`.
fn seeded<const N: usize>(y: &[f64]) -> [Seeded<N>; N] {
    let mut out = [Seeded::<N>::from_re(0.0); N];
    for (j, (d, &v)) in out.iter_mut().zip(y).enumerate() {
        *d = Seeded::<N>::from_re(v).derivative(j);
    }
    out
}

/// The derivative of `value` with respect to state `j` (0 where it does not depend on the
/// state: num-dual leaves the derivative part of such a value empty).
fn partial<const N: usize>(value: &Seeded<N>, j: usize) -> f64 {
    value.eps.0.as_ref().map_or(0.0, |d| d[j])
}

/// Rejects a Jacobian with an entry that is not finite (the solver retries with a smaller
/// step, as for a residual outside the domain).
fn finite(i: usize, j: usize, v: f64) -> Result<f64, OutOfDomain> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(OutOfDomain(format!("Jacobian entry ({i}, {j}) = {v} is not finite")))
    }
}

/// The model as F(t, y, y') = 0 for IDA.
pub struct DaeForm {
    pub params: Arc<ModelParams>,
    pub phase: Phase,
}

impl DaeForm {
    pub fn evaluate(&self, t: f64, y: &[f64]) -> Result<Evaluation, OutOfDomain> {
        evaluate(&self.params, &self.phase, t, &y[..N_DIFF], &Algebraic::from_dae(y))
    }

    /// The root functions at (t, y) into `g`, and the pressures and forces they were computed
    /// from ([`pressures_and_forces`](super::assembly::pressures_and_forces): the root functions read nothing else of the evaluation).
    pub fn roots_and_forces(&self, t: f64, y: &[f64], g: &mut [f64]) -> Result<Evaluation, OutOfDomain> {
        let ev = self.forces(t, y)?;
        g.copy_from_slice(&root_values(&self.params, &self.phase, t, &y[..N_DIFF], &ev));
        Ok(ev)
    }

    /// The pressures and forces at (t, y) ([`pressures_and_forces`](super::assembly::pressures_and_forces)), which the root functions
    /// read.
    pub fn forces(&self, t: f64, y: &[f64]) -> Result<Evaluation, OutOfDomain> {
        let mut ev = Evaluation::zero();
        self.forces_into(t, y, &mut ev)?;
        Ok(ev)
    }

    /// [`DaeForm::forces`] into `ev`, which it first sets to [`Evaluation::zero`].
    pub fn forces_into(&self, t: f64, y: &[f64], ev: &mut Evaluation) -> Result<(), OutOfDomain> {
        let x = &y[..N_DIFF];
        *ev = Evaluation::zero();
        let gas = gas_volumes(&self.params, &self.phase, t, x);
        pressures_and_forces_into(&self.params, &self.phase, t, x, &Algebraic::from_dae(y), &gas, ev).map(|_| ())
    }

    /// The exact iteration matrix `dF/dy + cj dF/dy'` at (t, y), entry (i, j) handed to `set`.
    /// F is linear in y' with `dF/dy' = diag(1, .., 1, 0, 0, 0, 0)` (the differential states,
    /// then the algebraic ones), and `dF/dy` comes from one evaluation of the residual in dual
    /// numbers seeded on all N_DAE states. F does not depend on y' otherwise, so y' is not needed.
    pub fn jacobian_entries(
        &self,
        t: f64,
        cj: f64,
        y: &[f64],
        mut set: impl FnMut(usize, usize, f64),
    ) -> Result<(), OutOfDomain> {
        let yd = seeded::<N_DAE>(y);
        let x = &yd[..N_DIFF];
        let z = Algebraic::from_dae(&yd);
        let gas = gas_volumes(&self.params, &self.phase, t, x);
        let mut ev = Evaluation::zero();
        evaluate_with_gas_into(&self.params, &self.phase, t, x, &z, &gas, &mut ev)?;
        let mut rows = [Seeded::<N_DAE>::from_re(0.0); N_DAE];
        for (row, rate) in rows.iter_mut().zip(&ev.rates) {
            *row = -*rate;
        }
        algebraic_residuals(&gas, x, &z).write_dae(&mut rows);
        for (i, row) in rows.iter().enumerate() {
            for j in 0..N_DAE {
                let yp_term = if i == j && i < N_DIFF { cj } else { 0.0 };
                set(i, j, finite(i, j, partial(row, j) + yp_term)?);
            }
        }
        Ok(())
    }
}

impl DaeSystem for DaeForm {
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        let x = &y[..N_DIFF];
        let z = Algebraic::from_dae(y);
        let gas = gas_volumes(&self.params, &self.phase, t, x);
        // In place: the evaluation is some 500 bytes, and a residual is called at every
        // Newton iteration.
        let mut ev = Evaluation::zero();
        evaluate_with_gas_into(&self.params, &self.phase, t, x, &z, &gas, &mut ev).map_err(recoverable)?;
        for i in 0..N_DIFF {
            r[i] = yp[i] - ev.rates[i];
        }
        algebraic_residuals(&gas, x, &z).write_dae(r);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        STATES.get(i).map(|s| s.name)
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
        self.jacobian_entries(t, cj, y, |i, j, v| jac.set(i, j, v)).map_err(recoverable)
    }

    fn roots(&mut self, t: f64, y: &[f64], _yp: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        self.roots_and_forces(t, y, g).map(|_| ()).map_err(recoverable)
    }
}

/// The ODE form's evaluation at (t, x) in phase `ph`: the equation of state solved explicitly,
/// then the balances (what [`OdeForm::evaluate`] and the forward sensitivities' stencils run).
pub fn ode_evaluation(params: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> Result<Evaluation, OutOfDomain> {
    let mut ev = Evaluation::zero();
    ode_evaluation_into(params, ph, t, x, &mut ev)?;
    Ok(ev)
}

/// [`ode_evaluation`] into `ev`, which must come in as [`Evaluation::zero`]: in place for the
/// right-hand side, called at every Newton iteration (an evaluation is some 500 bytes).
fn ode_evaluation_into(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[f64],
    ev: &mut Evaluation,
) -> Result<(), OutOfDomain> {
    let gas = gas_volumes(params, ph, t, x);
    let z = algebraic_from_gas(&gas, t, x)?;
    evaluate_with_gas_into(params, ph, t, x, &z, &gas, ev)
}

/// The model as y' = f(t, y) for CVODE.
pub struct OdeForm {
    pub params: Arc<ModelParams>,
    pub phase: Phase,
}

impl OdeForm {
    pub fn evaluate(&self, t: f64, x: &[f64]) -> Result<Evaluation, OutOfDomain> {
        ode_evaluation(&self.params, &self.phase, t, x)
    }

    /// The root functions at (t, x) into `g`, and the pressures and temperatures and the
    /// pressures and forces they were computed from ([`pressures_and_forces`](super::assembly::pressures_and_forces): the root
    /// functions read nothing else of the evaluation).
    pub fn roots_and_forces(&self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(Algebraic, Evaluation), OutOfDomain> {
        let (z, ev) = self.forces(t, x)?;
        g.copy_from_slice(&root_values(&self.params, &self.phase, t, x, &ev));
        Ok((z, ev))
    }

    /// The pressures and temperatures at (t, x) from the equation of state, and the pressures
    /// and forces ([`pressures_and_forces`](super::assembly::pressures_and_forces)), which the root functions read.
    pub fn forces(&self, t: f64, x: &[f64]) -> Result<(Algebraic, Evaluation), OutOfDomain> {
        let mut ev = Evaluation::zero();
        let z = self.forces_into(t, x, &mut ev)?;
        Ok((z, ev))
    }

    /// [`OdeForm::forces`] into `ev`, which it first sets to [`Evaluation::zero`]; returns the
    /// pressures and temperatures.
    pub fn forces_into(&self, t: f64, x: &[f64], ev: &mut Evaluation) -> Result<Algebraic, OutOfDomain> {
        *ev = Evaluation::zero();
        let gas = gas_volumes(&self.params, &self.phase, t, x);
        let z = algebraic_from_gas(&gas, t, x)?;
        pressures_and_forces_into(&self.params, &self.phase, t, x, &z, &gas, ev)?;
        Ok(z)
    }

    /// The exact Jacobian `df/dx` at (t, x), entry (i, j) handed to `set`: one evaluation of the
    /// right-hand side in dual numbers seeded on the N_DIFF differential states, the equation of
    /// state solved inside it, so the pressures and temperatures carry their derivatives.
    pub fn jacobian_entries(
        &self,
        t: f64,
        x: &[f64],
        mut set: impl FnMut(usize, usize, f64),
    ) -> Result<(), OutOfDomain> {
        let xd = seeded::<N_DIFF>(x);
        let gas = gas_volumes(&self.params, &self.phase, t, &xd);
        let z = algebraic_from_gas(&gas, t, &xd)?;
        let mut ev = Evaluation::zero();
        evaluate_with_gas_into(&self.params, &self.phase, t, &xd, &z, &gas, &mut ev)?;
        for (i, rate) in ev.rates.iter().enumerate() {
            for j in 0..N_DIFF {
                set(i, j, finite(i, j, partial(rate, j))?);
            }
        }
        Ok(())
    }
}

impl OdeSystem for OdeForm {
    fn rhs(&mut self, t: f64, x: &[f64], xdot: &mut [f64]) -> Result<(), CallbackError> {
        let mut ev = Evaluation::zero();
        ode_evaluation_into(&self.params, &self.phase, t, x, &mut ev).map_err(recoverable)?;
        xdot.copy_from_slice(&ev.rates);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        STATES[..N_DIFF].get(i).map(|s| s.name)
    }

    fn has_jacobian(&self) -> bool {
        true
    }

    fn jacobian(&mut self, t: f64, x: &[f64], _fx: &[f64], jac: &mut DenseMatrixView<'_>) -> Result<(), CallbackError> {
        self.jacobian_entries(t, x, |i, j, v| jac.set(i, j, v)).map_err(recoverable)
    }

    fn roots(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        self.roots_and_forces(t, x, g).map(|_| ()).map_err(recoverable)
    }
}
