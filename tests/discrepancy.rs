//! The model-gap workflow on data in which the effect is hidden (data/hidden-effect, built by
//! tests/hidden-effect/build.sh): over several noise seeds it must name the hidden effect of
//! every effect of the library, report no effect for the controls, report the disturbance the
//! library does not have as unexplained, and bring the residual to the noise level once the
//! named effect is in. The labels are read from tests/hidden-effect/answers.json, which only
//! these tests open.
//!
//! `make test` runs the first `PDD_HIDDEN_EFFECT_SEEDS` seeds (default 2) of every firing;
//! `make hidden-effect-table` runs all ten and writes the confusion table of docs/effects.md.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use rayon::prelude::*;
use serde_json::Value;

use pddsim::config::DeviceConfig;
use pddsim::io::measured::{self, MeasuredRun};
use pddsim::workflows::calibrate::TestInput;
use pddsim::workflows::conditions::apply_conditions;
use pddsim::workflows::discrepancy::{discrepancy, DiscrepancyResult, DiscrepancySpec, Verdict};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn answers() -> Value {
    let text = std::fs::read_to_string(root().join("tests/hidden-effect/answers.json")).expect("answers.json");
    serde_json::from_str(&text).expect("answers.json parses")
}

/// (file, device file) of every firing.
fn firings() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(root().join("data/hidden-effect/firings.csv")).expect("firings.csv");
    text.lines().skip(1).filter_map(|l| l.split_once(',')).map(|(f, d)| (f.to_string(), d.to_string())).collect()
}

fn seeds() -> u64 {
    std::env::var("PDD_HIDDEN_EFFECT_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(2)
}

/// What the workflow concluded, as the confusion table counts it: the named effects joined
/// by `+`, or `none`, `unexplained`, `ambiguous`.
fn outcome(r: &DiscrepancyResult) -> String {
    match r.verdict {
        Verdict::EffectFound => {
            let mut n = r.named_effects.clone();
            n.sort();
            n.join("+")
        }
        Verdict::NoMissingEffect => "none".to_string(),
        Verdict::Ambiguous => "ambiguous".to_string(),
        Verdict::Unexplained => "unexplained".to_string(),
    }
}

/// The outcome the label asks for.
fn expected(label: &str) -> String {
    let name = label.split(':').next().unwrap_or(label);
    match name {
        "none" => "none".to_string(),
        "out_of_library" => "unexplained".to_string(),
        effects => {
            let mut n: Vec<&str> = effects.split('+').collect();
            n.sort();
            n.join("+")
        }
    }
}

fn run_firing(file: &str, device: &str) -> DiscrepancyResult {
    let user = DeviceConfig::from_file(root().join(device)).expect("device file");
    let measured: MeasuredRun = measured::read(root().join("data/hidden-effect").join(file)).expect("firing");
    let mut config = user.clone();
    apply_conditions(&mut config, &measured).expect("conditions");
    let test = TestInput { name: file.trim_end_matches(".csv").to_string(), config, measured };
    discrepancy(&user, &test, &DiscrepancySpec::default(), &|_| {}).expect("workflow runs")
}

struct Row {
    label: String,
    file: String,
    outcome: String,
    residual_after: f64,
    seconds: f64,
    /// Candidates of its discrepancy.json that did not lower chi2 and still carry parameters.
    unreported: Vec<String>,
}

/// The rule of docs/model-gap.md over one discrepancy.json: a candidate whose fit did not lower
/// chi2 (or ended above the model it extends) says so and reports no parameter or uncertainty.
fn candidates_reported_without_improvement_carrying_parameters(js: &Value) -> Vec<String> {
    let mut bad = Vec::new();
    for c in js["candidates"].as_array().into_iter().chain(js["second_round"].as_array()).flatten() {
        let Some(d) = c["criterion"]["delta_chi2"].as_f64() else { continue };
        if d <= 0.0 && (c["outcome"] == "improved" || !c["parameters"].is_null() || !c["uncertainties"].is_null()) {
            bad.push(format!("{} (delta chi2 {d:.3}, outcome {})", c["effects"], c["outcome"]));
        }
    }
    bad
}

/// Writes the confusion table (label against outcome, every seed) and the run times.
fn confusion_markdown(rows: &[Row]) -> String {
    let mut outcomes: Vec<String> = rows.iter().map(|r| r.outcome.clone()).collect();
    outcomes.sort();
    outcomes.dedup();
    let mut table: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for r in rows {
        *table.entry(r.label.clone()).or_default().entry(r.outcome.clone()).or_default() += 1;
    }
    let mut s = format!("| hidden \\ named | {} |\n|---|{}\n", outcomes.join(" | "), "---|".repeat(outcomes.len()));
    for (label, counts) in &table {
        let cells: Vec<String> =
            outcomes.iter().map(|o| counts.get(o).map_or(String::new(), |c| c.to_string())).collect();
        s.push_str(&format!("| {label} | {} |\n", cells.join(" | ")));
    }
    let mut times: Vec<f64> = rows.iter().map(|r| r.seconds).collect();
    times.sort_by(f64::total_cmp);
    s.push_str(&format!(
        "\n{} firings; run time per firing (one at a time would be about half): median {:.1} s, longest {:.1} s\n",
        rows.len(),
        times[times.len() / 2],
        times.last().copied().unwrap_or(0.0)
    ));
    s
}

#[test]
fn hidden_effects_are_named_controls_are_clean_and_the_snag_is_unexplained() {
    let answers = answers();
    let n_seeds = seeds();
    let work: Vec<(String, String, String)> = firings()
        .into_iter()
        .filter_map(|(file, device)| {
            let a = &answers["firings"][&file];
            (a["seed"].as_u64()? <= n_seeds).then(|| (file, device, a["label"].as_str().unwrap_or("").to_string()))
        })
        .collect();
    assert!(work.len() >= 21 * n_seeds as usize, "only {} firings with labels", work.len());
    let rows: Vec<Row> = work
        .par_iter()
        .map(|(file, device, label)| {
            let started = std::time::Instant::now();
            let r = run_firing(file, device);
            let residual_after =
                r.chosen.diagnosis.iter().map(|d| d.whole.rms_sigma / d.rest_ratio).fold(0.0, f64::max);
            let js = pddsim::workflows::discrepancy::output::result_json(&r, &Value::Null);
            Row {
                unreported: candidates_reported_without_improvement_carrying_parameters(&js),
                label: label.clone(),
                file: file.clone(),
                outcome: outcome(&r),
                residual_after,
                seconds: started.elapsed().as_secs_f64(),
            }
        })
        .collect();
    let table = confusion_markdown(&rows);
    let _ = std::fs::write(root().join("target/hidden-effect-confusion.md"), &table);
    eprintln!("{table}");
    // Per label: right in at least 9 of 10 seeds (all of them below ten seeds).
    let mut failures = Vec::new();
    let mut by_label: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for r in &rows {
        let e = by_label.entry(&r.label).or_default();
        e.1 += 1;
        if r.outcome == expected(&r.label) {
            e.0 += 1;
        } else {
            failures.push(format!("{} ({}): {} instead of {}", r.file, r.label, r.outcome, expected(&r.label)));
        }
        // Once the named effects are in, every channel is at the noise level.
        if r.outcome == expected(&r.label) && !matches!(r.outcome.as_str(), "unexplained") {
            assert!(
                r.residual_after <= 1.5,
                "{} ({}): residual after {:.2} noise levels",
                r.file,
                r.label,
                r.residual_after
            );
        }
    }
    let unreported: Vec<String> =
        rows.iter().flat_map(|r| r.unreported.iter().map(move |c| format!("{}: {c}", r.file))).collect();
    assert!(unreported.is_empty(), "no improvement reported as a result:\n{}", unreported.join("\n"));
    for (label, (right, all)) in &by_label {
        let allowed = all / 10;
        assert!(all - right <= allowed, "{label}: right in {right} of {all}:\n{}\n{table}", failures.join("\n"));
    }
}

fn pdd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdd"))
}

fn first_firing_with(label: &str) -> (String, String) {
    let answers = answers();
    firings()
        .into_iter()
        .find(|(f, _)| answers["firings"][f]["label"].as_str() == Some(label) && answers["firings"][f]["seed"] == 1)
        .unwrap_or_else(|| panic!("no firing labelled {label}"))
}

#[test]
fn command_writes_the_verdict_the_updated_configuration_and_the_report() {
    let (file, device) = first_firing_with("seal_blowby:strong");
    let out = std::env::temp_dir().join(format!("pdd-gap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = pdd()
        .current_dir(root())
        .args(["discrepancy", &device, "--measured"])
        .arg(Path::new("data/hidden-effect").join(&file))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}{stdout}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("verdict: effect found: seal_blowby"), "{stdout}");
    let js: Value = serde_json::from_str(&std::fs::read_to_string(out.join("discrepancy.json")).unwrap()).unwrap();
    assert_eq!(js["format"], "pddsim-discrepancy/1");
    assert_eq!(js["verdict"], "effect found");
    let named = &js["named_effects"][0];
    assert_eq!(named["name"], "seal_blowby");
    let a_leak = named["parameters"]["effects.seal_blowby.A_leak"]["value"].as_f64().unwrap();
    let se = named["uncertainties"]["effects.seal_blowby.A_leak"].as_f64().unwrap();
    assert!(se > 0.0 && se < 0.2 * a_leak, "A_leak {a_leak} ± {se}");
    for (ch, before) in named["residual_before"].as_object().unwrap() {
        let after = named["residual_after"][ch].as_f64().unwrap();
        assert!(after <= 1.5, "{ch}: {after}");
        assert!(after <= before.as_f64().unwrap() + 1e-9, "{ch}: the gap grew");
    }
    assert!(js["trigger_offset_s"].as_f64().unwrap() > 0.0);
    let candidates = js["candidates"].as_array().unwrap();
    assert!(
        candidates.len() >= 7
            && candidates.iter().all(|c| c["criterion"]["gain"].is_number() || c["failure"].is_string())
    );
    // The updated configuration is a valid input file with the effect on at its fitted value.
    let updated = DeviceConfig::from_file(out.join("updated.json")).unwrap();
    assert_eq!(updated.effects_on(), vec!["seal_blowby"]);
    assert!((updated.get("effects.seal_blowby.A_leak").unwrap() - a_leak).abs() <= 1e-12 * a_leak);
    // Broke: the fitted values kept their old sources ("thesis 2.1.3"), the effect group had
    // none and the device was still called "reference".
    let firing = Path::new(&file).file_name().unwrap().to_string_lossy().to_string();
    let chosen = js["chosen"]["parameters"].as_object().unwrap();
    assert!(chosen.len() >= 3, "ordinary parameters and the effect's: {chosen:?}");
    for path in chosen.keys() {
        let node = path.split('.').fold(updated.as_value(), |v, k| &v[k]);
        let source = node["source"].as_str().unwrap_or("");
        let fitted_to = format!("fitted by pdd discrepancy to the firing {firing} on 20");
        for part in [fitted_to.as_str(), "± ", "command: pdd discrepancy"] {
            assert!(source.contains(part), "{path}: `{part}` not in `{source}`");
        }
        assert!(!node["description"].as_str().unwrap_or("").is_empty(), "{path} has a description");
    }
    assert!(updated.name().contains(&format!("updated with seal_blowby from {firing}")), "{}", updated.name());
    assert!(updated.description().contains("pdd discrepancy"), "{}", updated.description());
    // Broke: the ordinary parameters and the trigger offset refitted with the effect were
    // shown nowhere.
    let refitted = js["refitted_with_effects"].as_array().unwrap();
    let ordinary: Vec<&str> = js["settings"]["ordinary"].as_array().unwrap().iter().filter_map(|v| v.as_str()).collect();
    assert_eq!(refitted.len(), ordinary.len() + 1, "{refitted:?}");
    for v in refitted {
        let path = v["path"].as_str().unwrap();
        assert!(v["baseline"].is_number() && v["with_effects"].is_number(), "{v}");
        if path != "trigger_offset" {
            assert_eq!(v["baseline"], js["baseline"]["parameters"][path]["value"]);
            assert_eq!(v["with_effects"], js["chosen"]["parameters"][path]["value"]);
        }
        let line = stdout.lines().find(|l| l.trim_start().starts_with(&format!("{path} "))
            && l.contains(" -> ")).unwrap_or_else(|| panic!("{path} not printed with baseline -> effect: {stdout}"));
        assert!(line.contains('±'), "{line}");
    }
    assert!(stdout.contains("Refitted with seal_blowby on"), "{stdout}");
    assert!(stdout.lines().any(|l| l.contains("trigger_offset") && l.matches(" ms").count() == 2), "{stdout}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("seal blow-by") && html.contains("<svg") && html.contains("Candidates"), "report.html");
    assert!(html.contains("<h2>Refitted with seal_blowby on</h2>") && html.contains("<code>trigger_offset</code>"), "report.html shows the refitted values");
    for f in ["overlay.png", "overlay.svg", "residuals.png", "residuals.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn command_refuses_bad_input_before_any_work() {
    let (file, _) = first_firing_with("none");
    let firing = root().join("data/hidden-effect").join(&file);
    let out = std::env::temp_dir().join(format!("pdd-gap-bad-{}", std::process::id()));
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--candidates".into(), "seal_blowbye".into()], "did you mean `seal_blowby`"),
        (vec!["--set".into(), "effects.seal_blowby.A_leak=1e-6m2".into()], "already has effects on (seal_blowby)"),
        (vec!["--rtol".into(), "0.5".into()], "--rtol"),
        (vec!["--fit".into(), "gas_generator.orifices.Cdd".into()], "did you mean `gas_generator.orifices.Cd`"),
    ];
    for (extra, message) in cases {
        let o =
            pdd().arg("discrepancy").arg("--measured").arg(&firing).arg("-o").arg(&out).args(&extra).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(message), "{extra:?}: {stderr}");
        assert!(!out.exists(), "{extra:?} left {}", out.display());
    }
    // An output folder under a file is refused before the fit.
    let o = pdd().arg("discrepancy").arg("--measured").arg(&firing).arg("-o").arg(firing.join("gap")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// Adds AR(1) noise, e_i = rho e_(i-1) + sqrt(1 - rho^2) sigma w_i, to every channel.
fn add_correlated_noise(run: &mut MeasuredRun, rho: f64, seed: u64) {
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for ch in &mut run.channels {
        let peak = ch.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let sigma = pddsim::workflows::synth::default_sigma(&ch.name, peak);
        let w0: f64 = StandardNormal.sample(&mut rng);
        let mut e = sigma * w0;
        for v in &mut ch.values {
            let w: f64 = StandardNormal.sample(&mut rng);
            e = rho * e + (1.0 - rho * rho).sqrt() * sigma * w;
            *v += e;
        }
    }
}

#[test]
fn correlated_sensor_noise_is_no_missing_effect() {
    // A firing with no effect whose sensors' noise is correlated from sample to sample (AR(1),
    // rho = 0.6, the high-pass noise estimate then underrates it by 1.8): counted as
    // independent samples, its structure would pass for evidence of several effects.
    use pddsim::workflows::synth::{synthesize, SynthOptions};
    let truth = DeviceConfig::reference();
    let mut o = SynthOptions {
        seed: 11,
        rate_hz: 25e3,
        velocity_rate_hz: 5e3,
        trigger_offset_s: 1.1e-3,
        pre_trigger_s: 10e-3,
        ..Default::default()
    };
    for ch in ["p_gg_pa", "p_pl_pa", "force_n", "v_pack_m_s"] {
        o.noise.insert(ch.to_string(), 0.0);
    }
    let mut measured = synthesize(&truth, &o).unwrap();
    add_correlated_noise(&mut measured, 0.6, 3);
    let test = TestInput { name: "correlated".into(), config: truth.clone(), measured };
    let r = discrepancy(&truth, &test, &DiscrepancySpec::default(), &|_| {}).unwrap();
    let gains: Vec<String> = r
        .candidates
        .iter()
        .map(|c| format!("{} {:.1}", c.effects.join("+"), c.gain.map_or(f64::NAN, |g| g.gain)))
        .collect();
    assert_eq!(r.verdict, Verdict::NoMissingEffect, "{:?}\n{gains:?}\n{:?}", r.verdict, r.disagreement_before);
    assert!(r.updated.is_none());
    // The sensor's structure was measured at rest and recognised in the residual.
    for d in &r.baseline.diagnosis {
        assert!(
            d.rest_ratio > 1.4 && d.rest_rho1 > 0.4,
            "{}: rest ratio {} rho {}",
            d.channel,
            d.rest_ratio,
            d.rest_rho1
        );
    }
}
