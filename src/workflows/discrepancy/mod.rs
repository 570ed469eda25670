//! The model-gap workflow (`pdd discrepancy`): where a calibrated model and a measured firing
//! still disagree, which physical effect of the library explains it, and how far the gap
//! shrinks once that effect is in the model. docs/effects.md gives the effects, the
//! statistics and the verdicts.
//!
//! The steps, each a part below:
//! 1. the baseline: the test's conditions applied, then the ordinary parameters, the trigger
//!    offset and the channel offsets calibrated ([`crate::workflows::calibrate`]), so that an
//!    ordinary miscalibration is not taken for missing physics;
//! 2. the diagnosis of its residual per channel and phase ([`diagnosis`]);
//! 3. every candidate effect of [`crate::config::EFFECTS`] fitted in turn with the ordinary
//!    parameters and the offsets, ranked by the gain of an effective-sample-size Bayesian
//!    information criterion ([`criterion`]); the best kept only if its gain is significant,
//!    then a second one on top while the gain stays significant;
//! 4. the verdict: an effect found (and the residual then at the noise level), no missing
//!    effect, two candidates ambiguous on these channels (with the measurement that would tell
//!    them apart), or a gap no candidate explains ([`output`] writes it all).

pub mod command;
pub mod criterion;
pub mod diagnosis;
pub mod output;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use crate::cancel::Cancel;
use crate::config::{effect_spec, Device, DeviceConfig, EffectSpec, TestKind, EFFECTS};
use crate::io::measured::CHANNELS;
use crate::model::simulate::{simulate_at, Formulation, RunOptions};
use rayon::prelude::*;

use crate::workflows::calibrate::{calibrate, setup, CalibrationError, CalibrationResult, CalibrationSpec, TestInput};

use criterion::Gain;
use diagnosis::{ChannelDiagnosis, NoiseTest};

/// What the workflow fits and how it judges.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscrepancySpec {
    /// The ordinary parameters calibrated with every model (empty: [`default_ordinary`]).
    pub ordinary: Vec<String>,
    /// The candidate effects (None: every candidate of the library that applies to the test).
    pub candidates: Option<Vec<String>>,
    /// Measured channels to use (None: all the model has).
    pub channels: Option<Vec<String>>,
    pub rtol: f64,
    /// Most iterations of each fit.
    pub max_iterations: usize,
    /// Most effects named together.
    pub max_effects: usize,
    /// The smallest criterion gain that counts as significant.
    pub min_gain: f64,
    /// Two candidates whose gains differ by less are not told apart.
    pub ambiguity_margin: f64,
    pub noise_test: NoiseTest,
    /// Stops the workflow from outside: every fit and model run checks it.
    pub cancel: Cancel,
    /// How the measured file is read (`--columns`, `--fix-units`).
    pub read: crate::io::measured::ReadOptions,
}

impl Default for DiscrepancySpec {
    fn default() -> Self {
        DiscrepancySpec {
            ordinary: Vec::new(),
            candidates: None,
            channels: None,
            rtol: 1e-8,
            max_iterations: 30,
            max_effects: 2,
            min_gain: 10.0,
            ambiguity_margin: 10.0,
            noise_test: NoiseTest::default(),
            cancel: Cancel::new(),
            read: Default::default(),
        }
    }
}

/// The ordinary parameters of a test kind: those a propellant lot and a machining tolerance
/// change from firing to firing (the burn-rate coefficient, the orifice discharge
/// coefficient). Parameters a bench measures (pack, seals, walls) stay as given, so that a
/// change of them shows as an effect.
pub fn default_ordinary(_kind: TestKind) -> Vec<String> {
    ["gas_generator.propellant.beta0", "gas_generator.orifices.Cd"].iter().map(|s| s.to_string()).collect()
}

/// The verdict of the workflow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    EffectFound,
    NoMissingEffect,
    Ambiguous,
    Unexplained,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::EffectFound => "effect found",
            Verdict::NoMissingEffect => "no missing effect",
            Verdict::Ambiguous => "ambiguous",
            Verdict::Unexplained => "unexplained",
        }
    }
}

/// One fitted parameter of a model.
#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    pub path: String,
    pub unit: String,
    pub value: f64,
    pub standard_error: Option<f64>,
}

/// How a candidate's fit ended ([`ModelFit::outcome`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitOutcome {
    /// Lower chi2 than the model it extends (significant or not: the gain says).
    Improved,
    /// The same chi2: the effect is absent, or the fit never left its start.
    NoImprovement,
    /// Higher chi2 than the model it extends, which the effect nearly off would match: the fit
    /// failed to find that minimum.
    WorseThanBaseline { delta_chi2: f64 },
    /// The fit did not end (the model could not be run, or the optimiser gave up).
    Failed,
}

impl FitOutcome {
    /// Whether its parameters are a result worth a value and an uncertainty.
    pub fn has_parameters(&self) -> bool {
        matches!(self, FitOutcome::Improved)
    }

    /// The outcome's name in discrepancy.json.
    pub fn name(&self) -> &'static str {
        match self {
            FitOutcome::Improved => "improved",
            FitOutcome::NoImprovement => "no improvement",
            FitOutcome::WorseThanBaseline { .. } => "worse than the baseline",
            FitOutcome::Failed => "failed",
        }
    }

    /// What the terminal and the report say instead of parameters.
    pub fn describe(&self) -> String {
        match self {
            FitOutcome::Improved => String::new(),
            FitOutcome::NoImprovement => "no improvement: the effect is absent or the fit did not move".into(),
            FitOutcome::WorseThanBaseline { delta_chi2 } => format!(
                "no improvement: the fit ended {:.3} in chi2 above the model it extends, which the effect nearly off would match (a failed fit, not an effect)",
                -delta_chi2
            ),
            FitOutcome::Failed => "fit failed".into(),
        }
    }
}

/// One model fitted to the test: the baseline, or the baseline with effects.
#[derive(Debug, Clone)]
pub struct ModelFit {
    /// The effects switched on (empty for the baseline).
    pub effects: Vec<String>,
    pub fit: Option<CalibrationResult>,
    pub diagnosis: Vec<ChannelDiagnosis>,
    /// Against the model it extends (None for the baseline or a fit that failed).
    pub gain: Option<Gain>,
    /// Why the fit failed, if it did.
    pub failure: Option<String>,
}

impl ModelFit {
    /// Every fitted parameter with its value and standard error.
    pub fn values(&self) -> Vec<Value> {
        self.fit.as_ref().map_or_else(Vec::new, |f| {
            f.parameters
                .iter()
                .map(|p| Value {
                    path: p.path.clone(),
                    unit: p.unit.clone(),
                    value: p.value,
                    standard_error: p.standard_error,
                })
                .collect()
        })
    }

    /// How a candidate's fit ended against the model it extends. The baseline (no gain) and
    /// any fit that lowered chi2 is `Improved`; a fit that did not lower it is no improvement,
    /// and one that ended above it a failed fit: its parameters stand for no effect, so
    /// they are reported without values or uncertainties (docs/model-gap.md).
    pub fn outcome(&self) -> FitOutcome {
        match (&self.failure, &self.gain) {
            (Some(_), _) => FitOutcome::Failed,
            (None, Some(g)) if g.delta_chi2 < 0.0 => FitOutcome::WorseThanBaseline { delta_chi2: g.delta_chi2 },
            (None, Some(g)) if g.delta_chi2 == 0.0 => FitOutcome::NoImprovement,
            _ => FitOutcome::Improved,
        }
    }

    /// The parameters of one effect.
    pub fn effect_values(&self, effect: &str) -> Vec<Value> {
        let prefix = format!("effects.{effect}.");
        self.values().into_iter().filter(|v| v.path.starts_with(&prefix)).collect()
    }

    /// Whether the residual is noise on every channel.
    pub fn is_noise(&self, test: &NoiseTest) -> bool {
        self.failure.is_none()
            && !self.diagnosis.is_empty()
            && self.diagnosis.iter().all(|d| d.failures(test).is_empty())
    }
}

/// Two candidates the data cannot tell apart, and what would.
#[derive(Debug, Clone, PartialEq)]
pub struct Ambiguity {
    pub effects: [String; 2],
    /// The channel (model name, e.g. `v_pack`) where their fitted models differ most against
    /// its noise, the time of the largest difference (model time, s) and its size in noise units.
    pub separating_channel: String,
    pub separating_time_s: f64,
    pub separation_sigma: f64,
}

/// Everything the workflow found.
#[derive(Debug, Clone)]
pub struct DiscrepancyResult {
    pub test_name: String,
    pub verdict: Verdict,
    pub baseline: ModelFit,
    /// Every first-round candidate, best first; failed fits last.
    pub candidates: Vec<ModelFit>,
    /// Second-round fits (a second effect on top of the first), best first.
    pub second_round: Vec<ModelFit>,
    /// The model the verdict rests on (baseline when nothing is named).
    pub chosen: ModelFit,
    pub named_effects: Vec<String>,
    pub ambiguity: Option<Ambiguity>,
    /// Sentences: where and when the baseline disagrees, and what is left after.
    pub disagreement_before: Vec<String>,
    pub disagreement_after: Vec<String>,
    /// The configuration with the fitted ordinary parameters and the named effects (None when
    /// nothing is named: the configuration is left unchanged).
    pub updated: Option<DeviceConfig>,
    pub spec: DiscrepancySpec,
    pub wall_time_s: f64,
    pub model_runs: usize,
}

/// A value fitted both in the baseline and again with the chosen effects on: an ordinary
/// parameter, or the trigger offset (`trigger_offset`, s). An effect takes over part of what
/// the ordinary parameters absorbed, so their values move.
#[derive(Debug, Clone, PartialEq)]
pub struct Refitted {
    pub path: String,
    pub unit: String,
    pub baseline: f64,
    pub baseline_se: Option<f64>,
    pub with_effects: f64,
    pub with_effects_se: Option<f64>,
}

impl DiscrepancyResult {
    /// The fitted trigger offset of the chosen model, s.
    pub fn trigger_offset_s(&self) -> f64 {
        self.chosen.fit.as_ref().map_or(f64::NAN, |f| f.tests[0].trigger_offset_s)
    }

    /// The ordinary parameters and the trigger offset, baseline and with the chosen effects
    /// (empty when no effect is chosen).
    pub fn refitted(&self) -> Vec<Refitted> {
        let (Some(base), Some(chosen)) = (self.baseline.fit.as_ref(), self.chosen.fit.as_ref()) else {
            return Vec::new();
        };
        if self.chosen.effects.is_empty() {
            return Vec::new();
        }
        let after = self.chosen.values();
        let mut out: Vec<Refitted> = self
            .baseline
            .values()
            .into_iter()
            .filter(|v| !v.path.starts_with("effects."))
            .filter_map(|b| {
                let a = after.iter().find(|a| a.path == b.path)?;
                Some(Refitted {
                    path: b.path.clone(),
                    unit: b.unit.clone(),
                    baseline: b.value,
                    baseline_se: b.standard_error,
                    with_effects: a.value,
                    with_effects_se: a.standard_error,
                })
            })
            .collect();
        out.push(Refitted {
            path: "trigger_offset".to_string(),
            unit: "s".to_string(),
            baseline: base.tests[0].trigger_offset_s,
            baseline_se: base.tests[0].trigger_offset_se_s,
            with_effects: chosen.tests[0].trigger_offset_s,
            with_effects_se: chosen.tests[0].trigger_offset_se_s,
        });
        out
    }
}

/// An error of the workflow (bad input; a baseline that cannot be fitted; stopped by the
/// spec's cancellation token, with what had been done).
#[derive(Debug)]
pub enum DiscrepancyError {
    Input(String),
    Fit(String),
    Cancelled(String),
}

impl std::fmt::Display for DiscrepancyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DiscrepancyError::Input(s) | DiscrepancyError::Fit(s) | DiscrepancyError::Cancelled(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for DiscrepancyError {}

/// The candidate effects of `spec` for a test of kind `kind`, checked by name.
pub fn candidate_effects(spec: &DiscrepancySpec, kind: TestKind) -> Result<Vec<&'static EffectSpec>, DiscrepancyError> {
    match &spec.candidates {
        None => Ok(EFFECTS.iter().filter(|e| e.candidate && (e.applies)(kind)).collect()),
        Some(names) => names
            .iter()
            .map(|n| {
                let e = effect_spec(n).ok_or_else(|| {
                    let hint = crate::config::suggest(n, EFFECTS.iter().map(|e| e.name))
                        .map(|s| format!(" (did you mean `{s}`?)"))
                        .unwrap_or_default();
                    DiscrepancyError::Input(format!(
                        "--candidates: no effect `{n}`{hint}; the library has {}",
                        EFFECTS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
                    ))
                })?;
                if !(e.applies)(kind) {
                    return Err(DiscrepancyError::Input(format!(
                        "--candidates: effect `{n}` does not apply to a {kind} test"
                    )));
                }
                Ok(e)
            })
            .collect(),
    }
}

/// The measured channel an effect shows in only, where there is one: a compliant mount
/// changes the load cell's reading and nothing else, so without a force channel it is no
/// candidate.
const ONLY_IN: &[(&str, &str)] = &[("mount_compliance", "force_n")];

/// The fitted parameters of a model with `effects` on: the ordinary ones, then each effect's.
fn fit_paths(ordinary: &[String], effects: &[&'static EffectSpec]) -> Vec<String> {
    let mut paths = ordinary.to_vec();
    for e in effects {
        paths.extend(e.parameters.iter().filter(|p| p.fitted).map(|p| p.path.to_string()));
    }
    paths
}

/// Starting values a candidate takes from the baseline's diagnosis rather than from the
/// library: a ringing mount starts at the frequency of the force residual's spectral line.
fn start_hints(effect: &EffectSpec, baseline: &[ChannelDiagnosis]) -> Vec<(&'static str, f64)> {
    if effect.name == "mount_compliance" {
        if let Some(p) = baseline.iter().find(|d| d.channel == "force_n").and_then(|d| d.peak) {
            if p.power_ratio > 15.0 {
                return vec![("effects.mount_compliance.f_mount", p.frequency_hz)];
            }
        }
    }
    Vec::new()
}

/// The values a candidate's first fitted parameter is scanned over before its fit: the fit
/// starts from the one with the smallest cost. A least-squares fit from one start value finds
/// an effect only near it (a break-away force below the friction already there changes
/// nothing, so its gradient is zero; a resonance fit converges only near its frequency); a
/// scan of a few model runs over the parameter's physical span finds the basin first.
pub const SCANS: &[(&str, &[f64])] = &[
    ("effects.piston_breakaway.F_breakaway", &[300.0, 1e3, 3e3, 1e4, 3e4]),
    ("effects.seal_blowby.A_leak", &[3e-7, 1e-6, 3e-6, 1e-5, 3e-5]),
    ("effects.gg_heat_loss.hc_extra", &[300.0, 1e3, 3e3, 1e4, 3e4]),
    ("effects.ignition_delay.t_ign", &[3e-5, 1e-4, 3e-4, 1e-3, 3e-3]),
    ("effects.burst_disk_opening.t_open", &[2e-5, 6e-5, 2e-4, 6e-4, 2e-3]),
    ("effects.mount_compliance.f_mount", &[400.0, 800.0, 1500.0, 3000.0, 6000.0, 12000.0]),
    ("effects.pack_stiffness.stiffness_factor", &[0.6, 0.8, 0.9, 1.1, 1.25, 1.6]),
    ("effects.condensed_phase.x_condensed", &[0.005, 0.015, 0.04, 0.1, 0.25]),
];

/// The scan of a parameter path, if it has one.
pub fn scan_values(path: &str) -> Option<&'static [f64]> {
    SCANS.iter().find(|(p, _)| *p == path).map(|(_, v)| *v)
}

struct Fitter<'a> {
    test: &'a TestInput,
    spec: &'a DiscrepancySpec,
    ordinary: Vec<String>,
    runs: AtomicUsize,
    progress: &'a (dyn Fn(&str) + Sync),
}

impl Fitter<'_> {
    /// Fits the model with `effects` on, starting from `start` (the test's configuration with
    /// the values of the model it extends), with the extra starting values `hints`.
    fn fit(
        &self,
        start: &DeviceConfig,
        effects: &[&'static EffectSpec],
        hints: &[(&str, f64)],
    ) -> Result<CalibrationResult, String> {
        let mut config = start.clone();
        for e in effects {
            if !config.effects_on().contains(&e.name) {
                config.enable_effect(e.name).map_err(|e| e.to_string())?;
            }
        }
        for (path, v) in hints {
            config.set(path, *v).map_err(|e| e.to_string())?;
        }
        let input =
            TestInput { name: self.test.name.clone(), config: config.clone(), measured: self.test.measured.clone() };
        let spec = CalibrationSpec {
            fit: fit_paths(&self.ordinary, effects),
            channels: self.spec.channels.clone(),
            rtol: self.spec.rtol,
            max_iterations: self.spec.max_iterations,
            cancel: self.spec.cancel.clone(),
            ..Default::default()
        };
        let r = calibrate(&config, &[input], &spec, &|_, _| {}).map_err(|e| match e {
            CalibrationError::Start { reason, .. } => reason,
            other => other.to_string(),
        })?;
        self.runs.fetch_add(r.model_runs, Ordering::Relaxed);
        Ok(r)
    }

    /// The cost of the model with `effects` on at the start values and `hints`, the trigger
    /// and channel offsets aligned as a fit starts them (None where the model cannot run).
    fn start_cost(&self, start: &DeviceConfig, effects: &[&'static EffectSpec], hints: &[(&str, f64)]) -> Option<f64> {
        let mut config = start.clone();
        for e in effects {
            if !config.effects_on().contains(&e.name) {
                config.enable_effect(e.name).ok()?;
            }
        }
        for (path, v) in hints {
            config.set(path, *v).ok()?;
        }
        let input =
            TestInput { name: self.test.name.clone(), config: config.clone(), measured: self.test.measured.clone() };
        let spec = CalibrationSpec {
            fit: fit_paths(&self.ordinary, effects),
            channels: self.spec.channels.clone(),
            rtol: self.spec.rtol,
            cancel: self.spec.cancel.clone(),
            ..Default::default()
        };
        let problem = setup(&config, &[input], &spec).ok()?;
        let e = problem.evaluate(&problem.start()).ok()?;
        self.runs.fetch_add(3, Ordering::Relaxed);
        Some(e.residuals.iter().map(|r| r * r).sum())
    }

    /// The start of the newest effect's scanned parameter: the scan value of smallest cost.
    fn scan(
        &self,
        start: &DeviceConfig,
        effects: &[&'static EffectSpec],
        hints: &[(&'static str, f64)],
    ) -> Vec<(&'static str, f64)> {
        let Some(newest) = effects.last() else { return hints.to_vec() };
        let scanned =
            newest.parameters.iter().filter(|p| p.fitted).find_map(|p| scan_values(p.path).map(|v| (p.path, v)));
        // Two starts for the ordinary parameters: the values of the model this one extends,
        // and the device file's. A strong effect pulls the baseline's ordinary parameters far
        // from their values (an iced piston looks like a slow propellant), and from there the
        // effect may not be found.
        let nominal: Vec<(&'static str, f64)> = self
            .ordinary
            .iter()
            .filter_map(|p| {
                let spec = crate::config::spec(p)?;
                Some((spec.path, self.test.config.get(p).ok()?))
            })
            .collect();
        let mut trials: Vec<Vec<(&'static str, f64)>> = Vec::new();
        for ordinary in [Vec::new(), nominal] {
            let mut base = hints.to_vec();
            base.extend(ordinary);
            match scanned {
                Some((path, values)) if !hints.iter().any(|(p, _)| *p == path) => {
                    for v in values.iter() {
                        let mut h = base.clone();
                        h.push((path, *v));
                        trials.push(h);
                    }
                }
                _ => trials.push(base),
            }
        }
        let costs: Vec<Option<f64>> = trials.par_iter().map(|h| self.start_cost(start, effects, h)).collect();
        trials
            .into_iter()
            .zip(costs)
            .filter_map(|(h, c)| c.map(|c| (h, c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or_else(|| hints.to_vec(), |(h, _)| h)
    }

    /// A [`ModelFit`] of `effects`, judged against `reference` (the model it extends).
    fn model(
        &self,
        start: &DeviceConfig,
        effects: &[&'static EffectSpec],
        reference: Option<&ModelFit>,
        hints: &[(&'static str, f64)],
    ) -> ModelFit {
        let names: Vec<String> = effects.iter().map(|e| e.name.to_string()).collect();
        let label = if names.is_empty() { "baseline".to_string() } else { names.join(" + ") };
        let started = Instant::now();
        let hints = if effects.is_empty() { hints.to_vec() } else { self.scan(start, effects, hints) };
        let fitted = self.fit(start, effects, &hints);
        // A fit the token stopped is no failure of the model: it is not reported as one.
        if self.spec.cancel.is_cancelled() {
            return ModelFit { effects: names, fit: None, diagnosis: Vec::new(), gain: None, failure: None };
        }
        match fitted {
            Ok(fit) => {
                let diagnosis = diagnosis::diagnose(&fit, 0);
                let k_extra: usize = effects
                    .iter()
                    .filter(|e| reference.is_none_or(|r| !r.effects.iter().any(|n| n == e.name)))
                    .map(|e| e.parameters.iter().filter(|p| p.fitted).count())
                    .sum();
                let rest: Vec<f64> = diagnosis.iter().map(|d| d.rest_ratio).collect();
                let gain = reference.and_then(|r| r.fit.as_ref()).map(|rf| criterion::gain(rf, &fit, k_extra, &rest));
                (self.progress)(&format!(
                    "{label:<40} chi2/dof {:>8.4}  {}  ({:.1} s)",
                    fit.reduced_chi2,
                    gain.map_or(String::new(), |g| format!("gain {:>10.1}", g.gain)),
                    started.elapsed().as_secs_f64()
                ));
                ModelFit { effects: names, fit: Some(fit), diagnosis, gain, failure: None }
            }
            Err(reason) => {
                (self.progress)(&format!("{label:<40} fit failed: {reason}"));
                ModelFit { effects: names, fit: None, diagnosis: Vec::new(), gain: None, failure: Some(reason) }
            }
        }
    }
}

/// The configuration a model fit ends with: `start` with the fitted values and its effects on.
fn fitted_config(start: &DeviceConfig, m: &ModelFit) -> Result<DeviceConfig, String> {
    let mut c = start.clone();
    for name in &m.effects {
        if !c.effects_on().iter().any(|n| n == name) {
            c.enable_effect(name).map_err(|e| e.to_string())?;
        }
    }
    for v in m.values() {
        c.set(&v.path, v.value).map_err(|e| e.to_string())?;
    }
    Ok(c)
}

fn sort_by_gain(fits: &mut [ModelFit]) {
    fits.sort_by(|a, b| {
        let ga = a.gain.map_or(f64::NEG_INFINITY, |g| g.gain);
        let gb = b.gain.map_or(f64::NEG_INFINITY, |g| g.gain);
        gb.total_cmp(&ga)
    });
}

/// Runs the workflow on one test. `user` is the configuration as the user gave it (the
/// updated configuration is written from it), `test` carries it with the test's conditions.
pub fn discrepancy(
    user: &DeviceConfig,
    test: &TestInput,
    spec: &DiscrepancySpec,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<DiscrepancyResult, DiscrepancyError> {
    let started = Instant::now();
    let kind = test.config.test_kind();
    let measured: Vec<&str> = test
        .measured
        .channels
        .iter()
        .map(|c| c.name.as_str())
        .filter(|n| spec.channels.as_ref().is_none_or(|w| w.iter().any(|x| x == n)))
        .collect();
    let candidates: Vec<&'static EffectSpec> = candidate_effects(spec, kind)?
        .into_iter()
        .filter(|e| ONLY_IN.iter().all(|(name, ch)| *name != e.name || measured.contains(ch)))
        .collect();
    if !test.config.effects_on().is_empty() {
        return Err(DiscrepancyError::Input(format!(
            "{}: the configuration already has effects on ({}); the workflow starts from the model without them",
            user.source_name(),
            test.config.effects_on().join(", ")
        )));
    }
    let ordinary = if spec.ordinary.is_empty() { default_ordinary(kind) } else { spec.ordinary.clone() };
    // A path that cannot be fitted is bad input, refused before any run.
    for path in &ordinary {
        crate::workflows::calibrate::FitParameter::new(&test.config, path)
            .map_err(|e| DiscrepancyError::Input(e.to_string()))?;
        if path.starts_with("effects.") {
            return Err(DiscrepancyError::Input(format!(
                "--fit {path}: an effect's parameter is fitted with its effect, as a candidate, not as an ordinary parameter"
            )));
        }
    }
    let fitter = Fitter { test, spec, ordinary: ordinary.clone(), runs: AtomicUsize::new(0), progress };
    progress(&format!(
        "baseline: the test's conditions, then {} with the trigger and channel offsets",
        ordinary.join(", ")
    ));
    let stopped = |what: String| match spec.cancel.check() {
        Err(_) => Err(DiscrepancyError::Cancelled(format!("interrupted {what}; nothing was written"))),
        Ok(()) => Ok(()),
    };
    let baseline = fitter.model(&test.config, &[], None, &[]);
    stopped("during the baseline's fit".to_string())?;
    if baseline.fit.is_none() {
        return Err(DiscrepancyError::Fit(format!(
            "the baseline model cannot be fitted to {}: {}",
            test.measured.source,
            baseline.failure.clone().unwrap_or_default()
        )));
    };
    let disagreement_before = diagnosis::disagreement_text(&baseline.diagnosis, &spec.noise_test);
    let base_start = fitted_config(&test.config, &baseline).map_err(DiscrepancyError::Fit)?;
    // Round 1: every candidate on the baseline.
    let mut first: Vec<ModelFit> = candidates
        .iter()
        .map(|e| fitter.model(&base_start, &[*e], Some(&baseline), &start_hints(e, &baseline.diagnosis)))
        .collect();
    let done = first.iter().filter(|m| m.fit.is_some() || m.failure.is_some()).count();
    stopped(format!("after the baseline and {done} of the {} candidate fits", candidates.len()))?;
    sort_by_gain(&mut first);
    let significant = |m: &ModelFit| m.gain.is_some_and(|g| g.gain > spec.min_gain);
    let mut chosen = baseline.clone();
    let mut named: Vec<String> = Vec::new();
    let mut ambiguity = None;
    let mut second: Vec<ModelFit> = Vec::new();
    if let Some(best) = first.first().filter(|m| significant(m)) {
        chosen = best.clone();
        named = best.effects.clone();
        // A rival within the margin that also leaves noise is not told apart from the best.
        if let Some(rival) = first.get(1).filter(|r| ties(best, r, spec)) {
            // Where the separating run cannot be made, the tie is still reported.
            ambiguity = Some(separation(&test.config, best, rival, spec.rtol).unwrap_or_else(|_| Ambiguity {
                effects: [best.effects.join(" + "), rival.effects.join(" + ")],
                separating_channel: String::new(),
                separating_time_s: f64::NAN,
                separation_sigma: f64::NAN,
            }));
        }
        // Round 2: while the residual is not noise, a second effect on top.
        while named.len() < spec.max_effects && !chosen.is_noise(&spec.noise_test) && ambiguity.is_none() {
            let on: Vec<&'static EffectSpec> = named.iter().filter_map(|n| effect_spec(n)).collect();
            let start = fitted_config(&test.config, &chosen).map_err(DiscrepancyError::Fit)?;
            let mut round: Vec<ModelFit> = candidates
                .iter()
                .filter(|e| !named.iter().any(|n| n == e.name))
                .map(|e| {
                    let mut effects = on.clone();
                    effects.push(e);
                    fitter.model(&start, &effects, Some(&chosen), &start_hints(e, &chosen.diagnosis))
                })
                .collect();
            stopped(format!(
                "in the second round, after the baseline and the {} candidate fits of the first",
                candidates.len()
            ))?;
            sort_by_gain(&mut round);
            let next = round.first().filter(|m| significant(m)).cloned();
            second.extend(round);
            match next {
                Some(m) => {
                    named = m.effects.clone();
                    chosen = m;
                }
                None => break,
            }
        }
    }
    sort_by_gain(&mut second);
    let verdict = decide(
        !named.is_empty(),
        baseline.is_noise(&spec.noise_test),
        chosen.is_noise(&spec.noise_test),
        ambiguity.is_some(),
    );
    // Only a model that explains the data is named; otherwise the baseline stands and the
    // candidates are reported as tried.
    let (named_effects, updated) = match verdict {
        Verdict::EffectFound => {
            let cfg = fitted_config(user, &chosen).map_err(DiscrepancyError::Fit)?;
            (named, Some(cfg))
        }
        _ => (Vec::new(), None),
    };
    let disagreement_after = diagnosis::disagreement_text(&chosen.diagnosis, &spec.noise_test);
    Ok(DiscrepancyResult {
        test_name: test.name.clone(),
        verdict,
        baseline,
        candidates: first,
        second_round: second,
        chosen,
        named_effects,
        ambiguity,
        disagreement_before,
        disagreement_after,
        updated,
        spec: spec.clone(),
        wall_time_s: started.elapsed().as_secs_f64(),
        model_runs: fitter.runs.load(Ordering::Relaxed),
    })
}

/// Whether `rival` explains the test as well as `best`: both significant, the rival's residual
/// noise too, and their gains closer than the margin.
pub fn ties(best: &ModelFit, rival: &ModelFit, spec: &DiscrepancySpec) -> bool {
    let gain = |m: &ModelFit| m.gain.map_or(f64::NEG_INFINITY, |g| g.gain);
    gain(rival) > spec.min_gain
        && rival.is_noise(&spec.noise_test)
        && best.is_noise(&spec.noise_test)
        && gain(best) - gain(rival) < spec.ambiguity_margin
}

/// The verdict: `named` whether a significant model was kept, whether the baseline's and the
/// kept model's residuals are noise, and whether a rival ties with the kept one.
pub fn decide(named: bool, baseline_is_noise: bool, chosen_is_noise: bool, tie: bool) -> Verdict {
    match (named, baseline_is_noise, chosen_is_noise, tie) {
        (false, true, _, _) => Verdict::NoMissingEffect,
        (false, false, _, _) => Verdict::Unexplained,
        // The least bad candidate is not named when it does not explain the test.
        (true, _, false, _) => Verdict::Unexplained,
        (true, _, true, true) => Verdict::Ambiguous,
        (true, _, true, false) => Verdict::EffectFound,
    }
}

/// Where the fitted models of two candidates differ most against each channel's noise (the
/// measured one where the test has it, else the synthetic firings' default level): the
/// measurement that would tell them apart.
fn separation(test_config: &DeviceConfig, a: &ModelFit, b: &ModelFit, rtol: f64) -> Result<Ambiguity, String> {
    let run = |m: &ModelFit| -> Result<crate::model::simulate::RunResult, String> {
        let cfg = fitted_config(test_config, m)?;
        let device = Device::from_config(&cfg).map_err(|e| e.to_string())?;
        let t_end = m
            .fit
            .as_ref()
            .map(|f| {
                let last =
                    f.problem.tests[0].channels.iter().filter_map(|c| c.times_s.last().copied()).fold(0.0, f64::max);
                last + f.tests[0].trigger_offset_s
            })
            .filter(|t| *t > 0.0)
            .unwrap_or(0.05);
        let n = 2000;
        let times: Vec<f64> = (0..n).map(|i| t_end * i as f64 / (n - 1) as f64).collect();
        let mut options = RunOptions::new(Formulation::Ida, rtol);
        options.stop_at_e4 = false;
        options.t_end_s = Some(t_end * (1.0 + 1e-9) + 1e-9);
        simulate_at(&device, &options, &times).map_err(|e| e.to_string())
    };
    let (ra, rb) = (run(a)?, run(b)?);
    let measured: Vec<(String, f64)> = a
        .fit
        .as_ref()
        .map(|f| f.problem.tests[0].channels.iter().map(|c| (c.name.clone(), c.noise.sigma())).collect())
        .unwrap_or_default();
    let mut best = (String::new(), 0.0, 0.0);
    for info in CHANNELS.iter() {
        let (Some(ca), Some(cb)) = (ra.grid.channel(info.archive_channel), rb.grid.channel(info.archive_channel))
        else {
            continue;
        };
        let peak = ca.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let sigma = measured
            .iter()
            .find(|(n, _)| n == info.name)
            .map_or_else(|| crate::workflows::synth::default_sigma(info.name, peak), |(_, s)| *s);
        if sigma.is_nan() || sigma <= 0.0 {
            continue;
        }
        for (i, (x, y)) in ca.iter().zip(cb).enumerate() {
            let d = (x - y).abs() / sigma;
            if d > best.2 {
                best = (info.name.to_string(), ra.grid.time_s.get(i).copied().unwrap_or(0.0), d);
            }
        }
    }
    Ok(Ambiguity {
        effects: [a.effects.join(" + "), b.effects.join(" + ")],
        separating_channel: best.0,
        separating_time_s: best.1,
        separation_sigma: best.2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DeviceConfig;

    #[test]
    fn verdicts_follow_the_noise_tests() {
        assert_eq!(decide(false, true, true, false), Verdict::NoMissingEffect);
        assert_eq!(decide(false, false, false, false), Verdict::Unexplained);
        assert_eq!(decide(true, false, false, false), Verdict::Unexplained);
        assert_eq!(decide(true, false, true, true), Verdict::Ambiguous);
        assert_eq!(decide(true, false, true, false), Verdict::EffectFound);
    }

    fn fit_with_gain(name: &str, gain: f64, noise: bool) -> ModelFit {
        use diagnosis::{ChannelDiagnosis, Stretch};
        let whole = if noise {
            Stretch { n: 1000, chi2: 1000.0, rms_sigma: 1.0, ..Default::default() }
        } else {
            Stretch { n: 1000, chi2: 4000.0, rms_sigma: 2.0, excess_z: 67.0, ..Default::default() }
        };
        ModelFit {
            effects: vec![name.to_string()],
            fit: None,
            diagnosis: vec![ChannelDiagnosis {
                channel: "p_pl_pa".into(),
                unit: "Pa".into(),
                noise_sigma: 1.0,
                rest_ratio: 1.0,
                rest_rho1: 0.0,
                whole,
                phases: Vec::new(),
                peak: None,
            }],
            gain: Some(criterion::Gain { delta_chi2: gain, delta_chi2_eff: gain, n_eff: 1000.0, k_extra: 1, gain }),
            failure: None,
        }
    }

    #[test]
    fn a_tie_needs_two_significant_candidates_that_both_leave_noise() {
        let spec = DiscrepancySpec::default();
        let best = fit_with_gain("seal_blowby", 500.0, true);
        assert!(best.is_noise(&spec.noise_test));
        assert!(ties(&best, &fit_with_gain("condensed_phase", 495.0, true), &spec));
        // Told apart by more than the margin.
        assert!(!ties(&best, &fit_with_gain("condensed_phase", 400.0, true), &spec));
        // The rival leaves structure: it does not explain the test.
        assert!(!ties(&best, &fit_with_gain("condensed_phase", 499.0, false), &spec));
        // Neither is significant.
        assert!(!ties(&fit_with_gain("a", 8.0, true), &fit_with_gain("b", 7.0, true), &spec));
        // A failed fit never explains anything.
        let mut failed = fit_with_gain("condensed_phase", 499.0, true);
        failed.failure = Some("the model cannot be run".into());
        assert!(!ties(&best, &failed, &spec));
    }

    #[test]
    fn every_fitted_effect_parameter_has_a_scan_inside_its_range() {
        let cfg = DeviceConfig::reference();
        for e in EFFECTS.iter().filter(|e| e.candidate) {
            let first = e.parameters.iter().find(|p| p.fitted).expect("a candidate fits a parameter");
            let values = scan_values(first.path).unwrap_or_else(|| panic!("{} has no scan", first.path));
            let spec = crate::config::spec(first.path).unwrap();
            assert!(values.len() >= 4, "{}", first.path);
            for v in values {
                assert!(spec.range.contains(*v), "{} = {v} outside {}", first.path, spec.range.describe());
            }
            let _ = &cfg;
        }
    }
}
