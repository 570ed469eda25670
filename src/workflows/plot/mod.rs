//! Figures of run archives (`pdd plot`): the thesis' six-panel overview and one figure per
//! requested channel, as PNG and SVG, with measured CSV data overlaid.
//!
//! [`figure`] decides what is drawn (panels, curves, units, event markers, limits) as plain
//! data; [`render`] draws it with plotters. Archives are read through
//! [`crate::io::run_archive`].

pub mod figure;
pub mod render;

use std::path::PathBuf;

pub use figure::{
    channel_figure, display_unit, event_marks, least_covered, merged_event_marks, overview_figure, pin_break_pressure,
    tick_label, Axis, Figure, Level, Limits, LineStyle, Mark, MeasuredData, Panel, Rect, Series, SeriesKind,
};
pub use render::{figure_svg, write_figure};

use crate::io::run_archive::RunData;
use crate::workflows::Error;
use figure::resolve_channel;

/// Options of `pdd plot`.
#[derive(Debug, Clone, Default)]
pub struct PlotOptions {
    /// Measured CSV files to overlay.
    pub measured: Vec<PathBuf>,
    /// Extra channels, one figure each (`/timeseries` or `/derived` names, or measured
    /// column names such as `p_gg_pa`).
    pub channels: Vec<String>,
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// How the measured files are read (`--columns`, `--fix-units`).
    pub read: crate::io::measured::ReadOptions,
}

/// `pdd plot`: writes `overview.png/.svg` and `channel_NAME.png/.svg` per `--channel` into
/// `opts.out_dir`; returns the written files.
pub fn plot(runs: &[PathBuf], opts: &PlotOptions) -> Result<Vec<PathBuf>, Error> {
    if runs.is_empty() {
        return Err(Error::NoRuns);
    }
    crate::io::output_path::check_folder("-o", &opts.out_dir)?;
    let runs = runs.iter().map(RunData::load).collect::<Result<Vec<_>, _>>()?;
    let measured =
        opts.measured.iter().map(|m| MeasuredData::load_for(m, &runs[0], &opts.read)).collect::<Result<Vec<_>, _>>()?;
    // Check every channel name before drawing anything, so a typo costs no waiting.
    let figures = opts
        .channels
        .iter()
        .map(|name| {
            let fig = channel_figure(&runs, &measured, name)?;
            let stem = format!("channel_{}", resolve_channel(&runs, name)?);
            Ok((stem, fig))
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let mut written = write_figure(&overview_figure(&runs, &measured), &opts.out_dir, "overview")?;
    for (stem, fig) in figures {
        written.extend(write_figure(&fig, &opts.out_dir, &stem)?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::io::run_archive::test_support::*;

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{}", path.display());
        assert!(bytes.len() > 20_000, "{}: {} bytes", path.display(), bytes.len());
    }

    fn assert_svg(path: &Path) {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(text.contains("<svg"), "{}", path.display());
        assert!(text.len() > 20_000, "{}: {} bytes", path.display(), text.len());
    }

    #[test]
    fn overview_and_channel_figures_are_written() {
        let dir = tmp_dir("plot");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let b = write_run(&dir.join("b.h5"), &FakeRun { p_scale: 1.1, ..Default::default() });
        let csv = dir.join("shot.csv");
        std::fs::write(
            &csv,
            "# test: deployment\ntime_s,p_gg_pa,force_n\n0,101325,0\n0.003,3.0e7,9000\n0.006,1.5e7,24000\n",
        )
        .unwrap();
        let out = dir.join("fig");
        let files = plot(
            &[a, b],
            &PlotOptions {
                measured: vec![csv],
                channels: vec!["p_gg".into(), "/derived/force_gas".into(), "force_n".into()],
                out_dir: out.clone(),
                ..Default::default()
            },
        )
        .unwrap();
        let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(
            names,
            [
                "overview.png",
                "overview.svg",
                "channel_p_gg.png",
                "channel_p_gg.svg",
                "channel_force_gas.png",
                "channel_force_gas.svg",
                "channel_mount_load.png",
                "channel_mount_load.svg",
            ]
        );
        // Drawn under temporary names and renamed: nothing else is left in the folder.
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), files.len());
        for f in &files {
            assert!(f.starts_with(&out));
            if f.extension().unwrap() == "png" {
                assert_png(f);
            } else {
                assert_svg(f);
            }
        }
        let svg = std::fs::read_to_string(out.join("overview.svg")).unwrap();
        for needle in
            ["E1", "E2", "E3", "p_gg, gas generator (MPa)", "p_pl, plenum (MPa)", "time since firing (ms)", "a.h5"]
        {
            assert!(svg.contains(needle), "{needle}");
        }
        assert!(svg.contains("P_burst 30.000 MPa"));
        // p_op + (4 * 1250 N - 300 N) / (pi 0.09^2 / 4 m2) = 0.1013 + 0.7388 MPa.
        assert!(svg.contains("0.840 MPa"), "pin-break level");
        if std::env::var_os("PDDSIM_KEEP_FIGURES").is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn unknown_channel_is_named() {
        let dir = tmp_dir("plot-unknown");
        let a = write_run(&dir.join("a.h5"), &FakeRun::default());
        let e = plot(
            &[a],
            &PlotOptions { channels: vec!["p_nope".into()], out_dir: dir.join("fig"), ..Default::default() },
        )
        .unwrap_err();
        assert!(matches!(e, Error::UnknownChannel { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("p_nope") && msg.contains("a.h5"), "{msg}");
        assert!(msg.contains("timeseries/p_gg"), "{msg}");
        // A slip of one letter gets the channel it was meant to be.
        let e = plot(
            &[dir.join("a.h5")],
            &PlotOptions { channels: vec!["p_gx".into()], out_dir: dir.join("fig"), ..Default::default() },
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("unknown channel `p_gx` (not in /timeseries or /derived); did you mean `p_gg`?"),
            "{e}"
        );
        // Nothing drawn before the check.
        assert!(!dir.join("fig").exists());
        let e = plot(&[], &PlotOptions::default()).unwrap_err();
        assert!(matches!(e, Error::NoRuns));
        let e = plot(&[dir.join("absent.h5")], &PlotOptions::default()).unwrap_err();
        assert!(e.to_string().contains("absent.h5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
