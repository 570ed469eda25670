//! The one error type of the workflows that read archives and measured data (`pdd compare`,
//! `plot`, `report`). Every variant names the file and, where there is one, the channel or
//! option; `pdd` exits with code 2 (bad input or usage) on any of them.

use std::fmt;
use std::path::PathBuf;

use crate::config::ConfigError;
use crate::io::archive::ArchiveError;
use crate::io::measured::MeasuredError;
use crate::io::output_path::OutputPathError;
use crate::io::run_archive::ReadError;
use crate::model::simulate::SimError;

/// An error of `pdd compare`, `plot` or `report`.
#[derive(Debug)]
pub enum Error {
    Archive(ArchiveError),
    /// A run archive that cannot be read, or a file that is not one.
    RunArchive(ReadError),
    Measured(MeasuredError),
    /// Reading, writing or creating a file or directory failed.
    Io {
        file: PathBuf,
        /// What was tried, as in "cannot {action}".
        action: &'static str,
        source: std::io::Error,
    },
    /// No run archive was given.
    NoRuns,
    /// `--channel` names a dataset that none of the runs has in `/timeseries` or `/derived`.
    UnknownChannel {
        channel: String,
        file: PathBuf,
        /// The closest channel name, when one is close enough to be a typo.
        suggestion: Option<String>,
        available: Vec<String>,
    },
    /// plotters failed to draw or encode a figure.
    Render {
        file: PathBuf,
        message: String,
    },
    /// The compiled-in font could not be registered.
    Font,
    /// A time axis that is not finite and non-decreasing.
    BadTime {
        file: PathBuf,
        channel: String,
        reason: String,
    },
    /// The two runs' time ranges do not overlap (or the overlap holds no reference sample).
    NoOverlap {
        reference: PathBuf,
        other: PathBuf,
        reference_range_s: (f64, f64),
        other_range_s: (f64, f64),
    },
    /// The two inputs have no channel in common.
    NoCommonChannel {
        reference: PathBuf,
        other: PathBuf,
    },
    /// A channel is in different units in the two inputs.
    UnitMismatch {
        file: PathBuf,
        channel: String,
        reference_unit: String,
        other_unit: String,
    },
    /// A command-line option with a value it cannot take.
    BadOption {
        option: &'static str,
        value: String,
        reason: String,
    },
    /// A device configuration that a workflow changed (measured conditions) is not valid.
    Config(ConfigError),
    /// A run a workflow made (`pdd synth`) failed.
    Simulation(SimError),
    /// A Monte Carlo archive that cannot be read as one (the message names the file).
    Campaign(String),
    /// An output path that cannot be written (io::output_path), found before any work.
    OutputPath(OutputPathError),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Archive(e) => write!(f, "{e}"),
            Self::RunArchive(e) => write!(f, "{e}"),
            Self::Measured(e) => write!(f, "{e}"),
            Self::Io { file, action, source } => write!(f, "{}: cannot {action}: {source}", file.display()),
            Self::NoRuns => write!(f, "no run archive given"),
            Self::UnknownChannel { channel, file, suggestion, available } => {
                write!(f, "{}: unknown channel `{channel}` (not in /timeseries or /derived)", file.display())?;
                if let Some(s) = suggestion {
                    write!(f, "; did you mean `{s}`?")?;
                }
                write!(f, "; available: {}", available.join(", "))
            }
            Self::Render { file, message } => {
                write!(f, "{}: cannot draw figure: {message}", file.display())
            }
            Self::Font => write!(f, "the embedded DejaVu Sans font cannot be registered"),
            Self::BadTime { file, channel, reason } => write!(f, "{}: {channel}: {reason}", file.display()),
            Self::NoOverlap { reference, other, reference_range_s: (a0, a1), other_range_s: (b0, b1) } => write!(
                f,
                "{} ({a0} s to {a1} s) and {} ({b0} s to {b1} s): time ranges do not overlap",
                reference.display(),
                other.display()
            ),
            Self::NoCommonChannel { reference, other } => {
                write!(f, "{} and {}: no channel in common", reference.display(), other.display())
            }
            Self::UnitMismatch { file, channel, reference_unit, other_unit } => write!(
                f,
                "{}: {channel}: unit `{other_unit}` differs from the reference's `{reference_unit}`",
                file.display()
            ),
            Self::BadOption { option, value, reason } => write!(f, "{option} {value}: {reason}"),
            Self::Config(e) => write!(f, "{e}"),
            Self::Simulation(e) => write!(f, "the run failed: {e}"),
            Self::Campaign(m) => write!(f, "{m}"),
            Self::OutputPath(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Archive(e) => Some(e),
            Self::RunArchive(e) => Some(e),
            Self::Measured(e) => Some(e),
            Self::Io { source, .. } => Some(source),
            Self::Config(e) => Some(e),
            Self::Simulation(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ArchiveError> for Error {
    fn from(e: ArchiveError) -> Self {
        Self::Archive(e)
    }
}

impl From<OutputPathError> for Error {
    fn from(e: OutputPathError) -> Self {
        Self::OutputPath(e)
    }
}

impl From<ReadError> for Error {
    fn from(e: ReadError) -> Self {
        Self::RunArchive(e)
    }
}

impl From<MeasuredError> for Error {
    fn from(e: MeasuredError) -> Self {
        Self::Measured(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The texts users see, one per variant that is not a pass-through, fixed here so that a
    /// change of wording is a decision and not an accident.
    #[test]
    fn messages_name_the_file_and_what_is_wrong() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let cases = [
            (Error::Io { file: "a.h5".into(), action: "read", source: io }, "a.h5: cannot read: gone"),
            (Error::NoRuns, "no run archive given"),
            (
                Error::UnknownChannel {
                    channel: "p_nope".into(),
                    file: "a.h5".into(),
                    suggestion: None,
                    available: vec!["timeseries/p_gg".into(), "derived/heat_gg".into()],
                },
                "a.h5: unknown channel `p_nope` (not in /timeseries or /derived); available: timeseries/p_gg, \
                 derived/heat_gg",
            ),
            (
                Error::UnknownChannel {
                    channel: "p_gx".into(),
                    file: "a.h5".into(),
                    suggestion: Some("p_gg".into()),
                    available: vec!["timeseries/p_gg".into()],
                },
                "a.h5: unknown channel `p_gx` (not in /timeseries or /derived); did you mean `p_gg`?; available: \
                 timeseries/p_gg",
            ),
            (
                Error::Render { file: "fig/x.png".into(), message: "full disk".into() },
                "fig/x.png: cannot draw figure: full disk",
            ),
            (Error::Font, "the embedded DejaVu Sans font cannot be registered"),
            (
                Error::BadTime {
                    file: "m.csv".into(),
                    channel: "p_gg_pa".into(),
                    reason: "time sample 3 is NaN".into(),
                },
                "m.csv: p_gg_pa: time sample 3 is NaN",
            ),
            (
                Error::NoOverlap {
                    reference: "a.h5".into(),
                    other: "b.csv".into(),
                    reference_range_s: (0.0, 0.02),
                    other_range_s: (1.0, 1.1),
                },
                "a.h5 (0 s to 0.02 s) and b.csv (1 s to 1.1 s): time ranges do not overlap",
            ),
            (
                Error::NoCommonChannel { reference: "a.h5".into(), other: "b.h5".into() },
                "a.h5 and b.h5: no channel in common",
            ),
            (
                Error::UnitMismatch {
                    file: "b.h5".into(),
                    channel: "t_gg".into(),
                    reference_unit: "K".into(),
                    other_unit: "degC".into(),
                },
                "b.h5: t_gg: unit `degC` differs from the reference's `K`",
            ),
            (
                Error::BadOption { option: "--atol", value: "abc".into(), reason: "expected a number".into() },
                "--atol abc: expected a number",
            ),
        ];
        for (e, text) in cases {
            assert_eq!(e.to_string(), text);
        }
    }
}
