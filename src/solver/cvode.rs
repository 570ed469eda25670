//! CVODES on y' = f(t, y): BDF with Newton iterations and a dense direct linear solver,
//! rootfinding, re-initialisation and forward sensitivities (difference quotients over
//! parameters the system exposes). The shared machinery is in `backend.rs`; this file holds
//! the CVODES function table, the calls whose signatures are CVODES' own, and the callbacks.

use std::marker::PhantomData;
use std::os::raw::{c_int, c_void};

use super::backend::{delegate_to_core, named, Api, Backend, Core, Mem, UserData};
use super::error::Method;
use super::handles::{dense_view, guarded, slice_of, slice_of_mut};
use super::{sys, CallbackError, DenseMatrixView, Integrator, SolverError, SolverOptions};

/// An explicit ODE system y' = f(t, y) for CVODE.
pub trait OdeSystem {
    /// Writes f(t, y) into `ydot`.
    fn rhs(&mut self, t: f64, y: &[f64], ydot: &mut [f64]) -> Result<(), CallbackError>;
    /// True when [`OdeSystem::jacobian`] is implemented; otherwise SUNDIALS forms the
    /// Jacobian by difference quotients.
    fn has_jacobian(&self) -> bool {
        false
    }
    /// Writes df/dy at (t, y) into `jac` (all entries, it is not zeroed first). `fy` = f(t, y).
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        _jac: &mut DenseMatrixView<'_>,
    ) -> Result<(), CallbackError> {
        Err(CallbackError::Fatal("this system has no analytic Jacobian".into()))
    }
    /// Writes the root functions g(t, y) into `g` (length set by `set_roots`).
    fn roots(&mut self, _t: f64, _y: &[f64], _g: &mut [f64]) -> Result<(), CallbackError> {
        Ok(())
    }
    /// Receives the current values of the sensitivity parameters before every evaluation
    /// while sensitivities are on (SUNDIALS perturbs them for its difference quotients).
    fn set_sens_params(&mut self, _p: &[f64]) {}
    /// True when [`OdeSystem::sensitivity_rhs`] is implemented; otherwise SUNDIALS forms the
    /// sensitivity right-hand sides by difference quotients over the parameters.
    fn has_sensitivity_rhs(&self) -> bool {
        false
    }
    /// Writes the right-hand side of sensitivity `i`, `s_i' = (df/dy) s_i + df/dp_i` at
    /// (t, y) with `ydot` = f(t, y), into `s_dot`.
    fn sensitivity_rhs(
        &mut self,
        _t: f64,
        _y: &[f64],
        _ydot: &[f64],
        _i: usize,
        _s: &[f64],
        _s_dot: &mut [f64],
    ) -> Result<(), CallbackError> {
        Err(CallbackError::Fatal("this system has no sensitivity right-hand side".into()))
    }
    /// The name of state `i`, used when a failure names the states with the largest errors.
    fn state_name(&self, _i: usize) -> Option<&str> {
        None
    }
}

const CVODES_API: Api = Api {
    method: Method::Cvode,
    memory: "CVODE memory",
    flag_name: sys::CVodeGetReturnFlagName,
    normal: sys::CV_NORMAL,
    one_step: sys::CV_ONE_STEP,
    root_return: sys::CV_ROOT_RETURN,
    tstop_return: sys::CV_TSTOP_RETURN,
    local_error_flags: [sys::CV_ERR_FAILURE, sys::CV_CONV_FAILURE, sys::CV_TOO_MUCH_WORK],
    free: sys::CVodeFree,
    set_user_data: named!(CVodeSetUserData),
    set_err_handler: named!(CVodeSetErrHandlerFn),
    set_linear_solver: named!(CVodeSetLinearSolver),
    ss_tolerances: named!(CVodeSStolerances),
    sv_tolerances: named!(CVodeSVtolerances),
    set_max_num_steps: named!(CVodeSetMaxNumSteps),
    set_init_step: named!(CVodeSetInitStep),
    set_max_step: named!(CVodeSetMaxStep),
    set_max_ord: named!(CVodeSetMaxOrd),
    set_max_err_test_fails: named!(CVodeSetMaxErrTestFails),
    set_stop_time: named!(CVodeSetStopTime),
    set_root_direction: named!(CVodeSetRootDirection),
    set_no_inactive_root_warn: named!(CVodeSetNoInactiveRootWarn),
    get_root_info: named!(CVodeGetRootInfo),
    get_dky: named!(CVodeGetDky),
    get_current_time: sys::CVodeGetCurrentTime,
    get_err_weights: sys::CVodeGetErrWeights,
    get_est_local_errors: sys::CVodeGetEstLocalErrors,
    get_integrator_stats: sys::CVodeGetIntegratorStats,
    get_nonlin_solv_stats: sys::CVodeGetNonlinSolvStats,
    get_num_jac_evals: sys::CVodeGetNumJacEvals,
    get_num_g_evals: sys::CVodeGetNumGEvals,
    get_sens: named!(CVodeGetSens),
    set_sens_params: named!(CVodeSetSensParams),
    sens_ee_tolerances: named!(CVodeSensEEtolerances),
    set_sens_err_con: named!(CVodeSetSensErrCon),
    get_sens_dky1: named!(CVodeGetSensDky1),
};

/// CVODES for a system `S`: the type-level choice of the function table and callbacks.
pub(crate) struct Cvodes<S>(PhantomData<S>);

impl<S: OdeSystem> Backend for Cvodes<S> {
    type System = S;
    const API: &'static Api = &CVODES_API;
    const SOLVE: &'static str = "CVode";

    fn has_jacobian(system: &S) -> bool {
        system.has_jacobian()
    }
    fn state_name(system: &S, i: usize) -> Option<&str> {
        system.state_name(i)
    }
    fn set_sens_params(system: &mut S, p: &[f64]) {
        system.set_sens_params(p)
    }
    fn has_sensitivity_rhs(system: &S) -> bool {
        system.has_sensitivity_rhs()
    }
    unsafe fn create(ctx: sys::SUNContext) -> Mem {
        // SAFETY: CVodeCreate allocates memory in the caller's live context.
        unsafe { sys::CVodeCreate(sys::CV_BDF, ctx) }
    }
    unsafe fn init(mem: Mem, t0: f64, y: sys::N_Vector, _yp: sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: the trait's contract: live memory and a vector of length n from its context.
        ("CVodeInit", unsafe { sys::CVodeInit(mem, Some(rhs_trampoline::<S>), t0, y) })
    }
    unsafe fn set_jac_fn(mem: Mem) -> (&'static str, c_int) {
        // SAFETY: live memory with a dense linear solver attached (set before this in Core::new).
        ("CVodeSetJacFn", unsafe { sys::CVodeSetJacFn(mem, Some(jac_trampoline::<S>)) })
    }
    unsafe fn root_init(mem: Mem, n_roots: c_int) -> (&'static str, c_int) {
        let g: sys::CVRootFn = if n_roots > 0 { Some(root_trampoline::<S>) } else { None };
        // SAFETY: live memory; the user data's n_roots matches, so the trampoline's gout fits.
        ("CVodeRootInit", unsafe { sys::CVodeRootInit(mem, n_roots, g) })
    }
    unsafe fn solve(mem: Mem, t_out: f64, y: sys::N_Vector, _yp: sys::N_Vector, t: &mut f64, task: c_int) -> c_int {
        // SAFETY: live memory and output vector of length n; `t` is a valid real to write.
        unsafe { sys::CVode(mem, t_out, y, t, task) }
    }
    unsafe fn reinit(mem: Mem, t0: f64, y: sys::N_Vector, _yp: sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: live memory after CVodeInit; CVodeReInit copies y.
        ("CVodeReInit", unsafe { sys::CVodeReInit(mem, t0, y) })
    }
    unsafe fn sens_init(
        mem: Mem,
        ns: c_int,
        ys: *mut sys::N_Vector,
        _yps: *mut sys::N_Vector,
        analytic: bool,
    ) -> (&'static str, c_int) {
        if analytic {
            // SAFETY: live memory; `ys` holds `ns` vectors shaped like y (CVodeSensInit1 copies
            // them); the trampoline reaches the system through the registered user data.
            return ("CVodeSensInit1", unsafe {
                sys::CVodeSensInit1(mem, ns, sys::CV_SIMULTANEOUS, Some(sens_rhs_trampoline::<S>), ys)
            });
        }
        // SAFETY: live memory; `ys` holds `ns` vectors shaped like y (CVodeSensInit copies them).
        ("CVodeSensInit", unsafe { sys::CVodeSensInit(mem, ns, sys::CV_SIMULTANEOUS, None, ys) })
    }
    unsafe fn sens_reinit(mem: Mem, ys: *mut sys::N_Vector, _yps: *mut sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: live memory with sensitivities initialised for vectors of this shape.
        ("CVodeSensReInit", unsafe { sys::CVodeSensReInit(mem, sys::CV_SIMULTANEOUS, ys) })
    }
}

extern "C" fn rhs_trampoline<S: OdeSystem>(t: f64, y: sys::N_Vector, ydot: sys::N_Vector, data: *mut c_void) -> c_int {
    // SAFETY: `data` is the UserData<S> registered with CVodeSetUserData, live while the
    // memory is, and no Rust reference to it exists during a SUNDIALS call; SUNDIALS passes
    // distinct live vectors of length n (CVRhsFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, ydot) = unsafe { (slice_of(y, ud.n), slice_of_mut(ydot, ud.n)) };
    let (system, params) = (&mut ud.system, ud.sens_active.then(|| ud.params.as_slice()));
    guarded(&mut ud.log, "right-hand side", t, || {
        if let Some(p) = params {
            system.set_sens_params(p);
        }
        system.rhs(t, y, ydot)
    })
}

extern "C" fn root_trampoline<S: OdeSystem>(t: f64, y: sys::N_Vector, gout: *mut f64, data: *mut c_void) -> c_int {
    // SAFETY: as in rhs_trampoline; `gout` has room for the n_roots root functions registered
    // with CVodeRootInit (CVRootFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, g) = unsafe { (slice_of(y, ud.n), std::slice::from_raw_parts_mut(gout, ud.n_roots)) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "root function", t, || system.roots(t, y, g))
}

#[allow(clippy::too_many_arguments)]
extern "C" fn sens_rhs_trampoline<S: OdeSystem>(
    _ns: c_int,
    t: f64,
    y: sys::N_Vector,
    ydot: sys::N_Vector,
    i_s: c_int,
    ys: sys::N_Vector,
    ysdot: sys::N_Vector,
    data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
) -> c_int {
    // SAFETY: as in rhs_trampoline; SUNDIALS passes distinct live vectors of length n for y,
    // f(t, y), the sensitivity i_s and its right-hand side (CVSensRhs1Fn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, ydot, s, s_dot) =
        unsafe { (slice_of(y, ud.n), slice_of(ydot, ud.n), slice_of(ys, ud.n), slice_of_mut(ysdot, ud.n)) };
    let system = &mut ud.system;
    let i = usize::try_from(i_s).unwrap_or(usize::MAX);
    guarded(&mut ud.log, "sensitivity right-hand side", t, || system.sensitivity_rhs(t, y, ydot, i, s, s_dot))
}

#[allow(clippy::too_many_arguments)]
extern "C" fn jac_trampoline<S: OdeSystem>(
    t: f64,
    y: sys::N_Vector,
    fy: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
    _tmp3: sys::N_Vector,
) -> c_int {
    // SAFETY: as in rhs_trampoline; `jac` is the dense n x n matrix attached to the solver
    // (CVLsJacFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, fy, mut view) = unsafe { (slice_of(y, ud.n), slice_of(fy, ud.n), dense_view(jac)) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "Jacobian", t, || system.jacobian(t, y, fy, &mut view))
}

/// A CVODES integrator owning its system, its SUNDIALS context and all SUNDIALS objects.
pub struct Cvode<S: OdeSystem> {
    core: Core<Cvodes<S>>,
}

impl<S: OdeSystem> Cvode<S> {
    /// Creates a BDF/Newton integrator with a dense linear solver at (t0, y0).
    pub fn new(system: S, t0: f64, y0: &[f64], options: &SolverOptions) -> Result<Self, SolverError> {
        Ok(Cvode { core: Core::new(system, t0, y0, None, options)? })
    }
}

impl<S: OdeSystem> Integrator for Cvode<S> {
    type System = S;

    delegate_to_core!();

    fn state_derivative(&self) -> Option<&[f64]> {
        None
    }
    fn reinit(&mut self, t0: f64, y0: &[f64], _yp0: Option<&[f64]>) -> Result<(), SolverError> {
        self.core.reinit(t0, y0, None)
    }
    fn make_consistent(&mut self, _t_out1: f64) -> Result<(), SolverError> {
        // An explicit ODE has no algebraic states to solve for.
        Ok(())
    }
    fn enable_sensitivities(
        &mut self,
        params: &[f64],
        pbar: &[f64],
        ys0: &[Vec<f64>],
        _yps0: Option<&[Vec<f64>]>,
    ) -> Result<(), SolverError> {
        self.core.enable_sensitivities(params, pbar, ys0, None)
    }
    fn reinit_sensitivities(&mut self, ys0: &[Vec<f64>], _yps0: Option<&[Vec<f64>]>) -> Result<(), SolverError> {
        self.core.reinit_sensitivities(ys0, None)
    }
}

// SAFETY: a Cvode owns every SUNDIALS object it uses, including its own SUNContext, and no
// other value holds pointers into them; SUNDIALS objects are not tied to the creating thread.
// Moving the whole integrator to another thread is therefore sound when the system is Send.
unsafe impl<S: OdeSystem + Send> Send for Cvode<S> {}
