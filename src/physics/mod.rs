//! Physical parts of the PDD model: pure functions of the state, SI units, no I/O, no global
//! state, no panics on physical input.
//!
//! One module per part (thesis chapter 2 physics, chapter 3 program equations; corrections of
//! `docs/model-parts.md`):
//! - [`gas`]: Noble-Abel gas species and the 3-component mixture (air, propellant products,
//!   initiator products): EOS, internal energy, enthalpy, speed of sound (eq 2.58-2.70, 3.2, 3.3,
//!   3.8, 3.9).
//! - [`propellant`]: burn-rate law with temperature sensitivity and the Arrhenius ignition
//!   factor (eq 2.33, 3.59-3.61).
//! - [`grain`]: Stals 7-perforation grain: burning surface and volume over the regression,
//!   pre-burnthrough, sliver and burnt-out phases (eq 2.9-2.32, 3.62-3.77).
//! - [`initiators`]: initiators as a mass + internal-energy source over their function time
//!   (and the thesis' legacy ad-hoc pressure of eq 3.30-3.34 for comparison).
//! - [`orifice`]: choked / unchoked compressible flow through orifices, either direction, with
//!   Noble-Abel upstream density (eq 2.71-2.74, 3.78-3.82); vent annulus area.
//! - [`heat`]: convective and radiative wall heat flows and lumped wall heat capacity
//!   (eq 2.35-2.36, 3.44-3.49).
//! - [`mechanics`]: O-ring friction, pack spring / damper / wall friction, lid drag, gravity,
//!   Coulomb friction helpers (eq 2.37-2.53, 2.83-2.98, 3.51-3.53, 3.83-3.89).

pub mod gas;
pub mod grain;
pub mod heat;
pub mod initiators;
pub mod mechanics;
pub mod orifice;
pub mod propellant;
