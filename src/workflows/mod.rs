//! Workflows on top of the model, apart from the physics: a single run with its summary
//! ([`run`]).

pub mod converge;
pub mod run;
