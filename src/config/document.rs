//! The device document: a `pddsim-device/1` file as written, validated against the schema,
//! with every parameter and switch addressable by its dotted path.
//!
//! [`DeviceConfig`] keeps the JSON as the user wrote it (units, descriptions, sources and `_`
//! comments), so a file round-trips exactly and an archive stores what was written; `get`/`set`
//! read and write a parameter in SI by path, which fitting and sweeps use.

use std::cell::RefCell;
use std::path::Path;

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};

use super::device::TestKind;
use super::effects::{effect_spec, EFFECTS};
use super::error::{suggest, suggest_path, type_name, ConfigError};
use super::schema::{option_spec, spec, Device, OptionKind, OptionSpec, ParamSpec, When, OPTIONS, SCHEMA};
use super::units;
use super::{FORMAT, REFERENCE_JSON, REFERENCE_SOURCE};

/// Keys of a parameter object besides `value` and `unit`.
const PARAM_KEYS: &[&str] = &["value", "unit", "description", "source"];

/// Top-level metadata keys.
const META_KEYS: &[&str] = &["format", "name", "description"];

/// Follows a dotted path; on failure returns the path down to the first missing key.
pub(super) fn lookup<'a>(root: &'a Value, path: &str) -> Result<&'a Value, String> {
    let mut node = root;
    let mut end = 0;
    for seg in path.split('.') {
        end += seg.len();
        node = node.as_object().and_then(|m| m.get(seg)).ok_or_else(|| path[..end].to_string())?;
        end += 1;
    }
    Ok(node)
}

pub(super) fn lookup_mut<'a>(root: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    let mut node = root;
    for seg in path.split('.') {
        node = node.as_object_mut()?.get_mut(seg)?;
    }
    Some(node)
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Keys a group may contain, from the schema: the next segment of every path below `prefix`.
fn children(prefix: &str) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    if prefix.is_empty() {
        out.extend_from_slice(META_KEYS);
    }
    let all = SCHEMA.iter().map(|s| s.path).chain(OPTIONS.iter().map(|o| o.path));
    for p in all {
        let rest = if prefix.is_empty() { Some(p) } else { p.strip_prefix(prefix).and_then(|r| r.strip_prefix('.')) };
        if let Some(rest) = rest {
            let seg = rest.split('.').next().unwrap_or(rest);
            if !out.contains(&seg) {
                out.push(seg);
            }
        }
    }
    out
}

/// Keys starting with `_` are comments, ignored anywhere (and kept on write-back).
fn is_comment(key: &str) -> bool {
    key.starts_with('_')
}

/// The value of one parameter as written and converted.
struct ParamValue {
    written_value: f64,
    written_unit: String,
    si: f64,
}

/// One parameter, as listed by [`DeviceConfig::resolved`] for archives.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedParam {
    pub path: &'static str,
    /// Value in `unit` (SI).
    pub value: f64,
    pub unit: &'static str,
    /// The value and unit as written in the file.
    pub written_value: f64,
    pub written_unit: String,
    /// The file's description if it has one, else the schema's.
    pub description: String,
    /// The file's `source` entry ("" when absent).
    pub source: String,
}

/// A switch value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OptionValue {
    Bool(bool),
    Choice(String),
}

/// A validated device file. Every parameter it holds is present, well typed, in a known unit and
/// in range, and the whole passes [`Device::from_config`].
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceConfig {
    source: String,
    root: Value,
}

impl DeviceConfig {
    /// Parses and validates a device file; `source` names it in messages (a path, or
    /// [`REFERENCE_SOURCE`]).
    ///
    /// A UTF-8 byte-order mark at the start (which some Windows editors write) is skipped, and
    /// an object that gives a key twice is refused: JSON leaves open which one counts.
    pub fn from_json_str(text: &str, source: &str) -> Result<DeviceConfig, ConfigError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let root = parse_json_without_duplicate_keys(text, source)?;
        DeviceConfig::from_value(root, source)
    }

    /// Validates a document already in memory (e.g. the reference edited into another test
    /// configuration).
    pub fn from_value(root: Value, source: &str) -> Result<DeviceConfig, ConfigError> {
        let cfg = DeviceConfig { source: source.to_string(), root };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and parses a device file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<DeviceConfig, ConfigError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Io { file: name.clone(), message: e.to_string() })?;
        DeviceConfig::from_json_str(&text, &name)
    }

    /// The embedded reference device.
    pub fn reference() -> DeviceConfig {
        // The embedded file is checked by the tests, so failing here is a build defect.
        DeviceConfig::from_json_str(REFERENCE_JSON, REFERENCE_SOURCE)
            .unwrap_or_else(|e| panic!("embedded reference device is invalid: {e}"))
    }

    /// The file path or source name given at parse time.
    pub fn source_name(&self) -> &str {
        &self.source
    }

    pub fn name(&self) -> &str {
        self.root.get("name").and_then(Value::as_str).unwrap_or("")
    }

    pub fn description(&self) -> &str {
        self.root.get("description").and_then(Value::as_str).unwrap_or("")
    }

    /// The document as written (kept in sync by `set`).
    pub fn as_value(&self) -> &Value {
        &self.root
    }

    /// The document as pretty JSON; parsing it gives back an identical configuration.
    pub fn to_json(&self) -> String {
        // Serialising a `Value` cannot fail: its map keys are strings.
        let mut s = serde_json::to_string_pretty(&self.root).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The test configuration.
    pub fn test_kind(&self) -> TestKind {
        let kind = lookup(&self.root, "test.kind").ok().and_then(Value::as_str).unwrap_or("");
        TestKind::from_name(kind).unwrap_or(TestKind::Deployment)
    }

    fn applies(&self, s: &ParamSpec) -> bool {
        match s.when {
            When::Effect(name) => self.effect_present(name),
            when => when.applies(self.test_kind()),
        }
    }

    /// Whether the file holds the group `effects.<name>` (the effect is on).
    pub(super) fn effect_present(&self, name: &str) -> bool {
        self.root.get("effects").and_then(|e| e.get(name)).is_some()
    }

    /// Names of the effects present, in [`EFFECTS`] order.
    pub fn effects_on(&self) -> Vec<&'static str> {
        EFFECTS.iter().filter(|e| self.effect_present(e.name)).map(|e| e.name).collect()
    }

    fn unknown_effect(&self, name: &str) -> ConfigError {
        ConfigError::Unknown {
            file: self.source.clone(),
            path: format!("effects.{name}"),
            suggestion: suggest(name, EFFECTS.iter().map(|e| e.name)),
        }
    }

    /// Switches the effect on with every parameter at its start value (SI); re-validates;
    /// unchanged on error. An effect already on is reset to its start values.
    pub fn enable_effect(&mut self, name: &str) -> Result<(), ConfigError> {
        let effect = effect_spec(name).ok_or_else(|| self.unknown_effect(name))?;
        let mut group = Map::new();
        for p in effect.parameters {
            let s = spec(p.path).ok_or_else(|| self.unknown_parameter(p.path))?;
            let key = p.path.rsplit('.').next().unwrap_or(p.path);
            let mut param = Map::new();
            param.insert("value".to_string(), Value::from(p.start_si));
            param.insert("unit".to_string(), Value::from(s.unit));
            group.insert(key.to_string(), Value::Object(param));
        }
        let mut root = self.root.clone();
        let Some(top) = root.as_object_mut() else {
            return Err(ConfigError::WrongType {
                file: self.source.clone(),
                path: "(document)".to_string(),
                expected: "an object",
                found: type_name(&root),
            });
        };
        let effects = top.entry("effects").or_insert_with(|| Value::Object(Map::new()));
        let Some(effects) = effects.as_object_mut() else {
            return Err(ConfigError::WrongType {
                file: self.source.clone(),
                path: "effects".to_string(),
                expected: "an object (a group)",
                found: "another value",
            });
        };
        effects.insert(name.to_string(), Value::Object(group));
        *self = DeviceConfig::from_value(root, &self.source)?;
        Ok(())
    }

    /// Switches the effect off (removes its group; the `effects` group too when it is left
    /// empty, so enabling and disabling gives back the document as it was). An effect that is
    /// off stays off.
    pub fn disable_effect(&mut self, name: &str) -> Result<(), ConfigError> {
        effect_spec(name).ok_or_else(|| self.unknown_effect(name))?;
        let mut root = self.root.clone();
        if let Some(top) = root.as_object_mut() {
            let now_empty = match top.get_mut("effects").and_then(Value::as_object_mut) {
                Some(effects) => {
                    effects.remove(name);
                    effects.iter().all(|(k, _)| is_comment(k))
                }
                None => false,
            };
            if now_empty && top.get("effects").and_then(Value::as_object).is_some_and(|e| e.is_empty()) {
                top.remove("effects");
            }
        }
        *self = DeviceConfig::from_value(root, &self.source)?;
        Ok(())
    }

    /// The parameters this configuration holds (those of the schema that apply to its test
    /// kind, and those of the effects it holds), in file order.
    pub fn paths(&self) -> Vec<&'static ParamSpec> {
        SCHEMA.iter().filter(|s| self.applies(s)).collect()
    }

    fn unknown_parameter(&self, path: &str) -> ConfigError {
        ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, SCHEMA.iter().map(|s| s.path)),
        }
    }

    /// A parameter's value in its SI unit.
    pub fn get(&self, path: &str) -> Result<f64, ConfigError> {
        let s = spec(path).ok_or_else(|| self.unknown_parameter(path))?;
        Ok(self.read_param(s)?.si)
    }

    /// Sets a parameter to `value_si` (in its SI unit), after checking it is finite and in
    /// range. The file then holds the value in SI with its SI unit, keeping its description and
    /// source. Cross-parameter consistency is checked by [`Device::from_config`], so a sweep may
    /// pass through intermediate states.
    pub fn set(&mut self, path: &str, value_si: f64) -> Result<(), ConfigError> {
        let s = spec(path).ok_or_else(|| self.unknown_parameter(path))?;
        self.check_value(s, value_si, None)?;
        if !self.applies(s) {
            return Err(ConfigError::Missing { file: self.source.clone(), path: path.to_string() });
        }
        let number = if s.range.integer {
            // In range, so a small whole number: exact as an integer.
            Value::from(value_si as i64)
        } else {
            Value::from(value_si)
        };
        let file = self.source.clone();
        let node = lookup_mut(&mut self.root, path).and_then(Value::as_object_mut);
        let Some(obj) = node else {
            return Err(ConfigError::Missing { file, path: path.to_string() });
        };
        obj.insert("value".to_string(), number);
        obj.insert("unit".to_string(), Value::from(s.unit));
        Ok(())
    }

    /// Records where a parameter's value comes from: its `source` becomes `text`, and a missing
    /// `description` is filled from the schema (a switched-on effect's parameters have none), so
    /// a file a fit writes says of each value what `pdd check --write` says of an edit.
    pub fn set_source(&mut self, path: &str, text: &str) -> Result<(), ConfigError> {
        let s = spec(path).ok_or_else(|| self.unknown_parameter(path))?;
        let file = self.source.clone();
        let Some(obj) = lookup_mut(&mut self.root, path).and_then(Value::as_object_mut) else {
            return Err(ConfigError::Missing { file, path: path.to_string() });
        };
        if obj.get("description").and_then(Value::as_str).is_none_or(str::is_empty) {
            obj.insert("description".to_string(), Value::from(s.description));
        }
        obj.insert("source".to_string(), Value::from(text));
        Ok(())
    }

    /// Renames the device and replaces its description (the document's `name` and
    /// `description`).
    pub fn set_name_and_description(&mut self, name: &str, description: &str) {
        if let Some(top) = self.root.as_object_mut() {
            top.insert("name".to_string(), Value::from(name));
            top.insert("description".to_string(), Value::from(description));
        }
    }

    /// A parameter's `source` text as written in the file ("" when it has none).
    pub fn source_of(&self, path: &str) -> &str {
        lookup(&self.root, path).ok().and_then(|n| n.get("source")).and_then(Value::as_str).unwrap_or("")
    }

    /// A switch's value.
    pub fn get_option(&self, path: &str) -> Result<OptionValue, ConfigError> {
        let o = option_spec(path).ok_or_else(|| ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, OPTIONS.iter().map(|o| o.path)),
        })?;
        self.read_option(o)
    }

    /// Sets a switch. Unlike `set`, the whole configuration is re-validated and left unchanged
    /// on error, because a switch changes which fields must exist (a closed bomb needs its
    /// tank); to change `test.kind` to or from `closed_bomb`, edit the document and use
    /// [`DeviceConfig::from_value`].
    pub fn set_option(&mut self, path: &str, value: OptionValue) -> Result<(), ConfigError> {
        let o = option_spec(path).ok_or_else(|| ConfigError::UnknownParameter {
            file: self.source.clone(),
            path: path.to_string(),
            suggestion: suggest_path(path, OPTIONS.iter().map(|o| o.path)),
        })?;
        let v = match value {
            OptionValue::Bool(b) => Value::Bool(b),
            OptionValue::Choice(c) => Value::String(c),
        };
        self.check_option(o, &v)?;
        let (group, key) = path.rsplit_once('.').unwrap_or(("", path));
        let mut root = self.root.clone();
        let Some(m) = lookup_mut(&mut root, group).and_then(Value::as_object_mut) else {
            return Err(ConfigError::Missing { file: self.source.clone(), path: group.to_string() });
        };
        m.insert(key.to_string(), v);
        *self = DeviceConfig::from_value(root, &self.source)?;
        Ok(())
    }

    /// A parameter's value and unit as the file writes them (the unit it was read in).
    pub(super) fn written(&self, path: &str) -> Option<(f64, String)> {
        let pv = self.read_param(spec(path)?).ok()?;
        Some((pv.written_value, pv.written_unit))
    }

    /// Every parameter with its SI value, unit, description and source, for archives.
    pub fn resolved(&self) -> Result<Vec<ResolvedParam>, ConfigError> {
        self.paths()
            .into_iter()
            .map(|s| {
                let pv = self.read_param(s)?;
                let text = |key: &str| {
                    lookup(&self.root, s.path).ok().and_then(|n| n.get(key)).and_then(Value::as_str).map(str::to_string)
                };
                Ok(ResolvedParam {
                    path: s.path,
                    value: pv.si,
                    unit: s.unit,
                    written_value: pv.written_value,
                    written_unit: pv.written_unit,
                    description: text("description").unwrap_or_else(|| s.description.to_string()),
                    source: text("source").unwrap_or_default(),
                })
            })
            .collect()
    }

    // ---- validation ----------------------------------------------------------------------

    fn validate(&self) -> Result<(), ConfigError> {
        let file = || self.source.clone();
        if !self.root.is_object() {
            return Err(ConfigError::WrongType {
                file: file(),
                path: "(document)".to_string(),
                expected: "an object",
                found: type_name(&self.root),
            });
        }
        // Unknown keys first: a typo shows up as both unknown and missing, and the unknown one
        // carries the suggestion.
        self.check_unknown(&self.root, "")?;
        match self.root.get("format") {
            None => return Err(ConfigError::Missing { file: file(), path: "format".to_string() }),
            Some(Value::String(s)) if s == FORMAT => {}
            Some(Value::String(s)) => {
                return Err(ConfigError::BadValue {
                    file: file(),
                    path: "format".to_string(),
                    message: format!("`{s}` is not a supported format (expected `{FORMAT}`)"),
                })
            }
            Some(v) => {
                return Err(ConfigError::WrongType {
                    file: file(),
                    path: "format".to_string(),
                    expected: "a string",
                    found: type_name(v),
                })
            }
        }
        for (key, required) in [("name", true), ("description", false)] {
            match self.root.get(key) {
                None if required => return Err(ConfigError::Missing { file: file(), path: key.to_string() }),
                None | Some(Value::String(_)) => {}
                Some(v) => {
                    return Err(ConfigError::WrongType {
                        file: file(),
                        path: key.to_string(),
                        expected: "a string",
                        found: type_name(v),
                    })
                }
            }
        }
        for o in OPTIONS {
            self.read_option(o)?;
        }
        let closed_bomb = self.test_kind() == TestKind::ClosedBomb;
        if !closed_bomb && lookup(&self.root, "test.closed_bomb").is_ok() {
            return Err(ConfigError::BadValue {
                file: file(),
                path: "test.closed_bomb".to_string(),
                message: "the tank group is allowed only when `test.kind` is \"closed_bomb\"".to_string(),
            });
        }
        for effect in EFFECTS {
            if self.effect_present(effect.name) && !(effect.applies)(self.test_kind()) {
                return Err(ConfigError::BadValue {
                    file: file(),
                    path: format!("effects.{}", effect.name),
                    message: format!("the effect has nothing to act on in a {} test", self.test_kind()),
                });
            }
        }
        for s in self.paths() {
            self.read_param(s)?;
        }
        Device::from_config(self).map(|_| ())
    }

    fn check_unknown(&self, node: &Value, prefix: &str) -> Result<(), ConfigError> {
        let Some(map) = node.as_object() else {
            return Ok(());
        };
        let known = children(prefix);
        for (key, value) in map {
            if is_comment(key) {
                continue;
            }
            let path = join(prefix, key);
            if !known.contains(&key.as_str()) {
                return Err(ConfigError::Unknown {
                    file: self.source.clone(),
                    path,
                    suggestion: suggest(key, known.iter().copied()),
                });
            }
            if spec(&path).is_some() {
                self.check_param_keys(value, &path)?;
            } else if option_spec(&path).is_none() && !(prefix.is_empty() && META_KEYS.contains(&key.as_str())) {
                if !value.is_object() {
                    return Err(ConfigError::WrongType {
                        file: self.source.clone(),
                        path,
                        expected: "an object (a group)",
                        found: type_name(value),
                    });
                }
                self.check_unknown(value, &path)?;
            }
        }
        Ok(())
    }

    fn check_param_keys(&self, value: &Value, path: &str) -> Result<(), ConfigError> {
        let Some(map) = value.as_object() else {
            return Err(ConfigError::WrongType {
                file: self.source.clone(),
                path: path.to_string(),
                expected: "an object {\"value\": number, \"unit\": string}",
                found: type_name(value),
            });
        };
        for key in map.keys() {
            if !is_comment(key) && !PARAM_KEYS.contains(&key.as_str()) {
                return Err(ConfigError::Unknown {
                    file: self.source.clone(),
                    path: join(path, key),
                    suggestion: suggest(key, PARAM_KEYS.iter().copied()),
                });
            }
        }
        Ok(())
    }

    /// Checks an SI value against the parameter's range; `written` is the value and unit as the
    /// file gives them, named in the message when the unit is not the SI unit.
    fn check_value(&self, s: &'static ParamSpec, si: f64, written: Option<(f64, &str)>) -> Result<(), ConfigError> {
        if !si.is_finite() {
            return Err(ConfigError::NonFinite { file: self.source.clone(), path: s.path });
        }
        if !s.range.contains(si) {
            let written = written
                .filter(|(_, unit)| {
                    units::to_si(1.0, unit, s.unit) != Some(1.0) || units::to_si(0.0, unit, s.unit) != Some(0.0)
                })
                .map(|(v, unit)| Box::new((v, unit.to_string())));
            return Err(ConfigError::OutOfRange {
                file: self.source.clone(),
                path: s.path,
                value: si,
                unit: s.unit,
                written,
                allowed: s.range.describe(),
                description: s.description,
            });
        }
        Ok(())
    }

    fn read_param(&self, s: &'static ParamSpec) -> Result<ParamValue, ConfigError> {
        let file = || self.source.clone();
        let node = lookup(&self.root, s.path).map_err(|path| ConfigError::Missing { file: file(), path })?;
        let map: &Map<String, Value> = node.as_object().ok_or_else(|| ConfigError::WrongType {
            file: file(),
            path: s.path.to_string(),
            expected: "an object {\"value\": number, \"unit\": string}",
            found: type_name(node),
        })?;
        let field =
            |key: &str| map.get(key).ok_or_else(|| ConfigError::Missing { file: file(), path: join(s.path, key) });
        let wrong = |key: &str, expected: &'static str, v: &Value| ConfigError::WrongType {
            file: file(),
            path: join(s.path, key),
            expected,
            found: type_name(v),
        };
        let v = field("value")?;
        let written_value = v.as_f64().ok_or_else(|| wrong("value", "a number", v))?;
        let u = field("unit")?;
        let written_unit = u.as_str().ok_or_else(|| wrong("unit", "a string", u))?;
        for key in ["description", "source"] {
            if let Some(t) = map.get(key) {
                if !t.is_string() {
                    return Err(wrong(key, "a string", t));
                }
            }
        }
        let si = units::to_si(written_value, written_unit, s.unit).ok_or_else(|| ConfigError::BadUnit {
            file: file(),
            path: s.path,
            unit: written_unit.to_string(),
            expected: s.unit,
        })?;
        self.check_value(s, si, Some((written_value, written_unit)))?;
        Ok(ParamValue { written_value, written_unit: written_unit.to_string(), si })
    }

    fn check_option(&self, o: &OptionSpec, v: &Value) -> Result<(), ConfigError> {
        let wrong = |expected| ConfigError::WrongType {
            file: self.source.clone(),
            path: o.path.to_string(),
            expected,
            found: type_name(v),
        };
        match o.kind {
            OptionKind::Bool => v.as_bool().map(|_| ()).ok_or_else(|| wrong("a boolean")),
            OptionKind::Choice(allowed) => {
                let s = v.as_str().ok_or_else(|| wrong("a string"))?;
                if allowed.contains(&s) {
                    return Ok(());
                }
                let mut message = format!(
                    "`{s}` is not one of {}",
                    allowed.iter().map(|a| format!("\"{a}\"")).collect::<Vec<_>>().join(", ")
                );
                if let Some(sug) = suggest(s, allowed.iter().copied()) {
                    message.push_str(&format!("; did you mean \"{sug}\"?"));
                }
                Err(ConfigError::BadValue { file: self.source.clone(), path: o.path.to_string(), message })
            }
        }
    }

    fn read_option(&self, o: &OptionSpec) -> Result<OptionValue, ConfigError> {
        let v = lookup(&self.root, o.path).map_err(|path| ConfigError::Missing { file: self.source.clone(), path })?;
        self.check_option(o, v)?;
        Ok(match v {
            Value::Bool(b) => OptionValue::Bool(*b),
            other => OptionValue::Choice(other.as_str().unwrap_or("").to_string()),
        })
    }
}

/// Parses JSON like `serde_json::from_str::<Value>`, but refuses an object with a repeated
/// key, naming its dotted path and the line and column where the repeat is.
fn parse_json_without_duplicate_keys(text: &str, source: &str) -> Result<Value, ConfigError> {
    let duplicate = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let parsed = JsonNode { path: String::new(), duplicate: &duplicate }.deserialize(&mut de).and_then(|v| {
        de.end()?;
        Ok(v)
    });
    parsed.map_err(|e| match duplicate.into_inner() {
        Some(path) => ConfigError::DuplicateKey { file: source.to_string(), path, line: e.line(), column: e.column() },
        None => ConfigError::Syntax {
            file: source.to_string(),
            line: e.line(),
            column: e.column(),
            message: strip_position(&e.to_string()),
        },
    })
}

/// One JSON value at `path` (dotted, `[i]` for array items); records the path of a repeated
/// key in `duplicate` and stops there.
struct JsonNode<'a> {
    path: String,
    duplicate: &'a RefCell<Option<String>>,
}

impl JsonNode<'_> {
    fn child(&self, path: String) -> Self {
        JsonNode { path, duplicate: self.duplicate }
    }
}

impl<'de> DeserializeSeed<'de> for JsonNode<'_> {
    type Value = Value;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

// The conversions are those of serde_json's own `Value` visitor, so a file parses to the very
// value it did before duplicate keys were checked.
impl<'de> Visitor<'de> for JsonNode<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }

    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Number::from_f64(v).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }

    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(self.child(format!("{}[{}]", self.path, items.len())))? {
            items.push(item);
        }
        Ok(Value::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = join(&self.path, &key);
            if out.contains_key(&key) {
                let message = format!("duplicate key `{path}`");
                *self.duplicate.borrow_mut() = Some(path);
                return Err(serde::de::Error::custom(message));
            }
            let value = map.next_value_seed(self.child(path))?;
            out.insert(key, value);
        }
        Ok(Value::Object(out))
    }
}

/// serde_json appends " at line L column C"; the position is reported separately.
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}
