//! `pdd discrepancy`: reads the measured file, applies its test conditions, runs the
//! workflow, prints the verdict and writes the outputs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::config::DeviceConfig;
use crate::workflows::calibrate::command::{load_tests, CommandError};
use crate::workflows::calibrate::provenance::{FitProvenance, FittedValue};

use super::diagnosis::describe_window;
use super::output::{summary_sentence, write_outputs};
use super::{discrepancy, DiscrepancyError, DiscrepancyResult, DiscrepancySpec, Value};

fn fmt_value(v: &Value) -> String {
    match v.standard_error {
        Some(se) => format!("{:.5e} ± {:.2e} {}", v.value, se, v.unit),
        None => format!("{:.5e} {} (not determined)", v.value, v.unit),
    }
}

/// The result as the command prints it.
pub fn summary_text(r: &DiscrepancyResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\nBaseline (ordinary parameters calibrated):");
    for v in r.baseline.values() {
        let _ = writeln!(s, "  {:<40} {}", v.path, fmt_value(&v));
    }
    let _ = writeln!(s, "\nWhere model and test disagree:");
    if r.disagreement_before.is_empty() {
        let _ = writeln!(s, "  nowhere beyond the noise");
    }
    for line in &r.disagreement_before {
        let _ = writeln!(s, "  {line}");
    }
    let _ = writeln!(
        s,
        "\nCandidates (gain of the effective BIC over the baseline; significant above {:.0}):",
        r.spec.min_gain
    );
    for m in r.candidates.iter().chain(&r.second_round) {
        let name = m.effects.join(" + ");
        let outcome = m.outcome();
        match (&m.gain, &m.failure) {
            (Some(g), _) => {
                // No improvement: what happened instead of numbers that would suggest an effect.
                let what = if outcome.has_parameters() {
                    m.effects
                        .iter()
                        .flat_map(|e| m.effect_values(e))
                        .map(|v| format!("{} = {}", v.path.rsplit('.').next().unwrap_or(""), fmt_value(&v)))
                        .collect::<Vec<_>>()
                        .join(", ")
                } else {
                    outcome.describe()
                };
                let _ = writeln!(s, "  {name:<40} gain {:>10.1}   {what}", g.gain);
            }
            (None, Some(f)) => {
                let _ = writeln!(s, "  {name:<40} fit failed: {f}");
            }
            _ => {}
        }
    }
    let refitted = r.refitted();
    if !refitted.is_empty() {
        let _ = writeln!(
            s,
            "\nRefitted with {} on (baseline -> with the effect; ± standard error):",
            r.chosen.effects.join(" + ")
        );
        for v in &refitted {
            let (before, after) = super::output::refit_texts(v);
            let _ = writeln!(s, "  {:<40} {before} -> {after}", v.path);
        }
    }
    let _ = writeln!(s, "\nResidual RMS per channel in noise units, baseline -> chosen model:");
    for (c, d) in r.baseline.diagnosis.iter().enumerate() {
        let after = r.chosen.diagnosis.get(c).map_or(f64::NAN, |a| a.whole.rms_sigma);
        let _ = writeln!(s, "  {:<12} {:>8.2} -> {:>8.2}", d.channel, d.whole.rms_sigma, after);
        if let Some(a) = r.chosen.diagnosis.get(c) {
            for ((p, before), (_, aft)) in d.phases.iter().zip(&a.phases).filter(|((_, b), _)| b.n > 0) {
                let _ =
                    writeln!(s, "      {:<46} {:>8.2} -> {:>8.2}", describe_window(p), before.rms_sigma, aft.rms_sigma);
            }
        }
    }
    if !r.chosen.effects.is_empty() && !r.disagreement_after.is_empty() {
        let _ = writeln!(s, "\nLeft with {}:", r.chosen.effects.join(" + "));
        for line in &r.disagreement_after {
            let _ = writeln!(s, "  {line}");
        }
    }
    let _ = writeln!(
        s,
        "\nTrigger offset {:.4} ms; {} model runs in {:.1} s",
        r.trigger_offset_s() * 1e3,
        r.model_runs,
        r.wall_time_s
    );
    let _ = writeln!(s, "\nverdict: {}", summary_sentence(r));
    s
}

/// Runs the command: returns the verdict, the text to print and the files written.
pub fn run(
    base: &DeviceConfig,
    file: &Path,
    spec: &DiscrepancySpec,
    out_dir: &Path,
    command_line: &str,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<(DiscrepancyResult, String, Vec<PathBuf>), CommandError> {
    crate::io::output_path::check_folder("-o", out_dir).map_err(crate::workflows::Error::from)?;
    let fitted: Vec<String> = spec.ordinary.clone();
    let (mut tests, lines) = load_tests(base, &[file.to_path_buf()], &fitted, &spec.read)?;
    for l in &lines {
        progress(l);
    }
    let test = tests.remove(0);
    let mut result = discrepancy(base, &test, spec, progress).map_err(|e| match e {
        DiscrepancyError::Input(s) => CommandError::Input(s),
        DiscrepancyError::Fit(s) => CommandError::Fit(s),
        DiscrepancyError::Cancelled(s) => CommandError::Cancelled(s),
    })?;
    if let Some(mut updated) = result.updated.clone() {
        let values = result.chosen.values();
        let fitted: Vec<FittedValue> = values
            .iter()
            .map(|v| FittedValue { path: &v.path, unit: &v.unit, value: v.value, standard_error: v.standard_error })
            .collect();
        let what = format!("updated with {}", result.named_effects.join(" + "));
        FitProvenance::now("pdd discrepancy", command_line, &[file.to_path_buf()])
            .record(&mut updated, base, &fitted, &what)
            .map_err(CommandError::Fit)?;
        result.updated = Some(updated);
    }
    let provenance = json!({
        "program": format!("pddsim {}", env!("CARGO_PKG_VERSION")),
        "command_line": command_line,
        "configuration": base.source_name(),
        "measured": file.display().to_string(),
        "conditions": lines,
    });
    let written = write_outputs(&result, out_dir, &provenance)?;
    let text = summary_text(&result);
    Ok((result, text, written))
}
