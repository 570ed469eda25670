//! Forces on the piston (sabot), the parachute pack and the lid (thesis 2.2.2-2.2.3,
//! 2.3.2, eq 2.37-2.53, 2.83-2.98; program 3.3.2.3.6 and 3.3.2.7, eq 3.51-3.58, 3.83-3.89).
//! All forces in N, as magnitudes unless the doc says signed; the assembly applies the signs.
//!
//! - O-rings (eq 2.37-2.38, 3.85-3.89): `F_n = E (delta / d_2) A` per ring with delta the
//!   radial squeeze, d_2 the cross-section diameter, A the contact area (the thesis reuses A
//!   for delta, docs/model.md §16); friction `mu F_n` per ring; 2 rings engaged until the
//!   piston travel reaches l2, 1 until l1, none after (the assembly's events count them).
//! - Pack spring (eq 2.83-2.85, 2.91, 3.83): `F = C exp(k x)`, x the pack compression
//!   (before E2 the piston travel, the lid being held by the pins); note `F(0) = C`, not 0.
//!   Potential energy `C/k (exp(k x) - 1)`.
//! - Pack damper (eq 2.86, 2.94, 3.84): `c v`, v the compression rate.
//! - Pack wall friction (eq 2.93, 3.86 with gauge pressure): `mu nu (P - P_env) A (L - x)/L`
//!   while the pack is in the tube.
//! - Drag (eq 2.53, 3.53 corrected to the ambient density): `0.5 rho_amb Cd A v |v|`.
//! - Gravity along the axis (eq 3.51): `m g cos(alpha)`.
//! - Coulomb friction with stick / slip, for the resting stack and stops: the friction force,
//!   the break-away margins (the root functions of a stuck body) and the state after a stop.

use super::scalar::{at_least, clamped, clamped_between, Scalar};

/// Normal force of one O-ring `E (delta / d_2) A`, N (eq 2.37); 0 if `d_2 <= 0`.
pub fn o_ring_normal_force_n(e_seal_pa: f64, delta_seal_m: f64, d_seal_m: f64, a_seal_m2: f64) -> f64 {
    if d_seal_m > 0.0 {
        (e_seal_pa * delta_seal_m / d_seal_m * a_seal_m2).max(0.0)
    } else {
        0.0
    }
}

/// The O-ring seals of the piston (Table 9), reduced once to the friction of one ring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ORingSeal {
    friction_per_ring_n: f64,
}

impl ORingSeal {
    /// Seal of rings with elastic modulus `e_seal_pa`, radial squeeze `delta_seal_m`,
    /// cross-section diameter `d_seal_m`, contact area `a_seal_m2` and friction coefficient
    /// `mu_seal`: `mu F_n` per ring (eq 2.37-2.38).
    pub fn new(e_seal_pa: f64, delta_seal_m: f64, d_seal_m: f64, a_seal_m2: f64, mu_seal: f64) -> Self {
        Self { friction_per_ring_n: mu_seal * o_ring_normal_force_n(e_seal_pa, delta_seal_m, d_seal_m, a_seal_m2) }
    }

    /// Friction of one ring `mu F_n`, N (eq 2.38).
    pub fn friction_per_ring_n(&self) -> f64 {
        self.friction_per_ring_n
    }

    /// Friction magnitude of `rings` engaged rings, N (eq 3.85, 3.87, 3.89).
    pub fn friction_n(&self, rings: u32) -> f64 {
        f64::from(rings) * self.friction_per_ring_n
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
    /// Spring force at compression x, N (eq 2.85, 2.91, 3.83). The fit is defined for
    /// `x >= 0`; for `x < 0` (no contact) it returns 0 — whether the pack touches is the
    /// assembly's event (the force jumps from 0 to C at first contact).
    pub fn force_n<D: Scalar>(&self, x_compression_m: D) -> D {
        if x_compression_m >= 0.0 {
            (x_compression_m * self.k_pack_per_m).exp() * self.c_pack_n
        } else {
            D::zero()
        }
    }

    /// Spring force of the stack before E2, whose compression is the piston travel, N: the law
    /// of [`PackSpring::force_n`] for `x >= 0`, and its smooth continuation `C exp(k x)` below
    /// 0. A stack resting on the base has travel 0, but the Newton corrections of a solver
    /// whose other states are coupled to the travel (the load cell of docs/effects.md §6) leave
    /// it at round-off either side; the jump to 0 of the no-contact law there would be a
    /// spurious force step of C.
    pub fn stack_force_n<D: Scalar>(&self, x_travel_m: D) -> D {
        if x_travel_m >= 0.0 {
            self.force_n(x_travel_m)
        } else {
            (x_travel_m * self.k_pack_per_m).exp() * self.c_pack_n
        }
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
}

/// Pack damping force `c v`, N, signed with the compression rate v (eq 2.86, 3.84).
pub fn damper_force_n<D: Scalar>(c_pack_n_s_m: f64, compression_rate_m_s: D) -> D {
    compression_rate_m_s * c_pack_n_s_m
}

/// Friction between the pack and the tube wall (eq 2.93, 3.86), its constants combined once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackWallFriction {
    /// Friction coefficient times the pack's ratio of radial to axial stress, `mu nu`.
    mu_nu: f64,
    /// Pack cross-section (the bore area), m2.
    area_m2: f64,
    /// Pack length, m.
    length_m: f64,
}

impl PackWallFriction {
    /// Wall friction of a pack of `length_m` and cross-section `area_m2` with the wall
    /// friction coefficient `mu_pack` and the stress ratio `nu_pack`.
    pub fn new(mu_pack: f64, nu_pack: f64, area_m2: f64, length_m: f64) -> Self {
        Self { mu_nu: mu_pack * nu_pack, area_m2, length_m }
    }

    /// Friction magnitude `mu nu (P_PL - P_env) A (L - x) / L`, N (eq 2.93, 3.86 with the
    /// gauge pressure: the ambient acts on both ends, docs/model.md §16). x is the pack
    /// displacement (how much of it has left the tube); `(L - x)/L` is clamped to [0, 1] (0
    /// once the pack is out, at x = L, where the assembly puts a root function). A plenum below
    /// ambient gives 0: the wall cannot pull.
    pub fn friction_n<D: Scalar>(&self, p_pl_pa: D, p_env_pa: f64, x_pack_m: D) -> D {
        if self.length_m <= 0.0 {
            return D::zero();
        }
        let in_tube = clamped((D::from(self.length_m) - x_pack_m) / self.length_m, 0.0, 1.0);
        at_least(p_pl_pa - p_env_pa, 0.0) * self.mu_nu * self.area_m2 * in_tube
    }
}

/// Drag coefficient `0.5 rho_amb Cd A` of a body of frontal area A, kg/m (eq 2.53, 3.53 with
/// the ambient density instead of the thesis' plenum-gas expression, docs/model.md §16).
pub fn drag_coefficient_kg_m(rho_ambient_kg_m3: f64, cd: f64, area_m2: f64) -> f64 {
    0.5 * rho_ambient_kg_m3 * cd * area_m2
}

/// Aerodynamic drag `0.5 rho_amb Cd A v |v|`, N, signed with v (it opposes the motion when
/// subtracted), from the [`drag_coefficient_kg_m`].
pub fn drag_force_n<D: Scalar>(drag_coefficient_kg_m: f64, v_m_s: D) -> D {
    v_m_s * drag_coefficient_kg_m * v_m_s.abs()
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

/// Gravity along the mortar axis `g cos(alpha)`, m/s2 (eq 2.95, 3.51). alpha is the angle
/// between the mortar axis (direction of ejection) and the local upward vertical: 0 for a
/// vertical ground firing (the reference's 0 rad, full weight opposing the ejection), pi/2 for
/// a horizontal axis (the thesis calls it the flight path angle, docs/model.md §14).
pub fn axial_gravity_m_s2(g_m_s2: f64, flight_path_angle_rad: f64) -> f64 {
    g_m_s2 * flight_path_angle_rad.cos()
}

/// Weight of a body along the axis `m g cos(alpha)`, N, from the [`axial_gravity_m_s2`].
/// Positive = opposing the ejection.
pub fn gravity_force_n(mass_kg: f64, g_axial_m_s2: f64) -> f64 {
    mass_kg * g_axial_m_s2
}

/// Pressure force `(P_PL - P_env) A`, N, signed (eq 2.90, 3.52 without the thesis' clipping
/// at 0: a plenum below ambient pulls the piston back, docs/model.md §16). On the piston while
/// it is in the tube; on the mortar base as long as the plenum holds gas.
pub fn pressure_force_n<D: Scalar>(p_pl_pa: D, p_env_pa: f64, area_m2: f64) -> D {
    (p_pl_pa - p_env_pa) * area_m2
}

/// Extra Coulomb friction limit of a local snag on the tube wall at the pack displacement x,
/// N (docs/effects.md §9): `F_snag sin^2(pi (x - x_s) / (x_e - x_s))` for `x_s <= x <= x_e`,
/// 0 outside. The profile and its slope vanish at both ends, so the force is C1 in x and the
/// solver needs no event at its edges.
pub fn snag_friction_n<D: Scalar>(f_snag_n: f64, x_start_m: f64, x_end_m: f64, x_m: D) -> D {
    if x_m <= x_start_m || x_m >= x_end_m || x_end_m <= x_start_m {
        return D::zero();
    }
    let s = ((x_m - x_start_m) * (std::f64::consts::PI / (x_end_m - x_start_m))).sin();
    s * s * f_snag_n
}

/// Rates `(dy/dt, d2y/dt2)` of a load cell that carries the mortar through a spring-damper
/// of natural angular frequency `omega` and damping ratio `zeta`, driven by the mount load
/// `f`: `y'' = omega^2 (f - y) - 2 zeta omega y'` (docs/effects.md §6). Its reading `y`
/// follows a step in f with the overshoot `exp(-zeta pi / sqrt(1 - zeta^2))`.
pub fn mount_filter_rates<D: Scalar>(omega_rad_s: f64, zeta: f64, f_n: D, y_n: D, ydot_n_s: D) -> (D, D) {
    (ydot_n_s, (f_n - y_n) * (omega_rad_s * omega_rad_s) - ydot_n_s * (2.0 * zeta * omega_rad_s))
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
pub fn coulomb_friction_n<D: Scalar>(state: SlideState, drive_force_n: D, friction_limit_n: D) -> D {
    let lim = at_least(friction_limit_n, 0.0);
    match state {
        SlideState::SlidingPositive => -lim,
        SlideState::SlidingNegative => lim,
        SlideState::Stuck => clamped_between(-drive_force_n, -lim, lim),
    }
}

/// The part of a friction force carried by one of the contributions to its limit, in
/// proportion to that contribution (`friction part / limit`); 0 when there is no limit.
pub fn friction_share_n<D: Scalar>(friction_n: D, part_limit_n: D, friction_limit_n: D) -> D {
    if friction_limit_n > 0.0 {
        friction_n * part_limit_n / friction_limit_n
    } else {
        D::zero()
    }
}

/// Upward break-away margin of a stuck body, `F_drive - F_lim`, N: it crosses 0 upwards when
/// the drive overcomes static friction in +x.
pub fn breakaway_up_margin_n(drive_force_n: f64, friction_limit_n: f64) -> f64 {
    drive_force_n - friction_limit_n
}

/// Downward break-away margin of a stuck body, `-(F_drive + F_lim)`, N: it crosses 0 upwards
/// when the drive overcomes static friction in -x.
pub fn breakaway_down_margin_n(drive_force_n: f64, friction_limit_n: f64) -> f64 {
    -(drive_force_n + friction_limit_n)
}

/// What a body does when its velocity reaches zero: it sticks if friction can hold it, and
/// otherwise slides the way the drive pushes, i.e. the way a break-away margin is positive. A
/// body resting on the mortar base (`on_base`) cannot start back down: the base holds it.
pub fn state_after_stop(drive_force_n: f64, friction_limit_n: f64, on_base: bool) -> SlideState {
    if breakaway_up_margin_n(drive_force_n, friction_limit_n) > 0.0 {
        SlideState::SlidingPositive
    } else if !on_base && breakaway_down_margin_n(drive_force_n, friction_limit_n) > 0.0 {
        SlideState::SlidingNegative
    } else {
        SlideState::Stuck
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snag_profile_is_c1_and_peaks_in_the_middle() {
        let f = |x: f64| -> f64 { snag_friction_n(200.0, 0.05, 0.1, x) };
        assert_eq!(f(0.04), 0.0);
        assert_eq!(f(0.11), 0.0);
        assert!((f(0.075) - 200.0).abs() < 1e-9);
        // The slope vanishes at the edges: the one-sided difference there is O(h), a tiny part
        // of the largest slope F pi / (x_e - x_s).
        let h = 1e-6;
        let steepest = 200.0 * std::f64::consts::PI / 0.05;
        assert!(f(0.05 + h) / h < 1e-4 * steepest, "slope at the start {}", f(0.05 + h) / h);
        assert!(f(0.1 - h) / h < 1e-4 * steepest, "slope at the end {}", f(0.1 - h) / h);
    }

    #[test]
    fn mount_filter_at_rest_and_in_equilibrium() {
        assert_eq!(mount_filter_rates::<f64>(1e4, 0.3, 0.0, 0.0, 0.0), (0.0, 0.0));
        assert_eq!(mount_filter_rates::<f64>(1e4, 0.3, 500.0, 500.0, 0.0), (0.0, 0.0));
        let (_, a): (f64, f64) = mount_filter_rates(1e4, 0.3, 600.0, 500.0, 0.0);
        assert!((a - 1e8 * 100.0).abs() < 1e-3);
    }

    /// The thesis' fit of its compression test (eq 2.85).
    const THESIS_SPRING: PackSpring = PackSpring { c_pack_n: 34.66, k_pack_per_m: 73.56 };

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn o_ring_reference_values() {
        // reference: 6 MPa * (0.3 / 2) * 2.83e-4 m2 = 254.7 N per ring, 25.47 N friction
        assert!(rel(o_ring_normal_force_n(6e6, 0.3e-3, 2e-3, 2.83e-4), 254.7) < 1e-12);
        let seal = ORingSeal::new(6e6, 0.3e-3, 2e-3, 2.83e-4, 0.1);
        assert!(rel(seal.friction_per_ring_n(), 25.47) < 1e-12);
        assert!(rel(seal.friction_n(2), 50.94) < 1e-12);
        assert!(rel(seal.friction_n(1), 25.47) < 1e-12);
        assert_eq!(seal.friction_n(0), 0.0);
        assert_eq!(ORingSeal::new(6e6, 0.3e-3, 0.0, 2.83e-4, 0.1).friction_n(2), 0.0);
    }

    #[test]
    fn pack_spring_values() {
        let s = THESIS_SPRING;
        assert_eq!(s.force_n(0.0), 34.66);
        assert_eq!(s.force_n(-0.01), 0.0);
        // reference E2: 4 * 1250 - 300 = 4700 N at x = ln(4700 / 34.66) / 73.56 = 66.8 mm
        let x = (4700.0f64 / 34.66).ln() / 73.56;
        assert!((x - 0.0668).abs() < 1e-4, "x = {x}");
        assert!(rel(s.force_n(x), 4700.0) < 1e-13);
    }

    #[test]
    fn spring_energy_equals_integral_of_force() {
        let s = THESIS_SPRING;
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
        // a linear spring (k = 0) stores C x
        assert_eq!(PackSpring { c_pack_n: 10.0, k_pack_per_m: 0.0 }.energy_j(0.5), 5.0);
    }

    #[test]
    fn pack_friction_gauge_pressure_and_length() {
        let a = std::f64::consts::PI * 0.045 * 0.045;
        let wall = PackWallFriction::new(0.2, 0.25, a, 0.3);
        let f = wall.friction_n(2e6, 101_325.0, 0.1);
        let by_hand = 0.2 * 0.25 * (2e6 - 101_325.0) * a * (0.2 / 0.3);
        assert!(rel(f, by_hand) < 1e-13);
        assert_eq!(wall.friction_n(2e6, 101_325.0, 0.3), 0.0);
        assert_eq!(wall.friction_n(2e6, 101_325.0, 0.5), 0.0);
        assert_eq!(wall.friction_n(9e4, 101_325.0, 0.0), 0.0);
        let at_rest = wall.friction_n(2e6, 101_325.0, -0.1);
        assert!(rel(at_rest, 0.2 * 0.25 * (2e6 - 101_325.0) * a) < 1e-13);
        assert_eq!(PackWallFriction::new(0.2, 0.25, a, 0.0).friction_n(2e6, 101_325.0, 0.0), 0.0);
    }

    #[test]
    fn drag_gravity_pressure_damper() {
        let rho = ambient_density_kg_m3(101_325.0, 287.05, 294.15);
        assert!(rel(rho, 101_325.0 / (287.05 * 294.15)) < 1e-14);
        let a = std::f64::consts::PI * 0.047 * 0.047;
        let k = drag_coefficient_kg_m(rho, 1.1, a);
        let d = drag_force_n(k, 45.0);
        assert!(rel(d, 0.5 * rho * 1.1 * a * 2025.0) < 1e-14);
        assert_eq!(drag_force_n(k, -45.0), -d);
        let g = axial_gravity_m_s2(9.80665, 0.0);
        assert_eq!(g, 9.80665);
        assert!(rel(gravity_force_n(2.97, g), 2.97 * 9.80665) < 1e-15);
        assert!(gravity_force_n(2.97, axial_gravity_m_s2(9.80665, std::f64::consts::FRAC_PI_2)).abs() < 1e-14);
        assert_eq!(pressure_force_n(1e5, 101_325.0, 1e-2), -13.25);
        assert_eq!(ambient_density_kg_m3(1e5, 287.0, 0.0), 0.0);
        assert_eq!(damper_force_n(150.0, -2.0), -300.0);
    }

    #[test]
    fn coulomb_stick_slip() {
        assert_eq!(coulomb_friction_n(SlideState::Stuck, 30.0, 50.0), -30.0);
        assert_eq!(coulomb_friction_n(SlideState::Stuck, 80.0, 50.0), -50.0);
        assert_eq!(coulomb_friction_n(SlideState::Stuck, -80.0, 50.0), 50.0);
        assert_eq!(coulomb_friction_n(SlideState::SlidingPositive, -80.0, 50.0), -50.0);
        assert_eq!(coulomb_friction_n(SlideState::SlidingNegative, 0.0, 50.0), 50.0);
        // the seal's share of a friction held by seal (30 N) and pack wall (10 N)
        assert_eq!(friction_share_n(-20.0, 30.0, 40.0), -15.0);
        assert_eq!(friction_share_n(-20.0, 0.0, 0.0), 0.0);
    }

    #[test]
    fn breakaway_margins_and_the_state_after_a_stop_agree() {
        assert!(breakaway_up_margin_n(30.0, 50.0) < 0.0 && breakaway_down_margin_n(30.0, 50.0) < 0.0);
        assert!(breakaway_up_margin_n(60.0, 50.0) > 0.0);
        assert!(breakaway_down_margin_n(-60.0, 50.0) > 0.0);
        assert_eq!(state_after_stop(60.0, 50.0, false), SlideState::SlidingPositive);
        assert_eq!(state_after_stop(-60.0, 50.0, false), SlideState::SlidingNegative);
        assert_eq!(state_after_stop(-60.0, 50.0, true), SlideState::Stuck);
        assert_eq!(state_after_stop(50.0, 50.0, false), SlideState::Stuck);
        assert_eq!(state_after_stop(0.0, 0.0, false), SlideState::Stuck);
        // a body that stops slides on exactly when the root function of a stuck body in the
        // same direction would already be past zero: no stop can chatter with a break-away
        for drive in [-50.000001, -50.0, -49.9, 0.0, 49.9, 50.0, 50.000001, 1e-300, -1e-300] {
            let after = state_after_stop(drive, 50.0, false);
            assert_eq!(after == SlideState::SlidingPositive, breakaway_up_margin_n(drive, 50.0) > 0.0, "{drive}");
            assert_eq!(after == SlideState::SlidingNegative, breakaway_down_margin_n(drive, 50.0) > 0.0, "{drive}");
        }
    }
}
