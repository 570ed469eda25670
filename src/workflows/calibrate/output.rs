//! The files a calibration writes into its output folder (docs/calibration.md):
//!
//! - `calibrated.json`: the configuration with the fitted values, a valid input file;
//! - `calibration.json`: values, standard errors, correlations, trigger and channel offsets,
//!   residual statistics before and after, the undetermined directions, the iterations;
//! - `calibration.h5`: the same numbers and, per test and channel, the measured samples, the
//!   model before and after and the weights;
//! - `fit_<test>.png` / `.svg`: measured data with the model before and after, per channel;
//!   `residuals_<test>.png` / `.svg`: the residuals in noise units before and after.
//!
//! Everything is written into a temporary folder beside the output folder first; the files
//! then replace those of the same name in it (or the temporary folder becomes it), so that a
//! failure or a kill leaves no half-written result under the final names.

use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::io::archive::ArchiveWriter;
use crate::io::write_atomically;
use crate::workflows::plot::figure::{Axis, Figure, LineStyle, Panel, Series, SeriesKind};
use crate::workflows::plot::render::write_figure;
use crate::workflows::Error;

use super::{CalibrationResult, ResidualStats};

/// Format name of `calibration.json`.
pub const FORMAT: &str = "pddsim-calibration/1";

fn io_err<'a>(file: &'a Path, action: &'static str) -> impl Fn(std::io::Error) -> Error + 'a {
    move |source| Error::Io { file: file.to_path_buf(), action, source }
}

fn stats_json(s: &ResidualStats) -> Value {
    json!({"rms_sigma": s.rms_sigma, "bias_sigma": s.bias_sigma, "n_used": s.n_used, "n_excluded": s.n_excluded})
}

fn opt(v: Option<f64>) -> Value {
    v.filter(|x| x.is_finite()).map_or(Value::Null, Value::from)
}

/// `calibration.json` as a value.
pub fn result_json(r: &CalibrationResult, provenance: &Value) -> Value {
    let finite = |x: f64| if x.is_finite() { Value::from(x) } else { Value::Null };
    json!({
        "format": FORMAT,
        "provenance": provenance,
        "parameters": r.parameters.iter().map(|p| json!({
            "path": p.path, "unit": p.unit, "start": p.start, "value": p.value,
            "standard_error": opt(p.standard_error), "range": p.range,
        })).collect::<Vec<_>>(),
        "correlation": r.correlation.iter().map(|row| row.iter().map(|x| finite(*x)).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "tests": r.tests.iter().map(|t| json!({
            "name": t.name, "source": t.source,
            "trigger_offset_start_s": t.trigger_offset_start_s,
            "trigger_offset_s": t.trigger_offset_s,
            "trigger_offset_se_s": opt(t.trigger_offset_se_s),
            "channels": t.channels.iter().map(|c| json!({
                "name": c.name, "unit": c.unit, "noise_sigma": c.sigma, "noise_sigma_baseline": opt(c.baseline_sigma),
                "offset": c.offset, "offset_se": opt(c.offset_se),
                "residual_before": stats_json(&c.before), "residual_after": stats_json(&c.after),
            })).collect::<Vec<_>>(),
            "aligned_events": t.events.iter().map(|e| json!({
                "event": e.event, "channel": e.channel, "measured_s": e.measured_s,
                "model_before_s": opt(e.model_before_s), "model_after_s": opt(e.model_after_s),
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "identifiability": {
            "eigenvalue_ratio": r.identifiability.eigenvalue_ratio,
            "undetermined": r.identifiability.unidentified.iter().map(|u| json!({
                "message": u.message, "eigenvalue_ratio": u.eigenvalue_ratio,
                "members": u.members.iter().map(|(n, s)| json!({"name": n, "share": s})).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "strong_correlations": r.identifiability.strong_correlations.iter().map(|(a, b, c)| json!({"a": a, "b": b, "correlation": c})).collect::<Vec<_>>(),
        },
        "fit": {
            "cost_start": r.cost_start, "cost_end": r.cost_end, "reduced_chi2": r.reduced_chi2,
            "residuals_used": r.n_residuals, "quantities_fitted": r.n_fitted,
            "termination": r.termination, "iterations": r.iterations.len(), "model_runs": r.model_runs,
            "wall_time_s": r.wall_time_s,
        },
        "iterations": r.iterations.iter().map(|it| json!({"iteration": it.iteration, "cost": it.cost, "step": it.step, "values": it.values})).collect::<Vec<_>>(),
    })
}

fn write_record(r: &CalibrationResult, path: &Path, provenance: &str) -> Result<(), Error> {
    let mut w = ArchiveWriter::create(path).map_err(Error::Archive)?;
    let a = |e| Error::Archive(e);
    w.set_attr_str("/", "format", "pddsim-calibration-record/1").map_err(a)?;
    w.set_attr_str("/", "provenance", provenance).map_err(a)?;
    w.create_group("/parameters").map_err(a)?;
    let paths: Vec<&str> = r.parameters.iter().map(|p| p.path.as_str()).collect();
    w.write_str_1d("/parameters/path", &paths, "-", "dotted path of each fitted parameter").map_err(a)?;
    let units: Vec<&str> = r.parameters.iter().map(|p| p.unit.as_str()).collect();
    w.write_str_1d("/parameters/unit", &units, "-", "SI unit of each parameter").map_err(a)?;
    let v: Vec<f64> = r.parameters.iter().map(|p| p.value).collect();
    w.write_f64_1d("/parameters/value", &v, "see unit", "fitted value").map_err(a)?;
    let s: Vec<f64> = r.parameters.iter().map(|p| p.start).collect();
    w.write_f64_1d("/parameters/start", &s, "see unit", "starting value").map_err(a)?;
    let se: Vec<f64> = r.parameters.iter().map(|p| p.standard_error.unwrap_or(f64::NAN)).collect();
    w.write_f64_1d("/parameters/standard_error", &se, "see unit", "standard error (NaN: not determined)").map_err(a)?;
    let n = r.correlation.len();
    let flat: Vec<f64> = r.correlation.iter().flatten().copied().collect();
    w.write_f64_2d("/parameters/correlation", &flat, n, n, "-", "correlation matrix of the parameters").map_err(a)?;
    w.create_group("/iterations").map_err(a)?;
    let cost: Vec<f64> = r.iterations.iter().map(|i| i.cost).collect();
    w.write_f64_1d("/iterations/cost", &cost, "-", "sum of squared weighted residuals per iteration").map_err(a)?;
    let np = r.parameters.len();
    let vals: Vec<f64> = r.iterations.iter().flat_map(|i| i.values.iter().copied()).collect();
    w.write_f64_2d(
        "/iterations/values",
        &vals,
        r.iterations.len(),
        np,
        "see /parameters/unit",
        "parameters per iteration",
    )
    .map_err(a)?;
    w.create_group("/tests").map_err(a)?;
    for (ti, t) in r.problem.tests.iter().enumerate() {
        let g = format!("/tests/{}", sanitize(&t.name));
        w.create_group(&g).map_err(a)?;
        let tr = &r.tests[ti];
        w.write_scalar_f64(&format!("{g}/trigger_offset"), tr.trigger_offset_s, "s", "fitted trigger offset")
            .map_err(a)?;
        for (c, ch) in t.channels.iter().enumerate() {
            let cg = format!("{g}/{}", ch.name);
            w.create_group(&cg).map_err(a)?;
            let off = tr.channels[c].offset;
            w.write_f64_1d(&format!("{cg}/time"), &ch.times_s, "s", "recorder time").map_err(a)?;
            w.write_f64_1d(&format!("{cg}/measured"), &ch.values, &ch.unit, "measured samples").map_err(a)?;
            let before: Vec<f64> =
                r.curves_before.model[ti][c].iter().map(|m| m + r.tests[ti].channels[c].offset_start).collect();
            w.write_f64_1d(&format!("{cg}/model_before"), &before, &ch.unit, "model at the start, with its offsets")
                .map_err(a)?;
            let after: Vec<f64> = r.curves_after.model[ti][c].iter().map(|m| m + off).collect();
            w.write_f64_1d(&format!("{cg}/model_after"), &after, &ch.unit, "calibrated model, with the fitted offsets")
                .map_err(a)?;
            w.write_f64_1d(
                &format!("{cg}/weight"),
                &r.curves_after.weights[ti][c],
                "-",
                "residual weight (0 in an event window)",
            )
            .map_err(a)?;
            w.write_scalar_f64(
                &format!("{cg}/noise_sigma"),
                ch.noise.sigma(),
                &ch.unit,
                "noise level estimated from the channel",
            )
            .map_err(a)?;
        }
    }
    w.finish().map_err(a)?;
    Ok(())
}

/// A test name usable as an HDF5 group and a file stem.
pub fn sanitize(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect();
    if s.is_empty() {
        "test".to_string()
    } else {
        s
    }
}

fn display(unit: &str) -> (f64, String) {
    crate::workflows::plot::figure::display_unit(unit)
}

fn series(label: &str, t: &[f64], v: &[f64], scale: f64, color: usize, kind: SeriesKind, style: LineStyle) -> Series {
    Series {
        label: label.to_string(),
        points: t.iter().zip(v).map(|(t, v)| (t * 1e3, v * scale)).collect(),
        color,
        kind,
        style,
        axis: Axis::Left,
    }
}

fn figures(r: &CalibrationResult, ti: usize) -> (Figure, Figure) {
    let t = &r.problem.tests[ti];
    let tr = &r.tests[ti];
    let mut fit_panels = Vec::new();
    let mut res_panels = Vec::new();
    for (c, ch) in t.channels.iter().enumerate() {
        let (scale, unit) = display(&ch.unit);
        let before: Vec<f64> =
            r.curves_before.model[ti][c].iter().map(|m| m + r.tests[ti].channels[c].offset_start).collect();
        let after: Vec<f64> = r.curves_after.model[ti][c].iter().map(|m| m + tr.channels[c].offset).collect();
        fit_panels.push(Panel {
            title: format!("{} (noise {:.3} {unit})", ch.name, ch.noise.sigma() * scale),
            x_label: "recorder time [ms]".to_string(),
            y_label: format!("[{unit}]"),
            series: vec![
                series("measured", &ch.times_s, &ch.values, scale, 7, SeriesKind::Points, LineStyle::Solid),
                series("model before", &ch.times_s, &before, scale, 0, SeriesKind::Line, LineStyle::Dashed),
                series("model calibrated", &ch.times_s, &after, scale, 1, SeriesKind::Line, LineStyle::Solid),
            ],
            ..Panel::default()
        });
        let sigma = ch.noise.sigma();
        let w = &r.curves_after.weights[ti][c];
        let resid = |model: &[f64]| -> Vec<f64> {
            model
                .iter()
                .zip(&ch.values)
                .zip(w)
                .map(|((m, y), wi)| if *wi > 0.0 { (m - y) / sigma } else { f64::NAN })
                .collect()
        };
        res_panels.push(Panel {
            title: format!("{}: (model - measured) / noise", ch.name),
            x_label: "recorder time [ms]".to_string(),
            y_label: "[sigma]".to_string(),
            series: vec![
                series("before", &ch.times_s, &resid(&before), 1.0, 0, SeriesKind::Line, LineStyle::Dashed),
                series("calibrated", &ch.times_s, &resid(&after), 1.0, 1, SeriesKind::Line, LineStyle::Solid),
            ],
            ..Panel::default()
        });
    }
    let rows = fit_panels.len().div_ceil(2);
    let cols = fit_panels.len().min(2);
    let fig = |title: String, panels| Figure { title, rows, cols, size: (1400, 420 * rows as u32 + 60), panels };
    (
        fig(format!("Calibration of {}: measured and model", t.name), fit_panels),
        fig(format!("Calibration of {}: residuals (NaN in event windows)", t.name), res_panels),
    )
}

/// Writes every output into `dir` (created if missing; its parent must exist). Returns the
/// files written.
pub fn write_outputs(r: &CalibrationResult, dir: &Path, provenance: &Value) -> Result<Vec<PathBuf>, Error> {
    write_folder(dir, |tmp| {
        let mut files = Vec::new();
        let cfg = tmp.join("calibrated.json");
        write_atomically(&cfg, r.calibrated.to_json().as_bytes()).map_err(io_err(&cfg, "write"))?;
        files.push("calibrated.json".to_string());
        let js = tmp.join("calibration.json");
        let text = serde_json::to_string_pretty(&result_json(r, provenance)).unwrap_or_default();
        write_atomically(&js, text.as_bytes()).map_err(io_err(&js, "write"))?;
        files.push("calibration.json".to_string());
        write_record(r, &tmp.join("calibration.h5"), &provenance.to_string())?;
        files.push("calibration.h5".to_string());
        for ti in 0..r.problem.tests.len() {
            let stem = sanitize(&r.problem.tests[ti].name);
            let (fit, res) = figures(r, ti);
            for p in write_figure(&fit, tmp, &format!("fit_{stem}"))? {
                files.push(file_name(&p));
            }
            for p in write_figure(&res, tmp, &format!("residuals_{stem}"))? {
                files.push(file_name(&p));
            }
        }
        Ok(files)
    })
}

/// The file name of a path written into a folder.
pub fn file_name(p: &Path) -> String {
    p.file_name().unwrap_or_default().to_string_lossy().to_string()
}

/// Fills an output folder atomically: `fill` writes its files (returning their names) into a
/// temporary folder beside `dir`; they then replace those of the same name in `dir` (or the
/// temporary folder becomes `dir`), so a failure or a kill leaves no half-written result under
/// the final names. Returns the paths written.
pub fn write_folder(dir: &Path, fill: impl FnOnce(&Path) -> Result<Vec<String>, Error>) -> Result<Vec<PathBuf>, Error> {
    crate::io::output_path::check_folder("-o", dir)?;
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "output".to_string());
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).map_err(io_err(&tmp, "create a temporary folder"))?;
    let files = match fill(&tmp) {
        Ok(f) => f,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if !dir.exists() {
        std::fs::rename(&tmp, dir).map_err(io_err(dir, "create"))?;
    } else {
        for f in &files {
            std::fs::rename(tmp.join(f), dir.join(f)).map_err(io_err(&dir.join(f), "write"))?;
        }
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(files.iter().map(|f| dir.join(f)).collect())
}
