//! IDAS on F(t, y, y') = 0: variable-order BDF with Newton iterations and a dense direct
//! linear solver, consistent initial conditions (`IDACalcIC`), inequality constraints,
//! rootfinding, re-initialisation and forward sensitivities.

use std::marker::PhantomData;
use std::os::raw::{c_int, c_void};

use super::backend::{delegate_to_core, named, Api, Backend, Core, Mem, UserData};
use super::error::Method;
use super::handles::{dense_view, guarded, slice_of, slice_of_mut, NVector};
use super::{sys, CallbackError, DenseMatrixView, Integrator, SolverError, SolverOptions};

/// A DAE in residual form F(t, y, y') = 0 for IDA.
pub trait DaeSystem {
    /// Writes F(t, y, y') into `r`.
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError>;
    /// True when [`DaeSystem::jacobian`] is implemented; otherwise difference quotients.
    fn has_jacobian(&self) -> bool {
        false
    }
    /// Writes dF/dy + cj dF/dy' into `jac` (every entry).
    fn jacobian(
        &mut self,
        _t: f64,
        _cj: f64,
        _y: &[f64],
        _yp: &[f64],
        _r: &[f64],
        _jac: &mut DenseMatrixView<'_>,
    ) -> Result<(), CallbackError> {
        Err(CallbackError::Fatal("this system has no analytic Jacobian".into()))
    }
    /// Writes the root functions g(t, y, y') into `g`.
    fn roots(&mut self, _t: f64, _y: &[f64], _yp: &[f64], _g: &mut [f64]) -> Result<(), CallbackError> {
        Ok(())
    }
    /// Receives the current sensitivity parameters before every evaluation while
    /// sensitivities are on.
    fn set_sens_params(&mut self, _p: &[f64]) {}
    /// The name of state `i`, used when a failure names the states with the largest errors.
    fn state_name(&self, _i: usize) -> Option<&str> {
        None
    }
}

/// Whether a state appears differentiated in the residual.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VariableKind {
    Differential,
    Algebraic,
}

/// An inequality constraint IDA enforces on a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Constraint {
    None,
    NonNegative,
    Positive,
    NonPositive,
    Negative,
}

impl Constraint {
    fn as_real(self) -> f64 {
        match self {
            Constraint::None => 0.0,
            Constraint::NonNegative => 1.0,
            Constraint::Positive => 2.0,
            Constraint::NonPositive => -1.0,
            Constraint::Negative => -2.0,
        }
    }
}

const IDAS_API: Api = Api {
    method: Method::Ida,
    memory: "IDA memory",
    flag_name: sys::IDAGetReturnFlagName,
    normal: sys::IDA_NORMAL,
    one_step: sys::IDA_ONE_STEP,
    root_return: sys::IDA_ROOT_RETURN,
    tstop_return: sys::IDA_TSTOP_RETURN,
    local_error_flags: [sys::IDA_ERR_FAIL, sys::IDA_CONV_FAIL, sys::IDA_TOO_MUCH_WORK],
    free: sys::IDAFree,
    set_user_data: named!(IDASetUserData),
    set_err_handler: named!(IDASetErrHandlerFn),
    set_linear_solver: named!(IDASetLinearSolver),
    ss_tolerances: named!(IDASStolerances),
    sv_tolerances: named!(IDASVtolerances),
    set_max_num_steps: named!(IDASetMaxNumSteps),
    set_init_step: named!(IDASetInitStep),
    set_max_step: named!(IDASetMaxStep),
    set_max_ord: named!(IDASetMaxOrd),
    set_max_err_test_fails: named!(IDASetMaxErrTestFails),
    set_stop_time: named!(IDASetStopTime),
    set_root_direction: named!(IDASetRootDirection),
    set_no_inactive_root_warn: named!(IDASetNoInactiveRootWarn),
    get_root_info: named!(IDAGetRootInfo),
    get_dky: named!(IDAGetDky),
    get_current_time: sys::IDAGetCurrentTime,
    get_err_weights: sys::IDAGetErrWeights,
    get_est_local_errors: sys::IDAGetEstLocalErrors,
    get_integrator_stats: sys::IDAGetIntegratorStats,
    get_nonlin_solv_stats: sys::IDAGetNonlinSolvStats,
    get_num_jac_evals: sys::IDAGetNumJacEvals,
    get_num_g_evals: sys::IDAGetNumGEvals,
    get_sens: named!(IDAGetSens),
    set_sens_params: named!(IDASetSensParams),
    sens_ee_tolerances: named!(IDASensEEtolerances),
    set_sens_err_con: named!(IDASetSensErrCon),
    get_sens_dky1: named!(IDAGetSensDky1),
};

/// IDAS for a system `S`: the type-level choice of the function table and callbacks.
pub(crate) struct Idas<S>(PhantomData<S>);

impl<S: DaeSystem> Backend for Idas<S> {
    type System = S;
    const API: &'static Api = &IDAS_API;
    const SOLVE: &'static str = "IDASolve";

    fn has_jacobian(system: &S) -> bool {
        system.has_jacobian()
    }
    fn state_name(system: &S, i: usize) -> Option<&str> {
        system.state_name(i)
    }
    fn set_sens_params(system: &mut S, p: &[f64]) {
        system.set_sens_params(p)
    }
    unsafe fn create(ctx: sys::SUNContext) -> Mem {
        // SAFETY: IDACreate allocates memory in the caller's live context.
        unsafe { sys::IDACreate(ctx) }
    }
    unsafe fn init(mem: Mem, t0: f64, y: sys::N_Vector, yp: sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: the trait's contract: live memory and vectors of length n from its context.
        ("IDAInit", unsafe { sys::IDAInit(mem, Some(res_trampoline::<S>), t0, y, yp) })
    }
    unsafe fn set_jac_fn(mem: Mem) -> (&'static str, c_int) {
        // SAFETY: live memory with a dense linear solver attached (set before this in Core::new).
        ("IDASetJacFn", unsafe { sys::IDASetJacFn(mem, Some(jac_trampoline::<S>)) })
    }
    unsafe fn root_init(mem: Mem, n_roots: c_int) -> (&'static str, c_int) {
        let g: sys::IDARootFn = if n_roots > 0 { Some(root_trampoline::<S>) } else { None };
        // SAFETY: live memory; the user data's n_roots matches, so the trampoline's gout fits.
        ("IDARootInit", unsafe { sys::IDARootInit(mem, n_roots, g) })
    }
    unsafe fn solve(mem: Mem, t_out: f64, y: sys::N_Vector, yp: sys::N_Vector, t: &mut f64, task: c_int) -> c_int {
        // SAFETY: live memory and output vectors of length n; `t` is a valid real to write.
        unsafe { sys::IDASolve(mem, t_out, t, y, yp, task) }
    }
    unsafe fn reinit(mem: Mem, t0: f64, y: sys::N_Vector, yp: sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: live memory after IDAInit; IDAReInit copies y and yp.
        ("IDAReInit", unsafe { sys::IDAReInit(mem, t0, y, yp) })
    }
    unsafe fn sens_init(
        mem: Mem,
        ns: c_int,
        ys: *mut sys::N_Vector,
        yps: *mut sys::N_Vector,
        _analytic: bool,
    ) -> (&'static str, c_int) {
        // SAFETY: live memory; `ys` and `yps` hold `ns` vectors shaped like y (IDASensInit
        // copies them).
        ("IDASensInit", unsafe { sys::IDASensInit(mem, ns, sys::IDA_SIMULTANEOUS, None, ys, yps) })
    }
    unsafe fn sens_reinit(mem: Mem, ys: *mut sys::N_Vector, yps: *mut sys::N_Vector) -> (&'static str, c_int) {
        // SAFETY: live memory with sensitivities initialised for vectors of this shape.
        ("IDASensReInit", unsafe { sys::IDASensReInit(mem, sys::IDA_SIMULTANEOUS, ys, yps) })
    }
}

extern "C" fn res_trampoline<S: DaeSystem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    r: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is the UserData<S> registered with IDASetUserData, live while the memory
    // is, and no Rust reference to it exists during a SUNDIALS call; SUNDIALS passes distinct
    // live vectors of length n (IDAResFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, yp, r) = unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n), slice_of_mut(r, ud.n)) };
    let (system, params) = (&mut ud.system, ud.sens_active.then(|| ud.params.as_slice()));
    guarded(&mut ud.log, "residual", t, || {
        if let Some(p) = params {
            system.set_sens_params(p);
        }
        system.residual(t, y, yp, r)
    })
}

extern "C" fn root_trampoline<S: DaeSystem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    gout: *mut f64,
    data: *mut c_void,
) -> c_int {
    // SAFETY: as in res_trampoline; `gout` has room for the n_roots root functions registered
    // with IDARootInit (IDARootFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, yp, g) =
        unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n), std::slice::from_raw_parts_mut(gout, ud.n_roots)) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "root function", t, || system.roots(t, y, yp, g))
}

#[allow(clippy::too_many_arguments)]
extern "C" fn jac_trampoline<S: DaeSystem>(
    t: f64,
    cj: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    r: sys::N_Vector,
    jac: sys::SUNMatrix,
    data: *mut c_void,
    _tmp1: sys::N_Vector,
    _tmp2: sys::N_Vector,
    _tmp3: sys::N_Vector,
) -> c_int {
    // SAFETY: as in res_trampoline; `jac` is the dense n x n matrix attached to the solver
    // (IDALsJacFn contract).
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    // SAFETY: as above.
    let (y, yp, r, mut view) = unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n), slice_of(r, ud.n), dense_view(jac)) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "Jacobian", t, || system.jacobian(t, cj, y, yp, r, &mut view))
}

/// An IDAS integrator owning its system, its SUNDIALS context and all SUNDIALS objects.
pub struct Ida<S: DaeSystem> {
    core: Core<Idas<S>>,
}

impl<S: DaeSystem> Ida<S> {
    /// Creates an integrator at (t0, y0, y'0) with a dense linear solver.
    pub fn new(system: S, t0: f64, y0: &[f64], yp0: &[f64], options: &SolverOptions) -> Result<Self, SolverError> {
        Ok(Ida { core: Core::new(system, t0, y0, Some(yp0), options)? })
    }

    /// Marks each state differential or algebraic (needed by `make_consistent`; all states
    /// stay error-controlled unless [`Ida::set_suppress_alg`] excludes the algebraic ones).
    pub fn set_variable_kinds(&mut self, kinds: &[VariableKind]) -> Result<(), SolverError> {
        let n = self.core.len();
        if kinds.len() != n {
            return Err(SolverError::InvalidInput(format!("{} variable kinds for {n} states", kinds.len())));
        }
        let values: Vec<f64> = kinds.iter().map(|k| if *k == VariableKind::Differential { 1.0 } else { 0.0 }).collect();
        let id = NVector::from_slice(&self.core.ctx, &values)?;
        // SAFETY: `mem` and `id` are live; IDASetId copies the vector.
        let flag = unsafe { sys::IDASetId(self.core.mem(), id.raw()) };
        self.core.check("IDASetId", flag).map(|_| ())
    }

    /// Sets inequality constraints on the states (IDA reduces the step to honour them).
    pub fn set_constraints(&mut self, constraints: &[Constraint]) -> Result<(), SolverError> {
        let n = self.core.len();
        if constraints.len() != n {
            return Err(SolverError::InvalidInput(format!("{} constraints for {n} states", constraints.len())));
        }
        let values: Vec<f64> = constraints.iter().map(|c| c.as_real()).collect();
        let c = NVector::from_slice(&self.core.ctx, &values)?;
        // SAFETY: `mem` and `c` are live; IDASetConstraints copies the vector.
        let flag = unsafe { sys::IDASetConstraints(self.core.mem(), c.raw()) };
        self.core.check("IDASetConstraints", flag).map(|_| ())
    }

    /// Excludes the algebraic states from the local error test when true.
    pub fn set_suppress_alg(&mut self, suppress: bool) -> Result<(), SolverError> {
        // SAFETY: `mem` is live.
        let flag = unsafe { sys::IDASetSuppressAlg(self.core.mem(), c_int::from(suppress)) };
        self.core.check("IDASetSuppressAlg", flag).map(|_| ())
    }

    /// Computes all of y from the given y' (`IDA_Y_INIT`).
    pub fn calc_ic_y(&mut self, t_out1: f64) -> Result<(), SolverError> {
        self.calc_ic(sys::IDA_Y_INIT, t_out1)
    }

    fn calc_ic(&mut self, mode: c_int, t_out1: f64) -> Result<(), SolverError> {
        let mem = self.core.mem();
        self.core.note_setup_done();
        // SAFETY: `mem` is live.
        let flag = unsafe { sys::IDACalcIC(mem, mode, t_out1) };
        self.core.check("IDACalcIC", flag)?;
        let (y, yp) = (self.core.y_raw(), self.core.yp_raw());
        // SAFETY: `mem`, `y` and `yp` are live and of length n; IDAGetConsistentIC writes them.
        let flag = unsafe { sys::IDAGetConsistentIC(mem, y, yp) };
        self.core.check("IDAGetConsistentIC", flag).map(|_| ())
    }
}

impl<S: DaeSystem> Integrator for Ida<S> {
    type System = S;

    delegate_to_core!();

    fn state_derivative(&self) -> Option<&[f64]> {
        self.core.state_derivative()
    }
    fn reinit(&mut self, t0: f64, y0: &[f64], yp0: Option<&[f64]>) -> Result<(), SolverError> {
        self.core.reinit(t0, y0, yp0)
    }
    fn make_consistent(&mut self, t_out1: f64) -> Result<(), SolverError> {
        self.calc_ic(sys::IDA_YA_YDP_INIT, t_out1)
    }
    fn enable_sensitivities(
        &mut self,
        params: &[f64],
        pbar: &[f64],
        ys0: &[Vec<f64>],
        yps0: Option<&[Vec<f64>]>,
    ) -> Result<(), SolverError> {
        self.core.enable_sensitivities(params, pbar, ys0, yps0)
    }
    fn reinit_sensitivities(&mut self, ys0: &[Vec<f64>], yps0: Option<&[Vec<f64>]>) -> Result<(), SolverError> {
        self.core.reinit_sensitivities(ys0, yps0)
    }
}

// SAFETY: as for Cvode: the integrator owns its context and every object made from it.
unsafe impl<S: DaeSystem + Send> Send for Ida<S> {}
