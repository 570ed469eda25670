//! Synthetic firings (`pdd synth`, `workflows::synth`) and test conditions from a measured file
//! (`pdd run --conditions-from`, `workflows::conditions`), on runs of the reference device.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pddsim::config::{Device, DeviceConfig};
use pddsim::io::measured::{Channel, MeasuredRun};
use pddsim::model::simulate::{simulate, simulate_metrics};
use pddsim::model::{Formulation, RunOptions};
use pddsim::workflows::conditions::{apply_conditions, describe};
use pddsim::workflows::synth::{synthesize, MountFilter, Ringing, SynthOptions};

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("synth").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn channel<'a>(m: &'a MeasuredRun, name: &str) -> &'a Channel {
    m.channel(name).unwrap_or_else(|| panic!("no {name}"))
}

/// The samples of a channel at recorder times below `before_s`.
fn before(ch: &Channel, before_s: f64) -> Vec<f64> {
    ch.times_s.iter().zip(&ch.values).filter(|(t, _)| **t < before_s).map(|(_, v)| *v).collect()
}

fn mean_and_sigma(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn peak_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// Recorder time of the largest rise of the force between two samples (the pins' release at
/// E2 in the tared mount load, docs/model.md §9).
fn largest_force_step_s(m: &MeasuredRun) -> f64 {
    let f = channel(m, "force_n");
    let k = (1..f.values.len())
        .max_by(|&a, &b| (f.values[a] - f.values[a - 1]).total_cmp(&(f.values[b] - f.values[b - 1])))
        .unwrap();
    f.times_s[k]
}

#[test]
fn noise_free_synth_is_the_model_at_the_sample_times() {
    let cfg = DeviceConfig::reference();
    let rtol = 1e-10;
    let options = SynthOptions { rtol, velocity_rate_hz: 100e3, ..SynthOptions::noise_free() };
    let m = synthesize(&cfg, &options).unwrap();
    let device = Device::from_config(&cfg).unwrap();
    // The archive's run: the same solver and tolerance, recorded on its own 10 us grid.
    let run = simulate(&device, &RunOptions::new(Formulation::Ida, rtol)).unwrap();
    for (col, archive) in
        [("p_gg_pa", "p_gg"), ("p_pl_pa", "p_pl"), ("force_n", "mount_load"), ("v_pack_m_s", "v_pack")]
    {
        let ch = channel(&m, col);
        let model = run.grid.channel(archive).unwrap();
        let peak = peak_abs(model);
        let mut matched = 0;
        for (t, v) in ch.times_s.iter().zip(&ch.values) {
            if *t < 0.0 {
                // At rest before the firing command: the state at t = 0.
                assert_eq!(*v, model[0], "{col} at {t}");
                continue;
            }
            let Some(i) = run.grid.time_s.iter().position(|g| (g - t).abs() < 1e-15) else { continue };
            matched += 1;
            // Both read the dense output of the same integration at the same times; they
            // differ only in where the solver was asked to stop, far below rtol.
            assert!((v - model[i]).abs() <= 1e-9 * peak, "{col} at {t} s: {v} vs {}", model[i]);
        }
        assert!(matched > 3000, "{col}: {matched} common times");
    }
    // At rest the pack does not move and the force holds its rest value (the tared mount load
    // at t = 0, compared with the model above).
    assert!(before(channel(&m, "v_pack_m_s"), 0.0).iter().all(|v| *v == 0.0));
    let f = channel(&m, "force_n");
    assert!(before(f, 0.0).windows(2).all(|w| w[0] == w[1]));
    // The record ends with the run.
    let last = *channel(&m, "p_gg_pa").times_s.last().unwrap();
    assert!((last - run.t_final_s).abs() <= 1e-5, "{last} vs {}", run.t_final_s);
}

#[test]
fn the_noise_has_the_asked_sigma() {
    let cfg = DeviceConfig::reference();
    // 0.2 s before the firing command at 100 kHz: 20 000 samples of the device at rest, where the
    // noise is all there is. The estimate's relative standard error is 1/sqrt(2 N) = 0.5 %.
    let mut options = SynthOptions { pre_trigger_s: 0.2, ..Default::default() };
    options.noise.insert("p_pl_pa".into(), 1500.0);
    let m = synthesize(&cfg, &options).unwrap();
    let clean = synthesize(&cfg, &SynthOptions { pre_trigger_s: 0.2, ..SynthOptions::noise_free() }).unwrap();
    let asked = [
        ("p_pl_pa", 1500.0),
        // The defaults: 0.5 % of the peak on pressures, 2 % on the force.
        ("p_gg_pa", 0.005 * peak_abs(&channel(&clean, "p_gg_pa").values)),
        ("force_n", 0.02 * peak_abs(&channel(&clean, "force_n").values)),
    ];
    for (col, sigma) in asked {
        let noisy = before(channel(&m, col), 0.0);
        let rest = before(channel(&clean, col), 0.0);
        assert!(noisy.len() >= 20_000, "{}", noisy.len());
        let d: Vec<f64> = noisy.iter().zip(&rest).map(|(a, b)| a - b).collect();
        let (mean, s) = mean_and_sigma(&d);
        assert!((s / sigma - 1.0).abs() < 0.03, "{col}: sigma {s} asked {sigma}");
        assert!(mean.abs() < 5.0 * sigma / (d.len() as f64).sqrt(), "{col}: mean {mean}");
    }
    // The velocity's default is 0.5 m/s, at 10 kHz: 2000 samples, 1.6 % standard error.
    let v = before(channel(&m, "v_pack_m_s"), 0.0);
    let (_, s) = mean_and_sigma(&v);
    assert!((s / 0.5 - 1.0).abs() < 0.08, "v_pack sigma {s}");
}

#[test]
fn the_seed_decides_the_file() {
    let cfg = DeviceConfig::reference();
    let a = synthesize(&cfg, &SynthOptions { seed: 7, ..Default::default() }).unwrap().to_csv().unwrap();
    let b = synthesize(&cfg, &SynthOptions { seed: 7, ..Default::default() }).unwrap().to_csv().unwrap();
    let c = synthesize(&cfg, &SynthOptions { seed: 8, ..Default::default() }).unwrap().to_csv().unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    // Same header and times; other noise.
    assert_eq!(a.lines().count(), c.lines().count());
    assert_eq!(a.lines().take(7).collect::<Vec<_>>(), c.lines().take(7).collect::<Vec<_>>());
    let times = |s: &str| s.lines().skip(7).map(|l| l.split(',').next().unwrap().to_string()).collect::<Vec<_>>();
    assert_eq!(times(&a), times(&c));
}

#[test]
fn the_trigger_offset_moves_the_pin_release_earlier_in_the_record() {
    let cfg = DeviceConfig::reference();
    let device = Device::from_config(&cfg).unwrap();
    let e2 = simulate_metrics(&device, &RunOptions::new(Formulation::Ida, 1e-8)).unwrap().thesis_event_time(2).unwrap();
    let dt = 1e-5;
    let at_zero = largest_force_step_s(&synthesize(&cfg, &SynthOptions::noise_free()).unwrap());
    // The step is the first sample after E2.
    assert!(at_zero >= e2 && at_zero - e2 <= dt * 1.0001, "step at {at_zero} s, E2 at {e2} s");
    for offset in [1.5e-3, 2.37e-3] {
        let m = synthesize(&cfg, &SynthOptions { trigger_offset_s: offset, ..SynthOptions::noise_free() }).unwrap();
        let shifted = largest_force_step_s(&m);
        // The recorder samples the model at t_rec + offset: the step lands on the first sample
        // after E2 - offset, within one sample of the shifted one.
        assert!((at_zero - offset - shifted).abs() <= dt * 1.0001, "offset {offset}: {shifted} vs {at_zero}");
        assert!(shifted >= e2 - offset - 1e-12, "offset {offset}: {shifted}");
    }
}

#[test]
fn offsets_shift_the_baseline_before_the_firing() {
    let cfg = DeviceConfig::reference();
    let mut options = SynthOptions { pre_trigger_s: 0.05, ..Default::default() };
    options.offsets.insert("force_n".into(), 400.0);
    options.offsets.insert("p_gg_pa".into(), -2e5);
    let m = synthesize(&cfg, &options).unwrap();
    let plain = synthesize(&cfg, &SynthOptions { pre_trigger_s: 0.05, ..Default::default() }).unwrap();
    for (col, offset) in [("force_n", 400.0), ("p_gg_pa", -2e5), ("p_pl_pa", 0.0)] {
        let (with, s) = mean_and_sigma(&before(channel(&m, col), 0.0));
        let (without, _) = mean_and_sigma(&before(channel(&plain, col), 0.0));
        // Same seed, same noise: the difference of the means is the offset to round-off.
        assert!((with - without - offset).abs() < 1e-6 * s.max(1.0), "{col}: {with} - {without}");
        let rest = before(channel(&synthesize(&cfg, &SynthOptions::noise_free()).unwrap(), col), 0.0)[0];
        // And the baseline is the rest value plus the offset, within 5 standard errors.
        let n = before(channel(&m, col), 0.0).len() as f64;
        assert!((with - rest - offset).abs() < 5.0 * s / n.sqrt(), "{col}: {with} vs {}", rest + offset);
    }
}

#[test]
fn the_ringing_filter_has_the_asked_frequency_and_overshoot() {
    let dt = 1e-5;
    for (f, zeta) in [(3000.0, 0.05), (1200.0, 0.3)] {
        let r = Ringing { frequency_hz: f, damping_ratio: zeta };
        let u: Vec<f64> = (0..20_000).map(|k| if k < 10 { 0.0 } else { 1.0 }).collect();
        let y = MountFilter::new(&r, dt).apply(&u);
        let overshoot = y.iter().cloned().fold(f64::MIN, f64::max) - 1.0;
        let expected = (-std::f64::consts::PI * zeta / (1.0f64 - zeta * zeta).sqrt()).exp();
        // The sampled maximum misses the continuous one by at most (wd dt)^2 / 2 of it.
        assert!((overshoot / expected - 1.0).abs() < 0.01, "{f} Hz, zeta {zeta}: {overshoot} vs {expected}");
        // Upward crossings of the final value are one damped period apart.
        let ups: Vec<f64> = (1..y.len())
            .filter(|&k| y[k - 1] < 1.0 && y[k] >= 1.0)
            .map(|k| (k - 1) as f64 * dt + dt * (1.0 - y[k - 1]) / (y[k] - y[k - 1]))
            .collect();
        assert!(ups.len() >= 3, "{ups:?}");
        let period = (ups[2] - ups[1]).max(ups[1] - ups[0]);
        let fd = f * (1.0f64 - zeta * zeta).sqrt();
        assert!((1.0 / period / fd - 1.0).abs() < 0.005, "{f} Hz: measured {} Hz, damped {fd} Hz", 1.0 / period);
    }
    // On the force channel: the ringing changes the force after E2, not before the firing.
    let cfg = DeviceConfig::reference();
    let ringing = Some(Ringing { frequency_hz: 2000.0, damping_ratio: 0.05 });
    let rung = synthesize(&cfg, &SynthOptions { ringing, ..SynthOptions::noise_free() }).unwrap();
    let clean = synthesize(&cfg, &SynthOptions::noise_free()).unwrap();
    let (a, b) = (channel(&rung, "force_n"), channel(&clean, "force_n"));
    assert_eq!(before(a, 0.0), before(b, 0.0));
    assert!(peak_abs(&a.values) > 1.05 * peak_abs(&b.values), "{} vs {}", peak_abs(&a.values), peak_abs(&b.values));
    assert_eq!(channel(&rung, "p_gg_pa"), channel(&clean, "p_gg_pa"));
}

fn closed_bomb() -> DeviceConfig {
    let mut v: serde_json::Value = serde_json::from_str(pddsim::config::REFERENCE_JSON).unwrap();
    v["test"]["kind"] = "closed_bomb".into();
    v["test"]["ground"] = false.into();
    v["test"]["closed_bomb"] = serde_json::json!({
        "V_tank": {"value": 100.0, "unit": "cm3"}, "A_tank": {"value": 0.012, "unit": "m2"}
    });
    DeviceConfig::from_value(v, "bomb.json").unwrap()
}

#[test]
fn the_conditions_header_reads_back_to_the_configuration() {
    for base in [DeviceConfig::reference(), closed_bomb()] {
        let mut changed = base.clone();
        let mut edits = vec![
            ("environment.operation.T_op", 253.15),
            ("environment.assembly.T_as", 288.15),
            ("gas_generator.initiators.n_init", 1.0),
            ("gas_generator.propellant.m_load", 7.5e-3),
        ];
        if base.test_kind() == pddsim::config::TestKind::ClosedBomb {
            edits.push(("test.closed_bomb.V_tank", 80e-6));
        }
        for (path, v) in &edits {
            changed.set(path, *v).unwrap();
        }
        let csv = synthesize(&changed, &SynthOptions::default()).unwrap().to_csv().unwrap();
        let m = MeasuredRun::parse(&csv, "synth.csv").unwrap();
        // Into its own configuration: nothing to change.
        let mut same = changed.clone();
        assert_eq!(apply_conditions(&mut same, &m).unwrap(), vec![], "{csv:.300}");
        // Into the base: each edit comes back, to the value.
        let mut cfg = base.clone();
        let o = apply_conditions(&mut cfg, &m).unwrap();
        for (path, v) in &edits {
            let got = o.iter().find(|o| o.path == *path).unwrap_or_else(|| panic!("{path} not overridden: {o:?}"));
            assert_eq!(got.after, *v, "{path}");
            assert_eq!(cfg.get(path).unwrap(), *v, "{path}");
        }
        if base.test_kind() == pddsim::config::TestKind::ClosedBomb {
            // The tank's area follows its volume as V^(2/3).
            let area = cfg.get("test.closed_bomb.A_tank").unwrap();
            assert!((area / (0.012 * 0.8f64.powf(2.0 / 3.0)) - 1.0).abs() < 1e-12, "{area}");
        }
        assert_eq!(describe(&o, "synth.csv").lines().count(), o.len() + 1);
    }
}

#[test]
fn a_cold_day_header_changes_the_run() {
    let cold = "# test: deployment\n# temperature_c: -40\ntime_s,p_gg_pa\n0,101325\n0.001,2e7\n";
    let m = MeasuredRun::parse(cold, "cold.csv").unwrap();
    let warm = DeviceConfig::reference();
    let mut cfg = warm.clone();
    let o = apply_conditions(&mut cfg, &m).unwrap();
    assert_eq!(o.len(), 1);
    assert_eq!((o[0].path.as_str(), o[0].after), ("environment.operation.T_op", 233.15));
    let options = RunOptions::new(Formulation::Ida, 1e-8);
    let run = |c: &DeviceConfig| simulate_metrics(&Device::from_config(c).unwrap(), &options).unwrap();
    let (w, c) = (run(&warm), run(&cfg));
    let (pw, pc) = (w.summary.p_gg_max.value, c.summary.p_gg_max.value);
    assert!((pc / pw - 1.0).abs() > 1e-3, "cold {pc} Pa, warm {pw} Pa");
    assert_ne!(w.thesis_event_time(2), c.thesis_event_time(2));
}

#[test]
fn the_cli_round_trip_passes_compare_at_a_tight_tolerance() {
    let dir = scratch("round_trip");
    let (h5, csv) = (dir.join("ref.h5"), dir.join("synth.csv"));
    let o = pdd(&["run", "--rtol", "1e-10", "-o", h5.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o = pdd(&[
        "synth",
        "-o",
        csv.to_str().unwrap(),
        "--noise",
        "none",
        "--trigger-offset",
        "0",
        "--rtol",
        "1e-10",
        "--velocity-rate",
        "100000",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("wrote"), "{}", text(&o));
    // The same solver and tolerance at the same times: 1e-9 of the peak is far above the
    // differences (round-off of the dense output) and far below any modelling change.
    let o = pdd(&["compare", h5.to_str().unwrap(), csv.to_str().unwrap(), "--rtol", "1e-9", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&str> = v["channels"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["p_gg", "p_pl", "mount_load", "v_pack"]);
    // A noisy file reads back too, and its header gives the reference's conditions.
    let noisy = dir.join("noisy.csv");
    let o = pdd(&["synth", "-o", noisy.to_str().unwrap(), "--trigger-offset", "1.2e-3", "--ringing", "3000,0.05"]);
    assert!(o.status.success(), "{}", text(&o));
    let m = MeasuredRun::read(&noisy).unwrap();
    assert_eq!(m.meta["source"], "pdd synth reference");
    for secret in ["1.2e-3", "0.0012", "3000", "noise", "offset"] {
        assert!(!std::fs::read_to_string(&noisy).unwrap().lines().take(8).any(|l| l.contains(secret)), "{secret}");
    }
    let o = pdd(&["run", "--conditions-from", noisy.to_str().unwrap(), "--rtol", "1e-6"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!text(&o).contains("conditions from"), "no override expected: {}", text(&o));
}

#[test]
fn cli_errors_name_what_is_wrong_and_write_nothing() {
    let dir = scratch("errors");
    let out = dir.join("x.csv");
    let cases: [(&[&str], &str); 6] = [
        (&["--channels", "p_gg_pa,forse_n"], "did you mean `force_n`?"),
        (&["--noise", "p_gg_pa=3furlong"], "`furlong` is not a unit of Pa"),
        (&["--ringing", "3000"], "--ringing 3000: expected FREQ_HZ,ZETA"),
        (&["--rate", "-5"], "--rate -5: must be a positive number"),
        (&["--set", "gas_generator.initiators.n_init=12"], "n_init"),
        (&["--offset", "force=3"], "did you mean `force_n`?"),
    ];
    for (args, message) in cases {
        let mut all = vec!["synth", "-o", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let o = pdd(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(message), "{args:?}: {}", text(&o));
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    let o = pdd(&["synth", "-o", dir.join("no/such/x.csv").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("does not exist"), "{}", text(&o));
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);

    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "# test: closed_bomb\ntime_s,p_gg_pa\n0,1e5\n0.001,2e7\n").unwrap();
    let o = pdd(&["run", "--conditions-from", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains(&format!("{}:1: `# test: closed_bomb`", bad.display())), "{}", text(&o));
    assert!(o.stdout.is_empty());

    let help = pdd(&["synth", "--help"]);
    let h = text(&help);
    for word in ["--trigger-offset", "--noise", "Example: pdd synth", "0.5 %", "FREQ_HZ,ZETA", "force_n"] {
        assert!(h.contains(word), "--help lacks {word}");
    }
}

#[test]
fn sample_counts_are_capped_before_any_allocation() {
    let dir = scratch("caps");
    let out = dir.join("x.csv");
    // Each names its flag, its value and the largest allowed; none aborts, none writes.
    let cases: [(&[&str], &[&str]); 4] = [
        (&["--rate", "1e12"], &["--rate 1000000000000:", "more than 2000000", "at this pre-trigger --rate can be at most 1e9 Hz"]),
        (&["--rate", "1e9"], &["--rate 1000000000:", "the largest --rate for this record is"]),
        (&["--velocity-rate", "1e8"], &["--velocity-rate 100000000:", "v_pack_m_s", "the largest --velocity-rate"]),
        (&["--pre-trigger", "1e7"], &["--pre-trigger 10000000:", "the largest pre-trigger at this rate is 20 s"]),
    ];
    for (args, messages) in cases {
        let mut all = vec!["synth", "-o", out.to_str().unwrap()];
        all.extend_from_slice(args);
        let o = pdd(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        for m in messages {
            assert!(text(&o).contains(m), "{args:?} lacks {m}: {}", text(&o));
        }
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    // The largest rate the message names is accepted by the cap (checked in the library, whose
    // refusal comes before the recording run).
    let o = pdd(&["synth", "-o", out.to_str().unwrap(), "--rate", "1e9"]);
    let t = text(&o);
    let largest: f64 = t.split("the largest --rate for this record is ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    let cfg = DeviceConfig::reference();
    let refused = synthesize(&cfg, &SynthOptions { rate_hz: largest * 1.001, ..SynthOptions::noise_free() }).unwrap_err();
    assert!(refused.to_string().contains("more than 2000000"), "{refused}");
}

#[test]
fn a_negative_trigger_offset_is_explained_and_records_the_rest_before_the_firing() {
    let dir = scratch("negative-offset");
    let out = dir.join("x.csv");
    let o = pdd(&["synth", "-o", out.to_str().unwrap(), "--trigger-offset", "-1e-3", "--noise", "none", "--rtol", "1e-6"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("note: --trigger-offset -0.001: negative, so the recorder's zero lies 0.001 s before the firing command"), "{}", text(&o));
    let m = pddsim::io::measured::read(&out).unwrap();
    let p = channel(&m, "p_gg_pa");
    // From the recorder's zero to the firing command (1 ms later) the device rests.
    let rest = before(p, 1e-3 - 1e-9);
    assert!(rest.len() > 100 && rest.iter().all(|v| *v == rest[0]), "{}", rest.len());
    // A grossly negative offset (seconds where ms were meant) is caught by the cap, by name.
    let o = pdd(&["synth", "-o", out.to_str().unwrap(), "--trigger-offset", "-1000"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--trigger-offset -1000: the recorder's zero would lie 1000 s before"), "{}", text(&o));
}
