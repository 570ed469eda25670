//! The one rule for every path a command writes, checked before any work (README, "Output
//! paths"):
//!
//! - an output **file** (`run -o OUT.h5`, `bench -o`, `check --write`, `export --csv`, ...) goes
//!   into a folder that exists: a missing folder is refused, naming it, with the `mkdir -p` that
//!   makes it; the path must not be a folder itself;
//! - an output **folder** (`plot -o DIR`, `report -o`, `sweep --plot`, `calibrate -o`, ...) is
//!   created when missing, but only that last folder: its parent must exist, as for a file;
//! - nothing on the way may be a file (`out.h5/x.h5`: "out.h5 is a file, not a folder"), and the
//!   folder that receives the output must accept a new file (it is tried with an empty file
//!   under a temporary name, removed at once).
//!
//! A missing parent is refused rather than created because a typo in a path (`ouy/run.h5`)
//! should not quietly grow a new folder tree after a long run; `mkdir -p` is one command away.

use std::fmt;
use std::path::{Path, PathBuf};

/// What a command writes at a path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// One file, written whole under a temporary name and renamed.
    File,
    /// A folder of files; created if missing (its parent must exist).
    Folder,
}

/// An output path that cannot be written, found before any work.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputPathError {
    /// The option that gave the path (`-o`, `--write`, `--plot`, `--csv`).
    pub option: String,
    pub path: PathBuf,
    /// What is wrong, with the fix.
    pub reason: String,
}

impl fmt::Display for OutputPathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}: cannot write there: {}", self.option, self.path.display(), self.reason)
    }
}

impl std::error::Error for OutputPathError {}

/// The folder that holds `path` (`.` for a bare file name).
fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Why `folder` cannot receive files: a part of its path that is a file, a folder that does not
/// exist (with the command that makes it), or a folder that refuses a new file.
fn folder_problem(folder: &Path, probe_name: &str) -> Option<String> {
    // The deepest part of the path that exists decides: a file there blocks everything below.
    let existing = folder.ancestors().find(|p| !p.as_os_str().is_empty() && std::fs::metadata(p).is_ok());
    match existing {
        Some(p) if !p.is_dir() => return Some(format!("{} is a file, not a folder", p.display())),
        Some(p) if p == folder => {}
        _ => {
            return Some(format!(
                "the folder {} does not exist; create it first (mkdir -p {})",
                folder.display(),
                folder.display()
            ))
        }
    }
    // The same kind of name the writers use, so that a killed check leaves only what the next
    // writer cleans (io::archive::remove_stale_temporaries).
    let probe = folder.join(format!("{probe_name}.tmp-{}-check", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(file) => {
            drop(file);
            let _ = std::fs::remove_file(&probe);
            None
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => None,
        Err(e) => Some(format!("the folder {} does not accept new files ({e})", folder.display())),
    }
}

/// Checks, before any work, that a command can write `path` as `kind` (the module's rule);
/// `option` names the option in the message.
pub fn check(option: &str, path: &Path, kind: OutputKind) -> Result<(), OutputPathError> {
    let refuse = |reason: String| Err(OutputPathError { option: option.to_string(), path: path.to_path_buf(), reason });
    if path.as_os_str().is_empty() {
        // A library caller's default folder is the current one.
        return match kind {
            OutputKind::File => refuse("the path is empty".to_string()),
            OutputKind::Folder => folder_problem(Path::new("."), "output").map_or(Ok(()), refuse),
        };
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
    match kind {
        OutputKind::File => {
            if path.is_dir() {
                return refuse("it is a folder; give a file name inside it".to_string());
            }
            let Some(name) = name else {
                return refuse("the path has no file name".to_string());
            };
            folder_problem(parent_of(path), &name).map_or(Ok(()), refuse)
        }
        OutputKind::Folder => {
            if path.exists() && !path.is_dir() {
                return refuse(format!("{} is a file, not a folder", path.display()));
            }
            let name = name.unwrap_or_else(|| "output".to_string());
            if path.is_dir() {
                return folder_problem(path, &name).map_or(Ok(()), refuse);
            }
            // Missing: it will be made in its parent, which must exist and accept it.
            let parent = parent_of(path);
            folder_problem(parent, &format!(".{name}")).map_or(Ok(()), refuse)
        }
    }
}

/// [`check`] for a file.
pub fn check_file(option: &str, path: &Path) -> Result<(), OutputPathError> {
    check(option, path, OutputKind::File)
}

/// [`check`] for a folder.
pub fn check_folder(option: &str, dir: &Path) -> Result<(), OutputPathError> {
    check(option, dir, OutputKind::Folder)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pddsim-output-path-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_file_needs_an_existing_folder_and_is_not_a_folder() {
        let dir = scratch("file");
        assert_eq!(check_file("-o", &dir.join("x.h5")), Ok(()));
        assert_eq!(check_file("-o", Path::new("x.h5")), Ok(()));
        let e = check_file("-o", &dir.join("nodir/x.h5")).unwrap_err();
        assert!(e.reason.contains("nodir does not exist") && e.reason.contains("mkdir -p"), "{e}");
        assert!(e.to_string().starts_with("-o "), "{e}");
        let e = check_file("--write", &dir).unwrap_err();
        assert!(e.reason.contains("it is a folder"), "{e}");
        std::fs::write(dir.join("f.h5"), "").unwrap();
        let e = check_file("-o", &dir.join("f.h5/x.h5")).unwrap_err();
        assert!(e.reason.contains("f.h5 is a file, not a folder"), "{e}");
        // The probe leaves nothing behind.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_folder_is_made_in_an_existing_parent_only() {
        let dir = scratch("folder");
        assert_eq!(check_folder("-o", &dir.join("new")), Ok(()));
        assert!(!dir.join("new").exists(), "the check creates nothing");
        assert_eq!(check_folder("-o", &dir), Ok(()));
        let e = check_folder("--plot", &dir.join("a/b")).unwrap_err();
        assert!(e.reason.contains("does not exist") && e.reason.contains("mkdir -p"), "{e}");
        std::fs::write(dir.join("f"), "").unwrap();
        let e = check_folder("-o", &dir.join("f")).unwrap_err();
        assert!(e.reason.contains("is a file, not a folder"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_folder_that_refuses_files_is_named() {
        // /sys refuses new files even to root; a read-only folder only to others.
        let e = check_file("-o", Path::new("/sys/x.json")).unwrap_err();
        assert!(e.reason.contains("does not accept new files"), "{e}");
        let e = check_folder("-o", Path::new("/sys/pdd-out")).unwrap_err();
        assert!(e.reason.contains("does not accept new files"), "{e}");
    }
}
