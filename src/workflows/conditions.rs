//! The conditions of a measured firing applied to a device configuration: the `# key: value`
//! header of a measured CSV (docs/measured-data.md) overrides the configuration's parameters for
//! that test (`pdd run --conditions-from TEST.csv`, and the calibration that fits a device to
//! its firings).
//!
//! The mapping is the one table [`CONDITIONS`]. A header value is converted to the parameter's
//! SI unit and checked against the schema's range before anything is changed; a value equal to
//! the configuration's (within the round-off of the unit conversion) is no override and is not
//! reported. The closed bomb's tank keeps its shape: when `tank_cm3` changes the volume, the wall
//! area scales as V^(2/3) (a geometrically similar tank), and both changes are reported.

use std::fmt::Write as _;

use crate::config::{spec, DeviceConfig, TestKind};
use crate::io::measured::{ErrorKind, MeasuredError, MeasuredRun};

use super::Error;

/// One header key and the parameter it sets.
#[derive(Debug, Clone, Copy)]
pub struct Condition {
    /// The `# key:` of the measured file.
    pub key: &'static str,
    /// Unit of the header value.
    pub header_unit: &'static str,
    /// Dotted path of the parameter in the device file.
    pub path: &'static str,
    /// Header value to the parameter's SI value.
    pub to_si: fn(f64) -> f64,
    /// The parameter's SI value to the header value (what `pdd synth` writes).
    pub from_si: fn(f64) -> f64,
}

/// 0 °C in K.
pub const ZERO_CELSIUS_K: f64 = 273.15;
/// 0 °C in hundredths of a kelvin, exact (`273.15 * 100.0` is not).
const ZERO_CELSIUS_CENTI_K: f64 = 27_315.0;

/// °C to K in hundredths, where the sum is exact for a temperature given to 0.01 °C: -40 °C
/// gives the `f64` of 233.15, not the 233.14999999999998 of `-40.0 + 273.15`.
fn celsius_to_kelvin(c: f64) -> f64 {
    (c * 100.0 + ZERO_CELSIUS_CENTI_K) / 100.0
}

fn kelvin_to_celsius(k: f64) -> f64 {
    (k * 100.0 - ZERO_CELSIUS_CENTI_K) / 100.0
}

/// A unit after a number (none for a dimensionless value).
fn with_unit(value: f64, unit: &str) -> String {
    if unit == "-" || unit.is_empty() {
        format!("{value}")
    } else {
        format!("{value} {unit}")
    }
}

/// Every header key that sets a parameter. Divisions by powers of ten, not multiplications by
/// their inverses, because a division is correctly rounded: `1.8 g` gives the same `f64` as a
/// file's `0.0018 kg`.
pub const CONDITIONS: [Condition; 5] = [
    Condition {
        key: "temperature_c",
        header_unit: "°C",
        path: "environment.operation.T_op",
        to_si: celsius_to_kelvin,
        from_si: kelvin_to_celsius,
    },
    Condition {
        key: "assembly_temperature_c",
        header_unit: "°C",
        path: "environment.assembly.T_as",
        to_si: celsius_to_kelvin,
        from_si: kelvin_to_celsius,
    },
    Condition {
        key: "initiators",
        header_unit: "",
        path: "gas_generator.initiators.n_init",
        to_si: |n| n,
        from_si: |n| n,
    },
    Condition {
        key: "propellant_g",
        header_unit: "g",
        path: "gas_generator.propellant.m_load",
        to_si: |g| g / 1e3,
        from_si: |kg| kg * 1e3,
    },
    Condition {
        key: "tank_cm3",
        header_unit: "cm3",
        path: "test.closed_bomb.V_tank",
        to_si: |cm3| cm3 / 1e6,
        from_si: |m3| m3 * 1e6,
    },
];

/// The tank's wall area, scaled with its volume (see the module doc).
pub const TANK_AREA_PATH: &str = "test.closed_bomb.A_tank";

/// Two values closer than this (relative) are the same value written in two units.
pub const SAME_VALUE_RTOL: f64 = 1e-12;

/// One parameter a measured file's header changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path of the parameter.
    pub path: String,
    /// Its SI unit (`before` and `after` are in it).
    pub unit: String,
    pub before: f64,
    pub after: f64,
    /// The header key that set it.
    pub key: &'static str,
}

/// Whether two values are the same within the round-off of a unit conversion.
pub fn same_value(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= SAME_VALUE_RTOL * a.abs().max(b.abs())
}

/// The 1-based line of `# key:` in the file the run was read from, when it can be read again
/// (a run parsed from text in memory has none).
fn header_line(source: &str, key: &str) -> Option<usize> {
    let text = std::fs::read_to_string(source).ok()?;
    text.lines()
        .position(|l| {
            l.trim_start_matches('\u{feff}')
                .trim()
                .strip_prefix('#')
                .and_then(|c| c.split_once(':'))
                .is_some_and(|(k, _)| k.trim() == key)
        })
        .map(|i| i + 1)
}

fn bad_header(measured: &MeasuredRun, key: &str, value: String, expected: String) -> Error {
    Error::Measured(MeasuredError {
        file: measured.source.clone(),
        line: header_line(&measured.source, key),
        column: None,
        kind: Box::new(ErrorKind::BadMeta { key: key.to_string(), value, expected }),
    })
}

/// Whether a firing of kind `measured` may be simulated with a configuration of kind
/// `configured`: the same kind, or deployment and ejection, which are the same ground-stand
/// configuration (the kind only names the test series, config::TestKind).
pub fn kinds_compatible(configured: TestKind, measured: TestKind) -> bool {
    configured == measured
        || matches!(
            (configured, measured),
            (TestKind::Deployment, TestKind::Ejection) | (TestKind::Ejection, TestKind::Deployment)
        )
}

/// The note printed when a measured firing is of the other ground-stand kind than the
/// configuration (accepted, see [`kinds_compatible`]); `None` when the kinds are the same or
/// the file gives none.
pub fn kind_note(config: &DeviceConfig, measured: &MeasuredRun) -> Option<String> {
    let m = measured.test_kind()?;
    let c = config.test_kind();
    (m != c && kinds_compatible(c, m)).then(|| {
        format!(
            "{}: a {m} test run with the {c} configuration {} (the same ground-stand device; the kind only names \
             the series)",
            measured.source,
            config.source_name()
        )
    })
}

/// Applies the conditions of `measured`'s header to `config` and returns what changed, in the
/// order of [`CONDITIONS`]. Nothing is changed on an error: a test kind that does not match
/// the configuration's, a value whose parameter would leave the schema's range, or a
/// configuration that the changed values make inconsistent (e.g. more propellant than the
/// chamber holds). Each error names the file, the header key (and its line when the file can be
/// read) and what was expected.
pub fn apply_conditions(config: &mut DeviceConfig, measured: &MeasuredRun) -> Result<Vec<Override>, Error> {
    if let Some(kind) = measured.test_kind() {
        let configured = config.test_kind();
        if !kinds_compatible(configured, kind) {
            let also = match configured {
                TestKind::Deployment | TestKind::Ejection => " (or the other ground-stand kind)",
                _ => "",
            };
            return Err(bad_header(
                measured,
                "test",
                kind.name().to_string(),
                format!("`{configured}`{also}, the test kind of the configuration {}", config.source_name()),
            ));
        }
    }
    let mut edited = config.clone();
    let mut overrides = Vec::new();
    for c in &CONDITIONS {
        let Some(text) = measured.meta.get(c.key) else {
            continue;
        };
        let header_value: f64 = text.trim().parse().map_err(|_| {
            bad_header(measured, c.key, text.clone(), format!("a number in {}", display_unit(c.header_unit)))
        })?;
        let Some(s) = spec(c.path) else {
            continue;
        };
        if !s.when.applies(edited.test_kind()) {
            // A tank volume for a device without a tank.
            return Err(bad_header(
                measured,
                c.key,
                text.clone(),
                format!(
                    "no `# {}:` for a {} configuration ({} has no {})",
                    c.key,
                    edited.test_kind(),
                    config.source_name(),
                    c.path
                ),
            ));
        }
        let si = (c.to_si)(header_value);
        if !(si.is_finite() && s.range.contains(si)) {
            return Err(bad_header(
                measured,
                c.key,
                text.clone(),
                format!(
                    "a value that keeps {} in its range {}{} (here {})",
                    c.path,
                    s.range.describe(),
                    if s.unit == "-" { String::new() } else { format!(" {}", s.unit) },
                    with_unit(si, s.unit)
                ),
            ));
        }
        let before = edited.get(c.path).map_err(Error::Config)?;
        if same_value(before, si) {
            continue;
        }
        edited.set(c.path, si).map_err(Error::Config)?;
        overrides.push(Override { path: c.path.to_string(), unit: s.unit.to_string(), before, after: si, key: c.key });
        if c.path == "test.closed_bomb.V_tank" {
            let area_before = edited.get(TANK_AREA_PATH).map_err(Error::Config)?;
            let area_after = area_before * (si / before).powf(2.0 / 3.0);
            edited.set(TANK_AREA_PATH, area_after).map_err(Error::Config)?;
            let unit = spec(TANK_AREA_PATH).map_or("m2", |s| s.unit);
            overrides.push(Override {
                path: TANK_AREA_PATH.to_string(),
                unit: unit.to_string(),
                before: area_before,
                after: area_after,
                key: c.key,
            });
        }
    }
    crate::config::Device::from_config(&edited).map_err(Error::Config)?;
    *config = edited;
    Ok(overrides)
}

fn display_unit(unit: &str) -> &str {
    if unit.is_empty() {
        "whole numbers"
    } else {
        unit
    }
}

/// The lines a command prints for the overrides taken from `source`: one per parameter, with
/// its value before and after, and the header key that set it. Empty when nothing changed.
pub fn describe(overrides: &[Override], source: &str) -> String {
    let mut out = String::new();
    if overrides.is_empty() {
        return out;
    }
    let _ = writeln!(out, "conditions from {source}:");
    for o in overrides {
        let _ = writeln!(out, "  {} = {} (was {}; # {})", o.path, with_unit(o.after, &o.unit), o.before, o.key);
    }
    out
}

/// The header value of the parameter a [`Condition`] sets, in the shortest decimal that reads
/// back to the same parameter value (within [`SAME_VALUE_RTOL`]), so that a header written from
/// a configuration applies to it as no override.
pub fn header_text(condition: &Condition, value_si: f64) -> String {
    let header = (condition.from_si)(value_si);
    for digits in 0..=17 {
        let text = format!("{header:.digits$}");
        if let Ok(back) = text.parse::<f64>() {
            if same_value((condition.to_si)(back), value_si) {
                return trim_zeros(text);
            }
        }
    }
    format!("{header}")
}

fn trim_zeros(text: String) -> String {
    if !text.contains('.') {
        return text;
    }
    let t = text.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" {
        "0".into()
    } else {
        t.to_string()
    }
}

/// The condition of a header key.
pub fn condition(key: &str) -> Option<&'static Condition> {
    CONDITIONS.iter().find(|c| c.key == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measured(header: &str) -> MeasuredRun {
        MeasuredRun::parse(&format!("{header}time_s,p_gg_pa\n0,101325\n0.001,2e7\n"), "shot.csv").unwrap()
    }

    #[test]
    fn every_condition_names_a_schema_parameter_and_converts_both_ways() {
        for c in &CONDITIONS {
            assert!(spec(c.path).is_some(), "{}", c.path);
            // Round trip in SI, where the relative test is meaningful (0 °C is not 0 K).
            for v in [-40.0, 0.0, 1.8, 21.0, 150.0] {
                let si = (c.to_si)(v);
                assert!(same_value((c.to_si)((c.from_si)(si)), si), "{} {v}", c.key);
            }
        }
        assert!(spec(TANK_AREA_PATH).is_some());
        // Temperatures to 0.01 °C give the K of a file written in K.
        assert_eq!(celsius_to_kelvin(-40.0), 233.15);
        assert_eq!(celsius_to_kelvin(21.0), 294.15);
        assert_eq!(celsius_to_kelvin(-17.5), 255.65);
    }

    #[test]
    fn header_text_reads_back_to_the_same_value() {
        let t = condition("temperature_c").unwrap();
        assert_eq!(header_text(t, 293.15), "20");
        assert_eq!(header_text(t, 233.15), "-40");
        let m = condition("propellant_g").unwrap();
        assert_eq!(header_text(m, 0.0018), "1.8");
        let v = condition("tank_cm3").unwrap();
        assert_eq!(header_text(v, 1e-5), "10");
        let odd = 1.0 / 3.0 * 1e-3;
        let text = header_text(m, odd);
        assert!(same_value((m.to_si)(text.parse().unwrap()), odd), "{text}");
    }

    #[test]
    fn equal_values_are_no_override_and_changed_ones_are_reported() {
        let mut cfg = DeviceConfig::reference();
        let t_op = cfg.get("environment.operation.T_op").unwrap();
        let same = header_text(condition("temperature_c").unwrap(), t_op);
        let m = measured(&format!("# test: deployment\n# temperature_c: {same}\n# initiators: 1\n"));
        let before = cfg.get("gas_generator.initiators.n_init").unwrap();
        let o = apply_conditions(&mut cfg, &m).unwrap();
        if before == 1.0 {
            assert!(o.is_empty(), "{o:?}");
        } else {
            assert_eq!(o.len(), 1, "{o:?}");
            assert_eq!(o[0].path, "gas_generator.initiators.n_init");
            assert_eq!((o[0].before, o[0].after, o[0].key), (before, 1.0, "initiators"));
        }
        assert_eq!(cfg.get("gas_generator.initiators.n_init").unwrap(), 1.0);
        assert_eq!(cfg.get("environment.operation.T_op").unwrap(), t_op);
        let text = describe(&o, "shot.csv");
        assert_eq!(text.lines().count(), if o.is_empty() { 0 } else { 2 }, "{text}");
    }

    #[test]
    fn bad_headers_are_named_errors_and_change_nothing() {
        let reference = DeviceConfig::reference();
        let mut cfg = reference.clone();
        let e = apply_conditions(&mut cfg, &measured("# test: closed_bomb\n")).unwrap_err().to_string();
        assert!(e.starts_with("shot.csv"), "{e}");
        assert!(e.contains("# test: closed_bomb") && e.contains("`deployment`"), "{e}");
        // Nine initiators: out of the schema's 1..8.
        let e =
            apply_conditions(&mut cfg, &measured("# temperature_c: -30\n# initiators: 9\n")).unwrap_err().to_string();
        assert!(e.contains("# initiators: 9") && e.contains("integer 1..8"), "{e}");
        // The temperature, valid on its own, was not applied either.
        assert_eq!(
            cfg.get("environment.operation.T_op").unwrap(),
            reference.get("environment.operation.T_op").unwrap()
        );
        // A tank for a device without one.
        let e = apply_conditions(&mut cfg, &measured("# tank_cm3: 50\n")).unwrap_err().to_string();
        assert!(e.contains("# tank_cm3: 50") && e.contains("test.closed_bomb.V_tank"), "{e}");
        // Ejection data with the deployment configuration: accepted, with a note.
        let m = measured("# test: ejection\n");
        assert!(apply_conditions(&mut cfg, &m).unwrap().is_empty());
        assert!(kind_note(&cfg, &m).unwrap().contains("ejection test run with the deployment configuration"));
        assert!(kind_note(&cfg, &measured("# test: deployment\n")).is_none());
    }

    #[test]
    fn an_error_names_the_line_of_a_file() {
        let dir = std::env::temp_dir().join(format!("pdd-conditions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cold.csv");
        std::fs::write(&path, "# test: deployment\n# note: x\n# initiators: 0\ntime_s,p_gg_pa\n0,1e5\n").unwrap();
        let m = MeasuredRun::read(&path).unwrap();
        let mut cfg = DeviceConfig::reference();
        let e = apply_conditions(&mut cfg, &m).unwrap_err();
        let Error::Measured(e) = e else { panic!("{e}") };
        assert_eq!(e.line, Some(3), "{e}");
        assert!(e.to_string().starts_with(&format!("{}:3: ", path.display())), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
