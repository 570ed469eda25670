//! Fuzzing of the two readers of user files, the device file (`DeviceConfig::from_json_str`)
//! and the measured-data CSV (`MeasuredRun::parse`): random mutations of the reference device
//! and of `tests/data/measured_example.csv` (bytes, truncation, swapped and replaced values,
//! huge, NaN and infinite numbers, byte-order marks, repeated and deleted lines). Neither reader
//! may panic, and every refusal names the file and the field, or the line (and the column where
//! the error is in one cell).
//!
//! The budget is fixed so that `cargo test` stays fast (a few seconds in a release build): a
//! fixed seed, a fixed number of cases, bounded shrinking, and no files written on failure
//! (the failing input is printed instead).

use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};

use pddsim::config::{ConfigError, DeviceConfig, REFERENCE_JSON};
use pddsim::io::measured::{ErrorKind, MeasuredRun};

mod common;

/// Cases per reader: about half a second each in a release build.
const CASES_JSON: u32 = 3000;
const CASES_CSV: u32 = 5000;

fn config(cases: u32) -> Config {
    Config {
        cases,
        max_shrink_iters: 256,
        rng_seed: RngSeed::Fixed(20_240_601),
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    }
}

/// One change to a text. Positions are raw numbers taken modulo what they index, so that one
/// strategy serves texts of any length.
#[derive(Debug, Clone)]
enum Mutation {
    /// Bytes replaced at positions.
    Bytes(Vec<(usize, u8)>),
    /// The text cut after this many bytes.
    Truncate(usize),
    /// Two values (numbers in JSON, cells in CSV) exchanged.
    Swap(usize, usize),
    /// A value replaced by a nasty one.
    Replace(usize, usize),
    /// A UTF-8 byte-order mark inserted at the start (0) or anywhere.
    Bom(usize),
    /// A line written twice.
    RepeatLine(usize),
    DeleteLine(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        prop::collection::vec((any::<usize>(), any::<u8>()), 1..4).prop_map(Mutation::Bytes),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Replace(a, b)),
        prop_oneof![Just(0usize), any::<usize>()].prop_map(Mutation::Bom),
        any::<usize>().prop_map(Mutation::RepeatLine),
        any::<usize>().prop_map(Mutation::DeleteLine),
    ]
}

/// Byte ranges of the values of a text: JSON numbers outside strings, or CSV cells.
type Spans = fn(&str) -> Vec<(usize, usize)>;

/// The same generator, run by hand: the mutated inputs reach the readers' checks, not only
/// their JSON or CSV syntax, and some stay valid.
#[test]
fn the_mutations_reach_every_kind_of_check() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    use std::collections::BTreeSet;
    let mut runner = TestRunner::new(config(CASES_JSON));
    let strategy = prop::collection::vec(mutation(), 1..4);
    let (mut json_kinds, mut csv_kinds) = (BTreeSet::new(), BTreeSet::new());
    let csv = common::fixture("data/measured_example.csv");
    for _ in 0..CASES_JSON {
        let mutations = strategy.new_tree(&mut runner).unwrap().current();
        let (mut j, mut c) = (REFERENCE_JSON.to_string(), csv.clone());
        for m in &mutations {
            j = apply(&j, m, json_numbers, NASTY_JSON);
            c = apply(&c, m, csv_cells, NASTY_CSV);
        }
        let kind = |debug: String| debug.split([' ', '(', '{']).next().unwrap_or_default().to_string();
        json_kinds.insert(match DeviceConfig::from_json_str(&j, "fuzz.json") {
            Ok(_) => "accepted".to_string(),
            Err(e) => kind(format!("{e:?}")),
        });
        csv_kinds.insert(match MeasuredRun::parse(&c, "fuzz.csv") {
            Ok(_) => "accepted".to_string(),
            Err(e) => kind(format!("{:?}", e.kind)),
        });
    }
    for k in ["accepted", "Syntax", "OutOfRange", "WrongType", "Unknown", "Missing", "DuplicateKey"] {
        assert!(json_kinds.contains(k), "no {k} among {json_kinds:?}");
    }
    for k in ["accepted", "NonNumeric", "NonFinite", "TimeBackwards", "FieldCount", "DuplicateSample"] {
        assert!(csv_kinds.contains(k), "no {k} among {csv_kinds:?}");
    }
}

fn json_numbers(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let (mut spans, mut in_string, mut escaped, mut i) = (Vec::new(), false, false, 0);
    while i < bytes.len() {
        let c = bytes[i];
        if in_string {
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                _ => {}
            }
            i += 1;
        } else if c == b'"' {
            in_string = true;
            i += 1;
        } else if c == b'-' || c.is_ascii_digit() {
            let start = i;
            while i < bytes.len() && matches!(bytes[i], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E') {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

fn csv_cells(text: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, c) in text.char_indices() {
        if c == ',' || c == '\n' {
            spans.push((start, i));
            start = i + 1;
        }
    }
    spans.push((start, text.len()));
    spans
}

fn apply(text: &str, m: &Mutation, spans: Spans, nasty: &[&str]) -> String {
    let mut bytes = text.as_bytes().to_vec();
    let n = bytes.len().max(1);
    match m {
        Mutation::Bytes(edits) => {
            for (at, b) in edits {
                if !bytes.is_empty() {
                    bytes[at % n] = *b;
                }
            }
        }
        Mutation::Truncate(at) => bytes.truncate(at % (n + 1)),
        Mutation::Swap(a, b) | Mutation::Replace(a, b) => {
            let s = spans(text);
            if s.is_empty() {
                return text.to_string();
            }
            let (x, y) = (s[a % s.len()], s[b % s.len()]);
            let value = |(p, q): (usize, usize)| text[p..q].to_string();
            let mut edits = match m {
                Mutation::Swap(..) => vec![(x, value(y)), (y, value(x))],
                _ => vec![(x, nasty[b % nasty.len()].to_string())],
            };
            edits.sort_by_key(|(span, _)| std::cmp::Reverse(span.0));
            edits.dedup_by_key(|(span, _)| span.0);
            let mut out = text.to_string();
            for ((p, q), v) in edits {
                out.replace_range(p..q, &v);
            }
            return out;
        }
        Mutation::Bom(at) => {
            let at = if *at == 0 { 0 } else { at % n };
            let at = (0..=at).rev().find(|i| text.is_char_boundary(*i)).unwrap_or(0);
            bytes.splice(at..at, "\u{feff}".bytes());
        }
        Mutation::RepeatLine(k) | Mutation::DeleteLine(k) => {
            let mut lines: Vec<&str> = text.split_inclusive('\n').collect();
            if lines.is_empty() {
                return text.to_string();
            }
            let k = k % lines.len();
            if matches!(m, Mutation::RepeatLine(_)) {
                lines.insert(k, lines[k]);
            } else {
                lines.remove(k);
            }
            return lines.concat();
        }
    }
    // A file reader refuses invalid UTF-8 before parsing; the parsers take text.
    String::from_utf8_lossy(&bytes).into_owned()
}

const NASTY_JSON: &[&str] = &[
    "1e400",
    "-1e400",
    "1e308",
    "1.7976931348623157e308",
    "5e-324",
    "-0",
    "0",
    "-5",
    "NaN",
    "Infinity",
    "18446744073709551616",
    "\"12\"",
    "null",
    "true",
    "[]",
    "{}",
    "1e",
    "--1",
];

const NASTY_CSV: &[&str] =
    &["1e400", "-1e400", "NaN", "inf", "-inf", "", "abc", "1e308", "-0", "5e-324", "1,2", "\"3\"", "#", "0x10"];

/// A device-file refusal names the file, and the line and column (syntax, repeated keys) or
/// the field.
fn check_config_error(e: &ConfigError, text: &str) {
    let msg = e.to_string();
    assert!(msg.starts_with("fuzz.json"), "{msg}\n--- input:\n{text}");
    assert_eq!(e.file(), "fuzz.json");
    match e {
        ConfigError::Syntax { line, column, .. } | ConfigError::DuplicateKey { line, column, .. } => {
            assert!(*line >= 1, "{msg}");
            assert!(msg.starts_with(&format!("fuzz.json:{line}:{column}: ")), "{msg}");
        }
        other => {
            let path = other.path().unwrap_or_else(|| panic!("names no field: {msg}\n--- input:\n{text}"));
            assert!(msg.contains(path), "{msg} does not show {path}");
        }
    }
}

/// A CSV refusal names the file and the line (only a file without a header has none), and the
/// column where the error is in one cell.
fn check_csv_error(e: &pddsim::io::measured::MeasuredError, text: &str) {
    let msg = e.to_string();
    assert!(msg.starts_with("fuzz.csv"), "{msg}");
    match e.line {
        Some(line) => assert!(msg.starts_with(&format!("fuzz.csv:{line}: ")), "{msg}"),
        None => assert!(matches!(*e.kind, ErrorKind::NoHeader), "no line: {msg}\n--- input:\n{text}"),
    }
    let in_a_cell = matches!(
        *e.kind,
        ErrorKind::MissingTime { .. }
            | ErrorKind::UnknownColumn { .. }
            | ErrorKind::DuplicateColumn { .. }
            | ErrorKind::NonNumeric { .. }
            | ErrorKind::NonFinite { .. }
            | ErrorKind::MissingTimeValue
            | ErrorKind::TimeBackwards { .. }
            | ErrorKind::DuplicateSample { .. }
            | ErrorKind::Unit { .. }
    );
    match &e.column {
        Some(c) => assert!(msg.contains(&format!("column `{c}`")), "{msg}"),
        None => assert!(!in_a_cell, "names no column: {msg}"),
    }
}

proptest! {
    #![proptest_config(config(CASES_JSON))]

    #[test]
    fn the_device_reader_never_panics_and_names_what_it_refuses(
        mutations in prop::collection::vec(mutation(), 1..4)
    ) {
        let mut text = REFERENCE_JSON.to_string();
        for m in &mutations {
            text = apply(&text, m, json_numbers, NASTY_JSON);
        }
        if let Err(e) = DeviceConfig::from_json_str(&text, "fuzz.json") {
            check_config_error(&e, &text);
        }
    }
}

proptest! {
    #![proptest_config(config(CASES_CSV))]

    #[test]
    fn the_csv_reader_never_panics_and_names_the_line_it_refuses(
        mutations in prop::collection::vec(mutation(), 1..4)
    ) {
        let mut text = common::fixture("data/measured_example.csv");
        for m in &mutations {
            text = apply(&text, m, csv_cells, NASTY_CSV);
        }
        match MeasuredRun::parse(&text, "fuzz.csv") {
            Err(e) => check_csv_error(&e, &text),
            Ok(run) => {
                // What it accepts is what the format promises: finite numbers, time in order.
                for ch in &run.channels {
                    prop_assert_eq!(ch.times_s.len(), ch.values.len());
                    prop_assert!(ch.times_s.iter().chain(&ch.values).all(|v| v.is_finite()), "{}", ch.name);
                    prop_assert!(ch.times_s.windows(2).all(|w| w[0] < w[1]), "{}", ch.name);
                }
            }
        }
    }
}

/// The mutations do what they say, so that the fuzzing above exercises them.
#[test]
fn the_mutations_change_the_texts_as_named() {
    let json = "{\"a\": {\"value\": 1.5, \"unit\": \"m\"}, \"b\": [2, -3e2]}";
    let spans = json_numbers(json);
    let values: Vec<&str> = spans.iter().map(|(p, q)| &json[*p..*q]).collect();
    assert_eq!(values, ["1.5", "2", "-3e2"]);
    assert_eq!(
        apply(json, &Mutation::Swap(0, 2), json_numbers, NASTY_JSON),
        "{\"a\": {\"value\": -3e2, \"unit\": \"m\"}, \"b\": [2, 1.5]}"
    );
    assert_eq!(apply(json, &Mutation::Replace(1, 0), json_numbers, NASTY_JSON), json.replace("[2,", "[1e400,"));
    assert!(apply(json, &Mutation::Bom(0), json_numbers, NASTY_JSON).starts_with('\u{feff}'));
    assert_eq!(apply(json, &Mutation::Truncate(5), json_numbers, NASTY_JSON), "{\"a\":");
    let csv = "time_s,p_gg_pa\n0,1e5\n0.001,2e5\n";
    assert_eq!(apply(csv, &Mutation::Swap(2, 4), csv_cells, NASTY_CSV), "time_s,p_gg_pa\n0.001,1e5\n0,2e5\n");
    assert_eq!(apply(csv, &Mutation::RepeatLine(1), csv_cells, NASTY_CSV), "time_s,p_gg_pa\n0,1e5\n0,1e5\n0.001,2e5\n");
    assert_eq!(apply(csv, &Mutation::DeleteLine(0), csv_cells, NASTY_CSV), "0,1e5\n0.001,2e5\n");
}
