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
        value: f64,
        unit: &'static str,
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
            ConfigError::OutOfRange { file, path, value, unit, allowed, description } => write!(
                f,
                "{file}: field `{path}`: {value} {unit} is out of range (allowed: {allowed} {unit}); {description}"
            ),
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

/// Edit distance, for "did you mean" suggestions.
fn levenshtein(a: &str, b: &str) -> usize {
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

/// Suggestion for a mistyped full path: a unique parameter with the same last segment, else the
/// closest full path.
pub(crate) fn suggest_path<'a>(path: &str, candidates: impl Iterator<Item = &'a str> + Clone) -> Option<String> {
    let leaf = path.rsplit('.').next().unwrap_or(path);
    let same_leaf: Vec<&str> = candidates.clone().filter(|c| c.rsplit('.').next() == Some(leaf)).collect();
    if same_leaf.len() == 1 {
        return Some(same_leaf[0].to_string());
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
