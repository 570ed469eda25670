//! Input and output, apart from the physics: device input files ([`config`], [`units`]),
//! HDF5 archives ([`archive`]) and measured test data in CSV ([`measured`]).

pub mod archive;
pub mod config;
pub mod measured;
pub mod run_archive;
pub mod text_file;
pub mod units;

pub use text_file::write_atomically;
