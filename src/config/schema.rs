//! The schema of the `pddsim-device/1` format: the one table of every parameter and switch.
//!
//! Each parameter is written once below, in the `device_schema!` table (its grammar is in
//! `macros.rs`): the device field that holds it, its Rust type, its dotted path in the file, its
//! SI unit, its allowed range and its description. From that table come [`SCHEMA`] and
//! [`OPTIONS`] (which parsing, unit conversion, path access, archives and `docs/input-format.md`
//! follow), the typed [`Device`] with its sub-structs, and the reading of a document into the
//! device.

use super::device::{InitiatorModel, TestKind};
use super::macros::device_schema;
use super::units;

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

    pub const fn real(min: f64, min_open: bool, max: f64, max_open: bool) -> Range {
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
/// A test stand's mount resonance: from a soft isolation mount to a stiff load cell; above
/// 20 kHz no rig records it, and the load cell's states would need microsecond steps.
pub const MOUNT_FREQUENCY: Range = Range::real(10.0, false, 2e4, false);
pub const ANGLE: Range = Range::real(-std::f64::consts::PI, false, std::f64::consts::PI, false);

/// When a parameter must (and may) appear in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum When {
    Always,
    /// Only when `test.kind` is `"closed_bomb"`.
    ClosedBomb,
    /// Only when the effect group `effects.<name>` is in the file (the name is the group's).
    Effect(&'static str),
}

impl When {
    /// Whether a parameter with this condition belongs to every device of test kind `kind`.
    /// An effect's parameters belong to a device only when its file holds the effect
    /// ([`DeviceConfig::paths`](super::DeviceConfig::paths) knows that); by the kind alone they
    /// do not.
    pub fn applies(self, kind: TestKind) -> bool {
        match self {
            When::Always => true,
            When::ClosedBomb => kind == TestKind::ClosedBomb,
            When::Effect(_) => false,
        }
    }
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

// Each parameter is written once; `device_schema!` (in `macros.rs`) turns this table into
// `SCHEMA`, `OPTIONS`, the structs below `Device` and `Device::from_document`.
device_schema! {
    /// The validated device in SI units, as the model reads it. Derived quantities (areas, gas
    /// constants, initial states) are not stored: the model derives them.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Device {
        name: String = metadata("name"),
        gas_generator: GasGenerator = group {
            //! The gas generator (thesis Tables 1-6).
            propellant: Propellant = group {
                //! Propellant (thesis Table 6).
                load_mass_kg: f64 = param("gas_generator.propellant.m_load", "kg", NON_NEGATIVE,
                    "Loaded propellant mass (thesis PL, Table 6)"),
                solid_density_kg_m3: f64 = param("gas_generator.propellant.rho_prop", "kg/m3", POSITIVE,
                    "Solid density of the propellant; free GG volume = V_cc - m_load/rho_prop (thesis rho, Table 6, there a bulk density; docs/model.md §16.2)"),
                flame_temperature_k: f64 = param("gas_generator.propellant.T_v", "K", POSITIVE,
                    "Isochoric adiabatic flame temperature of the products (thesis T, Table 6)"),
                molar_mass_kg_mol: f64 = param("gas_generator.propellant.M_prop", "kg/mol", POSITIVE,
                    "Molar mass of the products, R = Ru/M_prop (thesis M, Table 6)"),
                gamma: f64 = param("gas_generator.propellant.gamma_prop", "-", GAMMA,
                    "Ratio of specific heats of the products (thesis Gam, Table 6)"),
                covolume_m3_kg: f64 = param("gas_generator.propellant.b_prop", "m3/kg", NON_NEGATIVE,
                    "Noble-Abel covolume of the products (thesis b, Table 6)"),
                beta0_m_s: f64 = param("gas_generator.propellant.beta0", "m/s", POSITIVE,
                    "Burn-law coefficient at T0_burn: r = beta (P/P_ref)^alpha_burn (thesis beta_0, Table 6, eq 2.33)"),
                sigma_t_per_k: f64 = param("gas_generator.propellant.sigma_T", "1/K", SENSITIVITY,
                    "Temperature sensitivity: beta = beta0 (1 + sigma_T (T_op - T0_burn)) (thesis 2.1.3)"),
                burn_exponent: f64 = param("gas_generator.propellant.alpha_burn", "-", EXPONENT,
                    "Burn-law pressure exponent (thesis a, Table 6)"),
                p_ref_pa: f64 = param("gas_generator.propellant.P_ref", "Pa", POSITIVE,
                    "Reference pressure of the burn law (thesis 2.1.3)"),
                t0_burn_k: f64 = param("gas_generator.propellant.T0_burn", "K", POSITIVE,
                    "Reference temperature of beta0 (thesis 2.1.3)"),
                ignition_temperature_k: f64 = param("gas_generator.propellant.T_ig", "K", POSITIVE,
                    "Auto-ignition temperature; below it the rate carries an Arrhenius factor (thesis Tig, Table 6)"),
                activation_energy_j_mol: f64 = param("gas_generator.propellant.Ea", "J/mol", NON_NEGATIVE,
                    "Activation energy of the Arrhenius factor, with Ru = 8.314 J/mol K (thesis Ea, Table 6)"),
                gas_emissivity: f64 = param("gas_generator.propellant.eps_gas", "-", UNIT_INTERVAL,
                    "Emissivity of the combustion gas, in the GG and the plenum (thesis 4.1.1.5)"),
            },
            grain: Grain = group {
                //! Grain geometry (thesis Table 6); always 7 perforations.
                n_perf: u32 = param("gas_generator.grain.N_perf", "-", Range::int(7.0, 7.0),
                    "Perforations per grain (thesis p, Table 6); only the 7-perforation Stals geometry is implemented"),
                outer_diameter_m: f64 = param("gas_generator.grain.D_grain", "m", POSITIVE,
                    "Grain outer diameter (thesis Do, Table 6)"),
                perforation_diameter_m: f64 = param("gas_generator.grain.d_perf", "m", POSITIVE,
                    "Perforation diameter (thesis Di, Table 6)"),
                length_m: f64 = param("gas_generator.grain.L_grain", "m", POSITIVE,
                    "Grain length (thesis L, Table 6)"),
            },
            initiators: Initiators = group {
                //! Initiators (thesis Table 1) as an equivalent gas released at a constant rate.
                n_init: u32 = param("gas_generator.initiators.n_init", "-", Range::int(1.0, 8.0),
                    "Number of initiators (thesis n_init, Table 1)"),
                function_time_s: f64 = param("gas_generator.initiators.t_init", "s", POSITIVE,
                    "Function time: each initiator releases its output at a constant rate over t_init (thesis t_init, Table 1)"),
                delay_s: f64 = param("gas_generator.initiators.t_delay", "s", NON_NEGATIVE,
                    "Ignition delay from t = 0 to the start of the initiator output (docs/model.md §5)"),
                gas_mass_kg: f64 = param("gas_generator.initiators.m_init_gas", "kg", POSITIVE,
                    "Gas-equivalent output mass of one initiator (replaces thesis m_zpp, h_init, Table 1)"),
                gas_temperature_k: f64 = param("gas_generator.initiators.T_init", "K", POSITIVE,
                    "Isochoric temperature of the equivalent initiator gas"),
                molar_mass_kg_mol: f64 = param("gas_generator.initiators.M_init", "kg/mol", POSITIVE,
                    "Molar mass of the equivalent initiator gas"),
                gamma: f64 = param("gas_generator.initiators.gamma_init", "-", GAMMA,
                    "Ratio of specific heats of the equivalent initiator gas"),
                covolume_m3_kg: f64 = param("gas_generator.initiators.b_init", "m3/kg", NON_NEGATIVE,
                    "Noble-Abel covolume of the equivalent initiator gas"),
                legacy_pressure_pa: f64 = param("gas_generator.initiators.P_init", "Pa", POSITIVE,
                    "Nominal output pressure of one initiator, used only by model.initiator_model = \"legacy_pressure\" (thesis P_init, Table 1, eq 3.31-3.33)"),
            },
            chamber: Chamber = group {
                //! Combustion and post-combustion chambers and the burst disk (thesis Tables 2, 3).
                combustion_volume_m3: f64 = param("gas_generator.chamber.V_cc", "m3", POSITIVE,
                    "Combustion chamber volume, propellant included (thesis Va, Table 2)"),
                combustion_wall_area_m2: f64 = param("gas_generator.chamber.A_cc", "m2", POSITIVE,
                    "Combustion chamber wall area (thesis Aa, Table 2)"),
                post_volume_m3: f64 = param("gas_generator.chamber.V_pcc", "m3", POSITIVE,
                    "Post-combustion chamber volume, merged into the GG volume after E1 (thesis Va, Table 3)"),
                post_wall_area_m2: f64 = param("gas_generator.chamber.A_pcc", "m2", POSITIVE,
                    "Post-combustion chamber wall area, added to the GG wall area after E1 (thesis Aa, Table 3)"),
                p_burst_pa: f64 = param("gas_generator.chamber.P_burst", "Pa", POSITIVE,
                    "Burst-disk differential pressure; event E1 (thesis Pb, Table 2)"),
                burst_open_time_s: f64 = param("gas_generator.chamber.tau_burst", "s", POSITIVE,
                    "Time over which the post-combustion volume opens after E1 (thesis MDT_Burstdisk)"),
            },
            orifices: Orifices = group {
                //! GG-to-plenum orifices (thesis Table 4).
                n_orifices: u32 = param("gas_generator.orifices.n_orifices", "-", Range::int(1.0, 1000.0),
                    "Number of orifices from GG to plenum (thesis no, Table 4)"),
                orifice_diameter_m: f64 = param("gas_generator.orifices.D_orifice", "m", POSITIVE,
                    "Orifice diameter (thesis Do, Table 4)"),
                cd: f64 = param("gas_generator.orifices.Cd", "-", FRACTION,
                    "Orifice discharge coefficient (thesis Cd, Table 4)"),
            },
            heat: WallHeat = group {
                //! Heat transfer to a lumped wall (thesis Tables 5, 8): the GG wall here, the
                //! mortar wall in `mortar.heat`.
                hc_w_m2k: f64 = param("gas_generator.heat.hc_GG", "W/m2K", NON_NEGATIVE,
                    "Convective heat-transfer coefficient gas/GG wall (thesis hc_GG, 4.1.1.5)"),
                wall_emissivity: f64 = param("gas_generator.heat.eps_GG", "-", UNIT_INTERVAL,
                    "GG wall emissivity (thesis eps, Table 5)"),
                wall_density_kg_m3: f64 = param("gas_generator.heat.rho_wall_GG", "kg/m3", POSITIVE,
                    "GG wall material density (thesis rho, Table 5)"),
                wall_specific_heat_j_kgk: f64 = param("gas_generator.heat.c_wall_GG", "J/kgK", POSITIVE,
                    "GG wall specific heat capacity (thesis cp, Table 5)"),
                wall_thickness_m: f64 = param("gas_generator.heat.s_wall_GG", "m", POSITIVE,
                    "Heated GG wall layer of the lumped wall temperature (thesis s, Table 5)"),
            },
        },
        mortar: Mortar = group {
            //! The mortar tube and what it ejects (thesis Tables 7-11).
            tube: Tube = group {
                //! Mortar tube (thesis Table 7).
                bore_diameter_m: f64 = param("mortar.tube.D_bore", "m", POSITIVE,
                    "Bore diameter = piston = pack diameter (thesis Dm, Dm_piston, Dm_pack, Tables 7, 9, 11)"),
                plenum_length0_m: f64 = param("mortar.tube.L_PL0", "m", POSITIVE,
                    "Initial plenum length below the piston, V_PL0 = A_bore L_PL0 (thesis Lm, Table 7)"),
                stroke_m: f64 = param("mortar.tube.Sm", "m", POSITIVE,
                    "Piston stroke until its top reaches the muzzle (thesis Sm, Table 7)"),
            },
            piston: Piston = group {
                //! Piston (sabot) (thesis Table 9).
                mass_kg: f64 = param("mortar.piston.m_piston", "kg", POSITIVE,
                    "Piston (sabot) mass (thesis M_piston, Table 9)"),
                skirt_m: f64 = param("mortar.piston.skirt", "m", NON_NEGATIVE,
                    "Piston lateral skirt length; E3 at x_piston = Sm + skirt (thesis skirt, Table 9, eq 3.26)"),
                cd: f64 = param("mortar.piston.Cd_piston", "-", DRAG,
                    "Piston drag coefficient on the bore area, once it flies free of the tube and the pack (thesis Cd, Table 9)"),
            },
            seals: Seals = group {
                //! Piston O-rings (thesis Table 9, eq 2.37).
                modulus_pa: f64 = param("mortar.seals.E_seal", "Pa", POSITIVE,
                    "O-ring elastic modulus (thesis E_seal, Table 9, eq 2.37)"),
                squeeze_m: f64 = param("mortar.seals.delta_seal", "m", POSITIVE,
                    "O-ring radial squeeze (thesis delta_seal, Table 9)"),
                cross_section_m: f64 = param("mortar.seals.d_seal", "m", POSITIVE,
                    "O-ring cross-section diameter (thesis d_seal, Table 9)"),
                contact_area_m2: f64 = param("mortar.seals.A_seal", "m2", POSITIVE,
                    "O-ring/wall contact area per ring (thesis A_seal, Table 9)"),
                mu: f64 = param("mortar.seals.mu_seal", "-", FRICTION,
                    "O-ring dynamic friction coefficient (thesis mu_seal, Table 9)"),
                top_exit_m: f64 = param("mortar.seals.l2", "m", POSITIVE,
                    "Piston travel at which the top O-ring leaves the bore (thesis l_2, Table 9)"),
                bottom_exit_m: f64 = param("mortar.seals.l1", "m", POSITIVE,
                    "Piston travel at which the bottom O-ring leaves the bore (thesis l_1, Table 9)"),
            },
            pack: Pack = group {
                //! Parachute pack (thesis Table 11).
                mass_kg: f64 = param("mortar.pack.m_pack", "kg", POSITIVE,
                    "Parachute pack mass (thesis M_pack, Table 11)"),
                length_m: f64 = param("mortar.pack.L_pack", "m", POSITIVE,
                    "Pack length in the tube (thesis L_pack, Table 11)"),
                spring_c_n: f64 = param("mortar.pack.C_pack", "N", POSITIVE,
                    "Pack spring force constant, F = C_pack exp(k_pack x) (thesis C_pack, Table 11, eq 2.85)"),
                spring_k_per_m: f64 = param("mortar.pack.k_pack", "1/m", NON_NEGATIVE,
                    "Pack spring exponent (thesis k_pack, Table 11, eq 2.85)"),
                damping_n_s_m: f64 = param("mortar.pack.c_pack", "N s/m", NON_NEGATIVE,
                    "Pack damping coefficient (thesis c_pack, Table 11, eq 3.84)"),
                wall_mu: f64 = param("mortar.pack.mu_pack", "-", FRICTION,
                    "Pack/tube wall friction coefficient (thesis mu_pack, Table 11)"),
                nu: f64 = param("mortar.pack.nu_pack", "-", UNIT_INTERVAL,
                    "Pack load-transfer (Poisson) coefficient (thesis v_pack, Table 11, eq 3.86)"),
            },
            lid: Lid = group {
                //! Lid (thesis Table 10).
                mass_kg: f64 = param("mortar.lid.m_lid", "kg", POSITIVE,
                    "Lid mass (thesis M_lid, Table 10)"),
                diameter_m: f64 = param("mortar.lid.D_lid", "m", POSITIVE,
                    "Lid top surface diameter (thesis Dm_lid, Table 10)"),
                cd: f64 = param("mortar.lid.Cd_lid", "-", DRAG,
                    "Lid drag coefficient (thesis Cd, Table 10)"),
            },
            shear_pins: ShearPins = group {
                //! Shear pins (thesis Table 7).
                n_pins: u32 = param("mortar.shear_pins.N_pins", "-", Range::int(1.0, 64.0),
                    "Number of shear pins (thesis N, Table 7)"),
                f_pin_n: f64 = param("mortar.shear_pins.F_pin", "N", POSITIVE,
                    "Maximum shear load per pin; E2 when the pack force reaches N_pins F_pin - F_preload (thesis Fburst, Table 7, eq 3.25)"),
                f_preload_n: f64 = param("mortar.shear_pins.F_preload", "N", NON_NEGATIVE,
                    "Pack compression preload at integration, carried by the pins (thesis Fpreload, Table 7)"),
            },
            heat: WallHeat = shared {
                hc_w_m2k: f64 = param("mortar.heat.hc_PL", "W/m2K", NON_NEGATIVE,
                    "Convective heat-transfer coefficient gas/plenum wall (thesis hc_PL, 4.1.1.5)"),
                wall_emissivity: f64 = param("mortar.heat.eps_PL", "-", UNIT_INTERVAL,
                    "Plenum wall emissivity (thesis eps, Table 8)"),
                wall_density_kg_m3: f64 = param("mortar.heat.rho_wall_PL", "kg/m3", POSITIVE,
                    "Mortar wall material density (thesis rho, Table 8)"),
                wall_specific_heat_j_kgk: f64 = param("mortar.heat.c_wall_PL", "J/kgK", POSITIVE,
                    "Mortar wall specific heat capacity (thesis cp, Table 8)"),
                wall_thickness_m: f64 = param("mortar.heat.s_wall_PL", "m", POSITIVE,
                    "Heated mortar wall layer of the lumped wall temperature (thesis S, Table 8)"),
            },
            vent: Vent = group {
                //! Plenum vent after E3.
                skirt_gap_m: f64 = param("mortar.vent.skirt_gap", "m", POSITIVE,
                    "Radial skirt/tube gap through which the plenum vents after E3 (eq 3.26-3.27)"),
                cd: f64 = param("mortar.vent.Cd_vent", "-", FRACTION,
                    "Discharge coefficient of the vent (eq 3.43)"),
            },
        },
        environment: Environment = group {
            //! Thesis Tables 12-14.
            /// Operation; its temperature is also the propellant conditioning temperature.
            operation: Ambient = group {
                //! Ambient pressure and temperature.
                pressure_pa: f64 = param("environment.operation.P_op", "Pa", POSITIVE,
                    "Ambient pressure during operation (thesis Pop, Table 12)"),
                temperature_k: f64 = param("environment.operation.T_op", "K", POSITIVE,
                    "Ambient temperature during operation, also the propellant conditioning temperature (thesis Top, Table 12)"),
            },
            /// Assembly: the gas sealed into the GG.
            assembly: Ambient = shared {
                pressure_pa: f64 = param("environment.assembly.P_as", "Pa", POSITIVE,
                    "Ambient pressure at assembly, sealed into the GG (thesis Pas, Tables 13, 14)"),
                temperature_k: f64 = param("environment.assembly.T_as", "K", POSITIVE,
                    "Ambient temperature at assembly (thesis Tas, Tables 13, 14)"),
            },
            air: Air = group {
                //! The atmospheric gas, at operation and assembly.
                molar_mass_kg_mol: f64 = param("environment.air.M_air", "kg/mol", POSITIVE,
                    "Molar mass of the atmospheric gas, operation and assembly (thesis Mop, Mas, Tables 12, 13)"),
                gamma: f64 = param("environment.air.gamma_air", "-", GAMMA,
                    "Ratio of specific heats of the atmospheric gas (thesis Gop, Gas, Tables 12, 13)"),
                covolume_m3_kg: f64 = param("environment.air.b_air", "m3/kg", NON_NEGATIVE,
                    "Noble-Abel covolume of the atmospheric gas (0 = ideal gas)"),
            },
            gravity: Gravity = group {
                //! Gravity along the mortar axis.
                g_m_s2: f64 = param("environment.gravity.g", "m/s2", NON_NEGATIVE,
                    "Local gravitational acceleration (thesis g, Table 14)"),
                flight_path_angle_rad: f64 = param("environment.gravity.flight_path_angle", "rad", ANGLE,
                    "Angle of the mortar axis from the vertical; gravity along the axis g cos(angle) (thesis af, Table 14, eq 3.51)"),
            },
        },
        test: TestSetup = group {
            //! The test the device is fired in.
            kind: TestKind = switch("test.kind",
                "Test configuration: deployment or ejection test on a ground stand, closed bomb (GG fired into a fixed tank, no piston), or flight (docs/model.md §17.1)"),
            ground: bool = switch("test.ground",
                "A ground is present: event E6 when the pack falls back to the launch level (must be false for flight)"),
            /// Present exactly when `kind` is [`TestKind::ClosedBomb`].
            tank: Tank = closed_bomb_group {
                //! Closed-bomb tank; its walls use the mortar's heat properties.
                volume_m3: f64 = param("test.closed_bomb.V_tank", "m3", POSITIVE,
                    "Closed-bomb tank volume in place of the mortar (thesis 3.5.1, 4.2.1)"),
                wall_area_m2: f64 = param("test.closed_bomb.A_tank", "m2", POSITIVE,
                    "Closed-bomb tank wall area; tank walls use the mortar.heat properties"),
            },
        },
        numerics: Numerics = group {
            //! Integration settings.
            t_max_s: f64 = param("numerics.t_max", "s", POSITIVE,
                "End time if E4 (vent complete) is not reached"),
            e4_tol: f64 = param("numerics.E4_tol", "-", OPEN_UNIT,
                "E4 fires when p_PL falls below P_op (1 + E4_tol); a closed bomb's tank settled when p_GG falls below p_tank (1 + E4_tol)"),
            rtol: f64 = param("numerics.rtol", "-", RTOL,
                "Default relative tolerance of the integrators"),
            atol: f64 = param("numerics.atol", "-", POSITIVE,
                "Default absolute tolerance factor; the model scales it to each state"),
        },
        model: ModelOptions = group {
            //! Switches for the model options.
            #![derive(Eq)]
            initiator_model: InitiatorModel = switch("model.initiator_model",
                "\"source\": initiators as a mass and enthalpy source into the GG; \"legacy_pressure\": the thesis' added pressure P_init (eq 3.31-3.34), for comparison only"),
            piston_capture: bool = switch("model.piston_capture",
                "false: the sabot leaves the tube with the pack and the vent opens to the full bore (the thesis); true: the sabot is captured at the end of stroke and the plenum vents through the skirt gap only"),
            heat_loss: bool = switch("model.heat_loss",
                "Heat loss to the walls (convection and, if radiation is true, radiation); false = adiabatic walls"),
            radiation: bool = switch("model.radiation",
                "Radiative heat loss eps_gas eps_w sigma A (Tg^4 - Tw^4) on top of convection (ignored when heat_loss is false)"),
        },
        effects: Effects = group {
            //! Candidate physical effects beyond the thesis' model (docs/effects.md). Each is
            //! off unless its group is in the file; a present group needs every parameter.
            piston_breakaway: PistonBreakaway = effect_group {
                //! Piston icing: the stack sticks until its drive exceeds the Coulomb limit
                //! plus a break-away force, once (docs/effects.md §1).
                f_breakaway_n: f64 = param("effects.piston_breakaway.F_breakaway", "N", POSITIVE,
                    "Extra force the ice holds the stack with until it first moves (docs/effects.md §1)"),
            },
            seal_blowby: SealBlowby = effect_group {
                //! A leak from the plenum (or the closed-bomb tank) to ambient (docs/effects.md §2).
                leak_area_eff_m2: f64 = param("effects.seal_blowby.A_leak", "m2", POSITIVE,
                    "Effective leak area Cd A from the plenum (or tank) to ambient for the whole run (docs/effects.md §2)"),
            },
            gg_heat_loss: GgHeatLoss = effect_group {
                //! Pressure-dependent extra convection in the gas generator (docs/effects.md §3).
                hc_extra_w_m2k: f64 = param("effects.gg_heat_loss.hc_extra", "W/m2K", POSITIVE,
                    "Extra GG convection coefficient at p_gg = P_h: h = hc_extra (p_gg/P_h)^n_p (docs/effects.md §3)"),
                p_h_pa: f64 = param("effects.gg_heat_loss.P_h", "Pa", POSITIVE,
                    "Reference pressure of the extra GG convection (docs/effects.md §3)"),
                n_p: f64 = param("effects.gg_heat_loss.n_p", "-", Range::real(0.0, false, 2.0, false),
                    "Pressure exponent of the extra GG convection, 0.8 for turbulent convection h ~ rho^0.8 (docs/effects.md §3)"),
            },
            ignition_delay: IgnitionDelay = effect_group {
                //! The grain starts to burn only a delay after the initiator output starts
                //! (docs/effects.md §4).
                t_ign_s: f64 = param("effects.ignition_delay.t_ign", "s", POSITIVE,
                    "Delay from the start of the initiator output to the start of the grain's burning (docs/effects.md §4)"),
            },
            burst_disk_opening: BurstDiskOpening = effect_group {
                //! The orifice area grows linearly after E1 (docs/effects.md §5).
                t_open_s: f64 = param("effects.burst_disk_opening.t_open", "s", POSITIVE,
                    "Time over which the orifice flow area grows from 0 to full after E1 (docs/effects.md §5)"),
            },
            mount_compliance: MountCompliance = effect_group {
                //! The mortar on the load cell through a spring-damper (docs/effects.md §6).
                f_mount_hz: f64 = param("effects.mount_compliance.f_mount", "Hz", MOUNT_FREQUENCY,
                    "Natural frequency of the mortar on its load cell (docs/effects.md §6)"),
                zeta_mount: f64 = param("effects.mount_compliance.zeta_mount", "-", FRACTION,
                    "Damping ratio of the mortar on its load cell (docs/effects.md §6)"),
            },
            pack_stiffness: PackStiffness = effect_group {
                //! The pack spring in the firing is a multiple of the bench law (docs/effects.md §7).
                stiffness_factor: f64 = param("effects.pack_stiffness.stiffness_factor", "-", POSITIVE,
                    "Factor on the bench spring law C_pack exp(k_pack x) in the firing (docs/effects.md §7)"),
            },
            condensed_phase: CondensedPhase = effect_group {
                //! A mass fraction of the burnt propellant stays condensed (docs/effects.md §8).
                x_condensed: f64 = param("effects.condensed_phase.x_condensed", "-", OPEN_UNIT,
                    "Mass fraction of the burnt propellant that stays condensed and does not join the gas (docs/effects.md §8)"),
            },
            pack_snag: PackSnag = effect_group {
                //! A local extra friction on the pack, for tests only: no candidate of the
                //! library (docs/effects.md §9).
                f_snag_n: f64 = param("effects.pack_snag.F_snag", "N", POSITIVE,
                    "Peak extra Coulomb friction on the pack inside the snag (docs/effects.md §9)"),
                x_start_m: f64 = param("effects.pack_snag.x_start", "m", NON_NEGATIVE,
                    "Pack displacement where the snag begins (docs/effects.md §9)"),
                x_end_m: f64 = param("effects.pack_snag.x_end", "m", POSITIVE,
                    "Pack displacement where the snag ends, > x_start (docs/effects.md §9)"),
            },
        },
    }
}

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
            When::Always => String::new(),
            When::ClosedBomb => " (only when `test.kind` is `closed_bomb`)".to_string(),
            When::Effect(name) => format!(" (only when the effect `effects.{name}` is on)"),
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
