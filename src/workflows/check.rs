//! Device input before a run: `pdd run --set PATH=VALUE[UNIT]` (a parameter or switch of the
//! file replaced from the command line, through the config layer's paths, and validated as the
//! file is), and `pdd check` (every error of a file at once, not only the first).
//!
//! The config layer stops at the first error. To find the others, [`check_document`] repairs
//! each error it finds (a misspelt key renamed to its suggestion, an unknown key dropped, a bad
//! value replaced by the reference device's, or by an in-range placeholder where the reference
//! has none) and validates again, until the document passes or an error cannot be repaired
//! (a JSON syntax error, or the same error again).

use serde_json::{Map, Value};

use crate::config::{
    effect_spec, option_spec, spec, ConfigError, DeviceConfig, OptionKind, Range, FORMAT, REFERENCE_JSON, SCHEMA,
};

/// Most repairs [`check_document`] makes before it stops (a file has about 100 fields).
const MAX_REPAIRS: usize = 500;

/// A device document with edits applied, ready to run.
#[derive(Debug, Clone)]
pub struct EditedInput {
    /// The document as it is run: the file's text when there were no edits, else the edited
    /// document (what the archive records as its input).
    pub json: String,
    /// Where it came from: the file (or the embedded reference), and the edits.
    pub source: String,
    pub config: DeviceConfig,
}

/// Splits `2.5mm` into the number and the unit written after it (`None` when there is none).
pub(crate) fn split_number(text: &str) -> Option<(f64, Option<&str>)> {
    let text = text.trim();
    // The longest prefix that reads as a number: `1e-3m` is 1e-3 in m, `5mm` is 5 in mm.
    let end =
        (1..=text.len()).rev().filter(|&i| text.is_char_boundary(i)).find(|&i| text[..i].parse::<f64>().is_ok())?;
    let value = text[..end].parse::<f64>().ok()?;
    let unit = text[end..].trim();
    Some((value, (!unit.is_empty()).then_some(unit)))
}

/// Puts `value` at the dotted `path` of `root`, creating the groups on the way.
fn put(root: &mut Value, path: &str, value: Value) -> bool {
    let mut node = root;
    let mut segments = path.split('.').peekable();
    while let Some(seg) = segments.next() {
        let Some(map) = node.as_object_mut() else {
            return false;
        };
        if segments.peek().is_none() {
            map.insert(seg.to_string(), value);
            return true;
        }
        node = map.entry(seg.to_string()).or_insert_with(|| Value::Object(Map::new()));
    }
    false
}

fn get<'a>(root: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(root, |node, seg| node.as_object()?.get(seg))
}

fn remove(root: &mut Value, path: &str) -> Option<Value> {
    let (parent, key) = match path.rsplit_once('.') {
        Some((p, k)) => (p, k),
        None => ("", path),
    };
    let node = if parent.is_empty() {
        Some(root)
    } else {
        parent.split('.').try_fold(root, |node, seg| node.as_object_mut()?.get_mut(seg))
    };
    node?.as_object_mut()?.remove(key)
}

/// Applies one `PATH=VALUE[UNIT]` edit to a document. A parameter's value without a unit is in
/// its SI unit (as [`DeviceConfig::set`] takes it); its description and source are kept. A
/// switch takes `true`/`false` or one of its choices. Only the syntax and the path are checked
/// here; the value is validated with the whole document. Messages name `source`, the file
/// being edited (the paths themselves are checked against `cfg_for_suggestions`).
pub fn apply_set(root: &mut Value, arg: &str, cfg_for_suggestions: &DeviceConfig, source: &str) -> Result<(), String> {
    let usage = || format!("--set {arg}: expected PATH=VALUE[UNIT], e.g. gas_generator.orifices.D_orifice=2.5mm");
    let (path, text) = arg.split_once('=').ok_or_else(usage)?;
    let (path, text) = (path.trim(), text.trim());
    if path.is_empty() || text.is_empty() {
        return Err(usage());
    }
    if let Some(s) = spec(path) {
        // A parameter of an effect the document does not have switches the effect on, with its
        // other parameters at the library's start values (docs/effects.md).
        if let Some(effect) = path.strip_prefix("effects.").and_then(|r| r.split('.').next()).and_then(effect_spec) {
            if get(root, &format!("effects.{}", effect.name)).is_none() {
                for p in effect.parameters {
                    let unit = spec(p.path).map_or("", |s| s.unit);
                    put(root, p.path, serde_json::json!({"value": p.start_si, "unit": unit}));
                }
            }
        }
        let (value, unit) = split_number(text)
            .ok_or_else(|| format!("--set {arg}: `{text}` is not a number with an optional unit (e.g. 2.5mm)"))?;
        let mut object = get(root, path).and_then(Value::as_object).cloned().unwrap_or_default();
        object.insert("value".to_string(), Value::from(value));
        object.insert("unit".to_string(), Value::from(unit.unwrap_or(s.unit)));
        put(root, path, Value::Object(object));
        return Ok(());
    }
    if let Some(o) = option_spec(path) {
        let value = match o.kind {
            OptionKind::Bool => match text {
                "true" => Value::Bool(true),
                "false" => Value::Bool(false),
                _ => return Err(format!("--set {arg}: the switch `{path}` takes true or false")),
            },
            OptionKind::Choice(_) => Value::from(text),
        };
        if !put(root, path, value) {
            return Err(format!("--set {arg}: `{path}` cannot be set in this document"));
        }
        return Ok(());
    }
    // Not a path of the format: the config layer's message, with its suggestion.
    match cfg_for_suggestions.get(path) {
        // The suggestions come from the reference device; the file is the user's.
        Err(ConfigError::UnknownParameter { path, suggestion, .. }) => Err(format!(
            "--set {arg}: {}",
            ConfigError::UnknownParameter { file: source.to_string(), path, suggestion }
        )),
        Err(e) => Err(format!("--set {arg}: {e}")),
        Ok(_) => Err(usage()),
    }
}

/// The document of a file's text, as far as it is valid JSON (a syntax error is returned as
/// the config layer reports it).
fn document(text: &str, source: &str) -> Result<Value, ConfigError> {
    match DeviceConfig::from_json_str(text, source) {
        Ok(cfg) => Ok(cfg.as_value().clone()),
        Err(e @ (ConfigError::Syntax { .. } | ConfigError::Io { .. })) => Err(e),
        Err(e) => serde_json::from_str(text.trim_start_matches('\u{feff}')).map_err(|_| e),
    }
}

/// The name a document edited by `sets` goes by in messages and archives.
fn edited_source(source: &str, sets: &[String]) -> String {
    if sets.is_empty() {
        source.to_string()
    } else {
        format!("{source} with --set {}", sets.join(" --set "))
    }
}

/// Reads a device file's text with the `--set` edits applied and validates the result as a
/// file is validated (the messages name the file and the edits).
pub fn load_edited(text: &str, source: &str, sets: &[String]) -> Result<EditedInput, String> {
    if sets.is_empty() {
        let config = DeviceConfig::from_json_str(text, source).map_err(|e| e.to_string())?;
        return Ok(EditedInput { json: text.to_string(), source: source.to_string(), config });
    }
    let mut root = document(text, source).map_err(|e| e.to_string())?;
    let reference = DeviceConfig::reference();
    for arg in sets {
        apply_set(&mut root, arg, &reference, source)?;
    }
    let source = edited_source(source, sets);
    let config = DeviceConfig::from_value(root, &source).map_err(|e| e.to_string())?;
    Ok(EditedInput { json: config.to_json(), source, config })
}

/// A value inside `range`, for a parameter the reference device does not hold.
fn in_range(range: &Range) -> f64 {
    [1.0, range.min, range.max, 0.5 * (range.min + range.max), range.min + 1.0]
        .into_iter()
        .find(|v| v.is_finite() && range.contains(*v))
        .unwrap_or(1.0)
}

/// What stands in for a bad or missing node at `path`: the reference device's, else an
/// in-range placeholder (a closed bomb's tank), else an empty group.
fn stand_in(reference: &Value, path: &str) -> Value {
    if let Some(v) = get(reference, path) {
        return v.clone();
    }
    match path {
        "format" => return Value::from(FORMAT),
        "name" => return Value::from("unnamed"),
        _ => {}
    }
    if let Some(s) = spec(path) {
        let mut object = Map::new();
        object.insert("value".to_string(), Value::from(in_range(&s.range)));
        object.insert("unit".to_string(), Value::from(s.unit));
        return Value::Object(object);
    }
    let mut group = Value::Object(Map::new());
    let prefix = format!("{path}.");
    for s in SCHEMA.iter().filter(|s| s.path.starts_with(&prefix)) {
        put(&mut group, &s.path[prefix.len()..], stand_in(reference, s.path));
    }
    group
}

/// The parameter a field path belongs to (`a.b.D.value` -> `a.b.D`), or the path itself.
fn owning_parameter(path: &str) -> &str {
    match path.rsplit_once('.') {
        Some((parent, _)) if spec(parent).is_some() => parent,
        _ => path,
    }
}

/// Changes `root` so that `error` no longer applies; false when it cannot be repaired.
fn repair(root: &mut Value, reference: &Value, error: &ConfigError) -> bool {
    let replace = |root: &mut Value, path: &str| put(root, path, stand_in(reference, path));
    match error {
        // A repeated key is found while parsing the text, before any value can be edited.
        ConfigError::Io { .. }
        | ConfigError::Syntax { .. }
        | ConfigError::DuplicateKey { .. }
        | ConfigError::UnknownParameter { .. } => false,
        ConfigError::Unknown { path, suggestion, .. } => {
            let Some(value) = remove(root, path) else {
                return false;
            };
            // A misspelt key: its content is checked under the name it was meant to have.
            if let Some(name) = suggestion {
                let target = match path.rsplit_once('.') {
                    Some((parent, _)) => format!("{parent}.{name}"),
                    None => name.clone(),
                };
                if get(root, &target).is_none() {
                    put(root, &target, value);
                }
            }
            true
        }
        ConfigError::WrongType { path, .. } if path == "(document)" => false,
        ConfigError::WrongType { path, .. } if path.ends_with(".description") || path.ends_with(".source") => {
            remove(root, path).is_some()
        }
        ConfigError::Missing { path, .. }
        | ConfigError::WrongType { path, .. }
        | ConfigError::BadValue { path, .. } => {
            if path == "test.closed_bomb" && get(root, path).is_some() {
                return remove(root, path).is_some();
            }
            replace(root, owning_parameter(path))
        }
        ConfigError::NonFinite { path, .. }
        | ConfigError::OutOfRange { path, .. }
        | ConfigError::BadUnit { path, .. } => replace(root, path),
        ConfigError::Inconsistent { paths, .. } => {
            // Every path of the contradiction, not only up to the first that changes.
            let mut changed = false;
            for path in paths {
                changed |= replace(root, path);
            }
            changed
        }
    }
}

/// Every error of a device document, in the order the config layer finds them (empty: the
/// document is valid).
pub fn check_document(mut root: Value, source: &str) -> Vec<ConfigError> {
    let reference: Value = serde_json::from_str(REFERENCE_JSON).unwrap_or(Value::Null);
    let mut errors: Vec<ConfigError> = Vec::new();
    for _ in 0..MAX_REPAIRS {
        let error = match DeviceConfig::from_value(root.clone(), source) {
            Ok(_) => break,
            Err(e) => e,
        };
        if errors.contains(&error) {
            break;
        }
        let before = root.clone();
        let repaired = repair(&mut root, &reference, &error);
        errors.push(error);
        if !repaired || root == before {
            break;
        }
    }
    errors
}

/// Every error of a device file's text with the `--set` edits applied: a syntax error alone,
/// or all that [`check_document`] finds.
pub fn check_text(text: &str, source: &str, sets: &[String]) -> Result<Vec<ConfigError>, String> {
    let mut root = match document(text, source) {
        Ok(root) => root,
        Err(e) => return Ok(vec![e]),
    };
    let reference = DeviceConfig::reference();
    for arg in sets {
        apply_set(&mut root, arg, &reference, source)?;
    }
    Ok(check_document(root, &edited_source(source, sets)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference_with(edit: impl FnOnce(&mut Value)) -> String {
        let mut v: Value = serde_json::from_str(REFERENCE_JSON).unwrap();
        edit(&mut v);
        serde_json::to_string_pretty(&v).unwrap()
    }

    #[test]
    fn numbers_split_from_their_units() {
        assert_eq!(split_number("2.5mm"), Some((2.5, Some("mm"))));
        assert_eq!(split_number("1e-3 m"), Some((1e-3, Some("m"))));
        assert_eq!(split_number("-300degC"), Some((-300.0, Some("degC"))));
        assert_eq!(split_number("7"), Some((7.0, None)));
        assert_eq!(split_number("2in"), Some((2.0, Some("in"))));
        assert_eq!(split_number("mm"), None);
    }

    #[test]
    fn set_replaces_the_value_and_keeps_the_source() {
        let edited =
            load_edited(REFERENCE_JSON, "ref.json", &["gas_generator.orifices.D_orifice=2.5mm".to_string()]).unwrap();
        assert!((edited.config.get("gas_generator.orifices.D_orifice").unwrap() - 2.5e-3).abs() < 1e-15);
        let v: Value = serde_json::from_str(&edited.json).unwrap();
        let node = &v["gas_generator"]["orifices"]["D_orifice"];
        assert_eq!((node["value"].as_f64(), node["unit"].as_str()), (Some(2.5), Some("mm")));
        assert!(node["source"].as_str().is_some_and(|s| !s.is_empty()), "source kept: {node}");
        assert!(edited.source.contains("--set gas_generator.orifices.D_orifice=2.5mm"), "{}", edited.source);
    }

    #[test]
    fn set_is_validated_as_the_file_is() {
        let e = load_edited(REFERENCE_JSON, "ref.json", &["mortar.pack.m_pack=-1kg".to_string()]).unwrap_err();
        assert!(e.contains("mortar.pack.m_pack") && e.contains("out of range"), "{e}");
        let e = load_edited(REFERENCE_JSON, "ref.json", &["mortar.pack.m_pack=1parsec".to_string()]).unwrap_err();
        assert!(e.contains("parsec") && e.contains("accepted"), "{e}");
        let e =
            load_edited(REFERENCE_JSON, "ref.json", &["gas_generator.orifices.D_orifce=1mm".to_string()]).unwrap_err();
        assert!(e.contains("did you mean `gas_generator.orifices.D_orifice`"), "{e}");
        let e = load_edited(REFERENCE_JSON, "ref.json", &["model.heat_loss=maybe".to_string()]).unwrap_err();
        assert!(e.contains("true or false"), "{e}");
        let e = load_edited(REFERENCE_JSON, "ref.json", &["mortar.pack.m_pack".to_string()]).unwrap_err();
        assert!(e.contains("PATH=VALUE"), "{e}");
    }

    #[test]
    fn check_finds_every_error_not_only_the_first() {
        let text = reference_with(|v| {
            v["gas_generator"]["orifices"]["D_orifce"] = v["gas_generator"]["orifices"]["D_orifice"].take();
            v["gas_generator"]["orifices"].as_object_mut().unwrap().remove("D_orifice");
            v["mortar"]["pack"]["m_pack"]["value"] = (-2.5).into();
            v["mortar"]["lid"]["D_lid"]["unit"] = "parsec".into();
            v["model"]["heat_loss"] = "yes".into();
        });
        let errors = check_text(&text, "bad.json", &[]).unwrap();
        let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(errors.len(), 4, "{text:#?}");
        for needle in ["D_orifce", "mortar.pack.m_pack", "parsec", "model.heat_loss"] {
            assert!(text.iter().any(|t| t.contains(needle)), "{needle} in {text:#?}");
        }
        // The misspelt key is renamed, not reported again as missing.
        assert!(!text.iter().any(|t| t.contains("missing field `gas_generator.orifices.D_orifice`")), "{text:#?}");
    }

    #[test]
    fn check_of_a_valid_file_and_of_a_syntax_error() {
        assert!(check_text(REFERENCE_JSON, "ref.json", &[]).unwrap().is_empty());
        let errors = check_text("{\"format\": ", "broken.json", &[]).unwrap();
        assert_eq!(errors.len(), 1);
        assert!(matches!(errors[0], ConfigError::Syntax { .. }), "{}", errors[0]);
    }

    #[test]
    fn check_reports_a_missing_group_once_and_a_closed_bomb_without_its_tank() {
        let text = reference_with(|v| {
            v["mortar"].as_object_mut().unwrap().remove("pack");
            v["test"]["kind"] = "closed_bomb".into();
            v["test"]["ground"] = false.into();
        });
        let errors = check_text(&text, "cb.json", &[]).unwrap();
        let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(text.iter().filter(|t| t.contains("mortar.pack")).count(), 1, "{text:#?}");
        assert!(text.iter().any(|t| t.contains("test.closed_bomb")), "{text:#?}");
    }
}
