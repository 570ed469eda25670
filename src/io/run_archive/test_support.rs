//! A fake run archive of the layout docs/hdf5-layout.md with analytic curves, shared by the
//! tests of the reader and of the workflows that read archives.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::io::archive::ArchiveWriter;

/// A fresh empty directory under the system temp dir.
pub fn tmp_dir(tag: &str) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("pddsim-workflows-{tag}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Shape of a synthetic run.
#[derive(Debug, Clone)]
pub struct FakeRun {
    /// Grid step in s.
    pub dt: f64,
    /// End time in s.
    pub t_end: f64,
    /// Multiplies every pressure.
    pub p_scale: f64,
    /// Added to every event time, s.
    pub event_shift: f64,
    pub events: Vec<(&'static str, f64)>,
    /// Events of the sequence the run did not reach; any makes the run incomplete.
    pub missing_events: Vec<&'static str>,
}

impl Default for FakeRun {
    fn default() -> Self {
        Self {
            dt: 1e-5,
            t_end: 0.02,
            p_scale: 1.0,
            event_shift: 0.0,
            events: vec![("E1 burst disk", 0.002), ("E2 pin break", 0.004), ("E3 piston exit", 0.012)],
            missing_events: Vec::new(),
        }
    }
}

/// Analytic curves of a plausible shot: pressure pulses, a pack accelerated after E2.
pub fn curve(name: &str, t: f64) -> f64 {
    let pulse = |t0: f64, tau: f64| {
        if t <= t0 {
            0.0
        } else {
            let s = (t - t0) / tau;
            s * (1.0 - s).exp()
        }
    };
    let ramp = (t - 0.004).max(0.0);
    match name {
        "p_gg" => 101_325.0 + 3.2e7 * pulse(0.0, 0.003),
        "p_pl" => 101_325.0 + 4.0e6 * pulse(0.002, 0.004),
        "t_gg" => 294.15 + 2000.0 * pulse(0.0, 0.003),
        "t_pl" => 294.15 + 1200.0 * pulse(0.002, 0.004),
        "t_wall_gg" => 294.15 + 20.0 * pulse(0.0, 0.01),
        "t_wall_pl" => 294.15 + 5.0 * pulse(0.002, 0.01),
        "rho_gg" => 1.2 + 30.0 * pulse(0.0, 0.003),
        "rho_pl" => 1.2 + 5.0 * pulse(0.002, 0.004),
        "x_piston" => 0.002 * pulse(0.002, 0.002).min(1.0) + 2.0 * ramp * ramp * 1e3,
        "x_pack" => 2.0 * ramp * ramp * 1e3,
        "v_piston" | "v_pack" => 4.0 * ramp * 1e3,
        "reaction_force" => 25_000.0 * pulse(0.003, 0.003),
        // Tared at rest, as a load cell reads it: the same pulse from zero.
        "mount_load" => 25_000.0 * pulse(0.003, 0.003),
        "force_gas" => 20_000.0 * pulse(0.002, 0.004),
        _ => 0.0,
    }
}

pub const CHANNELS: [(&str, &str, &str); 12] = [
    ("p_gg", "Pa", "gas-generator pressure"),
    ("p_pl", "Pa", "plenum pressure"),
    ("t_gg", "K", "gas-generator gas temperature"),
    ("t_pl", "K", "plenum gas temperature"),
    ("t_wall_gg", "K", "GG wall temperature"),
    ("t_wall_pl", "K", "plenum wall temperature"),
    ("rho_gg", "kg/m3", "GG gas density"),
    ("rho_pl", "kg/m3", "plenum gas density"),
    ("x_piston", "m", "piston displacement"),
    ("x_pack", "m", "pack displacement"),
    ("v_piston", "m/s", "piston velocity"),
    ("v_pack", "m/s", "pack velocity"),
];

/// Writes a complete fake run archive to `path`.
pub fn write_run(path: &Path, spec: &FakeRun) -> PathBuf {
    let mut w = ArchiveWriter::create(path).unwrap();
    w.set_attr_str("/", "format", "pddsim-archive/1").unwrap();
    w.set_attr_str("/", "title", "reference (deployment)").unwrap();
    w.set_attr_str("/", "created_utc", "2024-01-01T00:00:00Z").unwrap();
    let n = (spec.t_end / spec.dt).round() as usize;
    let mut t: Vec<f64> = (0..=n).map(|i| i as f64 * spec.dt).collect();
    // Event times are on the grid too, as in real archives.
    for (_, te) in &spec.events {
        t.push(te + spec.event_shift);
    }
    t.sort_by(f64::total_cmp);
    w.write_f64_1d("/timeseries/time", &t, "s", "time since the firing command").unwrap();
    let mut write = |group: &str, name: &str, unit: &str, desc: &str| {
        let scale = if unit == "Pa" { spec.p_scale } else { 1.0 };
        let v: Vec<f64> = t.iter().map(|&t| curve(name, t) * scale).collect();
        w.write_f64_1d(&format!("/{group}/{name}"), &v, unit, desc).unwrap();
    };
    for (name, unit, desc) in CHANNELS {
        write("timeseries", name, unit, desc);
    }
    write("timeseries", "reaction_force", "N", "force on the mortar mount");
    write("timeseries", "mount_load", "N", "load on the mount as a load cell tared at rest reads it");
    write("derived", "force_gas", "N", "gas force on the piston");
    let names: Vec<&str> = spec.events.iter().map(|e| e.0).collect();
    let times: Vec<f64> = spec.events.iter().map(|e| e.1 + spec.event_shift).collect();
    w.write_str_1d("/events/name", &names, "-", "event names").unwrap();
    w.write_f64_1d("/events/time", &times, "s", "event times").unwrap();
    let summary = [
        ("p_gg_max", 3.2e7 * spec.p_scale + 101_325.0, "Pa"),
        ("t_p_gg_max", 0.003, "s"),
        ("p_pl_max", 4.0e6 * spec.p_scale + 101_325.0, "Pa"),
        ("t_p_pl_max", 0.006, "s"),
        ("v_exit", 32.0, "m/s"),
        ("force_max", 25_000.0, "N"),
        ("t_force_max", 0.006, "s"),
        ("compression_at_break", 0.002, "m"),
        ("mass_residual", 1e-12, "1"),
        ("energy_residual", 2e-10, "1"),
    ];
    for (name, v, unit) in summary {
        w.write_scalar_f64(&format!("/summary/{name}"), v, unit, &format!("metric {name}")).unwrap();
    }
    let complete = spec.missing_events.is_empty();
    w.write_scalar_i64("/summary/complete", i64::from(complete), "1", "reached the terminal event").unwrap();
    let (outcome, reason) = if complete {
        ("terminal_event", "the run reached E4 vent complete".to_string())
    } else {
        ("end_time", format!("the end time 0.02 s came before {}", spec.missing_events.join(", ")))
    };
    w.write_scalar_str("/summary/outcome", outcome, "-", "how the run ended").unwrap();
    w.write_scalar_str("/summary/reason", &reason, "-", "how the run ended, in words").unwrap();
    w.write_scalar_str(
        "/summary/missing_events",
        &spec.missing_events.join(super::MISSING_EVENTS_SEPARATOR),
        "-",
        "events not reached",
    )
    .unwrap();
    let params: [(&str, f64, &str); 6] = [
        ("gas_generator.chamber.P_burst", 3.0e7, "Pa"),
        ("mortar.tube.D_bore", 0.09, "m"),
        ("mortar.shear_pins.N_pins", 4.0, "1"),
        ("mortar.shear_pins.F_pin", 1250.0, "N"),
        ("mortar.shear_pins.F_preload", 300.0, "N"),
        ("environment.operation.P_op", 101_325.0, "Pa"),
    ];
    let base = "/config/parameters";
    let col = |f: &dyn Fn(&(&str, f64, &str)) -> String| -> Vec<String> { params.iter().map(f).collect() };
    w.write_str_1d(&format!("{base}/path"), &col(&|p| p.0.into()), "-", "paths").unwrap();
    let values: Vec<f64> = params.iter().map(|p| p.1).collect();
    w.write_f64_1d(&format!("{base}/value"), &values, "(per row)", "values").unwrap();
    w.write_str_1d(&format!("{base}/unit"), &col(&|p| p.2.into()), "-", "units").unwrap();
    w.write_str_1d(
        &format!("{base}/description"),
        &col(&|p| format!("description of {} <&>", p.0)),
        "-",
        "descriptions",
    )
    .unwrap();
    w.write_str_1d(&format!("{base}/source"), &col(&|_| "thesis".into()), "-", "sources").unwrap();
    w.write_scalar_str("/config/input_json", "{}", "-", "input").unwrap();
    w.write_scalar_str("/config/input_source", "<embedded reference>", "-", "source").unwrap();
    w.write_scalar_str("/solver/name", "ida", "-", "integrator").unwrap();
    w.write_scalar_str("/solver/sundials_version", "6.4.1", "-", "version").unwrap();
    w.write_scalar_f64("/solver/rtol", 1e-8, "1", "relative tolerance").unwrap();
    w.write_scalar_i64("/solver/steps", 4321, "1", "accepted steps").unwrap();
    w.write_scalar_str("/provenance/tool", "pddsim", "-", "tool").unwrap();
    w.write_scalar_str("/provenance/tool_version", "0.1.0", "-", "version").unwrap();
    w.write_scalar_str("/provenance/git_commit", "abc1234", "-", "commit").unwrap();
    w.write_scalar_str("/provenance/command_line", "pdd run", "-", "command").unwrap();
    w.finish().unwrap()
}
