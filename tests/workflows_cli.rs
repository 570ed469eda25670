//! `pdd compare`, `pdd plot` and `pdd report` on real runs of the reference device.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use pddsim::io::archive::ArchiveReader;
use pddsim::io::measured::{Channel, MeasuredRun};

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// A tight reference run and a deliberately coarse one, made once for all tests.
fn runs() -> &'static (PathBuf, PathBuf) {
    static RUNS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (reference, coarse) = (dir.join("ref.h5"), dir.join("coarse.h5"));
        let o = pdd(&["run", "--rtol", "1e-10", "-o", reference.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        let o = pdd(&["run", "--rtol", "1e-4", "-o", coarse.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        (reference, coarse)
    })
}

#[test]
fn a_run_compared_with_itself_has_zero_difference() {
    let (reference, _) = runs();
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        reference.to_str().unwrap(),
        "--rtol",
        "0",
        "--atol",
        "0",
        "--event-tol",
        "0",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let channels = v["channels"].as_array().expect("channels");
    assert!(channels.len() >= 10);
    for c in channels {
        assert_eq!(c["max_abs_diff"].as_f64(), Some(0.0), "{c}");
    }
}

#[test]
fn a_coarse_run_is_caught_and_a_loose_tolerance_accepts_it() {
    let (reference, coarse) = runs();
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/overlay");
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--rtol",
        "1e-6",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "the coarse run must fail at rtol 1e-6:\n{}", text(&o));
    assert!(text(&o).contains("FAIL"));
    assert!(
        out.join("p_gg.png").exists() || std::fs::read_dir(&out).map(|d| d.count() > 0).unwrap_or(false),
        "overlay figures written"
    );
    // At a loose tolerance only the seal friction still differs: it steps from two rings to
    // one at l2, and a grid point between the two runs' l2 times sees the whole step.
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--rtol",
        "0.05",
        "--atol",
        "1",
        "--atol",
        "friction_seals=30",
        "--event-tol",
        "1e-3",
    ]);
    assert_eq!(o.status.code(), Some(0), "a 5 % tolerance accepts the coarse run:\n{}", text(&o));
}

#[test]
fn a_faster_solver_output_in_csv_is_compared() {
    let (reference, _) = runs();
    let r = ArchiveReader::open(reference).unwrap();
    let t = r.read_f64_1d("/timeseries/time").unwrap().values;
    let p_gg = r.read_f64_1d("/timeseries/p_gg").unwrap().values;
    // On the reference's own grid, so that interpolation adds nothing to the offset.
    let step = 1;
    let times: Vec<f64> = t.iter().step_by(step).copied().collect();
    // A "faster solver" that is 0.5 % high on the gas-generator pressure.
    let values: Vec<f64> = p_gg.iter().step_by(step).map(|p| p * 1.005).collect();
    let run = MeasuredRun {
        source: "faster.csv".into(),
        meta: Default::default(),
        channels: vec![Channel { name: "p_gg_pa".into(), unit: "Pa".into(), times_s: times, values }],
    };
    let csv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/faster.csv");
    std::fs::write(&csv, run.to_csv().unwrap()).unwrap();
    let o = pdd(&["compare", reference.to_str().unwrap(), csv.to_str().unwrap(), "--rtol", "1e-3", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ch = v["channels"].as_array().unwrap().iter().find(|c| c["name"] == "p_gg").expect("p_gg compared");
    let rel = ch["max_rel_diff"].as_f64().unwrap();
    assert!((rel - 0.005).abs() < 1e-6, "the 0.5 % offset is measured: {rel}");
    let o = pdd(&["compare", reference.to_str().unwrap(), csv.to_str().unwrap(), "--rtol", "1e-2"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

#[test]
fn plot_writes_the_six_panels_and_report_stands_alone() {
    let (reference, coarse) = runs();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/figures");
    let o = pdd(&[
        "plot",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--channel",
        "mdot_orifices",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in ["overview.png", "overview.svg", "channel_mdot_orifices.png", "channel_mdot_orifices.svg"] {
        let bytes = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(bytes.len() > 10_000, "{f} is only {} bytes", bytes.len());
    }
    assert_eq!(&std::fs::read(dir.join("overview.png")).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let o = pdd(&["plot", reference.to_str().unwrap(), "--channel", "no_such_channel", "-o", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no_such_channel"));

    let rep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/report");
    let measured = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/measured_example.csv");
    let o = pdd(&[
        "report",
        reference.to_str().unwrap(),
        "--measured",
        measured.to_str().unwrap(),
        "-o",
        rep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for needle in
        ["E1 burst disk", "E4 vent complete", "gas_generator.orifices.D_orifice", "<svg", "sundials", "input_sha256"]
    {
        assert!(html.to_lowercase().contains(&needle.to_lowercase()), "report lacks {needle}");
    }
}
