//! The `pdd` command line, end to end: summaries, archives, and errors a user can cause.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use pddsim::io::archive::ArchiveReader;

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn run_json_reports_every_documented_key_and_the_events_in_order() {
    let o = pdd(&["run", "--json", "--rtol", "1e-10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is JSON");
    for key in [
        "events",
        "p_gg_max_pa",
        "p_pl_max_pa",
        "v_exit_m_s",
        "force_max_n",
        "compression_at_break_m",
        "mass_residual",
        "energy_residual",
        "solver",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    let events = v["events"].as_array().expect("events is a list");
    let time_of = |code: &str| {
        events
            .iter()
            .find(|e| e["name"].as_str().is_some_and(|n| n.starts_with(code)))
            .and_then(|e| e["time_s"].as_f64())
            .unwrap_or_else(|| panic!("{code} missing"))
    };
    let (e1, e2, e3, e4) = (time_of("E1"), time_of("E2"), time_of("E3"), time_of("E4"));
    assert!(e1 < e2 && e2 < e3 && e3 < e4, "{e1} {e2} {e3} {e4}");
    assert!(v["mass_residual"].as_f64().unwrap() <= 1e-9);
    assert!(v["energy_residual"].as_f64().unwrap() <= 1e-6);
    assert_eq!(v["solver"]["name"], "ida");
}

#[test]
fn archive_is_complete_reproducible_and_readable_by_h5dump() {
    let dir = scratch("archive");
    let a = dir.join("a.h5");
    let b = dir.join("b.h5");
    for out in [&a, &b] {
        let o = pdd(&["run", "-o", out.to_str().unwrap(), "--rtol", "1e-8"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(out.exists());
    }
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    let reader = pddsim::io::archive::ArchiveReader::open(&a).expect("archive opens");
    for ds in ["time", "p_gg", "p_pl", "t_gg", "t_pl", "x_piston", "x_pack", "v_piston", "v_pack", "reaction_force"] {
        let s = reader.read_f64_1d(&format!("/timeseries/{ds}")).unwrap_or_else(|e| panic!("{ds}: {e}"));
        assert!(!s.units.is_empty() && !s.description.is_empty(), "{ds} lacks units/description");
        assert!(s.values.len() > 100, "{ds} has {} samples", s.values.len());
    }
    let names = reader.read_str_1d("/events/name").unwrap();
    assert!(names.iter().any(|n| n.starts_with("E1")));

    // Byte-identical datasets: h5dump of the whole file differs only in created_utc.
    let dump = |p: &Path| {
        let o = Command::new("h5dump").arg(p).output().expect("h5dump is installed (hdf5-tools)");
        assert!(o.status.success(), "h5dump failed on {}", p.display());
        String::from_utf8_lossy(&o.stdout).replace(&p.display().to_string(), "FILE")
    };
    let (da, db) = (dump(&a), dump(&b));
    assert!(da.contains("ATTRIBUTE \"units\""));
    let strip = |s: &str| {
        let mut out = String::new();
        let mut skip = 0;
        for line in s.lines() {
            if line.contains("ATTRIBUTE \"created_utc\"") {
                skip = 10;
            }
            if skip > 0 {
                skip -= 1;
                continue;
            }
            out.push_str(line);
            out.push('\n');
        }
        out
    };
    assert_eq!(strip(&da), strip(&db), "two runs of the same input must give identical datasets");
}

#[test]
fn unknown_field_in_the_input_is_an_error_naming_it() {
    let dir = scratch("badinput");
    let mut v: serde_json::Value = serde_json::from_str(pddsim::config::REFERENCE_JSON).unwrap();
    v["gas_generator"]["orifices"]["D_orifce"] = serde_json::json!({"value": 0.001, "unit": "m"});
    let path = dir.join("bad.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let out = dir.join("bad.h5");
    let o = pdd(&["run", path.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let msg = stderr(&o);
    assert!(msg.contains("gas_generator.orifices.D_orifce"), "{msg}");
    assert!(!out.exists(), "nothing is written for bad input");
}

#[test]
fn missing_file_and_bad_numbers_are_usage_errors() {
    let o = pdd(&["run", "/nonexistent/device.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/device.json"));
    let o = pdd(&["run", "--rtol=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--rtol"));
    let o = pdd(&["run", "--rtol", "abc"]);
    assert_eq!(o.status.code(), Some(2));
    // An output grid too fine to hold in memory is refused, naming dt, instead of exhausting it,
    // and no archive is left behind.
    let dir = scratch("fine_grid");
    let out = dir.join("fine.h5");
    let o = pdd(&["run", "--dt", "1e-12", "--rtol", "1e-6", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("dt"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "nothing is written");
    // Without an archive no curve is recorded, so the same grid costs nothing.
    let o = pdd(&["run", "--dt", "1e-12", "--rtol", "1e-6", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pdd(&["compare", "/nonexistent/a.h5", "/nonexistent/b.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/a.h5"), "{}", stderr(&o));
    let o = pdd(&["plot", "/nonexistent/run.h5"]);
    assert_eq!(o.status.code(), Some(2));
    let o = pdd(&["report", "Cargo.toml", "-o", "/tmp/never-written"]);
    assert_eq!(o.status.code(), Some(2), "a file that is not an archive: {}", stderr(&o));
}

#[test]
fn archive_into_a_missing_folder_fails_cleanly() {
    // Was exit 3 after the whole run; the folder is now checked before the run (exit 2).
    let o = pdd(&["run", "-o", "/nonexistent-dir/x.h5", "--rtol", "1e-6"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nonexistent-dir"), "{}", stderr(&o));
}

#[test]
fn cvode_formulation_runs_from_the_cli() {
    let o = pdd(&["run", "--json", "--solver", "cvode", "--rtol", "1e-8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["solver"]["name"], "cvode");
}

#[test]
fn converge_shows_eight_digits_at_the_tightest_rungs() {
    let o = pdd(&["converge", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // stderr is a pipe here: a line per rung, no carriage returns for a log to garble.
    let e = stderr(&o);
    assert!(!e.contains('\r') && e.lines().any(|l| l.starts_with("converge: 1/")), "{e:?}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<String> =
        v["metrics"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap().to_string()).collect();
    for code in ["E1", "E2", "E3", "E4"] {
        assert!(names.iter().any(|n| n.starts_with(code)), "{code} missing from {names:?}");
    }
    for (name, d) in names.iter().zip(v["agreement_digits"].as_array().unwrap()) {
        assert!(d.as_f64().unwrap() >= 8.0, "{name}: IDA and CVODE agree to only {d} digits");
    }
    // Accuracy, not only agreement: the correct-digits column at the two tightest rungs of
    // each solver. The second-tightest is judged against the tightest rung of its own solver,
    // the tightest against the other solver's tightest.
    let rungs = v["rungs"].as_array().expect("rungs");
    for solver in ["ida", "cvode"] {
        let mut own: Vec<&serde_json::Value> = rungs.iter().filter(|r| r["solver"] == solver).collect();
        own.sort_by(|a, b| a["rtol"].as_f64().unwrap().total_cmp(&b["rtol"].as_f64().unwrap()));
        assert!(own.len() >= 2, "{solver}: {} rungs", own.len());
        for rung in &own[..2] {
            let rtol = rung["rtol"].as_f64().unwrap();
            let digits = rung["digits"].as_array().expect("digits");
            assert_eq!(digits.len(), names.len(), "{solver} rtol {rtol:e}");
            for (name, d) in names.iter().zip(digits) {
                let d = d.as_f64().unwrap_or_else(|| panic!("{solver} rtol {rtol:e} {name}: digits {d}"));
                assert!(d >= 8.0, "{solver} rtol {rtol:e}: {name} has only {d:.1} correct digits");
            }
        }
    }
    assert!(v["not_converging"].as_array().unwrap().is_empty(), "{}", v["not_converging"]);
}

#[test]
fn bench_writes_the_documented_format_with_the_solver_counts_of_a_run() {
    let dir = scratch("bench");
    let out = dir.join("bench.json");
    let o = pdd(&["bench", "--repeats", "1", "--no-flight", "--montecarlo-runs", "8", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("Unit costs") && table.contains("ida   1e-10 E4"), "{table}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["format"], "pddsim-bench/1");
    for form in ["ida", "cvode"] {
        let c = &v["unit_costs"][form];
        let keys = ["residual_us", "root_functions_us", "dq_jacobian_us", "jacobian_us", "lu_factor_us", "lu_solve_us"];
        for key in keys.iter().chain(&["sundials_lu_factor_us", "sundials_lu_solve_us"]) {
            let x = c[key].as_f64().unwrap_or_else(|| panic!("unit_costs.{form}.{key} missing"));
            assert!(x > 0.0 && x < 1e4, "unit_costs.{form}.{key} = {x} us");
        }
        // The runs' linear solver, whose costs lu_factor_us and lu_solve_us are.
        assert_eq!(c["linear_solver"], pddsim::model::simulate::NEWTON_LINEAR_SOLVER.name(), "unit_costs.{form}");
    }
    // The Monte Carlo throughput: both solvers, every run complete, rates that add up.
    let mc = v["montecarlo"].as_array().expect("montecarlo");
    assert_eq!(mc.len(), 2);
    for m in mc {
        assert_eq!(m["runs"], 8, "{m}");
        assert_eq!(m["complete_runs"], 8, "{m}");
        let (rate, run_s) = (m["runs_per_s"].as_f64().unwrap(), m["run_s"].as_f64().unwrap());
        assert!((rate * run_s - 8.0).abs() < 1e-9, "{m}");
        assert!(m["projected_10000_runs_s"].as_f64().unwrap() > 1e4 / rate, "{m}");
    }
    assert!(table.contains("Monte Carlo throughput") && table.contains("runs/s"), "{table}");
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 6, "IDA and CVODE at three tolerances");
    for r in runs {
        for key in ["solve", "peak_location", "recording", "archive"] {
            assert!(r["split_ms"][key].is_number(), "split_ms.{key} in {r}");
        }
        assert!(r["wall_ms"]["min"].as_f64().unwrap() <= r["wall_ms"]["median"].as_f64().unwrap());
        assert!(r["floor"]["kernels_ms"].as_f64().unwrap() > 0.0);
    }
    // The counters are those of the same run on its own.
    let ida8 = runs.iter().find(|r| r["formulation"] == "ida" && r["rtol"] == 1e-8).expect("ida 1e-8");
    let run = pdd(&["run", "--json", "--rtol", "1e-8"]);
    let run: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(ida8["counts"]["steps"], run["solver"]["steps"]);
    assert_eq!(ida8["counts"]["jac_evals"], run["solver"]["jac_evals"]);
    assert_eq!(ida8["counts"]["restarts"], run["solver"]["reinits"]);
    let targets = v["targets"].as_array().expect("targets");
    assert_eq!(targets.len(), 2);
    assert!(targets.iter().all(|t| t["met"].is_boolean() && t["median_ms"].as_f64().unwrap() > 0.0));
}

/// Writes the reference device with `edit` applied to `dir/name`.
fn device_file(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut v: serde_json::Value = serde_json::from_str(pddsim::config::REFERENCE_JSON).unwrap();
    edit(&mut v);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    path
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {}", stderr(o)))
}

/// The Mars device of the first-hour report, from the reference by `--set`.
const MARS: [&str; 10] = [
    "--set",
    "environment.gravity.g=3.71",
    "--set",
    "environment.operation.P_op=600Pa",
    "--set",
    "environment.operation.T_op=220K",
    "--set",
    "test.kind=flight",
    "--set",
    "test.ground=false",
];

#[test]
fn long_mars_flight_without_an_archive_records_nothing_and_reaches_its_end_time() {
    // Broke: stopped after 6 s on the 2e6-point grid cap although no -o was given.
    let mut args = vec!["run", "--flight", "--t-end", "30", "--json", "--rtol", "1e-8"];
    args.extend(MARS);
    let o = pdd(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["solver"]["t_final_s"], 30.0);
    assert_eq!(v["outcome"], "flight_to_end_time");
    assert_eq!(v["complete"], true);
    let events: Vec<&str> = v["events"].as_array().unwrap().iter().map(|e| e["name"].as_str().unwrap()).collect();
    assert!(events.contains(&"E5 maximum distance"), "{events:?}");
}

#[test]
fn long_flight_archive_holds_megabytes_not_hundreds() {
    // Broke: `pdd run --flight --t-end 10 -o flight.h5` wrote 242 MB (the flight on the 10 us grid).
    let dir = scratch("flight_archive");
    let out = dir.join("flight.h5");
    let o = pdd(&["run", "--flight", "--t-end", "10", "--rtol", "1e-8", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::metadata(&out).unwrap().len();
    assert!(bytes < 10_000_000, "{bytes} bytes");
    let r = ArchiveReader::open(&out).unwrap();
    assert_eq!(r.read_scalar_f64("/solver/dt_output").unwrap(), 1e-5);
    assert_eq!(r.read_scalar_f64("/solver/dt_output_flight").unwrap(), 1e-3);
    let t = r.read_f64_1d("/timeseries/time").unwrap().values;
    assert!(t.len() > 3000 && t.len() < 13_000, "{} grid points", t.len());
    assert_eq!(r.read_scalar_str("/summary/outcome").unwrap(), "terminal_event");
    assert_eq!(r.read_scalar_str("/summary/reason").unwrap(), "reached E6 ground");
}

#[test]
fn a_failed_balance_exits_4_and_marks_the_summary_and_the_archive() {
    // Broke: a 1e300 kg pack ran with exit 0 and an energy residual of 2.4e272.
    let dir = scratch("balance");
    let path = device_file(&dir, "heavy.json", |v| v["mortar"]["pack"]["m_pack"]["value"] = 1e300.into());
    let out = dir.join("heavy.h5");
    let o = pdd(&["run", path.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("BALANCE FAILED") && stderr(&o).contains("1.000e-8"), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("BALANCE FAILED"));
    let r = ArchiveReader::open(&out).expect("the archive of a failed balance is kept, marked");
    assert_eq!(r.read_scalar_i64("/summary/balances_within_bound").unwrap(), 0);
    assert_eq!(r.read_scalar_f64("/summary/balance_bound").unwrap(), 1e-8);
    let o = pdd(&["run", path.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(4));
    assert_eq!(json(&o)["balances_within_bound"], false);
}

#[test]
fn tolerances_and_times_outside_the_files_ranges_are_refused() {
    // Broke: --rtol 0.5 was accepted (numerics.rtol allows (0, 0.1]) and gave 4.8e-3.
    for (args, needle) in [
        (&["run", "--rtol", "0.5"][..], "(0, 0.1]"),
        (&["run", "--rtol", "-1"][..], "out of range"),
        (&["run", "--atol", "0"][..], "numerics.atol"),
        (&["run", "--t-end", "-2"][..], "numerics.t_max"),
        (&["run", "--dt-flight", "0"][..], "--dt-flight"),
        (&["run", "--time-limit", "-1"][..], "--time-limit"),
    ] {
        let o = pdd(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}: nothing is run");
    }
}

#[test]
fn run_that_never_reaches_e2_exits_5_and_says_so_in_the_summary_the_json_and_the_archive() {
    // Broke: F_pin 1e6 N ran to t_max with exit 0.
    let dir = scratch("incomplete");
    let out = dir.join("pins.h5");
    let o = pdd(&["run", "--set", "mortar.shear_pins.F_pin=1e6N", "--rtol", "1e-8", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("INCOMPLETE: the end time 1 s came before E2 shear pins"), "{table}");
    let r = ArchiveReader::open(&out).unwrap();
    assert_eq!(r.read_scalar_i64("/summary/complete").unwrap(), 0);
    assert_eq!(r.read_scalar_str("/summary/outcome").unwrap(), "end_time");
    assert!(r.read_scalar_str("/summary/reason").unwrap().contains("E2 shear pins"));
    assert_eq!(
        r.read_scalar_str("/summary/missing_events").unwrap(),
        "E2 shear pins; E3 stroke end, vent start; E4 vent complete"
    );
    let o = pdd(&["run", "--set", "gas_generator.orifices.D_orifice=0.01mm", "--rtol", "1e-8", "--json"]);
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["complete"], false);
    assert!(v["reason"].as_str().unwrap().contains("E2 shear pins"), "{}", v["reason"]);
    // A complete run says so too.
    let v = json(&pdd(&["run", "--json", "--rtol", "1e-8"]));
    assert_eq!((v["complete"].as_bool(), v["outcome"].as_str()), (Some(true), Some("terminal_event")));
}

#[test]
fn an_output_path_that_cannot_be_written_is_refused_before_the_run_and_leaves_nothing() {
    // Broke: `-o adir` ran, exited 3 and left a full `adir.tmp-<pid>-0`; `-o missing_dir/x.h5`
    // integrated fully and then failed with raw HDF5 text.
    let dir = scratch("outpath");
    let folder = dir.join("adir");
    std::fs::create_dir(&folder).unwrap();
    let o = pdd(&["run", "-o", folder.to_str().unwrap(), "--rtol", "1e-8"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a folder"), "{}", stderr(&o));
    assert!(o.stdout.is_empty(), "refused before the run");
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["adir"], "no temporary file is left");
    let missing = dir.join("missing_dir/x.h5");
    let started = Instant::now();
    let o = pdd(&["run", "--rtol", "1e-12", "-o", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing_dir does not exist") && !stderr(&o).contains("HDF5"), "{}", stderr(&o));
    assert!(o.stdout.is_empty(), "refused before the run ({:?})", started.elapsed());
}

#[test]
fn closed_bomb_has_a_summary_of_its_tank_and_no_mechanism() {
    // Broke: it ran to t_max = 1 s and printed `pack exit velocity not reached m/s` and `peak
    // reaction force 0.000000 kN`.
    let dir = scratch("closed_bomb");
    let path = device_file(&dir, "bomb.json", |v| {
        v["test"]["kind"] = "closed_bomb".into();
        v["test"]["ground"] = false.into();
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": 100.0, "unit": "cm3"}, "A_tank": {"value": 0.012, "unit": "m2"}
        });
    });
    let o = pdd(&["run", path.to_str().unwrap(), "--rtol", "1e-8"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    for line in ["peak tank pressure", "grain burnout", "tank pressure at the end", "tank settled"] {
        assert!(table.contains(line), "{line} missing:\n{table}");
    }
    for line in ["pack exit velocity", "reaction force", "pack compression", "peak plenum pressure"] {
        assert!(!table.contains(line), "{line} in a closed bomb:\n{table}");
    }
    let v = json(&pdd(&["run", path.to_str().unwrap(), "--rtol", "1e-8", "--json"]));
    assert!(v["force_max_n"].is_null() && v["v_exit_m_s"].is_null(), "{v}");
    assert!(v["t_grain_burnout_s"].as_f64().unwrap() < v["solver"]["t_final_s"].as_f64().unwrap());
    assert!(v["solver"]["t_final_s"].as_f64().unwrap() < 0.1);
}

#[test]
fn set_replaces_a_value_validated_as_in_the_file_and_the_archive_records_the_edit() {
    let dir = scratch("set");
    let out = dir.join("set.h5");
    let o =
        pdd(&["run", "--set", "gas_generator.orifices.D_orifice=1.3mm", "--rtol", "1e-8", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r = ArchiveReader::open(&out).unwrap();
    let input: serde_json::Value = serde_json::from_str(&r.read_scalar_str("/config/input_json").unwrap()).unwrap();
    let node = &input["gas_generator"]["orifices"]["D_orifice"];
    assert_eq!((node["value"].as_f64(), node["unit"].as_str()), (Some(1.3), Some("mm")), "{node}");
    assert!(r
        .read_scalar_str("/config/input_source")
        .unwrap()
        .contains("--set gas_generator.orifices.D_orifice=1.3mm"));
    let paths = r.read_str_1d("/config/parameters/path").unwrap();
    let values = r.read_f64_1d("/config/parameters/value").unwrap().values;
    let k = paths.iter().position(|p| p == "gas_generator.orifices.D_orifice").unwrap();
    assert!((values[k] - 1.3e-3).abs() < 1e-15, "{}", values[k]);
    // The same validation and messages as in a file.
    for (set, needle) in [
        ("mortar.pack.m_pack=-1kg", "field `mortar.pack.m_pack`: -1 kg is out of range"),
        ("gas_generator.orifices.D_orifce=1mm", "did you mean `gas_generator.orifices.D_orifice`"),
        ("mortar.pack.m_pack=3parsec", "`parsec` cannot be converted to `kg`"),
        ("mortar.pack.m_pack", "PATH=VALUE"),
    ] {
        let o = pdd(&["run", "--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{set}: {}", stderr(&o));
    }
}

#[test]
fn check_reports_every_error_of_a_file_at_once() {
    let dir = scratch("check");
    let bad = device_file(&dir, "bad.json", |v| {
        v["mortar"]["pack"]["m_pack"]["value"] = (-2.5).into();
        v["gas_generator"]["orifices"]["Cd"]["value"] = 1.5.into();
        v["model"]["radiation"] = "yes".into();
    });
    let o = pdd(&["check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let msg = stderr(&o);
    for needle in ["mortar.pack.m_pack", "gas_generator.orifices.Cd", "model.radiation", "3 errors"] {
        assert!(msg.contains(needle), "{needle}: {msg}");
    }
    let good = device_file(&dir, "good.json", |_| {});
    let o = pdd(&["check", good.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("valid"));
    let o = pdd(&["check", good.to_str().unwrap(), "--set", "mortar.pack.m_pack=-1kg"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn a_wall_clock_limit_stops_the_run_with_exit_5() {
    let o = pdd(&["run", "--flight", "--t-end", "30", "--time-limit", "1e-6", "--json"]);
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["outcome"], "time_limit");
    assert!(v["reason"].as_str().unwrap().contains("wall-clock limit of 0.000001 s"), "{}", v["reason"]);
}

#[test]
fn kill_9_in_the_middle_of_a_run_leaves_no_file_under_the_final_name() {
    let dir = scratch("kill");
    let out = dir.join("killed.h5");
    // Once during the integration, and once while the archive is being written (a fine grid
    // makes that take long enough to be caught: about 70 MB).
    for (args, wait_for_writing) in [
        (vec!["run", "--rtol", "1e-12", "--dt", "2e-7"], false),
        (vec!["run", "--rtol", "1e-6", "--dt", "1.5e-7"], true),
    ] {
        let mut args = args;
        args.extend(["-o", out.to_str().unwrap()]);
        let mut child = Command::new(env!("CARGO_BIN_EXE_pdd"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("pdd starts");
        let started = Instant::now();
        // The archive's temporary file past `bytes` (the output check before the run creates
        // and removes an empty one).
        let temporary_past = |bytes: u64| {
            std::fs::read_dir(&dir).unwrap().any(|e| {
                let e = e.unwrap();
                e.file_name().to_string_lossy().contains(".tmp-") && e.metadata().is_ok_and(|m| m.len() > bytes)
            })
        };
        if wait_for_writing {
            while !temporary_past(1_000_000) && started.elapsed() < Duration::from_secs(300) {
                assert!(child.try_wait().unwrap().is_none(), "the run ended before it was killed");
                std::thread::sleep(Duration::from_millis(1));
            }
            assert!(temporary_past(1_000_000), "the archive was never started");
        } else {
            // Past the start, before the archive: the whole run takes about 0.2 s, so a fixed
            // wait of 150 ms could land in the writing or after the end.
            std::thread::sleep(Duration::from_millis(20));
            assert!(!temporary_past(0), "{args:?}: the archive was started within 20 ms");
        }
        assert!(child.try_wait().unwrap().is_none(), "{args:?} ended before it was killed");
        // SIGKILL: no handler runs, no destructor; only the atomic rename protects the name.
        let status = Command::new("kill").args(["-9", &child.id().to_string()]).status().unwrap();
        assert!(status.success());
        let exit = child.wait().unwrap();
        // A run that ended between the check above and the signal was not killed.
        assert_eq!(exit.signal(), Some(9), "{args:?}: the run was not killed ({exit})");
        assert!(!out.exists(), "{args:?}: a killed run left {}", out.display());
        for e in std::fs::read_dir(&dir).unwrap() {
            let _ = std::fs::remove_file(e.unwrap().path());
        }
    }
}

#[test]
fn check_with_an_unknown_set_path_names_the_users_file_not_the_embedded_reference() {
    // Broke: `pdd check --set mortar.shear_pins.F_pinx=3 dev.json` said `<embedded reference>`.
    let dir = scratch("check-set-file");
    let file = device_file(&dir, "dev.json", |_| {});
    let o = pdd(&["check", "--set", "mortar.shear_pins.F_pinx=3", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let msg = stderr(&o);
    assert!(!msg.contains("embedded reference"), "{msg}");
    assert!(msg.contains(&format!("{}: `mortar.shear_pins.F_pinx` is not a parameter", file.display())), "{msg}");
    assert!(msg.contains("did you mean `mortar.shear_pins.F_pin`?"), "{msg}");
    // The same edit of `pdd run` without a file is an edit of the embedded reference, and says so.
    let o = pdd(&["run", "--set", "mortar.shear_pins.F_pinx=3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("<embedded reference>: `mortar.shear_pins.F_pinx`"), "{}", stderr(&o));
}

#[test]
fn a_fraction_for_an_integer_parameter_must_be_a_whole_number() {
    // Broke: `--set mortar.shear_pins.N_pins=3.5` was "out of range (allowed: integer 1..64)".
    let o = pdd(&["run", "--set", "mortar.shear_pins.N_pins=3.5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let msg = stderr(&o);
    assert!(msg.contains("`mortar.shear_pins.N_pins`: 3.5 must be a whole number (allowed: integer 1..64)"), "{msg}");
    assert!(!msg.contains("out of range"), "{msg}");
    // A whole number outside the range is still out of range.
    let o = pdd(&["run", "--set", "mortar.shear_pins.N_pins=99"]);
    assert!(stderr(&o).contains("99 is out of range (allowed: integer 1..64)"), "{}", stderr(&o));
}

/// A reader that stops reading (`pdd converge | head -1`) must not make pdd panic: what nobody
/// reads is dropped, the command finishes and keeps its exit code.
#[test]
fn a_closed_output_pipe_is_no_panic() {
    for args in [&["converge", "--tightest", "1e-5"][..], &["run", "--rtol", "1e-6"][..]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_pdd"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the reading end before pdd has written anything.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "pdd {args:?}: {stderr}");
        assert_eq!(out.status.code(), Some(0), "pdd {args:?}: {stderr}");
    }
}
