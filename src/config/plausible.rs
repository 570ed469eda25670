//! Plausible ranges: beside each parameter's hard range (what the model can run), the values a
//! real PDD of the thesis' class has, with where that range comes from. A value outside is
//! allowed, but warned about: it is most often a forgotten unit (a 1.2 m orifice for 1.2 mm).
//!
//! The thesis itself is not part of the repository, so the sources are the reference device
//! (`data/reference.json`, whose values cite the thesis or say why they were chosen) and physics
//! (material and gas properties, the environments the campaign files cover). Every
//! [`SCHEMA`](super::SCHEMA) path has exactly one entry (a test checks it), and every shipped
//! device file lies inside (tests/model_options.rs checks the campaign and hidden-effect files).

use super::schema::Range;
use super::units;
use super::DeviceConfig;

/// The plausible range of one parameter, in its SI unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plausible {
    pub path: &'static str,
    pub range: Range,
    /// Where the range comes from ("reference device ..." or "physics: ...").
    pub source: &'static str,
}

const fn r(min: f64, max: f64) -> Range {
    Range::real(min, false, max, false)
}

const fn p(path: &'static str, range: Range, source: &'static str) -> Plausible {
    Plausible { path, range, source }
}

/// Every parameter's plausible range, in [`SCHEMA`](super::SCHEMA) order.
pub static PLAUSIBLE: &[Plausible] = &[
    p("gas_generator.propellant.m_load", r(5e-4, 0.2), "reference device 8.01 g; PDD gas generators hold 0.5 to 200 g"),
    p("gas_generator.propellant.rho_prop", r(1000.0, 2000.0), "physics: solid gun propellants 1.0-2.0 g/cm3 (reference 1.6 g/cm3)"),
    p("gas_generator.propellant.T_v", r(1500.0, 4000.0), "physics: isochoric flame temperatures of gun propellants 1500-4000 K (reference 2900 K)"),
    p("gas_generator.propellant.M_prop", r(0.015, 0.04), "physics: molar mass of propellant products 15-40 g/mol (reference 24.5 g/mol)"),
    p("gas_generator.propellant.gamma_prop", r(1.1, 1.4), "physics: combustion products 1.1-1.4 (reference 1.23)"),
    p("gas_generator.propellant.b_prop", r(0.0, 2e-3), "physics: Noble-Abel covolumes of propellant gases 0-2e-3 m3/kg (reference 1e-3)"),
    p("gas_generator.propellant.beta0", r(2e-4, 0.02), "reference device 2.3 mm/s at 1 MPa (thesis 2.1.3); gun propellants 0.2-20 mm/s there"),
    p("gas_generator.propellant.sigma_T", r(0.0, 0.01), "physics: burn-rate temperature sensitivity 0-1 %/K (reference 0.15 %/K, thesis 2.1.3)"),
    p("gas_generator.propellant.alpha_burn", r(0.3, 1.2), "physics: burn-law pressure exponents 0.3-1.2 (reference 0.78, thesis 2.1.3)"),
    p("gas_generator.propellant.P_ref", r(1e5, 1e8), "reference device 1 MPa (thesis 2.1.3); burn laws are quoted at 0.1-100 MPa"),
    p("gas_generator.propellant.T0_burn", r(200.0, 350.0), "physics: conditioning temperatures -73 to +77 C (reference 21 C)"),
    p("gas_generator.propellant.T_ig", r(350.0, 800.0), "physics: auto-ignition of nitrocellulose propellants 350-800 K (reference 190 C, thesis 2.1.3)"),
    p("gas_generator.propellant.Ea", r(0.0, 3e5), "reference device 197 J/mol (thesis 2.1.3); chemical activation energies reach 300 kJ/mol"),
    p("gas_generator.propellant.eps_gas", r(0.0, 1.0), "physics: an emissivity (reference 0.7, thesis 4.1.1.5)"),
    p("gas_generator.grain.N_perf", Range::int(7.0, 7.0), "the implemented 7-perforation grain (thesis 2.1.2)"),
    p("gas_generator.grain.D_grain", r(5e-4, 0.03), "reference device 3.2 mm; gun-propellant grains 0.5-30 mm"),
    p("gas_generator.grain.d_perf", r(5e-5, 5e-3), "reference device 0.4 mm; perforations 0.05-5 mm"),
    p("gas_generator.grain.L_grain", r(5e-4, 0.05), "reference device 5 mm; grains 0.5-50 mm long"),
    p("gas_generator.initiators.n_init", Range::int(1.0, 4.0), "thesis 4.1.1.1: 2 initiators; a PDD has 1 to 4"),
    p("gas_generator.initiators.t_init", r(1e-4, 0.02), "reference device 3 ms (thesis 3.3.2.3.1); initiators function in 0.1-20 ms"),
    p("gas_generator.initiators.t_delay", r(0.0, 0.05), "reference device 0; a delay beyond 50 ms is a hang-fire"),
    p("gas_generator.initiators.m_init_gas", r(5e-6, 5e-4), "reference device 54 mg per NSI-like initiator; 5-500 mg"),
    p("gas_generator.initiators.T_init", r(1500.0, 4500.0), "physics: pyrotechnic output gas 1500-4500 K (reference 3000 K)"),
    p("gas_generator.initiators.M_init", r(0.015, 0.06), "physics: pyrotechnic products 15-60 g/mol (reference 30 g/mol)"),
    p("gas_generator.initiators.gamma_init", r(1.1, 1.67), "physics: from combustion products to a monatomic gas (reference 1.25)"),
    p("gas_generator.initiators.b_init", r(0.0, 2e-3), "physics: Noble-Abel covolumes 0-2e-3 m3/kg (reference 1e-3)"),
    p("gas_generator.initiators.P_init", r(5e5, 5e7), "reference device 4.48 MPa (650 psi NSI rating in a 10 cm3 bomb); 0.5-50 MPa"),
    p("gas_generator.chamber.V_cc", r(1e-6, 1e-3), "reference device 18.8 cm3 (thesis 4.1.1.1); 1-1000 cm3"),
    p("gas_generator.chamber.A_cc", r(1e-4, 0.1), "reference device 40 cm2; 1-1000 cm2"),
    p("gas_generator.chamber.V_pcc", r(1e-6, 2e-3), "reference device 44 cm3; 1-2000 cm3"),
    p("gas_generator.chamber.A_pcc", r(1e-4, 0.1), "reference device 60 cm2; 1-1000 cm2"),
    p("gas_generator.chamber.P_burst", r(1e6, 2e8), "reference device 30 MPa; burst disks 1-200 MPa"),
    p("gas_generator.chamber.tau_burst", r(1e-6, 2e-3), "reference device 0.1 ms; a disk opens in 1 us to 2 ms"),
    p("gas_generator.orifices.n_orifices", Range::int(1.0, 64.0), "reference device 8; 1 to 64"),
    p("gas_generator.orifices.D_orifice", r(2e-4, 0.01), "reference device 1.2 mm; gas-generator orifices 0.2-10 mm"),
    p("gas_generator.orifices.Cd", r(0.5, 1.0), "physics: short orifices 0.5-1 (reference 0.8)"),
    p("gas_generator.heat.hc_GG", r(0.0, 2e5), "reference device 35 kW/m2K (thesis 4.1.1.5); up to 200 kW/m2K"),
    p("gas_generator.heat.eps_GG", r(0.0, 1.0), "physics: an emissivity (reference 0.1, thesis 4.1.1.5)"),
    p("gas_generator.heat.rho_wall_GG", r(1500.0, 20000.0), "physics: metals from magnesium to tungsten 1.7-19.3 g/cm3 (reference steel 7.85)"),
    p("gas_generator.heat.c_wall_GG", r(100.0, 2000.0), "physics: metals 130-1100 J/kgK, composites to 2000 (reference steel 490)"),
    p("gas_generator.heat.s_wall_GG", r(1e-5, 0.02), "reference device 0.5 mm (thermal penetration over ~10 ms); 0.01-20 mm"),
    p("mortar.tube.D_bore", r(0.02, 0.5), "reference device 90 mm; PDD mortars 20-500 mm"),
    p("mortar.tube.L_PL0", r(1e-3, 0.5), "reference device 10 mm; 1-500 mm"),
    p("mortar.tube.Sm", r(0.05, 2.0), "reference device 0.3 m; strokes 0.05-2 m"),
    p("mortar.piston.m_piston", r(0.01, 20.0), "reference device 0.35 kg; 10 g to 20 kg"),
    p("mortar.piston.skirt", r(0.0, 0.2), "reference device 30 mm; 0-200 mm"),
    p("mortar.piston.Cd_piston", r(0.3, 2.0), "physics: bluff-body drag 0.3-2 (reference 1.0)"),
    p("mortar.seals.E_seal", r(1e6, 1e8), "physics: elastomer moduli 1-100 MPa (reference 6 MPa, 70 Shore A nitrile)"),
    p("mortar.seals.delta_seal", r(2e-5, 3e-3), "reference device 0.3 mm; O-ring squeezes 0.02-3 mm"),
    p("mortar.seals.d_seal", r(5e-4, 0.01), "reference device 2 mm; O-ring cross-sections 0.5-10 mm"),
    p("mortar.seals.A_seal", r(1e-6, 0.01), "reference device 2.83 cm2 per ring; 0.01-100 cm2"),
    p("mortar.seals.mu_seal", r(0.01, 1.0), "physics: elastomer friction 0.01-1 (reference 0.1, greased)"),
    p("mortar.seals.l2", r(0.05, 2.5), "reference device 0.31 m; as the stroke plus skirt"),
    p("mortar.seals.l1", r(0.05, 2.5), "reference device 0.325 m; as the stroke plus skirt"),
    p("mortar.pack.m_pack", r(0.1, 100.0), "reference device 2.5 kg; PDD packs 0.1-100 kg"),
    p("mortar.pack.L_pack", r(0.05, 2.0), "reference device 0.3 m; as the stroke"),
    p("mortar.pack.C_pack", r(0.1, 1e4), "reference device 34.66 N (thesis eq 2.85); 0.1 N-10 kN"),
    p("mortar.pack.k_pack", r(0.0, 500.0), "reference device 73.56 1/m (thesis eq 2.85); 0-500 1/m"),
    p("mortar.pack.c_pack", r(0.0, 1e4), "reference device 150 N s/m; 0-10 kN s/m"),
    p("mortar.pack.mu_pack", r(0.0, 1.0), "physics: fabric on metal 0-1 (reference 0.2)"),
    p("mortar.pack.nu_pack", r(0.0, 0.5), "physics: a Poisson-like coefficient is at most 0.5 (reference 0.25)"),
    p("mortar.lid.m_lid", r(0.005, 5.0), "reference device 0.12 kg; 5 g to 5 kg"),
    p("mortar.lid.D_lid", r(0.02, 0.6), "reference device 94 mm; as the bore"),
    p("mortar.lid.Cd_lid", r(0.3, 2.0), "physics: bluff-body drag 0.3-2 (reference 1.1, flat disk)"),
    p("mortar.shear_pins.N_pins", Range::int(1.0, 16.0), "reference device 4; 1 to 16"),
    p("mortar.shear_pins.F_pin", r(10.0, 1e5), "reference device 1250 N; 10 N-100 kN"),
    p("mortar.shear_pins.F_preload", r(0.0, 2e4), "reference device 300 N; 0-20 kN"),
    p("mortar.heat.hc_PL", r(0.0, 2e5), "reference device 3.5 kW/m2K (thesis 4.1.1.5); up to 200 kW/m2K"),
    p("mortar.heat.eps_PL", r(0.0, 1.0), "physics: an emissivity (reference 0.0525, thesis 4.1.1.5)"),
    p("mortar.heat.rho_wall_PL", r(1500.0, 20000.0), "physics: metals from magnesium to tungsten 1.7-19.3 g/cm3 (reference aluminium 2.7)"),
    p("mortar.heat.c_wall_PL", r(100.0, 2000.0), "physics: metals 130-1100 J/kgK, composites to 2000 (reference aluminium 900)"),
    p("mortar.heat.s_wall_PL", r(1e-5, 0.02), "reference device 0.5 mm; 0.01-20 mm"),
    p("mortar.vent.skirt_gap", r(1e-5, 5e-3), "reference device 0.25 mm; 0.01-5 mm"),
    p("mortar.vent.Cd_vent", r(0.3, 1.0), "physics: annular gaps 0.3-1 (reference 0.6)"),
    p("environment.operation.P_op", r(100.0, 2e5), "physics: from Mars' surface (0.6 kPa, data/campaign/flight-mars.json) to 2 bar"),
    p("environment.operation.T_op", r(150.0, 400.0), "physics: from a Martian night to a hot-conditioned firing (-123 to +127 C)"),
    p("environment.assembly.P_as", r(5e4, 1.5e5), "physics: assembly on Earth, 0.5-1.5 bar (reference 1 atm)"),
    p("environment.assembly.T_as", r(250.0, 330.0), "physics: an assembly room, -23 to +57 C (reference 21 C)"),
    p("environment.air.M_air", r(0.002, 0.05), "physics: from hydrogen/helium to CO2 (44 g/mol, Mars; reference air 28.97)"),
    p("environment.air.gamma_air", r(1.1, 1.67), "physics: from polyatomic gases to a monatomic gas (reference air 1.4)"),
    p("environment.air.b_air", r(0.0, 2e-3), "physics: Noble-Abel covolumes 0-2e-3 m3/kg (reference 0, ideal air)"),
    p("environment.gravity.g", r(0.0, 30.0), "physics: from free fall to Jupiter's 24.8 m/s2 (reference 9.81, Mars 3.71)"),
    p(
        "environment.gravity.flight_path_angle",
        Range::real(-std::f64::consts::PI, false, std::f64::consts::PI, false),
        "physics: any angle (the hard range)",
    ),
    p("test.closed_bomb.V_tank", r(1e-6, 0.1), "data/campaign closed bombs 250 and 2000 cm3; 1 cm3-100 l"),
    p("test.closed_bomb.A_tank", r(1e-4, 10.0), "data/campaign closed bombs; 1 cm2-10 m2"),
    p("numerics.t_max", r(1e-3, 100.0), "reference device 1 s; a flight to its apex takes tens of s"),
    p("numerics.E4_tol", r(1e-6, 0.1), "reference device 1e-3"),
    p("numerics.rtol", r(1e-14, 1e-3), "reference device 1e-10; pdd converge shows 1e-6 is already coarse"),
    p("numerics.atol", r(1e-14, 1e-3), "reference device 1e-10 (a factor on each state's scale)"),
    p("effects.piston_breakaway.F_breakaway", r(1.0, 1e5), "docs/effects.md §1; as the pins' load, 1 N-100 kN"),
    p("effects.seal_blowby.A_leak", r(1e-10, 1e-3), "docs/effects.md §2; up to a 10 cm2 hole"),
    p("effects.gg_heat_loss.hc_extra", r(1.0, 1e6), "docs/effects.md §3; as hc_GG, up to 1 MW/m2K"),
    p("effects.gg_heat_loss.P_h", r(1e5, 1e9), "docs/effects.md §3; as the gas generator's pressures, 0.1-1000 MPa"),
    p("effects.gg_heat_loss.n_p", r(0.0, 2.0), "docs/effects.md §3 (the hard range; 0.8 turbulent)"),
    p("effects.ignition_delay.t_ign", r(1e-6, 0.05), "docs/effects.md §4; a delay beyond 50 ms is a hang-fire"),
    p("effects.burst_disk_opening.t_open", r(1e-6, 0.01), "docs/effects.md §5; 1 us-10 ms"),
    p("effects.mount_compliance.f_mount", r(10.0, 2e4), "docs/effects.md §6 (the hard range)"),
    p("effects.mount_compliance.zeta_mount", r(0.0, 1.0), "docs/effects.md §6 (the hard range)"),
    p("effects.pack_stiffness.stiffness_factor", r(0.1, 10.0), "docs/effects.md §7; a factor 10 either way"),
    p("effects.condensed_phase.x_condensed", r(0.0, 0.6), "docs/effects.md §8; metallised propellants reach 40 %"),
    p("effects.pack_snag.F_snag", r(1.0, 1e5), "docs/effects.md §9; 1 N-100 kN"),
    p("effects.pack_snag.x_start", r(0.0, 2.0), "docs/effects.md §9; within a stroke"),
    p("effects.pack_snag.x_end", r(0.0, 2.0), "docs/effects.md §9; within a stroke"),
];

/// The plausible range of a parameter path.
pub fn plausible(path: &str) -> Option<&'static Plausible> {
    PLAUSIBLE.iter().find(|p| p.path == path)
}

/// A parameter outside its plausible range: allowed, and warned about.
#[derive(Debug, Clone, PartialEq)]
pub struct Implausible {
    pub file: String,
    pub path: &'static str,
    /// In the SI unit `unit`.
    pub value: f64,
    pub unit: &'static str,
    /// The value and unit as written (the unit it was read in).
    pub written_value: f64,
    pub written_unit: String,
    pub range: Range,
    pub source: &'static str,
}

/// `x` in `unit` from `si` (the conversions are affine), for the range in the unit read.
fn from_si(si: f64, unit: &str, si_unit: &str) -> Option<f64> {
    let b = units::to_si(0.0, unit, si_unit)?;
    let a = units::to_si(1.0, unit, si_unit)? - b;
    (a != 0.0).then(|| (si - b) / a)
}

fn num(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-4..1e7).contains(&a) {
        format!("{}", (x * 1e9).round() / 1e9)
    } else {
        format!("{x:e}")
    }
}

fn dimensioned(text: String, unit: &str) -> String {
    if matches!(unit.trim(), "" | "-" | "1") {
        text
    } else {
        format!("{text} {unit}")
    }
}

impl Implausible {
    /// The range in the unit the value was read in (and in SI when that differs).
    pub fn range_text(&self) -> String {
        let si = dimensioned(format!("[{}, {}]", num(self.range.min), num(self.range.max)), self.unit);
        let same = units::to_si(1.0, &self.written_unit, self.unit) == Some(1.0)
            && units::to_si(0.0, &self.written_unit, self.unit) == Some(0.0);
        match (same, from_si(self.range.min, &self.written_unit, self.unit), from_si(self.range.max, &self.written_unit, self.unit)) {
            (false, Some(lo), Some(hi)) => {
                format!("{} ({si})", dimensioned(format!("[{}, {}]", num(lo), num(hi)), &self.written_unit))
            }
            _ => si,
        }
    }
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: `{}` = {} (read in `{}`) is outside its plausible range {} from {}; a forgotten or wrong unit? (the value is allowed and used)",
            self.file,
            self.path,
            dimensioned(num(self.written_value), &self.written_unit),
            self.written_unit,
            self.range_text(),
            self.source
        )
    }
}

impl DeviceConfig {
    /// Every parameter of the document outside its plausible range, once each, in file order.
    pub fn implausible(&self) -> Vec<Implausible> {
        let Ok(resolved) = self.resolved() else {
            return Vec::new();
        };
        resolved
            .into_iter()
            .filter_map(|p| {
                let pl = plausible(p.path)?;
                (!pl.range.contains(p.value)).then(|| Implausible {
                    file: self.source_name().to_string(),
                    path: p.path,
                    value: p.value,
                    unit: p.unit,
                    written_value: p.written_value,
                    written_unit: p.written_unit,
                    range: pl.range,
                    source: pl.source,
                })
            })
            .collect()
    }
}

/// The plausible-range table of `docs/input-format.md`, generated from [`PLAUSIBLE`].
pub fn plausible_markdown() -> String {
    let mut s = String::from("| path | SI unit | allowed | plausible | source |\n|---|---|---|---|---|\n");
    for p in PLAUSIBLE {
        let (unit, allowed) = super::schema::spec(p.path).map_or(("", String::new()), |s| (s.unit, s.range.describe()));
        let plausible = if p.range.integer {
            p.range.describe()
        } else {
            format!("[{}, {}]", num(p.range.min), num(p.range.max))
        };
        s.push_str(&format!("| `{}` | {unit} | {allowed} | {plausible} | {} |\n", p.path, p.source.replace('|', "/")));
    }
    s
}
