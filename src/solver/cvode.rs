//! CVODES on y' = f(t, y): BDF with Newton iterations and a dense direct linear solver,
//! rootfinding, re-initialisation and forward sensitivities (difference quotients over
//! parameters the system exposes).

use std::os::raw::{c_char, c_int, c_long, c_void};
use std::ptr;

use super::error::{cvode_meaning, Integrator};
use super::handles::{
    dense_view, guarded, record_message, slice_of, slice_of_mut, CallbackLog, Context, DenseLinearSolver, NVector,
    VectorArray,
};
use super::{
    sys, AbsTol, CallbackError, Counters, DenseMatrixView, Outcome, RootDirection, SolverError, SolverOptions, Stats,
};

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
}

pub(crate) struct UserData<S> {
    pub(crate) system: S,
    pub(crate) n: usize,
    pub(crate) n_roots: usize,
    pub(crate) log: CallbackLog,
    pub(crate) message: Option<String>,
    pub(crate) params: Vec<f64>,
    pub(crate) sens_active: bool,
}

struct Sensitivities {
    ys: VectorArray,
    count: usize,
}

/// A CVODES integrator owning its system, its SUNDIALS context and all SUNDIALS objects.
pub struct Cvode<S: OdeSystem> {
    mem: *mut c_void,
    // Fields below are dropped in declaration order after `mem` is freed in Drop.
    sens: Option<Sensitivities>,
    ls: DenseLinearSolver,
    y: NVector,
    ud: Box<UserData<S>>,
    ctx: Context,
    t: f64,
    roots_found: i64,
}

extern "C" {
    fn free(p: *mut c_void);
}

/// SUNDIALS' name of a flag (the string returned by `*GetReturnFlagName` is malloc'd).
pub(crate) fn flag_name(get: unsafe extern "C" fn(c_long) -> *mut c_char, flag: i32) -> String {
    // SAFETY: the *GetReturnFlagName functions return a malloc'd NUL-terminated string (or NULL)
    // that the caller owns and must free.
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

extern "C" fn rhs_trampoline<S: OdeSystem>(t: f64, y: sys::N_Vector, ydot: sys::N_Vector, data: *mut c_void) -> c_int {
    // SAFETY: `data` is the Box<UserData<S>> registered with CVodeSetUserData, alive while the
    // integrator is; SUNDIALS passes distinct live vectors of length n.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let (y, ydot) = unsafe { (slice_of(y, ud.n), slice_of_mut(ydot, ud.n)) };
    if ud.sens_active {
        ud.system.set_sens_params(&ud.params);
    }
    let system = &mut ud.system;
    guarded(&mut ud.log, "right-hand side", t, || system.rhs(t, y, ydot))
}

extern "C" fn root_trampoline<S: OdeSystem>(t: f64, y: sys::N_Vector, gout: *mut f64, data: *mut c_void) -> c_int {
    // SAFETY: as in rhs_trampoline; `gout` has room for the n_roots root functions registered.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let y = unsafe { slice_of(y, ud.n) };
    let g = unsafe { std::slice::from_raw_parts_mut(gout, ud.n_roots) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "root function", t, || system.roots(t, y, g))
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
    // SAFETY: as in rhs_trampoline; `jac` is the dense n x n matrix attached to the solver.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let (y, fy) = unsafe { (slice_of(y, ud.n), slice_of(fy, ud.n)) };
    let mut view = unsafe { dense_view(jac) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "Jacobian", t, || system.jacobian(t, y, fy, &mut view))
}

extern "C" fn err_trampoline<S: OdeSystem>(
    code: c_int,
    _module: *const c_char,
    function: *const c_char,
    msg: *mut c_char,
    data: *mut c_void,
) {
    if code < 0 {
        // SAFETY: `data` is the registered UserData<S>.
        let ud = unsafe { &mut *(data as *mut UserData<S>) };
        record_message(&mut ud.message, function, msg);
    }
}

impl<S: OdeSystem> Cvode<S> {
    /// Creates a BDF/Newton integrator with a dense linear solver at (t0, y0).
    pub fn new(system: S, t0: f64, y0: &[f64], options: &SolverOptions) -> Result<Self, SolverError> {
        let n = y0.len();
        if n == 0 {
            return Err(SolverError::InvalidInput("the state vector is empty".into()));
        }
        options.validate(n)?;
        let ctx = Context::new()?;
        let y = NVector::from_slice(&ctx, y0)?;
        let ls = DenseLinearSolver::new(&ctx, &y)?;
        // SAFETY: CVodeCreate allocates integrator memory in the live context.
        let mem = unsafe { sys::CVodeCreate(sys::CV_BDF, ctx.raw()) };
        if mem.is_null() {
            return Err(SolverError::Allocation { what: "CVODE memory" });
        }
        let has_jac = system.has_jacobian();
        let ud = Box::new(UserData {
            system,
            n,
            n_roots: 0,
            log: CallbackLog::default(),
            message: None,
            params: Vec::new(),
            sens_active: false,
        });
        let mut cv = Cvode { mem, sens: None, ls, y, ud, ctx, t: t0, roots_found: 0 };
        let data = cv.ud.as_mut() as *mut UserData<S> as *mut c_void;
        // SAFETY (all calls below): `mem` is live; vectors, matrix and solver belong to the same
        // context; `data` points into the boxed UserData that outlives `mem` (freed in Drop).
        unsafe {
            cv.check("CVodeInit", sys::CVodeInit(cv.mem, Some(rhs_trampoline::<S>), t0, cv.y.raw()))?;
            cv.check("CVodeSetUserData", sys::CVodeSetUserData(cv.mem, data))?;
            cv.check("CVodeSetErrHandlerFn", sys::CVodeSetErrHandlerFn(cv.mem, Some(err_trampoline::<S>), data))?;
            cv.check("CVodeSetLinearSolver", sys::CVodeSetLinearSolver(cv.mem, cv.ls.solver(), cv.ls.matrix()))?;
            if has_jac {
                cv.check("CVodeSetJacFn", sys::CVodeSetJacFn(cv.mem, Some(jac_trampoline::<S>)))?;
            }
        }
        cv.apply_options(options)?;
        Ok(cv)
    }

    fn apply_options(&mut self, o: &SolverOptions) -> Result<(), SolverError> {
        // SAFETY: `mem` is live; the tolerance vector is copied by CVodeSVtolerances.
        unsafe {
            match &o.atol {
                AbsTol::Scalar(a) => self.check("CVodeSStolerances", sys::CVodeSStolerances(self.mem, o.rtol, *a))?,
                AbsTol::Vector(v) => {
                    let atol = NVector::from_slice(&self.ctx, v)?;
                    self.check("CVodeSVtolerances", sys::CVodeSVtolerances(self.mem, o.rtol, atol.raw()))?
                }
            };
            self.check("CVodeSetMaxNumSteps", sys::CVodeSetMaxNumSteps(self.mem, o.max_steps as c_long))?;
            if let Some(h) = o.init_step {
                self.check("CVodeSetInitStep", sys::CVodeSetInitStep(self.mem, h))?;
            }
            if let Some(h) = o.max_step {
                self.check("CVodeSetMaxStep", sys::CVodeSetMaxStep(self.mem, h))?;
            }
            if let Some(q) = o.max_order {
                self.check("CVodeSetMaxOrd", sys::CVodeSetMaxOrd(self.mem, q))?;
            }
            if let Some(m) = o.max_err_test_fails {
                self.check("CVodeSetMaxErrTestFails", sys::CVodeSetMaxErrTestFails(self.mem, m))?;
            }
        }
        Ok(())
    }

    fn check(&mut self, function: &'static str, flag: c_int) -> Result<c_int, SolverError> {
        if flag >= 0 {
            return Ok(flag);
        }
        let t_s = self.current_time();
        if let Some(message) = self.ud.log.fatal.take() {
            return Err(SolverError::Callback { integrator: Integrator::Cvode, function, flag, message, t_s });
        }
        Err(SolverError::Flag {
            integrator: Integrator::Cvode,
            function,
            flag,
            name: flag_name(sys::CVodeGetReturnFlagName, flag),
            meaning: cvode_meaning(flag),
            t_s,
            sundials_message: self.ud.message.take(),
            model_note: self.ud.log.recoverable.take(),
        })
    }

    fn current_time(&self) -> f64 {
        let mut t = self.t;
        // SAFETY: `mem` is live; CVodeGetCurrentTime writes one real.
        unsafe { sys::CVodeGetCurrentTime(self.mem, &mut t) };
        t
    }

    /// Installs `directions.len()` root functions (0 removes them).
    pub fn set_roots(&mut self, directions: &[RootDirection]) -> Result<(), SolverError> {
        let n = directions.len();
        self.ud.n_roots = n;
        let g: sys::CVRootFn = if n > 0 { Some(root_trampoline::<S>) } else { None };
        // SAFETY: `mem` is live; the direction array is copied by CVodeSetRootDirection.
        unsafe {
            self.check("CVodeRootInit", sys::CVodeRootInit(self.mem, n as c_int, g))?;
            if n > 0 {
                let mut dirs: Vec<c_int> = directions.iter().map(|d| d.as_c()).collect();
                self.check("CVodeSetRootDirection", sys::CVodeSetRootDirection(self.mem, dirs.as_mut_ptr()))?;
                self.check("CVodeSetNoInactiveRootWarn", sys::CVodeSetNoInactiveRootWarn(self.mem))?;
            }
        }
        Ok(())
    }

    /// The integrator will not step past `t_stop` (used at known phase changes).
    pub fn set_stop_time(&mut self, t_stop: f64) -> Result<(), SolverError> {
        // SAFETY: `mem` is live.
        unsafe { self.check("CVodeSetStopTime", sys::CVodeSetStopTime(self.mem, t_stop)) }.map(|_| ())
    }

    /// Integrates to `t_out` (interpolating there), or to the first root or stop time before it.
    pub fn solve_to(&mut self, t_out: f64) -> Result<Outcome, SolverError> {
        self.advance(t_out, sys::CV_NORMAL)
    }

    /// Takes one internal step towards `t_out`.
    pub fn step(&mut self, t_out: f64) -> Result<Outcome, SolverError> {
        self.advance(t_out, sys::CV_ONE_STEP)
    }

    fn advance(&mut self, t_out: f64, task: c_int) -> Result<Outcome, SolverError> {
        let mut t = self.t;
        // SAFETY: `mem` and `y` are live; CVode writes the solution into `y` and time into `t`.
        let flag = unsafe { sys::CVode(self.mem, t_out, self.y.raw(), &mut t, task) };
        self.t = t;
        let flag = self.check("CVode", flag)?;
        // SUNDIALS recovered from any rejected trial state: the note is stale now.
        self.ud.log.recoverable = None;
        if let Some(s) = self.sens.as_mut() {
            let mut ts = t;
            // SAFETY: `mem` is live with sensitivities initialised into these vectors' shape.
            let f = unsafe { sys::CVodeGetSens(self.mem, &mut ts, s.ys.raw()) };
            self.check("CVodeGetSens", f)?;
        }
        Ok(match flag {
            sys::CV_ROOT_RETURN => {
                let mut info = vec![0 as c_int; self.ud.n_roots];
                // SAFETY: `info` has one slot per root function.
                let f = unsafe { sys::CVodeGetRootInfo(self.mem, info.as_mut_ptr()) };
                self.check("CVodeGetRootInfo", f)?;
                self.roots_found += 1;
                Outcome::Root(info)
            }
            sys::CV_TSTOP_RETURN => Outcome::StopTime,
            _ if task == sys::CV_ONE_STEP => Outcome::Step,
            _ => Outcome::Reached,
        })
    }

    /// Time of the last returned solution, s.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The solution at [`Cvode::t`].
    pub fn y(&self) -> &[f64] {
        self.y.as_slice()
    }

    /// The k-th derivative of the interpolating polynomial at `t` (within the last step).
    pub fn dky(&mut self, t: f64, k: i32) -> Result<Vec<f64>, SolverError> {
        let mut out = NVector::new(&self.ctx, self.ud.n)?;
        // SAFETY: `mem` and `out` are live and of length n.
        let f = unsafe { sys::CVodeGetDky(self.mem, t, k, out.raw()) };
        self.check("CVodeGetDky", f)?;
        Ok(out.as_mut_slice().to_vec())
    }

    /// Restarts the integration at (t0, y0), keeping tolerances, roots and options (used after
    /// an event changes the model's phase).
    pub fn reinit(&mut self, t0: f64, y0: &[f64]) -> Result<(), SolverError> {
        if y0.len() != self.ud.n {
            return Err(SolverError::InvalidInput(format!("reinit with {} states, expected {}", y0.len(), self.ud.n)));
        }
        self.y.as_mut_slice().copy_from_slice(y0);
        // SAFETY: `mem` and `y` are live; CVodeReInit copies y0.
        let f = unsafe { sys::CVodeReInit(self.mem, t0, self.y.raw()) };
        self.check("CVodeReInit", f)?;
        self.t = t0;
        Ok(())
    }

    /// Turns on forward sensitivities with respect to `params` (handed to the system through
    /// [`OdeSystem::set_sens_params`]), with scaling `pbar` and initial sensitivities `ys0`.
    /// SUNDIALS forms the sensitivity equations by difference quotients.
    pub fn enable_sensitivities(&mut self, params: &[f64], pbar: &[f64], ys0: &[Vec<f64>]) -> Result<(), SolverError> {
        let ns = params.len();
        if ns == 0 || pbar.len() != ns || ys0.len() != ns || ys0.iter().any(|v| v.len() != self.ud.n) {
            return Err(SolverError::InvalidInput(format!(
                "sensitivities need matching params ({ns}), pbar ({}) and ys0 ({} vectors of length {})",
                pbar.len(),
                ys0.len(),
                self.ud.n
            )));
        }
        let mut ys = VectorArray::new(&self.y, ns)?;
        for (i, v) in ys0.iter().enumerate() {
            ys.get_mut(i).copy_from_slice(v);
        }
        self.ud.params = params.to_vec();
        self.ud.sens_active = true;
        self.ud.system.set_sens_params(params);
        let mut pbar = pbar.to_vec();
        let mut plist: Vec<c_int> = (0..ns as c_int).collect();
        // SAFETY: `mem` is live; `ys` holds ns vectors shaped like y; `params` lives in the boxed
        // UserData for the integrator's lifetime and is never resized while sensitivities are on
        // (CVODES keeps the pointer, copies pbar and plist).
        unsafe {
            let f = sys::CVodeSensInit(self.mem, ns as c_int, sys::CV_SIMULTANEOUS, None, ys.raw());
            self.check("CVodeSensInit", f)?;
            let f =
                sys::CVodeSetSensParams(self.mem, self.ud.params.as_mut_ptr(), pbar.as_mut_ptr(), plist.as_mut_ptr());
            self.check("CVodeSetSensParams", f)?;
            self.check("CVodeSensEEtolerances", sys::CVodeSensEEtolerances(self.mem))?;
            self.check("CVodeSetSensErrCon", sys::CVodeSetSensErrCon(self.mem, 1))?;
        }
        self.sens = Some(Sensitivities { ys, count: ns });
        Ok(())
    }

    /// Restarts the sensitivities from `ys0` (after an event).
    pub fn reinit_sensitivities(&mut self, ys0: &[Vec<f64>]) -> Result<(), SolverError> {
        let n = self.ud.n;
        let Some(s) = self.sens.as_mut() else {
            return Err(SolverError::InvalidInput("sensitivities are not enabled".into()));
        };
        if ys0.len() != s.count || ys0.iter().any(|v| v.len() != n) {
            return Err(SolverError::InvalidInput("reinit_sensitivities: wrong shape".into()));
        }
        for (i, v) in ys0.iter().enumerate() {
            s.ys.get_mut(i).copy_from_slice(v);
        }
        let raw = s.ys.raw();
        // SAFETY: `mem` is live and sensitivities were initialised with this shape.
        let f = unsafe { sys::CVodeSensReInit(self.mem, sys::CV_SIMULTANEOUS, raw) };
        self.check("CVodeSensReInit", f).map(|_| ())
    }

    /// Sensitivities dy/dp_i at [`Cvode::t`], one vector per parameter.
    pub fn sensitivities(&self) -> Vec<Vec<f64>> {
        match &self.sens {
            Some(s) => (0..s.count).map(|i| s.ys.get(i).to_vec()).collect(),
            None => Vec::new(),
        }
    }

    /// Number of root returns so far.
    pub fn roots_found(&self) -> i64 {
        self.roots_found
    }

    pub fn system(&self) -> &S {
        &self.ud.system
    }

    pub fn system_mut(&mut self) -> &mut S {
        &mut self.ud.system
    }

    /// Work counters since creation (or the last re-initialisation, which resets them).
    pub fn stats(&self) -> Stats {
        let mut c = Counters::default();
        let (mut qcur, mut hcur) = (0 as c_int, 0.0);
        // SAFETY: `mem` is live; every pointer addresses a local of the documented type. The
        // getters only fail for a NULL memory or a missing linear solver, neither possible here.
        unsafe {
            sys::CVodeGetIntegratorStats(
                self.mem,
                &mut c.steps,
                &mut c.fn_evals,
                &mut c.lin_setups,
                &mut c.err_test_fails,
                &mut c.last_order,
                &mut qcur,
                &mut c.init_step_s,
                &mut c.last_step_s,
                &mut hcur,
                &mut c.current_time_s,
            );
            sys::CVodeGetNonlinSolvStats(self.mem, &mut c.nonlin_iters, &mut c.nonlin_conv_fails);
            sys::CVodeGetNumJacEvals(self.mem, &mut c.jac_evals);
            sys::CVodeGetNumGEvals(self.mem, &mut c.root_fn_evals);
        }
        c.into()
    }
}

impl<S: OdeSystem> Drop for Cvode<S> {
    fn drop(&mut self) {
        // SAFETY: `mem` came from CVodeCreate and is freed once; the remaining fields (vectors,
        // linear solver, user data, context) are dropped after this, in declaration order.
        unsafe { sys::CVodeFree(&mut self.mem) };
        self.mem = ptr::null_mut();
    }
}

// SAFETY: a Cvode owns every SUNDIALS object it uses, including its own SUNContext, and no
// other value holds pointers into them; SUNDIALS objects are not tied to the creating thread.
// Moving the whole integrator to another thread is therefore sound when the system is Send.
unsafe impl<S: OdeSystem + Send> Send for Cvode<S> {}
