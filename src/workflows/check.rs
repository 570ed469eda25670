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
        // A whole number typed without a point or exponent stays one in the document (counts
        // read `1`, not `1.0`, in a written file).
        let typed = unit.map_or(text, |u| text.strip_suffix(u).unwrap_or(text)).trim();
        let typed_whole = typed.chars().all(|c| c.is_ascii_digit() || c == '-' || c == '+')
            && value.fract() == 0.0
            && value.abs() < 9.0e15;
        let number = if typed_whole { Value::from(value as i64) } else { Value::from(value) };
        object.insert("value".to_string(), number);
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

/// What `pdd check --write` writes beside the edited values: the document's new `name` and
/// `description`, and the `source` of edited parameters (`PATH=TEXT`, as given to `--source`).
#[derive(Debug, Clone, Default)]
pub struct WriteMeta {
    pub name: Option<String>,
    pub description: Option<String>,
    pub sources: Vec<String>,
}

/// The `source` an edited parameter gets when `--source` gives none: the edit as typed and
/// what the value was before (so the written file says where each of its values comes from).
fn edit_source(arg: &str, before: Option<&Value>, source: &str) -> String {
    let Some(node) = before.and_then(Value::as_object) else {
        return format!("set by --set {arg} (not in {source})");
    };
    let value = node.get("value").map_or_else(String::new, Value::to_string);
    let unit = node.get("unit").and_then(Value::as_str).unwrap_or("");
    let unit = if unit.is_empty() || unit == "-" { String::new() } else { format!(" {unit}") };
    match node.get("source").and_then(Value::as_str) {
        Some(old) if !old.is_empty() => format!("set by --set {arg} (was {value}{unit}: {old})"),
        _ => format!("set by --set {arg} (was {value}{unit})"),
    }
}

/// The `PATH=TEXT` of one `--source`, checked against the edited document's parameters.
fn parse_source<'a>(arg: &'a str, config: &DeviceConfig) -> Result<(&'a str, &'a str), String> {
    let usage = || format!("--source {arg}: expected PATH=TEXT, e.g. mortar.pack.m_pack=\"chosen: ballasted pack\"");
    let (path, text) = arg.split_once('=').ok_or_else(usage)?;
    let (path, text) = (path.trim(), text.trim());
    if path.is_empty() || text.is_empty() {
        return Err(usage());
    }
    if !config.paths().iter().any(|s| s.path == path) {
        return Err(match config.get(path) {
            Err(ConfigError::UnknownParameter { suggestion, .. }) => format!(
                "--source {arg}: `{path}` is no parameter of the format{}",
                suggestion.map_or_else(String::new, |s| format!(" (did you mean `{s}`?)"))
            ),
            _ => format!("--source {arg}: `{path}` is no parameter of this {} device", config.test_kind()),
        });
    }
    Ok((path, text))
}

/// The device file `pdd check --write` writes: the file's text with the `--set` edits, the new
/// name and description, and every parameter with its unit, its description (the schema's
/// where the file gives none) and its source: the `--source` text or the edit itself for an
/// edited value, "not given" for a value whose file gave none. Validated as a file is, and
/// read back, before it is returned: what this returns is a file that checks clean.
pub fn edited_file(text: &str, source: &str, sets: &[String], meta: &WriteMeta) -> Result<String, String> {
    let original = document(text, source).map_err(|e| e.to_string())?;
    let mut root = original.clone();
    let reference = DeviceConfig::reference();
    for arg in sets {
        apply_set(&mut root, arg, &reference, source)?;
    }
    for (field, value) in [("name", &meta.name), ("description", &meta.description)] {
        if let Some(value) = value {
            if value.trim().is_empty() {
                return Err(format!("--{field}: the {field} of a device file cannot be empty"));
            }
            put(&mut root, field, Value::from(value.as_str()));
        }
    }
    let edited_source = edited_source(source, sets);
    let config = DeviceConfig::from_value(root.clone(), &edited_source).map_err(|e| e.to_string())?;
    // The last edit of a path is the one that counts, for its value and for its source.
    let mut edits: Vec<(&str, String)> = Vec::new();
    for arg in sets {
        let path = arg.split_once('=').map_or(arg.as_str(), |(p, _)| p.trim());
        if spec(path).is_some() {
            edits.retain(|(p, _)| *p != path);
            edits.push((path, edit_source(arg, get(&original, path), source)));
        }
    }
    for arg in &meta.sources {
        let (path, text) = parse_source(arg, &config)?;
        edits.retain(|(p, _)| *p != path);
        edits.push((path, text.to_string()));
    }
    for s in config.paths() {
        let Some(node) = get(&root, s.path).and_then(Value::as_object).cloned() else {
            continue;
        };
        let mut node = node;
        if node.get("description").and_then(Value::as_str).is_none_or(str::is_empty) {
            node.insert("description".to_string(), Value::from(s.description));
        }
        if let Some((_, text)) = edits.iter().find(|(p, _)| *p == s.path) {
            node.insert("source".to_string(), Value::from(text.as_str()));
        } else if node.get("source").and_then(Value::as_str).is_none_or(str::is_empty) {
            let text = if get(&original, s.path).is_some() {
                format!("not given in {source}")
            } else {
                // Only a switched-on effect adds parameters that were not edited.
                "start value of its effect (docs/effects.md), added with the --set edits".to_string()
            };
            node.insert("source".to_string(), Value::from(text));
        }
        // A parameter's fields in the order of the format: value, unit, description, source.
        let mut ordered = Map::new();
        for key in ["value", "unit", "description", "source"] {
            if let Some(v) = node.remove(key) {
                ordered.insert(key.to_string(), v);
            }
        }
        ordered.extend(node);
        put(&mut root, s.path, Value::Object(ordered));
    }
    let written = DeviceConfig::from_value(root, &edited_source).map_err(|e| e.to_string())?.to_json();
    // What is written must read back as the same device (a defect here is no user's error,
    // but it must not leave a file that does not check).
    let back = DeviceConfig::from_json_str(&written, &edited_source).map_err(|e| e.to_string())?;
    let device = |c: &DeviceConfig| crate::config::Device::from_config(c).map_err(|e| e.to_string());
    if device(&back)? != device(&config)? {
        return Err(format!("{edited_source}: the written document does not read back to the same values"));
    }
    Ok(written)
}

/// Writes [`edited_file`] to `out`, whole or not at all (a temporary file renamed over it).
pub fn write_edited_file(
    text: &str,
    source: &str,
    sets: &[String],
    meta: &WriteMeta,
    out: &std::path::Path,
) -> Result<(), String> {
    let written = edited_file(text, source, sets, meta)?;
    crate::io::text_file::write_atomically(out, written.as_bytes())
        .map_err(|e| format!("{}: cannot write: {e}", out.display()))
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

    fn node<'a>(v: &'a Value, path: &str) -> &'a Value {
        get(v, path).unwrap_or_else(|| panic!("no {path}"))
    }

    #[test]
    fn written_file_carries_every_parameter_with_unit_description_and_source() {
        let sets: Vec<String> = [
            "test.kind=closed_bomb",
            "test.ground=false",
            "test.closed_bomb.V_tank=250cm3",
            "test.closed_bomb.A_tank=219.7cm2",
            "gas_generator.initiators.n_init=1",
            "environment.operation.T_op=-40degC",
        ]
        .map(String::from)
        .to_vec();
        let meta = WriteMeta {
            name: Some("cb".into()),
            description: Some("a closed bomb".into()),
            sources: vec!["test.closed_bomb.V_tank=chosen: a small tank".into()],
        };
        let text = edited_file(REFERENCE_JSON, "ref.json", &sets, &meta).unwrap();
        assert!(check_text(&text, "cb.json", &[]).unwrap().is_empty());
        let cfg = DeviceConfig::from_json_str(&text, "cb.json").unwrap();
        assert_eq!((cfg.name(), cfg.description()), ("cb", "a closed bomb"));
        let v = cfg.as_value();
        for s in cfg.paths() {
            let n = node(v, s.path);
            for key in ["unit", "description", "source"] {
                assert!(n[key].as_str().is_some_and(|t| !t.is_empty()), "{}.{key}: {n}", s.path);
            }
        }
        // The given source, the edit with the old value and its source, or the file's own.
        assert_eq!(node(v, "test.closed_bomb.V_tank")["source"], "chosen: a small tank");
        let n_init = node(v, "gas_generator.initiators.n_init");
        assert_eq!(n_init["value"], serde_json::json!(1), "a count stays whole: {n_init}");
        let s = n_init["source"].as_str().unwrap();
        assert!(s.contains("--set gas_generator.initiators.n_init=1") && s.contains("was 2"), "{s}");
        assert!(s.contains("thesis 4.1.1.1"), "the old source is kept in the new: {s}");
        assert!(node(v, "test.closed_bomb.A_tank")["source"].as_str().unwrap().contains("not in ref.json"));
        assert_eq!(
            node(v, "test.closed_bomb.A_tank")["description"],
            spec("test.closed_bomb.A_tank").unwrap().description
        );
        let t_op = node(v, "environment.operation.T_op");
        assert_eq!((t_op["value"].as_f64(), t_op["unit"].as_str()), (Some(-40.0), Some("degC")));
        assert_eq!(
            node(v, "mortar.pack.m_pack"),
            node(&serde_json::from_str(REFERENCE_JSON).unwrap(), "mortar.pack.m_pack")
        );
        // The same device as the edits applied for a run.
        let run = load_edited(REFERENCE_JSON, "ref.json", &sets).unwrap();
        assert_eq!(
            cfg.resolved().unwrap().iter().map(|p| p.value).collect::<Vec<_>>(),
            run.config.resolved().unwrap().iter().map(|p| p.value).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_file_that_does_not_check_is_not_written() {
        let dir = std::env::temp_dir().join(format!("pdd-check-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("bad.json");
        let meta = WriteMeta::default();
        let e = write_edited_file(REFERENCE_JSON, "ref.json", &["mortar.pack.m_pack=-1kg".into()], &meta, &out)
            .unwrap_err();
        assert!(e.contains("mortar.pack.m_pack") && e.contains("out of range"), "{e}");
        // A closed bomb without its tank.
        let e =
            write_edited_file(REFERENCE_JSON, "ref.json", &["test.kind=closed_bomb".into()], &meta, &out).unwrap_err();
        assert!(e.contains("test"), "{e}");
        let bad_source = WriteMeta { sources: vec!["mortar.pack.m_pak=why".into()], ..Default::default() };
        let e = write_edited_file(REFERENCE_JSON, "ref.json", &[], &bad_source, &out).unwrap_err();
        assert!(e.contains("m_pak") && e.contains("did you mean `mortar.pack.m_pack`"), "{e}");
        let tank = WriteMeta { sources: vec!["test.closed_bomb.V_tank=why".into()], ..Default::default() };
        let e = write_edited_file(REFERENCE_JSON, "ref.json", &[], &tank, &out).unwrap_err();
        assert!(e.contains("no parameter of this deployment device"), "{e}");
        let e = write_edited_file(
            REFERENCE_JSON,
            "ref.json",
            &[],
            &WriteMeta { sources: vec!["x".into()], ..Default::default() },
            &out,
        )
        .unwrap_err();
        assert!(e.contains("PATH=TEXT"), "{e}");
        let empty = WriteMeta { name: Some(" ".into()), ..Default::default() };
        assert!(write_edited_file(REFERENCE_JSON, "ref.json", &[], &empty, &out).unwrap_err().contains("--name"));
        assert!(!out.exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "no temporary file left");
        // A valid one is written whole and reads back.
        write_edited_file(REFERENCE_JSON, "ref.json", &["mortar.pack.m_pack=3kg".into()], &meta, &out).unwrap();
        let cfg = DeviceConfig::from_file(&out).unwrap();
        assert_eq!(cfg.get("mortar.pack.m_pack").unwrap(), 3.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
