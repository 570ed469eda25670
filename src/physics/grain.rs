//! Stals multi-perforated grain, N = 7 (thesis section 2.1.2, eq 2.9-2.32; program 3.3.2.5,
//! eq 3.62-3.77; check 4.1.1.2.2).
//!
//! Geometry: a cylinder of outer diameter D and length L with one central perforation and six
//! on the circle of radius `OA = (D + d) / 4`, all of diameter d. With that pitch all webs are
//! equal, `w = (D - 3 d) / 4`. Every surface (outer, perforations, both ends) regresses by the
//! same distance `e` (Piobert; the thesis' `r`, the state `s[0]` of eq 3.1), so the thesis'
//! `u = 2 e`: outer diameter `D - u`, perforations `d + u`, length `L - u`.
//!
//! Phases of `e`:
//! 1. pre-burnthrough, `0 <= e < w/2`: eq 2.11-2.13 / 3.69 (the grain count multiplies the
//!    whole surface, correcting eq 3.69);
//! 2. slivers, `w/2 <= e`: the web is gone and the section splits into 6 large outer slivers
//!    (between two ring perforations and the outer surface) and 6 small inner slivers (between
//!    the centre and two ring perforations), eq 2.21-2.32 / 3.62-3.77 with the corrections of
//!    docs/model.md §16.4: angle OAQ by arccos (law of cosines), Phi with denominator
//!    `2 OA OQ`, `Phi1 = arccos(OA / (2 OZ))`, `beta1 = 2 pi/(N-1) - 2 Phi1`, and the exact
//!    `sqrt(3)` for the thesis' 1.73206;
//! 3. burnt out once both sliver kinds have vanished (`beta1 <= 0` and `beta <= 0`): S = V = 0.
//!
//! The sliver formulas give each sliver's cross-section area (the end-surface terms are twice
//! it) and its perimeter (the lateral terms), and both are exact for parallel-layer burning of
//! this geometry: they are plane geometry of circles, not fits. The volume is therefore
//! analytic in every phase, `V = (L - 2e) A_section(e)`, and `S = -dV/de` holds exactly. The
//! tests check this three ways: the section area against a pixel count of the real geometry,
//! the perimeter against `-dA/de`, and the integral of S from 0 to burnout (composite
//! Gauss-Legendre, graded at the square-root ends of the sliver phase) against the initial
//! volume of eq 2.12: it matches to round-off (5.5e-16 relative measured, 1e-12 asserted). The
//! thesis' constant 1.73206 instead of sqrt(3) alone would leave an error of order 1e-8.
//!
//! S is continuous everywhere (at burnthrough the sliver arcs add up to the full circles, at
//! each sliver burnout both its area and perimeter vanish), but not smooth: just after
//! burnthrough the neighbouring circles become secant and S drops like `sqrt(e - w/2)`
//! (infinite slope, a real feature of the geometry: -10 % of S within 1e-6 m of regression),
//! and the large slivers vanish like `sqrt(e_burnout - e)`. An assembly should put root
//! functions at the phase boundaries [`Grain::phase_boundaries_m`] so the integrator restarts
//! there instead of stepping over them.

use std::f64::consts::PI;

use super::scalar::{at_least, clamped, constant, Scalar};

/// Why a grain geometry was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GrainError {
    /// Only the 7-perforation Stals geometry is implemented.
    UnsupportedPerforationCount(u32),
    /// A dimension is not finite and positive.
    NonPositiveDimension,
    /// `D <= 3 d`: no web between the perforations.
    NoWeb,
    /// The grain is too short: its ends would meet before the slivers burn out
    /// (`L <= 2 e_burnout`), which the Stals formulas do not cover.
    TooShort,
}

impl std::fmt::Display for GrainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnsupportedPerforationCount(n) => {
                write!(f, "grain with {n} perforations: only N = 7 is supported")
            }
            Self::NonPositiveDimension => write!(f, "grain dimensions must be finite and > 0"),
            Self::NoWeb => write!(f, "grain outer diameter must exceed 3 perforation diameters"),
            Self::TooShort => write!(f, "grain length must exceed twice its burnout distance"),
        }
    }
}

impl std::error::Error for GrainError {}

/// Burning phase of a grain at a regression distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GrainPhase {
    /// Web not yet burnt through.
    PreBurnthrough,
    /// Both large and small slivers burning.
    Slivers,
    /// One sliver kind has burnt out (for N = 7 grains of usual proportions: the small inner
    /// slivers), the other still burns.
    LastSlivers,
    /// Nothing left.
    BurntOut,
}

/// Cross-section of one grain at a regression distance: area (m2) and burning perimeter (m).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Section<D> {
    area_m2: D,
    perimeter_m: D,
}

/// A 7-perforation grain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grain {
    outer_diameter_m: f64,
    perforation_diameter_m: f64,
    length_m: f64,
    e_burnthrough_m: f64,
    e_small_out_m: f64,
    e_large_out_m: f64,
    /// Burnthrough, first sliver kind gone, burnout (m), computed once: every root-function
    /// evaluation reads them.
    boundaries_m: [f64; 3],
}

/// Number of ring perforations and of each sliver kind (N - 1).
const RING: f64 = 6.0;
/// Total perforations N.
const N_PERF: f64 = 7.0;

fn clamp_cos<D: Scalar>(x: D) -> D {
    clamped(x, -1.0, 1.0)
}

impl Grain {
    /// Grain of outer diameter D, perforation diameter d, length L (m) with `n_perforations`
    /// (must be 7).
    pub fn new(
        outer_diameter_m: f64,
        perforation_diameter_m: f64,
        length_m: f64,
        n_perforations: u32,
    ) -> Result<Self, GrainError> {
        if n_perforations != 7 {
            return Err(GrainError::UnsupportedPerforationCount(n_perforations));
        }
        let dims = [outer_diameter_m, perforation_diameter_m, length_m];
        if dims.iter().any(|x| !x.is_finite() || *x <= 0.0) {
            return Err(GrainError::NonPositiveDimension);
        }
        let (dd, d) = (outer_diameter_m, perforation_diameter_m);
        if dd <= 3.0 * d {
            return Err(GrainError::NoWeb);
        }
        let oa = 0.25 * (dd + d);
        let web = 0.25 * (dd - 3.0 * d);
        // small slivers vanish when the three perforation circles (pairwise distance OA) meet
        // at the centroid of their triangle: d/2 + e = OA / sqrt(3)
        let e_small_out_m = oa / 3f64.sqrt() - 0.5 * d;
        // large slivers vanish when the outer circle and two neighbouring ring perforations
        // meet at one point Y on the bisector: |Y - A|^2 = OQ^2 + OA^2 - 2 OA OQ cos(pi/6)
        // = (d/2 + e)^2 with OQ = D/2 - e; the e^2 terms cancel, so e is explicit
        let c = (PI / RING).cos();
        let e_large_out_m = (0.25 * dd * dd - 0.25 * d * d + oa * oa - oa * c * dd) / (dd + d - 2.0 * oa * c);
        let e_burnthrough_m = 0.5 * web;
        let burnout = e_small_out_m.max(e_large_out_m);
        if length_m <= 2.0 * burnout {
            return Err(GrainError::TooShort);
        }
        Ok(Self {
            outer_diameter_m,
            perforation_diameter_m,
            length_m,
            e_burnthrough_m,
            e_small_out_m,
            e_large_out_m,
            boundaries_m: [e_burnthrough_m, e_small_out_m.min(e_large_out_m), burnout],
        })
    }

    /// Phase boundaries in e (m): burnthrough, first sliver kind gone, burnout. Root
    /// functions `e - boundary` locate the slope changes of S.
    pub fn phase_boundaries_m(&self) -> [f64; 3] {
        self.boundaries_m
    }

    /// Phase at regression distance `e` (negative e counts as 0).
    fn phase(&self, e_m: f64) -> GrainPhase {
        let [b0, b1, b2] = self.boundaries_m;
        if e_m < b0 {
            GrainPhase::PreBurnthrough
        } else if e_m < b1 {
            GrainPhase::Slivers
        } else if e_m < b2 {
            GrainPhase::LastSlivers
        } else {
            GrainPhase::BurntOut
        }
    }

    /// Initial volume of one grain, eq 2.12: `pi/4 L (D^2 - N d^2)`.
    fn initial_volume_m3(&self) -> f64 {
        let (dd, d, l) = (self.outer_diameter_m, self.perforation_diameter_m, self.length_m);
        0.25 * PI * l * (dd * dd - N_PERF * d * d)
    }

    /// Number of grains in a load of `m_load_kg` at solid density `rho_prop_kg_m3`
    /// (fractional in general): `m / (rho V0)`. 0 for a non-positive density.
    pub fn grain_count(&self, m_load_kg: f64, rho_prop_kg_m3: f64) -> f64 {
        if rho_prop_kg_m3 > 0.0 {
            m_load_kg.max(0.0) / (rho_prop_kg_m3 * self.initial_volume_m3())
        } else {
            0.0
        }
    }

    /// Cross-section (area and burning perimeter) of one grain at regression distance e.
    fn section<D: Scalar>(&self, e_m: D) -> Section<D> {
        let e = at_least(e_m, 0.0);
        match self.phase(e.re()) {
            GrainPhase::PreBurnthrough => {
                let u = e * 2.0;
                let outer = constant::<D>(self.outer_diameter_m) - u;
                let perf = u + self.perforation_diameter_m;
                Section {
                    area_m2: (outer * outer - perf * N_PERF * perf) * (0.25 * PI),
                    perimeter_m: (outer + perf * N_PERF) * PI,
                }
            }
            GrainPhase::BurntOut => Section { area_m2: D::zero(), perimeter_m: D::zero() },
            _ => {
                let mut s = Section { area_m2: D::zero(), perimeter_m: D::zero() };
                if e < self.e_large_out_m {
                    let l = self.large_sliver(e);
                    s.area_m2 += l.area_m2 * RING;
                    s.perimeter_m += l.perimeter_m * RING;
                }
                if e < self.e_small_out_m {
                    let sm = self.small_sliver(e);
                    s.area_m2 += sm.area_m2 * RING;
                    s.perimeter_m += sm.perimeter_m * RING;
                }
                s
            }
        }
    }

    /// Burning surface of one grain at regression distance e, m2: `(L - 2e) P + 2 A`
    /// (eq 2.13 before burnthrough, eq 2.28-2.32 / 3.70-3.77 after; 0 after burnout).
    /// Negative e is treated as 0.
    pub fn surface_m2<D: Scalar>(&self, e_m: D) -> D {
        let e = at_least(e_m, 0.0);
        let s = self.section(e);
        at_least((constant::<D>(self.length_m) - e * 2.0) * s.perimeter_m + s.area_m2 * 2.0, 0.0)
    }

    /// One large outer sliver (eq 2.21-2.25, 2.28, 2.30 corrected): bounded by the outer
    /// circle (arc OQ beta) and two ring perforations (arcs AQ chi each).
    fn large_sliver<D: Scalar>(&self, e: D) -> Section<D> {
        let oa = 0.25 * (self.outer_diameter_m + self.perforation_diameter_m);
        let ad = oa * (PI / RING).sin();
        let aq = e + 0.5 * self.perforation_diameter_m;
        let oq = constant::<D>(0.5 * self.outer_diameter_m) - e;
        let omega = clamp_cos(constant::<D>(ad) / aq).acos();
        let oaq = clamp_cos((aq * aq + oa * oa - oq * oq) / (aq * (2.0 * oa))).acos();
        let chi = at_least(oaq - omega - PI * (0.5 - 1.0 / RING), 0.0);
        let phi = clamp_cos((oq * oq + oa * oa - aq * aq) / (oq * (2.0 * oa))).acos();
        let beta = at_least((constant::<D>(PI / RING) - phi) * 2.0, 0.0);
        let half_chord_outer = oq * (beta * 0.5).sin();
        let chord_perf = aq * 2.0 * (chi * 0.5).sin();
        let height = at_least(chord_perf * chord_perf - half_chord_outer * half_chord_outer, 0.0).sqrt();
        let area = half_chord_outer * height + oq * 0.5 * oq * (beta - beta.sin()) - aq * aq * (chi - chi.sin());
        Section { area_m2: at_least(area, 0.0), perimeter_m: beta * oq + chi * 2.0 * aq }
    }

    /// One small inner sliver (eq 2.26-2.27, 2.29, 2.31 corrected): the curvilinear triangle
    /// between three circles of radius OZ whose centres are OA apart.
    fn small_sliver<D: Scalar>(&self, e: D) -> Section<D> {
        let oa = 0.25 * (self.outer_diameter_m + self.perforation_diameter_m);
        let oz = e + 0.5 * self.perforation_diameter_m;
        let phi1 = clamp_cos(constant::<D>(oa) / (oz * 2.0)).acos();
        let beta1 = at_least(constant::<D>(2.0 * PI / RING) - phi1 * 2.0, 0.0);
        let s = (beta1 * 0.5).sin();
        let area = oz * oz * (s * 3f64.sqrt() * s - (beta1 - beta1.sin()) * 1.5);
        Section { area_m2: at_least(area, 0.0), perimeter_m: oz * 3.0 * beta1 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference() -> Grain {
        Grain::new(3.2e-3, 0.4e-3, 5e-3, 7).unwrap()
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// Remaining volume of one grain, `(L - 2e) A(e)`: the integral of S from e to burnout.
    fn volume_m3(g: &Grain, e: f64) -> f64 {
        let e = e.max(0.0);
        ((g.length_m - 2.0 * e) * g.section(e).area_m2).max(0.0)
    }

    /// Initial surface of the reference grain by hand, eq 2.11:
    /// `pi L (D + N d) + pi/2 (D^2 - N d^2)` = 34.56 pi mm2.
    fn reference_initial_surface_m2() -> f64 {
        let (dd, d, l) = (3.2e-3, 0.4e-3, 5e-3);
        PI * l * (dd + 7.0 * d) + 0.5 * PI * (dd * dd - 7.0 * d * d)
    }

    /// Composite 5-point Gauss-Legendre of f over [a, b] with n panels.
    fn gauss(f: &dyn Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let x = [0.0, 0.538_469_310_105_683, -0.538_469_310_105_683, 0.906_179_845_938_664, -0.906_179_845_938_664];
        let w = [
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
            0.236_926_885_056_189,
        ];
        let h = (b - a) / n as f64;
        let mut sum = 0.0;
        for i in 0..n {
            let c = a + (i as f64 + 0.5) * h;
            for k in 0..5 {
                sum += w[k] * f(c + 0.5 * h * x[k]);
            }
        }
        sum * 0.5 * h
    }

    #[test]
    fn reference_grain_dimensions() {
        let g = reference();
        let [eb, es, eo] = g.phase_boundaries_m();
        // web w = (D - 3 d) / 4 = 0.5 mm, burnt through from both sides at w / 2
        assert!(rel(eb, 0.25e-3) < 1e-12);
        // V0 = pi/4 * 5 * (3.2^2 - 7 * 0.4^2) mm3 = 11.4 pi = 35.814 mm3
        assert!(rel(g.initial_volume_m3(), 11.4 * PI * 1e-9) < 1e-13);
        assert!((g.initial_volume_m3() * 1e9 - 35.81).abs() < 0.005);
        // S0 = pi 5 (3.2 + 2.8) + pi/2 (10.24 - 1.12) = 34.56 pi mm2
        assert!(rel(reference_initial_surface_m2(), 34.56 * PI * 1e-6) < 1e-13);
        assert!(rel(g.surface_m2(0.0), reference_initial_surface_m2()) < 1e-14);
        assert!(rel(volume_m3(&g, 0.0), g.initial_volume_m3()) < 1e-14);
        // 8.01 g at 1600 kg/m3: 139.8 grains
        let n = g.grain_count(8.01e-3, 1600.0);
        assert!((n - 139.8).abs() < 0.05, "n = {n}");
        // sliver burnouts by hand: small at OA/sqrt(3) - d/2, large (last) from the linear
        // equation
        assert!(rel(es, 0.9e-3 / 3f64.sqrt() - 0.2e-3) < 1e-12);
        let c = (PI / 6.0).cos();
        let el_mm = (2.56 - 0.04 + 0.81 - 0.9 * c * 3.2) / (3.6 - 1.8 * c);
        assert!(rel(eo, el_mm * 1e-3) < 1e-12);
        assert!((eo - 0.4095e-3).abs() < 1e-7);
        assert_eq!(g.phase(0.1e-3), GrainPhase::PreBurnthrough);
        assert_eq!(g.phase(0.3e-3), GrainPhase::Slivers);
        assert_eq!(g.phase(0.35e-3), GrainPhase::LastSlivers);
        assert_eq!(g.phase(0.5e-3), GrainPhase::BurntOut);
    }

    #[test]
    fn pre_burnthrough_matches_eq_2_13_and_form_function() {
        let g = reference();
        let (dd, d, l, n) = (3.2e-3, 0.4e-3, 5e-3, 7.0);
        // Stals form-function coefficients (eq 2.10, 2.14-2.16) in SI: before burnthrough the
        // burnt fraction is z = a1 e + a2 e^2 + a3 e^3
        let q = l * (dd * dd - n * d * d);
        let a1 = 2.0 * (2.0 * l * (dd + n * d) + dd * dd - n * d * d) / q;
        let a2 = -4.0 * (2.0 * (dd + n * d) - l * (n - 1.0)) / q;
        let a3 = -8.0 * (n - 1.0) / q;
        for &e in &[0.0, 0.05e-3, 0.13e-3, 0.2499e-3] {
            let u = 2.0 * e;
            let s213 = PI * (l - u) * (dd - u + n * (d + u)) + 0.5 * PI * ((dd - u).powi(2) - n * (d + u).powi(2));
            assert!(rel(g.surface_m2(e), s213) < 1e-13);
            let z = a1 * e + a2 * e * e + a3 * e * e * e;
            let z_vol = 1.0 - volume_m3(&g, e) / g.initial_volume_m3();
            assert!((z - z_vol).abs() < 1e-12, "e = {e}: {z} vs {z_vol}");
        }
    }

    #[test]
    fn surface_and_volume_continuous_at_burnthrough() {
        let g = reference();
        let eb = g.phase_boundaries_m()[0];
        let s0 = g.surface_m2(eb);
        // from below: polynomial, converges linearly (1e-7: round-off in the tangency of
        // the circles at e_b is amplified by the square root)
        assert!(rel(g.surface_m2(eb - 1e-13), s0) < 1e-7);
        // from above the neighbouring circles become secant and the lost arcs grow like
        // sqrt(e - e_b): the jump must shrink 10x per 100x smaller step and vanish
        let d1 = (g.surface_m2(eb + 1e-12) - s0).abs();
        let d2 = (g.surface_m2(eb + 1e-14) - s0).abs();
        assert!((d1 / d2 - 10.0).abs() < 0.5, "not a sqrt onset: {d1} {d2}");
        assert!(rel(g.surface_m2(eb + 1e-18), s0) < 1e-7);
        let (v_minus, v_plus) = (volume_m3(&g, eb - 1e-13), volume_m3(&g, eb + 1e-13));
        assert!(rel(v_plus, v_minus) < 1e-8, "{v_minus} vs {v_plus}");
        // section area at burnthrough from the slivers equals the pre-burnthrough one, and
        // the sliver arcs cover the full circles
        let slivers = g.section(eb);
        let pre = 0.25 * PI * ((3.2e-3 - 0.5e-3_f64).powi(2) - 7.0 * (0.4e-3 + 0.5e-3_f64).powi(2));
        assert!(rel(slivers.area_m2, pre) < 1e-12);
        let p_circles = PI * ((3.2e-3 - 0.5e-3) + 7.0 * (0.4e-3 + 0.5e-3));
        assert!(rel(slivers.perimeter_m, p_circles) < 1e-7);
    }

    #[test]
    fn surface_continuous_everywhere_and_zero_after_burnout() {
        let g = reference();
        let s0 = reference_initial_surface_m2();
        for b in g.phase_boundaries_m() {
            let (lo, hi) = (g.surface_m2(b - 1e-18), g.surface_m2(b + 1e-18));
            assert!((lo - hi).abs() < 1e-6 * s0, "at {b}: {lo} {hi}");
        }
        let eo = g.phase_boundaries_m()[2];
        assert!(g.surface_m2(eo - 1e-16) < 1e-5 * s0);
        assert_eq!(g.surface_m2(eo), 0.0);
        assert_eq!(g.surface_m2(1.0), 0.0);
        assert_eq!(volume_m3(&g, 1.0), 0.0);
        assert_eq!(g.surface_m2(-1.0), s0);
        // sampled: finite, non-negative, no jumps beyond what the sqrt onsets allow
        let n = 20_000;
        let de = 1.05 * eo / n as f64;
        let mut prev = g.surface_m2(0.0);
        for i in 1..=n {
            let s = g.surface_m2(i as f64 * de);
            assert!(s.is_finite() && s >= 0.0);
            assert!((s - prev).abs() < 2e-2 * s0, "jump at {i}");
            prev = s;
        }
    }

    #[test]
    fn sliver_perimeter_is_minus_area_derivative() {
        let g = reference();
        for &e in &[0.26e-3, 0.29e-3, 0.315e-3, 0.33e-3, 0.38e-3, 0.405e-3] {
            let h = 1e-10;
            let da = (g.section(e + h).area_m2 - g.section(e - h).area_m2) / (2.0 * h);
            let p = g.section(e).perimeter_m;
            assert!(rel(-da, p) < 1e-5, "e = {e}: -dA/de = {} P = {p}", -da);
        }
    }

    #[test]
    fn sliver_area_matches_pixel_count_of_real_geometry() {
        // independent check of eq 2.30-2.31: count the points of one 60-degree sector inside
        // the outer circle and outside all seven perforations
        let g = reference();
        let oa = 0.9e-3;
        for &e in &[0.27e-3, 0.30e-3, 0.36e-3] {
            let r_out = 1.6e-3 - e;
            let r_p = 0.2e-3 + e;
            let centres: Vec<(f64, f64)> = std::iter::once((0.0, 0.0))
                .chain((0..6).map(|k| {
                    let a = k as f64 * PI / 3.0;
                    (oa * a.cos(), oa * a.sin())
                }))
                .collect();
            let n = 1500;
            let h = r_out / n as f64;
            let mut count = 0usize;
            for i in 0..n {
                let x = (i as f64 + 0.5) * h;
                for j in 0..n {
                    let y = (j as f64 + 0.5) * h;
                    // sector 0..60 degrees: y >= 0 and below the 60-degree line
                    if y > x * 3f64.sqrt() || x * x + y * y > r_out * r_out {
                        continue;
                    }
                    if centres.iter().all(|(cx, cy)| (x - cx).powi(2) + (y - cy).powi(2) > r_p * r_p) {
                        count += 1;
                    }
                }
            }
            let pixel_area = 6.0 * count as f64 * h * h;
            let a = g.section(e).area_m2;
            assert!(rel(a, pixel_area) < 3e-3, "e = {e}: {a} vs {pixel_area}");
        }
    }

    /// Integral of f over [a, b] with the substitution e = a + (b - a) t^2, which removes a
    /// square-root behaviour of f at a.
    fn gauss_graded_at_start(f: &dyn Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let g = |t: f64| 2.0 * (b - a) * t * f(a + (b - a) * t * t);
        gauss(&g, 0.0, 1.0, n)
    }

    /// Same with the square-root behaviour at b.
    fn gauss_graded_at_end(f: &dyn Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let g = |t: f64| 2.0 * (b - a) * t * f(b - (b - a) * t * t);
        gauss(&g, 0.0, 1.0, n)
    }

    #[test]
    fn integral_of_surface_equals_initial_volume() {
        // check 4 of docs/model.md §17.2: integral of S over the whole regression = V0. Per phase, so the
        // quadrature never straddles a slope change; the sliver angles (arccos near 1) give S
        // a square-root behaviour just after burnthrough and just before burnout, removed by
        // graded substitutions
        let g = reference();
        let f = |e: f64| g.surface_m2(e);
        let [b0, b1, b2] = g.phase_boundaries_m();
        let integral =
            gauss(&f, 0.0, b0, 4) + gauss_graded_at_start(&f, b0, b1, 200) + gauss_graded_at_end(&f, b1, b2, 200);
        let v0 = g.initial_volume_m3();
        let err = rel(integral, v0);
        eprintln!("integral of S over the regression vs V0: rel {err:e}");
        assert!(err < 1e-12, "integral S de = {integral}, V0 = {v0}, rel {err:e}");
        // and V(0) - V(e) = integral_0^e S at an interior sliver point
        let e = 0.3e-3;
        let part = gauss(&f, 0.0, b0, 4) + gauss_graded_at_start(&f, b0, e, 200);
        assert!(rel(part, v0 - volume_m3(&g, e)) < 1e-12);
    }

    #[test]
    fn rejects_unsupported_geometry() {
        assert_eq!(Grain::new(3.2e-3, 0.4e-3, 5e-3, 19), Err(GrainError::UnsupportedPerforationCount(19)));
        assert_eq!(Grain::new(1.2e-3, 0.4e-3, 5e-3, 7), Err(GrainError::NoWeb));
        assert_eq!(Grain::new(3.2e-3, 0.4e-3, 0.5e-3, 7), Err(GrainError::TooShort));
        assert_eq!(Grain::new(f64::NAN, 0.4e-3, 5e-3, 7), Err(GrainError::NonPositiveDimension));
    }
}
