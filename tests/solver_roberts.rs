//! SUNDIALS' own examples cvRoberts_dns and idaRoberts_dns, run through the safe solver layer
//! with the examples' settings, against the published outputs in `tests/oracles/` (SUNDIALS
//! 6.x; Debian's 6.4.1 reproduces them; `tests/oracles/README.md` says where they come from).
//! Every number the examples print must match to the digits printed: root times, states at
//! output times, root directions, step counts, orders, step sizes and the final statistics; the
//! root times also to full precision (the README's table).

mod common;

use common::robertson::{RobertsDae, RobertsOde};
use common::{c_exp, fixture};
use pddsim::solver::{AbsTol, Cvode, Ida, Integrator, Outcome, RootDirection, SolverOptions};

/// The oracle's value after `key =` on the "Final Statistics" block.
fn final_stat(out: &str, key: &str) -> String {
    out.lines()
        .find_map(|l| {
            l.strip_prefix(key).and_then(|rest| rest.trim_start().strip_prefix('=')).map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| panic!("oracle has no '{key}'"))
}

#[test]
fn cv_roberts_dns_matches_published_output() {
    let oracle = fixture("oracles/cvRoberts_dns.out");
    let expected: Vec<String> = oracle
        .lines()
        .filter(|l| l.starts_with("At t") || l.contains("rootsfound"))
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect();
    assert_eq!(expected.len(), 16, "oracle has 14 outputs and 2 root lines");

    let mut opts = SolverOptions::new(1.0e-4, AbsTol::Vector(vec![1.0e-8, 1.0e-14, 1.0e-6]));
    opts.max_steps = 500;
    let mut cv = Cvode::new(RobertsOde, 0.0, &[1.0, 0.0, 0.0], &opts).unwrap();
    cv.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();

    let mut got = Vec::new();
    let (mut tout, mut iout) = (0.4, 0);
    while iout < 12 {
        let outcome = cv.solve_to(tout).unwrap();
        let y = cv.state();
        got.push(format!("At t = {} y = {} {} {}", c_exp(cv.t(), 4), c_exp(y[0], 6), c_exp(y[1], 6), c_exp(y[2], 6)));
        match outcome {
            Outcome::Root(info) => got.push(format!("rootsfound[] = {} {}", info[0], info[1])),
            Outcome::Reached => {
                iout += 1;
                tout *= 10.0;
            }
            other => panic!("unexpected outcome {other:?}"),
        }
    }
    assert_eq!(got, expected);

    let s = cv.stats();
    assert_eq!(s.steps.to_string(), final_stat(&oracle, "Steps"));
    assert_eq!(s.fn_evals.to_string(), final_stat(&oracle, "RHS fn evals"));
    assert_eq!(s.err_test_fails.to_string(), final_stat(&oracle, "Error test fails"));
    assert_eq!(s.nonlin_iters.to_string(), final_stat(&oracle, "NLS iters"));
    assert_eq!(s.nonlin_conv_fails.to_string(), final_stat(&oracle, "NLS fails"));
    assert_eq!(s.lin_setups.to_string(), final_stat(&oracle, "LS setups"));
    assert_eq!(s.jac_evals.to_string(), final_stat(&oracle, "Jac fn evals"));
    assert_eq!(s.root_fn_evals.to_string(), final_stat(&oracle, "Root fn evals"));
    assert_eq!(cv.roots_found(), 2);
}

/// The full-precision root times of `example` from the table in `tests/oracles/README.md`.
fn full_precision_roots(example: &str) -> [f64; 2] {
    let readme = fixture("oracles/README.md");
    let row = readme
        .lines()
        .find(|l| l.starts_with(&format!("| {example} |")))
        .unwrap_or_else(|| panic!("tests/oracles/README.md has no row for {example}"));
    let cells: Vec<f64> = row
        .split('|')
        .skip(2)
        .filter(|c| !c.trim().is_empty())
        .map(|c| c.trim().parse().unwrap_or_else(|e| panic!("{example}: root time '{c}': {e}")))
        .collect();
    assert_eq!(cells.len(), 2, "{example}: expected two root times in '{row}'");
    [cells[0], cells[1]]
}

/// Each root within 1e-15 relative (a few units in the last place) of the oracle's.
fn assert_roots_match(roots: &[f64], oracle: [f64; 2]) {
    assert_eq!(roots.len(), 2, "{roots:?}");
    for (got, want) in roots.iter().zip(oracle) {
        assert!((got - want).abs() <= 1e-15 * want, "root at {got:.17e}, oracle {want:.17e}");
    }
}

#[test]
fn cv_roberts_root_times_full_precision() {
    let oracle = full_precision_roots("cvRoberts_dns");
    let opts = SolverOptions::new(1.0e-4, AbsTol::Vector(vec![1.0e-8, 1.0e-14, 1.0e-6]));
    let mut cv = Cvode::new(RobertsOde, 0.0, &[1.0, 0.0, 0.0], &opts).unwrap();
    cv.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();
    let mut roots = Vec::new();
    let mut tout = 0.4;
    while tout < 4.1e10 {
        match cv.solve_to(tout).unwrap() {
            Outcome::Root(_) => roots.push(cv.t()),
            _ => tout *= 10.0,
        }
    }
    assert_roots_match(&roots, oracle);
}

#[test]
fn ida_roberts_dns_matches_published_output() {
    let oracle = fixture("oracles/idaRoberts_dns.out");
    let table: Vec<String> = oracle
        .lines()
        .filter(|l| l.contains('|') && !l.trim_start().starts_with('t') || l.contains("rootsfound"))
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect();
    assert_eq!(table.len(), 16, "oracle has 14 outputs and 2 root lines");

    let opts = SolverOptions::new(1.0e-4, AbsTol::Vector(vec![1.0e-8, 1.0e-6, 1.0e-6]));
    let mut ida = Ida::new(RobertsDae, 0.0, &[1.0, 0.0, 0.0], &[-0.04, 0.04, 0.0], &opts).unwrap();
    ida.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();

    let mut got = Vec::new();
    let (mut tout, mut iout) = (0.4, 0);
    while iout < 12 {
        let outcome = ida.solve_to(tout).unwrap();
        let y = ida.state().to_vec();
        let s = ida.stats();
        got.push(format!(
            "{} {} {} {} | {} {} {}",
            c_exp(ida.t(), 4),
            c_exp(y[0], 4),
            c_exp(y[1], 4),
            c_exp(y[2], 4),
            s.steps,
            s.last_order,
            c_exp(s.last_step_s, 4)
        ));
        match outcome {
            Outcome::Root(info) => got.push(format!("rootsfound[] = {} {}", info[0], info[1])),
            Outcome::Reached => {
                iout += 1;
                tout *= 10.0;
            }
            other => panic!("unexpected outcome {other:?}"),
        }
    }
    assert_eq!(got, table);

    let s = ida.stats();
    assert_eq!(s.steps.to_string(), final_stat(&oracle, "Steps"));
    assert_eq!(s.fn_evals.to_string(), final_stat(&oracle, "Residual fn evals"));
    assert_eq!(s.err_test_fails.to_string(), final_stat(&oracle, "Error test fails"));
    assert_eq!(s.nonlin_iters.to_string(), final_stat(&oracle, "NLS iters"));
    assert_eq!(s.nonlin_conv_fails.to_string(), final_stat(&oracle, "NLS fails"));
    assert_eq!(s.jac_evals.to_string(), final_stat(&oracle, "Jac fn evals"));
    assert_eq!(s.root_fn_evals.to_string(), final_stat(&oracle, "Root fn evals"));
}

#[test]
fn ida_roberts_root_times_full_precision() {
    let oracle = full_precision_roots("idaRoberts_dns");
    let opts = SolverOptions::new(1.0e-4, AbsTol::Vector(vec![1.0e-8, 1.0e-6, 1.0e-6]));
    let mut ida = Ida::new(RobertsDae, 0.0, &[1.0, 0.0, 0.0], &[-0.04, 0.04, 0.0], &opts).unwrap();
    ida.set_roots(&[RootDirection::Either, RootDirection::Either]).unwrap();
    let mut roots = Vec::new();
    let mut tout = 0.4;
    while tout < 4.1e10 {
        match ida.solve_to(tout).unwrap() {
            Outcome::Root(_) => roots.push(ida.t()),
            _ => tout *= 10.0,
        }
    }
    assert_roots_match(&roots, oracle);
}
