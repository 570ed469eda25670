//! What the readers of device files, measured CSVs and run archives tell a user about a file
//! they refuse or accept: one test per message that used to mislead.

use std::path::{Path, PathBuf};

use pddsim::config::{ConfigError, DeviceConfig, REFERENCE_JSON};
use pddsim::io::measured::MeasuredRun;
use pddsim::io::run_archive::RunData;

mod common;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("readers").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The reference file with the `"value"` of one parameter replaced by `value` and its unit by
/// `unit`, as text.
fn reference_with(path: &str, value: serde_json::Value, unit: &str) -> String {
    let mut v: serde_json::Value = serde_json::from_str(REFERENCE_JSON).unwrap();
    let mut node = &mut v;
    for seg in path.split('.') {
        node = &mut node[seg];
    }
    node["value"] = value;
    node["unit"] = unit.into();
    serde_json::to_string_pretty(&v).unwrap()
}

#[test]
fn a_unitless_value_out_of_range_is_printed_without_a_dash_for_its_unit() {
    let text = reference_with("mortar.shear_pins.N_pins", 0.into(), "-");
    let e = DeviceConfig::from_json_str(&text, "pins.json").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("pins.json: field `mortar.shear_pins.N_pins`: 0 is out of range (allowed: integer 1..64);"),
        "{msg}"
    );
    assert!(!msg.contains(" - "), "{msg}");
}

#[test]
fn a_value_out_of_range_is_reported_as_written_with_its_si_value_rounded() {
    let text = reference_with("environment.operation.T_op", (-300).into(), "degC");
    let e = DeviceConfig::from_json_str(&text, "cold.json").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("field `environment.operation.T_op`: -300 degC (-26.85 K) is out of range (allowed: > 0 K)"),
        "{msg}"
    );
    assert!(!msg.contains("26.850000000000023"), "{msg}");
    // Written in the SI unit, the value is not repeated.
    let text = reference_with("environment.operation.T_op", (-5).into(), "K");
    let msg = DeviceConfig::from_json_str(&text, "cold.json").unwrap_err().to_string();
    assert!(msg.contains("`environment.operation.T_op`: -5 K is out of range (allowed: > 0 K)"), "{msg}");
}

#[test]
fn a_json_file_starting_with_a_utf8_byte_order_mark_is_read() {
    let text = format!("\u{feff}{REFERENCE_JSON}");
    let cfg = DeviceConfig::from_json_str(&text, "bom.json").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg, DeviceConfig::from_json_str(REFERENCE_JSON, "bom.json").unwrap());
    // Through the file reader too, as `pdd run` reads it.
    let dir = scratch("bom");
    let path = dir.join("bom.json");
    std::fs::write(&path, text.as_bytes()).unwrap();
    DeviceConfig::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn a_duplicate_key_is_refused_naming_its_path_and_line() {
    // The reference with a second "value" in mortar.pack.m_pack, on a line of its own.
    let text = reference_with("mortar.pack.m_pack", 2.5.into(), "kg");
    let needle = "\"value\": 2.5,";
    let at = text.find(needle).expect("m_pack value in the pretty text");
    let doubled = format!("{}{needle}\n      \"value\": 25,{}", &text[..at], &text[at + needle.len()..]);
    let line = doubled[..doubled.find("\"value\": 25").unwrap()].matches('\n').count() + 1;
    let e = DeviceConfig::from_json_str(&doubled, "dup.json").unwrap_err();
    assert!(matches!(e, ConfigError::DuplicateKey { .. }), "{e:?}");
    assert_eq!(e.path(), Some("mortar.pack.m_pack.value"));
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("dup.json:{line}:")), "{msg}");
    assert!(msg.contains("duplicate key `mortar.pack.m_pack.value`"), "{msg}");
    // At the top level, and inside an array, the path is named as well.
    let e = DeviceConfig::from_json_str("{\"name\": \"a\", \"name\": \"b\"}", "top.json").unwrap_err();
    assert_eq!(e.to_string(), "top.json:1:20: duplicate key `name` (a key may appear once in an object)");
    let e = DeviceConfig::from_json_str("{\"_c\": [{\"a\": 1, \"a\": 2}]}", "arr.json").unwrap_err();
    assert_eq!(e.path(), Some("_c[0].a"), "{e}");
}

#[test]
fn a_repeated_time_in_a_csv_blames_the_time_column_and_its_line() {
    let text = "time_s,p_gg_pa,force_n\n0,1e6,2000\n0.001,2e6,2500\n0.001,2.1e6,2600\n";
    let e = MeasuredRun::parse(text, "shot.csv").unwrap_err();
    assert_eq!((e.line, e.column.as_deref()), (Some(4), Some("time_s")), "{e}");
    let msg = e.to_string();
    assert!(msg.starts_with("shot.csv:4: column `time_s`: time 0.001 s repeats line 3"), "{msg}");
    assert!(msg.contains("`p_gg_pa`"), "names the channel sampled twice: {msg}");
    // Rows of several recorders at one time are still fine when they sample other channels.
    MeasuredRun::parse("time_s,p_gg_pa,force_n\n0,1e6,\n0,,2000\n0.001,2e6,2500\n", "merged.csv").unwrap();
}

#[test]
fn a_missing_csv_is_named_as_missing() {
    let e = MeasuredRun::read("/nonexistent/shot.csv").unwrap_err();
    assert_eq!(e.to_string(), "/nonexistent/shot.csv: no such file");
}

#[test]
fn a_missing_archive_is_named_as_missing_not_as_a_missing_group() {
    let e = RunData::load("nothere.h5").unwrap_err();
    assert_eq!(e.to_string(), "nothere.h5: no such file");
}

#[test]
fn a_file_that_is_not_hdf5_is_named_as_such() {
    let dir = scratch("not_hdf5");
    let path = dir.join("device.h5");
    std::fs::write(&path, REFERENCE_JSON).unwrap();
    let msg = RunData::load(&path).unwrap_err().to_string();
    assert_eq!(
        msg,
        format!("{}: not an HDF5 file; a run archive (pddsim-archive/1) is written by `pdd run -o`", path.display())
    );
    let msg = RunData::load(&dir).unwrap_err().to_string();
    assert_eq!(msg, format!("{}: is a directory, not a run archive", dir.display()));
}

#[test]
fn a_converge_archive_is_named_for_what_it_is() {
    let dir = scratch("converge_archive");
    let path = dir.join("ladder.h5");
    {
        let mut w = pddsim::io::archive::ArchiveWriter::create(&path).unwrap();
        w.set_attr_str("/", "format", "pddsim-converge/1").unwrap();
        w.write_f64_1d("/ladder/rtol", &[1e-4, 1e-6], "1", "rtol").unwrap();
        w.finish().unwrap();
    }
    let msg = RunData::load(&path).unwrap_err().to_string();
    assert_eq!(
        msg,
        format!(
            "{} is a pddsim-converge/1 archive (written by `pdd converge -o`); a run archive \
             (pddsim-archive/1) is written by `pdd run -o`",
            path.display()
        )
    );
}

/// The error lines `docs/measured-data.md` shows are the reader's own, for the inputs below.
#[test]
fn the_errors_shown_in_the_measured_data_doc_are_the_readers_own() {
    let doc = common::fixture("../docs/measured-data.md");
    let head = "# test: deployment\ntime_s,p_gg_pa,p_pl_pa,force_n\n";
    let rows: String = (0..10).map(|i| format!("{}e-4,1e6,2e5,{}\n", i, 100 * i)).collect();
    let cases = [
        format!("{head}{rows}0.001,1e6,2e5,12.5kN\n"),
        format!(
            "{head}{}",
            (0..13).map(|i| format!("{}e-4,1e6,{},100\n", i, 0.1 + 0.25 * i as f64)).collect::<String>()
        ),
        "time_s,p_gg_pa,force_n\n0,1e6,2000\n0.001,2e6,2500\n0.001,2.1e6,2600\n".to_string(),
    ];
    for text in cases {
        let e = MeasuredRun::parse(&text, "shot.csv").unwrap_err();
        let line = format!("error: {e}");
        assert!(doc.contains(&line), "docs/measured-data.md should show\n{line}");
    }
}

/// The error lines `docs/input-format.md` shows are the reader's own.
#[test]
fn the_errors_shown_in_the_input_format_doc_are_the_readers_own() {
    let doc = common::fixture("../docs/input-format.md");
    let doubled = {
        let text = reference_with("mortar.pack.m_pack", 2.5.into(), "kg");
        let needle = "\"value\": 2.5,";
        let at = text.find(needle).unwrap();
        format!("{}{needle}\n      \"value\": 25,{}", &text[..at], &text[at + needle.len()..])
    };
    let cases = [
        ("pins.json", reference_with("mortar.shear_pins.N_pins", 0.into(), "-")),
        ("cold.json", reference_with("environment.operation.T_op", (-300).into(), "degC")),
        ("dup.json", doubled),
    ];
    for (name, text) in cases {
        let line = format!("error: {}", DeviceConfig::from_json_str(&text, name).unwrap_err());
        assert!(doc.contains(&line), "docs/input-format.md should show\n{line}");
    }
}
