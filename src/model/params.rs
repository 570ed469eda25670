//! Constants the model derives once from the validated [`Device`]: gas species, grain, burn
//! law, areas, the initial fill of every volume (thesis Table 14), the thresholds of the
//! events, and every combination of parameters the equations would otherwise recompute in each
//! residual or root-function call.

use std::f64::consts::PI;

use crate::config::{Device, InitiatorModel, TestKind};
use crate::physics::gas::{Component, Composition, GasSpecies, InitialFill, AIR_ONLY};
use crate::physics::grain::Grain;
use crate::physics::heat::{heat_capacity_per_area_j_km2, WallExchange};
use crate::physics::initiators::Initiators;
use crate::physics::mechanics::{
    ambient_density_kg_m3, axial_gravity_m_s2, drag_coefficient_kg_m, ORingSeal, PackSpring, PackWallFriction,
};
use crate::physics::orifice::{annulus_area_m2, circle_area_m2, effective_area_m2, FlowState};
use crate::physics::propellant::{BurnLaw, BurnLawConstants};

use super::phase::Phase;

/// The device as the equations use it.
#[derive(Debug, Clone)]
pub struct ModelParams {
    pub device: Device,
    /// Gas species in [`Component`] order.
    pub species: Composition,
    pub grain: Grain,
    /// Number of grains in the charge (fractional: the load need not be a whole number of grains).
    pub n_grains: f64,
    /// The burn law of the charge, conditioned at the operation temperature.
    pub burn_law: BurnLaw,
    pub initiators: Initiators,
    pub legacy_initiator_pressure: bool,
    /// Energy content of the products per kg, cv_products T_v (isochoric flame temperature), J/kg.
    pub e_products_j_kg: f64,
    pub orifice_area_eff_m2: f64,
    pub bore_area_m2: f64,
    /// Bore perimeter pi D, m: the tube wall the piston travel uncovers per metre.
    pub bore_perimeter_m: f64,
    /// Cd times the skirt-gap annulus area, m2.
    pub vent_gap_area_eff_m2: f64,
    /// Cd times the bore perimeter, m: the vent curtain per metre of skirt lift.
    pub vent_curtain_eff_m: f64,
    /// Cd times the full bore area, m2.
    pub vent_bore_area_eff_m2: f64,
    /// The surroundings as the upstream or downstream side of the vent: ambient air at
    /// (P_op, T_op).
    pub ambient: FlowState,
    /// Specific enthalpy of ambient air drawn in through the vent, cp T + b p, J/kg.
    pub h_ambient_j_kg: f64,
    /// Plenum pressure of E4, ambient within `numerics.E4_tol` (eq 3.27), Pa.
    pub p_vent_complete_pa: f64,
    pub seal: ORingSeal,
    pub spring: PackSpring,
    pub pack_wall: PackWallFriction,
    pub gg_exchange: WallExchange,
    pub pl_exchange: WallExchange,
    /// Heat capacity per unit wetted area, rho c s, J/(K m2).
    pub gg_wall_capacity_j_km2: f64,
    pub pl_wall_capacity_j_km2: f64,
    /// Plenum wall area at zero travel: base, piston face and the side wall of L_PL0, m2.
    pub pl_area0_m2: f64,
    /// Drag coefficients 0.5 rho_amb Cd A of the lid and of the piston (on the bore area), kg/m.
    pub lid_drag_kg_m: f64,
    pub piston_drag_kg_m: f64,
    /// Shear-pin break threshold on the pack spring force, N*F_pin - F_preload (eq 3.25), N.
    pub pin_break_force_n: f64,
    /// Piston travel of E3: stroke plus skirt (eq 3.26), m.
    pub x_stroke_end_m: f64,
    /// Mass of the pack and the lid, which move together after E2, kg.
    pub pack_lid_mass_kg: f64,
    /// Mass of the stack (piston, pack, lid) moving as one body before E2, kg.
    pub stack_mass_kg: f64,
    /// Axial gravity acceleration g cos(alpha) (eq 3.51), m/s2.
    pub g_axial_m_s2: f64,
    /// The mount load (pressure form) with the device at rest, N: what a load cell tared
    /// before the firing subtracts (docs/model.md §9, "tared mount load"). The model at
    /// t = 0 gives it; zero for the closed bomb, whose tank is no body on the mount.
    pub rest_mount_load_n: f64,
    pub closed_bomb: bool,
    /// Initial fill of the combustion chamber (free volume), the post-combustion chamber and
    /// the plenum (or tank).
    pub fill_cc: InitialFill,
    pub fill_pcc: InitialFill,
    pub fill_pl: InitialFill,
    pub v_pl0_m3: f64,
    /// Mass fraction of the burnt propellant that joins the gas, 1 - x_condensed (1 without
    /// the effect `condensed_phase`, docs/effects.md §8).
    pub gas_yield: f64,
    /// Natural angular frequency 2 pi f_mount and damping ratio of the load cell (effect
    /// `mount_compliance`, docs/effects.md §6).
    pub mount_filter: Option<(f64, f64)>,
    /// Time the grain ignites, t_delay + t_ign (effect `ignition_delay`), s.
    pub t_grain_ignition_s: Option<f64>,
}

impl ModelParams {
    /// Derives the model constants; fails only for a grain geometry the grain model rejects.
    pub fn new(device: &Device) -> Result<Self, String> {
        let gg = &device.gas_generator;
        let m = &device.mortar;
        let env = &device.environment;
        let air = GasSpecies::from_molar_mass(env.air.molar_mass_kg_mol, env.air.gamma, env.air.covolume_m3_kg);
        let products = GasSpecies::from_molar_mass(
            gg.propellant.molar_mass_kg_mol,
            gg.propellant.gamma,
            gg.propellant.covolume_m3_kg,
        );
        let init_gas = GasSpecies::from_molar_mass(
            gg.initiators.molar_mass_kg_mol,
            gg.initiators.gamma,
            gg.initiators.covolume_m3_kg,
        );
        let mut species: Composition = [air; 3];
        species[Component::Products.index()] = products;
        species[Component::Initiator.index()] = init_gas;
        let grain =
            Grain::new(gg.grain.outer_diameter_m, gg.grain.perforation_diameter_m, gg.grain.length_m, gg.grain.n_perf)
                .map_err(|e| format!("gas_generator.grain: {e}"))?;
        let n_grains = grain.grain_count(gg.propellant.load_mass_kg, gg.propellant.solid_density_kg_m3);
        let op = env.operation;
        let asm = env.assembly;
        let burn_law = BurnLaw::new(
            &BurnLawConstants {
                beta0_m_s: gg.propellant.beta0_m_s,
                sigma_per_k: gg.propellant.sigma_t_per_k,
                alpha: gg.propellant.burn_exponent,
                p_ref_pa: gg.propellant.p_ref_pa,
                t0_k: gg.propellant.t0_burn_k,
                t_ig_k: gg.propellant.ignition_temperature_k,
                ea_j_mol: gg.propellant.activation_energy_j_mol,
            },
            op.temperature_k,
        );
        let initiators = Initiators {
            n_init: gg.initiators.n_init,
            m_init_gas_kg: gg.initiators.gas_mass_kg,
            t_init_s: gg.initiators.function_time_s,
            t_delay_s: gg.initiators.delay_s,
            t_init_k: gg.initiators.gas_temperature_k,
            species: init_gas,
        };
        let bore_area_m2 = circle_area_m2(m.tube.bore_diameter_m);
        let bore_perimeter_m = PI * m.tube.bore_diameter_m;
        let eps_gas = if device.model.radiation { gg.propellant.gas_emissivity } else { 0.0 };
        let exchange = |h: f64, eps_wall: f64| {
            if device.model.heat_loss {
                WallExchange::new(h, eps_gas, eps_wall)
            } else {
                WallExchange::new(0.0, 0.0, eps_wall)
            }
        };
        let closed_bomb = device.test.kind == TestKind::ClosedBomb;
        let (v_pl0_m3, pl_area0_m2) = match (closed_bomb, device.test.tank) {
            (true, Some(t)) => (t.volume_m3, t.wall_area_m2),
            _ => (
                bore_area_m2 * m.tube.plenum_length0_m,
                2.0 * bore_area_m2 + bore_perimeter_m * m.tube.plenum_length0_m,
            ),
        };
        // Thesis Table 14: the gas generator is sealed at assembly (density P_as/(R T_as)) and
        // conditioned to the operation temperature; the post-combustion chamber and the plenum
        // are open to the surroundings through the orifices and the tube (P_op, T_op).
        let v_cc_free =
            gg.chamber.combustion_volume_m3 - gg.propellant.load_mass_kg / gg.propellant.solid_density_kg_m3;
        let fill_cc =
            InitialFill::sealed(&species, &AIR_ONLY, asm.pressure_pa, asm.temperature_k, v_cc_free, op.temperature_k);
        let fill_pcc =
            InitialFill::open(&species, &AIR_ONLY, op.pressure_pa, op.temperature_k, gg.chamber.post_volume_m3);
        let fill_pl = InitialFill::open(&species, &AIR_ONLY, op.pressure_pa, op.temperature_k, v_pl0_m3);
        let rho_ambient_kg_m3 = ambient_density_kg_m3(op.pressure_pa, air.r_j_kg_k, op.temperature_k);
        let mut params = ModelParams {
            species,
            grain,
            n_grains,
            burn_law,
            initiators,
            legacy_initiator_pressure: device.model.initiator_model == InitiatorModel::LegacyPressure,
            e_products_j_kg: products.cv_j_kg_k * gg.propellant.flame_temperature_k,
            orifice_area_eff_m2: effective_area_m2(
                f64::from(gg.orifices.n_orifices),
                gg.orifices.orifice_diameter_m,
                gg.orifices.cd,
            ),
            bore_area_m2,
            bore_perimeter_m,
            vent_gap_area_eff_m2: m.vent.cd * annulus_area_m2(m.tube.bore_diameter_m, m.vent.skirt_gap_m),
            vent_curtain_eff_m: m.vent.cd * PI * m.tube.bore_diameter_m,
            vent_bore_area_eff_m2: m.vent.cd * bore_area_m2,
            ambient: FlowState::new(&air, op.pressure_pa, op.temperature_k),
            h_ambient_j_kg: air.specific_enthalpy_j_kg(op.temperature_k, op.pressure_pa),
            p_vent_complete_pa: op.pressure_pa * (1.0 + device.numerics.e4_tol),
            seal: ORingSeal::new(
                m.seals.modulus_pa,
                m.seals.squeeze_m,
                m.seals.cross_section_m,
                m.seals.contact_area_m2,
                m.seals.mu,
            ),
            // The firing's spring is the bench law times the effect's factor (docs/effects.md §7).
            spring: PackSpring {
                c_pack_n: match device.effects.pack_stiffness {
                    Some(e) => m.pack.spring_c_n * e.stiffness_factor,
                    None => m.pack.spring_c_n,
                },
                k_pack_per_m: m.pack.spring_k_per_m,
            },
            pack_wall: PackWallFriction::new(m.pack.wall_mu, m.pack.nu, bore_area_m2, m.pack.length_m),
            gg_exchange: exchange(gg.heat.hc_w_m2k, gg.heat.wall_emissivity),
            pl_exchange: exchange(m.heat.hc_w_m2k, m.heat.wall_emissivity),
            gg_wall_capacity_j_km2: heat_capacity_per_area_j_km2(
                gg.heat.wall_density_kg_m3,
                gg.heat.wall_specific_heat_j_kgk,
                gg.heat.wall_thickness_m,
            ),
            pl_wall_capacity_j_km2: heat_capacity_per_area_j_km2(
                m.heat.wall_density_kg_m3,
                m.heat.wall_specific_heat_j_kgk,
                m.heat.wall_thickness_m,
            ),
            pl_area0_m2,
            lid_drag_kg_m: drag_coefficient_kg_m(rho_ambient_kg_m3, m.lid.cd, circle_area_m2(m.lid.diameter_m)),
            piston_drag_kg_m: drag_coefficient_kg_m(rho_ambient_kg_m3, m.piston.cd, bore_area_m2),
            pin_break_force_n: f64::from(m.shear_pins.n_pins) * m.shear_pins.f_pin_n - m.shear_pins.f_preload_n,
            x_stroke_end_m: m.tube.stroke_m + m.piston.skirt_m,
            pack_lid_mass_kg: m.pack.mass_kg + m.lid.mass_kg,
            stack_mass_kg: m.piston.mass_kg + m.pack.mass_kg + m.lid.mass_kg,
            g_axial_m_s2: axial_gravity_m_s2(env.gravity.g_m_s2, env.gravity.flight_path_angle_rad),
            // Set below, from the model at rest.
            rest_mount_load_n: 0.0,
            closed_bomb,
            fill_cc,
            fill_pcc,
            fill_pl,
            v_pl0_m3,
            gas_yield: device.effects.condensed_phase.map_or(1.0, |e| 1.0 - e.x_condensed),
            mount_filter: device.effects.mount_compliance.map(|e| (2.0 * PI * e.f_mount_hz, e.zeta_mount)),
            t_grain_ignition_s: device.effects.ignition_delay.map(|e| gg.initiators.delay_s + e.t_ign_s),
            device: device.clone(),
        };
        params.rest_mount_load_n = rest_pressure_form_n(&params)?;
        Ok(params)
    }

    /// The phase at t = 0: [`Phase::initial`] with the flags of the effects that are on.
    pub fn initial_phase(&self) -> Phase {
        let mut phase = Phase::initial(self.closed_bomb, self.initiators.phase_at(0.0));
        let effects = &self.device.effects;
        phase.iced = effects.piston_breakaway.is_some() && !self.closed_bomb;
        phase.grain_lit = self.t_grain_ignition_s.is_none();
        phase
    }

    /// Total mass in the system at t = 0 (gas, propellant, initiator charges), kg.
    pub fn initial_total_mass_kg(&self) -> f64 {
        self.fill_cc.masses_kg.iter().sum::<f64>()
            + self.fill_pcc.masses_kg.iter().sum::<f64>()
            + self.fill_pl.masses_kg.iter().sum::<f64>()
            + self.device.gas_generator.propellant.load_mass_kg
            + self.initiators.total_mass_kg()
    }
}

/// The mount load's pressure form with the device at rest (t = 0, initial state and phase).
fn rest_pressure_form_n(params: &ModelParams) -> Result<f64, String> {
    use super::assembly::{algebraic_from_state, evaluate};
    let phase = params.initial_phase();
    let x0 = super::simulate::initial_state(params);
    let z = algebraic_from_state(params, &phase, 0.0, &x0).map_err(|e| e.0)?;
    let ev = evaluate(params, &phase, 0.0, &x0, &z).map_err(|e| e.0)?;
    Ok(ev.reaction_force_pressure_n)
}
