//! The reader: the curves, events and parameters of a run archive (`pddsim-archive/1`,
//! written by [`super::write`]) for the workflows that compare, draw and report runs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::io::archive::{ArchiveError, ArchiveReader, SeriesF64};

/// One curve of a run, with the group it came from (`timeseries` or `derived`).
#[derive(Debug, Clone, PartialEq)]
pub struct RunChannel {
    pub group: &'static str,
    pub series: SeriesF64,
}

/// One row of `/config/parameters`.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub path: String,
    pub value: f64,
    pub unit: String,
    pub description: String,
    pub source: String,
}

/// The curves, events and parameters of one run archive, loaded once.
#[derive(Debug, Clone)]
pub struct RunData {
    pub path: PathBuf,
    /// File name, used in legends.
    pub label: String,
    /// Root attribute `title` (device name and test kind), empty if absent.
    pub title: String,
    /// `/timeseries/time` in s.
    pub time: Vec<f64>,
    /// Every 1-D float dataset of `/timeseries` and `/derived` except `time`, by name.
    pub channels: BTreeMap<String, RunChannel>,
    /// `/events/name` and `/events/time` (s); empty if the archive has no `/events`.
    pub events: Vec<(String, f64)>,
    /// `/config/parameters`; empty if absent.
    pub parameters: Vec<Parameter>,
}

impl RunData {
    /// Loads an archive of layout `pddsim-archive/1`. Only `/timeseries/time` is required;
    /// a channel whose length differs from `time` is an error (it cannot be drawn against
    /// it), non-float datasets are skipped.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ArchiveError> {
        let path = path.as_ref().to_path_buf();
        let r = ArchiveReader::open(&path)?;
        let time = r.read_f64_1d("/timeseries/time")?.values;
        let mut channels = BTreeMap::new();
        for group in ["timeseries", "derived"] {
            if !r.exists(&format!("/{group}"))? {
                continue;
            }
            for name in r.list_datasets(&format!("/{group}"))? {
                if name == "time" {
                    continue;
                }
                let object = format!("/{group}/{name}");
                let series = match r.read_f64_1d(&object) {
                    Ok(s) => s,
                    Err(ArchiveError::WrongKind { .. }) => continue,
                    Err(e) => return Err(e),
                };
                if series.values.len() != time.len() {
                    return Err(ArchiveError::Shape {
                        file: path.clone(),
                        object,
                        expected: time.len(),
                        found: series.values.len(),
                    });
                }
                channels.entry(name).or_insert(RunChannel { group, series });
            }
        }
        let events = read_events(&r)?;
        let parameters = read_parameters(&r)?;
        let title = r.attr_str("/", "title").unwrap_or_default();
        let label =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        Ok(Self { path, label, title, time, channels, events, parameters })
    }

    /// A channel by bare name (`p_gg`) or group path (`/derived/heat_gg`, `timeseries/p_gg`).
    pub fn channel(&self, name: &str) -> Option<&RunChannel> {
        let trimmed = name.trim_start_matches('/');
        match trimmed.split_once('/') {
            Some((group, leaf)) => self.channels.get(leaf).filter(|c| c.group == group),
            None => self.channels.get(trimmed),
        }
    }

    /// SI value of a resolved parameter by dotted path.
    pub fn parameter(&self, path: &str) -> Option<f64> {
        self.parameters.iter().find(|p| p.path == path).map(|p| p.value)
    }

    /// Time of the first event whose code (first word of its name) is `code`, e.g. `E2`.
    pub fn event_time(&self, code: &str) -> Option<f64> {
        self.events.iter().find(|(n, _)| event_code(n) == code).map(|(_, t)| *t)
    }
}

fn read_events(r: &ArchiveReader) -> Result<Vec<(String, f64)>, ArchiveError> {
    if !r.exists("/events/name")? || !r.exists("/events/time")? {
        return Ok(Vec::new());
    }
    let names = r.read_str_1d("/events/name")?;
    let times = r.read_f64_1d("/events/time")?.values;
    if names.len() != times.len() {
        return Err(ArchiveError::Shape {
            file: r.path().to_path_buf(),
            object: "/events/time".into(),
            expected: names.len(),
            found: times.len(),
        });
    }
    Ok(names.into_iter().zip(times).collect())
}

fn read_parameters(r: &ArchiveReader) -> Result<Vec<Parameter>, ArchiveError> {
    let base = "/config/parameters";
    if !r.exists(&format!("{base}/path"))? {
        return Ok(Vec::new());
    }
    let paths = r.read_str_1d(&format!("{base}/path"))?;
    let values = r.read_f64_1d(&format!("{base}/value"))?.values;
    let column = |name: &str| -> Result<Vec<String>, ArchiveError> {
        let object = format!("{base}/{name}");
        if r.exists(&object)? {
            let v = r.read_str_1d(&object)?;
            if v.len() != paths.len() {
                return Err(ArchiveError::Shape {
                    file: r.path().to_path_buf(),
                    object,
                    expected: paths.len(),
                    found: v.len(),
                });
            }
            Ok(v)
        } else {
            Ok(vec![String::new(); paths.len()])
        }
    };
    let (units, descriptions, sources) = (column("unit")?, column("description")?, column("source")?);
    if values.len() != paths.len() {
        return Err(ArchiveError::Shape {
            file: r.path().to_path_buf(),
            object: format!("{base}/value"),
            expected: paths.len(),
            found: values.len(),
        });
    }
    Ok((0..paths.len())
        .map(|i| Parameter {
            path: paths[i].clone(),
            value: values[i],
            unit: units[i].clone(),
            description: descriptions[i].clone(),
            source: sources[i].clone(),
        })
        .collect())
}

/// The thesis code of an event name (`E1 burst disk` -> `E1`), or `""` for the events
/// without one (`web burnthrough`); only coded events are marked on figures, because a run
/// has many minor events and their lines would hide the curves.
pub fn event_code(name: &str) -> &str {
    let first = name.split_whitespace().next().unwrap_or("");
    let coded = first.len() > 1 && first.starts_with('E') && first[1..].chars().all(|c| c.is_ascii_digit());
    if coded {
        first
    } else {
        ""
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::*;
    use super::*;
    use crate::io::archive::ArchiveWriter;

    #[test]
    fn loads_curves_events_and_parameters_of_a_run() {
        let dir = tmp_dir("read");
        let spec = FakeRun::default();
        let path = write_run(&dir.join("run.h5"), &spec);
        let run = RunData::load(&path).unwrap();
        assert_eq!(run.label, "run.h5");
        assert_eq!(run.title, "reference (deployment)");
        // The uniform grid plus the three event times.
        assert_eq!(run.time.len(), (spec.t_end / spec.dt).round() as usize + 1 + spec.events.len());
        // Twelve state channels and the reaction force in /timeseries, one in /derived.
        assert_eq!(run.channels.len(), CHANNELS.len() + 2);
        let p = run.channel("p_gg").unwrap();
        assert_eq!((p.group, p.series.units.as_str()), ("timeseries", "Pa"));
        assert_eq!(p.series.values.len(), run.time.len());
        let k = run.time.iter().position(|&t| t == 0.003).unwrap();
        assert_eq!(p.series.values[k], curve("p_gg", 0.003));
        assert_eq!(run.channel("/derived/force_gas").unwrap().group, "derived");
        assert_eq!(run.channel("derived/force_gas"), run.channel("force_gas"));
        assert!(run.channel("timeseries/force_gas").is_none(), "a channel is found in its own group only");
        assert!(run.channel("time").is_none() && run.channel("p_nope").is_none());
        let names: Vec<&str> = run.events.iter().map(|e| e.0.as_str()).collect();
        assert_eq!(names, ["E1 burst disk", "E2 pin break", "E3 piston exit"]);
        assert_eq!(run.event_time("E2"), Some(0.004));
        assert_eq!(run.event_time("E4"), None);
        assert_eq!(run.parameters.len(), 6);
        assert_eq!(run.parameter("mortar.shear_pins.F_pin"), Some(1250.0));
        assert_eq!(run.parameter("mortar.absent"), None);
        let d = run.parameters.iter().find(|p| p.path == "mortar.tube.D_bore").unwrap();
        assert_eq!((d.unit.as_str(), d.source.as_str()), ("m", "thesis"));
        assert_eq!(d.description, "description of mortar.tube.D_bore <&>");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn only_the_time_axis_is_required_and_bad_shapes_are_named() {
        let dir = tmp_dir("read-bare");
        let bare = dir.join("bare.h5");
        {
            let mut w = ArchiveWriter::create(&bare).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 1.0], "s", "t").unwrap();
            w.write_str_1d("/timeseries/label", &["a", "b"], "-", "text is skipped").unwrap();
            w.finish().unwrap();
        }
        let run = RunData::load(&bare).unwrap();
        assert_eq!(run.time, [0.0, 1.0]);
        assert!(run.channels.is_empty() && run.events.is_empty() && run.parameters.is_empty());
        assert_eq!(run.title, "");

        let short = dir.join("short.h5");
        {
            let mut w = ArchiveWriter::create(&short).unwrap();
            w.write_f64_1d("/timeseries/time", &[0.0, 1.0, 2.0], "s", "t").unwrap();
            w.write_f64_1d("/derived/heat_gg", &[0.0, 1.0], "W", "too short").unwrap();
            w.finish().unwrap();
        }
        let e = RunData::load(&short).unwrap_err();
        assert!(matches!(e, ArchiveError::Shape { expected: 3, found: 2, .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("short.h5") && msg.contains("/derived/heat_gg"), "{msg}");

        let e = RunData::load(dir.join("absent.h5")).unwrap_err();
        assert!(e.to_string().contains("absent.h5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn event_codes() {
        assert_eq!(event_code("E1 burst disk"), "E1");
        assert_eq!(event_code("E12"), "E12");
        assert_eq!(event_code("web burnthrough"), "");
        assert_eq!(event_code("Early start"), "");
        assert_eq!(event_code(""), "");
    }
}
