//! pddsim: a high-accuracy simulator for mortar & gas-generator parachute deployment devices.
//!
//! Layers, from the bottom: [`solver`] (the only `unsafe` code: SUNDIALS through FFI),
//! [`physics`] (one module per physical part, no I/O), [`model`] (the device assembled from
//! the parts, as an index-1 DAE and as an explicit ODE), [`io`] (input files, HDF5 archives,
//! CSV), [`workflows`] (runs, convergence ladders, comparisons), and the `pdd` CLI on top.
#![deny(unsafe_code)]

#[allow(unsafe_code)]
pub mod solver;

pub mod io;
pub mod model;
pub mod physics;
pub mod workflows;
