//! `pdd scenarios`: the eight scenarios of the thesis' Table 19 ("Model Performance
//! Scenarios", chapter 5) as edits of a device, run in parallel, with the percent changes from
//! the nominal scenario that sections 5.1-5.3 discuss, beside the thesis' own figures.
//!
//! A scenario is a propellant load (a factor of the device's own load, its "nominal") and a
//! ground-test temperature `T_op`, with the assembly temperature `T_as` at 21 C in every row.
//! A scenario that does not reach an event is a row with that event "not reached" and its
//! outcome; one whose peak gas-generator pressure is beyond the structural limit the thesis
//! names ([`P_GG_FAILURE_PA`]) is flagged.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use crate::cancel::Cancel;
use crate::config::{units, Device, DeviceConfig, TestKind};
use crate::io::archive::ArchiveError;
use crate::workflows::batch::{self, RunSpec};
use crate::workflows::check::{load_edited, EditedInput};
use crate::workflows::metrics::{Metric, ALL};
use crate::workflows::sweep::{
    columns, metric_cell, metric_head, outcome_text, point_json, significant, write_input, write_results, PointResult,
    PointRun,
};

/// The `format` attribute of the scenarios' HDF5 file.
pub const FORMAT: &str = "pddsim-scenarios/1";

/// Assembly temperature of every scenario, C (Table 19's last column).
pub const T_ASSEMBLY_C: f64 = 21.0;

/// Peak gas-generator pressure at which the hardware is taken to fail, Pa: the thesis'
/// chapter 5 introduction puts the largest load it could run (19.53 g at 21 C) at "around
/// 350 MPa, which would likely result in gas generator failure under real-life conditions".
pub const P_GG_FAILURE_PA: f64 = 350e6;

/// One row of Table 19.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Its number in Table 19.
    pub number: u8,
    pub name: &'static str,
    /// Propellant load as a factor of the nominal (the device's own) load.
    pub load_factor: f64,
    /// Ground-test (operating) temperature, C.
    pub t_op_c: f64,
}

/// Thesis Table 19, rows 1 to 8 in order. The thesis gives the loads as "Nominal + 87.5 %"
/// and so on; its critical load 19.53 g is nominal + 143.75 %, so its nominal is 8.01 g, the
/// reference device's load.
pub const TABLE_19: [Scenario; 8] = [
    Scenario { number: 1, name: "nominal", load_factor: 1.0, t_op_c: 21.0 },
    Scenario { number: 2, name: "high propellant load", load_factor: 1.875, t_op_c: 21.0 },
    Scenario { number: 3, name: "low propellant load", load_factor: 0.265, t_op_c: 21.0 },
    Scenario { number: 4, name: "critical propellant load", load_factor: 2.4375, t_op_c: 21.0 },
    Scenario { number: 5, name: "low temperature", load_factor: 1.0, t_op_c: -150.0 },
    Scenario { number: 6, name: "high temperature", load_factor: 1.0, t_op_c: 300.0 },
    Scenario { number: 7, name: "extreme low", load_factor: 0.265, t_op_c: -150.0 },
    Scenario { number: 8, name: "extreme high", load_factor: 2.375, t_op_c: 300.0 },
];

/// `base` edited to scenario `s`: the load `s.load_factor` times the base's own, `T_op` and
/// `T_as` set (SI values through [`DeviceConfig::set`], so each is range-checked).
pub fn scenario_config(base: &DeviceConfig, s: &Scenario) -> Result<DeviceConfig, String> {
    let mut cfg = base.clone();
    let kelvin = |c: f64| units::to_si(c, "degC", "K").unwrap_or(c + 273.15);
    let nominal_kg = base.get("gas_generator.propellant.m_load").map_err(|e| e.to_string())?;
    let edits = [
        ("gas_generator.propellant.m_load", nominal_kg * s.load_factor),
        ("environment.operation.T_op", kelvin(s.t_op_c)),
        ("environment.assembly.T_as", kelvin(T_ASSEMBLY_C)),
    ];
    for (path, value) in edits {
        cfg.set(path, value).map_err(|e| format!("scenario {} ({}): {e}", s.number, s.name))?;
    }
    Ok(cfg)
}

/// The device of scenario `s` on `base`.
pub fn scenario_device(base: &DeviceConfig, s: &Scenario) -> Result<Device, String> {
    let cfg = scenario_config(base, s)?;
    Device::from_config(&cfg).map_err(|e| format!("scenario {} ({}): {e}", s.number, s.name))
}

/// What the thesis says of a metric in a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThesisFigure {
    /// A change from the nominal scenario, %.
    Percent(f64),
    /// An approximate value ("around 3200 K"), in the metric's SI unit.
    About(f64),
    /// A lower bound ("above 35,000 N"), in the metric's SI unit.
    Above(f64),
    /// The event is not reached ("-" in the table).
    NotReached,
}

/// One figure of the thesis, with where it stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThesisValue {
    /// Table 19 number of the scenario.
    pub scenario: u8,
    pub metric: Metric,
    pub figure: ThesisFigure,
    /// Table or section of the thesis.
    pub source: &'static str,
}

const T51: &str = "thesis section 5.1, table of event timings (unnumbered, after Table 19)";
const S521: &str = "thesis section 5.2.1 (text)";
const S522: &str = "thesis section 5.2.2 (text)";
const S523: &str = "thesis section 5.2.3 (text)";
const S524: &str = "thesis section 5.2.4 (text)";
const S533: &str = "thesis section 5.3.3 (text)";

const fn tv(scenario: u8, metric: Metric, figure: ThesisFigure, source: &'static str) -> ThesisValue {
    ThesisValue { scenario, metric, figure, source }
}

use Metric::{ForceMax, PggMax, PplMax, TggMax, TplMax, E1, E2, E3, E4};
use ThesisFigure::{About, Above, NotReached, Percent};

/// Every figure the thesis gives for the scenarios, as printed (the notes in
/// [`THESIS_NOTES`] say where a figure looks miscopied and how it is read here). Section 5.3
/// gives no figure for the exit velocity.
pub const THESIS: &[ThesisValue] = &[
    // Section 5.1: event timings, % change from nominal.
    tv(2, E1, Percent(-79.0), T51),
    tv(2, E2, Percent(-28.0), T51),
    tv(2, E3, Percent(-30.0), T51),
    tv(2, E4, Percent(-2.4), T51),
    tv(4, E1, Percent(-99.0), T51),
    tv(4, E2, Percent(-31.0), T51),
    tv(4, E3, Percent(-35.0), T51),
    tv(4, E4, Percent(-3.9), T51),
    tv(5, E1, Percent(90.0), T51),
    tv(5, E2, Percent(37.0), T51),
    tv(5, E3, Percent(39.0), T51),
    tv(5, E4, Percent(34.0), T51),
    tv(6, E1, Percent(-47.0), T51),
    tv(6, E2, Percent(-24.0), T51),
    tv(6, E3, Percent(-20.0), T51),
    tv(6, E4, Percent(-9.4), T51),
    tv(3, E1, Percent(423.0), T51),
    tv(3, E2, Percent(106.0), T51),
    tv(3, E3, Percent(180.0), T51),
    tv(3, E4, Percent(69.0), T51),
    tv(7, E1, Percent(985.0), T51),
    tv(7, E2, Percent(184.0), T51),
    tv(7, E3, NotReached, T51),
    tv(7, E4, Percent(111.0), T51),
    tv(8, E1, Percent(-99.0), T51),
    tv(8, E2, Percent(-50.0), T51),
    tv(8, E3, Percent(-47.0), T51),
    tv(8, E4, Percent(2.1), T51),
    // Section 5.2.1: peak gas-generator pressure, % change from nominal.
    tv(2, PggMax, Percent(137.0), S521),
    tv(4, PggMax, Percent(233.0), S521),
    tv(3, PggMax, Percent(-74.0), S521),
    tv(5, PggMax, Percent(-24.0), S521),
    tv(6, PggMax, Percent(17.0), S521),
    // Section 5.2.2: peak plenum pressure, % change from nominal.
    tv(2, PplMax, Percent(108.0), S522),
    tv(4, PplMax, Percent(176.0), S522),
    tv(3, PplMax, Percent(-76.0), S522),
    tv(5, PplMax, Percent(-41.0), S522),
    tv(8, PplMax, Percent(185.0), S522),
    tv(7, PplMax, Percent(-77.0), S522),
    // Section 5.2.3: peak gas-generator gas temperature, K.
    tv(2, TggMax, About(3200.0), S523),
    tv(4, TggMax, About(3600.0), S523),
    tv(3, TggMax, About(1000.0), S523),
    tv(5, TggMax, About(1500.0), S523),
    tv(6, TggMax, About(2800.0), S523),
    // Section 5.2.4: peak plenum gas temperature, K.
    tv(2, TplMax, About(2500.0), S524),
    tv(4, TplMax, About(3000.0), S524),
    tv(3, TplMax, About(600.0), S524),
    tv(5, TplMax, About(800.0), S524),
    tv(6, TplMax, About(2800.0), S524),
    // Section 5.3.3: peak reaction force, N ("above 35,000 N" for 2 and 8, "barely reaching
    // 5,000 N" for the low loads 3 and 7).
    tv(2, ForceMax, Above(35e3), S533),
    tv(8, ForceMax, Above(35e3), S533),
    tv(3, ForceMax, About(5e3), S533),
    tv(7, ForceMax, About(5e3), S533),
];

/// Where the thesis' figures look miscopied or inconsistent, and how they are read.
pub const THESIS_NOTES: &[&str] = &[
    "5.1: extreme high E4 is printed \"2.1%\" without a sign, where every other high-energy scenario's E4 is earlier; kept as printed (+2.1 %).",
    "5.1: extreme low has no E3 (\"-\") but an E4 of +111 %; E4 vent complete follows E3 vent start, so an E4 without an E3 cannot be; kept as printed.",
    "5.2.1: the low-temperature GG peak is \"around 24% of the nominal peak\", without a sign; read as -24 % (a drop; 24 % of the nominal would be -76 %).",
    "5.2.2: \"+185%\" is given for \"300 C and critical propellant load\"; no scenario combines those (the extreme high is nominal + 137.5 % at 300 C); read as the extreme high (8).",
];

/// The thesis' figure for a metric in a scenario, if it gives one.
pub fn thesis_value(scenario: u8, metric: Metric) -> Option<&'static ThesisValue> {
    THESIS.iter().find(|t| t.scenario == scenario && t.metric == metric)
}

/// Percent change of `value` from `nominal`.
pub fn percent_change(value: Option<f64>, nominal: Option<f64>) -> Option<f64> {
    match (value, nominal) {
        (Some(v), Some(n)) if n != 0.0 => Some(100.0 * (v - n) / n),
        _ => None,
    }
}

/// One scenario's run.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioRun {
    pub scenario: Scenario,
    /// Its propellant load, kg, and temperatures, K.
    pub m_load_kg: f64,
    pub t_op_k: f64,
    pub t_as_k: f64,
    pub result: PointResult,
}

impl ScenarioRun {
    /// The structural limit the run is beyond, in words, if any.
    pub fn beyond_limit(&self) -> Option<String> {
        let p = self.result.as_ref().ok()?.get(Metric::PggMax)?;
        (p >= P_GG_FAILURE_PA).then(|| {
            format!(
                "peak GG pressure {:.1} MPa is at or beyond the ~{:.0} MPa at which the thesis (chapter 5 introduction) expects the gas generator to fail",
                p * 1e-6,
                P_GG_FAILURE_PA * 1e-6
            )
        })
    }
}

/// The eight scenarios' results on one device.
#[derive(Debug, Clone)]
pub struct Scenarios {
    pub base: EditedInput,
    pub sets: Vec<String>,
    pub closed_bomb: bool,
    /// In Table 19 order.
    pub runs: Vec<ScenarioRun>,
}

/// Builds the eight scenarios on the document `text` (named `source`) with the `sets` edits
/// and checks each device before any run.
pub fn plan(text: &str, source: &str, sets: &[String]) -> Result<(EditedInput, Vec<Device>), String> {
    let base = load_edited(text, source, sets)?;
    let devices = TABLE_19.iter().map(|s| scenario_device(&base.config, s)).collect::<Result<Vec<_>, _>>()?;
    Ok((base, devices))
}

/// Runs the scenarios of [`plan`] on every core with `pdd run`'s default options of each
/// device and the wall-clock limit per run. Stopped by `cancel`, it keeps nothing:
/// [`batch::Stopped`] counts the scenarios that had finished.
pub fn run(
    base: EditedInput,
    sets: &[String],
    devices: &[Device],
    time_limit_s: Option<f64>,
    cancel: &Cancel,
) -> Result<Scenarios, batch::Stopped> {
    let runs: Vec<RunSpec> = devices
        .iter()
        .map(|d| {
            let mut options = batch::default_options(d);
            options.time_limit_s = time_limit_s;
            RunSpec { device: d.clone(), options }
        })
        .collect();
    let results = batch::run_batch(&runs, "scenarios", cancel).map_err(|stopped| stopped.stopped())?;
    let runs = TABLE_19
        .iter()
        .zip(devices)
        .zip(&results)
        .map(|((s, d), r)| ScenarioRun {
            scenario: *s,
            m_load_kg: d.gas_generator.propellant.load_mass_kg,
            t_op_k: d.environment.operation.temperature_k,
            t_as_k: d.environment.assembly.temperature_k,
            result: PointRun::from_batch(r),
        })
        .collect();
    let closed_bomb = devices.first().is_some_and(|d| d.test.kind == TestKind::ClosedBomb);
    Ok(Scenarios { base, sets: sets.to_vec(), closed_bomb, runs })
}

/// The thesis' figure as a table cell.
fn thesis_cell(t: &ThesisValue) -> String {
    let (unit, factor) = t.metric.display_unit();
    match t.figure {
        Percent(p) => format!("{p:+} %"),
        About(v) => format!("~{} {unit}", significant(v * factor, 3)),
        Above(v) => format!("> {} {unit}", significant(v * factor, 3)),
        NotReached => "not reached".to_string(),
    }
}

impl Scenarios {
    fn nominal(&self) -> &ScenarioRun {
        &self.runs[0]
    }

    /// Percent change of a metric in run `i` from the nominal scenario.
    pub fn percent(&self, i: usize, metric: Metric) -> Option<f64> {
        let value = |r: &ScenarioRun| r.result.as_ref().ok().and_then(|p| p.get(metric));
        percent_change(value(&self.runs[i]), value(self.nominal()))
    }

    /// Every run completed (an incomplete one is a finding, not a failure).
    pub fn any_failed(&self) -> bool {
        self.runs.iter().any(|r| r.result.is_err())
    }

    /// Some run's balances beyond their bound.
    pub fn any_balance_failed(&self) -> bool {
        self.runs.iter().any(|r| r.result.as_ref().is_ok_and(|p| !p.balances_within_bound))
    }

    /// The cell of a metric's change: ours, and the thesis' beside it where it gives one.
    fn change_cell(&self, i: usize, metric: Metric) -> String {
        let r = &self.runs[i];
        let ours = if i == 0 {
            match r.result.as_ref().ok().and_then(|p| p.get(metric)) {
                Some(_) => metric_cell(&r.result, metric, self.closed_bomb) + " " + metric.display_unit().0,
                None => metric_cell(&r.result, metric, self.closed_bomb),
            }
        } else {
            match (&r.result, self.percent(i, metric)) {
                (_, Some(p)) => format!("{p:+.1} %"),
                (Ok(_), None) if self.closed_bomb && !metric.in_closed_bomb() => "n/a".to_string(),
                (Ok(p), None) if p.get(metric).is_none() => "not reached".to_string(),
                (Ok(_), None) => "no nominal".to_string(),
                (Err(_), None) => "-".to_string(),
            }
        };
        match thesis_value(r.scenario.number, metric) {
            // The thesis gives a value, not a change: ours beside it as well.
            Some(t) if i > 0 && matches!(t.figure, About(_) | Above(_)) => {
                let (unit, _) = metric.display_unit();
                format!("{} {unit}, {ours} ({})", metric_cell(&r.result, metric, self.closed_bomb), thesis_cell(t))
            }
            Some(t) => format!("{ours} ({})", thesis_cell(t)),
            None => ours,
        }
    }

    fn change_table(&self, title: &str, metrics: &[Metric], out: &mut String) {
        let _ = writeln!(out, "\n{title}");
        let mut head = vec!["#".to_string(), "scenario".to_string()];
        head.extend(metrics.iter().map(|m| m.short_label().to_string()));
        head.push(String::new());
        let rows: Vec<Vec<String>> = (0..self.runs.len())
            .map(|i| {
                let mut row = vec![self.runs[i].scenario.number.to_string(), self.runs[i].scenario.name.to_string()];
                row.extend(metrics.iter().map(|m| self.change_cell(i, *m)));
                row.push(String::new());
                row
            })
            .collect();
        out.push_str(&columns(&head, &rows, &[1]));
    }

    /// The tables `pdd scenarios` prints.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "pddsim scenarios (thesis Table 19) on {}; assembly temperature {T_ASSEMBLY_C} C",
            self.base.source
        );
        let mut head: Vec<String> = ["#", "scenario", "m_load [g]", "T_op [C]"].iter().map(|s| s.to_string()).collect();
        head.extend(ALL.iter().map(|m| metric_head(*m)));
        head.push("outcome".to_string());
        let rows: Vec<Vec<String>> = self
            .runs
            .iter()
            .map(|r| {
                let mut row = vec![
                    r.scenario.number.to_string(),
                    r.scenario.name.to_string(),
                    significant(r.m_load_kg * 1e3, 4),
                    format!("{}", r.scenario.t_op_c),
                ];
                row.extend(ALL.iter().map(|m| metric_cell(&r.result, *m, self.closed_bomb)));
                let mut outcome = outcome_text(&r.result);
                if r.beyond_limit().is_some() {
                    outcome.push_str("; BEYOND STRUCTURAL LIMIT");
                }
                row.push(outcome);
                row
            })
            .collect();
        out.push_str(&columns(&head, &rows, &[1]));
        for r in &self.runs {
            if let Some(limit) = r.beyond_limit() {
                let _ = writeln!(out, "  {} {}: {limit}", r.scenario.number, r.scenario.name);
            }
        }
        let _ =
            writeln!(out, "\nChange from the nominal scenario (row 1: its values); the thesis' figure in parentheses");
        self.change_table("5.1 Event timing", &[E1, E2, E3, E4], &mut out);
        self.change_table("5.2 Peak pressures and gas temperatures", &[PggMax, PplMax, TggMax, TplMax], &mut out);
        self.change_table("5.3 Dynamic behaviour", &[Metric::VExit, ForceMax, Metric::ForcePressureMax], &mut out);
        let _ = writeln!(out, "\nThe thesis' figures: 5.1 from its table of event timings; 5.2 and 5.3 from the text (temperatures and forces as values, not changes).");
        for note in THESIS_NOTES {
            let _ = writeln!(out, "  note {note}");
        }
        let _ = writeln!(
            out,
            "not reached: the run ended before that event (see its outcome); n/a: the test has no such quantity; -: the run failed"
        );
        out
    }

    /// The scenarios as JSON (keys in docs/sweep.md).
    pub fn to_json(&self) -> Value {
        json!({
            "format": FORMAT,
            "source": self.base.source,
            "set": self.sets,
            "t_as_c": T_ASSEMBLY_C,
            "structural_limit": {"p_gg_max_pa": P_GG_FAILURE_PA, "source": "thesis chapter 5 introduction: around 350 MPa at the critical load, gas generator failure"},
            "thesis_notes": THESIS_NOTES,
            "scenarios": self.runs.iter().enumerate().map(|(i, r)| {
                let mut o = point_json(&r.result);
                o["number"] = json!(r.scenario.number);
                o["name"] = json!(r.scenario.name);
                o["load_factor"] = json!(r.scenario.load_factor);
                o["m_load_kg"] = json!(r.m_load_kg);
                o["t_op_k"] = json!(r.t_op_k);
                o["t_as_k"] = json!(r.t_as_k);
                o["beyond_structural_limit"] = json!(r.beyond_limit());
                o["percent_change"] = ALL.iter().map(|m| (m.key().to_string(), json!(self.percent(i, *m)))).collect::<serde_json::Map<_, _>>().into();
                o["thesis"] = THESIS.iter().filter(|t| t.scenario == r.scenario.number).map(|t| {
                    let (kind, value) = match t.figure {
                        Percent(p) => ("percent", Some(p)),
                        About(v) => ("about", Some(v)),
                        Above(v) => ("above", Some(v)),
                        NotReached => ("not_reached", None),
                    };
                    (t.metric.key().to_string(), json!({"kind": kind, "value": value, "source": t.source}))
                }).collect::<serde_json::Map<_, _>>().into();
                o
            }).collect::<Vec<_>>(),
        })
    }

    /// Writes the scenarios as an HDF5 file (`pddsim-scenarios/1`, docs/sweep.md), whole or
    /// not at all.
    pub fn write_archive(&self, path: &Path, command_line: &str) -> Result<PathBuf, ArchiveError> {
        let mut w = crate::io::run_archive::create_study_archive(path, FORMAT, command_line)?;
        w.set_attr_f64("/", "p_gg_failure_pa", P_GG_FAILURE_PA)?;
        write_input(&mut w, &self.base, &self.sets)?;
        let col = |f: &dyn Fn(&ScenarioRun) -> f64| self.runs.iter().map(f).collect::<Vec<f64>>();
        w.write_f64_1d("/scenarios/number", &col(&|r| f64::from(r.scenario.number)), "1", "row of thesis Table 19")?;
        let names: Vec<&str> = self.runs.iter().map(|r| r.scenario.name).collect();
        w.write_str_1d("/scenarios/name", &names, "-", "name of the scenario")?;
        w.write_f64_1d(
            "/scenarios/load_factor",
            &col(&|r| r.scenario.load_factor),
            "1",
            "propellant load as a factor of the base device's",
        )?;
        w.write_f64_1d("/scenarios/m_load", &col(&|r| r.m_load_kg), "kg", "propellant load")?;
        w.write_f64_1d("/scenarios/T_op", &col(&|r| r.t_op_k), "K", "ground-test (operating) temperature")?;
        w.write_f64_1d("/scenarios/T_as", &col(&|r| r.t_as_k), "K", "assembly temperature")?;
        w.write_f64_1d(
            "/scenarios/beyond_structural_limit",
            &col(&|r| f64::from(u8::from(r.beyond_limit().is_some()))),
            "1",
            "1 where the peak GG pressure is at or beyond the root attribute p_gg_failure_pa, else 0",
        )?;
        let results: Vec<&PointResult> = self.runs.iter().map(|r| &r.result).collect();
        write_results(&mut w, &results)?;
        for m in ALL {
            let change: Vec<f64> = (0..self.runs.len()).map(|i| self.percent(i, m).unwrap_or(f64::NAN)).collect();
            w.write_f64_1d(
                &format!("/percent_change/{}", m.key()),
                &change,
                "%",
                &format!("change of {} from the nominal scenario (row 0); NaN where either is missing", m.label()),
            )?;
            let figure = |r: &ScenarioRun| thesis_value(r.scenario.number, m).map(|t| t.figure);
            let percent = col(&|r| match figure(r) {
                Some(Percent(p)) => p,
                _ => f64::NAN,
            });
            let value = col(&|r| match figure(r) {
                Some(About(v) | Above(v)) => v,
                _ => f64::NAN,
            });
            let kind: Vec<&str> = self
                .runs
                .iter()
                .map(|r| match figure(r) {
                    Some(Percent(_)) => "percent",
                    Some(About(_)) => "about",
                    Some(Above(_)) => "above",
                    Some(NotReached) => "not_reached",
                    None => "none",
                })
                .collect();
            if kind.iter().all(|k| *k == "none") {
                continue;
            }
            w.write_str_1d(
                &format!("/thesis/{}/kind", m.key()),
                &kind,
                "-",
                "what the thesis gives: percent, about (a value), above (a lower bound), not_reached or none",
            )?;
            w.write_f64_1d(
                &format!("/thesis/{}/percent", m.key()),
                &percent,
                "%",
                "the thesis' change from nominal; NaN where it gives none",
            )?;
            w.write_f64_1d(
                &format!("/thesis/{}/value", m.key()),
                &value,
                m.unit(),
                "the thesis' value or lower bound; NaN where it gives none",
            )?;
        }
        w.finish()
    }
}
