//! The mortar & gas-generator parachute deployment device assembled from its parts.
//!
//! - [`params`]: the device's derived constants (gas species, grain, areas, initial fill);
//! - [`state`]: the state vector: conserved quantities as differential states, pressures and
//!   temperatures as algebraic states of the DAE form, with names, units and tolerance scales;
//! - [`phase`]: the discrete phases of a firing and the events (root functions) that switch
//!   them, thesis codes first (`E1 burst disk`, ...);
//! - [`assembly`]: the balance equations, one line per part: the only copy of the physics;
//! - [`forms`]: the same equations as an index-1 DAE for IDA and as an explicit ODE for CVODE;
//! - [`mod@simulate`]: the event loop that runs a firing and records it.
//!
//! The derivation, with units and every departure from the thesis, is in `docs/model.md`.

pub mod assembly;
pub mod events;
pub mod forms;
pub mod params;
pub mod phase;
pub mod simulate;
pub mod state;

pub use simulate::{simulate, Formulation, RunOptions, RunResult};
