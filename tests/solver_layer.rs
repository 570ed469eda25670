//! Behaviour of the safe solver layer beyond SUNDIALS' examples: error mapping, callback
//! failures and panics, failures that name the states with the largest local errors,
//! re-initialisation after a root, consistent initial conditions, constraints, forward
//! sensitivities against analytic ones, integrators on several threads, the one `Integrator`
//! interface over both methods, and per-step calls that allocate nothing. The two dense linear
//! solvers (SUNDIALS' and the Rust LU): the same factors to the bit, backward stability on well-
//! and ill-conditioned matrices, the recoverable flag of a singular matrix, no allocation in
//! setup and solve, and the Robertson examples on the Rust solver. The Rust vector and matrix
//! kernels: the runs of SUNDIALS' own, bit for bit.

mod common;

use common::counting_alloc::{allocations, CountingAllocator};
use common::robertson::{RobertsDae, RobertsOde};

use pddsim::solver::{
    AbsTol, CallbackError, Constraint, Cvode, DaeSystem, DenseLinearSystem, Ida, Integrator, Kernels, LinearSolverKind,
    Method, OdeSystem, Outcome, RootDirection, SolverError, SolverOptions, VariableKind,
};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// y' = -p y with a root at y = level.
struct Decay {
    p: f64,
    level: f64,
}

impl OdeSystem for Decay {
    fn rhs(&mut self, _t: f64, y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        yd[0] = -self.p * y[0];
        Ok(())
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        g[0] = y[0] - self.level;
        Ok(())
    }
    fn set_sens_params(&mut self, p: &[f64]) {
        self.p = p[0];
    }
}

fn opts(rtol: f64, atol: f64) -> SolverOptions {
    SolverOptions::new(rtol, AbsTol::Scalar(atol))
}

#[test]
fn too_much_work_maps_to_named_flag() {
    let mut o = opts(1e-10, 1e-12);
    o.max_steps = 5;
    let mut cv = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &o).unwrap();
    let err = cv.solve_to(100.0).unwrap_err();
    match &err {
        SolverError::Flag { name, flag, function, .. } => {
            assert_eq!(name, "CV_TOO_MUCH_WORK");
            assert_eq!(*flag, -1);
            assert_eq!(*function, "CVode");
        }
        other => panic!("expected a flag error, got {other:?}"),
    }
    let text = err.to_string();
    assert!(text.contains("CV_TOO_MUCH_WORK") && text.contains("max_steps"), "{text}");
}

#[test]
fn ill_input_carries_sundials_message() {
    // Output time equal to the initial time is CV_TOO_CLOSE with SUNDIALS' own message.
    let mut cv = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &opts(1e-6, 1e-9)).unwrap();
    let err = cv.solve_to(0.0).unwrap_err();
    match err {
        SolverError::Flag { name, sundials_message, .. } => {
            assert_eq!(name, "CV_TOO_CLOSE");
            assert!(sundials_message.is_some_and(|m| !m.is_empty()));
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn invalid_tolerances_are_rejected_before_sundials() {
    let o = SolverOptions::new(1e-6, AbsTol::Vector(vec![1e-9, 1e-9]));
    let err = Cvode::new(Decay { p: 1.0, level: 0.0 }, 0.0, &[1.0], &o).err().expect("must fail");
    assert!(err.to_string().contains("atol has 2 entries for 1 states"), "{err}");
    let err = Cvode::new(Decay { p: 1.0, level: 0.0 }, 0.0, &[1.0], &opts(f64::NAN, 1e-9)).err().expect("must fail");
    assert!(err.to_string().contains("rtol"), "{err}");
}

struct Panics;
impl OdeSystem for Panics {
    fn rhs(&mut self, t: f64, _y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        if t > 0.5 {
            panic!("model bug at t > 0.5");
        }
        yd[0] = 1.0;
        Ok(())
    }
}

#[test]
fn panic_in_callback_does_not_cross_ffi_and_is_reported() {
    let mut cv = Cvode::new(Panics, 0.0, &[0.0], &opts(1e-6, 1e-9)).unwrap();
    let err = cv.solve_to(1.0).unwrap_err();
    match &err {
        SolverError::Callback { message, .. } => {
            assert!(message.contains("panicked") && message.contains("model bug"), "{message}")
        }
        other => panic!("unexpected {other:?}"),
    }
    // The integrator is still usable for queries and drops cleanly.
    assert!(cv.t() <= 1.0);
}

struct FatalAt(f64);
impl OdeSystem for FatalAt {
    fn rhs(&mut self, t: f64, _y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        if t > self.0 {
            return Err(CallbackError::Fatal("gas mass became negative".into()));
        }
        yd[0] = 1.0;
        Ok(())
    }
}

#[test]
fn fatal_callback_error_is_returned_with_its_message() {
    let mut cv = Cvode::new(FatalAt(0.25), 0.0, &[0.0], &opts(1e-6, 1e-9)).unwrap();
    let err = cv.solve_to(1.0).unwrap_err();
    assert!(
        matches!(&err, SolverError::Callback { message, .. } if message.contains("gas mass became negative")),
        "{err:?}"
    );
}

/// Recoverable errors make SUNDIALS retry with smaller steps: y' = 1 rejected for large steps.
struct RejectsBigJumps {
    last_t: f64,
    rejections: usize,
}
impl OdeSystem for RejectsBigJumps {
    fn rhs(&mut self, t: f64, _y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        if t - self.last_t > 0.3 {
            self.rejections += 1;
            return Err(CallbackError::Recoverable("step too large for the model".into()));
        }
        self.last_t = self.last_t.max(t);
        yd[0] = 1.0;
        Ok(())
    }
}

#[test]
fn recoverable_error_shrinks_the_step_and_succeeds() {
    let system = RejectsBigJumps { last_t: 0.0, rejections: 0 };
    let mut cv = Cvode::new(system, 0.0, &[0.0], &opts(1e-8, 1e-10)).unwrap();
    cv.solve_to(2.0).unwrap();
    assert!((cv.state()[0] - 2.0).abs() < 1e-8, "{}", cv.state()[0]);
    // y' = 1 is exact at any step size, so only the rejections keep the steps below 0.3.
    let rejections = cv.system().rejections;
    assert!(rejections > 0, "no trial state was rejected: the test would not exercise the retry");
    assert!(cv.stats().last_step_s <= 0.3, "last step {} s", cv.stats().last_step_s);
}

#[test]
fn reinit_after_root_restarts_the_phase() {
    // Decay from 1 to 0.5 (t = ln 2), reset to 1 as an event would, then again to 0.5.
    let mut cv = Cvode::new(Decay { p: 1.0, level: 0.5 }, 0.0, &[1.0], &opts(1e-12, 1e-14)).unwrap();
    cv.set_roots(&[RootDirection::Falling]).unwrap();
    let mut roots = Vec::new();
    while roots.len() < 3 {
        match cv.solve_to(10.0).unwrap() {
            Outcome::Root(info) => {
                assert_eq!(info, vec![-1]);
                roots.push(cv.t());
                let t = cv.t();
                cv.reinit(t, &[1.0], None).unwrap();
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    let ln2 = std::f64::consts::LN_2;
    for (k, t) in roots.iter().enumerate() {
        assert!((t - (k as f64 + 1.0) * ln2).abs() < 1e-9, "root {k} at {t}");
    }
    assert_eq!(cv.roots_found(), 3);
}

#[test]
fn root_direction_filters_crossings() {
    // y = cos t crosses 0 falling at pi/2 and rising at 3 pi/2; ask only for rising.
    struct Osc;
    impl OdeSystem for Osc {
        fn rhs(&mut self, _t: f64, y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
            yd[0] = y[1];
            yd[1] = -y[0];
            Ok(())
        }
        fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
            g[0] = y[0];
            Ok(())
        }
    }
    let mut cv = Cvode::new(Osc, 0.0, &[1.0, 0.0], &opts(1e-10, 1e-12)).unwrap();
    cv.set_roots(&[RootDirection::Rising]).unwrap();
    match cv.solve_to(6.0).unwrap() {
        Outcome::Root(info) => assert_eq!(info, vec![1]),
        other => panic!("{other:?}"),
    }
    assert!((cv.t() - 1.5 * std::f64::consts::PI).abs() < 1e-8, "{}", cv.t());
}

#[test]
fn stop_time_is_honoured_exactly() {
    let mut cv = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &opts(1e-10, 1e-12)).unwrap();
    cv.set_stop_time(0.7).unwrap();
    assert_eq!(cv.solve_to(5.0).unwrap(), Outcome::StopTime);
    assert_eq!(cv.t(), 0.7);
    // Global error exceeds the local tolerance by an order of magnitude over 0.7 s.
    assert!((cv.state()[0] - (-0.7f64).exp()).abs() < 1e-8);
}

#[test]
fn cvodes_sensitivity_matches_analytic() {
    // y = exp(-p t): dy/dp = -t exp(-p t).
    let p = 2.0;
    // Difference-quotient sensitivities carry an error near sqrt(rtol): rtol 1e-8 proves 1e-6.
    let mut cv = Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &opts(1e-8, 1e-12)).unwrap();
    cv.enable_sensitivities(&[p], &[p], &[vec![0.0]], None).unwrap();
    assert_eq!(cv.sensitivity_count(), 1);
    let mut s = [0.0];
    for &t in &[0.5, 1.0, 3.0] {
        cv.solve_to(t).unwrap();
        cv.sensitivities_into(0, &mut s).unwrap();
        let exact = -t * (-p * t).exp();
        assert!((s[0] - exact).abs() <= 1e-6 * exact.abs(), "t = {t}: {} vs {exact}", s[0]);
    }
    assert!(matches!(cv.sensitivities_into(1, &mut s), Err(SolverError::InvalidInput(_))));
    assert!(matches!(cv.sensitivities_into(0, &mut [0.0; 2]), Err(SolverError::InvalidInput(_))));
}

/// y1' = -p y1, 0 = y2 - y1^2: a semi-explicit index-1 DAE.
struct DecaySquare {
    p: f64,
}
impl DaeSystem for DecaySquare {
    fn residual(&mut self, _t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        r[0] = yp[0] + self.p * y[0];
        r[1] = y[1] - y[0] * y[0];
        Ok(())
    }
    fn roots(&mut self, _t: f64, y: &[f64], _yp: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        g[0] = y[1] - 0.25;
        Ok(())
    }
    fn set_sens_params(&mut self, p: &[f64]) {
        self.p = p[0];
    }
}

fn dae(p: f64, y2_guess: f64, rtol: f64) -> Ida<DecaySquare> {
    let mut ida = Ida::new(DecaySquare { p }, 0.0, &[1.0, y2_guess], &[0.0, 0.0], &opts(rtol, 1e-12)).unwrap();
    ida.set_variable_kinds(&[VariableKind::Differential, VariableKind::Algebraic]).unwrap();
    ida
}

#[test]
fn ida_make_consistent_repairs_an_inconsistent_start() {
    let mut ida = dae(2.0, 7.0, 1e-10);
    ida.make_consistent(0.01).unwrap();
    assert!((ida.state()[1] - 1.0).abs() < 1e-10, "algebraic state {}", ida.state()[1]);
    let yp = ida.state_derivative().expect("IDA carries y'");
    assert!((yp[0] + 2.0).abs() < 1e-8, "derivative {}", yp[0]);
}

#[test]
fn ida_root_and_reinit() {
    // y2 = exp(-2 p t) reaches 0.25 at t = ln 2 / p.
    let mut ida = dae(1.0, 1.0, 1e-10);
    ida.make_consistent(0.01).unwrap();
    ida.set_roots(&[RootDirection::Falling]).unwrap();
    assert!(matches!(ida.solve_to(5.0).unwrap(), Outcome::Root(ref v) if v == &vec![-1]));
    assert!((ida.t() - std::f64::consts::LN_2).abs() < 1e-8, "{}", ida.t());
    // Re-initialise with an inconsistent algebraic state: make_consistent repairs it.
    let t = ida.t();
    assert!(matches!(ida.reinit(t, &[1.0, 0.0], None), Err(SolverError::InvalidInput(m)) if m.contains("y'0")));
    ida.reinit(t, &[1.0, 0.0], Some(&[0.0, 0.0])).unwrap();
    ida.make_consistent(t + 0.01).unwrap();
    assert!((ida.state()[1] - 1.0).abs() < 1e-10);
    assert!(matches!(ida.solve_to(5.0).unwrap(), Outcome::Root(_)));
    assert!((ida.t() - 2.0 * std::f64::consts::LN_2).abs() < 1e-7, "{}", ida.t());
}

#[test]
fn idas_sensitivity_matches_analytic() {
    let p = 1.5;
    let mut ida = dae(p, 1.0, 1e-8);
    // Consistent initial sensitivities: s1' = -p s1 - y1 = -1, s2 = 2 y1 s1 = 0.
    ida.enable_sensitivities(&[p], &[p], &[vec![0.0, 0.0]], Some(&[vec![-1.0, -2.0]])).unwrap();
    ida.make_consistent(0.01).unwrap();
    let mut s = [0.0; 2];
    for &t in &[0.5, 1.0, 2.0] {
        ida.solve_to(t).unwrap();
        ida.sensitivities_into(0, &mut s).unwrap();
        let [s1, s2] = s;
        let e1 = -t * (-p * t).exp();
        let e2 = -2.0 * t * (-2.0 * p * t).exp();
        assert!((s1 - e1).abs() <= 1e-6 * e1.abs(), "t = {t}: dy1/dp {s1} vs {e1}");
        assert!((s2 - e2).abs() <= 1e-6 * e2.abs(), "t = {t}: dy2/dp {s2} vs {e2}");
    }
}

#[test]
fn ida_non_negative_constraint_stops_the_state_at_its_bound() {
    // y' = -1 from y = 1 with y >= 0 imposed: the solution would go negative past t = 1. IDA
    // shrinks its steps to honour the constraint until it runs out of steps at the bound,
    // and the state it returns is not negative beyond the absolute tolerance.
    struct Drain;
    impl DaeSystem for Drain {
        fn residual(&mut self, _t: f64, _y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
            r[0] = yp[0] + 1.0;
            Ok(())
        }
    }
    let atol = 1e-10;
    let mut ida = Ida::new(Drain, 0.0, &[1.0], &[-1.0], &opts(1e-8, atol)).unwrap();
    ida.set_constraints(&[Constraint::NonNegative]).unwrap();
    ida.solve_to(0.5).unwrap();
    assert!((ida.state()[0] - 0.5).abs() < 1e-8);
    match ida.solve_to(2.0) {
        Err(SolverError::Flag { name, function, t_s, .. }) => {
            assert_eq!((name.as_str(), function), ("IDA_TOO_MUCH_WORK", "IDASolve"));
            assert!((t_s - 1.0).abs() < 1e-6, "stopped at t = {t_s}");
        }
        other => panic!("expected IDA_TOO_MUCH_WORK at the bound, got {other:?}"),
    }
    assert!((ida.t() - 1.0).abs() < 1e-6, "t = {}", ida.t());
    assert!(ida.state()[0] >= -atol && ida.state()[0] < 1e-6, "state at the bound {}", ida.state()[0]);
}

/// Samples y[0] at each output time through the one interface both methods implement.
fn sample<I: Integrator>(mut integrator: I, t_out: &[f64]) -> Vec<(f64, f64)> {
    t_out
        .iter()
        .map(|&t| {
            assert_eq!(integrator.solve_to(t).unwrap(), Outcome::Reached);
            (integrator.t(), integrator.state()[0])
        })
        .collect()
}

/// y' = -p y on CVODE or, as y1' = -p y1, 0 = y2 - y1^2, on IDA: both have y1 = exp(-p t).
fn decay_to(method: Method, p: f64, t_out: &[f64]) -> Vec<(f64, f64)> {
    let o = opts(1e-10, 1e-12);
    match method {
        Method::Cvode => sample(Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &o).unwrap(), t_out),
        Method::Ida => sample(Ida::new(DecaySquare { p }, 0.0, &[1.0, 1.0], &[-p, -2.0 * p], &o).unwrap(), t_out),
    }
}

#[test]
fn integrators_on_concurrent_threads_each_match_their_own_solution() {
    // Eight integrators, CVODE and IDA, each with its own rate and its own SUNContext, run at
    // the same time (the barrier releases them together); each must match exp(-p t) for its
    // own p, which a shared or crossed context would break.
    let rates = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0];
    let t_out: Vec<f64> = (1..=40).map(|k| 0.05 * k as f64).collect();
    let barrier = std::sync::Barrier::new(rates.len());
    type Samples = Vec<(f64, f64)>;
    let results: Vec<(Method, f64, Samples)> = std::thread::scope(|scope| {
        let handles: Vec<_> = rates
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                let (barrier, t_out) = (&barrier, &t_out);
                let method = if k % 2 == 0 { Method::Cvode } else { Method::Ida };
                scope.spawn(move || {
                    barrier.wait();
                    (method, p, decay_to(method, p, t_out))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("integrator thread panicked")).collect()
    });
    assert_eq!(results.len(), rates.len());
    for (method, p, values) in results {
        assert_eq!(values.len(), t_out.len());
        for ((t, y), t_asked) in values.into_iter().zip(&t_out) {
            assert_eq!(t, *t_asked);
            let exact = (-p * t).exp();
            // The global error of rtol 1e-10 over 2 s reaches 1e-8 relative (measured); a crossed
            // rate would be off by 10 % or more.
            assert!((y - exact).abs() <= 1e-7 * exact, "{method} p = {p}, t = {t}: {y} vs {exact}");
        }
    }
}

#[test]
fn sundials_version_is_debians_6() {
    let version = pddsim::solver::sundials_version();
    assert!(version.starts_with("6."), "{version}");
}

/// A model that rejects every trial state past t = 0.5 as outside its range.
struct WallAt(f64);
impl OdeSystem for WallAt {
    fn rhs(&mut self, t: f64, _y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        if t > self.0 {
            return Err(CallbackError::Recoverable("no free volume left in the gas generator".into()));
        }
        yd[0] = 1.0;
        Ok(())
    }
}

#[test]
fn a_failure_after_rejected_trial_states_names_the_physical_reason() {
    let mut cv = Cvode::new(WallAt(0.5), 0.0, &[0.0], &opts(1e-8, 1e-10)).unwrap();
    let err = cv.solve_to(1.0).unwrap_err();
    match &err {
        SolverError::Flag { model_note, .. } => {
            assert!(model_note.as_deref().is_some_and(|m| m.contains("no free volume")), "{err}")
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(err.to_string().contains("last rejected trial state"), "{err}");
}

/// y0' = -y0 decays; y1' = y1^2 runs away to infinity at t = 1 (y1 = 1 / (1 - t)); y2' = 0.
struct Runaway;
const RUNAWAY_NAMES: [&str; 3] = ["decaying", "runaway", "constant"];

impl OdeSystem for Runaway {
    fn rhs(&mut self, _t: f64, y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        yd[0] = -y[0];
        yd[1] = y[1] * y[1];
        yd[2] = 0.0;
        Ok(())
    }
    fn state_name(&self, i: usize) -> Option<&str> {
        RUNAWAY_NAMES.get(i).copied()
    }
}

impl DaeSystem for Runaway {
    fn residual(&mut self, _t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        r[0] = yp[0] + y[0];
        r[1] = yp[1] - y[1] * y[1];
        r[2] = yp[2];
        Ok(())
    }
    fn state_name(&self, i: usize) -> Option<&str> {
        RUNAWAY_NAMES.get(i).copied()
    }
}

/// The failure is `expected_flag` and names the runaway state first, with its value.
fn assert_names_the_runaway(err: &SolverError, expected_flag: &str, state: &[f64]) {
    let SolverError::Flag { name, largest_local_errors, .. } = err else {
        panic!("expected a flag error, got {err:?}");
    };
    assert_eq!(name, expected_flag);
    let first = largest_local_errors.first().unwrap_or_else(|| panic!("no state named: {err:?}"));
    assert_eq!((first.index, first.name.as_deref()), (1, Some("runaway")), "{err:?}");
    assert_eq!(first.value, state[1]);
    assert!(first.value > 1e3, "the runaway state has not run away: {}", first.value);
    assert!(first.weighted_error.is_finite() && first.weighted_error > 0.0);
    // Sorted, largest first, and the exactly integrated constant state carries no error.
    assert!(largest_local_errors.windows(2).all(|w| w[0].weighted_error >= w[1].weighted_error), "{err:?}");
    assert!(largest_local_errors.iter().all(|e| e.index != 2), "{err:?}");
    let text = err.to_string();
    assert!(text.contains("largest weighted local errors: runaway (y[1] = "), "{text}");
}

#[test]
fn a_failure_names_the_state_that_blows_up() {
    let o = opts(1e-8, 1e-10);
    let mut cv = Cvode::new(Runaway, 0.0, &[1.0, 1.0, 1.0], &o).unwrap();
    let err = cv.solve_to(2.0).unwrap_err();
    assert_names_the_runaway(&err, "CV_TOO_MUCH_WORK", cv.state());
    let mut ida = Ida::new(Runaway, 0.0, &[1.0, 1.0, 1.0], &[-1.0, 1.0, 0.0], &o).unwrap();
    let err = ida.solve_to(2.0).unwrap_err();
    assert_names_the_runaway(&err, "IDA_TOO_MUCH_WORK", ida.state());
}

#[test]
fn other_failures_name_no_states() {
    // CV_TOO_CLOSE says nothing about local errors: none are reported.
    let mut cv = Cvode::new(Runaway, 0.0, &[1.0, 1.0, 1.0], &opts(1e-8, 1e-10)).unwrap();
    match cv.solve_to(0.0).unwrap_err() {
        SolverError::Flag { name, largest_local_errors, .. } => {
            assert_eq!(name, "CV_TOO_CLOSE");
            assert!(largest_local_errors.is_empty(), "{largest_local_errors:?}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn a_second_enable_sensitivities_restarts_them_with_the_new_parameters() {
    // CVODE: y' = -p y. Run with p1 to t = 1, restart the state at y = 1 and turn the
    // sensitivities on again with p2: afterwards y = exp(-p2 s) and dy/dp = -s exp(-p2 s) with
    // s = t - 1, which holds only if SUNDIALS re-initialised the sensitivities and reads the
    // new parameter value.
    let (p1, p2) = (2.0, 0.7);
    let mut cv = Cvode::new(Decay { p: p1, level: -1.0 }, 0.0, &[1.0], &opts(1e-8, 1e-12)).unwrap();
    cv.enable_sensitivities(&[p1], &[p1], &[vec![0.0]], None).unwrap();
    cv.solve_to(1.0).unwrap();
    cv.reinit(1.0, &[1.0], None).unwrap();
    cv.enable_sensitivities(&[p2], &[p2], &[vec![0.0]], None).unwrap();
    assert_eq!(cv.system().p, p2);
    let mut s = [0.0];
    for &t in &[1.5, 2.0, 4.0] {
        cv.solve_to(t).unwrap();
        let tau = t - 1.0;
        let y_exact = (-p2 * tau).exp();
        assert!((cv.state()[0] - y_exact).abs() <= 1e-7 * y_exact, "t = {t}: y {}", cv.state()[0]);
        cv.sensitivities_into(0, &mut s).unwrap();
        let s_exact = -tau * y_exact;
        assert!((s[0] - s_exact).abs() <= 1e-6 * s_exact.abs(), "t = {t}: dy/dp {} vs {s_exact}", s[0]);
    }

    // IDA: y1' = -p y1, 0 = y2 - y1^2 restarted at y = (1, 1) with its consistent sensitivity
    // derivatives (s1' = -y1, s2' = -2 y1^2 at s = 0).
    let mut ida = dae(p1, 1.0, 1e-8);
    ida.enable_sensitivities(&[p1], &[p1], &[vec![0.0, 0.0]], Some(&[vec![-1.0, -2.0]])).unwrap();
    ida.make_consistent(0.01).unwrap();
    ida.solve_to(1.0).unwrap();
    ida.reinit(1.0, &[1.0, 1.0], Some(&[-p2, -2.0 * p2])).unwrap();
    ida.enable_sensitivities(&[p2], &[p2], &[vec![0.0, 0.0]], Some(&[vec![-1.0, -2.0]])).unwrap();
    let mut s = [0.0; 2];
    for &t in &[1.5, 2.0, 3.0] {
        ida.solve_to(t).unwrap();
        let tau = t - 1.0;
        ida.sensitivities_into(0, &mut s).unwrap();
        let e1 = -tau * (-p2 * tau).exp();
        let e2 = -2.0 * tau * (-2.0 * p2 * tau).exp();
        assert!((s[0] - e1).abs() <= 1e-6 * e1.abs(), "t = {t}: dy1/dp {} vs {e1}", s[0]);
        assert!((s[1] - e2).abs() <= 1e-6 * e2.abs(), "t = {t}: dy2/dp {} vs {e2}", s[1]);
    }
}

#[test]
fn a_second_enable_sensitivities_with_another_count_is_a_named_error() {
    let p = 2.0;
    let mut cv = Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &opts(1e-8, 1e-12)).unwrap();
    cv.enable_sensitivities(&[p], &[p], &[vec![0.0]], None).unwrap();
    let err = cv.enable_sensitivities(&[p, 1.0], &[p, 1.0], &[vec![0.0], vec![0.0]], None).unwrap_err();
    assert_eq!(err, SolverError::SensitivityCount { integrator: Method::Cvode, enabled: 1, requested: 2 });
    assert!(err.to_string().contains("on for 1 parameters"), "{err}");
    // The first set stays in force.
    assert_eq!(cv.sensitivity_count(), 1);
    cv.solve_to(1.0).unwrap();
    let mut s = [0.0];
    cv.sensitivities_into(0, &mut s).unwrap();
    let exact = -(-p).exp();
    assert!((s[0] - exact).abs() <= 1e-6 * exact.abs(), "{} vs {exact}", s[0]);

    let mut ida = dae(p, 1.0, 1e-8);
    let (ys0, yps0) = (vec![vec![0.0, 0.0]; 2], vec![vec![-1.0, -2.0]; 2]);
    ida.enable_sensitivities(&[p], &[p], &ys0[..1], Some(&yps0[..1])).unwrap();
    let err = ida.enable_sensitivities(&[p, 1.0], &[p, 1.0], &ys0, Some(&yps0)).unwrap_err();
    assert_eq!(err, SolverError::SensitivityCount { integrator: Method::Ida, enabled: 1, requested: 2 });
    // IDA needs the derivatives of the sensitivities.
    let err = ida.enable_sensitivities(&[p], &[p], &ys0[..1], None).unwrap_err();
    assert!(matches!(&err, SolverError::InvalidInput(m) if m.contains("yps0")), "{err}");
}

#[test]
fn max_order_and_options_reach_sundials() {
    let mut cv = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &opts(1e-6, 1e-9)).unwrap();
    cv.set_max_order(2).unwrap();
    cv.solve_to(1.0).unwrap();
    assert!(cv.stats().last_order <= 2, "order {}", cv.stats().last_order);
    match cv.set_max_order(0).unwrap_err() {
        SolverError::Flag { name, function, .. } => {
            assert_eq!((name.as_str(), function), ("CV_ILL_INPUT", "CVodeSetMaxOrd"))
        }
        other => panic!("unexpected {other:?}"),
    }
    // SUNDIALS takes new tolerances only before the first step after creation or reinit
    // (CVodeSStolerances clears what CVode's initial setup prepared): refused in between.
    let mut o = opts(1e-10, 1e-12);
    o.max_steps = 3;
    let refused = cv.set_options(&o).unwrap_err();
    assert!(matches!(&refused, SolverError::InvalidInput(m) if m.contains("reinit")), "{refused}");
    let (t, y) = (cv.t(), cv.state()[0]);
    cv.reinit(t, &[y], None).unwrap();
    cv.set_options(&o).unwrap();
    assert!(matches!(cv.solve_to(100.0), Err(SolverError::Flag { name, .. }) if name == "CV_TOO_MUCH_WORK"));
    o.atol = AbsTol::Vector(vec![1e-12; 2]);
    assert!(matches!(cv.set_options(&o), Err(SolverError::InvalidInput(m)) if m.contains("atol has 2 entries")));
}

#[test]
fn interpolation_matches_the_solution_and_checks_its_output_length() {
    let p = 1.3;
    let mut cv = Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &opts(1e-10, 1e-12)).unwrap();
    let mut ida = dae(p, 1.0, 1e-10);
    ida.make_consistent(0.01).unwrap();
    let (mut x, mut dx, mut y, mut dy) = ([0.0], [0.0], [0.0; 2], [0.0; 2]);
    while cv.t() < 1.0 {
        cv.step(1.0).unwrap();
        let t = cv.t() - 0.5 * cv.stats().last_step_s;
        cv.interpolate_into(t, 0, &mut x).unwrap();
        cv.interpolate_into(t, 1, &mut dx).unwrap();
        let exact = (-p * t).exp();
        assert!((x[0] - exact).abs() <= 1e-8 * exact, "t = {t}: {} vs {exact}", x[0]);
        // The derivative of the interpolant is one order less accurate (first steps: order 1).
        assert!((dx[0] + p * exact).abs() <= 1e-4 * p * exact, "t = {t}: {} vs {}", dx[0], -p * exact);
    }
    while ida.t() < 1.0 {
        ida.step(1.0).unwrap();
        let t = ida.t() - 0.5 * ida.stats().last_step_s;
        ida.interpolate_into(t, 0, &mut y).unwrap();
        ida.interpolate_into(t, 1, &mut dy).unwrap();
        let exact = (-p * t).exp();
        assert!((y[0] - exact).abs() <= 1e-8 * exact && (y[1] - exact * exact).abs() <= 1e-8 * exact, "t = {t}: {y:?}");
        assert!((dy[0] + p * exact).abs() <= 1e-4 * p * exact, "t = {t}: {dy:?}");
    }
    assert!(matches!(cv.interpolate_into(0.5, 0, &mut y), Err(SolverError::InvalidInput(_))));
    // Before the last step (IDAGetDky checks only that side: it extrapolates forwards).
    let before_last_step = ida.interpolate_into(ida.t() - 0.5, 0, &mut y);
    assert!(
        matches!(&before_last_step, Err(SolverError::Flag { name, function: "IDAGetDky", .. }) if name == "IDA_BAD_T"),
        "{before_last_step:?}"
    );
}

#[test]
fn per_step_calls_allocate_nothing() {
    let p = 2.0;
    let mut cv = Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &opts(1e-10, 1e-12)).unwrap();
    cv.enable_sensitivities(&[p], &[p], &[vec![0.0]], None).unwrap();
    let mut ida = dae(p, 1.0, 1e-10);
    ida.make_consistent(0.01).unwrap();
    let (mut x, mut s, mut y) = ([0.0], [0.0], [0.0; 2]);
    let before = allocations();
    let mut checksum = 0.0;
    for _ in 0..200 {
        assert_eq!(cv.step(10.0).unwrap(), Outcome::Step);
        let t = cv.t();
        cv.interpolate_into(t, 1, &mut x).unwrap();
        cv.sensitivities_into(0, &mut s).unwrap();
        checksum += cv.state()[0] + x[0] + s[0] + cv.stats().steps as f64;
        assert_eq!(ida.step(10.0).unwrap(), Outcome::Step);
        let t = ida.t();
        ida.interpolate_into(t, 0, &mut y).unwrap();
        checksum += ida.state()[1] + ida.state_derivative().map_or(0.0, |d| d[0]) + y[0] + ida.stats().steps as f64;
    }
    let allocated = allocations() - before;
    assert!(checksum.is_finite());
    assert_eq!(allocated, 0, "{allocated} heap allocations in 400 steps");
}

#[test]
fn every_unsafe_block_in_the_solver_layer_says_why_it_is_sound() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/solver");
    let mut blocks = 0;
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("src/solver is readable") {
        let path = entry.expect("directory entry").path();
        let text = std::fs::read_to_string(&path).expect("source file is readable");
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if !(code.contains("unsafe {") || code.trim_start().starts_with("unsafe impl")) {
                continue;
            }
            blocks += 1;
            // The SAFETY comment sits on the line or right above the statement that opens the
            // block (a statement may span lines: walk up through its continuation lines).
            let mut justified = line.contains("SAFETY");
            for above in lines[..i].iter().rev().take(12) {
                let t = above.trim();
                if justified {
                    break;
                }
                if t.starts_with("//") {
                    justified = t.contains("SAFETY");
                    continue;
                }
                if t.is_empty() || t.ends_with(';') || t.ends_with('{') || t.ends_with('}') || t.ends_with(',') {
                    break;
                }
            }
            if !justified {
                missing.push(format!("{}:{}: {}", path.display(), i + 1, line.trim()));
            }
        }
    }
    assert!(blocks > 30, "found only {blocks} unsafe blocks: the scan is broken");
    assert!(missing.is_empty(), "unsafe without a SAFETY comment:\n{}", missing.join("\n"));
}

#[test]
fn options_after_ida_calc_ic_are_refused_until_reinit() {
    // IDACalcIC runs IDA's initial setup as the first step does; new tolerances after it
    // would leave IDASolve without its error-weight data.
    let mut ida = dae(2.0, 7.0, 1e-10);
    ida.make_consistent(0.01).unwrap();
    let refused = ida.set_options(&opts(1e-8, 1e-10)).unwrap_err();
    assert!(
        matches!(&refused, SolverError::InvalidInput(m) if m.starts_with("IDAS") && m.contains("reinit")),
        "{refused}"
    );
    // Root functions may still be installed before the first step.
    ida.set_roots(&[RootDirection::Falling]).unwrap();
    assert!(matches!(ida.solve_to(5.0).unwrap(), Outcome::Root(_)));
    assert!(matches!(ida.set_roots(&[]), Err(SolverError::InvalidInput(_))));
    let (t, y) = (ida.t(), [1.0, 1.0]);
    ida.reinit(t, &y, Some(&[-2.0, -4.0])).unwrap();
    ida.set_options(&opts(1e-8, 1e-10)).unwrap();
    ida.set_roots(&[]).unwrap();
    assert_eq!(ida.solve_to(t + 1.0).unwrap(), Outcome::Reached);
    let exact = (-2.0f64).exp();
    assert!((ida.state()[0] - exact).abs() < 1e-6, "{}", ida.state()[0]);
}

/// splitmix64: a reproducible stream of test values without a random-number crate.
struct Stream(u64);

impl Stream {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn uniform(&mut self) -> f64 {
        2.0 * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64) - 1.0
    }
}

/// A random n x n orthogonal matrix (Q of the QR factorisation of a random matrix).
fn orthogonal(n: usize, stream: &mut Stream) -> nalgebra::DMatrix<f64> {
    nalgebra::DMatrix::from_fn(n, n, |_, _| stream.uniform()).qr().q()
}

/// Column-major test matrices, named: random dense and sparse ones at the model's sizes and
/// others, and ill-conditioned ones (U diag(s) V^T with s from 1 down to 1e-12, and Hilbert).
fn test_matrices() -> Vec<(String, usize, Vec<f64>)> {
    let mut stream = Stream(20_240_611);
    let mut out = Vec::new();
    for n in [1, 2, 3, 7, 23, 27, 40] {
        let dense: Vec<f64> = (0..n * n).map(|_| stream.uniform()).collect();
        out.push((format!("random dense {n}x{n}"), n, dense));
        // Mostly zeros, as in the model's Newton matrix, with a full diagonal so it is regular.
        let sparse: Vec<f64> = (0..n * n)
            .map(|k| {
                let v = stream.uniform();
                if k % (n + 1) == 0 {
                    1.0 + v.abs()
                } else if v.abs() < 0.25 {
                    4.0 * v
                } else {
                    0.0
                }
            })
            .collect();
        out.push((format!("random sparse {n}x{n}"), n, sparse));
    }
    for n in [10, 27] {
        let (u, v) = (orthogonal(n, &mut stream), orthogonal(n, &mut stream));
        let s = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| {
            10f64.powf(-12.0 * i as f64 / (n - 1) as f64)
        }));
        let a = u * s * v.transpose();
        out.push((format!("condition 1e12 {n}x{n}"), n, a.as_slice().to_vec()));
    }
    let hilbert: Vec<f64> = (0..100).map(|k| 1.0 / ((k / 10 + k % 10 + 1) as f64)).collect();
    out.push(("Hilbert 10x10 (condition 1.6e13)".into(), 10, hilbert));
    out
}

fn solve_with(kind: LinearSolverKind, n: usize, a: &[f64], b: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut system = DenseLinearSystem::new(kind, n).unwrap();
    system.factor(a).unwrap_or_else(|e| panic!("{kind}: {e}"));
    let mut x = vec![0.0; n];
    system.solve(b, &mut x).unwrap();
    (system.factors().to_vec(), x)
}

#[test]
fn the_rust_lu_gives_sundials_factors_and_solutions_to_the_bit() {
    // dense_lu.rs performs SUNDIALS' operations on the same operands in the same order (no
    // fused multiply-add on either side): any difference at all is a change of algorithm.
    for (name, n, a) in test_matrices() {
        let b: Vec<f64> = (0..n).map(|i| 1.0 + (i as f64).sin()).collect();
        let (lu_c, x_c) = solve_with(LinearSolverKind::SundialsDense, n, &a, &b);
        let (lu_r, x_r) = solve_with(LinearSolverKind::Dense, n, &a, &b);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&lu_r), bits(&lu_c), "{name}: factors differ");
        assert_eq!(bits(&x_r), bits(&x_c), "{name}: solutions differ");
    }
}

#[test]
fn both_dense_solvers_are_backward_stable_on_well_and_ill_conditioned_matrices() {
    // Partial pivoting is backward stable (Higham, Accuracy and Stability of Numerical
    // Algorithms, 2nd ed., Thm 9.4): the computed x solves (A + dA) x = b with
    // |dA| <= gamma(3n) |L| |U|, gamma(k) = k u / (1 - k u), u = 2^-53, whatever the condition of
    // A. With the residual itself evaluated in floating point (another gamma(n + 1) (|A| |x| + |b|)),
    // ||b - A x|| / (||A|| ||x||) <= gamma(3n) rho + gamma(n + 1) (1 + ||b|| / (||A|| ||x||)) in the
    // infinity norm, with rho = || |L| |U| || / ||A||, computed from the factors. A wrong factor
    // or solve leaves a residual of the order of ||b||, many orders above the bound.
    let u = f64::EPSILON / 2.0;
    let gamma = |k: usize| k as f64 * u / (1.0 - k as f64 * u);
    let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for kind in [LinearSolverKind::SundialsDense, LinearSolverKind::Dense] {
        for (name, n, a) in test_matrices() {
            let x_true: Vec<f64> = (0..n).map(|i| 1.0 - 0.5 * (i % 3) as f64).collect();
            let mut b = vec![0.0; n];
            for (col, &xj) in a.chunks_exact(n).zip(&x_true) {
                for (bi, &aij) in b.iter_mut().zip(col) {
                    *bi += aij * xj;
                }
            }
            let (lu, x) = solve_with(kind, n, &a, &b);
            let mut r = b.clone();
            for (col, &xj) in a.chunks_exact(n).zip(&x) {
                for (ri, &aij) in r.iter_mut().zip(col) {
                    *ri -= aij * xj;
                }
            }
            // ||A||, and || |L| |U| || (L unit lower, U upper, both in `lu`), as max row sums.
            let row_sums = |entry: &dyn Fn(usize, usize) -> f64| {
                (0..n).map(|i| (0..n).map(|j| entry(i, j)).sum::<f64>()).fold(0.0, f64::max)
            };
            let a_norm = row_sums(&|i, j| a[j * n + i].abs());
            let l = |i: usize, k: usize| {
                if i == k {
                    1.0
                } else if i > k {
                    lu[k * n + i].abs()
                } else {
                    0.0
                }
            };
            let u_ = |k: usize, j: usize| if k <= j { lu[j * n + k].abs() } else { 0.0 };
            let lu_norm = row_sums(&|i, j| (0..n).map(|k| l(i, k) * u_(k, j)).sum());
            let rho = lu_norm / a_norm;
            let scale = a_norm * norm(&x);
            let eta = norm(&r) / scale;
            let bound = gamma(3 * n) * rho + gamma(n + 1) * (1.0 + norm(&b) / scale);
            assert!(
                eta <= bound,
                "{kind}, {name}: relative residual {eta:.3e} above the bound {bound:.3e} (rho {rho:.2})"
            );
            // Partial pivoting keeps the multipliers at most 1 and, on these matrices, the growth
            // small: rho far from its worst case 2^(n-1).
            assert!(rho <= n as f64, "{kind}, {name}: growth rho = {rho}");
        }
    }
}

#[test]
fn a_singular_matrix_is_the_recoverable_lufact_fail_with_the_column_of_the_zero_pivot() {
    // [[1, 2], [2, 4]]: after the row swap the multiplier is 0.5 and the second pivot
    // 2 - 4 * 0.5 = 0 exactly. A zero column 2 of a 4 x 4 matrix: the third pivot is zero.
    let mut zero_column: Vec<f64> = (0..16).map(|k| if k % 5 == 0 { 3.0 } else { 1.0 }).collect();
    zero_column[8..12].fill(0.0);
    for kind in [LinearSolverKind::SundialsDense, LinearSolverKind::Dense] {
        for (n, a, column) in [(2, vec![1.0, 2.0, 2.0, 4.0], 2), (4, zero_column.clone(), 3)] {
            let mut system = DenseLinearSystem::new(kind, n).unwrap();
            let err = system.factor(&a).unwrap_err();
            match &err {
                SolverError::LinearSolver { solver, function, flag, last_flag } => {
                    assert_eq!((*solver, *function), (kind, "SUNLinSolSetup"));
                    // Positive: CVODE and IDA retry with a new Jacobian or a smaller step.
                    assert_eq!(*flag, 808, "{err}");
                    assert_eq!(*last_flag, column, "{err}");
                }
                other => panic!("{kind}: expected SUNLS_LUFACT_FAIL, got {other:?}"),
            }
            assert!(err.to_string().contains("SUNLS_LUFACT_FAIL") && err.to_string().contains("singular"), "{err}");
            // No solve with the half-finished factors; a regular matrix factors again.
            let mut x = vec![0.0; n];
            assert!(matches!(system.solve(&vec![1.0; n], &mut x), Err(SolverError::InvalidInput(_))));
            let identity: Vec<f64> = (0..n * n).map(|k| if k % (n + 1) == 0 { 1.0 } else { 0.0 }).collect();
            system.factor(&identity).unwrap();
            system.solve(&vec![2.0; n], &mut x).unwrap();
            assert_eq!(x, vec![2.0; n]);
        }
    }
}

#[test]
fn linear_systems_refuse_mismatched_sizes() {
    assert!(matches!(DenseLinearSystem::new(LinearSolverKind::Dense, 0), Err(SolverError::InvalidInput(_))));
    let mut system = DenseLinearSystem::new(LinearSolverKind::Dense, 3).unwrap();
    assert!(matches!(system.factor(&[1.0; 8]), Err(SolverError::InvalidInput(m)) if m.contains("8 values")));
    system.factor(&[2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0]).unwrap();
    let mut x = [0.0; 2];
    assert!(matches!(system.solve(&[1.0; 3], &mut x), Err(SolverError::InvalidInput(_))));
}

/// y0' = -y0 with y1 algebraic but absent from every equation: the Newton matrix has a zero
/// column at every step.
struct SingularNewtonMatrix;
impl DaeSystem for SingularNewtonMatrix {
    fn residual(&mut self, t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        r[0] = yp[0] + y[0];
        r[1] = y[0] - (-t).exp();
        Ok(())
    }
}

#[test]
fn a_singular_newton_matrix_makes_ida_retry_with_either_solver() {
    // A recoverable setup failure makes IDA retry with smaller steps until it gives up on the
    // corrector (IDA_CONV_FAIL) or, in IDACalcIC, on recovering (IDA_NO_RECOVERY); an
    // unrecoverable flag would stop it at once with IDA_LSETUP_FAIL.
    for kind in [LinearSolverKind::SundialsDense, LinearSolverKind::Dense] {
        let mut o = opts(1e-6, 1e-9);
        o.linear_solver = kind;
        let new = || {
            let mut ida = Ida::new(SingularNewtonMatrix, 0.0, &[1.0, 0.0], &[-1.0, 0.0], &o).unwrap();
            ida.set_variable_kinds(&[VariableKind::Differential, VariableKind::Algebraic]).unwrap();
            ida
        };
        let flag_of = |r: Result<_, SolverError>| match r {
            Err(SolverError::Flag { name, function, .. }) => (function, name),
            other => panic!("{kind}: expected a flag error, got {other:?}"),
        };
        assert_eq!(flag_of(new().solve_to(1.0).map(|_| ())), ("IDASolve", "IDA_CONV_FAIL".to_string()));
        assert_eq!(flag_of(new().make_consistent(0.01)), ("IDACalcIC", "IDA_NO_RECOVERY".to_string()));
    }
}

#[test]
fn the_linear_solver_is_fixed_at_creation() {
    let mut o = opts(1e-8, 1e-10);
    o.linear_solver = LinearSolverKind::Dense;
    let mut cv = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &o).unwrap();
    cv.set_options(&o).unwrap();
    let refused = cv.set_options(&opts(1e-8, 1e-10)).unwrap_err();
    assert!(
        matches!(&refused, SolverError::InvalidInput(m) if m.contains("dense linear solver") && m.contains("sundials-dense")),
        "{refused}"
    );
    cv.solve_to(1.0).unwrap();
    assert!((cv.state()[0] - (-1.0f64).exp()).abs() < 1e-7, "{}", cv.state()[0]);
}

#[test]
fn setup_solve_and_steps_with_the_rust_solver_allocate_nothing() {
    let n = 27;
    let (_, _, a) = test_matrices().into_iter().find(|(name, ..)| name == "random dense 27x27").expect("test matrix");
    let mut system = DenseLinearSystem::new(LinearSolverKind::Dense, n).unwrap();
    let (b, mut x) = (vec![1.0; n], vec![0.0; n]);
    let mut o = opts(1e-10, 1e-12);
    o.linear_solver = LinearSolverKind::Dense;
    let mut cv = Cvode::new(Decay { p: 2.0, level: -1.0 }, 0.0, &[1.0], &o).unwrap();
    let mut ida = Ida::new(DecaySquare { p: 2.0 }, 0.0, &[1.0, 1.0], &[-2.0, -4.0], &o).unwrap();
    let before = allocations();
    for _ in 0..50 {
        system.factor(&a).unwrap();
        system.solve(&b, &mut x).unwrap();
    }
    // Every step runs the Newton iteration's solves, and many steps a new factorisation.
    for _ in 0..200 {
        assert_eq!(cv.step(10.0).unwrap(), Outcome::Step);
        assert_eq!(ida.step(10.0).unwrap(), Outcome::Step);
    }
    let allocated = allocations() - before;
    assert!(x.iter().all(|v| v.is_finite()));
    assert!(cv.stats().lin_setups > 10 && ida.stats().lin_setups > 10, "{:?} {:?}", cv.stats(), ida.stats());
    assert_eq!(allocated, 0, "{allocated} heap allocations in 50 factorisations and 400 steps");
}

/// The examples' outputs (t, y) at the twelve output times 0.4, 4, ..., 4e10 and the root times.
fn roberts_outputs<I: Integrator>(mut integrator: I) -> (Vec<(f64, Vec<f64>)>, Vec<f64>) {
    integrator.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();
    let (mut outputs, mut roots, mut tout) = (Vec::new(), Vec::new(), 0.4);
    while outputs.len() < 12 {
        match integrator.solve_to(tout).unwrap() {
            Outcome::Root(_) => roots.push(integrator.t()),
            Outcome::Reached => {
                outputs.push((integrator.t(), integrator.state().to_vec()));
                tout *= 10.0;
            }
            other => panic!("unexpected outcome {other:?}"),
        }
    }
    (outputs, roots)
}

#[test]
fn the_robertson_examples_with_the_rust_solver_reach_the_roots_and_states_within_their_tolerances() {
    // cvRoberts_dns and idaRoberts_dns with the examples' settings (rtol 1e-4), on each linear
    // solver, against a reference run of the same problem at rtol 1e-11 and atol / 1e5. A
    // linear solver that differs at round-off may flip a step-size decision, and from there the
    // run differs by its global error, not by round-off; so each run is held to the global
    // error BDF keeps at this tolerance: every state within 10 error weights rtol |y| + atol of
    // the reference at every output time, every root time within 10 rtol. SUNDIALS' own run, the
    // published output, comes to 6.9 weights (y2 of cvRoberts at t = 4e10) and 4.3 rtol (its
    // first root): a broken solve is off by orders of magnitude more, or fails.
    let rtol = 1.0e-4;
    let cv_atol = [1.0e-8, 1.0e-14, 1.0e-6];
    let ida_atol = [1.0e-8, 1.0e-6, 1.0e-6];
    let cases: [(&str, [f64; 3]); 2] = [("cvRoberts_dns", cv_atol), ("idaRoberts_dns", ida_atol)];
    for (example, atol) in cases {
        let run = |kind, rtol: f64, atol_scale: f64| {
            let mut o = SolverOptions::new(rtol, AbsTol::Vector(atol.iter().map(|a| a * atol_scale).collect()));
            o.linear_solver = kind;
            o.max_steps = 100_000;
            if example == "cvRoberts_dns" {
                roberts_outputs(Cvode::new(RobertsOde, 0.0, &[1.0, 0.0, 0.0], &o).unwrap())
            } else {
                roberts_outputs(Ida::new(RobertsDae, 0.0, &[1.0, 0.0, 0.0], &[-0.04, 0.04, 0.0], &o).unwrap())
            }
        };
        let (reference, reference_roots) = run(LinearSolverKind::SundialsDense, 1.0e-11, 1.0e-5);
        for kind in [LinearSolverKind::SundialsDense, LinearSolverKind::Dense] {
            let (outputs, roots) = run(kind, rtol, 1.0);
            assert_eq!(roots.len(), 2, "{example}, {kind}: {roots:?}");
            for (got, want) in roots.iter().zip(&reference_roots) {
                assert!(
                    (got - want).abs() <= 10.0 * rtol * want,
                    "{example}, {kind}: root at {got:.17e}, reference {want:.17e}"
                );
            }
            for ((t, y), (t_ref, y_ref)) in outputs.iter().zip(&reference) {
                assert_eq!(t, t_ref, "{example}, {kind}: output times");
                for i in 0..3 {
                    let weight = rtol * y_ref[i].abs() + atol[i];
                    assert!(
                        (y[i] - y_ref[i]).abs() <= 10.0 * weight,
                        "{example}, {kind}, t = {t}: y[{i}] = {} vs reference {}",
                        y[i],
                        y_ref[i]
                    );
                }
            }
        }
    }
}

#[test]
fn the_rust_kernels_give_sundials_runs_bit_for_bit() {
    // cvRoberts_dns and idaRoberts_dns at rtol 1e-4 and 1e-10 on both linear solvers, and the
    // decay problems with forward sensitivities (CVODES and IDAS): every output, root time,
    // sensitivity and counter of a run on the Rust vector and matrix kernels is that of a run
    // on SUNDIALS' own operations. One bit off anywhere would move a step size and, from there,
    // the digits.
    let roberts_atol = [1.0e-8, 1.0e-14, 1.0e-6];
    for rtol in [1.0e-4, 1.0e-10] {
        for kind in [LinearSolverKind::SundialsDense, LinearSolverKind::Dense] {
            let options = |kernels| {
                let mut o = SolverOptions::new(rtol, AbsTol::Vector(roberts_atol.to_vec()));
                o.linear_solver = kind;
                o.kernels = kernels;
                o.max_steps = 100_000;
                o
            };
            let cv = |kernels| {
                let cv = Cvode::new(RobertsOde, 0.0, &[1.0, 0.0, 0.0], &options(kernels)).unwrap();
                roberts_run_bits(cv)
            };
            let ida = |kernels| {
                let ida = Ida::new(RobertsDae, 0.0, &[1.0, 0.0, 0.0], &[-0.04, 0.04, 0.0], &options(kernels)).unwrap();
                roberts_run_bits(ida)
            };
            assert_eq!(cv(Kernels::Sundials), cv(Kernels::Rust), "cvRoberts_dns, rtol {rtol}, {kind}");
            assert_eq!(ida(Kernels::Sundials), ida(Kernels::Rust), "idaRoberts_dns, rtol {rtol}, {kind}");
        }
        let ode_sens = |kernels| {
            let mut o = opts(rtol, rtol * 1e-2);
            o.kernels = kernels;
            o.max_steps = 100_000;
            let mut cv = Cvode::new(Decay { p: 0.7, level: -1.0 }, 0.0, &[1.0], &o).unwrap();
            cv.enable_sensitivities(&[0.7], &[0.7], &[vec![0.0]], None).unwrap();
            sensitivity_run_bits(cv, 1)
        };
        assert_eq!(ode_sens(Kernels::Sundials), ode_sens(Kernels::Rust), "CVODES sensitivities, rtol {rtol}");
        let dae_sens = |kernels| {
            // IDAS's sensitivities of this problem need no finer tolerance (at 1e-10 the corrector
            // fails near t = 0 on either kernels).
            let mut o = opts(rtol.max(1e-8), 1e-12);
            o.kernels = kernels;
            o.max_steps = 100_000;
            let mut ida = Ida::new(DecaySquare { p: 1.5 }, 0.0, &[1.0, 1.0], &[0.0, 0.0], &o).unwrap();
            ida.set_variable_kinds(&[VariableKind::Differential, VariableKind::Algebraic]).unwrap();
            ida.enable_sensitivities(&[1.5], &[1.5], &[vec![0.0, 0.0]], Some(&[vec![-1.0, -2.0]])).unwrap();
            ida.make_consistent(0.01).unwrap();
            sensitivity_run_bits(ida, 2)
        };
        assert_eq!(dae_sens(Kernels::Sundials), dae_sens(Kernels::Rust), "IDAS sensitivities, rtol {rtol}");
    }
}

/// The Robertson examples' twelve outputs and two roots, as the bits of every time and state,
/// then the run's counters.
fn roberts_run_bits<I: Integrator>(mut integrator: I) -> Vec<String> {
    integrator.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();
    let (mut out, mut tout, mut reached) = (Vec::new(), 0.4, 0);
    while reached < 12 {
        let outcome = integrator.solve_to(tout).unwrap();
        let y: Vec<String> = integrator.state().iter().map(|v| format!("{:x}", v.to_bits())).collect();
        out.push(format!("{outcome:?} t {:x} y {}", integrator.t().to_bits(), y.join(" ")));
        match outcome {
            Outcome::Root(_) => {}
            Outcome::Reached => {
                tout *= 10.0;
                reached += 1;
            }
            other => panic!("unexpected outcome {other:?}"),
        }
    }
    out.push(format!("{:?}", integrator.stats()));
    out
}

/// A run with one sensitivity to t = 4: the bits of the state and the sensitivity at four
/// output times, then the counters.
fn sensitivity_run_bits<I: Integrator>(mut integrator: I, n: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut s = vec![0.0; n];
    for t in [0.5, 1.0, 2.0, 4.0] {
        integrator.solve_to(t).unwrap();
        integrator.sensitivities_into(0, &mut s).unwrap();
        let bits: Vec<String> = integrator.state().iter().chain(&s).map(|v| format!("{:x}", v.to_bits())).collect();
        out.push(format!("t {:x} {}", integrator.t().to_bits(), bits.join(" ")));
    }
    out.push(format!("{:?}", integrator.stats()));
    out
}
