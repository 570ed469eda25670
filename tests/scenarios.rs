//! The thesis' chapter 5 ("Model Performances"): the eight scenarios of Table 19 and the
//! extremes of the chapter's introduction, each built as an edit of the reference device.
//!
//! Broke: a threshold that a state sits exactly on was decided by the last bit. The plenum
//! starts at P_op and is still there at E1, so whether "plenum above ambient" fired at E1 was
//! round-off: at -150 C it fired only at the next event, the pack-wall friction stayed off until
//! then, and the stack lifted off early on O-ring friction alone, logged a spurious "stack
//! stops" and lifted off again.

use std::time::Instant;

use pddsim::config::{Device, DeviceConfig};
use pddsim::model::events::{Body, EventKind, SlideChange};
use pddsim::model::simulate::RunOutcome;
use pddsim::model::{simulate, Formulation, RunOptions, RunResult};

/// The reference device's propellant load, g (data/reference.json, m_load 8.01 g); the thesis'
/// "Nominal" of Table 19 (its critical load 19.53 g is nominal + 143.75 %, so its nominal is
/// 8.01 g as well).
const NOMINAL_LOAD_G: f64 = 8.01;

/// Generous: every run here takes well under a second; the limit turns a hang into a failure.
const WALL_CLOCK_LIMIT_S: f64 = 120.0;

/// The reference device with `(path, value, unit)` edits, validated as a file would be.
fn device(edits: &[(&str, f64, &str)]) -> Device {
    let mut v = DeviceConfig::reference().as_value().clone();
    for (path, value, unit) in edits {
        let node = path.split('.').fold(&mut v, |node, seg| &mut node[seg]);
        node["value"] = (*value).into();
        node["unit"] = (*unit).into();
    }
    let cfg = DeviceConfig::from_value(v, "chapter 5").unwrap_or_else(|e| panic!("{edits:?}: {e}"));
    Device::from_config(&cfg).unwrap_or_else(|e| panic!("{edits:?}: {e}"))
}

fn run(device: &Device) -> RunResult {
    let mut o = RunOptions::new(Formulation::Ida, 1e-10);
    o.time_limit_s = Some(WALL_CLOCK_LIMIT_S);
    simulate(device, &o).unwrap_or_else(|e| panic!("run failed: {e}"))
}

fn names(r: &RunResult) -> Vec<String> {
    r.events.iter().map(|e| format!("{:.9} ms {}", e.time_s * 1e3, e.name())).collect()
}

/// One row of Table 19: propellant load as a factor of nominal, ground-test (conditioning)
/// temperature; the assembly temperature is 21 C in every row.
struct Scenario {
    name: &'static str,
    load_factor: f64,
    t_op_c: f64,
}

/// Thesis Table 19 ("Model Performance Scenarios"), rows 1 to 8 in order.
const TABLE_19: [Scenario; 8] = [
    // 1. Nominal: nominal load, 21 C.
    Scenario { name: "nominal", load_factor: 1.0, t_op_c: 21.0 },
    // 2. High propellant load: nominal + 87.5 %, 21 C.
    Scenario { name: "high propellant load", load_factor: 1.875, t_op_c: 21.0 },
    // 3. Low propellant load: nominal - 73.5 %, 21 C.
    Scenario { name: "low propellant load", load_factor: 0.265, t_op_c: 21.0 },
    // 4. Critical propellant load: nominal + 143.75 % (19.53 g), 21 C.
    Scenario { name: "critical propellant load", load_factor: 2.4375, t_op_c: 21.0 },
    // 5. Low temperature: nominal load, -150 C.
    Scenario { name: "low temperature", load_factor: 1.0, t_op_c: -150.0 },
    // 6. High temperature: nominal load, 300 C.
    Scenario { name: "high temperature", load_factor: 1.0, t_op_c: 300.0 },
    // 7. Extreme low: nominal - 73.5 %, -150 C.
    Scenario { name: "extreme low", load_factor: 0.265, t_op_c: -150.0 },
    // 8. Extreme high: nominal + 137.5 %, 300 C.
    Scenario { name: "extreme high", load_factor: 2.375, t_op_c: 300.0 },
];

fn scenario_device(s: &Scenario) -> Device {
    device(&[
        ("gas_generator.propellant.m_load", NOMINAL_LOAD_G * s.load_factor, "g"),
        ("environment.operation.T_op", s.t_op_c, "degC"),
        ("environment.assembly.T_as", 21.0, "degC"),
    ])
}

/// The events of the stack (piston, pack and lid before E2) changing between sticking and
/// sliding.
fn stack_changes(r: &RunResult) -> Vec<SlideChange> {
    r.events
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::Slide { body: Body::Stack, change } => Some(change),
            _ => None,
        })
        .collect()
}

#[test]
fn table_19_scenarios_have_their_event_sequence_with_the_plenum_above_ambient_at_e1() {
    for s in &TABLE_19 {
        let r = run(&scenario_device(s));
        let events = names(&r);
        let e = |code| r.thesis_event_time(code);
        let e1 = e(1).unwrap_or_else(|| panic!("{}: no E1 in {events:#?}", s.name));
        let e2 = e(2).unwrap_or_else(|| panic!("{}: no E2 in {events:#?}", s.name));
        assert!(e1 < e2, "{}: {events:#?}", s.name);

        // The plenum starts at P_op and stays there until the burst disk opens: it rises at E1,
        // decided by the direction of the flow that starts there, not by round-off.
        let above: Vec<f64> = r
            .events
            .iter()
            .filter(|ev| ev.kind == EventKind::PlenumAmbient { above: true })
            .map(|ev| ev.time_s)
            .collect();
        assert_eq!(above.first(), Some(&e1), "{}: plenum above ambient not at E1: {events:#?}", s.name);

        // Pushed by the rising plenum, the stack lifts off once and does not stop before E2 (no
        // spurious stop and restart when the pack-wall friction switches on late).
        assert_eq!(stack_changes(&r), [SlideChange::StartsMoving], "{}: {events:#?}", s.name);

        if s.name == "extreme low" {
            // Thesis section 5.1 (table of event timings): the extreme low scenario has no E3.
            // Here the pack leaves the tube but the piston stops short of the stroke end: the
            // run reaches its end time before E3 and E4, and says so.
            assert!(e(3).is_none() && e(4).is_none(), "{events:#?}");
            match &r.outcome {
                RunOutcome::EndTime { missing, .. } => {
                    assert_eq!(missing, &[EventKind::StrokeEnd, EventKind::VentComplete], "{events:#?}")
                }
                other => panic!("extreme low: outcome {other:?}"),
            }
            assert!(!r.outcome.complete());
            continue;
        }
        let e3 = e(3).unwrap_or_else(|| panic!("{}: no E3 in {events:#?}", s.name));
        let e4 = e(4).unwrap_or_else(|| panic!("{}: no E4 in {events:#?}", s.name));
        assert!(e2 < e3, "{}: {events:#?}", s.name);
        if s.name == "low propellant load" {
            // The plenum has expanded to within E4_tol of ambient before the stroke ends: the
            // vent has nothing to release, and E4 comes with E3.
            assert!(e3 <= e4, "{events:#?}");
        } else {
            assert!(e3 < e4, "{}: {events:#?}", s.name);
        }
        assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::VentComplete), "{}", s.name);
        assert!(r.balances_within_bound(), "{}: residuals {:?}", s.name, r.summary);
    }
}

#[test]
fn a_plenum_on_ambient_by_round_off_at_the_start_is_not_above_it() {
    // T_op = 213.15 K gives p_pl(0) = 600.0000000000001 Pa against P_op = 600 Pa: the table
    // showed "plenum above ambient 0.000000" and then missed the real rise at E1.
    let d = device(&[
        ("environment.operation.T_op", 213.15, "K"),
        ("environment.operation.P_op", 600.0, "Pa"),
        ("environment.gravity.g", 3.71, "m/s2"),
    ]);
    let r = run(&d);
    let events = names(&r);
    let e1 = r.thesis_event_time(1).expect("E1");
    let above: Vec<f64> =
        r.events.iter().filter(|e| matches!(e.kind, EventKind::PlenumAmbient { .. })).map(|e| e.time_s).collect();
    assert_eq!(above.first(), Some(&e1), "{events:#?}");
    assert!(r.outcome.complete(), "{:?}", r.outcome);
}

/// A chapter-5 extreme: the edits and what it is.
struct Extreme {
    name: &'static str,
    edits: &'static [(&'static str, f64, &'static str)],
}

/// The limits named in the introduction of the thesis' chapter 5: propellant loads from the
/// minimum tested 2 g to the critical 19.53 g (about 350 MPa) and beyond, ground-test
/// temperatures -150 C and 300 C, the operating pressure from 4 Pa to 6 MPa; and one or two
/// initiators (Table 3's n_init; the reference has two).
const EXTREMES: &[Extreme] = &[
    Extreme { name: "minimum load 2 g", edits: &[("gas_generator.propellant.m_load", 2.0, "g")] },
    Extreme { name: "critical load 19.53 g", edits: &[("gas_generator.propellant.m_load", 19.53, "g")] },
    Extreme { name: "beyond critical, 25 g", edits: &[("gas_generator.propellant.m_load", 25.0, "g")] },
    Extreme { name: "-150 C", edits: &[("environment.operation.T_op", -150.0, "degC")] },
    Extreme { name: "300 C", edits: &[("environment.operation.T_op", 300.0, "degC")] },
    Extreme { name: "one initiator", edits: &[("gas_generator.initiators.n_init", 1.0, "-")] },
    Extreme { name: "two initiators", edits: &[("gas_generator.initiators.n_init", 2.0, "-")] },
    Extreme { name: "operating pressure 4 Pa", edits: &[("environment.operation.P_op", 4.0, "Pa")] },
    Extreme { name: "operating pressure 6 MPa", edits: &[("environment.operation.P_op", 6.0, "MPa")] },
];

#[test]
fn chapter_5_extremes_each_complete_or_stop_with_a_named_reason_and_none_hangs() {
    let mut table = Vec::new();
    for x in EXTREMES {
        let d = device(x.edits);
        let mut o = RunOptions::new(Formulation::Ida, 1e-10);
        o.time_limit_s = Some(WALL_CLOCK_LIMIT_S);
        let started = Instant::now();
        let result = simulate(&d, &o);
        let wall_s = started.elapsed().as_secs_f64();
        let line = match &result {
            Ok(r) => {
                assert!(
                    !matches!(r.outcome, RunOutcome::TimeLimit { .. }),
                    "{}: hung ({}), events {:#?}",
                    x.name,
                    r.outcome.reason(),
                    names(r)
                );
                if !r.outcome.complete() {
                    // A named reason: the events it did not reach.
                    assert!(!r.outcome.missing().is_empty(), "{}: {:?}", x.name, r.outcome);
                    assert!(r.outcome.reason().contains(&r.outcome.missing()[0].name()), "{}", r.outcome.reason());
                }
                assert!(r.thesis_event_time(1).is_some(), "{}: no E1: {:#?}", x.name, names(r));
                format!("{}: {} ({wall_s:.2} s)", x.name, r.outcome.reason())
            }
            // A failure names what failed (the solver flag, the time and the phase).
            Err(e) => {
                let message = e.to_string();
                assert!(message.len() > 20, "{}: {message}", x.name);
                format!("{}: stopped: {message} ({wall_s:.2} s)", x.name)
            }
        };
        table.push(line);
    }
    eprintln!("{}", table.join("\n"));
    // The expected outcomes of the limits: every load and temperature completes; 6 MPa of
    // ambient pressure holds the piston in the tube (no E3).
    for line in &table {
        if line.starts_with("operating pressure 6 MPa") {
            assert!(line.contains("came before E3"), "{line}");
        } else {
            assert!(line.contains("reached E4 vent complete"), "{line}");
        }
    }
}

#[test]
fn a_wall_clock_limit_stops_the_run_with_a_named_outcome() {
    let mut o = RunOptions::new(Formulation::Ida, 1e-10);
    o.time_limit_s = Some(1e-9);
    o.stop_at_e4 = false;
    o.t_end_s = Some(30.0);
    let r = simulate(&Device::reference(), &o).expect("a stopped run is a result");
    match &r.outcome {
        RunOutcome::TimeLimit { limit_s, t_s, missing } => {
            assert_eq!(*limit_s, 1e-9);
            assert!(*t_s < 30.0 && *t_s == r.t_final_s, "{t_s}");
            assert!(!missing.is_empty(), "a run stopped after one step has not reached E4");
        }
        other => panic!("outcome {other:?}"),
    }
    assert!(!r.outcome.complete());
    assert!(r.outcome.reason().contains("wall-clock limit"), "{}", r.outcome.reason());
}
