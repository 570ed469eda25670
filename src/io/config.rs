//! Device input files: the `pddsim-device/1` JSON format, its schema, and the validated
//! [`Device`] the physics model reads.
//!
//! A file holds metadata (`format`, `name`, `description`), physical parameters written as
//! `{"value": number, "unit": "...", "description": "...", "source": "..."}` in nested groups,
//! and non-physical switches (`test.kind`, `model.*`) as plain strings and booleans. The table
//! [`SCHEMA`] is the single definition of every parameter (dotted path, SI unit, allowed range,
//! description); parsing, unit conversion, path access and `docs/input-format.md` all follow it.
//!
//! [`DeviceConfig`] keeps the document as written, so a file round-trips exactly and an archive
//! can store what the user wrote; [`Device`] is the SI view of it.

use std::fmt;
use std::path::Path;

use serde_json::{Map, Value};

use super::units;

/// The value of the top-level `format` field this module reads and writes.
pub const FORMAT: &str = "pddsim-device/1";

/// Source name of the embedded reference device in messages and archives.
pub const REFERENCE_SOURCE: &str = "<embedded reference>";

/// The reference device file, compiled in so runs never depend on the working directory.
pub const REFERENCE_JSON: &str = include_str!("../../data/reference.json");

/// Keys of a parameter object besides `value` and `unit`.
const PARAM_KEYS: &[&str] = &["value", "unit", "description", "source"];

/// Top-level metadata keys.
const META_KEYS: &[&str] = &["format", "name", "description"];

// ---------------------------------------------------------------------------------------------
// Schema
// ---------------------------------------------------------------------------------------------

/// Allowed values of a parameter in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: f64,
    pub min_open: bool,
    pub max: f64,
    pub max_open: bool,
    /// The value must be a whole number (counts).
    pub integer: bool,
}

impl Range {
    /// Whole numbers from `min` to `max`, both included.
    pub const fn int(min: f64, max: f64) -> Range {
        Range { min, min_open: false, max, max_open: false, integer: true }
    }

    const fn real(min: f64, min_open: bool, max: f64, max_open: bool) -> Range {
        Range { min, min_open, max, max_open, integer: false }
    }

    pub fn contains(&self, v: f64) -> bool {
        let above = if self.min_open { v > self.min } else { v >= self.min };
        let below = if self.max_open { v < self.max } else { v <= self.max };
        above && below && (!self.integer || v.fract() == 0.0)
    }

    /// Human-readable form used in messages and the docs, e.g. `> 0`, `(0, 1]`, `integer 1..8`.
    pub fn describe(&self) -> String {
        fn num(x: f64) -> String {
            if x == std::f64::consts::PI {
                "pi".to_string()
            } else if x == -std::f64::consts::PI {
                "-pi".to_string()
            } else {
                format!("{x}")
            }
        }
        if self.integer {
            return if self.min == self.max {
                format!("integer {}", num(self.min))
            } else {
                format!("integer {}..{}", num(self.min), num(self.max))
            };
        }
        if self.max == f64::INFINITY {
            let op = if self.min_open { ">" } else { ">=" };
            return format!("{op} {}", num(self.min));
        }
        format!(
            "{}{}, {}{}",
            if self.min_open { "(" } else { "[" },
            num(self.min),
            num(self.max),
            if self.max_open { ")" } else { "]" }
        )
    }
}

pub const POSITIVE: Range = Range::real(0.0, true, f64::INFINITY, true);
pub const NON_NEGATIVE: Range = Range::real(0.0, false, f64::INFINITY, true);
/// Discharge coefficients: a loss factor, never above ideal flow.
pub const FRACTION: Range = Range::real(0.0, true, 1.0, false);
pub const UNIT_INTERVAL: Range = Range::real(0.0, false, 1.0, false);
/// Ratio of specific heats: above 1 so cv = R/(gamma - 1) is finite, at most 2 (no real gas).
pub const GAMMA: Range = Range::real(1.0, true, 2.0, false);
pub const EXPONENT: Range = Range::real(0.0, true, 2.0, true);
pub const RTOL: Range = Range::real(0.0, true, 0.1, false);
pub const OPEN_UNIT: Range = Range::real(0.0, true, 1.0, true);
/// Burn-rate temperature sensitivity: wide enough for any propellant, narrow enough to catch a
/// value written in %/K.
pub const SENSITIVITY: Range = Range::real(-0.1, false, 0.1, false);
pub const FRICTION: Range = Range::real(0.0, false, 2.0, false);
pub const DRAG: Range = Range::real(0.0, false, 5.0, false);
pub const ANGLE: Range = Range::real(-std::f64::consts::PI, false, std::f64::consts::PI, false);

/// When a parameter must (and may) appear in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum When {
    Always,
    /// Only when `test.kind` is `"closed_bomb"`.
    ClosedBomb,
}

/// One physical parameter of the format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Dotted path in the file, e.g. `gas_generator.orifices.Cd`.
    pub path: &'static str,
    /// SI unit of the value the model reads.
    pub unit: &'static str,
    pub range: Range,
    pub when: When,
    pub description: &'static str,
}

/// A non-physical switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OptionKind {
    Bool,
    Choice(&'static [&'static str]),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OptionSpec {
    pub path: &'static str,
    pub kind: OptionKind,
    pub description: &'static str,
}

/// The test configurations, spelt as in `test.kind`.
pub const TEST_KINDS: &[&str] = &["deployment", "ejection", "closed_bomb", "flight"];
/// The initiator models, spelt as in `model.initiator_model`.
pub const INITIATOR_MODELS: &[&str] = &["source", "legacy_pressure"];

/// Every switch of the format.
pub static OPTIONS: &[OptionSpec] = &[
    OptionSpec {
        path: "test.kind",
        kind: OptionKind::Choice(TEST_KINDS),
        description: "Test configuration: deployment or ejection test on a ground stand, closed bomb (GG fired into a fixed tank, no piston), or flight (docs/model.md §17.1)",
    },
    OptionSpec {
        path: "test.ground",
        kind: OptionKind::Bool,
        description: "A ground is present: event E6 when the pack falls back to the launch level (must be false for flight)",
    },
    OptionSpec {
        path: "model.initiator_model",
        kind: OptionKind::Choice(INITIATOR_MODELS),
        description: "\"source\": initiators as a mass and enthalpy source into the GG; \"legacy_pressure\": the thesis' added pressure P_init (eq 3.31-3.34), for comparison only",
    },
    OptionSpec {
        path: "model.piston_capture",
        kind: OptionKind::Bool,
        description: "false: the sabot leaves the tube with the pack and the vent opens to the full bore (the thesis); true: the sabot is captured at the end of stroke and the plenum vents through the skirt gap only",
    },
    OptionSpec {
        path: "model.heat_loss",
        kind: OptionKind::Bool,
        description: "Heat loss to the walls (convection and, if radiation is true, radiation); false = adiabatic walls",
    },
    OptionSpec {
        path: "model.radiation",
        kind: OptionKind::Bool,
        description: "Radiative heat loss eps_gas eps_w sigma A (Tg^4 - Tw^4) on top of convection (ignored when heat_loss is false)",
    },
];

/// Every physical parameter of the format, in file order.
pub static SCHEMA: &[ParamSpec] = &[
    ParamSpec {
        path: "gas_generator.propellant.m_load",
        unit: "kg",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Loaded propellant mass (thesis PL, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.rho_prop",
        unit: "kg/m3",
        range: POSITIVE,
        when: When::Always,
        description: "Solid density of the propellant; free GG volume = V_cc - m_load/rho_prop (thesis rho, Table 6, there a bulk density; docs/model.md §16.2)",
    },
    ParamSpec {
        path: "gas_generator.propellant.T_v",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Isochoric adiabatic flame temperature of the products (thesis T, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.M_prop",
        unit: "kg/mol",
        range: POSITIVE,
        when: When::Always,
        description: "Molar mass of the products, R = Ru/M_prop (thesis M, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.gamma_prop",
        unit: "-",
        range: GAMMA,
        when: When::Always,
        description: "Ratio of specific heats of the products (thesis Gam, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.b_prop",
        unit: "m3/kg",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Noble-Abel covolume of the products (thesis b, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.beta0",
        unit: "m/s",
        range: POSITIVE,
        when: When::Always,
        description: "Burn-law coefficient at T0_burn: r = beta (P/P_ref)^alpha_burn (thesis beta_0, Table 6, eq 2.33)",
    },
    ParamSpec {
        path: "gas_generator.propellant.sigma_T",
        unit: "1/K",
        range: SENSITIVITY,
        when: When::Always,
        description: "Temperature sensitivity: beta = beta0 (1 + sigma_T (T_op - T0_burn)) (thesis 2.1.3)",
    },
    ParamSpec {
        path: "gas_generator.propellant.alpha_burn",
        unit: "-",
        range: EXPONENT,
        when: When::Always,
        description: "Burn-law pressure exponent (thesis a, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.P_ref",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "Reference pressure of the burn law (thesis 2.1.3)",
    },
    ParamSpec {
        path: "gas_generator.propellant.T0_burn",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Reference temperature of beta0 (thesis 2.1.3)",
    },
    ParamSpec {
        path: "gas_generator.propellant.T_ig",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Auto-ignition temperature; below it the rate carries an Arrhenius factor (thesis Tig, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.Ea",
        unit: "J/mol",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Activation energy of the Arrhenius factor, with Ru = 8.314 J/mol K (thesis Ea, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.propellant.eps_gas",
        unit: "-",
        range: UNIT_INTERVAL,
        when: When::Always,
        description: "Emissivity of the combustion gas, in the GG and the plenum (thesis 4.1.1.5)",
    },
    ParamSpec {
        path: "gas_generator.grain.N_perf",
        unit: "-",
        range: Range::int(7.0, 7.0),
        when: When::Always,
        description: "Perforations per grain (thesis p, Table 6); only the 7-perforation Stals geometry is implemented",
    },
    ParamSpec {
        path: "gas_generator.grain.D_grain",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Grain outer diameter (thesis Do, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.grain.d_perf",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Perforation diameter (thesis Di, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.grain.L_grain",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Grain length (thesis L, Table 6)",
    },
    ParamSpec {
        path: "gas_generator.initiators.n_init",
        unit: "-",
        range: Range::int(1.0, 8.0),
        when: When::Always,
        description: "Number of initiators (thesis n_init, Table 1)",
    },
    ParamSpec {
        path: "gas_generator.initiators.t_init",
        unit: "s",
        range: POSITIVE,
        when: When::Always,
        description: "Function time: each initiator releases its output at a constant rate over t_init (thesis t_init, Table 1)",
    },
    ParamSpec {
        path: "gas_generator.initiators.t_delay",
        unit: "s",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Ignition delay from t = 0 to the start of the initiator output (docs/model.md §5)",
    },
    ParamSpec {
        path: "gas_generator.initiators.m_init_gas",
        unit: "kg",
        range: POSITIVE,
        when: When::Always,
        description: "Gas-equivalent output mass of one initiator (replaces thesis m_zpp, h_init, Table 1)",
    },
    ParamSpec {
        path: "gas_generator.initiators.T_init",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Isochoric temperature of the equivalent initiator gas",
    },
    ParamSpec {
        path: "gas_generator.initiators.M_init",
        unit: "kg/mol",
        range: POSITIVE,
        when: When::Always,
        description: "Molar mass of the equivalent initiator gas",
    },
    ParamSpec {
        path: "gas_generator.initiators.gamma_init",
        unit: "-",
        range: GAMMA,
        when: When::Always,
        description: "Ratio of specific heats of the equivalent initiator gas",
    },
    ParamSpec {
        path: "gas_generator.initiators.b_init",
        unit: "m3/kg",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Noble-Abel covolume of the equivalent initiator gas",
    },
    ParamSpec {
        path: "gas_generator.initiators.P_init",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "Nominal output pressure of one initiator, used only by model.initiator_model = \"legacy_pressure\" (thesis P_init, Table 1, eq 3.31-3.33)",
    },
    ParamSpec {
        path: "gas_generator.chamber.V_cc",
        unit: "m3",
        range: POSITIVE,
        when: When::Always,
        description: "Combustion chamber volume, propellant included (thesis Va, Table 2)",
    },
    ParamSpec {
        path: "gas_generator.chamber.A_cc",
        unit: "m2",
        range: POSITIVE,
        when: When::Always,
        description: "Combustion chamber wall area (thesis Aa, Table 2)",
    },
    ParamSpec {
        path: "gas_generator.chamber.V_pcc",
        unit: "m3",
        range: POSITIVE,
        when: When::Always,
        description: "Post-combustion chamber volume, merged into the GG volume after E1 (thesis Va, Table 3)",
    },
    ParamSpec {
        path: "gas_generator.chamber.A_pcc",
        unit: "m2",
        range: POSITIVE,
        when: When::Always,
        description: "Post-combustion chamber wall area, added to the GG wall area after E1 (thesis Aa, Table 3)",
    },
    ParamSpec {
        path: "gas_generator.chamber.P_burst",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "Burst-disk differential pressure; event E1 (thesis Pb, Table 2)",
    },
    ParamSpec {
        path: "gas_generator.chamber.tau_burst",
        unit: "s",
        range: POSITIVE,
        when: When::Always,
        description: "Time over which the post-combustion volume opens after E1 (thesis MDT_Burstdisk)",
    },
    ParamSpec {
        path: "gas_generator.orifices.n_orifices",
        unit: "-",
        range: Range::int(1.0, 1000.0),
        when: When::Always,
        description: "Number of orifices from GG to plenum (thesis no, Table 4)",
    },
    ParamSpec {
        path: "gas_generator.orifices.D_orifice",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Orifice diameter (thesis Do, Table 4)",
    },
    ParamSpec {
        path: "gas_generator.orifices.Cd",
        unit: "-",
        range: FRACTION,
        when: When::Always,
        description: "Orifice discharge coefficient (thesis Cd, Table 4)",
    },
    ParamSpec {
        path: "gas_generator.heat.hc_GG",
        unit: "W/m2K",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Convective heat-transfer coefficient gas/GG wall (thesis hc_GG, 4.1.1.5)",
    },
    ParamSpec {
        path: "gas_generator.heat.eps_GG",
        unit: "-",
        range: UNIT_INTERVAL,
        when: When::Always,
        description: "GG wall emissivity (thesis eps, Table 5)",
    },
    ParamSpec {
        path: "gas_generator.heat.rho_wall_GG",
        unit: "kg/m3",
        range: POSITIVE,
        when: When::Always,
        description: "GG wall material density (thesis rho, Table 5)",
    },
    ParamSpec {
        path: "gas_generator.heat.c_wall_GG",
        unit: "J/kgK",
        range: POSITIVE,
        when: When::Always,
        description: "GG wall specific heat capacity (thesis cp, Table 5)",
    },
    ParamSpec {
        path: "gas_generator.heat.s_wall_GG",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Heated GG wall layer of the lumped wall temperature (thesis s, Table 5)",
    },
    ParamSpec {
        path: "mortar.tube.D_bore",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Bore diameter = piston = pack diameter (thesis Dm, Dm_piston, Dm_pack, Tables 7, 9, 11)",
    },
    ParamSpec {
        path: "mortar.tube.L_PL0",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Initial plenum length below the piston, V_PL0 = A_bore L_PL0 (thesis Lm, Table 7)",
    },
    ParamSpec {
        path: "mortar.tube.Sm",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Piston stroke until its top reaches the muzzle (thesis Sm, Table 7)",
    },
    ParamSpec {
        path: "mortar.piston.m_piston",
        unit: "kg",
        range: POSITIVE,
        when: When::Always,
        description: "Piston (sabot) mass (thesis M_piston, Table 9)",
    },
    ParamSpec {
        path: "mortar.piston.skirt",
        unit: "m",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Piston lateral skirt length; E3 at x_piston = Sm + skirt (thesis skirt, Table 9, eq 3.26)",
    },
    ParamSpec {
        path: "mortar.piston.Cd_piston",
        unit: "-",
        range: DRAG,
        when: When::Always,
        description: "Piston drag coefficient on the bore area, once it flies free of the tube and the pack (thesis Cd, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.E_seal",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "O-ring elastic modulus (thesis E_seal, Table 9, eq 2.37)",
    },
    ParamSpec {
        path: "mortar.seals.delta_seal",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "O-ring radial squeeze (thesis delta_seal, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.d_seal",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "O-ring cross-section diameter (thesis d_seal, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.A_seal",
        unit: "m2",
        range: POSITIVE,
        when: When::Always,
        description: "O-ring/wall contact area per ring (thesis A_seal, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.mu_seal",
        unit: "-",
        range: FRICTION,
        when: When::Always,
        description: "O-ring dynamic friction coefficient (thesis mu_seal, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.l2",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Piston travel at which the top O-ring leaves the bore (thesis l_2, Table 9)",
    },
    ParamSpec {
        path: "mortar.seals.l1",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Piston travel at which the bottom O-ring leaves the bore (thesis l_1, Table 9)",
    },
    ParamSpec {
        path: "mortar.pack.m_pack",
        unit: "kg",
        range: POSITIVE,
        when: When::Always,
        description: "Parachute pack mass (thesis M_pack, Table 11)",
    },
    ParamSpec {
        path: "mortar.pack.L_pack",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Pack length in the tube (thesis L_pack, Table 11)",
    },
    ParamSpec {
        path: "mortar.pack.C_pack",
        unit: "N",
        range: POSITIVE,
        when: When::Always,
        description: "Pack spring force constant, F = C_pack exp(k_pack x) (thesis C_pack, Table 11, eq 2.85)",
    },
    ParamSpec {
        path: "mortar.pack.k_pack",
        unit: "1/m",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Pack spring exponent (thesis k_pack, Table 11, eq 2.85)",
    },
    ParamSpec {
        path: "mortar.pack.c_pack",
        unit: "N s/m",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Pack damping coefficient (thesis c_pack, Table 11, eq 3.84)",
    },
    ParamSpec {
        path: "mortar.pack.mu_pack",
        unit: "-",
        range: FRICTION,
        when: When::Always,
        description: "Pack/tube wall friction coefficient (thesis mu_pack, Table 11)",
    },
    ParamSpec {
        path: "mortar.pack.nu_pack",
        unit: "-",
        range: UNIT_INTERVAL,
        when: When::Always,
        description: "Pack load-transfer (Poisson) coefficient (thesis v_pack, Table 11, eq 3.86)",
    },
    ParamSpec {
        path: "mortar.lid.m_lid",
        unit: "kg",
        range: POSITIVE,
        when: When::Always,
        description: "Lid mass (thesis M_lid, Table 10)",
    },
    ParamSpec {
        path: "mortar.lid.D_lid",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Lid top surface diameter (thesis Dm_lid, Table 10)",
    },
    ParamSpec {
        path: "mortar.lid.Cd_lid",
        unit: "-",
        range: DRAG,
        when: When::Always,
        description: "Lid drag coefficient (thesis Cd, Table 10)",
    },
    ParamSpec {
        path: "mortar.shear_pins.N_pins",
        unit: "-",
        range: Range::int(1.0, 64.0),
        when: When::Always,
        description: "Number of shear pins (thesis N, Table 7)",
    },
    ParamSpec {
        path: "mortar.shear_pins.F_pin",
        unit: "N",
        range: POSITIVE,
        when: When::Always,
        description: "Maximum shear load per pin; E2 when the pack force reaches N_pins F_pin - F_preload (thesis Fburst, Table 7, eq 3.25)",
    },
    ParamSpec {
        path: "mortar.shear_pins.F_preload",
        unit: "N",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Pack compression preload at integration, carried by the pins (thesis Fpreload, Table 7)",
    },
    ParamSpec {
        path: "mortar.heat.hc_PL",
        unit: "W/m2K",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Convective heat-transfer coefficient gas/plenum wall (thesis hc_PL, 4.1.1.5)",
    },
    ParamSpec {
        path: "mortar.heat.eps_PL",
        unit: "-",
        range: UNIT_INTERVAL,
        when: When::Always,
        description: "Plenum wall emissivity (thesis eps, Table 8)",
    },
    ParamSpec {
        path: "mortar.heat.rho_wall_PL",
        unit: "kg/m3",
        range: POSITIVE,
        when: When::Always,
        description: "Mortar wall material density (thesis rho, Table 8)",
    },
    ParamSpec {
        path: "mortar.heat.c_wall_PL",
        unit: "J/kgK",
        range: POSITIVE,
        when: When::Always,
        description: "Mortar wall specific heat capacity (thesis cp, Table 8)",
    },
    ParamSpec {
        path: "mortar.heat.s_wall_PL",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Heated mortar wall layer of the lumped wall temperature (thesis S, Table 8)",
    },
    ParamSpec {
        path: "mortar.vent.skirt_gap",
        unit: "m",
        range: POSITIVE,
        when: When::Always,
        description: "Radial skirt/tube gap through which the plenum vents after E3 (eq 3.26-3.27)",
    },
    ParamSpec {
        path: "mortar.vent.Cd_vent",
        unit: "-",
        range: FRACTION,
        when: When::Always,
        description: "Discharge coefficient of the vent (eq 3.43)",
    },
    ParamSpec {
        path: "environment.operation.P_op",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "Ambient pressure during operation (thesis Pop, Table 12)",
    },
    ParamSpec {
        path: "environment.operation.T_op",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Ambient temperature during operation, also the propellant conditioning temperature (thesis Top, Table 12)",
    },
    ParamSpec {
        path: "environment.assembly.P_as",
        unit: "Pa",
        range: POSITIVE,
        when: When::Always,
        description: "Ambient pressure at assembly, sealed into the GG (thesis Pas, Tables 13, 14)",
    },
    ParamSpec {
        path: "environment.assembly.T_as",
        unit: "K",
        range: POSITIVE,
        when: When::Always,
        description: "Ambient temperature at assembly (thesis Tas, Tables 13, 14)",
    },
    ParamSpec {
        path: "environment.air.M_air",
        unit: "kg/mol",
        range: POSITIVE,
        when: When::Always,
        description: "Molar mass of the atmospheric gas, operation and assembly (thesis Mop, Mas, Tables 12, 13)",
    },
    ParamSpec {
        path: "environment.air.gamma_air",
        unit: "-",
        range: GAMMA,
        when: When::Always,
        description: "Ratio of specific heats of the atmospheric gas (thesis Gop, Gas, Tables 12, 13)",
    },
    ParamSpec {
        path: "environment.air.b_air",
        unit: "m3/kg",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Noble-Abel covolume of the atmospheric gas (0 = ideal gas)",
    },
    ParamSpec {
        path: "environment.gravity.g",
        unit: "m/s2",
        range: NON_NEGATIVE,
        when: When::Always,
        description: "Local gravitational acceleration (thesis g, Table 14)",
    },
    ParamSpec {
        path: "environment.gravity.flight_path_angle",
        unit: "rad",
        range: ANGLE,
        when: When::Always,
        description: "Angle of the mortar axis from the vertical; gravity along the axis g cos(angle) (thesis af, Table 14, eq 3.51)",
    },
    ParamSpec {
        path: "test.closed_bomb.V_tank",
        unit: "m3",
        range: POSITIVE,
        when: When::ClosedBomb,
        description: "Closed-bomb tank volume in place of the mortar (thesis 3.5.1, 4.2.1)",
    },
    ParamSpec {
        path: "test.closed_bomb.A_tank",
        unit: "m2",
        range: POSITIVE,
        when: When::ClosedBomb,
        description: "Closed-bomb tank wall area; tank walls use the mortar.heat properties",
    },
    ParamSpec {
        path: "numerics.t_max",
        unit: "s",
        range: POSITIVE,
        when: When::Always,
        description: "End time if E4 (vent complete) is not reached",
    },
    ParamSpec {
        path: "numerics.E4_tol",
        unit: "-",
        range: OPEN_UNIT,
        when: When::Always,
        description: "E4 fires when p_PL falls below P_op (1 + E4_tol)",
    },
    ParamSpec {
        path: "numerics.rtol",
        unit: "-",
        range: RTOL,
        when: When::Always,
        description: "Default relative tolerance of the integrators",
    },
    ParamSpec {
        path: "numerics.atol",
        unit: "-",
        range: POSITIVE,
        when: When::Always,
        description: "Default absolute tolerance factor; the model scales it to each state",
    },
];

/// The schema entry of a parameter path.
pub fn spec(path: &str) -> Option<&'static ParamSpec> {
    SCHEMA.iter().find(|s| s.path == path)
}

/// The schema entry of a switch path.
pub fn option_spec(path: &str) -> Option<&'static OptionSpec> {
    OPTIONS.iter().find(|s| s.path == path)
}

/// The parameter table of `docs/input-format.md`, generated from the schema.
pub fn schema_markdown() -> String {
    let mut s = String::from("| path | SI unit | allowed | description |\n|---|---|---|---|\n");
    for p in SCHEMA {
        let when = match p.when {
            When::Always => "",
            When::ClosedBomb => " (only when `test.kind` is `closed_bomb`)",
        };
        s.push_str(&format!(
            "| `{}` | {} | {} | {}{} |\n",
            p.path,
            p.unit,
            p.range.describe(),
            p.description.replace('|', "/"),
            when
        ));
    }
    s.push_str("\n| switch | values | description |\n|---|---|---|\n");
    for o in OPTIONS {
        let values = match o.kind {
            OptionKind::Bool => "`true`, `false`".to_string(),
            OptionKind::Choice(c) => c.iter().map(|v| format!("`\"{v}\"`")).collect::<Vec<_>>().join(", "),
        };
        s.push_str(&format!("| `{}` | {} | {} |\n", o.path, values, o.description.replace('|', "/")));
    }
    s
}

/// The unit table of `docs/input-format.md`, generated from `units.rs`.
pub fn units_markdown() -> String {
    let mut s = String::from("| SI unit | also accepted |\n|---|---|\n");
    for si in units::SI_UNITS {
        let others: Vec<String> = units::accepted(si).iter().skip(1).map(|u| format!("`{u}`")).collect();
        s.push_str(&format!("| `{si}` | {} |\n", others.join(", ")));
    }
    s
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Everything that can be wrong with a device file or a path access. Every variant names the
/// file (`file`) and, where there is one, the dotted path of the field.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    Io {
        file: String,
        message: String,
    },
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    Missing {
        file: String,
        path: String,
    },
    Unknown {
        file: String,
        path: String,
        suggestion: Option<String>,
    },
    WrongType {
        file: String,
        path: String,
        expected: &'static str,
        found: &'static str,
    },
    NonFinite {
        file: String,
        path: &'static str,
    },
    OutOfRange {
        file: String,
        path: &'static str,
        value: f64,
        unit: &'static str,
        allowed: String,
        description: &'static str,
    },
    BadUnit {
        file: String,
        path: &'static str,
        unit: String,
        expected: &'static str,
    },
    /// A well-typed value that is not allowed (format tag, switch value), with a suggestion.
    BadValue {
        file: String,
        path: String,
        message: String,
    },
    /// Values that are each in range but contradict each other.
    Inconsistent {
        file: String,
        paths: Vec<&'static str>,
        message: String,
    },
    /// `get`/`set` of a path that is not a parameter (or not a switch).
    UnknownParameter {
        file: String,
        path: String,
        suggestion: Option<String>,
    },
}

impl ConfigError {
    /// The dotted path the error is about, if any.
    pub fn path(&self) -> Option<&str> {
        match self {
            ConfigError::Io { .. } | ConfigError::Syntax { .. } => None,
            ConfigError::Missing { path, .. }
            | ConfigError::Unknown { path, .. }
            | ConfigError::WrongType { path, .. }
            | ConfigError::BadValue { path, .. }
            | ConfigError::UnknownParameter { path, .. } => Some(path),
            ConfigError::NonFinite { path, .. }
            | ConfigError::OutOfRange { path, .. }
            | ConfigError::BadUnit { path, .. } => Some(path),
            ConfigError::Inconsistent { paths, .. } => paths.first().copied(),
        }
    }

    /// The file (or source name) the error is about.
    pub fn file(&self) -> &str {
        match self {
            ConfigError::Io { file, .. }
            | ConfigError::Syntax { file, .. }
            | ConfigError::Missing { file, .. }
            | ConfigError::Unknown { file, .. }
            | ConfigError::WrongType { file, .. }
            | ConfigError::NonFinite { file, .. }
            | ConfigError::OutOfRange { file, .. }
            | ConfigError::BadUnit { file, .. }
            | ConfigError::BadValue { file, .. }
            | ConfigError::Inconsistent { file, .. }
            | ConfigError::UnknownParameter { file, .. } => file,
        }
    }
}

fn did_you_mean(f: &mut fmt::Formatter<'_>, suggestion: &Option<String>) -> fmt::Result {
    match suggestion {
        Some(s) => write!(f, "; did you mean `{s}`?"),
        None => Ok(()),
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { file, message } => write!(f, "{file}: cannot read: {message}"),
            ConfigError::Syntax { file, line, column, message } => {
                write!(f, "{file}:{line}:{column}: JSON syntax error at line {line}, column {column}: {message}")
            }
            ConfigError::Missing { file, path } => write!(f, "{file}: missing field `{path}`"),
            ConfigError::Unknown { file, path, suggestion } => {
                write!(f, "{file}: unknown field `{path}`")?;
                did_you_mean(f, suggestion)
            }
            ConfigError::WrongType { file, path, expected, found } => {
                write!(f, "{file}: field `{path}`: expected {expected}, found {found}")
            }
            ConfigError::NonFinite { file, path } => {
                write!(f, "{file}: field `{path}`: value is not finite")
            }
            ConfigError::OutOfRange { file, path, value, unit, allowed, description } => write!(
                f,
                "{file}: field `{path}`: {value} {unit} is out of range (allowed: {allowed} {unit}); {description}"
            ),
            ConfigError::BadUnit { file, path, unit, expected } => write!(
                f,
                "{file}: field `{path}.unit`: `{unit}` cannot be converted to `{expected}` (accepted: {})",
                units::accepted(expected).iter().map(|u| format!("`{u}`")).collect::<Vec<_>>().join(", ")
            ),
            ConfigError::BadValue { file, path, message } => write!(f, "{file}: field `{path}`: {message}"),
            ConfigError::Inconsistent { file, paths, message } => write!(
                f,
                "{file}: inconsistent fields {}: {message}",
                paths.iter().map(|p| format!("`{p}`")).collect::<Vec<_>>().join(", ")
            ),
            ConfigError::UnknownParameter { file, path, suggestion } => {
                write!(f, "{file}: `{path}` is not a parameter of the device format")?;
                did_you_mean(f, suggestion)
            }
        }
    }
}

impl std::error::Error for ConfigError {}

/// Edit distance, for "did you mean" suggestions.
fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = Vec::with_capacity(b.len() + 1);
        cur.push(i + 1);
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The closest candidate, if it is close enough to be a plausible typo.
fn suggest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let lower = word.to_lowercase();
    let candidates: Vec<&str> = candidates.into_iter().collect();
    // An abbreviation (`legacy` for `legacy_pressure`) is a plausible slip when unambiguous.
    let prefixed: Vec<&str> =
        candidates.iter().copied().filter(|c| word.len() >= 3 && c.to_lowercase().starts_with(&lower)).collect();
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let d = if c.to_lowercase() == lower { 0 } else { levenshtein(word, c) };
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    let limit = (word.chars().count() / 3).max(2);
    best.filter(|(d, _)| *d <= limit)
        .map(|(_, c)| c.to_string())
        .or_else(|| (prefixed.len() == 1).then(|| prefixed[0].to_string()))
}

/// Suggestion for a mistyped full path: a unique parameter with the same last segment, else the
/// closest full path.
fn suggest_path<'a>(path: &str, candidates: impl Iterator<Item = &'a str> + Clone) -> Option<String> {
    let leaf = path.rsplit('.').next().unwrap_or(path);
    let same_leaf: Vec<&str> = candidates.clone().filter(|c| c.rsplit('.').next() == Some(leaf)).collect();
    if same_leaf.len() == 1 {
        return Some(same_leaf[0].to_string());
    }
    suggest(path, candidates)
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

// ---------------------------------------------------------------------------------------------
// Document access
// ---------------------------------------------------------------------------------------------

/// Follows a dotted path; on failure returns the path down to the first missing key.
fn lookup<'a>(root: &'a Value, path: &str) -> Result<&'a Value, String> {
    let mut node = root;
    let mut end = 0;
    for seg in path.split('.') {
        end += seg.len();
        node = node.as_object().and_then(|m| m.get(seg)).ok_or_else(|| path[..end].to_string())?;
        end += 1;
    }
    Ok(node)
}

fn lookup_mut<'a>(root: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    let mut node = root;
    for seg in path.split('.') {
        node = node.as_object_mut()?.get_mut(seg)?;
    }
    Some(node)
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Keys a group may contain, from the schema: the next segment of every path below `prefix`.
fn children(prefix: &str) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    if prefix.is_empty() {
        out.extend_from_slice(META_KEYS);
    }
    let all = SCHEMA.iter().map(|s| s.path).chain(OPTIONS.iter().map(|o| o.path));
    for p in all {
        let rest = if prefix.is_empty() { Some(p) } else { p.strip_prefix(prefix).and_then(|r| r.strip_prefix('.')) };
        if let Some(rest) = rest {
            let seg = rest.split('.').next().unwrap_or(rest);
            if !out.contains(&seg) {
                out.push(seg);
            }
        }
    }
    out
}

/// Keys starting with `_` are comments, ignored anywhere (and kept on write-back).
fn is_comment(key: &str) -> bool {
    key.starts_with('_')
}

/// The value of one parameter as written and converted.
struct ParamValue {
    written_value: f64,
    written_unit: String,
    si: f64,
}

/// One parameter, as listed by [`DeviceConfig::resolved`] for archives.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedParam {
    pub path: &'static str,
    /// Value in `unit` (SI).
    pub value: f64,
    pub unit: &'static str,
    /// The value and unit as written in the file.
    pub written_value: f64,
    pub written_unit: String,
    /// The file's description if it has one, else the schema's.
    pub description: String,
    /// The file's `source` entry ("" when absent).
    pub source: String,
}

/// A switch value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OptionValue {
    Bool(bool),
    Choice(String),
}

/// A validated device file. Every parameter it holds is present, well typed, in a known unit and
/// in range, and the whole passes [`Device::from_config`].
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceConfig {
    source: String,
    root: Value,
}

impl DeviceConfig {
    /// Parses and validates a device file; `source` names it in messages (a path, or
    /// [`REFERENCE_SOURCE`]).
    pub fn from_json_str(text: &str, source: &str) -> Result<DeviceConfig, ConfigError> {
        let root: Value = serde_json::from_str(text).map_err(|e| ConfigError::Syntax {
            file: source.to_string(),
            line: e.line(),
            column: e.column(),
            message: strip_position(&e.to_string()),
        })?;
        DeviceConfig::from_value(root, source)
    }

    /// Validates a document already in memory (e.g. the reference edited into another test
    /// configuration).
    pub fn from_value(root: Value, source: &str) -> Result<DeviceConfig, ConfigError> {
        let cfg = DeviceConfig { source: source.to_string(), root };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and parses a device file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<DeviceConfig, ConfigError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { file: name.clone(), message: e.to_string() })?;
        DeviceConfig::from_json_str(&text, &name)
    }

    /// The embedded reference device.
    pub fn reference() -> DeviceConfig {
        // The embedded file is checked by the tests, so failing here is a build defect.
        DeviceConfig::from_json_str(REFERENCE_JSON, REFERENCE_SOURCE)
            .unwrap_or_else(|e| panic!("embedded reference device is invalid: {e}"))
    }

    /// The file path or source name given at parse time.
    pub fn source_name(&self) -> &str {
        &self.source
    }

    pub fn name(&self) -> &str {
        self.root.get("name").and_then(Value::as_str).unwrap_or("")
    }

    pub fn description(&self) -> &str {
        self.root.get("description").and_then(Value::as_str).unwrap_or("")
    }

    /// The document as written (kept in sync by `set`).
    pub fn as_value(&self) -> &Value {
        &self.root
    }

    /// The document as pretty JSON; parsing it gives back an identical configuration.
    pub fn to_json(&self) -> String {
        // Serialising a `Value` cannot fail: its map keys are strings.
        let mut s = serde_json::to_string_pretty(&self.root).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The test configuration.
    pub fn test_kind(&self) -> TestKind {
        let kind = lookup(&self.root, "test.kind").ok().and_then(Value::as_str).unwrap_or("");
        TestKind::from_name(kind).unwrap_or(TestKind::Deployment)
    }

    fn applies(&self, s: &ParamSpec) -> bool {
        match s.when {
            When::Always => true,
            When::ClosedBomb => self.test_kind() == TestKind::ClosedBomb,
        }
    }

    /// The parameters this configuration holds (those of the schema that apply to its test
    /// kind), in file order.
    pub fn paths(&self) -> Vec<&'static ParamSpec> {
        SCHEMA.iter().filter(|s| self.applies(s)).collect()
    }

    fn unknown_parameter(&self, path: &str) -> ConfigError {
        ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, SCHEMA.iter().map(|s| s.path)),
        }
    }

    /// A parameter's value in its SI unit.
    pub fn get(&self, path: &str) -> Result<f64, ConfigError> {
        let s = spec(path).ok_or_else(|| self.unknown_parameter(path))?;
        Ok(self.read_param(s)?.si)
    }

    /// Sets a parameter to `value_si` (in its SI unit), after checking it is finite and in
    /// range. The file then holds the value in SI with its SI unit, keeping its description and
    /// source. Cross-parameter consistency is checked by [`Device::from_config`], so a sweep may
    /// pass through intermediate states.
    pub fn set(&mut self, path: &str, value_si: f64) -> Result<(), ConfigError> {
        let s = spec(path).ok_or_else(|| self.unknown_parameter(path))?;
        self.check_value(s, value_si)?;
        if !self.applies(s) {
            return Err(ConfigError::Missing { file: self.source.clone(), path: path.to_string() });
        }
        let number = if s.range.integer {
            // In range, so a small whole number: exact as an integer.
            Value::from(value_si as i64)
        } else {
            Value::from(value_si)
        };
        let file = self.source.clone();
        let node = lookup_mut(&mut self.root, path).and_then(Value::as_object_mut);
        let Some(obj) = node else {
            return Err(ConfigError::Missing { file, path: path.to_string() });
        };
        obj.insert("value".to_string(), number);
        obj.insert("unit".to_string(), Value::from(s.unit));
        Ok(())
    }

    /// A switch's value.
    pub fn get_option(&self, path: &str) -> Result<OptionValue, ConfigError> {
        let o = option_spec(path).ok_or_else(|| ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, OPTIONS.iter().map(|o| o.path)),
        })?;
        self.read_option(o)
    }

    /// Sets a switch. Unlike `set`, the whole configuration is re-validated and left unchanged
    /// on error, because a switch changes which fields must exist (a closed bomb needs its
    /// tank); to change `test.kind` to or from `closed_bomb`, edit the document and use
    /// [`DeviceConfig::from_value`].
    pub fn set_option(&mut self, path: &str, value: OptionValue) -> Result<(), ConfigError> {
        let o = option_spec(path).ok_or_else(|| ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, OPTIONS.iter().map(|o| o.path)),
        })?;
        let v = match value {
            OptionValue::Bool(b) => Value::Bool(b),
            OptionValue::Choice(c) => Value::String(c),
        };
        self.check_option(o, &v)?;
        let (group, key) = path.rsplit_once('.').unwrap_or(("", path));
        let mut root = self.root.clone();
        let Some(m) = lookup_mut(&mut root, group).and_then(Value::as_object_mut) else {
            return Err(ConfigError::Missing { file: self.source.clone(), path: group.to_string() });
        };
        m.insert(key.to_string(), v);
        *self = DeviceConfig::from_value(root, &self.source)?;
        Ok(())
    }

    /// Every parameter with its SI value, unit, description and source, for archives.
    pub fn resolved(&self) -> Result<Vec<ResolvedParam>, ConfigError> {
        self.paths()
            .into_iter()
            .map(|s| {
                let pv = self.read_param(s)?;
                let text = |key: &str| {
                    lookup(&self.root, s.path).ok().and_then(|n| n.get(key)).and_then(Value::as_str).map(str::to_string)
                };
                Ok(ResolvedParam {
                    path: s.path,
                    value: pv.si,
                    unit: s.unit,
                    written_value: pv.written_value,
                    written_unit: pv.written_unit,
                    description: text("description").unwrap_or_else(|| s.description.to_string()),
                    source: text("source").unwrap_or_default(),
                })
            })
            .collect()
    }

    // ---- validation ----------------------------------------------------------------------

    fn validate(&self) -> Result<(), ConfigError> {
        let file = || self.source.clone();
        if !self.root.is_object() {
            return Err(ConfigError::WrongType {
                file: file(),
                path: "(document)".to_string(),
                expected: "an object",
                found: type_name(&self.root),
            });
        }
        // Unknown keys first: a typo shows up as both unknown and missing, and the unknown one
        // carries the suggestion.
        self.check_unknown(&self.root, "")?;
        match self.root.get("format") {
            None => return Err(ConfigError::Missing { file: file(), path: "format".to_string() }),
            Some(Value::String(s)) if s == FORMAT => {}
            Some(Value::String(s)) => {
                return Err(ConfigError::BadValue {
                    file: file(),
                    path: "format".to_string(),
                    message: format!("`{s}` is not a supported format (expected `{FORMAT}`)"),
                })
            }
            Some(v) => {
                return Err(ConfigError::WrongType {
                    file: file(),
                    path: "format".to_string(),
                    expected: "a string",
                    found: type_name(v),
                })
            }
        }
        for (key, required) in [("name", true), ("description", false)] {
            match self.root.get(key) {
                None if required => return Err(ConfigError::Missing { file: file(), path: key.to_string() }),
                None | Some(Value::String(_)) => {}
                Some(v) => {
                    return Err(ConfigError::WrongType {
                        file: file(),
                        path: key.to_string(),
                        expected: "a string",
                        found: type_name(v),
                    })
                }
            }
        }
        for o in OPTIONS {
            self.read_option(o)?;
        }
        let closed_bomb = self.test_kind() == TestKind::ClosedBomb;
        if !closed_bomb && lookup(&self.root, "test.closed_bomb").is_ok() {
            return Err(ConfigError::BadValue {
                file: file(),
                path: "test.closed_bomb".to_string(),
                message: "the tank group is allowed only when `test.kind` is \"closed_bomb\"".to_string(),
            });
        }
        for s in self.paths() {
            self.read_param(s)?;
        }
        Device::from_config(self).map(|_| ())
    }

    fn check_unknown(&self, node: &Value, prefix: &str) -> Result<(), ConfigError> {
        let Some(map) = node.as_object() else {
            return Ok(());
        };
        let known = children(prefix);
        for (key, value) in map {
            if is_comment(key) {
                continue;
            }
            let path = join(prefix, key);
            if !known.contains(&key.as_str()) {
                return Err(ConfigError::Unknown {
                    file: self.source.clone(),
                    path,
                    suggestion: suggest(key, known.iter().copied()),
                });
            }
            if spec(&path).is_some() {
                self.check_param_keys(value, &path)?;
            } else if option_spec(&path).is_none() && !(prefix.is_empty() && META_KEYS.contains(&key.as_str())) {
                if !value.is_object() {
                    return Err(ConfigError::WrongType {
                        file: self.source.clone(),
                        path,
                        expected: "an object (a group)",
                        found: type_name(value),
                    });
                }
                self.check_unknown(value, &path)?;
            }
        }
        Ok(())
    }

    fn check_param_keys(&self, value: &Value, path: &str) -> Result<(), ConfigError> {
        let Some(map) = value.as_object() else {
            return Err(ConfigError::WrongType {
                file: self.source.clone(),
                path: path.to_string(),
                expected: "an object {\"value\": number, \"unit\": string}",
                found: type_name(value),
            });
        };
        for key in map.keys() {
            if !is_comment(key) && !PARAM_KEYS.contains(&key.as_str()) {
                return Err(ConfigError::Unknown {
                    file: self.source.clone(),
                    path: join(path, key),
                    suggestion: suggest(key, PARAM_KEYS.iter().copied()),
                });
            }
        }
        Ok(())
    }

    fn check_value(&self, s: &'static ParamSpec, si: f64) -> Result<(), ConfigError> {
        if !si.is_finite() {
            return Err(ConfigError::NonFinite { file: self.source.clone(), path: s.path });
        }
        if !s.range.contains(si) {
            return Err(ConfigError::OutOfRange {
                file: self.source.clone(),
                path: s.path,
                value: si,
                unit: s.unit,
                allowed: s.range.describe(),
                description: s.description,
            });
        }
        Ok(())
    }

    fn read_param(&self, s: &'static ParamSpec) -> Result<ParamValue, ConfigError> {
        let file = || self.source.clone();
        let node = lookup(&self.root, s.path).map_err(|path| ConfigError::Missing { file: file(), path })?;
        let map: &Map<String, Value> = node.as_object().ok_or_else(|| ConfigError::WrongType {
            file: file(),
            path: s.path.to_string(),
            expected: "an object {\"value\": number, \"unit\": string}",
            found: type_name(node),
        })?;
        let field =
            |key: &str| map.get(key).ok_or_else(|| ConfigError::Missing { file: file(), path: join(s.path, key) });
        let wrong = |key: &str, expected: &'static str, v: &Value| ConfigError::WrongType {
            file: file(),
            path: join(s.path, key),
            expected,
            found: type_name(v),
        };
        let v = field("value")?;
        let written_value = v.as_f64().ok_or_else(|| wrong("value", "a number", v))?;
        let u = field("unit")?;
        let written_unit = u.as_str().ok_or_else(|| wrong("unit", "a string", u))?;
        for key in ["description", "source"] {
            if let Some(t) = map.get(key) {
                if !t.is_string() {
                    return Err(wrong(key, "a string", t));
                }
            }
        }
        let si = units::to_si(written_value, written_unit, s.unit).ok_or_else(|| ConfigError::BadUnit {
            file: file(),
            path: s.path,
            unit: written_unit.to_string(),
            expected: s.unit,
        })?;
        self.check_value(s, si)?;
        Ok(ParamValue { written_value, written_unit: written_unit.to_string(), si })
    }

    fn check_option(&self, o: &OptionSpec, v: &Value) -> Result<(), ConfigError> {
        let wrong = |expected| ConfigError::WrongType {
            file: self.source.clone(),
            path: o.path.to_string(),
            expected,
            found: type_name(v),
        };
        match o.kind {
            OptionKind::Bool => v.as_bool().map(|_| ()).ok_or_else(|| wrong("a boolean")),
            OptionKind::Choice(allowed) => {
                let s = v.as_str().ok_or_else(|| wrong("a string"))?;
                if allowed.contains(&s) {
                    return Ok(());
                }
                let mut message = format!(
                    "`{s}` is not one of {}",
                    allowed.iter().map(|a| format!("\"{a}\"")).collect::<Vec<_>>().join(", ")
                );
                if let Some(sug) = suggest(s, allowed.iter().copied()) {
                    message.push_str(&format!("; did you mean \"{sug}\"?"));
                }
                Err(ConfigError::BadValue { file: self.source.clone(), path: o.path.to_string(), message })
            }
        }
    }

    fn read_option(&self, o: &OptionSpec) -> Result<OptionValue, ConfigError> {
        let v = lookup(&self.root, o.path).map_err(|path| ConfigError::Missing { file: self.source.clone(), path })?;
        self.check_option(o, v)?;
        Ok(match v {
            Value::Bool(b) => OptionValue::Bool(*b),
            other => OptionValue::Choice(other.as_str().unwrap_or("").to_string()),
        })
    }
}

/// serde_json appends " at line L column C"; the position is reported separately.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// The typed device
// ---------------------------------------------------------------------------------------------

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

impl TestKind {
    pub fn from_name(name: &str) -> Option<TestKind> {
        match name {
            "deployment" => Some(TestKind::Deployment),
            "ejection" => Some(TestKind::Ejection),
            "closed_bomb" => Some(TestKind::ClosedBomb),
            "flight" => Some(TestKind::Flight),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            TestKind::Deployment => "deployment",
            TestKind::Ejection => "ejection",
            TestKind::ClosedBomb => "closed_bomb",
            TestKind::Flight => "flight",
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

/// Propellant (thesis Table 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Propellant {
    pub load_mass_kg: f64,
    /// Solid density: the free GG volume uses it (docs/model.md §16.2).
    pub solid_density_kg_m3: f64,
    /// Isochoric adiabatic flame temperature T_v.
    pub flame_temperature_k: f64,
    pub molar_mass_kg_mol: f64,
    pub gamma: f64,
    pub covolume_m3_kg: f64,
    pub beta0_m_s: f64,
    pub sigma_t_per_k: f64,
    pub burn_exponent: f64,
    pub p_ref_pa: f64,
    pub t0_burn_k: f64,
    pub ignition_temperature_k: f64,
    pub activation_energy_j_mol: f64,
    /// Emissivity of the combustion gas, used in the GG and the plenum.
    pub gas_emissivity: f64,
}

/// Grain geometry (thesis Table 6); always 7 perforations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grain {
    pub n_perf: u32,
    pub outer_diameter_m: f64,
    pub perforation_diameter_m: f64,
    pub length_m: f64,
}

/// Initiators (thesis Table 1) as an equivalent gas released at a constant rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Initiators {
    pub n_init: u32,
    pub function_time_s: f64,
    pub delay_s: f64,
    /// Per initiator.
    pub gas_mass_kg: f64,
    pub gas_temperature_k: f64,
    pub molar_mass_kg_mol: f64,
    pub gamma: f64,
    pub covolume_m3_kg: f64,
    /// Per initiator; read only by [`InitiatorModel::LegacyPressure`].
    pub legacy_pressure_pa: f64,
}

/// Combustion and post-combustion chambers and the burst disk (thesis Tables 2, 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chamber {
    /// Combustion chamber volume V_cc, propellant included.
    pub combustion_volume_m3: f64,
    pub combustion_wall_area_m2: f64,
    pub post_volume_m3: f64,
    pub post_wall_area_m2: f64,
    pub p_burst_pa: f64,
    pub burst_open_time_s: f64,
}

/// GG-to-plenum orifices (thesis Table 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orifices {
    pub n_orifices: u32,
    pub orifice_diameter_m: f64,
    pub cd: f64,
}

/// Heat transfer to a lumped wall (thesis Tables 5, 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallHeat {
    pub hc_w_m2k: f64,
    pub wall_emissivity: f64,
    pub wall_density_kg_m3: f64,
    pub wall_specific_heat_j_kgk: f64,
    pub wall_thickness_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GasGenerator {
    pub propellant: Propellant,
    pub grain: Grain,
    pub initiators: Initiators,
    pub chamber: Chamber,
    pub orifices: Orifices,
    pub heat: WallHeat,
}

/// Mortar tube (thesis Table 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tube {
    /// Bore = piston = pack diameter.
    pub bore_diameter_m: f64,
    pub plenum_length0_m: f64,
    pub stroke_m: f64,
}

/// Piston (sabot) (thesis Table 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piston {
    pub mass_kg: f64,
    pub skirt_m: f64,
    pub cd: f64,
}

/// Piston O-rings (thesis Table 9, eq 2.37).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seals {
    pub modulus_pa: f64,
    pub squeeze_m: f64,
    pub cross_section_m: f64,
    /// Per ring.
    pub contact_area_m2: f64,
    pub mu: f64,
    /// Travel at which the top ring leaves the bore (thesis l_2).
    pub top_exit_m: f64,
    /// Travel at which the bottom ring leaves the bore (thesis l_1).
    pub bottom_exit_m: f64,
}

/// Parachute pack (thesis Table 11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pack {
    pub mass_kg: f64,
    pub length_m: f64,
    pub spring_c_n: f64,
    pub spring_k_per_m: f64,
    pub damping_n_s_m: f64,
    pub wall_mu: f64,
    pub nu: f64,
}

/// Lid (thesis Table 10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lid {
    pub mass_kg: f64,
    pub diameter_m: f64,
    pub cd: f64,
}

/// Shear pins (thesis Table 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShearPins {
    pub n_pins: u32,
    pub f_pin_n: f64,
    pub f_preload_n: f64,
}

/// Plenum vent after E3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vent {
    pub skirt_gap_m: f64,
    pub cd: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mortar {
    pub tube: Tube,
    pub piston: Piston,
    pub seals: Seals,
    pub pack: Pack,
    pub lid: Lid,
    pub shear_pins: ShearPins,
    pub heat: WallHeat,
    pub vent: Vent,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ambient {
    pub pressure_pa: f64,
    pub temperature_k: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    pub molar_mass_kg_mol: f64,
    pub gamma: f64,
    pub covolume_m3_kg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity {
    pub g_m_s2: f64,
    /// From the vertical; gravity along the axis is g cos(angle).
    pub flight_path_angle_rad: f64,
}

/// Thesis Tables 12-14.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    /// Operation; its temperature is also the propellant conditioning temperature.
    pub operation: Ambient,
    /// Assembly: the gas sealed into the GG.
    pub assembly: Ambient,
    pub air: Air,
    pub gravity: Gravity,
}

/// Closed-bomb tank; its walls use the mortar's heat properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tank {
    pub volume_m3: f64,
    pub wall_area_m2: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestSetup {
    pub kind: TestKind,
    pub ground: bool,
    /// Present exactly when `kind` is [`TestKind::ClosedBomb`].
    pub tank: Option<Tank>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Numerics {
    pub t_max_s: f64,
    pub e4_tol: f64,
    pub rtol: f64,
    pub atol: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelOptions {
    pub initiator_model: InitiatorModel,
    pub piston_capture: bool,
    pub heat_loss: bool,
    pub radiation: bool,
}

/// The validated device in SI units, as the model reads it. Derived quantities (areas, gas
/// constants, initial states) are not stored: the model derives them.
#[derive(Debug, Clone, PartialEq)]
pub struct Device {
    pub name: String,
    pub gas_generator: GasGenerator,
    pub mortar: Mortar,
    pub environment: Environment,
    pub test: TestSetup,
    pub numerics: Numerics,
    pub model: ModelOptions,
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
        let p = |path: &str| cfg.get(path);
        // Counts are validated as small whole numbers by their ranges.
        let n = |path: &str| cfg.get(path).map(|v| v as u32);
        let flag = |path: &str| match cfg.get_option(path)? {
            OptionValue::Bool(b) => Ok(b),
            OptionValue::Choice(_) => Err(ConfigError::WrongType {
                file: cfg.source.clone(),
                path: path.to_string(),
                expected: "a boolean",
                found: "a string",
            }),
        };
        let choice = |path: &str| match cfg.get_option(path)? {
            OptionValue::Choice(c) => Ok(c),
            OptionValue::Bool(_) => Err(ConfigError::WrongType {
                file: cfg.source.clone(),
                path: path.to_string(),
                expected: "a string",
                found: "a boolean",
            }),
        };
        let wall = |g: &str, s: &str| -> Result<WallHeat, ConfigError> {
            Ok(WallHeat {
                hc_w_m2k: p(&format!("{g}.heat.hc_{s}"))?,
                wall_emissivity: p(&format!("{g}.heat.eps_{s}"))?,
                wall_density_kg_m3: p(&format!("{g}.heat.rho_wall_{s}"))?,
                wall_specific_heat_j_kgk: p(&format!("{g}.heat.c_wall_{s}"))?,
                wall_thickness_m: p(&format!("{g}.heat.s_wall_{s}"))?,
            })
        };
        let kind = TestKind::from_name(&choice("test.kind")?).unwrap_or(TestKind::Deployment);
        let initiator_model = if choice("model.initiator_model")? == "legacy_pressure" {
            InitiatorModel::LegacyPressure
        } else {
            InitiatorModel::Source
        };
        let tank = if kind == TestKind::ClosedBomb {
            Some(Tank { volume_m3: p("test.closed_bomb.V_tank")?, wall_area_m2: p("test.closed_bomb.A_tank")? })
        } else {
            None
        };
        let d = Device {
            name: cfg.name().to_string(),
            gas_generator: GasGenerator {
                propellant: Propellant {
                    load_mass_kg: p("gas_generator.propellant.m_load")?,
                    solid_density_kg_m3: p("gas_generator.propellant.rho_prop")?,
                    flame_temperature_k: p("gas_generator.propellant.T_v")?,
                    molar_mass_kg_mol: p("gas_generator.propellant.M_prop")?,
                    gamma: p("gas_generator.propellant.gamma_prop")?,
                    covolume_m3_kg: p("gas_generator.propellant.b_prop")?,
                    beta0_m_s: p("gas_generator.propellant.beta0")?,
                    sigma_t_per_k: p("gas_generator.propellant.sigma_T")?,
                    burn_exponent: p("gas_generator.propellant.alpha_burn")?,
                    p_ref_pa: p("gas_generator.propellant.P_ref")?,
                    t0_burn_k: p("gas_generator.propellant.T0_burn")?,
                    ignition_temperature_k: p("gas_generator.propellant.T_ig")?,
                    activation_energy_j_mol: p("gas_generator.propellant.Ea")?,
                    gas_emissivity: p("gas_generator.propellant.eps_gas")?,
                },
                grain: Grain {
                    n_perf: n("gas_generator.grain.N_perf")?,
                    outer_diameter_m: p("gas_generator.grain.D_grain")?,
                    perforation_diameter_m: p("gas_generator.grain.d_perf")?,
                    length_m: p("gas_generator.grain.L_grain")?,
                },
                initiators: Initiators {
                    n_init: n("gas_generator.initiators.n_init")?,
                    function_time_s: p("gas_generator.initiators.t_init")?,
                    delay_s: p("gas_generator.initiators.t_delay")?,
                    gas_mass_kg: p("gas_generator.initiators.m_init_gas")?,
                    gas_temperature_k: p("gas_generator.initiators.T_init")?,
                    molar_mass_kg_mol: p("gas_generator.initiators.M_init")?,
                    gamma: p("gas_generator.initiators.gamma_init")?,
                    covolume_m3_kg: p("gas_generator.initiators.b_init")?,
                    legacy_pressure_pa: p("gas_generator.initiators.P_init")?,
                },
                chamber: Chamber {
                    combustion_volume_m3: p("gas_generator.chamber.V_cc")?,
                    combustion_wall_area_m2: p("gas_generator.chamber.A_cc")?,
                    post_volume_m3: p("gas_generator.chamber.V_pcc")?,
                    post_wall_area_m2: p("gas_generator.chamber.A_pcc")?,
                    p_burst_pa: p("gas_generator.chamber.P_burst")?,
                    burst_open_time_s: p("gas_generator.chamber.tau_burst")?,
                },
                orifices: Orifices {
                    n_orifices: n("gas_generator.orifices.n_orifices")?,
                    orifice_diameter_m: p("gas_generator.orifices.D_orifice")?,
                    cd: p("gas_generator.orifices.Cd")?,
                },
                heat: wall("gas_generator", "GG")?,
            },
            mortar: Mortar {
                tube: Tube {
                    bore_diameter_m: p("mortar.tube.D_bore")?,
                    plenum_length0_m: p("mortar.tube.L_PL0")?,
                    stroke_m: p("mortar.tube.Sm")?,
                },
                piston: Piston {
                    mass_kg: p("mortar.piston.m_piston")?,
                    skirt_m: p("mortar.piston.skirt")?,
                    cd: p("mortar.piston.Cd_piston")?,
                },
                seals: Seals {
                    modulus_pa: p("mortar.seals.E_seal")?,
                    squeeze_m: p("mortar.seals.delta_seal")?,
                    cross_section_m: p("mortar.seals.d_seal")?,
                    contact_area_m2: p("mortar.seals.A_seal")?,
                    mu: p("mortar.seals.mu_seal")?,
                    top_exit_m: p("mortar.seals.l2")?,
                    bottom_exit_m: p("mortar.seals.l1")?,
                },
                pack: Pack {
                    mass_kg: p("mortar.pack.m_pack")?,
                    length_m: p("mortar.pack.L_pack")?,
                    spring_c_n: p("mortar.pack.C_pack")?,
                    spring_k_per_m: p("mortar.pack.k_pack")?,
                    damping_n_s_m: p("mortar.pack.c_pack")?,
                    wall_mu: p("mortar.pack.mu_pack")?,
                    nu: p("mortar.pack.nu_pack")?,
                },
                lid: Lid {
                    mass_kg: p("mortar.lid.m_lid")?,
                    diameter_m: p("mortar.lid.D_lid")?,
                    cd: p("mortar.lid.Cd_lid")?,
                },
                shear_pins: ShearPins {
                    n_pins: n("mortar.shear_pins.N_pins")?,
                    f_pin_n: p("mortar.shear_pins.F_pin")?,
                    f_preload_n: p("mortar.shear_pins.F_preload")?,
                },
                heat: wall("mortar", "PL")?,
                vent: Vent { skirt_gap_m: p("mortar.vent.skirt_gap")?, cd: p("mortar.vent.Cd_vent")? },
            },
            environment: Environment {
                operation: Ambient {
                    pressure_pa: p("environment.operation.P_op")?,
                    temperature_k: p("environment.operation.T_op")?,
                },
                assembly: Ambient {
                    pressure_pa: p("environment.assembly.P_as")?,
                    temperature_k: p("environment.assembly.T_as")?,
                },
                air: Air {
                    molar_mass_kg_mol: p("environment.air.M_air")?,
                    gamma: p("environment.air.gamma_air")?,
                    covolume_m3_kg: p("environment.air.b_air")?,
                },
                gravity: Gravity {
                    g_m_s2: p("environment.gravity.g")?,
                    flight_path_angle_rad: p("environment.gravity.flight_path_angle")?,
                },
            },
            test: TestSetup { kind, ground: flag("test.ground")?, tank },
            numerics: Numerics {
                t_max_s: p("numerics.t_max")?,
                e4_tol: p("numerics.E4_tol")?,
                rtol: p("numerics.rtol")?,
                atol: p("numerics.atol")?,
            },
            model: ModelOptions {
                initiator_model,
                piston_capture: flag("model.piston_capture")?,
                heat_loss: flag("model.heat_loss")?,
                radiation: flag("model.radiation")?,
            },
        };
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
        if self.test.kind == TestKind::Flight && self.test.ground {
            return fail(&["test.kind", "test.ground"], "a flight has no ground: set test.ground to false".to_string());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = include_str!("../../docs/input-format.md");

    fn reference_value() -> Value {
        serde_json::from_str(REFERENCE_JSON).unwrap()
    }

    fn parse(v: &Value) -> Result<DeviceConfig, ConfigError> {
        DeviceConfig::from_json_str(&v.to_string(), "test.json")
    }

    fn edit(path: &str, f: impl FnOnce(&mut Value)) -> Value {
        let mut v = reference_value();
        f(lookup_mut(&mut v, path).unwrap());
        v
    }

    fn remove(path: &str) -> Value {
        let (group, key) = path.rsplit_once('.').unwrap();
        edit(group, |g| {
            g.as_object_mut().unwrap().remove(key).unwrap();
        })
    }

    fn closed_bomb() -> Value {
        let mut v = edit("test", |t| {
            t["kind"] = Value::from("closed_bomb");
            t["ground"] = Value::from(false);
        });
        v["test"]["closed_bomb"] = serde_json::json!({
            "V_tank": {"value": 250, "unit": "cm3", "source": "chosen: small tank"},
            "A_tank": {"value": 250, "unit": "cm2"}
        });
        v
    }

    #[test]
    fn reference_parses_into_device() {
        let cfg = DeviceConfig::reference();
        assert_eq!(cfg.name(), "reference");
        assert_eq!(cfg.source_name(), REFERENCE_SOURCE);
        let d = Device::from_config(&cfg).unwrap();
        assert_eq!(d.gas_generator.orifices.n_orifices, 8);
        assert_eq!(d.gas_generator.grain.n_perf, 7);
        assert_eq!(d.gas_generator.initiators.n_init, 2);
        assert_eq!(d.gas_generator.propellant.load_mass_kg, 0.00801);
        assert_eq!(d.mortar.tube.bore_diameter_m, 0.09);
        assert_eq!(d.test.kind, TestKind::Deployment);
        assert!(d.test.ground && d.test.tank.is_none());
        assert_eq!(d.model.initiator_model, InitiatorModel::Source);
        assert!(!d.model.piston_capture && d.model.heat_loss && d.model.radiation);
        assert_eq!(d, Device::reference());
    }

    #[test]
    fn reference_file_is_written_as_to_json_writes_it() {
        assert_eq!(DeviceConfig::reference().to_json(), REFERENCE_JSON);
    }

    #[test]
    fn round_trip_keeps_what_was_written() {
        let v = edit("gas_generator.propellant.m_load", |p| {
            p["value"] = Value::from(8.01);
            p["unit"] = Value::from("g");
            p["_note"] = Value::from("comments survive");
        });
        let cfg = parse(&v).unwrap();
        let again = DeviceConfig::from_json_str(&cfg.to_json(), "again.json").unwrap();
        assert_eq!(again.as_value(), &v);
        assert_eq!(again.to_json(), cfg.to_json());
        assert!(cfg.to_json().contains("\"unit\": \"g\""));
    }

    #[test]
    fn unit_conversion_to_si() {
        let v = edit("gas_generator.propellant.m_load", |p| {
            p["value"] = Value::from(8.01);
            p["unit"] = Value::from("g");
        });
        let cfg = parse(&v).unwrap();
        let m = cfg.get("gas_generator.propellant.m_load").unwrap();
        assert!((m - 0.00801).abs() <= 1e-15 * 0.00801, "{m}");
        let v = edit("environment.operation.T_op", |p| {
            p["value"] = Value::from(-40.0);
            p["unit"] = Value::from("degC");
        });
        let t = parse(&v).unwrap().get("environment.operation.T_op").unwrap();
        assert!((t - 233.15).abs() < 1e-12);
        let v = edit("gas_generator.chamber.P_burst", |p| {
            p["value"] = Value::from(30);
            p["unit"] = Value::from("MPa");
        });
        let cfg = parse(&v).unwrap();
        assert_eq!(cfg.get("gas_generator.chamber.P_burst").unwrap(), 30e6);
        let r = cfg.resolved().unwrap().into_iter().find(|r| r.path == "gas_generator.chamber.P_burst").unwrap();
        assert_eq!((r.value, r.unit, r.written_value), (30e6, "Pa", 30.0));
        assert_eq!(r.written_unit, "MPa");
    }

    #[test]
    fn unconvertible_unit_is_an_error() {
        let v = edit("gas_generator.propellant.m_load", |p| {
            p["unit"] = Value::from("mm");
        });
        let e = parse(&v).unwrap_err();
        assert!(matches!(e, ConfigError::BadUnit { path: "gas_generator.propellant.m_load", .. }));
        let msg = e.to_string();
        assert!(msg.contains("test.json") && msg.contains("`mm`") && msg.contains("`g`"), "{msg}");
    }

    #[test]
    fn missing_field_names_its_path() {
        let e = parse(&remove("gas_generator.chamber.V_cc")).unwrap_err();
        assert_eq!(e.path(), Some("gas_generator.chamber.V_cc"));
        assert!(matches!(e, ConfigError::Missing { .. }));
        assert!(e.to_string().contains("test.json: missing field `gas_generator.chamber.V_cc`"));
        let e = parse(&remove("mortar.lid")).unwrap_err();
        assert_eq!(e.path(), Some("mortar.lid"));
        let e = parse(&remove("mortar.lid.m_lid.unit")).unwrap_err();
        assert_eq!(e.path(), Some("mortar.lid.m_lid.unit"));
        let e = parse(&remove("model.heat_loss")).unwrap_err();
        assert_eq!(e.path(), Some("model.heat_loss"));
    }

    #[test]
    fn unknown_field_names_its_path_and_suggests() {
        let v = edit("gas_generator.chamber", |c| {
            let m = c.as_object_mut().unwrap();
            let p = m.remove("V_cc").unwrap();
            m.insert("V_c".to_string(), p);
        });
        let e = parse(&v).unwrap_err();
        assert_eq!(
            e,
            ConfigError::Unknown {
                file: "test.json".to_string(),
                path: "gas_generator.chamber.V_c".to_string(),
                suggestion: Some("V_cc".to_string()),
            }
        );
        assert!(e.to_string().contains("did you mean `V_cc`?"));
        let mut v = reference_value();
        let m = v.as_object_mut().unwrap().remove("mortar").unwrap();
        v.as_object_mut().unwrap().insert("mortr".to_string(), m);
        let e = parse(&v).unwrap_err();
        assert_eq!(e.path(), Some("mortr"));
        assert!(e.to_string().contains("did you mean `mortar`?"), "{e}");
        let v = edit("mortar.lid.m_lid", |p| p["valeu"] = Value::from(1.0));
        let e = parse(&v).unwrap_err();
        assert_eq!(e.path(), Some("mortar.lid.m_lid.valeu"));
        assert!(e.to_string().contains("did you mean `value`?"));
        let v = edit("mortar", |p| p["zzzzzz"] = Value::from(1.0));
        assert!(matches!(parse(&v), Err(ConfigError::Unknown { suggestion: None, .. })));
    }

    #[test]
    fn out_of_range_values_are_rejected() {
        let cases: &[(&str, f64)] = &[
            ("gas_generator.orifices.Cd", 1.2),
            ("gas_generator.orifices.Cd", 0.0),
            ("mortar.pack.m_pack", -2.5),
            ("gas_generator.propellant.gamma_prop", 1.0),
            ("gas_generator.grain.N_perf", 5.0),
            ("gas_generator.orifices.n_orifices", 8.5),
            ("gas_generator.initiators.n_init", 0.0),
        ];
        for &(path, value) in cases {
            let v = edit(path, |p| p["value"] = Value::from(value));
            let e = parse(&v).unwrap_err();
            assert!(matches!(e, ConfigError::OutOfRange { .. }), "{path}: {e}");
            assert_eq!(e.path(), Some(path));
        }
        let v = edit("gas_generator.grain.N_perf", |p| p["value"] = Value::from(19));
        let msg = parse(&v).unwrap_err().to_string();
        assert!(msg.contains("integer 7") && msg.contains("7-perforation"), "{msg}");
    }

    #[test]
    fn wrong_types_are_rejected() {
        let v = edit("mortar.lid.m_lid", |p| p["value"] = Value::from("heavy"));
        let e = parse(&v).unwrap_err();
        assert_eq!(e.path(), Some("mortar.lid.m_lid.value"));
        assert!(e.to_string().contains("expected a number, found a string"));
        let v = edit("mortar.lid", |p| p["m_lid"] = Value::from(0.12));
        assert!(matches!(parse(&v), Err(ConfigError::WrongType { .. })));
        let v = edit("mortar", |p| p["lid"] = Value::from(0.12));
        assert_eq!(parse(&v).unwrap_err().path(), Some("mortar.lid"));
        let v = edit("test", |p| p["ground"] = Value::from("yes"));
        assert_eq!(parse(&v).unwrap_err().path(), Some("test.ground"));
        assert!(matches!(DeviceConfig::from_json_str("[1, 2]", "a.json"), Err(ConfigError::WrongType { .. })));
    }

    #[test]
    fn bad_switch_and_format_values_are_rejected() {
        let v = edit("model", |m| m["initiator_model"] = Value::from("legacy"));
        let e = parse(&v).unwrap_err();
        assert_eq!(e.path(), Some("model.initiator_model"));
        assert!(e.to_string().contains("did you mean \"legacy_pressure\"?"), "{e}");
        let mut v = reference_value();
        v["format"] = Value::from("pddsim-device/2");
        assert!(matches!(parse(&v), Err(ConfigError::BadValue { .. })));
    }

    #[test]
    fn syntax_error_reports_line_and_column() {
        let text = "{\n  \"format\": \"pddsim-device/1\",\n  \"name\": oops\n}";
        match DeviceConfig::from_json_str(text, "bad.json").unwrap_err() {
            ConfigError::Syntax { file, line, column, .. } => {
                assert_eq!((file.as_str(), line), ("bad.json", 3));
                assert!((11..=13).contains(&column), "{column}");
            }
            e => panic!("{e}"),
        }
        let e = DeviceConfig::from_json_str(text, "bad.json").unwrap_err();
        assert!(e.to_string().starts_with("bad.json:3:"), "{e}");
    }

    #[test]
    fn no_input_panics() {
        // Every prefix of a valid file is an invalid one.
        let text = REFERENCE_JSON;
        for end in (0..text.len()).step_by(37).filter(|i| text.is_char_boundary(*i)) {
            assert!(DeviceConfig::from_json_str(&text[..end], "cut.json").is_err());
        }
        for doc in ["", "null", "1e999", "{\"format\": 1}", "{\"format\": \"pddsim-device/1\"}"] {
            assert!(DeviceConfig::from_json_str(doc, "x.json").is_err(), "{doc}");
        }
        let v = edit("mortar.lid.m_lid", |p| {
            p["value"] = Value::from(1e308);
            p["unit"] = Value::from("kN");
        });
        // kN is not a mass unit; with a right unit, overflow in conversion is non-finite.
        assert!(matches!(parse(&v), Err(ConfigError::BadUnit { .. })));
        let v = edit("gas_generator.chamber.P_burst", |p| {
            p["value"] = Value::from(1e308);
            p["unit"] = Value::from("GPa");
        });
        assert!(matches!(parse(&v), Err(ConfigError::NonFinite { .. })));
    }

    #[test]
    fn set_and_get_by_path() {
        let mut cfg = DeviceConfig::reference();
        cfg.set("gas_generator.orifices.Cd", 0.7).unwrap();
        assert_eq!(cfg.get("gas_generator.orifices.Cd").unwrap(), 0.7);
        cfg.set("gas_generator.orifices.n_orifices", 10.0).unwrap();
        assert!(cfg.to_json().contains("\"value\": 10,"));
        let d = Device::from_config(&cfg).unwrap();
        assert_eq!((d.gas_generator.orifices.cd, d.gas_generator.orifices.n_orifices), (0.7, 10));
        let again = DeviceConfig::from_json_str(&cfg.to_json(), "x").unwrap();
        assert_eq!(again.get("gas_generator.orifices.Cd").unwrap(), 0.7);
        assert!(matches!(cfg.set("gas_generator.orifices.Cd", 1.5), Err(ConfigError::OutOfRange { .. })));
        assert!(matches!(cfg.set("gas_generator.orifices.Cd", f64::NAN), Err(ConfigError::NonFinite { .. })));
        assert_eq!(cfg.get("gas_generator.orifices.Cd").unwrap(), 0.7);
        match cfg.get("gas_generator.Cd").unwrap_err() {
            ConfigError::UnknownParameter { suggestion, .. } => {
                assert_eq!(suggestion.as_deref(), Some("gas_generator.orifices.Cd"))
            }
            e => panic!("{e}"),
        }
        assert!(cfg.get("test.closed_bomb.V_tank").is_err());
        assert_eq!(cfg.paths().len(), SCHEMA.len() - 2);
        for s in cfg.paths() {
            let v = cfg.get(s.path).unwrap();
            cfg.set(s.path, v).unwrap();
        }
        assert_eq!(Device::from_config(&cfg).unwrap().gas_generator.orifices.cd, 0.7);
        cfg.set_option("model.piston_capture", OptionValue::Bool(true)).unwrap();
        assert!(Device::from_config(&cfg).unwrap().model.piston_capture);
        assert!(cfg.set_option("model.initiator_model", OptionValue::Choice("x".into())).is_err());
        let before = cfg.clone();
        let e = cfg.set_option("test.kind", OptionValue::Choice("closed_bomb".into())).unwrap_err();
        assert_eq!(e.path(), Some("test.closed_bomb"));
        assert_eq!(cfg, before);
        assert!(matches!(DeviceConfig::from_file("/nonexistent/device.json"), Err(ConfigError::Io { .. })));
    }

    #[test]
    fn closed_bomb_needs_its_tank_and_only_then() {
        let cfg = DeviceConfig::from_value(closed_bomb(), "bomb.json").unwrap();
        let d = Device::from_config(&cfg).unwrap();
        let tank = d.test.tank.unwrap();
        assert!((tank.volume_m3 - 250e-6).abs() < 1e-18);
        assert!((tank.wall_area_m2 - 0.025).abs() < 1e-15);
        assert_eq!(cfg.paths().len(), SCHEMA.len());
        let mut v = closed_bomb();
        v["test"].as_object_mut().unwrap().remove("closed_bomb");
        assert_eq!(parse(&v).unwrap_err().path(), Some("test.closed_bomb"));
        let mut v = closed_bomb();
        v["test"]["kind"] = Value::from("deployment");
        assert!(matches!(parse(&v), Err(ConfigError::BadValue { .. })));
    }

    #[test]
    fn inconsistent_values_are_rejected() {
        let v = edit("gas_generator.grain.d_perf", |p| p["value"] = Value::from(0.0011));
        let e = parse(&v).unwrap_err();
        assert!(matches!(e, ConfigError::Inconsistent { .. }), "{e}");
        assert_eq!(e.path(), Some("gas_generator.grain.D_grain"));
        let v = edit("gas_generator.propellant.m_load", |p| p["value"] = Value::from(0.031));
        assert!(matches!(parse(&v), Err(ConfigError::Inconsistent { .. })));
        let v = edit("test.kind", |k| *k = Value::from("flight"));
        assert!(matches!(parse(&v), Err(ConfigError::Inconsistent { .. })));
        let mut cfg = DeviceConfig::reference();
        cfg.set("mortar.seals.l1", 0.4).unwrap();
        assert!(Device::from_config(&cfg).is_err());
    }

    #[test]
    fn reference_holds_every_schema_path_and_resolves() {
        let v = reference_value();
        for s in SCHEMA.iter().filter(|s| s.when == When::Always) {
            let p = lookup(&v, s.path).unwrap_or_else(|m| panic!("reference lacks {m}"));
            assert_eq!(p["unit"], Value::from(s.unit), "{}", s.path);
            assert!(p["description"].is_string() && p["source"].is_string(), "{}", s.path);
        }
        for o in OPTIONS {
            assert!(lookup(&v, o.path).is_ok(), "{}", o.path);
        }
        let r = DeviceConfig::reference().resolved().unwrap();
        assert_eq!(r.len(), SCHEMA.len() - 2);
        assert!(r.iter().all(|p| !p.source.is_empty() && !p.description.is_empty()));
    }

    #[test]
    fn schema_is_well_formed() {
        for (i, s) in SCHEMA.iter().enumerate() {
            assert!(units::SI_UNITS.contains(&s.unit), "{}: {}", s.path, s.unit);
            assert!(SCHEMA[..i].iter().all(|o| o.path != s.path), "duplicate {}", s.path);
            assert!(OPTIONS.iter().all(|o| !o.path.starts_with(s.path)));
        }
    }

    #[test]
    fn docs_list_every_parameter_and_unit() {
        assert!(
            DOC.contains(&schema_markdown()),
            "docs/input-format.md is out of date; its parameter table should read:\n{}",
            schema_markdown()
        );
        assert!(
            DOC.contains(&units_markdown()),
            "docs/input-format.md is out of date; its unit table should read:\n{}",
            units_markdown()
        );
    }
}
