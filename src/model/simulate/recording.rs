//! Curves of a run: the channels every archive carries, recorded at the points asked for.

use super::super::assembly::Evaluation;
use super::super::state::*;

/// Most points of the output grid through the interior ballistics, and of the flight grid
/// after E4 (each point holds every channel: about 300 bytes).
pub const MAX_GRID_POINTS: usize = 2_000_000;

/// A recorded channel: name, unit, description, and the archive group it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub description: &'static str,
    pub group: &'static str,
}

// One line per channel: the table and the code that fills it cannot disagree.
macro_rules! channels {
    ($( $name:literal, $unit:literal, $group:literal, $desc:literal, |$ev:ident, $y:ident| $value:expr; )*) => {
        /// Every recorded channel.
        pub const CHANNELS: &[ChannelSpec] = &[$(ChannelSpec { name: $name, unit: $unit, description: $desc, group: $group }),*];
        fn push_channels(columns: &mut [Vec<f64>], ev: &Evaluation, y: &[f64]) {
            let mut k = 0;
            $({
                let $ev = ev;
                let $y = y;
                let _ = (&$ev, &$y);
                columns[k].push($value);
                k += 1;
            })*
            debug_assert_eq!(k, columns.len());
        }
    };
}

channels! {
    "p_gg", "Pa", "timeseries", "gas-generator pressure (Noble-Abel)", |e, y| e.p_gg_pa;
    "p_pl", "Pa", "timeseries", "plenum (or closed-bomb tank) pressure", |e, y| e.p_pl_pa;
    "t_gg", "K", "timeseries", "gas-generator gas temperature", |e, y| e.t_gg_k;
    "t_pl", "K", "timeseries", "plenum gas temperature", |e, y| e.t_pl_k;
    "t_wall_gg", "K", "timeseries", "lumped gas-generator wall temperature", |e, y| e.t_wall_gg_k;
    "t_wall_pl", "K", "timeseries", "lumped plenum wall temperature", |e, y| e.t_wall_pl_k;
    "rho_gg", "kg/m3", "timeseries", "gas-generator gas density", |e, y| e.m_gg_kg / e.v_gg_m3;
    "rho_pl", "kg/m3", "timeseries", "plenum gas density", |e, y| e.m_pl_kg / e.v_pl_m3;
    "m_gas_gg", "kg", "timeseries", "gas mass in the gas generator", |e, y| e.m_gg_kg;
    "m_gas_pl", "kg", "timeseries", "gas mass in the plenum", |e, y| e.m_pl_kg;
    "x_piston", "m", "timeseries", "piston displacement from its initial position", |e, y| y[X_PISTON];
    "x_pack", "m", "timeseries", "pack displacement from its initial position", |e, y| y[X_PACK];
    "v_piston", "m/s", "timeseries", "piston velocity", |e, y| y[V_PISTON];
    "v_pack", "m/s", "timeseries", "pack velocity", |e, y| y[V_PACK];
    "compression", "m", "timeseries", "pack compression", |e, y| e.compression_m;
    "reaction_force", "N", "timeseries", "force on the mortar mount, kinematic form: sum of m a of the ejected bodies", |e, y| e.reaction_force_n;
    "reaction_force_pressure", "N", "timeseries", "force on the mortar mount, pressure form: (p_pl - p_env) A_bore less wall friction and pin load", |e, y| e.reaction_force_pressure_n;
    "mount_load", "N", "timeseries", "load on the mount as a load cell tared at rest reads it: the pressure form less the weight at rest (with the effect mount_compliance, the reading of the load cell carrying the mortar through a spring-damper)", |e, y| e.mount_load_n;
    "web_regressed", "m", "timeseries", "distance each grain surface has regressed", |e, y| y[WEB];
    "propellant_mass", "kg", "timeseries", "unburnt propellant", |e, y| y[M_PROP];
    "force_gas", "N", "derived", "(p_pl - p_env) A_bore on the piston", |e, y| e.force_gas_n;
    "force_spring", "N", "derived", "pack spring force C exp(k x) (eq 2.85)", |e, y| e.force_spring_n;
    "force_damper", "N", "derived", "pack damper force c dx/dt (eq 2.86)", |e, y| e.force_damper_n;
    "friction_seals", "N", "derived", "O-ring friction on the piston (signed, along the axis)", |e, y| e.friction_seals_n;
    "friction_pack", "N", "derived", "pack-wall friction (signed, along the axis)", |e, y| e.friction_pack_n;
    "gravity_piston", "N", "derived", "weight along the axis of the piston (of the stack before E2)", |e, y| e.gravity_piston_n;
    "gravity_pack", "N", "derived", "weight along the axis of the pack and lid after E2", |e, y| e.gravity_pack_n;
    "drag_lid", "N", "derived", "aerodynamic drag of the lid (ambient density)", |e, y| e.drag_lid_n;
    "drag_piston", "N", "derived", "aerodynamic drag of the piston flying free of the tube and the pack", |e, y| e.drag_piston_n;
    "heat_gg", "W", "derived", "heat flow from the gas to the gas-generator walls", |e, y| e.heat_gg_w;
    "heat_pl", "W", "derived", "heat flow from the gas to the plenum walls", |e, y| e.heat_pl_w;
    "mdot_propellant", "kg/s", "derived", "propellant burning rate", |e, y| e.mdot_propellant_kg_s;
    "mdot_initiators", "kg/s", "derived", "initiator gas release rate", |e, y| e.mdot_initiators_kg_s;
    "mdot_orifices", "kg/s", "derived", "flow through the orifices, gas generator to plenum", |e, y| e.mdot_orifices_kg_s;
    "mdot_vent", "kg/s", "derived", "flow through the vent, plenum to surroundings", |e, y| e.mdot_vent_kg_s;
    "burning_surface", "m2", "derived", "total burning surface of the charge", |e, y| e.burning_surface_m2;
}

/// Curves at a set of times: `columns[k]` is channel `CHANNELS[k]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    pub time_s: Vec<f64>,
    pub columns: Vec<Vec<f64>>,
}

impl Recording {
    pub(super) fn new() -> Self {
        Recording { time_s: Vec::new(), columns: vec![Vec::new(); CHANNELS.len()] }
    }
    pub(super) fn push(&mut self, t: f64, ev: &Evaluation, y: &[f64]) {
        self.time_s.push(t);
        push_channels(&mut self.columns, ev, y);
    }
    /// The column of a channel by name.
    pub fn channel(&self, name: &str) -> Option<&[f64]> {
        CHANNELS.iter().position(|c| c.name == name).map(|k| self.columns[k].as_slice())
    }
    /// Number of recorded points.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// The phase and the full state (differential and algebraic) at one solver step.
#[derive(Debug, Clone, PartialEq)]
pub struct TracePoint {
    pub time_s: f64,
    pub phase: super::super::phase::Phase,
    pub state: Vec<f64>,
}

/// Default spacing of the output grid in the pack's flight (after E4), s: 4 cm of travel at
/// 43 m/s, and 10 s of flight in 10,000 points (3 MB) instead of a million.
pub const DT_FLIGHT_DEFAULT_S: f64 = 1e-3;

/// What a run records: an output grid from the dense output (one interpolation per point) and
/// every solver step. The grid is uniform at `dt_s` from t = 0 to E4 (the interior
/// ballistics), then at the flight spacing on the multiples of `dt_flight_s` after the last
/// fine point.
#[derive(Debug)]
pub(super) struct Recorder {
    pub(super) grid: Recording,
    pub(super) steps: Recording,
    /// Every step's phase and full state, when asked for (verification and benchmarks).
    pub(super) trace: Option<Vec<TracePoint>>,
    /// The spacing in use.
    pub(super) dt_s: f64,
    dt_flight_s: f64,
    t_end_s: f64,
    in_flight: bool,
    /// The next grid time is `next_index * dt_s`, up to `last_index`.
    next_index: usize,
    last_index: usize,
    /// Record at these times instead of the uniform grids (sorted, not decreasing): the
    /// sample times of a measured firing, so that a comparison needs no interpolation of
    /// the model.
    sample_times_s: Option<Vec<f64>>,
}

impl Recorder {
    pub(super) fn new(dt_s: f64, dt_flight_s: f64, t_end_s: f64) -> Self {
        Recorder {
            grid: Recording::new(),
            steps: Recording::new(),
            trace: None,
            dt_s,
            dt_flight_s,
            t_end_s,
            in_flight: false,
            next_index: 0,
            last_index: (t_end_s / dt_s).floor() as usize,
            sample_times_s: None,
        }
    }

    /// A recorder at the given times (sorted, not decreasing) only; times after the end of the
    /// run are not recorded.
    pub(super) fn at_times(times_s: Vec<f64>, t_end_s: f64) -> Self {
        let mut rec = Recorder::new(t_end_s, t_end_s, t_end_s);
        rec.sample_times_s = Some(times_s);
        rec
    }

    /// The next grid time not later than `t`, if any.
    pub(super) fn next_time_until(&self, t: f64) -> Option<f64> {
        if let Some(times) = &self.sample_times_s {
            return times.get(self.next_index).copied().filter(|&tg| tg <= t);
        }
        let tg = self.next_index as f64 * self.dt_s;
        (self.next_index <= self.last_index && tg <= t).then_some(tg)
    }

    /// Whether every solver step is recorded too (not for given times, whose caller wants
    /// those alone).
    pub(super) fn keeps_steps(&self) -> bool {
        self.sample_times_s.is_none()
    }

    /// True once the flight spacing is in use, or when the times were given (their number
    /// is known before the run).
    pub(super) fn in_flight(&self) -> bool {
        self.in_flight || self.sample_times_s.is_some()
    }

    /// The grid point at the time `next_time_until` gave has been recorded.
    pub(super) fn advance(&mut self) {
        self.next_index += 1;
    }

    /// From now on the flight spacing (once; later calls change nothing).
    pub(super) fn start_flight(&mut self) {
        if self.in_flight || self.sample_times_s.is_some() {
            return;
        }
        self.in_flight = true;
        self.dt_s = self.dt_flight_s;
        self.next_index = match self.grid.time_s.last() {
            Some(&t_last) => (t_last / self.dt_s).floor() as usize + 1,
            None => 0,
        };
        self.last_index = (self.t_end_s / self.dt_s).floor() as usize;
    }
}
