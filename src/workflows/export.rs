//! A run archive's curves as one CSV table for spreadsheets (`pdd export`).
//!
//! One header row names each column with its unit (`p_gg (MPa)`), then one row per sample of
//! `/timeseries/time`: time first, then the `/timeseries` and `/derived` channels in the
//! order the model records them (channels the model does not know follow by name). A
//! non-finite value is an empty cell, which spreadsheets read as "no value" rather than as
//! text. Events are not rows of the table (they fall between the grid's samples); they are in
//! the archive's `/events` and in `pdd report`.
//!
//! `--format measured` writes instead the measured-data CSV of `docs/measured-data.md`, which
//! `pdd compare`, `plot --measured` and `report --measured` read: `time_s` and the columns that
//! format knows (`p_gg_pa`, `p_pl_pa`, `force_n`, `v_pack_m_s`, `x_pack_m`, `x_piston_m`,
//! `t_gg_k`, `t_pl_k`), in SI, with the archive's test kind as `# test:`. A channel that holds
//! no non-zero finite value (a closed bomb's pack) is left out, since it measures nothing and
//! its zero peak would fail the format's plausibility check; of the duplicated grid times at
//! an event (the left and right limits of a jump) the first row is kept, as the format allows
//! one sample per channel and time. The text is read back by the measured-data reader before it
//! is written, so a file is never written that `pdd compare` refuses.
//!
//! Units: `si` writes the archive's numbers unchanged (shortest text that reads back to the
//! same `f64`); `engineering` converts with [`ENGINEERING_UNITS`] and writes 12 significant
//! digits, which keeps every digit the solver's tolerances can carry and drops the round-off
//! of the conversion (`100.00000000000001`).

use std::path::{Path, PathBuf};

use crate::io::measured::{self, MeasuredRun};
use crate::io::run_archive::RunData;
use crate::model::simulate::CHANNELS;
use crate::workflows::Error;

/// The unit system of the exported table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Units {
    /// The archive's SI units.
    #[default]
    Si,
    /// The units a test report uses: MPa, kN, ms, mm, degC, g, ...
    Engineering,
}

/// Engineering units: (SI unit, engineering unit, factor, offset), engineering = SI * factor +
/// offset. SI units not listed (m/s, kg/m3, ...) are kept.
pub const ENGINEERING_UNITS: [(&str, &str, f64, f64); 9] = [
    ("s", "ms", 1e3, 0.0),
    ("Pa", "MPa", 1e-6, 0.0),
    ("N", "kN", 1e-3, 0.0),
    ("m", "mm", 1e3, 0.0),
    ("K", "degC", 1.0, -273.15),
    ("kg", "g", 1e3, 0.0),
    ("kg/s", "g/s", 1e3, 0.0),
    ("W", "kW", 1e-3, 0.0),
    ("m2", "mm2", 1e6, 0.0),
];

/// The unit, factor and offset a column in `si_unit` is written with.
pub fn column_unit(si_unit: &str, units: Units) -> (String, f64, f64) {
    let engineering = ENGINEERING_UNITS.iter().find(|(si, ..)| *si == si_unit);
    match (units, engineering) {
        (Units::Engineering, Some((_, unit, factor, offset))) => (unit.to_string(), *factor, *offset),
        _ => (si_unit.to_string(), 1.0, 0.0),
    }
}

/// A number for the table; empty for NaN and infinities.
fn cell(v: f64, units: Units) -> String {
    if !v.is_finite() {
        return String::new();
    }
    let v = match units {
        Units::Si => v,
        // 12 significant digits, read back so that the shortest form drops trailing zeros.
        Units::Engineering => format!("{v:.11e}").parse().unwrap_or(v),
    };
    let a = v.abs();
    if a == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A header cell: `name (unit)`, quoted if it holds a comma or a quote.
fn header(name: &str, unit: &str) -> String {
    let text = format!("{name} ({unit})");
    if text.contains([',', '"']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

/// The CSV text of `run`'s curves.
pub fn csv_text(run: &RunData, units: Units) -> String {
    let mut names: Vec<&str> = CHANNELS.iter().map(|c| c.name).filter(|n| run.channels.contains_key(*n)).collect();
    names.extend(run.channels.keys().map(String::as_str).filter(|n| !CHANNELS.iter().any(|c| c.name == *n)));
    let columns: Vec<(&str, String, f64, f64, &[f64])> = names
        .iter()
        .map(|n| {
            let ch = &run.channels[*n].series;
            let (unit, factor, offset) = column_unit(&ch.units, units);
            (*n, unit, factor, offset, ch.values.as_slice())
        })
        .collect();
    let (time_unit, time_factor, _) = column_unit("s", units);
    let mut out = header("time", &time_unit);
    for (name, unit, ..) in &columns {
        out.push(',');
        out.push_str(&header(name, unit));
    }
    out.push('\n');
    for (i, t) in run.time.iter().enumerate() {
        out.push_str(&cell(t * time_factor, units));
        for (_, _, factor, offset, values) in &columns {
            out.push(',');
            out.push_str(&cell(values[i] * factor + offset, units));
        }
        out.push('\n');
    }
    out
}

/// The measured-data CSV (`docs/measured-data.md`) of `run`'s curves; see the module doc.
pub fn measured_csv_text(run: &RunData) -> String {
    let columns: Vec<(&str, &[f64])> = measured::CHANNELS
        .iter()
        .filter_map(|info| {
            let values = run.channels.get(info.archive_channel)?.series.values.as_slice();
            values.iter().any(|v| v.is_finite() && *v != 0.0).then_some((info.name, values))
        })
        .collect();
    let mut out = String::new();
    if let Some(kind) = run.option("test.kind").filter(|k| crate::config::TestKind::from_name(k).is_some()) {
        out.push_str(&format!("# test: {kind}\n"));
    }
    out.push_str(&conditions_header(run));
    out.push_str(&format!("# source: pdd export --format measured of {}\n", run.label));
    out.push_str("time_s");
    for (name, _) in &columns {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    let times = grid_times(&run.time);
    let mut previous: Option<f64> = None;
    for (i, t) in run.time.iter().enumerate() {
        if previous == Some(*t) {
            continue;
        }
        previous = Some(*t);
        out.push_str(&times[i]);
        for (_, values) in &columns {
            out.push(',');
            out.push_str(&cell(values[i], Units::Si));
        }
        out.push('\n');
    }
    out
}

/// The test conditions of the run as the measured-data header keys (docs/measured-data.md),
/// so that a calibration of the exported file runs at the run's conditions and does not
/// quietly assume the configuration's. Rounded as a test sheet gives them (0.01 °C, 12
/// significant digits), which `--conditions-from` maps back to the same parameters.
fn conditions_header(run: &RunData) -> String {
    let sig12 = |v: f64| -> String { format!("{}", format!("{v:.11e}").parse::<f64>().unwrap_or(v)) };
    let celsius = |k: f64| -> String { format!("{}", ((k - 273.15) * 100.0).round() / 100.0) };
    let closed_bomb = run.option("test.kind") == Some(crate::config::TestKind::ClosedBomb.name());
    let keys: [(&str, Option<String>); 5] = [
        ("temperature_c", run.parameter("environment.operation.T_op").map(celsius)),
        ("assembly_temperature_c", run.parameter("environment.assembly.T_as").map(celsius)),
        ("initiators", run.parameter("gas_generator.initiators.n_init").map(|n| format!("{}", n.round() as i64))),
        ("propellant_g", run.parameter("gas_generator.propellant.m_load").map(|m| sig12(m * 1e3))),
        ("tank_cm3", run.parameter("test.closed_bomb.V_tank").filter(|_| closed_bomb).map(|v| sig12(v * 1e6))),
    ];
    let mut out = String::new();
    for (key, value) in keys {
        // A value the reader would refuse (a temperature out of its range) is left out.
        if let Some(v) = value.filter(|v| measured::check_meta_value(key, v).is_ok()) {
            out.push_str(&format!("# {key}: {v}\n"));
        }
    }
    out
}

/// The time column's cells, printed at the grid's resolution (the fewest decimals that
/// hold its median step) so that 3e-5 is not written `3.0000000000000004e-5`; in full
/// where rounding would move a time by more than 1e-9 of the step (an event's time off the
/// grid), would merge two times, or the step has no short decimal form.
fn grid_times(time: &[f64]) -> Vec<String> {
    let full = || time.iter().map(|t| cell(*t, Units::Si)).collect();
    let mut steps: Vec<f64> = time.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if steps.is_empty() {
        return full();
    }
    steps.sort_by(f64::total_cmp);
    let dt = steps[steps.len() / 2];
    let Some(decimals) = (0..=12usize).find(|d| {
        let r = format!("{dt:.d$}", d = *d).parse::<f64>().unwrap_or(0.0);
        (r - dt).abs() <= 1e-6 * dt
    }) else {
        return full();
    };
    let text: Vec<String> = time
        .iter()
        .map(|t| {
            let s = format!("{t:.decimals$}");
            let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
            let s = if s == "-0" { "0".to_string() } else { s };
            // Only float noise is removed: a time off the grid (an event's) is kept exactly.
            match s.parse::<f64>() {
                Ok(r) if (r - t).abs() <= 1e-9 * dt => s,
                _ => cell(*t, Units::Si),
            }
        })
        .collect();
    let merged = time.windows(2).zip(text.windows(2)).any(|(t, s)| t[1] != t[0] && s[1] == s[0]);
    if merged {
        full()
    } else {
        text
    }
}

/// `pdd export RUN --csv OUT --format measured`: writes the measured-data CSV atomically, after
/// reading it back with the measured-data reader; returns the path written.
pub fn export_measured_csv(run: &Path, out: &Path) -> Result<PathBuf, Error> {
    write_export(run, out, |data| {
        let text = measured_csv_text(data);
        MeasuredRun::parse(&text, &out.display().to_string())?;
        Ok(text)
    })
}

/// `pdd export RUN --csv OUT`: writes the table atomically (whole or not at all); returns the
/// path written.
pub fn export_csv(run: &Path, out: &Path, units: Units) -> Result<PathBuf, Error> {
    write_export(run, out, |data| Ok(csv_text(data, units)))
}

/// Checks `out` before any work, reads the archive, renders it and writes the text atomically.
fn write_export(
    run: &Path,
    out: &Path,
    render: impl FnOnce(&RunData) -> Result<String, Error>,
) -> Result<PathBuf, Error> {
    crate::io::output_path::check_file("--csv", out)?;
    crate::io::archive::remove_stale_temporaries(out);
    let data = RunData::load(run)?;
    let text = render(&data)?;
    crate::io::write_atomically(out, text.as_bytes()).map_err(|source| Error::Io {
        file: out.to_path_buf(),
        action: "write",
        source,
    })?;
    Ok(out.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::run_archive::test_support::*;

    fn table(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
        let mut lines = text.lines();
        let head = lines.next().unwrap().split(',').map(str::to_string).collect();
        (head, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
    }

    #[test]
    fn si_columns_hold_the_archive_numbers_exactly() {
        let dir = tmp_dir("export-si");
        let run = RunData::load(write_run(&dir.join("a.h5"), &FakeRun::default())).unwrap();
        let (head, rows) = table(&csv_text(&run, Units::Si));
        // Time, then the model's channel order: p_gg, p_pl, ... before derived/force_gas.
        assert_eq!(&head[..3], ["time (s)", "p_gg (Pa)", "p_pl (Pa)"]);
        assert_eq!(head.len(), 1 + run.channels.len());
        assert!(head.contains(&"force_gas (N)".to_string()) && head.contains(&"v_pack (m/s)".to_string()));
        assert_eq!(rows.len(), run.time.len());
        let col = head.iter().position(|h| h == "p_gg (Pa)").unwrap();
        for (i, row) in rows.iter().enumerate() {
            assert_eq!(row.len(), head.len());
            assert_eq!(row[0].parse::<f64>().unwrap(), run.time[i]);
            assert_eq!(row[col].parse::<f64>().unwrap(), run.channels["p_gg"].series.values[i]);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn engineering_columns_are_converted_and_rounded_to_twelve_digits() {
        let dir = tmp_dir("export-eng");
        let mut run = RunData::load(write_run(&dir.join("a.h5"), &FakeRun::default())).unwrap();
        run.channels.get_mut("t_gg").unwrap().series.values[1] = f64::NAN;
        let (head, rows) = table(&csv_text(&run, Units::Engineering));
        for h in ["time (ms)", "p_gg (MPa)", "t_gg (degC)", "x_pack (mm)", "reaction_force (kN)", "v_pack (m/s)"] {
            assert!(head.contains(&h.to_string()), "{h}: {head:?}");
        }
        let at = |name: &str| head.iter().position(|h| h.starts_with(&format!("{name} ("))).unwrap();
        let k = run.time.iter().position(|&t| t == 0.003).unwrap();
        assert_eq!(rows[k][0], "3");
        let p = rows[k][at("p_gg")].parse::<f64>().unwrap();
        assert!((p - curve("p_gg", 0.003) * 1e-6).abs() < 1e-11 * p, "{p}");
        let t = rows[0][at("t_gg")].parse::<f64>().unwrap();
        assert!((t - (curve("t_gg", 0.0) - 273.15)).abs() < 1e-9, "{t}");
        assert_eq!(rows[0][at("t_gg")], "21", "294.15 K is 21 degC without round-off");
        assert_eq!(rows[1][at("t_gg")], "", "a NaN is an empty cell");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_docs_list_every_engineering_unit() {
        let doc = include_str!("../../docs/export.md");
        for (si, engineering, ..) in ENGINEERING_UNITS {
            assert!(doc.contains(&format!("| {si} | {engineering} |")), "docs/export.md lacks {si} -> {engineering}");
        }
    }

    #[test]
    fn the_file_is_written_whole_and_errors_name_the_file() {
        let dir = tmp_dir("export-file");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let out = dir.join("a.csv");
        assert_eq!(export_csv(&a, &out, Units::Si).unwrap(), out);
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        let e = export_csv(&a, &dir.join("missing/a.csv"), Units::Si).unwrap_err();
        let missing = dir.join("missing");
        assert_eq!(
            e.to_string(),
            format!(
                "--csv {}: cannot write there: the folder {} does not exist; create it first (mkdir -p {})",
                missing.join("a.csv").display(),
                missing.display(),
                missing.display()
            )
        );
        let e = export_csv(&dir.join("none.h5"), &out, Units::Si).unwrap_err();
        assert_eq!(e.to_string(), format!("{}: no such file", dir.join("none.h5").display()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
