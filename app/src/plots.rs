//! The paper's figures as PNG (plotters on a bitmap, text in the embedded DejaVu Sans): paths
//! from above (Fig. 4), velocities (Fig. 5), distance to the goal (Fig. 6), image-feature
//! trajectories (Fig. 7), the Kalman filter against the camera alone (Fig. 8).

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, anyhow};
use hvs_runtime::EpisodeResult;
use hvs_sim::Scenario;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

pub(crate) const FONT: &str = "sans-serif";
/// One colour per series, distinguishable in print.
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The paper's colours for the methods (Fig. 4: IBVS blue, PBVS green, HVS red).
pub(crate) fn method_color(m: hvs_control::law::Law) -> RGBColor {
    match m {
        hvs_control::law::Law::Ibvs => PALETTE[0],
        hvs_control::law::Law::Pbvs => PALETTE[2],
        hvs_control::law::Law::Hvs => PALETTE[3],
    }
}

fn register_font() -> anyhow::Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(FONT, FontStyle::Normal, hvs_assets::PLOT_FONT_TTF)
            .map_err(|_| anyhow!("the embedded plot font is invalid"));
    });
    result
}

pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting failed: {e:?}")
}

/// Draws into a `width` x `height` RGB buffer with `draw`, then writes it as PNG at `path`.
pub(crate) fn save_png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    register_font()?;
    let mut buffer = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root)?;
        root.present().map_err(plot_err)?;
    }
    image::RgbImage::from_raw(width, height, buffer)
        .context("plot buffer has the wrong size")?
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

pub(crate) type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart with its title, axis labels (with units) and a light grid.
pub(crate) fn chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    (x_label, x): (&str, std::ops::Range<f64>),
    (y_label, y): (&str, std::ops::Range<f64>),
) -> anyhow::Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(14)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_err)?;
    Ok(chart)
}

/// The legend box.
pub(crate) fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(plot_err)
}

/// A line of explanation under the chart, at the bottom left.
pub(crate) fn footnote(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    text: &str,
) -> anyhow::Result<()> {
    let (_, height) = root.dim_in_pixel();
    root.draw(&Text::new(text, (70, height as i32 - 28), (FONT, 14)))
        .map_err(plot_err)
}

/// A named polyline.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Colour.
    pub color: RGBColor,
    /// Dashed line (the other series of a pair).
    pub dashed: bool,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    fn new(name: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            color,
            dashed: false,
            points,
        }
    }

    fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

pub(crate) fn finite_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// A line chart with title, axis labels (units included) and a legend.
fn line_chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> anyhow::Result<()> {
    let (x0, x1) = finite_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = finite_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let mut chart = chart(area, title, (x_label, x0..x1), (y_label, y0..y1))?;
    for s in series {
        let color = s.color;
        // Gaps (non-finite values) split the line.
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for &p in &s.points {
            if p.0.is_finite() && p.1.is_finite() {
                if let Some(r) = runs.last_mut() {
                    r.push(p);
                }
            } else if runs.last().is_some_and(|r| !r.is_empty()) {
                runs.push(Vec::new());
            }
        }
        let style = ShapeStyle::from(&color).stroke_width(2);
        let mut first = true;
        for run in runs.into_iter().filter(|r| !r.is_empty()) {
            let drawn = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 8, 5, style))
                    .map_err(plot_err)?
            } else {
                chart
                    .draw_series(LineSeries::new(run, style))
                    .map_err(plot_err)?
            };
            if first {
                drawn.label(s.name.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
                first = false;
            }
        }
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// The scene from above on a chart in world metres: the table, the marker board (a line along
/// its face) and the bottle, with legend entries.
pub(crate) fn draw_scene(chart: &mut Chart<'_, '_>, scenario: &Scenario) -> anyhow::Result<()> {
    let board_half = hvs_control::vision::MarkerModel::default().board_size[0] / 2.0;
    let m = scenario.marker.centre;
    let t = &scenario.table;
    let grey = RGBColor(150, 150, 150);
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [
                (t.centre[0] - t.size[0] / 2.0, t.centre[1] - t.size[1] / 2.0),
                (t.centre[0] + t.size[0] / 2.0, t.centre[1] + t.size[1] / 2.0),
            ],
            grey.mix(0.3).filled(),
        )))
        .map_err(plot_err)?
        .label("table")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], grey.filled()));
    let (c, s) = (scenario.marker.yaw.sin(), -scenario.marker.yaw.cos());
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![
                (m[0] - board_half * c, m[1] - board_half * s),
                (m[0] + board_half * c, m[1] + board_half * s),
            ],
            BLACK.stroke_width(5),
        )))
        .map_err(plot_err)?
        .label("marker board")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(5)));
    let b = scenario.bottle.position;
    chart
        .draw_series(std::iter::once(Circle::new(
            (b[0], b[1]),
            6,
            RGBColor(100, 100, 100).filled(),
        )))
        .map_err(plot_err)?
        .label("bottle")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, RGBColor(100, 100, 100).filled()));
    Ok(())
}

/// Fig. 4: base (solid) and gripper (dashed) paths seen from above, with the scene.
pub fn paths(path: &Path, scenario: &Scenario, episodes: &[&EpisodeResult]) -> anyhow::Result<()> {
    let mut xs = vec![];
    let mut ys = vec![];
    for e in episodes {
        for s in e.servo_samples() {
            xs.extend([s.base.x, s.gripper.translation.x]);
            ys.extend([s.base.y, s.gripper.translation.y]);
        }
    }
    let board_half = hvs_control::vision::MarkerModel::default().board_size[0] / 2.0;
    let m = scenario.marker.centre;
    xs.extend([m[0] - board_half, m[0] + board_half]);
    ys.push(m[1]);
    let (x0, x1) = finite_range(xs.into_iter());
    let (y0, y1) = finite_range(ys.into_iter());
    // Equal scales: the plot's pixel size follows the scene's aspect.
    let span = (x1 - x0).max(y1 - y0);
    let (x0, x1, y0, y1) = {
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let half = span / 2.0 * 1.08;
        (cx - half, cx + half, cy - half, cy + half)
    };
    save_png(path, (900, 900), |root| {
        let names: Vec<&str> = episodes.iter().map(|e| e.law.name()).collect();
        let title = format!(
            "Fig. 4: base and gripper paths from above ({})",
            names.join(", ")
        );
        let mut chart = chart(
            root,
            &title,
            ("world x (m)", x0..x1),
            ("world y (m)", y0..y1),
        )?;
        draw_scene(&mut chart, scenario)?;
        for e in episodes {
            let color = method_color(e.law);
            let servo = e.servo_samples();
            let base: Vec<(f64, f64)> = servo.iter().map(|s| (s.base.x, s.base.y)).collect();
            let gripper: Vec<(f64, f64)> = servo
                .iter()
                .map(|s| (s.gripper.translation.x, s.gripper.translation.y))
                .collect();
            let style = ShapeStyle::from(&color).stroke_width(3);
            chart
                .draw_series(LineSeries::new(base.clone(), style))
                .map_err(plot_err)?
                .label(format!("{} base", e.law))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            chart
                .draw_series(DashedLineSeries::new(gripper.clone(), 8, 5, style))
                .map_err(plot_err)?
                .label(format!("{} gripper", e.law))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 8, y)], color.stroke_width(3))
                });
            for (points, _) in [(&base, 0), (&gripper, 1)] {
                if let (Some(&a), Some(&z)) = (points.first(), points.last()) {
                    chart
                        .draw_series([
                            Circle::new(a, 6, color.filled()),
                            Circle::new(z, 6, ShapeStyle::from(&color).stroke_width(2)),
                        ])
                        .map_err(plot_err)?;
                }
            }
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        footnote(
            root,
            "filled circle: start, open circle: grasp pose reached",
        )
    })
}

/// Fig. 5: the commanded velocity of every degree of freedom against time.
pub fn velocities(path: &Path, e: &EpisodeResult) -> anyhow::Result<()> {
    save_png(path, (1100, 900), |root| {
        let (top, bottom) = root.split_vertically(450);
        let joints: Vec<Series> = (0..6)
            .map(|j| {
                Series::new(
                    format!("θ̇{}", j + 1),
                    PALETTE[j],
                    e.samples.iter().map(|s| (s.t, s.command[j])).collect(),
                )
            })
            .collect();
        line_chart(
            &top,
            &format!("Fig. 5: arm joint rates ({})", e.law),
            "time (s)",
            "joint rate (rad/s)",
            &joints,
        )?;
        let base = [
            Series::new(
                "ω (rad/s)",
                PALETTE[6],
                e.samples.iter().map(|s| (s.t, s.command[6])).collect(),
            ),
            Series::new(
                "v (m/s)",
                PALETTE[7],
                e.samples.iter().map(|s| (s.t, s.command[7])).collect(),
            ),
        ];
        line_chart(
            &bottom,
            &format!("Fig. 5: base commands ({})", e.law),
            "time (s)",
            "ω (rad/s), v (m/s)",
            &base,
        )
    })
}

/// Fig. 6: distance of the gripper to the grasp pose against time while servoing (with a
/// pre-grasp way point, the plateau is the way point), one line per episode.
pub fn distance(path: &Path, episodes: &[&EpisodeResult]) -> anyhow::Result<()> {
    let waypoint = episodes.iter().any(|e| {
        e.samples
            .iter()
            .any(|s| s.phase == hvs_control::grasp::Phase::PreGrasp)
    });
    let title = if waypoint {
        "Fig. 6: gripper-to-grasp-pose distance (plateau: the pre-grasp way point)"
    } else {
        "Fig. 6: gripper-to-grasp-pose distance (straight to the grasp pose)"
    };
    save_png(path, (1100, 600), |root| {
        let series: Vec<Series> = episodes
            .iter()
            .map(|e| {
                Series::new(
                    format!("{} (ground truth)", e.law),
                    method_color(e.law),
                    e.servo_samples()
                        .iter()
                        .map(|s| (s.t, s.true_distance))
                        .collect(),
                )
            })
            .collect();
        line_chart(root, title, "time (s)", "distance (m)", &series)
    })
}

/// Fig. 7: the four marker points in the image, start to goal.
pub fn image_features(
    path: &Path,
    e: &EpisodeResult,
    (width, height): (u32, u32),
) -> anyhow::Result<()> {
    save_png(path, (1100, 700), |root| {
        let title = format!("Fig. 7: marker points in the image ({})", e.law);
        let mut chart = chart(
            root,
            &title,
            ("u (px)", 0.0..f64::from(width)),
            ("v (px)", f64::from(height)..0.0),
        )?;
        for i in 0..4 {
            let color = PALETTE[i];
            let track: Vec<(f64, f64)> = e
                .samples
                .iter()
                .filter_map(|s| s.points.map(|p| (p[i].x, p[i].y)))
                .collect();
            chart
                .draw_series(LineSeries::new(track.clone(), color.stroke_width(2)))
                .map_err(plot_err)?
                .label(format!("point {}", i + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            if let Some(&start) = track.first() {
                chart
                    .draw_series(std::iter::once(Circle::new(start, 6, color.filled())))
                    .map_err(plot_err)?;
            }
            // The goal of the last servo stage (the grasp pose).
            if let Some(s) = e.servo_samples().last() {
                let d = s.desired[i];
                chart
                    .draw_series(std::iter::once(Cross::new(
                        (d.x, d.y),
                        9,
                        BLACK.stroke_width(3),
                    )))
                    .map_err(plot_err)?;
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        footnote(
            root,
            "filled circle: start, black cross: desired at the grasp pose",
        )
    })
}

/// Fig. 8: the error of the Kalman-filtered and the camera-only gripper position against
/// ground truth, per axis.
pub fn kalman(path: &Path, e: &EpisodeResult) -> anyhow::Result<()> {
    let stats = e.filter_stats();
    save_png(path, (1100, 1000), |root| {
        let panels = root.split_evenly((3, 1));
        for (axis, area) in panels.iter().enumerate() {
            let name = ["x", "y", "z"][axis];
            let error = |pick: fn(&hvs_runtime::Sample) -> Option<nalgebra::Isometry3<f64>>| {
                e.samples
                    .iter()
                    .map(|s| {
                        let v = pick(s).map_or(f64::NAN, |p| {
                            (p.translation.vector - s.gripper.translation.vector)[axis] * 1e3
                        });
                        (s.t, v)
                    })
                    .collect::<Vec<_>>()
            };
            let title = if axis == 0 {
                format!(
                    "Fig. 8: gripper position error ({}): jitter raw {:.2} mm, filtered {:.2} mm",
                    e.law,
                    stats.raw_jitter_m * 1e3,
                    stats.filtered_jitter_m * 1e3
                )
            } else {
                String::new()
            };
            line_chart(
                area,
                &title,
                "time (s)",
                &format!("{name} error (mm)"),
                &[
                    Series::new("camera only (Eq. 51)", PALETTE[1], error(|s| s.raw_gripper)),
                    Series::new(
                        "Kalman filtered",
                        PALETTE[0],
                        error(|s| s.estimated_gripper),
                    )
                    .dashed(),
                ],
            )?;
        }
        Ok(())
    })
}
