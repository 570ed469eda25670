//! Ctrl-C in a long command: a real SIGINT in the middle of `pdd montecarlo`, `pdd sweep` and
//! `pdd discrepancy`. The first stops the work cleanly: exit code 130, a line on stderr that
//! says what had finished, and no half-written file (an interrupted Monte Carlo keeps its
//! finished runs in an archive marked incomplete, which `pdd compare` and `pdd merge` refuse
//! to take for the campaign). A second SIGINT ends the command at once. With stderr not a
//! terminal, batches print plain progress lines instead of the bar.
//!
//! No test waits a fixed time: each SIGINT is sent once the command has printed a progress
//! line (`PDD_PROGRESS_INTERVAL_S=0`: one after every run), so it lands in the middle of the
//! work, and the commands are far longer than it takes to stop them.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::thread::JoinHandle;

use pddsim::io::archive::ArchiveReader;

const DISPERSION: &str = "data/montecarlo/reference-dispersion.json";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("interrupt").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn pdd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pdd"));
    c.current_dir(root()).args(args).env("PDD_PROGRESS_INTERVAL_S", "0");
    c
}

/// A running command whose stderr lines arrive on a channel as they are printed, and are
/// all returned by the reader thread at the end.
struct Running {
    child: Child,
    lines: Receiver<String>,
    reader: JoinHandle<String>,
}

fn start(args: &[&str]) -> Running {
    let mut child = pdd(args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("pdd starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, lines) = channel();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            all.push_str(&line);
            all.push('\n');
            let _ = tx.send(line);
        }
        all
    });
    Running { child, lines, reader }
}

impl Running {
    /// Blocks until a stderr line satisfies `seen` (panics if the command ends first).
    fn wait_for(&self, what: &str, seen: impl Fn(&str) -> bool) {
        for line in self.lines.iter() {
            if seen(&line) {
                return;
            }
        }
        panic!("the command ended before it printed {what}");
    }

    fn sigint(&self) {
        let status = Command::new("kill").args(["-INT", &self.child.id().to_string()]).status().unwrap();
        assert!(status.success(), "kill -INT failed");
    }

    /// The exit code and everything it printed on stderr.
    fn finish(mut self) -> (Option<i32>, String) {
        let status = self.child.wait().unwrap();
        (status.code(), self.reader.join().unwrap())
    }
}

fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect()
}

/// `LABEL: K/N runs, T s, R runs/s, ...` of a batch.
fn progress_count(line: &str, label: &str) -> Option<(usize, usize)> {
    let rest = line.strip_prefix(label)?.strip_prefix(": ")?;
    let (count, tail) = rest.split_once(" runs, ")?;
    let (k, n) = count.split_once('/')?;
    tail.contains(" runs/s, ").then_some(())?;
    Some((k.parse().ok()?, n.parse().ok()?))
}

#[test]
fn sigint_stops_a_campaign_and_keeps_its_finished_runs_in_an_archive_marked_incomplete() {
    let dir = scratch("montecarlo");
    let out = dir.join("mc.h5");
    let n = 100_000;
    let run = start(&["montecarlo", "--dispersion", DISPERSION, "--n", &n.to_string(), "--seed", "1", "-o", s(&out)]);
    run.wait_for("a progress line", |l| progress_count(l, "montecarlo 1/1").is_some());
    run.sigint();
    let (code, err) = run.finish();
    assert_eq!(code, Some(130), "{err}");
    // The line says how many had finished and where they are.
    let line = err.lines().find(|l| l.starts_with("pdd montecarlo: interrupted: ")).unwrap_or_else(|| panic!("{err}"));
    let k: usize = line["pdd montecarlo: interrupted: ".len()..].split(' ').next().unwrap().parse().unwrap();
    assert!(line.contains(&format!("of the {n} runs of shard 1/1 had finished")), "{line}");
    assert!(line.contains("marked incomplete"), "{line}");
    assert!(k > 0 && k < n, "{line}");
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));

    // The archive holds the k runs, says it is incomplete, and is read as such.
    let a = ArchiveReader::open(&out).unwrap();
    assert_eq!(a.read_i64_1d("/runs/index").unwrap().len(), k);
    assert_eq!(a.read_scalar_i64("/campaign/runs").unwrap(), n as i64);
    let why = a.attr_str("/", "incomplete").unwrap();
    assert!(why.contains(&format!("{k} of the {n} runs")), "{why}");
    drop(a);
    let compare = pdd(&["compare", s(&out), s(&out)]).output().unwrap();
    let msg = String::from_utf8_lossy(&compare.stderr);
    assert_eq!(compare.status.code(), Some(5), "{msg}");
    assert!(msg.contains("is an incomplete Monte Carlo archive") && msg.contains("--allow-incomplete"), "{msg}");
    let allowed = pdd(&["compare", s(&out), s(&out), "--allow-incomplete"]).output().unwrap();
    assert_eq!(allowed.status.code(), Some(0), "{}", String::from_utf8_lossy(&allowed.stderr));
    let merged = dir.join("merged.h5");
    let merge = pdd(&["merge", s(&out), "-o", s(&merged)]).output().unwrap();
    let msg = String::from_utf8_lossy(&merge.stderr);
    assert_eq!(merge.status.code(), Some(2), "{msg}");
    assert!(msg.contains("an incomplete archive") && msg.contains("run the shard again"), "{msg}");
    assert!(!merged.exists());
    let report = pdd(&["report", s(&out), "-o", s(&dir.join("report"))]).output().unwrap();
    assert!(report.status.success());
    assert!(String::from_utf8_lossy(&report.stderr).contains("INCOMPLETE"));
    let page = std::fs::read_to_string(dir.join("report/report.md")).unwrap();
    assert!(page.contains("the campaign is INCOMPLETE"), "{page}");
}

/// Whether a thread of `pid` is blocked in write(2) on its stderr (fd 2).
fn blocked_writing_stderr(pid: u32) -> bool {
    #[cfg(target_arch = "x86_64")]
    const WRITE: &str = "1";
    #[cfg(target_arch = "aarch64")]
    const WRITE: &str = "64";
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return false };
    tasks.flatten().any(|t| {
        std::fs::read_to_string(t.path().join("syscall"))
            .is_ok_and(|s| s.split(' ').take(2).eq([WRITE, "0x2"].into_iter().map(String::from)))
    })
}

/// Whether a SIGINT is still waiting to be delivered to `pid`.
fn sigint_pending(pid: u32) -> bool {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status.lines().filter(|l| l.starts_with("SigPnd:") || l.starts_with("ShdPnd:")).any(|l| {
        let mask = u64::from_str_radix(l.split_whitespace().nth(1).unwrap_or("0"), 16).unwrap_or(0);
        mask & (1 << (2 - 1)) != 0
    })
}

#[test]
fn a_second_sigint_ends_the_command_at_once_writing_nothing() {
    let dir = scratch("twice");
    let out = dir.join("mc.h5");
    // Nobody reads its stderr: once the pipe is full, the worker printing a progress line
    // blocks, and the campaign cannot finish its stop until stderr is read. Only the second
    // SIGINT can end it then.
    let mut child = pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", "1000000", "--seed", "2", "-o", s(&out)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    // Seen blocked at three polls in a row: a write caught in passing is not a full pipe.
    let mut blocked = 0;
    while blocked < 3 {
        assert!(child.try_wait().unwrap().is_none(), "the campaign ended before its stderr filled");
        std::thread::sleep(std::time::Duration::from_millis(20));
        blocked = if blocked_writing_stderr(pid) { blocked + 1 } else { 0 };
    }
    let kill = |sig: &str| assert!(Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success());
    kill("-INT");
    // Two SIGINTs pending at once would be one: the second goes once the first is delivered.
    while sigint_pending(pid) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    kill("-INT");
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status}");
    assert!(
        !err.contains("pdd montecarlo: interrupted"),
        "the second SIGINT let the stop finish:\n{}",
        &err[err.len().saturating_sub(500)..]
    );
    assert!(!out.exists(), "{} written", out.display());
}

#[test]
fn sigint_stops_a_sweep_and_writes_nothing() {
    let dir = scratch("sweep");
    let out = dir.join("sweep.h5");
    let figures = dir.join("figures");
    let n = 20_000;
    let vary = format!("mortar.pack.m_pack=2kg:4kg:{n}");
    let run = start(&["sweep", "--vary", &vary, "-o", s(&out), "--plot", s(&figures)]);
    run.wait_for("a progress line", |l| progress_count(l, "sweep").is_some());
    run.sigint();
    let (code, err) = run.finish();
    assert_eq!(code, Some(130), "{err}");
    let line = err.lines().find(|l| l.starts_with("pdd sweep: interrupted: ")).unwrap_or_else(|| panic!("{err}"));
    assert!(line.contains(&format!("of {n} runs had finished; nothing written")), "{line}");
    assert!(!out.exists() && !figures.exists(), "files written");
    assert!(temporaries(&dir).is_empty());
}

#[test]
fn sigint_stops_a_discrepancy_fit_and_writes_nothing() {
    let dir = scratch("discrepancy");
    let shot = dir.join("shot.csv");
    let synth = pdd(&["synth", "-o", s(&shot), "--set", "gas_generator.heat.hc_GG=900"]).output().unwrap();
    assert!(synth.status.success(), "{}", String::from_utf8_lossy(&synth.stderr));
    let out = dir.join("gap");
    let run = start(&["discrepancy", "--measured", s(&shot), "-o", s(&out)]);
    run.wait_for("the baseline's line", |l| l.starts_with("baseline: "));
    run.sigint();
    let (code, err) = run.finish();
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("pdd discrepancy: interrupted during the baseline's fit; nothing was written"), "{err}");
    assert!(!err.contains("fit failed"), "{err}");
    assert!(!out.exists(), "{} created", out.display());
}

#[test]
fn with_stderr_not_a_terminal_a_batch_prints_plain_progress_lines_and_a_last_one() {
    let out = pdd(&["montecarlo", "--dispersion", DISPERSION, "--n", "40", "--seed", "3"]).output().unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("montecarlo 1/1: ")).collect();
    // A line after a run (the worker that finds another printing does not wait to print),
    // counting up, then the last line.
    let (last, periodic) = lines.split_last().unwrap_or_else(|| panic!("no progress line: {err}"));
    assert!(!periodic.is_empty(), "{err}");
    let mut before = 0;
    for l in periodic {
        let (k, n) = progress_count(l, "montecarlo 1/1").unwrap_or_else(|| panic!("{l}"));
        assert!(n == 40 && k > before && k < 40 && l.ends_with(" s left"), "{l}");
        before = k;
    }
    assert!(last.starts_with("montecarlo 1/1: 40/40 runs, ") && last.ends_with(" runs/s, done"), "{last}");
    // No control characters of a bar in a log.
    assert!(!err.contains('\r') && !err.contains('\u{1b}'), "{err:?}");
}
