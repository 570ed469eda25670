//! The linear solvers of the Newton iterations: SUNDIALS' own dense solver, or the dense LU of
//! `dense_lu.rs` plugged into SUNDIALS as a custom `SUNLinearSolver` (SUNDIALS 6.4's generic
//! linear-solver interface: `SUNLinSolNewEmpty` and an operations table).
//!
//! The custom solver behaves as `sunlinsol_dense` does: a direct solver that factors the dense
//! `SUNMatrix` SUNDIALS hands to `setup` in place (P A = L U, pivots kept in the solver) and
//! back-solves with it in `solve`; a zero pivot is the recoverable `SUNLS_LUFACT_FAIL` with the
//! 1-based column as the last flag, after which CVODE and IDA retry with a fresh Jacobian or a
//! smaller step. Its pivots are allocated once at creation; `setup` and `solve` allocate
//! nothing. Its operations never let a panic cross into C.
//!
//! [`DenseLinearSystem`] solves one system through either solver exactly as the integrators'
//! Newton iterations call them, for the tests and the unit costs of `pdd bench`.

use std::fmt;
use std::os::raw::{c_int, c_long};
use std::ptr;

use super::dense_lu;
use super::handles::{Context, DenseLinearSolver, NVector};
use super::{sys, SolverError};

/// Which dense direct solver factors the Newton matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolverKind {
    /// SUNDIALS' `SUNLinSol_Dense` (`SUNDlsMat_denseGETRF`/`denseGETRS`): the solver of
    /// SUNDIALS' published example outputs.
    #[default]
    SundialsDense,
    /// The same LU with partial pivoting, written in Rust (`dense_lu.rs`): the same results to
    /// the bit, in a fraction of the time.
    Dense,
}

impl LinearSolverKind {
    /// The name `pdd bench` and the errors use.
    pub fn name(self) -> &'static str {
        match self {
            LinearSolverKind::SundialsDense => "sundials-dense",
            LinearSolverKind::Dense => "dense",
        }
    }
}

impl fmt::Display for LinearSolverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// SUNDIALS' name of a linear-solver flag and what it means.
pub(crate) fn linear_solver_flag(flag: i32) -> (&'static str, &'static str) {
    match flag {
        0 => ("SUNLS_SUCCESS", "success"),
        f if f == sys::SUNLS_MEM_NULL => ("SUNLS_MEM_NULL", "the solver or its memory is NULL"),
        f if f == sys::SUNLS_ILL_INPUT => ("SUNLS_ILL_INPUT", "the matrix or a vector does not fit the solver"),
        f if f == sys::SUNLS_PACKAGE_FAIL_UNREC => {
            ("SUNLS_PACKAGE_FAIL_UNREC", "the solver failed unrecoverably (a panic inside it)")
        }
        f if f == LUFACT_FAIL => {
            ("SUNLS_LUFACT_FAIL", "the matrix is singular: a zero pivot in the column the last flag names")
        }
        _ => ("an unknown flag", "not a flag of the dense solvers"),
    }
}

/// `SUNLS_LUFACT_FAIL` (808), which the bindings carry as an unsigned constant.
pub(crate) const LUFACT_FAIL: c_int = sys::SUNLS_LUFACT_FAIL as c_int;
const SUCCESS: c_int = sys::SUNLS_SUCCESS as c_int;

/// What the custom solver keeps between `setup` and `solve`; `S->content` points to it.
struct DenseLuContent {
    n: usize,
    /// The row swapped with row k at step k of the last factorisation.
    pivots: Box<[usize]>,
    /// 0 after a success, the 1-based column of a zero pivot, or the negative flag of a misuse.
    last_flag: sys::sunindextype,
}

/// Makes the custom dense LU solver for n x n systems in `ctx`. The caller owns it and frees
/// it with `SUNLinSolFree`, which calls [`free`] (as [`DenseLinearSolver`] does on drop).
pub(crate) fn new_dense_lu(ctx: &Context, n: usize) -> Result<sys::SUNLinearSolver, SolverError> {
    // SAFETY: SUNLinSolNewEmpty allocates a solver and a zeroed operations table in the live
    // context, or returns NULL.
    let s = unsafe { sys::SUNLinSolNewEmpty(ctx.raw()) };
    // SAFETY: a non-NULL solver from SUNLinSolNewEmpty carries its (possibly NULL) ops pointer.
    if s.is_null() || unsafe { (*s).ops }.is_null() {
        if !s.is_null() {
            // SAFETY: the solver was just made and holds no content.
            unsafe { sys::SUNLinSolFreeEmpty(s) };
        }
        return Err(SolverError::Allocation { what: "an empty SUNLinearSolver" });
    }
    let content = Box::new(DenseLuContent { n, pivots: vec![0; n].into_boxed_slice(), last_flag: 0 });
    // SAFETY: `s` and its ops table are live and owned here alone; the content pointer comes
    // from Box::into_raw and is taken back only by `free`.
    unsafe {
        (*s).content = Box::into_raw(content).cast();
        let ops = &mut *(*s).ops;
        ops.gettype = Some(get_type);
        ops.getid = Some(get_id);
        ops.initialize = Some(initialize);
        ops.setup = Some(setup);
        ops.solve = Some(solve);
        ops.lastflag = Some(last_flag);
        ops.space = Some(space);
        ops.free = Some(free);
    }
    Ok(s)
}

/// The content of a solver made by [`new_dense_lu`], or None for a NULL solver or content.
///
/// # Safety
/// `s` must be NULL or a live solver made by [`new_dense_lu`], with no other reference to its
/// content alive (SUNDIALS calls one operation at a time on one solver).
unsafe fn content_of<'a>(s: sys::SUNLinearSolver) -> Option<&'a mut DenseLuContent> {
    if s.is_null() {
        return None;
    }
    // SAFETY: per the contract, `content` is NULL or the DenseLuContent of new_dense_lu.
    unsafe { (*s).content.cast::<DenseLuContent>().as_mut() }
}

/// The values of the dense n x n matrix `a`, or None when it is not one.
///
/// # Safety
/// `a` must be NULL or a live SUNMatrix with no other borrow of its data.
unsafe fn dense_values<'a>(a: sys::SUNMatrix, n: usize) -> Option<&'a mut [f64]> {
    // SAFETY: `a` is live; the ID comes first, so the dense accessors read a dense matrix.
    unsafe {
        if a.is_null() || sys::SUNMatGetID(a) != sys::SUNMatrix_ID_SUNMATRIX_DENSE {
            return None;
        }
        let square = sys::SUNDenseMatrix_Rows(a) as usize == n && sys::SUNDenseMatrix_Columns(a) as usize == n;
        let data = sys::SUNDenseMatrix_Data(a);
        if !square || data.is_null() {
            return None;
        }
        Some(std::slice::from_raw_parts_mut(data, n * n))
    }
}

/// The `len` values of the serial vector `v`, or None when it is NULL or of another length.
///
/// # Safety
/// `v` must be NULL or a live vector whose data pointer addresses its values.
unsafe fn vector_data(v: sys::N_Vector, len: usize) -> Option<*mut f64> {
    // SAFETY: `v` is live; both getters only read its fields.
    unsafe {
        if v.is_null() || sys::N_VGetLength(v) as usize != len {
            return None;
        }
        let data = sys::N_VGetArrayPointer(v);
        (!data.is_null()).then_some(data)
    }
}

/// Runs an operation body without letting a panic unwind into C: None if it panicked (the
/// operation then returns SUNLS_PACKAGE_FAIL_UNREC). The kernels index only within the lengths
/// checked before them, so this is a second line of defence.
fn guarded<T>(body: impl FnOnce() -> T) -> Option<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)).ok()
}

unsafe extern "C" fn get_type(_s: sys::SUNLinearSolver) -> sys::SUNLinearSolver_Type {
    sys::SUNLinearSolver_Type_SUNLINEARSOLVER_DIRECT
}

unsafe extern "C" fn get_id(_s: sys::SUNLinearSolver) -> sys::SUNLinearSolver_ID {
    sys::SUNLinearSolver_ID_SUNLINEARSOLVER_CUSTOM
}

unsafe extern "C" fn initialize(s: sys::SUNLinearSolver) -> c_int {
    // SAFETY: SUNDIALS passes the solver this operation was registered on (new_dense_lu).
    let Some(content) = (unsafe { content_of(s) }) else {
        return sys::SUNLS_MEM_NULL;
    };
    // Everything was allocated at creation.
    content.last_flag = 0;
    SUCCESS
}

unsafe extern "C" fn setup(s: sys::SUNLinearSolver, a: sys::SUNMatrix) -> c_int {
    // SAFETY: as in initialize.
    let Some(content) = (unsafe { content_of(s) }) else {
        return sys::SUNLS_MEM_NULL;
    };
    // SAFETY: SUNDIALS passes its live Newton matrix and reads it only after setup returns.
    let Some(values) = (unsafe { dense_values(a, content.n) }) else {
        content.last_flag = sys::SUNLS_ILL_INPUT.into();
        return sys::SUNLS_ILL_INPUT;
    };
    let (n, pivots) = (content.n, &mut content.pivots);
    let (flag, last) = match guarded(|| dense_lu::factor(values, n, pivots)) {
        Some(Ok(())) => (SUCCESS, 0),
        Some(Err(column)) => (LUFACT_FAIL, column as sys::sunindextype),
        None => (sys::SUNLS_PACKAGE_FAIL_UNREC, sys::SUNLS_PACKAGE_FAIL_UNREC.into()),
    };
    content.last_flag = last;
    flag
}

unsafe extern "C" fn solve(
    s: sys::SUNLinearSolver,
    a: sys::SUNMatrix,
    x: sys::N_Vector,
    b: sys::N_Vector,
    _tol: sys::realtype,
) -> c_int {
    // SAFETY: as in initialize.
    let Some(content) = (unsafe { content_of(s) }) else {
        return sys::SUNLS_MEM_NULL;
    };
    let n = content.n;
    // SAFETY: SUNDIALS passes the matrix factored by the last setup and two live vectors of
    // length n; it reads none of them while the operation runs.
    let (lu, x_data, b_data) = unsafe { (dense_values(a, n), vector_data(x, n), vector_data(b, n)) };
    let (Some(lu), Some(x_data), Some(b_data)) = (lu, x_data, b_data) else {
        content.last_flag = sys::SUNLS_ILL_INPUT.into();
        return sys::SUNLS_ILL_INPUT;
    };
    // SAFETY: x and b each address n reals; they are the same vector or do not overlap (serial
    // vectors own their arrays), so the copy and the one mutable slice over x are sound.
    let x_values = unsafe {
        if x_data != b_data {
            ptr::copy_nonoverlapping(b_data, x_data, n);
        }
        std::slice::from_raw_parts_mut(x_data, n)
    };
    let pivots = &content.pivots;
    let (flag, last) = match guarded(|| dense_lu::solve(lu, n, pivots, x_values)) {
        Some(()) => (SUCCESS, 0),
        None => (sys::SUNLS_PACKAGE_FAIL_UNREC, sys::SUNLS_PACKAGE_FAIL_UNREC.into()),
    };
    content.last_flag = last;
    flag
}

unsafe extern "C" fn last_flag(s: sys::SUNLinearSolver) -> sys::sunindextype {
    // SAFETY: as in initialize.
    unsafe { content_of(s) }.map_or(sys::SUNLS_MEM_NULL.into(), |c| c.last_flag)
}

unsafe extern "C" fn space(s: sys::SUNLinearSolver, real_words: *mut c_long, integer_words: *mut c_long) -> c_int {
    // SAFETY: as in initialize; the counts are written only through non-NULL pointers, which
    // SUNDIALS passes to its own locals.
    unsafe {
        let Some(content) = content_of(s) else {
            return sys::SUNLS_MEM_NULL;
        };
        // As sunlinsol_dense counts its memory: n pivots and two integers, no reals.
        if let Some(w) = integer_words.as_mut() {
            *w = 2 + content.n as c_long;
        }
        if let Some(w) = real_words.as_mut() {
            *w = 0;
        }
    }
    SUCCESS
}

unsafe extern "C" fn free(s: sys::SUNLinearSolver) -> c_int {
    if s.is_null() {
        return SUCCESS;
    }
    // SAFETY: SUNLinSolFree passes a solver made by new_dense_lu once, after every integrator
    // that used it is gone; its content came from Box::into_raw and is taken back only here,
    // and SUNLinSolFreeEmpty frees the ops table and the solver that SUNLinSolNewEmpty made.
    unsafe {
        let content = (*s).content.cast::<DenseLuContent>();
        if !content.is_null() {
            drop(Box::from_raw(content));
            (*s).content = ptr::null_mut();
        }
        sys::SUNLinSolFreeEmpty(s);
    }
    SUCCESS
}

/// One dense n x n system A x = b solved through a SUNDIALS linear solver of either kind,
/// exactly as the integrators' Newton iterations call it (`SUNLinSolSetup` factors the
/// `SUNMatrix` in place, `SUNLinSolSolve` back-solves into a second vector). For tests and
/// for the unit costs of `pdd bench`; [`DenseLinearSystem::factor`] and
/// [`DenseLinearSystem::solve`] allocate nothing.
pub struct DenseLinearSystem {
    // Dropped in declaration order: the solver and vectors before their context.
    ls: DenseLinearSolver,
    x: NVector,
    b: NVector,
    n: usize,
    kind: LinearSolverKind,
    factored: bool,
    /// Only kept alive, past the objects made from it.
    _ctx: Context,
}

impl DenseLinearSystem {
    pub fn new(kind: LinearSolverKind, n: usize) -> Result<Self, SolverError> {
        if n == 0 {
            return Err(SolverError::InvalidInput("a linear system needs at least one unknown".into()));
        }
        let ctx = Context::new()?;
        let x = NVector::new(&ctx, n)?;
        let b = NVector::new(&ctx, n)?;
        let ls = DenseLinearSolver::new(&ctx, &x, kind)?;
        let system = DenseLinearSystem { ls, x, b, n, kind, factored: false, _ctx: ctx };
        // SAFETY: the solver is live; SUNLinSolInitialize is the call integrators make first.
        let flag = unsafe { sys::SUNLinSolInitialize(system.ls.solver()) };
        system.check("SUNLinSolInitialize", flag)?;
        Ok(system)
    }

    pub fn kind(&self) -> LinearSolverKind {
        self.kind
    }

    /// Number of unknowns n.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Never true: the constructor refuses an empty system.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Copies the column-major n x n matrix `a` into the SUNDIALS matrix and factors it. A
    /// singular matrix is [`SolverError::LinearSolver`] with the recoverable
    /// `SUNLS_LUFACT_FAIL` and the 1-based column of the zero pivot.
    pub fn factor(&mut self, a: &[f64]) -> Result<(), SolverError> {
        self.load(a)?;
        self.setup()
    }

    /// Solves A x = b with the factors of the last successful [`DenseLinearSystem::factor`].
    pub fn solve(&mut self, b: &[f64], x: &mut [f64]) -> Result<(), SolverError> {
        let n = self.n;
        if b.len() != n || x.len() != n {
            return Err(SolverError::InvalidInput(format!(
                "solve: b has {} and x {} entries for {n} unknowns",
                b.len(),
                x.len()
            )));
        }
        self.b.as_mut_slice().copy_from_slice(b);
        self.solve_loaded()?;
        x.copy_from_slice(self.x.as_slice());
        Ok(())
    }

    /// The SUNDIALS matrix, column-major: after a successful factorisation U on and above the
    /// diagonal and the multipliers of L below it.
    pub fn factors(&self) -> &[f64] {
        // SAFETY: the matrix is live and n x n; the shared borrow of self excludes any write.
        unsafe { std::slice::from_raw_parts(sys::SUNDenseMatrix_Data(self.ls.matrix()), self.n * self.n) }
    }

    /// Copies `a` into the SUNDIALS matrix (what a Jacobian evaluation leaves there).
    pub(crate) fn load(&mut self, a: &[f64]) -> Result<(), SolverError> {
        let n = self.n;
        if a.len() != n * n {
            return Err(SolverError::InvalidInput(format!(
                "factor: the matrix has {} values, an n x n matrix for n = {n} has {}",
                a.len(),
                n * n
            )));
        }
        self.factored = false;
        // SAFETY: the matrix is live and n x n; &mut self excludes any other borrow of it.
        let values = unsafe { std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(self.ls.matrix()), n * n) };
        values.copy_from_slice(a);
        Ok(())
    }

    /// `SUNLinSolSetup` on the loaded matrix.
    pub(crate) fn setup(&mut self) -> Result<(), SolverError> {
        // SAFETY: solver and matrix are live and were made for each other (DenseLinearSolver).
        let flag = unsafe { sys::SUNLinSolSetup(self.ls.solver(), self.ls.matrix()) };
        self.check("SUNLinSolSetup", flag)?;
        self.factored = true;
        Ok(())
    }

    /// `SUNLinSolSolve` from the internal right-hand side into the internal solution, as
    /// CVODE's and IDA's Newton iterations call it.
    pub(crate) fn solve_loaded(&mut self) -> Result<(), SolverError> {
        if !self.factored {
            // SUNDIALS' dense solver would read pivots no factorisation has written.
            return Err(SolverError::InvalidInput("solve before a successful factor".into()));
        }
        // SAFETY: solver, factored matrix and the two vectors of length n are live and distinct.
        let flag = unsafe { sys::SUNLinSolSolve(self.ls.solver(), self.ls.matrix(), self.x.raw(), self.b.raw(), 0.0) };
        self.check("SUNLinSolSolve", flag)
    }

    /// The right-hand side the next [`DenseLinearSystem::solve_loaded`] solves for.
    pub(crate) fn rhs_mut(&mut self) -> &mut [f64] {
        self.b.as_mut_slice()
    }

    fn check(&self, function: &'static str, flag: c_int) -> Result<(), SolverError> {
        if flag == 0 {
            return Ok(());
        }
        // SAFETY: the solver is live; LastFlag only reads it.
        let last_flag = unsafe { sys::SUNLinSolLastFlag(self.ls.solver()) };
        Err(SolverError::LinearSolver { solver: self.kind, function, flag, last_flag })
    }
}
