//! The writer: a run into an archive of the layout `docs/hdf5-layout.md` (`pddsim-archive/1`).
//! Everything but the attribute `created_utc` is a function of the input, the options and
//! the tool version, so two runs of the same input give byte-identical datasets.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::config::{DeviceConfig, OptionValue, ResolvedParam, OPTIONS};
use crate::io::archive::{ArchiveError, ArchiveWriter};
use crate::model::simulate::{Recording, RunResult, CHANNELS};
use crate::model::state::STATES;

/// Value of the root attribute `format` this writer produces.
pub const FORMAT: &str = "pddsim-archive/1";

/// What the archive records about where a run came from.
pub struct RunInput<'a> {
    /// The input file's text exactly as given.
    pub input_json: &'a str,
    pub input_source: &'a str,
    pub config: &'a DeviceConfig,
    /// Every resolved parameter (`DeviceConfig::resolved`).
    pub parameters: Vec<ResolvedParam>,
    pub command_line: &'a str,
}

/// SHA-256 of a text, lower-case hex.
pub fn sha256_hex(text: &str) -> String {
    Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// Creates the file of a study (a sweep, the scenarios, a sensitivity study, a Monte Carlo
/// campaign) with the root attributes every such file carries: `format`, `created_utc` and
/// `command_line` (docs/hdf5-layout.md).
pub fn create_study_archive(path: &Path, format: &str, command_line: &str) -> Result<ArchiveWriter, ArchiveError> {
    let mut w = ArchiveWriter::create(path)?;
    w.set_attr_str("/", "format", format)?;
    w.set_attr_str("/", "created_utc", &utc_now())?;
    w.set_attr_str("/", "command_line", command_line)?;
    Ok(w)
}

/// The current time as ISO 8601 UTC (civil date from the Unix day count).
pub fn utc_now() -> String {
    let secs =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Howard Hinnant's days-to-civil algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

fn write_recording(
    w: &mut ArchiveWriter,
    rec: &Recording,
    time_group: &str,
    derived_group: &str,
) -> Result<(), ArchiveError> {
    w.write_f64_1d(&format!("{time_group}/time"), &rec.time_s, "s", "time since the firing command")?;
    for (spec, col) in CHANNELS.iter().zip(&rec.columns) {
        let group = if spec.group == "derived" { derived_group } else { time_group };
        w.write_f64_1d(&format!("{group}/{}", spec.name), col, spec.unit, spec.description)?;
    }
    Ok(())
}

/// Writes the archive to `path` (through a temporary file renamed at the end).
pub fn write_run_archive(path: &Path, run: &RunResult, input: &RunInput<'_>) -> Result<PathBuf, ArchiveError> {
    let mut w = ArchiveWriter::create(path)?;
    let dev = &run.params.device;
    w.set_attr_str("/", "format", FORMAT)?;
    w.set_attr_str("/", "title", &format!("{} ({})", dev.name, dev.test.kind.name()))?;
    let created = utc_now();
    w.set_attr_str("/", "created_utc", &created)?;

    // /config
    w.write_scalar_str("/config/input_json", input.input_json, "-", "the input file exactly as given")?;
    w.write_scalar_str("/config/input_source", input.input_source, "-", "where the input came from")?;
    let resolved = &input.parameters;
    let col = |f: &dyn Fn(&ResolvedParam) -> String| resolved.iter().map(f).collect::<Vec<_>>();
    w.write_str_1d(
        "/config/parameters/path",
        &col(&|r| r.path.to_string()),
        "-",
        "dotted path of every resolved parameter",
    )?;
    let values: Vec<f64> = resolved.iter().map(|r| r.value).collect();
    w.write_f64_1d(
        "/config/parameters/value",
        &values,
        "see /config/parameters/unit",
        "SI value of each parameter, aligned with path",
    )?;
    w.write_str_1d("/config/parameters/unit", &col(&|r| r.unit.to_string()), "-", "SI unit of each parameter")?;
    w.write_str_1d("/config/parameters/description", &col(&|r| r.description.clone()), "-", "what each parameter is")?;
    w.write_str_1d("/config/parameters/source", &col(&|r| r.source.clone()), "-", "where each value comes from")?;
    let mut names = Vec::new();
    let mut option_values = Vec::new();
    for o in OPTIONS.iter() {
        if let Ok(v) = input.config.get_option(o.path) {
            names.push(o.path.to_string());
            option_values.push(match v {
                OptionValue::Bool(b) => b.to_string(),
                OptionValue::Choice(c) => c,
            });
        }
    }
    w.write_str_1d("/config/options/name", &names, "-", "switches of the model and test groups")?;
    w.write_str_1d("/config/options/value", &option_values, "-", "value of each switch, as text")?;

    // /timeseries, /derived, /timeseries/steps
    write_recording(&mut w, &run.grid, "/timeseries", "/derived")?;
    write_recording(&mut w, &run.steps, "/timeseries/steps", "/timeseries/steps")?;

    // /events
    let ev_names: Vec<String> = run.events.iter().map(|e| e.name()).collect();
    let ev_times: Vec<f64> = run.events.iter().map(|e| e.time_s).collect();
    w.write_str_1d("/events/name", &ev_names, "-", "event names, thesis code first")?;
    w.write_f64_1d("/events/time", &ev_times, "s", "event times")?;
    let cols = STATES.len();
    let flat: Vec<f64> =
        run.events.iter().flat_map(|e| e.state.iter().copied().chain(std::iter::repeat(f64::NAN)).take(cols)).collect();
    w.write_f64_2d(
        "/events/state",
        &flat,
        run.events.len(),
        cols,
        "see /events/state_units",
        "full state at each event (one row per event)",
    )?;
    w.write_str_1d(
        "/events/state_names",
        &STATES.iter().map(|s| s.name).collect::<Vec<_>>(),
        "-",
        "name of each state column",
    )?;
    w.write_str_1d(
        "/events/state_units",
        &STATES.iter().map(|s| s.unit).collect::<Vec<_>>(),
        "-",
        "unit of each state column",
    )?;

    // /summary
    let s = &run.summary;
    // A closed bomb has no mechanism: its forces are not zero, they do not exist.
    let mechanism = |v: f64| if run.params.closed_bomb { f64::NAN } else { v };
    let scalars: [(&str, f64, &str, &str); 15] = [
        ("p_gg_max", s.p_gg_max.value, "Pa", "peak gas-generator pressure"),
        ("t_p_gg_max", s.p_gg_max.time_s, "s", "time of the peak gas-generator pressure"),
        ("p_pl_max", s.p_pl_max.value, "Pa", "peak plenum (closed bomb: tank) pressure"),
        ("t_p_pl_max", s.p_pl_max.time_s, "s", "time of the peak plenum (closed bomb: tank) pressure"),
        ("p_pl_end", s.p_pl_end_pa, "Pa", "plenum (closed bomb: tank) pressure at the end of the run"),
        ("v_exit", s.v_exit_m_s.unwrap_or(f64::NAN), "m/s", "pack velocity as it leaves the tube (NaN: it did not)"),
        ("force_max", mechanism(s.force_max.value), "N", "peak reaction force (kinematic form; NaN: closed bomb)"),
        ("t_force_max", mechanism(s.force_max.time_s), "s", "time of the peak reaction force"),
        (
            "force_pressure_max",
            mechanism(s.force_pressure_max.value),
            "N",
            "peak reaction force (pressure form; NaN: closed bomb)",
        ),
        (
            "t_force_pressure_max",
            mechanism(s.force_pressure_max.time_s),
            "s",
            "time of the peak pressure-form reaction force",
        ),
        (
            "compression_at_break",
            s.compression_at_break_m.unwrap_or(f64::NAN),
            "m",
            "pack compression when the shear pins break (NaN: they did not)",
        ),
        ("mass_residual", s.mass_residual, "1", "largest relative mass-balance residual over the run"),
        ("energy_residual", s.energy_residual, "1", "largest relative energy-balance residual over the run"),
        (
            "balance_bound",
            run.balance_bound(),
            "1",
            "largest residual the run may have: max(100 max(rtol, atol_scale), 1e-9)",
        ),
        ("t_end", run.t_final_s, "s", "simulated time at which the run ended"),
    ];
    for (name, v, unit, desc) in scalars {
        w.write_scalar_f64(&format!("/summary/{name}"), v, unit, desc)?;
    }
    let flags: [(&str, bool, &str); 2] = [
        (
            "complete",
            run.outcome.complete(),
            "1: the run reached its terminal event (or a flight its end time); 0: see outcome and reason",
        ),
        (
            "balances_within_bound",
            run.balances_within_bound(),
            "1: both residuals are within balance_bound; 0: the balances failed",
        ),
    ];
    for (name, v, desc) in flags {
        w.write_scalar_i64(&format!("/summary/{name}"), i64::from(v), "1", desc)?;
    }
    w.write_scalar_str(
        "/summary/outcome",
        run.outcome.kind_name(),
        "-",
        "how the run ended: terminal_event, flight_to_end_time, end_time or time_limit",
    )?;
    w.write_scalar_str("/summary/reason", &run.outcome.reason(), "-", "how the run ended, in words")?;
    // One scalar string, not a 1-D list: a list of length 0 when nothing is missing is an empty
    // dataspace, which h5diff reports as "not comparable" between two identical archives.
    let missing: Vec<String> = run.outcome.missing().iter().map(|k| k.name()).collect();
    w.write_scalar_str(
        "/summary/missing_events",
        &missing.join(super::read::MISSING_EVENTS_SEPARATOR),
        "-",
        "events of the sequence the run did not reach, separated by \"; \" (empty: none)",
    )?;

    // /solver
    w.write_scalar_str(
        "/solver/name",
        run.options.formulation.name(),
        "-",
        "ida: index-1 DAE on IDAS; cvode: explicit ODE on CVODES",
    )?;
    w.write_scalar_str(
        "/solver/sundials_version",
        &crate::solver::sundials_version(),
        "-",
        "version of the SUNDIALS library loaded",
    )?;
    w.write_scalar_f64("/solver/rtol", run.options.rtol, "1", "relative tolerance")?;
    w.write_scalar_f64(
        "/solver/atol_scale",
        run.options.atol_scale,
        "1",
        "absolute tolerances are this times each state's typical magnitude",
    )?;
    w.write_scalar_f64(
        "/solver/dt_output",
        run.options.dt_output_s,
        "s",
        "spacing of the output grid from the firing command to E4",
    )?;
    w.write_scalar_f64(
        "/solver/dt_output_flight",
        run.options.dt_flight_s,
        "s",
        "spacing of the output grid after E4, in flight (on its multiples)",
    )?;
    let st = &run.stats;
    let counters: [(&str, i64, &str); 8] = [
        ("steps", st.steps, "internal steps"),
        ("fn_evals", st.fn_evals, "residual or right-hand side evaluations"),
        ("jac_evals", st.jac_evals, "Jacobian evaluations"),
        ("err_test_fails", st.err_test_fails, "local error test failures"),
        ("nonlin_iters", st.nonlin_iters, "Newton iterations"),
        ("nonlin_conv_fails", st.nonlin_conv_fails, "Newton convergence failures"),
        ("root_fn_evals", st.root_fn_evals, "root function evaluations"),
        ("reinits", run.reinits as i64, "re-initialisations after events"),
    ];
    for (name, v, desc) in counters {
        w.write_scalar_i64(&format!("/solver/{name}"), v, "1", desc)?;
    }

    // /provenance
    w.write_scalar_str("/provenance/tool", "pddsim", "-", "the program that wrote this file")?;
    w.write_scalar_str("/provenance/tool_version", env!("CARGO_PKG_VERSION"), "-", "its version")?;
    w.write_scalar_str("/provenance/git_commit", env!("PDD_GIT_COMMIT"), "-", "commit the binary was built from")?;
    w.write_scalar_str(
        "/provenance/input_sha256",
        &sha256_hex(input.input_json),
        "-",
        "SHA-256 of /config/input_json",
    )?;
    w.write_scalar_str("/provenance/command_line", input.command_line, "-", "the command that made this file")?;
    // The time of the run is the one non-reproducible item: an attribute, never a dataset.
    w.set_attr_str("/provenance", "created_utc", &created)?;
    w.finish()
}
