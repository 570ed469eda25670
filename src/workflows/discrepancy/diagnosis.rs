//! What the residual of a fit says: per channel and per phase between events, its bias and RMS
//! in units of the channel's noise level (estimated from the data themselves), its structure
//! (the lag-1 autocorrelation, which white noise keeps near zero, and the strongest spectral
//! peak), and the effective sample size the structure leaves (docs/effects.md, "statistics").

use std::f64::consts::PI;

use crate::model::events::EventKind;
use crate::workflows::calibrate::CalibrationResult;

/// Residual statistics of one stretch of samples, in noise units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stretch {
    pub n: usize,
    /// Sum of squared residuals.
    pub chi2: f64,
    pub bias_sigma: f64,
    pub rms_sigma: f64,
    /// Lag-1 autocorrelation of the residual about its mean.
    pub rho1: f64,
    /// χ² above its expectation n under white noise, in standard deviations sqrt(2 n).
    pub excess_z: f64,
    /// The lag-1 autocorrelation in its standard deviations under white noise, rho1 sqrt(n).
    pub correlation_z: f64,
}

impl Stretch {
    /// The statistics of `r` (residuals in noise units, consecutive samples).
    pub fn of(r: &[f64]) -> Stretch {
        let n = r.len();
        if n == 0 {
            return Stretch::default();
        }
        let nf = n as f64;
        let chi2: f64 = r.iter().map(|x| x * x).sum();
        let mean = r.iter().sum::<f64>() / nf;
        let var: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
        let lag: f64 = r.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
        let rho1 = if var > 0.0 { lag / var } else { 0.0 };
        Stretch {
            n,
            chi2,
            bias_sigma: mean,
            rms_sigma: (chi2 / nf).sqrt(),
            rho1,
            excess_z: (chi2 - nf) / (2.0 * nf).sqrt(),
            correlation_z: rho1 * nf.sqrt(),
        }
    }

    /// The share of independent samples the structure leaves, (1 - rho1)/(1 + rho1) for an
    /// AR(1) residual, between 1/100 and 1 (an anticorrelated residual is counted as white).
    pub fn independence(&self) -> f64 {
        let rho = self.rho1.clamp(0.0, 0.99);
        ((1.0 - rho) / (1.0 + rho)).clamp(0.01, 1.0)
    }
}

/// A phase of the firing: between two events of the model, in recorder time.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseWindow {
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// The strongest line in a residual's periodogram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpectralPeak {
    pub frequency_hz: f64,
    /// Its power over the periodogram's mean power: white noise rarely passes ~15.
    pub power_ratio: f64,
    /// Amplitude of the line, in noise units.
    pub amplitude_sigma: f64,
}

/// One channel's residual: as a whole, per phase, and its spectral peak.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelDiagnosis {
    pub channel: String,
    pub unit: String,
    pub noise_sigma: f64,
    /// The sensor at rest (the record before the firing command): its standard deviation over
    /// `noise_sigma`, and its lag-1 autocorrelation. White noise gives 1 and 0; the residual of
    /// a model that explains the test has the same structure, and is judged against it.
    pub rest_ratio: f64,
    pub rest_rho1: f64,
    pub whole: Stretch,
    pub phases: Vec<(PhaseWindow, Stretch)>,
    pub peak: Option<SpectralPeak>,
}

/// Thresholds of "the residual is noise" (docs/effects.md gives their reasons).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseTest {
    /// Largest RMS in noise units a channel may keep.
    pub max_rms_sigma: f64,
    /// Largest χ² excess (standard deviations) of a channel or of one of its phases.
    pub max_excess_z: f64,
    /// Largest lag-1 autocorrelation (standard deviations) of a channel or phase.
    pub max_correlation_z: f64,
    /// Largest spectral power ratio.
    pub max_power_ratio: f64,
}

impl Default for NoiseTest {
    fn default() -> Self {
        NoiseTest { max_rms_sigma: 1.5, max_excess_z: 6.0, max_correlation_z: 6.0, max_power_ratio: 30.0 }
    }
}

/// The smallest phase that counts on its own: shorter stretches are judged with the channel.
const MIN_PHASE_SAMPLES: usize = 20;

impl ChannelDiagnosis {
    /// Where this channel's residual fails `test`, in words (empty: it is noise).
    pub fn failures(&self, test: &NoiseTest) -> Vec<String> {
        let mut out = Vec::new();
        let w = &self.whole;
        // The residual in units of the sensor's noise at rest, its correlation beyond the
        // sensor's own.
        let ratio = self.rest_ratio;
        let excess = |s: &Stretch| {
            let n = s.n as f64;
            (s.chi2 / (ratio * ratio) - n) / (2.0 * n).sqrt()
        };
        let correlation = |s: &Stretch| (s.rho1 - self.rest_rho1) * (s.n as f64).sqrt();
        if w.rms_sigma > test.max_rms_sigma * ratio {
            out.push(format!("{}: RMS {:.2} times the noise level", self.channel, w.rms_sigma));
        }
        let stretches = std::iter::once((None, w))
            .chain(self.phases.iter().filter(|(_, s)| s.n >= MIN_PHASE_SAMPLES).map(|(p, s)| (Some(p), s)));
        for (phase, s) in stretches {
            let at = phase.map_or(String::new(), |p| format!(" {}", describe_window(p)));
            if excess(s) > test.max_excess_z {
                out.push(format!(
                    "{}{at}: residual {:.2}σ RMS, bias {:+.2}σ (χ² {:.0} over {} samples, {:.1} standard deviations above the noise)",
                    self.channel,
                    s.rms_sigma,
                    s.bias_sigma,
                    s.chi2,
                    s.n,
                    excess(s)
                ));
            } else if correlation(s) > test.max_correlation_z {
                out.push(format!(
                    "{}{at}: structured residual (lag-1 autocorrelation {:.2} against the sensor's {:.2} at rest, {:.1} standard deviations above it)",
                    self.channel,
                    s.rho1,
                    self.rest_rho1,
                    correlation(s)
                ));
            }
        }
        if let Some(p) = self.peak.filter(|p| p.power_ratio > test.max_power_ratio) {
            out.push(format!(
                "{}: oscillation at {:.0} Hz, amplitude {:.2}σ (spectral power {:.0} times the mean)",
                self.channel, p.frequency_hz, p.amplitude_sigma, p.power_ratio
            ));
        }
        out
    }
}

/// "between E1 and E2 (1.62 to 9.74 ms)".
pub fn describe_window(p: &PhaseWindow) -> String {
    let at = |t: f64, open: &str| if t.is_finite() { format!("{:.2} ms", t * 1e3) } else { open.to_string() };
    format!("{} ({} to {})", p.name, at(p.start_s, "record start"), at(p.end_s, "record end"))
}

/// The phases of test `ti` of a fit, from its modelled events (E1, E2, E3, E4, grain burnout
/// where they happen), in recorder time.
pub fn phases(r: &CalibrationResult, ti: usize) -> Vec<PhaseWindow> {
    let d = r.tests[ti].trigger_offset_s;
    let events = &r.curves_after.events[ti];
    let marks: [(EventKind, &str); 5] = [
        (EventKind::BurstDisk, "E1"),
        (EventKind::ShearPins, "E2"),
        (EventKind::StrokeEnd, "E3"),
        (EventKind::GrainBurnout, "burnout"),
        (EventKind::VentComplete, "E4"),
    ];
    let mut cuts: Vec<(f64, &str)> =
        marks.iter().filter_map(|(k, name)| events.iter().find(|(e, _)| e == k).map(|(_, t)| (t - d, *name))).collect();
    cuts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    let (mut start, mut from) = (f64::NEG_INFINITY, "firing");
    for (t, name) in cuts {
        out.push(PhaseWindow { name: format!("from {from} to {name}"), start_s: start, end_s: t });
        start = t;
        from = name;
    }
    out.push(PhaseWindow { name: format!("after {from}"), start_s: start, end_s: f64::INFINITY });
    out
}

/// The residual of channel `c` of test `ti` in noise units at its full-weight samples, with
/// their recorder times.
pub fn residual(r: &CalibrationResult, ti: usize, c: usize) -> (Vec<f64>, Vec<f64>) {
    let ch = &r.problem.tests[ti].channels[c];
    let sigma = ch.noise.sigma();
    let offset = r.tests[ti].channels[c].offset;
    let model = &r.curves_after.model[ti][c];
    let weight = &r.curves_after.weights[ti][c];
    let mut times = Vec::new();
    let mut res = Vec::new();
    for i in 0..ch.values.len() {
        if weight[i] >= 1.0 {
            times.push(ch.times_s[i]);
            res.push((model[i] + offset - ch.values[i]) / sigma);
        }
    }
    (times, res)
}

/// The strongest line of the periodogram of `r` (samples every `dt_s`) between 100 Hz and a
/// third of the sampling rate, on a grid four times finer than the record's resolution.
pub fn spectral_peak(r: &[f64], dt_s: f64) -> Option<SpectralPeak> {
    let n = r.len();
    if n < 64 || dt_s.is_nan() || dt_s <= 0.0 {
        return None;
    }
    let mean = r.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = r.iter().map(|v| v - mean).collect();
    let duration = n as f64 * dt_s;
    let df = 0.25 / duration;
    let f_max = 1.0 / (3.0 * dt_s);
    let mut f = (100.0f64).max(df);
    let (mut best_f, mut best_p, mut sum_p, mut count) = (0.0, 0.0, 0.0, 0usize);
    while f < f_max {
        // Goertzel-free direct sum with a rotating phasor: O(n) per frequency.
        let (s, c) = (2.0 * PI * f * dt_s).sin_cos();
        let (mut re, mut im, mut pr, mut pi) = (0.0, 0.0, 1.0, 0.0);
        for v in &x {
            re += v * pr;
            im += v * pi;
            let npr = pr * c - pi * s;
            pi = pr * s + pi * c;
            pr = npr;
        }
        let p = (re * re + im * im) / n as f64;
        sum_p += p;
        count += 1;
        if p > best_p {
            best_p = p;
            best_f = f;
        }
        f += df;
    }
    if count == 0 || sum_p <= 0.0 {
        return None;
    }
    let mean_p = sum_p / count as f64;
    // A sinusoid of amplitude A over n samples has periodogram power n A^2 / 4.
    Some(SpectralPeak {
        frequency_hz: best_f,
        power_ratio: best_p / mean_p,
        amplitude_sigma: (4.0 * best_p / n as f64).sqrt(),
    })
}

/// The periodogram's grid costs O(n^2 / 4) operations: longer records are judged on their
/// first samples after the start of the strongest phase.
const MAX_SPECTRUM_SAMPLES: usize = 4096;

/// The diagnosis of every channel of test `ti` of a fit.
pub fn diagnose(r: &CalibrationResult, ti: usize) -> Vec<ChannelDiagnosis> {
    let windows = phases(r, ti);
    r.problem.tests[ti]
        .channels
        .iter()
        .enumerate()
        .map(|(c, ch)| {
            let (times, res) = residual(r, ti, c);
            let whole = Stretch::of(&res);
            let phases = windows
                .iter()
                .map(|w| {
                    let i0 = times.partition_point(|t| *t < w.start_s);
                    let i1 = times.partition_point(|t| *t < w.end_s);
                    (w.clone(), Stretch::of(&res[i0..i1]))
                })
                .collect();
            // The spectrum of the samples after the firing starts (the record before it is
            // the sensor's rest), uniformly sampled where the weights are full.
            let start = times.partition_point(|t| *t < windows.first().map_or(0.0, |w| w.end_s));
            let end = (start + MAX_SPECTRUM_SAMPLES).min(res.len());
            let peak = spectral_peak(&res[start..end], ch.dt_s);
            let (rest_ratio, rest_rho1) = rest_noise(ch, r.tests[ti].trigger_offset_s);
            ChannelDiagnosis {
                channel: ch.name.clone(),
                unit: ch.unit.clone(),
                noise_sigma: ch.noise.sigma(),
                rest_ratio,
                rest_rho1,
                whole,
                phases,
                peak,
            }
        })
        .collect()
}

/// The sensor's noise at rest: its standard deviation over the weighting level and its lag-1
/// autocorrelation, from the samples before the firing command (recorder time below `-d`);
/// (1, 0), white noise, when the record has too few of them.
fn rest_noise(ch: &crate::workflows::calibrate::problem::ChannelData, d_s: f64) -> (f64, f64) {
    let rest: Vec<f64> = ch.times_s.iter().zip(&ch.values).filter(|(t, _)| **t < -d_s).map(|(_, v)| *v).collect();
    if rest.len() < crate::workflows::calibrate::noise::MIN_BASELINE_SAMPLES {
        return (1.0, 0.0);
    }
    let mean = rest.iter().sum::<f64>() / rest.len() as f64;
    let centred: Vec<f64> = rest.iter().map(|v| (v - mean) / ch.noise.sigma()).collect();
    let s = Stretch::of(&centred);
    // A short record's autocorrelation is itself uncertain by 1/sqrt(n): only what stands out
    // of that is the sensor's.
    let rho = if s.correlation_z.abs() > 3.0 { s.rho1 } else { 0.0 };
    (s.rms_sigma.max(1.0), rho)
}

/// Sentences saying where and when model and test disagree (empty when they agree to the
/// noise on every channel).
pub fn disagreement_text(diagnosis: &[ChannelDiagnosis], test: &NoiseTest) -> Vec<String> {
    diagnosis.iter().flat_map(|d| d.failures(test)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn white(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
    }

    #[test]
    fn white_noise_passes_and_structure_fails() {
        let test = NoiseTest::default();
        for seed in 0..5 {
            let r = white(4000, seed);
            let s = Stretch::of(&r);
            assert!(s.excess_z.abs() < 4.0 && s.correlation_z.abs() < 4.0, "seed {seed}: {s:?}");
            assert!(s.independence() > 0.9, "{s:?}");
            let p = spectral_peak(&r, 1e-5).unwrap();
            assert!(p.power_ratio < test.max_power_ratio, "seed {seed}: {p:?}");
        }
        // A slow wave of 0.6 noise levels (three periods over the record) is structure,
        // though it adds only 9 % to the RMS.
        let drift: Vec<f64> = white(4000, 9)
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.6 * (2.0 * PI * 3.0 * i as f64 / 4000.0).sin())
            .collect();
        let s = Stretch::of(&drift);
        assert!(s.rms_sigma < 1.2 && s.correlation_z > 6.0, "{s:?}");
        assert!(s.independence() < 0.95);
    }

    #[test]
    fn spectral_peak_finds_a_ringing_line() {
        let dt = 1e-5;
        let f0 = 2750.0;
        let r: Vec<f64> =
            white(3000, 3).iter().enumerate().map(|(i, v)| v + 0.4 * (2.0 * PI * f0 * i as f64 * dt).sin()).collect();
        let p = spectral_peak(&r, dt).unwrap();
        assert!((p.frequency_hz - f0).abs() < 20.0, "{p:?}");
        assert!(p.power_ratio > 30.0, "{p:?}");
        assert!((p.amplitude_sigma - 0.4).abs() < 0.1, "{p:?}");
    }
}
