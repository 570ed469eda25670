//! Behaviour of the safe solver layer beyond SUNDIALS' examples: error mapping, callback
//! failures and panics, re-initialisation after a root, consistent initial conditions,
//! constraints, and forward sensitivities against analytic ones.

use pddsim::solver::{
    AbsTol, CallbackError, Constraint, Cvode, DaeSystem, Ida, OdeSystem, Outcome, RootDirection, SolverError,
    SolverOptions, VariableKind,
};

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
}
impl OdeSystem for RejectsBigJumps {
    fn rhs(&mut self, t: f64, _y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        if t - self.last_t > 0.3 {
            return Err(CallbackError::Recoverable("step too large for the model".into()));
        }
        self.last_t = self.last_t.max(t);
        yd[0] = 1.0;
        Ok(())
    }
}

#[test]
fn recoverable_error_shrinks_the_step_and_succeeds() {
    let mut cv = Cvode::new(RejectsBigJumps { last_t: 0.0 }, 0.0, &[0.0], &opts(1e-8, 1e-10)).unwrap();
    cv.solve_to(2.0).unwrap();
    assert!((cv.y()[0] - 2.0).abs() < 1e-8, "{}", cv.y()[0]);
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
                cv.reinit(t, &[1.0]).unwrap();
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
    assert!((cv.y()[0] - (-0.7f64).exp()).abs() < 1e-8);
}

#[test]
fn cvodes_sensitivity_matches_analytic() {
    // y = exp(-p t): dy/dp = -t exp(-p t).
    let p = 2.0;
    // Difference-quotient sensitivities carry an error near sqrt(rtol): rtol 1e-8 proves 1e-6.
    let mut cv = Cvode::new(Decay { p, level: -1.0 }, 0.0, &[1.0], &opts(1e-8, 1e-12)).unwrap();
    cv.enable_sensitivities(&[p], &[p], &[vec![0.0]]).unwrap();
    for &t in &[0.5, 1.0, 3.0] {
        cv.solve_to(t).unwrap();
        let s = cv.sensitivities()[0][0];
        let exact = -t * (-p * t).exp();
        assert!((s - exact).abs() <= 1e-6 * exact.abs(), "t = {t}: {s} vs {exact}");
    }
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
fn ida_calc_ic_makes_inconsistent_start_consistent() {
    let mut ida = dae(2.0, 7.0, 1e-10);
    ida.calc_ic(0.01).unwrap();
    assert!((ida.y()[1] - 1.0).abs() < 1e-10, "algebraic state {}", ida.y()[1]);
    assert!((ida.yp()[0] + 2.0).abs() < 1e-8, "derivative {}", ida.yp()[0]);
}

#[test]
fn ida_root_and_reinit() {
    // y2 = exp(-2 p t) reaches 0.25 at t = ln 2 / p.
    let mut ida = dae(1.0, 1.0, 1e-10);
    ida.calc_ic(0.01).unwrap();
    ida.set_roots(&[RootDirection::Falling]).unwrap();
    assert!(matches!(ida.solve_to(5.0).unwrap(), Outcome::Root(ref v) if v == &vec![-1]));
    assert!((ida.t() - std::f64::consts::LN_2).abs() < 1e-8, "{}", ida.t());
    // Re-initialise with an inconsistent algebraic state: calc_ic repairs it.
    let t = ida.t();
    ida.reinit(t, &[1.0, 0.0], &[0.0, 0.0]).unwrap();
    ida.calc_ic(t + 0.01).unwrap();
    assert!((ida.y()[1] - 1.0).abs() < 1e-10);
    assert!(matches!(ida.solve_to(5.0).unwrap(), Outcome::Root(_)));
    assert!((ida.t() - 2.0 * std::f64::consts::LN_2).abs() < 1e-7, "{}", ida.t());
}

#[test]
fn idas_sensitivity_matches_analytic() {
    let p = 1.5;
    let mut ida = dae(p, 1.0, 1e-8);
    // Consistent initial sensitivities: s1' = -p s1 - y1 = -1, s2 = 2 y1 s1 = 0.
    ida.enable_sensitivities(&[p], &[p], &[vec![0.0, 0.0]], &[vec![-1.0, -2.0]]).unwrap();
    ida.calc_ic(0.01).unwrap();
    for &t in &[0.5, 1.0, 2.0] {
        ida.solve_to(t).unwrap();
        let s = ida.sensitivities();
        let (s1, s2) = (s[0][0], s[0][1]);
        let e1 = -t * (-p * t).exp();
        let e2 = -2.0 * t * (-2.0 * p * t).exp();
        assert!((s1 - e1).abs() <= 1e-6 * e1.abs(), "t = {t}: dy1/dp {s1} vs {e1}");
        assert!((s2 - e2).abs() <= 1e-6 * e2.abs(), "t = {t}: dy2/dp {s2} vs {e2}");
    }
}

#[test]
fn ida_constraints_keep_state_non_negative() {
    // y' = -1 from y = 1 with y >= 0 imposed: past t = 1 the solution would go negative, and
    // IDA must fail rather than return a negative state.
    struct Drain;
    impl DaeSystem for Drain {
        fn residual(&mut self, _t: f64, _y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
            r[0] = yp[0] + 1.0;
            Ok(())
        }
    }
    let mut ida = Ida::new(Drain, 0.0, &[1.0], &[-1.0], &opts(1e-8, 1e-10)).unwrap();
    ida.set_constraints(&[Constraint::NonNegative]).unwrap();
    ida.solve_to(0.5).unwrap();
    assert!((ida.y()[0] - 0.5).abs() < 1e-8);
    match ida.solve_to(2.0) {
        Err(SolverError::Flag { name, .. }) => assert!(name.starts_with("IDA_"), "{name}"),
        Ok(_) => assert!(ida.y()[0] >= 0.0, "constraint violated: {}", ida.y()[0]),
        Err(e) => panic!("unexpected {e}"),
    }
}

#[test]
fn integrators_are_independent() {
    // Two integrators alive at once, each with its own context, give the same answer.
    let mut a = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &opts(1e-10, 1e-12)).unwrap();
    let mut b = Cvode::new(Decay { p: 1.0, level: -1.0 }, 0.0, &[1.0], &opts(1e-10, 1e-12)).unwrap();
    a.solve_to(1.0).unwrap();
    b.solve_to(1.0).unwrap();
    assert_eq!(a.y(), b.y());
    assert!(!pddsim::solver::sundials_version().is_empty());
    assert!(pddsim::solver::sundials_version().starts_with('6'));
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
