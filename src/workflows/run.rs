//! `pdd run`: one firing, its summary as a table or as JSON, and its archive.
//!
//! Every summary says how the run ended: a run cut short before its terminal event (E4, or the
//! closed bomb's settled tank) is marked incomplete with the events it missed, and balance
//! residuals beyond the run's bound are marked as a failure. A closed bomb has no mechanism:
//! its summary gives the tank instead of the pack and the forces.

use std::fmt::Write as _;

use serde_json::{json, Value};

use crate::model::events::EventKind;
use crate::model::simulate::RunResult;

/// A closed bomb: the gas generator fires into a fixed tank, with no piston or pack.
fn is_closed_bomb(run: &RunResult) -> bool {
    run.params.closed_bomb
}

/// The summary of `pdd run --json` (keys as documented in the README). A closed bomb has
/// `null` for the mechanism's metrics (exit velocity, forces, compression).
pub fn summary_json(run: &RunResult) -> Value {
    let s = &run.summary;
    let st = &run.stats;
    let mechanism = |v: f64| if is_closed_bomb(run) { None } else { Some(v) };
    json!({
        "device": run.params.device.name,
        "test": run.params.device.test.kind.name(),
        "events": run.events.iter().map(|e| json!({"name": e.name(), "time_s": e.time_s})).collect::<Vec<_>>(),
        "p_gg_max_pa": s.p_gg_max.value,
        "t_p_gg_max_s": s.p_gg_max.time_s,
        "p_pl_max_pa": s.p_pl_max.value,
        "t_p_pl_max_s": s.p_pl_max.time_s,
        "p_pl_end_pa": s.p_pl_end_pa,
        "t_grain_burnout_s": run.event_time(EventKind::GrainBurnout),
        "v_exit_m_s": s.v_exit_m_s,
        "force_max_n": mechanism(s.force_max.value),
        "t_force_max_s": mechanism(s.force_max.time_s),
        "force_pressure_max_n": mechanism(s.force_pressure_max.value),
        "t_force_pressure_max_s": mechanism(s.force_pressure_max.time_s),
        "compression_at_break_m": s.compression_at_break_m,
        "mass_residual": s.mass_residual,
        "energy_residual": s.energy_residual,
        "balance_bound": run.balance_bound(),
        "balances_within_bound": run.balances_within_bound(),
        "complete": run.outcome.complete(),
        "outcome": run.outcome.kind_name(),
        "reason": run.outcome.reason(),
        "missing_events": run.outcome.missing().iter().map(|k| k.name()).collect::<Vec<_>>(),
        "solver": {
            "name": run.options.formulation.name(),
            "sundials_version": crate::solver::sundials_version(),
            "rtol": run.options.rtol,
            "atol_scale": run.options.atol_scale,
            "steps": st.steps,
            "fn_evals": st.fn_evals,
            "jac_evals": st.jac_evals,
            "err_test_fails": st.err_test_fails,
            "nonlin_iters": st.nonlin_iters,
            "nonlin_conv_fails": st.nonlin_conv_fails,
            "root_fn_evals": st.root_fn_evals,
            "reinits": run.reinits,
            "t_final_s": run.t_final_s,
        }
    })
}

/// A value with its unit, or "not reached" (without a unit) when the run never got there.
fn opt(v: Option<f64>, scale: f64, prec: usize, unit: &str) -> String {
    v.map(|x| format!("{:>14} {unit}", format!("{:.*}", prec, x * scale)))
        .unwrap_or_else(|| format!("{:>14}", "not reached"))
}

/// The summary as the table `pdd run` prints.
pub fn summary_text(run: &RunResult) -> String {
    let s = &run.summary;
    let st = &run.stats;
    let dev = &run.params.device;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "pddsim run: {} ({}), solver {} rtol {:.0e}",
        dev.name,
        dev.test.kind.name(),
        run.options.formulation.name(),
        run.options.rtol
    );
    let _ = writeln!(out, "\nEvents                                          time [ms]");
    for e in &run.events {
        let _ = writeln!(out, "  {:<44} {:>10.6}", e.name(), e.time_s * 1e3);
    }
    let _ = writeln!(out, "\nKey metrics");
    let _ = writeln!(
        out,
        "  peak gas-generator pressure   {:>14.6} MPa  at {:.6} ms",
        s.p_gg_max.value * 1e-6,
        s.p_gg_max.time_s * 1e3
    );
    if is_closed_bomb(run) {
        write_closed_bomb_metrics(&mut out, run);
    } else {
        write_mechanism_metrics(&mut out, run);
    }
    let _ = writeln!(out, "  mass residual (relative)      {:>14.3e}", s.mass_residual);
    let _ = writeln!(out, "  energy residual (relative)    {:>14.3e}", s.energy_residual);
    for line in failure_lines(run) {
        let _ = writeln!(out, "\n{line}");
    }
    let _ = writeln!(
        out,
        "\nSolver: {} steps, {} function evaluations, {} Jacobians, {} error-test and {} Newton failures, {} root-function evaluations, {} restarts after events; ended at {:.6} ms\n",
        st.steps, st.fn_evals, st.jac_evals, st.err_test_fails, st.nonlin_conv_fails, st.root_fn_evals, run.reinits, run.t_final_s * 1e3
    );
    out
}

/// The plenum, the pack and the forces of a firing with its mechanism.
fn write_mechanism_metrics(out: &mut String, run: &RunResult) {
    let s = &run.summary;
    let _ = writeln!(
        out,
        "  peak plenum pressure          {:>14.7} MPa  at {:.6} ms",
        s.p_pl_max.value * 1e-6,
        s.p_pl_max.time_s * 1e3
    );
    let _ = writeln!(out, "  pack exit velocity            {}", opt(s.v_exit_m_s, 1.0, 6, "m/s"));
    let _ = writeln!(
        out,
        "  peak reaction force           {:>14.6} kN   at {:.6} ms",
        s.force_max.value * 1e-3,
        s.force_max.time_s * 1e3
    );
    let _ = writeln!(
        out,
        "  peak reaction force, pressure {:>14.6} kN   at {:.6} ms",
        s.force_pressure_max.value * 1e-3,
        s.force_pressure_max.time_s * 1e3
    );
    let _ = writeln!(out, "  pack compression at pin break {}", opt(s.compression_at_break_m, 1e3, 6, "mm"));
}

/// The tank of a closed bomb: its peak, the grain burnout, and the pressure at the end.
fn write_closed_bomb_metrics(out: &mut String, run: &RunResult) {
    let s = &run.summary;
    let _ = writeln!(
        out,
        "  peak tank pressure            {:>14.7} MPa  at {:.6} ms",
        s.p_pl_max.value * 1e-6,
        s.p_pl_max.time_s * 1e3
    );
    let burnout = run.event_time(EventKind::GrainBurnout);
    let _ = writeln!(out, "  grain burnout                 {}", opt(burnout, 1e3, 6, "ms"));
    let _ = writeln!(
        out,
        "  tank pressure at the end      {:>14.7} MPa  at {:.6} ms",
        s.p_pl_end_pa * 1e-6,
        run.t_final_s * 1e3
    );
}

/// What went wrong in a run that did not finish normally or whose balances failed: one
/// line each, empty for a good run.
pub fn failure_lines(run: &RunResult) -> Vec<String> {
    let mut lines = Vec::new();
    if !run.outcome.complete() {
        lines.push(format!("INCOMPLETE: {}", run.outcome.reason()));
    }
    if !run.balances_within_bound() {
        let s = &run.summary;
        lines.push(format!(
            "BALANCE FAILED: mass residual {:.3e}, energy residual {:.3e}; the bound at rtol {:e} is {:.3e}",
            s.mass_residual,
            s.energy_residual,
            run.options.rtol,
            run.balance_bound()
        ));
    }
    lines
}
