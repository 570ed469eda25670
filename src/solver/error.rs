//! Every SUNDIALS return flag becomes a [`SolverError`] that names the flag, the function that
//! returned it, the simulated time, what the flag means, SUNDIALS' own message and, after an
//! error-test or convergence failure or too much work, the states with the largest weighted
//! local errors (as Cantera's `getErrorInfo` reports them).

use std::fmt;
use std::os::raw::{c_char, c_long, c_void};

use super::linear_solver::linear_solver_flag;
use super::{sys, LinearSolverKind};

/// Which SUNDIALS integrator raised an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Cvode,
    Ida,
}

impl Method {
    /// What a flag of this method means and what usually helps.
    pub fn meaning(self, flag: i32) -> &'static str {
        match self {
            Method::Cvode => cvode_meaning(flag),
            Method::Ida => ida_meaning(flag),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Cvode => "CVODES",
            Method::Ida => "IDAS",
        })
    }
}

/// One state's share of the local error at a failure: the estimated local error of the last
/// step times the state's error weight 1 / (rtol |y_i| + atol_i), so 1 is the tolerance.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalError {
    /// Index of the state in the solver's vector.
    pub index: usize,
    /// The state's name, when the system gives one (`OdeSystem::state_name`,
    /// `DaeSystem::state_name`).
    pub name: Option<String>,
    /// The state's value at the time the solver stopped.
    pub value: f64,
    /// |error weight x estimated local error|.
    pub weighted_error: f64,
}

impl fmt::Display for LocalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.name {
            Some(name) => write!(f, "{name} (y[{}] = {:.6e})", self.index, self.value)?,
            None => write!(f, "y[{}] = {:.6e}", self.index, self.value)?,
        }
        write!(f, " weighted error {:.3e}", self.weighted_error)
    }
}

/// A failure of the solver layer.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverError {
    /// A SUNDIALS function returned a negative flag.
    Flag {
        integrator: Method,
        /// The SUNDIALS function that returned the flag, e.g. `CVode`.
        function: &'static str,
        flag: i32,
        /// SUNDIALS' name of the flag, e.g. `CV_TOO_MUCH_WORK`.
        name: String,
        /// Simulated time the integrator had reached, in s.
        t_s: f64,
        /// The message SUNDIALS' error handler reported, if any.
        sundials_message: Option<String>,
        /// The last trial state the model rejected as out of its range before SUNDIALS gave
        /// up, if any: usually the physical reason for the failure.
        model_note: Option<String>,
        /// After an error-test or convergence failure or too much work: the states with the
        /// largest weighted local errors, largest first (empty for other flags).
        largest_local_errors: Vec<LocalError>,
    },
    /// A user callback (right-hand side, residual, Jacobian, root function) failed fatally
    /// or panicked; SUNDIALS stopped and this is the callback's own report.
    Callback { integrator: Method, function: &'static str, flag: i32, message: String, t_s: f64 },
    /// `enable_sensitivities` was called again with another number of parameters (SUNDIALS
    /// re-initialises sensitivities only with the count they were created with).
    SensitivityCount { integrator: Method, enabled: usize, requested: usize },
    /// A linear solver's `SUNLinSolSetup` or `SUNLinSolSolve`, called directly (not by an
    /// integrator, which handles these flags itself), returned a flag other than success. A
    /// positive flag is recoverable: `SUNLS_LUFACT_FAIL` (808) is a singular matrix, with the
    /// 1-based column of the zero pivot in `last_flag`.
    LinearSolver { solver: LinearSolverKind, function: &'static str, flag: i32, last_flag: i64 },
    /// SUNDIALS could not allocate an object (a constructor returned NULL).
    Allocation { what: &'static str },
    /// The caller gave the solver layer inconsistent input (wrong vector length, ...).
    InvalidInput(String),
}

impl fmt::Display for SolverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolverError::Flag {
                integrator,
                function,
                flag,
                name,
                t_s,
                sundials_message,
                model_note,
                largest_local_errors,
            } => {
                let meaning = integrator.meaning(*flag);
                write!(f, "{integrator} {function} failed at t = {t_s:.9e} s with {name} ({flag}): {meaning}")?;
                if let Some(m) = sundials_message {
                    write!(f, " [SUNDIALS: {}]", m.trim())?;
                }
                if let Some(m) = model_note {
                    write!(f, " [last rejected trial state: {m}]")?;
                }
                if let Some((first, rest)) = largest_local_errors.split_first() {
                    write!(f, " [largest weighted local errors: {first}")?;
                    for e in rest {
                        write!(f, "; {e}")?;
                    }
                    f.write_str("]")?;
                }
                Ok(())
            }
            SolverError::Callback { integrator, function, flag, message, t_s } => write!(
                f,
                "{integrator} {function} stopped at t = {t_s:.9e} s because a model callback failed (flag {flag}): {message}"
            ),
            SolverError::SensitivityCount { integrator, enabled, requested } => write!(
                f,
                "{integrator} sensitivities are on for {enabled} parameters; enable_sensitivities again \
                 with {requested} cannot re-initialise them (give {enabled} parameters)"
            ),
            SolverError::LinearSolver { solver, function, flag, last_flag } => {
                let (name, meaning) = linear_solver_flag(*flag);
                write!(
                    f,
                    "the {solver} linear solver's {function} returned {name} ({flag}, last flag {last_flag}): {meaning}"
                )
            }
            SolverError::Allocation { what } => write!(f, "SUNDIALS could not allocate {what}"),
            SolverError::InvalidInput(m) => write!(f, "invalid solver input: {m}"),
        }
    }
}

impl std::error::Error for SolverError {}

impl SolverError {
    /// The flag SUNDIALS returned, when the error came from SUNDIALS.
    pub fn flag(&self) -> Option<i32> {
        match self {
            SolverError::Flag { flag, .. } | SolverError::Callback { flag, .. } => Some(*flag),
            _ => None,
        }
    }
}

extern "C" {
    fn free(p: *mut c_void);
}

/// SUNDIALS' name of a flag (the string returned by `*GetReturnFlagName` is malloc'd).
pub(crate) fn flag_name(get: unsafe extern "C" fn(c_long) -> *mut c_char, flag: i32) -> String {
    // SAFETY: the *GetReturnFlagName functions return a malloc'd NUL-terminated string (or NULL)
    // that the caller owns and must free (SUNDIALS 6 docs of CVodeGetReturnFlagName).
    unsafe {
        let p = get(flag as c_long);
        if p.is_null() {
            return format!("flag {flag}");
        }
        let s = std::ffi::CStr::from_ptr(p).to_string_lossy().into_owned();
        free(p as *mut c_void);
        s
    }
}

/// What a CVODE(S) flag means, in words a user can act on.
fn cvode_meaning(flag: i32) -> &'static str {
    match flag {
        sys::CV_TOO_MUCH_WORK => "the solver took max_steps internal steps before reaching the output time; raise max_steps or check the model for a stiff or singular phase",
        sys::CV_TOO_MUCH_ACC => "the solver could not satisfy the accuracy demanded; the tolerances are too tight for double precision",
        sys::CV_ERR_FAILURE => "error test failed repeatedly or with |h| = hmin; the solution may be discontinuous without an event, or a singularity is near",
        sys::CV_CONV_FAILURE => "the nonlinear (Newton) iteration failed to converge repeatedly or with |h| = hmin",
        sys::CV_LINIT_FAIL => "the linear solver's initialisation failed",
        sys::CV_LSETUP_FAIL => "the linear solver's setup failed (singular Jacobian or failed Jacobian callback)",
        sys::CV_LSOLVE_FAIL => "the linear solver's solve failed",
        sys::CV_RHSFUNC_FAIL => "the right-hand side function failed unrecoverably",
        sys::CV_FIRST_RHSFUNC_ERR => "the right-hand side function failed at the first call",
        sys::CV_REPTD_RHSFUNC_ERR => "the right-hand side function reported recoverable errors repeatedly; the state left the model's physical range",
        sys::CV_UNREC_RHSFUNC_ERR => "the right-hand side function failed recoverably and the solver could not recover",
        sys::CV_RTFUNC_FAIL => "the root function failed",
        sys::CV_NLS_INIT_FAIL => "the nonlinear solver's initialisation failed",
        sys::CV_NLS_SETUP_FAIL => "the nonlinear solver's setup failed",
        sys::CV_CONSTR_FAIL => "the inequality constraints could not be met",
        sys::CV_NLS_FAIL => "the nonlinear solver failed in an unrecoverable way",
        sys::CV_MEM_FAIL => "a memory allocation failed",
        sys::CV_MEM_NULL => "the CVODE memory block is NULL",
        sys::CV_ILL_INPUT => "an input argument was illegal (see SUNDIALS' message)",
        sys::CV_NO_MALLOC => "CVodeInit was not called",
        sys::CV_BAD_K => "the derivative order requested is out of range",
        sys::CV_BAD_T => "the time requested is outside the last step's interval",
        sys::CV_BAD_DKY => "the output vector is NULL",
        sys::CV_TOO_CLOSE => "the output time is too close to the initial time",
        sys::CV_VECTOROP_ERR => "a vector operation failed",
        sys::CV_NO_SENS => "sensitivities were requested but not initialised",
        sys::CV_SRHSFUNC_FAIL => "the sensitivity right-hand side failed unrecoverably",
        sys::CV_FIRST_SRHSFUNC_ERR => "the sensitivity right-hand side failed at the first call",
        sys::CV_REPTD_SRHSFUNC_ERR => "the sensitivity right-hand side reported recoverable errors repeatedly",
        sys::CV_UNREC_SRHSFUNC_ERR => "the sensitivity right-hand side failed recoverably and the solver could not recover",
        sys::CV_BAD_IS => "the sensitivity index is out of range",
        _ => "see the SUNDIALS CVODES documentation for this flag",
    }
}

/// What an IDA(S) flag means, in words a user can act on.
fn ida_meaning(flag: i32) -> &'static str {
    match flag {
        sys::IDA_TOO_MUCH_WORK => "the solver took max_steps internal steps before reaching the output time; raise max_steps or check the model for a stiff or singular phase",
        sys::IDA_TOO_MUCH_ACC => "the solver could not satisfy the accuracy demanded; the tolerances are too tight for double precision",
        sys::IDA_ERR_FAIL => "error test failed repeatedly or with |h| = hmin; the solution may be discontinuous without an event, or a singularity is near",
        sys::IDA_CONV_FAIL => "the nonlinear (Newton) iteration failed to converge repeatedly or with |h| = hmin",
        sys::IDA_LINIT_FAIL => "the linear solver's initialisation failed",
        sys::IDA_LSETUP_FAIL => "the linear solver's setup failed (singular iteration matrix: is the DAE index 1 with the id vector right?)",
        sys::IDA_LSOLVE_FAIL => "the linear solver's solve failed",
        sys::IDA_RES_FAIL => "the residual function failed unrecoverably",
        sys::IDA_REP_RES_ERR => "the residual function reported recoverable errors repeatedly; the state left the model's physical range",
        sys::IDA_RTFUNC_FAIL => "the root function failed",
        sys::IDA_CONSTR_FAIL => "the inequality constraints (e.g. positivity) could not be met",
        sys::IDA_FIRST_RES_FAIL => "the residual function failed recoverably at the first call",
        sys::IDA_LINESEARCH_FAIL => "IDACalcIC's line search failed: no consistent initial condition near the given one",
        sys::IDA_NO_RECOVERY => "IDACalcIC: a callback failed recoverably but no recovery was possible",
        sys::IDA_NLS_INIT_FAIL => "the nonlinear solver's initialisation failed",
        sys::IDA_NLS_SETUP_FAIL => "the nonlinear solver's setup failed",
        sys::IDA_NLS_FAIL => "the nonlinear solver failed in an unrecoverable way",
        sys::IDA_MEM_NULL => "the IDA memory block is NULL",
        sys::IDA_MEM_FAIL => "a memory allocation failed",
        sys::IDA_ILL_INPUT => "an input argument was illegal (see SUNDIALS' message)",
        sys::IDA_NO_MALLOC => "IDAInit was not called",
        sys::IDA_BAD_EWT => "a component of the error weight vector became zero or negative (an absolute tolerance of 0 on a state that reached 0)",
        sys::IDA_BAD_K => "the derivative order requested is out of range",
        sys::IDA_BAD_T => "the time requested is outside the last step's interval",
        sys::IDA_BAD_DKY => "the output vector is NULL",
        sys::IDA_VECTOROP_ERR => "a vector operation failed",
        sys::IDA_NO_SENS => "sensitivities were requested but not initialised",
        sys::IDA_SRES_FAIL => "the sensitivity residual failed unrecoverably",
        sys::IDA_REP_SRES_ERR => "the sensitivity residual reported recoverable errors repeatedly",
        sys::IDA_BAD_IS => "the sensitivity index is out of range",
        _ => "see the SUNDIALS IDAS documentation for this flag",
    }
}
