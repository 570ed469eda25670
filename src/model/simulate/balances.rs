//! The initial state, the mass and energy balances checked at every step (docs/model.md,
//! balances), and the bound a run's residuals must stay within.

use crate::physics::gas::N_COMPONENTS;

use super::super::params::ModelParams;
use super::super::phase::Phase;
use super::super::state::*;

/// The initial differential state (thesis Table 14, Table 15 corrected).
pub fn initial_state(params: &ModelParams) -> Vec<f64> {
    let mut x = vec![0.0; N_DIFF];
    for i in 0..N_COMPONENTS {
        x[M_GG[i]] = params.fill_cc.masses_kg[i];
        x[M_PL[i]] = params.fill_pl.masses_kg[i];
    }
    x[U_GG] = params.fill_cc.internal_energy_j;
    x[U_PL] = params.fill_pl.internal_energy_j;
    x[M_PROP] = params.device.gas_generator.propellant.load_mass_kg;
    x[M_INIT] = params.initiators.total_mass_kg();
    x
}

/// Mass and energy balances of a state: (total mass, energy accounted for, energy supplied).
pub fn balances(params: &ModelParams, ph: &Phase, t: f64, y: &[f64]) -> (f64, f64, f64) {
    let dev = &params.device;
    let ch = &dev.gas_generator.chamber;
    let (phi, _) = ph.burst_fraction(t, ch.burst_open_time_s);
    let pcc_mass: f64 = params.fill_pcc.masses_kg.iter().sum();
    let gas: f64 = M_GG.iter().chain(M_PL.iter()).map(|&i| y[i]).sum();
    let m0_prop = dev.gas_generator.propellant.load_mass_kg;
    // The condensed part of the burnt propellant (effect `condensed_phase`) is a function of
    // the burnt mass, with its share of the products' energy (docs/effects.md §8).
    let condensed_kg = if params.gas_yield < 1.0 { (1.0 - params.gas_yield) * (m0_prop - y[M_PROP]) } else { 0.0 };
    let mass = gas + y[M_PROP] + y[M_INIT] + y[M_VENTED] + (1.0 - phi) * pcc_mass + condensed_kg;
    let init = &params.initiators;
    let supplied = params.fill_cc.internal_energy_j
        + params.fill_pcc.internal_energy_j
        + params.fill_pl.internal_energy_j
        + (m0_prop - y[M_PROP]) * params.e_products_j_kg
        + if params.legacy_initiator_pressure {
            0.0
        } else {
            (init.total_mass_kg() - y[M_INIT]) * init.species.cv_j_kg_k * init.t_init_k
        };
    let g = params.g_axial_m_s2;
    let mp = dev.mortar.piston.mass_kg;
    let (kinetic, potential, spring) = if params.closed_bomb {
        (0.0, 0.0, 0.0)
    } else if !ph.pins_broken {
        let m = params.stack_mass_kg;
        (0.5 * m * y[V_PISTON].powi(2), m * g * y[X_PISTON], params.spring.energy_j(y[X_PISTON]))
    } else {
        let mk = params.pack_lid_mass_kg;
        let compression = ph.x_break_m + y[X_PISTON] - y[X_PACK];
        (
            0.5 * mp * y[V_PISTON].powi(2) + 0.5 * mk * y[V_PACK].powi(2),
            mp * g * y[X_PISTON] + mk * g * y[X_PACK],
            if ph.contact { params.spring.energy_j(compression) } else { 0.0 },
        )
    };
    let accounted = y[U_GG]
        + y[U_PL]
        + (1.0 - phi) * params.fill_pcc.internal_energy_j
        + y[Q_WALL_GG]
        + y[Q_WALL_PL]
        + y[H_VENTED]
        + y[W_FRICTION]
        + y[W_DAMPER]
        + y[W_DRAG]
        + y[W_AMBIENT]
        + kinetic
        + potential
        + spring
        + condensed_kg * params.e_products_j_kg;
    (mass, accounted, supplied)
}

/// A balance residual fails when it exceeds this many times the tolerance asked: on the
/// reference device the energy residual is 0.06 to 1.5 times rtol from rtol 1e-3 to 1e-12, with
/// IDA and CVODE, to E4 and in flight, and the thesis' chapter-5 scenarios stay below 2 times.
pub const BALANCE_BOUND_FACTOR: f64 = 100.0;

/// ... or this floor, the round-off level of the sums: the energy balance adds terms up to
/// 1e4 times the smallest, and at rtol 1e-13 CVODE's residual is 4.6e-12.
pub const BALANCE_BOUND_FLOOR: f64 = 1e-9;

/// The largest relative mass or energy residual a run with these tolerances may have:
/// `max(BALANCE_BOUND_FACTOR * max(rtol, atol_scale), BALANCE_BOUND_FLOOR)`. Beyond it the run
/// has not solved the model it was given (a pack of 1e300 kg gives an energy residual of 1e272).
pub fn balance_bound(rtol: f64, atol_scale: f64) -> f64 {
    (BALANCE_BOUND_FACTOR * rtol.max(atol_scale)).max(BALANCE_BOUND_FLOOR)
}
