//! The figures of a Monte Carlo archive (`pdd plot MC.h5`): the percentile envelopes of the
//! curves and the histograms of the metrics, as plain [`Figure`] data for the plot renderer.

use std::path::{Path, PathBuf};

use super::statistics::{sorted_finite, PERCENTILES};
use super::{Campaign, Statistics, SERIES};
use crate::model::simulate::CHANNELS;
use crate::workflows::metrics::{Metric, ALL};
use crate::workflows::plot::{display_unit, write_figure, Figure, LineStyle, Mark, Panel, Series, SeriesKind};
use crate::workflows::Error;

/// Channels of a closed bomb's envelopes (it has no pack).
fn drawn_series(campaign: &Campaign) -> Vec<usize> {
    (0..SERIES.len())
        .filter(|&s| !campaign.header.closed_bomb || !matches!(SERIES[s], "v_pack" | "mount_load"))
        .collect()
}

/// A few words for a panel's title.
fn title(name: &str) -> &'static str {
    match name {
        "p_gg" => "gas-generator pressure",
        "p_pl" => "plenum pressure",
        "v_pack" => "pack velocity",
        "mount_load" => "mount load (tared load cell)",
        "t_gg" => "gas-generator gas temperature",
        _ => "",
    }
}

/// Display factor and unit of a channel (MPa, kN, ms as the other plots show them) and its
/// title.
fn channel_display(name: &str) -> (f64, String, &'static str) {
    let unit = CHANNELS.iter().find(|c| c.name == name).map_or("1", |c| c.unit);
    let description = title(name);
    let (factor, unit) = match unit {
        "N" => (1e-3, "kN".to_string()),
        u => display_unit(u),
    };
    (factor, unit, description)
}

/// The envelopes: one panel per channel, the median solid, 5-95 % dashed, 1-99 % dotted.
pub fn envelopes_figure(campaign: &Campaign, stats: &Statistics) -> Figure {
    let grid_ms: Vec<f64> = campaign.header.grid_s.iter().map(|t| t * 1e3).collect();
    let panels: Vec<Panel> = drawn_series(campaign)
        .into_iter()
        .map(|s| {
            let (factor, unit, description) = channel_display(SERIES[s]);
            let (env, count) = &stats.envelopes[s];
            let cols = grid_ms.len();
            // Drawn while at least 99 % of the runs are going: later, the percentiles of the
            // few runs left say nothing of the campaign's (the archive keeps them, with the count).
            let most = count.iter().copied().max().unwrap_or(0);
            let drawn = |j: usize| count[j] > 0 && count[j] as f64 >= 0.99 * most as f64;
            let series = [
                (2, LineStyle::Solid, 0),
                (1, LineStyle::Dashed, 1),
                (3, LineStyle::Dashed, 1),
                (0, LineStyle::Dotted, 2),
                (4, LineStyle::Dotted, 2),
            ]
            .into_iter()
            .map(|(k, style, color)| Series {
                label: format!("{} %", PERCENTILES[k]),
                points: (0..cols)
                    .map(|j| (grid_ms[j], if drawn(j) { env[k * cols + j] * factor } else { f64::NAN }))
                    .collect(),
                color,
                kind: SeriesKind::Line,
                style,
                axis: Default::default(),
            })
            .collect();
            Panel {
                title: format!("{} ({})", SERIES[s], description),
                x_label: "time (ms)".into(),
                y_label: format!("{} ({unit})", SERIES[s]),
                series,
                ..Panel::default()
            }
        })
        .collect();
    let cols = if panels.len() > 3 { 2 } else { 1 };
    Figure {
        title: format!(
            "pddsim Monte Carlo: percentile envelopes of {} runs (1, 5, 50, 95, 99 %), while 99 % of the runs are going",
            campaign.records.len()
        ),
        rows: panels.len().div_ceil(cols),
        cols,
        size: (1400, 420 * panels.len().div_ceil(cols) as u32),
        panels,
    }
}

/// Bins of a histogram: about 2 sqrt(n), from 5 to 60.
fn bins(n: usize) -> usize {
    ((2.0 * (n as f64).sqrt()).round() as usize).clamp(5, 60)
}

/// The histogram of one metric's values as a step outline (display units), with the 1, 50 and
/// 99 % percentiles marked.
pub fn histogram_panel(metric: Metric, values: &[f64], stats: &Statistics) -> Panel {
    let (unit, factor) = metric.display_unit();
    let sorted = sorted_finite(values.iter().map(|v| v * factor));
    let k = ALL.iter().position(|m| *m == metric).unwrap_or(0);
    let summary = &stats.metrics[k];
    let mut points = Vec::new();
    if let (Some(&lo), Some(&hi)) = (sorted.first(), sorted.last()) {
        // A metric that does not vary is one bar at its value, a thousandth of it wide.
        let (nb, lo, hi) = if hi > lo {
            (bins(sorted.len()), lo, hi)
        } else {
            let half = 0.5e-3 * lo.abs().max(f64::MIN_POSITIVE);
            (1, lo - half, lo + half)
        };
        let width = (hi - lo) / nb as f64;
        let mut counts = vec![0usize; nb];
        for v in &sorted {
            let b = (((v - lo) / width) as usize).min(nb - 1);
            counts[b] += 1;
        }
        points.push((lo, 0.0));
        for (b, c) in counts.iter().enumerate() {
            let (x0, x1) = (lo + b as f64 * width, lo + (b + 1) as f64 * width);
            points.push((x0, *c as f64));
            points.push((x1, *c as f64));
        }
        points.push((lo + nb as f64 * width, 0.0));
    }
    let markers = [(0, "1 %"), (2, "50 %"), (4, "99 %")]
        .into_iter()
        .filter(|(i, _)| summary.percentiles[*i].is_finite())
        .map(|(i, label)| Mark { at: summary.percentiles[i] * factor, label: label.to_string() })
        .collect();
    Panel {
        title: format!("{} ({} runs)", metric.label(), sorted.len()),
        x_label: format!("{} ({unit})", metric.short_label()),
        y_label: "runs".into(),
        series: vec![Series {
            label: String::new(),
            points,
            color: 0,
            kind: SeriesKind::Line,
            style: LineStyle::Solid,
            axis: Default::default(),
        }],
        markers,
        ..Panel::default()
    }
}

/// The histograms of every metric the device has, one panel each.
pub fn histograms_figure(campaign: &Campaign, stats: &Statistics) -> Figure {
    let panels: Vec<Panel> = campaign
        .metrics()
        .into_iter()
        .map(|m| {
            let k = ALL.iter().position(|x| *x == m).unwrap_or(0);
            let values: Vec<f64> = campaign.records.iter().map(|r| r.metrics[k]).collect();
            histogram_panel(m, &values, stats)
        })
        .collect();
    let cols = 3;
    let rows = panels.len().div_ceil(cols);
    Figure {
        title: format!("pddsim Monte Carlo: distribution of the metrics over {} runs", campaign.records.len()),
        rows,
        cols,
        size: (1500, 360 * rows as u32),
        panels,
    }
}

/// `pdd plot MC.h5`: `envelopes.png/.svg` and `histograms.png/.svg` in `dir`.
pub fn plot(archive: &Path, dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let campaign = Campaign::read_archive(archive).map_err(Error::Campaign)?;
    let stats = campaign.statistics();
    let mut written = write_figure(&envelopes_figure(&campaign, &stats), dir, "envelopes")?;
    written.extend(write_figure(&histograms_figure(&campaign, &stats), dir, "histograms")?);
    Ok(written)
}
