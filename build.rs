//! Build script: refuses to build without Debian's SUNDIALS and serial HDF5, and runs bindgen
//! over `wrappers/pdd_sundials.h` for the SUNDIALS functions that `sundials-sys` does not bind.

use std::env;
use std::path::{Path, PathBuf};

const SUNDIALS_HEADERS: &[&str] = &[
    "cvodes/cvodes.h",
    "idas/idas.h",
    "sundials/sundials_version.h",
    "nvector/nvector_serial.h",
    "sunmatrix/sunmatrix_dense.h",
    "sunlinsol/sunlinsol_dense.h",
];
const SUNDIALS_LIBS: &[&str] = &[
    "libsundials_cvodes.so",
    "libsundials_idas.so",
    "libsundials_nvecserial.so",
    "libsundials_sunmatrixdense.so",
    "libsundials_sunlinsoldense.so",
];

fn require(path: &Path, what: &str, package: &str) {
    if !path.exists() {
        panic!(
            "\n\nerror: {what} not found at {}.\n       Install Debian's package with: apt-get install {package}   (or: make deps)\n\n",
            path.display()
        );
    }
}

fn main() {
    println!("cargo:rerun-if-changed=wrappers/pdd_sundials.h");
    println!("cargo:rerun-if-env-changed=SUNDIALS_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=SUNDIALS_LIBRARY_DIR");
    let inc = PathBuf::from(env::var("SUNDIALS_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into()));
    let lib = PathBuf::from(env::var("SUNDIALS_LIBRARY_DIR").unwrap_or_else(|_| "/usr/lib/x86_64-linux-gnu".into()));
    for h in SUNDIALS_HEADERS {
        require(&inc.join(h), "SUNDIALS header", "libsundials-dev");
    }
    for l in SUNDIALS_LIBS {
        require(&lib.join(l), "SUNDIALS library", "libsundials-dev");
    }
    let hdf5_dir =
        PathBuf::from(env::var("HDF5_DIR").unwrap_or_else(|_| "/usr/lib/x86_64-linux-gnu/hdf5/serial".into()));
    if hdf5_dir.to_string_lossy().contains("mpi") {
        panic!("\n\nerror: HDF5_DIR={} is an MPI flavour; pddsim links the serial HDF5 (/usr/lib/x86_64-linux-gnu/hdf5/serial)\n\n", hdf5_dir.display());
    }
    require(&hdf5_dir.join("include/hdf5.h"), "serial HDF5 header", "libhdf5-dev");

    println!("cargo:rustc-link-search=native={}", lib.display());
    // The archive's provenance names the commit the binary was built from.
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=PDD_GIT_COMMIT={commit}");
    if Path::new(".git/HEAD").exists() {
        println!("cargo:rerun-if-changed=.git/HEAD");
    }
    let bindings = bindgen::Builder::default()
        .header("wrappers/pdd_sundials.h")
        .clang_arg(format!("-I{}", inc.display()))
        .allowlist_function("SUNDIALSGetVersion")
        .allowlist_function("SUNDIALSGetVersionNumber")
        .generate()
        .unwrap_or_else(|e| panic!("bindgen over wrappers/pdd_sundials.h failed: {e}"));
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings.write_to_file(out.join("pdd_sundials.rs")).expect("cannot write bindgen output to OUT_DIR");
}
