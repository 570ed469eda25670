//! The tree keeps its architecture: `unsafe` only in the solver layer.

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
