//! What `pdd discrepancy` writes into its output folder (docs/effects.md, "outputs"):
//!
//! - `discrepancy.json` (format `pddsim-discrepancy/1`): the verdict, the named effects with
//!   their parameters, uncertainties and per-channel residuals before and after, every
//!   candidate with its criterion, the trigger offset, the diagnosis in words;
//! - `updated.json`: the configuration with the fitted ordinary parameters and the named
//!   effects switched on (only when an effect is found: otherwise nothing is changed);
//! - `overlay.png`/`.svg` and `residuals.png`/`.svg`: measured data with the baseline and
//!   the chosen model, and their residuals in noise units;
//! - `report.html`: all of it for a test engineer, the figures inline.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value as Json};

use crate::io::write_atomically;
use crate::workflows::calibrate::output::{file_name, write_folder};
use crate::workflows::calibrate::CalibrationResult;
use crate::workflows::calibrate::provenance::value_with_error;
use crate::workflows::plot::figure::{
    band_outline, display_unit, Axis, Figure, Level, LineStyle, Panel, Series, SeriesKind,
};
use crate::workflows::plot::render::{figure_svg, write_figure};
use crate::workflows::Error;

use super::diagnosis::{describe_window, ChannelDiagnosis, Stretch};
use super::{DiscrepancyResult, ModelFit, Refitted, Value, Verdict};

/// Format name of `discrepancy.json`.
pub const FORMAT: &str = "pddsim-discrepancy/1";

fn opt(v: Option<f64>) -> Json {
    v.filter(|x| x.is_finite()).map_or(Json::Null, Json::from)
}

fn stretch_json(s: &Stretch) -> Json {
    json!({
        "samples": s.n, "rms_sigma": s.rms_sigma, "bias_sigma": s.bias_sigma, "rho1": s.rho1,
        "excess_z": s.excess_z, "correlation_z": s.correlation_z,
    })
}

fn diagnosis_json(d: &[ChannelDiagnosis]) -> Json {
    Json::Array(
        d.iter()
            .map(|c| {
                json!({
                    "channel": c.channel, "unit": c.unit, "noise_sigma": c.noise_sigma,
                    "whole": stretch_json(&c.whole),
                    "phases": c.phases.iter().map(|(p, s)| json!({
                        "phase": p.name,
                        "start_s": if p.start_s.is_finite() { Json::from(p.start_s) } else { Json::Null },
                        "end_s": if p.end_s.is_finite() { Json::from(p.end_s) } else { Json::Null },
                        "residual": stretch_json(s),
                    })).collect::<Vec<_>>(),
                    "spectral_peak": c.peak.map_or(Json::Null, |p| json!({
                        "frequency_hz": p.frequency_hz, "power_ratio": p.power_ratio, "amplitude_sigma": p.amplitude_sigma,
                    })),
                })
            })
            .collect(),
    )
}

fn values_json(v: &[Value]) -> (Json, Json) {
    let mut params = serde_json::Map::new();
    let mut errors = serde_json::Map::new();
    for x in v {
        params.insert(x.path.clone(), json!({"value": x.value, "unit": x.unit}));
        errors.insert(x.path.clone(), opt(x.standard_error));
    }
    (Json::Object(params), Json::Object(errors))
}

/// RMS in noise units per channel of a model fit.
fn rms_by_channel(m: &ModelFit) -> Json {
    let mut out = serde_json::Map::new();
    for d in &m.diagnosis {
        out.insert(d.channel.clone(), Json::from(d.whole.rms_sigma));
    }
    Json::Object(out)
}

fn model_json(m: &ModelFit) -> Json {
    let outcome = m.outcome();
    // No improvement: the fitted numbers stand for no effect, so none is reported.
    let (params, errors) = if outcome.has_parameters() { values_json(&m.values()) } else { (Json::Null, Json::Null) };
    json!({
        "effects": m.effects,
        "outcome": outcome.name(),
        "criterion": m.gain.map_or(Json::Null, |g| json!({
            "gain": g.gain, "delta_chi2": g.delta_chi2, "delta_chi2_effective": g.delta_chi2_eff,
            "effective_samples": g.n_eff, "parameters_added": g.k_extra,
        })),
        "parameters": params,
        "uncertainties": errors,
        "reduced_chi2": m.fit.as_ref().map_or(Json::Null, |f| Json::from(f.reduced_chi2)),
        "residual_rms_sigma": rms_by_channel(m),
        "failure": m.failure,
    })
}

/// `discrepancy.json` as a value.
pub fn result_json(r: &DiscrepancyResult, provenance: &Json) -> Json {
    let named: Vec<Json> = r
        .named_effects
        .iter()
        .map(|name| {
            let (params, errors) = values_json(&r.chosen.effect_values(name));
            json!({
                "name": name,
                "title": crate::config::effect_spec(name).map_or("", |e| e.title),
                "parameters": params,
                "uncertainties": errors,
                "residual_before": rms_by_channel(&r.baseline),
                "residual_after": rms_by_channel(&r.chosen),
            })
        })
        .collect();
    json!({
        "format": FORMAT,
        "provenance": provenance,
        "test": r.test_name,
        "verdict": r.verdict.name(),
        "summary": summary_sentence(r),
        "named_effects": named,
        "trigger_offset_s": r.trigger_offset_s(),
        "refitted_with_effects": refitted_json(r),
        "ambiguity": r.ambiguity.as_ref().map_or(Json::Null, |a| json!({
            "effects": a.effects, "separating_channel": a.separating_channel,
            "separating_time_s": a.separating_time_s, "separation_sigma": a.separation_sigma,
        })),
        "disagreement_before": r.disagreement_before,
        "disagreement_after": r.disagreement_after,
        "baseline": model_json(&r.baseline),
        "chosen": model_json(&r.chosen),
        "candidates": r.candidates.iter().map(model_json).collect::<Vec<_>>(),
        "second_round": r.second_round.iter().map(model_json).collect::<Vec<_>>(),
        "diagnosis_before": diagnosis_json(&r.baseline.diagnosis),
        "diagnosis_after": diagnosis_json(&r.chosen.diagnosis),
        "settings": {
            "ordinary": r.baseline.values().iter().filter(|v| !v.path.starts_with("effects.")).map(|v| v.path.clone()).collect::<Vec<_>>(),
            "rtol": r.spec.rtol, "max_effects": r.spec.max_effects, "min_gain": r.spec.min_gain,
            "ambiguity_margin": r.spec.ambiguity_margin,
            "noise_test": {
                "max_rms_sigma": r.spec.noise_test.max_rms_sigma, "max_excess_z": r.spec.noise_test.max_excess_z,
                "max_correlation_z": r.spec.noise_test.max_correlation_z, "max_power_ratio": r.spec.noise_test.max_power_ratio,
            },
        },
        "wall_time_s": r.wall_time_s,
        "model_runs": r.model_runs,
    })
}

fn effect_words(name: &str) -> String {
    crate::config::effect_spec(name).map_or(name.to_string(), |e| e.title.to_string())
}

/// The verdict in one sentence.
pub fn summary_sentence(r: &DiscrepancyResult) -> String {
    match r.verdict {
        Verdict::EffectFound => {
            let names: Vec<String> = r.named_effects.iter().map(|n| format!("{n} ({})", effect_words(n))).collect();
            format!("effect found: {}", names.join(" and "))
        }
        Verdict::NoMissingEffect => {
            "no missing effect found: the calibrated model explains the test to its noise; nothing is changed".to_string()
        }
        Verdict::Ambiguous => match &r.ambiguity {
            Some(a) => format!(
                "ambiguous: {} and {} explain these channels equally well; a measurement of {} would separate them (they differ by {:.1} noise levels at {:.2} ms)",
                a.effects[0], a.effects[1], a.separating_channel, a.separation_sigma, a.separating_time_s * 1e3
            ),
            None => "ambiguous".to_string(),
        },
        Verdict::Unexplained => {
            let left = r.disagreement_after.first().cloned().unwrap_or_default();
            format!("unexplained: not in the library; the gap that remains: {left}")
        }
    }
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

fn with_offset(f: &CalibrationResult, c: usize) -> Vec<f64> {
    let off = f.tests[0].channels[c].offset;
    f.curves_after.model[0][c].iter().map(|m| m + off).collect()
}

fn residual_curve(f: &CalibrationResult, c: usize) -> Vec<f64> {
    let ch = &f.problem.tests[0].channels[c];
    let sigma = ch.noise.sigma();
    with_offset(f, c)
        .iter()
        .zip(&ch.values)
        .zip(&f.curves_after.weights[0][c])
        .map(|((m, y), w)| if *w > 0.0 { (m - y) / sigma } else { f64::NAN })
        .collect()
}

/// Bins of a residual record: about 20 samples each, at least 10 and at most 120 over the
/// record.
fn bin_count(n: usize) -> usize {
    (n / 20).clamp(10, 120)
}

/// The binned residual of one model: per bin of equal time, its centre (ms), the mean of its
/// samples and that mean's standard error (NaN for a bin without samples: an event window).
pub fn binned_residual(t_s: &[f64], r: &[f64]) -> Vec<(f64, f64, f64)> {
    let finite = || t_s.iter().copied().filter(|t| t.is_finite());
    let (t0, t1) = (finite().fold(f64::INFINITY, f64::min), finite().fold(f64::NEG_INFINITY, f64::max));
    if !(t1 > t0) {
        return Vec::new();
    }
    let n = bin_count(t_s.len());
    let width = (t1 - t0) / n as f64;
    let mut sums = vec![(0.0, 0.0, 0usize); n];
    for (t, x) in t_s.iter().zip(r) {
        if t.is_finite() && x.is_finite() {
            let k = (((t - t0) / width) as usize).min(n - 1);
            sums[k].0 += x;
            sums[k].1 += x * x;
            sums[k].2 += 1;
        }
    }
    sums.iter()
        .enumerate()
        .map(|(k, &(s1, s2, m))| {
            let centre_ms = (t0 + (k as f64 + 0.5) * width) * 1e3;
            if m < 2 {
                return (centre_ms, f64::NAN, f64::NAN);
            }
            let mean = s1 / m as f64;
            let var = ((s2 - s1 * mean) / (m - 1) as f64).max(0.0);
            (centre_ms, mean, (var / m as f64).sqrt())
        })
        .collect()
}

/// A residual panel's series: each model's samples as faint dots under its binned mean (a
/// line) and the band of ± the mean's standard error, the baseline's line drawn last so that
/// the chosen model does not hide it. Samples beyond ± the limit (4 noise levels, or more when
/// a binned mean goes further) are not drawn, so that a spike at an event window does not
/// squash the rest; returns the series, how many samples were left out and the limit.
fn residual_series(t_s: &[f64], models: &[(String, Vec<f64>, usize, LineStyle)]) -> (Vec<Series>, usize, f64) {
    let binned: Vec<Vec<(f64, f64, f64)>> = models.iter().map(|(_, r, _, _)| binned_residual(t_s, r)).collect();
    let reach = binned.iter().flatten().map(|(_, m, se)| m.abs() + se).filter(|x| x.is_finite()).fold(0.0, f64::max);
    let limit = (1.2 * reach).max(4.0).ceil();
    let mut hidden = 0;
    let mut dots = Vec::new();
    let mut bands = Vec::new();
    let mut lines = Vec::new();
    for ((label, r, color, style), bins) in models.iter().zip(&binned) {
        let shown: Vec<f64> = r
            .iter()
            .map(|x| {
                if x.is_finite() && x.abs() > limit {
                    hidden += 1;
                    f64::NAN
                } else {
                    *x
                }
            })
            .collect();
        dots.push(series("", t_s, &shown, 1.0, *color, SeriesKind::Dots, *style));
        let x: Vec<f64> = bins.iter().map(|b| b.0).collect();
        let lower: Vec<f64> = bins.iter().map(|b| b.1 - b.2).collect();
        let upper: Vec<f64> = bins.iter().map(|b| b.1 + b.2).collect();
        bands.push(Series {
            label: String::new(),
            points: band_outline(&x, &lower, &upper),
            color: *color,
            kind: SeriesKind::Band,
            style: *style,
            axis: Axis::Left,
        });
        lines.push(Series {
            label: format!("{label}: mean ± s.e. in {} bins", bins.len()),
            points: bins.iter().map(|b| (b.0, b.1)).collect(),
            color: *color,
            kind: SeriesKind::Line,
            style: *style,
            axis: Axis::Left,
        });
    }
    lines.reverse();
    (dots.into_iter().chain(bands).chain(lines).collect(), hidden, limit)
}

/// The overlay and residual figures: measured, baseline and chosen model per channel.
pub fn figures(r: &DiscrepancyResult) -> Option<(Figure, Figure)> {
    let base = r.baseline.fit.as_ref()?;
    let chosen = r.chosen.fit.as_ref().unwrap_or(base);
    let label = if r.chosen.effects.is_empty() {
        "baseline".to_string()
    } else {
        format!("with {}", r.chosen.effects.join(" + "))
    };
    let mut overlay = Vec::new();
    let mut resid = Vec::new();
    for (c, ch) in base.problem.tests[0].channels.iter().enumerate() {
        let (scale, unit) = display_unit(&ch.unit);
        let mut s = vec![
            series("measured", &ch.times_s, &ch.values, scale, 7, SeriesKind::Points, LineStyle::Solid),
            series(
                "baseline (calibrated)",
                &ch.times_s,
                &with_offset(base, c),
                scale,
                0,
                SeriesKind::Line,
                LineStyle::Dashed,
            ),
        ];
        let mut models = vec![("baseline".to_string(), residual_curve(base, c), 0, LineStyle::Dashed)];
        if !r.chosen.effects.is_empty() {
            s.push(series(&label, &ch.times_s, &with_offset(chosen, c), scale, 1, SeriesKind::Line, LineStyle::Solid));
            models.push((label.clone(), residual_curve(chosen, c), 1, LineStyle::Solid));
        }
        let (rs, hidden, limit) = residual_series(&ch.times_s, &models);
        overlay.push(Panel {
            title: format!("{} (noise {:.3} {unit})", ch.name, ch.noise.sigma() * scale),
            x_label: "recorder time [ms]".to_string(),
            y_label: format!("[{unit}]"),
            series: s,
            ..Panel::default()
        });
        let beyond =
            if hidden > 0 { format!("; {hidden} samples beyond ±{limit:.0} not drawn") } else { String::new() };
        resid.push(Panel {
            title: format!("{}: (model - measured) / noise{beyond}", ch.name),
            levels: vec![Level { at: 0.0, label: String::new(), axis: Axis::Left }],
            x_label: "recorder time [ms]".to_string(),
            y_label: "[sigma]".to_string(),
            series: rs,
            ..Panel::default()
        });
    }
    let rows = overlay.len().div_ceil(2);
    let cols = overlay.len().min(2);
    let fig = |title: String, panels| Figure { title, rows, cols, size: (1400, 420 * rows as u32 + 60), panels };
    Some((
        fig(format!("{}: measured, baseline and {label}", r.test_name), overlay),
        fig(format!("{}: residuals before and after (gaps: event windows)", r.test_name), resid),
    ))
}

/// A refitted value, baseline and with the effects, as printed (the trigger offset in ms).
pub fn refit_texts(v: &Refitted) -> (String, String) {
    let (scale, unit) = if v.path == "trigger_offset" { (1e3, "ms") } else { (1.0, v.unit.as_str()) };
    let text = |x: f64, se: Option<f64>| value_with_error(x * scale, se.map(|s| s * scale), unit);
    (text(v.baseline, v.baseline_se), text(v.with_effects, v.with_effects_se))
}

fn refitted_json(r: &DiscrepancyResult) -> Json {
    Json::Array(
        r.refitted()
            .iter()
            .map(|v| {
                json!({
                    "path": v.path, "unit": v.unit,
                    "baseline": v.baseline, "baseline_standard_error": opt(v.baseline_se),
                    "with_effects": v.with_effects, "with_effects_standard_error": opt(v.with_effects_se),
                })
            })
            .collect(),
    )
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn fmt_value(v: &Value) -> String {
    match v.standard_error {
        Some(se) => format!("{:.5e} ± {:.2e} {}", v.value, se, v.unit),
        None => format!("{:.5e} {} (not determined)", v.value, v.unit),
    }
}

/// `report.html`: the verdict, the diagnosis before and after, the ranking, the figures.
pub fn report_html(r: &DiscrepancyResult, overlay_svg: &str, residual_svg: &str) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Model gap: {}</title>\n<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}th{{background:#eee}}td.l,th.l{{text-align:left}}.verdict{{font-size:1.3em;padding:.6em;border-left:6px solid #246;background:#eef}}svg{{max-width:100%;height:auto}}</style></head><body>\n",
        esc(&r.test_name)
    );
    let _ = writeln!(h, "<h1>Model gap of test {}</h1>", esc(&r.test_name));
    let _ = writeln!(h, "<p class=\"verdict\"><b>{}</b></p>", esc(&summary_sentence(r)));
    for name in &r.named_effects {
        if let Some(e) = crate::config::effect_spec(name) {
            let _ = writeln!(h, "<h2>{}</h2><p>{}</p><ul>", esc(e.title), esc(e.story));
            for v in r.chosen.effect_values(name) {
                let _ = writeln!(h, "<li><code>{}</code> = {}</li>", esc(&v.path), esc(&fmt_value(&v)));
            }
            let _ = writeln!(h, "</ul>");
        }
    }
    let refitted = r.refitted();
    if !refitted.is_empty() {
        let _ = writeln!(
            h,
            "<h2>Refitted with {} on</h2><p>The ordinary parameters and the trigger offset, fitted again with the effect: what it takes over moves them (± standard error).</p><table><tr><th class=\"l\">parameter</th><th>baseline</th><th>with the effect</th></tr>",
            esc(&r.chosen.effects.join(" + "))
        );
        for v in &refitted {
            let (before, after) = refit_texts(v);
            let _ = writeln!(h, "<tr><td class=\"l\"><code>{}</code></td><td>{}</td><td>{}</td></tr>", esc(&v.path), esc(&before), esc(&after));
        }
        let _ = writeln!(h, "</table>");
    }
    let _ = writeln!(h, "<h2>Where model and test disagree</h2><p>After calibrating the ordinary parameters ({}), trigger offset {:.4} ms:</p><ul>",
        esc(&r.baseline.values().iter().filter(|v| !v.path.starts_with("effects.")).map(|v| format!("{} = {}", v.path, fmt_value(v))).collect::<Vec<_>>().join("; ")),
        r.baseline.fit.as_ref().map_or(f64::NAN, |f| f.tests[0].trigger_offset_s) * 1e3);
    if r.disagreement_before.is_empty() {
        let _ = writeln!(h, "<li>nowhere beyond the noise</li>");
    }
    for s in &r.disagreement_before {
        let _ = writeln!(h, "<li>{}</li>", esc(s));
    }
    let _ = writeln!(h, "</ul>");
    if !r.chosen.effects.is_empty() {
        let _ = writeln!(h, "<p>With {}:</p><ul>", esc(&r.chosen.effects.join(" + ")));
        if r.disagreement_after.is_empty() {
            let _ = writeln!(h, "<li>nowhere beyond the noise</li>");
        }
        for s in &r.disagreement_after {
            let _ = writeln!(h, "<li>{}</li>", esc(s));
        }
        let _ = writeln!(h, "</ul>");
    }
    // The gap per channel and phase, before and after.
    let _ = writeln!(h, "<h2>The gap per channel and phase (RMS and bias in noise units)</h2><table><tr><th class=\"l\">channel</th><th class=\"l\">phase</th><th>samples</th><th>RMS before</th><th>bias before</th><th>RMS after</th><th>bias after</th></tr>");
    for (c, d) in r.baseline.diagnosis.iter().enumerate() {
        let after = r.chosen.diagnosis.get(c);
        let _ = writeln!(
            h,
            "<tr><td class=\"l\"><b>{}</b></td><td class=\"l\">whole record</td><td>{}</td><td>{:.2}</td><td>{:+.2}</td><td>{}</td><td>{}</td></tr>",
            esc(&d.channel),
            d.whole.n,
            d.whole.rms_sigma,
            d.whole.bias_sigma,
            after.map_or("-".to_string(), |a| format!("{:.2}", a.whole.rms_sigma)),
            after.map_or("-".to_string(), |a| format!("{:+.2}", a.whole.bias_sigma))
        );
        for (k, (p, s)) in d.phases.iter().enumerate().filter(|(_, (_, s))| s.n > 0) {
            let a = after.and_then(|a| a.phases.get(k)).map(|(_, s)| *s);
            let _ = writeln!(
                h,
                "<tr><td></td><td class=\"l\">{}</td><td>{}</td><td>{:.2}</td><td>{:+.2}</td><td>{}</td><td>{}</td></tr>",
                esc(&describe_window(p)),
                s.n,
                s.rms_sigma,
                s.bias_sigma,
                a.map_or("-".to_string(), |a| format!("{:.2}", a.rms_sigma)),
                a.map_or("-".to_string(), |a| format!("{:+.2}", a.bias_sigma))
            );
        }
    }
    let _ = writeln!(h, "</table>");
    let _ = writeln!(h, "<h2>Candidates, best first</h2><p>Gain: decrease of the effective Bayesian information criterion over the baseline (significant above {:.0}).</p><table><tr><th class=\"l\">effect</th><th>gain</th><th>Δχ² (effective)</th><th>effective samples</th><th class=\"l\">fitted parameters</th><th class=\"l\">residual RMS per channel</th></tr>", r.spec.min_gain);
    for m in r.candidates.iter().chain(&r.second_round) {
        let params = m
            .effects
            .iter()
            .flat_map(|e| m.effect_values(e))
            .map(|v| format!("{} = {}", v.path.rsplit('.').next().unwrap_or(""), fmt_value(&v)))
            .collect::<Vec<_>>()
            .join("<br>");
        let rms = m
            .diagnosis
            .iter()
            .map(|d| format!("{} {:.2}", d.channel, d.whole.rms_sigma))
            .collect::<Vec<_>>()
            .join(", ");
        let outcome = m.outcome();
        match (&m.gain, &m.failure) {
            (Some(g), _) => {
                // No improvement: what happened instead of numbers that would suggest an effect.
                let cell = if outcome.has_parameters() {
                    esc(&params).replace("&lt;br&gt;", "<br>")
                } else {
                    esc(&outcome.describe())
                };
                let _ = writeln!(
                    h,
                    "<tr><td class=\"l\">{}</td><td>{:.1}</td><td>{:.1}</td><td>{:.0}</td><td class=\"l\">{cell}</td><td class=\"l\">{}</td></tr>",
                    esc(&m.effects.join(" + ")),
                    g.gain,
                    g.delta_chi2_eff,
                    g.n_eff,
                    esc(&rms)
                );
            }
            (None, Some(f)) => {
                let _ = writeln!(
                    h,
                    "<tr><td class=\"l\">{}</td><td colspan=\"5\" class=\"l\">fit failed: {}</td></tr>",
                    esc(&m.effects.join(" + ")),
                    esc(f)
                );
            }
            _ => {}
        }
    }
    let _ = writeln!(h, "</table>");
    let _ = writeln!(h, "<h2>Measured and model</h2>{overlay_svg}\n<h2>Residuals</h2>{residual_svg}");
    let _ = writeln!(
        h,
        "<p>{} model runs, {:.1} s. Method: docs/effects.md.</p></body></html>",
        r.model_runs, r.wall_time_s
    );
    h
}

fn io_err<'a>(file: &'a Path) -> impl Fn(std::io::Error) -> Error + 'a {
    move |source| Error::Io { file: file.to_path_buf(), action: "write", source }
}

/// Writes every output into `dir`. Returns the files written.
pub fn write_outputs(r: &DiscrepancyResult, dir: &Path, provenance: &Json) -> Result<Vec<PathBuf>, Error> {
    write_folder(dir, |tmp| {
        let mut files = Vec::new();
        let js = tmp.join("discrepancy.json");
        let text = serde_json::to_string_pretty(&result_json(r, provenance)).unwrap_or_default();
        write_atomically(&js, text.as_bytes()).map_err(io_err(&js))?;
        files.push("discrepancy.json".to_string());
        if let Some(cfg) = &r.updated {
            let p = tmp.join("updated.json");
            write_atomically(&p, cfg.to_json().as_bytes()).map_err(io_err(&p))?;
            files.push("updated.json".to_string());
        }
        let (mut overlay_svg, mut residual_svg) = (String::new(), String::new());
        if let Some((overlay, residuals)) = figures(r) {
            for p in write_figure(&overlay, tmp, "overlay")? {
                files.push(file_name(&p));
            }
            for p in write_figure(&residuals, tmp, "residuals")? {
                files.push(file_name(&p));
            }
            overlay_svg = figure_svg(&overlay)?;
            residual_svg = figure_svg(&residuals)?;
        }
        let p = tmp.join("report.html");
        write_atomically(&p, report_html(r, &overlay_svg, &residual_svg).as_bytes()).map_err(io_err(&p))?;
        files.push("report.html".to_string());
        Ok(files)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(delta_chi2: f64, failure: Option<&str>) -> ModelFit {
        ModelFit {
            effects: vec!["seal_blowby".into()],
            fit: None,
            diagnosis: Vec::new(),
            gain: Some(super::super::criterion::Gain {
                delta_chi2,
                delta_chi2_eff: delta_chi2,
                n_eff: 1000.0,
                k_extra: 1,
                gain: delta_chi2 - 1000f64.ln(),
            }),
            failure: failure.map(String::from),
        }
    }

    #[test]
    fn a_candidate_that_does_not_lower_chi2_is_no_improvement_and_carries_no_parameter() {
        use super::super::FitOutcome;
        // Broke: a clean control's seal blow-by at delta chi2 -2.35 was reported as
        // "A_leak = 3.09e-7 +- 5.48e-8 m2", a 5.6 sigma leak that does not exist.
        let worse = candidate(-2.35, None);
        assert_eq!(worse.outcome(), FitOutcome::WorseThanBaseline { delta_chi2: -2.35 });
        assert!(worse.outcome().describe().contains("2.350 in chi2 above the model it extends"));
        let j = model_json(&worse);
        assert_eq!(j["outcome"], "worse than the baseline");
        assert!(j["parameters"].is_null() && j["uncertainties"].is_null(), "{j}");
        assert!(j["criterion"]["delta_chi2"].as_f64().unwrap() < 0.0, "the numbers that show it stay");

        let same = candidate(0.0, None);
        assert_eq!(same.outcome(), FitOutcome::NoImprovement);
        assert!(model_json(&same)["parameters"].is_null());

        let better = candidate(5.0, None);
        assert_eq!(better.outcome(), FitOutcome::Improved);
        let j = model_json(&better);
        assert_eq!(j["outcome"], "improved");
        assert!(j["parameters"].is_object() && j["uncertainties"].is_object(), "{j}");

        let failed = candidate(5.0, Some("the model cannot be run"));
        assert_eq!(failed.outcome(), FitOutcome::Failed);
        assert!(model_json(&failed)["parameters"].is_null());
    }

    #[test]
    fn a_residual_is_drawn_binned_over_faint_samples_and_clipped_to_the_axes() {
        // Broke: every sample was a wide line, whose spikes crossed the panel titles, and the
        // chosen model's red covered the baseline's blue.
        let n = 2000;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-5).collect();
        let wiggle = |i: usize| ((i * 7919) % 13) as f64 / 6.0 - 1.0;
        let base: Vec<f64> = (0..n).map(|i| if i == 500 { 80.0 } else { 2.0 + wiggle(i) }).collect();
        let chosen: Vec<f64> = (0..n).map(|i| if (900..950).contains(&i) { f64::NAN } else { wiggle(i) }).collect();
        let models = vec![
            ("baseline".to_string(), base, 0, LineStyle::Dashed),
            ("with x".to_string(), chosen, 1, LineStyle::Solid),
        ];
        let (series, hidden, limit) = residual_series(&t, &models);
        assert_eq!(hidden, 1, "the one spike is left out");
        assert!((4.0..80.0).contains(&limit), "{limit}: the axes end below the spike");
        let kinds: Vec<SeriesKind> = series.iter().map(|s| s.kind).collect();
        use SeriesKind::*;
        assert_eq!(kinds, [Dots, Dots, Band, Band, Line, Line], "samples under bands under means");
        assert_eq!(series.last().map(|s| s.color), Some(0), "the baseline's mean is drawn last, on top");
        for s in &series {
            assert!(s.points.iter().all(|p| !p.1.is_finite() || p.1.abs() <= limit), "{}: inside the axes", s.label);
            if s.kind == Line {
                assert_eq!(s.points.len(), bin_count(n), "{}: one point a bin, not one a sample", s.label);
            }
        }
        let bins = binned_residual(&t, &models[0].1);
        let quiet: Vec<&(f64, f64, f64)> = bins.iter().filter(|b| b.0 > 6.0).collect();
        assert!(quiet.iter().all(|b| (b.1 - 2.0).abs() < 0.3 && b.2 > 0.0 && b.2 < 0.3), "{quiet:?}");
    }
}
