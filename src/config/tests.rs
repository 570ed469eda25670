//! The device-file layer end to end: parsing, errors, path access, the schema and its docs.

use serde_json::Value;

use super::document::{lookup, lookup_mut};
use super::schema::{schema_markdown, units_markdown};
use super::*;

const DOC: &str = include_str!("../../docs/input-format.md");

fn reference_value() -> Value {
    serde_json::from_str(REFERENCE_JSON).unwrap()
}

fn parse(v: &Value) -> Result<DeviceConfig, ConfigError> {
    DeviceConfig::from_json_str(&v.to_string(), "test.json")
}

fn edit(path: &str, f: impl FnOnce(&mut Value)) -> Value {
    let mut v = reference_value();
    f(lookup_mut(&mut v, path).unwrap());
    v
}

fn remove(path: &str) -> Value {
    let (group, key) = path.rsplit_once('.').unwrap();
    edit(group, |g| {
        g.as_object_mut().unwrap().remove(key).unwrap();
    })
}

fn closed_bomb() -> Value {
    let mut v = edit("test", |t| {
        t["kind"] = Value::from("closed_bomb");
        t["ground"] = Value::from(false);
    });
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 250, "unit": "cm3", "source": "chosen: small tank"},
        "A_tank": {"value": 250, "unit": "cm2"}
    });
    v
}

#[test]
fn reference_parses_into_device() {
    let cfg = DeviceConfig::reference();
    assert_eq!(cfg.name(), "reference");
    assert_eq!(cfg.source_name(), REFERENCE_SOURCE);
    let d = Device::from_config(&cfg).unwrap();
    assert_eq!(d.gas_generator.orifices.n_orifices, 8);
    assert_eq!(d.gas_generator.grain.n_perf, 7);
    assert_eq!(d.gas_generator.initiators.n_init, 2);
    assert_eq!(d.gas_generator.propellant.load_mass_kg, 0.00801);
    assert_eq!(d.mortar.tube.bore_diameter_m, 0.09);
    assert_eq!(d.test.kind, TestKind::Deployment);
    assert!(d.test.ground && d.test.tank.is_none());
    assert_eq!(d.model.initiator_model, InitiatorModel::Source);
    assert!(!d.model.piston_capture && d.model.heat_loss && d.model.radiation);
    assert_eq!(d, Device::reference());
}

#[test]
fn reference_file_is_written_as_to_json_writes_it() {
    assert_eq!(DeviceConfig::reference().to_json(), REFERENCE_JSON);
}

#[test]
fn round_trip_keeps_what_was_written() {
    let v = edit("gas_generator.propellant.m_load", |p| {
        p["value"] = Value::from(8.01);
        p["unit"] = Value::from("g");
        p["_note"] = Value::from("comments survive");
    });
    let cfg = parse(&v).unwrap();
    let again = DeviceConfig::from_json_str(&cfg.to_json(), "again.json").unwrap();
    assert_eq!(again.as_value(), &v);
    assert_eq!(again.to_json(), cfg.to_json());
    assert!(cfg.to_json().contains("\"unit\": \"g\""));
}

#[test]
fn unit_conversion_to_si() {
    let v = edit("gas_generator.propellant.m_load", |p| {
        p["value"] = Value::from(8.01);
        p["unit"] = Value::from("g");
    });
    let cfg = parse(&v).unwrap();
    let m = cfg.get("gas_generator.propellant.m_load").unwrap();
    assert!((m - 0.00801).abs() <= 1e-15 * 0.00801, "{m}");
    let v = edit("environment.operation.T_op", |p| {
        p["value"] = Value::from(-40.0);
        p["unit"] = Value::from("degC");
    });
    let t = parse(&v).unwrap().get("environment.operation.T_op").unwrap();
    assert!((t - 233.15).abs() < 1e-12);
    let v = edit("gas_generator.chamber.P_burst", |p| {
        p["value"] = Value::from(30);
        p["unit"] = Value::from("MPa");
    });
    let cfg = parse(&v).unwrap();
    assert_eq!(cfg.get("gas_generator.chamber.P_burst").unwrap(), 30e6);
    let r = cfg.resolved().unwrap().into_iter().find(|r| r.path == "gas_generator.chamber.P_burst").unwrap();
    assert_eq!((r.value, r.unit, r.written_value), (30e6, "Pa", 30.0));
    assert_eq!(r.written_unit, "MPa");
}

#[test]
fn unconvertible_unit_is_an_error() {
    let v = edit("gas_generator.propellant.m_load", |p| {
        p["unit"] = Value::from("mm");
    });
    let e = parse(&v).unwrap_err();
    assert!(matches!(e, ConfigError::BadUnit { path: "gas_generator.propellant.m_load", .. }));
    let msg = e.to_string();
    assert!(msg.contains("test.json") && msg.contains("`mm`") && msg.contains("`g`"), "{msg}");
}

#[test]
fn missing_field_names_its_path() {
    let e = parse(&remove("gas_generator.chamber.V_cc")).unwrap_err();
    assert_eq!(e.path(), Some("gas_generator.chamber.V_cc"));
    assert!(matches!(e, ConfigError::Missing { .. }));
    assert!(e.to_string().contains("test.json: missing field `gas_generator.chamber.V_cc`"));
    let e = parse(&remove("mortar.lid")).unwrap_err();
    assert_eq!(e.path(), Some("mortar.lid"));
    let e = parse(&remove("mortar.lid.m_lid.unit")).unwrap_err();
    assert_eq!(e.path(), Some("mortar.lid.m_lid.unit"));
    let e = parse(&remove("model.heat_loss")).unwrap_err();
    assert_eq!(e.path(), Some("model.heat_loss"));
}

#[test]
fn unknown_field_names_its_path_and_suggests() {
    let v = edit("gas_generator.chamber", |c| {
        let m = c.as_object_mut().unwrap();
        let p = m.remove("V_cc").unwrap();
        m.insert("V_c".to_string(), p);
    });
    let e = parse(&v).unwrap_err();
    assert_eq!(
        e,
        ConfigError::Unknown {
            file: "test.json".to_string(),
            path: "gas_generator.chamber.V_c".to_string(),
            suggestion: Some("V_cc".to_string()),
        }
    );
    assert!(e.to_string().contains("did you mean `V_cc`?"));
    let mut v = reference_value();
    let m = v.as_object_mut().unwrap().remove("mortar").unwrap();
    v.as_object_mut().unwrap().insert("mortr".to_string(), m);
    let e = parse(&v).unwrap_err();
    assert_eq!(e.path(), Some("mortr"));
    assert!(e.to_string().contains("did you mean `mortar`?"), "{e}");
    let v = edit("mortar.lid.m_lid", |p| p["valeu"] = Value::from(1.0));
    let e = parse(&v).unwrap_err();
    assert_eq!(e.path(), Some("mortar.lid.m_lid.valeu"));
    assert!(e.to_string().contains("did you mean `value`?"));
    let v = edit("mortar", |p| p["zzzzzz"] = Value::from(1.0));
    assert!(matches!(parse(&v), Err(ConfigError::Unknown { suggestion: None, .. })));
}

#[test]
fn out_of_range_values_are_rejected() {
    let cases: &[(&str, f64)] = &[
        ("gas_generator.orifices.Cd", 1.2),
        ("gas_generator.orifices.Cd", 0.0),
        ("mortar.pack.m_pack", -2.5),
        ("gas_generator.propellant.gamma_prop", 1.0),
        ("gas_generator.grain.N_perf", 5.0),
        ("gas_generator.orifices.n_orifices", 8.5),
        ("gas_generator.initiators.n_init", 0.0),
    ];
    for &(path, value) in cases {
        let v = edit(path, |p| p["value"] = Value::from(value));
        let e = parse(&v).unwrap_err();
        assert!(matches!(e, ConfigError::OutOfRange { .. }), "{path}: {e}");
        assert_eq!(e.path(), Some(path));
    }
    let v = edit("gas_generator.grain.N_perf", |p| p["value"] = Value::from(19));
    let msg = parse(&v).unwrap_err().to_string();
    assert!(msg.contains("integer 7") && msg.contains("7-perforation"), "{msg}");
}

#[test]
fn wrong_types_are_rejected() {
    let v = edit("mortar.lid.m_lid", |p| p["value"] = Value::from("heavy"));
    let e = parse(&v).unwrap_err();
    assert_eq!(e.path(), Some("mortar.lid.m_lid.value"));
    assert!(e.to_string().contains("expected a number, found a string"));
    let v = edit("mortar.lid", |p| p["m_lid"] = Value::from(0.12));
    assert!(matches!(parse(&v), Err(ConfigError::WrongType { .. })));
    let v = edit("mortar", |p| p["lid"] = Value::from(0.12));
    assert_eq!(parse(&v).unwrap_err().path(), Some("mortar.lid"));
    let v = edit("test", |p| p["ground"] = Value::from("yes"));
    assert_eq!(parse(&v).unwrap_err().path(), Some("test.ground"));
    assert!(matches!(DeviceConfig::from_json_str("[1, 2]", "a.json"), Err(ConfigError::WrongType { .. })));
}

#[test]
fn bad_switch_and_format_values_are_rejected() {
    let v = edit("model", |m| m["initiator_model"] = Value::from("legacy"));
    let e = parse(&v).unwrap_err();
    assert_eq!(e.path(), Some("model.initiator_model"));
    assert!(e.to_string().contains("did you mean \"legacy_pressure\"?"), "{e}");
    let mut v = reference_value();
    v["format"] = Value::from("pddsim-device/2");
    assert!(matches!(parse(&v), Err(ConfigError::BadValue { .. })));
}

#[test]
fn syntax_error_reports_line_and_column() {
    let text = "{\n  \"format\": \"pddsim-device/1\",\n  \"name\": oops\n}";
    match DeviceConfig::from_json_str(text, "bad.json").unwrap_err() {
        ConfigError::Syntax { file, line, column, .. } => {
            assert_eq!((file.as_str(), line), ("bad.json", 3));
            assert!((11..=13).contains(&column), "{column}");
        }
        e => panic!("{e}"),
    }
    let e = DeviceConfig::from_json_str(text, "bad.json").unwrap_err();
    assert!(e.to_string().starts_with("bad.json:3:"), "{e}");
}

#[test]
fn no_input_panics() {
    // Every prefix of a valid file is an invalid one.
    let text = REFERENCE_JSON;
    for end in (0..text.len()).step_by(37).filter(|i| text.is_char_boundary(*i)) {
        assert!(DeviceConfig::from_json_str(&text[..end], "cut.json").is_err());
    }
    for doc in ["", "null", "1e999", "{\"format\": 1}", "{\"format\": \"pddsim-device/1\"}"] {
        assert!(DeviceConfig::from_json_str(doc, "x.json").is_err(), "{doc}");
    }
    let v = edit("mortar.lid.m_lid", |p| {
        p["value"] = Value::from(1e308);
        p["unit"] = Value::from("kN");
    });
    // kN is not a mass unit; with a right unit, overflow in conversion is non-finite.
    assert!(matches!(parse(&v), Err(ConfigError::BadUnit { .. })));
    let v = edit("gas_generator.chamber.P_burst", |p| {
        p["value"] = Value::from(1e308);
        p["unit"] = Value::from("GPa");
    });
    assert!(matches!(parse(&v), Err(ConfigError::NonFinite { .. })));
}

#[test]
fn set_and_get_by_path() {
    let mut cfg = DeviceConfig::reference();
    cfg.set("gas_generator.orifices.Cd", 0.7).unwrap();
    assert_eq!(cfg.get("gas_generator.orifices.Cd").unwrap(), 0.7);
    cfg.set("gas_generator.orifices.n_orifices", 10.0).unwrap();
    assert!(cfg.to_json().contains("\"value\": 10,"));
    let d = Device::from_config(&cfg).unwrap();
    assert_eq!((d.gas_generator.orifices.cd, d.gas_generator.orifices.n_orifices), (0.7, 10));
    let again = DeviceConfig::from_json_str(&cfg.to_json(), "x").unwrap();
    assert_eq!(again.get("gas_generator.orifices.Cd").unwrap(), 0.7);
    assert!(matches!(cfg.set("gas_generator.orifices.Cd", 1.5), Err(ConfigError::OutOfRange { .. })));
    assert!(matches!(cfg.set("gas_generator.orifices.Cd", f64::NAN), Err(ConfigError::NonFinite { .. })));
    assert_eq!(cfg.get("gas_generator.orifices.Cd").unwrap(), 0.7);
    match cfg.get("gas_generator.Cd").unwrap_err() {
        ConfigError::UnknownParameter { suggestion, .. } => {
            assert_eq!(suggestion.as_deref(), Some("gas_generator.orifices.Cd"))
        }
        e => panic!("{e}"),
    }
    assert!(cfg.get("test.closed_bomb.V_tank").is_err());
    assert_eq!(cfg.paths().len(), count(When::Always));
    for s in cfg.paths() {
        let v = cfg.get(s.path).unwrap();
        cfg.set(s.path, v).unwrap();
    }
    assert_eq!(Device::from_config(&cfg).unwrap().gas_generator.orifices.cd, 0.7);
    cfg.set_option("model.piston_capture", OptionValue::Bool(true)).unwrap();
    assert!(Device::from_config(&cfg).unwrap().model.piston_capture);
    assert!(cfg.set_option("model.initiator_model", OptionValue::Choice("x".into())).is_err());
    let before = cfg.clone();
    let e = cfg.set_option("test.kind", OptionValue::Choice("closed_bomb".into())).unwrap_err();
    assert_eq!(e.path(), Some("test.closed_bomb"));
    assert_eq!(cfg, before);
    assert!(matches!(DeviceConfig::from_file("/nonexistent/device.json"), Err(ConfigError::Io { .. })));
}

/// Number of schema parameters with the condition `when`.
fn count(when: When) -> usize {
    SCHEMA.iter().filter(|s| s.when == when).count()
}

#[test]
fn closed_bomb_needs_its_tank_and_only_then() {
    let cfg = DeviceConfig::from_value(closed_bomb(), "bomb.json").unwrap();
    let d = Device::from_config(&cfg).unwrap();
    let tank = d.test.tank.unwrap();
    assert!((tank.volume_m3 - 250e-6).abs() < 1e-18);
    assert!((tank.wall_area_m2 - 0.025).abs() < 1e-15);
    assert_eq!(cfg.paths().len(), count(When::Always) + count(When::ClosedBomb));
    let mut v = closed_bomb();
    v["test"].as_object_mut().unwrap().remove("closed_bomb");
    assert_eq!(parse(&v).unwrap_err().path(), Some("test.closed_bomb"));
    let mut v = closed_bomb();
    v["test"]["kind"] = Value::from("deployment");
    assert!(matches!(parse(&v), Err(ConfigError::BadValue { .. })));
}

#[test]
fn inconsistent_values_are_rejected() {
    let v = edit("gas_generator.grain.d_perf", |p| p["value"] = Value::from(0.0011));
    let e = parse(&v).unwrap_err();
    assert!(matches!(e, ConfigError::Inconsistent { .. }), "{e}");
    assert_eq!(e.path(), Some("gas_generator.grain.D_grain"));
    let v = edit("gas_generator.propellant.m_load", |p| p["value"] = Value::from(0.031));
    assert!(matches!(parse(&v), Err(ConfigError::Inconsistent { .. })));
    let v = edit("test.kind", |k| *k = Value::from("flight"));
    assert!(matches!(parse(&v), Err(ConfigError::Inconsistent { .. })));
    let mut cfg = DeviceConfig::reference();
    cfg.set("mortar.seals.l1", 0.4).unwrap();
    assert!(Device::from_config(&cfg).is_err());
}

#[test]
fn reference_holds_every_schema_path_and_resolves() {
    let v = reference_value();
    for s in SCHEMA.iter().filter(|s| s.when == When::Always) {
        let p = lookup(&v, s.path).unwrap_or_else(|m| panic!("reference lacks {m}"));
        assert_eq!(p["unit"], Value::from(s.unit), "{}", s.path);
        assert!(p["description"].is_string() && p["source"].is_string(), "{}", s.path);
    }
    for o in OPTIONS {
        assert!(lookup(&v, o.path).is_ok(), "{}", o.path);
    }
    let r = DeviceConfig::reference().resolved().unwrap();
    assert_eq!(r.len(), count(When::Always));
    assert!(r.iter().all(|p| !p.source.is_empty() && !p.description.is_empty()));
}

#[test]
fn schema_is_well_formed() {
    for (i, s) in SCHEMA.iter().enumerate() {
        assert!(units::SI_UNITS.contains(&s.unit), "{}: {}", s.path, s.unit);
        assert!(SCHEMA[..i].iter().all(|o| o.path != s.path), "duplicate {}", s.path);
        assert!(OPTIONS.iter().all(|o| !o.path.starts_with(s.path)));
    }
}

#[test]
fn docs_list_every_parameter_and_unit() {
    assert!(
        DOC.contains(&schema_markdown()),
        "docs/input-format.md is out of date; its parameter table should read:\n{}",
        schema_markdown()
    );
    assert!(
        DOC.contains(&units_markdown()),
        "docs/input-format.md is out of date; its unit table should read:\n{}",
        units_markdown()
    );
}

/// The document with every parameter that is written in its SI unit and has an engineering
/// unit rewritten in the first engineering unit of `units::UNITS`; also the number rewritten.
fn in_engineering_units(mut v: Value) -> (Value, usize) {
    let mut rewritten = 0;
    for s in SCHEMA {
        let Some(unit) = units::UNITS.iter().find(|u| u.si == s.unit) else { continue };
        let Some(p) = lookup_mut(&mut v, s.path) else { continue };
        if p["unit"] != s.unit {
            continue;
        }
        let si = p["value"].as_f64().unwrap();
        p["value"] = Value::from((si - unit.offset) / unit.factor);
        p["unit"] = Value::from(unit.name);
        rewritten += 1;
    }
    (v, rewritten)
}

/// The table generates both `SCHEMA` and the `Device` structs: every schema path that applies
/// to a document must be read into a device field, and the device must give back the value the
/// document holds at that path.
#[test]
fn every_schema_path_resolves_on_the_device_and_round_trips() {
    let (reference_eng, n) = in_engineering_units(reference_value());
    assert!(n > 60, "only {n} parameters rewritten");
    let (bomb_eng, _) = in_engineering_units(closed_bomb());
    let configs = [
        DeviceConfig::reference(),
        DeviceConfig::from_value(closed_bomb(), "bomb.json").unwrap(),
        DeviceConfig::from_value(reference_eng, "reference_eng.json").unwrap(),
        DeviceConfig::from_value(bomb_eng, "bomb_eng.json").unwrap(),
    ];
    for cfg in configs {
        let file = cfg.source_name().to_string();
        let device = Device::from_config(&cfg).unwrap();
        assert_eq!(device.name, cfg.name());
        let values = device.parameter_values();
        let paths: Vec<&str> = values.iter().map(|(path, _)| *path).collect();
        let expected: Vec<&str> = cfg.paths().iter().map(|s| s.path).collect();
        assert_eq!(paths, expected, "{file}");
        for (path, value) in &values {
            assert_eq!(*value, cfg.get(path).unwrap(), "{file}: {path}");
        }
        // Document -> Device -> document: the device's values, written back in SI over what
        // the document wrote, read into the same device.
        let mut written = cfg.clone();
        for (path, value) in &values {
            written.set(path, *value).unwrap();
        }
        assert_eq!(Device::from_config(&written).unwrap(), device, "{file}");
    }
}

/// Each path reaches its own field: changing one parameter in the document changes exactly
/// that value of the device.
#[test]
fn each_parameter_moves_only_its_own_device_field() {
    let cfg = DeviceConfig::reference();
    let before = Device::from_config(&cfg).unwrap().parameter_values();
    let mut moved = 0;
    for (i, s) in cfg.paths().into_iter().enumerate() {
        let v = cfg.get(s.path).unwrap();
        let step = if s.range.integer { 1.0 } else { (v.abs() * 1e-6).max(1e-9) };
        // Up, else down: one of them stays in range and consistent unless the range is a point.
        let changed = [v + step, v - step].into_iter().find_map(|new| {
            let mut c = cfg.clone();
            c.set(s.path, new).ok()?;
            Some((new, Device::from_config(&c).ok()?))
        });
        let Some((new, device)) = changed else {
            assert_eq!(s.range.min, s.range.max, "{}: no neighbouring value is accepted", s.path);
            continue;
        };
        let after = device.parameter_values();
        assert_eq!(after[i], (s.path, new), "{}", s.path);
        for (j, (a, b)) in before.iter().zip(&after).enumerate() {
            if j != i {
                assert_eq!(a, b, "changing {} moved {}", s.path, a.0);
            }
        }
        moved += 1;
    }
    // Only N_perf (integer 7) has a single allowed value.
    assert_eq!(moved, cfg.paths().len() - 1);
}

/// Every switch reaches the device: changing it to another accepted value changes the device.
#[test]
fn every_switch_reaches_the_device() {
    let cfg = DeviceConfig::reference();
    let device = Device::from_config(&cfg).unwrap();
    for o in OPTIONS {
        let candidates: Vec<OptionValue> = match o.kind {
            OptionKind::Bool => vec![OptionValue::Bool(true), OptionValue::Bool(false)],
            OptionKind::Choice(names) => names.iter().map(|n| OptionValue::Choice(n.to_string())).collect(),
        };
        let current = cfg.get_option(o.path).unwrap();
        let changed = candidates.into_iter().filter(|v| *v != current).find_map(|v| {
            let mut c = cfg.clone();
            c.set_option(o.path, v).ok()?;
            Some(c)
        });
        let changed = changed.unwrap_or_else(|| panic!("{}: no other value is accepted", o.path));
        assert_ne!(Device::from_config(&changed).unwrap(), device, "{}", o.path);
    }
}

/// The config layer sits below the model: none of its files uses a layer above it.
#[test]
fn config_uses_no_layer_above_it() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/config");
    let mut files = 0;
    let mut offenders = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        files += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for layer in ["model", "io", "workflows", "solver"] {
                if ["crate::", "pddsim::", "super::super::"].iter().any(|p| code.contains(&format!("{p}{layer}"))) {
                    offenders.push(format!("{}:{}: {}", path.display(), i + 1, line.trim()));
                }
            }
        }
    }
    assert!(files >= 8, "found only {files} files in {}", dir.display());
    assert!(offenders.is_empty(), "config uses a higher layer:\n{}", offenders.join("\n"));
}

#[test]
fn a_leaf_in_the_wrong_case_suggests_its_full_path() {
    use super::suggest_path;
    let paths = ["gas_generator.orifices.Cd", "gas_generator.chamber.V_cc", "mortar.pack.m_pack"];
    assert_eq!(suggest_path("cd", paths.iter().copied()).as_deref(), Some("gas_generator.orifices.Cd"));
    assert_eq!(suggest_path("M_PACK", paths.iter().copied()).as_deref(), Some("mortar.pack.m_pack"));
    assert_eq!(suggest_path("xyz", paths.iter().copied()), None);
}
