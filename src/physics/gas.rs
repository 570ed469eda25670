//! Noble-Abel gas: species, the 3-component mixture held in each volume, and its state
//! functions.
//!
//! Equation of state (thesis eq 2.60): `p (v - b) = R T`, i.e. `p = m R T / (V - b m)`.
//! Calorically perfect: `e = cv T` with constant `cv` (eq 2.57, 2.67) and the energy reference
//! at 0 K, so the extensive internal energy of a volume is `U = sum_i m_i cv_i T`.
//! `cp - cv = R` holds for a Noble-Abel gas exactly as for an ideal gas (eq 2.68-2.70; the
//! thesis' eq 2.68 prints a second derivative where the square of the first one is meant).
//!
//! Mixing (replaces the thesis' relaxation equations 3.2, 3.3, 3.8, 3.9 for gamma and R): the
//! component masses are the states; `R`, `cv` and the covolume `b` are mass-averaged, and
//! `gamma = (cv + R) / cv` follows from them. Mass-averaging gamma itself would not be
//! consistent with `U = sum_i m_i cv_i T`.

/// Universal gas constant, J/(mol K) (CODATA 2018, exact).
pub const RU_J_MOL_K: f64 = 8.314462618;

/// Number of gas components tracked in every volume.
pub const N_COMPONENTS: usize = 3;

/// Index of a gas component in a [`Composition`] or a mass array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// Air present at assembly (GG) or operation (plenum).
    Air = 0,
    /// Propellant combustion products.
    Propellant = 1,
    /// Initiator output, modelled as an equivalent gas.
    Initiator = 2,
}

impl Component {
    /// Position of the component in a mass array.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// One gas species with constant specific heats and a Noble-Abel covolume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasSpecies {
    /// Specific gas constant R, J/(kg K).
    pub r_j_kg_k: f64,
    /// Specific heat at constant volume, J/(kg K).
    pub cv_j_kg_k: f64,
    /// Noble-Abel covolume b, m3/kg (0 for an ideal gas).
    pub covolume_m3_kg: f64,
}

impl GasSpecies {
    /// Species from its molar mass (kg/mol), ratio of specific heats and covolume (m3/kg):
    /// `R = Ru / M`, `cv = R / (gamma - 1)` (eq 3.38).
    ///
    /// A `gamma <= 1` has no physical meaning; it is clamped to `1 + 1e-9` so that `cv` stays
    /// finite (input validation belongs to the caller).
    pub fn from_molar_mass(molar_mass_kg_mol: f64, gamma: f64, covolume_m3_kg: f64) -> Self {
        let r_j_kg_k = RU_J_MOL_K / molar_mass_kg_mol;
        let gm1 = (gamma - 1.0).max(1e-9);
        Self { r_j_kg_k, cv_j_kg_k: r_j_kg_k / gm1, covolume_m3_kg }
    }

    /// Ratio of specific heats `(cv + R) / cv`.
    pub fn gamma(&self) -> f64 {
        (self.cv_j_kg_k + self.r_j_kg_k) / self.cv_j_kg_k
    }

    /// Specific heat at constant pressure `cv + R`, J/(kg K) (eq 2.70).
    pub fn cp_j_kg_k(&self) -> f64 {
        self.cv_j_kg_k + self.r_j_kg_k
    }
}

/// The species of the three components, in [`Component`] order.
pub type Composition = [GasSpecies; N_COMPONENTS];

/// Mixture properties of the gas in one volume, built from its component masses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixture {
    /// Total gas mass, kg.
    pub mass_kg: f64,
    /// Mass-averaged specific gas constant, J/(kg K).
    pub r_j_kg_k: f64,
    /// Mass-averaged cv, J/(kg K).
    pub cv_j_kg_k: f64,
    /// Mass-averaged covolume, m3/kg (so that `b m = sum_i b_i m_i`).
    pub covolume_m3_kg: f64,
}

impl Mixture {
    /// Mixture of the three components with masses `masses_kg` (in [`Component`] order).
    ///
    /// Negative masses (a trial Newton step) are counted as 0. With no mass at all the
    /// properties are those of `species[0]` (air) and the mass is 0, so that every state
    /// function stays finite.
    pub fn new(species: &Composition, masses_kg: &[f64; N_COMPONENTS]) -> Self {
        let pairs = [(species[0], masses_kg[0]), (species[1], masses_kg[1]), (species[2], masses_kg[2])];
        Self::from_components(&pairs)
    }

    /// Mixture of any number of `(species, mass_kg)` pairs; same clamping rules as [`Self::new`].
    /// An empty slice gives a zero-mass ideal gas with R = cv = 1 (never NaN).
    pub fn from_components(components: &[(GasSpecies, f64)]) -> Self {
        let mut m = 0.0;
        let (mut mr, mut mcv, mut mb) = (0.0, 0.0, 0.0);
        for (s, mi) in components {
            let mi = mi.max(0.0);
            m += mi;
            mr += mi * s.r_j_kg_k;
            mcv += mi * s.cv_j_kg_k;
            mb += mi * s.covolume_m3_kg;
        }
        if m > 0.0 {
            Self { mass_kg: m, r_j_kg_k: mr / m, cv_j_kg_k: mcv / m, covolume_m3_kg: mb / m }
        } else {
            let s = components.first().map(|c| c.0).unwrap_or(GasSpecies {
                r_j_kg_k: 1.0,
                cv_j_kg_k: 1.0,
                covolume_m3_kg: 0.0,
            });
            Self { mass_kg: 0.0, r_j_kg_k: s.r_j_kg_k, cv_j_kg_k: s.cv_j_kg_k, covolume_m3_kg: s.covolume_m3_kg }
        }
    }

    /// Mixture cp = cv + R, J/(kg K).
    pub fn cp_j_kg_k(&self) -> f64 {
        self.cv_j_kg_k + self.r_j_kg_k
    }

    /// Mixture gamma = (cv + R) / cv, from the mass-mixed R and cv.
    pub fn gamma(&self) -> f64 {
        self.cp_j_kg_k() / self.cv_j_kg_k
    }

    /// Volume not occupied by the covolume, `V - b m`, m3. Non-positive means the state is
    /// outside the EOS domain (the caller should reject the trial step).
    pub fn free_volume_m3(&self, volume_m3: f64) -> f64 {
        volume_m3 - self.covolume_m3_kg * self.mass_kg
    }

    /// Temperature from the extensive internal energy U (J): `T = U / (m cv)` (eq 2.57 with
    /// e = cv T). Zero mass or negative U give 0 K.
    pub fn temperature_k(&self, internal_energy_j: f64) -> f64 {
        let heat_capacity = self.mass_kg * self.cv_j_kg_k;
        if heat_capacity > 0.0 && internal_energy_j > 0.0 {
            internal_energy_j / heat_capacity
        } else {
            0.0
        }
    }

    /// Extensive internal energy `U = m cv T`, J (inverse of [`Self::temperature_k`]).
    pub fn internal_energy_j(&self, t_gas_k: f64) -> f64 {
        self.mass_kg * self.cv_j_kg_k * t_gas_k
    }

    /// Noble-Abel pressure `p = m R T / (V - b m)`, Pa (eq 2.60; eq 3.35-3.36 without the
    /// thesis' spurious `s[0]` and `P_init` terms).
    ///
    /// Negative T counts as 0 K (p = 0). If `V - b m <= 0` the state is outside the EOS domain
    /// and `f64::INFINITY` is returned: the caller must treat a non-finite pressure as a
    /// recoverable failure (a DAE can instead use [`Self::eos_residual`], which is smooth).
    pub fn pressure_pa(&self, t_gas_k: f64, volume_m3: f64) -> f64 {
        let free = self.free_volume_m3(volume_m3);
        let mrt = self.mass_kg * self.r_j_kg_k * t_gas_k.max(0.0);
        if free > 0.0 {
            mrt / free
        } else if mrt > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }

    /// Residual of the EOS in polynomial form, `p (V - b m) - m R T`, J: zero on the EOS,
    /// smooth in all arguments, defined everywhere (for an algebraic pressure state).
    pub fn eos_residual(&self, p_pa: f64, t_gas_k: f64, volume_m3: f64) -> f64 {
        p_pa * self.free_volume_m3(volume_m3) - self.mass_kg * self.r_j_kg_k * t_gas_k
    }

    /// Mean density `m / V`, kg/m3 (0 for a non-positive volume).
    pub fn density_kg_m3(&self, volume_m3: f64) -> f64 {
        if volume_m3 > 0.0 {
            self.mass_kg / volume_m3
        } else {
            0.0
        }
    }

    /// Specific enthalpy `h = e + p v = cp T + b p`, J/kg: what an outflow carries
    /// (Noble-Abel: `p v = R T + b p`).
    pub fn specific_enthalpy_j_kg(&self, t_gas_k: f64, p_pa: f64) -> f64 {
        self.cp_j_kg_k() * t_gas_k + self.covolume_m3_kg * p_pa
    }

    /// Speed of sound of a Noble-Abel gas, m/s: `a^2 = gamma p / (rho (1 - b rho))`.
    ///
    /// Derivation: the isentrope of `p (v - b) = R T` with constant cv is
    /// `p (v - b)^gamma = const`, so `(dp/drho)_s = v^2 gamma p / (v - b)
    /// = gamma p / (rho (1 - b rho))`. Written with T: `a^2 = gamma R T / (1 - b rho)^2`.
    /// Returns 0 outside the domain (`rho <= 0`, `b rho >= 1`, `p <= 0`).
    pub fn speed_of_sound_m_s(&self, p_pa: f64, rho_kg_m3: f64) -> f64 {
        let packing = 1.0 - self.covolume_m3_kg * rho_kg_m3;
        if rho_kg_m3 > 0.0 && packing > 0.0 && p_pa > 0.0 {
            (self.gamma() * p_pa / (rho_kg_m3 * packing)).sqrt()
        } else {
            0.0
        }
    }
}

/// Density of a Noble-Abel gas from p and T: `rho = p / (R T + b p)`, kg/m3 (eq 3.78 with the
/// sign of the covolume term corrected: the thesis prints `R T - b p`). 0 if `R T + b p <= 0`.
pub fn noble_abel_density_kg_m3(p_pa: f64, t_gas_k: f64, r_j_kg_k: f64, covolume_m3_kg: f64) -> f64 {
    let denom = r_j_kg_k * t_gas_k + covolume_m3_kg * p_pa;
    if denom > 0.0 && p_pa > 0.0 {
        p_pa / denom
    } else {
        0.0
    }
}

/// Initial state of a volume filled at (p, T) with the component mass fractions `fractions`
/// (need not be normalised): component masses and the internal energy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialFill {
    /// Component masses, kg, in [`Component`] order.
    pub masses_kg: [f64; N_COMPONENTS],
    /// Extensive internal energy `sum_i m_i cv_i T`, J.
    pub internal_energy_j: f64,
}

/// Fill a volume of `volume_m3` at `p_pa`, `t_gas_k` with the composition given by mass
/// fractions (normalised here): `m = p V / (R T + b p)` (the EOS solved for m), then
/// `U = m cv T`. Zero or negative fractions everywhere give an empty volume.
pub fn initial_fill(
    species: &Composition,
    fractions: &[f64; N_COMPONENTS],
    p_pa: f64,
    t_gas_k: f64,
    volume_m3: f64,
) -> InitialFill {
    let total: f64 = fractions.iter().map(|f| f.max(0.0)).sum();
    if total <= 0.0 || volume_m3 <= 0.0 {
        return InitialFill { masses_kg: [0.0; N_COMPONENTS], internal_energy_j: 0.0 };
    }
    let y = fractions.map(|f| f.max(0.0) / total);
    let unit = Mixture::new(species, &y);
    let denom = unit.r_j_kg_k * t_gas_k + unit.covolume_m3_kg * p_pa;
    let m = if denom > 0.0 && p_pa > 0.0 { p_pa * volume_m3 / denom } else { 0.0 };
    let masses_kg = y.map(|yi| yi * m);
    let mix = Mixture::new(species, &masses_kg);
    InitialFill { masses_kg, internal_energy_j: mix.internal_energy_j(t_gas_k) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn air() -> GasSpecies {
        GasSpecies::from_molar_mass(0.028965, 1.4, 0.0)
    }
    fn prop() -> GasSpecies {
        GasSpecies::from_molar_mass(0.0245, 1.23, 0.001)
    }
    fn init() -> GasSpecies {
        GasSpecies::from_molar_mass(0.03, 1.25, 0.001)
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn species_from_molar_mass() {
        let p = prop();
        // R = 8.314462618 / 0.0245 = 339.3658 J/kgK (reference: 339.4)
        assert!(rel(p.r_j_kg_k, 339.365_821_1) < 1e-9);
        assert!(rel(p.cv_j_kg_k, 339.365_821_1 / 0.23) < 1e-9);
        assert!(rel(p.gamma(), 1.23) < 1e-12);
        assert!(rel(p.cp_j_kg_k() - p.cv_j_kg_k, p.r_j_kg_k) < 1e-12);
    }

    #[test]
    fn mixture_mixes_r_and_cv_by_mass_not_gamma() {
        let species = [air(), prop(), init()];
        let m = [1e-3, 3e-3, 0.0];
        let mix = Mixture::new(&species, &m);
        let r = (1e-3 * air().r_j_kg_k + 3e-3 * prop().r_j_kg_k) / 4e-3;
        let cv = (1e-3 * air().cv_j_kg_k + 3e-3 * prop().cv_j_kg_k) / 4e-3;
        assert!(rel(mix.r_j_kg_k, r) < 1e-14);
        assert!(rel(mix.cv_j_kg_k, cv) < 1e-14);
        assert!(rel(mix.gamma(), (cv + r) / cv) < 1e-14);
        // mass-averaged gamma would be 0.25*1.4 + 0.75*1.23 = 1.2725: visibly different
        assert!((mix.gamma() - 1.2725).abs() > 1e-3);
        assert!(rel(mix.covolume_m3_kg, 0.75e-3) < 1e-14);
        // energy additivity: U_mix(T) = sum m_i cv_i T
        let t = 1234.0;
        let u_sum = 1e-3 * air().cv_j_kg_k * t + 3e-3 * prop().cv_j_kg_k * t;
        assert!(rel(mix.internal_energy_j(t), u_sum) < 1e-14);
        assert!(rel(mix.temperature_k(u_sum), t) < 1e-14);
    }

    #[test]
    fn pressure_and_density_round_trip() {
        let species = [air(), prop(), init()];
        let v = 18.8e-6;
        let fill = initial_fill(&species, &[0.2, 0.7, 0.1], 50e6, 2500.0, v);
        let mix = Mixture::new(&species, &fill.masses_kg);
        let t = mix.temperature_k(fill.internal_energy_j);
        assert!(rel(t, 2500.0) < 1e-13);
        let p = mix.pressure_pa(t, v);
        assert!(rel(p, 50e6) < 1e-12, "p = {p}");
        assert!(mix.eos_residual(p, t, v).abs() < 1e-12 * p * v);
        let rho = noble_abel_density_kg_m3(p, t, mix.r_j_kg_k, mix.covolume_m3_kg);
        assert!(rel(rho, mix.density_kg_m3(v)) < 1e-12);
        // the thesis' printed eq 3.78 (R T - b p) would give a 2x different density here
        let wrong = p / (mix.r_j_kg_k * t - p * mix.covolume_m3_kg);
        assert!(rel(wrong, rho) > 0.1);
    }

    #[test]
    fn enthalpy_is_e_plus_pv() {
        let species = [air(), prop(), init()];
        let mix = Mixture::new(&species, &[0.0, 2e-3, 0.0]);
        let (t, v) = (2000.0, 5e-6);
        let p = mix.pressure_pa(t, v);
        let h = mix.specific_enthalpy_j_kg(t, p);
        let e = mix.cv_j_kg_k * t;
        let pv = p * v / mix.mass_kg;
        assert!(rel(h, e + pv) < 1e-13);
    }

    #[test]
    fn speed_of_sound_matches_isentropic_derivative() {
        // numerical (dp/drho)_s along p (v - b)^gamma = const versus the closed form
        let species = [air(), prop(), init()];
        let mix = Mixture::new(&species, &[0.0, 1.0, 0.0]);
        let (t, rho) = (2800.0, 300.0);
        let b = mix.covolume_m3_kg;
        let g = mix.gamma();
        let p = rho * mix.r_j_kg_k * t / (1.0 - b * rho);
        let k = p * (1.0 / rho - b).powf(g);
        let p_of = |r: f64| k / (1.0 / r - b).powf(g);
        let h = 1e-3;
        let dpdrho = (p_of(rho + h) - p_of(rho - h)) / (2.0 * h);
        let a = mix.speed_of_sound_m_s(p, rho);
        assert!(rel(a * a, dpdrho) < 1e-7, "{} vs {}", a * a, dpdrho);
        // ideal-gas limit
        let a_ideal = (g * mix.r_j_kg_k * t).sqrt();
        let ideal = Mixture { covolume_m3_kg: 0.0, ..mix };
        let p_ideal = rho * mix.r_j_kg_k * t;
        assert!(rel(ideal.speed_of_sound_m_s(p_ideal, rho), a_ideal) < 1e-14);
    }

    #[test]
    fn out_of_domain_is_finite_or_flagged() {
        let species = [air(), prop(), init()];
        let empty = Mixture::new(&species, &[0.0, -1e-9, 0.0]);
        assert_eq!(empty.mass_kg, 0.0);
        assert_eq!(empty.temperature_k(10.0), 0.0);
        assert_eq!(empty.pressure_pa(300.0, 1e-6), 0.0);
        assert!(empty.gamma().is_finite());
        let dense = Mixture::new(&species, &[0.0, 1.0, 0.0]);
        assert!(dense.free_volume_m3(1e-4) < 0.0);
        assert_eq!(dense.pressure_pa(3000.0, 1e-4), f64::INFINITY);
        assert_eq!(dense.speed_of_sound_m_s(1e8, 2000.0), 0.0);
        assert_eq!(Mixture::from_components(&[]).mass_kg, 0.0);
    }
}
