//! Independent runs on every core: the runner that sweeps and scenarios (and any workflow
//! that needs many separate firings) call.
//!
//! Each run is a device and the options to run it with. They run in parallel on rayon's
//! pool, each on its own (a run shares nothing with another), and the results come back in the
//! order of the runs. A run that fails is a result, never an abort of the batch: the solver's
//! error, or a panic caught and turned into its message, stands in its place; a run cut short
//! (end time, wall-clock limit) is an ordinary [`RunResult`] whose outcome says so. A progress
//! bar on stderr counts the finished runs; it is hidden when stderr is not a terminal.

use std::panic::{catch_unwind, AssertUnwindSafe};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::config::Device;
use crate::model::simulate::{RunResult, SimError};
use crate::model::{simulate, Formulation, RunOptions};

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

/// Runs every run of `runs` on every core; the results in their order. `label` names the batch
/// on the progress bar (e.g. "sweep").
pub fn run_batch(runs: &[RunSpec], label: &str) -> Vec<BatchResult> {
    run_indexed(runs.len(), label, |i| run_one(&runs[i]))
}

/// Runs every device with the same options (see [`run_batch`]).
pub fn run_devices(devices: &[Device], options: &RunOptions, label: &str) -> Vec<BatchResult> {
    let runs: Vec<RunSpec> = devices.iter().map(|d| RunSpec { device: d.clone(), options: options.clone() }).collect();
    run_batch(&runs, label)
}

/// `job(i)` for every i below `n`, on the current rayon pool (every core unless the caller
/// installed a smaller one), with the progress bar; the results in the order of i. The job
/// must not panic (wrap it in [`catch_panic`] when it may).
pub fn run_indexed<T: Send>(n: usize, label: &str, job: impl Fn(usize) -> T + Sync) -> Vec<T> {
    run_indexed_with(n, label, || (), |_, i| job(i))
}

/// [`run_indexed`] with a scratch value per worker: `init()` makes one for each piece of the
/// work rayon splits off, and `job(scratch, i)` may reuse it (a document to edit in place
/// instead of a copy per run). The results do not depend on which scratch value a job gets
/// only if the job leaves it fit for any other (it sets what it reads).
pub fn run_indexed_with<S, T: Send>(
    n: usize,
    label: &str,
    init: impl Fn() -> S + Sync,
    job: impl Fn(&mut S, usize) -> T + Sync,
) -> Vec<T> {
    let bar = progress_bar(n, label);
    let results = (0..n)
        .into_par_iter()
        .map_init(&init, |scratch, i| {
            let result = job(scratch, i);
            bar.inc(1);
            result
        })
        .collect();
    bar.finish_and_clear();
    results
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

fn run_one(spec: &RunSpec) -> BatchResult {
    match catch_panic(|| simulate(&spec.device, &spec.options)) {
        Ok(Ok(result)) => Ok(result),
        Ok(Err(e)) => Err(RunFailure::Simulation(e)),
        Err(message) => Err(RunFailure::Panic(message)),
    }
}

fn progress_bar(len: usize, label: &str) -> ProgressBar {
    // The stderr target draws nothing when stderr is not a terminal.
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
        let results = run_devices(&devices, &options, "test");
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
        let results = run_batch(&runs, "test");
        assert!(results[0].is_ok());
        match &results[1] {
            Err(RunFailure::Simulation(SimError::Options(m))) => assert!(m.contains("rtol"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
