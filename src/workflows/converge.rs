//! `pdd converge`: a ladder of tolerances run with both formulations, showing how many
//! significant digits of every event time and key metric each rung gets right, against the
//! tightest rung of the same formulation, and how well the two formulations agree there.

use std::fmt::Write as _;

use serde_json::{json, Value};

use crate::config::Device;
use crate::model::simulate::{simulate_metrics, Formulation, RunMetrics, RunOptions};

/// The default ladder: rtol 1e-4 down to 1e-12.
pub const DEFAULT_RUNGS: [f64; 9] = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12];

/// The loosest rung of every ladder.
pub const LOOSEST_RUNG: f64 = 1e-4;

/// The ladder down to `tightest`: every decade from [`LOOSEST_RUNG`] to it, then `tightest`
/// itself when it is not a decade (1e-16 gives 1e-4, 1e-5, ..., 1e-15, 1e-16; 3e-9 gives
/// 1e-4 ... 1e-8, 3e-9). Each decade is the value of its literal (`1e-7`), so that a rung is
/// the same number whichever ladder it is in.
pub fn ladder_rungs(tightest: f64) -> Vec<f64> {
    let mut rungs: Vec<f64> = (4..=324)
        .map_while(|k| format!("1e-{k}").parse::<f64>().ok().filter(|r| *r >= tightest * (1.0 - 1e-9)))
        .collect();
    if rungs.last().is_none_or(|r| (r / tightest - 1.0).abs() > 1e-9) {
        rungs.push(tightest);
    }
    rungs
}

/// A rung that did not finish: the run failed, or it ended before its terminal event.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedRung {
    pub formulation: Formulation,
    pub rtol: f64,
    /// Why, in words (the solver's error or the outcome's reason).
    pub reason: String,
}

/// Significant digits a value has right against a reference (capped at 16 for equality).
pub fn correct_digits(value: f64, reference: f64) -> f64 {
    let err = (value - reference).abs();
    let scale = reference.abs();
    if err == 0.0 {
        16.0
    } else if scale == 0.0 || !err.is_finite() {
        0.0
    } else {
        (-(err / scale).log10()).clamp(0.0, 16.0)
    }
}

/// One rung of the ladder.
#[derive(Debug, Clone)]
pub struct Rung {
    pub formulation: Formulation,
    pub rtol: f64,
    /// Metric values in the order of [`Ladder::metrics`] (NaN when the run lacks it).
    pub values: Vec<f64>,
    pub steps: i64,
    pub fn_evals: i64,
    pub wall_s: f64,
}

/// The result of a convergence study.
#[derive(Debug, Clone)]
pub struct Ladder {
    /// Metric names with units.
    pub metrics: Vec<(String, &'static str)>,
    /// The rungs that finished.
    pub rungs: Vec<Rung>,
    /// The rungs that did not, in the order they were run.
    pub failed: Vec<FailedRung>,
}

/// The events of a run keyed by name and occurrence ("pack stops #2"), with their times.
fn keyed_events(run: &RunMetrics) -> Vec<(String, f64)> {
    let mut seen: Vec<String> = Vec::new();
    run.events
        .iter()
        .map(|e| {
            let name = e.name();
            let k = seen.iter().filter(|n| **n == name).count();
            seen.push(name.clone());
            let key = if k == 0 { name } else { format!("{name} #{}", k + 1) };
            (key, e.time_s)
        })
        .collect()
}

fn metric_values(run: &RunMetrics, events: &[String]) -> Vec<f64> {
    let s = &run.summary;
    let keyed = keyed_events(run);
    let mut v: Vec<f64> =
        events.iter().map(|name| keyed.iter().find(|(k, _)| k == name).map_or(f64::NAN, |(_, t)| *t)).collect();
    v.extend([s.p_gg_max.value, s.p_pl_max.value, s.v_exit_m_s.unwrap_or(f64::NAN), s.force_max.value]);
    v
}

/// Runs the ladder with both formulations. The metrics are the time of every event that all
/// finished rungs have (in the order of the tightest IDA rung) and the key peaks. A rung that
/// fails (a solver error, or a run that ends before its terminal event) is recorded in
/// [`Ladder::failed`] with its reason, and the ladder goes on: the finished rungs still say
/// what they can.
pub fn run_ladder(device: &Device, rungs: &[f64], mut progress: impl FnMut(Formulation, f64)) -> Ladder {
    let mut results = Vec::new();
    let mut failed = Vec::new();
    for formulation in [Formulation::Ida, Formulation::Cvode] {
        for &rtol in rungs {
            progress(formulation, rtol);
            let started = std::time::Instant::now();
            let run = match simulate_metrics(device, &RunOptions::new(formulation, rtol)) {
                Ok(run) if run.outcome.complete() => run,
                Ok(run) => {
                    let reason = format!("the run ended before its terminal event: {}", run.outcome.reason());
                    failed.push(FailedRung { formulation, rtol, reason });
                    continue;
                }
                Err(e) => {
                    failed.push(FailedRung { formulation, rtol, reason: e.to_string() });
                    continue;
                }
            };
            let wall_s = started.elapsed().as_secs_f64();
            results.push((formulation, rtol, run, wall_s));
        }
    }
    let tightest = results
        .iter()
        .filter(|r| r.0 == Formulation::Ida)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .or(results.first())
        .map(|r| keyed_events(&r.2))
        .unwrap_or_default();
    let events: Vec<String> = tightest
        .into_iter()
        .map(|(k, _)| k)
        .filter(|k| results.iter().all(|r| keyed_events(&r.2).iter().any(|(n, _)| n == k)))
        .collect();
    let mut metrics: Vec<(String, &'static str)> = events.iter().map(|e| (format!("{e} time"), "s")).collect();
    metrics.extend([
        ("p_gg max".to_string(), "Pa"),
        ("p_pl max".to_string(), "Pa"),
        ("v_exit".to_string(), "m/s"),
        ("force max".to_string(), "N"),
    ]);
    let rungs = results
        .into_iter()
        .map(|(formulation, rtol, run, wall_s)| Rung {
            formulation,
            rtol,
            values: metric_values(&run, &events),
            steps: run.stats.steps,
            fn_evals: run.stats.fn_evals,
            wall_s,
        })
        .collect();
    Ladder { metrics, rungs, failed }
}

impl Ladder {
    fn tightest(&self, f: Formulation) -> Option<&Rung> {
        self.rungs.iter().filter(|r| r.formulation == f).min_by(|a, b| a.rtol.total_cmp(&b.rtol))
    }

    /// Digits of each metric of `rung` against the tightest rung of its formulation (for the
    /// tightest rung itself: against the other formulation's tightest rung).
    pub fn digits(&self, rung: &Rung) -> Vec<f64> {
        let own = self.tightest(rung.formulation);
        let other = self.tightest(match rung.formulation {
            Formulation::Ida => Formulation::Cvode,
            Formulation::Cvode => Formulation::Ida,
        });
        let reference = match own {
            Some(t) if t.rtol < rung.rtol => t,
            _ => other.unwrap_or(rung),
        };
        rung.values.iter().zip(&reference.values).map(|(v, r)| correct_digits(*v, *r)).collect()
    }

    /// Digits on which the two formulations agree at their tightest rungs.
    pub fn agreement_digits(&self) -> Vec<f64> {
        match (self.tightest(Formulation::Ida), self.tightest(Formulation::Cvode)) {
            (Some(a), Some(b)) => a.values.iter().zip(&b.values).map(|(x, y)| correct_digits(*x, *y)).collect(),
            _ => vec![0.0; self.metrics.len()],
        }
    }

    /// Metrics that do not converge: their error against the tightest rung does not fall by at
    /// least a factor 100 from the loosest rung to the second-tightest, in either formulation
    /// (a metric already exact to round-off at the loosest rung counts as converged).
    pub fn not_converging(&self) -> Vec<String> {
        let mut flagged = Vec::new();
        for (k, (name, _)) in self.metrics.iter().enumerate() {
            for f in [Formulation::Ida, Formulation::Cvode] {
                let mut own: Vec<&Rung> = self.rungs.iter().filter(|r| r.formulation == f).collect();
                own.sort_by(|a, b| b.rtol.total_cmp(&a.rtol));
                if own.len() < 3 {
                    continue;
                }
                let loose = self.digits(own[0])[k];
                let tight = self.digits(own[own.len() - 2])[k];
                // A metric exact at every rung (a known switching time) has nothing to converge.
                let exact = loose >= 15.0 && tight >= 15.0;
                if !exact && (tight.is_nan() || tight < loose + 2.0) && !flagged.contains(name) {
                    flagged.push(name.clone());
                }
            }
        }
        flagged
    }

    /// The table `pdd converge` prints.
    pub fn table(&self) -> String {
        let mut out = String::new();
        // First and last, where they cannot be missed: the ladder is not the one asked for.
        let failures = self.failure_lines();
        for line in &failures {
            let _ = writeln!(out, "{line}");
        }
        if !failures.is_empty() {
            let _ = writeln!(out);
        }
        let _ = writeln!(out, "Convergence ladder: value at each rung and (in brackets) correct significant digits");
        let _ = writeln!(
            out,
            "against the tightest rung of the same solver; the tightest rung against the other solver.\n"
        );
        for (k, (name, unit)) in self.metrics.iter().enumerate() {
            let _ = writeln!(out, "{name} [{unit}]");
            for rung in &self.rungs {
                let d = self.digits(rung)[k];
                let _ = writeln!(
                    out,
                    "  {:<5} rtol {:>7.0e}  {:>22.15e}  ({:>4.1})",
                    rung.formulation.name(),
                    rung.rtol,
                    rung.values[k],
                    d
                );
            }
        }
        let _ = writeln!(out, "\nWork");
        for rung in &self.rungs {
            let _ = writeln!(
                out,
                "  {:<5} rtol {:>7.0e}  {:>7} steps  {:>8} evaluations  {:>8.3} s",
                rung.formulation.name(),
                rung.rtol,
                rung.steps,
                rung.fn_evals,
                rung.wall_s
            );
        }
        let _ = writeln!(out, "\nIDA and CVODE agree at their tightest rungs to (significant digits):");
        for ((name, _), d) in self.metrics.iter().zip(self.agreement_digits()) {
            let _ = writeln!(out, "  {name:<12} {d:>5.1}");
        }
        let flagged = self.not_converging();
        if flagged.is_empty() {
            let _ = writeln!(out, "\nEvery metric converges.");
        } else {
            let _ = writeln!(out, "\nWARNING: not converging: {}", flagged.join(", "));
        }
        if !failures.is_empty() {
            let _ = writeln!(out);
            for line in &failures {
                let _ = writeln!(out, "{line}");
            }
        }
        out
    }

    /// One line per failed rung, naming its solver, its rtol and the reason.
    pub fn failure_lines(&self) -> Vec<String> {
        self.failed
            .iter()
            .map(|f| format!("FAILED rung: {} rtol {:e}: {}", f.formulation.name(), f.rtol, f.reason))
            .collect()
    }

    pub fn to_json(&self) -> Value {
        json!({
            "metrics": self.metrics.iter().map(|(n, u)| json!({"name": n, "unit": u})).collect::<Vec<_>>(),
            "rungs": self.rungs.iter().map(|r| json!({
                "solver": r.formulation.name(), "rtol": r.rtol, "values": r.values,
                "digits": self.digits(r), "steps": r.steps, "fn_evals": r.fn_evals, "wall_s": r.wall_s,
            })).collect::<Vec<_>>(),
            "agreement_digits": self.agreement_digits(),
            "not_converging": self.not_converging(),
            "failed_rungs": self.failed.iter().map(|f| json!({
                "solver": f.formulation.name(), "rtol": f.rtol, "reason": f.reason,
            })).collect::<Vec<_>>(),
        })
    }

    /// Writes the ladder as HDF5 (`/ladder/...`, every dataset with units and description).
    pub fn write_archive(
        &self,
        path: &std::path::Path,
    ) -> Result<std::path::PathBuf, crate::io::archive::ArchiveError> {
        let mut w = crate::io::archive::ArchiveWriter::create(path)?;
        w.set_attr_str("/", "format", "pddsim-converge/1")?;
        w.set_attr_str("/", "created_utc", &crate::io::run_archive::utc_now())?;
        let names: Vec<&str> = self.metrics.iter().map(|m| m.0.as_str()).collect();
        let units: Vec<&str> = self.metrics.iter().map(|m| m.1).collect();
        w.write_str_1d("/ladder/metric_names", &names, "-", "metric of each column")?;
        w.write_str_1d("/ladder/metric_units", &units, "-", "unit of each metric column")?;
        let solvers: Vec<&str> = self.rungs.iter().map(|r| r.formulation.name()).collect();
        w.write_str_1d("/ladder/solver", &solvers, "-", "solver of each rung (row)")?;
        let rtol: Vec<f64> = self.rungs.iter().map(|r| r.rtol).collect();
        w.write_f64_1d("/ladder/rtol", &rtol, "1", "relative tolerance of each rung")?;
        let (rows, cols) = (self.rungs.len(), self.metrics.len());
        let values: Vec<f64> = self.rungs.iter().flat_map(|r| r.values.clone()).collect();
        w.write_f64_2d(
            "/ladder/values",
            &values,
            rows,
            cols,
            "see /ladder/metric_units",
            "metric values, one row per rung",
        )?;
        let digits: Vec<f64> = self.rungs.iter().flat_map(|r| self.digits(r)).collect();
        w.write_f64_2d(
            "/ladder/digits",
            &digits,
            rows,
            cols,
            "1",
            "correct significant digits against the tightest rung of the same solver",
        )?;
        w.write_f64_1d(
            "/ladder/agreement_digits",
            &self.agreement_digits(),
            "1",
            "digits on which IDA and CVODE agree at their tightest rungs",
        )?;
        let steps: Vec<f64> = self.rungs.iter().map(|r| r.steps as f64).collect();
        w.write_f64_1d("/ladder/steps", &steps, "1", "internal steps of each rung")?;
        let evals: Vec<f64> = self.rungs.iter().map(|r| r.fn_evals as f64).collect();
        w.write_f64_1d("/ladder/fn_evals", &evals, "1", "function evaluations of each rung")?;
        // Only when a rung failed: a list of length 0 is an empty dataspace, which h5diff
        // cannot compare.
        if !self.failed.is_empty() {
            let solvers: Vec<&str> = self.failed.iter().map(|f| f.formulation.name()).collect();
            w.write_str_1d("/ladder/failed_solver", &solvers, "-", "solver of each rung that did not finish")?;
            let rtol: Vec<f64> = self.failed.iter().map(|f| f.rtol).collect();
            w.write_f64_1d("/ladder/failed_rtol", &rtol, "1", "relative tolerance of each rung that did not finish")?;
            let reasons: Vec<&str> = self.failed.iter().map(|f| f.reason.as_str()).collect();
            w.write_str_1d("/ladder/failed_reason", &reasons, "-", "why each of those rungs did not finish")?;
        }
        w.finish()
    }
}
