//! Propellant burn-rate law (thesis eq 2.33, 3.59-3.61, section 2.1.1, check 4.1.1.2.1).
//!
//! `r = beta (p / P_ref)^alpha * f_ig(T_gas)`, `beta = beta0 (1 + sigma (T_cond - T0))`,
//! with the ignition factor `f_ig = exp(-(Ea / Ru) (1/T_gas - 1/T_ig))` below `T_ig` and 1 at
//! or above it. Corrections to the thesis (docs/model.md §16): Ea is per mole, so the
//! universal gas constant is used (eq 3.60 prints the specific R_GG); the sign inside the
//! exponential is such that the factor is <= 1 below T_ig, as the text of 4.1.1.2.1 says
//! (the printed eq 2.33 / 3.60 / 4.1 give a factor > 1); beta0 is in m/s.
//!
//! A charge is conditioned at one temperature for the whole firing, so [`BurnLaw::new`]
//! combines the constants once: the conditioned coefficient beta and the activation
//! temperature `Ea / Ru`.
//!
//! The factor is continuous at T_ig (value 1 from both sides) but its slope jumps there: an
//! assembly that wants no unannounced switch should put a root function at `T_gas = T_ig`
//! ([`BurnLaw::ignition_root`]).

use super::gas::RU_J_MOL_K;
use super::scalar::{constant, Scalar};

/// Burn-law constants of a propellant (thesis Table 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BurnLawConstants {
    /// Burn-law coefficient at the reference temperature, m/s (thesis 0.0023).
    pub beta0_m_s: f64,
    /// Temperature sensitivity of beta, 1/K (thesis 0.0015).
    pub sigma_per_k: f64,
    /// Pressure exponent (thesis 0.78).
    pub alpha: f64,
    /// Reference pressure, Pa (thesis 1 MPa).
    pub p_ref_pa: f64,
    /// Reference temperature of beta0, K (thesis 294.15).
    pub t0_k: f64,
    /// Auto-ignition temperature, K (thesis 463.15).
    pub t_ig_k: f64,
    /// Activation energy, J/mol (thesis 197).
    pub ea_j_mol: f64,
}

/// The burn law of a charge conditioned at one temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BurnLaw {
    beta_m_s: f64,
    alpha: f64,
    p_ref_pa: f64,
    t_ig_k: f64,
    activation_temperature_k: f64,
}

impl BurnLaw {
    /// The law of a propellant with the constants `c` conditioned at `t_cond_k` (the operation
    /// temperature): beta = `beta0 (1 + sigma (T_cond - T0))` (eq 3.59), clamped at 0 for
    /// absurdly cold conditioning (a negative burn rate has no meaning).
    pub fn new(c: &BurnLawConstants, t_cond_k: f64) -> Self {
        Self {
            beta_m_s: (c.beta0_m_s * (1.0 + c.sigma_per_k * (t_cond_k - c.t0_k))).max(0.0),
            alpha: c.alpha,
            p_ref_pa: c.p_ref_pa,
            t_ig_k: c.t_ig_k,
            activation_temperature_k: c.ea_j_mol / RU_J_MOL_K,
        }
    }

    /// Temperature-corrected coefficient beta, m/s (eq 3.59).
    pub fn beta_m_s(&self) -> f64 {
        self.beta_m_s
    }

    /// Ignition factor: `exp(-(Ea/Ru)(1/T_gas - 1/T_ig))` below T_ig (<= 1), 1 at or above;
    /// 0 for `T_gas <= 0` (its limit).
    pub fn ignition_factor<D: Scalar>(&self, t_gas_k: D) -> D {
        if t_gas_k >= self.t_ig_k {
            D::one()
        } else if t_gas_k > 0.0 {
            ((constant::<D>(1.0) / t_gas_k - 1.0 / self.t_ig_k) * -self.activation_temperature_k).exp()
        } else {
            D::zero()
        }
    }

    /// Root function for the slope change of the ignition factor: `T_gas - T_ig`, K.
    pub fn ignition_root(&self, t_gas_k: f64) -> f64 {
        t_gas_k - self.t_ig_k
    }

    /// Regression rate r, m/s (eq 2.33 / 3.60-3.61 corrected). `p_gg_pa <= 0` gives 0.
    pub fn rate_m_s<D: Scalar>(&self, p_gg_pa: D, t_gas_k: D) -> D {
        if p_gg_pa <= 0.0 || self.p_ref_pa <= 0.0 {
            return D::zero();
        }
        (p_gg_pa / self.p_ref_pa).powf(self.alpha) * self.beta_m_s * self.ignition_factor(t_gas_k)
    }
}

/// Gas generation rate `rho_p S_total r`, kg/s (eq 3.41), with the total burning surface of
/// all grains (m2, never negative) and the regression rate (m/s, never negative).
pub fn mass_generation_rate_kg_s<D: Scalar>(rho_prop_kg_m3: f64, surface_total_m2: D, rate_m_s: D) -> D {
    surface_total_m2 * rho_prop_kg_m3 * rate_m_s
}

#[cfg(test)]
mod tests {
    use super::*;

    const THESIS: BurnLawConstants = BurnLawConstants {
        beta0_m_s: 0.0023,
        sigma_per_k: 0.0015,
        alpha: 0.78,
        p_ref_pa: 1e6,
        t0_k: 294.15,
        t_ig_k: 463.15,
        ea_j_mol: 197.0,
    };

    #[test]
    fn rate_at_reference_and_above_ignition() {
        let law = BurnLaw::new(&THESIS, 294.15);
        // at T_cond = T0, p = P_ref, T_gas >= T_ig: r = beta0 exactly
        assert_eq!(law.beta_m_s(), 0.0023);
        assert!((law.rate_m_s(1e6, 500.0_f64) - 0.0023).abs() < 1e-18);
        // 10 MPa: 0.0023 * 10^0.78 = 0.0023 * 6.025595861 = 0.013858870 m/s
        let r = law.rate_m_s(10e6, 2900.0_f64);
        assert!((r / 0.013_858_870_5 - 1.0).abs() < 1e-8, "r = {r}");
        // hot conditioning +50 K: beta = 0.0023 * 1.075
        let hot = BurnLaw::new(&THESIS, 344.15);
        assert!((hot.rate_m_s(1e6, 2900.0_f64) - 0.0023 * 1.075).abs() < 1e-15);
        // absurdly cold conditioning: no negative rate
        assert_eq!(BurnLaw::new(&THESIS, -500.0).rate_m_s(1e6, 2900.0), 0.0);
    }

    #[test]
    fn ignition_factor_below_one_and_continuous() {
        let law = BurnLaw::new(&THESIS, 294.15);
        // at 294.15 K: exp(-(197/8.314462618) (1/294.15 - 1/463.15)) = 0.97102...
        let expected = (-(197.0_f64 / 8.314462618) * (1.0 / 294.15 - 1.0 / 463.15)).exp();
        let f = law.ignition_factor(294.15);
        assert!((f - expected).abs() < 1e-15);
        assert!(f < 1.0 && f > 0.97 && f < 0.972);
        // the rate carries the factor
        assert!((law.rate_m_s(1e6, 294.15) / 0.0023 - f).abs() < 1e-15);
        // continuity at T_ig and monotonic increase below it
        let below = law.ignition_factor(463.15_f64 - 1e-9);
        assert!((below - 1.0).abs() < 1e-10);
        assert!(law.ignition_factor(300.0) < law.ignition_factor(400.0));
        assert_eq!(law.ignition_factor(0.0), 0.0);
        assert_eq!(law.ignition_factor(-5.0), 0.0);
        assert_eq!(law.ignition_root(463.15), 0.0);
        assert!(law.ignition_root(300.0) < 0.0);
    }

    #[test]
    fn nonpositive_pressure_gives_zero_without_nan() {
        let law = BurnLaw::new(&THESIS, 294.15);
        assert_eq!(law.rate_m_s(0.0, 3000.0), 0.0);
        assert_eq!(law.rate_m_s(-1e5, 3000.0), 0.0);
    }

    #[test]
    fn rate_follows_the_pressure_exponent() {
        // r ~ p^alpha: doubling the pressure multiplies the rate by 2^0.78
        let law = BurnLaw::new(&THESIS, 300.0);
        let ratio = law.rate_m_s(60e6, 400.0) / law.rate_m_s(30e6, 400.0);
        assert!((ratio / 2f64.powf(0.78) - 1.0).abs() < 1e-14);
    }

    #[test]
    fn mass_rate() {
        assert!((mass_generation_rate_kg_s(1600.0, 1e-3_f64, 0.01) - 0.016).abs() < 1e-16);
        assert_eq!(mass_generation_rate_kg_s(1600.0, 0.0, 0.01), 0.0);
    }
}
