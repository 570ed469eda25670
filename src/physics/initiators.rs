//! Initiators as a mass + internal-energy source into the gas generator (docs/model.md §5 and
//! §17.1; the thesis' parameters of Table 1 and section 3.3.2.3.1).
//!
//! Each of the `n_init` initiators releases an equivalent gas of mass `m_init_gas` at a
//! constant rate over its function time `t_init`, starting after an ignition delay
//! `t_delay` (default 0). The gas enters with the specific internal energy `cv_init T_init`,
//! `T_init` being its isochoric (closed-bomb) temperature: released into a closed rigid
//! volume it reproduces the bomb pressure `m R T_init / (V - b m)`, which is how the
//! equivalent gas is sized (reference: 650 psi in 10 cm3). In the energy balance of a volume
//! with `U = sum m_i cv_i T` this is the consistent source term (the propellant likewise
//! enters with `cv T_v`).
//!
//! Phases switch only at [`Initiators::t_start_s`] and [`Initiators::t_end_s`]: an assembly
//! puts root functions there and evaluates the rates for the phase it is in
//! ([`Initiators::mass_rate_kg_s`] takes the phase, not the time), so no `if` on t switches
//! the residual between events.
//!
//! The thesis instead adds an ad-hoc pressure `P_init` to the GG pressure (eq 3.30-3.35);
//! [`legacy_pressure_pa`] reproduces it for comparison only, likewise switched by the phase.
//! Its enthalpy term `H_init` (eq 3.30, 3.32, 3.34) is not reproduced (docs/model.md §5).

use super::gas::GasSpecies;

/// Phase of the initiator output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitiatorPhase {
    /// Before `t_delay`: nothing released.
    Waiting,
    /// `t_delay <= t < t_delay + t_init`: constant release.
    Burning,
    /// After `t_delay + t_init`: all released.
    Done,
}

/// A set of identical initiators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Initiators {
    /// Number of initiators (1 or 2 in the tests of the thesis).
    pub n_init: u32,
    /// Equivalent gas mass released by one initiator, kg.
    pub m_init_gas_kg: f64,
    /// Function time over which each initiator releases its gas, s (thesis ~3 ms).
    pub t_init_s: f64,
    /// Ignition delay before the release starts, s.
    pub t_delay_s: f64,
    /// Isochoric temperature of the equivalent gas, K.
    pub t_init_k: f64,
    /// The equivalent gas.
    pub species: GasSpecies,
}

impl Initiators {
    /// Start of the release, s.
    pub fn t_start_s(&self) -> f64 {
        self.t_delay_s
    }

    /// End of the release, s.
    pub fn t_end_s(&self) -> f64 {
        self.t_delay_s + self.t_init_s.max(0.0)
    }

    /// Total gas mass of all initiators, kg.
    pub fn total_mass_kg(&self) -> f64 {
        f64::from(self.n_init) * self.m_init_gas_kg
    }

    /// Phase at time t (half-open windows: the start belongs to `Burning`, the end to `Done`).
    /// A non-positive `t_init` skips `Burning`.
    pub fn phase_at(&self, t_s: f64) -> InitiatorPhase {
        if t_s < self.t_start_s() {
            InitiatorPhase::Waiting
        } else if t_s < self.t_end_s() {
            InitiatorPhase::Burning
        } else {
            InitiatorPhase::Done
        }
    }

    /// Mass release rate of all initiators in a phase, kg/s: `n m / t_init` while burning.
    pub fn mass_rate_kg_s(&self, phase: InitiatorPhase) -> f64 {
        match phase {
            InitiatorPhase::Burning if self.t_init_s > 0.0 => self.total_mass_kg() / self.t_init_s,
            _ => 0.0,
        }
    }

    /// Internal-energy release rate `cv_init T_init mdot`, W.
    pub fn energy_rate_w(&self, phase: InitiatorPhase) -> f64 {
        self.species.cv_j_kg_k * self.t_init_k * self.mass_rate_kg_s(phase)
    }
}

/// The thesis' ad-hoc initiator pressure (eq 3.31, 3.33), Pa, for comparison only: it grows
/// linearly, `n P_output (t - t_delay) / t_init`, while the initiators burn and is 0 in the
/// other phases (the thesis sets P_init = 0 after t_init), and eq 3.35 adds it to the GG
/// pressure. It is not a physical state: the GG pressure falls by `n P_output` at t_init.
/// `p_output_pa` is the nominal output pressure of one initiator (Table 1 `P_init`).
///
/// Like the rates it follows the phase, switched by the initiator events, so no step sees it
/// drop inside the residual; a trial time outside the burning window counts as its nearer end.
pub fn legacy_pressure_pa(ini: &Initiators, p_output_pa: f64, phase: InitiatorPhase, t_s: f64) -> f64 {
    match phase {
        InitiatorPhase::Burning if ini.t_init_s > 0.0 => {
            let t_burning = t_s.clamp(ini.t_start_s(), ini.t_end_s());
            f64::from(ini.n_init) * p_output_pa * (t_burning - ini.t_start_s()) / ini.t_init_s
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::gas::{Mixture, RU_J_MOL_K};

    fn reference(n_init: u32, t_delay_s: f64) -> Initiators {
        Initiators {
            n_init,
            m_init_gas_kg: 5.4e-5,
            t_init_s: 3e-3,
            t_delay_s,
            t_init_k: 3000.0,
            species: GasSpecies::from_molar_mass(0.03, 1.25, 0.001),
        }
    }

    #[test]
    fn rates_and_phase_times() {
        let ini = reference(2, 0.5e-3);
        assert_eq!(ini.t_start_s(), 0.5e-3);
        assert!((ini.t_end_s() - 3.5e-3).abs() < 1e-18);
        assert_eq!(ini.phase_at(0.0), InitiatorPhase::Waiting);
        assert_eq!(ini.phase_at(0.5e-3), InitiatorPhase::Burning);
        assert_eq!(ini.phase_at(3.5e-3), InitiatorPhase::Done);
        // 2 * 54 mg / 3 ms = 0.036 kg/s
        let mdot = ini.mass_rate_kg_s(InitiatorPhase::Burning);
        assert!((mdot - 0.036).abs() < 1e-15);
        assert_eq!(ini.mass_rate_kg_s(InitiatorPhase::Waiting), 0.0);
        assert_eq!(ini.mass_rate_kg_s(InitiatorPhase::Done), 0.0);
        // cv = (Ru/0.03)/0.25 = 1108.595 J/kgK
        let cv = RU_J_MOL_K / 0.03 / 0.25;
        assert!((ini.energy_rate_w(InitiatorPhase::Burning) - cv * 3000.0 * 0.036).abs() < 1e-9);
        // one initiator: half the rate
        let one = reference(1, 0.0);
        assert!((one.mass_rate_kg_s(InitiatorPhase::Burning) - 0.018).abs() < 1e-15);
    }

    #[test]
    fn released_mass_integrates_the_rate() {
        let ini = reference(2, 0.5e-3);
        let n = 10_000;
        let t_end = 5e-3;
        let dt = t_end / n as f64;
        let (mut m, mut e) = (0.0, 0.0);
        for i in 0..n {
            let phase = ini.phase_at((i as f64 + 0.5) * dt);
            m += ini.mass_rate_kg_s(phase) * dt;
            e += ini.energy_rate_w(phase) * dt;
        }
        assert!((m / ini.total_mass_kg() - 1.0).abs() < 1e-12);
        // 108 mg of gas at cv_init T_init
        let cv = RU_J_MOL_K / 0.03 / 0.25;
        assert!((e / (1.08e-4 * cv * 3000.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn closed_bomb_sizing_650_psi_in_10_cm3() {
        // all the gas of one initiator in 10 cm3 with its energy: T = T_init, and the
        // Noble-Abel pressure ~ 4.5 MPa (650 psi = 4.48 MPa)
        let ini = reference(1, 0.0);
        let m = ini.total_mass_kg();
        let mix = Mixture::new(&[ini.species; 3], &[0.0, 0.0, m]);
        let energy = ini.energy_rate_w(InitiatorPhase::Burning) * ini.t_init_s;
        let t = mix.temperature_k(energy);
        assert!((t - 3000.0).abs() < 1e-9);
        let p = mix.pressure_pa(t, 10e-6);
        let by_hand = m * (RU_J_MOL_K / 0.03) * 3000.0 / (10e-6 - 0.001 * m);
        assert!((p / by_hand - 1.0).abs() < 1e-13);
        assert!((p - 4.48e6).abs() < 0.1e6, "p = {p}");
    }

    #[test]
    fn zero_function_time_does_not_divide_by_zero() {
        let mut ini = reference(2, 0.0);
        ini.t_init_s = 0.0;
        assert_eq!(ini.phase_at(0.0), InitiatorPhase::Done);
        assert_eq!(ini.mass_rate_kg_s(InitiatorPhase::Burning), 0.0);
        assert_eq!(legacy_pressure_pa(&ini, 4.48e6, InitiatorPhase::Burning, 0.0), 0.0);
    }

    #[test]
    fn legacy_pressure_ramps_then_drops() {
        let ini = reference(2, 0.5e-3);
        let burning = InitiatorPhase::Burning;
        // 2 initiators, halfway through: one nominal output pressure
        let p = legacy_pressure_pa(&ini, 4.48e6, burning, 2e-3);
        assert!((p - 4.48e6).abs() < 1e-6);
        // the phase, not the time, switches it: full at the end of the window while burning
        // (a trial step past burnout before the event is located), 0 once done
        assert!((legacy_pressure_pa(&ini, 4.48e6, burning, 4e-3) - 2.0 * 4.48e6).abs() < 1e-6);
        assert_eq!(legacy_pressure_pa(&ini, 4.48e6, burning, 0.0), 0.0);
        assert_eq!(legacy_pressure_pa(&ini, 4.48e6, InitiatorPhase::Done, 2e-3), 0.0);
        assert_eq!(legacy_pressure_pa(&ini, 4.48e6, InitiatorPhase::Waiting, 2e-3), 0.0);
    }
}
