//! Input and output, apart from the physics: device input files ([`config`], [`units`]),
//! HDF5 archives ([`archive`], runs in [`run_archive`]), measured test data in CSV ([`measured`])
//! and the interpolation of sampled curves ([`series`]).

pub mod archive;
pub mod config;
pub mod measured;
pub mod run_archive;
pub mod series;
pub mod units;
