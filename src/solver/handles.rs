//! Owned SUNDIALS objects. Each type frees its handle on `Drop`. Objects made from a context
//! must be dropped before it: the integrators hold them in fields declared before the context
//! and free them in that order.

use std::ptr::{self, NonNull};

use super::linear_solver::new_dense_lu;
use super::sys;
use super::{LinearSolverKind, SolverError};

/// A `SUNContext`: SUNDIALS' per-simulation state (profiling, logging). One per integrator.
pub(crate) struct Context(sys::SUNContext);

impl Context {
    pub(crate) fn new() -> Result<Self, SolverError> {
        let mut ctx: sys::SUNContext = ptr::null_mut();
        // SAFETY: SUNContext_Create writes a new context into `ctx`; a NULL communicator is the
        // documented argument for builds without MPI (SUNDIALS 6.x).
        let rc = unsafe { sys::SUNContext_Create(ptr::null_mut(), &mut ctx) };
        if rc != 0 || ctx.is_null() {
            return Err(SolverError::Allocation { what: "a SUNContext" });
        }
        Ok(Context(ctx))
    }
    pub(crate) fn raw(&self) -> sys::SUNContext {
        self.0
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: the context was created by SUNContext_Create and every object made from it
        // has been freed by the owner's Drop before this runs.
        unsafe {
            sys::SUNContext_Free(&mut self.0);
        }
    }
}

/// A serial `N_Vector` owning its data.
pub(crate) struct NVector {
    raw: sys::N_Vector,
    len: usize,
}

impl NVector {
    pub(crate) fn new(ctx: &Context, len: usize) -> Result<Self, SolverError> {
        // SAFETY: N_VNew_Serial allocates a vector of `len` reals in the given live context.
        let raw = unsafe { sys::N_VNew_Serial(len as sys::sunindextype, ctx.raw()) };
        if raw.is_null() {
            return Err(SolverError::Allocation { what: "an N_Vector" });
        }
        Ok(NVector { raw, len })
    }
    pub(crate) fn from_slice(ctx: &Context, values: &[f64]) -> Result<Self, SolverError> {
        let mut v = Self::new(ctx, values.len())?;
        v.as_mut_slice().copy_from_slice(values);
        Ok(v)
    }
    pub(crate) fn raw(&self) -> sys::N_Vector {
        self.raw
    }
    pub(crate) fn as_slice(&self) -> &[f64] {
        // SAFETY: a serial vector's data pointer addresses `len` contiguous reals that live as
        // long as the vector; the shared borrow of self prevents concurrent mutation from Rust.
        unsafe { slice_of(self.raw, self.len) }
    }
    pub(crate) fn as_mut_slice(&mut self) -> &mut [f64] {
        // SAFETY: as above, with exclusive access through &mut self.
        unsafe { slice_of_mut(self.raw, self.len) }
    }
}

impl Drop for NVector {
    fn drop(&mut self) {
        // SAFETY: the vector was made by N_VNew_Serial and is owned only by this value.
        unsafe { sys::N_VDestroy(self.raw) }
    }
}

/// An array of serial vectors (sensitivity vectors), cloned from a template vector.
pub(crate) struct VectorArray {
    raw: *mut sys::N_Vector,
    count: usize,
    len: usize,
}

impl VectorArray {
    pub(crate) fn new(template: &NVector, count: usize) -> Result<Self, SolverError> {
        // SAFETY: N_VCloneVectorArray makes `count` new vectors like `template` (a live vector).
        let raw = unsafe { sys::N_VCloneVectorArray(count as i32, template.raw()) };
        if raw.is_null() {
            return Err(SolverError::Allocation { what: "an N_Vector array" });
        }
        Ok(VectorArray { raw, count, len: template.len })
    }
    pub(crate) fn raw(&self) -> *mut sys::N_Vector {
        self.raw
    }
    pub(crate) fn get(&self, i: usize) -> &[f64] {
        assert!(i < self.count);
        // SAFETY: i < count, so raw[i] is one of the live serial vectors of this array.
        unsafe { slice_of(*self.raw.add(i), self.len) }
    }
    pub(crate) fn get_mut(&mut self, i: usize) -> &mut [f64] {
        assert!(i < self.count);
        // SAFETY: as above, with exclusive access through &mut self.
        unsafe { slice_of_mut(*self.raw.add(i), self.len) }
    }
}

impl Drop for VectorArray {
    fn drop(&mut self) {
        // SAFETY: the array was made by N_VCloneVectorArray with `count` vectors.
        unsafe { sys::N_VDestroyVectorArray(self.raw, self.count as i32) }
    }
}

/// The parameter values of forward sensitivities. CVodeSetSensParams / IDASetSensParams keep
/// the pointer, and SUNDIALS perturbs the values in place for its difference quotients, so the
/// block is a raw allocation that Rust and C both reach through the one pointer made by
/// `Box::into_raw` (no Rust reference to it outlives a callback) and that never moves.
pub(crate) struct SensParams {
    values: NonNull<[f64]>,
}

impl SensParams {
    pub(crate) fn new(values: &[f64]) -> Self {
        let boxed: Box<[f64]> = values.into();
        // Box::leak hands out the pointer Box::into_raw would, as a NonNull.
        SensParams { values: NonNull::from(Box::leak(boxed)) }
    }
    /// The pointer SUNDIALS is given.
    pub(crate) fn as_mut_ptr(&mut self) -> *mut f64 {
        self.values.as_ptr().cast::<f64>()
    }
    pub(crate) fn as_slice(&self) -> &[f64] {
        // SAFETY: the block is live until Drop; SUNDIALS writes to it only inside its own calls
        // (before and after a callback, never during one), and Rust calls into SUNDIALS only
        // through &mut of the owner, so no write happens while this shared borrow lives.
        unsafe { self.values.as_ref() }
    }
    pub(crate) fn copy_from_slice(&mut self, values: &[f64]) {
        // SAFETY: as in as_slice, with exclusive access through &mut self; the block keeps its
        // address, so the pointer SUNDIALS holds stays valid.
        unsafe { self.values.as_mut() }.copy_from_slice(values)
    }
}

impl Drop for SensParams {
    fn drop(&mut self) {
        // SAFETY: the pointer came from Box::leak (Box::into_raw) in new() and is freed only
        // here; the integrator memory that held a copy of it is freed before its user data drops.
        drop(unsafe { Box::from_raw(self.values.as_ptr()) });
    }
}

/// A dense square `SUNMatrix` and the dense direct linear solver that factors it: SUNDIALS'
/// `SUNLinSol_Dense` or the Rust LU of `linear_solver.rs`, as `kind` says.
pub(crate) struct DenseLinearSolver {
    matrix: sys::SUNMatrix,
    solver: sys::SUNLinearSolver,
    kind: LinearSolverKind,
}

impl DenseLinearSolver {
    pub(crate) fn new(ctx: &Context, template: &NVector, kind: LinearSolverKind) -> Result<Self, SolverError> {
        let n = template.len as sys::sunindextype;
        // SAFETY: SUNDenseMatrix allocates an n x n matrix in the live context.
        let matrix = unsafe { sys::SUNDenseMatrix(n, n, ctx.raw()) };
        if matrix.is_null() {
            return Err(SolverError::Allocation { what: "a dense SUNMatrix" });
        }
        let solver = match kind {
            LinearSolverKind::SundialsDense => {
                // SAFETY: template and matrix are live and of matching size, as SUNLinSol_Dense
                // needs.
                let solver = unsafe { sys::SUNLinSol_Dense(template.raw(), matrix, ctx.raw()) };
                if solver.is_null() {
                    Err(SolverError::Allocation { what: "a dense SUNLinearSolver" })
                } else {
                    Ok(solver)
                }
            }
            LinearSolverKind::Dense => new_dense_lu(ctx, template.len),
        };
        match solver {
            Ok(solver) => Ok(DenseLinearSolver { matrix, solver, kind }),
            Err(e) => {
                // SAFETY: the matrix was just created and is not attached to anything.
                unsafe { sys::SUNMatDestroy(matrix) };
                Err(e)
            }
        }
    }
    pub(crate) fn matrix(&self) -> sys::SUNMatrix {
        self.matrix
    }
    pub(crate) fn solver(&self) -> sys::SUNLinearSolver {
        self.solver
    }
    pub(crate) fn kind(&self) -> LinearSolverKind {
        self.kind
    }
}

impl Drop for DenseLinearSolver {
    fn drop(&mut self) {
        // SAFETY: both objects were created in new() and the integrator that used them has been
        // freed before this runs (the integrators free their memory first). SUNLinSolFree calls
        // the solver's own free operation (for the Rust LU: linear_solver::free).
        unsafe {
            sys::SUNLinSolFree(self.solver);
            sys::SUNMatDestroy(self.matrix);
        }
    }
}

/// # Safety
/// `v` must be a live serial N_Vector of length `len`, not mutated during the borrow.
pub(crate) unsafe fn slice_of<'a>(v: sys::N_Vector, len: usize) -> &'a [f64] {
    if len == 0 {
        return &[];
    }
    std::slice::from_raw_parts(sys::N_VGetArrayPointer(v), len)
}

/// # Safety
/// `v` must be a live serial N_Vector of length `len`, with no other borrow of its data.
pub(crate) unsafe fn slice_of_mut<'a>(v: sys::N_Vector, len: usize) -> &'a mut [f64] {
    if len == 0 {
        return &mut [];
    }
    std::slice::from_raw_parts_mut(sys::N_VGetArrayPointer(v), len)
}

/// # Safety
/// `m` must be a live dense SUNMatrix with no other borrow of its data.
pub(crate) unsafe fn dense_view<'a>(m: sys::SUNMatrix) -> super::DenseMatrixView<'a> {
    let rows = sys::SUNDenseMatrix_Rows(m) as usize;
    let cols = sys::SUNDenseMatrix_Columns(m) as usize;
    let data = std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(m), rows * cols);
    super::DenseMatrixView { data, rows }
}

/// What the callbacks reported: the fatal error that stopped SUNDIALS, and the last trial
/// state a callback rejected as recoverable (a hint when SUNDIALS then gives up).
#[derive(Debug, Default)]
pub(crate) struct CallbackLog {
    pub(crate) fatal: Option<String>,
    pub(crate) recoverable: Option<String>,
}

/// Runs a callback body without letting a panic cross the FFI boundary. Returns the SUNDIALS
/// callback code: 0 success, 1 recoverable, -1 fatal (the message is stored in `fatal`).
pub(crate) fn guarded(
    log: &mut CallbackLog,
    what: &str,
    t: f64,
    body: impl FnOnce() -> Result<(), super::CallbackError>,
) -> i32 {
    let fatal = &mut log.fatal;
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
        Ok(Ok(())) => 0,
        Ok(Err(super::CallbackError::Recoverable(m))) => {
            log.recoverable = Some(format!("{what} at t = {t:.9e} s: {m}"));
            1
        }
        Ok(Err(super::CallbackError::Fatal(m))) => {
            *fatal = Some(format!("{what} at t = {t:.9e} s: {m}"));
            -1
        }
        Err(payload) => {
            let m = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            *fatal = Some(format!("{what} panicked at t = {t:.9e} s: {m}"));
            -1
        }
    }
}

/// Copies SUNDIALS' error-handler message into a Rust string slot instead of stderr.
pub(crate) fn record_message(
    slot: &mut Option<String>,
    function: *const std::os::raw::c_char,
    msg: *const std::os::raw::c_char,
) {
    let text = |p: *const std::os::raw::c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: SUNDIALS passes NUL-terminated strings valid for the handler's duration.
            unsafe { std::ffi::CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    *slot = Some(format!("{}: {}", text(function), text(msg)));
}
