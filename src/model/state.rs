//! The state vector. Differential states are conserved quantities (component gas masses and
//! extensive internal energies of each volume, the propellant and initiator charges left,
//! heat absorbed by the walls, positions and velocities, and the running totals of what left
//! the system), so mass and energy balances close to round-off and no event can create mass.
//! The DAE form adds the pressures and temperatures as algebraic states tied by the
//! Noble-Abel equation of state.

/// Gas-generator component masses (air, products, initiator gas), kg.
pub const M_GG: [usize; 3] = [0, 1, 2];
/// Gas-generator internal energy, J.
pub const U_GG: usize = 3;
/// Plenum (or closed-bomb tank) component masses, kg.
pub const M_PL: [usize; 3] = [4, 5, 6];
/// Plenum internal energy, J.
pub const U_PL: usize = 7;
/// Distance each grain surface has regressed, m.
pub const WEB: usize = 8;
/// Unburnt propellant, kg.
pub const M_PROP: usize = 9;
/// Initiator charge not yet released, kg.
pub const M_INIT: usize = 10;
/// Heat absorbed by the gas-generator and plenum walls, J.
pub const Q_WALL_GG: usize = 11;
pub const Q_WALL_PL: usize = 12;
/// Piston (sabot) displacement and velocity, m and m/s.
pub const X_PISTON: usize = 13;
pub const V_PISTON: usize = 14;
/// Pack (with the lid after E2) displacement and velocity, m and m/s.
pub const X_PACK: usize = 15;
pub const V_PACK: usize = 16;
/// Net mass and enthalpy vented to the surroundings, kg and J.
pub const M_VENTED: usize = 17;
pub const H_VENTED: usize = 18;
/// Work dissipated by Coulomb friction, by the pack damper, by lid drag, and work done on
/// the surroundings by the piston face, J.
pub const W_FRICTION: usize = 19;
pub const W_DAMPER: usize = 20;
pub const W_DRAG: usize = 21;
pub const W_AMBIENT: usize = 22;
/// Load-cell reading and its rate with the effect `mount_compliance` on, N and N/s
/// (docs/effects.md §6); 0 with rate 0 when it is off.
pub const Y_MOUNT: usize = 23;
pub const YDOT_MOUNT: usize = 24;
/// Number of differential states (the ODE form's whole state).
pub const N_DIFF: usize = 25;
/// Algebraic states of the DAE form.
pub const P_GG: usize = 25;
pub const T_GG: usize = 26;
pub const P_PL: usize = 27;
pub const T_PL: usize = 28;
/// Number of DAE states.
pub const N_DAE: usize = 29;

/// What the outputs and the tolerances need to know of one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateInfo {
    pub name: &'static str,
    pub unit: &'static str,
    /// The magnitude below which the state's error is controlled absolutely: its absolute
    /// tolerance is `atol_scale` times this.
    pub typical: f64,
}

const fn info(name: &'static str, unit: &'static str, typical: f64) -> StateInfo {
    StateInfo { name, unit, typical }
}

/// Every state in vector order. The typical magnitudes are the sizes of the smallest values that
/// matter, e.g. the gas-generator air (1.6e-5 kg) and its internal energy (3 J) before ignition.
pub const STATES: [StateInfo; N_DAE] = [
    info("m_gg_air", "kg", 1e-5),
    info("m_gg_products", "kg", 1e-5),
    info("m_gg_initiator", "kg", 1e-5),
    info("u_gg", "J", 1.0),
    info("m_pl_air", "kg", 1e-5),
    info("m_pl_products", "kg", 1e-5),
    info("m_pl_initiator", "kg", 1e-5),
    info("u_pl", "J", 1.0),
    info("web_regressed", "m", 1e-4),
    info("propellant_mass", "kg", 1e-3),
    info("initiator_charge", "kg", 1e-5),
    info("q_wall_gg", "J", 1.0),
    info("q_wall_pl", "J", 1.0),
    info("x_piston", "m", 1e-2),
    info("v_piston", "m/s", 1.0),
    info("x_pack", "m", 1e-2),
    info("v_pack", "m/s", 1.0),
    info("m_vented", "kg", 1e-5),
    info("h_vented", "J", 1.0),
    info("w_friction", "J", 1.0),
    info("w_damper", "J", 1.0),
    info("w_drag", "J", 1.0),
    info("w_ambient", "J", 1.0),
    info("mount_reading", "N", 10.0),
    info("mount_reading_rate", "N/s", 1e5),
    info("p_gg", "Pa", 1e5),
    info("t_gg", "K", 1e2),
    info("p_pl", "Pa", 1e5),
    info("t_pl", "K", 1e2),
];

/// Absolute tolerances: `atol_scale` times each state's typical magnitude, so one number sets
/// tolerances that span 1e-12 m to 1e-2 J consistently.
pub fn abs_tolerances(atol_scale: f64, n: usize) -> Vec<f64> {
    STATES.iter().take(n).map(|s| atol_scale * s.typical).collect()
}

/// The pressures and temperatures of the two gas volumes (`f64`, or a dual number that
/// carries their derivatives for the exact Jacobian).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Algebraic<D = f64> {
    pub p_gg_pa: D,
    pub t_gg_k: D,
    pub p_pl_pa: D,
    pub t_pl_k: D,
}

impl<D: Copy> Algebraic<D> {
    pub fn from_dae(y: &[D]) -> Self {
        Algebraic { p_gg_pa: y[P_GG], t_gg_k: y[T_GG], p_pl_pa: y[P_PL], t_pl_k: y[T_PL] }
    }
    pub fn write_dae(&self, y: &mut [D]) {
        y[P_GG] = self.p_gg_pa;
        y[T_GG] = self.t_gg_k;
        y[P_PL] = self.p_pl_pa;
        y[T_PL] = self.t_pl_k;
    }
}
