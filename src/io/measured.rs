//! Measured test data: the CSV exchange format.
//!
//! ```text
//! # test: deployment
//! # temperature_c: 21
//! # note: free text, may repeat
//! time_s,p_gg_pa,p_pl_pa,force_n
//! 0.0000,101325,101325,3.1
//! 0.0001,,101400,
//! ```
//!
//! - Comment lines `# key: value` come first. Known keys are checked (`test`,
//!   `temperature_c`, `assembly_temperature_c`, `initiators`, `propellant_g`, `tank_cm3`);
//!   other keys are kept in [`MeasuredRun::meta`] unchecked. `note` may repeat: the lines are
//!   joined with `\n`. A comment that is not `key: value` is free text and joins `note`.
//! - Then one header row (column 1 is `time_s`, the others any subset of [`CHANNELS`] in any
//!   order), then one row per sample. A blank cell means "not sampled in this row"; each
//!   [`Channel`] keeps only its sampled rows.
//! - Time must not decrease. Equal time stamps in successive rows are allowed, because
//!   merged multi-rate acquisitions write one row per recorder; but one channel may not have
//!   two samples at the same time (its value there would be ambiguous).
//! - Blank lines are allowed before the header and at the end; CRLF line ends and a UTF-8
//!   byte-order mark (spreadsheet exports) are accepted.
//! - Nothing is filtered or shifted: noise and the trigger offset reach the caller as
//!   measured.
//!
//! Every error names the file, the 1-based line and the column.

use std::collections::BTreeMap;
use std::fmt;
use std::io::Write;
use std::path::Path;

use crate::config::TestKind;

/// Name of the first, mandatory column.
pub const TIME_COLUMN: &str = "time_s";

/// What a channel measures; decides its unit sanity check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    Pressure,
    Force,
    Velocity,
    Displacement,
    Temperature,
}

/// A column the format knows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelInfo {
    pub name: &'static str,
    pub unit: &'static str,
    pub quantity: Quantity,
    pub description: &'static str,
    /// The run-archive channel (in `/timeseries`) that the column measures, for
    /// comparisons and figures of a run with measured data.
    pub archive_channel: &'static str,
    /// Plausible range of the channel's peak |value| in its SI unit; outside it the data
    /// are almost certainly in another unit. Peak rather than every value, because real
    /// data start with noise around zero.
    pub peak_range: (f64, f64),
}

/// All channel columns, in the order [`MeasuredRun::write_csv`] prefers.
pub const CHANNELS: [ChannelInfo; 8] = [
    ChannelInfo {
        name: "p_gg_pa",
        unit: "Pa",
        quantity: Quantity::Pressure,
        description: "gas-generator pressure",
        archive_channel: "p_gg",
        peak_range: (1e4, 2e9),
    },
    ChannelInfo {
        name: "p_pl_pa",
        unit: "Pa",
        quantity: Quantity::Pressure,
        description: "plenum pressure (tank pressure in a closed-bomb test)",
        archive_channel: "p_pl",
        peak_range: (1e4, 2e9),
    },
    ChannelInfo {
        name: "force_n",
        unit: "N",
        quantity: Quantity::Force,
        description: "reaction load on the mortar mount (load cell, tared at rest)",
        // The load cell is tared with the device at rest on it: it reads the mount load less
        // the weight at rest (docs/model.md §9 "Tared mount load").
        archive_channel: "mount_load",
        peak_range: (100.0, 1e8),
    },
    ChannelInfo {
        name: "v_pack_m_s",
        unit: "m/s",
        quantity: Quantity::Velocity,
        description: "parachute-pack velocity (high-speed video)",
        archive_channel: "v_pack",
        peak_range: (0.1, 1e3),
    },
    ChannelInfo {
        name: "x_pack_m",
        unit: "m",
        quantity: Quantity::Displacement,
        description: "parachute-pack displacement",
        archive_channel: "x_pack",
        peak_range: (0.0, 100.0),
    },
    ChannelInfo {
        name: "x_piston_m",
        unit: "m",
        quantity: Quantity::Displacement,
        description: "piston displacement",
        archive_channel: "x_piston",
        peak_range: (0.0, 10.0),
    },
    ChannelInfo {
        name: "t_gg_k",
        unit: "K",
        quantity: Quantity::Temperature,
        description: "gas-generator gas temperature",
        archive_channel: "t_gg",
        peak_range: (100.0, 6000.0),
    },
    ChannelInfo {
        name: "t_pl_k",
        unit: "K",
        quantity: Quantity::Temperature,
        description: "plenum gas temperature",
        archive_channel: "t_pl",
        peak_range: (100.0, 6000.0),
    },
];

/// Looks up a channel column by name.
pub fn channel_info(name: &str) -> Option<&'static ChannelInfo> {
    CHANNELS.iter().find(|c| c.name == name)
}

/// The archive channel a measured column measures (`p_gg_pa` -> `p_gg`).
pub fn archive_channel_for(measured_name: &str) -> Option<&'static str> {
    channel_info(measured_name).map(|c| c.archive_channel)
}

/// The measured column that measures an archive channel (`mount_load` -> `force_n`).
pub fn measured_channel_for(archive_name: &str) -> Option<&'static str> {
    CHANNELS.iter().find(|c| c.archive_channel == archive_name).map(|c| c.name)
}

/// Lowest plausible gas temperature in K: anything below is far colder than any test
/// condition and looks like °C.
const MIN_TEMPERATURE_K: f64 = 100.0;

/// One measured channel; only the rows in which it was sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: String,
    pub unit: String,
    pub times_s: Vec<f64>,
    pub values: Vec<f64>,
}

/// A measured test run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeasuredRun {
    /// Where the data came from (file path or a name given to [`MeasuredRun::parse`]); used
    /// in error messages. Not the `# source:` comment, which is in `meta["source"]`.
    pub source: String,
    pub meta: BTreeMap<String, String>,
    pub channels: Vec<Channel>,
}

/// What went wrong; see [`MeasuredError`] for where.
#[derive(Debug)]
pub enum ErrorKind {
    Io(std::io::Error),
    /// No header row at all.
    NoHeader,
    /// The first header cell is not `time_s`.
    MissingTime {
        found: String,
    },
    UnknownColumn {
        name: String,
    },
    DuplicateColumn {
        first_column: usize,
    },
    /// Only `time_s`.
    NoChannels,
    /// Header but no sample rows.
    NoRows,
    FieldCount {
        expected: usize,
        found: usize,
    },
    NonNumeric {
        text: String,
    },
    NonFinite {
        text: String,
    },
    /// `time_s` is blank in a row.
    MissingTimeValue,
    TimeBackwards {
        previous: f64,
        previous_line: usize,
        now: f64,
    },
    /// A row repeats the previous row's time and samples a channel that row sampled too.
    DuplicateSample {
        time: f64,
        previous_line: usize,
        channel: String,
    },
    CommentAfterHeader,
    BlankLineInData,
    /// A known `# key:` whose value is not valid.
    BadMeta {
        key: String,
        value: String,
        expected: String,
    },
    /// A `# key:` one slip away from a checked key (`temprature_c`): read as free text, the
    /// test's conditions would quietly be the device file's.
    MisspelledMeta {
        key: String,
        suggestion: String,
    },
    /// A known `# key:` given twice with different meanings possible.
    DuplicateMeta {
        key: String,
        first_line: usize,
    },
    /// The channel's magnitude says it is in another unit.
    Unit {
        value: f64,
        message: String,
    },
    /// A header cell that names no column, with the plain reason (trailing comma, upper
    /// case, a typo and its did-you-mean, an empty name, a unit that is not known).
    BadHeader {
        message: String,
    },
    /// `--columns` names a column the header does not have, or cannot be read.
    ColumnMap {
        message: String,
    },
    /// The file disagrees with the device it is held against (`workflows::measured_checks`).
    Device {
        message: String,
    },
}

/// An error reading measured data: file, line (1-based), column, and what.
#[derive(Debug)]
pub struct MeasuredError {
    pub file: String,
    pub line: Option<usize>,
    pub column: Option<String>,
    /// Boxed to keep `Result`s small on the happy path.
    pub kind: Box<ErrorKind>,
}

impl fmt::Display for MeasuredError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(col) = &self.column {
            write!(f, ": column `{col}`")?;
        }
        f.write_str(": ")?;
        match &*self.kind {
            ErrorKind::Io(e) if e.kind() == std::io::ErrorKind::NotFound => f.write_str("no such file"),
            ErrorKind::Io(e) => write!(f, "cannot read: {e}"),
            ErrorKind::NoHeader => write!(f, "no header row (expected `{TIME_COLUMN},...`)"),
            ErrorKind::MissingTime { found } => {
                let hint =
                    if found.contains(';') || found.contains('\t') { " (the delimiter must be a comma)" } else { "" };
                let map = if hint.is_empty() {
                    format!("; a stand's own names are mapped with --columns, e.g. --columns {TIME_COLUMN}={found}")
                } else {
                    String::new()
                };
                write!(f, "first column must be `{TIME_COLUMN}`, found `{found}`{hint}{map}")
            }
            ErrorKind::UnknownColumn { name } => {
                write!(
                    f,
                    "unknown column `{name}`; allowed: {}; a stand's own name is mapped with --columns, e.g. --columns p_gg_pa={name}",
                    CHANNELS.map(|c| c.name).join(", ")
                )
            }
            ErrorKind::DuplicateColumn { first_column } => {
                write!(f, "duplicate column (first given as column {first_column})")
            }
            ErrorKind::NoChannels => write!(f, "header has no channel besides `{TIME_COLUMN}`"),
            ErrorKind::NoRows => write!(f, "no sample rows after the header"),
            ErrorKind::FieldCount { expected, found } => {
                write!(f, "row has {found} fields, the header has {expected} (blank cells still need their commas)")
            }
            ErrorKind::NonNumeric { text } => write!(f, "not a number: `{text}`"),
            ErrorKind::NonFinite { text } => write!(f, "not a finite number: `{text}`"),
            ErrorKind::MissingTimeValue => write!(f, "`{TIME_COLUMN}` is blank"),
            ErrorKind::TimeBackwards { previous, previous_line, now } => {
                write!(f, "time goes backwards: {now} s after {previous} s at line {previous_line}")
            }
            ErrorKind::DuplicateSample { time, previous_line, channel } => write!(
                f,
                "time {time} s repeats line {previous_line}, and both rows sample `{channel}` (rows may share a \
                 time only when they sample different channels)"
            ),
            ErrorKind::CommentAfterHeader => {
                write!(f, "comment lines must come before the header row")
            }
            ErrorKind::BlankLineInData => {
                write!(f, "blank line between sample rows (allowed only at the end)")
            }
            ErrorKind::BadMeta { key, value, expected } => write!(f, "`# {key}: {value}`: expected {expected}"),
            ErrorKind::MisspelledMeta { key, suggestion } => write!(
                f,
                "`# {key}:` is not a key of the format; did you mean `{suggestion}`? (as written it would be free text, and the test's condition would not be used)"
            ),
            ErrorKind::DuplicateMeta { key, first_line } => {
                write!(f, "`# {key}:` given twice (first at line {first_line})")
            }
            ErrorKind::Unit { message, .. } => f.write_str(message),
            ErrorKind::BadHeader { message } | ErrorKind::ColumnMap { message } | ErrorKind::Device { message } => {
                f.write_str(message)
            }
        }
    }
}

impl std::error::Error for MeasuredError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &*self.kind {
            ErrorKind::Io(e) => Some(e),
            _ => None,
        }
    }
}

pub type Result<T> = std::result::Result<T, MeasuredError>;

/// Checks the value of a known `# key:` as the reader does (`Err` says what was expected);
/// unknown keys pass unchecked. For writers of the format, e.g. `pdd synth`.
pub fn check_meta_value(key: &str, value: &str) -> std::result::Result<(), String> {
    check_meta(key, value)
}

/// Checks a known meta key's value; unknown keys pass unchecked.
fn check_meta(key: &str, value: &str) -> std::result::Result<(), String> {
    let number = || -> std::result::Result<f64, String> {
        value.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| "a number".to_string())
    };
    match key {
        "test" => TestKind::from_name(value)
            .map(|_| ())
            .ok_or_else(|| format!("one of {}", TestKind::ALL.map(|k| k.name()).join(", "))),
        "temperature_c" | "assembly_temperature_c" => {
            let v = number()?;
            if (200.0..400.0).contains(&v) {
                Err(format!("°C; {v} looks like K"))
            } else if !(-100.0..=200.0).contains(&v) {
                Err("a temperature in °C between -100 and 200".into())
            } else {
                Ok(())
            }
        }
        "initiators" => value.parse::<u32>().map(|_| ()).map_err(|_| "a whole number of initiators".into()),
        "propellant_g" | "tank_cm3" => {
            let v = number()?;
            if v > 0.0 {
                Ok(())
            } else {
                Err("a positive number".into())
            }
        }
        _ => Ok(()),
    }
}

/// The keys whose values are checked and used (the test's conditions).
const CHECKED_META_KEYS: [&str; 6] =
    ["test", "temperature_c", "assembly_temperature_c", "initiators", "propellant_g", "tank_cm3"];

/// The checked key a free-text key is a slip of: another case, or at most two edits from one
/// of the long keys (8 characters or more, so that short free-text keys such as `note` or
/// `tester` are never taken for `test`).
fn misspelled_checked_key(key: &str) -> Option<String> {
    if CHECKED_META_KEYS.contains(&key) {
        return None;
    }
    if let Some(k) = CHECKED_META_KEYS.iter().find(|k| k.eq_ignore_ascii_case(key)) {
        return Some(k.to_string());
    }
    let lower = key.to_ascii_lowercase();
    CHECKED_META_KEYS
        .iter()
        .filter(|k| k.len() >= 8)
        .map(|k| (crate::config::edit_distance(&lower, k), *k))
        .filter(|(d, _)| *d <= 2)
        .min()
        .map(|(_, k)| k.to_string())
}

/// Keys whose lines are joined rather than refused when repeated.
fn is_multiline_key(key: &str) -> bool {
    !matches!(key, "test" | "temperature_c" | "assembly_temperature_c" | "initiators" | "propellant_g" | "tank_cm3")
}

fn is_key(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

struct Parser<'a> {
    file: &'a str,
}

impl Parser<'_> {
    fn err(&self, line: usize, column: Option<&str>, kind: ErrorKind) -> MeasuredError {
        MeasuredError {
            file: self.file.to_string(),
            line: Some(line),
            column: column.map(str::to_string),
            kind: Box::new(kind),
        }
    }
}

/// Per channel while parsing: sample lines kept for errors found after the last row.
struct Pending {
    info: &'static ChannelInfo,
    times: Vec<f64>,
    values: Vec<f64>,
    lines: Vec<usize>,
}

impl MeasuredRun {
    /// Parses CSV `text`; `source_name` names it in errors (usually the file path).
    pub fn parse(text: &str, source_name: &str) -> Result<Self> {
        let (run, lines, _) = Self::parse_raw(text, source_name, &ReadOptions::default())?;
        check_units(&run, &lines)?;
        Ok(run)
    }

    /// Parses CSV `text` with a column map and header units (converted to SI); returns the
    /// run and one line per conversion or mapping applied, for the user to see.
    pub fn parse_with(text: &str, source_name: &str, options: &ReadOptions) -> Result<(Self, Vec<String>)> {
        let (run, lines, notes) = Self::parse_raw(text, source_name, options)?;
        check_units(&run, &lines)?;
        Ok((run, notes))
    }

    /// The parse without the unit plausibility check; also the lines of each channel's
    /// samples, for [`check_units`] to point at.
    pub fn parse_raw(
        text: &str,
        source_name: &str,
        options: &ReadOptions,
    ) -> Result<(Self, Vec<Vec<usize>>, Vec<String>)> {
        let p = Parser { file: source_name };
        let mut notes = Vec::new();
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut meta: BTreeMap<String, String> = BTreeMap::new();
        let mut meta_line: BTreeMap<String, usize> = BTreeMap::new();
        let mut lines =
            text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l)).enumerate().map(|(i, l)| (i + 1, l));

        // Comments and the header.
        let (header_line, header) = loop {
            let Some((n, line)) = lines.next() else {
                return Err(MeasuredError {
                    file: source_name.to_string(),
                    line: None,
                    column: None,
                    kind: Box::new(ErrorKind::NoHeader),
                });
            };
            let trimmed = line.trim();
            if trimmed.is_empty() {
                continue;
            }
            let Some(comment) = trimmed.strip_prefix('#') else {
                break (n, line);
            };
            let comment = comment.trim();
            let (key, value) = match comment.split_once(':') {
                Some((k, v)) if is_key(k.trim()) => (k.trim(), v.trim()),
                _ if comment.is_empty() => continue,
                _ => ("note", comment),
            };
            if let Some(suggestion) = misspelled_checked_key(key) {
                return Err(p.err(n, None, ErrorKind::MisspelledMeta { key: key.into(), suggestion }));
            }
            if let Err(expected) = check_meta(key, value) {
                return Err(p.err(n, None, ErrorKind::BadMeta { key: key.into(), value: value.into(), expected }));
            }
            match meta.get_mut(key) {
                Some(old) if is_multiline_key(key) => {
                    old.push('\n');
                    old.push_str(value);
                }
                Some(_) => {
                    return Err(p.err(
                        n,
                        None,
                        ErrorKind::DuplicateMeta { key: key.into(), first_line: meta_line[key] },
                    ))
                }
                None => {
                    meta.insert(key.into(), value.into());
                    meta_line.insert(key.into(), n);
                }
            }
        };

        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let layout = resolve_header(&p, header_line, &names, options, &mut notes)?;
        let mut pending: Vec<Pending> = layout
            .channels
            .iter()
            .map(|c| Pending { info: c.info, times: Vec::new(), values: Vec::new(), lines: Vec::new() })
            .collect();
        if pending.is_empty() {
            return Err(p.err(header_line, None, ErrorKind::NoChannels));
        }

        // Sample rows.
        let mut rows = 0usize;
        let mut last_time: Option<(f64, usize)> = None;
        let mut blank_at: Option<usize> = None;
        let parse_num = |n: usize, col: &str, cell: &str| -> Result<f64> {
            let v: f64 = cell.parse().map_err(|_| p.err(n, Some(col), ErrorKind::NonNumeric { text: cell.into() }))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(p.err(n, Some(col), ErrorKind::NonFinite { text: cell.into() }))
            }
        };
        for (n, line) in lines {
            if line.trim().is_empty() {
                blank_at.get_or_insert(n);
                continue;
            }
            if let Some(b) = blank_at {
                return Err(p.err(b, None, ErrorKind::BlankLineInData));
            }
            if line.trim_start().starts_with('#') {
                return Err(p.err(n, None, ErrorKind::CommentAfterHeader));
            }
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(p.err(n, None, ErrorKind::FieldCount { expected: names.len(), found: cells.len() }));
            }
            let time_cell = cells[layout.time.cell];
            if time_cell.is_empty() {
                return Err(p.err(n, Some(TIME_COLUMN), ErrorKind::MissingTimeValue));
            }
            let t = layout.time.to_si(parse_num(n, TIME_COLUMN, time_cell)?);
            if let Some((prev, prev_line)) = last_time {
                if t < prev {
                    return Err(p.err(
                        n,
                        Some(TIME_COLUMN),
                        ErrorKind::TimeBackwards { previous: prev, previous_line: prev_line, now: t },
                    ));
                }
            }
            last_time = Some((t, n));
            rows += 1;
            for (ch, col) in pending.iter_mut().zip(&layout.channels) {
                let cell = cells[col.unit.cell];
                if cell.is_empty() {
                    continue;
                }
                let v = col.unit.to_si(parse_num(n, ch.info.name, cell)?);
                if ch.times.last() == Some(&t) {
                    // The repeated time is the mistake (a duplicated row), not the value.
                    return Err(p.err(
                        n,
                        Some(TIME_COLUMN),
                        ErrorKind::DuplicateSample {
                            time: t,
                            previous_line: *ch.lines.last().unwrap_or(&0),
                            channel: ch.info.name.to_string(),
                        },
                    ));
                }
                ch.times.push(t);
                ch.values.push(v);
                ch.lines.push(n);
            }
        }
        if rows == 0 {
            return Err(p.err(header_line, None, ErrorKind::NoRows));
        }

        let lines = pending.iter().map(|c| c.lines.clone()).collect();
        let run = MeasuredRun {
            source: source_name.to_string(),
            meta,
            channels: pending
                .into_iter()
                .map(|c| Channel {
                    name: c.info.name.to_string(),
                    unit: c.info.unit.to_string(),
                    times_s: c.times,
                    values: c.values,
                })
                .collect(),
        };
        Ok((run, lines, notes))
    }

    /// Reads and parses a CSV file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let (text, name) = read_text(path.as_ref())?;
        Self::parse(&text, &name)
    }

    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }

    fn meta_f64(&self, key: &str) -> Option<f64> {
        self.meta.get(key).and_then(|v| v.parse().ok())
    }

    /// `# test:`; `None` if absent (or invalid, which [`parse`](Self::parse) refuses).
    pub fn test_kind(&self) -> Option<TestKind> {
        self.meta.get("test").and_then(|v| TestKind::from_name(v))
    }

    /// Propellant / ground test temperature, °C.
    pub fn temperature_c(&self) -> Option<f64> {
        self.meta_f64("temperature_c")
    }

    /// Assembly temperature, °C.
    pub fn assembly_temperature_c(&self) -> Option<f64> {
        self.meta_f64("assembly_temperature_c")
    }

    pub fn initiators(&self) -> Option<u32> {
        self.meta.get("initiators").and_then(|v| v.parse().ok())
    }

    pub fn propellant_g(&self) -> Option<f64> {
        self.meta_f64("propellant_g")
    }

    pub fn tank_cm3(&self) -> Option<f64> {
        self.meta_f64("tank_cm3")
    }

    /// The `# note:` text (lines joined with `\n`).
    pub fn note(&self) -> Option<&str> {
        self.meta.get("note").map(String::as_str)
    }

    /// Writes the run in the exchange format; [`parse`](Self::parse) reads it back to the
    /// same values (floats are written in shortest round-trip form).
    ///
    /// Refuses (with `InvalidInput`) a run that could not be read back: unknown or duplicate
    /// channel names, mismatched lengths, times not strictly increasing within a channel, or
    /// non-finite numbers.
    pub fn write_csv<W: Write>(&self, mut out: W) -> std::io::Result<()> {
        self.check_writable()?;
        for (key, value) in &self.meta {
            for line in value.split('\n') {
                writeln!(out, "# {key}: {}", line.trim())?;
            }
        }
        write!(out, "{TIME_COLUMN}")?;
        for ch in &self.channels {
            write!(out, ",{}", ch.name)?;
        }
        writeln!(out)?;
        let mut times: Vec<f64> = self.channels.iter().flat_map(|c| c.times_s.iter().copied()).collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        let mut next = vec![0usize; self.channels.len()];
        let mut row = String::new();
        for t in times {
            row.clear();
            row.push_str(&format_f64(t));
            for (ch, i) in self.channels.iter().zip(next.iter_mut()) {
                row.push(',');
                if ch.times_s.get(*i) == Some(&t) {
                    row.push_str(&format_f64(ch.values[*i]));
                    *i += 1;
                }
            }
            writeln!(out, "{row}")?;
        }
        out.flush()
    }

    /// The CSV text of [`write_csv`](Self::write_csv).
    pub fn to_csv(&self) -> std::io::Result<String> {
        let mut buf = Vec::new();
        self.write_csv(&mut buf)?;
        String::from_utf8(buf).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
    }

    fn check_writable(&self) -> std::io::Result<()> {
        let bad =
            |msg: String| Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{}: {msg}", self.source)));
        for (key, value) in &self.meta {
            if !is_key(key) {
                return bad(format!("meta key {key:?} is not [A-Za-z0-9_]+"));
            }
            if let Err(expected) = check_meta(key, value) {
                return bad(format!("meta `{key}: {value}`: expected {expected}"));
            }
        }
        for (i, ch) in self.channels.iter().enumerate() {
            if channel_info(&ch.name).is_none() {
                return bad(format!("unknown channel `{}`", ch.name));
            }
            if self.channels[..i].iter().any(|c| c.name == ch.name) {
                return bad(format!("duplicate channel `{}`", ch.name));
            }
            if ch.times_s.len() != ch.values.len() {
                return bad(format!(
                    "channel `{}` has {} times but {} values",
                    ch.name,
                    ch.times_s.len(),
                    ch.values.len()
                ));
            }
            if ch.times_s.iter().chain(&ch.values).any(|v| !v.is_finite()) {
                return bad(format!("channel `{}` has non-finite numbers", ch.name));
            }
            if ch.times_s.windows(2).any(|w| w[1] <= w[0]) {
                return bad(format!("channel `{}` times are not strictly increasing", ch.name));
            }
        }
        Ok(())
    }
}

/// A file's text and the name errors give it.
pub fn read_text(path: &Path) -> Result<(String, String)> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| MeasuredError {
        file: name.clone(),
        line: None,
        column: None,
        kind: Box::new(ErrorKind::Io(e)),
    })?;
    Ok((text, name))
}

/// How a file whose names or units are not the format's own is read: the column map of
/// `--columns` and the mending of `--fix-units`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadOptions {
    /// (format column, the file's header name), e.g. (`p_gg_pa`, `PT-101[psi]`); a unit in
    /// brackets or parentheses after the file's name says what the column is in.
    pub columns: Vec<(String, String)>,
    /// Apply the unit fix that the checks against the device find certain, and say so,
    /// instead of refusing (`workflows::measured_checks`).
    pub fix_units: bool,
}

impl ReadOptions {
    /// From `--columns` entries (`FORMAT=FILE`, comma-separated) and `--fix-units`.
    pub fn from_args(columns: &[String], fix_units: bool) -> std::result::Result<Self, String> {
        let mut map: Vec<(String, String)> = Vec::new();
        for entry in columns.iter().flat_map(|c| c.split(',')).map(str::trim).filter(|e| !e.is_empty()) {
            let Some((target, source)) = entry.split_once('=') else {
                return Err(format!(
                    "--columns {entry}: expected FORMAT=FILE, e.g. --columns time_s=Time,p_gg_pa=PT-101[psi]"
                ));
            };
            let (target, source) = (target.trim(), source.trim());
            if target != TIME_COLUMN && channel_info(target).is_none() {
                let names = std::iter::once(TIME_COLUMN).chain(CHANNELS.iter().map(|c| c.name));
                let hint = crate::config::suggest(target, names.clone())
                    .map(|s| format!(" (did you mean `{s}`?)"))
                    .unwrap_or_default();
                return Err(format!(
                    "--columns {entry}: `{target}` is not a column of the format{hint}; the columns are {}",
                    names.collect::<Vec<_>>().join(", ")
                ));
            }
            if source.is_empty() {
                return Err(format!("--columns {entry}: the file's column name after `=` is empty"));
            }
            if let Some((t, _)) = map.iter().find(|(t, _)| t == target) {
                return Err(format!("--columns {entry}: `{t}` is mapped twice"));
            }
            map.push((target.to_string(), source.to_string()));
        }
        Ok(Self { columns: map, fix_units })
    }
}

/// One column's unit as read: SI = value * factor + offset.
#[derive(Debug, Clone, Copy)]
struct CellUnit {
    cell: usize,
    factor: f64,
    offset: f64,
}

impl CellUnit {
    fn to_si(self, v: f64) -> f64 {
        v * self.factor + self.offset
    }
}

struct ColumnLayout {
    info: &'static ChannelInfo,
    unit: CellUnit,
}

struct Layout {
    time: CellUnit,
    channels: Vec<ColumnLayout>,
}

/// Units a data-acquisition export may give in its header, per quantity: (name, factor,
/// offset) with SI = value * factor + offset.
fn units_of(quantity: Option<Quantity>) -> &'static [(&'static str, f64, f64)] {
    match quantity {
        None => &[("s", 1.0, 0.0), ("ms", 1e-3, 0.0), ("us", 1e-6, 0.0), ("µs", 1e-6, 0.0)],
        Some(Quantity::Pressure) => &[
            ("Pa", 1.0, 0.0),
            ("kPa", 1e3, 0.0),
            ("MPa", 1e6, 0.0),
            ("bar", 1e5, 0.0),
            ("mbar", 100.0, 0.0),
            ("psi", PSI_PA, 0.0),
        ],
        Some(Quantity::Force) => &[("N", 1.0, 0.0), ("kN", 1e3, 0.0), ("lbf", 4.448_221_615_260_5, 0.0)],
        Some(Quantity::Velocity) => &[("m/s", 1.0, 0.0), ("mm/s", 1e-3, 0.0), ("ft/s", 0.3048, 0.0)],
        Some(Quantity::Displacement) => &[("m", 1.0, 0.0), ("mm", 1e-3, 0.0), ("cm", 1e-2, 0.0), ("in", 0.0254, 0.0)],
        Some(Quantity::Temperature) => &[("K", 1.0, 0.0), ("degC", 1.0, 273.15), ("°C", 1.0, 273.15), ("C", 1.0, 273.15)],
    }
}

/// Pa per psi (lbf/in2, exact from the inch and the pound-force).
pub const PSI_PA: f64 = 6_894.757_293_168_361;

/// `p_gg [psi]` -> (`p_gg`, Some(`psi`)); also `p_gg(psi)`, `p_gg (psi)`.
fn split_unit(cell: &str) -> (&str, Option<&str>) {
    for (open, close) in [('[', ']'), ('(', ')')] {
        if let Some(inner) = cell.strip_suffix(close) {
            if let Some(i) = inner.rfind(open) {
                return (inner[..i].trim(), Some(inner[i + 1..].trim()));
            }
        }
    }
    (cell, None)
}

/// A column name with its unit suffix or without (`p_gg_pa`, `p_gg`, `force`); `time`
/// and `time_s` for the time column (`None`).
fn column_by_name(name: &str) -> Option<Option<&'static ChannelInfo>> {
    if name == TIME_COLUMN || name == "time" {
        return Some(None);
    }
    let short = |c: &str| -> String {
        ["_m_s", "_pa", "_n", "_m", "_k"].iter().find_map(|s| c.strip_suffix(s)).unwrap_or(c).to_string()
    };
    CHANNELS.iter().find(|c| c.name == name || short(c.name) == name).map(Some)
}

/// Reads the header: which cell holds the time and which each channel, in what unit.
fn resolve_header(p: &Parser<'_>, line: usize, names: &[&str], options: &ReadOptions, notes: &mut Vec<String>) -> Result<Layout> {
    let bad = |column: Option<&str>, message: String| p.err(line, column, ErrorKind::BadHeader { message });
    // Cells the column map claims, with their format column and the unit the map gives.
    let mut mapped: Vec<Option<(&str, Option<&str>)>> = vec![None; names.len()];
    for (target, source) in &options.columns {
        let (sname, sunit) = split_unit(source);
        let Some(i) = names.iter().position(|n| n == source).or_else(|| names.iter().position(|n| split_unit(n).0 == sname))
        else {
            let message = format!(
                "--columns {target}={source}: the header has no column `{sname}` (its columns: {})",
                names.join(", ")
            );
            return Err(p.err(line, None, ErrorKind::ColumnMap { message }));
        };
        if mapped[i].is_some() {
            let message = format!("--columns maps column `{}` twice", names[i]);
            return Err(p.err(line, None, ErrorKind::ColumnMap { message }));
        }
        let (_, hunit) = split_unit(names[i]);
        let unit = match (sunit, hunit) {
            (Some(a), Some(b)) if a != b && names[i] != source => {
                let message =
                    format!("--columns {target}={source}: the header gives column `{}` in `{b}`, the map in `{a}`", names[i]);
                return Err(p.err(line, None, ErrorKind::ColumnMap { message }));
            }
            (a, b) => a.or(b),
        };
        mapped[i] = Some((target.as_str(), unit));
    }

    let mut time: Option<(usize, CellUnit)> = None;
    let mut channels: Vec<ColumnLayout> = Vec::new();
    let mut seen: Vec<(&str, usize)> = Vec::new();
    for (i, cell) in names.iter().enumerate() {
        let (format_name, unit, info) = if let Some((target, unit)) = mapped[i] {
            let info = column_by_name(target).unwrap_or(None);
            (target, unit, info)
        } else {
            if cell.is_empty() {
                let message = if i + 1 == names.len() && i > 0 {
                    format!("the header ends with a comma: column {} has no name (remove the trailing comma)", i + 1)
                } else {
                    format!("column {} of the header has no name", i + 1)
                };
                return Err(bad(None, message));
            }
            let (name, unit) = split_unit(cell);
            let Some(info) = column_by_name(name).filter(|_| unit.is_some() || channel_info(name).is_some() || name == TIME_COLUMN) else {
                if i == 0 && unit.is_none() {
                    return Err(p.err(line, Some(cell), ErrorKind::MissingTime { found: (*cell).into() }));
                }
                let lower = name.to_lowercase();
                if lower != name && column_by_name(&lower).is_some() {
                    return Err(bad(Some(cell), format!("column names are lower case: `{name}` is `{lower}`")));
                }
                if unit.is_none() {
                    if let Some(s) = crate::config::suggest(name, CHANNELS.iter().map(|c| c.name)) {
                        return Err(bad(
                            Some(cell),
                            format!(
                                "unknown column `{name}` (did you mean `{s}`?); allowed: {}",
                                CHANNELS.map(|c| c.name).join(", ")
                            ),
                        ));
                    }
                    return Err(p.err(line, Some(cell), ErrorKind::UnknownColumn { name: (*cell).into() }));
                }
                return Err(bad(
                    Some(cell),
                    format!(
                        "unknown column `{name}`; allowed: {} (or their short names p_gg, p_pl, force, ... with a unit, `p_gg [psi]`), or name it with --columns p_gg_pa={cell}",
                        CHANNELS.map(|c| c.name).join(", ")
                    ),
                ));
            };
            (info.map_or(TIME_COLUMN, |c| c.name), unit, info)
        };
        if let Some((_, first)) = seen.iter().find(|(n, _)| *n == format_name) {
            return Err(p.err(line, Some(cell), ErrorKind::DuplicateColumn { first_column: first + 1 }));
        }
        seen.push((format_name, i));
        let quantity = info.map(|c| c.quantity);
        let si = info.map_or("s", |c| c.unit);
        let (factor, offset) = match unit {
            None => (1.0, 0.0),
            Some(u) => {
                let table = units_of(quantity);
                let Some(&(_, f, o)) = table.iter().find(|(n, _, _)| *n == u) else {
                    let known: Vec<&str> = table.iter().map(|(n, _, _)| *n).collect();
                    return Err(bad(
                        Some(cell),
                        format!("unit `{u}` of column `{cell}` is not known; for {format_name} use one of {}", known.join(", ")),
                    ));
                };
                if u != si || *cell != format_name {
                    let conversion = if u == si { String::new() } else { format!(" in {u}, converted to {si}") };
                    notes.push(format!("{}: column `{cell}` read as {format_name}{conversion}", p.file));
                }
                (f, o)
            }
        };
        if mapped[i].is_some() && unit.is_none() && *cell != format_name {
            notes.push(format!("{}: column `{cell}` read as {format_name} ({si})", p.file));
        }
        let cu = CellUnit { cell: i, factor, offset };
        match info {
            None => time = Some((i, cu)),
            Some(info) => channels.push(ColumnLayout { info, unit: cu }),
        }
    }
    let Some((_, time)) = time else {
        return Err(p.err(line, Some(names[0]), ErrorKind::MissingTime { found: names[0].into() }));
    };
    if time.cell != 0 && !options.columns.iter().any(|(t, _)| t == TIME_COLUMN) {
        return Err(p.err(line, Some(names[0]), ErrorKind::MissingTime { found: names[0].into() }));
    }
    Ok(Layout { time, channels })
}

/// Parses CSV text; see [`MeasuredRun::parse`].
pub fn parse(text: &str, source_name: &str) -> Result<MeasuredRun> {
    MeasuredRun::parse(text, source_name)
}

/// Reads a CSV file; see [`MeasuredRun::read`].
pub fn read(path: impl AsRef<Path>) -> Result<MeasuredRun> {
    MeasuredRun::read(path)
}

/// Writes a run as CSV; see [`MeasuredRun::write_csv`].
pub fn write_csv<W: Write>(run: &MeasuredRun, out: W) -> std::io::Result<()> {
    run.write_csv(out)
}

/// Shortest text that parses back to the same `f64`; exponent form only where plain
/// decimals would be long (Rust's `Display` never uses an exponent).
fn format_f64(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The plausibility check of every channel's peak in its SI unit (the ranges of
/// [`CHANNELS`]); `lines[i]` are the file lines of channel `i`'s samples.
pub fn check_units(run: &MeasuredRun, lines: &[Vec<usize>]) -> Result<()> {
    let p = Parser { file: &run.source };
    for (ch, lines) in run.channels.iter().zip(lines) {
        let Some(info) = channel_info(&ch.name) else { continue };
        let pending = Pending { info, times: Vec::new(), values: ch.values.clone(), lines: lines.clone() };
        check_unit(&p, &pending)?;
    }
    Ok(())
}

fn check_unit(p: &Parser<'_>, ch: &Pending) -> Result<()> {
    let info = ch.info;
    let Some((i_peak, peak)) = ch.values.iter().map(|v| v.abs()).enumerate().max_by(|a, b| a.1.total_cmp(&b.1)) else {
        // A column that was never sampled: nothing to judge.
        return Ok(());
    };
    let (lo, hi) = info.peak_range;
    let err = |i: usize, value: f64, message: String| {
        Err(p.err(ch.lines[i], Some(info.name), ErrorKind::Unit { value, message }))
    };
    let peak_value = ch.values[i_peak];
    if info.quantity == Quantity::Temperature {
        let (i_min, min) = ch.values.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, 0.0));
        if min < MIN_TEMPERATURE_K {
            return err(i_min, min, format!("value {min} is below {MIN_TEMPERATURE_K} K: looks like °C, expected K"));
        }
    }
    if peak < lo {
        let guess = match info.quantity {
            Quantity::Pressure if peak < 1e3 => "looks like MPa, bar or psi, expected Pa",
            Quantity::Pressure => "looks like kPa or psi, expected Pa",
            Quantity::Force => "looks like kN, expected N",
            Quantity::Velocity => "implausibly slow for m/s (km/s?)",
            Quantity::Displacement | Quantity::Temperature => "implausibly small",
        };
        return err(
            i_peak,
            peak_value,
            format!("peak |value| {peak} {}: {guess} (plausible peak {lo:e} to {hi:e})", info.unit),
        );
    }
    if peak > hi {
        let guess = match info.quantity {
            Quantity::Velocity => "looks like mm/s, expected m/s",
            Quantity::Displacement => "looks like mm, expected m",
            Quantity::Force => "implausibly large, expected N",
            Quantity::Pressure => "implausibly large, expected Pa",
            Quantity::Temperature => "implausibly hot, expected K",
        };
        return err(
            i_peak,
            peak_value,
            format!("peak |value| {peak} {}: {guess} (plausible peak {lo:e} to {hi:e})", info.unit),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "\u{feff}# test: deployment\r\n\
        # temperature_c: -40\r\n\
        # initiators: 2\r\n\
        # propellant_g: 1.8\r\n\
        # source: lab X, shot 17\r\n\
        # note: first line\r\n\
        # rig: B3\r\n\
        # note: second line\r\n\
        \r\n\
        time_s, p_gg_pa ,force_n,x_piston_m\r\n\
        -0.002,101325,5,0\r\n\
        0.000,101325,,\r\n\
        0.000,,3,\r\n\
        0.001,2.5e7,12000,0.01\r\n\
        0.003,1.0e7,8000,\r\n\
        \r\n\
        \r\n";

    fn err(text: &str) -> MeasuredError {
        MeasuredRun::parse(text, "shot.csv").expect_err("must be rejected")
    }

    fn assert_at(e: &MeasuredError, line: usize, column: Option<&str>) {
        assert_eq!(e.line, Some(line), "{e}");
        assert_eq!(e.column.as_deref(), column, "{e}");
        let msg = e.to_string();
        assert!(msg.starts_with(&format!("shot.csv:{line}")), "{msg}");
        if let Some(c) = column {
            assert!(msg.contains(&format!("column `{c}`")), "{msg}");
        }
    }

    #[test]
    fn good_file_with_comments_blanks_and_crlf() {
        let run = MeasuredRun::parse(GOOD, "shot.csv").unwrap();
        assert_eq!(run.source, "shot.csv");
        assert_eq!(run.test_kind(), Some(TestKind::Deployment));
        assert_eq!(run.temperature_c(), Some(-40.0));
        assert_eq!(run.initiators(), Some(2));
        assert_eq!(run.propellant_g(), Some(1.8));
        assert_eq!(run.tank_cm3(), None);
        assert_eq!(run.meta["source"], "lab X, shot 17");
        assert_eq!(run.meta["rig"], "B3");
        assert_eq!(run.note(), Some("first line\nsecond line"));
        let names: Vec<&str> = run.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["p_gg_pa", "force_n", "x_piston_m"]);
        let p = run.channel("p_gg_pa").unwrap();
        assert_eq!(p.unit, "Pa");
        assert_eq!(p.times_s, [-0.002, 0.0, 0.001, 0.003]);
        assert_eq!(p.values, [101325.0, 101325.0, 2.5e7, 1.0e7]);
        let f = run.channel("force_n").unwrap();
        assert_eq!(f.times_s, [-0.002, 0.0, 0.001, 0.003]);
        assert_eq!(f.values, [5.0, 3.0, 12000.0, 8000.0]);
        let x = run.channel("x_piston_m").unwrap();
        assert_eq!(x.times_s, [-0.002, 0.001]);
    }

    #[test]
    fn a_slip_in_a_condition_key_is_refused_with_the_key_it_was_meant_to_be() {
        // Broke: `# temprature_c: -40` was free text, so a -40 C firing was calibrated at 21 C
        // without a word.
        for (line, meant) in [
            ("# temprature_c: -40", "temperature_c"),
            ("# Temperature_C: -40", "temperature_c"),
            ("# initiator: 1", "initiators"),
            ("# propelant_g: 1.8", "propellant_g"),
            ("# tank_cm: 250", "tank_cm3"),
            ("# TEST: deployment", "test"),
            ("# temperature: -40", "temperature_c"),
        ] {
            let e = err(&format!("{line}\ntime_s,p_gg_pa\n0,1e6\n"));
            assert_at(&e, 1, None);
            assert!(e.to_string().contains(&format!("did you mean `{meant}`?")), "{line}: {e}");
        }
        // Free-text keys stay free text, short ones included.
        for line in ["# note: x", "# tester: A. N. Other", "# rig: B3", "# operator: lab", "# stand: tank 2"] {
            assert!(MeasuredRun::parse(&format!("{line}\ntime_s,p_gg_pa\n0,1e6\n"), "shot.csv").is_ok(), "{line}");
        }
    }

    #[test]
    fn a_stands_own_column_names_are_pointed_to_the_column_map() {
        let e = err("Time,PT-101\n0,1e6\n").to_string();
        assert!(e.contains("mapped with --columns, e.g. --columns time_s=Time"), "{e}");
        let e = err("time_s,PT-101\n0,1e6\n").to_string();
        assert!(e.contains("--columns p_gg_pa=PT-101"), "{e}");
    }

    #[test]
    fn header_errors_name_line_and_column() {
        let e = err("# test: flight\nt,p_gg_pa\n0,1e6\n");
        assert_at(&e, 2, Some("t"));
        assert!(matches!(*e.kind, ErrorKind::MissingTime { .. }));

        let e = err("time_s;p_gg_pa\n0;1e6\n");
        assert!(e.to_string().contains("delimiter must be a comma"), "{e}");

        let e = err("time_s,p_gg_pa,p_gg_bar\n0,1e6,10\n");
        assert_at(&e, 1, Some("p_gg_bar"));
        let msg = e.to_string();
        assert!(msg.contains("allowed: p_gg_pa, p_pl_pa, force_n"), "{msg}");

        let e = err("\n\ntime_s,force_n,force_n\n0,1e3,1e3\n");
        assert_at(&e, 3, Some("force_n"));
        assert!(matches!(*e.kind, ErrorKind::DuplicateColumn { first_column: 2 }));

        let e = err("time_s\n0\n");
        assert!(matches!(*e.kind, ErrorKind::NoChannels), "{e}");
        let e = err("time_s,force_n\n\n");
        assert!(matches!(*e.kind, ErrorKind::NoRows), "{e}");
        let e = err("# only: comments\n");
        assert!(matches!(*e.kind, ErrorKind::NoHeader), "{e}");
    }

    #[test]
    fn row_errors_name_line_and_column() {
        let head = "# test: ejection\ntime_s,p_pl_pa,force_n\n";
        let e = err(&format!("{head}0,1e6,2000\n0.001,1.2e6,abc\n"));
        assert_at(&e, 4, Some("force_n"));
        assert!(e.to_string().contains("`abc`"), "{e}");

        let e = err(&format!("{head}0,1e6,2000\n0.001,NaN,1\n"));
        assert_at(&e, 4, Some("p_pl_pa"));
        assert!(matches!(*e.kind, ErrorKind::NonFinite { .. }));

        let e = err(&format!("{head}0,1e6,2000\n0.002,1e6,2000\n0.001,1e6,2000\n"));
        assert_at(&e, 5, Some("time_s"));
        assert!(matches!(*e.kind, ErrorKind::TimeBackwards { previous_line: 4, .. }), "{e}");

        let e = err(&format!("{head}0,1e6,2000\n0,1.1e6,\n"));
        assert_at(&e, 4, Some("time_s"));
        assert!(matches!(*e.kind, ErrorKind::DuplicateSample { previous_line: 3, .. }));

        let e = err(&format!("{head}0,1e6,2000\n,1e6,2000\n"));
        assert_at(&e, 4, Some("time_s"));

        let e = err(&format!("{head}0,1e6,2000\n0.001,1e6\n"));
        assert_at(&e, 4, None);
        assert!(matches!(*e.kind, ErrorKind::FieldCount { expected: 3, found: 2 }));

        let e = err(&format!("{head}0,1e6,2000\n\n0.001,1e6,2000\n"));
        assert_at(&e, 4, None);
        assert!(matches!(*e.kind, ErrorKind::BlankLineInData));

        let e = err(&format!("{head}0,1e6,2000\n# late: comment\n"));
        assert_at(&e, 4, None);
        assert!(matches!(*e.kind, ErrorKind::CommentAfterHeader));
    }

    #[test]
    fn meta_errors_name_line() {
        let e = err("# test: static\ntime_s,force_n\n0,1e3\n");
        assert_at(&e, 1, None);
        assert!(e.to_string().contains("closed_bomb, deployment"), "{e}");
        let e = err("# test: flight\n# temperature_c: 293\ntime_s,force_n\n0,1e3\n");
        assert_at(&e, 2, None);
        assert!(e.to_string().contains("looks like K"), "{e}");
        let e = err("# initiators: two\ntime_s,force_n\n0,1e3\n");
        assert_at(&e, 1, None);
        let e = err("# tank_cm3: -5\ntime_s,force_n\n0,1e3\n");
        assert_at(&e, 1, None);
        let e = err("# test: flight\n# test: ejection\ntime_s,force_n\n0,1e3\n");
        assert_at(&e, 2, None);
        assert!(matches!(*e.kind, ErrorKind::DuplicateMeta { first_line: 1, .. }));
        // Unknown keys and free text are kept, not refused.
        let run =
            MeasuredRun::parse("# operator: J. Doe\n# Shot fired after a hold: 3 min\n#\ntime_s,force_n\n0,1e3\n", "x")
                .unwrap();
        assert_eq!(run.meta["operator"], "J. Doe");
        assert_eq!(run.note(), Some("Shot fired after a hold: 3 min"));
    }

    #[test]
    fn wrong_units_are_caught_at_the_peak() {
        // Gas-generator pressure in MPa: peak 25 at line 4.
        let e = err("time_s,p_gg_pa,force_n\n0,0.1,2000\n0.001,3,2500\n0.002,25,1000\n0.003,10,900\n");
        assert_at(&e, 4, Some("p_gg_pa"));
        assert!(e.to_string().contains("looks like MPa"), "{e}");
        // kPa.
        let e = err("time_s,p_pl_pa\n0,101\n0.001,5000\n");
        assert_at(&e, 3, Some("p_pl_pa"));
        assert!(e.to_string().contains("looks like kPa"), "{e}");
        // Force in kN, negative peak (tension).
        let e = err("time_s,force_n\n0,0.01\n0.001,-12.5\n0.002,3\n");
        assert_at(&e, 3, Some("force_n"));
        assert!(e.to_string().contains("looks like kN"), "{e}");
        // Temperature in °C.
        let e = err("time_s,t_gg_k\n0,20\n0.001,900\n");
        assert_at(&e, 2, Some("t_gg_k"));
        assert!(e.to_string().contains("looks like °C"), "{e}");
        // Displacement in mm.
        let e = err("time_s,x_piston_m\n0,0\n0.001,150\n");
        assert_at(&e, 3, Some("x_piston_m"));
        assert!(e.to_string().contains("looks like mm"), "{e}");
        // Velocity in mm/s.
        let e = err("time_s,v_pack_m_s\n0,0\n0.001,35000\n");
        assert_at(&e, 3, Some("v_pack_m_s"));
        // Plausible SI values pass, noise around zero included.
        MeasuredRun::parse(
            "time_s,p_gg_pa,force_n,v_pack_m_s,x_pack_m,t_gg_k\n\
             0,-300,-2,-0.01,0,295\n0.004,3.2e7,45000,38,0.4,2100\n",
            "ok.csv",
        )
        .unwrap();
    }

    #[test]
    fn write_then_parse_round_trips() {
        let run = MeasuredRun::parse(GOOD, "shot.csv").unwrap();
        let text = run.to_csv().unwrap();
        let back = MeasuredRun::parse(&text, "shot.csv").unwrap();
        assert_eq!(back, run, "{text}");

        // Awkward floats survive exactly.
        let mut run = MeasuredRun { source: "sim".into(), ..Default::default() };
        run.meta.insert("test".into(), "closed_bomb".into());
        run.meta.insert("tank_cm3".into(), "100".into());
        run.channels.push(Channel {
            name: "p_pl_pa".into(),
            unit: "Pa".into(),
            times_s: vec![-1.5e-3, 1e-7, 0.1 + 0.2, 1.0 / 3.0],
            values: vec![101325.0, 1.0e5 / 3.0, 123456789.123, 5e-300],
        });
        run.channels.push(Channel {
            name: "t_pl_k".into(),
            unit: "K".into(),
            times_s: vec![1e-7, 0.5],
            values: vec![293.15, 1700.0 / 7.0],
        });
        let text = run.to_csv().unwrap();
        assert!(text.starts_with("# tank_cm3: 100\n# test: closed_bomb\ntime_s,p_pl_pa,t_pl_k\n"));
        let back = MeasuredRun::parse(&text, "sim").unwrap();
        assert_eq!(back, run, "{text}");

        // What cannot be read back is refused.
        run.channels[1].name = "t_bad".into();
        assert!(run.to_csv().is_err());
    }

    #[test]
    fn every_column_maps_to_its_own_archive_channel_of_the_same_unit() {
        use crate::model::simulate::CHANNELS as ARCHIVE;
        for c in &CHANNELS {
            let spec = ARCHIVE.iter().find(|s| s.name == c.archive_channel);
            let spec = spec.unwrap_or_else(|| panic!("{}: no archive channel {}", c.name, c.archive_channel));
            assert_eq!((spec.group, spec.unit), ("timeseries", c.unit), "{}", c.name);
            assert_eq!(archive_channel_for(c.name), Some(c.archive_channel));
            assert_eq!(measured_channel_for(c.archive_channel), Some(c.name), "one column per archive channel");
        }
        assert_eq!(archive_channel_for("p_gg"), None);
        assert_eq!(measured_channel_for("heat_gg"), None);
    }

    #[test]
    fn sample_file_reads() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/measured_example.csv");
        let run = MeasuredRun::read(path).unwrap();
        assert_eq!(run.meta["source"], "synthetic example");
        assert_eq!(run.test_kind(), Some(TestKind::Deployment));
        let p = run.channel("p_gg_pa").unwrap();
        assert!(p.values.len() >= 40, "{}", p.values.len());
        // Video-rate channels are sampled on fewer rows than the pressures.
        let v = run.channel("v_pack_m_s").unwrap();
        assert!(v.values.len() < p.values.len());
        let peak = p.values.iter().cloned().fold(f64::MIN, f64::max);
        assert!((1e6..1e9).contains(&peak), "{peak}");

        let e =
            MeasuredRun::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/measured_bad_units.csv")).unwrap_err();
        assert!(e.to_string().contains("measured_bad_units.csv:"), "{e}");
        // Both pressures are in MPa; the first column is reported, at its peak (last row).
        assert_eq!(e.column.as_deref(), Some("p_pl_pa"), "{e}");
        assert_eq!(e.line, Some(15), "{e}");
        assert!(e.to_string().contains("looks like MPa"), "{e}");

        let e = MeasuredRun::read("/nonexistent/shot.csv").unwrap_err();
        assert!(matches!(*e.kind, ErrorKind::Io(_)));
        assert!(e.to_string().contains("/nonexistent/shot.csv"), "{e}");
    }
}
