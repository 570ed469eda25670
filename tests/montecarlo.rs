//! `pdd montecarlo`, `pdd merge` and the Monte Carlo archive (docs/montecarlo.md): the same
//! seed gives the same datasets on one or two threads and from merged shards, bit for bit; every
//! run is kept and counted whatever its end; the statistics and envelopes are those of the
//! per-run data; bad input is refused before any run; plots and the report are written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pddsim::config::DeviceConfig;
use pddsim::io::archive::ArchiveReader;
use pddsim::model::Formulation;
use pddsim::workflows::montecarlo::{compare_archives, Campaign, Plan, Shard};

const DISPERSION: &str = "data/montecarlo/reference-dispersion.json";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pdd-montecarlo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).current_dir(root()).args(args).output().unwrap()
}

fn ok(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    text
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `pdd montecarlo` of the example dispersion, shard `spec` of `n` runs, into `out`.
fn run_shard(n: &str, seed: &str, spec: &str, out: &Path) {
    ok(&pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", n, "--seed", seed, "--shard", spec, "-o", s(out)]));
}

#[test]
fn the_same_seed_gives_the_same_datasets_on_one_or_two_threads_and_from_four_merged_shards() {
    let dir = scratch("shards");
    let (n, seed) = ("48", "3");
    let single = dir.join("single.h5");
    let one_thread = dir.join("one-thread.h5");
    ok(&pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", n, "--seed", seed, "--threads", "2", "-o", s(&single)]));
    ok(&pdd(&[
        "montecarlo",
        "--dispersion",
        DISPERSION,
        "--n",
        n,
        "--seed",
        seed,
        "--threads",
        "1",
        "-o",
        s(&one_thread),
    ]));
    let shards: Vec<PathBuf> = (1..=4).map(|i| dir.join(format!("shard-{i}.h5"))).collect();
    for (i, shard) in shards.iter().enumerate() {
        run_shard(n, seed, &format!("{}/4", i + 1), shard);
    }
    let merged = dir.join("merged.h5");
    // Out of order on the command line: the merge orders the runs by index.
    ok(&pdd(&["merge", s(&shards[2]), s(&shards[0]), s(&shards[3]), s(&shards[1]), "-o", s(&merged)]));

    assert_eq!(compare_archives(&single, &one_thread).unwrap(), Vec::<String>::new());
    assert_eq!(compare_archives(&single, &merged).unwrap(), Vec::<String>::new());
    // Every dataset took part: the per-run data, the curves, the envelopes, the statistics.
    let r = ArchiveReader::open(&merged).unwrap();
    for group in ["/runs", "/runs/inputs", "/runs/metrics", "/series", "/envelopes", "/statistics/metrics"] {
        assert!(r.exists(group).unwrap(), "{group}");
    }
    assert_eq!(r.read_i64_1d("/runs/index").unwrap(), (0..48).collect::<Vec<i64>>());
    // A shard holds its share only: 12 runs each, the second from 12 to 23.
    let shard2 = ArchiveReader::open(&shards[1]).unwrap();
    assert_eq!(shard2.read_i64_1d("/runs/index").unwrap(), (12..24).collect::<Vec<i64>>());

    // pdd compare says so, and says it when they differ.
    let same = pdd(&["compare", s(&single), s(&merged)]);
    assert!(ok(&same).contains("identical"));
    let other_seed = dir.join("other-seed.h5");
    ok(&pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", n, "--seed", "4", "-o", s(&other_seed)]));
    let differ = pdd(&["compare", s(&single), s(&other_seed)]);
    assert_eq!(differ.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&differ.stdout).contains("/runs/inputs/gas_generator.propellant.m_load"));
}

#[test]
fn run_i_draws_the_same_inputs_whatever_the_campaign_size_and_shard() {
    let cfg_text = std::fs::read_to_string(root().join("data/reference.json")).unwrap();
    let disp = std::fs::read_to_string(root().join(DISPERSION)).unwrap();
    let plan = |n: u64, shard: Shard| {
        Plan::new(&cfg_text, "reference", &[], &disp, DISPERSION, n, 11, shard, Formulation::Cvode, 1e-8).unwrap()
    };
    let small = plan(20, Shard::WHOLE);
    let large = plan(10_000, Shard { index: 3, count: 7 });
    let a = small.run_index(17);
    let b = large.run_index(17);
    // Bit for bit (NaN included: the curves end before the grid does).
    assert!(format!("{a:?}") == format!("{b:?}"), "run 17 differs between the two campaigns");
    assert!(a.complete && a.inputs.iter().all(|v| v.is_finite()));
    assert_ne!(small.run_index(16).inputs, a.inputs);
    // Shard 3 of 7 of 10,000 runs: 2857 to 4285.
    assert_eq!(large.shard.runs(10_000), 2857..4285);
    let all: Vec<u64> = (1..=7).flat_map(|i| Shard { index: i, count: 7 }.runs(10_000)).collect();
    assert_eq!(all, (0..10_000).collect::<Vec<u64>>());
}

#[test]
fn failed_and_incomplete_runs_are_counted_and_kept_with_their_reasons() {
    // Cd drawn above 1 now and then (outside its range: the run fails, the campaign goes on);
    // an end time drawn from 30 to 45 ms ends some runs before E4 (37 ms).
    let dir = scratch("failures");
    let disp = dir.join("wide.json");
    std::fs::write(
        &disp,
        r#"{"format": "pddsim-dispersion/1", "name": "wide", "parameters": [
            {"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": 0.15},
            {"path": "numerics.t_max", "distribution": "uniform", "unit": "ms", "min": 30, "max": 45}]}"#,
    )
    .unwrap();
    let out = dir.join("mc.h5");
    let text = ok(&pdd(&["montecarlo", "--dispersion", s(&disp), "--n", "40", "--seed", "2", "-o", s(&out)]));
    assert!(text.contains("Runs that did not complete"), "{text}");
    let c = Campaign::read_archive(&out).unwrap();
    assert_eq!(c.records.len(), 40);
    let count = |o: &str| c.records.iter().filter(|r| r.outcome == o).count();
    let (done, ended, failed) = (count("terminal_event"), count("end_time"), count("failed"));
    assert_eq!(done + ended + failed, 40);
    assert!(done > 0 && ended > 0 && failed > 0, "{done} {ended} {failed}");
    for r in &c.records {
        match r.outcome.as_str() {
            "failed" => {
                assert!(r.reason.contains("gas_generator.orifices.Cd") && r.inputs[0] > 1.0, "{}", r.reason);
                assert!(r.metrics.iter().all(|m| m.is_nan()));
                assert!(r.series.iter().all(|s| s.iter().all(|v| v.is_nan())));
            }
            "end_time" => {
                assert!(r.reason.contains("E4"), "{}", r.reason);
                assert!(r.metrics[3].is_nan() && r.metrics[1].is_finite(), "E4 absent, E2 there");
            }
            _ => assert!(r.complete && r.metrics.iter().all(|m| m.is_finite())),
        }
    }
    // The statistics count each metric over the runs that reached it.
    let r = ArchiveReader::open(&out).unwrap();
    assert_eq!(r.read_scalar_i64("/statistics/metrics/t_e4_s/count").unwrap() as usize, done);
    assert_eq!(r.read_scalar_i64("/statistics/metrics/t_e2_s/count").unwrap() as usize, 40 - failed);
    let names = r.read_str_1d("/statistics/outcome").unwrap();
    let counts = r.read_i64_1d("/statistics/outcome_count").unwrap();
    assert_eq!(counts[names.iter().position(|n| n == "failed").unwrap()] as usize, failed);
}

/// Percentile by linear interpolation between order statistics (numpy's default), written out
/// here independently of the crate's.
fn percentile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let h = (v.len() - 1) as f64 * q;
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    if lo + 1 < v.len() {
        v[lo] * (1.0 - frac) + v[lo + 1] * frac
    } else {
        v[lo]
    }
}

#[test]
fn statistics_and_envelopes_are_those_of_the_per_run_data_in_the_archive() {
    let dir = scratch("stats");
    let out = dir.join("mc.h5");
    let text = ok(&pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", "60", "--seed", "5", "-o", s(&out)]));
    assert!(text.contains("peak GG pressure") && text.contains("99 %"), "{text}");
    let r = ArchiveReader::open(&out).unwrap();
    let p_gg = r.read_f64_1d("/runs/metrics/p_gg_max_pa").unwrap().values;
    let pct = r.read_f64_1d("/statistics/metrics/p_gg_max_pa/percentiles").unwrap().values;
    for (k, q) in [0.01, 0.05, 0.5, 0.95, 0.99].iter().enumerate() {
        let want = percentile(&p_gg, *q);
        assert!((pct[k] - want).abs() <= 1e-9 * want, "{q}: {} vs {want}", pct[k]);
    }
    let mean = p_gg.iter().sum::<f64>() / p_gg.len() as f64;
    assert!((r.read_scalar_f64("/statistics/metrics/p_gg_max_pa/mean").unwrap() - mean).abs() <= 1e-12 * mean);
    // The percentile intervals hold their percentile.
    let lo = r.read_f64_1d("/statistics/metrics/p_gg_max_pa/percentile_ci95_low").unwrap().values;
    let hi = r.read_f64_1d("/statistics/metrics/p_gg_max_pa/percentile_ci95_high").unwrap().values;
    assert!((0..5).all(|k| lo[k] <= pct[k] && pct[k] <= hi[k]));
    // The median envelope of p_gg at each grid time is the median of the runs' curves there,
    // and no run's curve is above the peak its summary reports.
    let (series, rows, cols) = r.read_f64_2d("/series/p_gg").unwrap();
    let (env, five, cols2) = r.read_f64_2d("/envelopes/p_gg").unwrap();
    assert_eq!((rows, five, cols2), (60, 5, cols));
    for j in (0..cols).step_by(37) {
        let column: Vec<f64> = (0..rows).map(|i| series[i * cols + j]).collect();
        if column.iter().any(|v| v.is_finite()) {
            let want = percentile(&column, 0.5);
            assert!((env[2 * cols + j] - want).abs() <= 1e-9 * want.abs().max(1.0), "t[{j}]");
        }
    }
    for i in 0..rows {
        let top = (0..cols).map(|j| series[i * cols + j]).filter(|v| v.is_finite()).fold(0.0, f64::max);
        // The curve is single precision, the peak is located on the dense output.
        assert!(top <= p_gg[i] * (1.0 + 1e-6), "run {i}: {top} above its peak {}", p_gg[i]);
        assert!(top >= 0.9 * p_gg[i], "run {i}: the grid misses the peak: {top} vs {}", p_gg[i]);
    }
    // The inputs as drawn: the propellant mass is normal about the device's 8.01 g.
    let m = r.read_f64_1d("/runs/inputs/gas_generator.propellant.m_load").unwrap();
    assert_eq!(m.units, "kg");
    let nominal = DeviceConfig::reference().get("gas_generator.propellant.m_load").unwrap();
    let mean_m = m.values.iter().sum::<f64>() / 60.0;
    assert!((mean_m - nominal).abs() < 4.0 * 0.025e-3 / 60f64.sqrt(), "{mean_m}");
}

#[test]
fn pdd_plot_and_pdd_report_take_a_montecarlo_archive() {
    let dir = scratch("figures");
    let out = dir.join("mc.h5");
    ok(&pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", "30", "--seed", "1", "-o", s(&out)]));
    let plots = dir.join("plots");
    let listed = ok(&pdd(&["plot", s(&out), "-o", s(&plots)]));
    for name in ["envelopes.png", "envelopes.svg", "histograms.png", "histograms.svg"] {
        let f = plots.join(name);
        assert!(listed.contains(s(&f)), "{listed}");
        let bytes = std::fs::read(&f).unwrap();
        if name.ends_with(".png") {
            assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}");
        } else {
            let svg = String::from_utf8(bytes).unwrap();
            assert!(svg.contains("<svg") && svg.contains("99 %"), "{name}");
        }
    }
    let report = dir.join("report");
    let listed = ok(&pdd(&["report", s(&out), "-o", s(&report)]));
    assert!(listed.contains("index.html") && listed.contains("histograms.png"), "{listed}");
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    for needle in ["Outcomes", "Dispersion", "Metrics", "E2 shear pins break", "<svg", "mortar.pack.m_pack", "seed"] {
        assert!(html.contains(needle), "{needle}");
    }
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("![envelopes](envelopes.svg)") && md.contains("| peak plenum pressure | MPa | 30 |"), "{md}");
    // A Monte Carlo archive is not overlaid with run archives.
    let mixed = pdd(&["plot", s(&out), "--channel", "p_gg", "-o", s(&plots)]);
    assert_eq!(mixed.status.code(), Some(2));
}

#[test]
fn bad_input_is_refused_before_any_run_and_writes_nothing() {
    let dir = scratch("bad");
    let out = dir.join("never.h5");
    let bad_file = dir.join("bad.json");
    std::fs::write(
        &bad_file,
        r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": -0.1}]}"#,
    )
    .unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--n", "10", "--seed", "1", "--shard", "0/4"], "--shard 0/4"),
        (vec!["--n", "10", "--seed", "1", "--shard", "5/4"], "--shard 5/4"),
        (vec!["--n", "3", "--seed", "1", "--shard", "1/4"], "leave a shard empty"),
        (vec!["--n", "0", "--seed", "1"], "--n 0"),
        (vec!["--n", "10", "--seed", "1", "--threads", "0"], "--threads 0"),
        (vec!["--n", "10", "--seed", "1", "--rtol", "0"], "--rtol"),
    ];
    for (args, needle) in cases {
        let mut all = vec!["montecarlo", "--dispersion", DISPERSION];
        all.extend(args);
        all.extend(["-o", s(&out)]);
        let o = pdd(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {err}");
        assert!(err.contains(needle), "{all:?}: {err}");
    }
    let o = pdd(&["montecarlo", "--dispersion", s(&bad_file), "--n", "10", "--seed", "1", "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("bad.json") && err.contains("parameters[0] (gas_generator.orifices.Cd).sigma"), "{err}");
    let o = pdd(&["montecarlo", "--dispersion", "no/such/file.json", "--n", "10", "--seed", "1"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--dispersion no/such/file.json: cannot read"));
    assert!(!out.exists());
}

#[test]
fn merge_refuses_shards_that_are_not_one_whole_campaign() {
    let dir = scratch("merge");
    let shard = |i: usize, seed: &str| {
        let p = dir.join(format!("s{seed}-{i}.h5"));
        run_shard("9", seed, &format!("{i}/3"), &p);
        p
    };
    let (a1, a2, a3, b3) = (shard(1, "1"), shard(2, "1"), shard(3, "1"), shard(3, "2"));
    let out = dir.join("merged.h5");
    let cases = [
        (vec![&a1, &a2], "missing"),
        (vec![&a1, &a2, &a2, &a3], "is given twice"),
        (vec![&a1, &a2, &b3], "their seed is not the same"),
    ];
    for (parts, needle) in cases {
        let mut args = vec!["merge"];
        args.extend(parts.iter().map(|p| s(p)));
        args.extend(["-o", s(&out)]);
        let o = pdd(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert!(!out.exists());
    }
    // A shard file that is not there, a shard of another split, and -o over a shard.
    let o = pdd(&["merge", s(&a1), s(&a2), s(&dir.join("s1-5.h5")), "-o", s(&out)]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("s1-5.h5: cannot read: no such file"));
    let other_split = dir.join("half-2.h5");
    run_shard("9", "1", "2/2", &other_split);
    let o = pdd(&["merge", s(&a1), s(&a2), s(&a3), s(&other_split), "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("(shard 2/3)") && err.contains("(shard 2/2)") && err.contains("overlap"), "{err}");
    let o = pdd(&["merge", s(&a1), s(&a2), s(&a3), "-o", s(&a1)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is one of the shards"));
    assert!(!out.exists());
    ok(&pdd(&["merge", s(&a1), s(&a2), s(&a3), "-o", s(&out)]));
    // A run archive is not a shard.
    let run = dir.join("run.h5");
    ok(&pdd(&["run", "-o", s(&run)]));
    let o = pdd(&["merge", s(&a1), s(&run), "-o", s(&dir.join("x.h5"))]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a Monte Carlo archive"));
}
