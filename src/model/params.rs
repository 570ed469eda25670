//! Constants the model derives once from the validated [`Device`]: gas species, grain,
//! areas, the initial fill of every volume (thesis Table 14) and the thresholds of the events.

use std::f64::consts::PI;

use crate::config::{Device, InitiatorModel, TestKind};
use crate::physics::gas::{initial_fill, Composition, GasSpecies, InitialFill};
use crate::physics::grain::Grain;
use crate::physics::heat::WallExchange;
use crate::physics::initiators::Initiators;
use crate::physics::mechanics::{ambient_density_kg_m3, ORingSeal, PackSpring};
use crate::physics::orifice::{annulus_area_m2, circle_area_m2, effective_area_m2};
use crate::physics::propellant::BurnLaw;

/// Component indices of the gas mixtures (air, propellant products, initiator products).
pub const AIR: usize = 0;
pub const PRODUCTS: usize = 1;
pub const INITIATOR: usize = 2;

/// The device as the equations use it.
#[derive(Debug, Clone)]
pub struct ModelParams {
    pub device: Device,
    /// Gas species in component order [`AIR`], [`PRODUCTS`], [`INITIATOR`].
    pub species: Composition,
    pub grain: Grain,
    /// Number of grains in the charge (fractional: the load need not be a whole number of grains).
    pub n_grains: f64,
    pub burn_law: BurnLaw,
    pub initiators: Initiators,
    pub legacy_initiator_pressure: bool,
    /// Propellant conditioning temperature (the operation temperature), K.
    pub t_condition_k: f64,
    /// Energy content of the products per kg, cv_products T_v (isochoric flame temperature), J/kg.
    pub e_products_j_kg: f64,
    pub orifice_area_eff_m2: f64,
    pub bore_area_m2: f64,
    pub lid_area_m2: f64,
    /// Cd times the skirt-gap annulus area, m2.
    pub vent_gap_area_eff_m2: f64,
    /// Cd times the full bore area, m2.
    pub vent_bore_area_eff_m2: f64,
    pub seal: ORingSeal,
    pub spring: PackSpring,
    pub gg_exchange: WallExchange,
    pub pl_exchange: WallExchange,
    /// Heat capacity per unit wetted area, rho c s, J/(K m2).
    pub gg_wall_capacity_j_km2: f64,
    pub pl_wall_capacity_j_km2: f64,
    /// Plenum wall area at zero travel: base, piston face and the side wall of L_PL0, m2.
    pub pl_area0_m2: f64,
    pub rho_ambient_kg_m3: f64,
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
    pub closed_bomb: bool,
    /// Initial fill of the combustion chamber (free volume), the post-combustion chamber and
    /// the plenum (or tank).
    pub fill_cc: InitialFill,
    pub fill_pcc: InitialFill,
    pub fill_pl: InitialFill,
    pub v_pl0_m3: f64,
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
        let species: Composition = [air, products, init_gas];
        let grain =
            Grain::new(gg.grain.outer_diameter_m, gg.grain.perforation_diameter_m, gg.grain.length_m, gg.grain.n_perf)
                .map_err(|e| format!("gas_generator.grain: {e}"))?;
        let n_grains = grain.grain_count(gg.propellant.load_mass_kg, gg.propellant.solid_density_kg_m3);
        let burn_law = BurnLaw {
            beta0_m_s: gg.propellant.beta0_m_s,
            sigma_per_k: gg.propellant.sigma_t_per_k,
            alpha: gg.propellant.burn_exponent,
            p_ref_pa: gg.propellant.p_ref_pa,
            t0_k: gg.propellant.t0_burn_k,
            t_ig_k: gg.propellant.ignition_temperature_k,
            ea_j_mol: gg.propellant.activation_energy_j_mol,
        };
        let initiators = Initiators {
            n_init: gg.initiators.n_init,
            m_init_gas_kg: gg.initiators.gas_mass_kg,
            t_init_s: gg.initiators.function_time_s,
            t_delay_s: gg.initiators.delay_s,
            t_init_k: gg.initiators.gas_temperature_k,
            species: init_gas,
        };
        let bore_area_m2 = circle_area_m2(m.tube.bore_diameter_m);
        let eps_gas = if device.model.radiation { gg.propellant.gas_emissivity } else { 0.0 };
        let exchange = |h: f64, eps_wall: f64| WallExchange {
            h_w_m2_k: if device.model.heat_loss { h } else { 0.0 },
            eps_gas: if device.model.heat_loss { eps_gas } else { 0.0 },
            eps_wall,
        };
        let closed_bomb = device.test.kind == TestKind::ClosedBomb;
        let tank = device.test.tank;
        let (v_pl0_m3, pl_area0_m2) = match (closed_bomb, tank) {
            (true, Some(t)) => (t.volume_m3, t.wall_area_m2),
            _ => (
                bore_area_m2 * m.tube.plenum_length0_m,
                2.0 * bore_area_m2 + PI * m.tube.bore_diameter_m * m.tube.plenum_length0_m,
            ),
        };
        let op = env.operation;
        let asm = env.assembly;
        // Thesis Table 14: the gas generator is sealed at assembly (density P_as/(R T_as)) and
        // conditioned to the operation temperature; the post-combustion chamber and the plenum
        // are open to the surroundings through the orifices and the tube (P_op, T_op).
        let air_only = [1.0, 0.0, 0.0];
        let v_cc_free =
            gg.chamber.combustion_volume_m3 - gg.propellant.load_mass_kg / gg.propellant.solid_density_kg_m3;
        let rho_as = asm.pressure_pa / (air.r_j_kg_k * asm.temperature_k + air.covolume_m3_kg * asm.pressure_pa);
        let m_cc_air = rho_as * v_cc_free;
        let fill_cc = InitialFill {
            masses_kg: [m_cc_air, 0.0, 0.0],
            internal_energy_j: m_cc_air * air.cv_j_kg_k * op.temperature_k,
        };
        let fill_pcc = initial_fill(&species, &air_only, op.pressure_pa, op.temperature_k, gg.chamber.post_volume_m3);
        let fill_pl = initial_fill(&species, &air_only, op.pressure_pa, op.temperature_k, v_pl0_m3);
        Ok(ModelParams {
            species,
            grain,
            n_grains,
            burn_law,
            initiators,
            legacy_initiator_pressure: device.model.initiator_model == InitiatorModel::LegacyPressure,
            t_condition_k: op.temperature_k,
            e_products_j_kg: products.cv_j_kg_k * gg.propellant.flame_temperature_k,
            orifice_area_eff_m2: effective_area_m2(
                f64::from(gg.orifices.n_orifices),
                gg.orifices.orifice_diameter_m,
                gg.orifices.cd,
            ),
            bore_area_m2,
            lid_area_m2: circle_area_m2(m.lid.diameter_m),
            vent_gap_area_eff_m2: m.vent.cd * annulus_area_m2(m.tube.bore_diameter_m, m.vent.skirt_gap_m),
            vent_bore_area_eff_m2: m.vent.cd * bore_area_m2,
            seal: ORingSeal {
                e_seal_pa: m.seals.modulus_pa,
                delta_seal_m: m.seals.squeeze_m,
                d_seal_m: m.seals.cross_section_m,
                a_seal_m2: m.seals.contact_area_m2,
                mu_seal: m.seals.mu,
            },
            spring: PackSpring { c_pack_n: m.pack.spring_c_n, k_pack_per_m: m.pack.spring_k_per_m },
            gg_exchange: exchange(gg.heat.hc_w_m2k, gg.heat.wall_emissivity),
            pl_exchange: exchange(m.heat.hc_w_m2k, m.heat.wall_emissivity),
            gg_wall_capacity_j_km2: gg.heat.wall_density_kg_m3
                * gg.heat.wall_specific_heat_j_kgk
                * gg.heat.wall_thickness_m,
            pl_wall_capacity_j_km2: m.heat.wall_density_kg_m3
                * m.heat.wall_specific_heat_j_kgk
                * m.heat.wall_thickness_m,
            pl_area0_m2,
            rho_ambient_kg_m3: ambient_density_kg_m3(op.pressure_pa, air.r_j_kg_k, op.temperature_k),
            pin_break_force_n: f64::from(m.shear_pins.n_pins) * m.shear_pins.f_pin_n - m.shear_pins.f_preload_n,
            x_stroke_end_m: m.tube.stroke_m + m.piston.skirt_m,
            pack_lid_mass_kg: m.pack.mass_kg + m.lid.mass_kg,
            stack_mass_kg: m.piston.mass_kg + m.pack.mass_kg + m.lid.mass_kg,
            g_axial_m_s2: env.gravity.g_m_s2 * env.gravity.flight_path_angle_rad.cos(),
            closed_bomb,
            fill_cc,
            fill_pcc,
            fill_pl,
            v_pl0_m3,
            device: device.clone(),
        })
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
