//! The code CVODES and IDAS share, written once: the flag checker, the options applier,
//! rootfinding, stepping, dense output, re-initialisation, sensitivities, statistics, the error
//! report with the largest local errors, and the drop order. `Core<B>` holds the SUNDIALS objects
//! of one integrator; the method-specific calls come from its [`Backend`]: a table of the
//! SUNDIALS functions whose C signatures are the same for both methods ([`Api`]) and a few
//! functions for the calls that differ (`CVode` and `IDASolve`, the init and re-init calls,
//! the callbacks).

use std::os::raw::{c_char, c_int, c_long, c_void};
use std::ptr::{self, NonNull};

use super::error::{flag_name, LocalError, Method};
use super::handles::{record_message, CallbackLog, Context, DenseLinearSolver, NVector, SensParams, VectorArray};
use super::kernels::{install_matrix_ops, install_vector_ops};
use super::{sys, AbsTol, Counters, Kernels, Outcome, RootDirection, SolverError, SolverOptions, Stats};

/// Integrator memory as SUNDIALS hands it out (`void *cvode_mem`, `void *ida_mem`).
pub(crate) type Mem = *mut c_void;

/// A SUNDIALS function with the name its errors report.
#[derive(Clone, Copy)]
pub(crate) struct Named<F> {
    pub(crate) name: &'static str,
    pub(crate) f: F,
}

/// `named!(CVodeSetStopTime)` is the function from `sys` with its name.
macro_rules! named {
    ($f:ident) => {
        $crate::solver::backend::Named { name: stringify!($f), f: $crate::solver::sys::$f }
    };
}
pub(crate) use named;

/// The [`Integrator`](super::Integrator) methods that are the same for both methods, for an
/// integrator type with a `core: Core<_>` field.
macro_rules! delegate_to_core {
    () => {
        fn system(&self) -> &Self::System {
            self.core.system()
        }
        fn system_mut(&mut self) -> &mut Self::System {
            self.core.system_mut()
        }
        fn len(&self) -> usize {
            self.core.len()
        }
        fn t(&self) -> f64 {
            self.core.t()
        }
        fn state(&self) -> &[f64] {
            self.core.state()
        }
        fn step(&mut self, t_out: f64) -> Result<$crate::solver::Outcome, SolverError> {
            self.core.advance(t_out, true)
        }
        fn solve_to(&mut self, t_out: f64) -> Result<$crate::solver::Outcome, SolverError> {
            self.core.advance(t_out, false)
        }
        fn interpolate_into(&mut self, t: f64, k: i32, out: &mut [f64]) -> Result<(), SolverError> {
            self.core.interpolate_into(t, k, out)
        }
        fn set_roots(&mut self, directions: &[$crate::solver::RootDirection]) -> Result<(), SolverError> {
            self.core.set_roots(directions)
        }
        fn roots_found(&self) -> i64 {
            self.core.roots_found()
        }
        fn set_stop_time(&mut self, t_stop: f64) -> Result<(), SolverError> {
            self.core.set_stop_time(t_stop)
        }
        fn set_max_order(&mut self, max_order: i32) -> Result<(), SolverError> {
            self.core.set_max_order(max_order)
        }
        fn set_options(&mut self, options: &SolverOptions) -> Result<(), SolverError> {
            self.core.apply_options(options)
        }
        fn stats(&self) -> $crate::solver::Stats {
            self.core.stats()
        }
        fn sensitivity_count(&self) -> usize {
            self.core.sensitivity_count()
        }
        fn sensitivities_into(&self, i: usize, out: &mut [f64]) -> Result<(), SolverError> {
            self.core.sensitivities_into(i, out)
        }
        fn sensitivity_at_into(&mut self, t: f64, k: i32, i: usize, out: &mut [f64]) -> Result<(), SolverError> {
            self.core.sensitivity_at_into(t, k, i, out)
        }
    };
}
pub(crate) use delegate_to_core;

type MemFn = unsafe extern "C" fn(Mem) -> c_int;
type IntFn = unsafe extern "C" fn(Mem, c_int) -> c_int;
type LongFn = unsafe extern "C" fn(Mem, c_long) -> c_int;
type RealFn = unsafe extern "C" fn(Mem, f64) -> c_int;
type IntArrayFn = unsafe extern "C" fn(Mem, *mut c_int) -> c_int;
type VectorFn = unsafe extern "C" fn(Mem, sys::N_Vector) -> c_int;
type RealOutFn = unsafe extern "C" fn(Mem, *mut f64) -> c_int;
type LongOutFn = unsafe extern "C" fn(Mem, *mut c_long) -> c_int;
type LongOut2Fn = unsafe extern "C" fn(Mem, *mut c_long, *mut c_long) -> c_int;
type DkyFn = unsafe extern "C" fn(Mem, f64, c_int, sys::N_Vector) -> c_int;
type TolScalarFn = unsafe extern "C" fn(Mem, f64, f64) -> c_int;
type TolVectorFn = unsafe extern "C" fn(Mem, f64, sys::N_Vector) -> c_int;
type ErrHandlerSetFn = unsafe extern "C" fn(Mem, sys::CVErrHandlerFn, *mut c_void) -> c_int;
type LinSolSetFn = unsafe extern "C" fn(Mem, sys::SUNLinearSolver, sys::SUNMatrix) -> c_int;
type SensGetFn = unsafe extern "C" fn(Mem, *mut f64, *mut sys::N_Vector) -> c_int;
type SensParamsFn = unsafe extern "C" fn(Mem, *mut f64, *mut f64, *mut c_int) -> c_int;
type SensDkyFn = unsafe extern "C" fn(Mem, f64, c_int, c_int, sys::N_Vector) -> c_int;
type IntegratorStatsFn = unsafe extern "C" fn(
    Mem,
    *mut c_long,
    *mut c_long,
    *mut c_long,
    *mut c_long,
    *mut c_int,
    *mut c_int,
    *mut f64,
    *mut f64,
    *mut f64,
    *mut f64,
) -> c_int;

/// The SUNDIALS functions and constants whose C signatures CVODES and IDAS share, for one of
/// them (`CVODES_API` in `cvode.rs`, `IDAS_API` in `ida.rs`).
pub(crate) struct Api {
    pub(crate) method: Method,
    /// What the integrator memory is called when its allocation fails.
    pub(crate) memory: &'static str,
    pub(crate) flag_name: unsafe extern "C" fn(c_long) -> *mut c_char,
    /// `CV_NORMAL`/`IDA_NORMAL` and `CV_ONE_STEP`/`IDA_ONE_STEP`.
    pub(crate) normal: c_int,
    pub(crate) one_step: c_int,
    pub(crate) root_return: c_int,
    pub(crate) tstop_return: c_int,
    /// Flags after which the weighted local errors say which states stopped the solver: the
    /// error-test failure, the convergence failure and too much work.
    pub(crate) local_error_flags: [c_int; 3],
    pub(crate) free: unsafe extern "C" fn(*mut Mem),
    pub(crate) set_user_data: Named<unsafe extern "C" fn(Mem, *mut c_void) -> c_int>,
    pub(crate) set_err_handler: Named<ErrHandlerSetFn>,
    pub(crate) set_linear_solver: Named<LinSolSetFn>,
    pub(crate) ss_tolerances: Named<TolScalarFn>,
    pub(crate) sv_tolerances: Named<TolVectorFn>,
    pub(crate) set_max_num_steps: Named<LongFn>,
    pub(crate) set_init_step: Named<RealFn>,
    pub(crate) set_max_step: Named<RealFn>,
    pub(crate) set_max_ord: Named<IntFn>,
    pub(crate) set_max_err_test_fails: Named<IntFn>,
    pub(crate) set_stop_time: Named<RealFn>,
    pub(crate) set_root_direction: Named<IntArrayFn>,
    pub(crate) set_no_inactive_root_warn: Named<MemFn>,
    pub(crate) get_root_info: Named<IntArrayFn>,
    pub(crate) get_dky: Named<DkyFn>,
    pub(crate) get_current_time: RealOutFn,
    pub(crate) get_err_weights: VectorFn,
    pub(crate) get_est_local_errors: VectorFn,
    pub(crate) get_integrator_stats: IntegratorStatsFn,
    pub(crate) get_nonlin_solv_stats: LongOut2Fn,
    pub(crate) get_num_jac_evals: LongOutFn,
    pub(crate) get_num_g_evals: LongOutFn,
    pub(crate) get_sens: Named<SensGetFn>,
    pub(crate) set_sens_params: Named<SensParamsFn>,
    pub(crate) sens_ee_tolerances: Named<MemFn>,
    pub(crate) set_sens_err_con: Named<IntFn>,
    /// `*GetSensDky1`: the k-th derivative of one sensitivity's interpolant at t.
    pub(crate) get_sens_dky1: Named<SensDkyFn>,
}

/// The calls whose C signatures differ between CVODES and IDAS, and the system's hooks. Each
/// returns the name of the SUNDIALS function it called with its flag.
///
/// # Safety
/// Every function must be called with live integrator memory made by [`Backend::create`] for
/// this backend, with vectors of the system's length from the same context, and with the
/// memory's user data set to a live `UserData<Self::System>`.
pub(crate) trait Backend {
    type System;
    const API: &'static Api;
    fn has_jacobian(system: &Self::System) -> bool;
    fn state_name(system: &Self::System, i: usize) -> Option<&str>;
    fn set_sens_params(system: &mut Self::System, p: &[f64]);
    /// True when the system computes its sensitivity right-hand sides itself (CVODES only);
    /// otherwise SUNDIALS forms them by difference quotients.
    fn has_sensitivity_rhs(_system: &Self::System) -> bool {
        false
    }
    /// `CVodeCreate(CV_BDF)` or `IDACreate`.
    unsafe fn create(ctx: sys::SUNContext) -> Mem;
    /// `CVodeInit` or `IDAInit`, registering the residual or right-hand side trampoline.
    unsafe fn init(mem: Mem, t0: f64, y: sys::N_Vector, yp: sys::N_Vector) -> (&'static str, c_int);
    unsafe fn set_jac_fn(mem: Mem) -> (&'static str, c_int);
    /// `*RootInit` with the root trampoline (none when `n_roots` is 0).
    unsafe fn root_init(mem: Mem, n_roots: c_int) -> (&'static str, c_int);
    /// `CVode` or `IDASolve`: writes the time reached into `t`.
    unsafe fn solve(mem: Mem, t_out: f64, y: sys::N_Vector, yp: sys::N_Vector, t: &mut f64, task: c_int) -> c_int;
    const SOLVE: &'static str;
    unsafe fn reinit(mem: Mem, t0: f64, y: sys::N_Vector, yp: sys::N_Vector) -> (&'static str, c_int);
    /// `*SensInit`; `analytic` registers the system's own sensitivity right-hand side.
    unsafe fn sens_init(
        mem: Mem,
        ns: c_int,
        ys: *mut sys::N_Vector,
        yps: *mut sys::N_Vector,
        analytic: bool,
    ) -> (&'static str, c_int);
    unsafe fn sens_reinit(mem: Mem, ys: *mut sys::N_Vector, yps: *mut sys::N_Vector) -> (&'static str, c_int);
}

/// What the callbacks reach through SUNDIALS' `user_data` pointer.
pub(crate) struct UserData<S> {
    pub(crate) system: S,
    pub(crate) n: usize,
    pub(crate) n_roots: usize,
    pub(crate) log: CallbackLog,
    pub(crate) message: Option<String>,
    pub(crate) params: SensParams,
    pub(crate) sens_active: bool,
}

/// SUNDIALS' error handler: keeps the message of a failure for the error SolverError reports.
pub(crate) extern "C" fn err_trampoline<S>(
    code: c_int,
    _module: *const c_char,
    function: *const c_char,
    msg: *mut c_char,
    data: *mut c_void,
) {
    if code < 0 {
        // SAFETY: `data` is the UserData<S> registered with *SetErrHandlerFn; SUNDIALS calls the
        // handler inside one of its functions, which Core calls only through &mut self, so no
        // Rust reference to the user data is alive.
        let ud = unsafe { &mut *(data as *mut UserData<S>) };
        record_message(&mut ud.message, function, msg);
    }
}

/// How many states a failure names.
const LOCAL_ERRORS_REPORTED: usize = 5;

struct Sensitivities {
    ys: VectorArray,
    /// y_p' of each parameter (IDAS only).
    yps: Option<VectorArray>,
    count: usize,
}

impl Sensitivities {
    /// Copies initial sensitivities (and their derivatives, where the method has them) into the
    /// vectors SUNDIALS is handed.
    fn load(&mut self, ys0: &[Vec<f64>], yps0: Option<&[Vec<f64>]>) {
        for (i, v) in ys0.iter().enumerate() {
            self.ys.get_mut(i).copy_from_slice(v);
        }
        if let (Some(yps), Some(yps0)) = (self.yps.as_mut(), yps0) {
            for (i, v) in yps0.iter().enumerate() {
                yps.get_mut(i).copy_from_slice(v);
            }
        }
    }
}

/// One integrator: its SUNDIALS memory and every SUNDIALS object it uses, its own context,
/// and the user data the callbacks see.
pub(crate) struct Core<B: Backend> {
    mem: Mem,
    // The fields below are dropped in declaration order after Drop has freed `mem` and the
    // user data; the context goes last, after every object made from it.
    sens: Option<Sensitivities>,
    ls: DenseLinearSolver,
    y: NVector,
    /// y' (IDAS only).
    yp: Option<NVector>,
    /// The persistent output of `*GetDky` (Cantera's m_dky).
    dky: NVector,
    /// From `Box::into_raw` (through `Box::leak`), freed in Drop after the memory. SUNDIALS keeps a copy; Rust
    /// reaches the user data only through this pointer, never through a Box.
    ud: NonNull<UserData<B::System>>,
    pub(crate) ctx: Context,
    t: f64,
    /// SUNDIALS ran its initial setup (first step, or IDACalcIC) since creation or the last
    /// reinit: new tolerances would now break the error-weight function.
    setup_done: bool,
    /// A step was attempted since creation or the last reinit: new root functions would now
    /// miss the first step's root check.
    stepped: bool,
    roots_found: i64,
    root_info: Vec<c_int>,
}

impl<B: Backend> Core<B> {
    /// Creates the integrator at (t0, y0[, y'0]) with the dense linear solver
    /// `options.linear_solver` and the other `options`.
    pub(crate) fn new(
        system: B::System,
        t0: f64,
        y0: &[f64],
        yp0: Option<&[f64]>,
        options: &SolverOptions,
    ) -> Result<Self, SolverError> {
        let n = y0.len();
        if n == 0 {
            return Err(SolverError::InvalidInput("the state vector is empty".into()));
        }
        if let Some(yp0) = yp0.filter(|yp0| yp0.len() != n) {
            return Err(SolverError::InvalidInput(format!("y0 has {n} entries and yp0 {}", yp0.len())));
        }
        options.validate(n)?;
        let ctx = Context::new()?;
        let y = NVector::from_slice(&ctx, y0)?;
        let yp = yp0.map(|v| NVector::from_slice(&ctx, v)).transpose()?;
        let dky = NVector::new(&ctx, n)?;
        let ls = DenseLinearSolver::new(&ctx, &y, options.linear_solver)?;
        if options.kernels == Kernels::Rust {
            // SAFETY: the vectors are serial vectors and the matrix a dense one, all just made
            // and not yet handed to SUNDIALS; `init` clones y (and y') for every vector the
            // integrator keeps, and the clones copy the table.
            unsafe {
                for v in [Some(&y), yp.as_ref(), Some(&dky)].into_iter().flatten() {
                    install_vector_ops(v.raw());
                }
                install_matrix_ops(ls.matrix());
            }
        }
        // SAFETY: the context is live; `create` only allocates memory in it.
        let mem = unsafe { B::create(ctx.raw()) };
        if mem.is_null() {
            return Err(SolverError::Allocation { what: B::API.memory });
        }
        let has_jac = B::has_jacobian(&system);
        // Box::leak hands out the pointer Box::into_raw would, as a NonNull.
        let ud = NonNull::from(Box::leak(Box::new(UserData {
            system,
            n,
            n_roots: 0,
            log: CallbackLog::default(),
            message: None,
            params: SensParams::new(&[]),
            sens_active: false,
        })));
        let mut core = Core {
            mem,
            sens: None,
            ls,
            y,
            yp,
            dky,
            ud,
            ctx,
            t: t0,
            setup_done: false,
            stepped: false,
            roots_found: 0,
            root_info: Vec::new(),
        };
        let data = core.ud.as_ptr().cast::<c_void>();
        let yp_raw = core.yp_raw();
        let api = B::API;
        // SAFETY (all calls below): `mem` is live; vectors, matrix and solver belong to its
        // context; `data` is the user data that outlives `mem` (Drop frees it after the memory).
        unsafe {
            let (name, flag) = B::init(core.mem, t0, core.y_raw(), yp_raw);
            core.check(name, flag)?;
            core.check(api.set_user_data.name, (api.set_user_data.f)(core.mem, data))?;
            let handler: sys::CVErrHandlerFn = Some(err_trampoline::<B::System>);
            core.check(api.set_err_handler.name, (api.set_err_handler.f)(core.mem, handler, data))?;
            let (lin, mat) = (core.ls.solver(), core.ls.matrix());
            core.check(api.set_linear_solver.name, (api.set_linear_solver.f)(core.mem, lin, mat))?;
            if has_jac {
                let (name, flag) = B::set_jac_fn(core.mem);
                core.check(name, flag)?;
            }
        }
        core.apply_options(options)?;
        Ok(core)
    }

    pub(crate) fn mem(&self) -> Mem {
        self.mem
    }

    /// Records that a SUNDIALS call outside `advance` (IDACalcIC) ran the initial setup.
    pub(crate) fn note_setup_done(&mut self) {
        self.setup_done = true;
    }

    pub(crate) fn y_raw(&self) -> sys::N_Vector {
        self.y.raw()
    }

    /// y' (null for CVODES, which has none).
    pub(crate) fn yp_raw(&self) -> sys::N_Vector {
        self.yp.as_ref().map_or(ptr::null_mut(), |v| v.raw())
    }

    fn ud(&self) -> &UserData<B::System> {
        // SAFETY: the pointer came from Box::into_raw and stays live until Drop. SUNDIALS
        // dereferences its copy only inside calls that Core makes through &mut self, so no
        // callback runs while this shared borrow of self lives.
        unsafe { self.ud.as_ref() }
    }

    fn ud_mut(&mut self) -> &mut UserData<B::System> {
        // SAFETY: as in ud(), with exclusive access through &mut self: the borrow ends before
        // the next SUNDIALS call can hand the pointer to a callback.
        unsafe { self.ud.as_mut() }
    }

    pub(crate) fn system(&self) -> &B::System {
        &self.ud().system
    }

    pub(crate) fn system_mut(&mut self) -> &mut B::System {
        &mut self.ud_mut().system
    }

    pub(crate) fn len(&self) -> usize {
        self.ud().n
    }

    pub(crate) fn t(&self) -> f64 {
        self.t
    }

    pub(crate) fn state(&self) -> &[f64] {
        self.y.as_slice()
    }

    pub(crate) fn state_derivative(&self) -> Option<&[f64]> {
        self.yp.as_ref().map(|v| v.as_slice())
    }

    pub(crate) fn roots_found(&self) -> i64 {
        self.roots_found
    }

    /// Turns a SUNDIALS flag into Ok (non-negative) or the error naming it.
    pub(crate) fn check(&mut self, function: &'static str, flag: c_int) -> Result<c_int, SolverError> {
        if flag >= 0 {
            Ok(flag)
        } else {
            Err(self.error(function, flag))
        }
    }

    fn error(&mut self, function: &'static str, flag: c_int) -> SolverError {
        let api = B::API;
        let t_s = self.current_time();
        let integrator = api.method;
        if let Some(message) = self.ud_mut().log.fatal.take() {
            return SolverError::Callback { integrator, function, flag, message, t_s };
        }
        let largest_local_errors = if function == B::SOLVE && api.local_error_flags.contains(&flag) {
            self.largest_local_errors()
        } else {
            Vec::new()
        };
        let ud = self.ud_mut();
        SolverError::Flag {
            integrator,
            function,
            flag,
            name: flag_name(api.flag_name, flag),
            t_s,
            sundials_message: ud.message.take(),
            model_note: ud.log.recoverable.take(),
            largest_local_errors,
        }
    }

    /// The states with the largest |error weight x estimated local error| of the last step,
    /// largest first. Zero and NaN estimates (a diverged Newton iteration leaves NaN in every
    /// component) name nothing.
    fn largest_local_errors(&self) -> Vec<LocalError> {
        let api = B::API;
        let n = self.len();
        let (Ok(mut weights), Ok(mut errors)) = (NVector::new(&self.ctx, n), NVector::new(&self.ctx, n)) else {
            return Vec::new();
        };
        // SAFETY: `mem` is live and both vectors have the system's length, from its context.
        let ok = unsafe {
            (api.get_err_weights)(self.mem, weights.raw()) >= 0
                && (api.get_est_local_errors)(self.mem, errors.raw()) >= 0
        };
        if !ok {
            return Vec::new();
        }
        let weighted: Vec<f64> =
            weights.as_mut_slice().iter().zip(errors.as_mut_slice().iter()).map(|(w, e)| (w * e).abs()).collect();
        let mut order: Vec<usize> = (0..n).filter(|&i| weighted[i] > 0.0).collect();
        order.sort_by(|&a, &b| weighted[b].total_cmp(&weighted[a]));
        let y = self.state();
        order
            .into_iter()
            .take(LOCAL_ERRORS_REPORTED)
            .map(|index| LocalError {
                index,
                name: B::state_name(self.system(), index).map(str::to_owned),
                value: y[index],
                weighted_error: weighted[index],
            })
            .collect()
    }

    fn current_time(&self) -> f64 {
        let mut t = self.t;
        // SAFETY: `mem` is live; *GetCurrentTime writes one real.
        let flag = unsafe { (B::API.get_current_time)(self.mem, &mut t) };
        if flag < 0 {
            self.t
        } else {
            t
        }
    }

    /// Applies the tolerances and step controls (an option left at None keeps SUNDIALS'
    /// current value).
    pub(crate) fn apply_options(&mut self, o: &SolverOptions) -> Result<(), SolverError> {
        o.validate(self.len())?;
        if o.linear_solver != self.ls.kind() {
            // The solver is attached to the integrator memory at creation, once.
            return Err(SolverError::InvalidInput(format!(
                "{} was created with the {} linear solver; options ask for {}: create a new integrator",
                B::API.method,
                self.ls.kind(),
                o.linear_solver
            )));
        }
        if self.setup_done {
            // *SStolerances/*SVtolerances reset the error-weight function's data, which only the
            // initial setup of the first step after *Init/*ReInit sets again: a later step
            // would dereference NULL.
            return Err(SolverError::InvalidInput(format!(
                "{} takes new options only before the first step after creation or reinit: call reinit first",
                B::API.method
            )));
        }
        let api = B::API;
        let mem = self.mem;
        // SAFETY: `mem` is live; *SVtolerances copies the tolerance vector.
        unsafe {
            match &o.atol {
                AbsTol::Scalar(a) => self.check(api.ss_tolerances.name, (api.ss_tolerances.f)(mem, o.rtol, *a))?,
                AbsTol::Vector(v) => {
                    let atol = NVector::from_slice(&self.ctx, v)?;
                    self.check(api.sv_tolerances.name, (api.sv_tolerances.f)(mem, o.rtol, atol.raw()))?
                }
            };
            let steps = o.max_steps as c_long;
            self.check(api.set_max_num_steps.name, (api.set_max_num_steps.f)(mem, steps))?;
            if let Some(h) = o.init_step {
                self.check(api.set_init_step.name, (api.set_init_step.f)(mem, h))?;
            }
            if let Some(h) = o.max_step {
                self.check(api.set_max_step.name, (api.set_max_step.f)(mem, h))?;
            }
            if let Some(q) = o.max_order {
                self.set_max_order(q)?;
            }
            if let Some(m) = o.max_err_test_fails {
                self.check(api.set_max_err_test_fails.name, (api.set_max_err_test_fails.f)(mem, m))?;
            }
        }
        Ok(())
    }

    pub(crate) fn set_max_order(&mut self, max_order: i32) -> Result<(), SolverError> {
        let f = B::API.set_max_ord;
        // SAFETY: `mem` is live.
        self.check(f.name, unsafe { (f.f)(self.mem, max_order) }).map(|_| ())
    }

    pub(crate) fn set_stop_time(&mut self, t_stop: f64) -> Result<(), SolverError> {
        let f = B::API.set_stop_time;
        // SAFETY: `mem` is live.
        self.check(f.name, unsafe { (f.f)(self.mem, t_stop) }).map(|_| ())
    }

    pub(crate) fn set_roots(&mut self, directions: &[RootDirection]) -> Result<(), SolverError> {
        if self.stepped {
            // *RootInit reallocates the root values that the first step's root check fills
            // in; after that check the solver would compare against uninitialised values.
            return Err(SolverError::InvalidInput(format!(
                "{} takes new root functions only before the first step after creation or reinit: call reinit first",
                B::API.method
            )));
        }
        let api = B::API;
        let n = directions.len();
        let Ok(n_c) = c_int::try_from(n) else {
            return Err(SolverError::InvalidInput(format!("{n} root functions are too many")));
        };
        self.ud_mut().n_roots = n;
        self.root_info = vec![0; n];
        // SAFETY: `mem` is live; *SetRootDirection copies the direction array.
        unsafe {
            let (name, flag) = B::root_init(self.mem, n_c);
            self.check(name, flag)?;
            if n > 0 {
                let mut dirs: Vec<c_int> = directions.iter().map(|d| d.as_c()).collect();
                let f = api.set_root_direction;
                self.check(f.name, (f.f)(self.mem, dirs.as_mut_ptr()))?;
                let f = api.set_no_inactive_root_warn;
                self.check(f.name, (f.f)(self.mem))?;
            }
        }
        Ok(())
    }

    /// One call of `CVode`/`IDASolve` in normal or one-step mode. Allocates nothing, except
    /// the root directions an `Outcome::Root` carries.
    pub(crate) fn advance(&mut self, t_out: f64, one_step: bool) -> Result<Outcome, SolverError> {
        let api = B::API;
        let task = if one_step { api.one_step } else { api.normal };
        let mut t = self.t;
        let (y, yp) = (self.y.raw(), self.yp_raw());
        self.setup_done = true;
        self.stepped = true;
        // SAFETY: `mem`, `y` and `yp` are live; the solver writes the solution into them and
        // the time reached into `t`. No Rust borrow of the user data is alive during the call.
        let flag = unsafe { B::solve(self.mem, t_out, y, yp, &mut t, task) };
        self.t = t;
        let flag = self.check(B::SOLVE, flag)?;
        // SUNDIALS recovered from any rejected trial state: the note is stale now.
        self.ud_mut().log.recoverable = None;
        if let Some(ys) = self.sens.as_ref().map(|s| s.ys.raw()) {
            let mut ts = t;
            // SAFETY: sensitivities were initialised with `count` vectors shaped like y.
            let f = unsafe { (api.get_sens.f)(self.mem, &mut ts, ys) };
            self.check(api.get_sens.name, f)?;
        }
        Ok(if flag == api.root_return {
            // SAFETY: `root_info` has one slot per root function (sized in set_roots).
            let f = unsafe { (api.get_root_info.f)(self.mem, self.root_info.as_mut_ptr()) };
            self.check(api.get_root_info.name, f)?;
            self.roots_found += 1;
            Outcome::Root(self.root_info.clone())
        } else if flag == api.tstop_return {
            Outcome::StopTime
        } else if one_step {
            Outcome::Step
        } else {
            Outcome::Reached
        })
    }

    /// The k-th derivative of the interpolating polynomial at `t` (within the last step).
    pub(crate) fn interpolate_into(&mut self, t: f64, k: i32, out: &mut [f64]) -> Result<(), SolverError> {
        if out.len() != self.len() {
            return Err(SolverError::InvalidInput(format!(
                "interpolate_into: output has {} entries for {} states",
                out.len(),
                self.len()
            )));
        }
        let f = B::API.get_dky;
        // SAFETY: `mem` and `dky` are live and `dky` has the system's length.
        let flag = unsafe { (f.f)(self.mem, t, k, self.dky.raw()) };
        self.check(f.name, flag)?;
        out.copy_from_slice(self.dky.as_slice());
        Ok(())
    }

    /// Restarts at (t0, y0[, y'0]), keeping tolerances, roots and options.
    pub(crate) fn reinit(&mut self, t0: f64, y0: &[f64], yp0: Option<&[f64]>) -> Result<(), SolverError> {
        let n = self.len();
        if y0.len() != n {
            return Err(SolverError::InvalidInput(format!("reinit with {} states, expected {n}", y0.len())));
        }
        self.y.as_mut_slice().copy_from_slice(y0);
        if let Some(yp) = self.yp.as_mut() {
            match yp0 {
                Some(yp0) if yp0.len() == n => yp.as_mut_slice().copy_from_slice(yp0),
                Some(yp0) => {
                    return Err(SolverError::InvalidInput(format!(
                        "reinit with {} state derivatives, expected {n}",
                        yp0.len()
                    )))
                }
                None => {
                    return Err(SolverError::InvalidInput(format!(
                        "{} reinit needs the state derivatives y'0",
                        B::API.method
                    )))
                }
            }
        }
        let (y, yp) = (self.y.raw(), self.yp_raw());
        // SAFETY: `mem`, `y` and `yp` are live; *ReInit copies them.
        let (name, flag) = unsafe { B::reinit(self.mem, t0, y, yp) };
        self.check(name, flag)?;
        self.t = t0;
        self.setup_done = false;
        self.stepped = false;
        Ok(())
    }

    fn check_sens_shape(&self, count: usize, ys0: &[Vec<f64>], yps0: Option<&[Vec<f64>]>) -> Result<(), SolverError> {
        let n = self.len();
        let bad = |v: &[Vec<f64>]| v.len() != count || v.iter().any(|x| x.len() != n);
        if bad(ys0) {
            return Err(SolverError::InvalidInput(format!(
                "sensitivities: ys0 has {} vectors, expected {count} of length {n}",
                ys0.len()
            )));
        }
        if self.yp.is_some() {
            match yps0 {
                Some(v) if bad(v) => {
                    return Err(SolverError::InvalidInput(format!(
                        "sensitivities: yps0 has {} vectors, expected {count} of length {n}",
                        v.len()
                    )))
                }
                Some(_) => {}
                None => {
                    return Err(SolverError::InvalidInput(format!(
                        "{} sensitivities need the initial derivatives yps0",
                        B::API.method
                    )))
                }
            }
        }
        Ok(())
    }

    /// Turns on forward sensitivities, or re-initialises them when they are on with as many
    /// parameters (SensReInit, and the parameter values and `pbar` registered again).
    pub(crate) fn enable_sensitivities(
        &mut self,
        params: &[f64],
        pbar: &[f64],
        ys0: &[Vec<f64>],
        yps0: Option<&[Vec<f64>]>,
    ) -> Result<(), SolverError> {
        let api = B::API;
        let ns = params.len();
        if ns == 0 || pbar.len() != ns {
            return Err(SolverError::InvalidInput(format!(
                "sensitivities need as many scales pbar ({}) as parameters ({ns}), at least one",
                pbar.len()
            )));
        }
        let Ok(ns_c) = c_int::try_from(ns) else {
            return Err(SolverError::InvalidInput(format!("{ns} sensitivity parameters are too many")));
        };
        if let Some(s) = &self.sens {
            if s.count != ns {
                return Err(SolverError::SensitivityCount { integrator: api.method, enabled: s.count, requested: ns });
            }
        }
        self.check_sens_shape(ns, ys0, yps0)?;
        let first = self.sens.is_none();
        let analytic = B::has_sensitivity_rhs(&self.ud_mut().system);
        let mut s = match self.sens.take() {
            Some(s) => s,
            None => {
                let ys = VectorArray::new(&self.y, ns)?;
                let yps = if self.yp.is_some() { Some(VectorArray::new(&self.y, ns)?) } else { None };
                Sensitivities { ys, yps, count: ns }
            }
        };
        s.load(ys0, yps0);
        let (ys, yps) = (s.ys.raw(), s.yps.as_ref().map_or(ptr::null_mut(), |v| v.raw()));
        // SAFETY: `mem` is live; `ys`/`yps` hold ns vectors shaped like y, which *SensInit and
        // *SensReInit copy.
        let (name, flag) = unsafe {
            if first {
                B::sens_init(self.mem, ns_c, ys, yps, analytic)
            } else {
                B::sens_reinit(self.mem, ys, yps)
            }
        };
        let checked = self.check(name, flag);
        // A failed first init leaves sensitivities off; a failed re-init leaves SUNDIALS'
        // sensitivity memory as it was, with these vectors.
        if !(first && checked.is_err()) {
            self.sens = Some(s);
        }
        checked?;
        let ud = self.ud_mut();
        if first {
            // SUNDIALS holds no pointer to the empty block this replaces.
            ud.params = SensParams::new(params);
        } else {
            // The block keeps its address, so the pointer SUNDIALS holds stays valid.
            ud.params.copy_from_slice(params);
        }
        ud.sens_active = true;
        B::set_sens_params(&mut ud.system, ud.params.as_slice());
        let p = ud.params.as_mut_ptr();
        let mut pbar = pbar.to_vec();
        let mut plist: Vec<c_int> = (0..ns_c).collect();
        // SAFETY: `mem` is live with sensitivities initialised. The parameter block lives in the
        // user data until Drop and never moves (SUNDIALS keeps its pointer, copies pbar and
        // plist).
        unsafe {
            let f = api.set_sens_params;
            self.check(f.name, (f.f)(self.mem, p, pbar.as_mut_ptr(), plist.as_mut_ptr()))?;
            let f = api.sens_ee_tolerances;
            self.check(f.name, (f.f)(self.mem))?;
            let f = api.set_sens_err_con;
            self.check(f.name, (f.f)(self.mem, 1))?;
        }
        Ok(())
    }

    /// Restarts the sensitivities from `ys0` (and `yps0` for IDAS) after an event.
    pub(crate) fn reinit_sensitivities(
        &mut self,
        ys0: &[Vec<f64>],
        yps0: Option<&[Vec<f64>]>,
    ) -> Result<(), SolverError> {
        let Some(count) = self.sens.as_ref().map(|s| s.count) else {
            return Err(SolverError::InvalidInput("reinit_sensitivities: sensitivities are not enabled".into()));
        };
        self.check_sens_shape(count, ys0, yps0)?;
        let s = self.sens.as_mut().expect("checked above");
        s.load(ys0, yps0);
        let (ys, yps) = (s.ys.raw(), s.yps.as_ref().map_or(ptr::null_mut(), |v| v.raw()));
        // SAFETY: `mem` is live and sensitivities were initialised with this shape.
        let (name, flag) = unsafe { B::sens_reinit(self.mem, ys, yps) };
        self.check(name, flag).map(|_| ())
    }

    pub(crate) fn sensitivity_count(&self) -> usize {
        self.sens.as_ref().map_or(0, |s| s.count)
    }

    /// The k-th time derivative of dy/dp_i at `t` (within the last step) from the
    /// sensitivities' interpolating polynomial, into `out`, through the persistent vector.
    pub(crate) fn sensitivity_at_into(&mut self, t: f64, k: i32, i: usize, out: &mut [f64]) -> Result<(), SolverError> {
        let count = self.sensitivity_count();
        if i >= count || out.len() != self.len() {
            return Err(SolverError::InvalidInput(format!(
                "sensitivity_at_into: parameter {i} of {count}, output of {} entries for {} states",
                out.len(),
                self.len()
            )));
        }
        let f = B::API.get_sens_dky1;
        // SAFETY: `mem` and `dky` are live, sensitivities are initialised with `count` > i
        // vectors, and `dky` has the system's length.
        let flag = unsafe { (f.f)(self.mem, t, k, i as c_int, self.dky.raw()) };
        self.check(f.name, flag)?;
        out.copy_from_slice(self.dky.as_slice());
        Ok(())
    }

    /// dy/dp_i at [`Core::t`] into `out`.
    pub(crate) fn sensitivities_into(&self, i: usize, out: &mut [f64]) -> Result<(), SolverError> {
        let count = self.sensitivity_count();
        match &self.sens {
            Some(s) if i < count && out.len() == self.len() => {
                out.copy_from_slice(s.ys.get(i));
                Ok(())
            }
            _ => Err(SolverError::InvalidInput(format!(
                "sensitivities_into: parameter {i} of {count}, output of {} entries for {} states",
                out.len(),
                self.len()
            ))),
        }
    }

    /// Work counters since creation or the last re-initialisation (which resets them).
    pub(crate) fn stats(&self) -> Stats {
        let api = B::API;
        let mut c = Counters::default();
        let (mut qcur, mut hcur) = (0 as c_int, 0.0);
        // SAFETY: `mem` is live; every pointer addresses a local of the documented type. The
        // getters fail only for a NULL memory or a missing linear solver, neither possible after
        // new(), so their flags carry nothing to report.
        unsafe {
            (api.get_integrator_stats)(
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
            (api.get_nonlin_solv_stats)(self.mem, &mut c.nonlin_iters, &mut c.nonlin_conv_fails);
            (api.get_num_jac_evals)(self.mem, &mut c.jac_evals);
            (api.get_num_g_evals)(self.mem, &mut c.root_fn_evals);
        }
        c.into()
    }
}

impl<B: Backend> Drop for Core<B> {
    fn drop(&mut self) {
        // SAFETY: `mem` came from `create` and is freed once, before the objects it uses (the
        // fields, dropped after this) and before the user data it points to.
        unsafe { (B::API.free)(&mut self.mem) };
        self.mem = ptr::null_mut();
        // SAFETY: `ud` came from Box::leak (Box::into_raw) in new(); the memory that held a copy of it is gone,
        // so this is the only pointer left.
        drop(unsafe { Box::from_raw(self.ud.as_ptr()) });
    }
}
