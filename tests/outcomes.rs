//! How runs end: no run that fails quietly or records more than anyone can keep. One test per
//! thing that broke, named after it.

use pddsim::config::{Device, DeviceConfig};
use pddsim::model::events::EventKind;
use pddsim::model::simulate::{balance_bound, RunOutcome, SimError, DT_FLIGHT_DEFAULT_S};
use pddsim::model::{simulate, Formulation, RunOptions, RunResult};

fn device(edit: impl FnOnce(&mut serde_json::Value)) -> Device {
    let mut v = DeviceConfig::reference().as_value().clone();
    edit(&mut v);
    let cfg = DeviceConfig::from_value(v, "test").expect("edited device is valid");
    Device::from_config(&cfg).expect("device builds")
}

fn run(device: &Device, rtol: f64, edit: impl FnOnce(&mut RunOptions)) -> RunResult {
    let mut o = RunOptions::new(Formulation::Ida, rtol);
    edit(&mut o);
    simulate(device, &o).unwrap_or_else(|e| panic!("run failed: {e}"))
}

fn closed_bomb(edit: impl FnOnce(&mut serde_json::Value)) -> Device {
    device(|v| {
        v["test"]["kind"] = "closed_bomb".into();
        v["test"]["ground"] = false.into();
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": 100.0, "unit": "cm3"},
            "A_tank": {"value": 0.012, "unit": "m2"}
        });
        edit(v);
    })
}

#[test]
fn closed_bomb_ends_when_the_gas_generator_has_fallen_to_the_tank_pressure_after_burnout() {
    // Broke: the closed bomb had no end; it ran to t_max = 1 s (a 30 MB archive).
    let dev = closed_bomb(|_| {});
    let r = run(&dev, 1e-10, |_| {});
    let burnout = r.event_time(EventKind::GrainBurnout).expect("grain burnout");
    let settled = r.event_time(EventKind::TankSettled).expect("tank settled");
    assert!(burnout < settled && settled < 0.1, "burnout {burnout} s, settled {settled} s");
    assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::TankSettled));
    assert_eq!(r.t_final_s, settled);
    let n = r.steps.len() - 1;
    let (p_gg, p_pl) = (r.steps.channel("p_gg").unwrap()[n], r.steps.channel("p_pl").unwrap()[n]);
    // Settled: the gas generator within numerics.E4_tol of the tank (docs/model.md §11), which
    // it approaches only asymptotically, so the root is on the tolerance and not at 0.
    let e4_tol = dev.numerics.e4_tol;
    assert!(
        ((p_gg - p_pl) / p_pl - e4_tol).abs() <= 1e-9 * e4_tol,
        "at the end {p_gg} Pa in the GG, {p_pl} Pa in the tank, E4_tol {e4_tol}"
    );
    // The tank pressure peaks after burnout, as the last gas flows in, and has passed its peak
    // (the walls take the heat) when the flow stops.
    let peak = r.summary.p_pl_max;
    assert!(burnout < peak.time_s && peak.time_s <= settled, "tank peak at {} s", peak.time_s);
    assert_eq!(r.summary.p_pl_end_pa, p_pl);
    assert!(p_pl <= peak.value && p_pl > 0.99 * peak.value, "{p_pl} vs peak {}", peak.value);
    assert!(r.balances_within_bound());
}

#[test]
fn closed_bomb_whose_burst_disk_never_opens_is_incomplete() {
    let d = closed_bomb(|v| v["gas_generator"]["chamber"]["P_burst"]["value"] = 1e4.into());
    let d_closed = closed_bomb(|v| v["gas_generator"]["chamber"]["P_burst"]["value"] = 1e12.into());
    // An early burst still settles; a burst disk that holds leaves the tank at ambient.
    assert!(run(&d, 1e-8, |_| {}).outcome.complete());
    let r = run(&d_closed, 1e-8, |o| o.t_end_s = Some(0.05));
    assert_eq!(
        r.outcome,
        RunOutcome::EndTime { t_end_s: 0.05, missing: vec![EventKind::BurstDisk, EventKind::TankSettled] }
    );
    assert!(r.outcome.reason().contains("E1 burst disk"), "{}", r.outcome.reason());
}

#[test]
fn run_that_never_breaks_the_pins_ends_incomplete_naming_the_missing_events() {
    // Broke: F_pin = 1e6 N (or a 0.01 mm orifice) ran to t_max and finished like any run.
    let strong_pins = device(|v| v["mortar"]["shear_pins"]["F_pin"]["value"] = 1e6.into());
    let tiny_orifice = device(|v| {
        v["gas_generator"]["orifices"]["D_orifice"]["value"] = 0.01.into();
        v["gas_generator"]["orifices"]["D_orifice"]["unit"] = "mm".into();
    });
    for d in [strong_pins, tiny_orifice] {
        let r = run(&d, 1e-8, |_| {});
        assert!(!r.outcome.complete());
        assert_eq!(
            r.outcome,
            RunOutcome::EndTime {
                t_end_s: 1.0,
                missing: vec![EventKind::ShearPins, EventKind::StrokeEnd, EventKind::VentComplete]
            }
        );
        let reason = r.outcome.reason();
        assert!(reason.contains("end time 1 s") && reason.contains("E2 shear pins"), "{reason}");
    }
}

#[test]
fn reference_run_reaches_e4_with_its_balances_far_inside_their_bound() {
    let r = run(&Device::reference(), 1e-10, |_| {});
    assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::VentComplete));
    assert_eq!(r.balance_bound(), 1e-8);
    assert!(r.balances_within_bound());
    // A factor 100 above the reference's own residual, so the bound catches real failures only.
    assert!(r.summary.energy_residual < r.balance_bound() / 100.0, "{:e}", r.summary.energy_residual);
    let mut flight = RunOptions::new(Formulation::Cvode, 1e-6);
    flight.stop_at_e4 = false;
    flight.t_end_s = Some(10.0);
    let f = simulate(&Device::reference(), &flight).unwrap();
    assert_eq!(f.outcome, RunOutcome::Terminal(EventKind::Ground));
    assert!(f.balances_within_bound(), "{:e}", f.summary.energy_residual);
}

#[test]
fn a_balance_beyond_its_bound_is_a_failure() {
    // Broke: mortar.pack.m_pack = 1e300 kg ran with exit 0 and an energy residual of 2.4e272.
    let d = device(|v| v["mortar"]["pack"]["m_pack"]["value"] = 1e300.into());
    let r = run(&d, 1e-10, |_| {});
    assert!(r.summary.energy_residual > 1e100, "{:e}", r.summary.energy_residual);
    assert!(!r.balances_within_bound());
    // The bound follows the tolerance asked, down to the round-off floor.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * b;
    assert!(close(balance_bound(1e-6, 1e-6), 1e-4));
    assert!(close(balance_bound(1e-6, 1e-3), 1e-1), "the looser of the two tolerances");
    assert!(close(balance_bound(1e-13, 1e-13), 1e-9), "the round-off floor");
}

#[test]
fn a_tolerance_outside_the_files_range_is_refused() {
    // Broke: rtol 0.5 was accepted (the file's numerics.rtol allows (0, 0.1]).
    for rtol in [0.5, 0.0, -1.0, f64::NAN] {
        let e = simulate(&Device::reference(), &RunOptions::new(Formulation::Ida, rtol)).unwrap_err();
        match e {
            SimError::Options(m) => assert!(m.contains("(0, 0.1]") && m.contains("numerics.rtol"), "{m}"),
            other => panic!("rtol {rtol}: {other}"),
        }
    }
}

#[test]
fn a_long_flight_records_the_ballistics_finely_and_the_flight_coarsely() {
    // Broke: `pdd run --flight --t-end 10 -o flight.h5` wrote 242 MB, the whole flight on the
    // 10 us grid of the interior ballistics.
    let r = run(&Device::reference(), 1e-8, |o| {
        o.stop_at_e4 = false;
        o.t_end_s = Some(10.0);
    });
    let e4 = r.thesis_event_time(4).unwrap();
    let e6 = r.thesis_event_time(6).unwrap();
    let t = &r.grid.time_s;
    let fine: Vec<f64> = t.iter().copied().filter(|&x| x <= e4).collect();
    let coarse: Vec<f64> = t.iter().copied().filter(|&x| x > e4).collect();
    assert_eq!(fine.len(), (e4 / 1e-5).floor() as usize + 1, "every 10 us to E4");
    for w in fine.windows(2) {
        assert!((w[1] - w[0] - 1e-5).abs() < 1e-12, "{w:?}");
    }
    assert_eq!(DT_FLIGHT_DEFAULT_S, 1e-3);
    assert!((coarse[0] / 1e-3 - (coarse[0] / 1e-3).round()).abs() < 1e-9, "on the multiples of 1 ms");
    for w in coarse.windows(2) {
        assert!((w[1] - w[0] - 1e-3).abs() < 1e-12, "{w:?}");
    }
    assert!(*coarse.last().unwrap() <= e6 && e6 - coarse.last().unwrap() < 1e-3);
    assert!(t.len() < 13_000, "{} points for {e6} s of flight", t.len());
}

#[test]
fn a_flight_grid_too_large_to_keep_is_refused_before_the_run() {
    let mut o = RunOptions::new(Formulation::Ida, 1e-8);
    o.stop_at_e4 = false;
    o.t_end_s = Some(30.0);
    o.dt_flight_s = 1e-6;
    let e = simulate(&Device::reference(), &o).unwrap_err();
    assert!(matches!(&e, SimError::Options(m) if m.contains("dt_flight")), "{e}");
    // Without curves the same run costs nothing more.
    o.record = false;
    assert!(simulate(&Device::reference(), &o).unwrap().outcome.complete());
}
