//! Device input files: the `pddsim-device/1` JSON format, its schema, and the validated
//! [`Device`] the physics model reads.
//!
//! A file holds metadata (`format`, `name`, `description`), physical parameters written as
//! `{"value": number, "unit": "...", "description": "...", "source": "..."}` in nested groups,
//! and non-physical switches (`test.kind`, `model.*`) as plain strings and booleans.
//!
//! This layer sits below the model and uses nothing above it. Its parts:
//!
//! - [`schema`]: the one table of every parameter (dotted path, device field, SI unit, allowed
//!   range, description), from which [`SCHEMA`], [`OPTIONS`] and the [`Device`] structs are
//!   generated (the macro is in `macros.rs`);
//! - `document`: [`DeviceConfig`], the document as written, validated, with get/set by path;
//! - `effects`: [`EFFECTS`], the library of candidate physical effects of the `effects` group;
//! - `device`: the switch enums, [`Device::reference`] and the checks between parameters;
//! - [`plausible`]: each parameter's plausible range beside its hard one, with its source, and
//!   [`DeviceConfig::implausible`], the values outside it (warned about, not refused);
//! - `error`: [`ConfigError`] and the "did you mean" suggestions;
//! - [`units`]: the engineering units accepted in files and their conversion to SI.
//!
//! Read a file with [`DeviceConfig::from_file`] (or [`DeviceConfig::from_json_str`]) and turn it
//! into the model's input with [`Device::from_config`].

mod device;
mod document;
mod effects;
mod error;
mod macros;
pub mod plausible;
pub mod schema;
pub mod units;

pub use device::{InitiatorModel, TestKind, INITIATOR_MODELS, TEST_KINDS};
pub use document::{DeviceConfig, OptionValue, ResolvedParam};
pub use effects::{effect_spec, EffectParam, EffectSpec, EFFECTS};
pub use error::ConfigError;
pub(crate) use error::{levenshtein as edit_distance, suggest, suggest_path};
pub use schema::{
    option_spec, spec, Air, Ambient, BurstDiskOpening, Chamber, CondensedPhase, Device, Effects, Environment,
    GasGenerator, GgHeatLoss, Grain, Gravity, IgnitionDelay, Initiators, Lid, ModelOptions, Mortar, MountCompliance,
    Numerics, OptionKind, OptionSpec, Orifices, Pack, PackSnag, PackStiffness, ParamSpec, Piston, PistonBreakaway,
    Propellant, Range, SealBlowby, Seals, ShearPins, Tank, TestSetup, Tube, Vent, WallHeat, When, OPTIONS, SCHEMA,
};

/// The value of the top-level `format` field this module reads and writes.
pub const FORMAT: &str = "pddsim-device/1";

/// Source name of the embedded reference device in messages and archives.
pub const REFERENCE_SOURCE: &str = "<embedded reference>";

/// The reference device file, compiled in so runs never depend on the working directory.
pub const REFERENCE_JSON: &str = include_str!("../../data/reference.json");

#[cfg(test)]
mod tests;
