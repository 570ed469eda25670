//! Run archives of the layout `docs/hdf5-layout.md` (`pddsim-archive/1`): the writer
//! ([`write`](mod@write), used by `pdd run`) and the reader ([`read`], used by `pdd compare`,
//! `plot` and `report`) side by side, so that a change of the layout meets both.

pub mod read;
pub mod write;

#[cfg(test)]
pub(crate) mod test_support;

pub use read::{
    event_code, is_hdf5_file, Parameter, ReadError, RunChannel, RunData, RunStatus, MISSING_EVENTS_SEPARATOR,
};
pub use write::{create_study_archive, sha256_hex, utc_now, write_run_archive, RunInput, FORMAT};
