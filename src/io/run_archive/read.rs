//! The reader: the curves, events and parameters of a run archive (`pddsim-archive/1`,
//! written by [`super::write`]) for the workflows that compare, draw and report runs.

use std::collections::BTreeMap;
use std::fmt;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::write::FORMAT;
use crate::io::archive::{ArchiveError, ArchiveReader, SeriesF64};

/// Why a file is not a run archive that can be read. The first variants say what the file is
/// instead, because "/timeseries/time: not found" does not tell a user that they passed the
/// wrong file.
#[derive(Debug)]
pub enum ReadError {
    NoSuchFile {
        file: PathBuf,
    },
    IsDirectory {
        file: PathBuf,
    },
    /// The file cannot be opened or read (permissions, I/O).
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    /// No HDF5 signature: a CSV, a device file, anything else.
    NotHdf5 {
        file: PathBuf,
    },
    /// An HDF5 archive of another kind, by its root attribute `format`.
    OtherFormat {
        file: PathBuf,
        format: String,
    },
    /// HDF5 without a `format` attribute and without `/timeseries/time`.
    NotARunArchive {
        file: PathBuf,
    },
    /// A run archive whose contents cannot be read.
    Archive(ArchiveError),
}

/// The command that writes an archive of a known `format`, for messages.
fn writer_of(format: &str) -> Option<&'static str> {
    match format {
        FORMAT => Some("pdd run -o"),
        "pddsim-converge/1" => Some("pdd converge -o"),
        "pddsim-sweep/1" => Some("pdd sweep -o"),
        "pddsim-scenarios/1" => Some("pdd scenarios -o"),
        "pddsim-sensitivity/1" => Some("pdd sensitivity -o"),
        _ => None,
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let expected = format!("a run archive ({FORMAT}) is written by `pdd run -o`");
        match self {
            Self::NoSuchFile { file } => write!(f, "{}: no such file", file.display()),
            Self::IsDirectory { file } => write!(f, "{}: is a directory, not a run archive", file.display()),
            Self::Io { file, source } => write!(f, "{}: cannot read: {source}", file.display()),
            Self::NotHdf5 { file } => write!(f, "{}: not an HDF5 file; {expected}", file.display()),
            Self::OtherFormat { file, format } => {
                write!(f, "{} is a {format} archive", file.display())?;
                if let Some(command) = writer_of(format) {
                    write!(f, " (written by `{command}`)")?;
                }
                write!(f, "; {expected}")
            }
            Self::NotARunArchive { file } => write!(
                f,
                "{}: an HDF5 file without the attribute `format` and without /timeseries/time, not a run \
                 archive; {expected}",
                file.display()
            ),
            Self::Archive(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Archive(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ArchiveError> for ReadError {
    fn from(e: ArchiveError) -> Self {
        Self::Archive(e)
    }
}

/// Whether `path` is an HDF5 file: its signature at offset 0, or at 512, 1024, 2048, ... where a
/// user block precedes it (HDF5 file format specification, superblock). Errors name the file.
pub fn is_hdf5_file(path: &Path) -> Result<bool, ReadError> {
    const SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";
    let io = |source: std::io::Error| match source.kind() {
        std::io::ErrorKind::NotFound => ReadError::NoSuchFile { file: path.to_path_buf() },
        _ => ReadError::Io { file: path.to_path_buf(), source },
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.is_dir() {
        return Err(ReadError::IsDirectory { file: path.to_path_buf() });
    }
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut offset = 0u64;
    while offset + 8 <= meta.len() {
        let mut magic = [0u8; 8];
        f.seek(SeekFrom::Start(offset)).map_err(io)?;
        f.read_exact(&mut magic).map_err(io)?;
        if &magic == SIGNATURE {
            return Ok(true);
        }
        offset = if offset == 0 { 512 } else { offset * 2 };
    }
    Ok(false)
}

/// One curve of a run, with the group it came from (`timeseries` or `derived`).
#[derive(Debug, Clone, PartialEq)]
pub struct RunChannel {
    pub group: &'static str,
    pub series: SeriesF64,
}

/// One row of `/config/parameters`.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub path: String,
    pub value: f64,
    pub unit: String,
    pub description: String,
    pub source: String,
}

/// The curves, events and parameters of one run archive, loaded once.
#[derive(Debug, Clone)]
pub struct RunData {
    pub path: PathBuf,
    /// File name, used in legends.
    pub label: String,
    /// Root attribute `title` (device name and test kind), empty if absent.
    pub title: String,
    /// `/timeseries/time` in s.
    pub time: Vec<f64>,
    /// Every 1-D float dataset of `/timeseries` and `/derived` except `time`, by name.
    pub channels: BTreeMap<String, RunChannel>,
    /// `/events/name` and `/events/time` (s); empty if the archive has no `/events`.
    pub events: Vec<(String, f64)>,
    /// `/config/parameters`; empty if absent.
    pub parameters: Vec<Parameter>,
    /// `/config/options` as (switch, value) text pairs (`test.kind`, `deployment`); empty if
    /// absent.
    pub options: Vec<(String, String)>,
    /// How the run ended (`/summary/complete`, `outcome`, `reason`, `missing_events`); `None`
    /// when the archive does not say.
    pub status: Option<RunStatus>,
}

/// How a run ended, from `/summary`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunStatus {
    /// `/summary/complete`: the run reached its terminal event (or a flight its end time).
    pub complete: bool,
    /// `/summary/outcome` (`terminal_event`, `end_time`, ...); empty if absent.
    pub outcome: String,
    /// `/summary/reason`, in words; empty if absent.
    pub reason: String,
    /// `/summary/missing_events`: the events of the sequence the run did not reach.
    pub missing_events: Vec<String>,
}

/// Separator of the event names in the scalar `/summary/missing_events` (names hold commas).
pub const MISSING_EVENTS_SEPARATOR: &str = "; ";

impl RunStatus {
    /// One line for a warning: the reason, else the missing events.
    pub fn describe(&self) -> String {
        if !self.reason.is_empty() {
            self.reason.clone()
        } else if !self.missing_events.is_empty() {
            format!("it did not reach {}", self.missing_events.join(", "))
        } else {
            "the run did not reach its terminal event".to_string()
        }
    }
}

impl RunData {
    /// Loads an archive of layout `pddsim-archive/1`. A file that is missing, not HDF5, or an
    /// archive of another `format` is refused saying so. Only `/timeseries/time` is required (an
    /// HDF5 file without a `format` attribute that has it is read as a run archive); a channel
    /// whose length differs from `time` is an error (it cannot be drawn against it), non-float
    /// datasets are skipped.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref().to_path_buf();
        if !is_hdf5_file(&path)? {
            return Err(ReadError::NotHdf5 { file: path });
        }
        let r = ArchiveReader::open(&path)?;
        match r.attr_str("/", "format") {
            Ok(format) if format != FORMAT => return Err(ReadError::OtherFormat { file: path, format }),
            Ok(_) => {}
            Err(_) if !r.exists("/timeseries/time")? => return Err(ReadError::NotARunArchive { file: path }),
            Err(_) => {}
        }
        let time = r.read_f64_1d("/timeseries/time")?.values;
        let mut channels = BTreeMap::new();
        for group in ["timeseries", "derived"] {
            if !r.exists(&format!("/{group}"))? {
                continue;
            }
            for name in r.list_datasets(&format!("/{group}"))? {
                if name == "time" {
                    continue;
                }
                let object = format!("/{group}/{name}");
                let series = match r.read_f64_1d(&object) {
                    Ok(s) => s,
                    Err(ArchiveError::WrongKind { .. }) => continue,
                    Err(e) => return Err(e.into()),
                };
                if series.values.len() != time.len() {
                    return Err(ArchiveError::Shape {
                        file: path.clone(),
                        object,
                        expected: time.len(),
                        found: series.values.len(),
                    }
                    .into());
                }
                channels.entry(name).or_insert(RunChannel { group, series });
            }
        }
        let events = read_events(&r)?;
        let parameters = read_parameters(&r)?;
        let options = read_options(&r)?;
        let status = read_status(&r)?;
        let title = r.attr_str("/", "title").unwrap_or_default();
        let label =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Ok(Self { path, label, title, time, channels, events, parameters, options, status })
    }

    /// A channel by bare name (`p_gg`) or group path (`/derived/heat_gg`, `timeseries/p_gg`).
    pub fn channel(&self, name: &str) -> Option<&RunChannel> {
        let trimmed = name.trim_start_matches('/');
        match trimmed.split_once('/') {
            Some((group, leaf)) => self.channels.get(leaf).filter(|c| c.group == group),
            None => self.channels.get(trimmed),
        }
    }

    /// SI value of a resolved parameter by dotted path.
    pub fn parameter(&self, path: &str) -> Option<f64> {
        self.parameters.iter().find(|p| p.path == path).map(|p| p.value)
    }

    /// A switch of `/config/options` by path (`test.kind`), as text.
    pub fn option(&self, path: &str) -> Option<&str> {
        self.options.iter().find(|(n, _)| n == path).map(|(_, v)| v.as_str())
    }

    /// Time of the first event whose code (first word of its name) is `code`, e.g. `E2`.
    pub fn event_time(&self, code: &str) -> Option<f64> {
        self.events.iter().find(|(n, _)| event_code(n) == code).map(|(_, t)| *t)
    }
}

fn read_events(r: &ArchiveReader) -> Result<Vec<(String, f64)>, ArchiveError> {
    if !r.exists("/events/name")? || !r.exists("/events/time")? {
        return Ok(Vec::new());
    }
    let names = r.read_str_1d("/events/name")?;
    let times = r.read_f64_1d("/events/time")?.values;
    if names.len() != times.len() {
        return Err(ArchiveError::Shape {
            file: r.path().to_path_buf(),
            object: "/events/time".into(),
            expected: names.len(),
            found: times.len(),
        });
    }
    Ok(names.into_iter().zip(times).collect())
}

/// `/summary`'s account of how the run ended. `missing_events` is a scalar string of names
/// joined by [`MISSING_EVENTS_SEPARATOR`] (empty when none is missing); a 1-D list of names is
/// read as well.
fn read_status(r: &ArchiveReader) -> Result<Option<RunStatus>, ArchiveError> {
    if !r.exists("/summary/complete")? {
        return Ok(None);
    }
    let complete = r.read_scalar_i64("/summary/complete")? != 0;
    let text = |object: &str| -> Result<String, ArchiveError> {
        if r.exists(object)? {
            r.read_scalar_str(object)
        } else {
            Ok(String::new())
        }
    };
    let missing_events = if !r.exists("/summary/missing_events")? {
        Vec::new()
    } else {
        match r.read_scalar_str("/summary/missing_events") {
            Ok(joined) => {
                joined.split(MISSING_EVENTS_SEPARATOR).filter(|s| !s.is_empty()).map(str::to_string).collect()
            }
            Err(ArchiveError::WrongKind { .. }) => r.read_str_1d("/summary/missing_events")?,
            Err(e) => return Err(e),
        }
    };
    Ok(Some(RunStatus {
        complete,
        outcome: text("/summary/outcome")?,
        reason: text("/summary/reason")?,
        missing_events,
    }))
}

fn read_options(r: &ArchiveReader) -> Result<Vec<(String, String)>, ArchiveError> {
    if !r.exists("/config/options/name")? || !r.exists("/config/options/value")? {
        return Ok(Vec::new());
    }
    let names = r.read_str_1d("/config/options/name")?;
    let values = r.read_str_1d("/config/options/value")?;
    if names.len() != values.len() {
        return Err(ArchiveError::Shape {
            file: r.path().to_path_buf(),
            object: "/config/options/value".into(),
            expected: names.len(),
            found: values.len(),
        });
    }
    Ok(names.into_iter().zip(values).collect())
}

fn read_parameters(r: &ArchiveReader) -> Result<Vec<Parameter>, ArchiveError> {
    let base = "/config/parameters";
    if !r.exists(&format!("{base}/path"))? {
        return Ok(Vec::new());
    }
    let paths = r.read_str_1d(&format!("{base}/path"))?;
    let values = r.read_f64_1d(&format!("{base}/value"))?.values;
    let column = |name: &str| -> Result<Vec<String>, ArchiveError> {
        let object = format!("{base}/{name}");
        if r.exists(&object)? {
            let v = r.read_str_1d(&object)?;
            if v.len() != paths.len() {
                return Err(ArchiveError::Shape {
                    file: r.path().to_path_buf(),
                    object,
                    expected: paths.len(),
                    found: v.len(),
                });
            }
            Ok(v)
        } else {
            Ok(vec![String::new(); paths.len()])
        }
    };
    let (units, descriptions, sources) = (column("unit")?, column("description")?, column("source")?);
    if values.len() != paths.len() {
        return Err(ArchiveError::Shape {
            file: r.path().to_path_buf(),
            object: format!("{base}/value"),
            expected: paths.len(),
            found: values.len(),
        });
    }
    Ok((0..paths.len())
        .map(|i| Parameter {
            path: paths[i].clone(),
            value: values[i],
            unit: units[i].clone(),
            description: descriptions[i].clone(),
            source: sources[i].clone(),
        })
        .collect())
}

/// The thesis code of an event name (`E1 burst disk` -> `E1`), or `""` for the events
/// without one (`web burnthrough`); only coded events are marked on figures, because a run
/// has many minor events and their lines would hide the curves.
pub fn event_code(name: &str) -> &str {
    let first = name.split_whitespace().next().unwrap_or("");
    let coded = first.len() > 1 && first.starts_with('E') && first[1..].chars().all(|c| c.is_ascii_digit());
    if coded {
        first
    } else {
        ""
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::*;
    use crate::io::archive::ArchiveWriter;

    #[test]
    fn loads_curves_events_and_parameters_of_a_run() {
        let dir = tmp_dir("read");
        let spec = FakeRun::default();
        let path = write_run(&dir.join("run.h5"), &spec);
        let run = RunData::load(&path).unwrap();
        assert_eq!(run.label, "run.h5");
        assert_eq!(run.title, "reference (deployment)");
        // The uniform grid plus the three event times.
        assert_eq!(run.time.len(), (spec.t_end / spec.dt).round() as usize + 1 + spec.events.len());
        // Twelve state channels, the reaction force and the mount load in /timeseries, one in
        // /derived.
        assert_eq!(run.channels.len(), CHANNELS.len() + 3);
        let p = run.channel("p_gg").unwrap();
        assert_eq!((p.group, p.series.units.as_str()), ("timeseries", "Pa"));
        assert_eq!(p.series.values.len(), run.time.len());
        let k = run.time.iter().position(|&t| t == 0.003).unwrap();
        assert_eq!(p.series.values[k], curve("p_gg", 0.003));
        assert_eq!(run.channel("/derived/force_gas").unwrap().group, "derived");
        assert_eq!(run.channel("derived/force_gas"), run.channel("force_gas"));
        assert!(run.channel("timeseries/force_gas").is_none(), "a channel is found in its own group only");
        assert!(run.channel("time").is_none() && run.channel("p_nope").is_none());
        let names: Vec<&str> = run.events.iter().map(|e| e.0.as_str()).collect();
        assert_eq!(names, ["E1 burst disk", "E2 pin break", "E3 piston exit"]);
        assert_eq!(run.event_time("E2"), Some(0.004));
        assert_eq!(run.event_time("E4"), None);
        assert_eq!(run.parameters.len(), 6);
        assert_eq!(run.parameter("mortar.shear_pins.F_pin"), Some(1250.0));
        assert_eq!(run.parameter("mortar.absent"), None);
        let d = run.parameters.iter().find(|p| p.path == "mortar.tube.D_bore").unwrap();
        assert_eq!((d.unit.as_str(), d.source.as_str()), ("m", "thesis"));
        assert_eq!(d.description, "description of mortar.tube.D_bore <&>");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn only_the_time_axis_is_required_and_bad_shapes_are_named() {
        let dir = tmp_dir("read-bare");
        let bare = dir.join("bare.h5");
        {
            let mut w = ArchiveWriter::create(&bare).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 1.0], "s", "t").unwrap();
            w.write_str_1d("/timeseries/label", &["a", "b"], "-", "text is skipped").unwrap();
            w.finish().unwrap();
        }
        let run = RunData::load(&bare).unwrap();
        assert_eq!(run.time, [0.0, 1.0]);
        assert!(run.channels.is_empty() && run.events.is_empty() && run.parameters.is_empty());
        assert_eq!(run.title, "");

        let short = dir.join("short.h5");
        {
            let mut w = ArchiveWriter::create(&short).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 1.0, 2.0], "s", "t").unwrap();
            w.write_f64_1d("/derived/heat_gg", &[0.0, 1.0], "W", "too short").unwrap();
            w.finish().unwrap();
        }
        let e = RunData::load(&short).unwrap_err();
        assert!(matches!(e, ReadError::Archive(ArchiveError::Shape { expected: 3, found: 2, .. })), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("short.h5") && msg.contains("/derived/heat_gg"), "{msg}");

        let e = RunData::load(dir.join("absent.h5")).unwrap_err();
        assert!(e.to_string().contains("absent.h5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn event_codes() {
        assert_eq!(event_code("E1 burst disk"), "E1");
        assert_eq!(event_code("E12"), "E12");
        assert_eq!(event_code("web burnthrough"), "");
        assert_eq!(event_code("Early start"), "");
        assert_eq!(event_code(""), "");
    }
}
