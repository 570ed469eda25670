//! Verification checks of the assembled model (docs/model.md §17.2, checks 1-6 and 8, plus the
//! reference device's event order and ranges and the effect of the main options).
//!
//! Every expected value is computed here by hand from the device's inputs (gas constants from
//! the molar masses, initial fills from the equation of state, grain surface from eq 2.11, the
//! choked orifice law eq 2.74, ...), not taken from the model's derived parameters, so a wrong
//! derivation inside the model makes a check fail. Each check states its tolerance and what
//! limits it.

use std::f64::consts::PI;
use std::sync::OnceLock;

use pddsim::config::{Device, DeviceConfig};
use pddsim::model::assembly::{algebraic_from_state, evaluate};
use pddsim::model::events::EventKind;
use pddsim::model::params::ModelParams;
use pddsim::model::phase::Phase;
use pddsim::model::simulate::initial_state;
use pddsim::model::state::*;
use pddsim::model::{simulate, Formulation, RunOptions, RunResult};
use pddsim::physics::initiators::InitiatorPhase;
use pddsim::physics::mechanics::SlideState;
use pddsim::solver::{AbsTol, CallbackError, Cvode, Integrator, OdeSystem, SolverOptions};

/// Universal gas constant, J/(mol K) (CODATA 2018, exact).
const RU: f64 = 8.314462618;
/// Tight tolerance of the verification runs.
const RTOL: f64 = 1e-10;
/// End of the short runs: the reference device reaches E4 at ~37 ms.
const T_END: f64 = 0.05;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn run(device: &Device, formulation: Formulation, rtol: f64, t_end: f64) -> RunResult {
    let mut o = RunOptions::new(formulation, rtol);
    o.t_end_s = Some(t_end);
    simulate(device, &o).unwrap_or_else(|e| panic!("{} run at rtol {rtol:e} failed: {e}", formulation.name()))
}

/// The reference device on IDA at rtol 1e-10 to 50 ms, shared by the checks.
fn reference_ida() -> &'static RunResult {
    static RUN: OnceLock<RunResult> = OnceLock::new();
    RUN.get_or_init(|| run(&Device::reference(), Formulation::Ida, RTOL, T_END))
}

fn reference_cvode() -> &'static RunResult {
    static RUN: OnceLock<RunResult> = OnceLock::new();
    RUN.get_or_init(|| run(&Device::reference(), Formulation::Cvode, RTOL, T_END))
}

fn event<'a>(r: &'a RunResult, name: &str) -> &'a pddsim::model::simulate::EventRecord {
    r.events.iter().find(|e| e.name() == name).unwrap_or_else(|| {
        panic!("no event {name:?}; events: {:?}", r.events.iter().map(|e| e.name()).collect::<Vec<_>>())
    })
}

fn channel<'a>(rec: &'a pddsim::model::simulate::Recording, name: &str) -> &'a [f64] {
    rec.channel(name).unwrap_or_else(|| panic!("no channel {name}"))
}

/// Index of the last solver-step record at exactly time `t` (the step that ended on an event).
fn step_at(r: &RunResult, t: f64) -> usize {
    r.steps.time_s.iter().rposition(|&ts| ts == t).unwrap_or_else(|| panic!("no step record at t = {t:e}"))
}

/// A gas species from its molar mass, gamma and covolume: R = Ru/M, cv = R/(gamma - 1).
#[derive(Debug, Clone, Copy)]
struct Species {
    r: f64,
    cv: f64,
    b: f64,
}

fn species(molar_mass: f64, gamma: f64, covolume: f64) -> Species {
    let r = RU / molar_mass;
    Species { r, cv: r / (gamma - 1.0), b: covolume }
}

/// Air, propellant products and initiator gas of a device, in the state's component order.
fn all_species(dev: &Device) -> [Species; 3] {
    let a = &dev.environment.air;
    let p = &dev.gas_generator.propellant;
    let i = &dev.gas_generator.initiators;
    [
        species(a.molar_mass_kg_mol, a.gamma, a.covolume_m3_kg),
        species(p.molar_mass_kg_mol, p.gamma, p.covolume_m3_kg),
        species(i.molar_mass_kg_mol, i.gamma, i.covolume_m3_kg),
    ]
}

/// Initial air, by hand (thesis Table 14): the combustion chamber is sealed at assembly
/// (P_as, T_as) around the solid propellant; the post-combustion chamber and the plenum hold
/// air at the operation conditions. Noble-Abel: m = p V / (R T + b p). Returns
/// (m_cc, m_pcc, m_pl) in kg.
fn initial_air(dev: &Device) -> (f64, f64, f64) {
    let air = all_species(dev)[0];
    let gg = &dev.gas_generator;
    let env = &dev.environment;
    let fill = |p: f64, t: f64, v: f64| p * v / (air.r * t + air.b * p);
    let v_free = gg.chamber.combustion_volume_m3 - gg.propellant.load_mass_kg / gg.propellant.solid_density_kg_m3;
    let m_cc = fill(env.assembly.pressure_pa, env.assembly.temperature_k, v_free);
    let op = env.operation;
    let m_pcc = fill(op.pressure_pa, op.temperature_k, gg.chamber.post_volume_m3);
    let tube = &dev.mortar.tube;
    let v_pl0 = 0.25 * PI * tube.bore_diameter_m.powi(2) * tube.plenum_length0_m;
    let m_pl = fill(op.pressure_pa, op.temperature_k, v_pl0);
    (m_cc, m_pcc, m_pl)
}

fn initiator_charge(dev: &Device) -> f64 {
    f64::from(dev.gas_generator.initiators.n_init) * dev.gas_generator.initiators.gas_mass_kg
}

/// Opened fraction of the post-combustion chamber at t (linear over tau_burst after E1).
fn burst_fraction(dev: &Device, t_e1: Option<f64>, t: f64) -> f64 {
    match t_e1 {
        Some(t1) if t >= t1 => ((t - t1) / dev.gas_generator.chamber.burst_open_time_s).clamp(0.0, 1.0),
        _ => 0.0,
    }
}

/// Integral of f over [a, b]: composite 5-point Gauss-Legendre on `panels` panels.
fn gauss_legendre(f: impl Fn(f64) -> f64, a: f64, b: f64, panels: usize) -> f64 {
    const X: [f64; 5] =
        [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
    const W: [f64; 5] = [
        0.568_888_888_888_888_9,
        0.478_628_670_499_366_5,
        0.478_628_670_499_366_5,
        0.236_926_885_056_189_1,
        0.236_926_885_056_189_1,
    ];
    let h = (b - a) / panels as f64;
    let mut sum = 0.0;
    for k in 0..panels {
        let mid = a + (k as f64 + 0.5) * h;
        for (x, w) in X.iter().zip(W) {
            sum += w * f(mid + 0.5 * h * x);
        }
    }
    0.5 * h * sum
}

/// Pack spring energy by quadrature of F = C exp(k s) from 0 to x, with C and k from the
/// device inputs.
fn spring_energy_by_quadrature(dev: &Device, x: f64) -> f64 {
    let (c, k) = (dev.mortar.pack.spring_c_n, dev.mortar.pack.spring_k_per_m);
    if x <= 0.0 {
        return 0.0;
    }
    gauss_legendre(|s| c * (k * s).exp(), 0.0, x, 64)
}

fn reference_config() -> DeviceConfig {
    DeviceConfig::reference()
}

fn device_with(edits: &[(&str, f64)]) -> Device {
    let mut cfg = reference_config();
    for (path, v) in edits {
        cfg.set(path, *v).unwrap_or_else(|e| panic!("set {path} = {v}: {e}"));
    }
    Device::from_config(&cfg).unwrap_or_else(|e| panic!("device with {edits:?}: {e}"))
}

// ---------------------------------------------------------------------------------------------
// Check 1: mass conservation
// ---------------------------------------------------------------------------------------------

/// Mass closure with every term computed from a full state: propellant burned + initiator
/// charge released = gas in the GG + gas in the plenum + net vented - initial air (the
/// post-combustion chamber's air counted once it has joined the GG). Relative to the mass the
/// charges produce.
fn mass_closure(dev: &Device, y: &[f64], phi: f64) -> f64 {
    let (m_cc, m_pcc, m_pl) = initial_air(dev);
    let m_load = dev.gas_generator.propellant.load_mass_kg;
    let m_init = initiator_charge(dev);
    let produced = (m_load - y[M_PROP]) + (m_init - y[M_INIT]);
    let gas: f64 = M_GG.iter().chain(M_PL.iter()).map(|&i| y[i]).sum();
    let found = gas + y[M_VENTED] - (m_cc + phi * m_pcc + m_pl);
    (produced - found).abs() / (m_load + m_init)
}

#[test]
fn check1_mass_conservation() {
    let dev = Device::reference();
    let r = reference_ida();
    // The model's own running balance.
    assert!(r.summary.mass_residual <= 1e-9, "summary mass residual {:e} > 1e-9", r.summary.mass_residual);

    // Independently, at every event (full state recorded), including E4 after venting.
    let t_e1 = r.thesis_event_time(1);
    let mut venting = false;
    for e in &r.events {
        let phi = burst_fraction(&dev, t_e1, e.time_s);
        let res = mass_closure(&dev, &e.state, phi);
        assert!(res <= 1e-9, "mass closure {res:e} > 1e-9 at {} (t = {:e} s)", e.name(), e.time_s);
        venting |= e.name().starts_with("E3");
        if !venting {
            // Before E3 nothing has left the system: each component closes on its own.
            let y = &e.state;
            let (m_cc, m_pcc, m_pl) = initial_air(&dev);
            let m_load = dev.gas_generator.propellant.load_mass_kg;
            let m_init = initiator_charge(&dev);
            let air = y[M_GG[0]] + y[M_PL[0]];
            let air0 = m_cc + phi * m_pcc + m_pl;
            let prod = y[M_GG[1]] + y[M_PL[1]];
            let init = y[M_GG[2]] + y[M_PL[2]];
            assert!(rel(air, air0) <= 1e-9, "air {air:e} vs {air0:e} kg at {}", e.name());
            assert!((prod - (m_load - y[M_PROP])).abs() <= 1e-9 * m_load, "products {prod:e} kg at {}", e.name());
            assert!((init - (m_init - y[M_INIT])).abs() <= 1e-9 * m_init, "initiator gas {init:e} kg at {}", e.name());
            assert_eq!(y[M_VENTED], 0.0, "vented mass before E3 at {}", e.name());
        }
    }
    let e4 = event(r, "E4 vent complete");
    assert!(e4.state[M_VENTED] > 0.0);

    // From the last solver step of a run that ends before E3 (nothing vented yet; the
    // initiators and the grain are spent): the recorded channels alone must close.
    let t_stop = 0.0175;
    let short = run(&dev, Formulation::Ida, RTOL, t_stop);
    assert!(short.thesis_event_time(3).is_none(), "E3 before {t_stop} s: pick an earlier stop time");
    assert!(
        short.event_time(EventKind::GrainBurnout).is_some() && short.event_time(EventKind::InitiatorBurnout).is_some()
    );
    let last = short.steps.time_s.len() - 1;
    assert!((short.steps.time_s[last] - t_stop).abs() < 1e-12);
    let gas = channel(&short.steps, "m_gas_gg")[last] + channel(&short.steps, "m_gas_pl")[last];
    let prop_left = channel(&short.steps, "propellant_mass")[last];
    let (m_cc, m_pcc, m_pl) = initial_air(&dev);
    let m_load = dev.gas_generator.propellant.load_mass_kg;
    let m_init = initiator_charge(&dev);
    let res = ((m_load - prop_left) + m_init - (gas - (m_cc + m_pcc + m_pl))).abs() / (m_load + m_init);
    assert!(res <= 1e-9, "mass closure from the final step's channels: {res:e} > 1e-9");
    assert!(short.summary.mass_residual <= 1e-9);
    eprintln!(
        "check 1: summary {:e}, final-step closure {res:e}, E4 closure {:e}",
        r.summary.mass_residual,
        mass_closure(&dev, &e4.state, 1.0)
    );
}

// ---------------------------------------------------------------------------------------------
// Check 2: energy closure
// ---------------------------------------------------------------------------------------------

/// Energy closure at a state after E2 by hand: supplied = initial internal energies +
/// (m_load - m_p) cv_p T_v + (m_init - m_i) cv_i T_init; accounted = internal energies of the
/// GG and the plenum (+ the unjoined post-combustion air) + wall heat + vented enthalpy +
/// friction, damper, drag and ambient work + kinetic and potential energies of piston and
/// pack + pack spring energy (by quadrature). Returns the relative residual.
fn energy_closure_after_e2(dev: &Device, y: &[f64], phi: f64, x_break: f64, contact: bool) -> f64 {
    let [air, prod, init] = all_species(dev);
    let (m_cc, m_pcc, m_pl) = initial_air(dev);
    let t_op = dev.environment.operation.temperature_k;
    let (u_cc0, u_pcc0, u_pl0) = (m_cc * air.cv * t_op, m_pcc * air.cv * t_op, m_pl * air.cv * t_op);
    let gg = &dev.gas_generator;
    let supplied = u_cc0
        + u_pcc0
        + u_pl0
        + (gg.propellant.load_mass_kg - y[M_PROP]) * prod.cv * gg.propellant.flame_temperature_k
        + (initiator_charge(dev) - y[M_INIT]) * init.cv * gg.initiators.gas_temperature_k;
    let m = &dev.mortar;
    let (mp, mk) = (m.piston.mass_kg, m.pack.mass_kg + m.lid.mass_kg);
    let g = dev.environment.gravity.g_m_s2 * dev.environment.gravity.flight_path_angle_rad.cos();
    let compression = x_break + y[X_PISTON] - y[X_PACK];
    let spring = if contact { spring_energy_by_quadrature(dev, compression) } else { 0.0 };
    let accounted = y[U_GG]
        + y[U_PL]
        + (1.0 - phi) * u_pcc0
        + y[Q_WALL_GG]
        + y[Q_WALL_PL]
        + y[H_VENTED]
        + y[W_FRICTION]
        + y[W_DAMPER]
        + y[W_DRAG]
        + y[W_AMBIENT]
        + 0.5 * mp * y[V_PISTON].powi(2)
        + 0.5 * mk * y[V_PACK].powi(2)
        + g * (mp * y[X_PISTON] + mk * y[X_PACK])
        + spring;
    (accounted - supplied).abs() / supplied
}

#[test]
fn check2_energy_closure() {
    let dev = Device::reference();
    let fine = reference_ida();
    assert!(
        fine.summary.energy_residual <= 1e-6,
        "energy residual {:e} > 1e-6 at rtol 1e-10",
        fine.summary.energy_residual
    );

    // By hand at E4 (after venting, pins broken, pack compressed by the piston).
    let e4 = event(fine, "E4 vent complete");
    let mut contact = false;
    for e in fine.events.iter().take_while(|e| e.time_s <= e4.time_s) {
        match e.name().as_str() {
            "E2 shear pins" | "pack strikes the piston" => contact = true,
            "pack separates from the piston" => contact = false,
            _ => {}
        }
    }
    let x_break = fine.summary.compression_at_break_m.expect("E2 happened");
    let phi = burst_fraction(&dev, fine.thesis_event_time(1), e4.time_s);
    let res = energy_closure_after_e2(&dev, &e4.state, phi, x_break, contact);
    assert!(res <= 1e-6, "energy closure by hand at E4: {res:e} > 1e-6");

    // Closure is to the solver's tolerance, not exact: a coarse run leaves a larger residual,
    // still small.
    let coarse = run(&dev, Formulation::Ida, 1e-6, T_END);
    let (f, c) = (fine.summary.energy_residual, coarse.summary.energy_residual);
    assert!(c > f, "coarse residual {c:e} not above the fine one {f:e}");
    assert!(c <= 1e-4, "energy residual {c:e} at rtol 1e-6 > 1e-4");
    eprintln!("check 2: residual {f:e} at rtol 1e-10, {c:e} at rtol 1e-6; by hand at E4 {res:e}");
}

// ---------------------------------------------------------------------------------------------
// Check 3: closed-vessel limit
// ---------------------------------------------------------------------------------------------

/// The reference gas generator as a closed vessel: closed-bomb test (no piston), adiabatic
/// walls, and a burst disk that never opens, so every gram burns in the combustion chamber.
fn closed_vessel_device() -> Device {
    let mut v = reference_config().as_value().clone();
    v["test"]["kind"] = "closed_bomb".into();
    v["test"]["ground"] = false.into();
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 250e-6, "unit": "m3"},
        "A_tank": {"value": 0.025, "unit": "m2"}
    });
    v["model"]["heat_loss"] = false.into();
    let mut cfg = DeviceConfig::from_value(v, "closed-vessel").unwrap_or_else(|e| panic!("closed vessel: {e}"));
    cfg.set("gas_generator.chamber.P_burst", 1e12).unwrap();
    Device::from_config(&cfg).unwrap()
}

#[test]
fn check3_closed_vessel_limit() {
    let dev = closed_vessel_device();
    let r = run(&dev, Formulation::Ida, RTOL, 0.02);
    assert!(r.thesis_event_time(1).is_none(), "the burst disk opened");
    let t_out = r.event_time(EventKind::GrainBurnout).expect("the grain burns out in the closed vessel");
    assert!(r.event_time(EventKind::InitiatorBurnout).is_some());
    assert!(t_out < 0.02);

    // By hand: everything in the combustion chamber V_cc (no solid left), adiabatic.
    let [air, prod, init] = all_species(&dev);
    let gg = &dev.gas_generator;
    let m_prod = gg.propellant.load_mass_kg;
    let m_init = initiator_charge(&dev);
    let (m_air, _, _) = initial_air(&dev);
    let u = m_prod * prod.cv * gg.propellant.flame_temperature_k
        + m_init * init.cv * gg.initiators.gas_temperature_k
        + m_air * air.cv * dev.environment.operation.temperature_k;
    let heat_capacity = m_prod * prod.cv + m_init * init.cv + m_air * air.cv;
    let t = u / heat_capacity;
    let mr = m_prod * prod.r + m_init * init.r + m_air * air.r;
    let covolume = m_prod * prod.b + m_init * init.b + m_air * air.b;
    let p = mr * t / (gg.chamber.combustion_volume_m3 - covolume);

    let last = r.steps.time_s.len() - 1;
    let p_model = channel(&r.steps, "p_gg")[last];
    let t_model = channel(&r.steps, "t_gg")[last];
    // Limited by the propellant left at the burnout event: the web and the unburnt mass are
    // separate states whose consistency (integral of rho n S de = m_load) holds to the
    // integrator's tolerance, and by IDA's algebraic (Newton) solve of the pressure.
    assert!(
        rel(p_model, p) <= 1e-8,
        "closed-vessel pressure {p_model:.10e} Pa vs {p:.10e} Pa by hand (rel {:e})",
        rel(p_model, p)
    );
    assert!(
        rel(t_model, t) <= 1e-8,
        "closed-vessel temperature {t_model:.10e} K vs {t:.10e} K by hand (rel {:e})",
        rel(t_model, t)
    );
    eprintln!(
        "check 3: p {p_model:.12e} vs {p:.12e} Pa (rel {:e}), T rel {:e}, propellant left {:e} kg",
        rel(p_model, p),
        rel(t_model, t),
        channel(&r.steps, "propellant_mass")[last]
    );
    // Sanity of the by-hand value: impetus * loading density / (1 - b * loading density) class.
    assert!(p > 5e8 && p < 1e9, "p = {p:e}");
}

// ---------------------------------------------------------------------------------------------
// Check 4: grain geometry at the model level
// ---------------------------------------------------------------------------------------------

#[test]
fn check4_grain_surface_and_burnout() {
    let dev = Device::reference();
    let r = reference_ida();
    let g = &dev.gas_generator.grain;
    let (dd, d, l) = (g.outer_diameter_m, g.perforation_diameter_m, g.length_m);
    let n_perf = f64::from(g.n_perf);
    assert_eq!(n_perf, 7.0);
    // eq 2.11: outer lateral + 7 perforations + 2 ends; eq 2.12 for the grain count.
    let s0 = PI * dd * l + n_perf * PI * d * l + 2.0 * 0.25 * PI * (dd * dd - n_perf * d * d);
    let v0 = 0.25 * PI * l * (dd * dd - n_perf * d * d);
    let prop = &dev.gas_generator.propellant;
    let n_grains = prop.load_mass_kg / (prop.solid_density_kg_m3 * v0);
    assert_eq!(r.steps.time_s[0], 0.0);
    let s_model = channel(&r.steps, "burning_surface")[0];
    assert!(rel(s_model, n_grains * s0) <= 1e-12, "S(0) = {s_model:e} m2 vs {:e} by hand", n_grains * s0);

    // Web burnthrough at e = w/2 = (D - 3d)/8, located by the root finder.
    let e_bt = (dd - 3.0 * d) / 8.0;
    let bt = event(r, "web burnthrough");
    assert!(rel(bt.state[WEB], e_bt) <= 1e-9, "web at burnthrough {:e} m vs {e_bt:e}", bt.state[WEB]);
    // S continuous at burnthrough. From the left it is the pre-burnthrough formula; from the
    // right the sliver formulas fall off like sqrt(e - w/2) (neighbouring perforations become
    // secant: infinite slope), so the gap must vanish like sqrt(delta). At e = w/2 itself the
    // tangency makes the sliver angles acos(1 - O(ulp)), so S is reproduced only to
    // ~sqrt(ulp(e) / 1e-6 m) * 0.1 ~ 1e-8 there (asserted 1e-7).
    let p = ModelParams::new(&dev).unwrap();
    let s_pre = |e: f64| {
        let u = 2.0 * e;
        (l - u) * PI * ((dd - u) + n_perf * (d + u)) + 0.5 * PI * ((dd - u).powi(2) - n_perf * (d + u).powi(2))
    };
    let s_bt = s_pre(e_bt);
    let gap = |delta: f64| (p.grain.surface_m2(e_bt + delta) - s_bt) / s_bt;
    for delta in [1e-12, 1e-9, 1e-6] {
        let left = p.grain.surface_m2(e_bt - delta);
        assert!(
            rel(left, s_pre(e_bt - delta)) <= 1e-14,
            "S before burnthrough {left:e} vs eq 2.13 {:e}",
            s_pre(e_bt - delta)
        );
    }
    assert!(gap(0.0).abs() <= 1e-7, "S at burnthrough: relative gap {:e}", gap(0.0));
    let gaps: Vec<f64> = [1e-10, 1e-12, 1e-14, 1e-16].iter().map(|&dl| gap(dl)).collect();
    for w in gaps.windows(2) {
        // delta / 100 -> gap / 10
        assert!(w[0] < 0.0 && (w[1] / w[0] - 0.1).abs() <= 0.01, "S not continuous at burnthrough: gaps {gaps:?}");
    }

    // Burnout: the whole load burned, then no surface and no burning. The web and the unburnt
    // mass are separate states; m_p = rho n V(e) is a nonlinear invariant that BDF keeps only to
    // its global error, and at burnout the model projects onto it (what is left burns into
    // products). The drift it corrects, the propellant left in the event's state, measures that
    // error: 1.5e-8 of the load at rtol 1e-10 when written (1e-7 asserted); after the event
    // nothing is left.
    let burnout = event(r, "grain burnout");
    let drift = burnout.state[pddsim::model::state::M_PROP].abs() / prop.load_mass_kg;
    assert!(drift <= 1e-7, "propellant left at burnout before the projection: {drift:e} of the load");
    let t_out = event(r, "grain burnout").time_s;
    let times = &r.steps.time_s;
    let m_left = channel(&r.steps, "propellant_mass");
    let surface = channel(&r.steps, "burning_surface");
    let mdot = channel(&r.steps, "mdot_propellant");
    let mut after = 0;
    for k in 0..times.len() {
        if times[k] > t_out {
            after += 1;
            assert!(m_left[k] == 0.0, "propellant left {:e} kg at t = {:e}", m_left[k], times[k]);
            assert_eq!(surface[k], 0.0, "burning surface after burnout at t = {:e}", times[k]);
            assert_eq!(mdot[k], 0.0);
        }
    }
    assert!(after > 10);
    eprintln!(
        "check 4: S(0) rel {:e}, web at burnthrough rel {:e}, gap at w/2 {:e}, propellant left {:e} kg",
        rel(s_model, n_grains * s0),
        rel(bt.state[WEB], e_bt),
        gap(0.0),
        m_left[times.len() - 1]
    );
}

// ---------------------------------------------------------------------------------------------
// Check 5: orifice flow at the model level
// ---------------------------------------------------------------------------------------------

/// The GG gas by hand from a full state: the mixture from its component masses,
/// T = U / sum m_i cv_i, p = sum m_i R_i T / (V - sum b_i m_i) with V = V_cc - m_p / rho_p +
/// phi V_pcc. Returns (p, T, R, b, gamma) of the mixture.
fn gg_gas_by_hand(dev: &Device, y: &[f64], phi: f64) -> (f64, f64, f64, f64, f64) {
    let sp = all_species(dev);
    let gg = &dev.gas_generator;
    let m: Vec<f64> = M_GG.iter().map(|&i| y[i]).collect();
    let mass: f64 = m.iter().sum();
    let mcv: f64 = m.iter().zip(&sp).map(|(mi, s)| mi * s.cv).sum();
    let mr: f64 = m.iter().zip(&sp).map(|(mi, s)| mi * s.r).sum();
    let mb: f64 = m.iter().zip(&sp).map(|(mi, s)| mi * s.b).sum();
    let t = y[U_GG] / mcv;
    let v = gg.chamber.combustion_volume_m3 - y[M_PROP] / gg.propellant.solid_density_kg_m3
        + phi * gg.chamber.post_volume_m3;
    let p = mr * t / (v - mb);
    (p, t, mr / mass, mb / mass, (mcv + mr) / mcv)
}

/// Choked flow through the orifices by hand, eq 2.74 with the Noble-Abel upstream density
/// rho = p / (R T + b p) (the code's choice, eq 3.78 corrected; it equals m / V of the GG gas):
/// mdot = Cd n pi d^2/4 sqrt(gamma p rho (2/(gamma+1))^((gamma+1)/(gamma-1))).
fn choked_flow_by_hand(dev: &Device, p: f64, t: f64, r: f64, b: f64, gamma: f64) -> f64 {
    let o = &dev.gas_generator.orifices;
    let area = o.cd * f64::from(o.n_orifices) * 0.25 * PI * o.orifice_diameter_m.powi(2);
    let rho = p / (r * t + b * p);
    area * (gamma * p * rho * (2.0 / (gamma + 1.0)).powf((gamma + 1.0) / (gamma - 1.0))).sqrt()
}

#[test]
fn check5_orifice_flow() {
    let dev = Device::reference();
    let r = reference_ida();
    let t_e1 = r.thesis_event_time(1).expect("E1");
    // No flow before the burst disk opens (nor at E1 itself, recorded before the event).
    for (rec, what) in [(&r.steps, "steps"), (&r.grid, "grid")] {
        let mdot = channel(rec, "mdot_orifices");
        for (k, &t) in rec.time_s.iter().enumerate() {
            if t <= t_e1 {
                assert_eq!(mdot[k], 0.0, "orifice flow {:e} kg/s before E1 at t = {t:e} ({what})", mdot[k]);
            }
        }
    }
    // Just after E1 (disk fully open) and at E2 the flow is choked. At the solver step that
    // ends on each event the recorded rate must be eq 2.74 evaluated by hand with the recorded
    // p_gg and T_gg and the GG mixture of the event's full state (the orifice law alone:
    // round-off, 1e-9 asserted).
    for name in ["burst disk fully open", "E2 shear pins"] {
        let e = event(r, name);
        let k = step_at(r, e.time_s);
        let phi = burst_fraction(&dev, Some(t_e1), e.time_s);
        let (p, t, r_mix, b_mix, gamma) = gg_gas_by_hand(&dev, &e.state, phi);
        let p_model = channel(&r.steps, "p_gg")[k];
        let t_model = channel(&r.steps, "t_gg")[k];
        let p_pl = channel(&r.steps, "p_pl")[k];
        let pr_cr = (2.0 / (gamma + 1.0)).powf(gamma / (gamma - 1.0));
        assert!(p_pl / p_model < pr_cr, "not choked at {name}: p_pl/p_gg = {}", p_pl / p_model);
        let mdot = choked_flow_by_hand(&dev, p_model, t_model, r_mix, b_mix, gamma);
        let mdot_model = channel(&r.steps, "mdot_orifices")[k];
        assert!(
            rel(mdot_model, mdot) <= 1e-9,
            "{name}: orifice flow {mdot_model:.12e} kg/s vs {mdot:.12e} by hand (rel {:e})",
            rel(mdot_model, mdot)
        );
        // IDA's pressure and temperature are algebraic states; at a root they come from the
        // interpolating polynomial, so they satisfy the equation of state only to the solver's
        // tolerance (1e-8 asserted). CVODE computes them from the conserved states: round-off.
        assert!(rel(p_model, p) <= 1e-8, "{name}: IDA p_gg {p_model:e} vs {p:e} by hand");
        assert!(rel(t_model, t) <= 1e-8, "{name}: IDA T_gg {t_model:e} vs {t:e} by hand");
        let c = reference_cvode();
        let ec = event(c, name);
        let kc = step_at(c, ec.time_s);
        let (pc, tc, ..) = gg_gas_by_hand(&dev, &ec.state, burst_fraction(&dev, c.thesis_event_time(1), ec.time_s));
        let (pc_model, tc_model) = (channel(&c.steps, "p_gg")[kc], channel(&c.steps, "t_gg")[kc]);
        assert!(rel(pc_model, pc) <= 1e-12, "{name}: CVODE p_gg {pc_model:e} vs {pc:e} by hand");
        assert!(rel(tc_model, tc) <= 1e-12, "{name}: CVODE T_gg {tc_model:e} vs {tc:e} by hand");
        eprintln!(
            "check 5 at {name}: mdot {mdot_model:.12e} kg/s, rel {:e}; EOS rel IDA {:e}, CVODE {:e}",
            rel(mdot_model, mdot),
            rel(p_model, p),
            rel(pc_model, pc)
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Check 6: mechanics
// ---------------------------------------------------------------------------------------------

/// The mechanical rates of the model alone: [x_piston, v_piston] integrated with the model's
/// `evaluate` at a fixed plenum pressure (the gas states are frozen at the initial fill).
struct Mechanics {
    params: ModelParams,
    phase: Phase,
    x: Vec<f64>,
    z: Algebraic,
    /// Before E2 the stack moves as one body: the pack follows the piston.
    stack: bool,
}

impl OdeSystem for Mechanics {
    fn rhs(&mut self, t: f64, y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        self.x[X_PISTON] = y[0];
        self.x[V_PISTON] = y[1];
        if self.stack {
            self.x[X_PACK] = y[0];
            self.x[V_PACK] = y[1];
        }
        let ev = evaluate(&self.params, &self.phase, t, &self.x, &self.z).map_err(|e| CallbackError::Fatal(e.0))?;
        yd[0] = ev.rates[X_PISTON];
        yd[1] = ev.rates[V_PISTON];
        Ok(())
    }
}

/// Integrates the piston at constant plenum pressure and compares x(t) = a t^2 / 2 and
/// v(t) = a t with the acceleration `a` computed by hand, to 1e-8 relative.
fn constant_pressure_piston(dev: &Device, phase: Phase, stack: bool, p_pl: f64, a: f64) {
    let params = ModelParams::new(dev).unwrap();
    let x = initial_state(&params);
    let mut z = algebraic_from_state(&params, &phase, 0.0, &x).unwrap();
    z.p_pl_pa = p_pl;
    let sys = Mechanics { params, phase, x, z, stack };
    let mut cv = Cvode::new(sys, 0.0, &[0.0, 0.0], &SolverOptions::new(1e-12, AbsTol::Scalar(1e-16))).unwrap();
    for t in [1e-4, 1e-3, 3e-3, 5e-3] {
        cv.solve_to(t).unwrap();
        let (x_an, v_an) = (0.5 * a * t * t, a * t);
        let y = cv.state();
        assert!(rel(y[0], x_an) <= 1e-8, "x({t:e}) = {:e} m vs {x_an:e} m analytic (rel {:e})", y[0], rel(y[0], x_an));
        assert!(rel(y[1], v_an) <= 1e-8, "v({t:e}) = {:e} m/s vs {v_an:e} m/s analytic", y[1]);
        eprintln!("check 6: x({t:e}) rel {:e}, v rel {:e}", rel(y[0], x_an), rel(y[1], v_an));
    }
}

#[test]
fn check6_constant_pressure_piston() {
    let p_pl = 1.5e6;
    // (a) The stack before E2 against no load: no gravity, no seal or pack friction, no
    // damping, a constant spring of negligible force C (k = 0).
    let c = 1e-9;
    let dev = device_with(&[
        ("environment.gravity.g", 0.0),
        ("mortar.seals.mu_seal", 0.0),
        ("mortar.pack.mu_pack", 0.0),
        ("mortar.pack.c_pack", 0.0),
        ("mortar.pack.k_pack", 0.0),
        ("mortar.pack.C_pack", c),
    ]);
    let m = &dev.mortar;
    let area = 0.25 * PI * m.tube.bore_diameter_m.powi(2);
    let force = (p_pl - dev.environment.operation.pressure_pa) * area - c;
    let mass = m.piston.mass_kg + m.pack.mass_kg + m.lid.mass_kg;
    let mut ph = Phase::initial(false, InitiatorPhase::Done);
    ph.piston_slide = SlideState::SlidingPositive;
    ph.pack_slide = SlideState::SlidingPositive;
    constant_pressure_piston(&dev, ph, true, p_pl, force / mass);

    // (b) The reference piston alone after E2 (pack out of contact): gas force against its
    // weight and the Coulomb friction of both O-rings, mu E (delta / d_2) A per ring (eq 2.37).
    let dev = Device::reference();
    let m = &dev.mortar;
    let s = &m.seals;
    let friction = 2.0 * s.mu * s.modulus_pa * s.squeeze_m / s.cross_section_m * s.contact_area_m2;
    let weight =
        m.piston.mass_kg * dev.environment.gravity.g_m_s2 * dev.environment.gravity.flight_path_angle_rad.cos();
    let force = (p_pl - dev.environment.operation.pressure_pa) * area - weight - friction;
    let mut ph = Phase::initial(false, InitiatorPhase::Done);
    ph.pins_broken = true;
    ph.contact = false;
    ph.piston_slide = SlideState::SlidingPositive;
    ph.pack_slide = SlideState::Stuck;
    constant_pressure_piston(&dev, ph, false, p_pl, force / m.piston.mass_kg);
}

#[test]
fn check6_spring_energy_is_integral_of_force() {
    let dev = Device::reference();
    let p = ModelParams::new(&dev).unwrap();
    let (c, k) = (dev.mortar.pack.spring_c_n, dev.mortar.pack.spring_k_per_m);
    let x_break = reference_ida().summary.compression_at_break_m.expect("E2");
    for x in [1e-4, 0.01, 0.04, x_break, 0.09] {
        let quad = spring_energy_by_quadrature(&dev, x);
        let closed = c / k * ((k * x).exp() - 1.0);
        let model = p.spring.energy_j(x);
        assert!(rel(model, quad) <= 1e-12, "spring energy at {x} m: {model:e} J vs quadrature {quad:e}");
        assert!(rel(model, closed) <= 1e-12, "spring energy at {x} m: {model:e} J vs C/k (exp(kx) - 1) = {closed:e}");
        eprintln!(
            "check 6: spring energy at {x} m: {model:e} J, rel {:e} / {:e}",
            rel(model, quad),
            rel(model, closed)
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Reference device: event order and ranges
// ---------------------------------------------------------------------------------------------

#[test]
fn reference_event_order_and_ranges() {
    let r = reference_ida();
    let mut times = Vec::new();
    for code in ["E1 ", "E2 ", "E3 ", "E4 "] {
        let found: Vec<f64> = r.events.iter().filter(|e| e.name().starts_with(code)).map(|e| e.time_s).collect();
        assert_eq!(found.len(), 1, "{code}fired {} times", found.len());
        times.push(found[0]);
    }
    assert!(times.windows(2).all(|w| w[0] < w[1]), "E1..E4 out of order: {times:?}");
    let s = &r.summary;
    let v_exit = s.v_exit_m_s.expect("the pack leaves the tube");
    let checks = [
        ("E1 burst disk, ms", times[0] * 1e3, 1.0, 3.0),
        ("E2 shear pins, ms", times[1] * 1e3, 5.0, 15.0),
        ("GG peak, MPa", s.p_gg_max.value / 1e6, 70.0, 110.0),
        ("plenum peak, MPa", s.p_pl_max.value / 1e6, 1.5, 4.0),
        ("exit velocity, m/s", v_exit, 35.0, 55.0),
        ("peak reaction force, kN", s.force_max.value / 1e3, 8.0, 20.0),
    ];
    for (what, v, lo, hi) in checks {
        assert!((lo..=hi).contains(&v), "{what} = {v} outside [{lo}, {hi}]");
        eprintln!("reference: {what} = {v}");
    }
}

// ---------------------------------------------------------------------------------------------
// Check 8: the two formulations agree
// ---------------------------------------------------------------------------------------------

#[test]
fn check8_ida_and_cvode_agree() {
    let (a, b) = (reference_ida(), reference_cvode());
    // Pair the k-th occurrence of each event name in both runs.
    let mut paired = 0;
    for (i, ea) in a.events.iter().enumerate() {
        let k = a.events[..i].iter().filter(|e| e.name() == ea.name()).count();
        let Some(eb) = b.events.iter().filter(|e| e.name() == ea.name()).nth(k) else { continue };
        paired += 1;
        let dt = (ea.time_s - eb.time_s).abs();
        assert!(dt <= 1e-8, "{}: IDA {:.12e} s, CVODE {:.12e} s (diff {dt:e} s)", ea.name(), ea.time_s, eb.time_s);
        eprintln!("check 8: {} diff {dt:e} s", ea.name());
    }
    for code in ["E1 ", "E2 ", "E3 ", "E4 "] {
        assert!(b.events.iter().any(|e| e.name().starts_with(code)), "CVODE run lacks {code}");
    }
    assert!(paired >= 10, "only {paired} events in common");
    let (sa, sb) = (&a.summary, &b.summary);
    let pairs = [
        ("p_gg_max", sa.p_gg_max.value, sb.p_gg_max.value),
        ("p_pl_max", sa.p_pl_max.value, sb.p_pl_max.value),
        ("force_max", sa.force_max.value, sb.force_max.value),
        ("v_exit", sa.v_exit_m_s.unwrap(), sb.v_exit_m_s.unwrap()),
    ];
    for (what, va, vb) in pairs {
        assert!(rel(vb, va) <= 1e-6, "{what}: IDA {va:.12e}, CVODE {vb:.12e} (rel {:e})", rel(vb, va));
        eprintln!("check 8: {what} rel {:e}", rel(vb, va));
    }
}

// ---------------------------------------------------------------------------------------------
// Options: initiators and conditioning temperature
// ---------------------------------------------------------------------------------------------

#[test]
fn one_initiator_bursts_later() {
    let two = reference_ida();
    let one = run(&device_with(&[("gas_generator.initiators.n_init", 1.0)]), Formulation::Ida, RTOL, T_END);
    let (t1, t2) = (one.thesis_event_time(1).expect("E1 with one initiator"), two.thesis_event_time(1).unwrap());
    assert!(t1 > t2, "E1 with 1 initiator at {t1:e} s, with 2 at {t2:e} s");
    assert!(one.thesis_event_time(4).is_some(), "one initiator: no E4 by {T_END} s");
    assert!(one.summary.mass_residual <= 1e-9);
    eprintln!("options: E1 with 1 initiator {t1:e} s, with 2 {t2:e} s");
}

#[test]
fn conditioning_temperature_orders_gg_peaks() {
    let ambient = reference_ida().summary.p_gg_max.value;
    let peak = |t_op: f64| {
        let r = run(&device_with(&[("environment.operation.T_op", t_op)]), Formulation::Ida, RTOL, T_END);
        r.summary.p_gg_max.value
    };
    let (cold, hot) = (peak(253.15), peak(323.15));
    eprintln!("options: GG peaks cold {cold:e}, ambient {ambient:e}, hot {hot:e} Pa");
    assert!(cold < ambient && ambient < hot, "GG peaks cold {cold:e}, ambient {ambient:e}, hot {hot:e} Pa");
}

/// A load cell tared at rest reads zero until the firing moves something: the channel that
/// stands for it must be zero at t = 0 and until the stack lifts off, and it must carry the
/// pins' release at E2 as a step: the contact force (spring and damper) that the pins carried
/// into the tube is on the mount after E2 (less the change of the wall friction).
#[test]
fn the_tared_mount_load_is_zero_at_rest_and_steps_at_the_pin_release() {
    use pddsim::model::simulate::{simulate_at, CHANNELS};
    let device = pddsim::config::Device::reference();
    let mut options = RunOptions::new(Formulation::Ida, 1e-9);
    options.stop_at_e4 = true;
    let metrics = pddsim::model::simulate::simulate_metrics(&device, &options).unwrap();
    let e2 = metrics.thesis_event_time(2).unwrap();
    let lift_off = metrics.events.iter().find(|e| e.name().contains("starts moving")).unwrap().time_s;
    let times = [0.0, 0.5 * lift_off, e2 - 1e-7, e2 + 1e-7];
    let run = simulate_at(&device, &options, &times).unwrap();
    let k = CHANNELS.iter().position(|c| c.name == "mount_load").unwrap();
    let load = &run.grid.columns[k];
    assert_eq!(load[0], 0.0, "at rest");
    assert!(load[1].abs() < 1e-9, "before lift-off: {}", load[1]);
    let column = |name: &str| &run.grid.columns[CHANNELS.iter().position(|c| c.name == name).unwrap()];
    let carried = column("force_spring")[2] + column("force_damper")[2];
    let step = load[3] - load[2];
    assert!(step > 1000.0, "a step of {step} N at E2");
    assert!((step / carried - 1.0).abs() < 0.2, "step {step} N at E2 against the {carried} N the pins carried");
}
