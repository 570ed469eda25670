//! `pdd sweep`: the grid asked for, in order; every point the same numbers as a single
//! `pdd run --set ...` of it; bad input refused before any run, naming the field; the HDF5
//! file read back with its units; the figures written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

use pddsim::config::{Device, DeviceConfig, REFERENCE_JSON, REFERENCE_SOURCE};
use pddsim::io::archive::ArchiveReader;
use pddsim::model::simulate;
use pddsim::workflows::batch::default_options;
use pddsim::workflows::check::load_edited;
use pddsim::workflows::metrics::ALL;
use pddsim::workflows::sweep::SweepPlan;

const D_ORIFICE: &str = "gas_generator.orifices.D_orifice";
const N_INIT: &str = "gas_generator.initiators.n_init";
const M_PACK_SET: &str = "mortar.pack.m_pack=2.5kg";

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The event times and metrics that `pdd run --json` prints, by the sweep's metric keys.
fn run_metrics(run: &Value) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for code in 1..=4 {
        let prefix = format!("E{code} ");
        let t = run["events"].as_array().unwrap().iter().find(|e| e["name"].as_str().unwrap().starts_with(&prefix));
        out.push((format!("t_e{code}_s"), t.map_or(Value::Null, |e| e["time_s"].clone())));
    }
    for key in ["p_gg_max_pa", "p_pl_max_pa", "v_exit_m_s", "force_max_n", "force_pressure_max_n"] {
        out.push((key.to_string(), run[key].clone()));
    }
    out
}

#[test]
fn a_range_times_a_list_runs_every_point_in_order_with_the_numbers_of_single_runs() {
    let d = dir("grid");
    let h5 = d.join("sweep.h5");
    let vary_d = format!("{D_ORIFICE}=1mm:1.4mm:3");
    let vary_n = format!("{N_INIT}=2,1");
    let o = pdd(&[
        "sweep",
        "--vary",
        &vary_d,
        "--vary",
        &vary_n,
        "--set",
        M_PACK_SET,
        "--json",
        "-o",
        h5.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let sweep: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sweep["format"], "pddsim-sweep/1");
    assert_eq!(sweep["set"], serde_json::json!([M_PACK_SET]));
    // The range's ends exactly, evenly between; the list as given, not sorted.
    assert_eq!(sweep["axes"][0]["values"], serde_json::json!([1.0, 1.2, 1.4]));
    assert_eq!(sweep["axes"][0]["unit"], "mm");
    assert_eq!(sweep["axes"][0]["si_unit"], "m");
    assert_eq!(sweep["axes"][1]["values"], serde_json::json!([2.0, 1.0]));
    let points = sweep["points"].as_array().unwrap();
    let expected = [(1.0, 2.0), (1.0, 1.0), (1.2, 2.0), (1.2, 1.0), (1.4, 2.0), (1.4, 1.0)];
    assert_eq!(points.len(), expected.len());
    for (p, (d_mm, n)) in points.iter().zip(expected) {
        assert_eq!((p["values"][D_ORIFICE].as_f64(), p["values"][N_INIT].as_f64()), (Some(d_mm), Some(n)));
        assert_eq!(p["outcome"], "terminal_event", "{p}");
        // The point as a single run, to the bit.
        let set_d = format!("{D_ORIFICE}={d_mm}mm");
        let set_n = format!("{N_INIT}={n}");
        let o = pdd(&["run", "--set", M_PACK_SET, "--set", &set_d, "--set", &set_n, "--json"]);
        assert!(o.status.success(), "{}", text(&o));
        let single: Value = serde_json::from_slice(&o.stdout).unwrap();
        for (key, value) in run_metrics(&single) {
            assert_eq!(p["metrics"][&key], value, "{set_d} {set_n}: {key}");
            assert!(value.is_number(), "{key}");
        }
    }
    // The orifices are wider: the gas generator empties faster and peaks lower.
    let p_gg: Vec<f64> = points.iter().map(|p| p["metrics"]["p_gg_max_pa"].as_f64().unwrap()).collect();
    assert!(p_gg[0] > p_gg[2] && p_gg[2] > p_gg[4], "{p_gg:?}");

    // The file holds the same, each dataset with its unit.
    let r = ArchiveReader::open(&h5).unwrap();
    assert_eq!(r.attr_str("/", "format").unwrap(), "pddsim-sweep/1");
    assert_eq!(r.read_str_1d("/axes/path").unwrap(), [D_ORIFICE, N_INIT]);
    assert_eq!(r.read_str_1d("/axes/unit").unwrap(), ["mm", "-"]);
    let axis = r.read_f64_1d(&format!("/axes/values/{D_ORIFICE}")).unwrap();
    assert_eq!(axis.units, "m");
    let mm: Vec<f64> = axis.values.iter().map(|v| v * 1e3).collect();
    assert!(mm.iter().zip([1.0, 1.2, 1.4]).all(|(a, b)| (a - b).abs() < 1e-12), "{mm:?}");
    let column = r.read_f64_1d(&format!("/points/values/{N_INIT}")).unwrap();
    assert_eq!((column.values, column.units.as_str()), (vec![2.0, 1.0, 2.0, 1.0, 2.0, 1.0], "-"));
    for m in ALL {
        let s = r.read_f64_1d(&format!("/metrics/{}", m.key())).unwrap();
        assert_eq!(s.units, m.unit(), "{}", m.key());
        for (v, p) in s.values.iter().zip(points) {
            // serde_json's default parser may miss the nearest double by an ulp; the JSON text
            // itself is exact (the library test holds the values to the bit).
            let json = p["metrics"][m.key()].as_f64().unwrap();
            assert!((v - json).abs() <= 2.0 * f64::EPSILON * json.abs(), "{}: {v} {json}", m.key());
        }
    }
    assert_eq!(r.read_str_1d("/points/outcome").unwrap(), vec!["terminal_event"; 6]);
    assert_eq!(r.read_str_1d("/input/set").unwrap(), [M_PACK_SET]);
    let base = DeviceConfig::from_json_str(&r.read_scalar_str("/input/device_json").unwrap(), "archive").unwrap();
    assert_eq!(base.get("mortar.pack.m_pack").unwrap(), 2.5);
}

#[test]
fn the_library_sweep_gives_every_metric_of_a_single_run() {
    let sets = vec![M_PACK_SET.to_string()];
    let vary = vec![format!("{D_ORIFICE}=1.1mm,1.3mm")];
    let plan = SweepPlan::new(REFERENCE_JSON, REFERENCE_SOURCE, &sets, &vary).unwrap();
    let sweep = plan.run(None, &pddsim::Cancel::new()).unwrap();
    for (p, v) in sweep.points.iter().zip(["1.1mm", "1.3mm"]) {
        let input =
            load_edited(REFERENCE_JSON, REFERENCE_SOURCE, &[M_PACK_SET.to_string(), format!("{D_ORIFICE}={v}")])
                .unwrap();
        let device = Device::from_config(&input.config).unwrap();
        let single = simulate(&device, &default_options(&device)).unwrap();
        let ours = p.result.as_ref().unwrap();
        for (m, value) in ALL.iter().zip(&ours.metrics) {
            assert_eq!(*value, m.of_result(&single), "{v}: {}", m.key());
            assert!(value.is_some(), "{v}: {}", m.key());
        }
    }
}

#[test]
fn bad_paths_values_and_ranges_are_refused_before_any_run_naming_the_field() {
    let d = dir("bad");
    let h5 = d.join("never.h5");
    let cases: &[(&str, &[&str])] = &[
        ("gas_generator.orifices.D_orifce=2mm:3mm:3", &["D_orifce", "did you mean `gas_generator.orifices.D_orifice`"]),
        ("gas_generator.orifices.D_orifice=-1mm:3mm:3", &["-1 mm", "out of range", "D_orifice", "> 0 m"]),
        ("gas_generator.orifices.D_orifice=2mm:3mm:1", &["N = 1", "2 to"]),
        ("gas_generator.orifices.D_orifice=2mm:3mm", &["expected PATH=FROM:TO:N"]),
        ("gas_generator.orifices.D_orifice=2kg,3mm", &["`kg` is not a unit of gas_generator.orifices.D_orifice"]),
        ("gas_generator.orifices.D_orifice=two", &["`two` is not a number"]),
        ("gas_generator.initiators.n_init=1.5,2", &["1.5 is not a whole number", "n_init", "integer 1..8"]),
        ("gas_generator.initiators.n_init=1:2:3", &["n_init is a count", "0.5"]),
        ("gas_generator.initiators.n_init=1,9", &["9 is out of range", "integer 1..8"]),
        ("environment.operation.T_op=-300degC,21degC", &["-300 degC", "out of range", "T_op", "> 0 K"]),
        ("test.kind=deployment,closed_bomb", &["switch"]),
        (
            "effects.seal_blowby.A_leak=1mm2,2mm2",
            &["`seal_blowby` is not on", "--set effects.seal_blowby.A_leak=VALUE"],
        ),
        ("test.closed_bomb.V_tank=1cm3,2cm3", &["a parameter of a closed bomb only", "--set test.kind=closed_bomb"]),
    ];
    for (vary, needles) in cases {
        // A long first axis: a check made after the runs would show in the time and the output.
        let o = pdd(&[
            "sweep",
            "--vary",
            "gas_generator.propellant.m_load=6g:9g:400",
            "--vary",
            vary,
            "-o",
            h5.to_str().unwrap(),
        ]);
        let msg = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{vary}: {}", text(&o));
        assert!(msg.contains(&format!("--vary {vary}")), "{vary}: {msg}");
        for n in *needles {
            assert!(msg.contains(n), "{vary}: `{n}` not in {msg}");
        }
        assert!(o.stdout.is_empty(), "{vary}: {}", text(&o));
        assert!(!h5.exists());
    }
    // A point the device checks refuse (a point, not a value: every value is in range).
    let o = pdd(&["sweep", "--vary", "gas_generator.propellant.m_load=8g,1kg"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        msg.contains("sweep point gas_generator.propellant.m_load=1000g")
            && msg.contains("fills the combustion chamber"),
        "{msg}"
    );
    assert!(o.stdout.is_empty());
    // One path varied twice, or also set.
    let o = pdd(&[
        "sweep",
        "--vary",
        "gas_generator.orifices.D_orifice=1mm,2mm",
        "--vary",
        "gas_generator.orifices.D_orifice=3mm,4mm",
    ]);
    assert!(o.status.code() == Some(2) && text(&o).contains("varied twice"), "{}", text(&o));
}

#[test]
fn a_closed_bomb_tank_set_and_varied_takes_the_varied_values_and_has_no_mechanism_metrics() {
    let o = pdd(&[
        "sweep",
        "--set",
        "test.kind=closed_bomb",
        "--set",
        "test.closed_bomb.V_tank=100cm3",
        "--set",
        "test.closed_bomb.A_tank=200cm2",
        "--vary",
        "test.closed_bomb.V_tank=50cm3,200cm3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let sweep: Value = serde_json::from_slice(&o.stdout).unwrap();
    let points = sweep["points"].as_array().unwrap();
    let v: Vec<f64> = points.iter().map(|p| p["values_si"]["test.closed_bomb.V_tank"].as_f64().unwrap()).collect();
    assert!((v[0] - 50e-6).abs() < 1e-18 && (v[1] - 200e-6).abs() < 1e-18, "{v:?}");
    // The same gas in four times the volume: a lower tank peak.
    let p_tank: Vec<f64> = points.iter().map(|p| p["metrics"]["p_pl_max_pa"].as_f64().unwrap()).collect();
    assert!(p_tank[0] > 2.0 * p_tank[1], "{p_tank:?}");
    for p in points {
        assert_eq!(p["outcome"], "terminal_event", "{p}");
        assert!(p["metrics"]["v_exit_m_s"].is_null() && p["metrics"]["t_e2_s"].is_null(), "{p}");
    }
}

#[test]
fn a_point_that_misses_its_events_is_a_row_with_its_outcome_and_exit_code_5() {
    let o = pdd(&["sweep", "--vary", "gas_generator.propellant.m_load=0g,8.01g"]);
    assert_eq!(o.status.code(), Some(5), "{}", text(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    // No propellant: the initiators alone never burst the disk; the run goes to its end time.
    let row = table.lines().find(|l| l.trim_start().starts_with("0 ")).unwrap_or_else(|| panic!("{table}"));
    assert!(row.contains("not reached") && row.contains("came before E1 burst disk"), "{row}");
    let nominal = table.lines().find(|l| l.trim_start().starts_with("8.01 ")).unwrap();
    assert!(nominal.ends_with("complete") && !nominal.contains("not reached"), "{nominal}");
    for head in ["m_load [g]", "E1 [ms]", "p_GG max [MPa]", "T_PL max [K]", "v_exit [m/s]", "F max [kN]"] {
        assert!(table.contains(head), "{head}: {table}");
    }
}

#[test]
fn plot_writes_one_figure_per_metric_with_a_curve_per_value_of_the_second_axis() {
    let d = dir("plot");
    let figures = d.join("fig");
    let o = pdd(&[
        "sweep",
        "--vary",
        "gas_generator.orifices.D_orifice=1mm:1.4mm:3",
        "--vary",
        "gas_generator.initiators.n_init=1,2",
        "--plot",
        figures.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let mut names: Vec<String> =
        std::fs::read_dir(&figures).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names.len(), 2 * ALL.len(), "{names:?}");
    for m in ALL {
        let png = std::fs::read(figures.join(format!("sweep_{}.png", m.key()))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{}", m.key());
        let svg = std::fs::read_to_string(figures.join(format!("sweep_{}.svg", m.key()))).unwrap();
        for needle in [m.label(), "gas_generator.orifices.D_orifice (mm)", "n_init = 1", "n_init = 2"] {
            assert!(svg.contains(needle), "{}: {needle}", m.key());
        }
    }
}

#[test]
fn the_example_of_the_help_runs_and_the_help_names_the_exit_codes() {
    let help = String::from_utf8_lossy(&pdd(&["sweep", "--help"]).stdout).into_owned();
    assert!(help.contains("Exit codes: 0 every point reached E4"), "{help}");
    let example = help.lines().find_map(|l| l.trim().strip_prefix("Example: pdd ")).expect("an example line");
    let d = dir("example");
    let out = d.to_str().unwrap();
    let args: Vec<String> = example.split_whitespace().map(|a| a.replace("out/", &format!("{out}/"))).collect();
    let o = Command::new(env!("CARGO_BIN_EXE_pdd")).args(&args).output().unwrap();
    assert!(o.status.success(), "{example}: {}", text(&o));
    assert!(d.join("sweep.h5").is_file() && d.join("sweep").join("sweep_t_e1_s.png").is_file(), "{example}");
}
