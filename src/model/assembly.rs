//! The balance equations of the device, assembled from the parts. This is the only copy of
//! the physics: the DAE form (IDA) and the ODE form (CVODE) both call [`evaluate`].
//! Equation numbers refer to the thesis; `docs/model.md` derives each balance with units.

use crate::physics::gas::{Mixture, N_COMPONENTS};
use crate::physics::grain::GrainPhase;
use crate::physics::initiators::{legacy_pressure_pa, InitiatorPhase};
use crate::physics::mechanics::{coulomb_friction_n, drag_force_n, pack_wall_friction_n, SlideState};
use crate::physics::orifice::{mass_flow_kg_s, FlowState};

use super::params::{ModelParams, AIR, INITIATOR, PRODUCTS};
use super::phase::Phase;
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

fn masses(x: &[f64], idx: [usize; 3]) -> [f64; N_COMPONENTS] {
    [x[idx[0]], x[idx[1]], x[idx[2]]]
}

/// The thesis' ad-hoc initiator pressure (eq 3.33), added to the gas-generator pressure in the
/// legacy initiator mode. It follows the initiator phase, switched by the initiator events, so
/// no step sees it drop inside the residual.
pub fn legacy_offset_pa(p: &ModelParams, ph: &Phase, t: f64) -> f64 {
    if !p.legacy_initiator_pressure || ph.initiator != InitiatorPhase::Burning {
        return 0.0;
    }
    let ini = &p.initiators;
    let t_burning = t.clamp(ini.t_start_s(), ini.t_end_s());
    legacy_pressure_pa(
        ini,
        p.device.gas_generator.initiators.legacy_pressure_pa,
        t_burning.min(ini.t_end_s() * (1.0 - f64::EPSILON)),
    )
}

/// Gas-generator and plenum volumes at (t, x), m3 (eq 3.4 with the solid density, eq 3.10).
pub fn volumes(p: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> (f64, f64) {
    let ch = &p.device.gas_generator.chamber;
    let (phi, _) = ph.burst_fraction(t, ch.burst_open_time_s);
    let rho_p = p.device.gas_generator.propellant.solid_density_kg_m3;
    let v_gg = ch.combustion_volume_m3 - x[M_PROP] / rho_p + phi * ch.post_volume_m3;
    let v_pl = if p.closed_bomb { p.v_pl0_m3 } else { p.v_pl0_m3 + p.bore_area_m2 * plenum_travel(p, ph, x) };
    (v_gg, v_pl)
}

/// Piston travel that sets the plenum volume: frozen at the stroke end once venting starts.
fn plenum_travel(p: &ModelParams, ph: &Phase, x: &[f64]) -> f64 {
    if ph.venting {
        p.x_stroke_end_m
    } else {
        x[X_PISTON]
    }
}

/// Pressures and temperatures from the conserved states (the algebraic equations solved
/// explicitly: U = sum m_i cv_i T, eq 2.58 Noble-Abel p (V - b m) = m R T).
pub fn algebraic_from_state(p: &ModelParams, ph: &Phase, t: f64, x: &[f64]) -> Result<Algebraic, OutOfDomain> {
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, &masses(x, M_GG));
    let pl = mixture(p, &masses(x, M_PL));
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

/// Residuals of the algebraic equations for the DAE form, in K and Pa.
pub fn algebraic_residuals(p: &ModelParams, ph: &Phase, t: f64, x: &[f64], z: &Algebraic) -> [f64; 4] {
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, &masses(x, M_GG));
    let pl = mixture(p, &masses(x, M_PL));
    // Written as T - U/(m cv) and p - m R T/(V - b m) so that the Jacobian block of the
    // algebraic states (T, p) is unit upper-triangular, hence nonsingular: the DAE is index 1
    // by construction.
    let eos = |mix: &Mixture, p_pa: f64, t_k: f64, v: f64| {
        p_pa - mix.mass_kg * mix.r_j_kg_k * t_k / (v - mix.covolume_m3_kg * mix.mass_kg)
    };
    [
        z.t_gg_k - gg.temperature_k(x[U_GG]),
        eos(&gg, z.p_gg_pa, z.t_gg_k, v_gg),
        z.t_pl_k - pl.temperature_k(x[U_PL]),
        eos(&pl, z.p_pl_pa, z.t_pl_k, v_pl),
    ]
}

/// The balance equations at (t, x) with the pressures and temperatures `z`.
pub fn evaluate(p: &ModelParams, ph: &Phase, t: f64, x: &[f64], z: &Algebraic) -> Result<Evaluation, OutOfDomain> {
    let dev = &p.device;
    let env = &dev.environment;
    let p_env = env.operation.pressure_pa;
    let mut ev = Evaluation::default();

    // --- gas volumes and mixtures (eq 3.2-3.4, 3.8-3.10 with component masses) ---
    let ch = &dev.gas_generator.chamber;
    let (phi, phi_rate) = ph.burst_fraction(t, ch.burst_open_time_s);
    let (v_gg, v_pl) = volumes(p, ph, t, x);
    let gg = mixture(p, &masses(x, M_GG));
    let pl = mixture(p, &masses(x, M_PL));
    // A component that is absent (no initiator gas in the legacy mode, no products in the plenum
    // before E1) sits at zero, and Newton corrections of the size of its tolerance move it to
    // either side. The unclamped mixture stays smooth there, so only a volume whose total mass,
    // mixture properties or free volume leave the physical range is out of domain.
    for (name, mix, v) in [("gas generator", &gg, v_gg), ("plenum", &pl, v_pl)] {
        if !(mix.mass_kg > 0.0 && mix.r_j_kg_k > 0.0 && mix.cv_j_kg_k > 0.0) {
            return Err(OutOfDomain(format!(
                "{name}: gas mass {:e} kg or its mixture outside the physical range",
                mix.mass_kg
            )));
        }
        let free = v - mix.covolume_m3_kg * mix.mass_kg;
        if free <= 0.0 {
            return Err(OutOfDomain(format!(
                "{name}: no free volume left (V - b m = {free:e} m3 with V = {v:e} m3): the covolume of the gas fills the volume"
            )));
        }
    }
    if !(z.t_gg_k > 0.0 && z.t_pl_k > 0.0 && z.p_gg_pa > 0.0 && z.p_pl_pa > 0.0) {
        return Err(OutOfDomain(format!("non-positive pressure or temperature at t = {t:e} s")));
    }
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
    let rho_p = dev.gas_generator.propellant.solid_density_kg_m3;
    let burning = ph.grain != GrainPhase::BurntOut;
    ev.burn_rate_m_s = if burning { p.burn_law.rate_m_s(p.t_condition_k, p_gg, z.t_gg_k) } else { 0.0 };
    ev.burning_surface_m2 = if burning { p.n_grains * p.grain.surface_m2(x[WEB]) } else { 0.0 };
    ev.mdot_propellant_kg_s = rho_p * ev.burning_surface_m2 * ev.burn_rate_m_s;

    // --- initiators: mass and internal-energy source (model.md section 1) ---
    let (mdot_init, e_init_w) = if p.legacy_initiator_pressure {
        (0.0, 0.0)
    } else {
        (p.initiators.mass_rate_kg_s(ph.initiator), p.initiators.energy_rate_w(ph.initiator))
    };
    ev.mdot_initiators_kg_s = mdot_init;

    // --- orifices GG -> plenum, either direction, none before E1 (eq 2.71-2.74, 3.42) ---
    let gg_flow = FlowState::from_mixture(&gg, p_gg, z.t_gg_k);
    let pl_flow = FlowState::from_mixture(&pl, p_pl, z.t_pl_k);
    let mdot_or = if ph.burst == super::phase::BurstDisk::Closed {
        0.0
    } else {
        mass_flow_kg_s(p.orifice_area_eff_m2, &gg_flow, &pl_flow)
    };
    let (y_or, h_or) = if mdot_or >= 0.0 {
        (fractions(x, M_GG), gg.specific_enthalpy_j_kg(z.t_gg_k, p_gg))
    } else {
        (fractions(x, M_PL), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    };
    ev.mdot_orifices_kg_s = mdot_or;

    // --- vent plenum -> surroundings after E3, either direction (eq 3.43) ---
    let air = p.species[AIR];
    let ambient = FlowState {
        p_pa: p_env,
        t_k: env.operation.temperature_k,
        r_j_kg_k: air.r_j_kg_k,
        gamma: air.gamma(),
        covolume_m3_kg: air.covolume_m3_kg,
    };
    ev.vent_area_eff_m2 = vent_area_eff_m2(p, ph, x);
    let mdot_vent = if ph.venting { mass_flow_kg_s(ev.vent_area_eff_m2, &pl_flow, &ambient) } else { 0.0 };
    let (y_vent, h_vent) = if mdot_vent >= 0.0 {
        (fractions(x, M_PL), pl.specific_enthalpy_j_kg(z.t_pl_k, p_pl))
    } else {
        ([1.0, 0.0, 0.0], air.cp_j_kg_k() * env.operation.temperature_k + air.covolume_m3_kg * p_env)
    };
    ev.mdot_vent_kg_s = mdot_vent;

    // --- heat to the walls, convective + radiative, lumped wall temperatures (eq 3.44-3.49) ---
    let a_gg = ch.combustion_wall_area_m2 + phi * ch.post_wall_area_m2;
    let a_pl = if p.closed_bomb {
        p.pl_area0_m2
    } else {
        p.pl_area0_m2 + std::f64::consts::PI * dev.mortar.tube.bore_diameter_m * plenum_travel(p, ph, x)
    };
    let t0_wall = env.operation.temperature_k;
    ev.t_wall_gg_k = t0_wall + x[Q_WALL_GG] / (p.gg_wall_capacity_j_km2 * a_gg);
    ev.t_wall_pl_k = t0_wall + x[Q_WALL_PL] / (p.pl_wall_capacity_j_km2 * a_pl);
    ev.heat_gg_w = p.gg_exchange.heat_rate_w(a_gg, z.t_gg_k, ev.t_wall_gg_k);
    ev.heat_pl_w = p.pl_exchange.heat_rate_w(a_pl, z.t_pl_k, ev.t_wall_pl_k);

    // --- mechanics: gas force, pack spring and damper, friction, gravity, drag ---
    let (dv_pl_dt, w_ambient_rate) = mechanics(p, ph, x, p_pl, &mut ev);
    let r = &mut ev.rates;

    // --- mass balances (eq 3.5, 3.11 with component masses; model.md section 3) ---
    let pcc = &p.fill_pcc;
    for i in 0..N_COMPONENTS {
        let source = match i {
            PRODUCTS => ev.mdot_propellant_kg_s,
            INITIATOR => mdot_init,
            _ => 0.0,
        };
        r[M_GG[i]] = source + phi_rate * pcc.masses_kg[i] - mdot_or * y_or[i];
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

/// Mixture of a volume's components, mixed by mass without clamping: a component that is
/// absent sits at zero and Newton iterates move it by round-off to either side, where a clamp
/// would put a kink into the Jacobian (docs/model.md, gas).
fn mixture(p: &ModelParams, m: &[f64; N_COMPONENTS]) -> Mixture {
    let total: f64 = m.iter().sum();
    if total <= 0.0 {
        return Mixture::new(&p.species, m);
    }
    let mix = |f: &dyn Fn(&crate::physics::gas::GasSpecies) -> f64| {
        m.iter().zip(&p.species).map(|(mi, s)| mi * f(s)).sum::<f64>() / total
    };
    Mixture {
        mass_kg: total,
        r_j_kg_k: mix(&|s| s.r_j_kg_k),
        cv_j_kg_k: mix(&|s| s.cv_j_kg_k),
        covolume_m3_kg: mix(&|s| s.covolume_m3_kg),
    }
}

fn fractions(x: &[f64], idx: [usize; 3]) -> [f64; N_COMPONENTS] {
    let m = masses(x, idx);
    let total: f64 = m.iter().sum();
    if total > 0.0 {
        m.map(|v| v / total)
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// Effective vent area after E3: the skirt gap, then (sabot leaving with the pack) the
/// lateral curtain pi D h uncovered as the skirt's lower edge rises h above the muzzle, up to
/// the full bore (docs/model.md, venting).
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
    let d = p.device.mortar.tube.bore_diameter_m;
    let cd = p.device.mortar.vent.cd;
    p.vent_gap_area_eff_m2 + cd * std::f64::consts::PI * d * (x[X_PISTON] - p.x_stroke_end_m).max(0.0)
}

/// Forces and accelerations of the piston and the pack (eq 2.90-2.98, 3.51-3.58 as corrected
/// in docs/model.md: one body before E2, two bodies coupled by the pack spring-damper after).
/// Writes the mechanical rates; returns the plenum volume rate and the rate of work on the
/// surroundings.
fn mechanics(p: &ModelParams, ph: &Phase, x: &[f64], p_pl: f64, ev: &mut Evaluation) -> (f64, f64) {
    let dev = &p.device;
    let m = &dev.mortar;
    let p_env = dev.environment.operation.pressure_pa;
    let (xp, vp, xk, vk) = (x[X_PISTON], x[V_PISTON], x[X_PACK], x[V_PACK]);
    if p.closed_bomb {
        return (0.0, 0.0);
    }
    let in_tube = ph.piston_in_tube();
    ev.force_gas_n = if in_tube { (p_pl - p_env) * p.bore_area_m2 } else { 0.0 };
    let seals = p.seal.friction_n(ph.rings);
    let pack_friction = if ph.pack_in_tube && ph.plenum_above_ambient {
        pack_wall_friction_n(m.pack.wall_mu, m.pack.nu, p_pl, p_env, p.bore_area_m2, m.pack.length_m, xk)
    } else {
        0.0
    };
    let g = p.g_axial_m_s2;
    let r = &mut ev.rates;
    if !ph.pins_broken {
        // One body: piston, pack and lid (eq 2.96); the pack is compressed by the piston travel.
        let mass = p.stack_mass_kg;
        ev.compression_m = xp;
        ev.force_spring_n = p.spring.force_n(xp);
        ev.force_damper_n = m.pack.damping_n_s_m * vp;
        ev.gravity_piston_n = mass * g;
        ev.drive_piston_n = ev.force_gas_n - ev.force_spring_n - ev.force_damper_n - ev.gravity_piston_n;
        ev.friction_limit_piston_n = seals + pack_friction;
        let friction = coulomb_friction_n(ph.piston_slide, ev.drive_piston_n, ev.friction_limit_piston_n);
        ev.friction_seals_n = share(friction, seals, ev.friction_limit_piston_n);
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
        ev.reaction_force_pressure_n =
            (p_pl - p_env) * p.bore_area_m2 + friction - ev.force_spring_n - ev.force_damper_n;
        return (p.bore_area_m2 * r[X_PISTON], p_env * p.bore_area_m2 * r[X_PISTON]);
    }
    // Two bodies after E2: the piston, and the pack with the lid.
    let compression = ph.x_break_m + xp - xk;
    ev.compression_m = compression;
    if ph.contact {
        ev.force_spring_n = p.spring.force_n(compression.max(0.0));
        ev.force_damper_n = m.pack.damping_n_s_m * (vp - vk);
    }
    let contact_force = ev.force_spring_n + ev.force_damper_n;
    let mp = m.piston.mass_kg;
    let mk = p.pack_lid_mass_kg;
    ev.gravity_piston_n = mp * g;
    ev.gravity_pack_n = mk * g;
    ev.drag_lid_n = drag_force_n(p.rho_ambient_kg_m3, m.lid.cd, p.lid_area_m2, vk);
    // Out of the tube and apart from the pack the sabot meets the air itself (in contact the
    // pack and lid lead and shield it).
    ev.drag_piston_n =
        if !in_tube && !ph.contact { drag_force_n(p.rho_ambient_kg_m3, m.piston.cd, p.bore_area_m2, vp) } else { 0.0 };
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
    ev.reaction_force_pressure_n = if p.closed_bomb { 0.0 } else { (p_pl - p_env) * p.bore_area_m2 + fp + fk };
    let dv = if in_tube { p.bore_area_m2 * r[X_PISTON] } else { 0.0 };
    (dv, p_env * dv)
}

/// The part of a friction force carried by one of its contributions.
fn share(total: f64, part: f64, limit: f64) -> f64 {
    if limit > 0.0 {
        total * part / limit
    } else {
        0.0
    }
}
