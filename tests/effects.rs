//! The library of candidate effects (docs/effects.md): the format (`effects.<name>.<param>`,
//! off when absent, every parameter required and checked when present), the model with each
//! effect on (it changes the channel it should, the balances still close, IDA and CVODE
//! agree, the exact Jacobian matches difference quotients), and the analytic limits where
//! an effect has one.

use std::sync::Arc;

use pddsim::config::{effect_spec, ConfigError, Device, DeviceConfig, TestKind, When, EFFECTS, SCHEMA};
use pddsim::model::forms::DaeForm;
use pddsim::model::params::ModelParams;
use pddsim::model::simulate::{simulate, simulate_metrics, trace_states, RunResult};
use pddsim::model::state::{N_DAE, P_PL, STATES};
use pddsim::model::{Formulation, RunOptions};
use pddsim::physics::mechanics::{mount_filter_rates, ORingSeal};
use pddsim::solver::DaeSystem;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// The reference with one effect on and its parameters set (SI).
fn config_with(effects: &[(&str, &[(&str, f64)])]) -> DeviceConfig {
    let mut cfg = DeviceConfig::reference();
    for (name, params) in effects {
        cfg.enable_effect(name).unwrap_or_else(|e| panic!("enable {name}: {e}"));
        for (path, v) in *params {
            cfg.set(path, *v).unwrap_or_else(|e| panic!("set {path} = {v}: {e}"));
        }
    }
    cfg
}

fn device(cfg: &DeviceConfig) -> Device {
    Device::from_config(cfg).unwrap_or_else(|e| panic!("{e}"))
}

fn run(dev: &Device, formulation: Formulation, rtol: f64) -> RunResult {
    let mut o = RunOptions::new(formulation, rtol);
    o.dt_output_s = 2e-6;
    simulate(dev, &o).unwrap_or_else(|e| panic!("{e}"))
}

fn peak(r: &RunResult, channel: &str) -> (f64, f64) {
    let c = r.grid.channel(channel).unwrap_or_else(|| panic!("no channel {channel}"));
    let (i, v) = c.iter().enumerate().fold((0, f64::MIN), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
    (v, r.grid.time_s[i])
}

/// The largest difference of a channel between two runs over their common grid, relative to
/// the peak of `base`.
fn max_rel_difference(r: &RunResult, base: &RunResult, channel: &str) -> f64 {
    let (x, y) = (r.grid.channel(channel).unwrap(), base.grid.channel(channel).unwrap());
    let n = x.len().min(y.len());
    let pk = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    (0..n).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max) / pk
}

/// An effect, its parameters (SI), the channel that shows it and the least relative change.
type Strong = (&'static str, &'static [(&'static str, f64)], &'static str, f64);

/// Each effect at the "strong" strength of docs/effects.md, with the channel that shows it
/// best and the least change of that channel's curve it must cause (well above the 0.5 %
/// pressure and 2 % force noise).
const STRONG: &[Strong] = &[
    ("piston_breakaway", &[("effects.piston_breakaway.F_breakaway", 2000.0)], "mount_load", 0.05),
    ("seal_blowby", &[("effects.seal_blowby.A_leak", 2e-5)], "p_pl", 0.05),
    ("gg_heat_loss", &[("effects.gg_heat_loss.hc_extra", 5e4)], "p_gg", 0.2),
    ("ignition_delay", &[("effects.ignition_delay.t_ign", 1e-3)], "p_gg", 0.1),
    ("burst_disk_opening", &[("effects.burst_disk_opening.t_open", 3e-4)], "p_pl", 0.03),
    (
        "mount_compliance",
        &[("effects.mount_compliance.f_mount", 800.0), ("effects.mount_compliance.zeta_mount", 0.1)],
        "mount_load",
        0.2,
    ),
    ("pack_stiffness", &[("effects.pack_stiffness.stiffness_factor", 1.3)], "p_pl", 0.01),
    ("condensed_phase", &[("effects.condensed_phase.x_condensed", 0.2)], "p_gg", 0.2),
    ("pack_snag", &[("effects.pack_snag.F_snag", 2000.0)], "mount_load", 0.05),
];

// ---- the format ---------------------------------------------------------------------------

#[test]
fn the_library_and_the_schema_list_the_same_parameters() {
    assert_eq!(EFFECTS.len(), 9);
    for effect in EFFECTS {
        let in_schema: Vec<&str> =
            SCHEMA.iter().filter(|s| s.when == When::Effect(effect.name)).map(|s| s.path).collect();
        let in_library: Vec<&str> = effect.parameters.iter().map(|p| p.path).collect();
        assert_eq!(in_schema, in_library, "{}", effect.name);
        for p in effect.parameters {
            let range = pddsim::config::spec(p.path).unwrap().range;
            assert!(range.contains(p.start_si), "{}: start {} outside {}", p.path, p.start_si, range.describe());
            if p.fitted {
                // A log-transformed fit needs a start strictly inside, and not at 0.
                assert!(p.start_si > 0.0 && p.start_si > range.min && p.start_si < range.max, "{}", p.path);
            }
        }
        assert!(!effect.title.is_empty() && !effect.story.is_empty());
        assert_eq!(effect_spec(effect.name).map(|e| e.name), Some(effect.name));
    }
    assert_eq!(EFFECTS.iter().filter(|e| !e.candidate).map(|e| e.name).collect::<Vec<_>>(), ["pack_snag"]);
    assert!(!(effect_spec("piston_breakaway").unwrap().applies)(TestKind::ClosedBomb));
    assert!((effect_spec("seal_blowby").unwrap().applies)(TestKind::ClosedBomb));
}

#[test]
fn the_reference_has_no_effect_and_an_empty_group_changes_nothing() {
    let cfg = DeviceConfig::reference();
    assert!(cfg.effects_on().is_empty());
    let d = device(&cfg);
    assert!(d.effects.piston_breakaway.is_none() && d.effects.mount_compliance.is_none());
    let mut v = cfg.as_value().clone();
    v["effects"] = serde_json::json!({});
    let empty = DeviceConfig::from_value(v, "empty effects").unwrap();
    assert_eq!(device(&empty), d);
    assert_eq!(empty.paths().len(), cfg.paths().len());
    // The same model, bit for bit.
    let o = RunOptions::new(Formulation::Ida, 1e-8);
    let a = simulate_metrics(&d, &o).unwrap();
    let b = simulate_metrics(&device(&empty), &o).unwrap();
    assert_eq!(a.summary, b.summary);
    assert_eq!(a.events, b.events);
}

/// The reference run at rtol 1e-10 as the model gave it before the effects existed (commit
/// 8077509, `pdd run --rtol 1e-10 --json`). Without effects the model must be that model: the
/// tolerance is round-off, far below the 1e-9 that the load cell's two states, were they left
/// in the solver's error norm, would move these numbers by.
const REFERENCE_BEFORE_EFFECTS: [(&str, f64); 6] = [
    ("p_gg_max", 88824898.27632293),
    ("p_pl_max", 2322077.7182786013),
    ("force_max", 13502.044225581867),
    ("v_exit", 43.0877518874348),
    ("E2", 0.009735089305915602),
    ("E4", 0.03708394142364406),
];

#[test]
fn without_effects_the_reference_run_is_the_model_before_them() {
    let r = simulate_metrics(&Device::reference(), &RunOptions::new(Formulation::Ida, 1e-10)).unwrap();
    let s = &r.summary;
    let now = [
        s.p_gg_max.value,
        s.p_pl_max.value,
        s.force_max.value,
        s.v_exit_m_s.unwrap(),
        r.thesis_event_time(2).unwrap(),
        r.thesis_event_time(4).unwrap(),
    ];
    for ((what, before), now) in REFERENCE_BEFORE_EFFECTS.iter().zip(now) {
        assert!(rel(now, *before) < 1e-12, "{what}: {now:.17e} now, {before:.17e} before the effects");
    }
}

#[test]
fn enabling_and_disabling_round_trips_and_lists_the_parameters_only_when_on() {
    let reference = DeviceConfig::reference();
    let mut cfg = reference.clone();
    let n0 = cfg.paths().len();
    for effect in EFFECTS {
        cfg.enable_effect(effect.name).unwrap();
    }
    assert_eq!(cfg.effects_on(), EFFECTS.iter().map(|e| e.name).collect::<Vec<_>>());
    let n_effects: usize = EFFECTS.iter().map(|e| e.parameters.len()).sum();
    assert_eq!(cfg.paths().len(), n0 + n_effects);
    assert_eq!(cfg.resolved().unwrap().len(), n0 + n_effects);
    let values = device(&cfg).parameter_values();
    assert_eq!(values.len(), n0 + n_effects);
    for p in EFFECTS.iter().flat_map(|e| e.parameters) {
        assert_eq!(cfg.get(p.path).unwrap(), p.start_si, "{}", p.path);
        assert!(values.contains(&(p.path, p.start_si)), "{}", p.path);
    }
    // The document with its effects reads back into the same device.
    let again = DeviceConfig::from_json_str(&cfg.to_json(), "again").unwrap();
    assert_eq!(device(&again), device(&cfg));
    for effect in EFFECTS {
        cfg.disable_effect(effect.name).unwrap();
    }
    assert_eq!(cfg, reference);
    assert_eq!(cfg.to_json(), reference.to_json());
    // Off: its parameters are neither listed nor settable.
    assert!(cfg.get("effects.seal_blowby.A_leak").is_err());
    assert!(matches!(cfg.set("effects.seal_blowby.A_leak", 1e-6), Err(ConfigError::Missing { .. })));
}

#[test]
fn effect_errors_name_the_path() {
    let reference = DeviceConfig::reference();
    // A partial group names the missing parameter.
    let mut v = reference.as_value().clone();
    v["effects"] = serde_json::json!({"gg_heat_loss": {"hc_extra": {"value": 1e3, "unit": "W/m2K"}}});
    let e = DeviceConfig::from_value(v, "partial").unwrap_err();
    assert!(matches!(e, ConfigError::Missing { .. }), "{e}");
    assert_eq!(e.path(), Some("effects.gg_heat_loss.P_h"));
    // Out of range, in a unit that is not SI.
    let mut v = reference.as_value().clone();
    v["effects"] = serde_json::json!({"condensed_phase": {"x_condensed": {"value": 1.0, "unit": "-"}}});
    let e = DeviceConfig::from_value(v, "range").unwrap_err();
    assert!(matches!(e, ConfigError::OutOfRange { .. }), "{e}");
    assert_eq!(e.path(), Some("effects.condensed_phase.x_condensed"));
    let mut v = reference.as_value().clone();
    v["effects"] = serde_json::json!({"mount_compliance": {
        "f_mount": {"value": 1.5, "unit": "kHz"}, "zeta_mount": {"value": 0.3, "unit": "-"}}});
    let khz = DeviceConfig::from_value(v, "khz").unwrap();
    assert_eq!(khz.get("effects.mount_compliance.f_mount").unwrap(), 1500.0);
    // An unknown effect gets the did-you-mean, in the file and through the API.
    let mut v = reference.as_value().clone();
    v["effects"] = serde_json::json!({"seal_blowbye": {}});
    match DeviceConfig::from_value(v, "typo").unwrap_err() {
        ConfigError::Unknown { path, suggestion, .. } => {
            assert_eq!(path, "effects.seal_blowbye");
            assert_eq!(suggestion.as_deref(), Some("seal_blowby"));
        }
        e => panic!("{e}"),
    }
    let mut cfg = reference.clone();
    match cfg.enable_effect("ignition_dely").unwrap_err() {
        ConfigError::Unknown { suggestion, .. } => assert_eq!(suggestion.as_deref(), Some("ignition_delay")),
        e => panic!("{e}"),
    }
    assert!(cfg.disable_effect("nonsense").is_err());
    assert_eq!(cfg, reference);
    // A snag that ends before it starts, and an effect without anything to act on.
    cfg.enable_effect("pack_snag").unwrap();
    let before = cfg.clone();
    cfg.set("effects.pack_snag.x_end", 0.01).unwrap();
    let e = Device::from_config(&cfg).unwrap_err();
    assert!(matches!(e, ConfigError::Inconsistent { .. }), "{e}");
    assert_eq!(e.path(), Some("effects.pack_snag.x_start"));
    let mut v = before.as_value().clone();
    v["test"]["kind"] = "closed_bomb".into();
    v["test"]["ground"] = false.into();
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 250e-6, "unit": "m3"}, "A_tank": {"value": 0.025, "unit": "m2"}});
    let e = DeviceConfig::from_value(v, "bomb").unwrap_err();
    assert_eq!(e.path(), Some("effects.pack_snag"), "{e}");
}

// ---- the model with each effect on -------------------------------------------------------------

#[test]
fn each_effect_changes_its_channel_and_the_balances_still_close() {
    let base = run(&Device::reference(), Formulation::Ida, 1e-8);
    for (name, params, channel, least) in STRONG {
        let r = run(&device(&config_with(&[(name, params)])), Formulation::Ida, 1e-8);
        assert!(r.outcome.complete(), "{name}: {}", r.outcome.reason());
        assert!(
            r.balances_within_bound(),
            "{name}: residuals {:e} {:e}",
            r.summary.mass_residual,
            r.summary.energy_residual
        );
        // The usual level: the reference run has them below 1e-8 at this tolerance.
        assert!(r.summary.mass_residual < 1e-12 && r.summary.energy_residual < 1e-7, "{name}: {:?}", r.summary);
        let d = max_rel_difference(&r, &base, channel);
        assert!(d > *least, "{name}: {channel} changes by {d:e} only");
    }
}

#[test]
fn mount_compliance_changes_the_load_cell_reading_and_nothing_else() {
    let base = run(&Device::reference(), Formulation::Ida, 1e-8);
    let (_, params, _, _) = STRONG.iter().find(|s| s.0 == "mount_compliance").unwrap();
    let r = run(&device(&config_with(&[("mount_compliance", params)])), Formulation::Ida, 1e-8);
    for channel in ["p_gg", "p_pl", "v_pack", "reaction_force_pressure"] {
        assert!(max_rel_difference(&r, &base, channel) < 1e-5, "{channel}");
    }
    // The ringing after the step at E2: the reading overshoots the tared load.
    let (y_max, _) = peak(&r, "mount_load");
    let (f_max, _) = peak(&base, "mount_load");
    assert!(y_max > 1.2 * f_max, "reading {y_max} N against the load's {f_max} N");
}

#[test]
fn ida_and_cvode_agree_with_each_effect_on() {
    for (name, params, _, _) in STRONG {
        let dev = device(&config_with(&[(name, params)]));
        let o = |f| RunOptions::new(f, 1e-9);
        let a = simulate_metrics(&dev, &o(Formulation::Ida)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let b = simulate_metrics(&dev, &o(Formulation::Cvode)).unwrap_or_else(|e| panic!("{name}: {e}"));
        for code in 1..=4 {
            let (ta, tb) = (a.thesis_event_time(code).unwrap(), b.thesis_event_time(code).unwrap());
            assert!((ta - tb).abs() < 1e-7, "{name}: E{code} IDA {ta:e} s, CVODE {tb:e} s");
        }
        let (sa, sb) = (&a.summary, &b.summary);
        for (what, va, vb) in [
            ("p_gg_max", sa.p_gg_max.value, sb.p_gg_max.value),
            ("p_pl_max", sa.p_pl_max.value, sb.p_pl_max.value),
            ("force_max", sa.force_max.value, sb.force_max.value),
            ("v_exit", sa.v_exit_m_s.unwrap(), sb.v_exit_m_s.unwrap()),
        ] {
            assert!(rel(vb, va) < 1e-5, "{name}: {what} IDA {va:e}, CVODE {vb:e}");
        }
    }
}

/// Exact Jacobian entries of the DAE residual with every effect on against difference
/// quotients, at every tenth solver step of a run, with three steps (the state's scale times
/// 1e-7, 1e-9, 1e-11). An entry must agree with the central quotient of one step, or with one
/// of its one-sided quotients (a kink right at the state: the exact Jacobian takes the branch
/// the real part is on), within 1e-5 relative plus the quotient's round-off
/// `64 eps M_i / h` (`M_i` the size of the terms of residual i, as in tests/jacobian.rs). Returns the number of
/// mismatched entries and the number compared.
fn jacobian_mismatches(dev: &Device, wrong_column: Option<usize>) -> (usize, usize) {
    let mut o = RunOptions::new(Formulation::Ida, 1e-8);
    o.record = true;
    let trace = trace_states(dev, &o).unwrap();
    let params = Arc::new(ModelParams::new(dev).unwrap());
    let (mut bad, mut compared) = (0, 0);
    for point in trace.iter().step_by(10) {
        let mut form = DaeForm { params: params.clone(), phase: point.phase };
        let y = &point.state;
        let mut exact = vec![0.0; N_DAE * N_DAE];
        if form.jacobian_entries(point.time_s, 0.0, y, |i, j, v| exact[i * N_DAE + j] = v).is_err() {
            continue;
        }
        if let Some(j) = wrong_column {
            for i in 0..N_DAE {
                exact[i * N_DAE + j] *= 1.01;
            }
        }
        let yp = vec![0.0; N_DAE];
        let mut res = |y: &[f64]| {
            let mut r = vec![0.0; N_DAE];
            form.residual(point.time_s, y, &yp, &mut r).ok().map(|_| r)
        };
        let Some(r0) = res(y) else { continue };
        // The size of the terms each residual is made of, for its round-off (tests/jacobian.rs).
        let magnitude: Vec<f64> = (0..N_DAE)
            .map(|i| {
                r0[i].abs()
                    + (0..N_DAE).map(|j| (exact[i * N_DAE + j] * y[j].abs().max(STATES[j].typical)).abs()).sum::<f64>()
            })
            .collect();
        for j in 0..N_DAE {
            // Quotients with steps from the state's scale down to a ten-thousandth of it: the
            // orifice law at equal pressures (a leak before E1) varies on the scale of its
            // regularisation, 1e-6 p, finer than the first step.
            let mut levels = Vec::new();
            for factor in [1.0, 1e-2, 1e-4] {
                let h = 1e-7 * factor * y[j].abs().max(STATES[j].typical);
                let (mut up, mut down) = (y.clone(), y.clone());
                up[j] += h;
                down[j] -= h;
                let (Some(ru), Some(rd)) = (res(&up), res(&down)) else { continue };
                levels.push((up[j] - y[j], y[j] - down[j], ru, rd));
            }
            for i in 0..N_DAE {
                let e = exact[i * N_DAE + j];
                compared += 1;
                let agrees = levels.iter().any(|(hu, hd, ru, rd)| {
                    let central = (ru[i] - rd[i]) / (hu + hd);
                    let forward = (ru[i] - r0[i]) / hu;
                    let backward = (r0[i] - rd[i]) / hd;
                    let roundoff = 64.0 * f64::EPSILON * magnitude[i] / hu.min(*hd);
                    let scale = roundoff + 1e-5 * e.abs().max(central.abs());
                    [central, forward, backward].iter().any(|q| (e - q).abs() <= scale)
                });
                // Quotients that grow like 1/h are round-off of a cancellation (the tared
                // mount load of a stuck stack is the gas force less the friction that holds
                // it), not a derivative.
                let central = |(hu, hd, ru, rd): &(f64, f64, Vec<f64>, Vec<f64>)| (ru[i] - rd[i]) / (hu + hd);
                let round_off = levels.len() == 3
                    && central(&levels[1]).abs() > 10.0 * central(&levels[0]).abs()
                    && central(&levels[2]).abs() > 10.0 * central(&levels[1]).abs();
                if !agrees && !round_off {
                    bad += 1;
                    if std::env::var("EFF_DEBUG").is_ok() {
                        let (hu, hd, ru, rd) = &levels[0];
                        eprintln!(
                            "t {:e} ({}, {}) exact {e:e} central {:e} phase {:?}",
                            point.time_s,
                            STATES[i].name,
                            STATES[j].name,
                            (ru[i] - rd[i]) / (hu + hd),
                            point.phase
                        );
                    }
                }
            }
        }
    }
    (bad, compared)
}

fn all_effects_device() -> Device {
    let strong: Vec<(&str, &[(&str, f64)])> = STRONG.iter().map(|s| (s.0, s.1)).collect();
    device(&config_with(&strong))
}

#[test]
fn exact_jacobian_matches_difference_quotients_with_every_effect_on() {
    let dev = all_effects_device();
    let (bad, compared) = jacobian_mismatches(&dev, None);
    assert!(compared > 10_000, "only {compared} entries compared");
    assert_eq!(bad, 0, "{bad} of {compared} entries disagree");
}

#[test]
fn the_jacobian_comparison_catches_a_wrong_derivative() {
    // 1 % off in the plenum-pressure column, which every plenum flow and force depends on.
    let (bad, _) = jacobian_mismatches(&all_effects_device(), Some(P_PL));
    assert!(bad > 10, "a wrong column went unnoticed ({bad} mismatches)");
}

// ---- analytic limits --------------------------------------------------------------------------

#[test]
fn a_vanishing_leak_converges_to_the_run_without_it() {
    let o = RunOptions::new(Formulation::Ida, 1e-10);
    let base = simulate_metrics(&Device::reference(), &o).unwrap();
    let with = |a: f64| {
        let r = simulate_metrics(&device(&config_with(&[("seal_blowby", &[("effects.seal_blowby.A_leak", a)])])), &o);
        r.unwrap()
    };
    let v_exit = |r: &pddsim::model::simulate::RunMetrics| r.summary.v_exit_m_s.unwrap();
    let d = |a: f64| rel(v_exit(&with(a)), v_exit(&base));
    let (d_small, d_tiny) = (d(1e-7), d(1e-10));
    // First order in the area: a thousandth of the area, about a thousandth of the change.
    assert!(d_small > 5e-5, "a leak of 1e-7 m2 changes the exit velocity by {d_small:e} only");
    assert!(d_tiny < 1e-6, "a leak of 1e-10 m2 changes the exit velocity by {d_tiny:e}");
    assert!(d_tiny < 1e-2 * d_small, "{d_tiny:e} against {d_small:e}");
}

#[test]
fn the_iced_stack_starts_when_the_plenum_force_reaches_friction_plus_breakaway() {
    let f_b = 2000.0;
    let cfg = config_with(&[("piston_breakaway", &[("effects.piston_breakaway.F_breakaway", f_b)])]);
    let dev = device(&cfg);
    let r = run(&dev, Formulation::Ida, 1e-10);
    let base = run(&Device::reference(), Formulation::Ida, 1e-10);
    let start = |r: &RunResult| r.events.iter().find(|e| e.name() == "stack starts moving").unwrap().clone();
    let (ev, ev0) = (start(&r), start(&base));
    assert!(ev.time_s > ev0.time_s, "the ice does not delay the start");
    // At rest on the base (x = 0, v = 0) the stack's drive is (p - P_op) A less the pack
    // spring C_pack (its F(0)) and the weight; the limit is two O-rings plus the pack-wall
    // friction mu nu (p - P_op) A (eq 3.86 at x = 0) plus the ice.
    let m = &dev.mortar;
    let a = std::f64::consts::PI / 4.0 * m.tube.bore_diameter_m.powi(2);
    let seals = ORingSeal::new(
        m.seals.modulus_pa,
        m.seals.squeeze_m,
        m.seals.cross_section_m,
        m.seals.contact_area_m2,
        m.seals.mu,
    )
    .friction_n(2);
    let weight = (m.piston.mass_kg + m.pack.mass_kg + m.lid.mass_kg) * dev.environment.gravity.g_m_s2;
    let p_op = dev.environment.operation.pressure_pa;
    let dp = (m.pack.spring_c_n + weight + seals + f_b) / (a * (1.0 - m.pack.wall_mu * m.pack.nu));
    let p_pl = ev.state[P_PL];
    assert!(rel(p_pl - p_op, dp) < 1e-6, "p_pl - P_op at the start {:.9e} Pa, by hand {dp:.9e} Pa", p_pl - p_op);
}

/// The closed bomb with adiabatic walls, and optionally a condensed fraction.
fn adiabatic_bomb(x_condensed: Option<f64>) -> Device {
    let mut v = DeviceConfig::reference().as_value().clone();
    v["test"]["kind"] = "closed_bomb".into();
    v["test"]["ground"] = false.into();
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 250e-6, "unit": "m3"}, "A_tank": {"value": 0.025, "unit": "m2"}});
    v["model"]["heat_loss"] = false.into();
    let mut cfg = DeviceConfig::from_value(v, "adiabatic bomb").unwrap();
    if let Some(x) = x_condensed {
        cfg.enable_effect("condensed_phase").unwrap();
        cfg.set("effects.condensed_phase.x_condensed", x).unwrap();
    }
    device(&cfg)
}

/// Settled pressure of the adiabatic closed bomb by hand (docs/effects.md §8): all the gas
/// in V_tot = free V_cc + V_pcc + V_tank at one temperature, U = sum m_i cv_i T and
/// p (V_tot - sum b_i m_i) = T sum m_i R_i, with the gas fraction (1 - x) of the charge.
fn settled_pressure_by_hand(dev: &Device, x: f64) -> f64 {
    let gg = &dev.gas_generator;
    let env = &dev.environment;
    let ru = 8.314_462_618;
    let species = |m_mol: f64, gamma: f64, b: f64| {
        let r = ru / m_mol;
        (r, r / (gamma - 1.0), b)
    };
    let air = species(env.air.molar_mass_kg_mol, env.air.gamma, env.air.covolume_m3_kg);
    let prod = species(gg.propellant.molar_mass_kg_mol, gg.propellant.gamma, gg.propellant.covolume_m3_kg);
    let init = species(gg.initiators.molar_mass_kg_mol, gg.initiators.gamma, gg.initiators.covolume_m3_kg);
    let v_cc = gg.chamber.combustion_volume_m3 - gg.propellant.load_mass_kg / gg.propellant.solid_density_kg_m3;
    let v_tot = gg.chamber.combustion_volume_m3 + gg.chamber.post_volume_m3 + dev.test.tank.unwrap().volume_m3;
    // Air: sealed in V_cc at assembly, open at operation elsewhere; all conditioned to T_op.
    let t_op = env.operation.temperature_k;
    let air_mass = |p: f64, t: f64, v: f64| p * v / (air.0 * t + air.2 * p);
    let m_air = air_mass(env.assembly.pressure_pa, env.assembly.temperature_k, v_cc)
        + air_mass(env.operation.pressure_pa, t_op, gg.chamber.post_volume_m3 + dev.test.tank.unwrap().volume_m3);
    let m_prod = (1.0 - x) * gg.propellant.load_mass_kg;
    let m_init = f64::from(gg.initiators.n_init) * gg.initiators.gas_mass_kg;
    let u = m_air * air.1 * t_op
        + m_prod * prod.1 * gg.propellant.flame_temperature_k
        + m_init * init.1 * gg.initiators.gas_temperature_k;
    let t = u / (m_air * air.1 + m_prod * prod.1 + m_init * init.1);
    t * (m_air * air.0 + m_prod * prod.0 + m_init * init.0)
        / (v_tot - m_air * air.2 - m_prod * prod.2 - m_init * init.2)
}

#[test]
fn a_condensed_fraction_scales_the_closed_bomb_pressure_as_derived() {
    let o = RunOptions::new(Formulation::Ida, 1e-9);
    let x = 0.2;
    let (d0, dx) = (adiabatic_bomb(None), adiabatic_bomb(Some(x)));
    let (r0, rx) = (simulate_metrics(&d0, &o).unwrap(), simulate_metrics(&dx, &o).unwrap());
    assert!(rx.summary.mass_residual < 1e-12 && rx.summary.energy_residual < 1e-7, "{:?}", rx.summary);
    let (p0, px) = (r0.summary.p_pl_end_pa, rx.summary.p_pl_end_pa);
    let (h0, hx) = (settled_pressure_by_hand(&d0, 0.0), settled_pressure_by_hand(&dx, x));
    // The by-hand state mixes the two volumes at one temperature; the model's GG and tank
    // settle at one pressure with two temperatures, within a percent of it.
    assert!(rel(p0, h0) < 1e-2 && rel(px, hx) < 1e-2, "model {p0:e} {px:e}, by hand {h0:e} {hx:e}");
    // The ratio, where that approximation cancels, to a few tenths of a percent; the effect
    // itself is about 20 %.
    let (model, by_hand) = (px / p0, hx / h0);
    assert!((model - by_hand).abs() < 3e-3, "p(x)/p(0): model {model:.6}, by hand {by_hand:.6}");
    assert!(model < 0.85, "the condensed fraction barely lowers the pressure ({model})");
}

#[test]
fn the_load_cell_filter_overshoots_a_step_as_a_second_order_system() {
    // The law the model integrates, driven by a unit step, by classical Runge-Kutta.
    for zeta in [0.1, 0.3, 0.6] {
        let omega = 2.0 * std::f64::consts::PI * 1000.0;
        let (mut y, mut v, mut y_max) = (0.0f64, 0.0f64, 0.0f64);
        let dt = 1e-7;
        let f = |y: f64, v: f64| mount_filter_rates(omega, zeta, 1.0, y, v);
        for _ in 0..20_000 {
            let k1 = f(y, v);
            let k2 = f(y + 0.5 * dt * k1.0, v + 0.5 * dt * k1.1);
            let k3 = f(y + 0.5 * dt * k2.0, v + 0.5 * dt * k2.1);
            let k4 = f(y + dt * k3.0, v + dt * k3.1);
            y += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            y_max = y_max.max(y);
        }
        let overshoot = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        assert!((y_max - 1.0 - overshoot).abs() < 1e-6, "zeta {zeta}: {} against {overshoot}", y_max - 1.0);
    }
}

#[test]
fn the_load_cell_does_not_start_the_stack_early() {
    // Regression: with the load cell's states in the Newton system, the stuck stack's travel
    // took round-off values below 0, where the no-contact spring law gave 0 instead of C_pack,
    // and the stack "started" 1.7 us early and chattered (IDA, rtol 1e-9, 1500 Hz).
    let cfg = config_with(&[(
        "mount_compliance",
        &[("effects.mount_compliance.f_mount", 1500.0), ("effects.mount_compliance.zeta_mount", 0.3)],
    )]);
    let o = RunOptions::new(Formulation::Ida, 1e-9);
    let with = simulate_metrics(&device(&cfg), &o).unwrap();
    let without = simulate_metrics(&Device::reference(), &o).unwrap();
    let names = |r: &pddsim::model::simulate::RunMetrics| r.events.iter().map(|e| e.name()).collect::<Vec<_>>();
    assert_eq!(names(&with), names(&without));
    for (a, b) in with.events.iter().zip(&without.events) {
        assert!((a.time_s - b.time_s).abs() < 1e-8, "{}: {:e} s against {:e} s", a.name(), a.time_s, b.time_s);
    }
}

// ---- the pressures and forces, the part of the evaluation the root functions read -------------

/// Every quantity `pressures_and_forces` fills must be the full evaluation's to the bit (the
/// event loop and the root functions take it in place of the full one), and the root values
/// from either must be the same bits.
fn check_pressures_and_forces(dev: &Device, options: &RunOptions, what: &str) {
    use pddsim::model::assembly::{evaluate, pressures_and_forces, Evaluation};
    use pddsim::model::events::root_values;
    use pddsim::model::state::{
        Algebraic, N_DIFF, V_PACK, V_PISTON, W_DAMPER, W_DRAG, W_FRICTION, X_PACK, X_PISTON, YDOT_MOUNT, Y_MOUNT,
    };
    let params = ModelParams::new(dev).unwrap();
    let points = trace_states(dev, options).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(points.len() > 100, "{what}: only {} points", points.len());
    let fields = |ev: &Evaluation| {
        let mut v = vec![
            ev.p_gg_pa,
            ev.p_pl_pa,
            ev.t_gg_k,
            ev.t_pl_k,
            ev.v_gg_m3,
            ev.v_pl_m3,
            ev.m_gg_kg,
            ev.m_pl_kg,
            ev.vent_area_eff_m2,
            ev.force_gas_n,
            ev.force_spring_n,
            ev.force_damper_n,
            ev.friction_seals_n,
            ev.friction_pack_n,
            ev.gravity_piston_n,
            ev.gravity_pack_n,
            ev.drag_lid_n,
            ev.drag_piston_n,
            ev.drive_piston_n,
            ev.drive_pack_n,
            ev.friction_limit_piston_n,
            ev.friction_limit_pack_n,
            ev.accel_piston_m_s2,
            ev.accel_pack_m_s2,
            ev.compression_m,
            ev.reaction_force_n,
            ev.reaction_force_pressure_n,
            ev.mount_load_tared_n,
            ev.mount_load_n,
        ];
        // The rates the mechanics and the load cell write.
        v.extend(
            [X_PISTON, V_PISTON, X_PACK, V_PACK, W_FRICTION, W_DAMPER, W_DRAG, Y_MOUNT, YDOT_MOUNT]
                .map(|i| ev.rates[i]),
        );
        v.into_iter().map(f64::to_bits).collect::<Vec<_>>()
    };
    let mut compared = 0;
    for p in &points {
        let x = &p.state[..N_DIFF];
        let z = Algebraic::from_dae(&p.state);
        let (Ok(full), Ok(part)) =
            (evaluate(&params, &p.phase, p.time_s, x, &z), pressures_and_forces(&params, &p.phase, p.time_s, x, &z))
        else {
            panic!("{what}: an evaluation failed at t = {:e} s", p.time_s);
        };
        assert_eq!(fields(&full), fields(&part), "{what}: t = {:e} s", p.time_s);
        let bits = |g: [f64; _]| g.map(f64::to_bits);
        assert_eq!(
            bits(root_values(&params, &p.phase, p.time_s, x, &full)),
            bits(root_values(&params, &p.phase, p.time_s, x, &part)),
            "{what}: root values at t = {:e} s",
            p.time_s
        );
        compared += 1;
    }
    assert_eq!(compared, points.len());
}

#[test]
fn the_pressures_and_forces_are_the_full_evaluations_bits_with_every_effect_and_in_flight() {
    let mut to_e4 = RunOptions::new(Formulation::Ida, 1e-6);
    to_e4.dt_output_s = 1e-5;
    check_pressures_and_forces(&Device::reference(), &to_e4, "reference");
    for (name, params, _, _) in STRONG {
        check_pressures_and_forces(&device(&config_with(&[(name, params)])), &to_e4, name);
    }
    let mut flight = RunOptions::new(Formulation::Cvode, 1e-6);
    flight.stop_at_e4 = false;
    flight.t_end_s = Some(30.0);
    check_pressures_and_forces(&Device::reference(), &flight, "flight to the ground");
    let mut v = DeviceConfig::reference().as_value().clone();
    v["test"]["kind"] = "closed_bomb".into();
    v["test"]["ground"] = false.into();
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 250e-6, "unit": "m3"}, "A_tank": {"value": 0.025, "unit": "m2"}});
    let bomb = device(&DeviceConfig::from_value(v, "bomb").unwrap());
    check_pressures_and_forces(&bomb, &RunOptions::new(Formulation::Ida, 1e-6), "closed bomb");
}
