//! The two formulations of the one model. Both call [`evaluate`] for every rate and
//! [`root_values`] for every event: there is no second copy of the physics.
//! - [`DaeForm`]: index-1 DAE in residual form for IDA, with the pressures and temperatures of
//!   both gas volumes as algebraic states tied by the Noble-Abel equation of state;
//! - [`OdeForm`]: the explicit ODE in the conserved states for CVODE, with the equation of
//!   state solved explicitly inside the right-hand side.

use std::sync::Arc;

use crate::solver::{CallbackError, DaeSystem, OdeSystem};

use super::assembly::{algebraic_from_state, algebraic_residuals, evaluate, Evaluation, OutOfDomain};
use super::events::root_values;
use super::params::ModelParams;
use super::phase::Phase;
use super::state::{Algebraic, N_DAE, N_DIFF, P_GG, STATES};

fn recoverable(e: OutOfDomain) -> CallbackError {
    CallbackError::Recoverable(e.0)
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
}

impl DaeSystem for DaeForm {
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        let ev = self.evaluate(t, y).map_err(recoverable)?;
        for i in 0..N_DIFF {
            r[i] = yp[i] - ev.rates[i];
        }
        let alg = algebraic_residuals(&self.params, &self.phase, t, &y[..N_DIFF], &Algebraic::from_dae(y));
        r[P_GG..N_DAE].copy_from_slice(&[alg[1], alg[0], alg[3], alg[2]]);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        STATES.get(i).map(|s| s.name)
    }

    fn roots(&mut self, t: f64, y: &[f64], _yp: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        let ev = self.evaluate(t, y).map_err(recoverable)?;
        g.copy_from_slice(&root_values(&self.params, &self.phase, t, &y[..N_DIFF], &ev));
        Ok(())
    }
}

/// The model as y' = f(t, y) for CVODE.
pub struct OdeForm {
    pub params: Arc<ModelParams>,
    pub phase: Phase,
}

impl OdeForm {
    pub fn evaluate(&self, t: f64, x: &[f64]) -> Result<Evaluation, OutOfDomain> {
        let z = algebraic_from_state(&self.params, &self.phase, t, x)?;
        evaluate(&self.params, &self.phase, t, x, &z)
    }
}

impl OdeSystem for OdeForm {
    fn rhs(&mut self, t: f64, x: &[f64], xdot: &mut [f64]) -> Result<(), CallbackError> {
        let ev = self.evaluate(t, x).map_err(recoverable)?;
        xdot.copy_from_slice(&ev.rates);
        Ok(())
    }

    fn state_name(&self, i: usize) -> Option<&str> {
        STATES[..N_DIFF].get(i).map(|s| s.name)
    }

    fn roots(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        let ev = self.evaluate(t, x).map_err(recoverable)?;
        g.copy_from_slice(&root_values(&self.params, &self.phase, t, x, &ev));
        Ok(())
    }
}
