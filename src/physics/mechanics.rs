//! Forces on the piston (sabot), the parachute pack and the lid (thesis 2.2.2-2.2.3,
//! 2.3.2, eq 2.37-2.53, 2.83-2.98; program 3.3.2.3.6 and 3.3.2.7, eq 3.51-3.58, 3.83-3.89).
//! All forces in N, as magnitudes unless the doc says signed; the assembly applies the signs.
//!
//! - O-rings (eq 2.37-2.38, 3.85-3.89): `F_n = E (delta / d_2) A` per ring with delta the
//!   radial squeeze, d_2 the cross-section diameter, A the contact area (model.md §5 fixes the
//!   thesis' reuse of A for delta); friction `mu F_n` per ring; 2 rings engaged until the
//!   piston travel reaches l2, 1 until l1, none after.
//! - Pack spring (eq 2.83-2.85, 2.91, 3.83): `F = C exp(k x)`, x the pack compression
//!   (before E2 the piston travel, the lid being held by the pins); note `F(0) = C`, not 0.
//!   Potential energy `C/k (exp(k x) - 1)`.
//! - Pack damper (eq 2.86, 2.94, 3.84): `c v`, v the compression rate.
//! - Pack wall friction (eq 2.93, 3.86 with gauge pressure): `mu nu (P - P_env) A (L - x)/L`
//!   while the pack is in the tube.
//! - Lid drag (eq 2.53, 3.53 corrected to the ambient density): `0.5 rho_amb Cd A v |v|`.
//! - Gravity along the axis (eq 3.51): `m g cos(alpha)`.
//! - Coulomb friction with stick / slip, for the resting stack and stops.

/// O-ring seal parameters (Table 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ORingSeal {
    /// Elastic modulus of the O-ring material, Pa.
    pub e_seal_pa: f64,
    /// Radial squeeze delta, m.
    pub delta_seal_m: f64,
    /// Cross-section diameter d_2, m.
    pub d_seal_m: f64,
    /// Contact area with the tube wall, m2.
    pub a_seal_m2: f64,
    /// Friction coefficient.
    pub mu_seal: f64,
}

impl ORingSeal {
    /// Normal force of one ring `E (delta / d_2) A`, N (eq 2.37); 0 if `d_2 <= 0`.
    pub fn normal_force_n(&self) -> f64 {
        if self.d_seal_m > 0.0 {
            (self.e_seal_pa * self.delta_seal_m / self.d_seal_m * self.a_seal_m2).max(0.0)
        } else {
            0.0
        }
    }

    /// Friction of one ring `mu F_n`, N (eq 2.38).
    pub fn friction_per_ring_n(&self) -> f64 {
        self.mu_seal * self.normal_force_n()
    }

    /// Friction magnitude of `rings` engaged rings, N (eq 3.85, 3.87, 3.89).
    pub fn friction_n(&self, rings: u32) -> f64 {
        f64::from(rings) * self.friction_per_ring_n()
    }
}

/// Number of O-rings still in the bore at piston travel x (eq 2.101-2.104, 3.87-3.89): 2 for
/// `x < l2`, 1 for `l2 <= x < l1`, 0 for `x >= l1` (the top ring leaves at l2, the bottom one
/// at l1 > l2). Root functions `x - l2` and `x - l1` mark the switches.
pub fn o_rings_engaged(x_piston_m: f64, l2_m: f64, l1_m: f64) -> u32 {
    if x_piston_m < l2_m {
        2
    } else if x_piston_m < l1_m {
        1
    } else {
        0
    }
}

/// Exponential pack spring (eq 2.83-2.85): `F = C exp(k x)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackSpring {
    /// Force constant C, N (thesis 34.66).
    pub c_pack_n: f64,
    /// Exponential constant k, 1/m (thesis 73.56).
    pub k_pack_per_m: f64,
}

impl PackSpring {
    /// Thesis fit of the compression test (eq 2.85).
    pub const THESIS: Self = Self { c_pack_n: 34.66, k_pack_per_m: 73.56 };

    /// Spring force at compression x, N (eq 2.85, 2.91, 3.83). The fit is defined for
    /// `x >= 0`; for `x < 0` (no contact) it returns 0 — whether the pack touches is the
    /// assembly's event (the force jumps from 0 to C at first contact).
    pub fn force_n(&self, x_compression_m: f64) -> f64 {
        if x_compression_m >= 0.0 {
            self.c_pack_n * (self.k_pack_per_m * x_compression_m).exp()
        } else {
            0.0
        }
    }

    /// Stiffness dF/dx = k F, N/m (0 for x < 0).
    pub fn stiffness_n_m(&self, x_compression_m: f64) -> f64 {
        self.k_pack_per_m * self.force_n(x_compression_m)
    }

    /// Work to compress from 0 to x, `integral_0^x C exp(k s) ds = C/k (exp(k x) - 1)`, J
    /// (0 for x <= 0).
    pub fn energy_j(&self, x_compression_m: f64) -> f64 {
        if x_compression_m > 0.0 && self.k_pack_per_m != 0.0 {
            self.c_pack_n / self.k_pack_per_m * (self.k_pack_per_m * x_compression_m).exp_m1()
        } else if x_compression_m > 0.0 {
            self.c_pack_n * x_compression_m
        } else {
            0.0
        }
    }

    /// Compression at which the spring force reaches `force_n` (the inverse of
    /// [`Self::force_n`]), m; 0 if `force_n <= C`. E.g. the compression at E2 for
    /// `N F_pin - F_preload` (eq 3.25).
    pub fn compression_for_force_m(&self, force_n: f64) -> f64 {
        if force_n > self.c_pack_n && self.c_pack_n > 0.0 && self.k_pack_per_m > 0.0 {
            (force_n / self.c_pack_n).ln() / self.k_pack_per_m
        } else {
            0.0
        }
    }
}

/// Pack damping force `c v`, N, signed with the compression rate v (eq 2.86, 3.84).
pub fn damper_force_n(c_pack_n_s_m: f64, compression_rate_m_s: f64) -> f64 {
    c_pack_n_s_m * compression_rate_m_s
}

/// Pack / tube wall friction magnitude `mu nu (P_PL - P_env) A (L - x) / L`, N (eq 2.93,
/// 3.86 with the gauge pressure, model.md §5). x is the pack displacement (how much of it has
/// left the tube); `(L - x)/L` is clamped to [0, 1] (0 once the pack is out, at x = L, where
/// the assembly puts a root function). A plenum below ambient gives 0: the wall cannot pull.
pub fn pack_wall_friction_n(
    mu_pack: f64,
    nu_pack: f64,
    p_pl_pa: f64,
    p_env_pa: f64,
    a_pack_m2: f64,
    l_pack_m: f64,
    x_pack_m: f64,
) -> f64 {
    if l_pack_m <= 0.0 {
        return 0.0;
    }
    let in_tube = ((l_pack_m - x_pack_m) / l_pack_m).clamp(0.0, 1.0);
    mu_pack * nu_pack * (p_pl_pa - p_env_pa).max(0.0) * a_pack_m2 * in_tube
}

/// Aerodynamic drag `0.5 rho_amb Cd A v |v|`, N, signed with v (opposes the motion when
/// subtracted) (eq 2.53, 3.53 with the ambient density instead of the thesis' plenum-gas
/// expression).
pub fn drag_force_n(rho_ambient_kg_m3: f64, cd: f64, area_m2: f64, v_m_s: f64) -> f64 {
    0.5 * rho_ambient_kg_m3 * cd * area_m2 * v_m_s * v_m_s.abs()
}

/// Ideal-gas ambient density `p / (R T)`, kg/m3 (0 for non-positive T).
pub fn ambient_density_kg_m3(p_env_pa: f64, r_j_kg_k: f64, t_env_k: f64) -> f64 {
    let rt = r_j_kg_k * t_env_k;
    if rt > 0.0 {
        p_env_pa.max(0.0) / rt
    } else {
        0.0
    }
}

/// Weight component along the mortar axis `m g cos(alpha)`, N (eq 2.95, 3.51). alpha is the
/// angle between the mortar axis (direction of ejection) and the local upward vertical: 0 for a
/// vertical ground firing (the reference's 0 rad, full weight opposing the ejection), pi/2 for
/// a horizontal axis. Positive = opposing the ejection.
pub fn gravity_force_n(mass_kg: f64, g_m_s2: f64, flight_path_angle_rad: f64) -> f64 {
    mass_kg * g_m_s2 * flight_path_angle_rad.cos()
}

/// Pressure force on the piston `(P_PL - P_env) A`, N, signed (eq 2.90, 3.52 without the
/// thesis' clipping at 0: a plenum below ambient pulls the piston back, model.md §5).
pub fn pressure_force_n(p_pl_pa: f64, p_env_pa: f64, area_m2: f64) -> f64 {
    (p_pl_pa - p_env_pa) * area_m2
}

/// Coulomb friction state of a body that can rest on a support.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlideState {
    /// At rest: static friction balances the drive up to its limit.
    Stuck,
    /// Sliding in the +x direction.
    SlidingPositive,
    /// Sliding in the -x direction.
    SlidingNegative,
}

/// Coulomb friction force (signed, along +x), N. Sliding: `-+F_lim` opposing the motion
/// (the direction is the state, fixed between events, not the sign of a velocity that may be
/// 0 at a restart). Stuck: it cancels the net drive, clamped to `[-F_lim, F_lim]`.
pub fn coulomb_friction_n(state: SlideState, drive_force_n: f64, friction_limit_n: f64) -> f64 {
    let lim = friction_limit_n.max(0.0);
    match state {
        SlideState::SlidingPositive => -lim,
        SlideState::SlidingNegative => lim,
        SlideState::Stuck => (-drive_force_n).clamp(-lim, lim),
    }
}

/// Break-away root function for a stuck body: `|drive| - F_lim` crosses 0 upwards when it
/// starts to slide (then in the direction of the drive).
pub fn breakaway_margin_n(drive_force_n: f64, friction_limit_n: f64) -> f64 {
    drive_force_n.abs() - friction_limit_n.max(0.0)
}

/// State a stuck body enters at break-away, from the sign of the drive.
pub fn slide_direction(drive_force_n: f64) -> SlideState {
    if drive_force_n > 0.0 {
        SlideState::SlidingPositive
    } else if drive_force_n < 0.0 {
        SlideState::SlidingNegative
    } else {
        SlideState::Stuck
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn o_ring_reference_values() {
        // reference: 6 MPa * (0.3 / 2) * 2.83e-4 m2 = 254.7 N per ring, 25.47 N friction
        let seal = ORingSeal { e_seal_pa: 6e6, delta_seal_m: 0.3e-3, d_seal_m: 2e-3, a_seal_m2: 2.83e-4, mu_seal: 0.1 };
        assert!(rel(seal.normal_force_n(), 254.7) < 1e-12);
        assert!(rel(seal.friction_n(2), 50.94) < 1e-12);
        assert_eq!(o_rings_engaged(0.0, 0.31, 0.325), 2);
        assert_eq!(o_rings_engaged(0.31, 0.31, 0.325), 1);
        assert_eq!(o_rings_engaged(0.3249, 0.31, 0.325), 1);
        assert_eq!(o_rings_engaged(0.325, 0.31, 0.325), 0);
        assert_eq!(seal.friction_n(0), 0.0);
        let bad = ORingSeal { d_seal_m: 0.0, ..seal };
        assert_eq!(bad.normal_force_n(), 0.0);
    }

    #[test]
    fn pack_spring_values_and_inverse() {
        let s = PackSpring::THESIS;
        assert_eq!(s.force_n(0.0), 34.66);
        assert_eq!(s.force_n(-0.01), 0.0);
        // reference E2: 4 * 1250 - 300 = 4700 N at x = ln(4700 / 34.66) / 73.56 = 66.8 mm
        let x = s.compression_for_force_m(4700.0);
        assert!((x - 0.0668).abs() < 1e-4, "x = {x}");
        assert!(rel(s.force_n(x), 4700.0) < 1e-13);
        assert!(rel(s.stiffness_n_m(x), 73.56 * 4700.0) < 1e-13);
    }

    #[test]
    fn spring_energy_equals_integral_of_force() {
        let s = PackSpring::THESIS;
        let x_end = 0.0668;
        // composite Simpson of F over [0, x_end]
        let n = 2000;
        let h = x_end / n as f64;
        let mut sum = s.force_n(0.0) + s.force_n(x_end);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            sum += w * s.force_n(i as f64 * h);
        }
        let integral = sum * h / 3.0;
        assert!(rel(s.energy_j(x_end), integral) < 1e-12, "{} vs {integral}", s.energy_j(x_end));
        // by hand: 34.66 / 73.56 (exp(73.56 * 0.0668) - 1)
        let by_hand = 34.66 / 73.56 * ((73.56f64 * 0.0668).exp() - 1.0);
        assert!(rel(s.energy_j(x_end), by_hand) < 1e-13);
        assert_eq!(s.energy_j(-1.0), 0.0);
        // dE/dx = F
        let (x, d) = (0.03, 1e-7);
        let fd = (s.energy_j(x + d) - s.energy_j(x - d)) / (2.0 * d);
        assert!(rel(fd, s.force_n(x)) < 1e-8);
    }

    #[test]
    fn pack_friction_gauge_pressure_and_length() {
        let a = std::f64::consts::PI * 0.045 * 0.045;
        let f = pack_wall_friction_n(0.2, 0.25, 2e6, 101_325.0, a, 0.3, 0.1);
        let by_hand = 0.2 * 0.25 * (2e6 - 101_325.0) * a * (0.2 / 0.3);
        assert!(rel(f, by_hand) < 1e-13);
        assert_eq!(pack_wall_friction_n(0.2, 0.25, 2e6, 101_325.0, a, 0.3, 0.3), 0.0);
        assert_eq!(pack_wall_friction_n(0.2, 0.25, 2e6, 101_325.0, a, 0.3, 0.5), 0.0);
        assert_eq!(pack_wall_friction_n(0.2, 0.25, 9e4, 101_325.0, a, 0.3, 0.0), 0.0);
        let at_rest = pack_wall_friction_n(0.2, 0.25, 2e6, 101_325.0, a, 0.3, -0.1);
        assert!(rel(at_rest, 0.2 * 0.25 * (2e6 - 101_325.0) * a) < 1e-13);
    }

    #[test]
    fn drag_gravity_pressure() {
        let rho = ambient_density_kg_m3(101_325.0, 287.05, 294.15);
        assert!(rel(rho, 101_325.0 / (287.05 * 294.15)) < 1e-14);
        let a = std::f64::consts::PI * 0.047 * 0.047;
        let d = drag_force_n(rho, 1.1, a, 45.0);
        assert!(rel(d, 0.5 * rho * 1.1 * a * 2025.0) < 1e-14);
        assert_eq!(drag_force_n(rho, 1.1, a, -45.0), -d);
        assert!(rel(gravity_force_n(2.97, 9.80665, 0.0), 2.97 * 9.80665) < 1e-15);
        assert!(gravity_force_n(2.97, 9.80665, std::f64::consts::FRAC_PI_2).abs() < 1e-14);
        assert_eq!(pressure_force_n(1e5, 101_325.0, 1e-2), -13.25);
        assert_eq!(ambient_density_kg_m3(1e5, 287.0, 0.0), 0.0);
    }

    #[test]
    fn coulomb_stick_slip() {
        assert_eq!(coulomb_friction_n(SlideState::Stuck, 30.0, 50.0), -30.0);
        assert_eq!(coulomb_friction_n(SlideState::Stuck, 80.0, 50.0), -50.0);
        assert_eq!(coulomb_friction_n(SlideState::Stuck, -80.0, 50.0), 50.0);
        assert_eq!(coulomb_friction_n(SlideState::SlidingPositive, -80.0, 50.0), -50.0);
        assert_eq!(coulomb_friction_n(SlideState::SlidingNegative, 0.0, 50.0), 50.0);
        assert!(breakaway_margin_n(30.0, 50.0) < 0.0);
        assert!(breakaway_margin_n(-60.0, 50.0) > 0.0);
        assert_eq!(slide_direction(-60.0), SlideState::SlidingNegative);
        assert_eq!(slide_direction(60.0), SlideState::SlidingPositive);
        assert_eq!(slide_direction(0.0), SlideState::Stuck);
    }
}
