//! A batch's figures: where the episodes started, coloured by outcome (one panel per method);
//! the distribution of the time to the grasp pose; the success rate per grid cell.

use std::path::Path;

use hvs_sim::Scenario;
use plotters::prelude::*;

use super::record::{EpisodeRecord, Manifest};
use super::report::{FAILURE_MODES, Report};
use crate::plots::{
    PALETTE, chart, draw_scene, finite_range, footnote, legend, method_color, plot_err, save_png,
};

/// The colour of an outcome: success green, each failure mode its own.
fn outcome_color(outcome: &str) -> RGBColor {
    if outcome == "success" {
        return RGBColor(44, 160, 44);
    }
    let i = FAILURE_MODES
        .iter()
        .position(|m| *m == outcome)
        .unwrap_or(0);
    [
        PALETTE[3], PALETTE[1], PALETTE[4], PALETTE[5], PALETTE[6], PALETTE[7], BLACK,
    ][i]
}

/// `starts.png`: the base's start poses seen from above, with the scene, one panel per method;
/// a dot per episode coloured by outcome, with a tick along the heading.
pub fn starts(
    path: &Path,
    scenario: &Scenario,
    manifest: &Manifest,
    records: &[EpisodeRecord],
) -> anyhow::Result<()> {
    let methods = &manifest.methods;
    let panel = 640u32;
    let (xs, ys): (Vec<f64>, Vec<f64>) = records
        .iter()
        .map(|r| (r.start[0], r.start[1]))
        .chain([
            (scenario.marker.centre[0], scenario.marker.centre[1]),
            (scenario.table.centre[0], scenario.table.centre[1]),
        ])
        .unzip();
    let (x0, x1) = finite_range(xs.into_iter());
    let (y0, y1) = finite_range(ys.into_iter());
    let half = (x1 - x0).max(y1 - y0) / 2.0 * 1.15 + 0.2;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let width = panel * methods.len().max(1) as u32;
    save_png(path, (width, panel + 40), |root| {
        let (top, _) = root.split_vertically(panel);
        for (area, m) in top
            .split_evenly((1, methods.len().max(1)))
            .iter()
            .zip(methods)
        {
            let mine: Vec<&EpisodeRecord> = records.iter().filter(|r| &r.method == m).collect();
            let ok = mine.iter().filter(|r| r.succeeded()).count();
            let title = format!("{m}: starts by outcome ({ok}/{} succeeded)", mine.len());
            let mut c = chart(
                area,
                &title,
                ("world x (m)", cx - half..cx + half),
                ("world y (m)", cy - half..cy + half),
            )?;
            draw_scene(&mut c, scenario)?;
            let mut seen: Vec<String> = Vec::new();
            for r in &mine {
                let color = outcome_color(&r.outcome);
                let [x, y, a] = r.start;
                let tick = 0.12;
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(x, y), (x + tick * a.cos(), y + tick * a.sin())],
                    color.stroke_width(1),
                )))
                .map_err(plot_err)?;
                let series = c
                    .draw_series(std::iter::once(Circle::new((x, y), 4, color.filled())))
                    .map_err(plot_err)?;
                if !seen.contains(&r.outcome) {
                    seen.push(r.outcome.clone());
                    series
                        .label(r.outcome.clone())
                        .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
                }
            }
            legend(&mut c, SeriesLabelPosition::UpperRight)?;
        }
        footnote(
            root,
            "dot: the base's start, tick: its heading; marker board (black), table (grey), bottle",
        )
    })
}

/// `time_to_grasp.png`: histogram of the time to the grasp pose of the successful episodes, one
/// series per method.
pub fn time_to_grasp(
    path: &Path,
    manifest: &Manifest,
    records: &[EpisodeRecord],
) -> anyhow::Result<()> {
    let times: Vec<f64> = records.iter().filter_map(|r| r.time_to_grasp_s).collect();
    let (lo, hi) = finite_range(times.iter().copied());
    let bin = ((hi - lo) / 30.0).max(0.5);
    let (lo, hi) = ((lo / bin).floor() * bin, (hi / bin).ceil() * bin + bin);
    let bins = ((hi - lo) / bin).round() as usize;
    let counts: Vec<(String, Vec<usize>)> = manifest
        .methods
        .iter()
        .map(|m| {
            let mut c = vec![0usize; bins.max(1)];
            for t in records
                .iter()
                .filter(|r| &r.method == m && r.succeeded())
                .filter_map(|r| r.time_to_grasp_s)
            {
                let i = (((t - lo) / bin).floor() as usize).min(c.len() - 1);
                c[i] += 1;
            }
            (m.clone(), c)
        })
        .collect();
    let top = counts
        .iter()
        .flat_map(|(_, c)| c.iter().copied())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    save_png(path, (900, 540), |root| {
        let mut c = chart(
            root,
            "Time to the grasp pose of the successful episodes",
            ("time to grasp pose (s)", lo..hi),
            ("episodes", 0.0..top * 1.15),
        )?;
        let n = counts.len().max(1) as f64;
        for (k, (m, bars)) in counts.iter().enumerate() {
            let color = hvs_control::law::Law::ALL
                .iter()
                .find(|x| x.name() == m)
                .map_or(PALETTE[k % PALETTE.len()], |x| method_color(*x));
            let w = bin / n;
            c.draw_series(
                bars.iter()
                    .enumerate()
                    .filter(|(_, v)| **v > 0)
                    .map(|(i, v)| {
                        let x = lo + i as f64 * bin + k as f64 * w;
                        Rectangle::new(
                            [(x, 0.0), (x + w * 0.9, *v as f64)],
                            color.mix(0.8).filled(),
                        )
                    }),
            )
            .map_err(plot_err)?
            .label(m.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], color.filled()));
        }
        legend(&mut c, SeriesLabelPosition::UpperRight)
    })
}

/// `cells.png`: the success rate of each grid cell with its 95 % Wilson interval, per method.
pub fn cells(path: &Path, report: &Report) -> anyhow::Result<()> {
    let cells = report.cells.max(1);
    save_png(path, (900, 540), |root| {
        let mut c = chart(
            root,
            "Success rate per grid cell (95 % Wilson interval)",
            ("grid cell", -0.5..cells as f64 - 0.5),
            ("success rate", 0.0..1.05),
        )?;
        let n = report.methods.len().max(1) as f64;
        for (k, m) in report.methods.iter().enumerate() {
            let color = hvs_control::law::Law::ALL
                .iter()
                .find(|x| x.name() == m.method)
                .map_or(PALETTE[k % PALETTE.len()], |x| method_color(*x));
            let dx = (k as f64 - (n - 1.0) / 2.0) * 0.6 / n;
            c.draw_series(m.cells.iter().map(|cell| {
                let x = cell.cell as f64 + dx;
                Circle::new((x, cell.stats.success_rate), 5, color.filled())
            }))
            .map_err(plot_err)?
            .label(m.method.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
            c.draw_series(m.cells.iter().map(|cell| {
                let x = cell.cell as f64 + dx;
                let [a, b] = cell.stats.success_rate_95;
                PathElement::new(vec![(x, a), (x, b)], color.stroke_width(2))
            }))
            .map_err(plot_err)?;
        }
        legend(&mut c, SeriesLabelPosition::LowerRight)?;
        let names: Vec<String> = report
            .methods
            .first()
            .map(|m| {
                m.cells
                    .iter()
                    .map(|c| {
                        let v: Vec<String> =
                            c.values.iter().map(|(k, v)| format!("{k}={v}")).collect();
                        format!("{}: {}", c.cell, v.join(" "))
                    })
                    .collect()
            })
            .unwrap_or_default();
        footnote(
            root,
            &names.join("; ").chars().take(140).collect::<String>(),
        )
    })
}
