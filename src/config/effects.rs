//! The library of candidate physical effects: what each effect of the `effects` group is, in
//! plain words, and where a fit of its parameters starts (docs/effects.md derives each one).
//!
//! The parameters themselves (path, unit, range) are lines of the schema table like every
//! other parameter; [`EFFECTS`] adds what a search for an unexplained disagreement needs: a
//! title and the effect's physical story and signature, which parameters a fit adjusts, the
//! value each starts at, and the test kinds the effect can act in. A test checks that the two
//! tables list the same parameters in the same order.

use super::device::TestKind;

/// One parameter of an effect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectParam {
    /// Dotted path, `effects.<name>.<parameter>`.
    pub path: &'static str,
    /// The value the effect is switched on with, in the parameter's SI unit. For a fitted
    /// parameter a small but clearly non-zero probe, strictly inside its range (a fit starts
    /// from it through a log transform); for a fixed one its physically typical value.
    pub start_si: f64,
    /// A fit adjusts it (else it stays at `start_si`).
    pub fitted: bool,
}

/// One candidate effect.
#[derive(Debug, Clone, Copy)]
pub struct EffectSpec {
    /// The group's name in `effects`, e.g. `seal_blowby`.
    pub name: &'static str,
    /// What it is, in plain words.
    pub title: &'static str,
    /// The physical story and the signature it leaves in the data, in one or two sentences.
    pub story: &'static str,
    pub parameters: &'static [EffectParam],
    /// A candidate explanation of a disagreement; false only for `pack_snag`, a disturbance
    /// the tests hide in synthetic data precisely because no candidate explains it.
    pub candidate: bool,
    /// The test kinds the effect can act in (mechanics effects have nothing to act on in a
    /// closed bomb).
    pub applies: fn(TestKind) -> bool,
}

fn any_kind(_: TestKind) -> bool {
    true
}

fn with_mechanics(kind: TestKind) -> bool {
    kind != TestKind::ClosedBomb
}

const fn fitted(path: &'static str, start_si: f64) -> EffectParam {
    EffectParam { path, start_si, fitted: true }
}

const fn fixed(path: &'static str, start_si: f64) -> EffectParam {
    EffectParam { path, start_si, fitted: false }
}

/// Every effect, in the schema's order.
pub static EFFECTS: &[EffectSpec] = &[
    EffectSpec {
        name: "piston_breakaway",
        title: "piston break-away: ice holds the stack until an extra force is overcome",
        story: "Ice between piston and bore (a cold test) holds the stack until the plenum force exceeds the friction limit plus the break-away force; the plenum pressure then rises higher before the stroke starts, and the first motion, the mount load and the pack velocity start later.",
        parameters: &[fitted("effects.piston_breakaway.F_breakaway", 50.0)],
        candidate: true,
        applies: with_mechanics,
    },
    EffectSpec {
        name: "seal_blowby",
        title: "seal blow-by: a leak from the plenum to ambient",
        story: "Gas leaks past the O-rings (or the tank's seals) to ambient through an orifice for the whole run; the plenum pressure peaks lower and decays faster than modelled, most visibly in the late plenum decay and in the closed bomb's falling tank pressure.",
        parameters: &[fitted("effects.seal_blowby.A_leak", 1e-7)],
        candidate: true,
        applies: any_kind,
    },
    EffectSpec {
        name: "gg_heat_loss",
        title: "gas-generator heat loss: extra convection that grows with pressure",
        story: "Turbulent convection in the gas generator grows with the gas density, h = hc_extra (p_gg/P_h)^n_p, so the hot, dense gas loses more heat than the constant coefficient gives; p_gg peaks lower and decays faster after burnout (thesis 3.5.2), and the plenum follows.",
        parameters: &[
            fitted("effects.gg_heat_loss.hc_extra", 1000.0),
            fixed("effects.gg_heat_loss.P_h", 10e6),
            fixed("effects.gg_heat_loss.n_p", 0.8),
        ],
        candidate: true,
        applies: any_kind,
    },
    EffectSpec {
        name: "ignition_delay",
        title: "ignition delay: the grain starts to burn only a while after the initiators",
        story: "The propellant ignites only t_ign after the initiator output starts, so the initiator gas alone fills the gas generator for longer; the p_gg rise to the burst pressure is lengthened relative to the propellant's, which a shift of the trigger offset cannot reproduce.",
        parameters: &[fitted("effects.ignition_delay.t_ign", 1e-4)],
        candidate: true,
        applies: any_kind,
    },
    EffectSpec {
        name: "burst_disk_opening",
        title: "burst-disk opening: the orifice area grows over a time after E1",
        story: "The burst disk's petals open over t_open after E1, so the orifice area grows from 0 to full; p_gg overshoots after E1 and the plenum pressure rises more slowly at first.",
        parameters: &[fitted("effects.burst_disk_opening.t_open", 1e-5)],
        candidate: true,
        applies: any_kind,
    },
    EffectSpec {
        name: "mount_compliance",
        title: "mount compliance: the mortar on its load cell rings as a spring-damper",
        story: "The mortar sits on the load cell through a spring and damper, so the measured load is the mount load filtered by a second-order system; it rings at f_mount after every step in the load (E2, the vent) and lags the pressures, while the pressures themselves are unchanged.",
        parameters: &[
            fitted("effects.mount_compliance.f_mount", 2000.0),
            fitted("effects.mount_compliance.zeta_mount", 0.5),
        ],
        candidate: true,
        applies: with_mechanics,
    },
    EffectSpec {
        name: "pack_stiffness",
        title: "pack stiffness: the pack spring in the firing is stiffer or softer than on the bench",
        story: "Packing density and cold fabric make the pack spring a factor stiffer (or softer) than its bench law; the shear pins break at a smaller piston travel, so E2 and its step in the mount load come earlier and the plenum peak moves with them.",
        parameters: &[fitted("effects.pack_stiffness.stiffness_factor", 1.05)],
        candidate: true,
        applies: with_mechanics,
    },
    EffectSpec {
        name: "condensed_phase",
        title: "condensed phase: part of the burnt propellant stays condensed and does not join the gas",
        story: "A mass fraction of the products stays condensed (slag, particles) and takes its share of the products' energy with it out of the gas; every pressure scales down by about that fraction, the closed-bomb peak most cleanly.",
        parameters: &[fitted("effects.condensed_phase.x_condensed", 0.02)],
        candidate: true,
        applies: any_kind,
    },
    EffectSpec {
        name: "pack_snag",
        title: "pack snag: a local extra friction on the pack (a test disturbance, not a candidate)",
        story: "An extra Coulomb friction on the pack while its displacement lies between x_start and x_end, with a smooth sin^2 profile; it exists so that tests can hide a disturbance the library cannot explain, and is never proposed as an explanation.",
        parameters: &[
            fixed("effects.pack_snag.F_snag", 200.0),
            fixed("effects.pack_snag.x_start", 0.05),
            fixed("effects.pack_snag.x_end", 0.1),
        ],
        candidate: false,
        applies: with_mechanics,
    },
];

/// The effect named `name` (its group's name in `effects`).
pub fn effect_spec(name: &str) -> Option<&'static EffectSpec> {
    EFFECTS.iter().find(|e| e.name == name)
}
