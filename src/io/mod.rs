//! Input and output, apart from the physics: HDF5 archives ([`archive`], runs in
//! [`run_archive`]), measured test data in CSV ([`measured`]), the interpolation of sampled curves
//! ([`series`]), whole text files written atomically ([`text_file`]) and the one rule for output
//! paths ([`output_path`]). Device input files are in
//! [`crate::config`].

pub mod archive;
pub mod measured;
pub mod output_path;
pub mod run_archive;
pub mod series;
pub mod text_file;

pub use text_file::write_atomically;
