//! Forward sensitivities (CVODES with the sensitivity right-hand side of
//! `model::simulate::sensitivity` and the jumps at every event) against central finite
//! differences of full IDA runs on the reference device (docs/sensitivities.md).
//!
//! Asserted: every metric (event times E1 to E4 across the jumps at the burst disk, the
//! stack's start, the grain's phases, the pins, the pack out and the stroke end; the peaks; the
//! exit velocity) for every parameter of thesis Tables 20-23, and the vent-complete time E4,
//! where the plenum ends within E4_tol of ambient, for the parameters that set the plenum's
//! pressure at a fixed state there (bore, ambient pressure). A metric that does not depend on the parameter (normalised
//! sensitivity below 1e-3 by finite differences) is left out of the count, not asserted: two
//! zeros agree trivially.

use std::process::Command;

use pddsim::config::DeviceConfig;
use pddsim::workflows::metrics::{Metric, ALL};
use pddsim::workflows::sensitivity::{agreement, finite_differences, forward, forward_derivative, FD_STEP};

const RTOL_FULL: f64 = 1e-12;
const RTOL_FORWARD: f64 = 1e-12;

fn check(path: &str, metrics: &[Metric]) {
    let cfg = DeviceConfig::reference();
    let fs = forward(&cfg, &[path], RTOL_FORWARD).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert!(fs.completed, "{path}: the sensitivity run did not reach E4");
    let fd = finite_differences(&cfg, &[path.to_string()], FD_STEP, RTOL_FULL);
    let nominal = pddsim::workflows::sensitivity::run_metrics(&cfg, RTOL_FULL).unwrap();
    let value = cfg.get(path).unwrap();
    for m in metrics {
        let k = ALL.iter().position(|x| x == m).unwrap();
        let a = forward_derivative(&fs, *m, 0, false).unwrap_or_else(|| panic!("{path}: no forward {m:?}"));
        let b = fd.derivatives[0][k].unwrap_or_else(|| panic!("{path}: no finite difference {m:?}"));
        let mv = m.value(&nominal, false).unwrap();
        let (rel, ok) = agreement(a, b, value, mv);
        assert!(ok, "{path}, {}: forward {a:e} vs finite differences {b:e} (relative {rel:.2e})", m.label());
        // A derivative that is zero in both would pass trivially: these are not.
        assert!(
            (b * value / mv).abs() > 1e-3,
            "{path}, {}: normalised {:.2e} is too small to test",
            m.label(),
            b * value / mv
        );
    }
}

/// Every metric of `path` that depends on it agrees; returns how many were compared.
fn check_all(path: &str) -> usize {
    let cfg = DeviceConfig::reference();
    let nominal = pddsim::workflows::sensitivity::run_metrics(&cfg, RTOL_FULL).unwrap();
    let fd = finite_differences(&cfg, &[path.to_string()], FD_STEP, RTOL_FULL);
    let value = cfg.get(path).unwrap();
    let metrics: Vec<Metric> = ALL
        .iter()
        .enumerate()
        .filter(|(k, m)| {
            let (Some(d), Some(mv)) = (fd.derivatives[0][*k], m.value(&nominal, false)) else { return false };
            (d * value / mv).abs() > 1e-3
        })
        .map(|(_, m)| *m)
        .collect();
    check(path, &metrics);
    metrics.len()
}

#[test]
fn every_thesis_parameter_agrees_on_every_metric_that_depends_on_it() {
    let mut compared = 0;
    for p in pddsim::workflows::sensitivity::THESIS_PARAMETERS {
        compared += check_all(p.path);
    }
    println!("{compared} parameter-metric pairs compared");
    // Ten parameters and eleven metrics: 88 pairs depend on their parameter (measured).
    assert!(compared >= 88, "only {compared} pairs compared");
}

#[test]
fn the_vent_complete_time_agrees_where_the_plenum_sits_near_ambient() {
    // E4 is p_PL = P_op (1 + E4_tol): the plenum is within 1e-3 of ambient, where the vent
    // law's regularised sqrt(dp) bends on a scale of 1e-6 p. The bore (plenum volume) and the
    // ambient pressure move dp at a fixed state; a parameter step of 1e-3 crossed that bend
    // and gave 263 against -1.73 (bore) and 90.5 against -0.81 (P_op), normalised.
    check("mortar.tube.D_bore", &[Metric::E4, Metric::PplMax, Metric::VExit]);
    check("environment.operation.P_op", &[Metric::E2, Metric::E4]);
    check("gas_generator.chamber.V_cc", &[Metric::E2]);
    check("mortar.tube.L_PL0", &[Metric::E4]);
}

#[test]
fn orifice_cd_event_times_peaks_and_exit_velocity_agree_with_finite_differences() {
    check("gas_generator.orifices.Cd", &[Metric::E2, Metric::E3, Metric::E4, Metric::PggMax, Metric::VExit]);
}

#[test]
fn post_combustion_volume_and_pin_strength_agree_with_finite_differences() {
    check("gas_generator.chamber.V_pcc", &[Metric::E2, Metric::E3, Metric::E4, Metric::PplMax, Metric::VExit]);
    check("mortar.shear_pins.F_pin", &[Metric::E2, Metric::E3, Metric::PplMax, Metric::VExit, Metric::ForceMax]);
}

#[test]
fn plenum_heat_transfer_and_length_agree_with_finite_differences() {
    check("mortar.heat.hc_PL", &[Metric::E2, Metric::E3, Metric::E4, Metric::TplMax, Metric::VExit]);
    check("mortar.tube.L_PL0", &[Metric::E2, Metric::E3, Metric::PplMax, Metric::VExit, Metric::ForceMax]);
}

#[test]
fn parameters_that_move_e1_carry_its_jump_to_the_later_events() {
    // The burst pressure and the chamber volume move E1; the events after it see the jump
    // s+ = s- + (f- - f+) dtau/dp and the post-combustion volume's opening time dq = dtau.
    check("gas_generator.chamber.P_burst", &[Metric::E1, Metric::E2, Metric::E3, Metric::E4]);
    check("gas_generator.chamber.V_cc", &[Metric::E1, Metric::E3, Metric::E4, Metric::PggMax]);
}

#[test]
fn the_time_of_an_event_moves_with_its_own_threshold_as_the_finite_differences_say() {
    // E1 with the burst pressure, E2 with the pin strength: dtau/dp = -(dg/dp)/(dg/dt) alone.
    check("gas_generator.chamber.P_burst", &[Metric::E1]);
    check("mortar.shear_pins.F_pin", &[Metric::E2]);
}

#[test]
fn an_orifice_count_is_differentiated_through_the_effective_area_it_enters() {
    // n enters only Cd n A: d ln M / d ln n = d ln M / d ln Cd. The two runs' stencils hold
    // the same effective areas up to the last bits of Cd (n + h)/n against Cd + h', which the
    // integrator at rtol 1e-12 carries to about 1e-8 of the derivative (measured 1.6e-8).
    let cfg = DeviceConfig::reference();
    let by_n = forward(&cfg, &["gas_generator.orifices.n_orifices"], RTOL_FORWARD).unwrap();
    let by_cd = forward(&cfg, &["gas_generator.orifices.Cd"], RTOL_FORWARD).unwrap();
    let (n, cd) =
        (cfg.get("gas_generator.orifices.n_orifices").unwrap(), cfg.get("gas_generator.orifices.Cd").unwrap());
    for m in [Metric::E2, Metric::PggMax, Metric::VExit] {
        let a = forward_derivative(&by_n, m, 0, false).unwrap() * n;
        let b = forward_derivative(&by_cd, m, 0, false).unwrap() * cd;
        assert!((a - b).abs() <= 1e-6 * b.abs(), "{m:?}: {a:e} vs {b:e}");
    }
}

#[test]
fn pdd_sensitivity_prints_its_tables_writes_hdf5_and_refuses_a_count_without_a_derivative() {
    let dir = std::env::temp_dir().join(format!("pdd-sensitivity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = dir.join("sens.h5");
    let out = Command::new(env!("CARGO_BIN_EXE_pdd"))
        .args(["sensitivity", "--params", "gas_generator.orifices.Cd,mortar.tube.L_PL0", "-o"])
        .arg(&h5)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.contains("Percent change at the thesis' steps") && text.contains("+10%") && text.contains("-20%"),
        "{text}"
    );
    assert!(text.contains("d ln M / d ln p") && text.contains("mortar.tube.L_PL0 = 1.000000e-2 m"), "{text}");
    let f = pddsim::io::archive::ArchiveReader::open(&h5).unwrap();
    assert_eq!(f.attr_str("/", "format").unwrap(), "pddsim-sensitivity/1");
    assert!(f.attr_str("/", "command_line").unwrap().contains("sensitivity --params"));
    let (fw, rows, cols) = f.read_f64_2d("/forward").unwrap();
    assert_eq!((rows, cols), (2, ALL.len()));
    let (fd, _, _) = f.read_f64_2d("/finite_difference").unwrap();
    // Cd's E2 column agrees between the two tables of the file.
    assert!((fw[1] - fd[1]).abs() < 1e-4 * fd[1].abs(), "{} vs {}", fw[1], fd[1]);

    // A reader of run archives names what the file is and which command wrote it.
    let plot = Command::new(env!("CARGO_BIN_EXE_pdd")).arg("plot").arg(&h5).output().unwrap();
    assert!(String::from_utf8_lossy(&plot.stderr).contains("written by `pdd sensitivity -o`"));
    let bad = Command::new(env!("CARGO_BIN_EXE_pdd"))
        .args(["sensitivity", "--params", "gas_generator.initiators.n_init"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("n_init"));
    let unknown =
        Command::new(env!("CARGO_BIN_EXE_pdd")).args(["sensitivity", "--params", "mortar.tube.nope"]).output().unwrap();
    assert_eq!(unknown.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn pdd_sensitivity_all_ranks_every_numeric_parameter_and_writes_the_normalised_table() {
    let dir = std::env::temp_dir().join(format!("pdd-sensitivity-all-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = dir.join("all.h5");
    let out = Command::new(env!("CARGO_BIN_EXE_pdd"))
        .args(["sensitivity", "--params", "gas_generator.orifices.Cd", "--all", "--rtol", "1e-10", "-o"])
        .arg(&h5)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("Which parameters matter"), "{text}");
    let f = pddsim::io::archive::ArchiveReader::open(&h5).unwrap();
    let names = f.read_str_1d("/all/parameters").unwrap();
    let (norm, rows, cols) = f.read_f64_2d("/all/normalised").unwrap();
    assert_eq!((rows, cols), (names.len(), ALL.len()));
    // Every real parameter of the device but the run's settings, and none that is zero.
    let cfg = DeviceConfig::reference();
    let expected = pddsim::workflows::sensitivity::numeric_parameters(&cfg);
    assert_eq!(names, expected);
    assert!(names.len() > 50, "{} parameters", names.len());
    // The ranking's row of Cd is the comparison table's finite difference of Cd, normalised.
    let (fd, _, _) = f.read_f64_2d("/finite_difference").unwrap();
    let nominal = f.read_f64_1d("/nominal").unwrap();
    let cd = names.iter().position(|n| n == "gas_generator.orifices.Cd").unwrap();
    let value = cfg.get("gas_generator.orifices.Cd").unwrap();
    for k in 0..cols {
        let (a, b) = (norm[cd * cols + k], fd[k] * value / nominal.values[k]);
        assert!(a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-12 * b.abs().max(1e-12), "{k}: {a} vs {b}");
    }
    // Five parameters named per metric, each with its signed normalised sensitivity.
    let line = text.lines().find(|l| l.trim_start().starts_with("E2 shear pins break") && l.contains(", ")).unwrap();
    assert_eq!(line.matches(", ").count(), 4, "{line}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unknown_parameter_gets_the_did_you_mean_of_the_rest_of_the_cli() {
    // Broke: `--params cd` said "unknown parameter cd" with no hint.
    for (typed, meant) in [
        ("cd", "gas_generator.orifices.Cd"),
        ("gas_generator.orifices.cd", "gas_generator.orifices.Cd"),
        ("gas_generator.orifices.D_orifise", "gas_generator.orifices.D_orifice"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_pdd")).args(["sensitivity", "--params", typed]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(&format!("unknown parameter {typed}; did you mean `{meant}`?")), "{typed}: {err}");
        assert!(o.stdout.is_empty(), "refused before any run");
    }
}
