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
use pddsim::workflows::metrics::Metric;
use pddsim::workflows::scenarios::{self, Scenario, TABLE_19};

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

/// Table 19's scenario on the reference device (the library's definition, as `pdd scenarios`
/// runs it).
fn scenario_device(s: &Scenario) -> Device {
    scenarios::scenario_device(&DeviceConfig::reference(), s).unwrap_or_else(|e| panic!("{e}"))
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

fn pdd(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn output_text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_eight_scenarios_change_from_nominal_with_the_signs_the_physics_demands() {
    let (base, devices) =
        scenarios::plan(pddsim::config::REFERENCE_JSON, pddsim::config::REFERENCE_SOURCE, &[]).unwrap();
    let result = scenarios::run(base, &[], &devices, Some(WALL_CLOCK_LIMIT_S), &pddsim::Cancel::new()).unwrap();
    assert_eq!(result.runs.len(), 8);
    let numbers: Vec<u8> = result.runs.iter().map(|r| r.scenario.number).collect();
    assert_eq!(numbers, [1, 2, 3, 4, 5, 6, 7, 8]);
    assert!(!result.any_failed() && !result.any_balance_failed());
    let nominal_kg = DeviceConfig::reference().get("gas_generator.propellant.m_load").unwrap();
    for r in &result.runs {
        assert_eq!(r.m_load_kg, nominal_kg * r.scenario.load_factor, "{}", r.scenario.name);
        assert!((r.t_as_k - 294.15).abs() < 1e-9 && (r.t_op_k - (r.scenario.t_op_c + 273.15)).abs() < 1e-9);
    }
    // More propellant or a hotter grain: more gas sooner, so the disk bursts and the pins break
    // earlier, and the gas generator peaks higher; less or colder, the other way.
    let sign = |i: usize, m: Metric| result.percent(i, m).unwrap_or_else(|| panic!("{i} {m:?}")).signum();
    for (i, more) in [(1, true), (3, true), (5, true), (7, true), (2, false), (4, false), (6, false)] {
        let name = result.runs[i].scenario.name;
        let earlier = if more { -1.0 } else { 1.0 };
        assert_eq!(sign(i, Metric::E1), earlier, "{name}: E1");
        assert_eq!(sign(i, Metric::E2), earlier, "{name}: E2");
        assert_eq!(sign(i, Metric::PggMax), -earlier, "{name}: peak GG pressure");
    }
    // The nominal against itself is no change.
    assert_eq!(result.percent(0, Metric::PggMax), Some(0.0));

    // The extreme low never reaches E3: a row with E3 and E4 not reached and its outcome.
    let extreme_low = &result.runs[6];
    let run = extreme_low.result.as_ref().expect("a run, not a failure");
    assert!(run.get(Metric::E3).is_none() && run.get(Metric::E4).is_none());
    assert!(run.get(Metric::E2).is_some() && !run.outcome.complete());
    assert_eq!(result.percent(6, Metric::E3), None);
    let table = result.table();
    let row = table.lines().find(|l| l.contains(" extreme low ")).unwrap();
    assert!(row.contains("not reached") && row.contains("came before E3 stroke end"), "{row}");

    // The thesis' structural limit: the nominal is far below it; the critical load, which the
    // thesis puts at around 350 MPa, lies near it; any flag names the limit and the thesis.
    assert!(result.runs[0].beyond_limit().is_none());
    let critical = result.runs[3].result.as_ref().unwrap().get(Metric::PggMax).unwrap();
    assert!((critical / scenarios::P_GG_FAILURE_PA - 1.0).abs() < 0.15, "critical load peak {critical} Pa");
    for r in &result.runs {
        let p = r.result.as_ref().unwrap().get(Metric::PggMax).unwrap();
        match r.beyond_limit() {
            Some(flag) => {
                assert!(p >= scenarios::P_GG_FAILURE_PA);
                assert!(flag.contains("350 MPa") && flag.contains("thesis"), "{flag}");
                assert!(table.contains(&flag), "{flag}");
            }
            None => assert!(p < scenarios::P_GG_FAILURE_PA),
        }
    }
    // Every thesis figure stands beside ours, and every note is printed.
    assert!(table.contains("-79 %") && table.contains("~3200 K") && table.contains("> 35.0 kN"), "{table}");
    for note in scenarios::THESIS_NOTES {
        assert!(table.contains(note), "{note}");
    }
}

#[test]
fn pdd_scenarios_json_parses_and_the_hdf5_file_reads_back_with_its_units() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("scenarios-cli");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = dir.join("scenarios.h5");
    let o = pdd(&["scenarios", "--json", "-o", h5.to_str().unwrap()]);
    // The extreme low's missing E3 is a finding in the table, not a failure.
    assert_eq!(o.status.code(), Some(0), "{}", output_text(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["format"], "pddsim-scenarios/1");
    let rows = json["scenarios"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, TABLE_19.map(|s| s.name));
    assert_eq!(rows[1]["thesis"]["t_e1_s"]["kind"], "percent");
    assert_eq!(rows[1]["thesis"]["t_e1_s"]["value"], -79.0);
    assert_eq!(rows[6]["complete"], false);
    assert_eq!(rows[6]["metrics"]["t_e3_s"], serde_json::Value::Null);
    assert_eq!(rows[6]["percent_change"]["t_e3_s"], serde_json::Value::Null);
    assert!(rows[6]["missing_events"].as_array().unwrap().iter().any(|e| e.as_str().unwrap().starts_with("E3")));
    assert_eq!(rows[0]["percent_change"]["p_gg_max_pa"], 0.0);

    let r = pddsim::io::archive::ArchiveReader::open(&h5).unwrap();
    assert_eq!(r.attr_str("/", "format").unwrap(), "pddsim-scenarios/1");
    assert_eq!(r.attr_f64("/", "p_gg_failure_pa").unwrap(), scenarios::P_GG_FAILURE_PA);
    let t_op = r.read_f64_1d("/scenarios/T_op").unwrap();
    assert_eq!(t_op.units, "K");
    assert!((t_op.values[4] - 123.15).abs() < 1e-9, "{:?}", t_op.values);
    for m in pddsim::workflows::metrics::ALL {
        let values = r.read_f64_1d(&format!("/metrics/{}", m.key())).unwrap();
        assert_eq!(values.units, m.unit());
        let change = r.read_f64_1d(&format!("/percent_change/{}", m.key())).unwrap();
        assert_eq!(change.units, "%");
        for (i, row) in rows.iter().enumerate() {
            let json = row["metrics"][m.key()].as_f64();
            assert_eq!(values.values[i].is_nan(), json.is_none(), "{} {i}", m.key());
            if let Some(v) = json {
                // serde_json's parser may miss the nearest double by an ulp.
                assert!((values.values[i] - v).abs() <= 2.0 * f64::EPSILON * v.abs(), "{} {i}", m.key());
            }
        }
    }
    let thesis = r.read_f64_1d("/thesis/p_gg_max_pa/percent").unwrap();
    assert_eq!(thesis.units, "%");
    assert_eq!(thesis.values[1], 137.0);
    assert!(thesis.values[0].is_nan());
}

#[test]
fn scenarios_stopped_by_the_wall_clock_are_rows_with_their_outcome_not_a_crash() {
    let o = pdd(&["scenarios", "--time-limit", "1e-9"]);
    assert_eq!(o.status.code(), Some(0), "{}", output_text(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let stopped = table.lines().filter(|l| l.contains("the wall-clock limit of 0.000000001 s stopped the run")).count();
    assert_eq!(stopped, 8, "{table}");
    let o = pdd(&["scenarios", "--time-limit", "-1"]);
    assert_eq!(o.status.code(), Some(2), "{}", output_text(&o));
    assert!(output_text(&o).contains("--time-limit"), "{}", output_text(&o));
}

#[test]
fn the_help_of_pdd_scenarios_has_an_example_and_the_exit_codes() {
    let help = String::from_utf8_lossy(&pdd(&["scenarios", "--help"]).stdout).into_owned();
    assert!(help.contains("Example: pdd scenarios "), "{help}");
    assert!(help.contains("Exit codes: 0 the eight ran"), "{help}");
    assert!(help.contains("350 MPa"), "{help}");
}
