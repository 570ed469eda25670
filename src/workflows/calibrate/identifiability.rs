//! What the data determine: the covariance of the fitted quantities, their correlations, and
//! the directions in parameter space along which the fit does not change.
//!
//! With J the Jacobian of the weighted residuals with respect to the fitted quantities in
//! their own units, the information matrix is `F = JᵀJ`, and the covariance `s² F⁻¹`, with
//! `s²` the χ² per degree of freedom at the end (1 when the noise levels are right; larger
//! when the model leaves structure, which then widens the errors honestly). The matrix is
//! scaled to unit diagonal, `C = D⁻¹ F D⁻¹`, `D = diag(F)^½`, whose eigenvalues compare the
//! directions on one scale: an eigenvalue below [`NULL_RATIO`] times the largest is a
//! direction the data cannot see. Its parameters get no standard error, and the direction is
//! named, as the combination the data do determine when it is a product of powers (e.g. an
//! orifice discharge coefficient and diameter enter only as `Cd D²`).

use nalgebra_lm::{DMatrix, SymmetricEigen};

use super::problem::{Evaluation, Problem, TRIGGER_SCALE_S};

/// Eigenvalue ratio below which a direction counts as undetermined. The Jacobian comes from
/// finite differences of runs at rtol ~1e-9 with steps ~1e-5, so its entries carry relative
/// errors of about 1e-4, and an exact degeneracy shows as a ratio of about 1e-8; real,
/// weakly determined directions lie well above 1e-6.
pub const NULL_RATIO: f64 = 1e-6;

/// Correlation above which two parameters are reported as hard to separate.
pub const STRONG_CORRELATION: f64 = 0.95;

/// A direction the data do not determine.
#[derive(Debug, Clone, PartialEq)]
pub struct Unidentified {
    /// The quantities taking part, with their share of the direction (relative change, largest 1).
    pub members: Vec<(String, f64)>,
    pub eigenvalue_ratio: f64,
    /// In words.
    pub message: String,
}

/// The result of the analysis, over every fitted quantity (parameters, trigger offsets,
/// channel offsets, in the fit vector's order).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Identifiability {
    pub names: Vec<String>,
    /// In each quantity's own unit; None when it takes part in an undetermined direction.
    pub standard_error: Vec<Option<f64>>,
    pub correlation: Vec<Vec<f64>>,
    pub unidentified: Vec<Unidentified>,
    /// Pairs of parameters with |correlation| above [`STRONG_CORRELATION`].
    pub strong_correlations: Vec<(String, String, f64)>,
    /// The smallest over the largest eigenvalue of the scaled information matrix.
    pub eigenvalue_ratio: f64,
}

/// Names of the fit vector's entries.
pub fn names(problem: &Problem) -> Vec<String> {
    let mut names: Vec<String> = problem.parameters.iter().map(|p| p.path.to_string()).collect();
    for t in &problem.tests {
        if t.trigger_index.is_some() {
            names.push(format!("trigger offset of {}", t.name));
        }
        for (c, ch) in t.channels.iter().enumerate() {
            if t.offset_index[c].is_some() {
                names.push(format!("offset of {} in {}", ch.name, t.name));
            }
        }
    }
    names
}

/// Analyses the Jacobian `jac` (column-major, of the fit vector) at `x`.
pub fn analyse(problem: &Problem, x: &[f64], jac: &[f64], at: &Evaluation) -> Identifiability {
    let n = problem.n_fit;
    let m = at.residuals.len();
    let names = names(problem);
    // d(internal)/d(own unit) per column.
    let mut per_unit = vec![1.0; n];
    let mut values = vec![0.0; n];
    for (k, p) in problem.parameters.iter().enumerate() {
        per_unit[k] = 1.0 / p.derivative(x[k]);
        values[k] = p.from_internal(x[k]);
    }
    for t in &problem.tests {
        if let Some(k) = t.trigger_index {
            per_unit[k] = 1.0 / TRIGGER_SCALE_S;
        }
        for (c, ch) in t.channels.iter().enumerate() {
            if let Some(k) = t.offset_index[c] {
                per_unit[k] = 1.0 / ch.noise.sigma();
            }
        }
    }
    let j = DMatrix::from_fn(m, n, |r, c| jac[c * m + r] * per_unit[c]);
    let info = j.transpose() * &j;
    let d: Vec<f64> = (0..n).map(|k| info[(k, k)].sqrt()).collect();
    let scaled =
        DMatrix::from_fn(n, n, |a, b| if d[a] > 0.0 && d[b] > 0.0 { info[(a, b)] / (d[a] * d[b]) } else { 0.0 });
    let cost: f64 = at.residuals.iter().map(|r| r * r).sum();
    let used = at.weights.iter().flatten().flatten().filter(|w| **w > 0.0).count()
        + problem.tests.iter().map(|t| t.discontinuities.len()).sum::<usize>();
    let s2 = (cost / used.saturating_sub(n).max(1) as f64).max(f64::MIN_POSITIVE);
    let eig = SymmetricEigen::new(scaled);
    let lmax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let lmin = eig.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
    let eigenvalue_ratio = if lmax > 0.0 { lmin.max(0.0) / lmax } else { 0.0 };
    let mut undetermined = vec![false; n];
    for k in 0..n {
        if d[k] == 0.0 {
            undetermined[k] = true;
        }
    }
    let mut unidentified = Vec::new();
    // The pseudo-inverse over the determined directions.
    let mut pinv = DMatrix::<f64>::zeros(n, n);
    for (e, lambda) in eig.eigenvalues.iter().enumerate() {
        let v = eig.eigenvectors.column(e);
        if *lambda > NULL_RATIO * lmax {
            pinv += (v * v.transpose()) / *lambda;
            continue;
        }
        // Relative changes along the direction: δq_k = v_k / D_k; for the parameters, as
        // fractions of their values.
        let rel: Vec<f64> = (0..n)
            .map(|k| {
                if d[k] == 0.0 {
                    0.0
                } else if k < problem.parameters.len() {
                    v[k] / d[k] / values[k].abs().max(f64::MIN_POSITIVE)
                } else {
                    v[k] / d[k]
                }
            })
            .collect();
        let members_idx: Vec<usize> = (0..n).filter(|k| v[*k].abs() > 0.2).collect();
        for &k in &members_idx {
            undetermined[k] = true;
        }
        let top = members_idx.iter().map(|k| rel[*k].abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        let members: Vec<(String, f64)> = members_idx.iter().map(|&k| (names[k].clone(), rel[k] / top)).collect();
        let message = describe_direction(problem, &members_idx, &rel, &names);
        unidentified.push(Unidentified { members, eigenvalue_ratio: lambda.max(0.0) / lmax, message });
    }
    let mut standard_error = vec![None; n];
    let mut correlation = vec![vec![0.0; n]; n];
    for a in 0..n {
        for b in 0..n {
            let c = pinv[(a, b)];
            let (ca, cb) = (pinv[(a, a)], pinv[(b, b)]);
            correlation[a][b] = if ca > 0.0 && cb > 0.0 { c / (ca * cb).sqrt() } else { f64::NAN };
        }
        if !undetermined[a] && d[a] > 0.0 && pinv[(a, a)] > 0.0 {
            standard_error[a] = Some((s2 * pinv[(a, a)]).sqrt() / d[a]);
        }
    }
    let mut strong_correlations = Vec::new();
    let np = problem.parameters.len();
    for a in 0..np {
        for b in a + 1..np {
            let r = correlation[a][b];
            if r.abs() > STRONG_CORRELATION && !(undetermined[a] && undetermined[b]) {
                strong_correlations.push((names[a].clone(), names[b].clone(), r));
            }
        }
    }
    Identifiability { names, standard_error, correlation, unidentified, strong_correlations, eigenvalue_ratio }
}

/// A direction in words: for two parameters, the product of powers they enter as.
fn describe_direction(problem: &Problem, members: &[usize], rel: &[f64], names: &[String]) -> String {
    let np = problem.parameters.len();
    let short = |k: usize| -> String {
        if k < np {
            problem.parameters[k].short_name().to_string()
        } else {
            names[k].clone()
        }
    };
    match members {
        [] => "a combination of the fitted quantities is not determined by the data".to_string(),
        [k] => format!("the data do not determine {} (the residuals do not depend on it)", names[*k]),
        [a, b] if *a < np && *b < np => {
            // Along δln a = ra, δln b = rb nothing changes, so a^α b^β with α ra + β rb = 0
            // is what the data see: α = rb, β = -ra, scaled to the smaller exponent 1.
            let (alpha, beta) = (rel[*b], -rel[*a]);
            let small = alpha.abs().min(beta.abs()).max(f64::MIN_POSITIVE);
            let (alpha, beta) = (alpha / small, beta / small);
            let power = |name: String, e: f64| -> String {
                let r = (e * 2.0).round() / 2.0;
                let e = if (e - r).abs() < 0.05 { r } else { e };
                if (e - 1.0).abs() < 1e-9 {
                    name
                } else if e.fract() == 0.0 {
                    format!("{name}^{}", e as i64)
                } else {
                    format!("{name}^{e:.2}")
                }
            };
            let (sa, sb) = (alpha.signum(), beta.signum());
            let combination = if sa == sb {
                format!("{} {}", power(short(*a), alpha.abs()), power(short(*b), beta.abs()))
            } else {
                format!("{} / {}", power(short(*a), alpha.abs()), power(short(*b), beta.abs()))
            };
            format!(
                "{} and {} cannot be separated: they enter only as the combination {combination}, which the data determine; fix one of them",
                names[*a], names[*b]
            )
        }
        many => {
            let parts: Vec<String> = many.iter().map(|k| format!("{} {:+.3}", short(*k), rel[*k])).collect();
            format!(
                "{} cannot be separated: changing them together in the proportions ({}) leaves the fit unchanged; fix all but one",
                many.iter().map(|k| names[*k].clone()).collect::<Vec<_>>().join(", "),
                parts.join(", ")
            )
        }
    }
}
