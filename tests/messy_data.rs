//! Measured files as test stands deliver them: on the recorder's clock, in ms, pressures in
//! kPa, psi, bar or MPa, with the stand's own column names or units in the header. Each is
//! refused (or mended with --fix-units) by the checks against the device, before any model
//! run: `pdd calibrate --rtol 1e-300` makes every model run fail (exit 3), so an exit 2 that
//! names the file and the column is the data refusal, reached without a run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn pdd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdd"))
}

fn dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("messy");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A synthetic firing of the reference device, as `pdd synth` writes it (SI, time_s).
fn good() -> &'static str {
    static GOOD: OnceLock<String> = OnceLock::new();
    GOOD.get_or_init(|| {
        let path = dir().join("good.csv");
        let out = pdd().args(["synth", "-o"]).arg(&path).args(["--pre-trigger", "0.005"]).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        std::fs::read_to_string(path).unwrap()
    })
}

/// The good file with its header replaced by `header(old)` and each row's cells by `row`.
fn messy(name: &str, header: impl Fn(&str) -> String, row: impl Fn(&mut Vec<String>)) -> PathBuf {
    let mut text = String::new();
    let mut seen_header = false;
    for line in good().lines() {
        if line.starts_with('#') || line.is_empty() {
            text.push_str(line);
        } else if !seen_header {
            seen_header = true;
            text.push_str(&header(line));
        } else {
            let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
            row(&mut cells);
            text.push_str(&cells.join(","));
        }
        text.push('\n');
    }
    let path = dir().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn scale(cells: &mut [String], column: usize, by: f64) {
    if let Ok(v) = cells[column].parse::<f64>() {
        cells[column] = format!("{}", v * by);
    }
}

/// `pdd calibrate` with model runs that cannot succeed: exit 2 only from the data checks.
fn calibrate(file: &Path, extra: &[&str]) -> Output {
    let out_dir = dir().join(format!("cal-{}", file.file_stem().unwrap().to_string_lossy()));
    let _ = std::fs::remove_dir_all(&out_dir);
    pdd()
        .args(["calibrate", "--fit", "gas_generator.orifices.Cd", "--rtol", "1e-300", "--measured"])
        .arg(file)
        .arg("-o")
        .arg(&out_dir)
        .args(extra)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Refused with exit 2, the message naming the file and the column and containing `what`.
fn assert_refused(file: &Path, extra: &[&str], column: &str, what: &str) {
    let o = calibrate(file, extra);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(&file.display().to_string()), "{e}");
    assert!(e.contains(&format!("column `{column}`")), "{e}");
    assert!(e.contains(what), "{e}");
    assert!(!e.contains("cannot be run"), "a model run came before the refusal: {e}");
}

/// Got past the data checks: the model run (made to fail) is reached, exit 3.
fn assert_accepted(file: &Path, extra: &[&str]) -> String {
    let o = calibrate(file, extra);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(e.contains("cannot be run"), "{e}");
    e
}

#[test]
fn the_good_file_reaches_the_model_run() {
    assert_accepted(&messy("unchanged.csv", str::to_string, |_| {}), &[]);
}

#[test]
fn a_recorder_clock_shifted_by_5_s_is_refused() {
    let f = messy("shifted.csv", str::to_string, |c| scale_add(c, 0, 5.0));
    assert_refused(&f, &[], "time_s", "looks shifted");
    // Not a unit: --fix-units has no certain fix for it.
    assert_refused(&f, &["--fix-units"], "time_s", "looks shifted");
}

fn scale_add(cells: &mut [String], column: usize, add: f64) {
    if let Ok(v) = cells[column].parse::<f64>() {
        cells[column] = format!("{}", v + add);
    }
}

#[test]
fn time_in_ms_is_refused_or_mended() {
    let f = messy("ms.csv", str::to_string, |c| scale(c, 0, 1e3));
    assert_refused(&f, &[], "time_s", "looks like ms");
    let e = assert_accepted(&f, &["--fix-units"]);
    assert!(e.contains("--fix-units: column `time_s` read in ms"), "{e}");
    // Said in the header instead: converted on read.
    let h = messy("ms-header.csv", |h| h.replacen("time_s", "time [ms]", 1), |c| scale(c, 0, 1e3));
    let e = assert_accepted(&h, &[]);
    assert!(e.contains("column `time [ms]` read as time_s in ms, converted to s"), "{e}");
}

#[test]
fn gas_generator_pressure_in_other_units_is_named() {
    // p_gg_pa is column 1 of pdd synth's output.
    for (unit, factor, certain) in [("psi", 6894.757293168361, true), ("bar", 1e5, true), ("MPa", 1e6, true), ("kPa", 1e3, false)] {
        let f = messy(&format!("p_gg-{unit}.csv"), str::to_string, |c| scale(c, 1, 1.0 / factor));
        assert_refused(&f, &[], "p_gg_pa", &format!("looks like {unit}"));
        if certain {
            let e = assert_accepted(&f, &["--fix-units"]);
            assert!(e.contains(&format!("column `p_gg_pa` read in {unit}")), "{e}");
        } else {
            // kPa and psi both fit this peak: no guess is applied.
            assert_refused(&f, &["--fix-units"], "p_gg_pa", "cannot be told");
        }
        // The unit in the header: converted on read.
        let h = messy(&format!("p_gg-{unit}-header.csv"), |h| h.replacen("p_gg_pa", &format!("p_gg [{unit}]"), 1), |c| {
            scale(c, 1, 1.0 / factor)
        });
        let e = assert_accepted(&h, &[]);
        assert!(e.contains(&format!("read as p_gg_pa in {unit}, converted to Pa")), "{e}");
    }
}

#[test]
fn the_stands_own_names_are_read_through_the_column_map() {
    let f = messy("stand.csv", |h| h.replacen("time_s", "Time", 1).replacen("p_gg_pa", "PT-101", 1), |c| {
        scale(c, 1, 1.0 / 6894.757293168361)
    });
    // Without the map: the first column is not time_s.
    let o = calibrate(&f, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("column `Time`"), "{}", stderr(&o));
    let e = assert_accepted(&f, &["--columns", "time_s=Time,p_gg_pa=PT-101[psi]"]);
    assert!(e.contains("column `PT-101` read as p_gg_pa in psi, converted to Pa"), "{e}");
    // A map to a column the file does not have names it.
    let o = calibrate(&f, &["--columns", "time_s=Time,p_gg_pa=PT-102[psi]"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no column `PT-102`"), "{}", stderr(&o));
}

#[test]
fn header_mistakes_get_a_plain_message() {
    let cases: [(&str, fn(&str) -> String, &str); 4] = [
        ("typo.csv", |h| h.replacen("force_n", "forc_n", 1), "did you mean `force_n`?"),
        ("upper.csv", |h| h.replacen("p_pl_pa", "P_PL_PA", 1), "column names are lower case: `P_PL_PA` is `p_pl_pa`"),
        ("trailing.csv", |h| format!("{h},"), "the header ends with a comma"),
        ("empty.csv", |h| h.replacen(",p_pl_pa,", ",,", 1), "column 3 of the header has no name"),
    ];
    for (name, header, what) in cases {
        let f = messy(name, header, |_| {});
        let o = calibrate(&f, &[]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{e}");
        assert!(e.contains(&f.display().to_string()) && e.contains(what), "{e}");
    }
}

#[test]
fn plenum_pressure_in_psi_names_psi() {
    // p_pl_pa is column 2; the plain range check would have guessed "MPa or bar".
    let f = messy("p_pl-psi.csv", str::to_string, |c| scale(c, 2, 1.0 / 6894.757293168361));
    assert_refused(&f, &[], "p_pl_pa", "looks like psi");
    assert_refused(&f, &[], "p_pl_pa", "the pin-break pressure");
}

#[test]
fn an_exported_cold_run_keeps_its_conditions_and_a_clean_time_column() {
    let d = dir();
    let (h5, csv) = (d.join("cold.h5"), d.join("cold.csv"));
    let o = pdd().args(["run", "--set", "environment.operation.T_op=-40degC", "-o"]).arg(&h5).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pdd().arg("export").arg(&h5).arg("--csv").arg(&csv).args(["--format", "measured"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    for key in ["# temperature_c: -40\n", "# assembly_temperature_c: 21\n", "# initiators: 2\n", "# propellant_g: 8.01\n"] {
        assert!(text.contains(key), "{key} missing:\n{}", &text[..400.min(text.len())]);
    }
    // Times at the grid's resolution (1e-5 s), not 3.0000000000000004e-5.
    let times: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(&times[..4], ["0", "0.00001", "0.00002", "0.00003"]);
    assert!(times.iter().all(|t| t.len() <= 8), "{:?}", times.iter().find(|t| t.len() > 8));
    // Run at the file's conditions: the cold temperature comes back.
    let o = pdd().args(["run", "--t-end", "1e-4", "--conditions-from"]).arg(&csv).output().unwrap();
    assert!(stderr(&o).contains("environment.operation.T_op = 233.15 K"), "{}", stderr(&o));
}

#[test]
fn compare_plot_report_and_conditions_from_check_against_the_run_device() {
    let d = dir();
    let h5 = d.join("ref.h5");
    let o = pdd().arg("run").arg("-o").arg(&h5).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let shifted = messy("cmp-shifted.csv", str::to_string, |c| scale_add(c, 0, 5.0));
    let psi = messy("cmp-psi.csv", str::to_string, |c| scale(c, 1, 1.0 / 6894.757293168361));
    // compare said "the time ranges do not overlap"; it now names the clock.
    let o = pdd().arg("compare").arg(&h5).arg(&shifted).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("column `time_s`") && stderr(&o).contains("looks shifted"), "{}", stderr(&o));
    let o = pdd().arg("plot").arg(&h5).arg("--measured").arg(&psi).arg("-o").arg(d.join("plot")).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("column `p_gg_pa`") && stderr(&o).contains("looks like psi"), "{}", stderr(&o));
    let o = pdd().arg("report").arg(&h5).arg("--measured").arg(&psi).arg("-o").arg(d.join("report")).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = pdd()
        .arg("plot")
        .arg(&h5)
        .arg("--measured")
        .arg(&psi)
        .arg("--fix-units")
        .arg("-o")
        .arg(d.join("plot"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("--fix-units: column `p_gg_pa` read in psi"), "{}", stderr(&o));
    let o = pdd().args(["run", "--t-end", "1e-4", "--conditions-from"]).arg(&psi).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("looks like psi"), "{}", stderr(&o));
}
