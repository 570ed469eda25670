//! Maxima of the summary's curves, located on the solver's dense output.
//!
//! Every step is judged from three values: the curve at its start, at its midpoint (one dense
//! output) and at its end. A curve that is monotone over the step has its maximum at an end,
//! which is already known. Only where the three points say the derivative changes sign inside
//! the step (the midpoint above both ends, or the parabola through the three points with its
//! vertex inside the step) and the vertex could beat the running maximum does a golden-section
//! search run on the dense output. On the reference device that is a handful of steps per run
//! instead of a search after every step of a monotone rise.

use super::super::assembly::Evaluation;
use super::engine::Engine;
use super::SimError;

/// A located maximum of a curve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Peak {
    pub value: f64,
    pub time_s: f64,
}

/// The curves whose maxima the summary reports: p_gg, p_pl, the reaction force (kinematic),
/// the reaction force (pressure form), and the gas temperatures of the gas generator and the
/// plenum (thesis 5.2.3-5.2.4); all of them in the pressures and forces
/// ([`pressures_and_forces`](super::super::assembly::pressures_and_forces)), so the search never
/// needs the flows and the heat.
pub(super) const N_PEAKS: usize = 6;

/// The values of those curves at one point.
pub(super) type CurveValues = [f64; N_PEAKS];

pub(super) fn curve_values(ev: &Evaluation) -> CurveValues {
    [ev.p_gg_pa, ev.p_pl_pa, ev.reaction_force_n, ev.reaction_force_pressure_n, ev.t_gg_k, ev.t_pl_k]
}

/// Where `p_pl` sits in [`CurveValues`].
pub(super) const CURVE_P_PL: usize = 1;

/// Running maxima and the curve values at the start of the current step.
pub(super) struct PeakLocator {
    pub(super) peaks: [Peak; N_PEAKS],
    start: [f64; N_PEAKS],
    /// Golden-section searches run (for the benchmark's account of the work).
    pub(super) searches: usize,
}

impl PeakLocator {
    pub(super) fn new() -> Self {
        PeakLocator {
            peaks: [Peak { value: f64::NEG_INFINITY, time_s: 0.0 }; N_PEAKS],
            start: [f64::NEG_INFINITY; N_PEAKS],
            searches: 0,
        }
    }

    /// A value the curves take at `t` (the start, the end of a step, or the state right after
    /// an event): a candidate maximum, and the start of the next step.
    pub(super) fn observe(&mut self, t: f64, values: CurveValues) {
        for (peak, &v) in self.peaks.iter_mut().zip(&values) {
            if v > peak.value {
                *peak = Peak { value: v, time_s: t };
            }
        }
        self.start = values;
    }

    /// Looks inside the step (t0, t1] just taken for interior maxima, then takes the values
    /// at its end `f1`.
    pub(super) fn step<E: Engine>(
        &mut self,
        engine: &mut E,
        t0: f64,
        t1: f64,
        f1: CurveValues,
    ) -> Result<(), SimError> {
        if t1 > t0 {
            let tm = 0.5 * (t0 + t1);
            let fm = engine.curve_values_at(tm)?;
            for m in 0..N_PEAKS {
                let (a, mid, b) = (self.start[m], fm[m], f1[m]);
                if mid > self.peaks[m].value {
                    self.peaks[m] = Peak { value: mid, time_s: tm };
                }
                // The parabola through (-1, a), (0, mid), (1, b): mid + s x + c x^2.
                let (s, c) = (0.5 * (b - a), 0.5 * (a + b) - mid);
                let interior = mid > a.max(b) || (c < 0.0 && (s / (2.0 * c)).abs() < 1.0);
                let vertex = if c < 0.0 { mid - s * s / (4.0 * c) } else { mid };
                if interior && vertex.max(mid) > self.peaks[m].value.max(b) {
                    self.search(engine, m, t0, t1)?;
                }
            }
        }
        self.observe(t1, f1);
        Ok(())
    }

    /// Golden-section search for the maximum of curve `m` on [t0, t1], to the resolution of
    /// the time itself.
    fn search<E: Engine>(&mut self, engine: &mut E, m: usize, t0: f64, t1: f64) -> Result<(), SimError> {
        self.searches += 1;
        let mut candidates = [(0.0, f64::NEG_INFINITY); 2];
        golden_section_max(t0, t1, |t| Ok(engine.curve_values_at(t)?[m]), &mut candidates)?;
        for (t, v) in candidates {
            if v > self.peaks[m].value {
                self.peaks[m] = Peak { value: v, time_s: t };
            }
        }
        Ok(())
    }
}

/// Golden-section search for the maximum of `f` on [t0, t1], to the resolution of the time
/// itself; `last` receives the two final interior points with their values (the maximum is the
/// larger). The one search of the run's peak location and of the forward sensitivities'.
pub(super) fn golden_section_max(
    t0: f64,
    t1: f64,
    mut f: impl FnMut(f64) -> Result<f64, SimError>,
    last: &mut [(f64, f64); 2],
) -> Result<(), SimError> {
    let gr = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (t0, t1);
    let (mut c, mut d) = (b - gr * (b - a), a + gr * (b - a));
    let (mut fc, mut fd) = (f(c)?, f(d)?);
    for _ in 0..100 {
        if (b - a) <= 4.0 * f64::EPSILON * t1.abs().max(1e-9) {
            break;
        }
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - gr * (b - a);
            fc = f(c)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + gr * (b - a);
            fd = f(d)?;
        }
    }
    *last = [(c, fc), (d, fd)];
    Ok(())
}
