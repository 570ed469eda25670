//! The README describes the program that is built: the output it shows for `make run` is what
//! `pdd run` prints, every command of its synopsis exists and runs, and every option the
//! synopsis names is one the command accepts.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn readme() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).expect("README.md")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The fenced block that starts with the line `first`.
fn block_starting(text: &str, first: &str) -> Vec<String> {
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.iter().position(|l| l.trim() == first).unwrap_or_else(|| panic!("README has no {first:?}"));
    lines[start..].iter().take_while(|l| !l.trim_start().starts_with("```")).map(|l| l.trim_end().to_string()).collect()
}

#[test]
fn the_make_run_output_in_the_readme_is_what_pdd_run_prints() {
    let dir = scratch("readme_run");
    let out = dir.join("reference.h5");
    let o = pdd(&["run", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(|l| l.trim_end().to_string()).collect();
    let shown = block_starting(&readme(), "pddsim run: reference (deployment), solver ida rtol 1e-10");
    // The README's block ends with the archive line `pdd run` writes to stderr.
    let shown: Vec<String> = shown.into_iter().filter(|l| !l.starts_with("wrote ")).collect();
    let trim = |v: &[String]| v.iter().rev().skip_while(|l| l.is_empty()).cloned().collect::<Vec<_>>();
    assert_eq!(trim(&printed), trim(&shown), "the README's make run output is out of date");
}

#[test]
fn every_command_of_the_readme_synopsis_runs_and_accepts_the_options_it_names() {
    let text = readme();
    let synopsis: Vec<String> = block_starting(&text, "```sh")
        .into_iter()
        .skip(1)
        .chain(
            text.lines()
                .skip_while(|l| !l.starts_with("pdd run [CONFIG]"))
                .take_while(|l| !l.starts_with("```"))
                .map(str::to_string),
        )
        .filter(|l| l.starts_with("pdd ") || (l.starts_with(' ') && l.trim_start().starts_with('[')))
        .collect();
    let mut commands = Vec::new();
    let mut current = String::new();
    for line in synopsis.iter().filter(|l| !l.starts_with("pdd --help")) {
        if line.starts_with("pdd ") {
            if !current.is_empty() {
                commands.push(std::mem::take(&mut current));
            }
            current = line.clone();
        } else {
            current.push_str(line);
        }
    }
    commands.push(current);
    commands.sort();
    commands.dedup();
    assert!(commands.len() >= 8, "synopsis commands: {commands:?}");
    for command in &commands {
        let name = command.split_whitespace().nth(1).expect("a subcommand");
        let help = pdd(&[name, "--help"]);
        assert!(help.status.success(), "`pdd {name} --help` fails: the README names a command pdd does not have");
        let help = String::from_utf8_lossy(&help.stdout).into_owned();
        // Its examples are its own: a doc comment that slipped onto the next command would
        // teach one command under the other's name.
        for line in help.lines().filter(|l| l.trim_start().starts_with("Example: pdd ")) {
            let example = line.trim_start().trim_start_matches("Example: pdd ");
            assert!(example.starts_with(name), "`pdd {name} --help` shows another command's example: {line}");
        }
        // Every long option the synopsis shows is one the command documents.
        for option in command.split(|c: char| c.is_whitespace() || c == '[' || c == ']' || c == '|') {
            if let Some(opt) = option.strip_prefix("--") {
                let opt = opt.split('=').next().unwrap_or(opt);
                assert!(help.contains(&format!("--{opt}")), "`pdd {name}` has no option --{opt} (README: {command})");
            }
        }
    }
    // And each runs on the embedded reference device (the cheap form of each).
    let dir = scratch("readme_commands");
    let run = dir.join("run.h5");
    let run_s = run.to_str().unwrap();
    let reference = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/reference.json");
    let reference_s = reference.to_str().unwrap();
    let csv = dir.join("run.csv");
    let bench = dir.join("bench.json");
    let out_dir = |d: &str| dir.join(d).to_str().unwrap().to_string();
    let (plot_dir, report_dir) = (out_dir("plot"), out_dir("report"));
    let (shot, cal_dir) = (out_dir("shot.csv"), out_dir("calibration"));
    let runs: Vec<Vec<&str>> = vec![
        vec!["run", "--rtol", "1e-6", "-o", run_s],
        vec!["check", reference_s],
        vec!["converge", "--tightest", "1e-5"],
        vec!["compare", run_s, run_s],
        vec!["plot", run_s, "-o", &plot_dir],
        vec!["report", run_s, "-o", &report_dir],
        vec!["export", run_s, "--csv", csv.to_str().unwrap()],
        vec!["bench", "--repeats", "1", "--no-flight", "--montecarlo-runs", "8", "-o", bench.to_str().unwrap()],
        vec!["synth", "-o", &shot, "--seed", "3"],
        vec!["calibrate", "--measured", &shot, "--fit", "gas_generator.heat.hc_GG", "-o", &cal_dir],
    ];
    for args in &runs {
        assert!(commands.iter().any(|c| c.split_whitespace().nth(1) == Some(args[0])), "{} not in the README", args[0]);
        let o = pdd(args);
        assert!(o.status.success(), "pdd {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn every_option_of_every_command_is_in_the_readme_synopsis() {
    // Broke: the synopsis lacked run --conditions-from, synth --velocity-rate/--pre-trigger/
    // --digits/--no-conditions and discrepancy --max-effects/--channels.
    let text = readme();
    let mut commands: Vec<String> = Vec::new();
    for line in text.lines().skip_while(|l| !l.starts_with("pdd run [CONFIG]")).take_while(|l| !l.starts_with("```")) {
        if line.starts_with("pdd ") {
            commands.push(line.to_string());
        } else if let Some(last) = commands.last_mut() {
            last.push(' ');
            last.push_str(line.trim());
        }
    }
    let commands: Vec<&String> = commands.iter().filter(|c| !c.starts_with("pdd --help")).collect();
    assert!(commands.len() >= 16, "{commands:?}");
    let words = |c: &str| -> Vec<String> {
        c.split(|ch: char| ch.is_whitespace() || "[]|".contains(ch))
            .map(|w| w.split('=').next().unwrap_or(w).to_string())
            .collect()
    };
    let mut missing = Vec::new();
    for command in &commands {
        let name = command.split_whitespace().nth(1).expect("a subcommand");
        let help = pdd(&[name, "--help"]);
        let help = String::from_utf8_lossy(&help.stdout).into_owned();
        let shown = words(command);
        // clap's option lines: `  -o, --output <OUT>` or `      --set <PATH=VALUE>`.
        for line in help.lines().filter(|l| l.starts_with("  -") || l.starts_with("      --")) {
            let mut names = line.split_whitespace().take(2).map(|w| w.trim_end_matches(',').to_string());
            let first = names.next().unwrap_or_default();
            let long = if first.starts_with("--") { first.clone() } else { names.next().unwrap_or_default() };
            let short = (!first.starts_with("--")).then_some(first);
            if long == "--help" || long == "--version" || !long.starts_with("--") {
                continue;
            }
            if !shown.contains(&long) && !short.as_ref().is_some_and(|s| shown.contains(s)) {
                missing.push(format!("pdd {name} {long}"));
            }
        }
    }
    assert!(missing.is_empty(), "options of `pdd <command> --help` missing from the README synopsis: {missing:?}");
}
