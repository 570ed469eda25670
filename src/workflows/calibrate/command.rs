//! `pdd calibrate`: reads the measured files, applies each one's test conditions, fits, prints
//! the result and writes the outputs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::config::DeviceConfig;
use crate::io::measured::{self, CHANNELS};
use crate::workflows::conditions::{apply_conditions, describe};
use crate::workflows::Error;

use super::provenance::{FitProvenance, FittedValue};

use super::{
    calibrate, output, CalibrationError, CalibrationResult, CalibrationSpec, IterationRecord, Problem, TestInput,
};

/// Why a calibration command failed, with the exit code family it belongs to.
#[derive(Debug)]
pub enum CommandError {
    /// Bad input or usage (exit 2).
    Input(String),
    /// The fit could not be carried out (exit 3).
    Fit(String),
    /// The spec's cancellation token stopped the work; nothing was written (`pdd` exits 130).
    Cancelled(String),
}

impl From<Error> for CommandError {
    fn from(e: Error) -> Self {
        CommandError::Input(e.to_string())
    }
}

/// The measured column for a `--channels` entry: a column name (`p_gg_pa`) or its model
/// channel's short name (`p_gg`, `force`, `v_pack`).
pub fn channel_name(arg: &str) -> Result<String, String> {
    let arg = arg.trim();
    if let Some(c) = CHANNELS.iter().find(|c| c.name == arg || c.archive_channel == arg || short_name(c.name) == arg) {
        return Ok(c.name.to_string());
    }
    let names: Vec<&str> = CHANNELS.iter().map(|c| c.name).collect();
    let hint = crate::config::suggest(arg, names.iter().copied())
        .map(|s| format!(" (did you mean `{s}`?)"))
        .unwrap_or_default();
    Err(format!(
        "--channels: unknown channel `{arg}`{hint}; the measured channels are {} (or p_gg, p_pl, force, v_pack)",
        names.join(", ")
    ))
}

/// A column name without its unit suffix (`p_gg_pa` -> `p_gg`, `v_pack_m_s` -> `v_pack`).
pub fn short_name(column: &str) -> &str {
    ["_m_s", "_pa", "_n", "_m", "_k"].iter().find_map(|s| column.strip_suffix(s)).unwrap_or(column)
}

/// Loads the tests: each measured file with its conditions applied to `base`. Returns the
/// inputs and the lines that say what was overridden.
pub fn load_tests(
    base: &DeviceConfig,
    files: &[PathBuf],
    fit: &[String],
    read: &measured::ReadOptions,
) -> Result<(Vec<TestInput>, Vec<String>), CommandError> {
    let mut tests = Vec::new();
    let mut lines = Vec::new();
    for (k, file) in files.iter().enumerate() {
        let input = |e: measured::MeasuredError| CommandError::Input(e.to_string());
        let (text, name) = measured::read_text(file).map_err(input)?;
        let (mut measured, sample_lines, notes) = measured::MeasuredRun::parse_raw(&text, &name, read).map_err(input)?;
        let mut config = base.clone();
        let overrides = apply_conditions(&mut config, &measured)?;
        // Against the device at the test's conditions, before any model run.
        let mut notes = notes;
        let expectation = crate::workflows::measured_checks::Expectation::of_config(&config);
        crate::workflows::measured_checks::check_and_mend(&mut measured, &expectation, read.fix_units, &mut notes)
            .map_err(input)?;
        measured::check_units(&measured, &sample_lines).map_err(input)?;
        lines.extend(notes);
        for o in &overrides {
            if fit.iter().any(|p| p == &o.path) {
                return Err(CommandError::Input(format!(
                    "--fit {}: the measured file {} sets it through its `# {}:` header (the test's condition), so it cannot also be fitted",
                    o.path,
                    file.display(),
                    o.key
                )));
            }
        }
        let text = describe(&overrides, &file.display().to_string());
        if !text.is_empty() {
            lines.push(text.trim_end().to_string());
        }
        let stem = file.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| format!("test{k}"));
        let name = if tests.iter().any(|t: &TestInput| t.name == stem) { format!("{stem}_{k}") } else { stem };
        tests.push(TestInput { name, config, measured });
    }
    Ok((tests, lines))
}

/// The progress line of one iteration.
pub fn progress_line(it: &IterationRecord, problem: &Problem) -> String {
    let params: Vec<String> = problem
        .parameters
        .iter()
        .zip(&it.values)
        .map(|(p, v)| format!("{}={:.6e} {}", p.short_name(), v, p.unit))
        .collect();
    format!("iteration {:>3}  cost {:.6e}  step {:.2e}  {}", it.iteration, it.cost, it.step, params.join("  "))
}

fn fmt_se(se: Option<f64>) -> String {
    se.map_or("not determined".to_string(), |s| format!("{s:.3e}"))
}

/// The result as the command prints it.
pub fn summary_text(r: &CalibrationResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\nFitted parameters (value ± standard error, SI units)");
    for p in &r.parameters {
        let rel = p.standard_error.map_or(String::new(), |se| format!("  ({:.2} %)", 100.0 * se / p.value.abs()));
        let _ = writeln!(
            s,
            "  {:<40} {:>14.6e} ± {:<14} {:<6} start {:.6e}{rel}",
            p.path,
            p.value,
            fmt_se(p.standard_error),
            p.unit,
            p.start
        );
    }
    for t in &r.tests {
        let _ = writeln!(s, "\nTest {} ({})", t.name, t.source);
        let _ = writeln!(
            s,
            "  trigger offset {:.4} ms ± {} ms (started from {:.4} ms)",
            t.trigger_offset_s * 1e3,
            t.trigger_offset_se_s.map_or("not determined".to_string(), |x| format!("{:.4}", x * 1e3)),
            t.trigger_offset_start_s * 1e3
        );
        let _ = writeln!(
            s,
            "  {:<12} {:>12} {:>12} {:>22} {:>22}",
            "channel", "noise", "offset", "rms/noise before", "rms/noise after"
        );
        for c in &t.channels {
            let _ = writeln!(
                s,
                "  {:<12} {:>9.4e} {:<2} {:>9.3e} {:>22.3} {:>22.3}",
                c.name, c.sigma, c.unit, c.offset, c.before.rms_sigma, c.after.rms_sigma
            );
        }
        for e in &t.events {
            let _ = writeln!(
                s,
                "  {} in {}: measured {:.4} ms, model {:.4} ms after the fit ({} samples around it left out)",
                e.event,
                e.channel,
                e.measured_s * 1e3,
                e.model_after_s.unwrap_or(f64::NAN) * 1e3,
                t.channels.iter().find(|c| c.name == e.channel).map_or(0, |c| c.after.n_excluded)
            );
        }
    }
    let _ = writeln!(
        s,
        "\nFit: chi2/dof {:.4} over {} residuals, cost {:.6e} -> {:.6e}, {} iterations, {} model runs, {:.2} s ({})",
        r.reduced_chi2,
        r.n_residuals,
        r.cost_start,
        r.cost_end,
        r.iterations.len(),
        r.model_runs,
        r.wall_time_s,
        r.termination
    );
    for u in &r.identifiability.unidentified {
        let _ = writeln!(s, "warning: {}", u.message);
    }
    for (a, b, c) in &r.identifiability.strong_correlations {
        let _ = writeln!(s, "warning: {a} and {b} are correlated {c:+.3}: the data barely separate them");
    }
    s
}

/// Runs the command: returns the text to print and the files written.
pub fn run(
    base: &DeviceConfig,
    files: &[PathBuf],
    spec: &CalibrationSpec,
    out_dir: &Path,
    command_line: &str,
    progress: &dyn Fn(&str),
) -> Result<(String, Vec<PathBuf>), CommandError> {
    // The output folder is checked before any work.
    crate::io::output_path::check_folder("-o", out_dir).map_err(Error::from)?;
    let (tests, lines) = load_tests(base, files, &spec.fit, &spec.read)?;
    for l in &lines {
        progress(l);
    }
    let mut result = calibrate(base, &tests, spec, &|it, p| progress(&progress_line(it, p))).map_err(|e| match e {
        CalibrationError::Start { .. } => CommandError::Fit(e.to_string()),
        CalibrationError::Cancelled { .. } => CommandError::Cancelled(e.to_string()),
        other => CommandError::Input(other.to_string()),
    })?;
    let fitted: Vec<FittedValue> = result
        .parameters
        .iter()
        .map(|p| FittedValue { path: &p.path, unit: &p.unit, value: p.value, standard_error: p.standard_error })
        .collect();
    let mut calibrated = result.calibrated.clone();
    FitProvenance::now("pdd calibrate", command_line, files)
        .record(&mut calibrated, base, &fitted, "calibrated")
        .map_err(CommandError::Fit)?;
    result.calibrated = calibrated;
    let provenance = json!({
        "program": format!("pddsim {}", env!("CARGO_PKG_VERSION")),
        "command_line": command_line,
        "configuration": base.source_name(),
        "measured": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "conditions": lines,
        "settings": {
            "fit": spec.fit, "channels": spec.channels, "rtol": spec.rtol,
            "fit_trigger_offset": spec.fit_trigger_offset, "fit_channel_offsets": spec.fit_channel_offsets,
            "window_margin_samples": spec.window_margin_samples, "taper_samples": spec.taper_samples,
        },
    });
    let written = output::write_outputs(&result, out_dir, &provenance)?;
    Ok((summary_text(&result), written))
}
