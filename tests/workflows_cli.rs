//! `pdd compare`, `pdd plot` and `pdd report` on real runs of the reference device.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use pddsim::io::archive::ArchiveReader;
use pddsim::io::measured::{Channel, MeasuredRun};
use pddsim::io::run_archive::RunData;
use pddsim::workflows::plot::overview_figure;

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// A tight reference run and a deliberately coarse one, made once for all tests.
fn runs() -> &'static (PathBuf, PathBuf) {
    static RUNS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (reference, coarse) = (dir.join("ref.h5"), dir.join("coarse.h5"));
        let o = pdd(&["run", "--rtol", "1e-10", "-o", reference.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        let o = pdd(&["run", "--rtol", "1e-4", "-o", coarse.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o));
        (reference, coarse)
    })
}

#[test]
fn a_run_compared_with_itself_has_zero_difference() {
    let (reference, _) = runs();
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        reference.to_str().unwrap(),
        "--rtol",
        "0",
        "--atol",
        "0",
        "--event-tol",
        "0",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let channels = v["channels"].as_array().expect("channels");
    assert!(channels.len() >= 10);
    for c in channels {
        assert_eq!(c["max_abs_diff"].as_f64(), Some(0.0), "{c}");
    }
}

#[test]
fn a_coarse_run_is_caught_and_a_loose_tolerance_accepts_it() {
    let (reference, coarse) = runs();
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/overlay");
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--rtol",
        "1e-6",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "the coarse run must fail at rtol 1e-6:\n{}", text(&o));
    assert!(text(&o).contains("FAIL"));
    // One overlay figure per compared channel, as PNG and SVG.
    let png = std::fs::read(out.join("compare_p_gg.png")).expect("compare_p_gg.png written");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out.join("compare_p_gg.svg")).expect("compare_p_gg.svg written");
    assert!(svg_texts(&svg).iter().any(|t| t == "p_gg: reference vs other"), "p_gg overlay title");
    let mut figures: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    figures.sort();
    assert!(figures.len() >= 20 && figures.len().is_multiple_of(2), "{figures:?}");
    for pair in figures.chunks(2) {
        let stem = pair[0].strip_suffix(".png").unwrap_or_else(|| panic!("{pair:?}"));
        assert!(stem.starts_with("compare_") && pair[1] == format!("{stem}.svg"), "{pair:?}");
    }
    // At a loose tolerance only the seal friction still differs: it steps from two rings to
    // one at l2, and a grid point between the two runs' l2 times sees the whole step.
    let o = pdd(&[
        "compare",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--rtol",
        "0.05",
        "--atol",
        "1",
        "--atol",
        "friction_seals=30",
        "--event-tol",
        "1e-3",
    ]);
    assert_eq!(o.status.code(), Some(0), "a 5 % tolerance accepts the coarse run:\n{}", text(&o));
}

#[test]
fn a_faster_solver_output_in_csv_is_compared() {
    let (reference, _) = runs();
    let r = ArchiveReader::open(reference).unwrap();
    let t = r.read_f64_1d("/timeseries/time").unwrap().values;
    let p_gg = r.read_f64_1d("/timeseries/p_gg").unwrap().values;
    // On the reference's own grid, so that interpolation adds nothing to the offset.
    let step = 1;
    let times: Vec<f64> = t.iter().step_by(step).copied().collect();
    // A "faster solver" that is 0.5 % high on the gas-generator pressure.
    let values: Vec<f64> = p_gg.iter().step_by(step).map(|p| p * 1.005).collect();
    let run = MeasuredRun {
        source: "faster.csv".into(),
        meta: Default::default(),
        channels: vec![Channel { name: "p_gg_pa".into(), unit: "Pa".into(), times_s: times, values }],
    };
    let csv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/faster.csv");
    std::fs::write(&csv, run.to_csv().unwrap()).unwrap();
    let o = pdd(&["compare", reference.to_str().unwrap(), csv.to_str().unwrap(), "--rtol", "1e-3", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ch = v["channels"].as_array().unwrap().iter().find(|c| c["name"] == "p_gg").expect("p_gg compared");
    let rel = ch["max_rel_diff"].as_f64().unwrap();
    assert!((rel - 0.005).abs() < 1e-6, "the 0.5 % offset is measured: {rel}");
    let o = pdd(&["compare", reference.to_str().unwrap(), csv.to_str().unwrap(), "--rtol", "1e-2"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

/// The text of every `<text>` element of an SVG document, trimmed, in document order.
fn svg_texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim().to_string()))
        .collect()
}

const PANEL_TITLES: [&str; 6] =
    ["Gas densities", "Pressures", "Temperatures", "Velocities", "Displacements", "Reaction force"];

#[test]
fn plot_draws_the_six_panels_with_the_event_markers() {
    let (reference, coarse) = runs();
    // The figure model: six panels, each with the curves of both runs and the coded events of
    // both: one marker where the two runs agree (within 0.2 % of the time span), one per run,
    // named by its file, where they do not (the coarse run's E4 is 0.1 ms early).
    let loaded = [RunData::load(reference).unwrap(), RunData::load(coarse).unwrap()];
    let fig = overview_figure(&loaded, &[]);
    let titles: Vec<&str> = fig.panels.iter().map(|p| p.title.as_str()).collect();
    assert_eq!(titles, PANEL_TITLES);
    let t_end_ms = loaded[0].time.last().unwrap() * 1e3;
    let mut coded: Vec<(String, f64)> = Vec::new();
    for c in ["E1", "E2", "E3", "E4"] {
        let t = |r: &RunData| r.event_time(c).unwrap_or_else(|| panic!("{c} not in {}", r.label)) * 1e3;
        let (t_ref, t_coarse) = (t(&loaded[0]), t(&loaded[1]));
        if (t_ref - t_coarse).abs() <= 2e-3 * t_end_ms {
            coded.push((c.to_string(), t_ref));
        } else {
            coded.push((format!("{c} (ref.h5)"), t_ref));
            coded.push((format!("{c} (coarse.h5)"), t_coarse));
        }
    }
    coded.sort_by(|a, b| a.1.total_cmp(&b.1));
    assert!(coded.iter().any(|(l, _)| l == "E4 (coarse.h5)"), "{coded:?}");
    for panel in &fig.panels {
        assert!(panel.series.iter().any(|s| s.label.ends_with("(ref.h5)")), "{}", panel.title);
        assert!(panel.series.iter().any(|s| s.label.ends_with("(coarse.h5)")), "{}", panel.title);
        let markers: Vec<(String, f64)> = panel.markers.iter().map(|m| (m.label.clone(), m.at)).collect();
        assert_eq!(markers, coded, "{}", panel.title);
        // Every marker is drawn: E4 falls just past the last sample of the output grid, and the
        // time axis reaches it.
        let shown: Vec<&str> = panel.visible_markers().map(|m| m.label.as_str()).collect();
        assert_eq!(shown, coded.iter().map(|(l, _)| l.as_str()).collect::<Vec<_>>(), "{}", panel.title);
    }

    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/figures");
    let o = pdd(&[
        "plot",
        reference.to_str().unwrap(),
        coarse.to_str().unwrap(),
        "--channel",
        "mdot_orifices",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let listed: Vec<&str> = std::str::from_utf8(&o.stdout).unwrap().lines().collect();
    let expected = ["overview.png", "overview.svg", "channel_mdot_orifices.png", "channel_mdot_orifices.svg"];
    assert_eq!(listed, expected.map(|f| dir.join(f).display().to_string()), "pdd plot lists what it wrote");
    for f in ["overview.png", "channel_mdot_orifices.png"] {
        let png = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{f}");
    }
    // What the SVG shows: every panel title once, and each event code once on every panel.
    let svg = std::fs::read_to_string(dir.join("overview.svg")).unwrap();
    let texts = svg_texts(&svg);
    let count = |s: &str| texts.iter().filter(|t| *t == s).count();
    for title in PANEL_TITLES {
        assert_eq!(count(title), 1, "overview.svg: panel {title}");
    }
    for (label, _) in &coded {
        assert_eq!(count(label), PANEL_TITLES.len(), "overview.svg: marker {label} on every panel");
    }
    assert!(texts.iter().any(|t| t.starts_with("P_burst ")), "overview.svg: burst level");
    let svg = std::fs::read_to_string(dir.join("channel_mdot_orifices.svg")).unwrap();
    assert!(svg_texts(&svg).iter().any(|t| t.starts_with("derived/mdot_orifices: ")), "channel figure title");

    let o = pdd(&["plot", reference.to_str().unwrap(), "--channel", "no_such_channel", "-o", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no_such_channel"));
}

#[test]
fn report_stands_alone_with_its_figure_inline() {
    let (reference, _) = runs();
    let rep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/report");
    let measured = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/measured_example.csv");
    let o = pdd(&[
        "report",
        reference.to_str().unwrap(),
        "--measured",
        measured.to_str().unwrap(),
        "-o",
        rep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    for needle in ["E1 burst disk", "E4 vent complete", "gas_generator.orifices.D_orifice", "sundials", "input_sha256"]
    {
        assert!(html.to_lowercase().contains(&needle.to_lowercase()), "report lacks {needle}");
    }
    // Nothing outside the file: no attribute that loads or links another resource.
    let lower = html.to_lowercase();
    for reference in ["src=", "href=", "<link", "<script", "<img", "url(", "@import"] {
        assert!(!lower.contains(reference), "index.html refers to another resource: {reference}");
    }
    // The figure is inline: one SVG document, the very overview.svg written beside it.
    assert_eq!(html.matches("<svg").count(), 1);
    let (start, end) = (html.find("<svg").unwrap(), html.find("</svg>").unwrap() + "</svg>".len());
    let overview = std::fs::read_to_string(rep.join("overview.svg")).unwrap();
    assert_eq!(&html[start..end], overview.trim_end(), "the inline figure is overview.svg");
    let texts = svg_texts(&html[start..end]);
    for title in PANEL_TITLES {
        assert!(texts.iter().any(|t| t == title), "inline figure lacks panel {title}");
    }
    // The Markdown version links the figure files, which exist.
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    for f in ["overview.svg", "overview.png"] {
        assert!(md.contains(&format!("({f})")), "report.md does not link {f}");
        assert!(rep.join(f).is_file(), "{f} missing beside report.md");
    }
}

#[test]
fn a_misspelled_channel_in_atol_is_an_error_with_a_suggestion() {
    let (reference, _) = runs();
    let r = reference.to_str().unwrap();
    let o = pdd(&["compare", r, r, "--atol", "friction_sealz=5"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let msg = text(&o);
    assert!(msg.contains("--atol friction_sealz=5"), "{msg}");
    assert!(msg.contains("no channel `friction_sealz`"), "{msg}");
    assert!(msg.contains("did you mean `friction_seals`?"), "{msg}");
    assert!(o.stdout.is_empty(), "no comparison is printed: {}", String::from_utf8_lossy(&o.stdout));
    // A measured column name is a channel too.
    let o = pdd(&["compare", r, r, "--atol", "p_gg_pa=5,friction_seals=30"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
}

#[test]
fn negative_tolerances_are_refused_naming_the_option() {
    let (reference, _) = runs();
    let r = reference.to_str().unwrap();
    for (option, value) in [("--rtol", "-1"), ("--event-tol", "-1e-5"), ("--atol", "-2")] {
        let o = pdd(&["compare", r, r, option, value]);
        assert_eq!(o.status.code(), Some(2), "{option} {value}: {}", text(&o));
        let msg = text(&o);
        assert!(msg.contains(&format!("error: {option} {value}: ")), "{option} {value}: {msg}");
        assert!(msg.contains(">= 0"), "{msg}");
        assert!(!msg.contains("unexpected argument"), "{msg}");
    }
}

#[test]
fn compare_help_lists_the_default_tolerance_of_every_unit() {
    let o = pdd(&["compare", "--help"]);
    assert!(o.status.success(), "{}", text(&o));
    let help = String::from_utf8_lossy(&o.stdout);
    for (unit, atol, _) in pddsim::workflows::compare::DEFAULT_ATOL {
        let listed = help.lines().any(|l| {
            let mut words = l.split_whitespace();
            words.next().and_then(|w| w.parse::<f64>().ok()) == Some(atol) && words.next() == Some(unit)
        });
        assert!(listed, "--help lacks the default for {unit}:\n{help}");
    }
}

#[test]
fn export_writes_the_curves_as_a_csv_table_in_si_or_engineering_units() {
    let (reference, _) = runs();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/export");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let r = ArchiveReader::open(reference).unwrap();
    let time = r.read_f64_1d("/timeseries/time").unwrap().values;
    let p_gg = r.read_f64_1d("/timeseries/p_gg").unwrap().values;
    let t_gg = r.read_f64_1d("/timeseries/t_gg").unwrap().values;
    let read = |units: &str| {
        let out = dir.join(format!("{units}.csv"));
        let o = pdd(&["export", reference.to_str().unwrap(), "--csv", out.to_str().unwrap(), "--units", units]);
        assert!(o.status.success(), "{}", text(&o));
        let csv = std::fs::read_to_string(&out).unwrap();
        let mut lines = csv.lines();
        let head: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
        let rows: Vec<Vec<f64>> =
            lines.map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
        (head, rows)
    };
    let (head, rows) = read("si");
    assert_eq!(&head[..3], ["time (s)", "p_gg (Pa)", "p_pl (Pa)"]);
    assert_eq!(rows.len(), time.len());
    for (i, row) in rows.iter().enumerate() {
        assert_eq!((row[0], row[1]), (time[i], p_gg[i]), "row {i}: SI numbers are the archive's, exactly");
    }
    let (head, rows) = read("engineering");
    let col = |h: &str| head.iter().position(|x| x == h).unwrap_or_else(|| panic!("{h} in {head:?}"));
    let (t_ms, p_mpa, t_c) = (col("time (ms)"), col("p_gg (MPa)"), col("t_gg (degC)"));
    col("reaction_force (kN)");
    col("x_pack (mm)");
    for (i, row) in rows.iter().enumerate() {
        assert!((row[t_ms] - time[i] * 1e3).abs() <= 1e-11 * (time[i] * 1e3).abs().max(1.0), "row {i}");
        assert!((row[p_mpa] - p_gg[i] * 1e-6).abs() <= 1e-11 * (p_gg[i] * 1e-6).abs(), "row {i}");
        assert!((row[t_c] - (t_gg[i] - 273.15)).abs() <= 1e-8, "row {i}");
    }
    // Nothing else is left in the folder, and a wrong file is refused saying what it is.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
    let o = pdd(&["export", dir.join("si.csv").to_str().unwrap(), "--csv", dir.join("x.csv").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("not an HDF5 file"), "{}", text(&o));
    assert!(!dir.join("x.csv").exists());
}

/// Every dataset the program writes is named in docs/hdf5-layout.md, in the section of its
/// format.
#[test]
fn the_archive_layout_doc_names_every_dataset_the_program_writes() {
    use pddsim::model::Formulation;
    use pddsim::workflows::converge::{FailedRung, Ladder, Rung};
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/hdf5-layout.md")).unwrap();
    let (run_section, ladder_section) = doc.split_once("# Convergence ladder").expect("a section for each format");
    let documented = |section: &str, name: &str| section.contains(&format!("{name}`"));
    let (reference, _) = runs();
    let r = ArchiveReader::open(reference).unwrap();
    let groups = [
        "/config",
        "/config/parameters",
        "/config/options",
        "/timeseries",
        "/timeseries/steps",
        "/derived",
        "/events",
        "/summary",
        "/solver",
        "/provenance",
    ];
    for group in groups {
        for name in r.list_datasets(group).unwrap() {
            assert!(documented(run_section, &name), "docs/hdf5-layout.md does not name {group}/{name}");
        }
    }
    assert_eq!(r.attr_str("/", "format").unwrap(), "pddsim-archive/1");
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows/ladder");
    std::fs::create_dir_all(&dir).unwrap();
    let rung = |formulation, rtol| Rung {
        formulation,
        rtol,
        values: vec![1.6e-3, 8.9e7],
        steps: 10,
        fn_evals: 20,
        wall_s: 0.1,
    };
    let ladder = Ladder {
        metrics: vec![("E1 burst disk time".into(), "s"), ("p_gg max".into(), "Pa")],
        rungs: vec![rung(Formulation::Ida, 1e-4), rung(Formulation::Ida, 1e-6), rung(Formulation::Cvode, 1e-4)],
        failed: vec![FailedRung { formulation: Formulation::Cvode, rtol: 1e-6, reason: "a reason".into() }],
    };
    let path = ladder.write_archive(&dir.join("ladder.h5")).unwrap();
    let r = ArchiveReader::open(&path).unwrap();
    assert_eq!(r.attr_str("/", "format").unwrap(), "pddsim-converge/1");
    assert!(ladder_section.contains("`pddsim-converge/1`"));
    for name in r.list_datasets("/ladder").unwrap() {
        assert!(documented(ladder_section, &name), "docs/hdf5-layout.md does not name /ladder/{name}");
    }
}

/// A run whose pins never break (it stops at t_max before E2, E3, E4), made once.
fn incomplete_run() -> &'static PathBuf {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows-incomplete");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("pins.h5");
        let o = pdd(&["run", "--set", "mortar.shear_pins.F_pin=1e6N", "--rtol", "1e-6", "-o", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(5), "{}", text(&o));
        path
    })
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("workflows-robust").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn compare_of_an_incomplete_run_fails_saying_so_unless_allowed() {
    // Broke: `pdd compare A B` exited 0 with PASSED when a run never reached E2.
    let (reference, _) = runs();
    let inc = incomplete_run();
    let o = pdd(&["compare", inc.to_str().unwrap(), inc.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(5), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let first = out.lines().next().unwrap_or_default();
    assert!(first.starts_with("WARNING: ") && first.contains("pins.h5 is an INCOMPLETE run"), "{out}");
    assert!(first.contains("E2 shear pins"), "the reason names the missing event: {first}");
    assert_eq!(out.matches("INCOMPLETE").count(), 2, "named once at the top and once at the end:\n{out}");
    assert!(out.trim_end().ends_with("--allow-incomplete judges the curves alone)"), "{out}");
    // Either side: the reference may be the incomplete one, or the other.
    let o = pdd(&["compare", reference.to_str().unwrap(), inc.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(5), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["passed"], false);
    assert_eq!(v["incomplete"][0]["missing_events"][0], "E2 shear pins", "{}", v["incomplete"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("incomplete run"), "{}", text(&o));
    // Allowed: the curves alone decide, and the run is still named.
    let o = pdd(&["compare", inc.to_str().unwrap(), inc.to_str().unwrap(), "--allow-incomplete"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("INCOMPLETE run"), "{}", text(&o));
    // A complete pair is not affected.
    let o = pdd(&["compare", reference.to_str().unwrap(), reference.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(!text(&o).contains("INCOMPLETE"), "{}", text(&o));
    let help = text(&pdd(&["compare", "--help"]));
    assert!(help.contains("--allow-incomplete") && help.contains("exit code 5"), "{help}");
}

#[test]
fn compare_prints_relative_differences_as_fractions_like_rtol() {
    // Broke: the columns were in % while the header and --rtol were fractions.
    let (reference, coarse) = runs();
    let o = pdd(&["compare", reference.to_str().unwrap(), coarse.to_str().unwrap(), "--rtol", "1e-6"]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(!out.contains('%'), "no percent anywhere:\n{out}");
    assert!(out.contains("max rel frac") && out.contains("a fraction like rtol"), "{out}");
    let o = pdd(&["compare", reference.to_str().unwrap(), coarse.to_str().unwrap(), "--rtol", "1e-6", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = v["channels"].as_array().unwrap().iter().find(|c| c["name"] == "p_gg").unwrap();
    let rel = p["max_rel_diff"].as_f64().unwrap();
    let row = out.lines().find(|l| l.starts_with("p_gg ")).unwrap();
    let cells: Vec<&str> = row.split_whitespace().collect();
    // channel, unit, peak, max, rms, max rel, ...: the table shows the JSON fraction.
    let shown: f64 = cells[5].parse().unwrap();
    assert!((shown - rel).abs() <= 1e-3 * rel, "table {shown} vs JSON {rel}");
}

#[test]
fn report_of_an_incomplete_run_warns_at_the_top_and_lists_the_missing_events() {
    // Broke: no warning, and missing_events showed as "(not a scalar)".
    let dir = scratch_dir("report-incomplete");
    let o = pdd(&["report", incomplete_run().to_str().unwrap(), "-o", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("INCOMPLETE RUN"), "{}", text(&o));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let mut lines = md.lines().filter(|l| !l.trim().is_empty());
    assert!(lines.next().unwrap().starts_with("# pddsim report"));
    let warning = lines.next().unwrap();
    assert!(warning.starts_with("> **WARNING: INCOMPLETE RUN"), "{warning}");
    assert!(!md.contains("(not a scalar)"), "{md}");
    let row = md.lines().find(|l| l.starts_with("| missing_events |")).expect("missing_events row");
    assert!(row.contains("E2 shear pins; E3 stroke end, vent start; E4 vent complete"), "{row}");
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    let h1 = html.find("</h1>").unwrap();
    let warn = html.find("WARNING: INCOMPLETE RUN").expect("warning in the HTML");
    assert!(warn > h1 && warn < html.find("<h2>").unwrap(), "the warning comes before the first section");
    // A complete run has no warning and says "none".
    let (reference, _) = runs();
    let dir = scratch_dir("report-complete");
    let o = pdd(&["report", reference.to_str().unwrap(), "-o", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(!md.contains("WARNING"));
    assert!(md.lines().any(|l| l.starts_with("| missing_events | none |")), "{md}");
}

#[test]
fn converge_keeps_the_finished_rungs_and_names_the_failing_rtol() {
    // Broke: one failing rung discarded the whole ladder without naming its rtol, and
    // --tightest 1e-16 skipped 1e-13 to 1e-15.
    let dir = scratch_dir("converge-fail");
    let out = dir.join("ladder.h5");
    let o = pdd(&["converge", "--tightest", "1e-16", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.starts_with("FAILED rung: ida rtol 1e-16: "), "{table}");
    assert!(table.contains("TOO_MUCH_ACC"), "the reason: {table}");
    assert!(table.contains("IDA and CVODE agree at their tightest rungs"), "the finished rungs are kept: {table}");
    for rtol in ["1e-13", "1e-14", "1e-15"] {
        assert!(table.contains(&format!("ida   rtol {rtol:>7}")), "rung {rtol} missing:\n{table}");
    }
    assert!(String::from_utf8_lossy(&o.stderr).contains("error: FAILED rung: ida rtol 1e-16"), "{}", text(&o));
    let r = ArchiveReader::open(&out).expect("the finished rungs are written");
    let rtol = r.read_f64_1d("/ladder/rtol").unwrap().values;
    assert!(rtol.contains(&1e-12) && rtol.contains(&1e-15) && !rtol.contains(&1e-16), "{rtol:?}");
    assert_eq!(r.read_f64_1d("/ladder/failed_rtol").unwrap().values, [1e-16, 1e-16]);
    assert_eq!(r.read_str_1d("/ladder/failed_solver").unwrap(), ["ida", "cvode"]);
    let o = pdd(&["converge", "--tightest", "1e-16", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["failed_rungs"][0]["rtol"], 1e-16);
    assert!(v["rungs"].as_array().unwrap().len() >= 24);
}

#[test]
fn the_ladder_has_every_decade_down_to_the_tightest() {
    use pddsim::workflows::converge::{ladder_rungs, DEFAULT_RUNGS};
    assert_eq!(ladder_rungs(1e-12), DEFAULT_RUNGS, "the default ladder, with the literals' values");
    assert_eq!(ladder_rungs(1e-16).len(), 13);
    assert_eq!(ladder_rungs(1e-16)[9..], [1e-13, 1e-14, 1e-15, 1e-16]);
    assert_eq!(ladder_rungs(3e-9), [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 3e-9]);
    assert_eq!(ladder_rungs(1e-4), [1e-4]);
}

#[test]
fn plot_without_output_says_where_the_figures_went_and_cleans_a_killed_plot() {
    // Broke: `pdd plot RUN` made out/plots silently; a killed plot left a tmp png for good.
    let (reference, _) = runs();
    let dir = scratch_dir("plot-default");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).current_dir(&dir).output().expect("pdd runs")
    };
    // The temporary of a process that no longer runs, as a kill -9 leaves it.
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    std::fs::create_dir_all(dir.join("out/plots")).unwrap();
    let stale = dir.join(format!("out/plots/overview.png.tmp-{dead}.png"));
    std::fs::write(&stale, b"half a png").unwrap();
    let o = run(&["plot", reference.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.lines().collect::<Vec<_>>(), ["out/plots/overview.png", "out/plots/overview.svg"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("wrote 2 files to out/plots (the default folder"), "{stderr}");
    assert!(!stale.exists(), "the killed plot's temporary file is removed");
    assert_eq!(std::fs::read_dir(dir.join("out/plots")).unwrap().count(), 2);
    let help = text(&run(&["plot", "--help"]));
    assert!(help.contains("[default: out/plots]"), "{help}");
}

#[test]
fn every_writing_command_names_a_file_in_the_way_or_a_missing_folder() {
    // Broke: `run -o a_file/x.h5` said the folder did not exist; export gave a raw OS error;
    // converge ran the whole ladder before HDF5 refused the path.
    let (reference, _) = runs();
    let dir = scratch_dir("paths");
    let file = dir.join("a_file");
    std::fs::write(&file, "not a folder").unwrap();
    let r = reference.to_str().unwrap();
    let in_file = |name: &str| file.join(name).to_str().unwrap().to_string();
    let missing = |name: &str| dir.join("missing").join(name).to_str().unwrap().to_string();
    let cases: Vec<Vec<String>> = vec![
        vec!["run".into(), "-o".into(), in_file("x.h5")],
        vec!["converge".into(), "-o".into(), in_file("x.h5")],
        vec!["export".into(), r.into(), "--csv".into(), in_file("x.csv")],
        vec!["plot".into(), r.into(), "-o".into(), in_file("figs")],
        vec!["report".into(), r.into(), "-o".into(), in_file("report")],
        vec!["compare".into(), r.into(), r.into(), "-o".into(), in_file("overlay")],
    ];
    for args in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = pdd(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let msg = String::from_utf8_lossy(&o.stderr);
        assert!(msg.contains(&format!("{} is a file, not a folder", file.display())), "{args:?}: {msg}");
        assert!(!msg.contains("os error") && !msg.contains("HDF5"), "{args:?}: {msg}");
        assert!(o.stdout.is_empty(), "{args:?}: refused before any work");
    }
    for args in [
        vec!["run".to_string(), "-o".into(), missing("x.h5")],
        vec!["converge".to_string(), "-o".into(), missing("x.h5")],
        vec!["export".to_string(), r.into(), "--csv".into(), missing("x.csv")],
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = pdd(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let msg = String::from_utf8_lossy(&o.stderr);
        assert!(msg.contains(&format!("the folder {} does not exist", dir.join("missing").display())), "{msg}");
        assert!(!msg.contains("os error") && !msg.contains("HDF5"), "{args:?}: {msg}");
    }
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "nothing was written");
}

#[test]
fn a_measured_format_export_is_read_back_by_compare() {
    // Broke: the only CSV export was a table that pdd compare refused as measured data.
    let (reference, coarse) = runs();
    let dir = scratch_dir("export-measured");
    let csv = dir.join("ref.csv");
    let o = pdd(&["export", reference.to_str().unwrap(), "--csv", csv.to_str().unwrap(), "--format", "measured"]);
    assert!(o.status.success(), "{}", text(&o));
    let m = pddsim::io::measured::read(&csv).expect("the measured-data reader reads the export");
    assert_eq!(m.test_kind().map(|k| k.name()), Some("deployment"));
    let names: Vec<&str> = m.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, pddsim::io::measured::CHANNELS.map(|c| c.name), "every channel the format knows");
    // The round trip: the run against its own export is exact on the reference grid.
    let o =
        pdd(&["compare", reference.to_str().unwrap(), csv.to_str().unwrap(), "--json", "--rtol", "0", "--atol", "0"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["other_kind"], "measured");
    assert_eq!(v["channels"].as_array().unwrap().len(), 8);
    for c in v["channels"].as_array().unwrap() {
        assert_eq!(c["max_abs_diff"].as_f64(), Some(0.0), "{c}");
    }
    // And it finds what a measured CSV of another run would: the coarse run differs.
    let coarse_csv = dir.join("coarse.csv");
    let o = pdd(&["export", coarse.to_str().unwrap(), "--csv", coarse_csv.to_str().unwrap(), "--format", "measured"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = pdd(&["compare", reference.to_str().unwrap(), coarse_csv.to_str().unwrap(), "--rtol", "1e-6"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    // The spreadsheet table is refused as measured data with a pointer to the format that works.
    let table = dir.join("table.csv");
    assert!(pdd(&["export", reference.to_str().unwrap(), "--csv", table.to_str().unwrap()]).status.success());
    let o = pdd(&["compare", reference.to_str().unwrap(), table.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--format measured"), "{}", text(&o));
    let o = pdd(&[
        "export",
        reference.to_str().unwrap(),
        "--csv",
        table.to_str().unwrap(),
        "--format",
        "measured",
        "--units",
        "engineering",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn h5diff_finds_two_archives_of_one_run_comparable_and_equal_but_for_their_command_lines() {
    // Broke: h5diff said "Some objects are not comparable" because /summary/missing_events was
    // an empty dataset.
    let (reference, _) = runs();
    let dir = scratch_dir("h5diff");
    let copy = dir.join("copy.h5");
    std::fs::copy(reference, &copy).unwrap();
    let h5diff = |a: &Path, b: &Path, extra: &[&str]| {
        Command::new("h5diff").args(extra).arg(a).arg(b).output().expect("h5diff (hdf5-tools) runs")
    };
    let o = h5diff(reference, &copy, &[]);
    assert_eq!(o.status.code(), Some(0), "a file and its copy: {}", text(&o));
    assert!(!text(&o).contains("not comparable"), "{}", text(&o));
    // A second run of the same input: only the command line (another -o) differs among the
    // datasets; the creation time is an attribute.
    let again = dir.join("again.h5");
    let o = pdd(&["run", "--rtol", "1e-10", "-o", again.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    for group in ["/config", "/timeseries", "/derived", "/events", "/summary", "/solver"] {
        let o = Command::new("h5diff").arg(reference).arg(&again).args([group, group]).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{group}: {}", text(&o));
        assert!(!text(&o).contains("not comparable"), "{group}: {}", text(&o));
    }
    let o = h5diff(reference, &again, &["--exclude-path", "/provenance/command_line"]);
    let lines: Vec<String> = text(&o)
        .lines()
        .filter(|l| l.starts_with("attribute:") || l.starts_with("dataset:"))
        .map(str::to_string)
        .collect();
    assert!(!lines.is_empty() && lines.iter().all(|l| l.contains("created_utc")), "{}", text(&o));
    // The incomplete run's list reads back.
    let r = ArchiveReader::open(incomplete_run()).unwrap();
    assert_eq!(
        r.read_scalar_str("/summary/missing_events").unwrap(),
        "E2 shear pins; E3 stroke end, vent start; E4 vent complete"
    );
    let run = RunData::load(incomplete_run()).unwrap();
    let status = run.status.expect("the status is read");
    assert!(!status.complete);
    assert_eq!(status.missing_events, ["E2 shear pins", "E3 stroke end, vent start", "E4 vent complete"]);
}

#[test]
fn a_report_of_a_run_against_its_own_export_shows_no_difference_in_the_peaks() {
    // Broke: a measured pressure with a standard error was printed in Pa times 1e6 under an
    // MPa heading, and the mount load's peak was a parabola's vertex across the pin-break
    // step, 6.4 % above the largest sample.
    let (reference, _) = runs();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-own-export");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("own.csv");
    let o = pdd(&["export", reference.to_str().unwrap(), "--format", "measured", "--csv", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.join("report");
    let o = pdd(&["report", reference.to_str().unwrap(), "--measured", csv.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for quantity in ["GG peak pressure", "Plenum peak pressure", "Maximum mount load", "Ejection velocity"] {
        let row = md.lines().find(|l| l.starts_with(&format!("| {quantity}"))).unwrap_or_else(|| panic!("{quantity}: {md}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // | quantity | unit | simulated | measured | difference | how |
        assert_eq!(cells[5], "+0.00 %", "{row}");
        let measured = cells[4].split(" ± ").next().unwrap();
        assert_eq!(cells[3], measured, "the same number in the same unit: {row}");
    }
}
