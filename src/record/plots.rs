//! Figures of a run, as PNG (the paper's figures 6 to 9, and more): feature trajectories in both
//! images, feature errors, the rig's twist, the paths of the tool and the cube, joint velocities
//! against their limits, and the stage over time.

use std::path::Path;

use plotters::prelude::*;

use crate::servo::POINTS;
use crate::sim::plan::CornerPixels;
use crate::sim::run::{RunOutcome, StepRecord};

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const SIZE: (u32, u32) = (960, 540);
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Why a figure could not be drawn or written (plotters' errors, the PNG encoder's, I/O).
pub type PlotError = Box<dyn std::error::Error + Send + Sync>;
pub type PlotResult = Result<(), PlotError>;

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// PNG through the image crate the project already uses (plotters' own encoder would pull in a
/// second, older version of it).
fn save(path: &Path, size: (u32, u32), rgb: Vec<u8>) -> PlotResult {
    let image = image::RgbImage::from_raw(size.0, size.1, rgb).ok_or("plot buffer size")?;
    super::save_png(path, &image).map_err(|e| crate::io_message(&e))?;
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(chart: &mut ChartContext<'a, DB, CT>) -> PlotResult
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

/// Lines over time, one per series; NaN breaks a line.
fn time_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    t: &[f64],
    series: &[(String, Vec<f64>)],
    hlines: &[(f64, &str)],
) -> PlotResult {
    let mut buffer = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let t_max = t.last().copied().unwrap_or(1.0).max(1e-3);
    let (mut lo, mut hi) = range(series.iter().flat_map(|(_, v)| v.iter().copied()).chain(hlines.iter().map(|h| h.0)));
    if lo == hi {
        lo -= 1.0;
        hi += 1.0;
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_max, lo..hi)?;
    chart.configure_mesh().x_desc("t (s)").y_desc(y_label).label_style(("sans-serif", 15)).draw()?;
    for (k, (name, values)) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        // NaN breaks the line: one segment per run of finite values (at least one, for the legend).
        let mut segments = vec![Vec::new()];
        for (&ti, &v) in t.iter().zip(values) {
            match (v.is_finite(), segments.last().is_none_or(Vec::is_empty)) {
                #[expect(clippy::expect_used, reason = "a segment is pushed before any point is added to the last one")]
                (true, _) => segments.last_mut().expect("one").push((ti, v)),
                (false, false) => segments.push(Vec::new()),
                (false, true) => {}
            }
        }
        for (i, segment) in segments.into_iter().enumerate() {
            let drawn = chart.draw_series(LineSeries::new(segment, color.stroke_width(2)))?;
            if i == 0 {
                drawn
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
            }
        }
    }
    for (v, name) in hlines {
        chart
            .draw_series(LineSeries::new(vec![(0.0, *v), (t_max, *v)], BLACK.mix(0.5).stroke_width(1)))?
            .label(name.to_string())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.5)));
    }
    legend(&mut chart)?;
    root.present()?;
    drop(chart);
    drop(root);
    save(path, SIZE, buffer)
}

/// A point of an xy plot, with an interval around y (NaN bounds: none drawn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XyPoint {
    pub x: f64,
    pub y: f64,
    pub lo: f64,
    pub hi: f64,
}

impl XyPoint {
    pub fn new(x: f64, y: f64) -> Self {
        XyPoint { x, y, lo: f64::NAN, hi: f64::NAN }
    }
}

/// Lines through points (x, y), with a marker at each point and a bar over its interval, one
/// line per series (a sweep's metrics against a parameter); `y_range` fixes the y axis (a rate
/// in [0, 1]).
pub fn xy_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<XyPoint>)],
    y_range: Option<(f64, f64)>,
) -> PlotResult {
    register_font();
    let mut buffer = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let points = || series.iter().flat_map(|(_, p)| p.iter());
    let (x_lo, x_hi) = range(points().map(|p| p.x));
    let (y_lo, y_hi) = y_range
        .unwrap_or_else(|| range(points().flat_map(|p| [p.y, p.lo, p.hi]).filter(|v| v.is_finite()).chain([0.0])));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 15)).draw()?;
    // Series at the same x are nudged apart so that their bars do not hide each other.
    let nudge = (x_hi - x_lo) * 0.006;
    let middle = (series.len() as f64 - 1.0) / 2.0;
    for (k, (name, pts)) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let dx = (k as f64 - middle) * nudge;
        let pts: Vec<XyPoint> = pts.iter().copied().filter(|p| p.x.is_finite() && p.y.is_finite()).collect();
        let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.x + dx, p.y)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        let bars = pts.iter().filter(|p| p.lo.is_finite() && p.hi.is_finite());
        chart.draw_series(
            bars.map(|p| PathElement::new(vec![(p.x + dx, p.lo), (p.x + dx, p.hi)], color.stroke_width(2))),
        )?;
    }
    legend(&mut chart)?;
    root.present()?;
    drop(chart);
    drop(root);
    save(path, SIZE, buffer)
}

/// Feature trajectories in one image (pixels, v down), with the goal.
fn image_plot(
    path: &Path,
    title: &str,
    records: &[StepRecord],
    cam: usize,
    goal: &[[f64; 4]; POINTS],
    size: (u32, u32),
) -> PlotResult {
    let size_px = (800, 640);
    let mut buffer = vec![0u8; (size_px.0 * size_px.1 * 3) as usize];
    let root = BitMapBackend::with_buffer(&mut buffer, size_px).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..size.0 as f64, size.1 as f64..0.0)?;
    chart.configure_mesh().x_desc("u (px)").y_desc("v (px)").label_style(("sans-serif", 15)).draw()?;
    for i in 0..POINTS {
        let color = COLORS[i];
        let pts: Vec<(f64, f64)> = records
            .iter()
            .map(|r| (r.measured[i][2 * cam], r.measured[i][2 * cam + 1]))
            .filter(|(u, v)| u.is_finite() && v.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
            .label(format!("corner {i}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        if let Some(&p) = pts.first() {
            chart.draw_series(std::iter::once(Circle::new(p, 5, color.filled())))?;
        }
        let g = (goal[i][2 * cam], goal[i][2 * cam + 1]);
        chart.draw_series(std::iter::once(Cross::new(g, 8, color.stroke_width(3))))?;
    }
    legend(&mut chart)?;
    root.present()?;
    drop(chart);
    drop(root);
    save(path, size_px, buffer)
}

/// Writes the figures of a run into `dir` (created if needed).
pub fn write(
    dir: &Path,
    records: &[StepRecord],
    outcome: &RunOutcome,
    image_size: (u32, u32),
    joint_limit: Option<f64>,
) -> PlotResult {
    register_font();
    std::fs::create_dir_all(dir)?;
    let goal = &outcome.goal_px;
    image_plot(
        &dir.join("features_left.png"),
        "Features in the left image (dots: start, crosses: goal)",
        records,
        0,
        goal,
        image_size,
    )?;
    image_plot(
        &dir.join("features_right.png"),
        "Features in the right image (dots: start, crosses: goal)",
        records,
        1,
        goal,
        image_size,
    )?;
    write_time_plots(dir, records, goal, joint_limit)
}

/// The figures against time: the feature error (per image, and its log), the commanded twist,
/// the paths of the rig and the cube, the joint velocities against `joint_limit`, the stage.
fn write_time_plots(dir: &Path, records: &[StepRecord], goal: &CornerPixels, joint_limit: Option<f64>) -> PlotResult {
    let t: Vec<f64> = records.iter().map(|r| r.t).collect();
    time_plot(
        &dir.join("feature_error.png"),
        "Feature error (largest distance from the goal)",
        "px",
        &t,
        &[
            ("left image".into(), image_errors(records, goal, 0)),
            ("right image".into(), image_errors(records, goal, 1)),
        ],
        &[(2.0, "2 px (converged)")],
    )?;
    let err_log: Vec<f64> = records.iter().map(|r| r.err_px.max(1e-3).log10()).collect();
    time_plot(
        &dir.join("error_norm.png"),
        "Feature error, log scale",
        "log10(px)",
        &t,
        &[("err_px".into(), err_log)],
        &[(2f64.log10(), "2 px")],
    )?;
    let twist = |k: usize| records.iter().map(|r| r.twist[k]).collect::<Vec<f64>>();
    time_plot(
        &dir.join("twist.png"),
        "Commanded rig twist (rig frame)",
        "m/s, rad/s",
        &t,
        &[
            ("vx".into(), twist(0)),
            ("vy".into(), twist(1)),
            ("vz".into(), twist(2)),
            ("wx".into(), twist(3)),
            ("wy".into(), twist(4)),
            ("wz".into(), twist(5)),
        ],
        &[],
    )?;
    let tcp_like = |f: &dyn Fn(&StepRecord) -> f64| records.iter().map(f).collect::<Vec<f64>>();
    time_plot(
        &dir.join("paths.png"),
        "Paths of the rig and the cube (world)",
        "m",
        &t,
        &[
            ("rig x".into(), tcp_like(&|r| r.world_from_true_rig.translation.x)),
            ("rig y".into(), tcp_like(&|r| r.world_from_true_rig.translation.y)),
            ("rig z".into(), tcp_like(&|r| r.world_from_true_rig.translation.z)),
            ("cube x".into(), tcp_like(&|r| r.world_from_cube.translation.x)),
            ("cube y".into(), tcp_like(&|r| r.world_from_cube.translation.y)),
            ("cube z".into(), tcp_like(&|r| r.world_from_cube.translation.z)),
        ],
        &[],
    )?;
    if let Some(limit) = joint_limit {
        let dq = |k: usize| records.iter().map(|r| r.dq[k].to_degrees()).collect::<Vec<f64>>();
        let series: Vec<(String, Vec<f64>)> = (0..6).map(|k| (format!("dq{}", k + 1), dq(k))).collect();
        let l = limit.to_degrees();
        time_plot(
            &dir.join("joint_velocities.png"),
            "Joint velocities against their limits",
            "deg/s",
            &t,
            &series,
            &[(l, "limit"), (-l, "−limit")],
        )?;
    }
    time_plot(
        &dir.join("stage.png"),
        "Stage: 0 lost, 1 rotation, 2 translation, 3 hybrid, 4 approach / lift",
        "stage",
        &t,
        &[("stage".into(), stage_levels(records))],
        &[],
    )?;
    Ok(())
}

/// The largest distance of a measured feature from its goal in image `cam` at each step (NaN
/// where a feature is missing).
fn image_errors(records: &[StepRecord], goal: &CornerPixels, cam: usize) -> Vec<f64> {
    records
        .iter()
        .map(|r| {
            (0..POINTS)
                .map(|i| {
                    let du = r.measured[i][2 * cam] - goal[i][2 * cam];
                    let dv = r.measured[i][2 * cam + 1] - goal[i][2 * cam + 1];
                    (du * du + dv * dv).sqrt()
                })
                .fold(0.0, |a: f64, b| if b.is_nan() || a.is_nan() { f64::NAN } else { a.max(b) })
        })
        .collect()
}

/// The controller's stage at each step as a level: 0 lost, 1 rotation, 2 translation, 3 hybrid,
/// 4 anything else (the approach, the lift).
fn stage_levels(records: &[StepRecord]) -> Vec<f64> {
    records
        .iter()
        .map(|r| match r.stage {
            "rotation" => 1.0,
            "translation" => 2.0,
            "hybrid" => 3.0,
            "lost" => 0.0,
            _ => 4.0,
        })
        .collect()
}
