//! The balance equations of the device, assembled from the parts. This is the only copy of
//! the physics: the DAE form (IDA) and the ODE form (CVODE) both call [`evaluate`], and every
//! term of it is a call into the part of `crate::physics` that defines (and tests) its law:
//! volumes, mixtures, burn law and grain, initiators, orifices, vent, heat, mechanics, then the
//! balances. Equation numbers refer to the thesis; `docs/model.md` derives each balance with
//! units. Nothing here allocates on the success path: the solver calls it at every residual
//! and root-function evaluation.

use crate::physics::gas::{mass_fractions, Component, Mixture, AIR_ONLY, N_COMPONENTS};
use crate::physics::grain::GrainPhase;
use crate::physics::heat::{gas_generator_wall_area_m2, lumped_wall_temperature_k, plenum_wall_area_m2};
use crate::physics::initiators::legacy_pressure_pa;
use crate::physics::mechanics::{
    coulomb_friction_n, damper_force_n, drag_force_n, friction_share_n, gravity_force_n, pressure_force_n, SlideState,
};
use crate::physics::orifice::{mass_flow_kg_s, vent_curtain_area_eff_m2, FlowState};
use crate::physics::propellant::mass_generation_rate_kg_s;

use super::params::ModelParams;
use super::phase::{BurstDisk, Phase};
use super::state::*;

/// Everything the equations compute at one (t, state): the rates of the differential states
/// and the quantities the outputs, events and checks need.
#[derive(Debug, Clone, Copy, Default)]
pub struct Evaluation {
    pub rates: [f64; N_DIFF],
    pub p_gg_pa: f64,
    pub p_pl_pa: f64,
    pub t_gg_k: f64,
    pub t_pl_k: f64,
    pub t_wall_gg_k: f64,
    pub t_wall_pl_k: f64,
    pub v_gg_m3: f64,
    pub v_pl_m3: f64,
    pub m_gg_kg: f64,
    pub m_pl_kg: f64,
    pub burning_surface_m2: f64,
    pub burn_rate_m_s: f64,
    pub mdot_propellant_kg_s: f64,
    pub mdot_initiators_kg_s: f64,
    pub mdot_orifices_kg_s: f64,
    pub mdot_vent_kg_s: f64,
    pub heat_gg_w: f64,
    pub heat_pl_w: f64,
    pub force_gas_n: f64,
    pub force_spring_n: f64,
    pub force_damper_n: f64,
    pub friction_seals_n: f64,
    pub friction_pack_n: f64,
    pub gravity_piston_n: f64,
    pub gravity_pack_n: f64,
    pub drag_lid_n: f64,
    pub drag_piston_n: f64,
    /// Net force without Coulomb friction on the piston (the stack before E2) and on the pack.
    pub drive_piston_n: f64,
    pub drive_pack_n: f64,
    /// Coulomb friction limits (magnitudes).
    pub friction_limit_piston_n: f64,
    pub friction_limit_pack_n: f64,
    pub accel_piston_m_s2: f64,
    pub accel_pack_m_s2: f64,
    pub compression_m: f64,
    pub reaction_force_n: f64,
    pub reaction_force_pressure_n: f64,
    /// Vent opening (Cd times area), m2.
    pub vent_area_eff_m2: f64,
}

/// Why a trial state cannot be evaluated (the solver retries with a smaller step).
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfDomain(pub String);

fn masses(x: &[f64], idx: [usize; N_COMPONENTS]) -> [f64; N_COMPONENTS] {
    [x[idx[0]], x[idx[1]], x[idx[2]]]
}

/// The gas of the volume whose component masses sit at `idx` in the state, mixed by mass
/// without clamping (docs/model.md §2, §12).
fn mixture(p: &ModelParams, x: &[f64], idx: [usize; N_COMPONENTS]) -> Mixture {
    Mixture::new(&p.species, &masses(x, idx))
}

/// The thesis' ad-hoc initiator pressure (eq 3.33), added to the gas-generator pressure in the
/// legacy initiator mode, 0 otherwise.
fn legacy_offset_pa(p: &ModelParams, ph: &Phase, t: f64) -> f64 {
    if !p.legacy_initiator_pressure {
        return 0.0;
    }
    legacy_pressure_pa(&p.initiators, p.device.gas_generator.initiators.legacy_pressure_pa, ph.initiator, t)
}

/// Gas-generator and plenum volumes at (t, x), m3 (eq 3.4 with the solid density, eq 3.10).
pub fn volumes(p: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> (f64, f64) {
    let ch = &p.device.gas_generator.chamber;
    let (phi, _) = ph.burst_fraction(t, ch.burst_open_time_s);
    let rho_p = p.device.gas_generator.propellant.solid_density_kg_m3;
    let v_gg = ch.combustion_volume_m3 - x[M_PROP] / rho_p + phi * ch.post_volume_m3;
    let v_pl = p.v_pl0_m3 + p.bore_area_m2 * plenum_travel(p, ph, x);
    (v_gg, v_pl)
}

/// Piston travel that sets the plenum volume and wall area: frozen at the stroke end once
/// venting starts; none in the closed bomb, whose tank is fixed.
fn plenum_travel(p: &ModelParams, ph: &Phase, x: &[f64]) -> f64 {
    if p.closed_bomb {
        0.0
    } else if ph.venting {
        p.x_stroke_end_m
    } else {
        x[X_PISTON]
    }
}

/// Pressures and temperatures from the conserved states (the algebraic equations solved
/// explicitly: U = sum m_i cv_i T, eq 2.58 Noble-Abel p (V - b m) = m R T).
pub fn algebraic_from_state(p: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> Result<Algebraic, OutOfDomain> {
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, x, M_GG);
    let pl = mixture(p, x, M_PL);
    let t_gg = gg.temperature_k(x[U_GG]);
    let t_pl = pl.temperature_k(x[U_PL]);
    let p_gg = gg.pressure_pa(t_gg, v_gg);
    let p_pl = pl.pressure_pa(t_pl, v_pl);
    for (name, v) in [("T_gg", t_gg), ("T_pl", t_pl), ("p_gg", p_gg), ("p_pl", p_pl)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(OutOfDomain(format!("{name} = {v} outside the gas model's domain at t = {t:e} s")));
        }
    }
    Ok(Algebraic { p_gg_pa: p_gg, t_gg_k: t_gg, p_pl_pa: p_pl, t_pl_k: t_pl })
}

/// Residuals of the algebraic equations for the DAE form, in K and Pa: `T - U/(m cv)` and
/// the EOS residual of each volume ([`Mixture::eos_residual_pa`], whose form keeps the DAE
/// index 1).
pub fn algebraic_residuals(p: &ModelParams, ph: &Phase, t: f64, x: &[f64], z: &Algebraic) -> [f64; 4] {
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, x, M_GG);
    let pl = mixture(p, x, M_PL);
    [
        z.t_gg_k - gg.temperature_k(x[U_GG]),
        gg.eos_residual_pa(z.p_gg_pa, z.t_gg_k, v_gg),
        z.t_pl_k - pl.temperature_k(x[U_PL]),
        pl.eos_residual_pa(z.p_pl_pa, z.t_pl_k, v_pl),
    ]
}

/// Rejects a trial state whose gas leaves the model's domain. A component that is absent (no
/// initiator gas in the legacy mode, no products in the plenum before E1) sits at zero, and
/// Newton corrections of the size of its tolerance move it to either side; the unclamped
/// mixture stays smooth there, so only a volume whose total mass, mixture properties or free
/// volume leave the physical range is out of domain.
fn check_domain(gg: &Mixture, v_gg: f64, pl: &Mixture, v_pl: f64, t: f64, z: &Algebraic) -> Result<(), OutOfDomain> {
    for (name, mix, v) in [("gas generator", gg, v_gg), ("plenum", pl, v_pl)] {
        if !(mix.mass_kg > 0.0 && mix.gas.r_j_kg_k > 0.0 && mix.gas.cv_j_kg_k > 0.0) {
            return Err(OutOfDomain(format!(
                "{name}: gas mass {:e} kg or its mixture outside the physical range",
                mix.mass_kg
            )));
        }
        let free = mix.free_volume_m3(v);
        if free <= 0.0 {
            return Err(OutOfDomain(format!(
                "{name}: no free volume left (V - b m = {free:e} m3 with V = {v:e} m3): the covolume of the gas fills the volume"
            )));
        }
    }
    if !(z.t_gg_k > 0.0 && z.t_pl_k > 0.0 && z.p_gg_pa > 0.0 && z.p_pl_pa > 0.0) {
        return Err(OutOfDomain(format!("non-positive pressure or temperature at t = {t:e} s")));
    }
    Ok(())
}

/// The balance equations at (t, x) with the pressures and temperatures `z`.
pub fn evaluate(p: &ModelParams, ph: &Phase, t: f64, x: &[f64], z: &Algebraic) -> Result<Evaluation, OutOfDomain> {
    let dev = &p.device;
    let ch = &dev.gas_generator.chamber;
    let mut ev = Evaluation::default();

    // --- volumes and mixtures (eq 3.2-3.4, 3.8-3.10 with component masses) ---
    let (phi, phi_rate) = ph.burst_fraction(t, ch.burst_open_time_s);
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, x, M_GG);
    let pl = mixture(p, x, M_PL);
    check_domain(&gg, v_gg, &pl, v_pl, t, z)?;
    // Legacy mode adds the thesis' ad-hoc initiator pressure (eq 3.33) to the GG pressure.
    let p_gg = z.p_gg_pa + legacy_offset_pa(p, ph, t);
    let p_pl = z.p_pl_pa;
    ev.p_gg_pa = p_gg;
    ev.p_pl_pa = p_pl;
    ev.t_gg_k = z.t_gg_k;
    ev.t_pl_k = z.t_pl_k;
    ev.v_gg_m3 = v_gg;
    ev.v_pl_m3 = v_pl;
    ev.m_gg_kg = gg.mass_kg;
    ev.m_pl_kg = pl.mass_kg;

    // --- propellant: burn law and grain surface (eq 2.33, 3.41, 3.59-3.77) ---
    let burning = ph.grain != GrainPhase::BurntOut;
    ev.burn_rate_m_s = if burning { p.burn_law.rate_m_s(p_gg, z.t_gg_k) } else { 0.0 };
    ev.burning_surface_m2 = if burning { p.n_grains * p.grain.surface_m2(x[WEB]) } else { 0.0 };
    ev.mdot_propellant_kg_s = mass_generation_rate_kg_s(
        dev.gas_generator.propellant.solid_density_kg_m3,
        ev.burning_surface_m2,
        ev.burn_rate_m_s,
    );

    // --- initiators: mass and internal-energy source (docs/model.md §5) ---
    let (mdot_init, e_init_w) = if p.legacy_initiator_pressure {
        (0.0, 0.0)
    } else {
        (p.initiators.mass_rate_kg_s(ph.initiator), p.initiators.energy_rate_w(ph.initiator))
    };
    ev.mdot_initiators_kg_s = mdot_init;

    // --- orifices GG -> plenum, either direction, none before E1 (eq 2.71-2.74, 3.42) ---
    let gg_flow = FlowState::new(&gg.gas, p_gg, z.t_gg_k);
    let pl_flow = FlowState::new(&pl.gas, p_pl, z.t_pl_k);
    let mdot_or =
        if ph.burst == BurstDisk::Closed { 0.0 } else { mass_flow_kg_s(p.orifice_area_eff_m2, &gg_flow, &pl_flow) };
    let (y_or, h_or) = if mdot_or >= 0.0 {
        (mass_fractions(&masses(x, M_GG)), gg.specific_enthalpy_j_kg(z.t_gg_k, p_gg))
    } else {
        (mass_fractions(&masses(x, M_PL)), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    };
    ev.mdot_orifices_kg_s = mdot_or;

    // --- vent plenum <-> surroundings after E3, either direction (eq 3.43) ---
    ev.vent_area_eff_m2 = vent_area_eff_m2(p, ph, x);
    let mdot_vent = if ph.venting { mass_flow_kg_s(ev.vent_area_eff_m2, &pl_flow, &p.ambient) } else { 0.0 };
    let (y_vent, h_vent) = if mdot_vent >= 0.0 {
        (mass_fractions(&masses(x, M_PL)), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    } else {
        (AIR_ONLY, p.h_ambient_j_kg)
    };
    ev.mdot_vent_kg_s = mdot_vent;

    // --- heat to the walls, convective + radiative, lumped walls (eq 3.44-3.49, docs/model.md §8) ---
    let a_gg = gas_generator_wall_area_m2(ch.combustion_wall_area_m2, ch.post_wall_area_m2, phi);
    let a_pl = plenum_wall_area_m2(p.pl_area0_m2, p.bore_perimeter_m, plenum_travel(p, ph, x));
    let t0_wall = dev.environment.operation.temperature_k;
    ev.t_wall_gg_k = lumped_wall_temperature_k(t0_wall, x[Q_WALL_GG], p.gg_wall_capacity_j_km2, a_gg);
    ev.t_wall_pl_k = lumped_wall_temperature_k(t0_wall, x[Q_WALL_PL], p.pl_wall_capacity_j_km2, a_pl);
    ev.heat_gg_w = p.gg_exchange.heat_rate_w(a_gg, z.t_gg_k, ev.t_wall_gg_k);
    ev.heat_pl_w = p.pl_exchange.heat_rate_w(a_pl, z.t_pl_k, ev.t_wall_pl_k);

    // --- mechanics: gas force, pack spring and damper, friction, gravity, drag ---
    let (dv_pl_dt, w_ambient_rate) = mechanics(p, ph, x, p_pl, &mut ev);
    let r = &mut ev.rates;

    // --- mass balances (eq 3.5, 3.11 with component masses; docs/model.md §3.2, §7) ---
    let pcc = &p.fill_pcc;
    let mut source = [0.0; N_COMPONENTS];
    source[Component::Products.index()] = ev.mdot_propellant_kg_s;
    source[Component::Initiator.index()] = mdot_init;
    for i in 0..N_COMPONENTS {
        r[M_GG[i]] = source[i] + phi_rate * pcc.masses_kg[i] - mdot_or * y_or[i];
        r[M_PL[i]] = mdot_or * y_or[i] - mdot_vent * y_vent[i];
    }
    // --- energy balances (eq 3.6, 3.16 corrected: extensive U, Noble-Abel enthalpy, p dV) ---
    r[U_GG] = ev.mdot_propellant_kg_s * p.e_products_j_kg + e_init_w + phi_rate * pcc.internal_energy_j
        - mdot_or * h_or
        - ev.heat_gg_w;
    r[U_PL] = mdot_or * h_or - mdot_vent * h_vent - ev.heat_pl_w - p_pl * dv_pl_dt;
    // --- charges, walls and running totals ---
    r[WEB] = ev.burn_rate_m_s;
    r[M_PROP] = -ev.mdot_propellant_kg_s;
    r[M_INIT] = -mdot_init;
    r[Q_WALL_GG] = ev.heat_gg_w;
    r[Q_WALL_PL] = ev.heat_pl_w;
    r[M_VENTED] = mdot_vent;
    r[H_VENTED] = mdot_vent * h_vent;
    r[W_AMBIENT] = w_ambient_rate;
    Ok(ev)
}

/// Effective vent area after E3: the skirt gap, then (sabot leaving with the pack) the
/// lateral curtain pi D h uncovered as the skirt's lower edge rises h above the muzzle, up to
/// the full bore (docs/model.md §6.2).
pub fn vent_area_eff_m2(p: &ModelParams, ph: &Phase, x: &[f64]) -> f64 {
    if !ph.venting {
        return 0.0;
    }
    if ph.captured {
        return p.vent_gap_area_eff_m2;
    }
    if ph.vent_full {
        return p.vent_bore_area_eff_m2;
    }
    vent_curtain_area_eff_m2(p.vent_gap_area_eff_m2, p.vent_curtain_eff_m, x[X_PISTON] - p.x_stroke_end_m)
}

/// Forces and accelerations of the piston and the pack (eq 2.90-2.98, 3.51-3.58 as corrected
/// in docs/model.md §9: one body before E2, two bodies coupled by the pack spring-damper
/// after). Writes the mechanical rates; returns the plenum volume rate and the rate of work on
/// the surroundings.
fn mechanics(p: &ModelParams, ph: &Phase, x: &[f64], p_pl: f64, ev: &mut Evaluation) -> (f64, f64) {
    if p.closed_bomb {
        return (0.0, 0.0);
    }
    let m = &p.device.mortar;
    let p_env = p.ambient.p_pa;
    let (xp, vp, xk, vk) = (x[X_PISTON], x[V_PISTON], x[X_PACK], x[V_PACK]);
    let in_tube = ph.piston_in_tube();
    // On the base as long as the plenum holds gas; on the piston only while it is in the tube.
    let pressure_force = pressure_force_n(p_pl, p_env, p.bore_area_m2);
    ev.force_gas_n = if in_tube { pressure_force } else { 0.0 };
    let seals = p.seal.friction_n(ph.rings);
    let pack_friction =
        if ph.pack_in_tube && ph.plenum_above_ambient { p.pack_wall.friction_n(p_pl, p_env, xk) } else { 0.0 };
    let g = p.g_axial_m_s2;
    let r = &mut ev.rates;
    if !ph.pins_broken {
        // One body: piston, pack and lid (eq 2.96); the pack is compressed by the piston travel.
        let mass = p.stack_mass_kg;
        ev.compression_m = xp;
        ev.force_spring_n = p.spring.force_n(xp);
        ev.force_damper_n = damper_force_n(m.pack.damping_n_s_m, vp);
        ev.gravity_piston_n = gravity_force_n(mass, g);
        ev.drive_piston_n = ev.force_gas_n - ev.force_spring_n - ev.force_damper_n - ev.gravity_piston_n;
        ev.friction_limit_piston_n = seals + pack_friction;
        let friction = coulomb_friction_n(ph.piston_slide, ev.drive_piston_n, ev.friction_limit_piston_n);
        ev.friction_seals_n = friction_share_n(friction, seals, ev.friction_limit_piston_n);
        ev.friction_pack_n = friction - ev.friction_seals_n;
        let a = if ph.piston_slide == SlideState::Stuck { 0.0 } else { (ev.drive_piston_n + friction) / mass };
        ev.accel_piston_m_s2 = a;
        ev.accel_pack_m_s2 = a;
        let moving = ph.piston_slide != SlideState::Stuck;
        r[X_PISTON] = if moving { vp } else { 0.0 };
        r[V_PISTON] = a;
        r[X_PACK] = r[X_PISTON];
        r[V_PACK] = a;
        r[W_FRICTION] = if moving { -friction * vp } else { 0.0 };
        r[W_DAMPER] = ev.force_damper_n * vp;
        ev.reaction_force_n = mass * a;
        // The pins hold the lid: they carry the spring and damper force into the tube.
        ev.reaction_force_pressure_n = pressure_force + friction - ev.force_spring_n - ev.force_damper_n;
        return (p.bore_area_m2 * r[X_PISTON], p_env * p.bore_area_m2 * r[X_PISTON]);
    }
    // Two bodies after E2: the piston, and the pack with the lid.
    let compression = ph.x_break_m + xp - xk;
    ev.compression_m = compression;
    if ph.contact {
        ev.force_spring_n = p.spring.force_n(compression.max(0.0));
        ev.force_damper_n = damper_force_n(m.pack.damping_n_s_m, vp - vk);
    }
    let contact_force = ev.force_spring_n + ev.force_damper_n;
    let mp = m.piston.mass_kg;
    let mk = p.pack_lid_mass_kg;
    ev.gravity_piston_n = gravity_force_n(mp, g);
    ev.gravity_pack_n = gravity_force_n(mk, g);
    ev.drag_lid_n = drag_force_n(p.lid_drag_kg_m, vk);
    // Out of the tube and apart from the pack the sabot meets the air itself (in contact the
    // pack and lid lead and shield it).
    ev.drag_piston_n = if !in_tube && !ph.contact { drag_force_n(p.piston_drag_kg_m, vp) } else { 0.0 };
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
    let ap = if piston_free { (ev.drive_piston_n + fp) / mp } else { 0.0 };
    let ak = if pack_free { (ev.drive_pack_n + fk) / mk } else { 0.0 };
    ev.accel_piston_m_s2 = ap;
    ev.accel_pack_m_s2 = ak;
    r[X_PISTON] = if piston_free { vp } else { 0.0 };
    r[V_PISTON] = ap;
    r[X_PACK] = if pack_free { vk } else { 0.0 };
    r[V_PACK] = ak;
    r[W_FRICTION] = -fp * r[X_PISTON] - fk * r[X_PACK];
    r[W_DAMPER] = ev.force_damper_n * (r[X_PISTON] - r[X_PACK]);
    r[W_DRAG] = ev.drag_lid_n * r[X_PACK] + ev.drag_piston_n * r[X_PISTON];
    ev.reaction_force_n = mp * ap + mk * ak;
    ev.reaction_force_pressure_n = pressure_force + fp + fk;
    let dv = if in_tube { p.bore_area_m2 * r[X_PISTON] } else { 0.0 };
    (dv, p_env * dv)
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
