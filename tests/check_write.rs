//! `pdd check --set ... --write OUT.json`: the written device file checks clean, says where each
//! edited value comes from, and runs exactly as the same edits given to `pdd run` do; a device
//! that does not check is not written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pdd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdd")).args(args).output().expect("pdd runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn reference() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/reference.json").to_string_lossy().into_owned()
}

/// The edits of a cold closed bomb with one initiator, as `--set` arguments.
const EDITS: [&str; 12] = [
    "--set",
    "test.kind=closed_bomb",
    "--set",
    "test.ground=false",
    "--set",
    "test.closed_bomb.V_tank=250cm3",
    "--set",
    "test.closed_bomb.A_tank=219.7cm2",
    "--set",
    "environment.operation.T_op=233.15K",
    "--set",
    "gas_generator.initiators.n_init=1",
];

/// The physics of a `pdd run --json` summary: everything but where the input came from.
fn physics(o: &Output) -> serde_json::Value {
    assert_eq!(o.status.code(), Some(0), "{}", stderr(o));
    let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    v.as_object_mut().unwrap().remove("device");
    v
}

#[test]
fn written_file_checks_clean_and_runs_as_the_edits_do() {
    let dir = scratch("check_write_round_trip");
    let out = dir.join("cold-bomb.json");
    let out_s = out.to_str().unwrap();
    let reference = reference();
    let mut args = vec!["check", reference.as_str()];
    args.extend(EDITS);
    args.extend([
        "--source",
        "test.closed_bomb.V_tank=chosen: a small tank",
        "--name",
        "cold-bomb",
        "--description",
        "a cold closed bomb",
        "--write",
        out_s,
    ]);
    let o = pdd(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("wrote {out_s}")));

    let o = pdd(&["check", out_s]);
    assert_eq!(o.status.code(), Some(0), "the written file checks clean: {}", stderr(&o));

    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(written["name"], "cold-bomb");
    assert_eq!(written["description"], "a cold closed bomb");
    assert_eq!(written["test"]["closed_bomb"]["V_tank"]["source"], "chosen: a small tank");
    let t_op = &written["environment"]["operation"]["T_op"];
    assert!(t_op["source"].as_str().unwrap().contains("--set environment.operation.T_op=233.15K"), "{t_op}");

    let from_file = pdd(&["run", out_s, "--json"]);
    let mut run_args = vec!["run", reference.as_str(), "--json"];
    run_args.extend(EDITS);
    let from_edits = pdd(&run_args);
    assert_eq!(physics(&from_file), physics(&from_edits), "the written file runs as the edits do");
}

#[test]
fn a_device_that_does_not_check_is_not_written() {
    let dir = scratch("check_write_refused");
    let out = dir.join("bad.json");
    let out_s = out.to_str().unwrap();
    let reference = reference();
    // A closed bomb without its tank.
    let o = pdd(&["check", &reference, "--set", "test.kind=closed_bomb", "--write", out_s]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("test.closed_bomb") && stderr(&o).contains(&format!("not written: {out_s}")),
        "{}",
        stderr(&o)
    );
    // A source for a parameter the format does not have.
    let o = pdd(&["check", &reference, "--source", "mortar.pack.m_pak=why", "--write", out_s]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("did you mean `mortar.pack.m_pack`"), "{}", stderr(&o));
    // --source without --write is a usage error.
    let o = pdd(&["check", &reference, "--source", "mortar.pack.m_pack=why"]);
    assert_eq!(o.status.code(), Some(2));
    // A folder that does not exist.
    let missing = dir.join("missing").join("x.json");
    let o = pdd(&["check", &reference, "--write", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot write"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "nothing written, no temporary file left");
}
