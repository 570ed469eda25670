//! `pdd montecarlo` and `pdd merge`: the dispersion of a device's metrics and curves over
//! manufacturing and environmental tolerances (docs/montecarlo.md).
//!
//! A campaign is a device, a [`Dispersion`], a number of runs N and a seed S. Run i (0 to
//! N - 1) draws its inputs from a stream that depends on (S, i) alone, sets them on the
//! device as `--set` would, and runs it to its terminal event with its curves recorded on a
//! common grid (exactly, from the dense output). A run that fails, whose inputs are outside a
//! parameter's range, or that never reaches an event is a record like any other: counted,
//! kept, never dropped. A shard (`--shard I/N`) runs the indices `[floor(N (I-1)/K),
//! floor(N I/K))` of K shards; [`merge`] joins shards into the archive a single campaign
//! writes, because every dataset is a function of the records in index order alone.
//!
//! The archive (`pddsim-montecarlo/1`, [`Campaign::write_archive`]) holds the inputs, the
//! per-run outcome, metrics, balances and solver steps, the curves on the grid, the percentile
//! envelopes and the summary statistics.

pub mod dispersion;
pub mod figures;
pub mod report;
pub mod statistics;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{json, Value};

pub use dispersion::{Dispersion, Marginal};
use statistics::{envelopes, summarize, Summary, PERCENTILES};

use crate::cancel::Cancel;
use crate::config::{Device, DeviceConfig};
use crate::io::archive::{ArchiveError, ArchiveReader, ArchiveWriter};
use crate::model::simulate::CHANNELS;
use crate::model::simulate::{simulate_at, simulate_metrics};
use crate::model::{Formulation, RunOptions};
use crate::workflows::batch::{catch_panic, run_indexed_with};
use crate::workflows::check::load_edited;
use crate::workflows::metrics::{Metric, ALL};
use crate::workflows::sweep::{aligned_columns, significant};

/// The `format` attribute of a Monte Carlo archive.
pub const FORMAT: &str = "pddsim-montecarlo/1";

/// The curves every run records on the common grid (the envelopes' channels).
pub const SERIES: [&str; 5] = ["p_gg", "p_pl", "v_pack", "mount_load", "t_gg"];

/// Points of the common grid, from the firing command to its end.
pub const GRID_POINTS: usize = 301;

/// The default relative tolerance of a campaign's runs: at 1e-8 a run's metrics carry about
/// seven digits, far beyond the sampling error of any percentile of ten thousand runs (1e-2).
pub const DEFAULT_RTOL: f64 = 1e-8;

/// Most runs of one campaign.
pub const MAX_RUNS: u64 = 10_000_000;

/// The example dispersion of the reference device (`data/montecarlo/reference-dispersion.json`),
/// embedded for `pdd bench`'s Monte Carlo throughput.
pub const EXAMPLE_DISPERSION: &str = include_str!("../../../data/montecarlo/reference-dispersion.json");

/// A share of a campaign: shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// The whole campaign.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Reads `I/N` (1 <= I <= N; [`Plan::new`] checks N against the number of runs).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {text}: expected I/N with 1 <= I <= N, e.g. --shard 2/4");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The run indices of this shard of `runs`.
    pub fn runs(&self, runs: u64) -> std::ops::Range<u64> {
        let at = |k: u64| ((runs as u128 * k as u128) / self.count as u128) as u64;
        at(self.index - 1)..at(self.index)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What defines a campaign, the same in every shard of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The device as run (with the `--set` edits applied).
    pub device_json: String,
    pub source: String,
    pub sets: Vec<String>,
    pub dispersion: Dispersion,
    pub runs: u64,
    pub seed: u64,
    /// The integrator of every run.
    pub formulation: Formulation,
    pub rtol: f64,
    pub atol: f64,
    /// The common grid of the curves, s.
    pub grid_s: Vec<f64>,
    /// Whether the device is a closed bomb (no pack: those metrics are absent).
    pub closed_bomb: bool,
}

/// One run of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    pub index: u64,
    /// The drawn inputs, SI, in the dispersion's order.
    pub inputs: Vec<f64>,
    /// `terminal_event`, `end_time`, `time_limit`, `flight_to_end_time` or `failed`.
    pub outcome: String,
    /// How it ended, in words (the failure's message for a failed run).
    pub reason: String,
    pub complete: bool,
    pub balances_within_bound: bool,
    pub mass_residual: f64,
    pub energy_residual: f64,
    pub steps: i64,
    /// Every metric of [`ALL`], SI; NaN where the run did not get there.
    pub metrics: Vec<f64>,
    /// [`SERIES`] on the grid, NaN after the run's end.
    pub series: Vec<Vec<f32>>,
}

/// A campaign's records (all of them, or a shard's) and what defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct Campaign {
    pub header: Header,
    /// Which shards the records are: "1/1", "2/4", or "merged from 4 archives".
    pub shard: String,
    pub records: Vec<RunRecord>,
    /// Wall-clock seconds of the runs (not in the archive's datasets: it differs run to run).
    pub elapsed_s: f64,
    pub threads: usize,
    /// Why the records are not all the runs of the shard, when they are not: the campaign was
    /// interrupted ([`Plan::run`] with its token set). The archive's root attribute
    /// `incomplete`; `pdd compare`, `pdd merge` and `pdd report` say so instead of taking
    /// the records for the campaign.
    pub incomplete: Option<String>,
}

/// The campaign as planned: inputs checked, grid chosen, nothing run yet.
#[derive(Debug, Clone)]
pub struct Plan {
    pub header: Header,
    pub config: DeviceConfig,
    pub shard: Shard,
    options: RunOptions,
}

/// The statistics of a set of records.
#[derive(Debug, Clone, PartialEq)]
pub struct Statistics {
    /// One per metric of [`ALL`].
    pub metrics: Vec<Summary>,
    /// One per input of the dispersion.
    pub inputs: Vec<Summary>,
    /// How many runs ended how: (outcome, count), in a fixed order.
    pub outcomes: Vec<(String, usize)>,
    /// Runs whose balances are outside their bound.
    pub balance_failures: usize,
    /// For each of [`SERIES`]: the envelopes ([`PERCENTILES`] x grid) and the runs with a value
    /// at each point.
    pub envelopes: Vec<(Vec<f64>, Vec<usize>)>,
}

const OUTCOMES: [&str; 5] = ["terminal_event", "flight_to_end_time", "end_time", "time_limit", "failed"];

impl Plan {
    /// Checks every input and runs the nominal device once, for the grid (to 1.25 times its
    /// end, rounded up to 1 ms). Messages name the option or file and the value.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        text: &str,
        source: &str,
        sets: &[String],
        dispersion_text: &str,
        dispersion_source: &str,
        runs: u64,
        seed: u64,
        shard: Shard,
        formulation: Formulation,
        rtol: f64,
    ) -> Result<Plan, String> {
        if runs == 0 || runs > MAX_RUNS {
            return Err(format!("--n {runs}: must be from 1 to {MAX_RUNS}"));
        }
        if seed > i64::MAX as u64 {
            return Err(format!(
                "--seed {seed}: must be at most {} (it is stored as a signed 64-bit integer)",
                i64::MAX
            ));
        }
        if !(rtol.is_finite() && rtol > 0.0) {
            return Err(format!("--rtol {rtol}: must be a positive number"));
        }
        if shard.count > runs {
            return Err(format!("--shard {shard}: {} shards of {runs} runs would leave a shard empty", shard.count));
        }
        let input = load_edited(text, source, sets)?;
        let device = Device::from_config(&input.config).map_err(|e| e.to_string())?;
        let dispersion = Dispersion::parse(dispersion_text, dispersion_source, &input.config)?;
        let options = RunOptions::new(formulation, rtol);
        let nominal = simulate_metrics(&device, &options)
            .map_err(|e| format!("the nominal device does not run ({e}); a campaign needs it for its grid"))?;
        let t_end = (1.25 * nominal.t_final_s * 1e3).ceil() * 1e-3;
        let grid_s = (0..GRID_POINTS).map(|k| t_end * k as f64 / (GRID_POINTS - 1) as f64).collect();
        Ok(Plan {
            header: Header {
                device_json: input.config.to_json(),
                source: input.source.clone(),
                sets: sets.to_vec(),
                dispersion,
                runs,
                seed,
                formulation,
                rtol,
                atol: options.atol_scale,
                grid_s,
                closed_bomb: input.config.test_kind() == crate::config::TestKind::ClosedBomb,
            },
            config: input.config,
            shard,
            options,
        })
    }

    /// The campaign's plausibility warnings, once each: the device's values outside their
    /// plausible range (`config::plausible`), then each dispersed parameter whose distribution
    /// reaches outside it within three sigma (z = -3 and +3 of its copula coordinate, which
    /// covers 99.7 % of the runs), named once for the whole campaign rather than per run.
    pub fn warnings(&self) -> Vec<String> {
        let mut out: Vec<String> = self.config.implausible().iter().map(ToString::to_string).collect();
        for p in &self.header.dispersion.parameters {
            let Some(pl) = crate::config::plausible::plausible(&p.path) else {
                continue;
            };
            let (lo, hi) = (p.marginal.at(-3.0), p.marginal.at(3.0));
            if pl.range.contains(lo) && pl.range.contains(hi) {
                continue;
            }
            out.push(format!(
                "dispersion \"{}\": `{}` ({}, values read in `{}`) reaches {lo:e} to {hi:e} {} within three sigma, outside its plausible range [{:e}, {:e}] {} from {}; every run outside it is still made",
                self.header.dispersion.name,
                p.path,
                p.marginal.kind(),
                p.unit,
                p.si_unit,
                pl.range.min,
                pl.range.max,
                p.si_unit,
                pl.source
            ));
        }
        out
    }

    /// Runs the shard's runs on `threads` threads (every core when `None`) with the progress on
    /// stderr. Once `cancel` is set no new run starts and the runs in flight are abandoned: the
    /// campaign then holds the runs that had finished (any indices of the shard, in index
    /// order) and says so in [`Campaign::incomplete`].
    pub fn run(&self, threads: Option<usize>, cancel: &Cancel) -> Result<Campaign, String> {
        let range = self.shard.runs(self.header.runs);
        // Each worker edits its own copy of the device file in place: a run sets every
        // dispersed parameter, so what the last run left there is overwritten (a copy per run
        // was a few percent of a run's time).
        let config = || self.config.clone();
        let job = |cfg: &mut DeviceConfig, k: usize| self.run_index_in(cfg, range.start + k as u64, Some(cancel));
        let label = format!("montecarlo {}", self.shard);
        let n = (range.end - range.start) as usize;
        let start = Instant::now();
        let (batch, threads) = match threads {
            None => (run_indexed_with(n, &label, cancel, config, job), rayon::current_num_threads()),
            Some(t) => {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| format!("--threads {t}: cannot start the threads: {e}"))?;
                (pool.install(|| run_indexed_with(n, &label, cancel, config, job)), t)
            }
        };
        let (records, incomplete) = match batch {
            Ok(records) => (records, None),
            Err(stopped) => {
                let why =
                    format!("interrupted: {} of the {n} runs of shard {} had finished", stopped.finished(), self.shard);
                (stopped.results.into_iter().flatten().collect(), Some(why))
            }
        };
        Ok(Campaign {
            header: self.header.clone(),
            shard: self.shard.to_string(),
            records,
            elapsed_s: start.elapsed().as_secs_f64(),
            threads,
            incomplete,
        })
    }

    /// Run `index`: its inputs, its outcome and its curves.
    pub fn run_index(&self, index: u64) -> RunRecord {
        self.run_index_in(&mut self.config.clone(), index, None)
    }

    /// [`Plan::run_index`] on `cfg`, the campaign's device file as it is or as another run left
    /// it: every dispersed parameter is set before the device is built.
    fn run_index_in(&self, cfg: &mut DeviceConfig, index: u64, cancel: Option<&Cancel>) -> RunRecord {
        let h = &self.header;
        let inputs = h.dispersion.draw(h.seed, index);
        let cells = GRID_POINTS;
        let mut record = RunRecord {
            index,
            inputs: inputs.clone(),
            outcome: "failed".into(),
            reason: String::new(),
            complete: false,
            balances_within_bound: false,
            mass_residual: f64::NAN,
            energy_residual: f64::NAN,
            steps: 0,
            metrics: vec![f64::NAN; ALL.len()],
            series: vec![vec![f32::NAN; cells]; SERIES.len()],
        };
        let run = catch_panic(|| -> Result<_, String> {
            for (p, v) in h.dispersion.parameters.iter().zip(&inputs) {
                cfg.set(&p.path, *v).map_err(|e| format!("drawn input {} = {v} {}: {e}", p.path, p.si_unit))?;
            }
            let device = Device::from_config(cfg).map_err(|e| format!("drawn inputs: {e}"))?;
            // The token in the run's options: a run in flight stops between two steps (the
            // batch drops its record).
            let mut options = self.options.clone();
            options.cancel = cancel.cloned();
            simulate_at(&device, &options, &h.grid_s).map_err(|e| format!("the run failed: {e}"))
        });
        match run {
            Err(panic) => record.reason = format!("the run panicked: {panic}"),
            Ok(Err(e)) => record.reason = e,
            Ok(Ok(run)) => {
                record.outcome = run.outcome.kind_name().into();
                record.reason = if run.outcome.complete() { "complete".into() } else { run.outcome.reason() };
                record.complete = run.outcome.complete();
                record.balances_within_bound = run.balances_within_bound();
                record.mass_residual = run.summary.mass_residual;
                record.energy_residual = run.summary.energy_residual;
                record.steps = run.stats.steps;
                for (k, m) in ALL.iter().enumerate() {
                    record.metrics[k] = m.of_result(&run).unwrap_or(f64::NAN);
                }
                for (s, name) in SERIES.iter().enumerate() {
                    if let Some(values) = run.grid.channel(name) {
                        for (cell, v) in record.series[s].iter_mut().zip(values) {
                            *cell = *v as f32;
                        }
                    }
                }
            }
        }
        record
    }
}

impl Campaign {
    /// The statistics of the records (the same bits for the same records in the same order).
    pub fn statistics(&self) -> Statistics {
        let column = |f: &dyn Fn(&RunRecord) -> f64| self.records.iter().map(f).collect::<Vec<f64>>();
        let metrics = (0..ALL.len()).map(|k| summarize(&column(&|r| r.metrics[k]))).collect();
        let inputs =
            (0..self.header.dispersion.parameters.len()).map(|k| summarize(&column(&|r| r.inputs[k]))).collect();
        let outcomes =
            OUTCOMES.iter().map(|o| (o.to_string(), self.records.iter().filter(|r| r.outcome == *o).count())).collect();
        let balance_failures =
            self.records.iter().filter(|r| r.outcome != "failed" && !r.balances_within_bound).count();
        let cols = self.header.grid_s.len();
        let envelopes = (0..SERIES.len())
            .into_par_iter()
            .map(|s| {
                let flat: Vec<f32> = self.records.iter().flat_map(|r| r.series[s].iter().copied()).collect();
                envelopes(&flat, self.records.len(), cols)
            })
            .collect();
        Statistics { metrics, inputs, outcomes, balance_failures, envelopes }
    }

    /// The metrics this campaign's device has (a closed bomb has no pack).
    pub fn metrics(&self) -> Vec<Metric> {
        ALL.into_iter().filter(|m| !self.header.closed_bomb || m.in_closed_bomb()).collect()
    }

    /// The summary table `pdd montecarlo` prints.
    pub fn table(&self, stats: &Statistics) -> String {
        let h = &self.header;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "pddsim montecarlo: {} runs of {} ({}), seed {}, {} rtol {:e}",
            self.records.len(),
            h.runs,
            if self.shard.starts_with("merged") { self.shard.clone() } else { format!("shard {}", self.shard) },
            h.seed,
            h.formulation.name().to_uppercase(),
            h.rtol
        );
        if let Some(why) = &self.incomplete {
            let _ = writeln!(s, "INCOMPLETE: {why}; the statistics are those of these runs alone");
        }
        let _ = writeln!(s, "device: {}", h.source);
        let _ = writeln!(
            s,
            "dispersion: {} ({} parameter{}{})",
            if h.dispersion.name.is_empty() { "unnamed" } else { &h.dispersion.name },
            h.dispersion.parameters.len(),
            if h.dispersion.parameters.len() == 1 { "" } else { "s" },
            if h.dispersion.correlation.iter().filter(|r| **r != 0.0).count() > h.dispersion.parameters.len() {
                ", correlated"
            } else {
                ""
            }
        );
        if self.elapsed_s > 0.0 {
            let _ = writeln!(
                s,
                "ran in {:.2} s on {} threads: {:.0} runs/s",
                self.elapsed_s,
                self.threads,
                self.records.len() as f64 / self.elapsed_s
            );
        }
        let _ = writeln!(s, "\nOutcomes");
        for (o, n) in &stats.outcomes {
            if *n > 0 || o == "terminal_event" || o == "failed" {
                let _ = writeln!(s, "  {o:<20} {n:>8}");
            }
        }
        if stats.balance_failures > 0 {
            let _ = writeln!(
                s,
                "  {:<20} {:>8}  (mass or energy balance outside its bound)",
                "balance failed", stats.balance_failures
            );
        }
        let _ = writeln!(s, "\nInputs (as drawn)");
        let rows: Vec<Vec<String>> =
            h.dispersion.parameters.iter().zip(&stats.inputs).map(|(p, st)| input_row(p, st)).collect();
        let head: Vec<String> = INPUT_COLUMNS.iter().map(|x| x.to_string()).collect();
        s.push_str(&aligned_columns(&head, &rows, &[0, 1, 2]));
        let _ = writeln!(s, "\nMetrics over the runs that reached them: mean, sigma and percentiles");
        let mut rows = Vec::new();
        let mut intervals = Vec::new();
        for m in self.metrics() {
            let k = ALL.iter().position(|x| *x == m).unwrap_or(0);
            let st = &stats.metrics[k];
            let (unit, factor) = m.display_unit();
            let f = |v: f64| significant(v * factor, 6);
            rows.push(vec![
                m.label().to_string(),
                unit.to_string(),
                st.count.to_string(),
                f(st.mean),
                significant(st.std * factor, 4),
                f(st.percentiles[0]),
                f(st.percentiles[1]),
                f(st.percentiles[2]),
                f(st.percentiles[3]),
                f(st.percentiles[4]),
            ]);
            let ci = |lo: f64, hi: f64| format!("{} to {}", f(lo), f(hi));
            intervals.push(vec![
                m.label().to_string(),
                unit.to_string(),
                ci(st.mean_ci.0, st.mean_ci.1),
                ci(st.percentile_ci_low[0], st.percentile_ci_high[0]),
                ci(st.percentile_ci_low[2], st.percentile_ci_high[2]),
                ci(st.percentile_ci_low[4], st.percentile_ci_high[4]),
            ]);
        }
        let head: Vec<String> = ["metric", "unit", "runs", "mean", "sigma", "1 %", "5 %", "50 %", "95 %", "99 %"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        s.push_str(&aligned_columns(&head, &rows, &[0, 1]));
        let _ = writeln!(s, "\n95 % confidence intervals (the mean: normal; the percentiles: order statistics)");
        let head: Vec<String> =
            ["metric", "unit", "mean", "1 %", "50 %", "99 %"].iter().map(|x| x.to_string()).collect();
        s.push_str(&aligned_columns(&head, &intervals, &[0, 1]));
        let failed: Vec<&RunRecord> = self.records.iter().filter(|r| !r.complete).collect();
        if !failed.is_empty() {
            let _ = writeln!(s, "\nRuns that did not complete ({}; kept in the archive), the first ten:", failed.len());
            for r in failed.iter().take(10) {
                let _ = writeln!(s, "  run {:>7}: {}", r.index, r.reason);
            }
        }
        s
    }

    /// The summary as JSON (`pdd montecarlo --json`).
    pub fn to_json(&self, stats: &Statistics) -> Value {
        let metrics: serde_json::Map<String, Value> = self
            .metrics()
            .iter()
            .map(|m| {
                let st = &stats.metrics[ALL.iter().position(|x| x == m).unwrap_or(0)];
                (m.key().to_string(), summary_json(st, m.unit()))
            })
            .collect();
        let inputs: serde_json::Map<String, Value> = self
            .header
            .dispersion
            .parameters
            .iter()
            .zip(&stats.inputs)
            .map(|(p, st)| (p.path.clone(), summary_json(st, p.si_unit)))
            .collect();
        json!({
            "format": FORMAT,
            "runs": self.records.len(),
            "campaign_runs": self.header.runs,
            "shard": self.shard,
            "incomplete": self.incomplete,
            "seed": self.header.seed,
            "solver": self.header.formulation.name(),
            "rtol": self.header.rtol,
            "outcomes": stats.outcomes.iter().map(|(o, n)| (o.clone(), json!(n))).collect::<serde_json::Map<_, _>>(),
            "balance_failures": stats.balance_failures,
            "percentiles": PERCENTILES,
            "metrics": metrics,
            "inputs": inputs,
        })
    }

    /// Writes the archive (`pddsim-montecarlo/1`, docs/montecarlo.md), whole or not at all.
    /// Its datasets depend on the records alone: the same campaign from one run, any thread
    /// count or merged shards gives the same datasets, bit for bit.
    pub fn write_archive(&self, path: &Path, command_line: &str) -> Result<PathBuf, ArchiveError> {
        self.write_archive_with(&self.statistics(), path, command_line)
    }

    /// [`Campaign::write_archive`] with the statistics already computed ([`Campaign::statistics`]
    /// of these records).
    pub fn write_archive_with(
        &self,
        stats: &Statistics,
        path: &Path,
        command_line: &str,
    ) -> Result<PathBuf, ArchiveError> {
        let h = &self.header;
        let mut w = crate::io::run_archive::create_study_archive(path, FORMAT, command_line)?;
        w.set_attr_str("/", "shard", &self.shard)?;
        if let Some(why) = &self.incomplete {
            w.set_attr_str("/", "incomplete", why)?;
        }
        w.write_scalar_str(
            "/input/device_json",
            &h.device_json,
            "-",
            "the device as run (pddsim-device/1), with the --set edits applied",
        )?;
        w.write_scalar_str("/input/source", &h.source, "-", "where the device came from, and its edits")?;
        if !h.sets.is_empty() {
            w.write_str_1d("/input/set", &h.sets, "-", "the --set edits of the device, in order")?;
        }
        w.write_scalar_str(
            "/input/dispersion_json",
            &h.dispersion.json,
            "-",
            "the dispersion file (pddsim-dispersion/1) as read",
        )?;
        w.write_scalar_i64("/campaign/runs", h.runs as i64, "1", "runs of the whole campaign (every shard)")?;
        w.write_scalar_i64(
            "/campaign/seed",
            h.seed as i64,
            "1",
            "the seed S: run i draws from ChaCha8 seeded by S on stream i",
        )?;
        w.write_scalar_str(
            "/campaign/solver",
            h.formulation.name(),
            "-",
            "integrator of every run: ida (the DAE form) or cvode (the ODE form)",
        )?;
        w.write_scalar_f64("/campaign/rtol", h.rtol, "1", "relative tolerance of every run")?;
        w.write_scalar_f64(
            "/campaign/atol",
            h.atol,
            "1",
            "absolute tolerance factor of every run (scaled to each state)",
        )?;
        let k = h.dispersion.parameters.len();
        let paths: Vec<&str> = h.dispersion.parameters.iter().map(|p| p.path.as_str()).collect();
        w.write_str_1d(
            "/dispersion/path",
            &paths,
            "-",
            "dotted path of each dispersed parameter, in the file's order",
        )?;
        let units: Vec<&str> = h.dispersion.parameters.iter().map(|p| p.si_unit).collect();
        w.write_str_1d("/dispersion/unit", &units, "-", "SI unit of each dispersed parameter")?;
        let kinds: Vec<&str> = h.dispersion.parameters.iter().map(|p| p.marginal.kind()).collect();
        w.write_str_1d("/dispersion/distribution", &kinds, "-", "distribution of each dispersed parameter")?;
        w.write_f64_2d(
            "/dispersion/correlation",
            &h.dispersion.correlation,
            k,
            k,
            "1",
            "correlation matrix of the Gaussian copula, in the order of /dispersion/path",
        )?;

        let r = &self.records;
        w.write_i64_1d(
            "/runs/index",
            &r.iter().map(|x| x.index as i64).collect::<Vec<_>>(),
            "1",
            "index i of each run in the campaign (from 0): its inputs depend on (seed, i) alone",
        )?;
        w.write_str_1d(
            "/runs/outcome",
            &r.iter().map(|x| x.outcome.as_str()).collect::<Vec<_>>(),
            "-",
            "how each run ended: terminal_event, end_time, time_limit, flight_to_end_time or failed",
        )?;
        w.write_str_1d(
            "/runs/reason",
            &r.iter().map(|x| x.reason.as_str()).collect::<Vec<_>>(),
            "-",
            "how each run ended, in words (the failure's message for a failed run)",
        )?;
        let flag = |f: &dyn Fn(&RunRecord) -> bool| r.iter().map(|x| f64::from(u8::from(f(x)))).collect::<Vec<_>>();
        w.write_f64_1d(
            "/runs/complete",
            &flag(&|x| x.complete),
            "1",
            "1 where the run reached its terminal event, else 0",
        )?;
        w.write_f64_1d(
            "/runs/balances_within_bound",
            &flag(&|x| x.balances_within_bound),
            "1",
            "1 where both balance residuals are within the run's bound, else 0",
        )?;
        w.write_f64_1d(
            "/runs/mass_residual",
            &r.iter().map(|x| x.mass_residual).collect::<Vec<_>>(),
            "1",
            "largest relative mass-balance residual of each run (NaN: failed)",
        )?;
        w.write_f64_1d(
            "/runs/energy_residual",
            &r.iter().map(|x| x.energy_residual).collect::<Vec<_>>(),
            "1",
            "largest relative energy-balance residual of each run (NaN: failed)",
        )?;
        w.write_i64_1d(
            "/runs/steps",
            &r.iter().map(|x| x.steps).collect::<Vec<_>>(),
            "1",
            "solver steps of each run, over its restarts",
        )?;
        for (j, p) in h.dispersion.parameters.iter().enumerate() {
            w.write_f64_1d(
                &format!("/runs/inputs/{}", p.path),
                &r.iter().map(|x| x.inputs[j]).collect::<Vec<_>>(),
                p.si_unit,
                "the value each run drew",
            )?;
        }
        for (j, m) in ALL.iter().enumerate() {
            w.write_f64_1d(
                &format!("/runs/metrics/{}", m.key()),
                &r.iter().map(|x| x.metrics[j]).collect::<Vec<_>>(),
                m.unit(),
                &format!(
                    "{} of each run; NaN where the run did not get there or failed (see /runs/outcome)",
                    m.label()
                ),
            )?;
        }
        w.write_f64_1d("/series/time", &h.grid_s, "s", "the common grid of the curves, from the firing command")?;
        for (s, name) in SERIES.iter().enumerate() {
            let spec = CHANNELS.iter().find(|c| c.name == *name);
            let (unit, desc) = spec.map_or(("1", ""), |c| (c.unit, c.description));
            let flat: Vec<f32> = r.iter().flat_map(|x| x.series[s].iter().copied()).collect();
            w.write_f32_2d(
                &format!("/series/{name}"),
                &flat,
                r.len(),
                h.grid_s.len(),
                unit,
                &format!("{desc} of each run on /series/time (single precision; NaN after the run's end)"),
            )?;
            let (env, count) = &stats.envelopes[s];
            w.write_f64_2d(
                &format!("/envelopes/{name}"),
                env,
                PERCENTILES.len(),
                h.grid_s.len(),
                unit,
                &format!("{desc}: the percentiles /envelopes/percentile over the runs at each time of /series/time"),
            )?;
            w.write_i64_1d(
                &format!("/envelopes/count_{name}"),
                &count.iter().map(|c| *c as i64).collect::<Vec<_>>(),
                "1",
                "runs with a value at each time (the others had ended)",
            )?;
        }
        w.write_f64_1d("/envelopes/percentile", &PERCENTILES, "%", "the percentiles of the envelopes and statistics")?;
        let outcome_names: Vec<&str> = stats.outcomes.iter().map(|(o, _)| o.as_str()).collect();
        w.write_str_1d(
            "/statistics/outcome",
            &outcome_names,
            "-",
            "the outcomes counted in /statistics/outcome_count",
        )?;
        w.write_i64_1d(
            "/statistics/outcome_count",
            &stats.outcomes.iter().map(|(_, n)| *n as i64).collect::<Vec<_>>(),
            "1",
            "runs that ended so",
        )?;
        w.write_scalar_i64(
            "/statistics/balance_failures",
            stats.balance_failures as i64,
            "1",
            "runs whose mass or energy balance is outside its bound",
        )?;
        for (j, m) in ALL.iter().enumerate() {
            write_summary(&mut w, &format!("/statistics/metrics/{}", m.key()), &stats.metrics[j], m.unit(), m.label())?;
        }
        for (j, p) in h.dispersion.parameters.iter().enumerate() {
            write_summary(&mut w, &format!("/statistics/inputs/{}", p.path), &stats.inputs[j], p.si_unit, &p.path)?;
        }
        w.finish()
    }

    /// Reads a Monte Carlo archive back (a shard's, a merged one or a single campaign's).
    pub fn read_archive(path: &Path) -> Result<Campaign, String> {
        let e = |e: ArchiveError| e.to_string();
        if path.is_dir() {
            return Err(format!("{}: is a folder, not a Monte Carlo archive", path.display()));
        }
        if !path.exists() {
            return Err(format!("{}: cannot read: no such file", path.display()));
        }
        let a = ArchiveReader::open(path).map_err(e)?;
        let format = a.attr_str("/", "format").unwrap_or_default();
        if format != FORMAT {
            return Err(format!(
                "{}: not a Monte Carlo archive (format `{format}`, expected `{FORMAT}`)",
                path.display()
            ));
        }
        let device_json = a.read_scalar_str("/input/device_json").map_err(e)?;
        let source = a.read_scalar_str("/input/source").map_err(e)?;
        let sets =
            if a.exists("/input/set").map_err(e)? { a.read_str_1d("/input/set").map_err(e)? } else { Vec::new() };
        let dispersion_json = a.read_scalar_str("/input/dispersion_json").map_err(e)?;
        let config = DeviceConfig::from_json_str(&device_json, &format!("{}:/input/device_json", path.display()))
            .map_err(|x| x.to_string())?;
        let dispersion =
            Dispersion::parse(&dispersion_json, &format!("{}:/input/dispersion_json", path.display()), &config)?;
        let runs = a.read_scalar_i64("/campaign/runs").map_err(e)? as u64;
        let seed = a.read_scalar_i64("/campaign/seed").map_err(e)? as u64;
        let formulation = match a.read_scalar_str("/campaign/solver").map_err(e)?.as_str() {
            "ida" => Formulation::Ida,
            "cvode" => Formulation::Cvode,
            other => return Err(format!("{}: /campaign/solver is `{other}`, expected ida or cvode", path.display())),
        };
        let rtol = a.read_scalar_f64("/campaign/rtol").map_err(e)?;
        let atol = a.read_scalar_f64("/campaign/atol").map_err(e)?;
        let grid_s = a.read_f64_1d("/series/time").map_err(e)?.values;
        let index = a.read_i64_1d("/runs/index").map_err(e)?;
        let n = index.len();
        let outcome = a.read_str_1d("/runs/outcome").map_err(e)?;
        let reason = a.read_str_1d("/runs/reason").map_err(e)?;
        let f = |p: &str| a.read_f64_1d(p).map(|s| s.values).map_err(e);
        let complete = f("/runs/complete")?;
        let balances = f("/runs/balances_within_bound")?;
        let mass = f("/runs/mass_residual")?;
        let energy = f("/runs/energy_residual")?;
        let steps = a.read_i64_1d("/runs/steps").map_err(e)?;
        let inputs: Vec<Vec<f64>> =
            dispersion.parameters.iter().map(|p| f(&format!("/runs/inputs/{}", p.path))).collect::<Result<_, _>>()?;
        let metrics: Vec<Vec<f64>> =
            ALL.iter().map(|m| f(&format!("/runs/metrics/{}", m.key()))).collect::<Result<_, _>>()?;
        let mut series = Vec::new();
        for name in SERIES {
            let (values, rows, cols) = a.read_f64_2d(&format!("/series/{name}")).map_err(e)?;
            if rows != n || cols != grid_s.len() {
                return Err(format!(
                    "{}: /series/{name} is {rows} x {cols}, expected {n} x {}",
                    path.display(),
                    grid_s.len()
                ));
            }
            series.push(values);
        }
        let lengths =
            [outcome.len(), reason.len(), complete.len(), balances.len(), mass.len(), energy.len(), steps.len()];
        if lengths.into_iter().chain(inputs.iter().map(Vec::len)).chain(metrics.iter().map(Vec::len)).any(|l| l != n) {
            return Err(format!("{}: the /runs datasets do not all have {n} rows", path.display()));
        }
        let cols = grid_s.len();
        let records = (0..n)
            .map(|i| RunRecord {
                index: index[i] as u64,
                inputs: inputs.iter().map(|c| c[i]).collect(),
                outcome: outcome[i].clone(),
                reason: reason[i].clone(),
                complete: complete[i] != 0.0,
                balances_within_bound: balances[i] != 0.0,
                mass_residual: mass[i],
                energy_residual: energy[i],
                steps: steps[i],
                metrics: metrics.iter().map(|c| c[i]).collect(),
                series: series
                    .iter()
                    .map(|s| s[i * cols..(i + 1) * cols].iter().map(|v| *v as f32).collect())
                    .collect(),
            })
            .collect();
        let closed_bomb = config.test_kind() == crate::config::TestKind::ClosedBomb;
        Ok(Campaign {
            header: Header {
                device_json,
                source,
                sets,
                dispersion,
                runs,
                seed,
                formulation,
                rtol,
                atol,
                grid_s,
                closed_bomb,
            },
            shard: a.attr_str("/", "shard").unwrap_or_default(),
            records,
            elapsed_s: 0.0,
            threads: 0,
            incomplete: a.attr_str("/", "incomplete").ok(),
        })
    }
}

/// The columns of [`input_row`].
pub(crate) const INPUT_COLUMNS: [&str; 9] =
    ["parameter", "distribution", "SI unit", "nominal", "mean", "sigma", "drawn mean", "drawn sigma", "drawn range"];

/// A dispersed parameter as specified beside its draws: the table `pdd montecarlo` prints and
/// the report's.
pub(crate) fn input_row(p: &dispersion::Dispersed, st: &Summary) -> Vec<String> {
    let (mean, sigma) = p.marginal.mean_and_sigma();
    vec![
        p.path.clone(),
        p.marginal.kind().to_string(),
        p.si_unit.to_string(),
        significant(p.nominal, 6),
        significant(mean, 6),
        significant(sigma, 4),
        significant(st.mean, 6),
        significant(st.std, 4),
        format!("{} to {}", significant(st.min, 6), significant(st.max, 6)),
    ]
}

fn summary_json(st: &Summary, unit: &str) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    json!({
        "unit": unit,
        "runs": st.count,
        "mean": num(st.mean),
        "std": num(st.std),
        "mean_ci95": [num(st.mean_ci.0), num(st.mean_ci.1)],
        "min": num(st.min),
        "max": num(st.max),
        "percentiles": st.percentiles.iter().map(|v| num(*v)).collect::<Vec<_>>(),
        "percentile_ci95_low": st.percentile_ci_low.iter().map(|v| num(*v)).collect::<Vec<_>>(),
        "percentile_ci95_high": st.percentile_ci_high.iter().map(|v| num(*v)).collect::<Vec<_>>(),
    })
}

fn write_summary(w: &mut ArchiveWriter, group: &str, st: &Summary, unit: &str, what: &str) -> Result<(), ArchiveError> {
    w.write_scalar_i64(&format!("{group}/count"), st.count as i64, "1", &format!("runs with a value of {what}"))?;
    w.write_scalar_f64(&format!("{group}/mean"), st.mean, unit, &format!("mean of {what}"))?;
    w.write_scalar_f64(&format!("{group}/std"), st.std, unit, &format!("sample standard deviation of {what}"))?;
    w.write_f64_1d(
        &format!("{group}/mean_ci95"),
        &[st.mean_ci.0, st.mean_ci.1],
        unit,
        "95 % confidence interval of the mean: mean -+ 1.96 std / sqrt(count)",
    )?;
    w.write_scalar_f64(&format!("{group}/min"), st.min, unit, &format!("smallest {what}"))?;
    w.write_scalar_f64(&format!("{group}/max"), st.max, unit, &format!("largest {what}"))?;
    w.write_f64_1d(
        &format!("{group}/percentiles"),
        &st.percentiles,
        unit,
        "at /envelopes/percentile (linear between order statistics)",
    )?;
    w.write_f64_1d(
        &format!("{group}/percentile_ci95_low"),
        &st.percentile_ci_low,
        unit,
        "lower end of each percentile's 95 % interval (an order statistic, distribution-free)",
    )?;
    w.write_f64_1d(
        &format!("{group}/percentile_ci95_high"),
        &st.percentile_ci_high,
        unit,
        "upper end of each percentile's 95 % interval (an order statistic, distribution-free)",
    )
}

/// Joins shard archives of one campaign into the campaign: the shards must share the device,
/// the dispersion, the seed, the number of runs, the tolerances and the grid, and together
/// hold every run index once.
pub fn merge(paths: &[PathBuf]) -> Result<Campaign, String> {
    if paths.is_empty() {
        return Err("pdd merge: give the shard archives to merge".into());
    }
    let mut parts: Vec<(PathBuf, Campaign)> = Vec::new();
    for p in paths {
        parts.push((p.clone(), Campaign::read_archive(p)?));
    }
    if let Some((p, c)) = parts.iter().find(|(_, c)| c.incomplete.is_some()) {
        return Err(format!(
            "{}: an incomplete archive ({}); a merge of it would lack its missing runs: run the shard again to the end",
            p.display(),
            c.incomplete.as_deref().unwrap_or_default()
        ));
    }
    let (first_path, first) = &parts[0];
    for (p, c) in &parts[1..] {
        let (a, b) = (&first.header, &c.header);
        let differs = [
            ("device", a.device_json != b.device_json),
            ("dispersion", a.dispersion.json != b.dispersion.json),
            ("seed", a.seed != b.seed),
            ("number of runs", a.runs != b.runs),
            ("solver", a.formulation != b.formulation),
            ("tolerance", a.rtol.to_bits() != b.rtol.to_bits() || a.atol.to_bits() != b.atol.to_bits()),
            ("grid", a.grid_s != b.grid_s),
            ("--set edits", a.sets != b.sets),
        ];
        if let Some((what, _)) = differs.iter().find(|(_, d)| *d) {
            return Err(format!(
                "{} and {}: not shards of one campaign (their {what} is not the same)",
                first_path.display(),
                p.display()
            ));
        }
    }
    let mut owner: Vec<Option<usize>> = vec![None; first.header.runs as usize];
    for (k, (p, c)) in parts.iter().enumerate() {
        for r in &c.records {
            let Some(slot) = owner.get_mut(r.index as usize) else {
                return Err(format!(
                    "{}: run {} is beyond the campaign's {} runs",
                    p.display(),
                    r.index,
                    first.header.runs
                ));
            };
            if let Some(other) = slot {
                let first = &parts[*other];
                if first.0 == *p {
                    return Err(format!("{} is given twice", p.display()));
                }
                return Err(format!(
                    "run {} is in both {} (shard {}) and {} (shard {}): the shards overlap; merge the shards of one --shard I/K split",
                    r.index,
                    first.0.display(),
                    first.1.shard,
                    p.display(),
                    c.shard
                ));
            }
            *slot = Some(k);
        }
    }
    let missing: Vec<usize> = owner.iter().enumerate().filter(|(_, o)| o.is_none()).map(|(i, _)| i).collect();
    if !missing.is_empty() {
        let head: Vec<String> = missing.iter().take(5).map(|i| i.to_string()).collect();
        return Err(format!(
            "the shards hold {} of the campaign's {} runs: {} missing (the first: {}); a shard is missing",
            first.header.runs as usize - missing.len(),
            first.header.runs,
            missing.len(),
            head.join(", ")
        ));
    }
    let shard = format!("merged from {} archive{}", parts.len(), if parts.len() == 1 { "" } else { "s" });
    let header = first.header.clone();
    let mut records: Vec<RunRecord> = parts.into_iter().flat_map(|(_, c)| c.records).collect();
    records.sort_by_key(|r| r.index);
    Ok(Campaign { header, shard, records, elapsed_s: 0.0, threads: 0, incomplete: None })
}

/// Every dataset of two Monte Carlo archives, compared bit for bit (values, type and shape);
/// the differences, empty when the datasets are identical. The root attributes (creation
/// time, command line, shard) are not compared: they say how the file was made.
pub fn compare_archives(a: &Path, b: &Path) -> Result<Vec<String>, String> {
    let e = |e: ArchiveError| e.to_string();
    let (ra, rb) = (ArchiveReader::open(a).map_err(e)?, ArchiveReader::open(b).map_err(e)?);
    let (la, lb) = (datasets(&ra, "/").map_err(e)?, datasets(&rb, "/").map_err(e)?);
    let mut out = Vec::new();
    for p in la.iter().filter(|p| !lb.contains(p)) {
        out.push(format!("{p}: only in {}", a.display()));
    }
    for p in lb.iter().filter(|p| !la.contains(p)) {
        out.push(format!("{p}: only in {}", b.display()));
    }
    for p in la.iter().filter(|p| lb.contains(p)) {
        let (x, y) = (ra.dataset_bytes(p).map_err(e)?, rb.dataset_bytes(p).map_err(e)?);
        if x.0 != y.0 || x.1 != y.1 {
            out.push(format!("{p}: {} {:?} against {} {:?}", x.0, x.1, y.0, y.1));
        } else if x.2 != y.2 {
            out.push(format!("{p}: the values differ"));
        }
    }
    Ok(out)
}

fn datasets(r: &ArchiveReader, group: &str) -> Result<Vec<String>, ArchiveError> {
    let join = |n: &str| if group == "/" { format!("/{n}") } else { format!("{group}/{n}") };
    let mut out: Vec<String> = r.list_datasets(group)?.iter().map(|n| join(n)).collect();
    for g in r.list_groups(group)? {
        out.extend(datasets(r, &join(&g))?);
    }
    Ok(out)
}

/// Why a Monte Carlo archive does not hold its whole campaign (its root attribute
/// `incomplete`, written for an interrupted campaign), or None.
pub fn archive_incomplete(path: &Path) -> Option<String> {
    ArchiveReader::open(path).and_then(|a| a.attr_str("/", "incomplete")).ok()
}

/// Whether an HDF5 file is a Monte Carlo archive (its root `format`).
pub fn is_montecarlo_archive(path: &Path) -> bool {
    ArchiveReader::open(path).and_then(|a| a.attr_str("/", "format")).is_ok_and(|f| f == FORMAT)
}

/// What a campaign costs on this machine (`pdd bench`): runs per second on every core, and
/// the archive's writing.
#[derive(Debug, Clone, PartialEq)]
pub struct Throughput {
    pub runs: u64,
    pub threads: usize,
    pub formulation: Formulation,
    pub rtol: f64,
    /// The runs, wall clock.
    pub run_s: f64,
    /// Writing the archive of those runs, wall clock.
    pub archive_s: f64,
    pub runs_per_s: f64,
    /// 10,000 runs at this rate, with the archive's cost scaled by the runs.
    pub projected_10000_s: f64,
    pub complete: usize,
}

/// Times a campaign of `runs` runs of the device in `text` with the example dispersion, at
/// rtol 1e-8 with `formulation`, on every core, and the writing of its archive (to a file in
/// `scratch_dir`, removed after).
pub fn throughput(
    text: &str,
    source: &str,
    runs: u64,
    formulation: Formulation,
    scratch_dir: &Path,
) -> Result<Throughput, String> {
    let plan = Plan::new(
        text,
        source,
        &[],
        EXAMPLE_DISPERSION,
        "the example dispersion",
        runs,
        1,
        Shard::WHOLE,
        formulation,
        DEFAULT_RTOL,
    )?;
    let campaign = plan.run(None, &Cancel::new())?;
    let file = scratch_dir.join(format!("pdd-bench-montecarlo-{}.h5", std::process::id()));
    let start = Instant::now();
    let written = campaign.write_archive(&file, "pdd bench");
    let archive_s = start.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&file);
    written.map_err(|e| e.to_string())?;
    let runs_per_s = runs as f64 / campaign.elapsed_s;
    Ok(Throughput {
        runs,
        threads: campaign.threads,
        formulation,
        rtol: DEFAULT_RTOL,
        run_s: campaign.elapsed_s,
        archive_s,
        runs_per_s,
        projected_10000_s: 1e4 / runs_per_s + archive_s * 1e4 / runs as f64,
        complete: campaign.records.iter().filter(|r| r.complete).count(),
    })
}

impl Throughput {
    pub fn json(&self) -> Value {
        json!({
            "runs": self.runs,
            "threads": self.threads,
            "solver": self.formulation.name(),
            "rtol": self.rtol,
            "run_s": self.run_s,
            "archive_s": self.archive_s,
            "runs_per_s": self.runs_per_s,
            "projected_10000_runs_s": self.projected_10000_s,
            "complete_runs": self.complete,
        })
    }
}
