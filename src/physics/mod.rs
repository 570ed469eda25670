//! Physical parts of the PDD model: pure functions of the state, SI units, no I/O, no global
//! state, no panics on physical input. Each law has one definition, in the module named after
//! its part; the model assembly (`crate::model::assembly`) calls it, and the unit tests here
//! test the definitions that run.
//!
//! One module per part (thesis chapter 2 physics, chapter 3 program equations; corrections of
//! `docs/model-parts.md` and `docs/model.md` §16):
//! - [`gas`]: Noble-Abel gas species and the 3-component mixture (air, propellant products,
//!   initiator products), the component indices, EOS and its residual, internal energy,
//!   enthalpy, mass fractions, initial fills (eq 2.57-2.70, 3.2, 3.3, 3.8, 3.9, 3.35-3.40).
//! - [`propellant`]: burn-rate law with temperature sensitivity and the Arrhenius ignition
//!   factor, gas generation rate (eq 2.33, 3.41, 3.59-3.61).
//! - [`grain`]: Stals 7-perforation grain: burning surface over the regression,
//!   pre-burnthrough, sliver and burnt-out phases (eq 2.9-2.32, 3.62-3.77).
//! - [`initiators`]: initiators as a mass + internal-energy source over their function time
//!   (and the thesis' legacy ad-hoc pressure of eq 3.30-3.34 for comparison).
//! - [`orifice`]: choked / unchoked compressible flow through orifices, either direction, with
//!   Noble-Abel upstream density (eq 2.71-2.74, 3.78-3.82); vent annulus and curtain areas.
//! - [`heat`]: convective and radiative wall heat flows, lumped walls and their wetted areas
//!   (eq 2.35-2.36, 3.44-3.49).
//! - [`mechanics`]: O-ring friction, pack spring / damper / wall friction, drag, gravity,
//!   pressure force, Coulomb stick / slip (eq 2.37-2.53, 2.83-2.98, 3.51-3.53, 3.83-3.89).
//! - [`scalar`]: the number type the laws are written in, `f64` or a dual number carrying
//!   exact derivatives (docs/model.md §18).

pub mod gas;
pub mod grain;
pub mod heat;
pub mod initiators;
pub mod mechanics;
pub mod orifice;
pub mod propellant;
pub mod scalar;
