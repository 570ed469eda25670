//! One interface over both SUNDIALS methods, as Cantera's `Integrator` is over
//! `CVodesIntegrator` and `IdasIntegrator` and diffsol's `OdeSolverMethod` over its solvers:
//! code that steps, restarts, interpolates and counts works with [`Cvode`](super::Cvode) and
//! [`Ida`](super::Ida) alike. What only IDA has (variable kinds, constraints, `IDA_Y_INIT`)
//! stays on [`Ida`](super::Ida).

use super::{Outcome, RootDirection, SolverError, SolverOptions, Stats};

/// An integrator of an ODE (CVODES) or a DAE (IDAS) that owns its system.
///
/// The per-step calls ([`Integrator::step`], [`Integrator::solve_to`], [`Integrator::state`],
/// [`Integrator::interpolate_into`], [`Integrator::stats`]) allocate nothing; a root return
/// allocates the `Vec` of directions [`Outcome::Root`] carries.
pub trait Integrator {
    /// The model the callbacks evaluate.
    type System;

    /// The system, e.g. to read or change its phase between calls.
    fn system(&self) -> &Self::System;
    fn system_mut(&mut self) -> &mut Self::System;

    /// Number of states n.
    fn len(&self) -> usize;
    /// Never true: the constructors refuse an empty state vector.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Time of the last returned solution, s.
    fn t(&self) -> f64;
    /// y at [`Integrator::t`].
    fn state(&self) -> &[f64];
    /// y' at [`Integrator::t`]: IDA carries it; CVODE does not (None).
    fn state_derivative(&self) -> Option<&[f64]>;

    /// Takes one internal step towards `t_out` (one-step mode).
    fn step(&mut self, t_out: f64) -> Result<Outcome, SolverError>;
    /// Integrates to `t_out` (interpolating there), or to the first root or stop time before.
    fn solve_to(&mut self, t_out: f64) -> Result<Outcome, SolverError>;
    /// The k-th derivative of the interpolating polynomial at `t` (within the last step) into
    /// `out` (length n), through a persistent SUNDIALS vector: no allocation per call.
    fn interpolate_into(&mut self, t: f64, k: i32, out: &mut [f64]) -> Result<(), SolverError>;

    /// Installs one root function per direction (an empty slice removes them). Only before
    /// the first step after creation or [`Integrator::reinit`]; otherwise an error.
    fn set_roots(&mut self, directions: &[RootDirection]) -> Result<(), SolverError>;
    /// Number of root returns so far.
    fn roots_found(&self) -> i64;
    /// The integrator will not step past `t_stop` (used at known phase changes).
    fn set_stop_time(&mut self, t_stop: f64) -> Result<(), SolverError>;
    /// Maximum BDF order, 1 to 5 (SUNDIALS refuses to raise it above the order at creation).
    fn set_max_order(&mut self, max_order: i32) -> Result<(), SolverError>;
    /// Applies tolerances and step controls as the constructor does; an option left at None
    /// keeps its current value. Only before the first step after creation or
    /// [`Integrator::reinit`] (SUNDIALS' rule for new tolerances); otherwise an error.
    fn set_options(&mut self, options: &SolverOptions) -> Result<(), SolverError>;

    /// Restarts at (t0, y0[, y'0]), keeping tolerances, roots and options (after an event
    /// changes the model's phase). IDA requires `yp0`; CVODE ignores it.
    fn reinit(&mut self, t0: f64, y0: &[f64], yp0: Option<&[f64]>) -> Result<(), SolverError>;
    /// Makes the state consistent after a restart: `IDACalcIC` with `IDA_YA_YDP_INIT` (the
    /// algebraic states and the derivatives of the differential states from the differential
    /// states) for IDA, nothing for CVODE. `t_out1` is the first output time (sets the scale).
    fn make_consistent(&mut self, t_out1: f64) -> Result<(), SolverError>;

    /// Work counters since creation or the last [`Integrator::reinit`] (which resets them).
    fn stats(&self) -> Stats;

    /// Turns on forward sensitivities with respect to `params` (handed to the system before
    /// every evaluation, where SUNDIALS perturbs them for its difference quotients), with
    /// scaling `pbar` and initial sensitivities `ys0` (and their derivatives `yps0`: IDA
    /// requires them, CVODE ignores them). A second call with as many parameters restarts the
    /// sensitivities with the new values; with another count it is
    /// [`SolverError::SensitivityCount`].
    fn enable_sensitivities(
        &mut self,
        params: &[f64],
        pbar: &[f64],
        ys0: &[Vec<f64>],
        yps0: Option<&[Vec<f64>]>,
    ) -> Result<(), SolverError>;
    /// Restarts the sensitivities from `ys0` (and `yps0`) after an event.
    fn reinit_sensitivities(&mut self, ys0: &[Vec<f64>], yps0: Option<&[Vec<f64>]>) -> Result<(), SolverError>;
    /// Number of sensitivity parameters (0 while sensitivities are off).
    fn sensitivity_count(&self) -> usize;
    /// dy/dp_i at [`Integrator::t`] into `out` (length n).
    fn sensitivities_into(&self, i: usize, out: &mut [f64]) -> Result<(), SolverError>;
    /// The k-th time derivative of dy/dp_i at `t` within the last step (the sensitivities'
    /// dense output) into `out` (length n).
    fn sensitivity_at_into(&mut self, t: f64, k: i32, i: usize, out: &mut [f64]) -> Result<(), SolverError>;
}
