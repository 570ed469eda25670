//! Errors in device files and path access, and the "did you mean" suggestions they carry.

use std::fmt;

use serde_json::Value;

use super::units;

/// Everything that can be wrong with a device file or a path access. Every variant names the
/// file (`file`) and, where there is one, the dotted path of the field.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    Io {
        file: String,
        message: String,
    },
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// An object gives the same key twice; JSON readers disagree on which one wins, so
    /// neither is taken.
    DuplicateKey {
        file: String,
        path: String,
        line: usize,
        column: usize,
    },
    Missing {
        file: String,
        path: String,
    },
    Unknown {
        file: String,
        path: String,
        suggestion: Option<String>,
    },
    WrongType {
        file: String,
        path: String,
        expected: &'static str,
        found: &'static str,
    },
    NonFinite {
        file: String,
        path: &'static str,
    },
    OutOfRange {
        file: String,
        path: &'static str,
        /// In the SI unit `unit`.
        value: f64,
        unit: &'static str,
        /// The value and unit as written, when the unit is not the SI unit (boxed: it is rare,
        /// and keeps every `Result<_, ConfigError>` small).
        written: Option<Box<(f64, String)>>,
        allowed: String,
        description: &'static str,
    },
    BadUnit {
        file: String,
        path: &'static str,
        unit: String,
        expected: &'static str,
    },
    /// A well-typed value that is not allowed (format tag, switch value), with a suggestion.
    BadValue {
        file: String,
        path: String,
        message: String,
    },
    /// Values that are each in range but contradict each other.
    Inconsistent {
        file: String,
        paths: Vec<&'static str>,
        message: String,
    },
    /// `get`/`set` of a path that is not a parameter (or not a switch).
    UnknownParameter {
        file: String,
        path: String,
        suggestion: Option<String>,
    },
}

impl ConfigError {
    /// The dotted path the error is about, if any.
    pub fn path(&self) -> Option<&str> {
        match self {
            ConfigError::Io { .. } | ConfigError::Syntax { .. } => None,
            ConfigError::Missing { path, .. }
            | ConfigError::DuplicateKey { path, .. }
            | ConfigError::Unknown { path, .. }
            | ConfigError::WrongType { path, .. }
            | ConfigError::BadValue { path, .. }
            | ConfigError::UnknownParameter { path, .. } => Some(path),
            ConfigError::NonFinite { path, .. }
            | ConfigError::OutOfRange { path, .. }
            | ConfigError::BadUnit { path, .. } => Some(path),
            ConfigError::Inconsistent { paths, .. } => paths.first().copied(),
        }
    }

    /// The file (or source name) the error is about.
    pub fn file(&self) -> &str {
        match self {
            ConfigError::Io { file, .. }
            | ConfigError::Syntax { file, .. }
            | ConfigError::Missing { file, .. }
            | ConfigError::DuplicateKey { file, .. }
            | ConfigError::Unknown { file, .. }
            | ConfigError::WrongType { file, .. }
            | ConfigError::NonFinite { file, .. }
            | ConfigError::OutOfRange { file, .. }
            | ConfigError::BadUnit { file, .. }
            | ConfigError::BadValue { file, .. }
            | ConfigError::Inconsistent { file, .. }
            | ConfigError::UnknownParameter { file, .. } => file,
        }
    }
}

fn did_you_mean(f: &mut fmt::Formatter<'_>, suggestion: &Option<String>) -> fmt::Result {
    match suggestion {
        Some(s) => write!(f, "; did you mean `{s}`?"),
        None => Ok(()),
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { file, message } => write!(f, "{file}: cannot read: {message}"),
            ConfigError::Syntax { file, line, column, message } => {
                write!(f, "{file}:{line}:{column}: JSON syntax error at line {line}, column {column}: {message}")
            }
            ConfigError::DuplicateKey { file, path, line, column } => {
                write!(f, "{file}:{line}:{column}: duplicate key `{path}` (a key may appear once in an object)")
            }
            ConfigError::Missing { file, path } => write!(f, "{file}: missing field `{path}`"),
            ConfigError::Unknown { file, path, suggestion } => {
                write!(f, "{file}: unknown field `{path}`")?;
                did_you_mean(f, suggestion)
            }
            ConfigError::WrongType { file, path, expected, found } => {
                write!(f, "{file}: field `{path}`: expected {expected}, found {found}")
            }
            ConfigError::NonFinite { file, path } => {
                write!(f, "{file}: field `{path}`: value is not finite")
            }
            ConfigError::OutOfRange { file, path, value, unit, written, allowed, description } => {
                write!(f, "{file}: field `{path}`: ")?;
                match written.as_deref() {
                    Some((w, written_unit)) => {
                        write!(f, "{} ({})", with_unit(&shortest(*w), written_unit), with_unit(&rounded(*value), unit))?
                    }
                    None => f.write_str(&with_unit(&shortest(*value), unit))?,
                }
                let what = if allowed.starts_with("integer") && value.fract() != 0.0 {
                    "must be a whole number"
                } else {
                    "is out of range"
                };
                write!(f, " {what} (allowed: {}); {description}", with_unit(allowed, unit))
            }
            ConfigError::BadUnit { file, path, unit, expected } => write!(
                f,
                "{file}: field `{path}.unit`: `{unit}` cannot be converted to `{expected}` (accepted: {})",
                units::accepted(expected).iter().map(|u| format!("`{u}`")).collect::<Vec<_>>().join(", ")
            ),
            ConfigError::BadValue { file, path, message } => write!(f, "{file}: field `{path}`: {message}"),
            ConfigError::Inconsistent { file, paths, message } => write!(
                f,
                "{file}: inconsistent fields {}: {message}",
                paths.iter().map(|p| format!("`{p}`")).collect::<Vec<_>>().join(", ")
            ),
            ConfigError::UnknownParameter { file, path, suggestion } => {
                write!(f, "{file}: `{path}` is not a parameter of the device format")?;
                did_you_mean(f, suggestion)
            }
        }
    }
}

impl std::error::Error for ConfigError {}

/// `text unit`, or `text` alone for a dimensionless unit (`-`, `1`, empty): "0 -" reads as a
/// subtraction.
fn with_unit(text: &str, unit: &str) -> String {
    if matches!(unit.trim(), "" | "-" | "1") {
        text.to_string()
    } else {
        format!("{text} {unit}")
    }
}

/// The shortest text that reads back as `v` (as the user wrote it), with an exponent only
/// where plain digits would be long.
fn shortest(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-5..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `v` to 12 significant digits: a converted value without the round-off of the conversion
/// (-300 degC is -26.85 K, not -26.850000000000023 K).
fn rounded(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    shortest(format!("{v:.11e}").parse().unwrap_or(v))
}

/// Edit distance, for "did you mean" suggestions.
pub(crate) fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = Vec::with_capacity(b.len() + 1);
        cur.push(i + 1);
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The closest candidate, if it is close enough to be a plausible typo.
pub(crate) fn suggest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<String> {
    let lower = word.to_lowercase();
    let candidates: Vec<&str> = candidates.into_iter().collect();
    // An abbreviation (`legacy` for `legacy_pressure`) is a plausible slip when unambiguous.
    let prefixed: Vec<&str> =
        candidates.iter().copied().filter(|c| word.len() >= 3 && c.to_lowercase().starts_with(&lower)).collect();
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let d = if c.to_lowercase() == lower { 0 } else { levenshtein(word, c) };
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    let limit = (word.chars().count() / 3).max(2);
    best.filter(|(d, _)| *d <= limit)
        .map(|(_, c)| c.to_string())
        .or_else(|| (prefixed.len() == 1).then(|| prefixed[0].to_string()))
}

/// Suggestion for a mistyped full path: a unique parameter with the same last segment (in any
/// case: `cd` for `gas_generator.orifices.Cd`), else the closest full path.
pub(crate) fn suggest_path<'a>(path: &str, candidates: impl Iterator<Item = &'a str> + Clone) -> Option<String> {
    let leaf = path.rsplit('.').next().unwrap_or(path);
    let leaf_of = |c: &str| c.rsplit('.').next().map(str::to_string);
    let same_leaf: Vec<&str> = candidates.clone().filter(|c| leaf_of(c).as_deref() == Some(leaf)).collect();
    if same_leaf.len() == 1 {
        return Some(same_leaf[0].to_string());
    }
    let same_leaf_any_case: Vec<&str> =
        candidates.clone().filter(|c| leaf_of(c).is_some_and(|l| l.eq_ignore_ascii_case(leaf))).collect();
    if same_leaf.is_empty() && same_leaf_any_case.len() == 1 {
        return Some(same_leaf_any_case[0].to_string());
    }
    suggest(path, candidates)
}

/// How a JSON value is named in messages (`expected a number, found a string`).
pub(crate) fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}
