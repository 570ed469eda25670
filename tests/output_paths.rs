//! The one output-path rule (README "Output paths", `io::output_path`), for every command that
//! writes: a missing folder, a folder where a file is wanted (or a file where a folder is), and
//! a folder that refuses new files are each refused with exit code 2 before any work, with one
//! line that names the path and the fix, and nothing is written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn pdd(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("output-paths").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel).display().to_string()
}

/// One run archive, for the commands that read one.
fn run_archive() -> &'static str {
    static RUN: OnceLock<String> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = scratch("fixture");
        let out = dir.join("run.h5").display().to_string();
        let o = pdd(&["run".into(), "--rtol".into(), "1e-6".into(), "-o".into(), out.clone()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    })
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    File,
    Folder,
}

/// Every command that writes, with the output path as `{}`: its arguments and what it writes.
fn commands() -> Vec<(Vec<String>, Kind)> {
    let run = run_archive().to_string();
    let measured = repo("tests/data/measured_example.csv");
    let reference = repo("data/reference.json");
    let dispersion = repo("data/montecarlo/reference-dispersion.json");
    let cd = "gas_generator.orifices.Cd".to_string();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let mut v = vec![
        (s(&["run", "-o", "{}"]), Kind::File),
        (s(&["converge", "-o", "{}"]), Kind::File),
        (vec!["export".into(), run.clone(), "--csv".into(), "{}".into()], Kind::File),
        (s(&["bench", "--repeats", "1", "--montecarlo-runs", "0", "-o", "{}"]), Kind::File),
        (vec!["check".into(), reference, "--write".into(), "{}".into()], Kind::File),
        (vec!["sweep".into(), "--vary".into(), format!("{cd}=0.7,0.8"), "-o".into(), "{}".into()], Kind::File),
        (vec!["sweep".into(), "--vary".into(), format!("{cd}=0.7,0.8"), "--plot".into(), "{}".into()], Kind::Folder),
        (s(&["scenarios", "-o", "{}"]), Kind::File),
        (vec!["sensitivity".into(), "--params".into(), cd.clone(), "-o".into(), "{}".into()], Kind::File),
        (
            vec!["montecarlo".into(), "--dispersion".into(), dispersion, "--n".into(), "2".into(), "--seed".into(), "1".into(), "-o".into(), "{}".into()],
            Kind::File,
        ),
        (vec!["merge".into(), run.clone(), "-o".into(), "{}".into()], Kind::File),
        (s(&["synth", "-o", "{}"]), Kind::File),
        (vec!["plot".into(), run.clone(), "-o".into(), "{}".into()], Kind::Folder),
        (vec!["report".into(), run.clone(), "-o".into(), "{}".into()], Kind::Folder),
        (vec!["compare".into(), run.clone(), run.clone(), "-o".into(), "{}".into()], Kind::Folder),
        (
            vec!["calibrate".into(), "--measured".into(), measured.clone(), "--fit".into(), cd, "-o".into(), "{}".into()],
            Kind::Folder,
        ),
        (vec!["discrepancy".into(), "--measured".into(), measured, "-o".into(), "{}".into()], Kind::Folder),
    ];
    for (args, _) in &mut v {
        assert!(args.iter().any(|a| a == "{}"));
    }
    v
}

fn with_path(args: &[String], path: &Path) -> Vec<String> {
    args.iter().map(|a| if a == "{}" { path.display().to_string() } else { a.clone() }).collect()
}

/// The command was refused at once: exit 2, one line on stderr holding every `needle`, nothing
/// printed on stdout (no table, no progress: no work was done).
fn assert_refused(args: &[String], o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(o.stdout.is_empty(), "{args:?}: printed before the refusal: {}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line, no progress before it: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(!err.contains("os error 2") && !err.contains("HDF5"), "{args:?}: a plain message: {err}");
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn a_missing_folder_is_refused_naming_it_with_mkdir_and_nothing_runs() {
    // Broke: bench and check --write ran and then gave a raw OS error; plot, report and sweep
    // --plot made the missing folders while run, export, calibrate refused them.
    let dir = scratch("missing");
    for (i, (args, kind)) in commands().into_iter().enumerate() {
        let missing = dir.join(format!("nodir{i}"));
        let path = match kind {
            Kind::File => missing.join("out.x"),
            Kind::Folder => missing.join("figs"),
        };
        let args = with_path(&args, &path);
        let o = pdd(&args);
        let folder = missing.display().to_string();
        assert_refused(&args, &o, &[&format!("the folder {folder} does not exist"), &format!("mkdir -p {folder}")]);
        assert!(String::from_utf8_lossy(&o.stderr).contains(&path.display().to_string()), "{args:?}: names the path");
    }
    assert!(listing(&dir).is_empty(), "no folder made, nothing written: {:?}", listing(&dir));
}

#[test]
fn a_folder_for_a_file_and_a_file_for_a_folder_are_refused_before_any_work() {
    let dir = scratch("kind");
    let folder = dir.join("a_folder");
    std::fs::create_dir(&folder).unwrap();
    let file = dir.join("a_file");
    std::fs::write(&file, "x").unwrap();
    for (args, kind) in commands() {
        let (path, needle) = match kind {
            Kind::File => (folder.clone(), "it is a folder; give a file name inside it".to_string()),
            Kind::Folder => (file.clone(), format!("{} is a file, not a folder", file.display())),
        };
        let args = with_path(&args, &path);
        assert_refused(&args, &pdd(&args), &[&needle]);
    }
    assert_eq!(listing(&dir), ["a_file", "a_folder"]);
    assert!(listing(&folder).is_empty());
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

/// A folder this process may not write into: a read-only one for an ordinary user, /sys for
/// root (whom file modes do not stop).
fn unwritable_folder() -> PathBuf {
    let dir = scratch("unwritable");
    let ro = dir.join("read-only");
    std::fs::create_dir(&ro).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    if std::fs::write(ro.join("probe"), "").is_ok() {
        let _ = std::fs::remove_file(ro.join("probe"));
        PathBuf::from("/sys")
    } else {
        ro
    }
}

#[test]
fn a_folder_that_refuses_new_files_is_refused_before_any_work() {
    let ro = unwritable_folder();
    for (args, kind) in commands() {
        let path = match kind {
            Kind::File => ro.join("out.x"),
            Kind::Folder => ro.join("figs"),
        };
        let args = with_path(&args, &path);
        assert_refused(&args, &pdd(&args), &[&format!("the folder {} does not accept new files", ro.display())]);
        assert!(!path.exists());
    }
}

#[test]
fn an_output_folder_is_made_in_an_existing_parent() {
    // The other half of the rule: the last folder of an output folder is created.
    let dir = scratch("made");
    let figs = dir.join("figs");
    let o = pdd(&["plot".into(), run_archive().into(), "-o".into(), figs.display().to_string()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(listing(&figs), ["overview.png", "overview.svg"]);
}
