//! The serial `N_Vector` and dense `SUNMatrix` operations in Rust, put into the operations
//! tables of the vectors and matrices the layer makes ([`Kernels::Rust`]).
//!
//! Why: Debian's SUNDIALS 6.4.1 libraries are built without optimisation (their loops keep
//! every index and pointer on the stack), and at the model's 23 to 27 states the integrators
//! spend more time in these element loops (`N_VLinearSum`, `N_VWrmsNorm`, `N_VScale`, the
//! Newton matrix's `SUNMatCopy` and `SUNMatScaleAddI`) than in the model. The vectors stay
//! SUNDIALS' serial vectors and the matrices its dense matrices (same content, same ID, same
//! constructors); only the function pointers of their operations tables change, and every
//! clone SUNDIALS makes inherits them (`N_VCloneEmpty_Serial` copies the table; the matrix's
//! `clone` operation here installs it on the new matrix).
//!
//! The arithmetic is SUNDIALS' own, operation for operation (`nvector_serial.c` and
//! `sunmatrix_dense.c` of 6.4.1): the same special cases of `N_VLinearSum` (`c (x + y)` for
//! a == b is not `c x + c y`), the same order of every sum, the same `SUNRsqrt`. Each element
//! is one IEEE operation on the same operands, and Rust fuses no multiply-add, so every result
//! is SUNDIALS' to the bit. The fused operations SUNDIALS leaves NULL for serial vectors are
//! given the generic fallback's own arithmetic (`sundials_nvector.c`: `N_VLinearCombination` as
//! one scale and a sequence of linear sums, and so on), which only saves the indirect calls.
//!
//! On a processor with AVX2 the element-wise kernels with the most calls (linear sums, scales
//! and the fused operations built on them) are a second build of the same code for its 4-wide
//! registers, chosen when the table is filled; no FMA is enabled, so each lane does the IEEE
//! operation of the scalar code. The reductions (norms, dot products) add in index order and
//! stay scalar.
//!
//! Vectors may alias (SUNDIALS passes z == x or z == y), so the kernels read and write through
//! raw pointers, element by element in index order, as the C loops do; no slice of a vector
//! is formed while another pointer to it writes.

use std::os::raw::c_int;
use std::ptr;

use super::sys;

/// Which implementation runs the element loops of the vectors and dense matrices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernels {
    /// The operations of Debian's SUNDIALS libraries (`N_VNew_Serial`'s and
    /// `SUNDenseMatrix`'s tables as they come).
    Sundials,
    /// The same operations compiled from Rust: the same results to the bit, several times
    /// faster than Debian's unoptimised build.
    #[default]
    Rust,
}

impl Kernels {
    /// The name `pdd bench` and the errors use.
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Sundials => "sundials",
            Kernels::Rust => "rust",
        }
    }
}

type V = sys::N_Vector;

/// # Safety
/// `v` must be a live serial vector.
#[inline(always)]
unsafe fn len(v: V) -> usize {
    // SAFETY: a serial vector's content is an N_VectorContent_Serial (the contract).
    unsafe { (*(*v).content.cast::<sys::_N_VectorContent_Serial>()).length as usize }
}

/// # Safety
/// `v` must be a live serial vector.
#[inline(always)]
unsafe fn data(v: V) -> *mut f64 {
    // SAFETY: as in len.
    unsafe { (*(*v).content.cast::<sys::_N_VectorContent_Serial>()).data }
}

/// z[i] = f(x[i], y[i]) for i in order, read before written: the loop of every C kernel with
/// two inputs (z may be x or y).
///
/// # Safety
/// x, y, z live serial vectors of x's length.
#[inline(always)]
unsafe fn map2(x: V, y: V, z: V, f: impl Fn(f64, f64) -> f64) {
    // SAFETY: the three data arrays hold at least len(x) reals (the contract); each element is
    // read through its pointer before the write to z, so aliasing vectors see what C sees.
    unsafe {
        let (n, xd, yd, zd) = (len(x), data(x), data(y), data(z));
        for i in 0..n {
            *zd.add(i) = f(*xd.add(i), *yd.add(i));
        }
    }
}

/// z[i] = f(x[i]) for i in order (z may be x).
///
/// # Safety
/// x, z live serial vectors of x's length.
#[inline(always)]
unsafe fn map1(x: V, z: V, f: impl Fn(f64) -> f64) {
    // SAFETY: as in map2.
    unsafe {
        let (n, xd, zd) = (len(x), data(x), data(z));
        for i in 0..n {
            *zd.add(i) = f(*xd.add(i));
        }
    }
}

/// `Vaxpy_Serial`: y <- a x + y.
#[inline(always)]
unsafe fn vaxpy(a: f64, x: V, y: V) {
    // SAFETY: the caller's contract (live vectors of one length).
    unsafe {
        if a == 1.0 {
            map2(x, y, y, |x, y| y + x);
        } else if a == -1.0 {
            map2(x, y, y, |x, y| y - x);
        } else {
            map2(x, y, y, |x, y| y + a * x);
        }
    }
}

#[inline(always)]
unsafe fn linear_sum_body(a: f64, x: V, b: f64, y: V, z: V) {
    // SAFETY (every call below): SUNDIALS passes live serial vectors of one length.
    unsafe {
        if b == 1.0 && z == y {
            return vaxpy(a, x, y);
        }
        if a == 1.0 && z == x {
            return vaxpy(b, y, x);
        }
        if a == 1.0 && b == 1.0 {
            return map2(x, y, z, |x, y| x + y);
        }
        // VDiff_Serial(v2, v1, z): z = v2 - v1.
        if a == 1.0 && b == -1.0 {
            return map2(x, y, z, |x, y| x - y);
        }
        if a == -1.0 && b == 1.0 {
            return map2(y, x, z, |y, x| y - x);
        }
        // VLin1_Serial(c, v1, v2, z): z = c v1 + v2.
        if a == 1.0 {
            return map2(y, x, z, |y, x| (b * y) + x);
        }
        if b == 1.0 {
            return map2(x, y, z, |x, y| (a * x) + y);
        }
        // VLin2_Serial(c, v1, v2, z): z = c v1 - v2.
        if a == -1.0 {
            return map2(y, x, z, |y, x| (b * y) - x);
        }
        if b == -1.0 {
            return map2(x, y, z, |x, y| (a * x) - y);
        }
        if a == b {
            return map2(x, y, z, |x, y| a * (x + y));
        }
        if a == -b {
            return map2(x, y, z, |x, y| a * (x - y));
        }
        map2(x, y, z, |x, y| (a * x) + (b * y));
    }
}

pub(crate) unsafe extern "C" fn constant(c: f64, z: V) {
    // SAFETY: a live serial vector.
    unsafe { map1(z, z, |_| c) }
}

pub(crate) unsafe extern "C" fn prod(x: V, y: V, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map2(x, y, z, |x, y| x * y) }
}

pub(crate) unsafe extern "C" fn div(x: V, y: V, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map2(x, y, z, |x, y| x / y) }
}

#[inline(always)]
unsafe fn scale_body(c: f64, x: V, z: V) {
    // SAFETY: live serial vectors of one length. The branches are N_VScale_Serial's
    // (VScaleBy, VCopy, VNeg, the product).
    unsafe {
        if z == x {
            map1(x, x, |x| x * c);
        } else if c == 1.0 {
            map1(x, z, |x| x);
        } else if c == -1.0 {
            map1(x, z, |x| -x);
        } else {
            map1(x, z, |x| c * x);
        }
    }
}

pub(crate) unsafe extern "C" fn abs(x: V, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map1(x, z, f64::abs) }
}

pub(crate) unsafe extern "C" fn inv(x: V, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map1(x, z, |x| 1.0 / x) }
}

pub(crate) unsafe extern "C" fn add_const(x: V, b: f64, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map1(x, z, |x| x + b) }
}

pub(crate) unsafe extern "C" fn dot_prod(x: V, y: V) -> f64 {
    // SAFETY: live serial vectors of one length; only read.
    unsafe {
        let (n, xd, yd) = (len(x), data(x), data(y));
        let mut sum = 0.0;
        for i in 0..n {
            sum += *xd.add(i) * *yd.add(i);
        }
        sum
    }
}

pub(crate) unsafe extern "C" fn max_norm(x: V) -> f64 {
    // SAFETY: a live serial vector; only read.
    unsafe {
        let (n, xd) = (len(x), data(x));
        let mut max = 0.0;
        for i in 0..n {
            let a = (*xd.add(i)).abs();
            if a > max {
                max = a;
            }
        }
        max
    }
}

/// `SUNRsqrt`: 0 for a value at or below 0.
fn sun_sqrt(x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else {
        x.sqrt()
    }
}

pub(crate) unsafe extern "C" fn wsqr_sum_local(x: V, w: V) -> f64 {
    // SAFETY: live serial vectors of one length; only read.
    unsafe {
        let (n, xd, wd) = (len(x), data(x), data(w));
        let mut sum = 0.0;
        for i in 0..n {
            let p = *xd.add(i) * *wd.add(i);
            sum += p * p;
        }
        sum
    }
}

pub(crate) unsafe extern "C" fn wrms_norm(x: V, w: V) -> f64 {
    // SAFETY: live serial vectors of one length.
    unsafe { sun_sqrt(wsqr_sum_local(x, w) / (len(x) as sys::sunindextype as f64)) }
}

pub(crate) unsafe extern "C" fn wsqr_sum_mask_local(x: V, w: V, id: V) -> f64 {
    // SAFETY: live serial vectors of one length; only read.
    unsafe {
        let (n, xd, wd, idd) = (len(x), data(x), data(w), data(id));
        let mut sum = 0.0;
        for i in 0..n {
            if *idd.add(i) > 0.0 {
                let p = *xd.add(i) * *wd.add(i);
                sum += p * p;
            }
        }
        sum
    }
}

pub(crate) unsafe extern "C" fn wrms_norm_mask(x: V, w: V, id: V) -> f64 {
    // SAFETY: live serial vectors of one length.
    unsafe { sun_sqrt(wsqr_sum_mask_local(x, w, id) / (len(x) as sys::sunindextype as f64)) }
}

pub(crate) unsafe extern "C" fn min(x: V) -> f64 {
    // SAFETY: a live serial vector of at least one element (N_VMin_Serial reads x[0] too).
    unsafe {
        let (n, xd) = (len(x), data(x));
        let mut m = *xd;
        for i in 1..n {
            if *xd.add(i) < m {
                m = *xd.add(i);
            }
        }
        m
    }
}

pub(crate) unsafe extern "C" fn wl2_norm(x: V, w: V) -> f64 {
    // SAFETY: live serial vectors of one length.
    unsafe { sun_sqrt(wsqr_sum_local(x, w)) }
}

pub(crate) unsafe extern "C" fn l1_norm(x: V) -> f64 {
    // SAFETY: a live serial vector; only read.
    unsafe {
        let (n, xd) = (len(x), data(x));
        let mut sum = 0.0;
        for i in 0..n {
            sum += (*xd.add(i)).abs();
        }
        sum
    }
}

pub(crate) unsafe extern "C" fn compare(c: f64, x: V, z: V) {
    // SAFETY: live serial vectors of one length.
    unsafe { map1(x, z, |x| if x.abs() >= c { 1.0 } else { 0.0 }) }
}

pub(crate) unsafe extern "C" fn inv_test(x: V, z: V) -> c_int {
    // SAFETY: live serial vectors of one length; z[i] is left alone where x[i] is 0, as in C.
    unsafe {
        let (n, xd, zd) = (len(x), data(x), data(z));
        let mut no_zero_found = 1;
        for i in 0..n {
            let v = *xd.add(i);
            if v == 0.0 {
                no_zero_found = 0;
            } else {
                *zd.add(i) = 1.0 / v;
            }
        }
        no_zero_found
    }
}

pub(crate) unsafe extern "C" fn constr_mask(c: V, x: V, m: V) -> c_int {
    // SAFETY: live serial vectors of x's length; m is written before c and x are read at each
    // index, as in N_VConstrMask_Serial.
    unsafe {
        let (n, xd, cd, md) = (len(x), data(x), data(c), data(m));
        let mut temp = 0.0;
        for i in 0..n {
            *md.add(i) = 0.0;
            let ci = *cd.add(i);
            if ci == 0.0 {
                continue;
            }
            let xi = *xd.add(i);
            let test = (ci.abs() > 1.5 && xi * ci <= 0.0) || (ci.abs() > 0.5 && xi * ci < 0.0);
            if test {
                *md.add(i) = 1.0;
                temp = 1.0;
            }
        }
        c_int::from(temp != 1.0)
    }
}

pub(crate) unsafe extern "C" fn min_quotient(num: V, denom: V) -> f64 {
    // SAFETY: live serial vectors of one length; only read.
    unsafe {
        let (n, nd, dd) = (len(num), data(num), data(denom));
        let mut not_even_once = true;
        let mut m = f64::MAX;
        for i in 0..n {
            let d = *dd.add(i);
            if d == 0.0 {
                continue;
            }
            let q = *nd.add(i) / d;
            if not_even_once {
                m = q;
                not_even_once = false;
            } else {
                // SUNMIN(min, q): ((min) < (q) ? (min) : (q)).
                m = if m < q { m } else { q };
            }
        }
        m
    }
}

/// `N_VLinearCombination`'s fallback: z = c[0] X[0], then z += c[i] X[i] by linear sums.
#[inline(always)]
unsafe fn linear_combination_body(nvec: c_int, c: *mut f64, xs: *mut V, z: V) -> c_int {
    // SAFETY: SUNDIALS passes nvec >= 1 coefficients and live vectors of z's length.
    unsafe {
        scale_body(*c, *xs, z);
        for i in 1..nvec.max(0) as usize {
            linear_sum_body(*c.add(i), *xs.add(i), 1.0, z, z);
        }
    }
    0
}

/// `N_VScaleAddMulti`'s fallback: Z[i] = a[i] x + Y[i] by linear sums.
#[inline(always)]
unsafe fn scale_add_multi_body(nvec: c_int, a: *mut f64, x: V, ys: *mut V, zs: *mut V) -> c_int {
    // SAFETY: SUNDIALS passes nvec coefficients and vectors, all live and of x's length.
    unsafe {
        for i in 0..nvec.max(0) as usize {
            linear_sum_body(*a.add(i), x, 1.0, *ys.add(i), *zs.add(i));
        }
    }
    0
}

/// `N_VLinearSumVectorArray`'s fallback: Z[i] = a X[i] + b Y[i] by linear sums.
#[inline(always)]
unsafe fn linear_sum_vector_array_body(nvec: c_int, a: f64, xs: *mut V, b: f64, ys: *mut V, zs: *mut V) -> c_int {
    // SAFETY: SUNDIALS passes nvec live vectors of one length in each array.
    unsafe {
        for i in 0..nvec.max(0) as usize {
            linear_sum_body(a, *xs.add(i), b, *ys.add(i), *zs.add(i));
        }
    }
    0
}

/// `N_VScaleVectorArray`'s fallback: Z[i] = c[i] X[i] by scales.
#[inline(always)]
unsafe fn scale_vector_array_body(nvec: c_int, c: *mut f64, xs: *mut V, zs: *mut V) -> c_int {
    // SAFETY: SUNDIALS passes nvec coefficients and live vectors of one length.
    unsafe {
        for i in 0..nvec.max(0) as usize {
            scale_body(*c.add(i), *xs.add(i), *zs.add(i));
        }
    }
    0
}

/// The element-wise kernels as table entries, compiled once for the baseline processor and
/// once more, where the processor has it, for AVX2 (4-wide registers; no FMA is enabled, so
/// each lane does the IEEE operation the scalar code does: the same bits).
macro_rules! table_entries {
    ($(#[$attr:meta])*, $linear_sum:ident, $scale:ident, $combination:ident, $multi:ident, $sum_array:ident, $scale_array:ident) => {
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $linear_sum(a: f64, x: V, b: f64, y: V, z: V) {
            // SAFETY: the table's contract (live serial vectors of one length).
            unsafe { linear_sum_body(a, x, b, y, z) }
        }
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $scale(c: f64, x: V, z: V) {
            // SAFETY: the table's contract.
            unsafe { scale_body(c, x, z) }
        }
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $combination(nvec: c_int, c: *mut f64, xs: *mut V, z: V) -> c_int {
            // SAFETY: the table's contract.
            unsafe { linear_combination_body(nvec, c, xs, z) }
        }
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $multi(nvec: c_int, a: *mut f64, x: V, ys: *mut V, zs: *mut V) -> c_int {
            // SAFETY: the table's contract.
            unsafe { scale_add_multi_body(nvec, a, x, ys, zs) }
        }
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $sum_array(
            nvec: c_int,
            a: f64,
            xs: *mut V,
            b: f64,
            ys: *mut V,
            zs: *mut V,
        ) -> c_int {
            // SAFETY: the table's contract.
            unsafe { linear_sum_vector_array_body(nvec, a, xs, b, ys, zs) }
        }
        $(#[$attr])*
        pub(crate) unsafe extern "C" fn $scale_array(nvec: c_int, c: *mut f64, xs: *mut V, zs: *mut V) -> c_int {
            // SAFETY: the table's contract.
            unsafe { scale_vector_array_body(nvec, c, xs, zs) }
        }
    };
}

table_entries!(, linear_sum, scale, linear_combination, scale_add_multi, linear_sum_vector_array, scale_vector_array);
table_entries!(
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")],
    linear_sum_avx2,
    scale_avx2,
    linear_combination_avx2,
    scale_add_multi_avx2,
    linear_sum_vector_array_avx2,
    scale_vector_array_avx2
);

/// Puts the Rust operations into the table of the serial vector `v`.
///
/// # Safety
/// `v` must be a live serial vector (made by `N_VNew_Serial` or a clone of one) whose table
/// no other thread reads meanwhile.
pub(crate) unsafe fn install_vector_ops(v: sys::N_Vector) {
    // SAFETY: a live vector has a live operations table of its own (N_VNewEmpty allocates one
    // per vector); the functions put in have the table's signatures and read only serial
    // vectors, which is all a serial vector's operations are ever given.
    unsafe {
        let ops = &mut *(*v).ops;
        ops.nvlinearsum = Some(linear_sum);
        ops.nvconst = Some(constant);
        ops.nvprod = Some(prod);
        ops.nvdiv = Some(div);
        ops.nvscale = Some(scale);
        ops.nvabs = Some(abs);
        ops.nvinv = Some(inv);
        ops.nvaddconst = Some(add_const);
        ops.nvdotprod = Some(dot_prod);
        ops.nvmaxnorm = Some(max_norm);
        ops.nvwrmsnorm = Some(wrms_norm);
        ops.nvwrmsnormmask = Some(wrms_norm_mask);
        ops.nvmin = Some(min);
        ops.nvwl2norm = Some(wl2_norm);
        ops.nvl1norm = Some(l1_norm);
        ops.nvcompare = Some(compare);
        ops.nvinvtest = Some(inv_test);
        ops.nvconstrmask = Some(constr_mask);
        ops.nvminquotient = Some(min_quotient);
        ops.nvlinearcombination = Some(linear_combination);
        ops.nvscaleaddmulti = Some(scale_add_multi);
        ops.nvlinearsumvectorarray = Some(linear_sum_vector_array);
        ops.nvscalevectorarray = Some(scale_vector_array);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            ops.nvlinearsum = Some(linear_sum_avx2);
            ops.nvscale = Some(scale_avx2);
            ops.nvlinearcombination = Some(linear_combination_avx2);
            ops.nvscaleaddmulti = Some(scale_add_multi_avx2);
            ops.nvlinearsumvectorarray = Some(linear_sum_vector_array_avx2);
            ops.nvscalevectorarray = Some(scale_vector_array_avx2);
        }
        ops.nvdotprodlocal = Some(dot_prod);
        ops.nvmaxnormlocal = Some(max_norm);
        ops.nvminlocal = Some(min);
        ops.nvl1normlocal = Some(l1_norm);
        ops.nvinvtestlocal = Some(inv_test);
        ops.nvconstrmasklocal = Some(constr_mask);
        ops.nvminquotientlocal = Some(min_quotient);
        ops.nvwsqrsumlocal = Some(wsqr_sum_local);
        ops.nvwsqrsummasklocal = Some(wsqr_sum_mask_local);
    }
}

type M = sys::SUNMatrix;

/// (rows, columns, data) of a dense matrix.
///
/// # Safety
/// `a` must be a live dense matrix.
#[inline(always)]
unsafe fn dense(a: M) -> (usize, usize, *mut f64) {
    // SAFETY: a dense matrix's content is a SUNMatrixContent_Dense whose data holds M N reals,
    // column j at data + j M (SUNDenseMatrix lays the columns out so).
    unsafe {
        let c = &*(*a).content.cast::<sys::_SUNMatrixContent_Dense>();
        (c.M as usize, c.N as usize, c.data)
    }
}

/// # Safety
/// `a` must be NULL or a live matrix.
unsafe fn is_dense(a: M) -> bool {
    // SAFETY: a live matrix answers its ID.
    !a.is_null() && unsafe { sys::SUNMatGetID(a) } == sys::SUNMatrix_ID_SUNMATRIX_DENSE
}

unsafe extern "C" fn matrix_zero(a: M) -> c_int {
    // SAFETY: SUNDIALS passes a live dense matrix of this table.
    unsafe {
        let (m, n, d) = dense(a);
        ptr::write_bytes(d, 0, m * n);
    }
    sys::SUNMAT_SUCCESS as c_int
}

/// `SUNMatCopy_Dense`: B = A, after the same compatibility check (both dense, one shape).
unsafe extern "C" fn matrix_copy(a: M, b: M) -> c_int {
    // SAFETY: SUNDIALS passes live matrices; the shapes are checked before the copy of M N
    // reals, and `ptr::copy` allows A == B.
    unsafe {
        if !is_dense(a) || !is_dense(b) {
            return sys::SUNMAT_ILL_INPUT;
        }
        let ((ma, na, da), (mb, nb, db)) = (dense(a), dense(b));
        if ma != mb || na != nb {
            return sys::SUNMAT_ILL_INPUT;
        }
        ptr::copy(da, db, ma * na);
    }
    sys::SUNMAT_SUCCESS as c_int
}

/// `SUNMatScaleAddI_Dense`: A = c A + I, each entry multiplied by c and the diagonal's then
/// increased by 1, as the C loop does.
unsafe extern "C" fn matrix_scale_add_i(c: f64, a: M) -> c_int {
    // SAFETY: SUNDIALS passes a live dense matrix of this table; the indices stay below M N.
    unsafe {
        let (m, n, d) = dense(a);
        let values = std::slice::from_raw_parts_mut(d, m * n);
        for v in values.iter_mut() {
            *v *= c;
        }
        for k in 0..m.min(n) {
            values[k * m + k] += 1.0;
        }
    }
    sys::SUNMAT_SUCCESS as c_int
}

/// `SUNMatClone_Dense` with this table on the clone (CVODE keeps the saved Jacobian in one).
unsafe extern "C" fn matrix_clone(a: M) -> M {
    // SAFETY: SUNDIALS passes a live dense matrix; the clone is a new dense matrix of its shape
    // in its context, or NULL.
    unsafe {
        let (m, n, _) = dense(a);
        let b = sys::SUNDenseMatrix(m as sys::sunindextype, n as sys::sunindextype, (*a).sunctx);
        if !b.is_null() {
            install_matrix_ops(b);
        }
        b
    }
}

/// Puts the Rust operations into the table of the dense matrix `a`.
///
/// # Safety
/// `a` must be a live dense matrix made by `SUNDenseMatrix`, whose table no other thread reads
/// meanwhile.
pub(crate) unsafe fn install_matrix_ops(a: sys::SUNMatrix) {
    // SAFETY: a live matrix has its own operations table (SUNMatNewEmpty allocates one per
    // matrix); the functions put in have its signatures.
    unsafe {
        let ops = &mut *(*a).ops;
        ops.zero = Some(matrix_zero);
        ops.copy = Some(matrix_copy);
        ops.scaleaddi = Some(matrix_scale_add_i);
        ops.clone = Some(matrix_clone);
    }
}

#[cfg(test)]
mod tests {
    //! Every kernel against the C function it replaces, on values whose roundings differ
    //! between the algebraically equal forms, with z distinct from, equal to x and equal to y.

    use super::*;
    use crate::solver::handles::{Context, NVector};

    const N: usize = 13;

    type LinearSumFn = unsafe extern "C" fn(f64, V, f64, V, V);
    type ScaleAddIFn = unsafe extern "C" fn(f64, M) -> c_int;

    fn values(seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..N)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let v = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.3;
                // A zero, a negative zero and large and tiny magnitudes among them.
                match i {
                    3 => 0.0,
                    5 => -0.0,
                    7 => v * 1e12,
                    9 => v * 1e-9,
                    _ => v * 3.7,
                }
            })
            .collect()
    }

    /// Vectors x, y, z, w with SUNDIALS' table, and the same with the Rust one.
    struct Pair {
        c: Vec<NVector>,
        r: Vec<NVector>,
        _ctx: Context,
    }

    impl Pair {
        /// `plain`: the baseline builds of the kernels that also have an AVX2 one.
        fn new(seed: u64, plain: bool) -> Self {
            let ctx = Context::new().unwrap();
            let make = |rust: bool| -> Vec<NVector> {
                (0..4)
                    .map(|k| {
                        let v = NVector::from_slice(&ctx, &values(seed * 7 + k)).unwrap();
                        let table = |v: &NVector| {
                            // SAFETY: a live vector's table.
                            unsafe { (*(*v.raw()).ops).nvlinearsum.map(|f| f as usize) }
                        };
                        if rust {
                            // SAFETY: a serial vector just made.
                            unsafe { install_vector_ops(v.raw()) };
                            let installed = linear_sum as LinearSumFn as usize;
                            #[cfg(target_arch = "x86_64")]
                            let installed = if std::arch::is_x86_feature_detected!("avx2") {
                                linear_sum_avx2 as LinearSumFn as usize
                            } else {
                                installed
                            };
                            assert_eq!(table(&v), Some(installed));
                            if plain {
                                // SAFETY: as above; the baseline builds of the same entries.
                                unsafe {
                                    let ops = &mut *(*v.raw()).ops;
                                    ops.nvlinearsum = Some(linear_sum);
                                    ops.nvscale = Some(scale);
                                    ops.nvlinearcombination = Some(linear_combination);
                                    ops.nvscaleaddmulti = Some(scale_add_multi);
                                    ops.nvlinearsumvectorarray = Some(linear_sum_vector_array);
                                    ops.nvscalevectorarray = Some(scale_vector_array);
                                }
                            }
                        } else {
                            assert_eq!(table(&v), Some(sys::N_VLinearSum_Serial as LinearSumFn as usize));
                        }
                        v
                    })
                    .collect()
            };
            Pair { c: make(false), r: make(true), _ctx: ctx }
        }
        fn same(&self, what: &str) {
            for (c, r) in self.c.iter().zip(&self.r) {
                let (cb, rb): (Vec<u64>, Vec<u64>) = (
                    c.as_slice().iter().map(|v| v.to_bits()).collect(),
                    r.as_slice().iter().map(|v| v.to_bits()).collect(),
                );
                assert_eq!(cb, rb, "{what}");
            }
        }
        /// The operation on both sets through the generic N_V* call, which dispatches on the
        /// table; `f` gets the four vectors of one set.
        fn run<T: PartialEq + std::fmt::Debug>(&self, what: &str, f: impl Fn(&[sys::N_Vector]) -> T) {
            let c: Vec<_> = self.c.iter().map(|v| v.raw()).collect();
            let r: Vec<_> = self.r.iter().map(|v| v.raw()).collect();
            let (a, b) = (f(&c), f(&r));
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{what}");
            self.same(what);
        }
    }

    /// A call on live serial vectors of one length (every use below: the vectors of a Pair).
    macro_rules! on_vectors {
        ($e:expr) => {{
            // SAFETY: the vectors are the live serial vectors of one length of a Pair.
            #[allow(unused_unsafe)]
            unsafe {
                $e
            }
        }};
    }

    /// The bits of a real, for results compared through Debug.
    fn b(v: f64) -> u64 {
        v.to_bits()
    }

    #[test]
    fn every_vector_kernel_is_sundials_to_the_bit() {
        let coefficients = [1.0, -1.0, 0.0, 0.3, -0.7, 1.0 / 3.0, -1.0 / 3.0, 2.5e-7];
        for (seed, plain) in (1..4).flat_map(|seed| [(seed, false), (seed, true)]) {
            for &a in &coefficients {
                for &bb in &coefficients {
                    for (zi, alias) in [(2, "z apart"), (0, "z = x"), (1, "z = y")] {
                        let p = Pair::new(seed, plain);
                        p.run(&format!("linear sum {a} {bb} {alias}"), |v| {
                            on_vectors!(sys::N_VLinearSum(a, v[0], bb, v[1], v[zi]))
                        });
                    }
                }
                let p = Pair::new(seed, plain);
                p.run("scale apart", |v| on_vectors!(sys::N_VScale(a, v[0], v[2])));
                p.run("scale in place", |v| on_vectors!(sys::N_VScale(a, v[0], v[0])));
                p.run("const", |v| on_vectors!(sys::N_VConst(a, v[3])));
                p.run("add const", |v| on_vectors!(sys::N_VAddConst(v[0], a, v[2])));
                p.run("compare", |v| on_vectors!(sys::N_VCompare(a.abs(), v[1], v[2])));
            }
            let p = Pair::new(seed, plain);
            p.run("prod", |v| on_vectors!(sys::N_VProd(v[0], v[1], v[2])));
            p.run("div", |v| on_vectors!(sys::N_VDiv(v[0], v[1], v[0])));
            p.run("abs", |v| on_vectors!(sys::N_VAbs(v[1], v[1])));
            p.run("inv test", |v| on_vectors!(sys::N_VInvTest(v[0], v[2])));
            p.run("inv", |v| on_vectors!(sys::N_VInv(v[0], v[2])));
            p.run("dot", |v| on_vectors!(b(sys::N_VDotProd(v[0], v[1]))));
            p.run("max norm", |v| on_vectors!(b(sys::N_VMaxNorm(v[1]))));
            p.run("wrms", |v| on_vectors!(b(sys::N_VWrmsNorm(v[0], v[1]))));
            p.run("wrms mask", |v| on_vectors!(b(sys::N_VWrmsNormMask(v[0], v[1], v[2]))));
            p.run("wsqrsum", |v| on_vectors!(b(sys::N_VWSqrSumLocal(v[0], v[1]))));
            p.run("min", |v| on_vectors!(b(sys::N_VMin(v[2]))));
            p.run("wl2", |v| on_vectors!(b(sys::N_VWL2Norm(v[0], v[1]))));
            p.run("l1", |v| on_vectors!(b(sys::N_VL1Norm(v[0]))));
            p.run("min quotient", |v| on_vectors!(b(sys::N_VMinQuotient(v[0], v[1]))));
            p.run("constraint mask", |v| {
                on_vectors!({
                    sys::N_VScale(2.0, v[3], v[3]);
                    sys::N_VConstrMask(v[3], v[1], v[2])
                })
            });
            let c = [0.7, -1.0, 1.0, 1.0 / 3.0];
            for nvec in 1..=4 {
                p.run(&format!("linear combination of {nvec}"), |v| {
                    on_vectors!({
                        let mut c = c;
                        let mut xs = [v[0], v[1], v[3], v[2]];
                        sys::N_VLinearCombination(nvec, c.as_mut_ptr(), xs.as_mut_ptr(), v[2])
                    })
                });
                p.run(&format!("scale add multi of {nvec}"), |v| {
                    on_vectors!({
                        let mut c = c;
                        let (mut ys, mut zs) = ([v[1], v[2], v[3], v[1]], [v[2], v[2], v[3], v[1]]);
                        sys::N_VScaleAddMulti(nvec, c.as_mut_ptr(), v[0], ys.as_mut_ptr(), zs.as_mut_ptr())
                    })
                });
                p.run(&format!("scale vector array of {nvec}"), |v| {
                    on_vectors!({
                        let mut c = c;
                        let (mut xs, mut zs) = ([v[0], v[1], v[3], v[1]], [v[2], v[1], v[0], v[3]]);
                        sys::N_VScaleVectorArray(nvec, c.as_mut_ptr(), xs.as_mut_ptr(), zs.as_mut_ptr())
                    })
                });
                p.run(&format!("linear sum vector array of {nvec}"), |v| {
                    on_vectors!({
                        let (mut xs, mut ys, mut zs) =
                            ([v[0], v[1], v[3], v[1]], [v[1], v[2], v[0], v[0]], [v[2], v[2], v[3], v[0]]);
                        sys::N_VLinearSumVectorArray(nvec, 0.3, xs.as_mut_ptr(), -0.3, ys.as_mut_ptr(), zs.as_mut_ptr())
                    })
                });
            }
        }
    }

    #[test]
    fn the_matrix_kernels_are_sundials_to_the_bit_and_clones_keep_them() {
        let ctx = Context::new().unwrap();
        let n = 7;
        // SAFETY: dense matrices made and used here alone, freed at the end.
        unsafe {
            let make = |rust: bool| {
                let a = sys::SUNDenseMatrix(n, n, ctx.raw());
                let d = std::slice::from_raw_parts_mut(sys::SUNDenseMatrix_Data(a), (n * n) as usize);
                for (k, v) in d.iter_mut().enumerate() {
                    *v = values(k as u64 + 1)[k % N];
                }
                if rust {
                    install_matrix_ops(a);
                }
                a
            };
            let data = |a: sys::SUNMatrix| {
                std::slice::from_raw_parts(sys::SUNDenseMatrix_Data(a), (n * n) as usize)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            };
            let (c, r) = (make(false), make(true));
            let (c2, r2) = (sys::SUNMatClone(c), sys::SUNMatClone(r));
            // The clone carries the Rust table, the clone of SUNDIALS' matrix SUNDIALS' own.
            let scale_add_i = |m: M| (*(*m).ops).scaleaddi.map(|f| f as usize);
            assert_eq!(scale_add_i(r2), Some(matrix_scale_add_i as ScaleAddIFn as usize));
            assert_eq!(scale_add_i(c2), Some(sys::SUNMatScaleAddI_Dense as ScaleAddIFn as usize));
            assert_eq!(sys::SUNMatCopy(c, c2), sys::SUNMatCopy(r, r2));
            assert_eq!(data(c2), data(r2));
            for gamma in [-0.3, 1.0 / 3.0, -2.5e-7] {
                assert_eq!(sys::SUNMatScaleAddI(gamma, c2), sys::SUNMatScaleAddI(gamma, r2));
                assert_eq!(data(c2), data(r2), "scale add I, {gamma}");
            }
            let small = sys::SUNDenseMatrix(n - 1, n, ctx.raw());
            assert_eq!(sys::SUNMatCopy(r, small), sys::SUNMAT_ILL_INPUT);
            assert_eq!(sys::SUNMatZero(c2), sys::SUNMatZero(r2));
            assert_eq!(data(c2), data(r2));
            for m in [c, r, c2, r2, small] {
                sys::SUNMatDestroy(m);
            }
        }
    }
}
