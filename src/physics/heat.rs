//! Wall heat losses (thesis eq 2.35-2.36, program 3.44-3.49, check 4.1.1.5).
//!
//! Convective `Q_c = h_c A (T_g - T_w)` (eq 2.35) and radiative
//! `Q_r = eps_g eps_w sigma A (T_g^4 - T_w^4)` (eq 2.36): the emissivities of the gas and of
//! the wall multiply (eq 3.46-3.47, and the separate variations of eps_gas, eps_GG, eps_PL in
//! 4.1.1.5). All rates in W, positive from the gas to the wall.
//!
//! Each wall is one lump whose state is the heat it has absorbed, `Q_w` (`dQ_w/dt = Q`), with
//! the heat capacity per unit wetted area `rho_w c_w s_w` (Tables 5 and 8: density, heat
//! capacity, thickness). Its temperature is `T_w = T_0 + Q_w / (rho_w c_w s_w A_w(t))`. This
//! departs from the thesis' `dT_w/dt = Q / C_w` (eq 3.7, 3.18): when the wetted area grows
//! (the post-combustion chamber opens after E1, the piston uncovers tube wall), the new wall
//! joins the lump at `T_0`, so the lump keeps its energy `Q_w` and its temperature drops,
//! whereas `dT_w/dt = Q / C_w` with a growing `C_w` would change the stored energy with no
//! heat to pay for it (docs/model.md §8).
//!
//! The wetted areas grow with the same opened fraction and piston travel as the gas volumes
//! they bound, unclamped like them (a trial step past "burst disk fully open" sees a fraction
//! above 1 in both, consistent with the merge rate).

use super::scalar::{at_least, Scalar};

/// Stefan-Boltzmann constant, W/(m2 K4) (CODATA 2018).
pub const STEFAN_BOLTZMANN_W_M2_K4: f64 = 5.670374419e-8;

/// Convective heat flow gas -> wall `h A (T_g - T_w)`, W (eq 2.35, 3.44-3.45).
pub fn convective_heat_rate_w<D: Scalar>(h_w_m2_k: f64, area_m2: D, t_gas_k: D, t_wall_k: D) -> D {
    area_m2 * h_w_m2_k * (t_gas_k - t_wall_k)
}

/// Radiative heat flow gas -> wall `eps_g eps_w sigma A (T_g^4 - T_w^4)`, W (eq 2.36,
/// 3.46-3.47), with `radiation_w_m2_k4 = eps_g eps_w sigma`. Negative temperatures (a trial
/// step) count as 0 K so the flow keeps the sign of the temperature difference.
pub fn radiative_heat_rate_w<D: Scalar>(radiation_w_m2_k4: f64, area_m2: D, t_gas_k: D, t_wall_k: D) -> D {
    let (tg, tw) = (at_least(t_gas_k, 0.0), at_least(t_wall_k, 0.0));
    area_m2 * radiation_w_m2_k4 * (tg.powi(4) - tw.powi(4))
}

/// Convective heat flow gas -> wall with a coefficient that grows with the gas pressure,
/// `h_ref (p / p_ref)^n A (T_g - T_w)`, W (docs/effects.md §3: turbulent forced convection
/// `Nu ~ Re^0.8` gives `h ~ rho^0.8`, and at a nearly constant temperature `rho ~ p`). A
/// non-positive pressure (a trial step) counts as 0.
pub fn pressure_scaled_convection_w<D: Scalar>(
    h_ref_w_m2_k: f64,
    p_ref_pa: f64,
    exponent: f64,
    p_gas_pa: D,
    area_m2: D,
    t_gas_k: D,
    t_wall_k: D,
) -> D {
    let ratio = at_least(p_gas_pa / p_ref_pa, 0.0);
    let scale = if ratio > 0.0 { ratio.powf(exponent) } else { D::zero() };
    convective_heat_rate_w(h_ref_w_m2_k, area_m2 * scale, t_gas_k, t_wall_k)
}

/// Parameters of the heat exchange between one gas volume and its wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallExchange {
    /// Convective coefficient h_c, W/(m2 K) (thesis 4.1.1.5: 3.5e4 GG, 3.5e3 plenum).
    pub h_w_m2_k: f64,
    /// Radiative coefficient `eps_gas eps_wall sigma`, W/(m2 K4) (thesis: gas 0.7, wall 0.1 GG,
    /// 0.0525 plenum).
    pub radiation_w_m2_k4: f64,
}

impl WallExchange {
    /// Exchange with the convective coefficient h_c and the gas and wall emissivities.
    pub fn new(h_w_m2_k: f64, eps_gas: f64, eps_wall: f64) -> Self {
        Self { h_w_m2_k, radiation_w_m2_k4: eps_gas * eps_wall * STEFAN_BOLTZMANN_W_M2_K4 }
    }

    /// Total heat flow gas -> wall, W (eq 3.48-3.49).
    pub fn heat_rate_w<D: Scalar>(&self, area_m2: D, t_gas_k: D, t_wall_k: D) -> D {
        convective_heat_rate_w(self.h_w_m2_k, area_m2, t_gas_k, t_wall_k)
            + radiative_heat_rate_w(self.radiation_w_m2_k4, area_m2, t_gas_k, t_wall_k)
    }
}

/// Heat capacity of a wall per unit wetted area, `rho_w c_w s_w`, J/(K m2).
pub fn heat_capacity_per_area_j_km2(rho_wall_kg_m3: f64, c_wall_j_kg_k: f64, s_wall_m: f64) -> f64 {
    rho_wall_kg_m3 * c_wall_j_kg_k * s_wall_m
}

/// Temperature of a lumped wall that started at `t_initial_k` and has absorbed
/// `heat_absorbed_j` over the wetted area `area_m2`: `T_0 + Q_w / (rho_w c_w s_w A_w)`, K.
pub fn lumped_wall_temperature_k<D: Scalar>(
    t_initial_k: f64,
    heat_absorbed_j: D,
    capacity_per_area_j_km2: f64,
    area_m2: D,
) -> D {
    heat_absorbed_j / (area_m2 * capacity_per_area_j_km2) + t_initial_k
}

/// Heated GG wall area `A_cc + f_open A_pcc`, m2 (eq 3.44, 3.46): the post-combustion chamber
/// joins as the burst disk opens; `f_open` is its opened fraction (0 before E1, 1 after the
/// opening; a ramp over `tau_burst` in between).
pub fn gas_generator_wall_area_m2(a_cc_m2: f64, a_pcc_m2: f64, f_open: f64) -> f64 {
    a_cc_m2 + f_open * a_pcc_m2
}

/// Heated plenum wall area `A_PL0 + pi D_bore x`, m2 (eq 3.45, 3.47): the tube wall uncovered
/// by the piston travel x is added; `bore_perimeter_m` is `pi D_bore`.
pub fn plenum_wall_area_m2<D: Scalar>(a_pl0_m2: f64, bore_perimeter_m: f64, travel_m: D) -> D {
    travel_m * bore_perimeter_m + a_pl0_m2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_scaled_convection_by_hand() {
        // At the reference pressure it is the plain convection; at 4 times it, 4^0.8 times more.
        let at_ref: f64 = pressure_scaled_convection_w(1e3, 1e7, 0.8, 1e7, 4e-3, 2900.0, 300.0);
        assert!((at_ref - convective_heat_rate_w(1e3, 4e-3, 2900.0, 300.0)).abs() < 1e-9);
        let at_4: f64 = pressure_scaled_convection_w(1e3, 1e7, 0.8, 4e7, 4e-3, 2900.0, 300.0);
        assert!((at_4 / at_ref - 4f64.powf(0.8)).abs() < 1e-12);
        assert_eq!(pressure_scaled_convection_w::<f64>(1e3, 1e7, 0.8, -1.0, 4e-3, 2900.0, 300.0), 0.0);
    }

    #[test]
    fn convective_and_radiative_by_hand() {
        // GG baseline: h = 3.5e4, A = 4e-3, Tg = 2900, Tw = 300
        let qc = convective_heat_rate_w(3.5e4, 4e-3, 2900.0, 300.0);
        assert!((qc - 3.5e4 * 4e-3 * 2600.0_f64).abs() < 1e-9);
        let ex = WallExchange::new(3.5e4, 0.7, 0.1);
        let qr = radiative_heat_rate_w(ex.radiation_w_m2_k4, 4e-3, 2900.0, 300.0);
        let by_hand = 0.07 * 5.670374419e-8 * 4e-3 * (2900f64.powi(4) - 300f64.powi(4));
        assert!((qr / by_hand - 1.0).abs() < 1e-14);
        // 4.1.1.5: convection dominates (factor > 100 here)
        assert!(qc > 100.0 * qr);
        assert!((ex.heat_rate_w(4e-3, 2900.0, 300.0) - (qc + qr)).abs() < 1e-9);
        // no gas emissivity (model.radiation = false): convection only
        assert_eq!(WallExchange::new(3.5e4, 0.0, 0.1).heat_rate_w(4e-3, 2900.0, 300.0), qc);
    }

    #[test]
    fn sign_and_equilibrium() {
        let ex = WallExchange::new(3.5e3, 0.7, 0.0525);
        assert_eq!(ex.heat_rate_w(1e-2, 500.0, 500.0), 0.0);
        assert!(ex.heat_rate_w(1e-2, 400.0, 500.0) < 0.0);
        let rad = WallExchange::new(0.0, 0.7, 0.1).radiation_w_m2_k4;
        assert!(radiative_heat_rate_w(rad, 1.0, -5.0, 300.0) < 0.0);
        assert!(radiative_heat_rate_w(rad, 1.0, -5.0, 300.0_f64).is_finite());
    }

    #[test]
    fn wall_capacity_temperature_and_areas() {
        // steel GG wall: 7850 * 490 * 0.5e-3 = 1923.25 J/(K m2), 7.693 J/K over 4e-3 m2
        let c = heat_capacity_per_area_j_km2(7850.0, 490.0, 0.5e-3);
        assert!((c - 1923.25).abs() < 1e-9);
        // 7.693 J absorbed over 4e-3 m2: 1 K above the start
        assert!((lumped_wall_temperature_k(294.15, 7.693_f64, c, 4e-3) - 295.15).abs() < 1e-12);
        assert_eq!(gas_generator_wall_area_m2(4e-3, 6e-3, 0.0), 4e-3);
        assert!((gas_generator_wall_area_m2(4e-3, 6e-3, 0.5) - 7e-3).abs() < 1e-18);
        let perimeter = std::f64::consts::PI * 0.09;
        let a = plenum_wall_area_m2(1e-2, perimeter, 0.3);
        assert!((a - (1e-2 + std::f64::consts::PI * 0.09 * 0.3)).abs() < 1e-15);
        assert_eq!(plenum_wall_area_m2(1e-2, perimeter, 0.0), 1e-2);
    }

    #[test]
    fn growing_wall_keeps_its_energy() {
        // The lump's stored energy C A (T_w - T_0) is the absorbed heat for any area: a wall
        // that doubles its wetted area with no heat flow halves its temperature rise.
        let c = heat_capacity_per_area_j_km2(2700.0, 900.0, 0.5e-3);
        let (t0, q) = (294.15, 50.0);
        for a in [1e-2, 2e-2, 3.7e-2] {
            let tw = lumped_wall_temperature_k(t0, q, c, a);
            assert!((c * a * (tw - t0) / q - 1.0).abs() < 1e-12, "area {a}");
        }
        let rise = |a: f64| lumped_wall_temperature_k(t0, q, c, a) - t0;
        assert!((rise(2e-2) / rise(1e-2) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn lumped_wall_energy_is_conserved() {
        // gas at constant heat capacity exchanging with a wall: explicit small steps keep
        // C_g T_g + Q_w constant and drive both to the common temperature
        let ex = WallExchange::new(3.5e4, 0.7, 0.1);
        let (cg, c, a) = (0.5, heat_capacity_per_area_j_km2(7850.0, 490.0, 0.5e-3), 4e-3);
        let t0 = 300.0;
        let (mut tg, mut q_wall): (f64, f64) = (2900.0, 0.0);
        let e0 = cg * tg;
        let dt = 1e-6;
        for _ in 0..200_000 {
            let tw = lumped_wall_temperature_k(t0, q_wall, c, a);
            let q = ex.heat_rate_w(a, tg, tw);
            tg -= q / cg * dt;
            q_wall += q * dt;
        }
        assert!(((cg * tg + q_wall) / e0 - 1.0).abs() < 1e-12);
        let t_eq = (e0 + c * a * t0) / (cg + c * a);
        let tw = lumped_wall_temperature_k(t0, q_wall, c, a);
        assert!((tg - t_eq).abs() < 1e-6 && (tw - t_eq).abs() < 1e-6);
    }
}
