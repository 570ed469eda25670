//! Where fitted values come from, written into the device files that fits write
//! (`calibrated.json` of `pdd calibrate`, `updated.json` of `pdd discrepancy`).
//!
//! A fitted value no longer comes from where the file it was read from said ("thesis 2.1.3"):
//! its `source` names the firings it was fitted to, the command, the date and its standard
//! error, and what it was before, as `pdd check --write` records an edit; the device's name and
//! description say it was calibrated (or updated) and from which firings.

use std::path::{Path, PathBuf};

use crate::config::DeviceConfig;

/// One fitted value, in the parameter's SI unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FittedValue<'a> {
    pub path: &'a str,
    pub unit: &'a str,
    pub value: f64,
    /// None when the data do not determine it.
    pub standard_error: Option<f64>,
}

/// Who fitted, to what, when.
#[derive(Debug, Clone, PartialEq)]
pub struct FitProvenance {
    /// The command, e.g. `pdd calibrate`.
    pub command: String,
    /// The whole command line, to repeat the fit.
    pub command_line: String,
    /// The measured files' names.
    pub firings: Vec<String>,
    /// ISO 8601, UTC.
    pub date_utc: String,
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// The command line as a user would type it: `pdd` for the program's path.
fn typed_command_line(command_line: &str) -> String {
    let mut words = command_line.split(' ');
    let program = words.next().unwrap_or("");
    let rest: Vec<&str> = words.collect();
    let program = if program.ends_with("pdd") { "pdd" } else { program };
    std::iter::once(program).chain(rest).collect::<Vec<_>>().join(" ")
}

/// A unit after a number: none for a dimensionless one.
fn unit_suffix(unit: &str) -> String {
    if matches!(unit, "" | "1" | "-") {
        String::new()
    } else {
        format!(" {unit}")
    }
}

/// A value ± its standard error with its unit, to the digits the error allows (two of the
/// error); "(not determined)" when the data do not determine it.
pub fn value_with_error(value: f64, se: Option<f64>, unit: &str) -> String {
    let unit = unit_suffix(unit);
    match se.filter(|s| s.is_finite() && *s > 0.0) {
        Some(se) if value != 0.0 && !(0.1..1e5).contains(&value.abs()) => {
            let digits = (value.abs().log10().floor() - se.log10().floor() + 1.0).clamp(1.0, 15.0) as usize;
            format!("{value:.digits$e} ± {se:.1e}{unit}")
        }
        Some(se) => {
            let decimals = (1.0 - se.log10().floor()).clamp(0.0, 15.0) as usize;
            format!("{value:.decimals$} ± {se:.decimals$}{unit}")
        }
        None => format!("{value:.6}{unit} (not determined)"),
    }
}

/// [`value_with_error`] as a file's `source` says it.
pub fn with_error(value: f64, se: Option<f64>, unit: &str) -> String {
    match se.filter(|s| s.is_finite() && *s > 0.0) {
        Some(_) => format!("{} (standard error)", value_with_error(value, se, unit)),
        None => {
            let unit = unit_suffix(unit);
            format!("{value}{unit} (standard error: not determined by the data)")
        }
    }
}

impl FitProvenance {
    /// The provenance of a fit made now by `command` to `files`.
    pub fn now(command: &str, command_line: &str, files: &[PathBuf]) -> Self {
        FitProvenance {
            command: command.to_string(),
            command_line: typed_command_line(command_line),
            firings: files.iter().map(|f| file_name(f)).collect(),
            date_utc: crate::io::run_archive::utc_now(),
        }
    }

    /// "the firing A.csv" or "the firings A.csv, B.csv".
    pub fn firings_text(&self) -> String {
        match self.firings.len() {
            1 => format!("the firing {}", self.firings[0]),
            _ => format!("the firings {}", self.firings.join(", ")),
        }
    }

    /// The `source` of one fitted value; `before` is the configuration it was fitted from.
    pub fn source_text(&self, v: &FittedValue, before: &DeviceConfig) -> String {
        let was = match before.get(v.path) {
            Ok(old) => {
                let old_source = before.source_of(v.path);
                let unit = unit_suffix(v.unit);
                if old_source.is_empty() {
                    format!("; was {old}{unit}")
                } else {
                    format!("; was {old}{unit} ({old_source})")
                }
            }
            Err(_) => "; not in the device before (a parameter of a switched-on effect, docs/effects.md)".to_string(),
        };
        format!(
            "fitted by {} to {} on {}: {}{was}; command: {}",
            self.command,
            self.firings_text(),
            self.date_utc,
            with_error(v.value, v.standard_error, v.unit),
            self.command_line
        )
    }

    /// Writes the provenance into `cfg` (which holds the fitted values): the source of each
    /// fitted value, and the device's name and description, which say that it is `what`
    /// (`calibrated`, `updated with seal_blowby`) from which firings.
    pub fn record(
        &self,
        cfg: &mut DeviceConfig,
        before: &DeviceConfig,
        fitted: &[FittedValue],
        what: &str,
    ) -> Result<(), String> {
        for v in fitted {
            cfg.set_source(v.path, &self.source_text(v, before)).map_err(|e| e.to_string())?;
        }
        // A switched-on effect's parameters that were not fitted keep its start value.
        for s in cfg.paths() {
            if cfg.source_of(s.path).is_empty() && before.get(s.path).is_err() {
                let text = format!("start value of its effect (docs/effects.md), not fitted; switched on by {} on {}", self.command, self.date_utc);
                cfg.set_source(s.path, &text).map_err(|e| e.to_string())?;
            }
        }
        let name = format!("{}, {what} from {}", before.name(), self.firings.join(", "));
        let paths: Vec<&str> = fitted.iter().map(|v| v.path).collect();
        let old = before.description().trim();
        let description = format!(
            "{} {what} by {} on {} from {} (fitted: {}). Before: {}",
            before.name(),
            self.command,
            self.date_utc,
            self.firings_text(),
            paths.join(", "),
            if old.is_empty() { "no description" } else { old }
        );
        cfg.set_name_and_description(&name, &description);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_keeps_the_digits_its_error_allows() {
        assert_eq!(with_error(0.80012345, Some(0.0021), "1"), "0.8001 ± 0.0021 (standard error)");
        assert_eq!(with_error(3.2e-6, Some(1.1e-7), "m2"), "3.20e-6 ± 1.1e-7 m2 (standard error)");
        assert!(with_error(0.8, None, "1").contains("not determined"));
    }

    #[test]
    fn every_fitted_value_names_its_firings_command_date_error_and_former_value() {
        let before = DeviceConfig::reference();
        let path = "gas_generator.orifices.Cd";
        let old = before.get(path).unwrap();
        let mut cfg = before.clone();
        cfg.set(path, 0.75).unwrap();
        let p = FitProvenance {
            command: "pdd calibrate".into(),
            command_line: typed_command_line("/x/target/release/pdd calibrate --measured a/A.csv"),
            firings: vec!["A.csv".into(), "B.csv".into()],
            date_utc: "2026-01-02T03:04:05Z".into(),
        };
        let v = FittedValue { path, unit: "1", value: 0.75, standard_error: Some(0.002) };
        p.record(&mut cfg, &before, &[v], "calibrated").unwrap();
        let s = cfg.source_of(path);
        for part in [
            "fitted by pdd calibrate to the firings A.csv, B.csv on 2026-01-02T03:04:05Z",
            "0.7500 ± 0.0020 (standard error)",
            &format!("was {old}"),
            before.source_of(path),
            "command: pdd calibrate --measured a/A.csv",
        ] {
            assert!(s.contains(part), "`{part}` not in: {s}");
        }
        assert_eq!(cfg.name(), format!("{}, calibrated from A.csv, B.csv", before.name()));
        assert!(cfg.description().contains("calibrated by pdd calibrate") && cfg.description().contains(path));
        // The file still reads as the same device.
        let back = DeviceConfig::from_json_str(&cfg.to_json(), "x").unwrap();
        assert_eq!(back.get(path).unwrap(), 0.75);
    }
}
