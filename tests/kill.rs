//! A real `kill -9` in the middle of every command that writes a file: no partial file may
//! appear under a final name (a file there is whole: an archive that reads, a CSV whose last
//! line is complete, a figure or page that ends as its format ends), and the temporary files a
//! killed command leaves are removed by the next run of the same command.
//!
//! The kill lands at a fraction of the command's measured duration; the commands are made slow
//! on purpose (a fine output grid, many figures, a long ladder). A command that finishes before
//! the kill proves nothing, so each test tries several fractions and fails if no kill landed.

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use pddsim::io::run_archive::RunData;

fn pdd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pdd"));
    c.args(args).stdout(Stdio::null()).stderr(Stdio::null());
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("kill").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A run archive on a fine grid (about 50 MB), so that reading and drawing it takes a while.
fn big_archive() -> &'static PathBuf {
    static BIG: OnceLock<PathBuf> = OnceLock::new();
    BIG.get_or_init(|| {
        let path = scratch("big").join("big.h5");
        let status = pdd(&["run", "--dt", "2e-7", "-o", path.to_str().unwrap()]).status().unwrap();
        assert!(status.success(), "the fine-grid run failed: {status}");
        path
    })
}

/// Names of the files in `dir` that are temporary (`NAME.tmp-PID...`).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(".tmp-"))
                .collect()
        })
        .unwrap_or_default()
}

/// Files under their final names in `dir`, with their contents checked by `whole`.
fn final_files_are_whole(dir: &Path, whole: &dyn Fn(&Path) -> Result<(), String>) -> Result<usize, String> {
    let mut n = 0;
    for entry in std::fs::read_dir(dir).map_err(|e| e.to_string())?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.contains(".tmp-") {
            continue;
        }
        whole(&entry.path()).map_err(|e| format!("{name}: {e}"))?;
        n += 1;
    }
    Ok(n)
}

fn spawn(args: &[&str]) -> Child {
    pdd(args).spawn().expect("pdd starts")
}

/// Runs the command to the end once and returns how long it took.
fn duration_of(args: &[&str]) -> Duration {
    let started = Instant::now();
    let status = pdd(args).status().unwrap();
    assert!(status.success(), "{args:?} failed uninterrupted: {status}");
    started.elapsed()
}

/// What the kill tests check about one command.
struct KillCase<'a> {
    /// Arguments of the command; it writes into `out_dir`.
    args: Vec<String>,
    out_dir: &'a Path,
    /// Whether a file found under a final name is complete.
    whole: &'a dyn Fn(&Path) -> Result<(), String>,
}

/// Kills the command at several fractions of its duration. Each time, every file under a final
/// name must be whole; at least one kill must land before the command exits; and after a kill
/// that left temporary files, the next uninterrupted run must remove them.
fn kill_mid_write(case: &KillCase<'_>) {
    let args: Vec<&str> = case.args.iter().map(String::as_str).collect();
    let clean = || {
        let _ = std::fs::remove_dir_all(case.out_dir);
        std::fs::create_dir_all(case.out_dir).unwrap();
    };
    clean();
    let full = duration_of(&args);
    let mut landed = 0;
    let mut debris_cleaned = false;
    for fraction in [0.5, 0.8, 0.3, 0.9, 0.65, 0.15, 0.95] {
        clean();
        let mut child = spawn(&args);
        std::thread::sleep(full.mul_f64(fraction));
        // SIGKILL: nothing in the process runs after it, no destructor, no cleanup.
        let _ = child.kill();
        let status = child.wait().unwrap();
        if status.signal() != Some(9) {
            // It finished before the kill; its files must be whole all the same.
            final_files_are_whole(case.out_dir, case.whole).unwrap();
            continue;
        }
        landed += 1;
        if let Err(e) = final_files_are_whole(case.out_dir, case.whole) {
            panic!("kill -9 at {:.0} % of {full:?} left a partial file under a final name: {e}", fraction * 100.0);
        }
        let debris = temporaries(case.out_dir);
        if !debris.is_empty() && !debris_cleaned {
            let status = pdd(&args).status().unwrap();
            assert!(status.success(), "{args:?} after a kill: {status}");
            let left = temporaries(case.out_dir);
            assert!(left.is_empty(), "the next run left the killed run's temporaries {left:?} (were {debris:?})");
            debris_cleaned = true;
        }
        if landed >= 2 && debris_cleaned {
            break;
        }
    }
    assert!(landed > 0, "{args:?}: every kill came after the command had finished ({full:?}); make it slower");
    if !debris_cleaned {
        eprintln!("note: {args:?}: no kill landed while a temporary file existed; the cleaning was not exercised");
    }
}

fn archive_is_whole(p: &Path) -> Result<(), String> {
    RunData::load(p).map(|_| ()).map_err(|e| e.to_string())
}

fn ends_with(p: &Path, tail: &[u8]) -> Result<(), String> {
    let bytes = std::fs::read(p).map_err(|e| e.to_string())?;
    if bytes.ends_with(tail) {
        Ok(())
    } else {
        Err(format!("{} bytes, not ending in {:?}", bytes.len(), String::from_utf8_lossy(tail)))
    }
}

/// PNG ends with its IEND chunk, SVG with its closing tag, HTML and Markdown with a line end.
fn figure_or_page_is_whole(p: &Path) -> Result<(), String> {
    match p.extension().and_then(|e| e.to_str()) {
        Some("png") => ends_with(p, b"IEND\xae\x42\x60\x82"),
        Some("svg") => ends_with(p, b"</svg>\n").or_else(|_| ends_with(p, b"</svg>")),
        Some("html") => ends_with(p, b"</html>\n"),
        Some("md") => ends_with(p, b"\n"),
        other => Err(format!("unexpected file kind {other:?}")),
    }
}

#[test]
fn kill_9_during_run_leaves_no_partial_archive() {
    let dir = scratch("run");
    let out = dir.join("out");
    let archive = out.join("run.h5");
    kill_mid_write(&KillCase {
        args: ["run", "--dt", "1e-7", "-o", archive.to_str().unwrap()].map(String::from).to_vec(),
        out_dir: &out,
        whole: &archive_is_whole,
    });
}

#[test]
fn kill_9_during_export_leaves_no_partial_csv() {
    let big = big_archive();
    let out = scratch("export").join("out");
    let csv = out.join("big.csv");
    let whole = |p: &Path| -> Result<(), String> {
        let text = std::fs::read_to_string(p).map_err(|e| e.to_string())?;
        let rows = text.lines().count();
        let expected = RunData::load(big).map_err(|e| e.to_string())?.time.len() + 1;
        if rows == expected && text.ends_with('\n') {
            Ok(())
        } else {
            Err(format!("{rows} lines, expected {expected}"))
        }
    };
    kill_mid_write(&KillCase {
        args: ["export", big.to_str().unwrap(), "--csv", csv.to_str().unwrap()].map(String::from).to_vec(),
        out_dir: &out,
        whole: &whole,
    });
}

#[test]
fn kill_9_during_plot_leaves_no_partial_figure() {
    let big = big_archive();
    let out = scratch("plot").join("out");
    let mut args: Vec<String> = ["plot", big.to_str().unwrap(), "-o", out.to_str().unwrap()].map(String::from).to_vec();
    for channel in ["p_gg", "p_pl", "t_gg", "t_pl", "x_pack", "v_pack"] {
        args.extend(["--channel".to_string(), channel.to_string()]);
    }
    kill_mid_write(&KillCase { args, out_dir: &out, whole: &figure_or_page_is_whole });
}

#[test]
fn kill_9_during_report_leaves_no_partial_page_or_figure() {
    let big = big_archive();
    let out = scratch("report").join("out");
    kill_mid_write(&KillCase {
        args: ["report", big.to_str().unwrap(), "-o", out.to_str().unwrap()].map(String::from).to_vec(),
        out_dir: &out,
        whole: &figure_or_page_is_whole,
    });
}

#[test]
fn kill_9_during_converge_leaves_no_partial_ladder() {
    let out = scratch("converge").join("out");
    let ladder = out.join("ladder.h5");
    let whole = |p: &Path| -> Result<(), String> {
        let r = pddsim::io::archive::ArchiveReader::open(p).map_err(|e| e.to_string())?;
        r.read_f64_1d("/ladder/rtol").map(|_| ()).map_err(|e| e.to_string())
    };
    kill_mid_write(&KillCase {
        args: ["converge", "--tightest", "1e-13", "-o", ladder.to_str().unwrap()].map(String::from).to_vec(),
        out_dir: &out,
        whole: &whole,
    });
}
