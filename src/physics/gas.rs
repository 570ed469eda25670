//! Noble-Abel gas: species, the 3-component mixture held in each volume, and its state
//! functions.
//!
//! Equation of state (thesis eq 2.60): `p (v - b) = R T`, i.e. `p = m R T / (V - b m)`.
//! Calorically perfect: `e = cv T` with constant `cv` (eq 2.57, 2.67) and the energy reference
//! at 0 K, so the extensive internal energy of a volume is `U = sum_i m_i cv_i T`.
//! `cp - cv = R` holds for a Noble-Abel gas exactly as for an ideal gas (eq 2.68-2.70; the
//! thesis' eq 2.68 prints a second derivative where the square of the first one is meant,
//! docs/model.md §16).
//!
//! Mixing (replaces the thesis' relaxation equations 3.2, 3.3, 3.8, 3.9 for gamma and R): the
//! component masses are the states; `R`, `cv` and the covolume `b` are mass-averaged, and
//! `gamma = (cv + R) / cv` follows from them, so the mixture is again a [`GasSpecies`].
//! Mass-averaging gamma itself would not be consistent with `U = sum_i m_i cv_i T`.
//! The masses are mixed as they are, without clamping: an absent component sits at zero and a
//! Newton iterate moves it by the size of its tolerance to either side, where a clamp would put
//! a kink into the Jacobian (docs/model.md §2, §12).
//!
//! The state functions are generic over the [`Scalar`] they are evaluated in (`f64`, or a
//! dual number for the exact Jacobian, docs/model.md §18); the species constants are `f64`.

use super::scalar::{at_least, constant, Scalar};

/// Universal gas constant, J/(mol K) (CODATA 2018, exact).
pub const RU_J_MOL_K: f64 = 8.314462618;

/// Number of gas components tracked in every volume.
pub const N_COMPONENTS: usize = 3;

/// A gas component: its position in a [`Composition`], a mass array and the state vector's
/// component masses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// Air present at assembly (GG) or operation (plenum), and drawn in from the surroundings.
    Air = 0,
    /// Propellant combustion products.
    Products = 1,
    /// Initiator output, modelled as an equivalent gas.
    Initiator = 2,
}

impl Component {
    /// Position of the component in a mass array.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// A gas with constant specific heats and a Noble-Abel covolume: one species (`f64`), or the
/// mass-averaged constants of a [`Mixture`], which depend on the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasSpecies<D = f64> {
    /// Specific gas constant R, J/(kg K).
    pub r_j_kg_k: D,
    /// Specific heat at constant volume, J/(kg K).
    pub cv_j_kg_k: D,
    /// Noble-Abel covolume b, m3/kg (0 for an ideal gas).
    pub covolume_m3_kg: D,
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

    /// The species' constants as constants of the scalar type `D`.
    pub fn lift<D: Scalar>(&self) -> GasSpecies<D> {
        GasSpecies {
            r_j_kg_k: constant(self.r_j_kg_k),
            cv_j_kg_k: constant(self.cv_j_kg_k),
            covolume_m3_kg: constant(self.covolume_m3_kg),
        }
    }
}

impl<D: Scalar> GasSpecies<D> {
    /// Ratio of specific heats `(cv + R) / cv`.
    pub fn gamma(&self) -> D {
        self.cp_j_kg_k() / self.cv_j_kg_k
    }

    /// Specific heat at constant pressure `cv + R`, J/(kg K) (eq 2.70).
    pub fn cp_j_kg_k(&self) -> D {
        self.cv_j_kg_k + self.r_j_kg_k
    }

    /// Specific enthalpy `h = e + p v = cp T + b p`, J/kg: what a flow carries out of the
    /// volume it leaves (Noble-Abel: `p v = R T + b p`; the thesis' eq 3.6 and 3.16 carry
    /// `cp T`, docs/model.md §2).
    pub fn specific_enthalpy_j_kg(&self, t_gas_k: D, p_pa: D) -> D {
        self.cp_j_kg_k() * t_gas_k + self.covolume_m3_kg * p_pa
    }
}

/// The species of the three components, in [`Component`] order.
pub type Composition = [GasSpecies; N_COMPONENTS];

/// The gas in one volume: its total mass and the mass-averaged constants of its components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixture<D = f64> {
    /// Total gas mass, kg.
    pub mass_kg: D,
    /// Mass-averaged R, cv and covolume (so that `b m = sum_i b_i m_i`).
    pub gas: GasSpecies<D>,
}

impl<D: Scalar> Mixture<D> {
    /// Mixture of the three components with masses `masses_kg` (in [`Component`] order),
    /// mixed by mass as they are: a slightly negative component (a Newton iterate around an
    /// absent one) enters with its sign, so the properties stay smooth there.
    ///
    /// With a non-positive total mass the volume holds no gas: the mass is that total and the
    /// constants are those of `species[0]` (air), so that every state function stays finite
    /// and the caller sees a mass outside the physical range.
    pub fn new(species: &Composition, masses_kg: &[D; N_COMPONENTS]) -> Self {
        let total: D = masses_kg.iter().copied().sum();
        if total <= 0.0 {
            return Self { mass_kg: total, gas: species[0].lift() };
        }
        let average = |property: fn(&GasSpecies) -> f64| {
            masses_kg.iter().zip(species).map(|(mi, s)| *mi * property(s)).sum::<D>() / total
        };
        Self {
            mass_kg: total,
            gas: GasSpecies {
                r_j_kg_k: average(|s| s.r_j_kg_k),
                cv_j_kg_k: average(|s| s.cv_j_kg_k),
                covolume_m3_kg: average(|s| s.covolume_m3_kg),
            },
        }
    }

    /// Volume not occupied by the covolume, `V - b m`, m3. Non-positive means the state is
    /// outside the EOS domain (the caller should reject the trial step).
    pub fn free_volume_m3(&self, volume_m3: D) -> D {
        volume_m3 - self.gas.covolume_m3_kg * self.mass_kg
    }

    /// Temperature from the extensive internal energy U (J): `T = U / (m cv)` (eq 2.57 with
    /// e = cv T). Zero mass or negative U give 0 K.
    pub fn temperature_k(&self, internal_energy_j: D) -> D {
        let heat_capacity = self.mass_kg * self.gas.cv_j_kg_k;
        if heat_capacity > 0.0 && internal_energy_j > 0.0 {
            internal_energy_j / heat_capacity
        } else {
            D::zero()
        }
    }

    /// Extensive internal energy `U = m cv T`, J (inverse of [`Self::temperature_k`]).
    pub fn internal_energy_j(&self, t_gas_k: D) -> D {
        self.mass_kg * self.gas.cv_j_kg_k * t_gas_k
    }

    /// Noble-Abel pressure `p = m R T / (V - b m)`, Pa (eq 2.60; eq 3.35-3.36 without the
    /// thesis' spurious `s[0]` and `P_init` terms, docs/model.md §16).
    ///
    /// Negative T counts as 0 K (p = 0). If `V - b m <= 0` the state is outside the EOS domain
    /// and `f64::INFINITY` is returned: the caller must treat a non-finite pressure as a
    /// recoverable failure.
    pub fn pressure_pa(&self, t_gas_k: D, volume_m3: D) -> D {
        let free = self.free_volume_m3(volume_m3);
        let mrt = self.mass_kg * self.gas.r_j_kg_k * at_least(t_gas_k, 0.0);
        if free > 0.0 {
            mrt / free
        } else if mrt > 0.0 {
            constant(f64::INFINITY)
        } else {
            D::zero()
        }
    }

    /// Residual of the EOS for an algebraic pressure state, `p - m R T / (V - b m)`, Pa.
    ///
    /// Written in this form, with the temperature residual `T - U / (m cv)`, the Jacobian of a
    /// volume's pair (p, T) is unit upper-triangular, hence nonsingular: the DAE is index 1 by
    /// construction (docs/model.md §1.4). Unlike [`Self::pressure_pa`] it does not clamp T, so
    /// it stays smooth for a trial state; the caller rejects `V - b m <= 0` first.
    pub fn eos_residual_pa(&self, p_pa: D, t_gas_k: D, volume_m3: D) -> D {
        p_pa - self.mass_kg * self.gas.r_j_kg_k * t_gas_k / self.free_volume_m3(volume_m3)
    }

    /// Specific enthalpy `cp T + b p` of the mixture, J/kg (see
    /// [`GasSpecies::specific_enthalpy_j_kg`]).
    pub fn specific_enthalpy_j_kg(&self, t_gas_k: D, p_pa: D) -> D {
        self.gas.specific_enthalpy_j_kg(t_gas_k, p_pa)
    }
}

/// Mass fractions of a volume's components: what a flow out of it carries. A volume without
/// gas (non-positive total) gives pure air, the only gas a flow can bring into an empty volume.
pub fn mass_fractions<D: Scalar>(masses_kg: &[D; N_COMPONENTS]) -> [D; N_COMPONENTS] {
    let total: D = masses_kg.iter().copied().sum();
    if total > 0.0 {
        masses_kg.map(|m| m / total)
    } else {
        AIR_ONLY.map(constant)
    }
}

/// Mass fractions of pure air.
pub const AIR_ONLY: [f64; N_COMPONENTS] = [1.0, 0.0, 0.0];

/// Density of a Noble-Abel gas from p and T: `rho = p / (R T + b p)`, kg/m3 (eq 3.78 with the
/// sign of the covolume term corrected: the thesis prints `R T - b p`, docs/model.md §16).
/// 0 if `R T + b p <= 0`.
pub fn noble_abel_density_kg_m3<D: Scalar>(p_pa: D, t_gas_k: D, r_j_kg_k: D, covolume_m3_kg: D) -> D {
    let denom = r_j_kg_k * t_gas_k + covolume_m3_kg * p_pa;
    if denom > 0.0 && p_pa > 0.0 {
        p_pa / denom
    } else {
        D::zero()
    }
}

/// Initial state of a volume: component masses and the internal energy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialFill {
    /// Component masses, kg, in [`Component`] order.
    pub masses_kg: [f64; N_COMPONENTS],
    /// Extensive internal energy `sum_i m_i cv_i T`, J.
    pub internal_energy_j: f64,
}

impl InitialFill {
    /// A volume of `volume_m3` filled at (`p_fill_pa`, `t_fill_k`) with the composition given
    /// by mass fractions (normalised here; negative ones count as 0), then sealed and brought to
    /// `t_gas_k` at constant volume (the gas generator sealed at assembly and conditioned to the
    /// operation temperature, thesis Table 14): `m = p V / (R T_fill + b p)` (the EOS solved
    /// for m), `U = m cv T_gas`. Zero fractions everywhere or no volume give an empty volume.
    pub fn sealed(
        species: &Composition,
        fractions: &[f64; N_COMPONENTS],
        p_fill_pa: f64,
        t_fill_k: f64,
        volume_m3: f64,
        t_gas_k: f64,
    ) -> Self {
        let total: f64 = fractions.iter().map(|f| f.max(0.0)).sum();
        if total <= 0.0 || volume_m3 <= 0.0 {
            return Self { masses_kg: [0.0; N_COMPONENTS], internal_energy_j: 0.0 };
        }
        let y = fractions.map(|f| f.max(0.0) / total);
        let unit = Mixture::new(species, &y).gas;
        let denom = unit.r_j_kg_k * t_fill_k + unit.covolume_m3_kg * p_fill_pa;
        let m = if denom > 0.0 && p_fill_pa > 0.0 { p_fill_pa * volume_m3 / denom } else { 0.0 };
        let masses_kg = y.map(|yi| yi * m);
        let mix = Mixture::new(species, &masses_kg);
        Self { masses_kg, internal_energy_j: mix.internal_energy_j(t_gas_k) }
    }

    /// A volume open to surroundings at (p, T) until the firing: filled and kept at T.
    pub fn open(
        species: &Composition,
        fractions: &[f64; N_COMPONENTS],
        p_pa: f64,
        t_gas_k: f64,
        volume_m3: f64,
    ) -> Self {
        Self::sealed(species, fractions, p_pa, t_gas_k, volume_m3, t_gas_k)
    }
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
    fn species() -> Composition {
        [air(), prop(), init()]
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
    fn component_indices_follow_the_composition() {
        assert_eq!([Component::Air, Component::Products, Component::Initiator].map(Component::index), [0, 1, 2]);
        // a pure-products volume mixes to the products' species
        let mut m = [0.0; N_COMPONENTS];
        m[Component::Products.index()] = 2e-3;
        assert_eq!(Mixture::new(&species(), &m).gas, prop());
        assert_eq!(mass_fractions(&m), [0.0, 1.0, 0.0]);
    }

    #[test]
    fn mixture_mixes_r_and_cv_by_mass_not_gamma() {
        let m = [1e-3, 3e-3, 0.0];
        let mix = Mixture::new(&species(), &m);
        let r = (1e-3 * air().r_j_kg_k + 3e-3 * prop().r_j_kg_k) / 4e-3;
        let cv = (1e-3 * air().cv_j_kg_k + 3e-3 * prop().cv_j_kg_k) / 4e-3;
        assert!(rel(mix.gas.r_j_kg_k, r) < 1e-14);
        assert!(rel(mix.gas.cv_j_kg_k, cv) < 1e-14);
        assert!(rel(mix.gas.gamma(), (cv + r) / cv) < 1e-14);
        // mass-averaged gamma would be 0.25*1.4 + 0.75*1.23 = 1.2725: visibly different
        assert!((mix.gas.gamma() - 1.2725).abs() > 1e-3);
        assert!(rel(mix.gas.covolume_m3_kg, 0.75e-3) < 1e-14);
        // energy additivity: U_mix(T) = sum m_i cv_i T
        let t = 1234.0;
        let u_sum = 1e-3 * air().cv_j_kg_k * t + 3e-3 * prop().cv_j_kg_k * t;
        assert!(rel(mix.internal_energy_j(t), u_sum) < 1e-14);
        assert!(rel(mix.temperature_k(u_sum), t) < 1e-14);
    }

    #[test]
    fn mixture_is_smooth_through_an_absent_component() {
        // Newton iterates move an absent component (here the initiator gas) to either side of
        // zero: the mixture follows linearly, with no kink at 0 (a clamp would put one there).
        let sp = species();
        let at = |mi: f64| Mixture::new(&sp, &[1e-3, 3e-3, mi]);
        let h = 1e-12;
        let (minus, zero, plus) = (at(-h), at(0.0), at(h));
        assert!(rel(minus.mass_kg, 4e-3 - h) < 1e-15);
        let slope_left = (zero.gas.r_j_kg_k - minus.gas.r_j_kg_k) / h;
        let slope_right = (plus.gas.r_j_kg_k - zero.gas.r_j_kg_k) / h;
        // d R / d m_i = (R_i - R) / m at m_i = 0
        let slope = (init().r_j_kg_k - zero.gas.r_j_kg_k) / zero.mass_kg;
        assert!(rel(slope_left, slope) < 1e-3 && rel(slope_right, slope) < 1e-3, "{slope_left} {slope_right} {slope}");
        assert!(minus.gas.r_j_kg_k != zero.gas.r_j_kg_k);
        // no gas at all: the mass says so, the constants stay finite (air)
        let empty = Mixture::new(&sp, &[1e-9, -2e-9, 0.0]);
        assert!(empty.mass_kg < 0.0);
        assert_eq!(empty.gas, air());
        assert_eq!(empty.temperature_k(10.0), 0.0);
        assert_eq!(mass_fractions(&[1e-9, -2e-9, 0.0]), AIR_ONLY);
    }

    #[test]
    fn pressure_density_and_eos_residual_round_trip() {
        let sp = species();
        let v = 18.8e-6;
        let fill = InitialFill::open(&sp, &[0.2, 0.7, 0.1], 50e6, 2500.0, v);
        let mix = Mixture::new(&sp, &fill.masses_kg);
        let t = mix.temperature_k(fill.internal_energy_j);
        assert!(rel(t, 2500.0) < 1e-13);
        let p = mix.pressure_pa(t, v);
        assert!(rel(p, 50e6) < 1e-12, "p = {p}");
        assert!(mix.eos_residual_pa(p, t, v).abs() < 1e-12 * p);
        // the residual is linear in p with unit slope (the DAE's index-1 structure)
        assert!(rel(mix.eos_residual_pa(p + 1e3, t, v), 1e3) < 1e-6);
        let rho = noble_abel_density_kg_m3(p, t, mix.gas.r_j_kg_k, mix.gas.covolume_m3_kg);
        assert!(rel(rho, mix.mass_kg / v) < 1e-12);
        // the thesis' printed eq 3.78 (R T - b p) would give a 2x different density here
        let wrong = p / (mix.gas.r_j_kg_k * t - p * mix.gas.covolume_m3_kg);
        assert!(rel(wrong, rho) > 0.1);
    }

    #[test]
    fn sealed_fill_keeps_its_mass_and_takes_the_new_temperature() {
        // sealed at 1 bar, 20 degC around the charge, conditioned to 50 degC: same mass,
        // pressure up in proportion to T (air, b = 0)
        let sp = species();
        let v = 13.8e-6;
        let at_assembly = InitialFill::open(&sp, &AIR_ONLY, 1e5, 293.15, v);
        let conditioned = InitialFill::sealed(&sp, &AIR_ONLY, 1e5, 293.15, v, 323.15);
        assert_eq!(conditioned.masses_kg, at_assembly.masses_kg);
        let mix = Mixture::new(&sp, &conditioned.masses_kg);
        let t = mix.temperature_k(conditioned.internal_energy_j);
        assert!(rel(t, 323.15) < 1e-14);
        assert!(rel(mix.pressure_pa(t, v), 1e5 * 323.15 / 293.15) < 1e-13);
        assert_eq!(InitialFill::open(&sp, &[0.0; N_COMPONENTS], 1e5, 293.15, v).masses_kg, [0.0; N_COMPONENTS]);
    }

    #[test]
    fn enthalpy_is_e_plus_pv() {
        let mix = Mixture::new(&species(), &[0.0, 2e-3, 0.0]);
        let (t, v) = (2000.0, 5e-6);
        let p = mix.pressure_pa(t, v);
        let h = mix.specific_enthalpy_j_kg(t, p);
        let e = mix.gas.cv_j_kg_k * t;
        let pv = p * v / mix.mass_kg;
        assert!(rel(h, e + pv) < 1e-13);
        // a species carries the same law: ambient air drawn in, b = 0
        assert!(rel(air().specific_enthalpy_j_kg(294.15, 101_325.0), air().cp_j_kg_k() * 294.15) < 1e-15);
    }

    #[test]
    fn out_of_domain_is_finite_or_flagged() {
        let sp = species();
        let dense = Mixture::new(&sp, &[0.0, 1.0, 0.0]);
        assert!(dense.free_volume_m3(1e-4) < 0.0);
        assert_eq!(dense.pressure_pa(3000.0, 1e-4), f64::INFINITY);
        assert_eq!(dense.pressure_pa(-5.0, 1e-2), 0.0);
        assert_eq!(dense.temperature_k(-1.0), 0.0);
        assert_eq!(noble_abel_density_kg_m3(-1.0, 300.0, 287.0, 0.0), 0.0);
    }
}
