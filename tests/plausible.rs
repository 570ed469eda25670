//! Plausible ranges beside the hard ones (`config::plausible`): a value outside is run with a
//! warning naming it, the unit it was read in, the range and its source; geometry that cannot
//! exist is refused (exit 2) naming each value. No shipped file warns.

use std::path::Path;
use std::process::{Command, Output};

use pddsim::config::plausible::{plausible, PLAUSIBLE};
use pddsim::config::{DeviceConfig, SCHEMA};

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn data(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(rel).display().to_string()
}

#[test]
fn every_parameter_has_a_plausible_range_inside_its_hard_range_with_a_source() {
    assert_eq!(PLAUSIBLE.len(), SCHEMA.len());
    for (s, p) in SCHEMA.iter().zip(PLAUSIBLE) {
        assert_eq!(s.path, p.path, "PLAUSIBLE follows SCHEMA's order");
        assert!(!p.source.is_empty(), "{}", p.path);
        assert!(p.range.min <= p.range.max, "{}", p.path);
        // Inside the hard range: a plausible value is always allowed.
        let lo_ok = s.range.contains(p.range.min) || (s.range.min_open && p.range.min == s.range.min);
        let hi_ok = s.range.contains(p.range.max) || (s.range.max_open && p.range.max == s.range.max);
        assert!(lo_ok && hi_ok, "{}: plausible {:?} outside the hard {}", p.path, p.range, s.range.describe());
    }
}

#[test]
fn no_shipped_device_file_is_implausible() {
    let mut files = vec![data("reference.json"), data("hidden-effect/heavy-pack.json")];
    let campaign = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/campaign");
    for e in std::fs::read_dir(&campaign).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "json") {
            files.push(p.display().to_string());
        }
    }
    assert!(files.len() >= 27);
    for f in &files {
        let cfg = DeviceConfig::from_file(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(cfg.implausible().is_empty(), "{f}: {:?}", cfg.implausible());
        let o = pdd(&["check", f]);
        assert!(o.status.success() && !String::from_utf8_lossy(&o.stdout).contains("warning"), "{f}");
    }
    // Nor the shipped dispersion, in its reference campaign.
    let o = pdd(&["montecarlo", "--dispersion", &data("montecarlo/reference-dispersion.json"), "--n", "1", "--seed", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
}

#[test]
fn an_implausible_value_runs_with_one_warning_naming_value_unit_range_and_source() {
    // 12 mm: allowed (narrower than the bore) but outside 0.2-10 mm.
    let o = pdd(&["run", "--set", "gas_generator.orifices.D_orifice=12mm", "--rtol", "1e-6"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    let expected = "`gas_generator.orifices.D_orifice` = 12 mm (read in `mm`) is outside its plausible range [0.2, 10] mm ([0.0002, 0.01] m) from reference device 1.2 mm";
    assert!(e.contains(expected), "{e}");
    assert_eq!(e.matches("warning:").count(), 1, "once per parameter: {e}");
    // pdd check lists it, and still finds the file valid.
    let o = pdd(&["check", &data("reference.json"), "--set", "gas_generator.orifices.D_orifice=12mm", "--set", "mortar.pack.m_pack=250"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("warning:") && out.contains(expected), "{out}");
    assert!(out.contains("`mortar.pack.m_pack` = 250 kg (read in `kg`) is outside its plausible range [0.1, 100] kg"), "{out}");
    assert!(out.contains(": valid"), "{out}");
    assert!(plausible("gas_generator.orifices.D_orifice").unwrap().source.contains("reference device"));
}

#[test]
fn geometry_that_cannot_exist_is_refused_naming_each_value_and_the_bound() {
    let cases: [(&[&str], &[&str]); 5] = [
        // A forgotten unit: a 1.2 m orifice in a 90 mm bore.
        (
            &["--set", "gas_generator.orifices.D_orifice=1.2"],
            &["`gas_generator.orifices.D_orifice`", "an orifice of 1.2 m", "the bore of 0.09 m", "D_orifice must be below D_bore"],
        ),
        // Each narrower than the bore, but 64 of them have more area than its cross-section.
        (
            &["--set", "gas_generator.orifices.D_orifice=15mm", "--set", "gas_generator.orifices.n_orifices=64"],
            &["64 orifices of 15 mm (0.015 m)", "must be less than both the bore's cross-section"],
        ),
        (&["--set", "mortar.pack.L_pack=50cm"], &["L_pack 50 cm (0.5 m)", "Sm 0.3 m", "L_pack must be at most Sm"]),
        (&["--set", "mortar.seals.A_seal=10cm2"], &["A_seal 10 cm2", "d_seal 0.002 m", "bore of 0.09 m"]),
        (&["--set", "gas_generator.grain.L_grain=5"], &["one grain of D_grain 0.0032 m and L_grain 5 m", "V_cc = 0.0000188 m3"]),
    ];
    for (args, messages) in cases {
        for command in ["run", "check"] {
            let reference = data("reference.json");
            let mut all = vec![command];
            if command == "check" {
                all.push(&reference);
            }
            all.extend_from_slice(args);
            let o = pdd(&all);
            assert_eq!(o.status.code(), Some(2), "{all:?}: {}", stderr(&o));
            for m in messages {
                assert!(stderr(&o).contains(m), "{all:?} lacks {m}: {}", stderr(&o));
            }
        }
    }
}

#[test]
fn a_dispersion_reaching_outside_warns_once_per_campaign() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plausible");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("wide.json");
    std::fs::write(
        &file,
        r#"{"format": "pddsim-dispersion/1", "name": "wide", "description": "orifices drilled anywhere from 5 to 11 mm",
 "parameters": [{"path": "gas_generator.orifices.D_orifice", "distribution": "normal", "unit": "mm", "mean": 8, "sigma": 1}]}"#,
    )
    .unwrap();
    let o = pdd(&["montecarlo", "--dispersion", file.to_str().unwrap(), "--n", "4", "--seed", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.matches("warning:").count(), 1, "one warning for four runs: {e}");
    assert!(e.contains("`gas_generator.orifices.D_orifice` (normal, values read in `mm`) reaches 5e-3 to 1.1e-2 m within three sigma"), "{e}");
}

#[test]
fn docs_list_every_plausible_range() {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/input-format.md")).unwrap();
    let table = pddsim::config::plausible::plausible_markdown();
    assert!(doc.contains(&table), "docs/input-format.md is out of date; its plausible-range table should read:\n{table}");
}

#[test]
fn batches_and_studies_warn_of_their_base_device_once() {
    let expected = "`gas_generator.orifices.D_orifice` = 12 mm (read in `mm`) is outside its plausible range";
    let set = ["--set", "gas_generator.orifices.D_orifice=12mm"];
    for args in [
        vec!["sweep", "--vary", "mortar.pack.m_pack=2.9,3.0", set[0], set[1], "--json"],
        vec!["scenarios", set[0], set[1], "--json"],
    ] {
        let o = pdd(&args);
        let e = stderr(&o);
        assert!(o.status.success(), "{args:?}: {e}");
        assert!(e.contains(expected), "{args:?}: {e}");
        assert_eq!(e.matches("warning:").count(), 1, "{args:?}: once, not per run: {e}");
    }
    // converge takes no --set: a device file holding the value.
    let dir = std::env::temp_dir().join(format!("pddsim-plausible-converge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("wide-orifice.json");
    let o = pdd(&["check", &data("reference.json"), set[0], set[1], "--write", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pdd(&["converge", file.to_str().unwrap(), "--tightest", "1e-7", "--json"]);
    let e = stderr(&o);
    assert!(e.contains(expected), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
