//! The `pdd` command line, end to end: summaries, archives, and errors a user can cause.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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
    // An output grid too fine to hold in memory is refused, naming dt, instead of exhausting it.
    let o = pdd(&["run", "--dt", "1e-12", "--rtol", "1e-6"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("dt"), "{}", stderr(&o));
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
    let o = pdd(&["run", "-o", "/nonexistent-dir/x.h5", "--rtol", "1e-6"]);
    assert_eq!(o.status.code(), Some(3));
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
    let o = pdd(&["bench", "--repeats", "1", "--no-flight", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("Unit costs") && table.contains("ida   1e-10 E4"), "{table}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["format"], "pddsim-bench/1");
    for form in ["ida", "cvode"] {
        let c = &v["unit_costs"][form];
        let keys = ["residual_us", "root_functions_us", "dq_jacobian_us", "lu_factor_us", "lu_solve_us"];
        for key in keys.iter().chain(&["sundials_lu_factor_us", "sundials_lu_solve_us"]) {
            let x = c[key].as_f64().unwrap_or_else(|| panic!("unit_costs.{form}.{key} missing"));
            assert!(x > 0.0 && x < 1e4, "unit_costs.{form}.{key} = {x} us");
        }
        // The runs' linear solver, whose costs lu_factor_us and lu_solve_us are.
        assert_eq!(c["linear_solver"], pddsim::model::simulate::NEWTON_LINEAR_SOLVER.name(), "unit_costs.{form}");
    }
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
