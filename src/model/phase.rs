//! The discrete phases of a firing and the events that switch them. Every phase change is a
//! root function with a direction, found by SUNDIALS' rootfinding; nothing in the residual
//! switches phase without one. Each event's name starts with the thesis' code where it has
//! one (eq 3.24-3.29).

use crate::physics::grain::GrainPhase;
use crate::physics::initiators::InitiatorPhase;
use crate::physics::mechanics::SlideState;
use crate::solver::RootDirection;

/// State of the burst disk and of the post-combustion chamber behind it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BurstDisk {
    Closed,
    /// Opened at `t_open_s`; the post-combustion volume joins the gas generator over tau_burst.
    Opening {
        t_open_s: f64,
    },
    Open,
}

/// Everything about a firing that changes only at events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    pub burst: BurstDisk,
    /// E2 has happened: piston and pack (with the lid) are two bodies.
    pub pins_broken: bool,
    /// Pack compression at E2, m (the piston travel then, eq 3.83).
    pub x_break_m: f64,
    /// Piston and pack touch (after E2): the pack spring and damper couple them.
    pub contact: bool,
    /// O-rings still in the bore (2, 1 after l2, 0 after l1).
    pub rings: u32,
    pub pack_in_tube: bool,
    /// E3 has happened: the plenum vents; the piston has left the tube (or is captured).
    pub venting: bool,
    /// The vent opening has reached the full bore (sabot leaves with the pack).
    pub vent_full: bool,
    pub vent_complete: bool,
    pub captured: bool,
    pub initiator: InitiatorPhase,
    pub grain: GrainPhase,
    /// The gas-generator temperature is at or above the propellant's ignition temperature.
    pub ignited: bool,
    /// The plenum is above ambient pressure (the pack-wall friction is active only then).
    pub plenum_above_ambient: bool,
    pub piston_slide: SlideState,
    pub pack_slide: SlideState,
    pub apex: bool,
    pub ground: bool,
    /// Ice holds the stack (effect `piston_breakaway`): its friction limit carries the
    /// break-away force until the stack first moves (docs/effects.md §1).
    pub iced: bool,
    /// The grain burns; false only before the ignition delay of the effect `ignition_delay`
    /// has passed (docs/effects.md §4).
    pub grain_lit: bool,
    /// Time of E1 while the orifice area still grows (effect `burst_disk_opening`,
    /// docs/effects.md §5), s; None when it is at its full size (or the disk is closed).
    pub orifice_opening_since_s: Option<f64>,
}

/// The events, in the order of their root-function slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    BurstDisk,
    BurstOpen,
    ShearPins,
    TopRingExit,
    BottomRingExit,
    PackOut,
    StrokeEnd,
    VentFullyOpen,
    VentComplete,
    InitiatorStart,
    InitiatorBurnout,
    WebBurnthrough,
    SmallSliversOut,
    GrainBurnout,
    IgnitionTemperature,
    /// Stick/slip of the piston (the stack before E2): while stuck, the break-away upwards;
    /// while sliding, the velocity reaching zero.
    PistonStartsUpOrStops,
    /// While stuck, the break-away downwards.
    PistonStartsDown,
    /// The same for the pack after E2.
    PackStartsUpOrStops,
    PackStartsDown,
    Contact,
    PlenumAmbient,
    Ground,
    /// The closed bomb's end: after grain burnout the gas generator has fallen to the tank
    /// pressure (within `numerics.E4_tol` of it), so the flow into the tank has stopped and the tank pressure no longer rises
    /// (it has passed its peak; from here the walls only cool the gas).
    TankSettled,
    /// The grain ignites after the ignition delay (effect `ignition_delay`).
    GrainIgnition,
    /// The orifice area has grown to its full size (effect `burst_disk_opening`).
    OrificeFullyOpen,
}

pub const EVENTS: [Event; 25] = [
    Event::BurstDisk,
    Event::BurstOpen,
    Event::ShearPins,
    Event::TopRingExit,
    Event::BottomRingExit,
    Event::PackOut,
    Event::StrokeEnd,
    Event::VentFullyOpen,
    Event::VentComplete,
    Event::InitiatorStart,
    Event::InitiatorBurnout,
    Event::WebBurnthrough,
    Event::SmallSliversOut,
    Event::GrainBurnout,
    Event::IgnitionTemperature,
    Event::PistonStartsUpOrStops,
    Event::PistonStartsDown,
    Event::PackStartsUpOrStops,
    Event::PackStartsDown,
    Event::Contact,
    Event::PlenumAmbient,
    Event::Ground,
    Event::TankSettled,
    Event::GrainIgnition,
    Event::OrificeFullyOpen,
];

pub const N_ROOTS: usize = EVENTS.len();

impl Event {
    /// Direction of the crossing that fires the event. Root functions are written so that
    /// the crossing the event waits for is always in this direction.
    pub fn direction(self) -> RootDirection {
        match self {
            Event::VentComplete | Event::Ground | Event::TankSettled => RootDirection::Falling,
            _ => RootDirection::Rising,
        }
    }
}

impl Phase {
    pub fn initial(closed_bomb: bool, initiator: InitiatorPhase) -> Self {
        Phase {
            burst: BurstDisk::Closed,
            pins_broken: false,
            x_break_m: 0.0,
            contact: !closed_bomb,
            rings: 2,
            pack_in_tube: true,
            venting: false,
            vent_full: false,
            vent_complete: false,
            captured: false,
            initiator,
            grain: GrainPhase::PreBurnthrough,
            ignited: false,
            plenum_above_ambient: false,
            piston_slide: SlideState::Stuck,
            pack_slide: SlideState::Stuck,
            apex: false,
            ground: false,
            iced: false,
            grain_lit: true,
            orifice_opening_since_s: None,
        }
    }

    /// Fraction of the full orifice area open at t: 1, or while the burst disk's petals open
    /// (effect `burst_disk_opening`) `(t - t_E1) / t_open`, unclamped like
    /// [`Phase::burst_fraction`] for the same reasons.
    pub fn orifice_fraction(&self, t_s: f64, t_open_s: f64) -> f64 {
        match self.orifice_opening_since_s {
            Some(t_e1_s) => (t_s - t_e1_s) / t_open_s,
            None => 1.0,
        }
    }

    /// Fraction of the post-combustion volume joined to the gas generator, and its rate, at t.
    pub fn burst_fraction(&self, t_s: f64, tau_s: f64) -> (f64, f64) {
        match self.burst {
            BurstDisk::Closed => (0.0, 0.0),
            // Not clamped at 1: a trial step past the "fully open" event (before it is located)
            // sees a fraction consistent with the merge rate, so no content is created. Nor at
            // 0: a run never evaluates the phase before E1 (it restarts at E1), and the forward
            // sensitivities difference the model in the time of E1, which needs the ramp's
            // continuation on both sides (docs/sensitivities.md §3).
            BurstDisk::Opening { t_open_s } => ((t_s - t_open_s) / tau_s, 1.0 / tau_s),
            BurstDisk::Open => (1.0, 0.0),
        }
    }

    /// True while the stack (before E2) or the piston is still in the bore and the plenum gas
    /// pushes it.
    pub fn piston_in_tube(&self) -> bool {
        !self.venting
    }
}
