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
        d.check_consistency(cfg)?;
        Ok(d)
    }

    fn check_consistency(&self, cfg: &DeviceConfig) -> Result<(), ConfigError> {
        let file = cfg.source_name();
        let fail = |paths: &[&'static str], message: String| {
            Err(ConfigError::Inconsistent { file: file.to_string(), paths: paths.to_vec(), message })
        };
        // A value as the message names it: as written, with the unit it was read in (and in SI
        // when that differs).
        let shown = |path: &str, si: f64| written_with_si(cfg, path, si);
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
                format!(
                    "the skirt gap must be smaller than the bore radius: the vent's radial gap {} is as wide as the bore of {} or wider",
                    shown("mortar.vent.skirt_gap", m.vent.skirt_gap_m),
                    shown("mortar.tube.D_bore", m.tube.bore_diameter_m)
                ),
            );
        }
        // Geometry that cannot exist (docs/input-format.md, "Plausible ranges and geometry").
        let o = &gg.orifices;
        let bore_m = m.tube.bore_diameter_m;
        if o.orifice_diameter_m >= bore_m {
            return fail(
                &["gas_generator.orifices.D_orifice", "mortar.tube.D_bore"],
                format!(
                    "an orifice of {} is as wide as or wider than the bore of {} it opens into: D_orifice must be below D_bore (a forgotten unit? 1.2 is metres, 1.2mm millimetres)",
                    shown("gas_generator.orifices.D_orifice", o.orifice_diameter_m),
                    shown("mortar.tube.D_bore", bore_m)
                ),
            );
        }
        let orifices_m2 = f64::from(o.n_orifices) * std::f64::consts::PI / 4.0 * o.orifice_diameter_m.powi(2);
        let bore_m2 = std::f64::consts::PI / 4.0 * bore_m.powi(2);
        let gg_walls_m2 = gg.chamber.combustion_wall_area_m2 + gg.chamber.post_wall_area_m2;
        if orifices_m2 >= bore_m2.min(gg_walls_m2) {
            return fail(
                &[
                    "gas_generator.orifices.n_orifices",
                    "gas_generator.orifices.D_orifice",
                    "mortar.tube.D_bore",
                    "gas_generator.chamber.A_cc",
                    "gas_generator.chamber.A_pcc",
                ],
                format!(
                    "{} orifices of {} have {orifices_m2:.6e} m2 together, which must be less than both the bore's cross-section pi D_bore^2/4 = {bore_m2:.6e} m2 (D_bore {}) they open into and the gas generator's walls A_cc + A_pcc = {gg_walls_m2:.6e} m2 that hold them",
                    o.n_orifices,
                    shown("gas_generator.orifices.D_orifice", o.orifice_diameter_m),
                    shown("mortar.tube.D_bore", bore_m)
                ),
            );
        }
        let grain_m3 = std::f64::consts::PI / 4.0
            * (g.outer_diameter_m.powi(2) - f64::from(g.n_perf) * g.perforation_diameter_m.powi(2))
            * g.length_m;
        if grain_m3 >= gg.chamber.combustion_volume_m3 {
            return fail(
                &["gas_generator.grain.D_grain", "gas_generator.grain.L_grain", "gas_generator.chamber.V_cc"],
                format!(
                    "one grain of D_grain {} and L_grain {} ({grain_m3:.6e} m3) does not fit the combustion chamber V_cc = {}",
                    shown("gas_generator.grain.D_grain", g.outer_diameter_m),
                    shown("gas_generator.grain.L_grain", g.length_m),
                    shown("gas_generator.chamber.V_cc", gg.chamber.combustion_volume_m3)
                ),
            );
        }
        if m.pack.length_m > m.tube.stroke_m {
            return fail(
                &["mortar.pack.L_pack", "mortar.tube.Sm"],
                format!(
                    "the pack of L_pack {} is longer than the tube above the piston, whose top reaches the muzzle after the stroke Sm {}: L_pack must be at most Sm",
                    shown("mortar.pack.L_pack", m.pack.length_m),
                    shown("mortar.tube.Sm", m.tube.stroke_m)
                ),
            );
        }
        let band_m2 = std::f64::consts::PI * bore_m * m.seals.cross_section_m;
        if m.seals.contact_area_m2 > band_m2 {
            return fail(
                &["mortar.seals.A_seal", "mortar.seals.d_seal", "mortar.tube.D_bore"],
                format!(
                    "an O-ring's contact area A_seal {} exceeds the band pi D_bore d_seal = {band_m2:.6e} m2 its cross-section d_seal {} can touch in the bore of {}",
                    shown("mortar.seals.A_seal", m.seals.contact_area_m2),
                    shown("mortar.seals.d_seal", m.seals.cross_section_m),
                    shown("mortar.tube.D_bore", bore_m)
                ),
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

/// `1.2 m`, or `90 mm (0.09 m)` when the file writes another unit than the SI one.
fn written_with_si(cfg: &DeviceConfig, path: &str, si: f64) -> String {
    let si_unit = super::schema::spec(path).map_or("", |s| s.unit);
    let si_text = format!("{si} {si_unit}");
    match cfg.written(path) {
        Some((v, unit)) if unit != si_unit => format!("{v} {unit} ({si_text})"),
        _ => si_text,
    }
}
