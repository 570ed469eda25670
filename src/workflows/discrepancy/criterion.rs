//! The criterion that ranks the candidates: the Bayesian information criterion of the
//! weighted residual, with the sample count replaced by an effective one.
//!
//! Residuals of real firings are autocorrelated: a model error is smooth, and a sensor's
//! noise is rarely white. Counted as independent, n correlated samples overstate the evidence
//! by about (1 + rho1)/(1 - rho1) (for an AR(1) residual of lag-1 autocorrelation rho1), and a
//! criterion would name effects in pure noise. So each channel's χ² difference is scaled by
//! the independence (1 - rho1)/(1 + rho1) of the larger model's residual on that channel
//! (what is left once the candidate is in, which is noise when it is the right one), and the
//! penalty is k ln(n_eff) with n_eff the effective sample count. docs/effects.md derives it.

use crate::workflows::calibrate::CalibrationResult;

use super::diagnosis::Stretch;

/// A candidate's gain over the model it extends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain {
    /// χ² of the reference minus χ² of the candidate, over the samples both weight fully.
    pub delta_chi2: f64,
    /// The same scaled by each channel's independence.
    pub delta_chi2_eff: f64,
    /// Effective sample count.
    pub n_eff: f64,
    /// Parameters the candidate adds.
    pub k_extra: usize,
    /// delta_chi2_eff - k_extra ln(n_eff): the decrease of the effective BIC. Above the
    /// workflow's `min_gain` (10 by default: "very strong" evidence on Kass and Raftery's scale
    /// of 2 ln B) the candidate is significant.
    pub gain: f64,
}

/// The residuals in noise units of channel `c` of the one test of `r`, all samples (the
/// weights say which count).
fn residuals(r: &CalibrationResult, c: usize) -> (Vec<f64>, &[f64]) {
    let ch = &r.problem.tests[0].channels[c];
    let sigma = ch.noise.sigma();
    let offset = r.tests[0].channels[c].offset;
    let m = &r.curves_after.model[0][c];
    (ch.values.iter().zip(m).map(|(y, m)| (m + offset - y) / sigma).collect(), &r.curves_after.weights[0][c])
}

/// The gain of `candidate` over `reference` (fits of the same test and channels), which adds
/// `k_extra` parameters. Both residuals are in the reference's noise units, so the χ² compare.
///
/// `rest_ratio[c]` is channel c's noise at rest over its weighting level
/// ([`super::diagnosis::ChannelDiagnosis::rest_ratio`]): the χ² differences are counted in units
/// of the sensor's own noise, so that noise the high-pass estimate underrates does not pass for
/// evidence.
pub fn gain(reference: &CalibrationResult, candidate: &CalibrationResult, k_extra: usize, rest_ratio: &[f64]) -> Gain {
    let (mut d, mut d_eff, mut n_eff) = (0.0, 0.0, 0.0);
    let channels = reference.problem.tests[0].channels.len().min(candidate.problem.tests[0].channels.len());
    for c in 0..channels {
        let (ra, wa) = residuals(reference, c);
        let (rb, wb) = residuals(candidate, c);
        // The noise units of the reference for both (the estimate does not depend on the model).
        let scale =
            candidate.problem.tests[0].channels[c].noise.sigma() / reference.problem.tests[0].channels[c].noise.sigma();
        let both: Vec<usize> = (0..ra.len().min(rb.len())).filter(|&i| wa[i] >= 1.0 && wb[i] >= 1.0).collect();
        let chi_a: f64 = both.iter().map(|&i| ra[i] * ra[i]).sum();
        let chi_b: f64 = both.iter().map(|&i| (rb[i] * scale).powi(2)).sum();
        let tail: Vec<f64> = both.iter().map(|&i| rb[i]).collect();
        let ratio = rest_ratio.get(c).copied().unwrap_or(1.0).max(1.0);
        let f = Stretch::of(&tail).independence() / (ratio * ratio);
        d += chi_a - chi_b;
        d_eff += f * (chi_a - chi_b);
        n_eff += f * ratio * ratio * both.len() as f64;
    }
    let n_eff = n_eff.max(1.0);
    Gain { delta_chi2: d, delta_chi2_eff: d_eff, n_eff, k_extra, gain: d_eff - k_extra as f64 * n_eff.ln() }
}
