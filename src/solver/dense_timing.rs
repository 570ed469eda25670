//! The cost of a dense LU factorisation and back-solve at a given size, for either linear
//! solver: the two kernels the Newton iterations run, timed on their own through the same
//! `SUNLinSolSetup`/`SUNLinSolSolve` calls CVODE and IDA make, so a benchmark can separate them
//! from the rest of a step.

use std::time::Instant;

use super::linear_solver::{DenseLinearSystem, LinearSolverKind};
use super::SolverError;

/// Seconds per call, each the median of the timed batches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LuTiming {
    /// One `SUNLinSolSetup`: the LU factorisation of the matrix in place.
    pub factor_s: f64,
    /// One `SUNLinSolSolve`: copying b into x and the two triangular solves.
    pub solve_s: f64,
}

/// Times the `kind` solver on the n x n column-major `matrix` in `repeats` batches.
pub fn dense_lu_seconds(
    kind: LinearSolverKind,
    matrix: &[f64],
    n: usize,
    repeats: usize,
) -> Result<LuTiming, SolverError> {
    if n == 0 || matrix.len() != n * n || repeats == 0 {
        return Err(SolverError::InvalidInput(format!(
            "dense timing needs an n x n matrix ({} values for n = {n}) and repeats > 0",
            matrix.len()
        )));
    }
    let batch = 200usize;
    let mut system = DenseLinearSystem::new(kind, n)?;
    let (mut t_lu, mut t_solve) = (Vec::with_capacity(repeats), Vec::with_capacity(repeats));
    for _ in 0..repeats {
        let start = Instant::now();
        for _ in 0..batch {
            // Setup factors in place: every factorisation starts from a fresh copy.
            system.load(matrix)?;
            system.setup()?;
        }
        let factor_and_copy = start.elapsed().as_secs_f64();
        // The copy is part of every factorisation above; time it alone and take it off.
        let copy_start = Instant::now();
        for _ in 0..batch {
            system.load(matrix)?;
            std::hint::black_box(&mut system);
        }
        let copy = copy_start.elapsed().as_secs_f64();
        t_lu.push((factor_and_copy - copy).max(0.0) / batch as f64);
        // The matrix holds a fresh copy now: factor it once, then time the solves.
        system.setup()?;
        system.rhs_mut().fill(1.0);
        let start = Instant::now();
        for _ in 0..batch {
            system.solve_loaded()?;
            std::hint::black_box(&mut system);
        }
        t_solve.push(start.elapsed().as_secs_f64() / batch as f64);
    }
    Ok(LuTiming { factor_s: median(&mut t_lu), solve_s: median(&mut t_solve) })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
