//! Wall heat losses (thesis eq 2.35-2.36, program 3.44-3.49, check 4.1.1.5).
//!
//! Convective `Q_c = h_c A (T_g - T_w)` (eq 2.35) and radiative
//! `Q_r = eps_g eps_w sigma A (T_g^4 - T_w^4)` (eq 2.36): the emissivities of the gas and of
//! the wall multiply (eq 3.46-3.47, and the separate variations of eps_gas, eps_GG, eps_PL in
//! 4.1.1.5). All rates in W, positive from the gas to the wall. The wall is one lumped
//! temperature state with heat capacity `rho_w c_w s_w A` (Tables 5 and 8: density, heat
//! capacity, thickness), `dT_w/dt = Q / C_w` (eq 3.7, 3.18).

/// Stefan-Boltzmann constant, W/(m2 K4) (CODATA 2018).
pub const STEFAN_BOLTZMANN_W_M2_K4: f64 = 5.670374419e-8;

/// Convective heat flow gas -> wall `h A (T_g - T_w)`, W (eq 2.35, 3.44-3.45).
pub fn convective_heat_rate_w(h_w_m2_k: f64, area_m2: f64, t_gas_k: f64, t_wall_k: f64) -> f64 {
    h_w_m2_k * area_m2 * (t_gas_k - t_wall_k)
}

/// Radiative heat flow gas -> wall `eps_g eps_w sigma A (T_g^4 - T_w^4)`, W (eq 2.36,
/// 3.46-3.47). Negative temperatures (a trial step) count as 0 K so the flow keeps the sign
/// of the temperature difference.
pub fn radiative_heat_rate_w(eps_gas: f64, eps_wall: f64, area_m2: f64, t_gas_k: f64, t_wall_k: f64) -> f64 {
    let (tg, tw) = (t_gas_k.max(0.0), t_wall_k.max(0.0));
    eps_gas * eps_wall * STEFAN_BOLTZMANN_W_M2_K4 * area_m2 * (tg.powi(4) - tw.powi(4))
}

/// Parameters of the heat exchange between one gas volume and its wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallExchange {
    /// Convective coefficient h_c, W/(m2 K) (thesis 4.1.1.5: 3.5e4 GG, 3.5e3 plenum).
    pub h_w_m2_k: f64,
    /// Gas emissivity (thesis 0.7).
    pub eps_gas: f64,
    /// Wall emissivity (thesis 0.1 GG, 0.0525 plenum).
    pub eps_wall: f64,
}

impl WallExchange {
    /// Total heat flow gas -> wall, W (eq 3.48-3.49).
    pub fn heat_rate_w(&self, area_m2: f64, t_gas_k: f64, t_wall_k: f64) -> f64 {
        convective_heat_rate_w(self.h_w_m2_k, area_m2, t_gas_k, t_wall_k)
            + radiative_heat_rate_w(self.eps_gas, self.eps_wall, area_m2, t_gas_k, t_wall_k)
    }
}

/// Lumped wall heat capacity `rho_w c_w s_w A`, J/K.
pub fn wall_heat_capacity_j_k(rho_wall_kg_m3: f64, c_wall_j_kg_k: f64, s_wall_m: f64, area_m2: f64) -> f64 {
    rho_wall_kg_m3 * c_wall_j_kg_k * s_wall_m * area_m2
}

/// Heated GG wall area `A_cc + A_pcc f_open`, m2 (eq 3.44, 3.46): the post-combustion chamber
/// joins when the burst disk opens; `f_open` in [0, 1] (clamped) is its opened fraction (1
/// after E1 in the thesis, a ramp over `tau_burst` in the reference device).
pub fn gas_generator_wall_area_m2(a_cc_m2: f64, a_pcc_m2: f64, f_open: f64) -> f64 {
    a_cc_m2 + a_pcc_m2 * f_open.clamp(0.0, 1.0)
}

/// Heated plenum wall area `A_PL0 + pi D_bore x_piston`, m2 (eq 3.45, 3.47): the tube wall
/// uncovered by the piston travel is added; negative travel counts as 0.
pub fn plenum_wall_area_m2(a_pl0_m2: f64, bore_diameter_m: f64, x_piston_m: f64) -> f64 {
    a_pl0_m2 + std::f64::consts::PI * bore_diameter_m * x_piston_m.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convective_and_radiative_by_hand() {
        // GG baseline: h = 3.5e4, A = 4e-3, Tg = 2900, Tw = 300
        let qc = convective_heat_rate_w(3.5e4, 4e-3, 2900.0, 300.0);
        assert!((qc - 3.5e4 * 4e-3 * 2600.0).abs() < 1e-9);
        let qr = radiative_heat_rate_w(0.7, 0.1, 4e-3, 2900.0, 300.0);
        let by_hand = 0.07 * 5.670374419e-8 * 4e-3 * (2900f64.powi(4) - 300f64.powi(4));
        assert!((qr / by_hand - 1.0).abs() < 1e-14);
        // 4.1.1.5: convection dominates (factor > 100 here)
        assert!(qc > 100.0 * qr);
        let ex = WallExchange { h_w_m2_k: 3.5e4, eps_gas: 0.7, eps_wall: 0.1 };
        assert!((ex.heat_rate_w(4e-3, 2900.0, 300.0) - (qc + qr)).abs() < 1e-9);
    }

    #[test]
    fn sign_and_equilibrium() {
        let ex = WallExchange { h_w_m2_k: 3.5e3, eps_gas: 0.7, eps_wall: 0.0525 };
        assert_eq!(ex.heat_rate_w(1e-2, 500.0, 500.0), 0.0);
        assert!(ex.heat_rate_w(1e-2, 400.0, 500.0) < 0.0);
        assert!(radiative_heat_rate_w(0.7, 0.1, 1.0, -5.0, 300.0) < 0.0);
        assert!(radiative_heat_rate_w(0.7, 0.1, 1.0, -5.0, 300.0).is_finite());
    }

    #[test]
    fn wall_capacity_and_areas() {
        // steel GG wall: 7850 * 490 * 0.5e-3 * 4e-3 = 7.693 J/K
        let c = wall_heat_capacity_j_k(7850.0, 490.0, 0.5e-3, 4e-3);
        assert!((c - 7.693).abs() < 1e-12);
        assert_eq!(gas_generator_wall_area_m2(4e-3, 6e-3, 0.0), 4e-3);
        assert!((gas_generator_wall_area_m2(4e-3, 6e-3, 2.0) - 1e-2).abs() < 1e-18);
        let a = plenum_wall_area_m2(1e-2, 0.09, 0.3);
        assert!((a - (1e-2 + std::f64::consts::PI * 0.09 * 0.3)).abs() < 1e-15);
        assert_eq!(plenum_wall_area_m2(1e-2, 0.09, -1.0), 1e-2);
    }

    #[test]
    fn lumped_wall_energy_is_conserved() {
        // gas at constant heat capacity exchanging with a wall: explicit small steps keep
        // C_g T_g + C_w T_w constant and drive both to the common temperature
        let ex = WallExchange { h_w_m2_k: 3.5e4, eps_gas: 0.7, eps_wall: 0.1 };
        let (cg, cw, a) = (0.5, wall_heat_capacity_j_k(7850.0, 490.0, 0.5e-3, 4e-3), 4e-3);
        let (mut tg, mut tw) = (2900.0, 300.0);
        let e0 = cg * tg + cw * tw;
        let dt = 1e-6;
        for _ in 0..200_000 {
            let q = ex.heat_rate_w(a, tg, tw);
            tg -= q / cg * dt;
            tw += q / cw * dt;
        }
        assert!(((cg * tg + cw * tw) / e0 - 1.0).abs() < 1e-12);
        let t_eq = e0 / (cg + cw);
        assert!((tg - t_eq).abs() < 1e-6 && (tw - t_eq).abs() < 1e-6);
    }
}
