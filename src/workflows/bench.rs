//! `pdd bench`: what one run of a device costs, and where the time goes.
//!
//! Everything here is measured in-process on repeated runs (median and minimum), never
//! estimated. The split of a run:
//! - **solve**: the metrics-only run with peak location off (integration, events, restarts,
//!   balances);
//! - **peak location**: the metrics-only run minus the solve;
//! - **recording**: a recorded run ([`simulate`]) minus the metrics-only run;
//! - **archive**: writing the recorded run's HDF5 archive.
//!
//! The unit costs (one residual, one set of root functions, one difference-quotient Jacobian,
//! one dense LU and back-solve at the system's size) are timed on the states of a reference
//! run, and multiplied by the solver's counters they give the floor each run is made of; what
//! is left is SUNDIALS' own work per step (predictor, error test, vector operations). The LU
//! and back-solve are timed for the linear solver the runs use and, beside it, for SUNDIALS'
//! dense solver.
//! `docs/performance.md` documents the `pddsim-bench/1` format and the figures.

use std::time::Instant;

use serde_json::{json, Value};

use crate::config::Device;
use crate::model::forms::{DaeForm, OdeForm};
use crate::model::simulate::{
    simulate, simulate_metrics, trace_states, RunMetrics, RunResult, SimError, NEWTON_LINEAR_SOLVER,
};
use crate::model::state::{N_DAE, N_DIFF};
use crate::model::{Formulation, RunOptions};
use crate::solver::{dense_lu_seconds, CallbackError, DaeSystem, LinearSolverKind, OdeSystem};

/// The format tag of `bench.json`.
pub const FORMAT: &str = "pddsim-bench/1";

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Timed repetitions of each run (the median and the minimum are reported).
    pub repeats: usize,
    /// Relative tolerances of the runs to E4.
    pub rtols: Vec<f64>,
    /// Also time the flight to the ground (E6) or the device's t_max.
    pub flight: bool,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions { repeats: 21, rtols: vec![1e-6, 1e-8, 1e-10], flight: true }
    }
}

/// The targets the reference device is held to (metrics-only, E1 to E4), ms.
pub const TARGETS_MS: [(Formulation, f64, f64); 2] = [(Formulation::Ida, 1e-8, 2.0), (Formulation::Ida, 1e-10, 5.0)];

/// Median and minimum of a sample, in ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    pub median_ms: f64,
    pub min_ms: f64,
}

impl Timing {
    fn of(mut seconds: Vec<f64>) -> Self {
        seconds.sort_by(f64::total_cmp);
        Timing { median_ms: 1e3 * seconds[seconds.len() / 2], min_ms: 1e3 * seconds[0] }
    }
    fn json(&self) -> Value {
        json!({"median": self.median_ms, "min": self.min_ms})
    }
}

fn time_repeated<T>(repeats: usize, mut f: impl FnMut() -> Result<T, SimError>) -> Result<(Timing, T), SimError> {
    let mut samples = Vec::with_capacity(repeats);
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let out = f()?;
        samples.push(start.elapsed().as_secs_f64());
        last = Some(out);
    }
    Ok((Timing::of(samples), last.expect("at least one repetition")))
}

/// The cost of one call of each model kernel, µs, measured on the states of a reference run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitCosts {
    pub n_states: usize,
    pub residual_us: f64,
    pub roots_us: f64,
    /// A difference-quotient Jacobian: one residual per column and one at the state.
    pub dq_jacobian_us: f64,
    /// The exact Jacobian the runs use (the residual in dual numbers, docs/model.md §18).
    pub jacobian_us: f64,
    /// The linear solver of the model's runs, whose costs `lu_factor_us` and `lu_solve_us` are.
    pub linear_solver: LinearSolverKind,
    /// One factorisation (`SUNLinSolSetup`) and one back-solve (`SUNLinSolSolve`) of the runs'
    /// linear solver.
    pub lu_factor_us: f64,
    pub lu_solve_us: f64,
    /// The same with SUNDIALS' dense solver, for comparison.
    pub sundials_lu_factor_us: f64,
    pub sundials_lu_solve_us: f64,
}

impl UnitCosts {
    fn json(&self) -> Value {
        json!({
            "n_states": self.n_states,
            "residual_us": self.residual_us,
            "root_functions_us": self.roots_us,
            "dq_jacobian_us": self.dq_jacobian_us,
            "jacobian_us": self.jacobian_us,
            "linear_solver": self.linear_solver.name(),
            "lu_factor_us": self.lu_factor_us,
            "lu_solve_us": self.lu_solve_us,
            "sundials_lu_factor_us": self.sundials_lu_factor_us,
            "sundials_lu_solve_us": self.sundials_lu_solve_us,
        })
    }
}

/// The two kernels SUNDIALS calls, for either form: the residual (IDA, at y' = 0) or the
/// right-hand side (CVODE), and the root functions.
trait Kernels {
    fn rates(&mut self, t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CallbackError>;
    fn root_values(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError>;
    /// The exact Jacobian into a column-major n x n buffer (IDA: cj = 1).
    fn exact_jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<(), CallbackError>;
}

const ZERO_RATES: [f64; N_DAE] = [0.0; N_DAE];

impl Kernels for DaeForm {
    fn rates(&mut self, t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CallbackError> {
        self.residual(t, y, &ZERO_RATES, out)
    }
    fn root_values(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        DaeSystem::roots(self, t, y, &ZERO_RATES, g)
    }
    fn exact_jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<(), CallbackError> {
        self.jacobian_entries(t, 1.0, y, |i, j, v| jac[j * N_DAE + i] = v).map_err(|e| CallbackError::Recoverable(e.0))
    }
}

impl Kernels for OdeForm {
    fn rates(&mut self, t: f64, y: &[f64], out: &mut [f64]) -> Result<(), CallbackError> {
        self.rhs(t, y, out)
    }
    fn root_values(&mut self, t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        OdeSystem::roots(self, t, y, g)
    }
    fn exact_jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<(), CallbackError> {
        self.jacobian_entries(t, y, |i, j, v| jac[j * N_DIFF + i] = v).map_err(|e| CallbackError::Recoverable(e.0))
    }
}

/// Times the model kernels of one formulation on every `stride`-th state of a reference run.
pub fn unit_costs(device: &Device, formulation: Formulation) -> Result<UnitCosts, SimError> {
    let options = RunOptions::new(formulation, 1e-8);
    let trace = trace_states(device, &options)?;
    let params = std::sync::Arc::new(crate::model::params::ModelParams::new(device).map_err(SimError::Device)?);
    let stride = (trace.len() / 200).max(1);
    let points: Vec<_> = trace.iter().step_by(stride).collect();
    let n = match formulation {
        Formulation::Ida => N_DAE,
        Formulation::Cvode => N_DIFF,
    };
    let mut out = vec![0.0; n];
    let mut g = vec![0.0; crate::model::phase::N_ROOTS];
    let mut jac = vec![0.0; n * n];
    let repeats = 20;
    // Each kernel call is timed in batches over all points; a failing call (not expected on
    // states the integrator accepted) is counted and reported as an error.
    let mut residual_s = 0.0;
    let mut roots_s = 0.0;
    let mut jac_s = 0.0;
    let mut exact_s = 0.0;
    let failed = |what: &str| SimError::Options(format!("the {what} failed on a state of the reference run"));
    for point in &points {
        let mut y = point.state[..n].to_vec();
        let mut form: Box<dyn Kernels> = match formulation {
            Formulation::Ida => Box::new(DaeForm { params: params.clone(), phase: point.phase }),
            Formulation::Cvode => Box::new(OdeForm { params: params.clone(), phase: point.phase }),
        };
        let t = point.time_s;
        let start = Instant::now();
        for _ in 0..repeats {
            form.rates(t, &y, &mut out).map_err(|_| failed("residual"))?;
            std::hint::black_box(&out);
        }
        residual_s += start.elapsed().as_secs_f64();
        let start = Instant::now();
        for _ in 0..repeats {
            form.root_values(t, &y, &mut g).map_err(|_| failed("root function"))?;
            std::hint::black_box(&g);
        }
        roots_s += start.elapsed().as_secs_f64();
        // A one-sided difference-quotient Jacobian: the residual at the state and once per column.
        let start = Instant::now();
        form.rates(t, &y, &mut out).map_err(|_| failed("residual"))?;
        for j in 0..n {
            let h = 1e-8 * y[j].abs().max(1e-6);
            y[j] += h;
            let _ = form.rates(t, &y, &mut out);
            y[j] -= h;
        }
        std::hint::black_box(&out);
        jac_s += start.elapsed().as_secs_f64();
        let start = Instant::now();
        for _ in 0..repeats {
            form.exact_jacobian(t, &y, &mut jac).map_err(|_| failed("Jacobian"))?;
            std::hint::black_box(&jac);
        }
        exact_s += start.elapsed().as_secs_f64();
    }
    let calls = (points.len() * repeats) as f64;
    let jac_calls = points.len() as f64;
    // A well-conditioned n x n matrix of the Newton system's shape (identity-dominant).
    let mut matrix = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            matrix[j * n + i] = if i == j { 2.0 + i as f64 } else { 1.0 / (1.0 + (i + 2 * j) as f64) };
        }
    }
    let lu = |kind| dense_lu_seconds(kind, &matrix, n, 21).map_err(|e| SimError::Options(e.to_string()));
    let (runs_lu, sundials_lu) = (lu(NEWTON_LINEAR_SOLVER)?, lu(LinearSolverKind::SundialsDense)?);
    Ok(UnitCosts {
        n_states: n,
        residual_us: 1e6 * residual_s / calls,
        roots_us: 1e6 * roots_s / calls,
        dq_jacobian_us: 1e6 * jac_s / jac_calls,
        jacobian_us: 1e6 * exact_s / calls,
        linear_solver: NEWTON_LINEAR_SOLVER,
        lu_factor_us: 1e6 * runs_lu.factor_s,
        lu_solve_us: 1e6 * runs_lu.solve_s,
        sundials_lu_factor_us: 1e6 * sundials_lu.factor_s,
        sundials_lu_solve_us: 1e6 * sundials_lu.solve_s,
    })
}

/// One benchmarked run.
#[derive(Debug, Clone)]
pub struct BenchRun {
    pub formulation: Formulation,
    pub rtol: f64,
    /// "E4" (the thesis' terminal event) or "flight" (to E6 or t_max).
    pub span: &'static str,
    /// The metrics-only run (solve and peak location).
    pub run: Timing,
    pub solve: Timing,
    pub peak_location_ms: f64,
    /// Recording and archive (only for the runs to E4).
    pub recording_ms: Option<f64>,
    pub archive_ms: Option<f64>,
    pub metrics: RunMetrics,
}

/// The floor of a run: the unit costs times the solver's counters, ms.
fn floor_json(run: &BenchRun, costs: &UnitCosts) -> Value {
    let s = &run.metrics.stats;
    let residual_ms = 1e-3 * costs.residual_us * s.fn_evals as f64;
    // The runs hand SUNDIALS the exact Jacobian.
    let jacobian_ms = 1e-3 * costs.jacobian_us * s.jac_evals as f64;
    let roots_ms = 1e-3 * costs.roots_us * s.root_fn_evals as f64;
    let lu_ms = 1e-3 * costs.lu_factor_us * s.lin_setups as f64;
    let solves_ms = 1e-3 * costs.lu_solve_us * s.nonlin_iters as f64;
    let kernels = residual_ms + jacobian_ms + roots_ms + lu_ms + solves_ms;
    let rest = run.solve.median_ms - kernels;
    json!({
        "residuals_ms": residual_ms,
        "jacobians_ms": jacobian_ms,
        "root_functions_ms": roots_ms,
        "lu_factorisations_ms": lu_ms,
        "back_solves_ms": solves_ms,
        "kernels_ms": kernels,
        "sundials_and_event_loop_ms": rest,
        "per_step_us": 1e3 * run.solve.median_ms / s.steps.max(1) as f64,
        "sundials_and_event_loop_per_step_us": 1e3 * rest / s.steps.max(1) as f64,
    })
}

fn run_json(run: &BenchRun, costs: &UnitCosts) -> Value {
    let s = &run.metrics.stats;
    json!({
        "formulation": run.formulation.name(),
        "rtol": run.rtol,
        "span": run.span,
        "t_final_s": run.metrics.t_final_s,
        "wall_ms": run.run.json(),
        "split_ms": {
            "solve": run.solve.median_ms,
            "peak_location": run.peak_location_ms,
            "recording": run.recording_ms,
            "archive": run.archive_ms,
        },
        "solve_ms": run.solve.json(),
        "counts": {
            "steps": s.steps,
            "fn_evals": s.fn_evals,
            "jac_evals": s.jac_evals,
            "lin_setups": s.lin_setups,
            "nonlin_iters": s.nonlin_iters,
            "err_test_fails": s.err_test_fails,
            "nonlin_conv_fails": s.nonlin_conv_fails,
            "root_fn_evals": s.root_fn_evals,
            "restarts": run.metrics.reinits,
            "peak_searches": run.metrics.peak_searches,
        },
        "floor": floor_json(run, costs),
    })
}

/// Times one configuration. `write_archive` writes the recorded run's archive (timed).
fn bench_run(
    device: &Device,
    formulation: Formulation,
    rtol: f64,
    flight: bool,
    repeats: usize,
    write_archive: &mut dyn FnMut(&RunResult) -> Result<(), String>,
) -> Result<BenchRun, SimError> {
    let mut options = RunOptions::new(formulation, rtol);
    options.stop_at_e4 = !flight;
    let (run, metrics) = time_repeated(repeats, || simulate_metrics(device, &options))?;
    let mut bare = options.clone();
    bare.locate_peaks = false;
    let (solve, _) = time_repeated(repeats, || simulate_metrics(device, &bare))?;
    let (recording_ms, archive_ms) = if flight {
        (None, None)
    } else {
        let (recorded, result) = time_repeated(repeats.div_ceil(3), || simulate(device, &options))?;
        let mut samples = Vec::new();
        for _ in 0..repeats.div_ceil(3) {
            let start = Instant::now();
            write_archive(&result).map_err(SimError::Options)?;
            samples.push(start.elapsed().as_secs_f64());
        }
        (Some(recorded.median_ms - run.median_ms), Some(Timing::of(samples).median_ms))
    };
    Ok(BenchRun {
        formulation,
        rtol,
        span: if flight { "flight" } else { "E4" },
        peak_location_ms: run.median_ms - solve.median_ms,
        run,
        solve,
        recording_ms,
        archive_ms,
        metrics,
    })
}

/// Runs the benchmark. `progress` hears one line per configuration; `write_archive` writes
/// (and discards) a run archive so its cost can be timed.
pub fn bench(
    device: &Device,
    options: &BenchOptions,
    mut write_archive: impl FnMut(&RunResult) -> Result<(), String>,
    mut progress: impl FnMut(&str),
) -> Result<(Vec<BenchRun>, [UnitCosts; 2], Value), SimError> {
    let formulations = [Formulation::Ida, Formulation::Cvode];
    progress("unit costs (residual, roots, Jacobian, LU) on the states of a reference run");
    let costs = [unit_costs(device, Formulation::Ida)?, unit_costs(device, Formulation::Cvode)?];
    let mut runs = Vec::new();
    for formulation in formulations {
        for &rtol in &options.rtols {
            progress(&format!("{} rtol {rtol:.0e} to E4", formulation.name()));
            runs.push(bench_run(device, formulation, rtol, false, options.repeats, &mut write_archive)?);
        }
    }
    if options.flight {
        for formulation in formulations {
            progress(&format!("{} rtol 1e-8 in flight", formulation.name()));
            runs.push(bench_run(device, formulation, 1e-8, true, options.repeats.div_ceil(3), &mut write_archive)?);
        }
    }
    let cost_of = |f: Formulation| if f == Formulation::Ida { &costs[0] } else { &costs[1] };
    let targets: Vec<Value> = TARGETS_MS
        .iter()
        .filter_map(|&(f, rtol, target)| {
            runs.iter().find(|r| r.formulation == f && r.rtol == rtol && r.span == "E4").map(|r| {
                json!({
                    "formulation": f.name(), "rtol": rtol, "target_ms": target,
                    "median_ms": r.run.median_ms, "met": r.run.median_ms <= target,
                })
            })
        })
        .collect();
    let report = json!({
        "format": FORMAT,
        "device": device.name,
        "pddsim_version": env!("CARGO_PKG_VERSION"),
        "git_commit": env!("PDD_GIT_COMMIT"),
        "sundials_version": crate::solver::sundials_version(),
        "machine": {
            "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            "os": std::env::consts::OS,
            "arch": std::env::consts::ARCH,
        },
        "repeats": options.repeats,
        "unit_costs": {"ida": costs[0].json(), "cvode": costs[1].json()},
        "runs": runs.iter().map(|r| run_json(r, cost_of(r.formulation))).collect::<Vec<_>>(),
        "targets": targets,
    });
    Ok((runs, costs, report))
}

/// The table `pdd bench` prints.
pub fn bench_text(runs: &[BenchRun], costs: &[UnitCosts; 2]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Unit costs (us)            residual   roots  Jacobian (DQ)  LU factor  back-solve  linear solver"
    );
    for (name, c) in [("ida", &costs[0]), ("cvode", &costs[1])] {
        let _ = writeln!(
            out,
            "  {name:<5} ({:>2} states)       {:>8.3} {:>7.3} {:>6.2} ({:>5.2}) {:>10.3} {:>11.3}  {}",
            c.n_states,
            c.residual_us,
            c.roots_us,
            c.jacobian_us,
            c.dq_jacobian_us,
            c.lu_factor_us,
            c.lu_solve_us,
            c.linear_solver
        );
        if c.linear_solver != LinearSolverKind::SundialsDense {
            let _ = writeln!(
                out,
                "{:>66.3} {:>11.3}  {} (for comparison)",
                c.sundials_lu_factor_us,
                c.sundials_lu_solve_us,
                LinearSolverKind::SundialsDense
            );
        }
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "run                      median    min   solve  peaks  record archive   steps  res.ev  jac  roots restarts"
    );
    let _ = writeln!(out, "                           (ms)   (ms)    (ms)   (ms)    (ms)    (ms)");
    let opt = |v: Option<f64>| v.map(|x| format!("{x:7.2}")).unwrap_or_else(|| "      -".into());
    for r in runs {
        let s = &r.metrics.stats;
        let _ = writeln!(
            out,
            "  {:<5} {:>5.0e} {:<7} {:>7.2} {:>6.2} {:>7.2} {:>6.2} {} {} {:>7} {:>7} {:>4} {:>6} {:>8}",
            r.formulation.name(),
            r.rtol,
            r.span,
            r.run.median_ms,
            r.run.min_ms,
            r.solve.median_ms,
            r.peak_location_ms,
            opt(r.recording_ms),
            opt(r.archive_ms),
            s.steps,
            s.fn_evals,
            s.jac_evals,
            s.root_fn_evals,
            r.metrics.reinits
        );
    }
    out
}
