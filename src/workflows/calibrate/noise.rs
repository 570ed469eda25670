//! The noise level of a measured channel, estimated from the channel itself.
//!
//! Two estimates, both robust to the firing's fast transients:
//!
//! - **high-pass**: the median absolute deviation of the second differences
//!   `d_i = y_{i+1} - 2 y_i + y_{i-1}`. For white noise of standard deviation σ on a signal
//!   that is smooth at the sampling rate, `d_i` has standard deviation `σ √6`, and the MAD of a
//!   normal variable is 0.6745 of its standard deviation, so `σ = MAD(d) / (0.6745 √6)`. The
//!   median ignores the few samples around steps (pin release) and fast rises. The estimate
//!   used is then the RMS of the `d_i` within four such sigmas, which keeps that robustness
//!   with less scatter (on 400 white-noise samples, 4.9 % relative instead of 6.9 %;
//!   docs/calibration.md).
//! - **baseline**: the standard deviation of the samples before the firing command (recorder
//!   time below `firing_s`, the firing command's recorder time), where the device is at rest, when there are at least
//!   [`MIN_BASELINE_SAMPLES`] of them.
//!
//! The weights use the high-pass estimate, which every record has; the baseline estimate is
//! reported beside it as a check (they differ when the noise is not white, e.g. a ringing load
//! cell or a drifting amplifier).

/// Fewest pre-firing samples for a baseline estimate.
pub const MIN_BASELINE_SAMPLES: usize = 20;

/// The noise of one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseEstimate {
    /// From the second differences, in the channel's unit.
    pub high_pass: f64,
    /// Standard deviation before the firing, if the record has enough of it.
    pub baseline: Option<f64>,
    /// Mean before the firing (the channel's offset plus its resting value).
    pub baseline_mean: Option<f64>,
}

impl NoiseEstimate {
    /// The level the residuals are weighted with.
    pub fn sigma(&self) -> f64 {
        self.high_pass
    }
}

/// Median of a slice (sorted in place); NaN for an empty one.
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Estimates the noise of samples `values` taken at `times_s` (recorder time); the firing
/// command came at recorder time `firing_s`.
pub fn estimate(times_s: &[f64], values: &[f64], firing_s: f64) -> NoiseEstimate {
    let mut d2: Vec<f64> = values.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    let med = median(&mut d2.clone());
    let mut dev: Vec<f64> = d2.iter_mut().map(|d| (*d - med).abs()).collect();
    let mad = median(&mut dev);
    let robust = mad / (0.674_489_750_196_081_7 * 6f64.sqrt());
    // The MAD is robust but noisy (37 % efficient); the RMS of the second differences within
    // 4 robust sigmas of the median is nearly as robust and far less noisy (clipping a normal
    // variable at 4 sigma removes 6e-5 of it, and 0.1 % of its variance).
    let limit = 4.0 * robust * 6f64.sqrt();
    let kept: Vec<f64> = d2.iter().map(|d| d - med).filter(|d| d.abs() <= limit).collect();
    let high_pass = if kept.len() >= 3 {
        (kept.iter().map(|d| d * d).sum::<f64>() / kept.len() as f64 / 6.0).sqrt()
    } else {
        robust
    };
    let before: Vec<f64> = times_s.iter().zip(values).filter(|(t, _)| **t < firing_s).map(|(_, v)| *v).collect();
    let (baseline, baseline_mean) = if before.len() >= MIN_BASELINE_SAMPLES {
        let n = before.len() as f64;
        let mean = before.iter().sum::<f64>() / n;
        let var = before.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (Some(var.sqrt()), Some(mean))
    } else {
        (None, None)
    };
    NoiseEstimate { high_pass, baseline, baseline_mean }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic normal sample (Box-Muller on a xorshift stream), so that the test does
    /// not depend on a random-number crate's stream.
    fn normals(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.max(1);
        let mut uniform = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n).map(|_| (-2.0 * uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * uniform()).cos()).collect()
    }

    #[test]
    fn recovers_white_noise_on_a_firing_like_signal_with_a_step() {
        let n = 20_000;
        let dt = 1e-5;
        let sigma = 250.0;
        let noise = normals(n, 7);
        let times: Vec<f64> = (0..n).map(|i| (i as f64 - 200.0) * dt).collect();
        // A smooth rise, a 7.5 kN step at 10 ms and a decay: the step must not inflate the estimate.
        let values: Vec<f64> = times
            .iter()
            .zip(&noise)
            .map(|(&t, e)| {
                let smooth = if t > 0.0 { 1.2e4 * (1.0 - (-t / 3e-3).exp()) * (-t / 0.05).exp() } else { 0.0 };
                smooth + if t > 0.01 { 7.5e3 } else { 0.0 } + sigma * e
            })
            .collect();
        let est = estimate(&times, &values, 0.0);
        assert!((est.high_pass / sigma - 1.0).abs() < 0.04, "high-pass {}", est.high_pass);
        let base = est.baseline.unwrap();
        assert!((base / sigma - 1.0).abs() < 0.15, "baseline {base} from 200 samples");
        assert!(est.baseline_mean.unwrap().abs() < 4.0 * sigma / 200f64.sqrt());
    }
}
