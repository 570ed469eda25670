//! `pdd report MC.h5`: the qualification summary of a Monte Carlo campaign, in HTML (figures
//! inline) and Markdown, standing without the input files: the campaign, how every run
//! ended, the dispersion as specified and as drawn, the statistics of every metric with their
//! confidence intervals, the envelopes and histograms, and the device file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::figures::{envelopes_figure, histograms_figure};
use super::statistics::PERCENTILES;
use super::{input_row, Campaign, Statistics, INPUT_COLUMNS};
use crate::io::archive::ArchiveReader;
use crate::workflows::metrics::ALL;
use crate::workflows::plot::{figure_svg, write_figure};
use crate::workflows::report::{esc, Table, CSS, WARNING_STYLE};
use crate::workflows::sweep::significant;
use crate::workflows::Error;

/// The files a report is.
#[derive(Debug, Clone)]
pub struct McReport {
    pub html: PathBuf,
    pub markdown: PathBuf,
    pub figures: Vec<PathBuf>,
    /// Runs that did not complete, said on stderr too.
    pub warning: Option<String>,
}

struct Section {
    heading: String,
    note: String,
    table: Table,
}

fn sections(c: &Campaign, stats: &Statistics, provenance: &[(String, String)]) -> Vec<Section> {
    let h = &c.header;
    let mut out = Vec::new();
    let mut rows: Vec<Vec<String>> = vec![
        vec!["runs in this archive".into(), c.records.len().to_string()],
        vec!["runs of the campaign".into(), h.runs.to_string()],
        vec!["shard".into(), c.shard.clone()],
        vec!["seed".into(), h.seed.to_string()],
        vec!["solver".into(), format!("{} at rtol {:e}, atol factor {:e}", h.formulation.name(), h.rtol, h.atol)],
        vec!["device".into(), h.source.clone()],
        vec!["dispersion".into(), h.dispersion.name.clone()],
        vec![
            "curve grid".into(),
            format!(
                "{} points from 0 to {} ms",
                h.grid_s.len(),
                significant(h.grid_s.last().copied().unwrap_or(0.0) * 1e3, 6)
            ),
        ],
    ];
    rows.extend(provenance.iter().map(|(k, v)| vec![k.clone(), v.clone()]));
    out.push(Section {
        heading: "Campaign".into(),
        note: "Run i draws its inputs from ChaCha8 seeded by the seed on stream i: the same seed gives the same runs on any number of threads or shards (docs/montecarlo.md).".into(),
        table: Table { head: vec!["item", "value"], rows },
    });
    let mut rows: Vec<Vec<String>> = stats.outcomes.iter().map(|(o, n)| vec![o.clone(), n.to_string()]).collect();
    rows.push(vec!["balance outside its bound".into(), stats.balance_failures.to_string()]);
    out.push(Section {
        heading: "Outcomes".into(),
        note: "Every run is counted: a run that failed or never reached an event is kept in the archive with its reason, and its metrics are left out of the statistics of the metrics it did not reach.".into(),
        table: Table { head: vec!["outcome", "runs"], rows },
    });
    let rows = h
        .dispersion
        .parameters
        .iter()
        .zip(&stats.inputs)
        .map(|(p, st)| {
            let mut row = input_row(p, st);
            row.push(p.source.clone());
            row
        })
        .collect();
    out.push(Section {
        heading: "Dispersion".into(),
        note: h.dispersion.description.clone(),
        table: Table { head: INPUT_COLUMNS.iter().copied().chain(["source"]).collect(), rows },
    });
    let k = h.dispersion.parameters.len();
    let mut rows = Vec::new();
    for i in 0..k {
        for j in i + 1..k {
            let rho = h.dispersion.correlation[i * k + j];
            if rho != 0.0 {
                rows.push(vec![
                    h.dispersion.parameters[i].path.clone(),
                    h.dispersion.parameters[j].path.clone(),
                    format!("{rho}"),
                ]);
            }
        }
    }
    if !rows.is_empty() {
        out.push(Section {
            heading: "Correlations".into(),
            note: "Correlation coefficients of the Gaussian copula the inputs are drawn through.".into(),
            table: Table { head: vec!["parameter", "parameter", "rho"], rows },
        });
    }
    let rows = c
        .metrics()
        .into_iter()
        .map(|m| {
            let st = &stats.metrics[ALL.iter().position(|x| *x == m).unwrap_or(0)];
            let (unit, f) = m.display_unit();
            let v = |x: f64| significant(x * f, 6);
            let with_ci = |i: usize| {
                format!("{} [{}, {}]", v(st.percentiles[i]), v(st.percentile_ci_low[i]), v(st.percentile_ci_high[i]))
            };
            vec![
                m.label().into(),
                unit.into(),
                st.count.to_string(),
                format!("{} [{}, {}]", v(st.mean), v(st.mean_ci.0), v(st.mean_ci.1)),
                significant(st.std * f, 4),
                with_ci(0),
                with_ci(1),
                with_ci(2),
                with_ci(3),
                with_ci(4),
                format!("{} to {}", v(st.min), v(st.max)),
            ]
        })
        .collect();
    out.push(Section {
        heading: "Metrics".into(),
        note: format!(
            "Over the runs that reached each metric. In brackets: 95 % confidence intervals, of the mean (normal) and of the percentiles {PERCENTILES:?} % (order statistics, distribution-free)."
        ),
        table: Table { head: vec!["metric", "unit", "runs", "mean [95 %]", "sigma", "1 %", "5 %", "50 %", "95 %", "99 %", "range"], rows },
    });
    let incomplete: Vec<Vec<String>> = c
        .records
        .iter()
        .filter(|r| !r.complete)
        .take(50)
        .map(|r| vec![r.index.to_string(), r.outcome.clone(), r.reason.clone()])
        .collect();
    if !incomplete.is_empty() {
        out.push(Section {
            heading: "Runs that did not complete".into(),
            note: "The first 50; /runs/outcome and /runs/reason in the archive hold all of them.".into(),
            table: Table { head: vec!["run", "outcome", "reason"], rows: incomplete },
        });
    }
    out
}

fn warning(c: &Campaign) -> Option<String> {
    let n = c.records.iter().filter(|r| !r.complete).count();
    let runs = (n > 0).then(|| format!("{n} of {} runs did not complete (failed, or ended before their terminal event); they are counted and listed below", c.records.len()));
    let interrupted = c.incomplete.as_ref().map(|why| {
        format!("the campaign is INCOMPLETE ({why}): every figure and statistic is of the runs that finished, not of the campaign")
    });
    let parts: Vec<String> = interrupted.into_iter().chain(runs).collect();
    (!parts.is_empty()).then(|| format!("WARNING: {}", parts.join("; ")))
}

/// Writes `DIR/index.html`, `DIR/report.md` and the two figures of the archive.
pub fn report(archive: &Path, dir: &Path) -> Result<McReport, Error> {
    crate::io::output_path::check_folder("-o", dir)?;
    let campaign = Campaign::read_archive(archive).map_err(Error::Campaign)?;
    let stats = campaign.statistics();
    let reader = ArchiveReader::open(archive)?;
    let provenance: Vec<(String, String)> = [("created_utc", "written (UTC)"), ("command_line", "command line")]
        .into_iter()
        .filter_map(|(attr, label)| reader.attr_str("/", attr).ok().map(|v| (label.to_string(), v)))
        .chain(std::iter::once(("archive".to_string(), archive.display().to_string())))
        .collect();
    let envelopes = envelopes_figure(&campaign, &stats);
    let histograms = histograms_figure(&campaign, &stats);
    let mut figures = write_figure(&envelopes, dir, "envelopes")?;
    figures.extend(write_figure(&histograms, dir, "histograms")?);
    let secs = sections(&campaign, &stats, &provenance);
    let title =
        format!("pddsim Monte Carlo report: {} runs, {}", campaign.records.len(), campaign.header.dispersion.name);
    let warn = warning(&campaign);

    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<h1>{t}</h1>\n",
        t = esc(&title)
    );
    if let Some(w) = &warn {
        let _ = writeln!(html, "<p class=\"warning\" style=\"{WARNING_STYLE}\">{}</p>", esc(w));
    }
    let mut md = format!("# {title}\n\n");
    if let Some(w) = &warn {
        let _ = writeln!(md, "**{w}**\n");
    }
    for (i, s) in secs.iter().enumerate() {
        let _ = writeln!(html, "<h2>{}</h2>", esc(&s.heading));
        let _ = writeln!(md, "## {}\n", s.heading);
        if !s.note.is_empty() {
            let _ = writeln!(html, "<p>{}</p>", esc(&s.note));
            let _ = writeln!(md, "{}\n", s.note);
        }
        html.push_str(&s.table.html());
        md.push_str(&s.table.markdown());
        md.push('\n');
        // The figures after the metrics' table.
        if s.heading == "Metrics" || (i + 1 == secs.len() && !secs.iter().any(|x| x.heading == "Metrics")) {
            let _ = write!(
                html,
                "<h2>Figures</h2>\n<figure>\n{}\n<figcaption>Percentile envelopes of the curves: at each time over the runs still going then (/envelopes/count_* in the archive).</figcaption>\n</figure>\n<figure>\n{}\n<figcaption>Histograms of the metrics, with the 1, 50 and 99 % percentiles.</figcaption>\n</figure>\n",
                figure_svg(&envelopes)?,
                figure_svg(&histograms)?
            );
            let _ = writeln!(
                md,
                "## Figures\n\n![envelopes](envelopes.svg)\n\nPercentile envelopes of the curves (PNG: [envelopes.png](envelopes.png)).\n\n![histograms](histograms.svg)\n\nHistograms of the metrics (PNG: [histograms.png](histograms.png)).\n"
            );
        }
    }
    let device = &campaign.header.device_json;
    let _ = write!(
        html,
        "<h2>Device file as run</h2>\n<details><summary>{}</summary>\n<pre>{}</pre>\n</details>\n<h2>Dispersion file</h2>\n<details><summary>as read</summary>\n<pre>{}</pre>\n</details>\n</body>\n</html>\n",
        esc(&campaign.header.source),
        esc(device),
        esc(&campaign.header.dispersion.json)
    );
    let _ = writeln!(
        md,
        "## Device file as run\n\n```json\n{device}\n```\n\n## Dispersion file\n\n```json\n{}\n```",
        campaign.header.dispersion.json
    );

    let write = |path: &Path, text: &str| {
        crate::io::archive::remove_stale_temporaries(path);
        crate::io::write_atomically(path, text.as_bytes()).map_err(|source| Error::Io {
            file: path.to_path_buf(),
            action: "write report",
            source,
        })
    };
    let html_path = dir.join("index.html");
    let md_path = dir.join("report.md");
    write(&html_path, &html)?;
    write(&md_path, &md)?;
    Ok(McReport { html: html_path, markdown: md_path, figures, warning: warn })
}
