//! The typed device: the parts of [`Device`] that are not one table line each (the switch
//! enums, the embedded reference, the checks between parameters).
//!
//! The structs themselves are generated from the parameter table in [`super::schema`].

use std::fmt;

use super::document::{DeviceConfig, OptionValue};
use super::error::ConfigError;
use super::macros::Switch;
use super::schema::{Device, OptionKind};

/// The test configurations of docs/model.md §17.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestKind {
    /// The full device on a ground stand.
    Deployment,
    /// The same ground-stand configuration as `Deployment`; the kind names the test series the
    /// run is compared with.
    Ejection,
    /// Gas generator fired into a fixed closed tank (no piston).
    ClosedBomb,
    /// Operational ambient conditions, no ground.
    Flight,
}

/// The test configurations, spelt as in `test.kind`, in the order the format lists them.
pub const TEST_KINDS: &[&str] =
    &[TestKind::Deployment.name(), TestKind::Ejection.name(), TestKind::ClosedBomb.name(), TestKind::Flight.name()];

impl TestKind {
    /// Every kind, in alphabetical order of the names (as measured-data messages list them).
    pub const ALL: [TestKind; 4] = [TestKind::ClosedBomb, TestKind::Deployment, TestKind::Ejection, TestKind::Flight];

    /// The kind spelt `name` in device files (`test.kind`) and measured data (`# test:`).
    pub fn from_name(name: &str) -> Option<TestKind> {
        TestKind::ALL.into_iter().find(|k| k.name() == name)
    }

    pub const fn name(self) -> &'static str {
        match self {
            TestKind::Deployment => "deployment",
            TestKind::Ejection => "ejection",
            TestKind::ClosedBomb => "closed_bomb",
            TestKind::Flight => "flight",
        }
    }
}

impl fmt::Display for TestKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Switch for TestKind {
    const KIND: OptionKind = OptionKind::Choice(TEST_KINDS);

    fn from_option(value: &OptionValue) -> Option<TestKind> {
        match value {
            OptionValue::Choice(name) => TestKind::from_name(name),
            OptionValue::Bool(_) => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitiatorModel {
    /// Mass and enthalpy source into the gas generator over the function time.
    Source,
    /// The thesis' added pressure (eq 3.31-3.34), for comparison only.
    LegacyPressure,
}

/// The initiator models, spelt as in `model.initiator_model`.
pub const INITIATOR_MODELS: &[&str] = &[InitiatorModel::Source.name(), InitiatorModel::LegacyPressure.name()];

impl InitiatorModel {
    pub fn from_name(name: &str) -> Option<InitiatorModel> {
        [InitiatorModel::Source, InitiatorModel::LegacyPressure].into_iter().find(|m| m.name() == name)
    }

    pub const fn name(self) -> &'static str {
        match self {
            InitiatorModel::Source => "source",
            InitiatorModel::LegacyPressure => "legacy_pressure",
        }
    }
}

impl Switch for InitiatorModel {
    const KIND: OptionKind = OptionKind::Choice(INITIATOR_MODELS);

    fn from_option(value: &OptionValue) -> Option<InitiatorModel> {
        match value {
            OptionValue::Choice(name) => InitiatorModel::from_name(name),
            OptionValue::Bool(_) => None,
        }
    }
}

impl Device {
    /// The embedded reference device.
    pub fn reference() -> Device {
        // `DeviceConfig::reference` has validated it, which includes building the device.
        Device::from_config(&DeviceConfig::reference())
            .unwrap_or_else(|e| panic!("embedded reference device is invalid: {e}"))
    }

    /// Builds the device and checks the relations between parameters that no single range
    /// expresses.
    pub fn from_config(cfg: &DeviceConfig) -> Result<Device, ConfigError> {
        let d = Device::from_document(cfg)?;
        d.check_consistency(cfg.source_name())?;
        Ok(d)
    }

    fn check_consistency(&self, file: &str) -> Result<(), ConfigError> {
        let fail = |paths: &[&'static str], message: String| {
            Err(ConfigError::Inconsistent { file: file.to_string(), paths: paths.to_vec(), message })
        };
        let gg = &self.gas_generator;
        let g = &gg.grain;
        // The 7-perforation grain has D = 3 d + 4 w: a positive web needs D > 3 d.
        if g.outer_diameter_m <= 3.0 * g.perforation_diameter_m {
            return fail(
                &["gas_generator.grain.D_grain", "gas_generator.grain.d_perf"],
                format!(
                    "web (D_grain - 3 d_perf)/4 = {} m must be positive",
                    (g.outer_diameter_m - 3.0 * g.perforation_diameter_m) / 4.0
                ),
            );
        }
        let pr = &gg.propellant;
        let solid = pr.load_mass_kg / pr.solid_density_kg_m3;
        if solid >= gg.chamber.combustion_volume_m3 {
            return fail(
                &["gas_generator.propellant.m_load", "gas_generator.propellant.rho_prop", "gas_generator.chamber.V_cc"],
                format!(
                    "the propellant ({solid} m3) fills the combustion chamber ({} m3): no free gas volume",
                    gg.chamber.combustion_volume_m3
                ),
            );
        }
        let beta_factor = 1.0 + pr.sigma_t_per_k * (self.environment.operation.temperature_k - pr.t0_burn_k);
        if beta_factor <= 0.0 {
            return fail(
                &["gas_generator.propellant.sigma_T", "environment.operation.T_op", "gas_generator.propellant.T0_burn"],
                format!("beta = beta0 (1 + sigma_T (T_op - T0_burn)) must be positive (factor {beta_factor})"),
            );
        }
        let m = &self.mortar;
        if m.seals.squeeze_m >= m.seals.cross_section_m {
            return fail(
                &["mortar.seals.delta_seal", "mortar.seals.d_seal"],
                "the O-ring squeeze must be smaller than its cross-section".to_string(),
            );
        }
        let stroke_end = m.tube.stroke_m + m.piston.skirt_m;
        if !(m.seals.top_exit_m <= m.seals.bottom_exit_m && m.seals.bottom_exit_m <= stroke_end) {
            return fail(
                &["mortar.seals.l2", "mortar.seals.l1", "mortar.tube.Sm", "mortar.piston.skirt"],
                format!(
                    "the O-rings must leave the bore in order l2 <= l1 <= Sm + skirt ({} <= {} <= {stroke_end} m)",
                    m.seals.top_exit_m, m.seals.bottom_exit_m
                ),
            );
        }
        let pins = &m.shear_pins;
        if f64::from(pins.n_pins) * pins.f_pin_n <= pins.f_preload_n {
            return fail(
                &["mortar.shear_pins.N_pins", "mortar.shear_pins.F_pin", "mortar.shear_pins.F_preload"],
                "the preload breaks the pins at assembly: need N_pins F_pin > F_preload".to_string(),
            );
        }
        if 2.0 * m.vent.skirt_gap_m >= m.tube.bore_diameter_m {
            return fail(
                &["mortar.vent.skirt_gap", "mortar.tube.D_bore"],
                "the skirt gap must be smaller than the bore radius".to_string(),
            );
        }
        if let Some(snag) = &self.effects.pack_snag {
            if snag.x_end_m <= snag.x_start_m {
                return fail(
                    &["effects.pack_snag.x_start", "effects.pack_snag.x_end"],
                    format!(
                        "the snag must end after it starts (x_end {} m > x_start {} m)",
                        snag.x_end_m, snag.x_start_m
                    ),
                );
            }
        }
        if self.test.kind == TestKind::Flight && self.test.ground {
            return fail(&["test.kind", "test.ground"], "a flight has no ground: set test.ground to false".to_string());
        }
        Ok(())
    }
}
