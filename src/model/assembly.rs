//! The balance equations of the device, assembled from the parts. This is the only copy of
//! the physics: the DAE form (IDA) and the ODE form (CVODE) both call [`evaluate`], and every
//! term of it is a call into the part of `crate::physics` that defines (and tests) its law:
//! volumes, mixtures, burn law and grain, initiators, orifices, vent, heat, mechanics, then the
//! balances. Equation numbers refer to the thesis; `docs/model.md` derives each balance with
//! units. Nothing here allocates on the success path: the solver calls it at every residual
//! and root-function evaluation.
//!
//! Every function is generic over the [`Scalar`] of the states: `f64` for the residual, a
//! dual number seeded on the states for the exact Jacobian (docs/model.md §18). Parameters and
//! the phase stay `f64`, and every branch is taken on the real part, so both follow one path.

use crate::physics::gas::{mass_fractions, Component, Mixture, AIR_ONLY, N_COMPONENTS};
use crate::physics::grain::GrainPhase;
use crate::physics::heat::{
    gas_generator_wall_area_m2, lumped_wall_temperature_k, plenum_wall_area_m2, pressure_scaled_convection_w,
};
use crate::physics::initiators::legacy_pressure_pa;
use crate::physics::mechanics::{
    coulomb_friction_n, damper_force_n, drag_force_n, friction_share_n, gravity_force_n, mount_filter_rates,
    pressure_force_n, snag_friction_n, SlideState,
};
use crate::physics::orifice::{mass_flow_kg_s, vent_curtain_area_eff_m2, FlowState};
use crate::physics::propellant::mass_generation_rate_kg_s;
use crate::physics::scalar::{at_least, constant, Scalar};

use super::params::ModelParams;
use super::phase::{BurstDisk, Phase};
use super::state::*;

/// Everything the equations compute at one (t, state): the rates of the differential states
/// and the quantities the outputs, events and checks need. The outputs use `Evaluation<f64>`;
/// the exact Jacobian reads the derivatives of `rates` from an evaluation in dual numbers.
#[derive(Debug, Clone, Copy)]
pub struct Evaluation<D = f64> {
    pub rates: [D; N_DIFF],
    pub p_gg_pa: D,
    pub p_pl_pa: D,
    pub t_gg_k: D,
    pub t_pl_k: D,
    pub t_wall_gg_k: D,
    pub t_wall_pl_k: D,
    pub v_gg_m3: D,
    pub v_pl_m3: D,
    pub m_gg_kg: D,
    pub m_pl_kg: D,
    pub burning_surface_m2: D,
    pub burn_rate_m_s: D,
    pub mdot_propellant_kg_s: D,
    pub mdot_initiators_kg_s: D,
    pub mdot_orifices_kg_s: D,
    pub mdot_vent_kg_s: D,
    /// Leak from the plenum (or tank) to ambient, effect `seal_blowby` (docs/effects.md §2).
    pub mdot_leak_kg_s: D,
    pub heat_gg_w: D,
    pub heat_pl_w: D,
    pub force_gas_n: D,
    pub force_spring_n: D,
    pub force_damper_n: D,
    pub friction_seals_n: D,
    pub friction_pack_n: D,
    pub gravity_piston_n: D,
    pub gravity_pack_n: D,
    pub drag_lid_n: D,
    pub drag_piston_n: D,
    /// Net force without Coulomb friction on the piston (the stack before E2) and on the pack.
    pub drive_piston_n: D,
    pub drive_pack_n: D,
    /// Coulomb friction limits (magnitudes).
    pub friction_limit_piston_n: D,
    pub friction_limit_pack_n: D,
    pub accel_piston_m_s2: D,
    pub accel_pack_m_s2: D,
    pub compression_m: D,
    pub reaction_force_n: D,
    pub reaction_force_pressure_n: D,
    /// What a load cell under the mount reads when it was tared with the device at rest: the
    /// pressure form less its value at rest (docs/model.md §9, "mount load").
    pub mount_load_tared_n: D,
    /// What the load cell reads: the tared mount load, or with the effect `mount_compliance`
    /// the reading of the load cell that carries the mortar through a spring-damper
    /// (docs/effects.md §6).
    pub mount_load_n: D,
    /// Vent opening (Cd times area), m2.
    pub vent_area_eff_m2: D,
}

impl<D: Scalar> Evaluation<D> {
    /// Every quantity 0 (what a phase without the part leaves, e.g. no drag before E2).
    pub fn zero() -> Self {
        let z = D::zero();
        Evaluation {
            rates: [z; N_DIFF],
            p_gg_pa: z,
            p_pl_pa: z,
            t_gg_k: z,
            t_pl_k: z,
            t_wall_gg_k: z,
            t_wall_pl_k: z,
            v_gg_m3: z,
            v_pl_m3: z,
            m_gg_kg: z,
            m_pl_kg: z,
            burning_surface_m2: z,
            burn_rate_m_s: z,
            mdot_propellant_kg_s: z,
            mdot_initiators_kg_s: z,
            mdot_orifices_kg_s: z,
            mdot_vent_kg_s: z,
            mdot_leak_kg_s: z,
            heat_gg_w: z,
            heat_pl_w: z,
            force_gas_n: z,
            force_spring_n: z,
            force_damper_n: z,
            friction_seals_n: z,
            friction_pack_n: z,
            gravity_piston_n: z,
            gravity_pack_n: z,
            drag_lid_n: z,
            drag_piston_n: z,
            drive_piston_n: z,
            drive_pack_n: z,
            friction_limit_piston_n: z,
            friction_limit_pack_n: z,
            accel_piston_m_s2: z,
            accel_pack_m_s2: z,
            compression_m: z,
            reaction_force_n: z,
            reaction_force_pressure_n: z,
            mount_load_tared_n: z,
            mount_load_n: z,
            vent_area_eff_m2: z,
        }
    }
}

impl Default for Evaluation {
    fn default() -> Self {
        Self::zero()
    }
}

/// Why a trial state cannot be evaluated (the solver retries with a smaller step).
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfDomain(pub String);

fn masses<D: Scalar>(x: &[D], idx: [usize; N_COMPONENTS]) -> [D; N_COMPONENTS] {
    [x[idx[0]], x[idx[1]], x[idx[2]]]
}

/// The two gas volumes at (t, x): their volumes and the gas they hold, mixed by mass without
/// clamping (eq 3.2-3.4, 3.8-3.10 with component masses; docs/model.md §2, §12). Both the
/// balances and the algebraic equations read them: one residual computes them once.
#[derive(Debug, Clone, Copy)]
pub struct GasVolumes<D = f64> {
    pub v_gg_m3: D,
    pub v_pl_m3: D,
    pub gg: Mixture<D>,
    pub pl: Mixture<D>,
}

/// The [`GasVolumes`] of the state `x` at t.
pub fn gas_volumes<D: Scalar>(params: &ModelParams, ph: &Phase, t: f64, x: &[D]) -> GasVolumes<D> {
    let (v_gg_m3, v_pl_m3) = volumes(params, ph, t, x);
    GasVolumes {
        v_gg_m3,
        v_pl_m3,
        gg: Mixture::new(&params.species, &masses(x, M_GG)),
        pl: Mixture::new(&params.species, &masses(x, M_PL)),
    }
}

/// The thesis' ad-hoc initiator pressure (eq 3.33), added to the gas-generator pressure in the
/// legacy initiator mode, 0 otherwise.
fn legacy_offset_pa(params: &ModelParams, ph: &Phase, t: f64) -> f64 {
    if !params.legacy_initiator_pressure {
        return 0.0;
    }
    legacy_pressure_pa(&params.initiators, params.device.gas_generator.initiators.legacy_pressure_pa, ph.initiator, t)
}

/// Gas-generator and plenum volumes at (t, x), m3 (eq 3.4 with the solid density, eq 3.10).
pub fn volumes<D: Scalar>(params: &ModelParams, ph: &Phase, t: f64, x: &[D]) -> (D, D) {
    let ch = &params.device.gas_generator.chamber;
    let (phi, _) = ph.burst_fraction(t, ch.burst_open_time_s);
    let rho_p = params.device.gas_generator.propellant.solid_density_kg_m3;
    let v_gg = constant::<D>(ch.combustion_volume_m3) - x[M_PROP] / rho_p + phi * ch.post_volume_m3;
    let v_pl = plenum_travel(params, ph, x) * params.bore_area_m2 + params.v_pl0_m3;
    (v_gg, v_pl)
}

/// Piston travel that sets the plenum volume and wall area: frozen at the stroke end once
/// venting starts; none in the closed bomb, whose tank is fixed.
fn plenum_travel<D: Scalar>(params: &ModelParams, ph: &Phase, x: &[D]) -> D {
    if params.closed_bomb {
        D::zero()
    } else if ph.venting {
        constant(params.x_stroke_end_m)
    } else {
        x[X_PISTON]
    }
}

/// Pressures and temperatures from the conserved states (the algebraic equations solved
/// explicitly: U = sum m_i cv_i T, eq 2.58 Noble-Abel p (V - b m) = m R T).
pub fn algebraic_from_state<D: Scalar>(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[D],
) -> Result<Algebraic<D>, OutOfDomain> {
    algebraic_from_gas(&gas_volumes(params, ph, t, x), t, x)
}

/// [`algebraic_from_state`] from the gas volumes already computed for the state `x`.
pub fn algebraic_from_gas<D: Scalar>(gas: &GasVolumes<D>, t: f64, x: &[D]) -> Result<Algebraic<D>, OutOfDomain> {
    let t_gg = gas.gg.temperature_k(x[U_GG]);
    let t_pl = gas.pl.temperature_k(x[U_PL]);
    let p_gg = gas.gg.pressure_pa(t_gg, gas.v_gg_m3);
    let p_pl = gas.pl.pressure_pa(t_pl, gas.v_pl_m3);
    for (name, v) in [("T_gg", t_gg), ("T_pl", t_pl), ("p_gg", p_gg), ("p_pl", p_pl)] {
        let v = v.re();
        if !(v.is_finite() && v > 0.0) {
            return Err(OutOfDomain(format!("{name} = {v} outside the gas model's domain at t = {t:e} s")));
        }
    }
    Ok(Algebraic { p_gg_pa: p_gg, t_gg_k: t_gg, p_pl_pa: p_pl, t_pl_k: t_pl })
}

/// Residuals of the algebraic equations of the DAE form, each in the unit of the algebraic
/// state it determines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlgebraicResiduals<D = f64> {
    /// Gas-generator EOS residual [`Mixture::eos_residual_pa`], Pa (determines `p_gg`).
    pub eos_gg_pa: D,
    /// Gas-generator `T - U/(m cv)`, K (determines `T_gg`).
    pub temperature_gg_k: D,
    /// Plenum EOS residual, Pa (determines `p_pl`).
    pub eos_pl_pa: D,
    /// Plenum `T - U/(m cv)`, K (determines `T_pl`).
    pub temperature_pl_k: D,
}

impl<D: Copy> AlgebraicResiduals<D> {
    /// Writes each residual into the slot of the state it determines (`r[P_GG]`, ...).
    pub fn write_dae(&self, r: &mut [D]) {
        r[P_GG] = self.eos_gg_pa;
        r[T_GG] = self.temperature_gg_k;
        r[P_PL] = self.eos_pl_pa;
        r[T_PL] = self.temperature_pl_k;
    }
}

/// Residuals of the algebraic equations for the DAE form: `T - U/(m cv)` and the EOS residual
/// of each volume ([`Mixture::eos_residual_pa`], whose form keeps the DAE index 1).
pub fn algebraic_residuals<D: Scalar>(gas: &GasVolumes<D>, x: &[D], z: &Algebraic<D>) -> AlgebraicResiduals<D> {
    AlgebraicResiduals {
        eos_gg_pa: gas.gg.eos_residual_pa(z.p_gg_pa, z.t_gg_k, gas.v_gg_m3),
        temperature_gg_k: z.t_gg_k - gas.gg.temperature_k(x[U_GG]),
        eos_pl_pa: gas.pl.eos_residual_pa(z.p_pl_pa, z.t_pl_k, gas.v_pl_m3),
        temperature_pl_k: z.t_pl_k - gas.pl.temperature_k(x[U_PL]),
    }
}

/// Rejects a trial state whose gas leaves the model's domain. A component that is absent (no
/// initiator gas in the legacy mode, no products in the plenum before E1) sits at zero, and
/// Newton corrections of the size of its tolerance move it to either side; the unclamped
/// mixture stays smooth there, so only a volume whose total mass, mixture properties or free
/// volume leave the physical range is out of domain.
fn check_domain<D: Scalar>(gas: &GasVolumes<D>, t: f64, z: &Algebraic<D>) -> Result<(), OutOfDomain> {
    for (name, mix, v) in [("gas generator", &gas.gg, gas.v_gg_m3), ("plenum", &gas.pl, gas.v_pl_m3)] {
        if !(mix.mass_kg > 0.0 && mix.gas.r_j_kg_k > 0.0 && mix.gas.cv_j_kg_k > 0.0) {
            return Err(OutOfDomain(format!(
                "{name}: gas mass {:e} kg or its mixture outside the physical range",
                mix.mass_kg.re()
            )));
        }
        let free = mix.free_volume_m3(v);
        if free <= 0.0 {
            return Err(OutOfDomain(format!(
                "{name}: no free volume left (V - b m = {:e} m3 with V = {:e} m3): the covolume of the gas fills the volume",
                free.re(),
                v.re()
            )));
        }
    }
    if !(z.t_gg_k > 0.0 && z.t_pl_k > 0.0 && z.p_gg_pa > 0.0 && z.p_pl_pa > 0.0) {
        return Err(OutOfDomain(format!("non-positive pressure or temperature at t = {t:e} s")));
    }
    Ok(())
}

/// The balance equations at (t, x) with the pressures and temperatures `z`.
pub fn evaluate<D: Scalar>(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[D],
    z: &Algebraic<D>,
) -> Result<Evaluation<D>, OutOfDomain> {
    evaluate_with_gas(params, ph, t, x, z, &gas_volumes(params, ph, t, x))
}

/// [`evaluate`] with the gas volumes already computed for the state `x`.
pub fn evaluate_with_gas<D: Scalar>(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[D],
    z: &Algebraic<D>,
    gas: &GasVolumes<D>,
) -> Result<Evaluation<D>, OutOfDomain> {
    let mut ev = Evaluation::zero();
    evaluate_with_gas_into(params, ph, t, x, z, gas, &mut ev)?;
    Ok(ev)
}

/// [`evaluate_with_gas`] into `ev`, which must come in as [`Evaluation::zero`] (a phase
/// without a part leaves its quantities as they are). For the dual numbers of the exact
/// Jacobians, whose evaluation is some 15 kB: returned by value it was copied twice per
/// Jacobian (into the `Result` and out of it).
pub fn evaluate_with_gas_into<D: Scalar>(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[D],
    z: &Algebraic<D>,
    gas: &GasVolumes<D>,
    ev: &mut Evaluation<D>,
) -> Result<(), OutOfDomain> {
    let dev = &params.device;
    let ch = &dev.gas_generator.chamber;
    let (dv_pl_dt, w_ambient_rate) = pressures_and_forces_into(params, ph, t, x, z, gas, ev)?;
    let (p_gg, p_pl) = (ev.p_gg_pa, ev.p_pl_pa);

    // --- volumes and mixtures (eq 3.2-3.4, 3.8-3.10 with component masses) ---
    let (phi, phi_rate) = ph.burst_fraction(t, ch.burst_open_time_s);
    let (gg, pl) = (&gas.gg, &gas.pl);

    // --- propellant: burn law and grain surface (eq 2.33, 3.41, 3.59-3.77) ---
    // Before the ignition delay of the effect `ignition_delay` has passed the grain does not
    // burn (docs/effects.md §4).
    let burning = ph.grain != GrainPhase::BurntOut && ph.grain_lit;
    ev.burn_rate_m_s = if burning { params.burn_law.rate_m_s(p_gg, z.t_gg_k) } else { D::zero() };
    ev.burning_surface_m2 = if burning { params.grain.surface_m2(x[WEB]) * params.n_grains } else { D::zero() };
    ev.mdot_propellant_kg_s = mass_generation_rate_kg_s(
        dev.gas_generator.propellant.solid_density_kg_m3,
        ev.burning_surface_m2,
        ev.burn_rate_m_s,
    );

    // --- initiators: mass and internal-energy source (docs/model.md §5) ---
    let (mdot_init, e_init_w) = if params.legacy_initiator_pressure {
        (0.0, 0.0)
    } else {
        (params.initiators.mass_rate_kg_s(ph.initiator), params.initiators.energy_rate_w(ph.initiator))
    };
    ev.mdot_initiators_kg_s = constant(mdot_init);

    // --- orifices GG -> plenum, either direction, none before E1 (eq 2.71-2.74, 3.42) ---
    let gg_flow = FlowState::new(&gg.gas, p_gg, z.t_gg_k);
    let pl_flow = FlowState::new(&pl.gas, p_pl, z.t_pl_k);
    let mdot_or = if ph.burst == BurstDisk::Closed {
        D::zero()
    } else {
        // The burst disk's petals open the orifice area over t_open (effect
        // `burst_disk_opening`, docs/effects.md §5); the full area otherwise.
        let opened = match &dev.effects.burst_disk_opening {
            Some(e) => ph.orifice_fraction(t, e.t_open_s),
            None => 1.0,
        };
        mass_flow_kg_s(constant(params.orifice_area_eff_m2 * opened), &gg_flow, &pl_flow)
    };
    let (y_or, h_or) = if mdot_or >= 0.0 {
        (mass_fractions(&masses(x, M_GG)), gg.specific_enthalpy_j_kg(z.t_gg_k, p_gg))
    } else {
        (mass_fractions(&masses(x, M_PL)), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    };
    ev.mdot_orifices_kg_s = mdot_or;

    // --- vent plenum <-> surroundings after E3, either direction (eq 3.43) ---
    let mdot_vent =
        if ph.venting { mass_flow_kg_s(ev.vent_area_eff_m2, &pl_flow, &params.ambient.lift()) } else { D::zero() };
    let (y_vent, h_vent) = if mdot_vent >= 0.0 {
        (mass_fractions(&masses(x, M_PL)), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    } else {
        (AIR_ONLY.map(constant), constant(params.h_ambient_j_kg))
    };
    ev.mdot_vent_kg_s = mdot_vent;

    // --- leak plenum (or tank) <-> surroundings for the whole run, either direction (effect
    // `seal_blowby`, docs/effects.md §2: the orifice law of eq 3.43 through Cd A_leak) ---
    let (mdot_leak, y_leak, h_leak) = match &dev.effects.seal_blowby {
        Some(e) => {
            let mdot = mass_flow_kg_s(constant(e.leak_area_eff_m2), &pl_flow, &params.ambient.lift());
            if mdot >= 0.0 {
                (mdot, mass_fractions(&masses(x, M_PL)), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
            } else {
                (mdot, AIR_ONLY.map(constant), constant(params.h_ambient_j_kg))
            }
        }
        None => (D::zero(), [D::zero(); N_COMPONENTS], D::zero()),
    };
    ev.mdot_leak_kg_s = mdot_leak;

    // --- heat to the walls, convective + radiative, lumped walls (eq 3.44-3.49, docs/model.md §8) ---
    let a_gg = constant(gas_generator_wall_area_m2(ch.combustion_wall_area_m2, ch.post_wall_area_m2, phi));
    let a_pl = plenum_wall_area_m2(params.pl_area0_m2, params.bore_perimeter_m, plenum_travel(params, ph, x));
    let t0_wall = dev.environment.operation.temperature_k;
    ev.t_wall_gg_k = lumped_wall_temperature_k(t0_wall, x[Q_WALL_GG], params.gg_wall_capacity_j_km2, a_gg);
    ev.t_wall_pl_k = lumped_wall_temperature_k(t0_wall, x[Q_WALL_PL], params.pl_wall_capacity_j_km2, a_pl);
    ev.heat_gg_w = params.gg_exchange.heat_rate_w(a_gg, z.t_gg_k, ev.t_wall_gg_k);
    if let Some(e) = &dev.effects.gg_heat_loss {
        // Pressure-dependent extra convection on the same lumped wall (docs/effects.md §3).
        ev.heat_gg_w +=
            pressure_scaled_convection_w(e.hc_extra_w_m2k, e.p_h_pa, e.n_p, p_gg, a_gg, z.t_gg_k, ev.t_wall_gg_k);
    }
    ev.heat_pl_w = params.pl_exchange.heat_rate_w(a_pl, z.t_pl_k, ev.t_wall_pl_k);

    let r = &mut ev.rates;

    // --- mass balances (eq 3.5, 3.11 with component masses; docs/model.md §3.2, §7) ---
    let pcc = &params.fill_pcc;
    let mut source = [D::zero(); N_COMPONENTS];
    // Only the gas fraction of the burnt propellant joins the gas; the condensed rest keeps its
    // share of the products' energy and leaves the gas balance (effect `condensed_phase`,
    // docs/effects.md §8; gas_yield is 1 without it).
    let mdot_gas = ev.mdot_propellant_kg_s * params.gas_yield;
    source[Component::Products.index()] = mdot_gas;
    source[Component::Initiator.index()] = constant(mdot_init);
    for i in 0..N_COMPONENTS {
        r[M_GG[i]] = source[i] + phi_rate * pcc.masses_kg[i] - mdot_or * y_or[i];
        r[M_PL[i]] = mdot_or * y_or[i] - mdot_vent * y_vent[i];
    }
    if dev.effects.seal_blowby.is_some() {
        for i in 0..N_COMPONENTS {
            r[M_PL[i]] -= mdot_leak * y_leak[i];
        }
    }
    // --- energy balances (eq 3.6, 3.16 corrected: extensive U, Noble-Abel enthalpy, p dV) ---
    r[U_GG] =
        mdot_gas * params.e_products_j_kg + e_init_w + phi_rate * pcc.internal_energy_j - mdot_or * h_or - ev.heat_gg_w;
    r[U_PL] = mdot_or * h_or - mdot_vent * h_vent - ev.heat_pl_w - p_pl * dv_pl_dt;
    // --- charges, walls and running totals ---
    r[WEB] = ev.burn_rate_m_s;
    r[M_PROP] = -ev.mdot_propellant_kg_s;
    r[M_INIT] = constant(-mdot_init);
    r[Q_WALL_GG] = ev.heat_gg_w;
    r[Q_WALL_PL] = ev.heat_pl_w;
    r[M_VENTED] = mdot_vent;
    r[H_VENTED] = mdot_vent * h_vent;
    if dev.effects.seal_blowby.is_some() {
        // The leak is counted with the vent in the running totals, so the balances close.
        r[U_PL] -= mdot_leak * h_leak;
        r[M_VENTED] += mdot_leak;
        r[H_VENTED] += mdot_leak * h_leak;
    }
    r[W_AMBIENT] = w_ambient_rate;
    Ok(())
}

/// The part of [`evaluate_with_gas_into`] that the root functions and the curves' maxima read:
/// the domain check, the pressures, temperatures, volumes and gas masses, the vent opening, and
/// the mechanics (forces, accelerations, the reaction force and the mount load, with their
/// rates); the flows, the heat and the mass and energy balances are left as `ev` holds them.
/// Each quantity is the full evaluation's to the bit: the full evaluation computes them here,
/// and nothing here reads what the flows or the heat compute. Returns the plenum volume rate
/// and the rate of work on the surroundings.
pub fn pressures_and_forces_into<D: Scalar>(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[D],
    z: &Algebraic<D>,
    gas: &GasVolumes<D>,
    ev: &mut Evaluation<D>,
) -> Result<(D, D), OutOfDomain> {
    check_domain(gas, t, z)?;
    // Legacy mode adds the thesis' ad-hoc initiator pressure (eq 3.33) to the GG pressure.
    let p_gg = z.p_gg_pa + legacy_offset_pa(params, ph, t);
    let p_pl = z.p_pl_pa;
    ev.p_gg_pa = p_gg;
    ev.p_pl_pa = p_pl;
    ev.t_gg_k = z.t_gg_k;
    ev.t_pl_k = z.t_pl_k;
    ev.v_gg_m3 = gas.v_gg_m3;
    ev.v_pl_m3 = gas.v_pl_m3;
    ev.m_gg_kg = gas.gg.mass_kg;
    ev.m_pl_kg = gas.pl.mass_kg;
    // The vent's opening after E3 (eq 3.43; its flow is the full evaluation's).
    ev.vent_area_eff_m2 = vent_area_eff_m2(params, ph, x);

    // --- mechanics: gas force, pack spring and damper, friction, gravity, drag ---
    let rates = mechanics(params, ph, x, p_pl, ev);
    // --- load cell under a compliant mount, one-way coupled (docs/effects.md §6) ---
    ev.mount_load_n = ev.mount_load_tared_n;
    if let Some((omega, zeta)) = params.mount_filter {
        let (dy, dydot) = mount_filter_rates(omega, zeta, ev.mount_load_tared_n, x[Y_MOUNT], x[YDOT_MOUNT]);
        ev.rates[Y_MOUNT] = dy;
        ev.rates[YDOT_MOUNT] = dydot;
        ev.mount_load_n = x[Y_MOUNT];
    }
    Ok(rates)
}

/// [`pressures_and_forces_into`] at (t, x) with the pressures and temperatures `z`, in a fresh
/// evaluation whose other quantities are 0.
pub fn pressures_and_forces(
    params: &ModelParams,
    ph: &Phase,
    t: f64,
    x: &[f64],
    z: &Algebraic,
) -> Result<Evaluation, OutOfDomain> {
    let mut ev = Evaluation::zero();
    pressures_and_forces_into(params, ph, t, x, z, &gas_volumes(params, ph, t, x), &mut ev)?;
    Ok(ev)
}

/// Effective vent area after E3: the skirt gap, then (sabot leaving with the pack) the
/// lateral curtain pi D h uncovered as the skirt's lower edge rises h above the muzzle, up to
/// the full bore (docs/model.md §6.2).
pub fn vent_area_eff_m2<D: Scalar>(params: &ModelParams, ph: &Phase, x: &[D]) -> D {
    if !ph.venting {
        return D::zero();
    }
    if ph.captured {
        return constant(params.vent_gap_area_eff_m2);
    }
    if ph.vent_full {
        return constant(params.vent_bore_area_eff_m2);
    }
    vent_curtain_area_eff_m2(
        params.vent_gap_area_eff_m2,
        params.vent_curtain_eff_m,
        x[X_PISTON] - params.x_stroke_end_m,
    )
}

/// Forces and accelerations of the piston and the pack (eq 2.90-2.98, 3.51-3.58 as corrected
/// in docs/model.md §9: one body before E2, two bodies coupled by the pack spring-damper
/// after). Writes the mechanical rates; returns the plenum volume rate and the rate of work on
/// the surroundings.
fn mechanics<D: Scalar>(params: &ModelParams, ph: &Phase, x: &[D], p_pl: D, ev: &mut Evaluation<D>) -> (D, D) {
    if params.closed_bomb {
        return (D::zero(), D::zero());
    }
    let m = &params.device.mortar;
    let p_env = params.ambient.p_pa;
    let (xp, vp, xk, vk) = (x[X_PISTON], x[V_PISTON], x[X_PACK], x[V_PACK]);
    let in_tube = ph.piston_in_tube();
    // On the base as long as the plenum holds gas; on the piston only while it is in the tube.
    let pressure_force = pressure_force_n(p_pl, p_env, params.bore_area_m2);
    ev.force_gas_n = if in_tube { pressure_force } else { D::zero() };
    let seals = constant::<D>(params.seal.friction_n(ph.rings));
    let mut pack_friction = if ph.pack_in_tube && ph.plenum_above_ambient {
        params.pack_wall.friction_n(p_pl, p_env, xk)
    } else {
        D::zero()
    };
    if let (Some(snag), true) = (&params.device.effects.pack_snag, ph.pack_in_tube) {
        // A local snag on the tube wall, C1 in the pack's displacement (docs/effects.md §9).
        pack_friction += snag_friction_n(snag.f_snag_n, snag.x_start_m, snag.x_end_m, xk);
    }
    // Ice between piston and bore holds the stack until it first moves (docs/effects.md §1).
    let ice = match (&params.device.effects.piston_breakaway, ph.iced) {
        (Some(e), true) => e.f_breakaway_n,
        _ => 0.0,
    };
    let g = params.g_axial_m_s2;
    let r = &mut ev.rates;
    if !ph.pins_broken {
        // One body: piston, pack and lid (eq 2.96); the pack is compressed by the piston travel.
        let mass = params.stack_mass_kg;
        ev.compression_m = xp;
        ev.force_spring_n = params.spring.stack_force_n(xp);
        ev.force_damper_n = damper_force_n(m.pack.damping_n_s_m, vp);
        ev.gravity_piston_n = constant(gravity_force_n(mass, g));
        ev.drive_piston_n = ev.force_gas_n - ev.force_spring_n - ev.force_damper_n - ev.gravity_piston_n;
        ev.friction_limit_piston_n = seals + pack_friction;
        // The ice acts at the piston, with the seals.
        let seals_and_ice = if ice > 0.0 { seals + ice } else { seals };
        if ice > 0.0 {
            ev.friction_limit_piston_n += ice;
        }
        let friction = coulomb_friction_n(ph.piston_slide, ev.drive_piston_n, ev.friction_limit_piston_n);
        ev.friction_seals_n = friction_share_n(friction, seals_and_ice, ev.friction_limit_piston_n);
        ev.friction_pack_n = friction - ev.friction_seals_n;
        let a = if ph.piston_slide == SlideState::Stuck { D::zero() } else { (ev.drive_piston_n + friction) / mass };
        ev.accel_piston_m_s2 = a;
        ev.accel_pack_m_s2 = a;
        let moving = ph.piston_slide != SlideState::Stuck;
        r[X_PISTON] = if moving { vp } else { D::zero() };
        r[V_PISTON] = a;
        r[X_PACK] = r[X_PISTON];
        r[V_PACK] = a;
        r[W_FRICTION] = if moving { -friction * vp } else { D::zero() };
        r[W_DAMPER] = ev.force_damper_n * vp;
        ev.reaction_force_n = a * mass;
        // The pins hold the lid: they carry the spring and damper force into the tube.
        ev.reaction_force_pressure_n = pressure_force + friction - ev.force_spring_n - ev.force_damper_n;
        ev.mount_load_tared_n = ev.reaction_force_pressure_n - constant::<D>(params.rest_mount_load_n);
        return (r[X_PISTON] * params.bore_area_m2, r[X_PISTON] * (p_env * params.bore_area_m2));
    }
    // Two bodies after E2: the piston, and the pack with the lid.
    let compression = xp + ph.x_break_m - xk;
    ev.compression_m = compression;
    if ph.contact {
        ev.force_spring_n = params.spring.force_n(at_least(compression, 0.0));
        ev.force_damper_n = damper_force_n(m.pack.damping_n_s_m, vp - vk);
    }
    let contact_force = ev.force_spring_n + ev.force_damper_n;
    let mp = m.piston.mass_kg;
    let mk = params.pack_lid_mass_kg;
    ev.gravity_piston_n = constant(gravity_force_n(mp, g));
    ev.gravity_pack_n = constant(gravity_force_n(mk, g));
    ev.drag_lid_n = drag_force_n(params.lid_drag_kg_m, vk);
    // Out of the tube and apart from the pack the sabot meets the air itself (in contact the
    // pack and lid lead and shield it).
    ev.drag_piston_n = if !in_tube && !ph.contact { drag_force_n(params.piston_drag_kg_m, vp) } else { D::zero() };
    ev.drive_piston_n = ev.force_gas_n - contact_force - ev.gravity_piston_n - ev.drag_piston_n;
    ev.drive_pack_n = contact_force - ev.gravity_pack_n - ev.drag_lid_n;
    ev.friction_limit_piston_n = seals;
    ev.friction_limit_pack_n = pack_friction;
    let fp = coulomb_friction_n(ph.piston_slide, ev.drive_piston_n, seals);
    let fk = coulomb_friction_n(ph.pack_slide, ev.drive_pack_n, pack_friction);
    ev.friction_seals_n = fp;
    ev.friction_pack_n = fk;
    let piston_free = ph.piston_slide != SlideState::Stuck && !ph.captured;
    let pack_free = ph.pack_slide != SlideState::Stuck;
    let ap = if piston_free { (ev.drive_piston_n + fp) / mp } else { D::zero() };
    let ak = if pack_free { (ev.drive_pack_n + fk) / mk } else { D::zero() };
    ev.accel_piston_m_s2 = ap;
    ev.accel_pack_m_s2 = ak;
    r[X_PISTON] = if piston_free { vp } else { D::zero() };
    r[V_PISTON] = ap;
    r[X_PACK] = if pack_free { vk } else { D::zero() };
    r[V_PACK] = ak;
    r[W_FRICTION] = -fp * r[X_PISTON] - fk * r[X_PACK];
    r[W_DAMPER] = ev.force_damper_n * (r[X_PISTON] - r[X_PACK]);
    r[W_DRAG] = ev.drag_lid_n * r[X_PACK] + ev.drag_piston_n * r[X_PISTON];
    ev.reaction_force_n = ap * mp + ak * mk;
    ev.reaction_force_pressure_n = pressure_force + fp + fk;
    ev.mount_load_tared_n = ev.reaction_force_pressure_n - constant::<D>(params.rest_mount_load_n);
    let dv = if in_tube { r[X_PISTON] * params.bore_area_m2 } else { D::zero() };
    (dv, dv * p_env)
}

#[cfg(test)]
mod tests {
    /// What the solver runs: a source file without its unit tests.
    fn runtime_part(text: &str) -> &str {
        text.split("#[cfg(test)]").next().unwrap_or(text)
    }

    /// The root functions of `events.rs`: from `root_values` to the end of `slide_root`.
    fn root_functions(text: &str) -> &str {
        let start = text.find("pub fn root_values").expect("events.rs defines root_values");
        let slide = start + text[start..].find("fn slide_root").expect("events.rs defines slide_root");
        let end = slide + text[slide..].find("\n}\n").expect("slide_root ends");
        &text[start..end]
    }

    #[test]
    fn residual_and_root_functions_do_not_allocate() {
        // The solver calls these at every residual and root-function evaluation, thousands of
        // times per firing: neither they nor the physics they call may allocate on the success
        // path. A message is built only on the way out, as `OutOfDomain(format!(..))`.
        let sources = [
            ("model/assembly.rs", runtime_part(include_str!("assembly.rs"))),
            ("model/events.rs (root functions)", root_functions(include_str!("events.rs"))),
            ("model/forms.rs", runtime_part(include_str!("forms.rs"))),
            ("model/phase.rs", runtime_part(include_str!("phase.rs"))),
            ("physics/gas.rs", runtime_part(include_str!("../physics/gas.rs"))),
            ("physics/grain.rs", runtime_part(include_str!("../physics/grain.rs"))),
            ("physics/heat.rs", runtime_part(include_str!("../physics/heat.rs"))),
            ("physics/initiators.rs", runtime_part(include_str!("../physics/initiators.rs"))),
            ("physics/mechanics.rs", runtime_part(include_str!("../physics/mechanics.rs"))),
            ("physics/orifice.rs", runtime_part(include_str!("../physics/orifice.rs"))),
            ("physics/propellant.rs", runtime_part(include_str!("../physics/propellant.rs"))),
            ("physics/scalar.rs", runtime_part(include_str!("../physics/scalar.rs"))),
        ];
        let allocating = [
            "vec!",
            "Vec<",
            "Vec::",
            ".to_vec(",
            ".collect",
            "String::",
            ".to_string(",
            ".to_owned(",
            "Box::new",
            "format!",
        ];
        let mut offenders = Vec::new();
        let mut lines = 0;
        for (name, text) in sources {
            for (i, line) in text.lines().enumerate() {
                lines += 1;
                let code = line.split("//").next().unwrap_or("").replace("OutOfDomain(format!(", "");
                if let Some(what) = allocating.iter().find(|a| code.contains(*a)) {
                    offenders.push(format!("{name}:{}: {what} in `{}`", i + 1, line.trim()));
                }
            }
        }
        assert!(lines > 1000, "the scan saw only {lines} lines");
        assert!(offenders.is_empty(), "allocation on the evaluation path:\n{}", offenders.join("\n"));
    }
}
