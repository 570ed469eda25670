//! `pdd`: the command-line front end of pddsim. It parses, validates into typed options and
//! calls the library; all work happens there.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use pddsim::config::{Device, DeviceConfig, REFERENCE_JSON, REFERENCE_SOURCE};
use pddsim::io::run_archive::{write_run_archive, RunInput};
use pddsim::model::simulate::{SimError, DT_FLIGHT_DEFAULT_S};
use pddsim::model::{simulate, Formulation, RunOptions};
use pddsim::workflows::run::{failure_lines, summary_json, summary_text};

/// Standard output that a closed pipe (`pdd converge | head`) does not turn into a panic: the
/// command goes on (an archive still gets written) and only what nobody reads is dropped.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        stdout_result(write!(std::io::stdout(), $($arg)*));
    }};
}
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        stdout_result(writeln!(std::io::stdout(), $($arg)*));
    }};
}

fn stdout_result(result: std::io::Result<()>) {
    if let Err(e) = result {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: cannot write to standard output: {e}");
        }
    }
}

/// Exit codes (also in the README).
const EXIT_DISCREPANCY: u8 = 1;
const EXIT_INPUT: u8 = 2;
const EXIT_RUN: u8 = 3;
const EXIT_BALANCE: u8 = 4;
const EXIT_INCOMPLETE: u8 = 5;
/// Stopped by Ctrl-C (SIGINT), as a shell reports a command its signal ended (128 + 2).
const EXIT_INTERRUPTED: u8 = 130;

/// The cancellation token of a long command: the first SIGINT (Ctrl-C) sets it and the work
/// stops at its next check (between runs, between fit iterations, between solver steps) and
/// says what it kept; the second exits at once with 130. Commands that do not take it keep
/// the default action (SIGINT ends them).
fn interrupt_token() -> pddsim::Cancel {
    use signal_hook::consts::SIGINT;
    let cancel = pddsim::Cancel::new();
    // signal-hook runs a signal's actions in the order they were registered: the exit tests
    // the flag before the second action sets it, so only a second SIGINT exits.
    let installed =
        signal_hook::flag::register_conditional_shutdown(SIGINT, i32::from(EXIT_INTERRUPTED), cancel.flag())
            .and_then(|_| signal_hook::flag::register(SIGINT, cancel.flag()));
    if let Err(e) = installed {
        eprintln!("warning: cannot catch Ctrl-C ({e}): it will end the command at once, keeping nothing");
    }
    cancel
}

/// Where `pdd plot` writes without -o.
const PLOT_DIR_DEFAULT: &str = "out/plots";

#[derive(Parser)]
#[command(
    name = "pdd",
    version,
    about = "High-accuracy simulator of mortar & gas-generator parachute deployment devices",
    long_about = "pdd simulates a pyrotechnic mortar (gas generator, burst disk, orifices, plenum, piston, \
parachute pack, lid and shear pins) as an index-1 DAE on SUNDIALS IDA, with every phase change \
(E1 burst disk, E2 shear pins, E3 stroke end, E4 vent complete, ...) located by rootfinding. \
The same equations run as an explicit ODE on CVODE for cross-checks.\n\n\
Without a CONFIG file every command uses the embedded reference device (data/reference.json).\n\n\
Exit codes: 0 success, 1 a comparison found a discrepancy, 2 bad input or usage, 3 the run failed, \
4 a run's mass or energy balance residual exceeded its bound (100 times the tolerance, at least 1e-9), \
5 a run ended before its terminal event (the end time or the --time-limit came before E4, or before \
a closed bomb's tank settled; also pdd compare given such a run without --allow-incomplete), \
130 interrupted by Ctrl-C (montecarlo, sweep, scenarios, calibrate, discrepancy: the first stops cleanly, \
the second at once)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum SolverChoice {
    /// Index-1 DAE on IDA (the reference)
    Ida,
    /// Explicit ODE on CVODE (BDF, Newton, dense): the cross-check
    Cvode,
}

impl From<SolverChoice> for Formulation {
    fn from(choice: SolverChoice) -> Self {
        match choice {
            SolverChoice::Ida => Formulation::Ida,
            SolverChoice::Cvode => Formulation::Cvode,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum ExportUnits {
    /// The archive's SI units (s, Pa, N, m, K, kg, ...), numbers as stored
    Si,
    /// ms, MPa, kN, mm, degC, g, g/s, kW, mm2 (m/s and kg/m3 as they are), 12 significant digits
    Engineering,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ExportFormat {
    /// Every channel with its unit in the header (`p_gg (MPa)`), for spreadsheets
    Table,
    /// The measured-data CSV (docs/measured-data.md: time_s, p_gg_pa, ...; SI), which pdd compare, plot --measured and report --measured read
    Measured,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one firing: print the event table and key metrics; with -o, write an HDF5 archive.
    ///
    /// The run ends at E4 vent complete (a closed bomb: when, after grain burnout, the gas
    /// generator has fallen to the tank pressure within numerics.E4_tol). A run whose end time comes first is
    /// incomplete: its summary names the events it missed and pdd exits with code 5; a
    /// mass or energy residual beyond its bound exits with code 4 (the summary and the archive
    /// are written all the same, marked). The output path is checked before the run.
    ///
    /// Example: pdd run data/reference.json -o out/reference.h5 --rtol 1e-10 --set mortar.pack.m_pack=3kg
    Run {
        /// Device input file (JSON, format pddsim-device/1); default: the embedded reference device
        config: Option<PathBuf>,
        /// HDF5 archive to write (layout: docs/hdf5-layout.md); without it no curve is recorded
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
        /// Replace a parameter or switch of the file, by its dotted path (repeatable); a value without a unit is in the parameter's SI unit, e.g. --set gas_generator.orifices.D_orifice=2.5mm
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Relative tolerance of the integrator, in the range of numerics.rtol (default: the file's numerics.rtol)
        #[arg(long, allow_negative_numbers = true)]
        rtol: Option<f64>,
        /// Absolute-tolerance scale: each state's tolerance is this times its typical size, in the range of numerics.atol (default: --rtol if given, else the file's numerics.atol)
        #[arg(long, allow_negative_numbers = true)]
        atol: Option<f64>,
        /// Formulation and integrator
        #[arg(long, value_enum, default_value = "ida")]
        solver: SolverChoice,
        /// Spacing of the recorded output grid from the firing command to E4, s
        #[arg(long, default_value_t = 1e-5, allow_negative_numbers = true)]
        dt: f64,
        /// Spacing of the recorded output grid after E4 (--flight), s
        #[arg(long, default_value_t = DT_FLIGHT_DEFAULT_S, allow_negative_numbers = true)]
        dt_flight: f64,
        /// End time, s, in the range of numerics.t_max (default: the file's numerics.t_max)
        #[arg(long, allow_negative_numbers = true)]
        t_end: Option<f64>,
        /// Wall-clock limit, s: the run stops there, marked incomplete (exit code 5)
        #[arg(long, value_name = "S", allow_negative_numbers = true)]
        time_limit: Option<f64>,
        /// Print the summary as JSON instead of a table
        #[arg(long)]
        json: bool,
        /// Follow the pack's flight past E4 vent complete (to E5, E6 or the end time)
        #[arg(long)]
        flight: bool,
        /// Take the test conditions from a measured CSV's header (# temperature_c, # initiators, ...; docs/measured-data.md), after --set; the overrides are printed
        #[arg(long, value_name = "TEST.csv")]
        conditions_from: Option<PathBuf>,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
    /// A synthetic firing of a device, written as a measured CSV (docs/synth.md).
    ///
    /// Runs the device (IDA, to E4 or the closed bomb's end) and samples it as a test recorder
    /// would: from --pre-trigger before the recorder's zero to the end of the run, at --rate (the
    /// pack velocity at --velocity-rate). The recorder's zero lies --trigger-offset after the
    /// firing command, so events appear that much earlier in the record; before the firing
    /// command the device is at rest. Gaussian noise (default sigma: 0.5 % of the channel's peak
    /// on pressures, 2 % on the force, 0.5 m/s on the velocity), per-channel offsets and the
    /// load cell's ringing are added. The header holds the test conditions (# temperature_c,
    /// # initiators, ...), never the noise, offsets or trigger offset. The file reads back with
    /// pdd compare, plot and report, and is written whole or not at all.
    ///
    /// Channels (all SI): p_gg_pa, p_pl_pa, force_n (the tared mount load), v_pack_m_s,
    /// x_pack_m, x_piston_m, t_gg_k, t_pl_k; default p_gg_pa,p_pl_pa,force_n,v_pack_m_s
    /// (a closed bomb: p_gg_pa,p_pl_pa).
    ///
    /// Example: pdd synth data/reference.json -o shot.csv --trigger-offset 1.5e-3 --noise force_n=200N --ringing 3000,0.05 --seed 7
    Synth {
        /// Device input file (JSON, format pddsim-device/1); default: the embedded reference device
        config: Option<PathBuf>,
        /// CSV file to write (measured-data format)
        #[arg(short, long, value_name = "FILE.csv")]
        output: PathBuf,
        #[command(flatten)]
        args: SynthArgs,
    },
    /// Validate a device file without running it: every error at once, exit code 2 on any.
    ///
    /// With --write, the edited device is written as a new device file (only when it checks
    /// clean, whole or not at all): every parameter with its unit, description and source, an
    /// edited value with the --source text given for it, else with the edit and its old value.
    ///
    /// Example: pdd check data/reference.json --set mortar.pack.m_pack=3kg
    ///
    /// Example: pdd check data/reference.json --set environment.operation.T_op=-40degC --source environment.operation.T_op="cold conditioning" --name cold --write cold.json
    Check {
        /// Device input file (JSON, format pddsim-device/1)
        config: PathBuf,
        /// Replace a parameter or switch first, as for pdd run (repeatable)
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Write the edited, validated device file here (nothing is written if it has an error)
        #[arg(long, value_name = "OUT.json")]
        write: Option<PathBuf>,
        /// Name of the written device (default: the input's)
        #[arg(long, value_name = "NAME", requires = "write")]
        name: Option<String>,
        /// Description of the written device (default: the input's)
        #[arg(long, value_name = "TEXT", requires = "write")]
        description: Option<String>,
        /// The `source` written for a parameter, e.g. why its value was chosen (repeatable)
        #[arg(long = "source", value_name = "PATH=TEXT", requires = "write")]
        source: Vec<String>,
    },
    /// Measure what one run costs and where the time goes; write bench.json.
    ///
    /// Times repeated in-process runs of the device (median and minimum) with IDA and CVODE at
    /// rtol 1e-6, 1e-8 and 1e-10 to E4, and at 1e-8 in flight, each split into solve, peak
    /// location, recording and archive writing, with the solver's counters; times one residual,
    /// one set of root functions, one difference-quotient Jacobian and the dense LU and
    /// back-solve at the system's size, and from them the floor of each run. The format
    /// (pddsim-bench/1) is documented in docs/performance.md.
    ///
    /// Example: pdd bench -o bench.json
    Bench {
        /// Device input file; default: the embedded reference device
        config: Option<PathBuf>,
        /// JSON file for the figures (format pddsim-bench/1)
        #[arg(short, long, value_name = "bench.json", default_value = "bench.json")]
        output: PathBuf,
        /// Timed repetitions of each run
        #[arg(long, default_value_t = 21, value_parser = clap::value_parser!(u32).range(1..=1000))]
        repeats: u32,
        /// Skip the flight runs
        #[arg(long)]
        no_flight: bool,
        /// Runs of the Monte Carlo throughput measurement (the example dispersion, rtol 1e-8,
        /// every core, CVODE and IDA); 0 skips it
        #[arg(long, default_value_t = 1000)]
        montecarlo_runs: u64,
    },
    /// Prove the digits: a ladder of tolerances (1e-4 to 1e-12) with both IDA and CVODE.
    ///
    /// For every event time and key metric it prints the value at each rung and the number of
    /// correct significant digits against the tightest rung, the work done, how far the two
    /// formulations agree at their tightest rungs, and flags any metric that does not converge.
    Converge {
        /// Device input file; default: the embedded reference device
        config: Option<PathBuf>,
        /// HDF5 file for the ladder
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
        /// Tightest rung (rtol); the ladder runs from 1e-4 down to it
        #[arg(long, default_value_t = 1e-12)]
        tightest: f64,
        /// Print the ladder as JSON instead of a table
        #[arg(long)]
        json: bool,
    },
    /// Hold another run or measured data against a reference archive, channel by channel.
    ///
    /// OTHER is a run archive (HDF5) or a CSV in the measured-data format (a faster solver's
    /// output, or a firing). Both are interpolated onto the reference grid where their times
    /// overlap. A channel passes when |other - ref| <= atol + rtol * peak|ref| at every common
    /// time; an event present in both passes when the times differ by at most --event-tol.
    /// Relative differences are printed as fractions of the reference's peak, like --rtol.
    /// Exit code 1 when a channel or an event fails. A run archive that ended before its terminal
    /// event (/summary/complete = 0: E2 or E4 never reached) is named at the top and the end of
    /// the output and the comparison fails with exit code 5, unless --allow-incomplete is given.
    /// Definitions and the default tolerances: docs/compare.md; the CSV format:
    /// docs/measured-data.md (`pdd export --format measured` writes it).
    ///
    /// Two Monte Carlo archives (pdd montecarlo, pdd merge) are compared dataset by dataset,
    /// bit for bit (values, type and shape; the tolerances do not apply): exit code 0 when
    /// every dataset is identical, 1 with the list of those that differ. An interrupted
    /// campaign's archive (marked incomplete) is named and exits with code 5, unless
    /// --allow-incomplete is given.
    ///
    /// Example: pdd compare out/ref.h5 out/coarse.h5 --rtol 1e-6 -o out/compare
    Compare {
        /// Reference run archive
        reference: PathBuf,
        /// Run archive or measured-format CSV to compare
        other: PathBuf,
        // Values may start with `-` so that a negative one reaches the check that names the
        // option, instead of clap's "unexpected argument" (its negative-number test misses -1e-5).
        /// Relative tolerance, a fraction of the reference channel's peak |value|
        #[arg(long, default_value_t = 1e-3, allow_hyphen_values = true)]
        rtol: f64,
        /// Absolute tolerance in each channel's SI unit: VALUE for all, or CHANNEL=VALUE[,...] (repeatable)
        #[arg(long, long_help = pddsim::workflows::compare::default_atol_help(), allow_hyphen_values = true)]
        atol: Vec<String>,
        /// Allowed difference of event times, s
        #[arg(long, default_value_t = 1e-5, allow_hyphen_values = true)]
        event_tol: f64,
        /// Folder for one overlay figure (PNG and SVG) per channel
        #[arg(short, long, value_name = "DIR")]
        output: Option<PathBuf>,
        /// Print the comparison as JSON
        #[arg(long)]
        json: bool,
        /// Compare an incomplete run (or an interrupted Monte Carlo campaign) too (it is still named); without it an incomplete run exits with code 5
        #[arg(long)]
        allow_incomplete: bool,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
    /// Figures of one or more runs: the thesis' six panels, as PNG and SVG.
    ///
    /// The panels: gas densities, pressures (with the burst and pin-break levels),
    /// temperatures of gas and walls, piston and pack velocities, displacements, reaction
    /// force (a closed bomb: densities, pressures, temperatures, mass flows, propellant, heat
    /// flows), each with the events as vertical markers. Densities and pressures show the gas
    /// generator on the left axis and the plenum on the right, each in its own scale. Several
    /// runs (one dash pattern each) and measured CSV data (docs/measured-data.md) are
    /// overlaid; each --channel gets a figure of its own. The paths of the files written are
    /// printed, one a line; without -o they go to the folder out/plots (created if missing).
    /// Each figure is drawn under a temporary name and renamed when complete.
    ///
    /// A Monte Carlo archive (pdd montecarlo, pdd merge) gets its own two figures:
    /// envelopes (the 1, 5, 50, 95 and 99 % percentiles of the pressures, the pack velocity,
    /// the mount load and the GG temperature against time) and histograms (every metric, with
    /// its 1, 50 and 99 % percentiles marked).
    ///
    /// Example: pdd plot out/reference.h5 --measured firing.csv --channel mdot_orifices -o out/plots
    Plot {
        /// Run archives to plot (overlaid)
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Measured CSV files to overlay
        #[arg(long)]
        measured: Vec<PathBuf>,
        /// Extra channel to plot on its own (any /timeseries or /derived dataset), repeatable
        #[arg(long)]
        channel: Vec<String>,
        /// Output folder, created if missing (its parent must exist) [default: out/plots]
        #[arg(short, long, value_name = "DIR")]
        output: Option<PathBuf>,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
    /// The curves of a run archive as one CSV table, for spreadsheets or as measured data.
    ///
    /// --format table (the default): one header row with each column's unit (`p_gg (MPa)`),
    /// one row per sample of the archive's output grid: time, then every /timeseries and
    /// /derived channel. Empty cells where a value is not finite. pdd compare does not read
    /// this table. --format measured: the measured-data CSV of docs/measured-data.md (time_s,
    /// p_gg_pa, p_pl_pa, force_n, v_pack_m_s, x_pack_m, x_piston_m, t_gg_k, t_pl_k; SI only),
    /// which pdd compare, plot --measured and report --measured read. Events are not rows;
    /// they are in the archive's /events. The file is written whole or not at all.
    ///
    /// Example: pdd export out/reference.h5 --csv out/reference.csv --units engineering
    Export {
        /// Run archive (pdd run -o)
        run: PathBuf,
        /// CSV file to write
        #[arg(long, value_name = "OUT.csv")]
        csv: PathBuf,
        /// Units of the columns (--format table only; measured data are SI)
        #[arg(long, value_enum)]
        units: Option<ExportUnits>,
        /// What kind of CSV
        #[arg(long, value_enum, default_value = "table")]
        format: ExportFormat,
    },
    /// Fit parameters of a device to measured firings (weighted least squares).
    ///
    /// Each measured CSV is one test; its `# key: value` header (temperature_c, initiators,
    /// propellant_g, tank_cm3, ...) sets that test's conditions, and the overrides are printed.
    /// The --fit parameters are shared by all tests and fitted jointly; per test a trigger
    /// offset (the recorder's zero after the firing command) and per channel a constant offset
    /// are fitted with them. Residuals are weighted by each channel's noise, estimated from the
    /// channel itself. Where a channel jumps at an event (the mount load at E2), the samples
    /// between the modelled and the measured jump are left out and the event's time is fitted
    /// instead, so that the cost does not step with every sample the jump crosses.
    ///
    /// Writes into DIR: calibrated.json (an input file with the fitted values), calibration.json
    /// (values, standard errors, correlations, offsets, residuals before and after, warnings),
    /// calibration.h5 (the same and the curves), fit_TEST.png/.svg and
    /// residuals_TEST.png/.svg (TEST: the file stem). A parameter pair the data cannot separate is named in a
    /// warning (e.g. "Cd and D_orifice ... enter only as the combination Cd D_orifice^2").
    /// Ctrl-C stops the fit with exit code 130 and writes nothing. Method and outputs:
    /// docs/calibration.md.
    ///
    /// Example: pdd calibrate data/reference.json --measured cold.csv warm.csv --fit gas_generator.heat.hc_GG,gas_generator.orifices.Cd -o out/cal
    Calibrate {
        /// Device input file (JSON); default: the embedded reference device. Its values are the starting point.
        config: Option<PathBuf>,
        /// Measured CSV files (docs/measured-data.md), one per test, fitted jointly
        #[arg(long, required = true, num_args = 1..)]
        measured: Vec<PathBuf>,
        /// Parameters to fit, by dotted path, comma-separated (continuous parameters only; bounds from their allowed ranges)
        #[arg(long, required = true, value_delimiter = ',', value_name = "PATH[,PATH...]")]
        fit: Vec<String>,
        /// Channels to fit (default: every measured channel the model has): p_gg, p_pl, force, v_pack or the column names
        #[arg(long, value_delimiter = ',', value_name = "CH[,CH...]")]
        channels: Vec<String>,
        /// Output folder (created; its parent must exist)
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
        /// Replace a parameter of the starting configuration (repeatable), as in pdd run
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Relative tolerance of the model runs
        #[arg(long, default_value_t = 1e-9, allow_negative_numbers = true)]
        rtol: f64,
        /// Do not fit a trigger offset (the recorder's zero is the firing command)
        #[arg(long)]
        no_trigger_offset: bool,
        /// Do not fit channel offsets (the data are tared)
        #[arg(long)]
        no_channel_offsets: bool,
        /// Most iterations
        #[arg(long, default_value_t = 40)]
        max_iterations: usize,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
    /// Finds where a calibrated model and a measured firing still disagree, and names the missing physical effect.
    ///
    /// The test's conditions come from the file's header. The ordinary parameters (burn-rate
    /// coefficient and orifice discharge coefficient by default, --fit to choose), the trigger
    /// offset and the channel offsets are calibrated first, so an ordinary miscalibration is not
    /// taken for missing physics. The residual is then diagnosed per channel and per phase
    /// between events (bias, RMS against the noise level estimated from the data, lag-1
    /// autocorrelation, spectral peak). Every candidate effect of the library is fitted in turn
    /// with the ordinary parameters and ranked by an effective-sample-size BIC; the best is kept
    /// only if its gain is significant, then a second one on top while the gain stays so.
    ///
    /// Verdicts: "effect found" (the residual is then at the noise level; DIR/updated.json has
    /// the effect switched on), "no missing effect" (nothing is changed), "ambiguous" (two
    /// candidates explain these channels equally well; the measurement that would separate them
    /// is named), "unexplained" (a structured gap no candidate explains, with where and when).
    ///
    /// Writes DIR/discrepancy.json, DIR/report.html, overlay and residual figures, and
    /// DIR/updated.json when an effect is found. Exit codes: 0 done (any verdict), 2 bad input,
    /// 3 the baseline cannot be fitted, 130 interrupted by Ctrl-C (nothing written). The effects and the statistics: docs/effects.md.
    ///
    /// Example: pdd discrepancy data/reference.json --measured shot.csv -o out/gap
    Discrepancy {
        /// Device input file (JSON); default: the embedded reference device. It must have no effect switched on.
        config: Option<PathBuf>,
        /// Measured CSV file of the firing (docs/measured-data.md)
        #[arg(long, value_name = "TEST.csv")]
        measured: PathBuf,
        /// Output folder (created; its parent must exist)
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
        /// Ordinary parameters calibrated with every model, comma-separated (default: gas_generator.propellant.beta0,gas_generator.orifices.Cd)
        #[arg(long, value_delimiter = ',', value_name = "PATH[,PATH...]")]
        fit: Vec<String>,
        /// Candidate effects, comma-separated (default: every candidate of the library for the test kind)
        #[arg(long, value_delimiter = ',', value_name = "EFFECT[,EFFECT...]")]
        candidates: Vec<String>,
        /// Channels to use (default: every measured channel the model has): p_gg, p_pl, force, v_pack or the column names
        #[arg(long, value_delimiter = ',', value_name = "CH[,CH...]")]
        channels: Vec<String>,
        /// Replace a parameter of the starting configuration (repeatable), as in pdd run
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Relative tolerance of the model runs
        #[arg(long, default_value_t = 1e-8, allow_negative_numbers = true)]
        rtol: f64,
        /// Most effects named together
        #[arg(long, default_value_t = 2)]
        max_effects: usize,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
    /// Monte Carlo dispersion: thousands of runs over manufacturing and environmental tolerances.
    ///
    /// Run i of N draws every parameter of the dispersion file (docs/montecarlo.md: normal,
    /// truncated normal, uniform, triangular, lognormal, with units and correlations) from a
    /// stream seeded by (--seed, i) alone, so the result does not depend on the thread count,
    /// the order or the sharding. Each run goes to its terminal event with its curves recorded
    /// on a common grid. Prints the outcome counts (failed runs and runs that never reach an
    /// event are counted and kept in the archive, never dropped), the inputs as drawn, and
    /// the mean, sigma and 1/5/50/95/99 % percentiles of every metric with 95 % intervals.
    /// -o writes the HDF5 archive (format pddsim-montecarlo/1): per-run inputs, outcome,
    /// metrics, balances, solver steps and curves, the percentile envelopes and the
    /// statistics. `pdd plot` draws its envelopes and histograms, `pdd report` reports it.
    ///
    /// --shard I/N runs only the I-th of N shares and writes its own archive; `pdd merge`
    /// joins the shards into the archive a single run writes (docs/scaling.md: SLURM).
    ///
    /// Exit codes: 0 the campaign ran and its archive was written (failed runs are data, and
    /// are counted); 2 bad input, before any run; 3 the archive could not be written; 130
    /// interrupted by Ctrl-C: no new run starts, the finished runs are kept in the -o archive
    /// marked incomplete (pdd compare and pdd report say so, pdd merge refuses it); a second
    /// Ctrl-C ends it at once. With stderr not a terminal, a progress line every 5 s
    /// (PDD_PROGRESS_INTERVAL_S) replaces the bar.
    ///
    /// Example: pdd montecarlo --dispersion data/montecarlo/reference-dispersion.json --n 10000 --seed 1 -o out/mc.h5
    Montecarlo {
        /// Device input file; default: the embedded reference device
        config: Option<PathBuf>,
        /// Dispersion file (JSON, format pddsim-dispersion/1; docs/montecarlo.md)
        #[arg(long, value_name = "FILE")]
        dispersion: PathBuf,
        /// Runs of the whole campaign (every shard)
        #[arg(long = "n", value_name = "N")]
        runs: u64,
        /// Seed of the campaign: run i draws from ChaCha8 seeded by SEED on stream i
        #[arg(long, value_name = "SEED")]
        seed: u64,
        /// Run only shard I of N (1 <= I <= N), e.g. 2/4: runs floor(N_runs (I-1)/N) to floor(N_runs I/N) - 1
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Replace a parameter or switch of the device first, as for pdd run (repeatable)
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Relative tolerance of every run (either solver): at 1e-8 a metric carries about seven digits,
        /// far beyond the sampling error of a percentile
        #[arg(long, default_value_t = pddsim::workflows::montecarlo::DEFAULT_RTOL)]
        rtol: f64,
        /// Formulation and integrator of every run: cvode (the ODE form, about 2.5 times as
        /// many runs per second) or ida (the DAE form of the reference runs); at rtol 1e-8 the
        /// two agree to 3e-8 on E1-E3 and the peaks, to 1e-5 on E4 (docs/montecarlo.md)
        #[arg(long, value_enum, default_value = "cvode")]
        solver: SolverChoice,
        /// Threads (default: every core); the archive is the same for any number
        #[arg(long)]
        threads: Option<usize>,
        /// Print the statistics as JSON instead of tables
        #[arg(long)]
        json: bool,
        /// HDF5 archive to write (format pddsim-montecarlo/1)
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
    },
    /// Join the shard archives of one Monte Carlo campaign into one archive.
    ///
    /// The shards must come from the same device, dispersion, seed, number of runs and
    /// tolerances, and together hold every run once (in any order on the command line). The
    /// merged archive's datasets (per-run data, envelopes, statistics) are identical, bit for
    /// bit, to those of a single `pdd montecarlo` of the whole campaign; `pdd compare A.h5 B.h5`
    /// of two Monte Carlo archives checks it.
    ///
    /// Example: pdd merge out/shard-1.h5 out/shard-2.h5 out/shard-3.h5 out/shard-4.h5 -o out/mc.h5
    Merge {
        /// Shard archives written by pdd montecarlo --shard
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Merged archive to write
        #[arg(short, long, value_name = "OUT.h5")]
        output: PathBuf,
    },
    /// Key metrics over a grid of parameter values, every point run in parallel.
    ///
    /// Each --vary is one axis: PATH=FROM:TO:N gives N evenly spaced values from FROM to TO
    /// (both included), PATH=V1,V2,... the values listed; values take units as --set does (a
    /// value without a unit is in the parameter's SI unit); counts (n_orifices, n_init) take
    /// whole numbers only. Several --vary make the grid their product, the last varying
    /// fastest. Every value is checked against its parameter's allowed range, and every
    /// point's device validated, before any run. Each point is run as `pdd run --set ...` of it
    /// would run it (IDA at the file's numerics.rtol/atol, to E4), giving the same numbers.
    /// Prints one row per point: the varied values, every event time and key metric with
    /// units ("not reached" where the run did not get there) and the outcome. -o writes an
    /// HDF5 file (format pddsim-sweep/1, docs/sweep.md); --plot DIR one figure per metric
    /// against the first varied parameter, one curve per value of the others.
    ///
    /// Exit codes: 0 every point reached E4 (a closed bomb: its settled tank); 2 bad input,
    /// before any run; 3 a point's run failed, or a file could not be written; 4 a point's
    /// balance residual exceeded its bound; 5 a point ended before its terminal event; 130
    /// interrupted by Ctrl-C (nothing written; a second Ctrl-C ends it at once). The table and
    /// the files are written in every case but 2 and 130.
    ///
    /// Example: pdd sweep --vary gas_generator.orifices.D_orifice=2mm:3mm:5 --vary gas_generator.initiators.n_init=1,2 -o out/sweep.h5 --plot out/sweep
    Sweep {
        /// Device input file (JSON, format pddsim-device/1); default: the embedded reference device
        config: Option<PathBuf>,
        /// A varied parameter: PATH=FROM:TO:N or PATH=V1,V2,... (repeatable; the grid is their product)
        #[arg(long, required = true, value_name = "PATH=FROM:TO:N", allow_hyphen_values = true)]
        vary: Vec<String>,
        /// Replace a parameter or switch of the base device first, as for pdd run (repeatable)
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// HDF5 file to write (format pddsim-sweep/1)
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
        /// Folder for one figure per metric (PNG and SVG), created if missing (its parent must exist)
        #[arg(long, value_name = "DIR")]
        plot: Option<PathBuf>,
        /// Wall-clock limit of each run, s: a run stops there, marked incomplete
        #[arg(long, value_name = "S", allow_negative_numbers = true)]
        time_limit: Option<f64>,
        /// Print the results as JSON instead of a table
        #[arg(long)]
        json: bool,
    },
    /// The eight scenarios of the thesis' Table 19, with the changes from nominal of its sections 5.1-5.3.
    ///
    /// Each scenario is CONFIG with its propellant load a factor of CONFIG's own (nominal,
    /// +87.5 %, -73.5 %, +143.75 %, nominal, nominal, -73.5 %, +137.5 %), the ground-test
    /// temperature T_op (21, 21, 21, 21, -150, 300, -150, 300 C) and the assembly temperature
    /// 21 C; the eight run in parallel as pdd run would run them. Prints every metric per
    /// scenario, then the percent changes from the nominal scenario of event timings E1-E4,
    /// peak GG and plenum pressures, peak gas temperatures, exit velocity and peak reaction
    /// force, with the thesis' own figures beside them where it gives them (and notes where
    /// they look miscopied). A scenario that misses an event is reported with that event "not
    /// reached" and its outcome; one whose peak GG pressure is at or beyond the thesis'
    /// ~350 MPa gas-generator failure is flagged. -o writes an HDF5 file (format
    /// pddsim-scenarios/1, docs/sweep.md).
    ///
    /// Exit codes: 0 the eight ran (incomplete or flagged scenarios are findings in the
    /// table); 2 bad input; 3 a scenario's run failed, or the file could not be written; 4 a
    /// scenario's balance residual exceeded its bound; 130 interrupted by Ctrl-C (nothing
    /// written). The table and the file are written in every case but 2 and 130.
    ///
    /// Example: pdd scenarios data/reference.json -o out/scenarios.h5
    Scenarios {
        /// Device input file (JSON, format pddsim-device/1); default: the embedded reference device
        config: Option<PathBuf>,
        /// Replace a parameter or switch of the device first, as for pdd run (repeatable)
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// HDF5 file to write (format pddsim-scenarios/1)
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
        /// Wall-clock limit of each run, s: a run stops there, marked incomplete
        #[arg(long, value_name = "S", allow_negative_numbers = true)]
        time_limit: Option<f64>,
        /// Print the results as JSON instead of tables
        #[arg(long)]
        json: bool,
    },
    /// Which parameters matter: sensitivities of event times, peaks and exit velocity.
    ///
    /// For each parameter of --params (default: the parameters of thesis Tables 20-23: orifice
    /// Cd and count, GG and plenum heat-transfer coefficients, burst pressure, pin strength,
    /// chamber and post-combustion volumes, plenum length and bore) it prints three tables:
    /// the percent change of every metric at the thesis' steps (full runs, like Tables 20-23);
    /// the normalised sensitivity d ln M / d ln p computed two ways, by forward sensitivities on
    /// CVODES (with the jumps at every event) and by central finite differences of full IDA
    /// runs, with their relative difference ('!' beyond 1e-4); with --all, the five parameters
    /// with the largest normalised sensitivity of each metric among every numeric parameter.
    /// Counts: n_orifices and N_pins are differentiated through the product they enter
    /// (Cd n A, N F_pin). Method: docs/sensitivities.md; the thesis' tables: docs/validation.md.
    ///
    /// Example: pdd sensitivity --params gas_generator.orifices.Cd,mortar.tube.L_PL0 -o out/sens.h5
    Sensitivity {
        /// Device input file; default: the embedded reference device
        config: Option<PathBuf>,
        /// Parameters by dotted path, comma-separated (default: thesis Tables 20-23)
        #[arg(long, value_delimiter = ',', value_name = "PATH[,PATH...]")]
        params: Vec<String>,
        /// Replace a parameter or switch first, as for pdd run (repeatable)
        #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
        set: Vec<String>,
        /// Relative tolerance of the full IDA runs (finite differences, thesis steps): at 1e-12
        /// the finite differences' noise is about 1e-8 of the derivative at the default step
        #[arg(long, default_value_t = 1e-12)]
        rtol: f64,
        /// Relative tolerance of the forward-sensitivity runs (CVODES)
        #[arg(long, default_value_t = 1e-12)]
        rtol_forward: f64,
        /// Relative step of the central finite differences
        #[arg(long, default_value_t = pddsim::workflows::sensitivity::FD_STEP)]
        fd_step: f64,
        /// Also rank every numeric parameter of the device by its normalised sensitivity
        #[arg(long)]
        all: bool,
        /// HDF5 file for the tables (format pddsim-sensitivity/1)
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
    },
    /// A qualification summary (HTML and Markdown) that stands without the input file.
    ///
    /// It holds the device and test, the key metrics, the event table, the figures, every
    /// resolved parameter with its source, the solver settings and statistics, and the
    /// provenance; with measured data, the thesis' percent-difference table (GG peak, plenum
    /// peak, maximum reaction force, compressibility, ejection velocity: the pack's exit
    /// velocity at pack-out).
    ///
    /// A Monte Carlo archive (pdd montecarlo, pdd merge) gets the campaign's report: its seed
    /// and solver, how every run ended, the dispersion as specified and as drawn, every
    /// metric's mean, sigma and percentiles with 95 % intervals, the envelopes and histograms.
    ///
    /// Example: pdd report out/reference.h5 --measured firing.csv -o out/report
    Report {
        /// Run archive, or a Monte Carlo archive
        run: PathBuf,
        /// Measured CSV files of the same test
        #[arg(long)]
        measured: Vec<PathBuf>,
        /// Output folder
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
        /// The recorder's trigger offset in s (model time = recorder time + offset, as pdd synth
        /// and pdd calibrate define it; e.g. the value calibrate fitted): the measured times are
        /// moved onto the model's clock before the table and the figures. One value for every
        /// --measured file, or one per file in their order; default 0
        #[arg(long, value_name = "S", allow_hyphen_values = true, value_delimiter = ',')]
        trigger_offset: Vec<f64>,
        #[command(flatten)]
        read: MeasuredReadArgs,
    },
}

fn load(config: &Option<PathBuf>) -> Result<(String, String, DeviceConfig), String> {
    match config {
        None => Ok((REFERENCE_JSON.to_string(), REFERENCE_SOURCE.to_string(), DeviceConfig::reference())),
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
            let source = path.display().to_string();
            let cfg = DeviceConfig::from_json_str(&text, &source).map_err(|e| e.to_string())?;
            Ok((text, source, cfg))
        }
    }
}

fn check_positive(name: &str, v: Option<f64>) -> Result<(), String> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(format!("--{name} {x}: must be a positive number")),
        _ => Ok(()),
    }
}

fn input_error(e: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_INPUT)
}

fn load_device(config: &Option<PathBuf>) -> Result<(String, String, DeviceConfig, Device), ExitCode> {
    let (text, source, cfg) = load(config).map_err(input_error)?;
    let device = Device::from_config(&cfg).map_err(input_error)?;
    Ok((text, source, cfg, device))
}

fn bench(
    config: &Option<PathBuf>,
    output: &std::path::Path,
    repeats: u32,
    no_flight: bool,
    montecarlo_runs: u64,
) -> ExitCode {
    // Before the runs: a benchmark is not lost to an output path that cannot be written.
    if let Err(e) = pddsim::io::output_path::check_file("-o", output) {
        return input_error(e);
    }
    let (text, source, cfg, device) = match load_device(config) {
        Ok(x) => x,
        Err(code) => return code,
    };
    for w in cfg.implausible() {
        eprintln!("warning: {w}");
    }
    let parameters = match cfg.resolved() {
        Ok(p) => p,
        Err(e) => return input_error(e),
    };
    let scratch = std::env::temp_dir().join(format!("pdd-bench-{}.h5", std::process::id()));
    let command_line = std::env::args().collect::<Vec<_>>().join(" ");
    let input =
        RunInput { input_json: &text, input_source: &source, config: &cfg, parameters, command_line: &command_line };
    let options =
        pddsim::workflows::bench::BenchOptions { repeats: repeats as usize, flight: !no_flight, ..Default::default() };
    let result = pddsim::workflows::bench::bench(
        &device,
        &options,
        |run| {
            let written = write_run_archive(&scratch, run, &input).map_err(|e| e.to_string());
            let _ = std::fs::remove_file(&scratch);
            written.map(|_| ())
        },
        |line| eprintln!("timing {line}"),
    );
    let (runs, costs, report) = match result {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: a benchmark run failed: {e}");
            return ExitCode::from(EXIT_RUN);
        }
    };
    out!("{}", pddsim::workflows::bench::bench_text(&runs, &costs));
    let mut report = report;
    if montecarlo_runs > 0 {
        let mut rows = Vec::new();
        outln!("\nMonte Carlo throughput: {montecarlo_runs} runs of the example dispersion at rtol 1e-8 on every core");
        for formulation in [Formulation::Cvode, Formulation::Ida] {
            eprintln!("timing a {montecarlo_runs}-run Monte Carlo with {}", formulation.name());
            let dir = std::env::temp_dir();
            match pddsim::workflows::montecarlo::throughput(&text, &source, montecarlo_runs, formulation, &dir) {
                Ok(t) => {
                    outln!(
                        "  {:<5} {:>8.1} runs/s on {} threads ({:.2} s, archive {:.2} s): 10,000 runs in about {:.1} s",
                        formulation.name(),
                        t.runs_per_s,
                        t.threads,
                        t.run_s,
                        t.archive_s,
                        t.projected_10000_s
                    );
                    rows.push(t.json());
                }
                Err(e) => {
                    outln!("  {:<5} not measured: {e}", formulation.name());
                    rows.push(serde_json::json!({"solver": formulation.name(), "error": e}));
                }
            }
        }
        if let Some(obj) = report.as_object_mut() {
            obj.insert("montecarlo".into(), serde_json::Value::Array(rows));
        }
    }
    let text = serde_json::to_string_pretty(&report).unwrap_or_default() + "\n";
    match pddsim::io::write_atomically(output, text.as_bytes()) {
        Ok(()) => {
            eprintln!("wrote {}", output.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: cannot write {}: {e}", output.display());
            ExitCode::from(EXIT_INPUT)
        }
    }
}

fn converge(config: &Option<PathBuf>, output: Option<PathBuf>, tightest: f64, json: bool) -> ExitCode {
    let device = match load_device(config) {
        Ok((_, _, cfg, device)) => {
            for w in cfg.implausible() {
                eprintln!("warning: {w}");
            }
            device
        }
        Err(code) => return code,
    };
    if !(tightest > 0.0 && tightest <= 1e-4) {
        return input_error(format!("--tightest {tightest}: must be in (0, 1e-4]"));
    }
    // Before the ladder: its runs are not lost to an output path that cannot be written.
    if let Some(out) = &output {
        if let Err(e) = pddsim::io::output_path::check_file("-o", out) {
            return input_error(e);
        }
    }
    let rungs = pddsim::workflows::converge::ladder_rungs(tightest);
    let total = 2 * rungs.len();
    let mut done = 0;
    // A terminal gets one line rewritten in place; a log (SLURM, nohup, a pipe) a line per rung,
    // without carriage returns.
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let ladder = pddsim::workflows::converge::run_ladder(&device, &rungs, |f, rtol| {
        done += 1;
        if terminal {
            eprint!("\r[{done:>2}/{total}] {} rtol {rtol:.0e}   ", f.name());
        } else {
            eprintln!("converge: {done}/{total} runs, {} rtol {rtol:.0e}", f.name());
        }
    });
    if terminal {
        eprintln!();
    }
    if json {
        outln!("{}", serde_json::to_string_pretty(&ladder.to_json()).unwrap_or_default());
    } else {
        out!("{}", ladder.table());
    }
    if let Some(out) = output {
        match ladder.write_archive(&out) {
            Ok(p) => eprintln!("wrote {}", p.display()),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_RUN);
            }
        }
    }
    // The finished rungs are printed and written above; the failed ones decide the exit code.
    for line in ladder.failure_lines() {
        eprintln!("error: {line}");
    }
    if ladder.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_RUN)
    }
}

#[allow(clippy::too_many_arguments)]
fn compare(
    reference: &std::path::Path,
    other: &std::path::Path,
    rtol: f64,
    atol: &[String],
    event_tol: f64,
    output: Option<PathBuf>,
    json: bool,
    (allow_incomplete, read): (bool, &MeasuredReadArgs),
) -> ExitCode {
    use pddsim::workflows::compare::{compare, CompareOptions};
    let read = match read.options() {
        Ok(r) => r,
        Err(e) => return input_error(e),
    };
    use pddsim::workflows::montecarlo::{compare_archives, is_montecarlo_archive};
    let one_only = match (is_montecarlo_archive(reference), is_montecarlo_archive(other)) {
        (true, true) => {
            // An interrupted campaign's archive holds some of its runs: not the campaign.
            let incomplete: Vec<(&std::path::Path, String)> = [reference, other]
                .into_iter()
                .filter_map(|p| pddsim::workflows::montecarlo::archive_incomplete(p).map(|why| (p, why)))
                .collect();
            for (p, why) in &incomplete {
                eprintln!("warning: {} is an incomplete Monte Carlo archive ({why})", p.display());
            }
            if !incomplete.is_empty() && !allow_incomplete {
                eprintln!("error: an incomplete campaign is not compared; --allow-incomplete compares it anyway");
                return ExitCode::from(EXIT_INCOMPLETE);
            }
            return compare_montecarlo(reference, other, compare_archives(reference, other), json);
        }
        (true, false) => Some((reference, other)),
        (false, true) => Some((other, reference)),
        (false, false) => None,
    };
    if let Some((mc, not)) = one_only {
        return input_error(format!(
            "{} is a Monte Carlo archive and {} is not: pdd compare holds a Monte Carlo archive against another one only",
            mc.display(),
            not.display()
        ));
    }
    // The values are checked (finite, >= 0, channels that exist) by `compare`, each error
    // naming its option.
    let mut opts =
        CompareOptions { rtol, event_tol_s: event_tol, out_dir: output, allow_incomplete, read, ..CompareOptions::default() };
    for a in atol {
        if let Err(e) = opts.add_atol_arg(a) {
            return input_error(e);
        }
    }
    match compare(reference, other, &opts) {
        Ok(c) => {
            if json {
                outln!("{}", serde_json::to_string_pretty(&c.to_json()).unwrap_or_default());
            } else {
                out!("{c}");
            }
            // The table names them on stdout; JSON does too, but a reader of stderr must see it.
            if json {
                for r in &c.incomplete {
                    eprintln!("warning: {} is an incomplete run: {}", r.file.display(), r.reason);
                }
            }
            if c.refused_incomplete() {
                eprintln!("error: an incomplete run is not compared; --allow-incomplete compares it anyway");
                ExitCode::from(EXIT_INCOMPLETE)
            } else if c.passed() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_DISCREPANCY)
            }
        }
        Err(e) => input_error(e),
    }
}

/// How a command reads measured CSVs whose names or units are the test stand's own
/// (docs/measured-data.md, "Column map and header units").
#[derive(clap::Args, Clone, Default)]
struct MeasuredReadArgs {
    /// Map the file's column names onto the format's, FORMAT=FILE[UNIT], comma-separated; a unit in brackets is converted to SI, e.g. --columns time_s=Time[ms],p_gg_pa=PT-101[psi]
    #[arg(long, value_name = "FORMAT=FILE[,...]")]
    columns: Vec<String>,
    /// Mend a measured file whose time or channel unit the checks against the device find certain (ms read as s, p_gg in psi, ...), and say so on stderr, instead of refusing it
    #[arg(long)]
    fix_units: bool,
}

impl MeasuredReadArgs {
    fn options(&self) -> Result<pddsim::io::measured::ReadOptions, String> {
        pddsim::io::measured::ReadOptions::from_args(&self.columns, self.fix_units)
    }
}

/// The options of `pdd run` besides the input and the output.
struct RunArgs {
    set: Vec<String>,
    rtol: Option<f64>,
    atol: Option<f64>,
    solver: SolverChoice,
    dt: f64,
    dt_flight: f64,
    t_end: Option<f64>,
    time_limit: Option<f64>,
    json: bool,
    flight: bool,
    conditions_from: Option<PathBuf>,
    read: MeasuredReadArgs,
}

/// The device file's text and name (the embedded reference without a file).
#[allow(clippy::too_many_arguments)]
fn sensitivity(
    config: &Option<PathBuf>,
    params: &[String],
    set: &[String],
    rtol: f64,
    rtol_forward: f64,
    fd_step: f64,
    all: bool,
    output: Option<&std::path::Path>,
) -> ExitCode {
    use pddsim::workflows::sensitivity as sens;
    let input =
        read_input(config).and_then(|(text, source)| load_warned(&text, &source, set));
    let input = match input {
        Ok(x) => x,
        Err(e) => return input_error(e),
    };
    for (name, v, lo, hi) in [
        ("--rtol", rtol, 1e-14, 1e-2),
        ("--rtol-forward", rtol_forward, 1e-14, 1e-2),
        ("--fd-step", fd_step, 1e-8, 0.1),
    ] {
        if !(lo..=hi).contains(&v) {
            return input_error(format!("{name} {v} is out of range [{lo:e}, {hi:e}]"));
        }
    }
    if let Some(path) = output {
        if let Err(e) = pddsim::io::output_path::check_file("-o", path) {
            return input_error(e);
        }
    }
    let paths: Vec<String> = if params.is_empty() {
        sens::THESIS_PARAMETERS.iter().map(|p| p.path.to_string()).collect()
    } else {
        params.to_vec()
    };
    let study = match sens::study(&input.config, &paths, rtol, rtol_forward, fd_step, all) {
        Ok(s) => s,
        Err(e) => return input_error(e),
    };
    out!("{}", sens::text(&study));
    if let Some(path) = output {
        let command_line = std::env::args().collect::<Vec<_>>().join(" ");
        if let Err(e) = sens::write_hdf5(&study, path, &input.config.to_json(), &command_line) {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUN);
        }
        eprintln!("wrote {}", path.display());
    }
    ExitCode::SUCCESS
}

/// `check::load_edited`, then a warning on stderr for each value outside its plausible range
/// (once per parameter; the run goes ahead).
fn load_warned(text: &str, source: &str, set: &[String]) -> Result<pddsim::workflows::check::EditedInput, String> {
    let input = pddsim::workflows::check::load_edited(text, source, set)?;
    for w in input.config.implausible() {
        eprintln!("warning: {w}");
    }
    Ok(input)
}

/// The plausibility warnings of the device a batch starts from (a sweep's or the scenarios'
/// base, before their own edits); an input that does not load is left to the batch's own
/// reading, which says why.
fn warn_implausible(text: &str, source: &str, set: &[String]) {
    let _ = load_warned(text, source, set);
}

fn read_input(config: &Option<PathBuf>) -> Result<(String, String), String> {
    match config {
        None => Ok((REFERENCE_JSON.to_string(), REFERENCE_SOURCE.to_string())),
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
            Ok((text, path.display().to_string()))
        }
    }
}

/// An option that takes the range of a device-file parameter: the same values are allowed on
/// the command line as in the file.
fn check_in_schema_range(option: &str, path: &str, v: Option<f64>) -> Result<(), String> {
    let (Some(x), Some(spec)) = (v, pddsim::config::spec(path)) else {
        return Ok(());
    };
    if x.is_finite() && spec.range.contains(x) {
        Ok(())
    } else {
        Err(format!("--{option} {x}: out of range (allowed: {}, as {path} in a device file)", spec.range.describe()))
    }
}

fn run(config: &Option<PathBuf>, output: Option<PathBuf>, args: &RunArgs) -> ExitCode {
    let input =
        read_input(config).and_then(|(text, source)| load_warned(&text, &source, &args.set));
    let mut input = match input {
        Ok(x) => x,
        Err(e) => return input_error(e),
    };
    if let Some(csv) = &args.conditions_from {
        if let Err(e) = apply_measured_conditions(&mut input, csv, &args.read) {
            return input_error(e);
        }
    }
    let device = match Device::from_config(&input.config) {
        Ok(d) => d,
        Err(e) => return input_error(e),
    };
    let checks = [
        check_in_schema_range("rtol", "numerics.rtol", args.rtol),
        check_in_schema_range("atol", "numerics.atol", args.atol),
        check_in_schema_range("t-end", "numerics.t_max", args.t_end),
        check_positive("dt", Some(args.dt)),
        check_positive("dt-flight", Some(args.dt_flight)),
        check_positive("time-limit", args.time_limit),
    ];
    if let Some(e) = checks.into_iter().find_map(Result::err) {
        return input_error(e);
    }
    // Before any work: a run is not lost to an output path that cannot be written.
    if let Some(out) = &output {
        if let Err(e) = pddsim::io::output_path::check_file("-o", out) {
            return input_error(e);
        }
    }
    let formulation = Formulation::from(args.solver);
    let mut options = RunOptions::new(formulation, args.rtol.unwrap_or(device.numerics.rtol));
    options.atol_scale = args.atol.or(args.rtol).unwrap_or(device.numerics.atol);
    options.dt_output_s = args.dt;
    options.dt_flight_s = args.dt_flight;
    options.t_end_s = args.t_end;
    options.stop_at_e4 = !args.flight;
    options.time_limit_s = args.time_limit;
    // Without an archive nothing keeps the curves: the run records none.
    options.record = output.is_some();
    let run = match simulate(&device, &options) {
        Ok(r) => r,
        Err(e @ (SimError::Options(_) | SimError::Device(_))) => return input_error(e),
        Err(e) => {
            eprintln!("error: the run failed: {e}");
            return ExitCode::from(EXIT_RUN);
        }
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&summary_json(&run)).unwrap_or_default());
    } else {
        out!("{}", summary_text(&run));
    }
    if let Some(out) = output {
        let parameters = match input.config.resolved() {
            Ok(p) => p,
            Err(e) => return input_error(e),
        };
        let command_line = std::env::args().collect::<Vec<_>>().join(" ");
        let archive_input = RunInput {
            input_json: &input.json,
            input_source: &input.source,
            config: &input.config,
            parameters,
            command_line: &command_line,
        };
        match write_run_archive(&out, &run, &archive_input) {
            Ok(p) => eprintln!("wrote {}", p.display()),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_RUN);
            }
        }
    }
    for line in failure_lines(&run) {
        eprintln!("error: {line}");
    }
    if !run.balances_within_bound() {
        ExitCode::from(EXIT_BALANCE)
    } else if !run.outcome.complete() {
        ExitCode::from(EXIT_INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    }
}

/// `--conditions-from`: the measured file's header applied to the run's input, which the
/// archive then records as run (with its source naming the file); the overrides on stderr.
fn apply_measured_conditions(
    input: &mut pddsim::workflows::check::EditedInput,
    csv: &std::path::Path,
    read: &MeasuredReadArgs,
) -> Result<(), pddsim::workflows::Error> {
    use pddsim::io::measured;
    use pddsim::workflows::conditions::{apply_conditions, describe, kind_note};
    use pddsim::workflows::measured_checks as checks;
    let read = read.options().map_err(|reason| pddsim::workflows::Error::BadOption {
        option: "--columns",
        value: read.columns.join(","),
        reason,
    })?;
    let (text, name) = measured::read_text(csv)?;
    let (mut measured, sample_lines, mut notes) = measured::MeasuredRun::parse_raw(&text, &name, &read)?;
    let overrides = apply_conditions(&mut input.config, &measured)?;
    // The data are checked against the device at the test's conditions before the run.
    checks::check_and_mend(&mut measured, &checks::Expectation::of_config(&input.config), read.fix_units, &mut notes)?;
    measured::check_units(&measured, &sample_lines)?;
    checks::say(&notes);
    if let Some(note) = kind_note(&input.config, &measured) {
        eprintln!("note: {note}");
    }
    eprint!("{}", describe(&overrides, &measured.source));
    if !overrides.is_empty() {
        input.json = input.config.to_json();
        input.source = format!("{} with the conditions of {}", input.source, measured.source);
    }
    Ok(())
}

/// The options of `pdd synth` as the command line gives them.
#[derive(clap::Args)]
struct SynthArgs {
    /// Replace a parameter or switch first, as for pdd run (repeatable)
    #[arg(long = "set", value_name = "PATH=VALUE[UNIT]")]
    set: Vec<String>,
    /// Sample rate of the pressures and the force (and every other channel but the velocity), Hz
    #[arg(long, value_name = "HZ", default_value_t = 100e3, allow_negative_numbers = true)]
    rate: f64,
    /// Sample rate of v_pack_m_s (the video's frame rate), Hz
    #[arg(long, value_name = "HZ", default_value_t = 10e3, allow_negative_numbers = true)]
    velocity_rate: f64,
    /// Noise sigma of a channel in its SI unit or with a unit, e.g. p_gg_pa=0.2MPa (repeatable); `none`: no noise on any channel
    #[arg(long, value_name = "CHANNEL=SIGMA[UNIT]", allow_hyphen_values = true)]
    noise: Vec<String>,
    /// Constant offset of a channel, e.g. force_n=-150N (repeatable)
    #[arg(long, value_name = "CHANNEL=VALUE[UNIT]", allow_hyphen_values = true)]
    offset: Vec<String>,
    /// Time from the firing command to the recorder's zero, s (events appear this much earlier); negative: the recorder started before the firing command (a note says so)
    #[arg(long, value_name = "S", default_value_t = 0.0, allow_hyphen_values = true)]
    trigger_offset: f64,
    /// Record before the recorder's zero, s (rounded to whole samples)
    #[arg(long, value_name = "S", default_value_t = 2e-3, allow_negative_numbers = true)]
    pre_trigger: f64,
    /// Ring the force channel through the mount: natural frequency in Hz and damping ratio, e.g. 3000,0.05
    #[arg(long, value_name = "FREQ_HZ,ZETA")]
    ringing: Option<String>,
    /// Seed of the noise: the same seed writes the same file
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Channels to write, comma-separated
    #[arg(long, value_name = "a,b,c")]
    channels: Option<String>,
    /// Relative tolerance of the run (absolute-tolerance scale the same)
    #[arg(long, default_value_t = 1e-8, allow_negative_numbers = true)]
    rtol: f64,
    /// Leave the test conditions (# temperature_c, ...) out of the header
    #[arg(long)]
    no_conditions: bool,
    /// Significant digits of the written samples, as a recorder's resolution (default: every digit)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=17))]
    digits: Option<u32>,
}

fn synth_options(args: &SynthArgs) -> Result<pddsim::workflows::synth::SynthOptions, pddsim::workflows::Error> {
    use pddsim::workflows::synth::{parse_channel_value, parse_channels, parse_ringing, SynthOptions};
    let mut options = SynthOptions {
        rate_hz: args.rate,
        velocity_rate_hz: args.velocity_rate,
        trigger_offset_s: args.trigger_offset,
        pre_trigger_s: args.pre_trigger,
        seed: args.seed,
        rtol: args.rtol,
        conditions: !args.no_conditions,
        digits: args.digits,
        ..SynthOptions::default()
    };
    if let Some(c) = &args.channels {
        options.channels = parse_channels(c)?;
    }
    if let Some(r) = &args.ringing {
        options.ringing = Some(parse_ringing(r)?);
    }
    for n in &args.noise {
        if n.trim() == "none" {
            options.noise.extend(SynthOptions::noise_free().noise);
        } else {
            options.noise.extend([parse_channel_value("--noise", n)?]);
        }
    }
    for o in &args.offset {
        options.offsets.extend([parse_channel_value("--offset", o)?]);
    }
    Ok(options)
}

fn synth(config: &Option<PathBuf>, output: &std::path::Path, args: &SynthArgs) -> ExitCode {
    let input =
        read_input(config).and_then(|(text, source)| load_warned(&text, &source, &args.set));
    let input = match input {
        Ok(x) => x,
        Err(e) => return input_error(e),
    };
    let options = match synth_options(args) {
        Ok(o) => o,
        Err(e) => return input_error(e),
    };
    // Before any work: a run is not lost to an output path that cannot be written.
    if let Err(e) = pddsim::io::output_path::check_file("-o", output) {
        return input_error(e);
    }
    for note in pddsim::workflows::synth::notes(&options) {
        eprintln!("note: {note}");
    }
    let record = match pddsim::workflows::synth::synthesize(&input.config, &options) {
        Ok(r) => r,
        Err(pddsim::workflows::Error::Simulation(e)) => {
            eprintln!("error: the run failed: {e}");
            return ExitCode::from(EXIT_RUN);
        }
        Err(e) => return input_error(e),
    };
    let text = match record.to_csv() {
        Ok(t) => t,
        Err(e) => return input_error(e),
    };
    if let Err(e) = pddsim::io::write_atomically(output, text.as_bytes()) {
        return input_error(format!("{}: cannot write: {e}", output.display()));
    }
    let samples: usize = record.channels.iter().map(|c| c.values.len()).sum();
    let names: Vec<&str> = record.channels.iter().map(|c| c.name.as_str()).collect();
    eprintln!("wrote {} ({}, {samples} samples)", output.display(), names.join(", "));
    ExitCode::SUCCESS
}

fn check(
    config: &std::path::Path,
    set: &[String],
    write: Option<(&std::path::Path, &pddsim::workflows::check::WriteMeta)>,
) -> ExitCode {
    if let Some((out, _)) = write {
        if let Err(e) = pddsim::io::output_path::check_file("--write", out) {
            return input_error(e);
        }
    }
    let text = match std::fs::read_to_string(config) {
        Ok(t) => t,
        Err(e) => return input_error(format!("{}: cannot read: {e}", config.display())),
    };
    let source = config.display().to_string();
    let errors = match pddsim::workflows::check::check_text(&text, &source, set) {
        Ok(errors) => errors,
        Err(e) => return input_error(e),
    };
    if errors.is_empty() {
        // What only the model can judge (e.g. a grain geometry it cannot burn), as a run would.
        let model = pddsim::workflows::check::load_edited(&text, &source, set).and_then(|input| {
            let device = Device::from_config(&input.config).map_err(|e| e.to_string())?;
            pddsim::model::params::ModelParams::new(&device).map_err(|e| format!("{}: device: {e}", input.source))
        });
        if let Err(e) = model {
            let code = input_error(e);
            if let Some((out, _)) = write {
                eprintln!("not written: {}", out.display());
            }
            return code;
        }
        if let Ok(input) = pddsim::workflows::check::load_edited(&text, &source, set) {
            for w in input.config.implausible() {
                outln!("warning: {w}");
            }
        }
        outln!("{source}: valid");
        if let Some((out, meta)) = write {
            if let Err(e) = pddsim::workflows::check::write_edited_file(&text, &source, set, meta, out) {
                return input_error(e);
            }
            outln!("wrote {}", out.display());
        }
        return ExitCode::SUCCESS;
    }
    for e in &errors {
        eprintln!("error: {e}");
    }
    let n = errors.len();
    eprintln!("{source}: {n} error{}", if n == 1 { "" } else { "s" });
    if let Some((out, _)) = write {
        eprintln!("not written: {}", out.display());
    }
    ExitCode::from(EXIT_INPUT)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Converge { config, output, tightest, json } => converge(&config, output, tightest, json),
        Command::Bench { config, output, repeats, no_flight, montecarlo_runs } => {
            bench(&config, &output, repeats, no_flight, montecarlo_runs)
        }
        Command::Compare { reference, other, rtol, atol, event_tol, output, json, allow_incomplete, read } => {
            compare(&reference, &other, rtol, &atol, event_tol, output, json, (allow_incomplete, &read))
        }
        Command::Plot { runs, measured, channel, output, read } => {
            let read = match read.options() {
                Ok(r) => r,
                Err(e) => return input_error(e),
            };
            let default_dir = output.is_none();
            let out_dir = output.unwrap_or_else(|| PathBuf::from(PLOT_DIR_DEFAULT));
            // The default folder is the one output made with its parent: the user named none.
            if let Some(parent) = out_dir.parent().filter(|_| default_dir) {
                let _ = std::fs::create_dir_all(parent);
            }
            let opts = pddsim::workflows::plot::PlotOptions { measured, channels: channel, out_dir, read };
            let montecarlo: Vec<&PathBuf> =
                runs.iter().filter(|r| pddsim::workflows::montecarlo::is_montecarlo_archive(r)).collect();
            let plotted = match (montecarlo.as_slice(), runs.len()) {
                ([], _) => pddsim::workflows::plot::plot(&runs, &opts),
                ([mc], 1) if opts.measured.is_empty() && opts.channels.is_empty() => {
                    if let Some(why) = pddsim::workflows::montecarlo::archive_incomplete(mc) {
                        eprintln!(
                            "warning: {} is an incomplete campaign ({why}): its figures are of the runs that finished",
                            mc.display()
                        );
                    }
                    pddsim::io::output_path::check_folder("-o", &opts.out_dir)
                        .map_err(pddsim::workflows::Error::from)
                        .and_then(|()| pddsim::workflows::montecarlo::figures::plot(mc, &opts.out_dir))
                }
                ([mc], 1) => {
                    return input_error(format!(
                        "{}: a Monte Carlo archive is plotted on its own (envelopes and histograms); --measured and --channel are for run archives",
                        mc.display()
                    ))
                }
                (mc, _) => {
                    return input_error(format!(
                        "{}: a Monte Carlo archive is plotted on its own, not overlaid with other archives",
                        mc[0].display()
                    ))
                }
            };
            match plotted {
                Ok(files) => {
                    for f in &files {
                        outln!("{}", f.display());
                    }
                    // A folder the user did not name must not be a surprise.
                    let chosen = if default_dir { " (the default folder; -o DIR writes elsewhere)" } else { "" };
                    eprintln!("wrote {} files to {}{chosen}", files.len(), opts.out_dir.display());
                    ExitCode::SUCCESS
                }
                Err(e) => input_error(e),
            }
        }
        Command::Export { run, csv, units, format } => {
            use pddsim::workflows::export::{export_csv, export_measured_csv, Units};
            let written = match (format, units) {
                (ExportFormat::Measured, Some(ExportUnits::Engineering)) => {
                    return input_error("--units engineering: measured data are in SI (docs/measured-data.md); use --format table for engineering units");
                }
                (ExportFormat::Measured, _) => export_measured_csv(&run, &csv),
                (ExportFormat::Table, units) => {
                    let units = match units {
                        None | Some(ExportUnits::Si) => Units::Si,
                        Some(ExportUnits::Engineering) => Units::Engineering,
                    };
                    export_csv(&run, &csv, units)
                }
            };
            match written {
                Ok(path) => {
                    eprintln!("wrote {}", path.display());
                    ExitCode::SUCCESS
                }
                Err(e) => input_error(e),
            }
        }
        Command::Report { run, measured, output, .. } if pddsim::workflows::montecarlo::is_montecarlo_archive(&run) => {
            if !measured.is_empty() {
                return input_error(format!(
                    "{}: a Monte Carlo archive is reported on its own; --measured is for a run archive",
                    run.display()
                ));
            }
            match pddsim::workflows::montecarlo::report::report(&run, &output) {
                Ok(out) => report_written(&out.html, &out.markdown, &out.figures, out.warning.as_deref()),
                Err(e) => input_error(e),
            }
        }
        Command::Report { run, measured, output, trigger_offset, read } => {
            let read = match read.options() {
                Ok(r) => r,
                Err(e) => return input_error(e),
            };
            let opts = pddsim::workflows::report::ReportOptions {
                measured,
                out_dir: output,
                read,
                trigger_offsets_s: trigger_offset,
            };
            match pddsim::workflows::report::report(&run, &opts) {
                Ok(out) => report_written(&out.html, &out.markdown, &out.figures, out.warning.as_deref()),
                Err(e) => input_error(e),
            }
        }
        Command::Run {
            config,
            output,
            set,
            rtol,
            atol,
            solver,
            dt,
            dt_flight,
            t_end,
            time_limit,
            json,
            flight,
            conditions_from,
            read,
        } => {
            let args = RunArgs {
                set,
                rtol,
                atol,
                solver,
                dt,
                dt_flight,
                t_end,
                time_limit,
                json,
                flight,
                conditions_from,
                read,
            };
            run(&config, output, &args)
        }
        Command::Montecarlo { config, dispersion, runs, seed, shard, set, rtol, solver, threads, json, output } => {
            let formulation = Formulation::from(solver);
            montecarlo(
                &config,
                &dispersion,
                runs,
                seed,
                shard.as_deref(),
                &set,
                (formulation, rtol),
                threads,
                json,
                output,
            )
        }
        Command::Merge { shards, output } => merge(&shards, &output),
        Command::Sweep { config, vary, set, output, plot, time_limit, json } => {
            sweep(&config, &vary, &set, output, plot, time_limit, json)
        }
        Command::Scenarios { config, set, output, time_limit, json } => {
            scenarios(&config, &set, output, time_limit, json)
        }
        Command::Synth { config, output, args } => synth(&config, &output, &args),
        Command::Check { config, set, write, name, description, source } => {
            let meta = pddsim::workflows::check::WriteMeta { name, description, sources: source };
            check(&config, &set, write.as_deref().map(|out| (out, &meta)))
        }
        Command::Discrepancy { config, measured, output, fit, candidates, channels, set, rtol, max_effects, read } => {
            let read = match read.options() {
                Ok(r) => r,
                Err(e) => return input_error(e),
            };
            let input = read_input(&config)
                .and_then(|(text, source)| load_warned(&text, &source, &set));
            let input = match input {
                Ok(x) => x,
                Err(e) => return input_error(e),
            };
            let channels: Result<Vec<String>, _> =
                channels.iter().map(|c| pddsim::workflows::calibrate::command::channel_name(c)).collect();
            let channels = match channels {
                Ok(c) => c,
                Err(e) => return input_error(e),
            };
            if !(rtol > 0.0 && rtol <= 1e-4) {
                return input_error(format!(
                    "--rtol {rtol}: must lie in (0, 1e-4]: a fit needs model runs far more accurate than the data"
                ));
            }
            if max_effects == 0 {
                return input_error("--max-effects 0: at least one effect must be allowed".to_string());
            }
            let spec = pddsim::workflows::discrepancy::DiscrepancySpec {
                ordinary: fit,
                candidates: (!candidates.is_empty()).then_some(candidates),
                channels: (!channels.is_empty()).then_some(channels),
                rtol,
                max_effects,
                cancel: interrupt_token(),
                read,
                ..Default::default()
            };
            let command_line = std::env::args().collect::<Vec<_>>().join(" ");
            let progress = |line: &str| eprintln!("{line}");
            match pddsim::workflows::discrepancy::command::run(
                &input.config,
                &measured,
                &spec,
                &output,
                &command_line,
                &progress,
            ) {
                Ok((_, text, files)) => {
                    out!("{text}");
                    for f in files {
                        eprintln!("wrote {}", f.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(pddsim::workflows::calibrate::command::CommandError::Input(e)) => input_error(e),
                Err(pddsim::workflows::calibrate::command::CommandError::Fit(e)) => {
                    eprintln!("error: {e}");
                    ExitCode::from(EXIT_RUN)
                }
                Err(pddsim::workflows::calibrate::command::CommandError::Cancelled(e)) => {
                    eprintln!("pdd discrepancy: {e}");
                    ExitCode::from(EXIT_INTERRUPTED)
                }
            }
        }
        Command::Sensitivity { config, params, set, rtol, rtol_forward, fd_step, all, output } => {
            sensitivity(&config, &params, &set, rtol, rtol_forward, fd_step, all, output.as_deref())
        }
        Command::Calibrate {
            config,
            measured,
            fit,
            channels,
            output,
            set,
            rtol,
            no_trigger_offset,
            no_channel_offsets,
            max_iterations,
            read,
        } => {
            let read = match read.options() {
                Ok(r) => r,
                Err(e) => return input_error(e),
            };
            let input = read_input(&config)
                .and_then(|(text, source)| load_warned(&text, &source, &set));
            let input = match input {
                Ok(x) => x,
                Err(e) => return input_error(e),
            };
            let channels: Result<Vec<String>, _> =
                channels.iter().map(|c| pddsim::workflows::calibrate::command::channel_name(c)).collect();
            let channels = match channels {
                Ok(c) => c,
                Err(e) => return input_error(e),
            };
            let spec = pddsim::workflows::calibrate::CalibrationSpec {
                fit,
                channels: (!channels.is_empty()).then_some(channels),
                fit_trigger_offset: !no_trigger_offset,
                fit_channel_offsets: !no_channel_offsets,
                rtol,
                max_iterations,
                cancel: interrupt_token(),
                read,
                ..Default::default()
            };
            let command_line = std::env::args().collect::<Vec<_>>().join(" ");
            let progress = |line: &str| eprintln!("{line}");
            match pddsim::workflows::calibrate::command::run(
                &input.config,
                &measured,
                &spec,
                &output,
                &command_line,
                &progress,
            ) {
                Ok((text, files)) => {
                    out!("{text}");
                    for f in files {
                        eprintln!("wrote {}", f.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(pddsim::workflows::calibrate::command::CommandError::Input(e)) => input_error(e),
                Err(pddsim::workflows::calibrate::command::CommandError::Fit(e)) => {
                    eprintln!("error: {e}");
                    ExitCode::from(EXIT_RUN)
                }
                Err(pddsim::workflows::calibrate::command::CommandError::Cancelled(e)) => {
                    eprintln!("pdd calibrate: {e}; nothing was written");
                    ExitCode::from(EXIT_INTERRUPTED)
                }
            }
        }
    }
}

/// Before any run: the output file and the figure folder can be written, the time limit is
/// positive.
fn check_batch_outputs(
    output: &Option<PathBuf>,
    plot: &Option<PathBuf>,
    time_limit: Option<f64>,
) -> Result<(), String> {
    check_positive("time-limit", time_limit)?;
    if let Some(out) = output {
        pddsim::io::output_path::check_file("-o", out).map_err(|e| e.to_string())?;
    }
    if let Some(dir) = plot {
        pddsim::io::output_path::check_folder("--plot", dir).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Writes a batch's HDF5 file, if asked; false when it could not be written.
fn write_batch_archive(
    output: &Option<PathBuf>,
    write: impl FnOnce(&std::path::Path, &str) -> Result<PathBuf, pddsim::io::archive::ArchiveError>,
) -> bool {
    let Some(out) = output else {
        return true;
    };
    let command_line = std::env::args().collect::<Vec<_>>().join(" ");
    match write(out, &command_line) {
        Ok(p) => {
            eprintln!("wrote {}", p.display());
            true
        }
        Err(e) => {
            eprintln!("error: {e}");
            false
        }
    }
}

fn sweep(
    config: &Option<PathBuf>,
    vary: &[String],
    set: &[String],
    output: Option<PathBuf>,
    plot: Option<PathBuf>,
    time_limit: Option<f64>,
    json: bool,
) -> ExitCode {
    let plan = read_input(config)
        .and_then(|(text, source)| {
            warn_implausible(&text, &source, set);
            pddsim::workflows::sweep::SweepPlan::new(&text, &source, set, vary)
        })
        .and_then(|plan| check_batch_outputs(&output, &plot, time_limit).map(|()| plan));
    let plan = match plan {
        Ok(p) => p,
        Err(e) => return input_error(e),
    };
    let sweep = match plan.run(time_limit, &interrupt_token()) {
        Ok(s) => s,
        Err(stopped) => {
            eprintln!("pdd sweep: {stopped}; nothing written (the table and the archive hold the whole grid)");
            return ExitCode::from(EXIT_INTERRUPTED);
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&sweep.to_json()).unwrap_or_default());
    } else {
        out!("{}", sweep.table());
    }
    let mut written = write_batch_archive(&output, |out, line| sweep.write_archive(out, line));
    if let Some(dir) = &plot {
        match sweep.plot(dir) {
            Ok(files) => eprintln!("wrote {} figures to {}", files.len(), dir.display()),
            Err(e) => {
                eprintln!("error: {e}");
                written = false;
            }
        }
    }
    let results: Vec<_> = sweep.points.iter().map(|p| &p.result).collect();
    if !written || results.iter().any(|r| r.is_err()) {
        ExitCode::from(EXIT_RUN)
    } else if results.iter().any(|r| r.as_ref().is_ok_and(|r| !r.balances_within_bound)) {
        ExitCode::from(EXIT_BALANCE)
    } else if !sweep.all_complete() {
        ExitCode::from(EXIT_INCOMPLETE)
    } else {
        ExitCode::SUCCESS
    }
}

/// A report's files, one a line, and its warning on stderr.
fn report_written(
    html: &std::path::Path,
    markdown: &std::path::Path,
    figures: &[PathBuf],
    warning: Option<&str>,
) -> ExitCode {
    if let Some(w) = warning {
        eprintln!("{}", w.replacen("WARNING: ", "warning: ", 1));
    }
    outln!("{}", html.display());
    outln!("{}", markdown.display());
    for f in figures {
        outln!("{}", f.display());
    }
    ExitCode::SUCCESS
}

/// Two Monte Carlo archives: every dataset bit for bit (exit 1 on a difference).
fn compare_montecarlo(
    reference: &std::path::Path,
    other: &std::path::Path,
    differences: Result<Vec<String>, String>,
    json: bool,
) -> ExitCode {
    let differences = match differences {
        Ok(d) => d,
        Err(e) => return input_error(e),
    };
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "reference": reference.display().to_string(),
                "other": other.display().to_string(),
                "identical": differences.is_empty(),
                "differences": differences,
            }))
            .unwrap_or_default()
        );
    } else if differences.is_empty() {
        outln!(
            "identical: every dataset of {} and {} (per-run data, curves, envelopes, statistics) is the same, bit for bit",
            reference.display(),
            other.display()
        );
    } else {
        outln!("{} datasets differ between {} and {}:", differences.len(), reference.display(), other.display());
        for d in &differences {
            outln!("  {d}");
        }
    }
    if differences.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

#[allow(clippy::too_many_arguments)]
fn montecarlo(
    config: &Option<PathBuf>,
    dispersion: &std::path::Path,
    runs: u64,
    seed: u64,
    shard: Option<&str>,
    set: &[String],
    (formulation, rtol): (Formulation, f64),
    threads: Option<usize>,
    json: bool,
    output: Option<PathBuf>,
) -> ExitCode {
    use pddsim::workflows::montecarlo::{Plan, Shard};
    let plan = (|| -> Result<Plan, String> {
        if threads == Some(0) {
            return Err("--threads 0: give at least one thread".into());
        }
        let shard = shard.map(Shard::parse).transpose()?.unwrap_or(Shard::WHOLE);
        if let Some(out) = &output {
            pddsim::io::output_path::check_file("-o", out).map_err(|e| e.to_string())?;
        }
        let (text, source) = read_input(config)?;
        let dispersion_text = std::fs::read_to_string(dispersion)
            .map_err(|e| format!("--dispersion {}: cannot read: {e}", dispersion.display()))?;
        Plan::new(
            &text,
            &source,
            set,
            &dispersion_text,
            &dispersion.display().to_string(),
            runs,
            seed,
            shard,
            formulation,
            rtol,
        )
    })();
    let plan = match plan {
        Ok(p) => p,
        Err(e) => return input_error(e),
    };
    for w in plan.warnings() {
        eprintln!("warning: {w}");
    }
    let campaign = match plan.run(threads, &interrupt_token()) {
        Ok(c) => c,
        Err(e) => return input_error(e),
    };
    if let (Some(why), true) = (&campaign.incomplete, campaign.records.is_empty()) {
        eprintln!("pdd montecarlo: {why}; nothing written");
        return ExitCode::from(EXIT_INTERRUPTED);
    }
    let stats = campaign.statistics();
    if json {
        outln!("{}", serde_json::to_string_pretty(&campaign.to_json(&stats)).unwrap_or_default());
    } else {
        out!("{}", campaign.table(&stats));
    }
    if let Some(why) = &campaign.incomplete {
        let kept = match &output {
            Some(out) if write_batch_archive(&output, |out, line| campaign.write_archive_with(&stats, out, line)) => {
                format!(
                    "the finished runs are in {}, marked incomplete (pdd compare and pdd report say so; pdd merge refuses it)",
                    out.display()
                )
            }
            Some(_) => "the archive could not be written".to_string(),
            None => "no archive written (-o OUT.h5 would keep the finished runs)".to_string(),
        };
        eprintln!("pdd montecarlo: {why}; {kept}");
        return ExitCode::from(EXIT_INTERRUPTED);
    }
    if output.is_none() {
        eprintln!("note: no archive written; -o OUT.h5 keeps every run's inputs, metrics and curves (pdd plot, pdd report, pdd merge read it)");
    }
    if write_batch_archive(&output, |out, line| campaign.write_archive_with(&stats, out, line)) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_RUN)
    }
}

fn merge(shards: &[PathBuf], output: &std::path::Path) -> ExitCode {
    if let Err(e) = pddsim::io::output_path::check_file("-o", output) {
        return input_error(e);
    }
    let same = |a: &std::path::Path, b: &std::path::Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    };
    if let Some(s) = shards.iter().find(|s| same(s, output)) {
        return input_error(format!(
            "-o {}: is one of the shards being merged ({}); write the merged archive to another file",
            output.display(),
            s.display()
        ));
    }
    let campaign = match pddsim::workflows::montecarlo::merge(shards) {
        Ok(c) => c,
        Err(e) => return input_error(e),
    };
    let stats = campaign.statistics();
    out!("{}", campaign.table(&stats));
    if write_batch_archive(&Some(output.to_path_buf()), |out, line| campaign.write_archive_with(&stats, out, line)) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_RUN)
    }
}

fn scenarios(
    config: &Option<PathBuf>,
    set: &[String],
    output: Option<PathBuf>,
    time_limit: Option<f64>,
    json: bool,
) -> ExitCode {
    use pddsim::workflows::scenarios;
    let plan = read_input(config)
        .and_then(|(text, source)| {
            warn_implausible(&text, &source, set);
            scenarios::plan(&text, &source, set)
        })
        .and_then(|plan| check_batch_outputs(&output, &None, time_limit).map(|()| plan));
    let (base, devices) = match plan {
        Ok(p) => p,
        Err(e) => return input_error(e),
    };
    let result = match scenarios::run(base, set, &devices, time_limit, &interrupt_token()) {
        Ok(r) => r,
        Err(stopped) => {
            eprintln!("pdd scenarios: {stopped}; nothing written");
            return ExitCode::from(EXIT_INTERRUPTED);
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&result.to_json()).unwrap_or_default());
    } else {
        out!("{}", result.table());
    }
    let written = write_batch_archive(&output, |out, line| result.write_archive(out, line));
    if !written || result.any_failed() {
        ExitCode::from(EXIT_RUN)
    } else if result.any_balance_failed() {
        ExitCode::from(EXIT_BALANCE)
    } else {
        ExitCode::SUCCESS
    }
}
