//! Workflows on top of the model, apart from the physics: a device file checked and edited
//! from the command line ([`check`]), a single run with its summary ([`run`]), the tolerance
//! ladder ([`converge`]), comparison with another run or with measured data ([`compare`]),
//! figures ([`plot`]), the qualification report ([`report`]), the curves as a CSV table
//! ([`export`]), the cost of a run ([`mod@bench`]), the conditions of a measured firing applied
//! to a configuration ([`conditions`]), synthetic firings ([`synth`]), many independent runs on
//! every core ([`batch`]), grids of parameter values ([`sweep`]) and the thesis' chapter-5
//! scenarios ([`scenarios`]). Those that read
//! archives and CSV files do it through [`crate::io`] and share one [`Error`].

pub mod batch;
pub mod bench;
pub mod calibrate;
pub mod check;
pub mod compare;
pub mod conditions;
pub mod converge;
pub mod discrepancy;
pub mod error;
pub mod export;
pub mod measured_checks;
pub mod metrics;
pub mod montecarlo;
pub mod plot;
pub mod report;
pub mod run;
pub mod scenarios;
pub mod sensitivity;
pub mod sweep;
pub mod synth;

pub use error::Error;
