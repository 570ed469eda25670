//! The model's switches and test configurations, each run end to end: flight to the ground,
//! piston capture, closed bomb, Mars flight conditions, and the legacy initiator mode (one
//! regression test per bug fixed, named after what broke).

use pddsim::config::{Device, DeviceConfig, OptionValue};
use pddsim::model::{simulate, Formulation, RunOptions, RunResult};

fn device(edit: impl FnOnce(&mut serde_json::Value)) -> Device {
    let mut v = DeviceConfig::reference().as_value().clone();
    edit(&mut v);
    let cfg = DeviceConfig::from_value(v, "test").expect("edited device is valid");
    Device::from_config(&cfg).expect("device builds")
}

fn run(device: &Device, formulation: Formulation, rtol: f64, edit: impl FnOnce(&mut RunOptions)) -> RunResult {
    let mut o = RunOptions::new(formulation, rtol);
    edit(&mut o);
    simulate(device, &o).unwrap_or_else(|e| panic!("run failed: {e}"))
}

/// Time of the thesis' event E`code`.
fn time(r: &RunResult, code: u8) -> f64 {
    r.thesis_event_time(code)
        .unwrap_or_else(|| panic!("no event E{code}: {:?}", r.events.iter().map(|e| e.name()).collect::<Vec<_>>()))
}

#[test]
fn ground_test_followed_to_the_ground_reaches_e5_then_e6() {
    let d = Device::reference();
    let r = run(&d, Formulation::Ida, 1e-8, |o| {
        o.stop_at_e4 = false;
        o.t_end_s = Some(30.0);
    });
    let (e4, e5, e6) = (time(&r, 4), time(&r, 5), time(&r, 6));
    assert!(e4 < e5 && e5 < e6, "{e4} {e5} {e6}");
    // Ballistic bounds for a 43 m/s launch under gravity: drag shortens the climb and
    // lengthens the fall relative to the climb.
    let v0 = r.summary.v_exit_m_s.unwrap();
    let t_vacuum = v0 / 9.80665;
    assert!(e5 < t_vacuum && e5 > 0.5 * t_vacuum, "apex at {e5} s, vacuum {t_vacuum} s");
    assert!(e6 - e5 > e5 - e4, "fall {} s shorter than climb {} s", e6 - e5, e5 - e4);
    // The sabot has its own drag: it falls behind the pack instead of striking it again and
    // again (hundreds of contact events before piston drag was modelled).
    let strikes = r.events.iter().filter(|e| e.name() == "pack strikes the piston").count();
    assert!(strikes <= 2, "{strikes} strikes");
    assert!(r.summary.energy_residual <= 1e-6, "{}", r.summary.energy_residual);
    assert!(r.summary.mass_residual <= 1e-12);
}

#[test]
fn captured_piston_stops_at_the_stroke_end_and_vents_through_the_gap() {
    let free = run(&Device::reference(), Formulation::Ida, 1e-8, |_| {});
    let d = device(|v| v["model"]["piston_capture"] = serde_json::json!(true));
    let r = run(&d, Formulation::Ida, 1e-8, |_| {});
    let e3 = r.events.iter().find(|e| e.name().starts_with("E3")).unwrap();
    let after = r.steps.time_s.iter().position(|&t| t > e3.time_s + 1e-4).unwrap();
    let x = r.steps.channel("x_piston").unwrap();
    let stroke_end = d.mortar.tube.stroke_m + d.mortar.piston.skirt_m;
    assert!((x[after] - stroke_end).abs() < 1e-9, "captured piston at {} m", x[after]);
    assert_eq!(r.steps.channel("v_piston").unwrap()[after], 0.0);
    // The skirt gap alone vents far more slowly than the open bore.
    assert!(time(&r, 4) > 5.0 * time(&free, 4), "{} vs {}", time(&r, 4), time(&free, 4));
    assert!(r.summary.energy_residual <= 1e-6, "the impact is booked: {}", r.summary.energy_residual);
}

#[test]
fn closed_bomb_tank_reaches_the_equilibrium_of_the_gas_generator() {
    let d = device(|v| {
        v["test"]["kind"] = serde_json::json!("closed_bomb");
        v["test"]["ground"] = serde_json::json!(false);
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": 100.0, "unit": "cm3"},
            "A_tank": {"value": 0.012, "unit": "m2"}
        });
    });
    let r = run(&d, Formulation::Ida, 1e-9, |o| o.t_end_s = Some(0.2));
    let p_gg = r.steps.channel("p_gg").unwrap();
    let p_pl = r.steps.channel("p_pl").unwrap();
    let n = p_gg.len() - 1;
    // Long after burnout the gas generator and the tank share one pressure, falling as the
    // walls take the heat.
    assert!((p_gg[n] - p_pl[n]).abs() <= 1e-3 * p_pl[n], "{} vs {}", p_gg[n], p_pl[n]);
    assert!(r.summary.p_pl_max.value > 1e7 && r.summary.p_pl_max.value < r.summary.p_gg_max.value);
    assert!(p_pl[n] < r.summary.p_pl_max.value);
    assert!(r.thesis_event_time(2).is_none() && r.thesis_event_time(3).is_none());
    assert!(r.summary.mass_residual <= 1e-12 && r.summary.energy_residual <= 1e-6);
}

#[test]
fn mars_flight_conditions_run_with_both_formulations() {
    let d = device(|v| {
        v["test"]["kind"] = serde_json::json!("flight");
        v["test"]["ground"] = serde_json::json!(false);
        v["environment"]["operation"]["P_op"]["value"] = serde_json::json!(600.0);
        v["environment"]["operation"]["T_op"]["value"] = serde_json::json!(220.0);
        v["environment"]["gravity"]["g"]["value"] = serde_json::json!(3.71);
        v["environment"]["gravity"]["flight_path_angle"]["value"] = serde_json::json!(0.5);
    });
    let a = run(&d, Formulation::Ida, 1e-10, |_| {});
    let b = run(&d, Formulation::Cvode, 1e-10, |_| {});
    for code in 1..=4 {
        assert!((time(&a, code) - time(&b, code)).abs() < 1e-8, "E{code}");
    }
    // Cold propellant and near-vacuum: a slower burst than the ground test at 21 C.
    let ground = run(&Device::reference(), Formulation::Ida, 1e-8, |_| {});
    assert!(time(&a, 1) > time(&ground, 1));
}

#[test]
fn legacy_initiator_mode_runs_with_ida_at_every_tolerance() {
    // Broke: with no initiator gas, a component mass at zero went negative by round-off in
    // Newton iterates, the model rejected the trial state, and IDA stopped with IDA_CONV_FAIL.
    let mut cfg = DeviceConfig::reference();
    cfg.set_option("model.initiator_model", OptionValue::Choice("legacy_pressure".into())).unwrap();
    let d = Device::from_config(&cfg).unwrap();
    for rtol in [1e-4, 1e-6, 1e-8, 1e-10] {
        let r = run(&d, Formulation::Ida, rtol, |_| {});
        assert!(time(&r, 1) < time(&r, 4), "rtol {rtol}");
        assert!(r.summary.mass_residual <= 1e-12, "rtol {rtol}");
    }
    let c = run(&d, Formulation::Cvode, 1e-10, |_| {});
    let i = run(&d, Formulation::Ida, 1e-10, |_| {});
    assert!((time(&c, 2) - time(&i, 2)).abs() < 1e-8);
}

#[test]
fn no_initiator_gas_source_runs_with_ida() {
    // The same failure with the source model and a negligible initiator charge.
    let d = device(|v| v["gas_generator"]["initiators"]["m_init_gas"]["value"] = serde_json::json!(1e-9));
    for rtol in [1e-4, 1e-6, 1e-8] {
        let r = run(&d, Formulation::Ida, rtol, |_| {});
        assert!(r.thesis_event_time(1).is_some(), "rtol {rtol}");
    }
}
