//! Input and output, apart from the physics: HDF5 archives ([`archive`], [`run_archive`]) and
//! measured test data in CSV ([`measured`]). Device input files are in [`crate::config`].

pub mod archive;
pub mod measured;
pub mod run_archive;
