//! `pdd`: the command-line front end of pddsim. It parses, validates into typed options and
//! calls the library; all work happens there.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use pddsim::io::config::{Device, DeviceConfig, REFERENCE_JSON, REFERENCE_SOURCE};
use pddsim::io::run_archive::{write_run_archive, RunInput};
use pddsim::model::{simulate, Formulation, RunOptions};
use pddsim::workflows::run::{summary_json, summary_text};

/// Exit codes (also in the README).
const EXIT_INPUT: u8 = 2;
const EXIT_RUN: u8 = 3;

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
Exit codes: 0 success, 1 a comparison found a discrepancy, 2 bad input or usage, 3 the run failed."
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

#[derive(Subcommand)]
enum Command {
    /// Simulate one firing: print the event table and key metrics, write an HDF5 archive.
    ///
    /// Example: pdd run data/reference.json -o out/reference.h5 --rtol 1e-10
    Run {
        /// Device input file (JSON, format pddsim-device/1); default: the embedded reference device
        config: Option<PathBuf>,
        /// HDF5 archive to write (layout: docs/hdf5-layout.md)
        #[arg(short, long, value_name = "OUT.h5")]
        output: Option<PathBuf>,
        /// Relative tolerance of the integrator (default: the file's numerics.rtol)
        #[arg(long)]
        rtol: Option<f64>,
        /// Absolute-tolerance scale: each state's tolerance is this times its typical size (default: rtol)
        #[arg(long)]
        atol: Option<f64>,
        /// Formulation and integrator
        #[arg(long, value_enum, default_value = "ida")]
        solver: SolverChoice,
        /// Spacing of the uniform output grid, s
        #[arg(long, default_value_t = 1e-5)]
        dt: f64,
        /// End time, s (default: the file's numerics.t_max)
        #[arg(long)]
        t_end: Option<f64>,
        /// Print the summary as JSON instead of a table
        #[arg(long)]
        json: bool,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { config, output, rtol, atol, solver, dt, t_end, json } => {
            let (text, source, cfg) = match load(&config) {
                Ok(x) => x,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_INPUT);
                }
            };
            for (name, v) in [("rtol", rtol), ("atol", atol), ("dt", Some(dt)), ("t-end", t_end)] {
                if let Err(e) = check_positive(name, v) {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_INPUT);
                }
            }
            let device = match Device::from_config(&cfg) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(EXIT_INPUT);
                }
            };
            let formulation = match solver {
                SolverChoice::Ida => Formulation::Ida,
                SolverChoice::Cvode => Formulation::Cvode,
            };
            let rtol = rtol.unwrap_or(device.numerics.rtol);
            let mut options = RunOptions::new(formulation, rtol);
            options.atol_scale = atol.unwrap_or(rtol);
            options.dt_output_s = dt;
            options.t_end_s = t_end;
            let run = match simulate(&device, &options) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: the run failed: {e}");
                    return ExitCode::from(EXIT_RUN);
                }
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&summary_json(&run)).unwrap_or_default());
            } else {
                print!("{}", summary_text(&run));
            }
            if let Some(out) = output {
                let parameters = match cfg.resolved() {
                    Ok(p) => p,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(EXIT_INPUT);
                    }
                };
                let command_line = std::env::args().collect::<Vec<_>>().join(" ");
                let input = RunInput { input_json: &text, input_source: &source, config: &cfg, parameters, command_line: &command_line };
                match write_run_archive(&out, &run, &input) {
                    Ok(p) => eprintln!("wrote {}", p.display()),
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(EXIT_RUN);
                    }
                }
            }
            ExitCode::SUCCESS
        }
    }
}
