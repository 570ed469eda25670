//! The exact Jacobians of both formulations (forward-mode automatic differentiation of the one
//! residual, docs/model.md §18) against difference quotients of the `f64` residual, entry by
//! entry, at every solver step of reference runs (the reference device, its flight to the
//! ground and the model options); and the comparison itself shown to catch a wrong derivative.
//!
//! # The tolerance of an entry
//!
//! Column j is perturbed by `h_j = eps^(1/3) max(|y_j|, s_j)` (`s_j` the state's typical
//! magnitude, `state::STATES`; `eps^(1/3)` balances truncation and round-off of a central
//! quotient), the step taken as the difference the perturbed state actually holds. The
//! central quotient `D(h)` of row i has two errors:
//! - truncation `T(h) = -(h^2 / 6) d3F_i/dy_j3` + O(h^4): since `D(2h) - D(h) = 3 T(h)` to
//!   leading order, `|D(2h) - D(h)|` bounds it with a factor 3 to spare;
//! - round-off: each evaluation of F_i is off by up to `k eps M_i`, where `M_i = |F_i| +
//!   sum_j |D_ij| max(|y_j|, s_j)` is the size of the terms F_i is made of (the linearised
//!   contribution of each state, whose own rounding the residual sees), so the quotient by
//!   `k eps M_i / h_j`; `k = 64` covers the chain of operations behind one residual.
//!
//! The bound of `D(h)` is their sum. The one-sided quotients `D+(h)`, `D-(h)` have the bound
//! `2 |D+-(2h) - D+-(h)|` (truncation O(h)) plus twice the round-off.
//!
//! # The verdict
//!
//! The quotients are formed with the steps h, h/1e2 and h/1e4. A step at which the central
//! and the one-sided quotients agree within their bounds sees the residual smooth on its
//! scale; the one of those with the smallest bound decides: the exact entry must lie within
//! the bound of one of its quotients. That is the step h wherever the residual is smooth on
//! the scale of the state, and a finer one where it varies on a finer scale (the orifice law
//! within a pascal of equal pressures, whose regularisation scale is `1e-6 p`).
//!
//! At a kink right at the state (a clamp, the flow direction, a friction limit, the ignition
//! temperature: the events put the state on them) no step sees the residual smooth: the
//! central quotient averages the two one-sided slopes, while the exact Jacobian takes the
//! slope of the branch the real part is on. The exact entry must then equal one of the
//! one-sided quotients of the sharpest step, or lie between them where several laws change
//! branch at once (orifices and vent at equal pressures). Two situations no quotient
//! resolves are left out and counted ([`singular_columns`]): the web regression at a phase
//! boundary of the grain, and pressures equal across an open orifice or the vent to within
//! what the finest step can resolve. Every other disagreement is a mismatch, and the test
//! asserts there is none.

use std::sync::Arc;

use pddsim::config::{Device, DeviceConfig, OptionValue};
use pddsim::model::forms::{DaeForm, OdeForm};
use pddsim::model::params::ModelParams;
use pddsim::model::phase::{BurstDisk, Phase};
use pddsim::model::simulate::{trace_states, TracePoint};
use pddsim::model::state::{M_GG, M_PL, M_PROP, N_DAE, N_DIFF, P_GG, P_PL, STATES, U_GG, U_PL, WEB, X_PISTON};
use pddsim::model::{Formulation, RunOptions};
use pddsim::physics::grain::GrainPhase;
use pddsim::physics::orifice::DEFAULT_DP_REGULARISATION;
use pddsim::solver::{DaeSystem, OdeSystem};

/// A dense square matrix, row-major.
#[derive(Debug, Clone, PartialEq)]
struct Matrix {
    n: usize,
    data: Vec<f64>,
}

impl Matrix {
    fn zeros(n: usize) -> Self {
        Matrix { n, data: vec![0.0; n * n] }
    }
    fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.n + j]
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[i * self.n + j] = v;
    }
}

/// Round-off safety factor k of the tolerance (module doc).
const ROUNDOFF_FACTOR: f64 = 64.0;

/// Step factors of the quotients: `h` minimises the error where the residual varies on the
/// scale of the state; `h / 1e2` and `h / 1e4` resolve a residual that varies on a much finer
/// scale (the orifice law within a few pascals of equal pressures, whose regularisation scale
/// is `1e-6 p`, and whose kinks there, at the change of flow direction, sit within `2h`).
const STEP_FACTORS: [f64; 3] = [1.0, 1e-2, 1e-4];

/// The central, forward and backward quotients of one step size, with steps h and 2h.
struct Level {
    central: [Matrix; 2],
    forward: [Matrix; 2],
    backward: [Matrix; 2],
    /// The step of each column (the smaller of the two sides' actual steps).
    step: Vec<f64>,
}

/// What the difference quotients of one Jacobian give: one [`Level`] per step factor and the
/// round-off bound of one residual evaluation per row, `k eps M_i`.
struct Quotients {
    n: usize,
    levels: Vec<Level>,
    roundoff: Vec<f64>,
}

/// Difference quotients of `f` at `y` (`f` writes the residual, false where it cannot be
/// evaluated). None when a perturbed state is outside the model's domain.
fn quotients(f: &mut dyn FnMut(&[f64], &mut [f64]) -> bool, y: &[f64], scales: &[f64]) -> Option<Quotients> {
    let n = y.len();
    let mut f0 = vec![0.0; n];
    if !f(y, &mut f0) {
        return None;
    }
    let mut yy = y.to_vec();
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
    let mut levels = Vec::new();
    for factor in STEP_FACTORS {
        let zeros = || [Matrix::zeros(n), Matrix::zeros(n)];
        let mut level = Level { central: zeros(), forward: zeros(), backward: zeros(), step: vec![f64::INFINITY; n] };
        for j in 0..n {
            let h = factor * f64::EPSILON.cbrt() * y[j].abs().max(scales[j]);
            for (k, mult) in [1.0, 2.0].into_iter().enumerate() {
                yy[j] = y[j] + mult * h;
                let h_plus = yy[j] - y[j];
                if !f(&yy, &mut plus) {
                    return None;
                }
                yy[j] = y[j] - mult * h;
                let h_minus = y[j] - yy[j];
                if !f(&yy, &mut minus) {
                    return None;
                }
                yy[j] = y[j];
                for i in 0..n {
                    level.central[k].set(i, j, (plus[i] - minus[i]) / (h_plus + h_minus));
                    level.forward[k].set(i, j, (plus[i] - f0[i]) / h_plus);
                    level.backward[k].set(i, j, (f0[i] - minus[i]) / h_minus);
                }
                level.step[j] = level.step[j].min(h_plus.min(h_minus));
            }
        }
        levels.push(level);
    }
    let roundoff = (0..n)
        .map(|i| {
            let terms: f64 = (0..n).map(|j| (levels[0].central[0].get(i, j) * y[j].abs().max(scales[j])).abs()).sum();
            ROUNDOFF_FACTOR * f64::EPSILON * (f0[i].abs() + terms)
        })
        .collect();
    Some(Quotients { n, levels, roundoff })
}

/// A quotient and its error bound.
type Estimate = (f64, f64);

/// The quotients of entry (i, j) at each step factor, each with its error bound (module doc):
/// `[central, forward, backward]`.
fn estimates(q: &Quotients, i: usize, j: usize) -> Vec<[Estimate; 3]> {
    q.levels
        .iter()
        .map(|level| {
            let roundoff = q.roundoff[i] / level.step[j];
            let d = level.central[0].get(i, j);
            let side = |m: &[Matrix; 2]| {
                let d1 = m[0].get(i, j);
                (d1, 2.0 * (m[1].get(i, j) - d1).abs() + 2.0 * roundoff)
            };
            [(d, (level.central[1].get(i, j) - d).abs() + roundoff), side(&level.forward), side(&level.backward)]
        })
        .collect()
}

/// How an entry was confirmed (or not).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Verdict {
    /// By the quotients of step h, the residual smooth at that scale (the common case).
    Smooth,
    /// By the quotients of a finer step, the residual not smooth at the scale of h.
    Finer,
    /// At a kink right at the state (no step resolves it): by a one-sided quotient, or, where
    /// several laws change branch at once (equal pressures across the orifices and the vent),
    /// between the two one-sided ones.
    Kink,
    Mismatch,
}

/// The verdict on the exact entry `e` (module doc). A step factor at which the central and
/// the two one-sided quotients agree within their bounds sees the residual smooth on its
/// scale; of those, the one with the smallest bound decides (h where the residual is smooth on
/// the scale of the state, a finer step where it varies on a finer one, as the orifice law
/// does within a pascal of equal pressures). Where no step factor sees it smooth, the state
/// sits on a kink, and the one-sided quotients of the sharpest step decide: `e` must equal one
/// of them or, where several laws change branch at once, lie between them.
fn verdict(e: f64, estimates: &[[Estimate; 3]]) -> Verdict {
    let within = |(d, tol): Estimate| (e - d).abs() <= tol;
    let agree = |(a, ta): Estimate, (b, tb): Estimate| (a - b).abs() <= ta + tb;
    let sharpest = |smooth_only: bool| {
        estimates
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, [c, f, b])| !smooth_only || (agree(*c, *f) && agree(*c, *b) && agree(*f, *b)))
            .min_by(|(_, x), (_, y)| x[0].1.total_cmp(&y[0].1))
    };
    if let Some((k, [c, f, b])) = sharpest(true) {
        return match (within(c) || within(f) || within(b), k) {
            (true, 0) => Verdict::Smooth,
            (true, _) => Verdict::Finer,
            (false, _) => Verdict::Mismatch,
        };
    }
    let (_, [_, f, b]) = sharpest(false).expect("at least one step factor");
    let slack = f.1.max(b.1);
    let between = e >= f.0.min(b.0) - slack && e <= f.0.max(b.0) + slack;
    if within(f) || within(b) || between {
        Verdict::Kink
    } else {
        Verdict::Mismatch
    }
}

/// An entry the difference quotients do not confirm: the exact value, and the quotients with
/// their error bounds (in the order of [`estimates`]).
#[derive(Debug, Clone, PartialEq)]
struct Mismatch {
    row: usize,
    col: usize,
    exact: f64,
    estimates: Vec<[Estimate; 3]>,
}

/// The outcome of comparing one exact Jacobian with its quotients.
#[derive(Debug, Default)]
struct Comparison {
    entries: usize,
    /// Entries of columns left out (no quotient resolves them, see [`singular_columns`]).
    excluded: usize,
    /// Entries confirmed by a finer step, and at a kink.
    finer: usize,
    kink: usize,
    mismatches: Vec<Mismatch>,
    /// Largest `|J - D(h)| / tol` of the entries confirmed by the central quotient of step h.
    worst_ratio: f64,
}

/// Compares `exact` with the quotients entry by entry (tolerances in the module doc), except
/// in the columns `excluded`.
fn compare(exact: &Matrix, q: &Quotients, excluded: &[usize]) -> Comparison {
    let mut out = Comparison::default();
    for i in 0..q.n {
        for j in 0..q.n {
            if excluded.contains(&j) {
                out.excluded += 1;
                continue;
            }
            out.entries += 1;
            let e = exact.get(i, j);
            let estimates = estimates(q, i, j);
            match verdict(e, &estimates) {
                Verdict::Smooth => {
                    let (d, tol) = estimates[0][0];
                    if tol > 0.0 && (e - d).abs() <= tol {
                        out.worst_ratio = out.worst_ratio.max((e - d).abs() / tol);
                    }
                }
                Verdict::Finer => out.finer += 1,
                Verdict::Kink => out.kink += 1,
                Verdict::Mismatch => out.mismatches.push(Mismatch { row: i, col: j, exact: e, estimates }),
            }
        }
    }
    out
}

fn scales(n: usize) -> Vec<f64> {
    STATES.iter().take(n).map(|s| s.typical).collect()
}

/// The DAE form's exact iteration matrix at a trace point, with `cj` as IDA would pass it.
fn dae_exact(form: &DaeForm, t: f64, cj: f64, y: &[f64]) -> Matrix {
    let mut m = Matrix::zeros(N_DAE);
    form.jacobian_entries(t, cj, y, |i, j, v| m.set(i, j, v)).expect("exact DAE Jacobian at an accepted state");
    m
}

/// Quotients of the DAE residual `F(t, y, y')` along `(e_j, cj e_j)`: IDA's own iteration
/// matrix `dF/dy + cj dF/dy'`, at `y' = 0` (F is linear in y', so any y' gives the same).
fn dae_quotients(form: &mut DaeForm, t: f64, cj: f64, y: &[f64]) -> Option<Quotients> {
    let y0 = y.to_vec();
    let mut yp = vec![0.0; N_DAE];
    let mut f = |yy: &[f64], r: &mut [f64]| {
        for j in 0..N_DIFF {
            yp[j] = cj * (yy[j] - y0[j]);
        }
        form.residual(t, yy, &yp, r).is_ok()
    };
    quotients(&mut f, y, &scales(N_DAE))
}

fn ode_exact(form: &OdeForm, t: f64, x: &[f64]) -> Matrix {
    let mut m = Matrix::zeros(N_DIFF);
    form.jacobian_entries(t, x, |i, j, v| m.set(i, j, v)).expect("exact ODE Jacobian at an accepted state");
    m
}

fn ode_quotients(form: &mut OdeForm, t: f64, x: &[f64]) -> Option<Quotients> {
    let mut f = |xx: &[f64], r: &mut [f64]| form.rhs(t, xx, r).is_ok();
    quotients(&mut f, x, &scales(N_DIFF))
}

/// Which form a Jacobian belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Form {
    Dae,
    Ode,
}

/// Pressure difference across an open orifice or the vent below which no quotient resolves
/// the flow's kink at equal pressures, Pa: the finest step perturbs a pressure by about
/// `1e-4 eps^(1/3) p = 6e-5 Pa` at ambient pressure, twice that for the step 2h.
const DP_RESOLUTION_PA: f64 = 1e-3;

/// The columns no difference quotient resolves at the full state `y` (the DAE's 27 states;
/// the ODE form uses the first 23):
/// - while the grain burns, the web regression within `10 h` of a phase boundary of the
///   grain, past which the burning surface falls like the square root of the distance
///   (docs/model.md §4, an infinite slope at the boundary): a quotient over `[e - 2h, e + 2h]`
///   mixes the square root's steep start with the branch before it, while the exact
///   Jacobian has the finite, large slope at e;
/// - where two volumes connected by an open orifice or the vent are at the same pressure
///   within [`DP_RESOLUTION_PA`] (long after E4 in flight, everything at ambient), the
///   columns that move those pressures: there the flow changes direction, each law takes the
///   slope of its own upstream side, and every step a quotient can take crosses the kink. In
///   the DAE form those are the pressures; in the ODE form the masses, energies and volumes
///   the pressures follow from.
fn singular_columns(params: &ModelParams, phase: &Phase, y: &[f64], form: Form) -> Vec<usize> {
    let mut out = Vec::new();
    let e = y[WEB];
    let h = f64::EPSILON.cbrt() * e.abs().max(STATES[WEB].typical);
    if phase.grain != GrainPhase::BurntOut && params.grain.phase_boundaries_m().iter().any(|b| (e - b).abs() < 10.0 * h)
    {
        out.push(WEB);
    }
    let orifice_open = phase.burst != BurstDisk::Closed;
    // Within a few regularisation widths of equal pressures the regularised law bends on the
    // scale of that width (about 0.1 Pa at ambient pressure), finer than the step h of the
    // quotients (about 0.6 Pa there): only the finest steps resolve it, and they cross the kink.
    let band = |pa: f64, pb: f64| DP_RESOLUTION_PA.max(10.0 * DEFAULT_DP_REGULARISATION * pa.abs().max(pb.abs()));
    let equal = (orifice_open && (y[P_GG] - y[P_PL]).abs() < band(y[P_GG], y[P_PL]))
        || (phase.venting && (y[P_PL] - params.ambient.p_pa).abs() < band(y[P_PL], params.ambient.p_pa));
    if equal {
        match form {
            Form::Dae => out.extend([P_GG, P_PL]),
            Form::Ode => out.extend(M_GG.into_iter().chain(M_PL).chain([U_GG, U_PL, M_PROP, X_PISTON])),
        }
    }
    out
}

/// Totals over the points of a trace.
#[derive(Debug, Default)]
struct Totals {
    points: usize,
    skipped: usize,
    entries: usize,
    excluded: usize,
    finer: usize,
    kink: usize,
    worst_ratio: f64,
    mismatches: Vec<String>,
}

impl Totals {
    fn add(&mut self, what: &str, time_s: f64, phase: &Phase, c: Comparison) {
        self.points += 1;
        self.entries += c.entries;
        self.excluded += c.excluded;
        self.finer += c.finer;
        self.kink += c.kink;
        self.worst_ratio = self.worst_ratio.max(c.worst_ratio);
        for m in c.mismatches {
            let quotients: Vec<String> =
                m.estimates.iter().flatten().map(|(d, tol)| format!("{d:e} +- {tol:e}")).collect();
            self.mismatches.push(format!(
                "{what} t = {time_s:.9e} s, d F[{}] / d {}: exact {:e}, quotients (central, forward, backward; h, h/1e2, h/1e4) \
                 {} (phase {phase:?})",
                STATES[m.row].name,
                STATES[m.col].name,
                m.exact,
                quotients.join(", ")
            ));
        }
    }

    fn check(&self, what: &str, max_excluded: f64) {
        eprintln!(
            "{what}: {} points ({} skipped), {} entries compared ({} left out: grain boundary, equal pressures), confirmed by \
             a finer step {} and at a kink {}, worst |J - D| / tol {:.3}",
            self.points, self.skipped, self.entries, self.excluded, self.finer, self.kink, self.worst_ratio
        );
        assert!(
            self.excluded as f64 <= max_excluded * self.entries as f64,
            "{what}: {} entries left out",
            self.excluded
        );
        assert!(self.points > 500, "{what}: only {} points", self.points);
        assert!(self.skipped * 100 <= self.points, "{what}: {} of {} points skipped", self.skipped, self.points);
        assert!(
            self.mismatches.is_empty(),
            "{what}: {} mismatches, first:\n{}",
            self.mismatches.len(),
            self.mismatches.iter().take(20).cloned().collect::<Vec<_>>().join("\n")
        );
    }
}

/// Both forms' exact Jacobians at every step of a trace. `cj` is taken from the step that led
/// to the point (IDA's `cj` is about `1 / h` for the low orders it uses near events).
/// `max_excluded` is the largest fraction of the entries [`singular_columns`] may leave out.
fn check_trace(device: &Device, trace: &[TracePoint], what: &str, max_excluded: f64) {
    let params = Arc::new(ModelParams::new(device).expect("device parameters"));
    let (mut dae, mut ode) = (Totals::default(), Totals::default());
    for (k, point) in trace.iter().enumerate() {
        let h_step = if k > 0 { point.time_s - trace[k - 1].time_s } else { 0.0 };
        let cj = if h_step > 0.0 { 1.0 / h_step } else { 0.0 };
        let mut form = DaeForm { params: params.clone(), phase: point.phase };
        match dae_quotients(&mut form, point.time_s, cj, &point.state) {
            Some(q) => {
                let exact = dae_exact(&form, point.time_s, cj, &point.state);
                let excluded = singular_columns(&params, &point.phase, &point.state, Form::Dae);
                dae.add("DAE", point.time_s, &point.phase, compare(&exact, &q, &excluded));
            }
            None => dae.skipped += 1,
        }
        let x = &point.state[..N_DIFF];
        let mut form = OdeForm { params: params.clone(), phase: point.phase };
        match ode_quotients(&mut form, point.time_s, x) {
            Some(q) => {
                let exact = ode_exact(&form, point.time_s, x);
                let excluded = singular_columns(&params, &point.phase, &point.state, Form::Ode);
                ode.add("ODE", point.time_s, &point.phase, compare(&exact, &q, &excluded));
            }
            None => ode.skipped += 1,
        }
    }
    dae.check(&format!("{what}, DAE form"), max_excluded);
    ode.check(&format!("{what}, ODE form"), max_excluded);
}

fn trace(device: &Device, formulation: Formulation, rtol: f64, edit: impl FnOnce(&mut RunOptions)) -> Vec<TracePoint> {
    let mut options = RunOptions::new(formulation, rtol);
    edit(&mut options);
    trace_states(device, &options).unwrap_or_else(|e| panic!("reference run failed: {e}"))
}

fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> Device {
    let mut v = DeviceConfig::reference().as_value().clone();
    edit(&mut v);
    Device::from_config(&DeviceConfig::from_value(v, "test").expect("edited device is valid")).expect("device builds")
}

#[test]
fn exact_jacobians_match_difference_quotients_along_the_reference_run() {
    let d = Device::reference();
    check_trace(&d, &trace(&d, Formulation::Ida, 1e-8, |_| {}), "reference, IDA trace", 1e-3);
    check_trace(&d, &trace(&d, Formulation::Cvode, 1e-8, |_| {}), "reference, CVODE trace", 1e-3);
}

#[test]
fn exact_jacobians_match_difference_quotients_in_flight_and_the_model_options() {
    // The pack's flight to the ground (drag, separation and strikes of the sabot), the
    // captured piston, the closed bomb and the legacy initiator pressure: every branch of the
    // mechanics, the vent and the sources the reference run does not take.
    let d = Device::reference();
    let flight = trace(&d, Formulation::Ida, 1e-6, |o| {
        o.stop_at_e4 = false;
        o.t_end_s = Some(30.0);
    });
    // After E4 the gas volumes sit at ambient pressure within the orifice law's regularisation
    // band for most of the flight; the ODE form leaves out the 12 columns those pressures
    // follow from there (about 12 % of its entries).
    check_trace(&d, &flight, "flight to the ground", 0.15);
    let captured = edited(|v| v["model"]["piston_capture"] = serde_json::json!(true));
    check_trace(&captured, &trace(&captured, Formulation::Ida, 1e-6, |_| {}), "captured piston", 2e-3);
    let bomb = edited(|v| {
        v["test"]["kind"] = serde_json::json!("closed_bomb");
        v["test"]["ground"] = serde_json::json!(false);
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": 100.0, "unit": "cm3"},
            "A_tank": {"value": 0.012, "unit": "m2"}
        });
    });
    // The closed bomb ends when the gas generator has fallen to the tank pressure: its last
    // steps sit at equal pressures across the open orifices.
    check_trace(&bomb, &trace(&bomb, Formulation::Ida, 1e-8, |o| o.t_end_s = Some(0.05)), "closed bomb", 3e-3);
    let mut cfg = DeviceConfig::reference();
    cfg.set_option("model.initiator_model", OptionValue::Choice("legacy_pressure".into())).unwrap();
    let legacy = Device::from_config(&cfg).unwrap();
    check_trace(&legacy, &trace(&legacy, Formulation::Ida, 1e-8, |_| {}), "legacy initiator pressure", 2e-3);
}

/// A state of the reference run at the peak of the gas-generator pressure, where every part of
/// the model is active (burning grain, choked orifices, heat, moving stack before E2).
fn busy_point() -> (Device, TracePoint) {
    let d = Device::reference();
    let trace = trace(&d, Formulation::Ida, 1e-8, |_| {});
    let point = trace.iter().max_by(|a, b| a.state[P_GG].total_cmp(&b.state[P_GG])).expect("a trace").clone();
    (d, point)
}

#[test]
fn the_comparison_catches_a_wrong_derivative() {
    let (d, point) = busy_point();
    let params = Arc::new(ModelParams::new(&d).unwrap());
    let mut form = DaeForm { params, phase: point.phase };
    let cj = 1e4;
    let q = dae_quotients(&mut form, point.time_s, cj, &point.state).expect("quotients at the peak");
    let exact = dae_exact(&form, point.time_s, cj, &point.state);
    assert!(singular_columns(&form.params, &point.phase, &point.state, Form::Dae).is_empty());
    let clean = compare(&exact, &q, &[]);
    assert!(clean.mismatches.is_empty(), "{:?}", clean.mismatches);

    // One entry off by 1e-3 of itself: the comparison names exactly that entry. Done for every
    // entry large enough to be resolved (1e4 times its tolerance), so the test shows its
    // resolution everywhere and not for one chosen entry.
    let mut caught = 0;
    for (i, row) in STATES.iter().enumerate() {
        for (j, col) in STATES.iter().enumerate() {
            let e = exact.get(i, j);
            let [c, f, b] = estimates(&q, i, j)[0];
            if 1e-3 * e.abs() < 10.0 * c.1.max(f.1).max(b.1) {
                continue;
            }
            let mut wrong = exact.clone();
            wrong.set(i, j, e * (1.0 + 1e-3));
            let c = compare(&wrong, &q, &[]);
            let named: Vec<(usize, usize)> = c.mismatches.iter().map(|m| (m.row, m.col)).collect();
            assert_eq!(named, [(i, j)], "entry d F[{}] / d {} scaled by 1 + 1e-3", row.name, col.name);
            caught += 1;
        }
    }
    assert!(caught > 60, "only {caught} entries were large enough to test");
    eprintln!("every one of {caught} resolved entries, scaled by 1 + 1e-3, is caught");

    // A derivative forgotten altogether (the pressure's effect on the burn rate, d r / d p_gg).
    assert!(exact.get(WEB, P_GG) != 0.0);
    let mut forgotten = exact.clone();
    forgotten.set(WEB, P_GG, 0.0);
    let c = compare(&forgotten, &q, &[]);
    assert_eq!(c.mismatches.len(), 1);
    assert_eq!((c.mismatches[0].row, c.mismatches[0].col), (WEB, P_GG));

    // The cj term: a Jacobian formed with another cj is caught on the differential diagonal.
    let other = dae_exact(&form, point.time_s, 1.01 * cj, &point.state);
    let c = compare(&other, &q, &[]);
    assert_eq!(c.mismatches.len(), N_DIFF, "{:?}", c.mismatches);
    assert!(c.mismatches.iter().all(|m| m.row == m.col && m.row < N_DIFF));
}

#[test]
fn entries_linear_in_a_state_are_exact_and_both_solvers_are_handed_the_jacobians() {
    // Where the residual is linear in a state the exact entry is exact, not just close:
    // d F[x_piston] / d v_piston = -1 while the stack moves, the unit slope of each EOS
    // residual in its own pressure and none in the other volume's, and the cj term.
    let (d, point) = busy_point();
    let params = Arc::new(ModelParams::new(&d).unwrap());
    let dae = DaeForm { params: params.clone(), phase: point.phase };
    let exact = dae_exact(&dae, point.time_s, 0.0, &point.state);
    use pddsim::model::state::V_PISTON;
    assert_eq!(exact.get(X_PISTON, V_PISTON), -1.0);
    assert_eq!(exact.get(P_GG, P_GG), 1.0);
    assert_eq!(exact.get(P_PL, P_PL), 1.0);
    assert_eq!(exact.get(P_GG, P_PL), 0.0);
    let with_cj = dae_exact(&dae, point.time_s, 250.0, &point.state);
    assert_eq!(with_cj.get(WEB, WEB) - exact.get(WEB, WEB), 250.0);
    assert_eq!(with_cj.get(P_GG, P_GG), 1.0);
    // SUNDIALS uses them instead of its difference quotients.
    let ode = OdeForm { params, phase: point.phase };
    assert!(dae.has_jacobian() && ode.has_jacobian());
}
