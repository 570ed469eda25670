//! IDAS on F(t, y, y') = 0: variable-order BDF with Newton iterations and a dense direct
//! linear solver, consistent initial conditions (`IDACalcIC`), inequality constraints,
//! rootfinding, re-initialisation and forward sensitivities.

use std::os::raw::{c_char, c_int, c_long, c_void};
use std::ptr;

use super::cvode::{flag_name, UserData};
use super::error::{ida_meaning, Integrator};
use super::handles::{
    dense_view, guarded, record_message, slice_of, slice_of_mut, CallbackLog, Context, DenseLinearSolver, NVector,
    VectorArray,
};
use super::{
    sys, AbsTol, CallbackError, Counters, DenseMatrixView, Outcome, RootDirection, SolverError, SolverOptions, Stats,
};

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

struct Sensitivities {
    ys: VectorArray,
    yps: VectorArray,
    count: usize,
}

/// An IDAS integrator owning its system, its SUNDIALS context and all SUNDIALS objects.
pub struct Ida<S: DaeSystem> {
    mem: *mut c_void,
    sens: Option<Sensitivities>,
    ls: DenseLinearSolver,
    y: NVector,
    yp: NVector,
    ud: Box<UserData<S>>,
    ctx: Context,
    t: f64,
    roots_found: i64,
}

extern "C" fn res_trampoline<S: DaeSystem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    r: sys::N_Vector,
    data: *mut c_void,
) -> c_int {
    // SAFETY: `data` is the Box<UserData<S>> registered with IDASetUserData, alive while the
    // integrator is; SUNDIALS passes distinct live vectors of length n.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let (y, yp, r) = unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n), slice_of_mut(r, ud.n)) };
    if ud.sens_active {
        ud.system.set_sens_params(&ud.params);
    }
    let system = &mut ud.system;
    guarded(&mut ud.log, "residual", t, || system.residual(t, y, yp, r))
}

extern "C" fn root_trampoline<S: DaeSystem>(
    t: f64,
    y: sys::N_Vector,
    yp: sys::N_Vector,
    gout: *mut f64,
    data: *mut c_void,
) -> c_int {
    // SAFETY: as in res_trampoline; `gout` has room for the registered root functions.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let (y, yp) = unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n)) };
    let g = unsafe { std::slice::from_raw_parts_mut(gout, ud.n_roots) };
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
    // SAFETY: as in res_trampoline; `jac` is the dense n x n matrix attached to the solver.
    let ud = unsafe { &mut *(data as *mut UserData<S>) };
    let (y, yp, r) = unsafe { (slice_of(y, ud.n), slice_of(yp, ud.n), slice_of(r, ud.n)) };
    let mut view = unsafe { dense_view(jac) };
    let system = &mut ud.system;
    guarded(&mut ud.log, "Jacobian", t, || system.jacobian(t, cj, y, yp, r, &mut view))
}

extern "C" fn err_trampoline<S: DaeSystem>(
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

impl<S: DaeSystem> Ida<S> {
    /// Creates an integrator at (t0, y0, y'0) with a dense linear solver.
    pub fn new(system: S, t0: f64, y0: &[f64], yp0: &[f64], options: &SolverOptions) -> Result<Self, SolverError> {
        let n = y0.len();
        if n == 0 || yp0.len() != n {
            return Err(SolverError::InvalidInput(format!("y0 has {n} entries and yp0 {}", yp0.len())));
        }
        options.validate(n)?;
        let ctx = Context::new()?;
        let y = NVector::from_slice(&ctx, y0)?;
        let yp = NVector::from_slice(&ctx, yp0)?;
        let ls = DenseLinearSolver::new(&ctx, &y)?;
        // SAFETY: IDACreate allocates integrator memory in the live context.
        let mem = unsafe { sys::IDACreate(ctx.raw()) };
        if mem.is_null() {
            return Err(SolverError::Allocation { what: "IDA memory" });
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
        let mut ida = Ida { mem, sens: None, ls, y, yp, ud, ctx, t: t0, roots_found: 0 };
        let data = ida.ud.as_mut() as *mut UserData<S> as *mut c_void;
        // SAFETY (all calls below): `mem` is live; vectors, matrix and solver belong to the same
        // context; `data` points into the boxed UserData that outlives `mem` (freed in Drop).
        unsafe {
            ida.check("IDAInit", sys::IDAInit(ida.mem, Some(res_trampoline::<S>), t0, ida.y.raw(), ida.yp.raw()))?;
            ida.check("IDASetUserData", sys::IDASetUserData(ida.mem, data))?;
            ida.check("IDASetErrHandlerFn", sys::IDASetErrHandlerFn(ida.mem, Some(err_trampoline::<S>), data))?;
            ida.check("IDASetLinearSolver", sys::IDASetLinearSolver(ida.mem, ida.ls.solver(), ida.ls.matrix()))?;
            if has_jac {
                ida.check("IDASetJacFn", sys::IDASetJacFn(ida.mem, Some(jac_trampoline::<S>)))?;
            }
        }
        ida.apply_options(options)?;
        Ok(ida)
    }

    fn apply_options(&mut self, o: &SolverOptions) -> Result<(), SolverError> {
        // SAFETY: `mem` is live; the tolerance vector is copied by IDASVtolerances.
        unsafe {
            match &o.atol {
                AbsTol::Scalar(a) => self.check("IDASStolerances", sys::IDASStolerances(self.mem, o.rtol, *a))?,
                AbsTol::Vector(v) => {
                    let atol = NVector::from_slice(&self.ctx, v)?;
                    self.check("IDASVtolerances", sys::IDASVtolerances(self.mem, o.rtol, atol.raw()))?
                }
            };
            self.check("IDASetMaxNumSteps", sys::IDASetMaxNumSteps(self.mem, o.max_steps as c_long))?;
            if let Some(h) = o.init_step {
                self.check("IDASetInitStep", sys::IDASetInitStep(self.mem, h))?;
            }
            if let Some(h) = o.max_step {
                self.check("IDASetMaxStep", sys::IDASetMaxStep(self.mem, h))?;
            }
            if let Some(q) = o.max_order {
                self.check("IDASetMaxOrd", sys::IDASetMaxOrd(self.mem, q))?;
            }
            if let Some(m) = o.max_err_test_fails {
                self.check("IDASetMaxErrTestFails", sys::IDASetMaxErrTestFails(self.mem, m))?;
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
            return Err(SolverError::Callback { integrator: Integrator::Ida, function, flag, message, t_s });
        }
        Err(SolverError::Flag {
            integrator: Integrator::Ida,
            function,
            flag,
            name: flag_name(sys::IDAGetReturnFlagName, flag),
            meaning: ida_meaning(flag),
            t_s,
            sundials_message: self.ud.message.take(),
            model_note: self.ud.log.recoverable.take(),
        })
    }

    fn current_time(&self) -> f64 {
        let mut t = self.t;
        // SAFETY: `mem` is live; IDAGetCurrentTime writes one real.
        unsafe { sys::IDAGetCurrentTime(self.mem, &mut t) };
        t
    }

    /// Marks each state differential or algebraic (needed by `calc_ic` and for error control
    /// exclusion of algebraic states is not applied: all states are error-controlled).
    pub fn set_variable_kinds(&mut self, kinds: &[VariableKind]) -> Result<(), SolverError> {
        if kinds.len() != self.ud.n {
            return Err(SolverError::InvalidInput(format!("{} variable kinds for {} states", kinds.len(), self.ud.n)));
        }
        let values: Vec<f64> = kinds.iter().map(|k| if *k == VariableKind::Differential { 1.0 } else { 0.0 }).collect();
        let id = NVector::from_slice(&self.ctx, &values)?;
        // SAFETY: `mem` and `id` are live; IDASetId copies the vector.
        unsafe { self.check("IDASetId", sys::IDASetId(self.mem, id.raw())) }.map(|_| ())
    }

    /// Sets inequality constraints on the states (IDA reduces the step to honour them).
    pub fn set_constraints(&mut self, constraints: &[Constraint]) -> Result<(), SolverError> {
        if constraints.len() != self.ud.n {
            return Err(SolverError::InvalidInput(format!(
                "{} constraints for {} states",
                constraints.len(),
                self.ud.n
            )));
        }
        let values: Vec<f64> = constraints.iter().map(|c| c.as_real()).collect();
        let c = NVector::from_slice(&self.ctx, &values)?;
        // SAFETY: `mem` and `c` are live; IDASetConstraints copies the vector.
        unsafe { self.check("IDASetConstraints", sys::IDASetConstraints(self.mem, c.raw())) }.map(|_| ())
    }

    /// Excludes the algebraic states from the local error test when true.
    pub fn set_suppress_alg(&mut self, suppress: bool) -> Result<(), SolverError> {
        // SAFETY: `mem` is live.
        unsafe { self.check("IDASetSuppressAlg", sys::IDASetSuppressAlg(self.mem, suppress as c_int)) }.map(|_| ())
    }

    /// Makes (y, y') consistent: computes the algebraic states and the derivatives of the
    /// differential states from the given differential states (`IDA_YA_YDP_INIT`). Needs
    /// [`Ida::set_variable_kinds`]. `t_out1` is the first output time (sets the scale).
    pub fn calc_ic(&mut self, t_out1: f64) -> Result<(), SolverError> {
        self.calc_ic_mode(sys::IDA_YA_YDP_INIT, t_out1)
    }

    /// Computes all of y from the given y' (`IDA_Y_INIT`).
    pub fn calc_ic_y(&mut self, t_out1: f64) -> Result<(), SolverError> {
        self.calc_ic_mode(sys::IDA_Y_INIT, t_out1)
    }

    fn calc_ic_mode(&mut self, mode: c_int, t_out1: f64) -> Result<(), SolverError> {
        // SAFETY: `mem`, `y`, `yp` are live and of length n.
        unsafe {
            let f = sys::IDACalcIC(self.mem, mode, t_out1);
            self.check("IDACalcIC", f)?;
            let f = sys::IDAGetConsistentIC(self.mem, self.y.raw(), self.yp.raw());
            self.check("IDAGetConsistentIC", f)?;
        }
        Ok(())
    }

    /// Installs root functions with the given directions (empty removes them).
    pub fn set_roots(&mut self, directions: &[RootDirection]) -> Result<(), SolverError> {
        let n = directions.len();
        self.ud.n_roots = n;
        let g: sys::IDARootFn = if n > 0 { Some(root_trampoline::<S>) } else { None };
        // SAFETY: `mem` is live; the direction array is copied by IDASetRootDirection.
        unsafe {
            self.check("IDARootInit", sys::IDARootInit(self.mem, n as c_int, g))?;
            if n > 0 {
                let mut dirs: Vec<c_int> = directions.iter().map(|d| d.as_c()).collect();
                self.check("IDASetRootDirection", sys::IDASetRootDirection(self.mem, dirs.as_mut_ptr()))?;
                self.check("IDASetNoInactiveRootWarn", sys::IDASetNoInactiveRootWarn(self.mem))?;
            }
        }
        Ok(())
    }

    /// The integrator will not step past `t_stop`.
    pub fn set_stop_time(&mut self, t_stop: f64) -> Result<(), SolverError> {
        // SAFETY: `mem` is live.
        unsafe { self.check("IDASetStopTime", sys::IDASetStopTime(self.mem, t_stop)) }.map(|_| ())
    }

    /// Integrates to `t_out`, or to the first root or stop time before it.
    pub fn solve_to(&mut self, t_out: f64) -> Result<Outcome, SolverError> {
        self.advance(t_out, sys::IDA_NORMAL)
    }

    /// Takes one internal step towards `t_out`.
    pub fn step(&mut self, t_out: f64) -> Result<Outcome, SolverError> {
        self.advance(t_out, sys::IDA_ONE_STEP)
    }

    fn advance(&mut self, t_out: f64, task: c_int) -> Result<Outcome, SolverError> {
        let mut t = self.t;
        // SAFETY: `mem`, `y`, `yp` are live; IDASolve writes the solution and time into them.
        let flag = unsafe { sys::IDASolve(self.mem, t_out, &mut t, self.y.raw(), self.yp.raw(), task) };
        self.t = t;
        let flag = self.check("IDASolve", flag)?;
        // SUNDIALS recovered from any rejected trial state: the note is stale now.
        self.ud.log.recoverable = None;
        if let Some(s) = self.sens.as_mut() {
            let mut ts = t;
            // SAFETY: sensitivities were initialised with this shape.
            let f = unsafe { sys::IDAGetSens(self.mem, &mut ts, s.ys.raw()) };
            self.check("IDAGetSens", f)?;
        }
        Ok(match flag {
            sys::IDA_ROOT_RETURN => {
                let mut info = vec![0 as c_int; self.ud.n_roots];
                // SAFETY: `info` has one slot per root function.
                let f = unsafe { sys::IDAGetRootInfo(self.mem, info.as_mut_ptr()) };
                self.check("IDAGetRootInfo", f)?;
                self.roots_found += 1;
                Outcome::Root(info)
            }
            sys::IDA_TSTOP_RETURN => Outcome::StopTime,
            _ if task == sys::IDA_ONE_STEP => Outcome::Step,
            _ => Outcome::Reached,
        })
    }

    pub fn t(&self) -> f64 {
        self.t
    }

    pub fn y(&self) -> &[f64] {
        self.y.as_slice()
    }

    pub fn yp(&self) -> &[f64] {
        self.yp.as_slice()
    }

    /// The k-th derivative of the interpolating polynomial at `t` (within the last step).
    pub fn dky(&mut self, t: f64, k: i32) -> Result<Vec<f64>, SolverError> {
        let mut out = NVector::new(&self.ctx, self.ud.n)?;
        // SAFETY: `mem` and `out` are live and of length n.
        let f = unsafe { sys::IDAGetDky(self.mem, t, k, out.raw()) };
        self.check("IDAGetDky", f)?;
        Ok(out.as_mut_slice().to_vec())
    }

    /// Restarts at (t0, y0, y'0), keeping tolerances, id, constraints, roots and options. Call
    /// [`Ida::calc_ic`] afterwards when the new phase changes the algebraic relations.
    pub fn reinit(&mut self, t0: f64, y0: &[f64], yp0: &[f64]) -> Result<(), SolverError> {
        let n = self.ud.n;
        if y0.len() != n || yp0.len() != n {
            return Err(SolverError::InvalidInput(format!(
                "reinit with {}/{} states, expected {n}",
                y0.len(),
                yp0.len()
            )));
        }
        self.y.as_mut_slice().copy_from_slice(y0);
        self.yp.as_mut_slice().copy_from_slice(yp0);
        // SAFETY: `mem`, `y`, `yp` are live; IDAReInit copies them.
        let f = unsafe { sys::IDAReInit(self.mem, t0, self.y.raw(), self.yp.raw()) };
        self.check("IDAReInit", f)?;
        self.t = t0;
        Ok(())
    }

    /// Turns on forward sensitivities with respect to `params` (see [`DaeSystem::set_sens_params`]),
    /// scaling `pbar`, initial sensitivities `ys0` and their derivatives `yps0`. The sensitivity
    /// residuals are formed by difference quotients.
    pub fn enable_sensitivities(
        &mut self,
        params: &[f64],
        pbar: &[f64],
        ys0: &[Vec<f64>],
        yps0: &[Vec<f64>],
    ) -> Result<(), SolverError> {
        let ns = params.len();
        let n = self.ud.n;
        let bad = |v: &[Vec<f64>]| v.len() != ns || v.iter().any(|x| x.len() != n);
        if ns == 0 || pbar.len() != ns || bad(ys0) || bad(yps0) {
            return Err(SolverError::InvalidInput(format!(
                "sensitivities need matching params ({ns}), pbar ({}), ys0 and yps0 ({} vectors of length {n})",
                pbar.len(),
                ys0.len()
            )));
        }
        let mut ys = VectorArray::new(&self.y, ns)?;
        let mut yps = VectorArray::new(&self.y, ns)?;
        for i in 0..ns {
            ys.get_mut(i).copy_from_slice(&ys0[i]);
            yps.get_mut(i).copy_from_slice(&yps0[i]);
        }
        self.ud.params = params.to_vec();
        self.ud.sens_active = true;
        self.ud.system.set_sens_params(params);
        let mut pbar = pbar.to_vec();
        let mut plist: Vec<c_int> = (0..ns as c_int).collect();
        // SAFETY: `mem` is live; `ys`/`yps` hold ns vectors shaped like y; `params` lives in the
        // boxed UserData and is never resized while sensitivities are on (IDAS keeps the
        // pointer, copies pbar and plist).
        unsafe {
            let f = sys::IDASensInit(self.mem, ns as c_int, sys::IDA_SIMULTANEOUS, None, ys.raw(), yps.raw());
            self.check("IDASensInit", f)?;
            let f = sys::IDASetSensParams(self.mem, self.ud.params.as_mut_ptr(), pbar.as_mut_ptr(), plist.as_mut_ptr());
            self.check("IDASetSensParams", f)?;
            self.check("IDASensEEtolerances", sys::IDASensEEtolerances(self.mem))?;
            self.check("IDASetSensErrCon", sys::IDASetSensErrCon(self.mem, 1))?;
        }
        self.sens = Some(Sensitivities { ys, yps, count: ns });
        Ok(())
    }

    /// Restarts the sensitivities from (`ys0`, `yps0`) after an event.
    pub fn reinit_sensitivities(&mut self, ys0: &[Vec<f64>], yps0: &[Vec<f64>]) -> Result<(), SolverError> {
        let n = self.ud.n;
        let Some(s) = self.sens.as_mut() else {
            return Err(SolverError::InvalidInput("sensitivities are not enabled".into()));
        };
        let bad = |v: &[Vec<f64>]| v.len() != s.count || v.iter().any(|x| x.len() != n);
        if bad(ys0) || bad(yps0) {
            return Err(SolverError::InvalidInput("reinit_sensitivities: wrong shape".into()));
        }
        for i in 0..s.count {
            s.ys.get_mut(i).copy_from_slice(&ys0[i]);
            s.yps.get_mut(i).copy_from_slice(&yps0[i]);
        }
        let (ys, yps) = (s.ys.raw(), s.yps.raw());
        // SAFETY: `mem` is live and sensitivities were initialised with this shape.
        let f = unsafe { sys::IDASensReInit(self.mem, sys::IDA_SIMULTANEOUS, ys, yps) };
        self.check("IDASensReInit", f).map(|_| ())
    }

    /// Sensitivities dy/dp_i at [`Ida::t`], one vector per parameter.
    pub fn sensitivities(&self) -> Vec<Vec<f64>> {
        match &self.sens {
            Some(s) => (0..s.count).map(|i| s.ys.get(i).to_vec()).collect(),
            None => Vec::new(),
        }
    }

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
            sys::IDAGetIntegratorStats(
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
            sys::IDAGetNonlinSolvStats(self.mem, &mut c.nonlin_iters, &mut c.nonlin_conv_fails);
            sys::IDAGetNumJacEvals(self.mem, &mut c.jac_evals);
            sys::IDAGetNumGEvals(self.mem, &mut c.root_fn_evals);
        }
        c.into()
    }
}

impl<S: DaeSystem> Drop for Ida<S> {
    fn drop(&mut self) {
        // SAFETY: `mem` came from IDACreate and is freed once; the remaining fields are dropped
        // after this, in declaration order, the context last.
        unsafe { sys::IDAFree(&mut self.mem) };
        self.mem = ptr::null_mut();
    }
}

// SAFETY: as for Cvode: the integrator owns its context and every object made from it.
unsafe impl<S: DaeSystem + Send> Send for Ida<S> {}
