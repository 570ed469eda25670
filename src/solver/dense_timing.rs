//! The cost of SUNDIALS' dense LU factorisation and back-solve at a given size: the two
//! kernels the dense linear solver runs inside every Newton iteration, timed on their own so a
//! benchmark can separate them from the rest of a step.

use std::time::Instant;

use super::{sys, SolverError};

/// Seconds per call of `SUNDlsMat_denseGETRF` (factor) and `SUNDlsMat_denseGETRS` (solve) on
/// the n x n column-major `matrix`, each the median of `repeats` timed batches.
pub fn dense_lu_seconds(matrix: &[f64], n: usize, repeats: usize) -> Result<(f64, f64), SolverError> {
    if n == 0 || matrix.len() != n * n || repeats == 0 {
        return Err(SolverError::InvalidInput(format!(
            "dense timing needs an n x n matrix ({} values for n = {n}) and repeats > 0",
            matrix.len()
        )));
    }
    let batch = 200usize;
    let mut work = matrix.to_vec();
    let mut pivots = vec![0 as sys::sunindextype; n];
    let mut rhs = vec![1.0; n];
    let (mut t_lu, mut t_solve) = (Vec::with_capacity(repeats), Vec::with_capacity(repeats));
    // Column pointers into `work`, which is never reallocated (only overwritten in place).
    let mut cols: Vec<*mut f64> = work.chunks_mut(n).map(|c| c.as_mut_ptr()).collect();
    for _ in 0..repeats {
        let start = Instant::now();
        for _ in 0..batch {
            // SAFETY: `work` is written only through `cols` here; nothing else borrows it.
            unsafe { std::ptr::copy_nonoverlapping(matrix.as_ptr(), cols[0], n * n) };
            // SAFETY: `cols` holds n pointers to the n columns of n reals of `work`, which lives
            // and is not otherwise borrowed during the call; `pivots` has n entries (the layout
            // SUNDlsMat_denseGETRF documents for an n x n matrix).
            let flag = unsafe { sys::SUNDlsMat_denseGETRF(cols.as_mut_ptr(), n as _, n as _, pivots.as_mut_ptr()) };
            if flag != 0 {
                return Err(SolverError::InvalidInput(format!("the matrix is singular (zero pivot in column {flag})")));
            }
        }
        let factor_and_copy = start.elapsed().as_secs_f64();
        // The copy is part of every factorisation above; time it alone and take it off.
        let copy_start = Instant::now();
        for _ in 0..batch {
            // SAFETY: as above.
            unsafe { std::ptr::copy_nonoverlapping(matrix.as_ptr(), cols[0], n * n) };
            std::hint::black_box(cols[0]);
        }
        let copy = copy_start.elapsed().as_secs_f64();
        t_lu.push((factor_and_copy - copy).max(0.0) / batch as f64);
        // `work` holds a fresh copy of the matrix now: factor it once, then time the solves.
        // SAFETY: as above.
        unsafe { sys::SUNDlsMat_denseGETRF(cols.as_mut_ptr(), n as _, n as _, pivots.as_mut_ptr()) };
        let start = Instant::now();
        for _ in 0..batch {
            // SAFETY: `cols` addresses the factored matrix with its pivots; `rhs` has n reals.
            unsafe { sys::SUNDlsMat_denseGETRS(cols.as_mut_ptr(), n as _, pivots.as_mut_ptr(), rhs.as_mut_ptr()) };
            std::hint::black_box(&mut rhs);
        }
        t_solve.push(start.elapsed().as_secs_f64() / batch as f64);
    }
    Ok((median(&mut t_lu), median(&mut t_solve)))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
