//! The tree keeps its architecture: `unsafe` only in the solver layer, and each layer uses only
//! the layers below it.

use std::path::Path;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("source folder is readable") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn unsafe_code_only_in_the_solver_layer() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let solver = src.join("solver");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    assert!(files.len() > 10, "found only {} source files", files.len());
    let mut offenders = Vec::new();
    let mut solver_has_unsafe = false;
    for file in &files {
        let text = std::fs::read_to_string(file).expect("source file is readable");
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            let has = code.split(|c: char| !c.is_alphanumeric() && c != '_').any(|w| w == "unsafe");
            if has {
                if file.starts_with(&solver) {
                    solver_has_unsafe = true;
                } else {
                    offenders.push(format!("{}:{}: {}", file.display(), i + 1, line.trim()));
                }
            }
        }
    }
    assert!(offenders.is_empty(), "unsafe outside src/solver:\n{}", offenders.join("\n"));
    assert!(solver_has_unsafe, "the scan must see the solver layer's unsafe blocks");
    let lib = std::fs::read_to_string(src.join("lib.rs")).expect("lib.rs");
    assert!(lib.contains("#![deny(unsafe_code)]"));
}

/// The layers, bottom first, and the layers each may use (`use crate::...` or a `crate::` path).
/// The solver and the physics know nothing of the device; the config layer (input files turned
/// into a typed device) knows only units; the model assembles physics and solver for a device;
/// io reads and writes what the model produces; workflows use everything below them. The
/// cancellation token (src/cancel.rs, which uses nothing of the crate) stands apart, below
/// all: a flag that a run and a workflow check.
const LAYERS: &[(&str, &[&str])] = &[
    ("solver", &[]),
    ("physics", &[]),
    ("config", &[]),
    ("model", &["solver", "physics", "config", "cancel"]),
    ("io", &["config", "model", "physics", "solver"]),
    ("workflows", &["io", "model", "config", "physics", "solver", "cancel"]),
];

/// Every `crate::<module>` a file names, with its line number (comments excluded).
fn crate_paths(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(k) = rest.find("crate::") {
            let tail = &rest[k + "crate::".len()..];
            let ident = |s: &str| -> String {
                s.trim_start().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
            };
            if let Some(group) = tail.strip_prefix('{') {
                // `use crate::{a::x, b}` (on one line: rustfmt keeps groups short here).
                for item in group.split('}').next().unwrap_or("").split(',') {
                    let name = ident(item);
                    if !name.is_empty() {
                        found.push((i + 1, name));
                    }
                }
            } else {
                let name = ident(tail);
                if !name.is_empty() {
                    found.push((i + 1, name));
                }
            }
            rest = tail;
        }
    }
    found
}

#[test]
fn layers_use_only_the_layers_below_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut offenders = Vec::new();
    let mut checked = 0;
    for (layer, allowed) in LAYERS {
        let dir = src.join(layer);
        assert!(dir.is_dir(), "layer folder src/{layer} is missing");
        let mut files = Vec::new();
        rust_files(&dir, &mut files);
        for file in &files {
            let text = std::fs::read_to_string(file).expect("source file is readable");
            for (line, used) in crate_paths(&text) {
                checked += 1;
                if used != *layer && !allowed.contains(&used.as_str()) {
                    offenders.push(format!("{}:{line}: src/{layer} uses crate::{used}", file.display()));
                }
            }
        }
    }
    assert!(checked > 50, "the scan saw only {checked} crate paths");
    assert!(offenders.is_empty(), "layer edges broken:\n{}", offenders.join("\n"));
}

#[test]
fn the_edge_scan_sees_paths_and_skips_comments() {
    let text = "use crate::model::simulate;\n// crate::workflows in a comment\nlet x = crate::io::config::load(); // crate::cli\nuse crate::{solver::Ida, physics};\n";
    let found: Vec<String> = crate_paths(text).into_iter().map(|(_, m)| m).collect();
    assert_eq!(found, ["model", "io", "solver", "physics"]);
}
