//! Root functions of the events and what each event changes. A root function is active only
//! in the phases where its event can happen ([`can_happen`]); inactive ones return a constant
//! so SUNDIALS never sees them cross, and the event loop gives its integrator only the active
//! ones ([`ActiveEvents`]). Each is written so that the awaited crossing has the slot's
//! direction.

use crate::physics::gas::Component;
use crate::physics::grain::GrainPhase;
use crate::physics::initiators::InitiatorPhase;
use crate::physics::mechanics::{breakaway_down_margin_n, breakaway_up_margin_n, state_after_stop, SlideState};

use super::assembly::Evaluation;
use super::params::ModelParams;
use super::phase::{BurstDisk, Event, Phase, EVENTS, N_ROOTS};
use super::state::*;

const INACTIVE: f64 = 1.0;

/// Values of all root functions at (t, x) with the evaluation `ev` in phase `ph`.
pub fn root_values(params: &ModelParams, ph: &Phase, t: f64, x: &[f64], ev: &Evaluation) -> [f64; N_ROOTS] {
    let mut g = [INACTIVE; N_ROOTS];
    ActiveEvents::every().values_into(params, ph, t, x, ev, &mut g);
    g
}

/// The events that can happen in a phase: those whose root function is not the constant
/// inactive value for every state of the phase ([`can_happen`]), in the order of [`EVENTS`]. An
/// integrator needs only their root functions: the others never change sign, and SUNDIALS'
/// root finding looks only at a root function that changes sign, so leaving them out changes
/// no result, and saves the solver their checks at every step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActiveEvents {
    slots: [u8; N_ROOTS],
    len: usize,
}

impl ActiveEvents {
    pub fn new(params: &ModelParams, ph: &Phase) -> Self {
        let mut active = ActiveEvents { slots: [0; N_ROOTS], len: 0 };
        for (slot, event) in EVENTS.iter().enumerate() {
            if can_happen(params, ph, *event) {
                active.slots[active.len] = slot as u8;
                active.len += 1;
            }
        }
        active
    }

    /// Every event, whether it can happen or not.
    pub fn every() -> Self {
        let mut every = ActiveEvents { slots: [0; N_ROOTS], len: N_ROOTS };
        for (slot, s) in every.slots.iter_mut().enumerate() {
            *s = slot as u8;
        }
        every
    }

    /// The event of the integrator's root function `i`.
    pub fn event(&self, i: usize) -> Event {
        EVENTS[self.slots[i] as usize]
    }

    pub fn events(&self) -> impl Iterator<Item = Event> + '_ {
        self.slots[..self.len].iter().map(|&slot| EVENTS[slot as usize])
    }

    /// The root functions of these events at (t, x) into `g` (one per event, in order), with
    /// the value [`root_values`] gives each.
    pub fn values_into(&self, params: &ModelParams, ph: &Phase, t: f64, x: &[f64], ev: &Evaluation, g: &mut [f64]) {
        for (gi, event) in g.iter_mut().zip(self.events()) {
            *gi = root(params, ph, event, t, x, ev).unwrap_or(INACTIVE);
        }
    }
}

/// Whether `event` can happen in phase `ph`: where it cannot, its root function is inactive
/// whatever the state ([`root`] returns None).
pub fn can_happen(params: &ModelParams, ph: &Phase, event: Event) -> bool {
    let dev = &params.device;
    let mech = !params.closed_bomb;
    match event {
        Event::BurstDisk => ph.burst == BurstDisk::Closed,
        Event::BurstOpen => matches!(ph.burst, BurstDisk::Opening { .. }),
        Event::ShearPins => mech && !ph.pins_broken,
        Event::TopRingExit => mech && ph.rings == 2 && !ph.captured,
        Event::BottomRingExit => mech && ph.rings == 1 && !ph.captured,
        Event::PackOut => mech && ph.pack_in_tube,
        Event::StrokeEnd => mech && !ph.venting,
        Event::VentFullyOpen => ph.venting && !ph.vent_full && !ph.captured,
        Event::VentComplete => ph.venting && !ph.vent_complete,
        Event::InitiatorStart => ph.initiator == InitiatorPhase::Waiting,
        Event::InitiatorBurnout => ph.initiator == InitiatorPhase::Burning,
        Event::WebBurnthrough => ph.grain == GrainPhase::PreBurnthrough,
        Event::SmallSliversOut => ph.grain == GrainPhase::Slivers,
        Event::GrainBurnout => ph.grain == GrainPhase::LastSlivers,
        Event::IgnitionTemperature => true,
        // A stuck body may start up (or down: on its base the state decides, see `slide_root`),
        // a sliding one may stop.
        Event::PistonStartsUpOrStops => mech && !ph.captured,
        Event::PistonStartsDown => mech && !ph.captured && ph.piston_slide == SlideState::Stuck,
        Event::PackStartsUpOrStops => mech && ph.pins_broken,
        Event::PackStartsDown => mech && ph.pins_broken && ph.pack_slide == SlideState::Stuck,
        Event::Contact => mech && ph.pins_broken,
        Event::PlenumAmbient => mech && ph.pack_in_tube,
        Event::Ground => mech && dev.test.ground && ph.apex && !ph.ground,
        Event::TankSettled => params.closed_bomb && ph.grain == GrainPhase::BurntOut && ph.burst != BurstDisk::Closed,
        Event::GrainIgnition => !ph.grain_lit && params.t_grain_ignition_s.is_some(),
        Event::OrificeFullyOpen => ph.orifice_opening_since_s.is_some() && dev.effects.burst_disk_opening.is_some(),
    }
}

/// The root function of one event, or None when it is inactive in this phase ([`can_happen`]),
/// or, for a body stuck on its base, while it cannot start down.
pub fn root(params: &ModelParams, ph: &Phase, event: Event, t: f64, x: &[f64], ev: &Evaluation) -> Option<f64> {
    if !can_happen(params, ph, event) {
        return None;
    }
    let dev = &params.device;
    let p_env = dev.environment.operation.pressure_pa;
    let boundaries = params.grain.phase_boundaries_m();
    let scale_f = 1e3;
    let toggle = |active: bool, d: f64| if active { -d } else { d };
    match event {
        // E1 (eq 3.24): pressure difference across the burst disk reaches P_burst.
        Event::BurstDisk => Some(
            (ev.p_gg_pa - ev.p_pl_pa - dev.gas_generator.chamber.p_burst_pa) / dev.gas_generator.chamber.p_burst_pa,
        ),
        Event::BurstOpen => match ph.burst {
            BurstDisk::Opening { t_open_s } => Some(t - t_open_s - dev.gas_generator.chamber.burst_open_time_s),
            _ => None,
        },
        // E2 (eq 3.25): the pack spring force reaches N F_pin - F_preload.
        Event::ShearPins => {
            Some((params.spring.force_n(x[X_PISTON]) - params.pin_break_force_n) / params.pin_break_force_n)
        }
        Event::TopRingExit => Some(x[X_PISTON] - dev.mortar.seals.top_exit_m),
        Event::BottomRingExit => Some(x[X_PISTON] - dev.mortar.seals.bottom_exit_m),
        Event::PackOut => Some(x[X_PACK] - dev.mortar.pack.length_m),
        // E3 (eq 3.26): the piston skirt reaches the end of the stroke.
        Event::StrokeEnd => Some(x[X_PISTON] - params.x_stroke_end_m),
        Event::VentFullyOpen => {
            Some((ev.vent_area_eff_m2 - params.vent_bore_area_eff_m2) / params.vent_bore_area_eff_m2)
        }
        // E4 (eq 3.27, with a small tolerance since it is approached asymptotically).
        Event::VentComplete => Some((ev.p_pl_pa - params.p_vent_complete_pa) / p_env),
        Event::InitiatorStart => Some(t - params.initiators.t_start_s()),
        Event::InitiatorBurnout => Some(t - params.initiators.t_end_s()),
        Event::WebBurnthrough => Some((x[WEB] - boundaries[0]) / boundaries[2]),
        Event::SmallSliversOut => Some((x[WEB] - boundaries[1]) / boundaries[2]),
        Event::GrainBurnout => Some((x[WEB] - boundaries[2]) / boundaries[2]),
        Event::IgnitionTemperature => Some(toggle(ph.ignited, params.burn_law.ignition_root(ev.t_gg_k))),
        Event::PistonStartsUpOrStops | Event::PistonStartsDown => {
            let on_base = !ph.pins_broken && x[X_PISTON] <= 0.0;
            slide_root(
                ph.piston_slide,
                event == Event::PistonStartsUpOrStops,
                x[V_PISTON],
                ev.drive_piston_n,
                ev.friction_limit_piston_n,
                on_base,
                scale_f,
            )
        }
        Event::PackStartsUpOrStops | Event::PackStartsDown => slide_root(
            ph.pack_slide,
            event == Event::PackStartsUpOrStops,
            x[V_PACK],
            ev.drive_pack_n,
            ev.friction_limit_pack_n,
            false,
            scale_f,
        ),
        Event::Contact => Some(toggle(ph.contact, ev.compression_m)),
        Event::PlenumAmbient => Some(toggle(ph.plenum_above_ambient, (ev.p_pl_pa - p_env) / p_env)),
        // E6 (eq 3.29 with ground at the start level): the pack falls back to the ground.
        Event::Ground => Some(x[X_PACK]),
        // The closed bomb's end: after burnout the gas generator falls to the tank pressure,
        // which it approaches only asymptotically once the walls are as hot as the gas: within
        // `numerics.E4_tol` of it, as E4 takes the plenum within that of ambient.
        Event::TankSettled => Some((ev.p_gg_pa - ev.p_pl_pa) / ev.p_pl_pa - dev.numerics.e4_tol),
        // The ignition delay has passed (docs/effects.md §4).
        Event::GrainIgnition => params.t_grain_ignition_s.map(|t_ign_s| t - t_ign_s),
        // The orifice area has grown to full (docs/effects.md §5).
        Event::OrificeFullyOpen => match (ph.orifice_opening_since_s, &dev.effects.burst_disk_opening) {
            (Some(t_e1_s), Some(e)) => Some(t - t_e1_s - e.t_open_s),
            _ => None,
        },
    }
}

fn slide_root(state: SlideState, a: bool, v: f64, drive: f64, limit: f64, on_base: bool, scale: f64) -> Option<f64> {
    match (state, a) {
        (SlideState::Stuck, true) => Some(breakaway_up_margin_n(drive, limit) / scale),
        (SlideState::Stuck, false) => (!on_base).then(|| breakaway_down_margin_n(drive, limit) / scale),
        (SlideState::SlidingPositive, true) => Some(-v),
        (SlideState::SlidingNegative, true) => Some(v),
        _ => None,
    }
}

/// A body whose stick/slip state changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// Piston, pack and lid as one body before E2.
    Stack,
    Piston,
    Pack,
}

impl Body {
    pub fn name(self) -> &'static str {
        match self {
            Body::Stack => "stack",
            Body::Piston => "piston",
            Body::Pack => "pack",
        }
    }
}

/// How a body's stick/slip state changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlideChange {
    StartsMoving,
    StartsMovingBack,
    Stops,
    Reverses,
}

/// What happened at an event, as the outputs report it. The root slot ([`Event`]) says which
/// threshold was crossed; the kind adds which way a toggle went (ignition temperature, contact,
/// plenum pressure) and which body a stick/slip change concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// E1 (eq 3.24).
    BurstDisk,
    BurstOpen,
    /// E2 (eq 3.25).
    ShearPins,
    TopRingExit,
    BottomRingExit,
    PackOut,
    /// E3 (eq 3.26).
    StrokeEnd,
    VentFullyOpen,
    /// E4 (eq 3.27).
    VentComplete,
    InitiatorStart,
    InitiatorBurnout,
    WebBurnthrough,
    SmallSliversOut,
    GrainBurnout,
    IgnitionTemperature {
        above: bool,
    },
    Slide {
        body: Body,
        change: SlideChange,
    },
    /// E5: the pack's apex in flight (the thesis' eq 3.28 is a maximum piston distance;
    /// docs/model.md, events).
    MaximumDistance,
    Contact {
        touching: bool,
    },
    PlenumAmbient {
        above: bool,
    },
    /// E6 (eq 3.29 with the ground at the start level).
    Ground,
    /// The closed bomb's end (no thesis code).
    TankSettled,
    /// The grain ignites after the ignition delay (effect `ignition_delay`).
    GrainIgnition,
    /// The orifice area has grown to full (effect `burst_disk_opening`).
    OrificeFullyOpen,
}

impl EventKind {
    /// The kind of the event `event` that took the phase from `before` to `after`.
    pub fn of(event: Event, before: &Phase, after: &Phase) -> Self {
        match event {
            Event::BurstDisk => EventKind::BurstDisk,
            Event::BurstOpen => EventKind::BurstOpen,
            Event::ShearPins => EventKind::ShearPins,
            Event::TopRingExit => EventKind::TopRingExit,
            Event::BottomRingExit => EventKind::BottomRingExit,
            Event::PackOut => EventKind::PackOut,
            Event::StrokeEnd => EventKind::StrokeEnd,
            Event::VentFullyOpen => EventKind::VentFullyOpen,
            Event::VentComplete => EventKind::VentComplete,
            Event::InitiatorStart => EventKind::InitiatorStart,
            Event::InitiatorBurnout => EventKind::InitiatorBurnout,
            Event::WebBurnthrough => EventKind::WebBurnthrough,
            Event::SmallSliversOut => EventKind::SmallSliversOut,
            Event::GrainBurnout => EventKind::GrainBurnout,
            Event::IgnitionTemperature => EventKind::IgnitionTemperature { above: after.ignited },
            Event::PistonStartsUpOrStops | Event::PistonStartsDown => {
                let body = if before.pins_broken { Body::Piston } else { Body::Stack };
                EventKind::Slide { body, change: slide_change(before.piston_slide, after.piston_slide) }
            }
            Event::PackStartsUpOrStops | Event::PackStartsDown => {
                if !before.apex && after.apex {
                    EventKind::MaximumDistance
                } else {
                    EventKind::Slide { body: Body::Pack, change: slide_change(before.pack_slide, after.pack_slide) }
                }
            }
            Event::Contact => EventKind::Contact { touching: after.contact },
            Event::PlenumAmbient => EventKind::PlenumAmbient { above: after.plenum_above_ambient },
            Event::Ground => EventKind::Ground,
            Event::TankSettled => EventKind::TankSettled,
            Event::GrainIgnition => EventKind::GrainIgnition,
            Event::OrificeFullyOpen => EventKind::OrificeFullyOpen,
        }
    }

    /// The thesis' code of the event (1 for E1, ...), where it has one.
    pub fn thesis_code(self) -> Option<u8> {
        match self {
            EventKind::BurstDisk => Some(1),
            EventKind::ShearPins => Some(2),
            EventKind::StrokeEnd => Some(3),
            EventKind::VentComplete => Some(4),
            EventKind::MaximumDistance => Some(5),
            EventKind::Ground => Some(6),
            _ => None,
        }
    }

    /// The name the outputs give the event, the thesis' code first where it has one.
    pub fn name(self) -> String {
        let fixed = match self {
            EventKind::BurstDisk => "E1 burst disk",
            EventKind::BurstOpen => "burst disk fully open",
            EventKind::ShearPins => "E2 shear pins",
            EventKind::TopRingExit => "top O-ring leaves the bore (l2)",
            EventKind::BottomRingExit => "bottom O-ring leaves the bore (l1)",
            EventKind::PackOut => "pack out of the tube",
            EventKind::StrokeEnd => "E3 stroke end, vent start",
            EventKind::VentFullyOpen => "vent open to the full bore",
            EventKind::VentComplete => "E4 vent complete",
            EventKind::InitiatorStart => "initiators start",
            EventKind::InitiatorBurnout => "initiator burnout",
            EventKind::WebBurnthrough => "web burnthrough",
            EventKind::SmallSliversOut => "small slivers burnt out",
            EventKind::GrainBurnout => "grain burnout",
            EventKind::IgnitionTemperature { above: true } => "gas above propellant ignition temperature",
            EventKind::IgnitionTemperature { above: false } => "gas below propellant ignition temperature",
            EventKind::MaximumDistance => "E5 maximum distance",
            EventKind::Contact { touching: true } => "pack strikes the piston",
            EventKind::Contact { touching: false } => "pack separates from the piston",
            EventKind::PlenumAmbient { above: true } => "plenum above ambient",
            EventKind::PlenumAmbient { above: false } => "plenum below ambient",
            EventKind::Ground => "E6 ground",
            EventKind::TankSettled => "tank settled (GG down to tank pressure)",
            EventKind::GrainIgnition => "grain ignites (ignition delay passed)",
            EventKind::OrificeFullyOpen => "orifices fully open (burst-disk petals)",
            EventKind::Slide { body, change } => {
                let verb = match change {
                    SlideChange::StartsMoving => "starts moving",
                    SlideChange::StartsMovingBack => "starts moving back",
                    SlideChange::Stops => "stops",
                    SlideChange::Reverses => "reverses",
                };
                return format!("{} {verb}", body.name());
            }
        };
        fixed.to_string()
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

fn slide_change(before: SlideState, after: SlideState) -> SlideChange {
    match (before, after) {
        (SlideState::Stuck, SlideState::SlidingPositive) => SlideChange::StartsMoving,
        (SlideState::Stuck, SlideState::SlidingNegative) => SlideChange::StartsMovingBack,
        (_, SlideState::Stuck) => SlideChange::Stops,
        _ => SlideChange::Reverses,
    }
}

/// Applies an event: changes the phase and, where the event is an impact or a stop, the
/// state. Returns true when the run ends here.
pub fn apply(params: &ModelParams, ph: &mut Phase, event: Event, t: f64, x: &mut [f64], ev: &Evaluation) -> bool {
    let dev = &params.device;
    match event {
        Event::BurstDisk => {
            ph.burst = BurstDisk::Opening { t_open_s: t };
            if dev.effects.burst_disk_opening.is_some() {
                ph.orifice_opening_since_s = Some(t);
            }
        }
        Event::BurstOpen => ph.burst = BurstDisk::Open,
        Event::ShearPins => {
            ph.pins_broken = true;
            ph.x_break_m = x[X_PISTON];
            ph.contact = true;
            ph.pack_slide = ph.piston_slide;
        }
        Event::TopRingExit => ph.rings = 1,
        Event::BottomRingExit => ph.rings = 0,
        Event::PackOut => ph.pack_in_tube = false,
        Event::StrokeEnd => {
            ph.venting = true;
            if dev.model.piston_capture {
                ph.captured = true;
                // The sabot stops on the end of the stroke: its kinetic energy goes into the
                // impact, booked with the dissipated work.
                x[W_FRICTION] += 0.5 * dev.mortar.piston.mass_kg * x[V_PISTON] * x[V_PISTON];
                x[V_PISTON] = 0.0;
                ph.piston_slide = SlideState::Stuck;
            }
        }
        Event::VentFullyOpen => ph.vent_full = true,
        Event::VentComplete => ph.vent_complete = true,
        Event::InitiatorStart => ph.initiator = InitiatorPhase::Burning,
        Event::InitiatorBurnout => ph.initiator = InitiatorPhase::Done,
        Event::WebBurnthrough => ph.grain = GrainPhase::Slivers,
        Event::SmallSliversOut => ph.grain = GrainPhase::LastSlivers,
        Event::GrainBurnout => {
            ph.grain = GrainPhase::BurntOut;
            // The web and the unburnt mass are separate states; their link m_p = rho n V(e) is a
            // nonlinear invariant the integrator keeps only to its global error, largest here
            // where S falls like sqrt(e_out - e). At burnout V = 0: project onto the invariant
            // by burning what is left into products, which conserves mass and energy exactly.
            let left = x[M_PROP];
            x[M_PROP] = 0.0;
            // Only the gas fraction joins the gas (effect `condensed_phase`; 1 without it).
            let gas = left * params.gas_yield;
            x[M_GG[Component::Products.index()]] += gas;
            x[U_GG] += gas * params.e_products_j_kg;
        }
        Event::IgnitionTemperature => ph.ignited = !ph.ignited,
        Event::PistonStartsUpOrStops | Event::PistonStartsDown => {
            let on_base = !ph.pins_broken && x[X_PISTON] <= 0.0;
            ph.piston_slide = match ph.piston_slide {
                SlideState::Stuck => {
                    // The first motion breaks the ice for good (docs/effects.md §1).
                    ph.iced = false;
                    if event == Event::PistonStartsUpOrStops {
                        SlideState::SlidingPositive
                    } else {
                        SlideState::SlidingNegative
                    }
                }
                _ => {
                    x[V_PISTON] = 0.0;
                    if !ph.pins_broken {
                        x[V_PACK] = 0.0;
                    }
                    state_after_stop(ev.drive_piston_n, ev.friction_limit_piston_n, on_base)
                }
            };
            if !ph.pins_broken {
                ph.pack_slide = ph.piston_slide;
            }
        }
        Event::PackStartsUpOrStops | Event::PackStartsDown => {
            ph.pack_slide = match ph.pack_slide {
                SlideState::Stuck => {
                    if event == Event::PackStartsUpOrStops {
                        SlideState::SlidingPositive
                    } else {
                        SlideState::SlidingNegative
                    }
                }
                before => {
                    x[V_PACK] = 0.0;
                    if before == SlideState::SlidingPositive && !ph.pack_in_tube {
                        ph.apex = true;
                    }
                    state_after_stop(ev.drive_pack_n, ev.friction_limit_pack_n, false)
                }
            }
        }
        Event::Contact => ph.contact = !ph.contact,
        Event::PlenumAmbient => ph.plenum_above_ambient = !ph.plenum_above_ambient,
        Event::Ground => {
            ph.ground = true;
            return true;
        }
        Event::TankSettled => return true,
        Event::GrainIgnition => ph.grain_lit = true,
        Event::OrificeFullyOpen => ph.orifice_opening_since_s = None,
    }
    false
}
