//! The dispersion file (`pddsim-dispersion/1`, docs/montecarlo.md): a distribution for any
//! parameter by dotted path, in a unit of the parameter, and optional correlations; and the
//! draw of run i's inputs from a stream that depends on (seed, i) alone.
//!
//! A draw: k standard normals `z` from ChaCha8 seeded by `seed_from_u64(seed)` on stream `i`
//! (the counter-based stream of run i: the same inputs whatever the thread count, the order
//! of the runs or the shard), correlated by the Cholesky factor `L` of the correlation matrix
//! (`z_c = L z`, a Gaussian copula), then each parameter's marginal from its own `z_c`: the
//! normal and lognormal directly (`mean + sigma z`, `median exp(sigma_ln z)`), the others by
//! their inverse distribution function at `u = Phi(z_c)`. Without correlations `L = I` and
//! each parameter has its own independent normal.

use nalgebra::DMatrix;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::{Map, Value};
use statrs::distribution::{ContinuousCDF, Normal};

use crate::config::{spec, units, DeviceConfig};

/// The `format` of a dispersion file.
pub const FORMAT: &str = "pddsim-dispersion/1";

/// A distribution, in the parameter's SI unit.
#[derive(Debug, Clone, PartialEq)]
pub enum Marginal {
    Normal {
        mean: f64,
        sigma: f64,
    },
    /// A normal cut to [min, max] (drawn by the inverse distribution function, never rejected).
    TruncatedNormal {
        mean: f64,
        sigma: f64,
        min: f64,
        max: f64,
    },
    Uniform {
        min: f64,
        max: f64,
    },
    Triangular {
        min: f64,
        mode: f64,
        max: f64,
    },
    /// `median exp(sigma_ln z)`: `sigma_ln` is the standard deviation of the logarithm.
    Lognormal {
        median: f64,
        sigma_ln: f64,
    },
}

impl Marginal {
    /// The kind as the file spells it.
    pub fn kind(&self) -> &'static str {
        match self {
            Marginal::Normal { .. } => "normal",
            Marginal::TruncatedNormal { .. } => "truncated_normal",
            Marginal::Uniform { .. } => "uniform",
            Marginal::Triangular { .. } => "triangular",
            Marginal::Lognormal { .. } => "lognormal",
        }
    }

    /// The value at the standard normal `z` (the copula's coordinate of this parameter).
    pub fn at(&self, z: f64) -> f64 {
        let phi = Normal::standard();
        match *self {
            Marginal::Normal { mean, sigma } => mean + sigma * z,
            Marginal::Lognormal { median, sigma_ln } => median * (sigma_ln * z).exp(),
            Marginal::TruncatedNormal { mean, sigma, min, max } => {
                let (a, b) = (phi.cdf((min - mean) / sigma), phi.cdf((max - mean) / sigma));
                let u = a + phi.cdf(z) * (b - a);
                (mean + sigma * phi.inverse_cdf(u)).clamp(min, max)
            }
            Marginal::Uniform { min, max } => min + phi.cdf(z) * (max - min),
            Marginal::Triangular { min, mode, max } => {
                let u = phi.cdf(z);
                let c = (mode - min) / (max - min);
                if u < c {
                    min + (u * (max - min) * (mode - min)).sqrt()
                } else {
                    max - ((1.0 - u) * (max - min) * (max - mode)).sqrt()
                }
            }
        }
    }

    /// The distribution's mean and standard deviation (SI), for the docs and the report.
    pub fn mean_and_sigma(&self) -> (f64, f64) {
        match *self {
            Marginal::Normal { mean, sigma } => (mean, sigma),
            Marginal::Lognormal { median, sigma_ln } => {
                let s2 = sigma_ln * sigma_ln;
                (median * (s2 / 2.0).exp(), median * ((s2.exp() - 1.0) * s2.exp()).sqrt())
            }
            Marginal::TruncatedNormal { mean, sigma, min, max } => {
                let n = Normal::standard();
                let (a, b) = ((min - mean) / sigma, (max - mean) / sigma);
                let pdf = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
                let z = n.cdf(b) - n.cdf(a);
                let m = mean + sigma * (pdf(a) - pdf(b)) / z;
                let v = sigma * sigma * (1.0 + (a * pdf(a) - b * pdf(b)) / z - ((pdf(a) - pdf(b)) / z).powi(2));
                (m, v.sqrt())
            }
            Marginal::Uniform { min, max } => (0.5 * (min + max), (max - min) / 12f64.sqrt()),
            Marginal::Triangular { min, mode, max } => {
                let v = (min * min + mode * mode + max * max - min * mode - min * max - mode * max) / 18.0;
                ((min + mode + max) / 3.0, v.sqrt())
            }
        }
    }
}

/// One dispersed parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Dispersed {
    pub path: String,
    /// The parameter's SI unit (every value here is in it).
    pub si_unit: &'static str,
    /// The unit the file wrote the values in.
    pub unit: String,
    /// The device's value (SI), which an omitted mean, mode or median takes.
    pub nominal: f64,
    pub marginal: Marginal,
    /// Where the tolerance comes from (free text, optional).
    pub source: String,
}

/// A dispersion: the parameters, their correlation matrix and its Cholesky factor.
#[derive(Debug, Clone, PartialEq)]
pub struct Dispersion {
    pub name: String,
    pub description: String,
    pub parameters: Vec<Dispersed>,
    /// Correlation matrix, row-major k x k (identity without correlations).
    pub correlation: Vec<f64>,
    /// Its lower Cholesky factor, row-major.
    cholesky: Vec<f64>,
    /// The file as read (the archive keeps it).
    pub json: String,
}

/// A number to six significant digits without trailing zeros or conversion noise (-26.85, not
/// -26.850000000000023): for messages.
fn short(x: f64) -> String {
    format!("{x:.5e}").parse::<f64>().map_or_else(|_| x.to_string(), |v| v.to_string())
}

fn err(source: &str, at: &str, message: impl std::fmt::Display) -> String {
    format!("{source}: {at}: {message}")
}

/// The number fields of one parameter, in its `unit` (affine for a value, the scale only for a
/// width or sigma).
struct Fields<'a> {
    source: &'a str,
    at: String,
    obj: &'a Map<String, Value>,
    unit: String,
    si_unit: &'static str,
}

impl Fields<'_> {
    fn raw(&self, key: &str) -> Result<Option<f64>, String> {
        match self.obj.get(key) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => match v.as_f64() {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(err(self.source, &format!("{}.{key}", self.at), format!("{v} is not a finite number"))),
            },
        }
    }
    fn convert(&self, x: f64, scale_only: bool) -> Result<f64, String> {
        let bad = || {
            err(
                self.source,
                &format!("{}.unit", self.at),
                format!(
                    "`{}` is not a unit of this parameter (SI unit {}; accepted: {})",
                    self.unit,
                    self.si_unit,
                    units::accepted(self.si_unit).join(", ")
                ),
            )
        };
        let one = units::to_si(1.0, &self.unit, self.si_unit).ok_or_else(bad)?;
        let zero = units::to_si(0.0, &self.unit, self.si_unit).ok_or_else(bad)?;
        Ok(if scale_only { x * (one - zero) } else { zero + x * (one - zero) })
    }
    /// An SI value in the file's unit (for messages).
    fn in_file_unit(&self, si: f64) -> Option<f64> {
        let one = units::to_si(1.0, &self.unit, self.si_unit)?;
        let zero = units::to_si(0.0, &self.unit, self.si_unit)?;
        (self.unit != self.si_unit).then(|| (si - zero) / (one - zero))
    }
    /// A value (mean, min, ...) in SI, if present.
    fn value(&self, key: &str) -> Result<Option<f64>, String> {
        self.raw(key)?.map(|x| self.convert(x, false)).transpose()
    }
    /// A width (sigma, half_width) in SI, if present; must be positive.
    fn width(&self, key: &str) -> Result<Option<f64>, String> {
        match self.raw(key)? {
            None => Ok(None),
            Some(x) if x > 0.0 => Ok(Some(self.convert(x, true)?.abs())),
            Some(x) => Err(err(self.source, &format!("{}.{key}", self.at), format!("{x} must be positive"))),
        }
    }
    fn need(&self, key: &str, v: Option<f64>) -> Result<f64, String> {
        let or = match key {
            "sigma" => " (or `sigma_rel`, a fraction of the mean)",
            "min" | "max" => " (give `min` and `max`, or `half_width` about the centre)",
            _ => "",
        };
        v.ok_or_else(|| err(self.source, &self.at, format!("`{key}` is missing{or}")))
    }
}

const PARAMETER_KEYS: [&str; 14] = [
    "path",
    "distribution",
    "unit",
    "mean",
    "sigma",
    "sigma_rel",
    "min",
    "max",
    "half_width",
    "mode",
    "median",
    "sigma_ln",
    "source",
    "description",
];

impl Dispersion {
    /// Reads a dispersion file's text against the device it disperses: every path must be a
    /// real parameter the device holds, every value in a unit of it and inside its allowed
    /// range; the correlation matrix must be symmetric positive definite. Messages name the
    /// file, the parameter's index and path, and the field.
    pub fn parse(text: &str, source: &str, device: &DeviceConfig) -> Result<Dispersion, String> {
        let root: Value = serde_json::from_str(text).map_err(|e| format!("{source}: not valid JSON: {e}"))?;
        let Value::Object(root_obj) = &root else {
            return Err(format!("{source}: a dispersion file is a JSON object (docs/montecarlo.md)"));
        };
        for key in root_obj.keys() {
            if !["format", "name", "description", "parameters", "correlations"].contains(&key.as_str()) {
                return Err(err(
                    source,
                    key,
                    "unknown key (expected format, name, description, parameters, correlations)",
                ));
            }
        }
        match root_obj.get("format").and_then(Value::as_str) {
            Some(FORMAT) => {}
            Some(other) => return Err(err(source, "format", format!("`{other}` is not \"{FORMAT}\""))),
            None => {
                return Err(err(
                    source,
                    "format",
                    format!("missing: a dispersion file starts with \"format\": \"{FORMAT}\""),
                ))
            }
        }
        let text_field = |k: &str| root_obj.get(k).and_then(Value::as_str).unwrap_or("").to_string();
        let list = root_obj
            .get("parameters")
            .and_then(Value::as_array)
            .filter(|l| !l.is_empty())
            .ok_or_else(|| err(source, "parameters", "a non-empty list of dispersed parameters is required"))?;
        let mut parameters: Vec<Dispersed> = Vec::new();
        for (i, item) in list.iter().enumerate() {
            let at = format!("parameters[{i}]");
            let obj = item.as_object().ok_or_else(|| err(source, &at, "expected an object"))?;
            let path = obj
                .get("path")
                .and_then(Value::as_str)
                .ok_or_else(|| err(source, &at, "`path` (the parameter's dotted path) is missing"))?;
            let at = format!("{at} ({path})");
            if let Some(k) = obj.keys().find(|k| !PARAMETER_KEYS.contains(&k.as_str())) {
                return Err(err(source, &at, format!("unknown key `{k}` (accepted: {})", PARAMETER_KEYS.join(", "))));
            }
            let s =
                spec(path).ok_or_else(|| err(source, &at, "not a parameter of the device (docs/input-format.md)"))?;
            if s.range.integer {
                return Err(err(source, &at, "is a count; a dispersion varies real-valued parameters"));
            }
            let nominal = device.get(path).map_err(|e| err(source, &at, e))?;
            if parameters.iter().any(|p| p.path == path) {
                return Err(err(source, &at, "is dispersed twice"));
            }
            let unit = obj.get("unit").and_then(Value::as_str).unwrap_or(s.unit).to_string();
            let f = Fields { source, at: at.clone(), obj, unit: unit.clone(), si_unit: s.unit };
            let kind = obj
                .get("distribution")
                .and_then(Value::as_str)
                .ok_or_else(|| err(source, &at, "`distribution` is missing"))?;
            // The fields each distribution reads: any other is a slip (a sigma on a uniform
            // would be ignored silently).
            let fields: &[&str] = match kind {
                "normal" => &["mean", "sigma", "sigma_rel"],
                "truncated_normal" => &["mean", "sigma", "sigma_rel", "min", "max", "half_width"],
                "uniform" => &["min", "max", "half_width"],
                "triangular" => &["min", "max", "half_width", "mode"],
                "lognormal" => &["median", "sigma_ln"],
                _ => &[],
            };
            const COMMON: [&str; 5] = ["path", "distribution", "unit", "source", "description"];
            if !fields.is_empty() {
                if let Some(k) = obj.keys().find(|k| !COMMON.contains(&k.as_str()) && !fields.contains(&k.as_str())) {
                    return Err(err(
                        source,
                        &at,
                        format!("`{k}` is not a field of a {kind} distribution (its fields: {})", fields.join(", ")),
                    ));
                }
            }
            let sigma = |center: f64| -> Result<Option<f64>, String> {
                match (f.width("sigma")?, f.raw("sigma_rel")?) {
                    (Some(_), Some(_)) => Err(err(source, &at, "give `sigma` or `sigma_rel`, not both")),
                    (Some(s), None) => Ok(Some(s)),
                    (None, Some(r)) if r > 0.0 => Ok(Some(r * center.abs())),
                    (None, Some(r)) => Err(err(source, &format!("{at}.sigma_rel"), format!("{r} must be positive"))),
                    (None, None) => Ok(None),
                }
            };
            // Values are finite (checked as read), so the comparisons below are total.
            let bounds = |center: f64| -> Result<(Option<f64>, Option<f64>), String> {
                let (min, max, half) = (f.value("min")?, f.value("max")?, f.width("half_width")?);
                match half {
                    Some(_) if min.is_some() || max.is_some() => {
                        Err(err(source, &at, "give `min` and `max`, or `half_width`, not both"))
                    }
                    Some(h) => Ok((Some(center - h), Some(center + h))),
                    None => Ok((min, max)),
                }
            };
            let marginal = match kind {
                "normal" => {
                    let mean = f.value("mean")?.unwrap_or(nominal);
                    Marginal::Normal { mean, sigma: f.need("sigma", sigma(mean)?)? }
                }
                "truncated_normal" => {
                    let mean = f.value("mean")?.unwrap_or(nominal);
                    let sigma = f.need("sigma", sigma(mean)?)?;
                    let (min, max) = bounds(mean)?;
                    Marginal::TruncatedNormal { mean, sigma, min: f.need("min", min)?, max: f.need("max", max)? }
                }
                "uniform" => {
                    let (min, max) = bounds(nominal)?;
                    Marginal::Uniform { min: f.need("min", min)?, max: f.need("max", max)? }
                }
                "triangular" => {
                    let mode = f.value("mode")?.unwrap_or(nominal);
                    let (min, max) = bounds(mode)?;
                    Marginal::Triangular { min: f.need("min", min)?, mode, max: f.need("max", max)? }
                }
                "lognormal" => {
                    let median = f.value("median")?.unwrap_or(nominal);
                    if median <= 0.0 {
                        return Err(err(source, &at, format!("a lognormal needs a positive median, not {median}")));
                    }
                    let sigma_ln = f.need("sigma_ln", f.raw("sigma_ln")?)?;
                    if sigma_ln <= 0.0 {
                        return Err(err(source, &format!("{at}.sigma_ln"), format!("{sigma_ln} must be positive")));
                    }
                    Marginal::Lognormal { median, sigma_ln }
                }
                other => {
                    return Err(err(
                        source,
                        &format!("{at}.distribution"),
                        format!(
                            "`{other}` is not a distribution (normal, truncated_normal, uniform, triangular, lognormal)"
                        ),
                    ))
                }
            };
            // The support must be an interval inside the parameter's allowed range where it is
            // bounded; an unbounded tail (normal, lognormal) that leaves it fails only the run
            // that draws there.
            let check = |what: &str, v: f64| -> Result<(), String> {
                if s.range.contains(v) {
                    Ok(())
                } else {
                    let written = f.in_file_unit(v).map(|x| format!("{} {} = ", short(x), unit)).unwrap_or_default();
                    Err(err(
                        source,
                        &at,
                        format!(
                            "{what} {written}{}{} is outside the allowed {}",
                            short(v),
                            if s.unit == "-" { String::new() } else { format!(" {}", s.unit) },
                            s.range.describe()
                        ),
                    ))
                }
            };
            // A bounded support: min < max with its centre inside, both ends in range.
            let interval = |min: f64, centre: Option<(&str, f64)>, max: f64| -> Result<(), String> {
                let outside = centre.is_some_and(|(_, c)| c < min || c > max);
                if min >= max || outside {
                    let (with, centre) = match centre {
                        Some((name, c)) => (format!(" with the {name} inside"), format!(", {name} {c}")),
                        None => (String::new(), String::new()),
                    };
                    return Err(err(
                        source,
                        &at,
                        format!("needs min < max{with} (min {min}{centre}, max {max} {})", s.unit),
                    ));
                }
                check("min", min)?;
                check("max", max)
            };
            match marginal {
                Marginal::Normal { mean, .. } => check("mean", mean)?,
                Marginal::Lognormal { median, .. } => check("median", median)?,
                Marginal::TruncatedNormal { mean, min, max, .. } => interval(min, Some(("mean", mean)), max)?,
                Marginal::Uniform { min, max } => interval(min, None, max)?,
                Marginal::Triangular { min, mode, max } => interval(min, Some(("mode", mode)), max)?,
            }
            let text = |k: &str| obj.get(k).and_then(Value::as_str).unwrap_or("").to_string();
            parameters.push(Dispersed {
                path: path.to_string(),
                si_unit: s.unit,
                unit,
                nominal,
                marginal,
                source: text("source"),
            });
        }
        let k = parameters.len();
        let mut correlation = vec![0.0; k * k];
        for i in 0..k {
            correlation[i * k + i] = 1.0;
        }
        if let Some(list) = root_obj.get("correlations") {
            let list = list.as_array().ok_or_else(|| err(source, "correlations", "expected a list"))?;
            for (n, item) in list.iter().enumerate() {
                let at = format!("correlations[{n}]");
                let obj = item
                    .as_object()
                    .ok_or_else(|| err(source, &at, "expected an object {\"between\": [PATH, PATH], \"rho\": R}"))?;
                if let Some(key) = obj.keys().find(|k| !["between", "rho", "source"].contains(&k.as_str())) {
                    return Err(err(source, &at, format!("unknown key `{key}` (accepted: between, rho, source)")));
                }
                let pair: Vec<&str> = obj
                    .get("between")
                    .and_then(Value::as_array)
                    .map(|l| l.iter().filter_map(Value::as_str).collect())
                    .unwrap_or_default();
                if pair.len() != 2 {
                    return Err(err(source, &format!("{at}.between"), "expected two dotted paths"));
                }
                let index = |p: &str| {
                    parameters.iter().position(|d| d.path == p).ok_or_else(|| {
                        err(source, &format!("{at}.between"), format!("`{p}` is not one of the dispersed parameters"))
                    })
                };
                let (a, b) = (index(pair[0])?, index(pair[1])?);
                if a == b {
                    return Err(err(source, &format!("{at}.between"), "a parameter is not correlated with itself"));
                }
                let rho = obj
                    .get("rho")
                    .and_then(Value::as_f64)
                    .ok_or_else(|| err(source, &format!("{at}.rho"), "a number is required"))?;
                if !(rho > -1.0 && rho < 1.0) {
                    return Err(err(source, &format!("{at}.rho"), format!("{rho} must be inside (-1, 1)")));
                }
                if correlation[a * k + b] != 0.0 {
                    return Err(err(source, &at, "this pair is correlated twice"));
                }
                correlation[a * k + b] = rho;
                correlation[b * k + a] = rho;
            }
        }
        let cholesky = DMatrix::from_row_slice(k, k, &correlation)
            .cholesky()
            .ok_or_else(|| {
                err(
                    source,
                    "correlations",
                    "the correlation matrix is not positive definite (the correlations contradict each other)",
                )
            })?
            .l();
        let cholesky = (0..k).flat_map(|i| (0..k).map(move |j| (i, j))).map(|(i, j)| cholesky[(i, j)]).collect();
        Ok(Dispersion {
            name: text_field("name"),
            description: text_field("description"),
            parameters,
            correlation,
            cholesky,
            json: text.to_string(),
        })
    }

    /// The inputs of run `index` of a campaign with `seed` (SI, in the order of the file).
    pub fn draw(&self, seed: u64, index: u64) -> Vec<f64> {
        let k = self.parameters.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index);
        let z: Vec<f64> = (0..k).map(|_| StandardNormal.sample(&mut rng)).collect();
        (0..k)
            .map(|i| {
                let zc: f64 = (0..=i).map(|j| self.cholesky[i * k + j] * z[j]).sum();
                self.parameters[i].marginal.at(zc)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(json: &str) -> Result<Dispersion, String> {
        Dispersion::parse(json, "test.json", &DeviceConfig::reference())
    }

    const ONE: &str = r#"{"format": "pddsim-dispersion/1", "parameters": [
        {"path": "gas_generator.propellant.m_load", "distribution": "normal", "unit": "g", "sigma": 0.1}]}"#;

    #[test]
    fn a_draw_depends_on_seed_and_index_only() {
        let d = parse(ONE).unwrap();
        assert_eq!(d.draw(7, 3), d.draw(7, 3));
        assert_ne!(d.draw(7, 3), d.draw(7, 4));
        assert_ne!(d.draw(7, 3), d.draw(8, 3));
        // The nominal is the mean; the sigma was given in grams.
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|i| d.draw(1, i)[0]).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let nominal = DeviceConfig::reference().get("gas_generator.propellant.m_load").unwrap();
        // Sampling error of the mean: 1e-4 / sqrt(2e4) = 7e-7 kg; of the sigma 0.5 %.
        assert!((mean - nominal).abs() < 4.0 * 1e-4 / (n as f64).sqrt(), "{mean} {nominal}");
        assert!((sd / 1e-4 - 1.0).abs() < 0.03, "{sd}");
    }

    #[test]
    fn every_marginal_matches_its_moments_and_support() {
        let json = r#"{"format": "pddsim-dispersion/1", "parameters": [
            {"path": "gas_generator.orifices.Cd", "distribution": "uniform", "half_width": 0.05},
            {"path": "gas_generator.chamber.P_burst", "distribution": "triangular", "unit": "MPa", "min": 28, "max": 33},
            {"path": "mortar.shear_pins.F_pin", "distribution": "truncated_normal", "sigma_rel": 0.05, "half_width": 100},
            {"path": "mortar.pack.m_pack", "distribution": "lognormal", "sigma_ln": 0.02},
            {"path": "environment.operation.T_op", "distribution": "normal", "unit": "degC", "mean": 21, "sigma": 2}]}"#;
        let d = parse(json).unwrap();
        let n = 40_000u64;
        for (k, p) in d.parameters.iter().enumerate() {
            let xs: Vec<f64> = (0..n).map(|i| d.draw(11, i)[k]).collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
            let (m, s) = p.marginal.mean_and_sigma();
            assert!((mean - m).abs() < 5.0 * s / (n as f64).sqrt(), "{}: mean {mean} vs {m}", p.path);
            assert!((sd / s - 1.0).abs() < 0.03, "{}: sigma {sd} vs {s}", p.path);
            if let Marginal::Uniform { min, max }
            | Marginal::Triangular { min, max, .. }
            | Marginal::TruncatedNormal { min, max, .. } = p.marginal
            {
                assert!(xs.iter().all(|x| (min..=max).contains(x)), "{}", p.path);
            }
        }
        // 21 C is 294.15 K; a sigma of 2 C is 2 K.
        assert_eq!(d.parameters[4].marginal, Marginal::Normal { mean: 294.15, sigma: 2.0 });
    }

    #[test]
    fn correlations_hold_in_the_draws() {
        let json = r#"{"format": "pddsim-dispersion/1", "parameters": [
            {"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": 0.01},
            {"path": "gas_generator.orifices.D_orifice", "distribution": "normal", "sigma_rel": 0.01}],
            "correlations": [{"between": ["gas_generator.orifices.Cd", "gas_generator.orifices.D_orifice"], "rho": -0.6}]}"#;
        let d = parse(json).unwrap();
        let n = 40_000u64;
        let xs: Vec<Vec<f64>> = (0..n).map(|i| d.draw(5, i)).collect();
        let m: Vec<f64> = (0..2).map(|k| xs.iter().map(|x| x[k]).sum::<f64>() / n as f64).collect();
        let cov = |a: usize, b: usize| xs.iter().map(|x| (x[a] - m[a]) * (x[b] - m[b])).sum::<f64>() / n as f64;
        let rho = cov(0, 1) / (cov(0, 0) * cov(1, 1)).sqrt();
        assert!((rho + 0.6).abs() < 0.02, "{rho}");
    }

    #[test]
    fn bad_files_name_the_field() {
        let cases = [
            (r#"{"format": "x", "parameters": []}"#, "format"),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "no.such", "distribution": "normal", "sigma": 1}]}"#,
                "parameters[0] (no.such)",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.n_orifices", "distribution": "normal", "sigma": 1}]}"#,
                "count",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "gauss", "sigma": 1}]}"#,
                "distribution",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "normal"}]}"#,
                "`sigma` is missing",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "uniform", "min": 0.5, "max": 1.5}]}"#,
                "max 1.5",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.chamber.P_burst", "distribution": "normal", "unit": "psf", "sigma": 1}]}"#,
                "unit",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": 0.1, "sgima": 1}]}"#,
                "sgima",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "uniform", "min": 0.7, "max": 0.9, "sigma": 0.5}]}"#,
                "`sigma` is not a field of a uniform",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": 0.02, "median": 0.5}]}"#,
                "`median` is not a field of a normal",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "gas_generator.orifices.Cd", "distribution": "truncated_normal", "sigma": 0.02}]}"#,
                "or `half_width`",
            ),
            (
                r#"{"format": "pddsim-dispersion/1", "parameters": [{"path": "environment.operation.T_op", "distribution": "uniform", "unit": "degC", "min": -300, "max": 20}]}"#,
                "min -300 degC = -26.85 K is outside",
            ),
            (r#"{"parameters": []}"#, "format: missing"),
        ];
        for (json, needle) in cases {
            let e = parse(json).unwrap_err();
            assert!(e.contains(needle) && e.starts_with("test.json"), "{e}");
        }
        let three = r#"{"format": "pddsim-dispersion/1", "parameters": [
            {"path": "gas_generator.orifices.Cd", "distribution": "normal", "sigma": 0.01},
            {"path": "gas_generator.orifices.D_orifice", "distribution": "normal", "sigma_rel": 0.01},
            {"path": "mortar.shear_pins.F_pin", "distribution": "normal", "sigma_rel": 0.01}],
            "correlations": [
              {"between": ["gas_generator.orifices.Cd", "gas_generator.orifices.D_orifice"], "rho": 0.9},
              {"between": ["gas_generator.orifices.Cd", "mortar.shear_pins.F_pin"], "rho": 0.9},
              {"between": ["gas_generator.orifices.D_orifice", "mortar.shear_pins.F_pin"], "rho": -0.9}]}"#;
        assert!(parse(three).unwrap_err().contains("not positive definite"));
    }
}
