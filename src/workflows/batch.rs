//! Independent runs on every core: the runner that sweeps and scenarios (and any workflow
//! that needs many separate firings) call.
//!
//! Each run is a device and the options to run it with. They run in parallel on rayon's
//! pool, each on its own (a run shares nothing with another), and the results come back in the
//! order of the runs. A run that fails is a result, never an abort of the batch: the solver's
//! error, or a panic caught and turned into its message, stands in its place; a run cut short
//! (end time, wall-clock limit) is an ordinary [`RunResult`] whose outcome says so.
//!
//! A batch takes a [`Cancel`] token: once it is set no new run starts, a run in flight is
//! abandoned (its result is dropped, as it may have been cut short), and the batch returns the
//! runs that had finished as [`Interrupted`].
//!
//! Progress goes to stderr: a bar when stderr is a terminal; otherwise (a SLURM log, nohup, a
//! pipe) a plain line every [`PROGRESS_INTERVAL_S`] seconds (the environment variable
//! `PDD_PROGRESS_INTERVAL_S` sets another interval; 0 prints one after every run) and a last
//! line when the batch ends, if it printed any:
//!
//! ```text
//! montecarlo 1/1: 1200/10000 runs, 12.3 s, 97 runs/s, about 90 s left
//! montecarlo 1/1: 10000/10000 runs, 103.1 s, 97 runs/s, done
//! ```

use std::io::IsTerminal as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::cancel::Cancel;
use crate::config::Device;
use crate::model::simulate::{RunResult, SimError};
use crate::model::{simulate, Formulation, RunOptions};

/// Seconds between two progress lines when stderr is not a terminal.
pub const PROGRESS_INTERVAL_S: f64 = 5.0;

/// The environment variable that sets the interval of the plain progress lines, s (tests set
/// it to 0 to see a line after every run).
pub const PROGRESS_INTERVAL_ENV: &str = "PDD_PROGRESS_INTERVAL_S";

/// One run of a batch.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub device: Device,
    pub options: RunOptions,
}

/// Why a run of a batch has no result.
#[derive(Debug, Clone, PartialEq)]
pub enum RunFailure {
    /// The model or the solver refused or failed (as `pdd run` would report it).
    Simulation(SimError),
    /// The run panicked: a defect, kept as its message so that the other runs go on.
    Panic(String),
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunFailure::Simulation(e) => write!(f, "the run failed: {e}"),
            RunFailure::Panic(m) => write!(f, "the run panicked: {m}"),
        }
    }
}

impl std::error::Error for RunFailure {}

/// What a run of a batch gives: its result (complete or not, as its outcome says) or why there
/// is none.
pub type BatchResult = Result<RunResult, RunFailure>;

/// The options `pdd run` uses for a device when no option is given: IDA at the file's
/// `numerics.rtol` and `numerics.atol`, to E4, metrics only (no curves recorded). A batch run
/// with them gives the same numbers, to the bit, as `pdd run` of that device.
pub fn default_options(device: &Device) -> RunOptions {
    let mut options = RunOptions::new(Formulation::Ida, device.numerics.rtol);
    options.atol_scale = device.numerics.atol;
    options.record = false;
    options
}

/// A batch whose [`Cancel`] token was set: the results of the runs that finished, in the
/// order of the runs (None: not started, or abandoned in flight).
#[derive(Debug)]
pub struct Interrupted<T> {
    pub results: Vec<Option<T>>,
}

impl<T> Interrupted<T> {
    /// Runs that finished.
    pub fn finished(&self) -> usize {
        self.results.iter().filter(|r| r.is_some()).count()
    }

    /// Runs the batch had.
    pub fn total(&self) -> usize {
        self.results.len()
    }

    /// The counts alone, for work that keeps nothing of an interrupted batch.
    pub fn stopped(&self) -> Stopped {
        Stopped { finished: self.finished(), total: self.total() }
    }
}

/// Work stopped by its [`Cancel`] token: how many of its runs had finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped {
    pub finished: usize,
    pub total: usize,
}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted: {} of {} runs had finished", self.finished, self.total)
    }
}

impl std::error::Error for Stopped {}

/// What a batch gives: every result, in order, or the finished ones of an interrupted batch.
pub type Batch<T> = Result<Vec<T>, Interrupted<T>>;

/// Runs every run of `runs` on every core; the results in their order. `label` names the batch
/// in its progress (e.g. "sweep"). The token stops it ([`Interrupted`]); each run's options
/// are given the token too, so that a long run stops between two steps.
pub fn run_batch(runs: &[RunSpec], label: &str, cancel: &Cancel) -> Batch<BatchResult> {
    run_indexed(runs.len(), label, cancel, |i| {
        let mut options = runs[i].options.clone();
        options.cancel = Some(cancel.clone());
        run_one(&runs[i].device, &options)
    })
}

/// Runs every device with the same options (see [`run_batch`]).
pub fn run_devices(devices: &[Device], options: &RunOptions, label: &str, cancel: &Cancel) -> Batch<BatchResult> {
    let runs: Vec<RunSpec> = devices.iter().map(|d| RunSpec { device: d.clone(), options: options.clone() }).collect();
    run_batch(&runs, label, cancel)
}

/// `job(i)` for every i below `n`, on the current rayon pool (every core unless the caller
/// installed a smaller one), with the progress on stderr; the results in the order of i. The
/// job must not panic (wrap it in [`catch_panic`] when it may). Once `cancel` is set no job
/// starts, and a job that was running is abandoned: the batch is then [`Interrupted`].
pub fn run_indexed<T: Send>(n: usize, label: &str, cancel: &Cancel, job: impl Fn(usize) -> T + Sync) -> Batch<T> {
    run_indexed_with(n, label, cancel, || (), |_, i| job(i))
}

/// [`run_indexed`] with a scratch value per worker: `init()` makes one for each piece of the
/// work rayon splits off, and `job(scratch, i)` may reuse it (a document to edit in place
/// instead of a copy per run). The results do not depend on which scratch value a job gets
/// only if the job leaves it fit for any other (it sets what it reads).
pub fn run_indexed_with<S, T: Send>(
    n: usize,
    label: &str,
    cancel: &Cancel,
    init: impl Fn() -> S + Sync,
    job: impl Fn(&mut S, usize) -> T + Sync,
) -> Batch<T> {
    let progress = Progress::new(n, label);
    let results: Vec<Option<T>> = (0..n)
        .into_par_iter()
        .map_init(&init, |scratch, i| {
            if cancel.is_cancelled() {
                return None;
            }
            let result = job(scratch, i);
            // Set while it ran: the run may have been cut short, so it is not kept.
            if cancel.is_cancelled() {
                return None;
            }
            progress.inc();
            Some(result)
        })
        .collect();
    progress.finish();
    if results.iter().all(Option::is_some) {
        Ok(results.into_iter().flatten().collect())
    } else {
        Err(Interrupted { results })
    }
}

/// The progress of a batch on stderr: indicatif's bar on a terminal, plain lines elsewhere.
struct Progress {
    label: String,
    total: usize,
    done: AtomicUsize,
    started: Instant,
    bar: Option<ProgressBar>,
    /// Plain lines: the interval, and when the last line was printed (None: none yet).
    plain: Option<(Duration, Mutex<Option<Instant>>)>,
}

impl Progress {
    fn new(total: usize, label: &str) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        let interval = std::env::var(PROGRESS_INTERVAL_ENV)
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v >= 0.0)
            .unwrap_or(PROGRESS_INTERVAL_S);
        Progress {
            label: label.to_string(),
            total,
            done: AtomicUsize::new(0),
            started: Instant::now(),
            bar: terminal.then(|| progress_bar(total, label)),
            plain: (!terminal).then(|| (Duration::from_secs_f64(interval), Mutex::new(None))),
        }
    }

    fn inc(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
        if let Some((interval, last)) = &self.plain {
            // One worker prints; the others do not wait for it.
            if let Ok(mut last) = last.try_lock() {
                let since = last.unwrap_or(self.started).elapsed();
                if since >= *interval && done < self.total {
                    eprintln!("{}", self.line(done, false));
                    *last = Some(Instant::now());
                }
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        if let Some((_, last)) = &self.plain {
            let printed = last.lock().map(|l| l.is_some()).unwrap_or(false);
            if printed {
                eprintln!("{}", self.line(self.done.load(Ordering::Relaxed), true));
            }
        }
    }

    /// `LABEL: DONE/TOTAL runs, ELAPSED s, RATE runs/s, about ETA s left` (at the end: `done`,
    /// or `stopped` when runs are missing).
    fn line(&self, done: usize, end: bool) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = if elapsed > 0.0 { done as f64 / elapsed } else { 0.0 };
        let tail = if end {
            if done == self.total {
                "done".to_string()
            } else {
                "stopped".to_string()
            }
        } else if rate > 0.0 {
            format!("about {:.0} s left", (self.total - done) as f64 / rate)
        } else {
            "time left unknown".to_string()
        };
        format!("{}: {done}/{} runs, {elapsed:.1} s, {} runs/s, {tail}", self.label, self.total, rate_text(rate))
    }
}

/// Runs per second with two significant digits at least (0.35, 4.2, 97, 1234).
fn rate_text(rate: f64) -> String {
    if rate >= 10.0 {
        format!("{rate:.0}")
    } else if rate >= 1.0 {
        format!("{rate:.1}")
    } else {
        format!("{rate:.2}")
    }
}

/// `f()`, or the message of its panic: a defect in one run is kept as that run's failure so that
/// the other runs go on.
pub fn catch_panic<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".to_string())
    })
}

fn run_one(device: &Device, options: &RunOptions) -> BatchResult {
    match catch_panic(|| simulate(device, options)) {
        Ok(Ok(result)) => Ok(result),
        Ok(Err(e)) => Err(RunFailure::Simulation(e)),
        Err(message) => Err(RunFailure::Panic(message)),
    }
}

fn progress_bar(len: usize, label: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs, {per_sec}, {elapsed} elapsed, ~{eta} left")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(label.to_string());
    bar
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DeviceConfig;

    #[test]
    fn results_come_in_input_order_and_equal_single_runs_and_a_failure_is_a_result() {
        let mut devices = Vec::new();
        for load_g in [6.0, 8.0, 10.0] {
            let mut cfg = DeviceConfig::reference();
            cfg.set("gas_generator.propellant.m_load", load_g * 1e-3).unwrap();
            devices.push(Device::from_config(&cfg).unwrap());
        }
        let mut options = default_options(&devices[0]);
        let results = run_devices(&devices, &options, "test", &Cancel::new()).unwrap();
        assert_eq!(results.len(), 3);
        for (d, r) in devices.iter().zip(&results) {
            let single = simulate(d, &options).unwrap();
            let r = r.as_ref().unwrap();
            assert_eq!(r.summary, single.summary);
            assert_eq!(
                r.events.iter().map(|e| e.time_s).collect::<Vec<_>>(),
                single.events.iter().map(|e| e.time_s).collect::<Vec<_>>()
            );
        }
        // More propellant, earlier E1: the order of the inputs is kept.
        let e1: Vec<f64> = results.iter().map(|r| r.as_ref().unwrap().thesis_event_time(1).unwrap()).collect();
        assert!(e1[0] > e1[1] && e1[1] > e1[2], "{e1:?}");

        // Options the model refuses fail that run only.
        options.rtol = -1.0;
        let runs = vec![
            RunSpec { device: devices[0].clone(), options: default_options(&devices[0]) },
            RunSpec { device: devices[1].clone(), options },
        ];
        let results = run_batch(&runs, "test", &Cancel::new()).unwrap();
        assert!(results[0].is_ok());
        match &results[1] {
            Err(RunFailure::Simulation(SimError::Options(m))) => assert!(m.contains("rtol"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_set_token_starts_no_run_and_one_set_midway_keeps_only_the_finished_runs() {
        let started = AtomicUsize::new(0);
        let cancel = Cancel::new();
        cancel.cancel();
        let stopped = run_indexed(50, "test", &cancel, |i| {
            started.fetch_add(1, Ordering::SeqCst);
            i
        })
        .unwrap_err();
        assert_eq!((stopped.finished(), stopped.total()), (0, 50));
        assert_eq!(started.load(Ordering::SeqCst), 0);

        // The token set by run 20: that run is abandoned, the others that finished are kept
        // at their index, and no run starts after it on its thread.
        let cancel = Cancel::new();
        let stopped = run_indexed(1000, "test", &cancel, |i| {
            if i == 20 {
                cancel.cancel();
            }
            i * 2
        })
        .unwrap_err();
        assert!(stopped.finished() < 1000);
        assert!(stopped.results[20].is_none());
        for (i, r) in stopped.results.iter().enumerate() {
            assert!(r.is_none_or(|v| v == i * 2), "{i}: {r:?}");
        }

        // A batch of model runs with a set token: every run is missing, none failed.
        let device = Device::reference();
        let cancel = Cancel::new();
        cancel.cancel();
        let runs = vec![RunSpec { device: device.clone(), options: default_options(&device) }; 3];
        let stopped = run_batch(&runs, "test", &cancel).unwrap_err();
        assert_eq!(stopped.finished(), 0);
    }

    #[test]
    fn a_run_stops_between_steps_when_its_token_is_set() {
        let device = Device::reference();
        let mut options = default_options(&device);
        let cancel = Cancel::new();
        cancel.cancel();
        options.cancel = Some(cancel);
        assert_eq!(simulate(&device, &options).unwrap_err(), SimError::Cancelled);
    }

    #[test]
    fn the_plain_progress_line_counts_times_and_forecasts() {
        let p = Progress {
            label: "montecarlo 1/1".into(),
            total: 10000,
            done: AtomicUsize::new(0),
            started: Instant::now() - Duration::from_secs_f64(12.3),
            bar: None,
            plain: None,
        };
        let line = p.line(1200, false);
        let (head, tail) = line.split_once(" s, ").unwrap();
        assert!(head.starts_with("montecarlo 1/1: 1200/10000 runs, 12."), "{line}");
        // 1200 runs in 12.3 s: 98 runs/s, 8800 left at that rate in about 90 s.
        let (rate, eta) = tail.split_once(" runs/s, about ").unwrap();
        assert!(["97", "98"].contains(&rate) && eta == "90 s left", "{line}");
        assert!(p.line(10000, true).ends_with(" runs/s, done"));
        assert!(p.line(20, true).ends_with(" runs/s, stopped"));
        assert_eq!((rate_text(0.354), rate_text(4.21), rate_text(97.4)), ("0.35".into(), "4.2".into(), "97".into()));
    }
}
