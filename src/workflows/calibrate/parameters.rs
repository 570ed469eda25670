//! The parameters a calibration fits: each a dotted path of the device file, bounded by the
//! schema's range, and moved by the optimiser through a transform that keeps it inside.
//!
//! The optimiser works on an unbounded variable `u`. A parameter bounded below only (the
//! usual physical `> 0` or `>= 0`) is `p = p0 exp(u)`: equal steps are equal relative changes,
//! which suits coefficients spanning decades, and the bound is never reached. A parameter with
//! two finite bounds is `p = lo + (hi - lo) (1 + sin u) / 2` (the MINUIT transform). One with no
//! bound is `p = p0 + s u` with `s = max(|p0|, 1)`.

use crate::config::{spec, DeviceConfig, ParamSpec};

use super::CalibrationError;

/// How `u` maps onto the parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transform {
    /// `p = scale exp(u)` plus the lower bound `lo`: `p = lo + (p0 - lo) exp(u)`.
    LogAbove { lo: f64, scale: f64 },
    /// `p = lo + (hi - lo) (1 + sin u) / 2`.
    Sine { lo: f64, hi: f64 },
    /// `p = p0 + scale u`.
    Linear { p0: f64, scale: f64 },
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct FitParameter {
    pub path: &'static str,
    pub unit: &'static str,
    pub spec: &'static ParamSpec,
    /// Value in the starting configuration, SI.
    pub start: f64,
    pub transform: Transform,
}

impl FitParameter {
    /// The parameter at `path` of `config`, starting from its value there.
    pub fn new(config: &DeviceConfig, path: &str) -> Result<FitParameter, CalibrationError> {
        let spec = spec(path).ok_or_else(|| CalibrationError::Parameter {
            path: path.to_string(),
            reason: match crate::config::suggest_path(path, crate::config::SCHEMA.iter().map(|s| s.path)) {
                Some(s) => format!("no such parameter (did you mean `{s}`?)"),
                None => "no such parameter (pdd check --help lists where the paths are documented)".to_string(),
            },
        })?;
        if spec.range.integer {
            return Err(CalibrationError::Parameter {
                path: path.to_string(),
                reason: "is a whole number (a count), which a least-squares fit cannot move; fit a continuous parameter, or compare runs at each count".to_string(),
            });
        }
        let start = config
            .get(path)
            .map_err(|e| CalibrationError::Parameter { path: path.to_string(), reason: e.to_string() })?;
        let r = &spec.range;
        let transform = if r.min.is_finite() && r.max.is_finite() {
            Transform::Sine { lo: r.min, hi: r.max }
        } else if r.min.is_finite() {
            if start <= r.min {
                return Err(CalibrationError::Parameter {
                    path: path.to_string(),
                    reason: format!(
                        "starts on its lower bound {} {}, from where a relative step cannot move it; start it above",
                        r.min, spec.unit
                    ),
                });
            }
            Transform::LogAbove { lo: r.min, scale: start - r.min }
        } else {
            Transform::Linear { p0: start, scale: start.abs().max(1.0) }
        };
        Ok(FitParameter { path: spec.path, unit: spec.unit, spec, start, transform })
    }

    /// The optimiser's variable for the value `p`.
    pub fn to_internal(&self, p: f64) -> f64 {
        match self.transform {
            Transform::LogAbove { lo, scale } => ((p - lo) / scale).ln(),
            Transform::Sine { lo, hi } => (2.0 * (p - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0).asin(),
            Transform::Linear { p0, scale } => (p - p0) / scale,
        }
    }

    /// The value for the optimiser's variable `u`, kept strictly inside an open bound.
    pub fn from_internal(&self, u: f64) -> f64 {
        let r = &self.spec.range;
        let p = match self.transform {
            Transform::LogAbove { lo, scale } => lo + scale * u.exp(),
            Transform::Sine { lo, hi } => lo + (hi - lo) * (1.0 + u.sin()) / 2.0,
            Transform::Linear { p0, scale } => p0 + scale * u,
        };
        // sin reaches its bounds exactly; an open bound is then moved inside by one ulp-ish step.
        let span = (r.max - r.min).abs();
        let nudge = if span.is_finite() { span * 1e-12 } else { p.abs() * 1e-12 };
        if r.min_open && p <= r.min {
            r.min + nudge
        } else if r.max_open && p >= r.max {
            r.max - nudge
        } else {
            p
        }
    }

    /// dp/du at `u`.
    pub fn derivative(&self, u: f64) -> f64 {
        match self.transform {
            Transform::LogAbove { scale, .. } => scale * u.exp(),
            Transform::Sine { lo, hi } => (hi - lo) * u.cos() / 2.0,
            Transform::Linear { scale, .. } => scale,
        }
    }

    /// Short name for tables: the last path component (`gas_generator.orifices.Cd` -> `Cd`).
    pub fn short_name(&self) -> &'static str {
        self.path.rsplit('.').next().unwrap_or(self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_invert_and_keep_bounds() {
        let cfg = DeviceConfig::reference();
        for path in ["gas_generator.orifices.Cd", "gas_generator.heat.hc_GG", "gas_generator.propellant.beta0"] {
            let p = FitParameter::new(&cfg, path).unwrap();
            let u = p.to_internal(p.start);
            assert!((p.from_internal(u) - p.start).abs() <= 1e-12 * p.start.abs(), "{path}");
            for u in [-50.0, -3.0, 0.0, 3.0, 50.0] {
                let v = p.from_internal(u);
                assert!(p.spec.range.contains(v), "{path}: {v} out of {}", p.spec.range.describe());
            }
            // The derivative is the transform's slope.
            let u = p.to_internal(p.start) + 0.1;
            let h = 1e-6;
            let fd = (p.from_internal(u + h) - p.from_internal(u - h)) / (2.0 * h);
            assert!((fd - p.derivative(u)).abs() <= 1e-6 * fd.abs().max(1e-12), "{path}: {fd} vs {}", p.derivative(u));
        }
    }

    #[test]
    fn counts_and_unknown_paths_are_refused_by_name() {
        let cfg = DeviceConfig::reference();
        let e = FitParameter::new(&cfg, "gas_generator.initiators.n_init").unwrap_err().to_string();
        assert!(e.contains("n_init") && e.contains("whole number"), "{e}");
        let e = FitParameter::new(&cfg, "gas_generator.orifices.Cdd").unwrap_err().to_string();
        assert!(e.contains("did you mean `gas_generator.orifices.Cd`"), "{e}");
    }
}
