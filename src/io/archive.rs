//! Self-describing, reproducible HDF5 archives of simulation runs.
//!
//! Archives end up in qualification reports that are read years later, so:
//! - every dataset written here carries `units` and `description` string attributes
//!   (required parameters, not an afterthought);
//! - a run that fails never leaves a truncated file under the final name, and never
//!   clobbers a previous good archive before the new one is complete: the file is written
//!   under a temporary name in the same directory and renamed atomically by
//!   [`ArchiveWriter::finish`], and the temporary file is removed on every failure path
//!   (an error while writing, closing, syncing or renaming; only a killed process leaves
//!   it, and never under the final name);
//! - the commands check an archive's path before any work with
//!   [`crate::io::output_path::check_file`], so a long run is not lost to a typo in `-o`;
//! - HDF5 object modification times are switched off (file root group, groups and
//!   datasets), so the same sequence of calls gives the same bytes.
//!
//! Strings are stored as variable-length UTF-8 (`H5T_STRING`, `H5T_VARIABLE`,
//! `H5T_CSET_UTF8`), which is what h5py writes for `str` and what h5dump prints as text
//! without options. h5py returns such *datasets* as `bytes` (use `.asstr()`), and such
//! *attributes* as `str`.
//!
//! Conventions: `units` is never empty; use `"1"` for dimensionless numbers and `"-"` for
//! non-numeric data (labels, names).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};

use hdf5::types::{FixedAscii, FixedUnicode, TypeDescriptor, VarLenAscii, VarLenUnicode};
use hdf5::{Container, File, Group, Location, LocationType};

/// Longest fixed-length string (in bytes) the reader converts; longer ones are refused
/// rather than silently truncated.
const MAX_FIXED_STRING: usize = 4096;

/// An error while writing or reading an archive. Every variant names the file and, where
/// there is one, the HDF5 object path.
#[derive(Debug)]
pub enum ArchiveError {
    /// A file-system operation (create, sync, rename, remove) failed.
    Io { file: PathBuf, action: &'static str, source: std::io::Error },
    /// The HDF5 library reported an error.
    Hdf5 { file: PathBuf, object: String, action: &'static str, message: String },
    /// The object path is malformed (empty component, `.`/`..`, not under the root).
    InvalidPath { file: PathBuf, object: String, reason: &'static str },
    /// A required attribute or parameter (`units`, `description`) is missing or empty.
    MissingMetadata { file: PathBuf, object: String, field: String },
    /// The object or attribute already exists; archives are written once, never patched.
    AlreadyExists { file: PathBuf, object: String },
    /// The object or attribute does not exist.
    NotFound { file: PathBuf, object: String },
    /// The object exists but has another kind, type or shape than asked for.
    WrongKind { file: PathBuf, object: String, expected: String, found: String },
    /// Data whose size does not match the declared shape.
    Shape { file: PathBuf, object: String, expected: usize, found: usize },
    /// A string cannot be stored (interior NUL byte) or read.
    InvalidString { file: PathBuf, object: String, reason: String },
    /// No archive can be created at this path (a folder, a missing folder, no permission).
    CannotCreate { file: PathBuf, reason: String },
}

impl fmt::Display for ArchiveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { file, action, source } => write!(f, "{}: cannot {action}: {source}", file.display()),
            Self::Hdf5 { file, object, action, message } => {
                write!(f, "{}: {object}: cannot {action}: HDF5: {message}", file.display())
            }
            Self::InvalidPath { file, object, reason } => {
                write!(f, "{}: invalid object path {object:?}: {reason}", file.display())
            }
            Self::MissingMetadata { file, object, field } => {
                write!(f, "{}: {object}: required `{field}` is missing or empty", file.display())
            }
            Self::AlreadyExists { file, object } => {
                write!(f, "{}: {object}: already exists", file.display())
            }
            Self::NotFound { file, object } => {
                write!(f, "{}: {object}: not found", file.display())
            }
            Self::WrongKind { file, object, expected, found } => {
                write!(f, "{}: {object}: expected {expected}, found {found}", file.display())
            }
            Self::Shape { file, object, expected, found } => {
                write!(f, "{}: {object}: shape needs {expected} values, got {found}", file.display())
            }
            Self::InvalidString { file, object, reason } => write!(f, "{}: {object}: {reason}", file.display()),
            Self::CannotCreate { file, reason } => {
                write!(f, "{}: cannot write an archive there: {reason}", file.display())
            }
        }
    }
}

impl std::error::Error for ArchiveError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

pub type Result<T> = std::result::Result<T, ArchiveError>;

/// Splits `/a/b/c` (or `a/b/c`, taken from the root) into checked components.
fn components<'p>(file: &Path, path: &'p str) -> Result<Vec<&'p str>> {
    let invalid = |reason| ArchiveError::InvalidPath { file: file.to_path_buf(), object: path.to_string(), reason };
    let trimmed = path.strip_prefix('/').unwrap_or(path);
    if trimmed.is_empty() {
        return Ok(Vec::new());
    }
    let parts: Vec<&str> = trimmed.split('/').collect();
    for p in &parts {
        if p.is_empty() {
            return Err(invalid("empty path component"));
        }
        if *p == "." || *p == ".." {
            return Err(invalid("`.` and `..` are not allowed"));
        }
    }
    Ok(parts)
}

fn join(parts: &[&str]) -> String {
    format!("/{}", parts.join("/"))
}

fn hdf5_err(file: &Path, object: &str, action: &'static str) -> impl Fn(hdf5::Error) -> ArchiveError {
    let file = file.to_path_buf();
    let object = object.to_string();
    move |e| ArchiveError::Hdf5 { file: file.clone(), object: object.clone(), action, message: e.to_string() }
}

fn to_vlu(file: &Path, object: &str, s: &str) -> Result<VarLenUnicode> {
    VarLenUnicode::from_str(s).map_err(|e| ArchiveError::InvalidString {
        file: file.to_path_buf(),
        object: object.to_string(),
        reason: format!("string {s:?} cannot be stored: {e}"),
    })
}

/// Kind of the object at `parts` below `root`, or `None` if some link on the way is missing.
/// Walking link by link is needed because HDF5 fails (rather than answering "no") when an
/// intermediate group is missing.
fn object_kind(file: &Path, root: &Group, parts: &[&str]) -> Result<Option<LocationType>> {
    if parts.is_empty() {
        return Ok(Some(LocationType::Group));
    }
    for i in 1..=parts.len() {
        let prefix = join(&parts[..i]);
        if !root.link_exists(&prefix) {
            return Ok(None);
        }
        let kind = root.loc_type_by_name(&prefix).map_err(hdf5_err(file, &prefix, "inspect object"))?;
        if i < parts.len() && kind != LocationType::Group {
            return Ok(None);
        }
        if i == parts.len() {
            return Ok(Some(kind));
        }
    }
    Ok(None)
}

fn kind_name(kind: LocationType) -> &'static str {
    match kind {
        LocationType::Group => "group",
        LocationType::Dataset => "dataset",
        _ => "committed datatype",
    }
}

/// Distinguishes temporary files of several writers in one process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary name of an archive on its way to `final_path` (same folder, so that the
/// rename stays on one file system and is atomic).
fn temporary_path(final_path: &Path) -> Result<PathBuf> {
    let name = final_path
        .file_name()
        .ok_or_else(|| ArchiveError::CannotCreate {
            file: final_path.to_path_buf(),
            reason: "the path has no file name".to_string(),
        })?
        .to_string_lossy()
        .into_owned();
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(final_path.with_file_name(format!("{name}.tmp-{}-{n}", std::process::id())))
}

/// Removes what killed writers left beside `final_path`: files named `NAME.tmp-PID...` (the
/// temporary names of [`ArchiveWriter`], of `io::write_atomically` and of the figure writer)
/// whose process no longer runs. A `kill -9` cannot be caught, so its debris is cleaned by the
/// next writer of the same file; a writer still running keeps its file. Without `/proc` (not
/// Linux) nothing is known about other processes and nothing is removed. Best effort: a file
/// that cannot be removed stays.
pub fn remove_stale_temporaries(final_path: &Path) {
    let Some(name) = final_path.file_name() else {
        return;
    };
    if !Path::new("/proc/self").exists() {
        return;
    }
    let prefix = format!("{}.tmp-", name.to_string_lossy());
    let folder = match final_path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let file_name = file_name.to_string_lossy();
        let Some(rest) = file_name.strip_prefix(&prefix) else {
            continue;
        };
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let Ok(pid) = digits.parse::<u32>() else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Writes one archive. See the module documentation for the guarantees.
///
/// All methods take object paths from the root (`"/timeseries/p_gg"`); parent groups are
/// created as needed.
#[derive(Debug)]
pub struct ArchiveWriter {
    file: Option<File>,
    final_path: PathBuf,
    tmp_path: PathBuf,
    /// The temporary file now has the final name; until then, dropping the writer removes it.
    renamed: bool,
}

impl ArchiveWriter {
    /// Starts an archive that [`finish`](Self::finish) will move to `final_path`.
    pub fn create(final_path: impl AsRef<Path>) -> Result<Self> {
        let final_path = final_path.as_ref().to_path_buf();
        remove_stale_temporaries(&final_path);
        let tmp_path = temporary_path(&final_path)?;
        let file = File::with_options().with_fcpl(|p| p.obj_track_times(false)).create(&tmp_path).map_err(hdf5_err(
            &tmp_path,
            "/",
            "create archive file",
        ))?;
        Ok(Self { file: Some(file), final_path, tmp_path, renamed: false })
    }

    /// The name the archive will have after [`finish`](Self::finish).
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// The temporary name the archive has until [`finish`](Self::finish).
    pub fn temp_path(&self) -> &Path {
        &self.tmp_path
    }

    fn file(&self) -> Result<&File> {
        // Only `finish` (which consumes self) and `drop` take the file, so this cannot fail;
        // it is an error rather than a panic all the same.
        self.file.as_ref().ok_or_else(|| ArchiveError::Hdf5 {
            file: self.tmp_path.clone(),
            object: "/".into(),
            action: "use archive",
            message: "file already closed".into(),
        })
    }

    fn ensure_group(&self, parts: &[&str]) -> Result<Group> {
        let file = self.file()?;
        let mut group: Group = file.group("/").map_err(hdf5_err(&self.tmp_path, "/", "open root group"))?;
        for (i, part) in parts.iter().enumerate() {
            let path = join(&parts[..=i]);
            if group.link_exists(part) {
                let kind = group.loc_type_by_name(part).map_err(hdf5_err(&self.tmp_path, &path, "inspect object"))?;
                if kind != LocationType::Group {
                    return Err(ArchiveError::WrongKind {
                        file: self.tmp_path.clone(),
                        object: path,
                        expected: "group".into(),
                        found: kind_name(kind).into(),
                    });
                }
                group = group.group(part).map_err(hdf5_err(&self.tmp_path, &path, "open group"))?;
            } else {
                // One level at a time so that every group gets our property list (no
                // modification times); HDF5's automatic intermediate groups get defaults.
                group = group
                    .create_group_builder()
                    .obj_track_times(false)
                    .create_intermediate_group(false)
                    .create(*part)
                    .map_err(hdf5_err(&self.tmp_path, &path, "create group"))?;
            }
        }
        Ok(group)
    }

    /// Creates the group at `path` and any missing parents; existing groups are fine.
    pub fn create_group(&mut self, path: &str) -> Result<()> {
        let parts = components(&self.tmp_path, path)?;
        self.ensure_group(&parts).map(|_| ())
    }

    /// Checks the metadata and the target name, and returns the parent group and leaf name.
    fn prepare_dataset<'p>(&self, path: &'p str, units: &str, description: &str) -> Result<(Group, &'p str, String)> {
        let parts = components(&self.tmp_path, path)?;
        let Some((leaf, parents)) = parts.split_last() else {
            return Err(ArchiveError::InvalidPath {
                file: self.tmp_path.clone(),
                object: path.to_string(),
                reason: "a dataset cannot be the root group",
            });
        };
        let full = join(&parts);
        for (field, value) in [("units", units), ("description", description)] {
            if value.trim().is_empty() {
                return Err(ArchiveError::MissingMetadata {
                    file: self.tmp_path.clone(),
                    object: full,
                    field: field.into(),
                });
            }
        }
        let group = self.ensure_group(parents)?;
        if group.link_exists(leaf) {
            return Err(ArchiveError::AlreadyExists { file: self.tmp_path.clone(), object: full });
        }
        Ok((group, leaf, full))
    }

    fn finish_dataset(&self, ds: &hdf5::Dataset, full: &str, units: &str, description: &str) -> Result<()> {
        write_str_attr(&self.tmp_path, ds, full, "units", units)?;
        write_str_attr(&self.tmp_path, ds, full, "description", description)
    }

    fn write_1d<T: hdf5::H5Type>(&mut self, path: &str, data: &[T], units: &str, description: &str) -> Result<()> {
        let (group, leaf, full) = self.prepare_dataset(path, units, description)?;
        let ds = group
            .new_dataset::<T>()
            .obj_track_times(false)
            .create_intermediate_group(false)
            .shape([data.len()])
            .create(leaf)
            .map_err(hdf5_err(&self.tmp_path, &full, "create dataset"))?;
        ds.as_writer().write_raw(data).map_err(hdf5_err(&self.tmp_path, &full, "write dataset"))?;
        self.finish_dataset(&ds, &full, units, description)
    }

    /// Writes a 1-D `f64` dataset.
    pub fn write_f64_1d(&mut self, path: &str, data: &[f64], units: &str, description: &str) -> Result<()> {
        self.write_1d(path, data, units, description)
    }

    /// A 2-D dataset of `rows` x `cols` from row-major `data`.
    fn write_2d<T: hdf5::H5Type>(
        &mut self,
        path: &str,
        data: &[T],
        (rows, cols): (usize, usize),
        units: &str,
        description: &str,
    ) -> Result<()> {
        let expected = rows.saturating_mul(cols);
        if expected != data.len() {
            return Err(ArchiveError::Shape {
                file: self.tmp_path.clone(),
                object: path.to_string(),
                expected,
                found: data.len(),
            });
        }
        let (group, leaf, full) = self.prepare_dataset(path, units, description)?;
        let ds = group
            .new_dataset::<T>()
            .obj_track_times(false)
            .create_intermediate_group(false)
            .shape([rows, cols])
            .create(leaf)
            .map_err(hdf5_err(&self.tmp_path, &full, "create dataset"))?;
        ds.as_writer().write_raw(data).map_err(hdf5_err(&self.tmp_path, &full, "write dataset"))?;
        self.finish_dataset(&ds, &full, units, description)
    }

    /// Writes a 2-D `f64` dataset of `rows` x `cols` from row-major `data`.
    pub fn write_f64_2d(
        &mut self,
        path: &str,
        data: &[f64],
        rows: usize,
        cols: usize,
        units: &str,
        description: &str,
    ) -> Result<()> {
        self.write_2d(path, data, (rows, cols), units, description)
    }

    /// Writes a 1-D `i64` dataset (indices, counts).
    pub fn write_i64_1d(&mut self, path: &str, data: &[i64], units: &str, description: &str) -> Result<()> {
        self.write_1d(path, data, units, description)
    }

    /// Writes a 2-D `f32` dataset of `rows` x `cols` from row-major `data`: large tables of
    /// curves whose seventh digit nobody reads. Not compressed: deflate took seven times as
    /// long as the rest of a 10,000-run Monte Carlo archive, to halve its 65 MB.
    pub fn write_f32_2d(
        &mut self,
        path: &str,
        data: &[f32],
        rows: usize,
        cols: usize,
        units: &str,
        description: &str,
    ) -> Result<()> {
        self.write_2d(path, data, (rows, cols), units, description)
    }

    /// Writes a 1-D dataset of variable-length UTF-8 strings.
    pub fn write_str_1d<S: AsRef<str>>(
        &mut self,
        path: &str,
        data: &[S],
        units: &str,
        description: &str,
    ) -> Result<()> {
        let (group, leaf, full) = self.prepare_dataset(path, units, description)?;
        let values = data.iter().map(|s| to_vlu(&self.tmp_path, &full, s.as_ref())).collect::<Result<Vec<_>>>()?;
        let ds = group
            .new_dataset::<VarLenUnicode>()
            .obj_track_times(false)
            .create_intermediate_group(false)
            .shape([values.len()])
            .create(leaf)
            .map_err(hdf5_err(&self.tmp_path, &full, "create dataset"))?;
        ds.as_writer().write_raw(&values).map_err(hdf5_err(&self.tmp_path, &full, "write dataset"))?;
        self.finish_dataset(&ds, &full, units, description)
    }

    fn write_scalar<T: hdf5::H5Type>(&mut self, path: &str, value: &T, units: &str, description: &str) -> Result<()> {
        let (group, leaf, full) = self.prepare_dataset(path, units, description)?;
        let ds = group
            .new_dataset::<T>()
            .obj_track_times(false)
            .create_intermediate_group(false)
            .shape(())
            .create(leaf)
            .map_err(hdf5_err(&self.tmp_path, &full, "create dataset"))?;
        ds.as_writer().write_scalar(value).map_err(hdf5_err(&self.tmp_path, &full, "write dataset"))?;
        self.finish_dataset(&ds, &full, units, description)
    }

    /// Writes a scalar `f64` dataset.
    pub fn write_scalar_f64(&mut self, path: &str, value: f64, units: &str, description: &str) -> Result<()> {
        self.write_scalar(path, &value, units, description)
    }

    /// Writes a scalar `i64` dataset.
    pub fn write_scalar_i64(&mut self, path: &str, value: i64, units: &str, description: &str) -> Result<()> {
        self.write_scalar(path, &value, units, description)
    }

    /// Writes a scalar variable-length UTF-8 string dataset.
    pub fn write_scalar_str(&mut self, path: &str, value: &str, units: &str, description: &str) -> Result<()> {
        let v = to_vlu(&self.tmp_path, path, value)?;
        self.write_scalar(path, &v, units, description)
    }

    /// Opens an existing group or dataset for attaching an attribute.
    fn with_object<R>(&self, path: &str, f: impl FnOnce(&Location, &str) -> Result<R>) -> Result<R> {
        let parts = components(&self.tmp_path, path)?;
        let full = join(&parts);
        let root = self.file()?.group("/").map_err(hdf5_err(&self.tmp_path, "/", "open root group"))?;
        match object_kind(&self.tmp_path, &root, &parts)? {
            None => Err(ArchiveError::NotFound { file: self.tmp_path.clone(), object: full }),
            Some(LocationType::Group) => {
                let g = root.group(&full).map_err(hdf5_err(&self.tmp_path, &full, "open group"))?;
                f(&g, &full)
            }
            Some(LocationType::Dataset) => {
                let d = root.dataset(&full).map_err(hdf5_err(&self.tmp_path, &full, "open dataset"))?;
                f(&d, &full)
            }
            Some(other) => Err(ArchiveError::WrongKind {
                file: self.tmp_path.clone(),
                object: full,
                expected: "group or dataset".into(),
                found: kind_name(other).into(),
            }),
        }
    }

    /// Sets a string attribute (variable-length UTF-8) on the group or dataset at `object`.
    pub fn set_attr_str(&mut self, object: &str, name: &str, value: &str) -> Result<()> {
        let file = self.tmp_path.clone();
        self.with_object(object, |loc, full| write_str_attr(&file, loc, full, name, value))
    }

    /// Sets a scalar `f64` attribute on the group or dataset at `object`.
    pub fn set_attr_f64(&mut self, object: &str, name: &str, value: f64) -> Result<()> {
        let file = self.tmp_path.clone();
        self.with_object(object, |loc, full| write_attr(&file, loc, full, name, &value))
    }

    /// Sets a scalar `i64` attribute on the group or dataset at `object`.
    pub fn set_attr_i64(&mut self, object: &str, name: &str, value: i64) -> Result<()> {
        let file = self.tmp_path.clone();
        self.with_object(object, |loc, full| write_attr(&file, loc, full, name, &value))
    }

    /// Closes the file, flushes it to disk and renames it to the final name, replacing any
    /// previous file there. Returns the final path.
    pub fn finish(mut self) -> Result<PathBuf> {
        self.file()?;
        let Some(file) = self.file.take() else {
            return Ok(self.final_path.clone());
        };
        // On any error below `self` drops and removes the temporary file.
        file.close().map_err(hdf5_err(&self.tmp_path, "/", "close archive file"))?;
        let io = |action| {
            let file = self.tmp_path.clone();
            move |source| ArchiveError::Io { file, action, source }
        };
        // Data must be on disk before the rename makes it visible under the final name,
        // otherwise a crash could leave a good name pointing at a partial file.
        std::fs::File::open(&self.tmp_path).and_then(|f| f.sync_all()).map_err(io("sync archive to disk"))?;
        std::fs::rename(&self.tmp_path, &self.final_path).map_err(|source| ArchiveError::Io {
            file: self.final_path.clone(),
            action: "rename temporary archive to final name",
            source,
        })?;
        self.renamed = true;
        if let Some(dir) = self.final_path.parent() {
            let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
            // Best effort: persists the rename itself; some file systems refuse fsync on a
            // directory, and the archive is complete either way.
            let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(self.final_path.clone())
    }
}

impl Drop for ArchiveWriter {
    fn drop(&mut self) {
        // Abandoned archive (an error while writing, closing, syncing or renaming, or an early
        // return): close and remove, never rename.
        if let Some(file) = self.file.take() {
            let _ = file.close();
        }
        if !self.renamed {
            let _ = std::fs::remove_file(&self.tmp_path);
        }
    }
}

fn check_new_attr(file: &Path, loc: &Location, object: &str, name: &str) -> Result<()> {
    let names = loc.attr_names().map_err(hdf5_err(file, object, "list attributes"))?;
    if names.iter().any(|n| n == name) {
        return Err(ArchiveError::AlreadyExists { file: file.to_path_buf(), object: format!("{object}@{name}") });
    }
    Ok(())
}

fn write_attr<T: hdf5::H5Type>(file: &Path, loc: &Location, object: &str, name: &str, value: &T) -> Result<()> {
    check_new_attr(file, loc, object, name)?;
    let what = format!("{object}@{name}");
    let attr = loc.new_attr::<T>().shape(()).create(name).map_err(hdf5_err(file, &what, "create attribute"))?;
    attr.as_writer().write_scalar(value).map_err(hdf5_err(file, &what, "write attribute"))
}

fn write_str_attr(file: &Path, loc: &Location, object: &str, name: &str, value: &str) -> Result<()> {
    let v = to_vlu(file, &format!("{object}@{name}"), value)?;
    write_attr(file, loc, object, name, &v)
}

/// Reads strings of any HDF5 string type h5py or other tools may have written.
fn read_strings(file: &Path, c: &Container, object: &str) -> Result<Vec<String>> {
    let e = hdf5_err(file, object, "read strings");
    let desc = c.dtype().and_then(|t| t.to_descriptor()).map_err(&e)?;
    let too_long = |n: usize| ArchiveError::InvalidString {
        file: file.to_path_buf(),
        object: object.to_string(),
        reason: format!("fixed-length strings of {n} bytes exceed the {MAX_FIXED_STRING}-byte limit"),
    };
    let out = match desc {
        TypeDescriptor::VarLenUnicode => {
            c.read_raw::<VarLenUnicode>().map_err(&e)?.iter().map(|s| s.as_str().to_string()).collect()
        }
        TypeDescriptor::VarLenAscii => {
            c.read_raw::<VarLenAscii>().map_err(&e)?.iter().map(|s| s.as_str().to_string()).collect()
        }
        TypeDescriptor::FixedAscii(n) => {
            if n > MAX_FIXED_STRING {
                return Err(too_long(n));
            }
            c.read_raw::<FixedAscii<MAX_FIXED_STRING>>().map_err(&e)?.iter().map(|s| s.as_str().to_string()).collect()
        }
        TypeDescriptor::FixedUnicode(n) => {
            if n > MAX_FIXED_STRING {
                return Err(too_long(n));
            }
            c.read_raw::<FixedUnicode<MAX_FIXED_STRING>>().map_err(&e)?.iter().map(|s| s.as_str().to_string()).collect()
        }
        other => {
            return Err(ArchiveError::WrongKind {
                file: file.to_path_buf(),
                object: object.to_string(),
                expected: "string".into(),
                found: format!("{other}"),
            })
        }
    };
    Ok(out)
}

/// A 1-D `f64` dataset with its metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesF64 {
    pub values: Vec<f64>,
    pub units: String,
    pub description: String,
}

/// Reads archives (ours, or any HDF5 file with the same conventions).
#[derive(Debug)]
pub struct ArchiveReader {
    file: File,
    path: PathBuf,
}

impl ArchiveReader {
    /// Opens `path` read-only.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if !path.exists() {
            return Err(ArchiveError::NotFound { file: path, object: "/".into() });
        }
        // Read-only access needs no lock, and HDF5's flock fails on some archive media
        // (read-only or network file systems); it also fails when a child process
        // inherited a descriptor of a file this process wrote (HDF5 opens without
        // O_CLOEXEC), which the writer-then-reader sequence in one process can hit.
        let file = File::with_options().with_fapl(|p| p.file_locking(false)).open(&path).map_err(hdf5_err(
            &path,
            "/",
            "open archive",
        ))?;
        Ok(Self { file, path })
    }

    /// The file this reader reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn root(&self) -> Result<Group> {
        self.file.group("/").map_err(hdf5_err(&self.path, "/", "open root group"))
    }

    fn expect_kind(&self, path: &str, want: LocationType) -> Result<String> {
        let parts = components(&self.path, path)?;
        let full = join(&parts);
        match object_kind(&self.path, &self.root()?, &parts)? {
            None => Err(ArchiveError::NotFound { file: self.path.clone(), object: full }),
            Some(k) if k == want => Ok(full),
            Some(k) => Err(ArchiveError::WrongKind {
                file: self.path.clone(),
                object: full,
                expected: kind_name(want).into(),
                found: kind_name(k).into(),
            }),
        }
    }

    fn dataset(&self, path: &str) -> Result<(hdf5::Dataset, String)> {
        let full = self.expect_kind(path, LocationType::Dataset)?;
        let ds = self.file.dataset(&full).map_err(hdf5_err(&self.path, &full, "open dataset"))?;
        Ok((ds, full))
    }

    fn members(&self, group: &str, want: LocationType) -> Result<Vec<String>> {
        let full = self.expect_kind(group, LocationType::Group)?;
        let g = self.file.group(&full).map_err(hdf5_err(&self.path, &full, "open group"))?;
        let names = g.member_names().map_err(hdf5_err(&self.path, &full, "list group"))?;
        let mut out = Vec::new();
        for n in names {
            let kind = g.loc_type_by_name(&n).map_err(hdf5_err(&self.path, &full, "inspect member"))?;
            if kind == want {
                out.push(n);
            }
        }
        Ok(out)
    }

    /// Names (not paths) of the datasets directly in `group`, in HDF5 name order.
    pub fn list_datasets(&self, group: &str) -> Result<Vec<String>> {
        self.members(group, LocationType::Dataset)
    }

    /// Names (not paths) of the groups directly in `group`, in HDF5 name order.
    pub fn list_groups(&self, group: &str) -> Result<Vec<String>> {
        self.members(group, LocationType::Group)
    }

    /// Whether a group or dataset exists at `path`.
    pub fn exists(&self, path: &str) -> Result<bool> {
        let parts = components(&self.path, path)?;
        Ok(object_kind(&self.path, &self.root()?, &parts)?.is_some())
    }

    fn check_shape(&self, ds: &hdf5::Dataset, full: &str, ndim: usize) -> Result<Vec<usize>> {
        let shape = ds.shape();
        if shape.len() != ndim {
            return Err(ArchiveError::WrongKind {
                file: self.path.clone(),
                object: full.to_string(),
                expected: format!("{ndim}-D dataset"),
                found: format!("shape {shape:?}"),
            });
        }
        Ok(shape)
    }

    fn check_float(&self, ds: &hdf5::Dataset, full: &str) -> Result<()> {
        let desc = ds.dtype().and_then(|t| t.to_descriptor()).map_err(hdf5_err(&self.path, full, "read datatype"))?;
        // Integers would convert silently; an archive channel stored as integers is a
        // different thing than we wrote, so say so.
        match desc {
            TypeDescriptor::Float(_) => Ok(()),
            other => Err(ArchiveError::WrongKind {
                file: self.path.clone(),
                object: full.to_string(),
                expected: "floating-point data".into(),
                found: format!("{other}"),
            }),
        }
    }

    /// Reads a 1-D floating-point dataset with its `units` and `description`; both are
    /// required.
    pub fn read_f64_1d(&self, path: &str) -> Result<SeriesF64> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 1)?;
        self.check_float(&ds, &full)?;
        let values = ds.read_raw::<f64>().map_err(hdf5_err(&self.path, &full, "read dataset"))?;
        let units = self.required_attr(&full, "units")?;
        let description = self.required_attr(&full, "description")?;
        Ok(SeriesF64 { values, units, description })
    }

    /// Reads a 2-D floating-point dataset as row-major values with `(rows, cols)`.
    pub fn read_f64_2d(&self, path: &str) -> Result<(Vec<f64>, usize, usize)> {
        let (ds, full) = self.dataset(path)?;
        let shape = self.check_shape(&ds, &full, 2)?;
        self.check_float(&ds, &full)?;
        let values = ds.read_raw::<f64>().map_err(hdf5_err(&self.path, &full, "read dataset"))?;
        Ok((values, shape[0], shape[1]))
    }

    /// Reads a 1-D integer dataset.
    pub fn read_i64_1d(&self, path: &str) -> Result<Vec<i64>> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 1)?;
        ds.read_raw::<i64>().map_err(hdf5_err(&self.path, &full, "read dataset"))
    }

    /// A dataset's values as bytes, with its type's name and its shape: numbers in their
    /// stored type's little-endian bytes, strings as UTF-8 each ended by a NUL. Two datasets
    /// with the same bytes, type and shape hold the same data (NaN included, bit for bit).
    pub fn dataset_bytes(&self, path: &str) -> Result<(String, Vec<usize>, Vec<u8>)> {
        use hdf5::types::{FloatSize, IntSize};
        let (ds, full) = self.dataset(path)?;
        let desc = ds.dtype().and_then(|t| t.to_descriptor()).map_err(hdf5_err(&self.path, &full, "read datatype"))?;
        let read = hdf5_err(&self.path, &full, "read dataset");
        let bytes: Vec<u8> = match &desc {
            TypeDescriptor::Float(FloatSize::U4) => {
                ds.read_raw::<f32>().map_err(read)?.iter().flat_map(|x| x.to_le_bytes()).collect()
            }
            TypeDescriptor::Float(_) => {
                ds.read_raw::<f64>().map_err(read)?.iter().flat_map(|x| x.to_le_bytes()).collect()
            }
            TypeDescriptor::Integer(IntSize::U8) | TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_) => {
                ds.read_raw::<i64>().map_err(read)?.iter().flat_map(|x| x.to_le_bytes()).collect()
            }
            _ => read_strings(&self.path, &ds, &full)?
                .iter()
                .flat_map(|s| s.as_bytes().iter().copied().chain(std::iter::once(0)))
                .collect(),
        };
        Ok((format!("{desc}"), ds.shape(), bytes))
    }

    /// The shape of a dataset.
    pub fn shape(&self, path: &str) -> Result<Vec<usize>> {
        let (ds, _) = self.dataset(path)?;
        Ok(ds.shape())
    }

    /// Reads a scalar floating-point dataset.
    pub fn read_scalar_f64(&self, path: &str) -> Result<f64> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 0)?;
        self.check_float(&ds, &full)?;
        ds.read_scalar::<f64>().map_err(hdf5_err(&self.path, &full, "read dataset"))
    }

    /// Reads a scalar integer dataset.
    pub fn read_scalar_i64(&self, path: &str) -> Result<i64> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 0)?;
        ds.read_scalar::<i64>().map_err(hdf5_err(&self.path, &full, "read dataset"))
    }

    /// Reads a 1-D string dataset (variable- or fixed-length, ASCII or UTF-8).
    pub fn read_str_1d(&self, path: &str) -> Result<Vec<String>> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 1)?;
        read_strings(&self.path, &ds, &full)
    }

    /// Reads a scalar string dataset.
    pub fn read_scalar_str(&self, path: &str) -> Result<String> {
        let (ds, full) = self.dataset(path)?;
        self.check_shape(&ds, &full, 0)?;
        let mut v = read_strings(&self.path, &ds, &full)?;
        Ok(v.pop().unwrap_or_default())
    }

    fn with_attr<R>(&self, object: &str, name: &str, f: impl FnOnce(&hdf5::Attribute, &str) -> Result<R>) -> Result<R> {
        let parts = components(&self.path, object)?;
        let full = join(&parts);
        let root = self.root()?;
        let loc: Location = match object_kind(&self.path, &root, &parts)? {
            Some(LocationType::Group) => {
                let g = root.group(&full).map_err(hdf5_err(&self.path, &full, "open group"))?;
                (*g).clone()
            }
            Some(LocationType::Dataset) => {
                let d = root.dataset(&full).map_err(hdf5_err(&self.path, &full, "open dataset"))?;
                (**d).clone()
            }
            _ => return Err(ArchiveError::NotFound { file: self.path.clone(), object: full }),
        };
        let what = format!("{full}@{name}");
        let names = loc.attr_names().map_err(hdf5_err(&self.path, &full, "list attributes"))?;
        if !names.iter().any(|n| n == name) {
            return Err(ArchiveError::NotFound { file: self.path.clone(), object: what });
        }
        let attr = loc.attr(name).map_err(hdf5_err(&self.path, &what, "open attribute"))?;
        f(&attr, &what)
    }

    /// Names of the attributes of the group or dataset at `object`.
    pub fn attr_names(&self, object: &str) -> Result<Vec<String>> {
        let parts = components(&self.path, object)?;
        let full = join(&parts);
        let root = self.root()?;
        let names = match object_kind(&self.path, &root, &parts)? {
            Some(LocationType::Group) => root.group(&full).and_then(|g| g.attr_names()),
            Some(LocationType::Dataset) => root.dataset(&full).and_then(|d| d.attr_names()),
            _ => return Err(ArchiveError::NotFound { file: self.path.clone(), object: full }),
        };
        names.map_err(hdf5_err(&self.path, &full, "list attributes"))
    }

    /// Reads a scalar string attribute of the group or dataset at `object`.
    pub fn attr_str(&self, object: &str, name: &str) -> Result<String> {
        self.with_attr(object, name, |a, what| {
            let mut v = read_strings(&self.path, a, what)?;
            if v.len() != 1 {
                return Err(ArchiveError::WrongKind {
                    file: self.path.clone(),
                    object: what.to_string(),
                    expected: "one string".into(),
                    found: format!("{} strings", v.len()),
                });
            }
            Ok(v.pop().unwrap_or_default())
        })
    }

    /// Reads a scalar `f64` attribute.
    pub fn attr_f64(&self, object: &str, name: &str) -> Result<f64> {
        self.with_attr(object, name, |a, what| {
            a.read_scalar::<f64>().map_err(hdf5_err(&self.path, what, "read attribute"))
        })
    }

    /// Reads a scalar `i64` attribute.
    pub fn attr_i64(&self, object: &str, name: &str) -> Result<i64> {
        self.with_attr(object, name, |a, what| {
            a.read_scalar::<i64>().map_err(hdf5_err(&self.path, what, "read attribute"))
        })
    }

    fn required_attr(&self, object: &str, name: &str) -> Result<String> {
        match self.attr_str(object, name) {
            Ok(v) if !v.trim().is_empty() => Ok(v),
            Ok(_) | Err(ArchiveError::NotFound { .. }) => Err(ArchiveError::MissingMetadata {
                file: self.path.clone(),
                object: object.to_string(),
                field: name.to_string(),
            }),
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = std::env::temp_dir().join(format!("pdd-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // A process id that no longer runs: a child that has exited and been reaped.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let own = std::process::id();
        let names = [
            format!("run.h5.tmp-{dead}-0"),
            format!("overview.png.tmp-{dead}.png"),
            format!("run.h5.tmp-{own}-7"),
            "run.h5".to_string(),
            format!("other.h5.tmp-{dead}-0"),
            "run.h5.tmp-notapid".to_string(),
        ];
        for n in &names {
            std::fs::write(dir.join(n), b"x").unwrap();
        }
        remove_stale_temporaries(&dir.join("run.h5"));
        remove_stale_temporaries(&dir.join("overview.png"));
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        let mut expected = vec![
            format!("other.h5.tmp-{dead}-0"),
            "run.h5".to_string(),
            format!("run.h5.tmp-{own}-7"),
            "run.h5.tmp-notapid".to_string(),
        ];
        expected.sort();
        assert_eq!(left, expected, "only the dead process's temporaries of these two files go");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn tmp_dir(tag: &str) -> PathBuf {
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("pddsim-archive-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// A run-shaped archive; the same calls every time.
    fn write_sample(path: &Path) -> Result<PathBuf> {
        let mut w = ArchiveWriter::create(path)?;
        w.set_attr_str("/", "format", "pddsim-archive")?;
        w.set_attr_i64("/", "format_version", 1)?;
        w.create_group("/timeseries")?;
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 1e-4).collect();
        let p: Vec<f64> = t.iter().map(|t| 1e5 + 3e7 * (t * 400.0).sin().abs()).collect();
        w.write_f64_1d("/timeseries/time", &t, "s", "time since firing command")?;
        w.write_f64_1d("/timeseries/p_gg", &p, "Pa", "gas-generator pressure")?;
        w.set_attr_f64("/timeseries/p_gg", "peak", 3.0e7)?;
        w.write_f64_2d("/model/jacobian", &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 2, 3, "1", "example matrix")?;
        w.write_str_1d(
            "/model/state_names",
            &["p_gg", "p_pl", "x_piston", "température"],
            "-",
            "names of the DAE states",
        )?;
        w.write_scalar_f64("/config/t_end", 0.02, "s", "end time")?;
        w.write_scalar_i64("/config/steps", 1234, "1", "accepted steps")?;
        w.write_scalar_str("/config/solver", "IDA", "-", "integrator")?;
        w.set_attr_str("/config", "note", "sample")?;
        w.finish()
    }

    #[test]
    fn round_trip_all_kinds() {
        let dir = tmp_dir("rt");
        let path = dir.join("run.h5");
        assert_eq!(write_sample(&path).unwrap(), path);
        let r = ArchiveReader::open(&path).unwrap();
        assert_eq!(r.list_datasets("/timeseries").unwrap(), ["p_gg", "time"]);
        assert_eq!(r.list_groups("/").unwrap(), ["config", "model", "timeseries"]);
        let p = r.read_f64_1d("/timeseries/p_gg").unwrap();
        assert_eq!(p.units, "Pa");
        assert_eq!(p.description, "gas-generator pressure");
        assert_eq!(p.values.len(), 200);
        assert_eq!(p.values[0], 1e5);
        let (m, rows, cols) = r.read_f64_2d("/model/jacobian").unwrap();
        assert_eq!((rows, cols), (2, 3));
        assert_eq!(m, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(r.read_str_1d("/model/state_names").unwrap(), ["p_gg", "p_pl", "x_piston", "température"]);
        assert_eq!(r.read_scalar_f64("/config/t_end").unwrap(), 0.02);
        assert_eq!(r.read_scalar_i64("/config/steps").unwrap(), 1234);
        assert_eq!(r.read_scalar_str("/config/solver").unwrap(), "IDA");
        assert_eq!(r.attr_str("/", "format").unwrap(), "pddsim-archive");
        assert_eq!(r.attr_i64("/", "format_version").unwrap(), 1);
        assert_eq!(r.attr_f64("/timeseries/p_gg", "peak").unwrap(), 3.0e7);
        assert_eq!(r.attr_str("/config", "note").unwrap(), "sample");
        assert_eq!(r.attr_str("/config/solver", "units").unwrap(), "-");
        // No temporary file is left beside the archive.
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn reader_errors_name_file_and_object() {
        let dir = tmp_dir("rerr");
        let path = dir.join("run.h5");
        write_sample(&path).unwrap();
        let r = ArchiveReader::open(&path).unwrap();
        let e = r.read_f64_1d("/timeseries/nope").unwrap_err();
        assert!(matches!(e, ArchiveError::NotFound { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("run.h5") && msg.contains("/timeseries/nope"), "{msg}");
        let e = r.read_f64_1d("/model/jacobian").unwrap_err();
        assert!(matches!(e, ArchiveError::WrongKind { .. }), "{e}");
        let e = r.read_f64_1d("/model/state_names").unwrap_err();
        assert!(matches!(e, ArchiveError::WrongKind { .. }), "{e}");
        let e = r.read_f64_1d("/timeseries").unwrap_err();
        assert!(matches!(e, ArchiveError::WrongKind { .. }), "{e}");
        let e = r.attr_str("/timeseries/p_gg", "missing").unwrap_err();
        assert!(e.to_string().contains("/timeseries/p_gg@missing"), "{e}");
        let e = r.read_scalar_f64("/no/such/deep/path").unwrap_err();
        assert!(matches!(e, ArchiveError::NotFound { .. }), "{e}");
        let e = ArchiveReader::open(dir.join("absent.h5")).unwrap_err();
        assert!(e.to_string().contains("absent.h5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Names of the files in `dir`.
    fn listing(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    #[test]
    fn a_failed_rename_onto_a_folder_leaves_no_temporary_file() {
        // Broke: `pdd run -o adir` wrote the whole archive, failed to rename it onto the folder
        // and left `adir.tmp-<pid>-0` behind.
        let dir = tmp_dir("rename");
        let target = dir.join("adir");
        std::fs::create_dir(&target).unwrap();
        let mut w = ArchiveWriter::create(&target).unwrap();
        w.write_f64_1d("/t", &[1.0, 2.0], "s", "time").unwrap();
        let e = w.finish().unwrap_err();
        assert!(e.to_string().contains("adir"), "{e}");
        assert_eq!(listing(&dir), ["adir"], "only the folder remains");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn writer_rejects_bad_input_without_panicking() {
        let dir = tmp_dir("werr");
        let mut w = ArchiveWriter::create(dir.join("x.h5")).unwrap();
        let e = w.write_f64_1d("/a/b", &[1.0], "", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::MissingMetadata { ref field, .. } if field == "units"));
        let e = w.write_f64_1d("/a/b", &[1.0], "m", " ").unwrap_err();
        assert!(matches!(e, ArchiveError::MissingMetadata { ref field, .. } if field == "description"));
        let e = w.write_f64_1d("/a//b", &[1.0], "m", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::InvalidPath { .. }), "{e}");
        let e = w.write_f64_1d("/", &[1.0], "m", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::InvalidPath { .. }), "{e}");
        let e = w.write_f64_2d("/a/m", &[1.0; 5], 2, 3, "m", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::Shape { expected: 6, found: 5, .. }), "{e}");
        w.write_f64_1d("/a/b", &[1.0], "m", "d").unwrap();
        let e = w.write_f64_1d("/a/b", &[2.0], "m", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::AlreadyExists { .. }), "{e}");
        let e = w.write_f64_1d("/a/b/c", &[2.0], "m", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::WrongKind { .. }), "{e}");
        let e = w.set_attr_str("/a/b", "units", "again").unwrap_err();
        assert!(matches!(e, ArchiveError::AlreadyExists { .. }), "{e}");
        let e = w.set_attr_f64("/zz", "x", 1.0).unwrap_err();
        assert!(matches!(e, ArchiveError::NotFound { .. }), "{e}");
        let e = w.write_str_1d("/a/s", &["bad\0nul"], "-", "d").unwrap_err();
        assert!(matches!(e, ArchiveError::InvalidString { .. }), "{e}");
        // Empty data is legitimate (a channel with no samples).
        w.write_f64_1d("/a/empty", &[], "m", "no samples").unwrap();
        w.finish().unwrap();
        let r = ArchiveReader::open(dir.join("x.h5")).unwrap();
        assert!(r.read_f64_1d("/a/empty").unwrap().values.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn abandoned_writer_leaves_previous_file_untouched() {
        let dir = tmp_dir("drop");
        let path = dir.join("run.h5");
        std::fs::write(&path, b"previous good archive").unwrap();
        {
            let mut w = ArchiveWriter::create(&path).unwrap();
            let tmp = w.temp_path().to_path_buf();
            assert!(tmp.exists());
            assert_eq!(tmp.parent(), path.parent());
            w.write_f64_1d("/x", &[1.0, 2.0], "m", "d").unwrap();
            // Still the old content while writing.
            assert_eq!(std::fs::read(&path).unwrap(), b"previous good archive");
            drop(w);
            assert!(!tmp.exists(), "temporary file must be removed on drop");
        }
        assert_eq!(std::fs::read(&path).unwrap(), b"previous good archive");
        // finish() replaces it.
        let mut w = ArchiveWriter::create(&path).unwrap();
        w.write_f64_1d("/x", &[1.0, 2.0], "m", "d").unwrap();
        w.finish().unwrap();
        let r = ArchiveReader::open(&path).unwrap();
        assert_eq!(r.read_f64_1d("/x").unwrap().values, [1.0, 2.0]);
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn same_calls_give_identical_bytes() {
        let dir = tmp_dir("repro");
        let a = dir.join("a.h5");
        let b = dir.join("b.h5");
        write_sample(&a).unwrap();
        // Object times have one-second resolution: wait so that any leaked timestamp shows.
        std::thread::sleep(std::time::Duration::from_millis(1100));
        write_sample(&b).unwrap();
        // Compare the stored bytes of each dataset, taken from the files themselves.
        let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let (ra, rb) = (ArchiveReader::open(&a).unwrap(), ArchiveReader::open(&b).unwrap());
        for path in ["/timeseries/time", "/timeseries/p_gg", "/model/jacobian"] {
            let raw = |r: &ArchiveReader, bytes: &[u8]| {
                let ds = r.file.dataset(path).unwrap();
                let off = ds.offset().expect("contiguous dataset") as usize;
                bytes[off..off + ds.storage_size() as usize].to_vec()
            };
            let (x, y) = (raw(&ra, &ba), raw(&rb, &bb));
            assert!(!x.is_empty());
            assert_eq!(x, y, "{path}");
        }
        drop((ra, rb));
        assert_eq!(ba.len(), bb.len());
        let first_diff = ba.iter().zip(&bb).position(|(x, y)| x != y);
        assert_eq!(first_diff, None, "whole files differ");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn reader_accepts_fixed_length_strings() {
        // Other tools (and h5py with numpy `S` arrays) write fixed-length ASCII.
        let dir = tmp_dir("fixed");
        let path = dir.join("f.h5");
        {
            let f = File::create(&path).unwrap();
            let v = [FixedAscii::<8>::from_ascii("abc").unwrap(), FixedAscii::<8>::from_ascii("p_gg_pa").unwrap()];
            let ds = f.new_dataset::<FixedAscii<8>>().shape([2]).create("names").unwrap();
            ds.as_writer().write_raw(&v).unwrap();
            let a = ds.new_attr::<FixedAscii<8>>().shape(()).create("units").unwrap();
            a.as_writer().write_scalar(&FixedAscii::<8>::from_ascii("-").unwrap()).unwrap();
        }
        let r = ArchiveReader::open(&path).unwrap();
        assert_eq!(r.read_str_1d("/names").unwrap(), ["abc", "p_gg_pa"]);
        assert_eq!(r.attr_str("/names", "units").unwrap(), "-");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn h5dump_shows_units() {
        let dir = tmp_dir("h5dump");
        let path = dir.join("run.h5");
        write_sample(&path).unwrap();
        let out = match std::process::Command::new("h5dump").arg("-A").arg(&path).output() {
            Ok(o) => o,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                eprintln!("SKIPPED h5dump_shows_units: h5dump not installed (apt-get install hdf5-tools)");
                return;
            }
            Err(e) => panic!("cannot run h5dump: {e}"),
        };
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "h5dump failed: {}", String::from_utf8_lossy(&out.stderr));
        assert!(text.contains("DATASET \"p_gg\""), "{text}");
        assert!(text.contains("ATTRIBUTE \"units\""), "{text}");
        assert!(text.contains("\"Pa\""), "{text}");
        assert!(text.contains("\"gas-generator pressure\""), "{text}");
        assert!(text.contains("H5T_CSET_UTF8"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
