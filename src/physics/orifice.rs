//! Compressible flow through orifices (thesis eq 2.71-2.74, program 3.78-3.82, check 4.1.1.3).
//!
//! With the upstream state (p_u, T_u, R, gamma, b), the downstream pressure p_d and
//! `pr = p_d / p_u`, the Noble-Abel upstream density `rho_u = p_u / (R T_u + b p_u)` (eq 3.78
//! with the sign of the covolume term corrected) and the effective area `Cd n A_o` (eq 2.73):
//! - critical ratio `pr_cr = (2 / (gamma + 1))^(gamma / (gamma - 1))` (eq 2.71, 3.79);
//! - unchoked, `pr > pr_cr` (eq 3.80; 2.72 in the ideal-gas form):
//!   `mdot = Cd n A_o sqrt(2 p_u rho_u gamma/(gamma-1) (pr^(2/gamma) - pr^((gamma+1)/gamma)))`;
//! - choked, `pr <= pr_cr` (eq 3.81-3.82; 2.74):
//!   `mdot = Cd n A_o sqrt(gamma p_u rho_u (2/(gamma+1))^((gamma+1)/(gamma-1)))`.
//!
//! The two branches agree at `pr_cr`, and so do their slopes (the unchoked law has its
//! maximum there), so the choke transition needs no root function.
//!
//! Either direction: the flow goes from the higher to the lower pressure with the properties
//! of the higher-pressure side ([`mass_flow_kg_s`] returns it signed, positive from side a to
//! side b), so reverse flow and volumes below ambient come out of the physics (the thesis
//! clips them, eq 3.42; docs/model.md §16).
//!
//! Regularisation near `p_a = p_b`: the unchoked law behaves like `sqrt(2 rho_u dp)`, whose
//! slope is infinite at `dp = 0`. The flow is multiplied by
//! `sqrt(|dp| / sqrt(dp^2 + delta^2))` with `delta = eps p_u`, `eps` =
//! [`DEFAULT_DP_REGULARISATION`] = 1e-6: this is `1 - delta^2 / (4 dp^2) + ...` for
//! `|dp| >> delta` (below 2.5e-5 relative for `|dp| > 100 delta`, i.e. 1e-4 p_u, and
//! 1e-13 for choked flow), makes the flow linear in dp with a finite slope
//! `Cd n A_o sqrt(2 rho_u / delta)` near 0, keeps it exactly antisymmetric and zero at equal
//! pressures, and is smooth. Its largest absolute change, at `|dp| ~ delta / 4`, is
//! `0.26 Cd n A_o sqrt(2 rho_u delta)`, about 5e-4 of the choked flow of the same upstream
//! state (asserted < 1e-3); mass and energy balances are unaffected (the same flow leaves one
//! volume and enters the other).
//! The flow is still only continuous (not smooth) through `dp = 0` when the two sides'
//! densities differ, because the upstream side changes there.
//!
//! The vent (plenum to the surroundings after E3, eq 3.43) is the same law through the skirt
//! gap, an exact annulus ([`annulus_area_m2`]), and then the curtain uncovered as the skirt
//! leaves the muzzle ([`vent_curtain_area_eff_m2`]).

use super::gas::{noble_abel_density_kg_m3, GasSpecies};
use super::scalar::{at_least, constant, hypot, Scalar};

/// Relative pressure difference below which the unchoked law is regularised (see module doc).
pub const DEFAULT_DP_REGULARISATION: f64 = 1e-6;

/// Gas state on one side of an orifice (`f64`, or a [`Scalar`] carrying derivatives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowState<D = f64> {
    /// Static pressure, Pa.
    pub p_pa: D,
    /// Gas temperature, K.
    pub t_k: D,
    /// Specific gas constant, J/(kg K).
    pub r_j_kg_k: D,
    /// Ratio of specific heats.
    pub gamma: D,
    /// Noble-Abel covolume, m3/kg.
    pub covolume_m3_kg: D,
}

impl<D: Scalar> FlowState<D> {
    /// A gas (a species or a mixture's constants) at (p, T).
    pub fn new(gas: &GasSpecies<D>, p_pa: D, t_k: D) -> Self {
        Self { p_pa, t_k, r_j_kg_k: gas.r_j_kg_k, gamma: gas.gamma(), covolume_m3_kg: gas.covolume_m3_kg }
    }

    /// Noble-Abel density `p / (R T + b p)`, kg/m3 (0 outside the domain).
    pub fn density_kg_m3(&self) -> D {
        noble_abel_density_kg_m3(self.p_pa, self.t_k, self.r_j_kg_k, self.covolume_m3_kg)
    }
}

impl FlowState {
    /// A fixed state (the surroundings) as constants of the scalar type `D`.
    pub fn lift<D: Scalar>(&self) -> FlowState<D> {
        FlowState {
            p_pa: constant(self.p_pa),
            t_k: constant(self.t_k),
            r_j_kg_k: constant(self.r_j_kg_k),
            gamma: constant(self.gamma),
            covolume_m3_kg: constant(self.covolume_m3_kg),
        }
    }
}

/// Critical pressure ratio `(2/(gamma+1))^(gamma/(gamma-1))` (eq 2.71, 3.79).
pub fn critical_pressure_ratio<D: Scalar>(gamma: D) -> D {
    let g = at_least(gamma, 1.0 + 1e-9);
    (constant::<D>(2.0) / (g + 1.0)).powd(g / (g - 1.0))
}

/// Area of one circular orifice of diameter D, m2.
pub fn circle_area_m2(diameter_m: f64) -> f64 {
    0.25 * std::f64::consts::PI * diameter_m * diameter_m
}

/// Effective area `Cd n pi D^2 / 4` of `n_orifices` orifices, m2 (eq 2.73).
pub fn effective_area_m2(n_orifices: f64, orifice_diameter_m: f64, cd: f64) -> f64 {
    cd * n_orifices * circle_area_m2(orifice_diameter_m)
}

/// Exact area of the annulus between a bore of diameter `bore_diameter_m` and a coaxial body
/// `radial_gap_m` smaller in radius (the skirt gap of the vent), m2:
/// `pi ((D/2)^2 - (D/2 - gap)^2) = pi gap (D - gap)`. The thin-gap form `pi D gap` is larger
/// by `gap / (D - gap)` (0.28 % for the reference 0.25 mm in 90 mm). The gap is clamped to
/// `[0, D/2]`.
pub fn annulus_area_m2(bore_diameter_m: f64, radial_gap_m: f64) -> f64 {
    let d = bore_diameter_m.max(0.0);
    let gap = radial_gap_m.clamp(0.0, 0.5 * d);
    std::f64::consts::PI * gap * (d - gap)
}

/// One-way flow from `up` to a lower pressure `p_down_pa` through `effective_area_m2`, kg/s,
/// unregularised (eq 3.78-3.82). 0 if `p_down >= p_up` or the upstream state is outside the
/// domain (p, T <= 0); a negative downstream pressure counts as 0 (choked).
pub fn one_way_mass_flow_kg_s<D: Scalar>(effective_area_m2: D, up: &FlowState<D>, p_down_pa: D) -> D {
    let p_u = up.p_pa;
    let rho_u = up.density_kg_m3();
    if p_u <= 0.0 || rho_u <= 0.0 || p_down_pa >= p_u || effective_area_m2 <= 0.0 {
        return D::zero();
    }
    let g = at_least(up.gamma, 1.0 + 1e-9);
    let pr = at_least(p_down_pa, 0.0) / p_u;
    let pr_cr = critical_pressure_ratio(g);
    let flux2 = if pr <= pr_cr {
        // van Kerckhoven function squared, eq 3.81
        g * (constant::<D>(2.0) / (g + 1.0)).powd((g + 1.0) / (g - 1.0))
    } else {
        // pr^(2/g) - pr^((g+1)/g) = pr^(2/g) (1 - pr^((g-1)/g)), with expm1/ln_1p so that the
        // bracket keeps its relative accuracy as pr -> 1
        let ln_pr = (-(p_u - p_down_pa) / p_u).ln_1p();
        let bracket = (constant::<D>(2.0) / g * ln_pr).exp() * -((g - 1.0) / g * ln_pr).exp_m1();
        g * 2.0 / (g - 1.0) * bracket
    };
    effective_area_m2 * (p_u * rho_u * at_least(flux2, 0.0)).sqrt()
}

/// Signed flow from side a to side b (negative: from b to a), kg/s, with the upstream
/// properties of the higher-pressure side and the default regularisation.
pub fn mass_flow_kg_s<D: Scalar>(effective_area_m2: D, a: &FlowState<D>, b: &FlowState<D>) -> D {
    mass_flow_regularised_kg_s(effective_area_m2, a, b, DEFAULT_DP_REGULARISATION)
}

/// As [`mass_flow_kg_s`] with the relative regularisation scale `eps` (0 turns it off).
pub fn mass_flow_regularised_kg_s<D: Scalar>(effective_area_m2: D, a: &FlowState<D>, b: &FlowState<D>, eps: f64) -> D {
    let (up, p_down, sign) = if a.p_pa >= b.p_pa { (a, b.p_pa, 1.0) } else { (b, a.p_pa, -1.0) };
    let dp = up.p_pa - p_down;
    let delta = up.p_pa * eps.max(0.0);
    if dp == 0.0 {
        // Equal pressures: no flow, where the regularised law is linear in dp with the slope
        // Cd n A_o sqrt(2 rho_u / delta) (module doc). Written as dp times that slope, the value
        // is exactly 0 and the derivative is the law's (upstream side a, as for p_a > p_b),
        // which a constant 0 would drop from the Jacobian.
        let rho_u = up.density_kg_m3();
        return if delta > 0.0 && rho_u > 0.0 && effective_area_m2 > 0.0 {
            dp * effective_area_m2 * (rho_u * 2.0 / delta).sqrt()
        } else {
            D::zero()
        };
    }
    let raw = one_way_mass_flow_kg_s(effective_area_m2, up, p_down);
    if raw == 0.0 {
        return D::zero();
    }
    let factor = if delta > 0.0 { (dp / hypot(dp, delta)).sqrt() } else { D::one() };
    raw * sign * factor
}

/// Effective vent area while the lower edge of the piston skirt is `lift_m` above the muzzle,
/// m2: the skirt gap `Cd A_gap` plus the curtain `Cd pi D h` (the curtain area of a poppet
/// valve at lift h) between the muzzle lip and the skirt edge, which keeps the area continuous
/// at E3 (h = 0; docs/model.md §6.2). `curtain_eff_m` is `Cd pi D`; a negative lift counts as 0.
/// Where the curtain reaches the bore area is the caller's event.
pub fn vent_curtain_area_eff_m2<D: Scalar>(gap_area_eff_m2: f64, curtain_eff_m: f64, lift_m: D) -> D {
    at_least(lift_m, 0.0) * curtain_eff_m + gap_area_eff_m2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gg(p_pa: f64) -> FlowState {
        FlowState { p_pa, t_k: 2900.0, r_j_kg_k: 339.37, gamma: 1.23, covolume_m3_kg: 0.001 }
    }
    fn plenum(p_pa: f64) -> FlowState {
        FlowState { p_pa, t_k: 294.15, r_j_kg_k: 287.05, gamma: 1.4, covolume_m3_kg: 0.0 }
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn choked_rate_matches_eq_2_74_by_hand() {
        let a_eff = effective_area_m2(8.0, 1.2e-3, 0.8);
        assert!(rel(a_eff, 0.8 * 8.0 * std::f64::consts::PI * 0.36e-6) < 1e-14);
        let up = gg(80e6);
        // eq 2.74 with the Noble-Abel density: mdot = A p sqrt(gamma / (R T + b p))
        // (2/(g+1))^((g+1)/(2(g-1))); ideal-gas 2.74 is the b = 0 case
        let g: f64 = 1.23;
        let by_hand = a_eff
            * 80e6
            * (g / (339.37 * 2900.0 + 0.001 * 80e6)).sqrt()
            * (2.0 / (g + 1.0)).powf((g + 1.0) / (2.0 * (g - 1.0)));
        let m = mass_flow_kg_s(a_eff, &up, &plenum(1e6));
        assert!(rel(m, by_hand) < 1e-12, "{m} vs {by_hand}");
        assert!(1e6 / 80e6 < critical_pressure_ratio(1.23));
        // ideal-gas limit is eq 2.74 as printed: p A / sqrt(T) sqrt(g/R) (...)
        let ideal = FlowState { covolume_m3_kg: 0.0, ..up };
        let eq274 =
            80e6 * a_eff / 2900f64.sqrt() * (g / 339.37).sqrt() * (2.0 / (g + 1.0)).powf((g + 1.0) / (2.0 * (g - 1.0)));
        assert!(rel(mass_flow_kg_s(a_eff, &ideal, &plenum(1e6)), eq274) < 1e-12);
    }

    #[test]
    fn continuous_at_critical_ratio() {
        let up = gg(10e6);
        let pr = critical_pressure_ratio(1.23);
        let a = 1e-5;
        let h = 1e-9;
        let below = one_way_mass_flow_kg_s(a, &up, 10e6 * (pr - h));
        let above = one_way_mass_flow_kg_s(a, &up, 10e6 * (pr + h));
        assert!(rel(above, below) < 1e-12, "{below} {above}");
        // slope also continuous: the unchoked law is flat at pr_cr
        let above2 = one_way_mass_flow_kg_s(a, &up, 10e6 * (pr + 1e-4));
        assert!(rel(above2, below) < 1e-6);
    }

    #[test]
    fn unchoked_matches_eq_3_80_by_hand() {
        let up = gg(2e6);
        let (p_d, g): (f64, f64) = (1.5e6, 1.23);
        let rho = 2e6 / (339.37 * 2900.0 + 0.001 * 2e6);
        let pr = p_d / 2e6;
        let by_hand = 1e-5 * (2.0 * 2e6 * rho * g / (g - 1.0) * (pr.powf(2.0 / g) - pr.powf((g + 1.0) / g))).sqrt();
        let m = mass_flow_regularised_kg_s(1e-5, &up, &plenum(p_d), 0.0);
        assert!(rel(m, by_hand) < 1e-12);
        // the default regularisation changes it by delta^2 / (4 dp^2) = 4e-12 at dp = p / 4
        let change = rel(mass_flow_kg_s(1e-5, &up, &plenum(p_d)), by_hand);
        assert!((change - 4e-12).abs() < 1e-12, "{change:e}");
    }

    #[test]
    fn zero_at_equal_pressure_and_antisymmetric() {
        let a = 1e-5;
        assert_eq!(mass_flow_kg_s(a, &gg(1e6), &plenum(1e6)), 0.0);
        for &(pa, pb) in &[(3e6, 1e6), (1e6, 3e6), (1.0001e6, 1e6), (1e6, 1e6 + 0.3), (50e6, 0.1e6)] {
            let ab = mass_flow_kg_s(a, &gg(pa), &plenum(pb));
            let ba = mass_flow_kg_s(a, &plenum(pb), &gg(pa));
            assert_eq!(ab, -ba, "({pa}, {pb})");
            assert_eq!(ab > 0.0, pa > pb);
        }
        // reverse flow uses the plenum (upstream) properties
        let rev = mass_flow_kg_s(a, &gg(1e6), &plenum(3e6));
        let expect = -one_way_mass_flow_kg_s(a, &plenum(3e6), 1e6);
        assert!(rel(rev, expect) < 1e-12);
    }

    #[test]
    fn regularisation_gives_finite_slope_and_small_change() {
        let a = 1e-5;
        let p = 1e6;
        let f = |dp: f64| mass_flow_kg_s(a, &plenum(p + dp), &plenum(p));
        // finite slope at 0: Cd n A sqrt(2 rho / delta)
        let rho = plenum(p).density_kg_m3();
        let slope0 = a * (2.0 * rho / (1e-6 * p)).sqrt();
        let fd = (f(1e-4) - f(-1e-4)) / 2e-4;
        assert!(rel(fd, slope0) < 1e-3, "{fd} vs {slope0}");
        // change vs the raw law: 2.5e-5 at dp = 100 delta, and < 1e-3 of choked flow anywhere
        let raw = |dp: f64| mass_flow_regularised_kg_s(a, &plenum(p + dp), &plenum(p), 0.0);
        assert!(rel(f(100.0), raw(100.0)) < 2.51e-5);
        let choked = one_way_mass_flow_kg_s(a, &plenum(p), 0.0);
        let mut worst: f64 = 0.0;
        for k in 0..200 {
            let dp = 1e-3 * 1.08f64.powi(k);
            worst = worst.max((f(dp) - raw(dp)).abs() / choked);
        }
        assert!(worst < 1e-3 && worst > 3e-4, "worst change {worst:e} of choked flow");
    }

    #[test]
    fn derivatives_follow_the_law_and_keep_the_slope_at_equal_pressures() {
        use num_dual::Dual64;
        let a = 1e-5;
        // the downstream pressure as the variable, everything else constant
        let with_p =
            |s: FlowState, dp_seed: f64| FlowState { p_pa: Dual64::new(s.p_pa, dp_seed), ..s.lift::<Dual64>() };
        let area = Dual64::from_re(a);
        // unchoked and choked: the dual slope is the central difference of the f64 law
        for p_down in [1.5e6, 0.3e6] {
            let m = mass_flow_kg_s(area, &gg(2e6).lift(), &with_p(plenum(p_down), 1.0));
            let h = 1.0;
            let fd = (mass_flow_kg_s(a, &gg(2e6), &plenum(p_down + h))
                - mass_flow_kg_s(a, &gg(2e6), &plenum(p_down - h)))
                / (2.0 * h);
            assert!(rel(m.re, mass_flow_kg_s(a, &gg(2e6), &plenum(p_down))) < 1e-14);
            assert!((m.eps - fd).abs() <= 1e-6 * fd.abs().max(1e-12), "{p_down}: {} vs {fd}", m.eps);
        }
        // equal pressures: no flow, and the regularised slope Cd n A sqrt(2 rho_u / delta)
        let p = 1e6;
        let m = mass_flow_kg_s(area, &with_p(plenum(p), 1.0), &plenum(p).lift());
        assert_eq!(m.re, 0.0);
        assert_eq!(m.re.to_bits(), mass_flow_kg_s(a, &plenum(p), &plenum(p)).to_bits());
        let slope0 = a * (2.0 * plenum(p).density_kg_m3() / (DEFAULT_DP_REGULARISATION * p)).sqrt();
        assert!((m.eps - slope0).abs() < 1e-12 * slope0, "{} vs {slope0}", m.eps);
        let fd = (mass_flow_kg_s(a, &plenum(p + 1e-4), &plenum(p)) - mass_flow_kg_s(a, &plenum(p - 1e-4), &plenum(p)))
            / 2e-4;
        assert!((m.eps - fd).abs() < 1e-3 * slope0, "{} vs {fd}", m.eps);
    }

    #[test]
    fn degenerate_inputs_give_zero() {
        assert_eq!(mass_flow_kg_s(1e-5, &gg(0.0), &plenum(0.0)), 0.0);
        assert_eq!(mass_flow_kg_s(1e-5, &gg(-1e5), &plenum(-2e5)), 0.0);
        assert_eq!(mass_flow_kg_s(0.0, &gg(1e6), &plenum(1e5)), 0.0);
        let neg_down = mass_flow_kg_s(1e-5, &gg(1e6), &plenum(-1e3));
        assert!(rel(neg_down, one_way_mass_flow_kg_s(1e-5, &gg(1e6), 0.0)) < 1e-12);
    }

    #[test]
    fn vent_curtain_grows_from_the_skirt_gap() {
        let (d, cd) = (0.09, 0.6);
        let gap = cd * annulus_area_m2(d, 0.25e-3);
        let curtain = cd * std::f64::consts::PI * d;
        // continuous at E3 and below it, linear in the lift above
        assert_eq!(vent_curtain_area_eff_m2(gap, curtain, 0.0), gap);
        assert_eq!(vent_curtain_area_eff_m2(gap, curtain, -1e-3), gap);
        let h = 5e-3;
        assert!(rel(vent_curtain_area_eff_m2(gap, curtain, h), gap + cd * std::f64::consts::PI * d * h) < 1e-15);
        // the curtain matches the bore at about h = D/4 (exactly: (A - A_gap) / (pi D))
        let h_full = (circle_area_m2(d) - annulus_area_m2(d, 0.25e-3)) / (std::f64::consts::PI * d);
        assert!((h_full - d / 4.0).abs() < 0.3e-3);
        assert!(rel(vent_curtain_area_eff_m2(gap, curtain, h_full), cd * circle_area_m2(d)) < 1e-12);
    }

    #[test]
    fn annulus_area() {
        let a = annulus_area_m2(0.09, 0.25e-3);
        let exact = std::f64::consts::PI * (0.045f64.powi(2) - (0.045f64 - 0.25e-3).powi(2));
        assert!(rel(a, exact) < 1e-12);
        let thin = std::f64::consts::PI * 0.09 * 0.25e-3;
        assert!((thin / a - 1.0 - 0.25e-3 / (0.09 - 0.25e-3)).abs() < 1e-12);
        assert_eq!(annulus_area_m2(0.09, -1.0), 0.0);
        assert!(rel(annulus_area_m2(0.09, 1.0), circle_area_m2(0.09)) < 1e-14);
    }
}
