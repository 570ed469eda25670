//! Workflows on top of the model, apart from the physics: a single run with its summary
//! ([`run`]), the tolerance ladder ([`converge`]), comparison with another run or with measured
//! data ([`compare`]), figures ([`plot`]), the qualification report ([`report`]) and the curves
//! as a CSV table ([`export`]). The last four read archives and CSV files through [`crate::io`]
//! and share one [`Error`].

pub mod bench;
pub mod compare;
pub mod converge;
pub mod error;
pub mod export;
pub mod plot;
pub mod report;
pub mod run;

pub use error::Error;
