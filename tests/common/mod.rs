//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod counting_alloc;
pub mod robertson;

/// Formats like C's `%.{prec}e` (two-digit exponent with sign), the format SUNDIALS' examples print.
pub fn c_exp(x: f64, prec: usize) -> String {
    let s = format!("{:.*e}", prec, x);
    let (mantissa, exp) = s.split_once('e').expect("Rust's {:e} always has an exponent");
    let e: i32 = exp.parse().expect("exponent is an integer");
    format!("{mantissa}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
}

/// Reads a file shipped with the tests; a missing file fails the test.
pub fn fixture(rel: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("missing test fixture {}: {e}", path.display()))
}
