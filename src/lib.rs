//! pddsim: a high-accuracy simulator for mortar & gas-generator parachute deployment devices.
//!
//! Layers, from the bottom: [`solver`] (the only `unsafe` code: SUNDIALS through FFI),
//! [`physics`] (one module per physical part, no I/O), [`config`] (device input files: the
//! schema, the document and the typed device), [`model`] (the device assembled from the parts,
//! as an index-1 DAE and as an explicit ODE), [`io`] (HDF5 archives, CSV), [`workflows`] (runs,
//! convergence ladders, comparisons), and the `pdd` CLI on top. Long calls take a [`Cancel`]
//! token ([`cancel`]) that stops them from outside.
//!
//! Run the embedded reference device with IDA and read the key metrics:
//!
//! ```
//! use pddsim::config::Device;
//! use pddsim::model::{simulate, Formulation, RunOptions};
//!
//! let device = Device::reference();
//! let run = simulate(&device, &RunOptions::new(Formulation::Ida, 1e-8)).unwrap();
//! let e1 = run.thesis_event_time(1).unwrap();
//! let e2 = run.thesis_event_time(2).unwrap();
//! assert!(e1 < e2);
//! assert!(run.summary.mass_residual < 1e-12);
//! println!("GG peak {:.2} MPa at {:.3} ms", run.summary.p_gg_max.value * 1e-6, run.summary.p_gg_max.time_s * 1e3);
//! ```
#![deny(unsafe_code)]

#[allow(unsafe_code)]
pub mod solver;

pub mod cancel;
pub mod config;
pub mod io;
pub mod model;
pub mod physics;
pub mod workflows;

pub use cancel::{Cancel, Cancelled};
