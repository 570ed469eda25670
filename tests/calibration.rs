//! Calibration against synthetic firings made from known parameters, with noise, channel
//! offsets and a trigger delay: the fit must find the parameters within their reported
//! standard errors (over several noise seeds, so that the errors are shown to be honest),
//! alone and jointly over tests at different conditions, from a poor start, and name a pair
//! the data cannot separate.

use std::path::PathBuf;
use std::process::Command;

use pddsim::config::DeviceConfig;
use pddsim::workflows::calibrate::{calibrate, CalibrationResult, CalibrationSpec, TestInput};
use pddsim::workflows::conditions::apply_conditions;
use pddsim::workflows::synth::{synthesize, SynthOptions};

const HC_GG: &str = "gas_generator.heat.hc_GG";
const CD: &str = "gas_generator.orifices.Cd";
const BETA0: &str = "gas_generator.propellant.beta0";
const D_ORIFICE: &str = "gas_generator.orifices.D_orifice";
const SIGMA_T: &str = "gas_generator.propellant.sigma_T";

/// The reference device with `changes` applied (SI values).
fn device(changes: &[(&str, f64)]) -> DeviceConfig {
    let mut cfg = DeviceConfig::reference();
    for (path, v) in changes {
        cfg.set(path, *v).unwrap();
    }
    cfg
}

/// A firing of `truth` as a rig records it: 100 kHz pressures and load, 10 kHz velocity,
/// default noise, offsets on every channel, the recorder's zero `trigger_s` after the firing.
fn firing(truth: &DeviceConfig, seed: u64, trigger_s: f64) -> pddsim::io::measured::MeasuredRun {
    let mut o = SynthOptions { seed, trigger_offset_s: trigger_s, ..Default::default() };
    o.offsets.insert("p_gg_pa".into(), 4.0e4);
    o.offsets.insert("p_pl_pa".into(), -3.0e3);
    o.offsets.insert("force_n".into(), 60.0);
    o.offsets.insert("v_pack_m_s".into(), 0.2);
    synthesize(truth, &o).unwrap()
}

fn test_input(base: &DeviceConfig, name: &str, measured: pddsim::io::measured::MeasuredRun) -> TestInput {
    let mut config = base.clone();
    apply_conditions(&mut config, &measured).unwrap();
    TestInput { name: name.to_string(), config, measured }
}

fn fit(base: &DeviceConfig, tests: Vec<TestInput>, paths: &[&str]) -> CalibrationResult {
    let spec = CalibrationSpec { fit: paths.iter().map(|s| s.to_string()).collect(), ..Default::default() };
    calibrate(base, &tests, &spec, &|_, _| {}).unwrap()
}

/// (fitted - true) / standard error of every parameter and of the trigger offsets.
fn z_scores(r: &CalibrationResult, truth: &DeviceConfig, triggers: &[f64]) -> Vec<(String, f64)> {
    let mut z: Vec<(String, f64)> = r
        .parameters
        .iter()
        .map(|p| {
            let se = p.standard_error.unwrap_or_else(|| panic!("{} has no standard error", p.path));
            (p.path.clone(), (p.value - truth.get(&p.path).unwrap()) / se)
        })
        .collect();
    for (t, d) in r.tests.iter().zip(triggers) {
        let se = t.trigger_offset_se_s.expect("trigger offset standard error");
        z.push((format!("trigger offset of {}", t.name), (t.trigger_offset_s - d) / se));
    }
    z
}

/// The errors are honest when their spread in standard errors is about one: every |z| below
/// 3.5, most below 2 (a normal variable is within 2 with probability 0.95), and their RMS
/// near 1.
fn assert_honest(all: &[(String, f64)]) {
    let rms = (all.iter().map(|(_, z)| z * z).sum::<f64>() / all.len() as f64).sqrt();
    let within2 = all.iter().filter(|(_, z)| z.abs() < 2.0).count() as f64 / all.len() as f64;
    assert!(all.iter().all(|(_, z)| z.abs() < 3.5), "a parameter is off by more than 3.5 standard errors: {all:?}");
    assert!(within2 >= 0.75, "only {:.0} % within two standard errors: {all:?}", within2 * 100.0);
    assert!(
        (0.35..=1.7).contains(&rms),
        "RMS of the normalised errors {rms:.2}: the standard errors are not honest: {all:?}"
    );
}

#[test]
fn a_deployment_firing_gives_back_its_parameters_within_their_standard_errors_over_seeds() {
    let truth = device(&[(HC_GG, 41_000.0), (CD, 0.84), (BETA0, 2.42e-3)]);
    let base = DeviceConfig::reference();
    let mut all = Vec::new();
    for seed in [11, 12, 13, 14] {
        let trigger = 1.0e-3 + 1e-4 * seed as f64;
        let r = fit(&base, vec![test_input(&base, "shot", firing(&truth, seed, trigger))], &[HC_GG, CD, BETA0]);
        assert!(r.reduced_chi2 < 1.1, "chi2/dof {} for seed {seed}", r.reduced_chi2);
        for c in &r.tests[0].channels {
            // The noise level is estimated from about 400 samples for the 10 kHz velocity
            // (a few % of scatter), from 4000 for the rest.
            assert!(c.after.rms_sigma < 1.12, "{} residual {} noise levels after the fit", c.name, c.after.rms_sigma);
            // The offset added to the data is found (its own standard error decides how well).
            let added = [("p_gg_pa", 4.0e4), ("p_pl_pa", -3.0e3), ("force_n", 60.0), ("v_pack_m_s", 0.2)]
                .iter()
                .find(|(n, _)| *n == c.name)
                .unwrap()
                .1;
            let se = c.offset_se.unwrap();
            assert!((c.offset - added).abs() < 4.0 * se, "{}: offset {} ± {se}, added {added}", c.name, c.offset);
        }
        assert!(r.wall_time_s < 30.0, "{} s", r.wall_time_s);
        all.extend(z_scores(&r, &truth, &[trigger]));
    }
    assert_honest(&all);
}

#[test]
fn a_poor_start_thirty_percent_off_still_converges() {
    let truth = DeviceConfig::reference();
    let start = device(&[(HC_GG, 35_000.0 * 1.3), (CD, 0.8 * 0.7), (BETA0, 2.3e-3 * 1.3)]);
    for (path, factor) in [(HC_GG, 1.3), (CD, 0.7), (BETA0, 1.3)] {
        assert!((start.get(path).unwrap() / truth.get(path).unwrap() - factor).abs() < 1e-12);
    }
    let r = fit(&start, vec![test_input(&start, "shot", firing(&truth, 21, 1.5e-3))], &[HC_GG, CD, BETA0]);
    assert!(r.reduced_chi2 < 1.1, "chi2/dof {}", r.reduced_chi2);
    for z in z_scores(&r, &truth, &[1.5e-3]) {
        assert!(z.1.abs() < 3.5, "{z:?}");
    }
}

#[test]
fn a_cold_day_whose_pin_break_starts_far_off_is_fitted_through_the_event_window() {
    // At -40 degC with a faster burn than assumed, E2 comes about 0.3 ms or more before the
    // starting model's: the tared load's 7 kN step lies many samples away.
    let cold = |cfg: DeviceConfig| {
        let mut c = cfg;
        c.set("environment.operation.T_op", 233.15).unwrap();
        c
    };
    let truth = cold(device(&[(BETA0, 2.3e-3 * 1.12), (HC_GG, 38_000.0)]));
    let base = DeviceConfig::reference();
    let measured = firing(&truth, 31, 0.8e-3);
    let t = test_input(&base, "cold", measured);
    let t_op = t.config.get("environment.operation.T_op").unwrap();
    assert!((t_op - 233.15).abs() < 1e-9, "the header sets the test's temperature: {t_op}");
    let r = fit(&base, vec![t], &[HC_GG, BETA0]);
    let e2 = &r.tests[0].events[0];
    assert_eq!(e2.event, "E2 shear pins");
    let off_at_start = (e2.model_before_s.unwrap() - e2.measured_s).abs();
    // The starting trigger offset is taken from E2 itself; what the start gets wrong shows in
    // the plenum instead. After the fit E2 sits on its measured sample interval.
    assert!((e2.model_after_s.unwrap() - e2.measured_s).abs() < 1.5e-5, "{e2:?} (start {off_at_start})");
    assert!(r.reduced_chi2 < 1.1, "chi2/dof {}", r.reduced_chi2);
    for z in z_scores(&r, &truth, &[0.8e-3]) {
        assert!(z.1.abs() < 3.5, "{z:?}");
    }
}

#[test]
fn tests_at_three_temperatures_fitted_jointly_determine_the_temperature_sensitivity() {
    // sigma_T only shows across temperatures: one firing cannot tell it from beta0.
    let truth = device(&[(BETA0, 2.45e-3), (SIGMA_T, 1.6e-3), (HC_GG, 37_000.0)]);
    let base = DeviceConfig::reference();
    let mut tests = Vec::new();
    let mut triggers = Vec::new();
    for (k, t_c) in [-40.0, 21.0, 60.0].iter().enumerate() {
        let mut cfg = truth.clone();
        cfg.set("environment.operation.T_op", t_c + 273.15).unwrap();
        let d = 0.9e-3 + 0.3e-3 * k as f64;
        triggers.push(d);
        tests.push(test_input(&base, &format!("T{t_c}"), firing(&cfg, 41 + k as u64, d)));
    }
    let r = fit(&base, tests, &[BETA0, SIGMA_T, HC_GG]);
    assert_eq!(r.tests.len(), 3);
    assert!(r.reduced_chi2 < 1.1, "chi2/dof {}", r.reduced_chi2);
    let z = z_scores(&r, &truth, &triggers);
    for zi in &z {
        assert!(zi.1.abs() < 3.5, "{zi:?}");
    }
    // Each test kept its own conditions.
    assert!(r.identifiability.unidentified.is_empty(), "{:?}", r.identifiability.unidentified);
}

#[test]
fn a_closed_bomb_in_two_tank_sizes_fits_the_burn_law_jointly() {
    // The tanks are geometrically similar: the header's tank_cm3 scales the wall area as
    // V^(2/3) (docs/measured-data.md), and so does the truth here.
    let closed_bomb = |cfg: &DeviceConfig, v_tank_cm3: f64| {
        let mut v = cfg.as_value().clone();
        v["test"]["kind"] = "closed_bomb".into();
        let area_m2 = 0.012 * (v_tank_cm3 / 100.0f64).powf(2.0 / 3.0);
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": v_tank_cm3, "unit": "cm3"}, "A_tank": {"value": area_m2, "unit": "m2"}
        });
        DeviceConfig::from_value(v, "closed bomb").unwrap()
    };
    let truth = device(&[(BETA0, 2.5e-3), ("gas_generator.propellant.alpha_burn", 0.70)]);
    let base = closed_bomb(&DeviceConfig::reference(), 100.0);
    let mut tests = Vec::new();
    for (k, v) in [100.0, 250.0].iter().enumerate() {
        let m = firing(&closed_bomb(&truth, *v), 51 + k as u64, 0.5e-3);
        assert_eq!(m.channels.len(), 2, "a closed bomb records its two pressures");
        let t = test_input(&base, &format!("tank{v}"), m);
        assert!((t.config.get("test.closed_bomb.V_tank").unwrap() - v * 1e-6).abs() < 1e-15, "tank_cm3 sets the tank");
        tests.push(t);
    }
    let r = fit(&base, tests, &[BETA0, "gas_generator.propellant.alpha_burn"]);
    assert!(r.reduced_chi2 < 1.1, "chi2/dof {}", r.reduced_chi2);
    for z in z_scores(&r, &truth, &[0.5e-3, 0.5e-3]) {
        assert!(z.1.abs() < 3.5, "{z:?}");
    }
}

#[test]
fn a_pair_that_enters_only_as_a_product_is_named_and_left_without_standard_errors() {
    let truth = device(&[(CD, 0.84)]);
    let base = DeviceConfig::reference();
    let r = fit(&base, vec![test_input(&base, "shot", firing(&truth, 61, 1.0e-3))], &[CD, D_ORIFICE]);
    assert_eq!(r.identifiability.unidentified.len(), 1, "{:?}", r.identifiability);
    let msg = &r.identifiability.unidentified[0].message;
    assert!(msg.contains(CD) && msg.contains(D_ORIFICE) && msg.contains("Cd D_orifice^2"), "{msg}");
    assert!(r.parameters.iter().all(|p| p.standard_error.is_none()));
    // What the data do determine, the product, is right.
    let product = |cd: f64, d: f64| cd * d * d;
    let fitted = product(r.parameters[0].value, r.parameters[1].value);
    let true_product = product(0.84, truth.get(D_ORIFICE).unwrap());
    assert!((fitted / true_product - 1.0).abs() < 2e-3, "Cd D^2 {fitted} vs {true_product}");
}

fn pdd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdd"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pddsim-calibration-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_command_writes_a_calibrated_input_file_and_a_record_and_refuses_bad_requests() {
    let dir = scratch("cli");
    let truth = device(&[(HC_GG, 40_000.0)]);
    let csv = dir.join("shot.csv");
    std::fs::write(&csv, firing(&truth, 71, 1.2e-3).to_csv().unwrap()).unwrap();
    let out = dir.join("cal");
    let o = pdd()
        .args(["calibrate", "--measured"])
        .arg(&csv)
        .args(["--fit", HC_GG, "--channels", "p_gg,p_pl,force", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("iteration   1  cost"), "a progress line per iteration: {stderr}");
    assert!(stdout.contains("trigger offset") && stdout.contains("rms/noise after"), "{stdout}");
    for f in ["calibrated.json", "calibration.json", "calibration.h5", "fit_shot.png", "residuals_shot.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The calibrated configuration is a valid input file holding the fitted value.
    let cal = DeviceConfig::from_file(out.join("calibrated.json")).unwrap();
    let js: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    assert_eq!(js["format"], "pddsim-calibration/1");
    let value = js["parameters"][0]["value"].as_f64().unwrap();
    let se = js["parameters"][0]["standard_error"].as_f64().unwrap();
    assert_eq!(cal.get(HC_GG).unwrap(), value);
    // Broke: the fitted value kept the reference's source and the device its name "reference".
    let node = HC_GG.split('.').fold(cal.as_value(), |v, k| &v[k]);
    let source = node["source"].as_str().filter(|s| s.starts_with("fitted by pdd calibrate"));
    let source = source.unwrap_or_else(|| panic!("no fitted source in {node}"));
    let date = js["provenance"].to_string();
    for part in ["to the firing shot.csv on 20", "(standard error)", "; was ", "command: pdd calibrate --measured"] {
        assert!(source.contains(part), "`{part}` not in {source} ({date})");
    }
    assert!(source.contains(&format!("{se:.1e}")) || source.contains(&format!("{:.0}", se)), "{source}: its error {se}");
    assert!(cal.name().contains("calibrated from shot.csv"), "{}", cal.name());
    assert!(cal.description().contains("calibrated by pdd calibrate") && cal.description().contains(HC_GG));
    assert!((value - 40_000.0).abs() < 3.5 * se, "{value} ± {se}");
    assert_eq!(js["tests"][0]["channels"].as_array().unwrap().len(), 3, "--channels chose three");
    assert!(js["tests"][0]["channels"][0]["residual_before"]["rms_sigma"].as_f64().unwrap() > 1.0);
    // h5ls comes with hdf5-tools, which the test set-up installs.
    let h5 = Command::new("h5ls").arg("-r").arg(out.join("calibration.h5")).output().expect("h5ls (hdf5-tools)");
    let listing = String::from_utf8_lossy(&h5.stdout);
    assert!(listing.contains("/tests/shot/force_n/model_after"), "{listing}");
    // Bad requests: a count, a misspelt path, a misspelt channel, a missing output folder.
    let cases: [(&[&str], &str); 4] = [
        (&["--fit", "gas_generator.initiators.n_init"], "whole number"),
        (&["--fit", "gas_generator.orifices.Cdd"], "did you mean `gas_generator.orifices.Cd`"),
        (&["--fit", HC_GG, "--channels", "forse"], "unknown channel `forse`"),
        (&["--fit", HC_GG, "-o", "/nonexistent-folder/cal"], "does not exist"),
    ];
    for (args, expect) in cases {
        let mut c = pdd();
        c.args(["calibrate", "--measured"]).arg(&csv);
        if !args.contains(&"-o") {
            c.arg("-o").arg(dir.join("bad"));
        }
        let o = c.args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(!dir.join("bad").exists(), "{args:?} left an output folder");
    }
    // Nothing half-written beside the output.
    let debris: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(debris.is_empty(), "{debris:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_cost_stays_continuous_while_the_pin_break_crosses_samples() {
    // A staircase is what the event windows exist to prevent: moving the burn rate in small
    // steps moves E2 across about a dozen 10 us samples, and without the windows every crossing
    // would switch the ~28 sigma residual of the 7.5 kN load step (about 780 in the cost).
    use pddsim::workflows::calibrate::setup;
    let base = DeviceConfig::reference();
    let measured = firing(&base, 81, 1.0e-3);
    let spec = CalibrationSpec { fit: vec![BETA0.to_string()], ..Default::default() };
    let problem = setup(&base, &[test_input(&base, "shot", measured)], &spec).unwrap();
    assert_eq!(problem.tests[0].discontinuities.len(), 1, "the E2 step of the load is windowed");
    let beta0 = &problem.parameters[0];
    let mut x = problem.start();
    let mut costs = Vec::new();
    let mut e2 = Vec::new();
    for k in 0..41 {
        x[0] = beta0.to_internal(beta0.start * (1.0 + 4e-4 * (k as f64 - 20.0)));
        let e = problem.evaluate(&x).unwrap();
        costs.push(e.residuals.iter().map(|r| r * r).sum::<f64>());
        e2.push(e.events[0].iter().find(|(kind, _)| kind.thesis_code() == Some(2)).unwrap().1);
    }
    let moved_samples = (e2[0] - e2[40]).abs() / 1e-5;
    assert!(moved_samples > 5.0, "E2 moved only {moved_samples:.1} samples");
    // The cost's second differences: smooth curvature, no steps of hundreds.
    let worst = costs.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).fold(0.0, f64::max);
    assert!(worst < 100.0, "cost second difference {worst:.1} over steps: {costs:?}");
}

#[test]
fn a_cancellation_token_stops_a_calibration_before_its_first_run_or_between_iterations() {
    use pddsim::workflows::calibrate::CalibrationError;
    let truth = device(&[]);
    let test = test_input(&truth, "shot", firing(&truth, 5, 1.2e-3));
    // Set before the call: no iteration, no result.
    let cancel = pddsim::Cancel::new();
    cancel.cancel();
    let spec = CalibrationSpec { fit: vec![CD.to_string()], cancel: cancel.clone(), ..Default::default() };
    let iterations = std::cell::Cell::new(0);
    let r = calibrate(&truth, std::slice::from_ref(&test), &spec, &|_, _| iterations.set(iterations.get() + 1));
    assert!(matches!(r, Err(CalibrationError::Cancelled { iterations: 0 })), "{:?}", r.err());
    assert_eq!(iterations.get(), 0);

    // Set at the first iteration (as a signal handler would, from outside): the fit stops
    // there instead of going on to convergence.
    let cancel = pddsim::Cancel::new();
    let spec = CalibrationSpec { fit: vec![CD.to_string()], cancel: cancel.clone(), ..Default::default() };
    let r = calibrate(&truth, &[test], &spec, &|_, _| {
        iterations.set(iterations.get() + 1);
        cancel.cancel();
    });
    assert!(matches!(r, Err(CalibrationError::Cancelled { iterations: 1 })), "{:?}", r.err());
    assert_eq!(iterations.get(), 1);
    assert_eq!(CalibrationError::Cancelled { iterations: 1 }.to_string(), "interrupted after 1 iteration of the fit");
}
