//! Units accepted in device files and their conversion to SI.
//!
//! Every parameter has one SI unit (fixed by the schema in `schema.rs`); a file may write a value
//! in that unit or in one of the engineering units listed here. Conversion is `si = value *
//! factor + offset`; the offset exists only for temperatures in degC.

/// One accepted unit: its spelling, the SI unit it converts to, and the affine conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitDef {
    pub name: &'static str,
    pub si: &'static str,
    pub factor: f64,
    pub offset: f64,
}

const fn u(name: &'static str, si: &'static str, factor: f64) -> UnitDef {
    UnitDef { name, si, factor, offset: 0.0 }
}

/// The SI units used by the schema; each converts to itself.
pub const SI_UNITS: &[&str] = &[
    "-", "kg", "m", "m2", "m3", "s", "K", "Pa", "N", "rad", "m/s", "m/s2", "1/m", "1/K", "kg/m3", "m3/kg", "kg/mol",
    "J/mol", "W/m2K", "J/kgK", "N s/m", "Hz",
];

/// Engineering units and their conversion to SI (exact factors where a definition exists).
pub const UNITS: &[UnitDef] = &[
    u("g", "kg", 1e-3),
    u("mg", "kg", 1e-6),
    u("lb", "kg", 0.453_592_37),
    u("mm", "m", 1e-3),
    u("cm", "m", 1e-2),
    u("um", "m", 1e-6),
    u("µm", "m", 1e-6),
    u("in", "m", 0.0254),
    u("mm2", "m2", 1e-6),
    u("cm2", "m2", 1e-4),
    u("mm3", "m3", 1e-9),
    u("cm3", "m3", 1e-6),
    u("cc", "m3", 1e-6),
    u("mL", "m3", 1e-6),
    u("L", "m3", 1e-3),
    u("ms", "s", 1e-3),
    u("kHz", "Hz", 1e3),
    u("us", "s", 1e-6),
    u("µs", "s", 1e-6),
    UnitDef { name: "degC", si: "K", factor: 1.0, offset: 273.15 },
    UnitDef { name: "°C", si: "K", factor: 1.0, offset: 273.15 },
    u("kPa", "Pa", 1e3),
    u("MPa", "Pa", 1e6),
    u("GPa", "Pa", 1e9),
    u("mbar", "Pa", 1e2),
    u("bar", "Pa", 1e5),
    u("atm", "Pa", 101_325.0),
    u("psi", "Pa", 6_894.757_293_168_361),
    u("kN", "N", 1e3),
    u("lbf", "N", 4.448_221_615_260_5),
    u("deg", "rad", std::f64::consts::PI / 180.0),
    u("°", "rad", std::f64::consts::PI / 180.0),
    u("mm/s", "m/s", 1e-3),
    u("cm/s", "m/s", 1e-2),
    u("1/mm", "1/m", 1e3),
    // A temperature difference in degC equals one in K, so a sensitivity per degC is per K.
    u("1/degC", "1/K", 1.0),
    u("g/cm3", "kg/m3", 1e3),
    u("kg/L", "kg/m3", 1e3),
    u("g/L", "kg/m3", 1.0),
    u("cm3/g", "m3/kg", 1e-3),
    u("L/kg", "m3/kg", 1e-3),
    u("g/mol", "kg/mol", 1e-3),
    u("kJ/mol", "J/mol", 1e3),
    u("kW/m2K", "W/m2K", 1e3),
    u("kJ/kgK", "J/kgK", 1e3),
    u("kg/s", "N s/m", 1.0),
];

/// Spelling variants that mean the same unit: whitespace, `*`, `·`, `^` and parentheses are
/// ignored, so `W/(m2 K)`, `N*s/m` and `m/s^2` match `W/m2K`, `N s/m` and `m/s2`.
fn normalize(unit: &str) -> String {
    unit.chars().filter(|c| !c.is_whitespace() && !matches!(c, '*' | '·' | '^' | '(' | ')')).collect()
}

fn is_dimensionless(n: &str) -> bool {
    matches!(n, "-" | "" | "1")
}

/// Converts `value` written in `unit` to the SI unit `si`. Returns `None` when `unit` is not
/// accepted for `si`.
pub fn to_si(value: f64, unit: &str, si: &str) -> Option<f64> {
    let n = normalize(unit);
    let si_n = normalize(si);
    if n == si_n || (is_dimensionless(&n) && is_dimensionless(&si_n)) {
        return Some(value);
    }
    // W/m2/K and J/kg/K are common spellings of the per-kelvin units.
    let n_alt = n.replace("/K", "K");
    UNITS
        .iter()
        .find(|d| normalize(d.si) == si_n && (normalize(d.name) == n || normalize(d.name) == n_alt))
        .map(|d| value * d.factor + d.offset)
        .or_else(|| (n_alt == si_n).then_some(value))
}

/// Units accepted for the SI unit `si` (the SI unit first), for error messages and the docs.
pub fn accepted(si: &str) -> Vec<&'static str> {
    let si_n = normalize(si);
    SI_UNITS
        .iter()
        .copied()
        .filter(|s| normalize(s) == si_n)
        .chain(UNITS.iter().filter(|d| normalize(d.si) == si_n).map(|d| d.name))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn engineering_units_convert() {
        assert_eq!(to_si(8.01, "g", "kg"), Some(8.01e-3));
        assert_eq!(to_si(18.8, "cm3", "m3"), Some(18.8e-6));
        assert_eq!(to_si(30.0, "MPa", "Pa"), Some(30e6));
        assert_eq!(to_si(21.0, "degC", "K"), Some(294.15));
        assert!((to_si(650.0, "psi", "Pa").unwrap() - 4_481_592.24).abs() < 0.01);
        assert_eq!(to_si(1.6, "g/cm3", "kg/m3"), Some(1600.0));
        assert_eq!(to_si(3.0, "W/(m2 K)", "W/m2K"), Some(3.0));
        assert_eq!(to_si(3.0, "J/kg/K", "J/kgK"), Some(3.0));
        assert_eq!(to_si(2.0, "kJ/kg/K", "J/kgK"), Some(2000.0));
        assert_eq!(to_si(150.0, "N*s/m", "N s/m"), Some(150.0));
        assert_eq!(to_si(0.5, "", "-"), Some(0.5));
    }

    #[test]
    fn wrong_dimension_is_rejected() {
        assert_eq!(to_si(1.0, "g", "m"), None);
        assert_eq!(to_si(1.0, "degC", "1/K"), None);
        assert_eq!(to_si(1.0, "PA", "Pa"), None);
        assert_eq!(to_si(1.0, "kg", "-"), None);
    }

    #[test]
    fn every_engineering_unit_targets_a_schema_si_unit() {
        for d in UNITS {
            assert!(SI_UNITS.contains(&d.si), "{} -> {}", d.name, d.si);
            assert_eq!(accepted(d.si)[0], d.si);
        }
    }
}
