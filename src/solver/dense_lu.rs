//! Dense LU factorisation with partial (row) pivoting and its back-solve, in Rust, on
//! SUNDIALS' column-major layout: the kernels of [`LinearSolverKind::Dense`].
//!
//! The arithmetic is that of SUNDIALS' `SUNDlsMat_denseGETRF` and `SUNDlsMat_denseGETRS`,
//! operation for operation: the same pivot (the first row of largest |a(i,k)|), the multipliers
//! formed as a(i,k) * (1 / a(k,k)), every a(i,j) updated by the same products in the same order
//! of k, the same skip of a zero a(k,j), the same division by the diagonal in the back-solve.
//! Each result is one IEEE operation on the same operands, and Rust never fuses a multiply and
//! an add on its own (nor does Debian's build of SUNDIALS, which targets x86-64 without FMA), so
//! the factors, the pivots and the solutions are SUNDIALS' to the bit.
//!
//! The speed comes from the code, not from other arithmetic: every inner loop here runs over
//! contiguous slices that cannot alias, which LLVM turns into vector instructions, whereas
//! SUNDIALS' C loops go through an array of column pointers that the compiler must assume may
//! overlap, and Debian's library runs them as scalar code. On a processor with AVX2 the same
//! code is compiled a second time for its 4-wide registers and chosen at run time: a vector
//! lane does the same IEEE multiply or subtraction as a scalar instruction (no FMA is enabled,
//! and Rust would not fuse on its own anyway), so both builds give the same bits.
//!
//! [`LinearSolverKind::Dense`]: super::LinearSolverKind::Dense

/// Factors the n x n column-major matrix `a` in place into P A = L U, as `denseGETRF` does: U on
/// and above the diagonal, the multipliers of the unit lower triangle L below it, and in
/// `pivots[k]` the row swapped with row k at step k.
///
/// A zero pivot stops the factorisation at step k and returns `Err(k + 1)` (SUNDIALS' 1-based
/// column, the `last_flag` its dense solver reports), leaving `a` partly factored.
///
/// `a` must hold n * n values and `pivots` n entries (checked by the callers before any
/// factorisation: the slicing below would panic otherwise).
pub(crate) fn factor(a: &mut [f64], n: usize, pivots: &mut [usize]) -> Result<(), usize> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, the only feature factor_avx2 is compiled for.
        return unsafe { factor_avx2(a, n, pivots) };
    }
    factor_body(a, n, pivots)
}

/// [`factor`] compiled for AVX2.
///
/// # Safety
/// The processor must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn factor_avx2(a: &mut [f64], n: usize, pivots: &mut [usize]) -> Result<(), usize> {
    factor_body(a, n, pivots)
}

#[inline(always)]
fn factor_body(a: &mut [f64], n: usize, pivots: &mut [usize]) -> Result<(), usize> {
    for k in 0..n {
        // Columns 0..=k (the finished multipliers and column k) and the columns still to update.
        let (done, rest) = a.split_at_mut((k + 1) * n);
        let col_k = &done[k * n..];

        // The pivot: the first row of largest magnitude (a later tie does not displace it).
        let mut pivot_row = k;
        let mut largest = col_k[k].abs();
        for (i, value) in col_k.iter().enumerate().skip(k + 1) {
            if value.abs() > largest {
                largest = value.abs();
                pivot_row = i;
            }
        }
        pivots[k] = pivot_row;
        if col_k[pivot_row] == 0.0 {
            return Err(k + 1);
        }

        // Rows k and pivot_row trade places in every column, the finished ones included, so
        // that L carries the same permutation as U (LAPACK's and SUNDIALS' convention).
        if pivot_row != k {
            for col in done.chunks_exact_mut(n).chain(rest.chunks_exact_mut(n)) {
                col.swap(k, pivot_row);
            }
        }

        // The multipliers a(i,k) / a(k,k), formed with the reciprocal as SUNDIALS forms them.
        let col_k = &mut done[k * n..];
        let reciprocal = 1.0 / col_k[k];
        for value in &mut col_k[k + 1..] {
            *value *= reciprocal;
        }
        let multipliers = &col_k[k + 1..];

        // a(i,j) -= a(k,j) * l(i,k) for the columns right of k, one contiguous column at a time.
        for col_j in rest.chunks_exact_mut(n) {
            let a_kj = col_j[k];
            if a_kj != 0.0 {
                for (value, &l_ik) in col_j[k + 1..].iter_mut().zip(multipliers) {
                    *value -= a_kj * l_ik;
                }
            }
        }
    }
    Ok(())
}

/// Solves A x = b with the factors and pivots of [`factor`], overwriting `b` with x, as
/// `denseGETRS` does: the row swaps, then L y = b forwards and U x = y backwards, both by columns
/// (each a contiguous update of the entries not yet final).
///
/// `lu` must hold n * n values and `pivots` and `b` n entries each (checked by the callers).
pub(crate) fn solve(lu: &[f64], n: usize, pivots: &[usize], b: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, the only feature solve_avx2 is compiled for.
        return unsafe { solve_avx2(lu, n, pivots, b) };
    }
    solve_body(lu, n, pivots, b)
}

/// [`solve`] compiled for AVX2.
///
/// # Safety
/// The processor must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_avx2(lu: &[f64], n: usize, pivots: &[usize], b: &mut [f64]) {
    solve_body(lu, n, pivots, b)
}

#[inline(always)]
fn solve_body(lu: &[f64], n: usize, pivots: &[usize], b: &mut [f64]) {
    if n == 0 {
        return;
    }
    for (k, &p) in pivots.iter().enumerate().take(n) {
        if p != k {
            b.swap(k, p);
        }
    }
    for (k, col_k) in lu.chunks_exact(n).enumerate().take(n - 1) {
        let (solved, pending) = b.split_at_mut(k + 1);
        let y_k = solved[k];
        for (value, &l_ik) in pending.iter_mut().zip(&col_k[k + 1..]) {
            *value -= l_ik * y_k;
        }
    }
    for (k, col_k) in lu.chunks_exact(n).enumerate().skip(1).rev() {
        let (pending, solved) = b.split_at_mut(k);
        solved[0] /= col_k[k];
        let x_k = solved[0];
        for (value, &u_ik) in pending.iter_mut().zip(&col_k[..k]) {
            *value -= u_ik * x_k;
        }
    }
    b[0] /= lu[0];
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A x for the column-major n x n `a`.
    fn times(a: &[f64], n: usize, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; n];
        for (col, &xj) in a.chunks_exact(n).zip(x) {
            for (yi, &aij) in y.iter_mut().zip(col) {
                *yi += aij * xj;
            }
        }
        y
    }

    #[test]
    fn a_permuted_system_is_solved_exactly() {
        // [[0, 2], [3, 1]] x = [4, 5] needs the row swap at step 0; x = (1, 2) in exact
        // arithmetic, and every operation on these small integers is exact.
        let mut a = vec![0.0, 3.0, 2.0, 1.0];
        let mut pivots = [0; 2];
        factor(&mut a, 2, &mut pivots).unwrap();
        assert_eq!(pivots, [1, 1]);
        let mut b = [4.0, 5.0];
        solve(&a, 2, &pivots, &mut b);
        assert_eq!(b, [1.0, 2.0]);
    }

    #[test]
    fn a_zero_pivot_names_its_one_based_column() {
        // Column 1 is twice column 0: step 1 finds only zeros below the diagonal.
        let mut a = vec![1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 5.0];
        let mut pivots = [0; 3];
        assert_eq!(factor(&mut a, 3, &mut pivots), Err(2));
    }

    #[test]
    fn the_residual_is_at_round_off_on_a_dense_matrix() {
        let n = 9;
        let a: Vec<f64> =
            (0..n * n).map(|k| ((k * 7919) % 23) as f64 - 11.0 + if k % (n + 1) == 0 { 5.0 } else { 0.0 }).collect();
        let x: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let b = times(&a, n, &x);
        let mut lu = a.clone();
        let mut pivots = vec![0; n];
        factor(&mut lu, n, &mut pivots).unwrap();
        let mut got = b.clone();
        solve(&lu, n, &pivots, &mut got);
        let r: f64 = times(&a, n, &got).iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        let a_norm = a.iter().map(|v| v.abs()).fold(0.0, f64::max) * n as f64;
        let x_norm = got.iter().map(|v| v.abs()).fold(0.0, f64::max);
        // Backward stability of partial pivoting: a small multiple of n u ||A|| ||x||.
        assert!(r <= 10.0 * n as f64 * f64::EPSILON * a_norm * x_norm, "residual {r}");
    }
}
