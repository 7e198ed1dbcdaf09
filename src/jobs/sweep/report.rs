//! What a sweep writes: `trials.csv` (every trial: its cell's parameters, its seed, the summary
//! metrics under their `summary.json` names), `cells.csv` (per cell: success rate, convergence-time and
//! tracking-error percentiles) and plots of success rate and convergence time against each swept
//! parameter, one line per controller.

use std::collections::BTreeMap;
use std::path::Path;

use super::spec::{Shape, Source, Sweep, SweepError, Value, CONTROLLER};
use super::trial::TrialRecord;
use crate::record::plots::{self, XyPoint};
use crate::record::summary::{csv_field, metric_fields, Metric, Summary, METRICS};
use crate::record::write_atomic;

/// The metric columns of trials.csv, after the parameters: summary.json's keys, less the
/// wall-clock ones, which differ from run to run.
pub fn metric_columns() -> impl Iterator<Item = &'static Metric> {
    METRICS.iter().filter(|m| !m.wall_clock)
}

/// The columns of cells.csv, after the cell's grid parameters.
pub const CELL_COLUMNS: [&str; 30] = [
    "controller",
    "predictor",
    "trials",
    "invalid",
    "successes",
    "success_rate",
    "success_rate_lo",
    "success_rate_hi",
    "converged_rate",
    "converged_rate_lo",
    "converged_rate_hi",
    "convergence_time_median_s",
    "convergence_time_p90_s",
    "tracking_error_median_px",
    "tracking_error_p90_px",
    "grasp_position_error_median_mm",
    "grasp_orientation_error_median_deg",
    "vision_rms_median_px",
    "max_joint_velocity_deg_s",
    "max_retreat_median_m",
    "max_retreat_max_m",
    "path_length_median_m",
    "outcome_grasped",
    "outcome_placed",
    "outcome_tracking",
    "outcome_missed",
    "outcome_not_converged",
    "outcome_lost",
    "outcome_invalid",
    "outcome_other",
];

/// The kinds of outcome that cells.csv counts (the `outcome_<kind>` columns).
pub const OUTCOME_KINDS: [&str; 8] =
    ["grasped", "placed", "tracking", "missed", "not_converged", "lost", "invalid", "other"];

/// The kind of an outcome text ("missed: 6.1 mm > 5 mm" → "missed").
pub fn outcome_kind(outcome: &str) -> &'static str {
    let head = outcome.split([':', ',']).next().unwrap_or("").trim();
    match head {
        "grasped" => "grasped",
        "placed" => "placed",
        "tracking" => "tracking",
        "missed" | "missed the seat" => "missed",
        "not converged" => "not_converged",
        "invalid" => "invalid",
        h if h.starts_with("lost at") => "lost",
        _ => "other",
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials (None for no trials).
pub fn wilson(k: usize, n: usize) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let (z, n, p) = (1.959963984540054, n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

fn opt(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x}"),
        _ => "nan".into(),
    }
}

/// The parameters that get columns in trials.csv (the controller has its own two columns).
fn param_columns(sweep: &Sweep) -> Vec<(usize, String)> {
    sweep
        .params
        .iter()
        .enumerate()
        .filter(|(_, p)| p.key != CONTROLLER)
        .flat_map(|(i, p)| p.columns().into_iter().map(move |c| (i, c)))
        .collect()
}

pub fn trials_header(sweep: &Sweep) -> String {
    let mut cols: Vec<String> = ["trial", "cell", "repeat", "seed"].map(String::from).to_vec();
    cols.extend(param_columns(sweep).into_iter().map(|(_, c)| c));
    cols.extend(["status", "success", "controller", "predictor"].map(String::from));
    cols.extend(metric_columns().map(|m| m.key.to_string()));
    cols.iter().map(|c| csv_field(c)).collect::<Vec<_>>().join(",")
}

pub fn trials_row(sweep: &Sweep, r: &TrialRecord) -> String {
    let mut f: Vec<String> = vec![r.trial.to_string(), r.cell.to_string(), r.repeat.to_string(), r.seed.to_string()];
    for p_index in sweep.params.iter().enumerate().filter(|(_, p)| p.key != CONTROLLER).map(|(i, _)| i) {
        let (p, v) = (&sweep.params[p_index], &r.values[p_index]);
        match (p.shape, v) {
            (Shape::Vector(n), Value::Vector(x)) => (0..n).for_each(|i| f.push(opt(x.get(i).copied()))),
            (Shape::Vector(n), v) => (0..n).for_each(|_| f.push(v.to_string())),
            (_, v) => f.push(v.to_string()),
        }
    }
    f.extend([r.status.clone(), r.success.to_string(), r.controller.clone(), r.predictor.clone()]);
    let mut metrics = metric_fields(r.summary.as_ref(), metric_columns(), "nan");
    // A trial that could not run ended as its status says ("invalid: why").
    if r.summary.is_none() {
        if let Some(k) = metric_columns().position(|m| m.key == "outcome") {
            metrics[k] = r.status.clone();
        }
    }
    f.extend(metrics);
    f.iter().map(|s| csv_field(s)).collect::<Vec<_>>().join(",")
}

/// trials.csv as text, rows by trial id.
pub fn trials_csv(sweep: &Sweep, records: &BTreeMap<usize, TrialRecord>) -> String {
    let mut s = trials_header(sweep);
    s.push('\n');
    for r in records.values() {
        s.push_str(&trials_row(sweep, r));
        s.push('\n');
    }
    s
}

/// The q-quantile (0–1) with linear interpolation between order statistics (NumPy's default).
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(v[lo] + (v[hi] - v[lo]) * (h - lo as f64))
}

/// The median and the 10th and 90th percentiles of a value over a group of trials (None where
/// no trial has one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub median: Option<f64>,
    pub p10: Option<f64>,
    pub p90: Option<f64>,
}

impl Spread {
    pub fn of(values: &[f64]) -> Spread {
        Spread { median: quantile(values, 0.5), p10: quantile(values, 0.1), p90: quantile(values, 0.9) }
    }
}

/// Aggregates of a group of trials.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub trials: usize,
    pub invalid: usize,
    pub successes: usize,
    /// Successes over valid trials, with its 95 % Wilson interval.
    pub success_rate: Option<f64>,
    pub success_interval: Option<(f64, f64)>,
    pub converged_rate: Option<f64>,
    pub converged_interval: Option<(f64, f64)>,
    /// Trials per outcome kind, in the order of [`OUTCOME_KINDS`].
    pub outcomes: [usize; 8],
    /// The convergence time's median and 10th and 90th percentiles, s.
    pub convergence_time_s: Spread,
    pub tracking_error_median_px: Option<f64>,
    pub tracking_error_p90_px: Option<f64>,
    pub grasp_position_error_median_mm: Option<f64>,
    pub grasp_orientation_error_median_deg: Option<f64>,
    pub vision_rms_median_px: Option<f64>,
    pub max_joint_velocity_deg_s: Option<f64>,
    /// The median and the largest max retreat of the cell's trials, m.
    pub max_retreat_median_m: Option<f64>,
    pub max_retreat_max_m: Option<f64>,
    /// The rig's path length over the servo phase: median, 10th and 90th percentiles, m.
    pub path_length_m: Spread,
    /// The median over the trials of each one's largest joint velocity (the largest of them all
    /// is `max_joint_velocity_deg_s`).
    pub max_joint_velocity_median_deg_s: Option<f64>,
}

pub fn stats<'a>(records: impl IntoIterator<Item = &'a TrialRecord>) -> Stats {
    let records: Vec<&TrialRecord> = records.into_iter().collect();
    let valid: Vec<&Summary> = records.iter().filter_map(|r| r.summary.as_ref()).collect();
    let of = |f: &dyn Fn(&Summary) -> Option<f64>| valid.iter().filter_map(|m| f(m)).collect::<Vec<f64>>();
    let n = valid.len();
    let rate = |k: usize| (n > 0).then(|| k as f64 / n as f64);
    let successes = records.iter().filter(|r| r.success).count();
    let conv = of(&|m| m.metrics.convergence_time_s);
    let converged = valid.iter().filter(|m| m.metrics.converged).count();
    let mut outcomes = [0; 8];
    for r in &records {
        let kind = match &r.summary {
            Some(s) => outcome_kind(&s.outcome),
            None => "invalid",
        };
        #[expect(clippy::expect_used, reason = "outcome_kind returns one of OUTCOME_KINDS")]
        let k = OUTCOME_KINDS.iter().position(|k| *k == kind).expect("a known kind");
        outcomes[k] += 1;
    }
    let track = of(&|m| m.metrics.max_tracking_error_px);
    Stats {
        trials: records.len(),
        invalid: records.len() - n,
        successes,
        success_rate: rate(successes),
        success_interval: wilson(successes, n),
        converged_rate: rate(converged),
        converged_interval: wilson(converged, n),
        outcomes,
        convergence_time_s: Spread::of(&conv),
        tracking_error_median_px: quantile(&track, 0.5),
        tracking_error_p90_px: quantile(&track, 0.9),
        grasp_position_error_median_mm: quantile(&of(&|m| m.result.grasp_position_error_mm), 0.5),
        grasp_orientation_error_median_deg: quantile(&of(&|m| m.result.grasp_orientation_error_deg), 0.5),
        vision_rms_median_px: quantile(&of(&|m| m.metrics.vision_rms_error_px), 0.5),
        max_joint_velocity_deg_s: of(&|m| m.metrics.max_joint_velocity_deg_s).into_iter().reduce(f64::max),
        max_retreat_median_m: quantile(&of(&|m| m.metrics.max_retreat_m), 0.5),
        max_retreat_max_m: of(&|m| m.metrics.max_retreat_m).into_iter().reduce(f64::max),
        path_length_m: Spread::of(&of(&|m| m.metrics.path_length_m)),
        max_joint_velocity_median_deg_s: quantile(&of(&|m| m.metrics.max_joint_velocity_deg_s), 0.5),
    }
}

fn one_or_mixed<'a>(mut it: impl Iterator<Item = &'a str>) -> String {
    let first = it.next().unwrap_or("");
    if it.all(|x| x == first) {
        first.to_string()
    } else {
        "mixed".into()
    }
}

/// cells.csv as text, one row per cell.
pub fn cells_csv(sweep: &Sweep, records: &BTreeMap<usize, TrialRecord>) -> String {
    let mut cols: Vec<String> = vec!["cell".into()];
    cols.extend(sweep.grid_params().filter(|p| p.key != CONTROLLER).map(|p| p.key.clone()));
    cols.extend(CELL_COLUMNS.map(String::from));
    let mut s = cols.iter().map(|c| csv_field(c)).collect::<Vec<_>>().join(",");
    s.push('\n');
    let mut by_cell: BTreeMap<usize, Vec<&TrialRecord>> = BTreeMap::new();
    records.values().for_each(|r| by_cell.entry(r.cell).or_default().push(r));
    for (cell, rs) in by_cell {
        let mut f = vec![cell.to_string()];
        for (p, v) in sweep.grid_params().zip(&sweep.cells[cell]) {
            if p.key != CONTROLLER {
                f.push(v.to_string());
            }
        }
        let st = stats(rs.iter().copied());
        f.push(one_or_mixed(rs.iter().map(|r| r.controller.as_str())));
        f.push(one_or_mixed(rs.iter().map(|r| r.predictor.as_str())));
        f.extend([st.trials.to_string(), st.invalid.to_string(), st.successes.to_string()]);
        for v in [
            st.success_rate,
            st.success_interval.map(|i| i.0),
            st.success_interval.map(|i| i.1),
            st.converged_rate,
            st.converged_interval.map(|i| i.0),
            st.converged_interval.map(|i| i.1),
            st.convergence_time_s.median,
            st.convergence_time_s.p90,
            st.tracking_error_median_px,
            st.tracking_error_p90_px,
            st.grasp_position_error_median_mm,
            st.grasp_orientation_error_median_deg,
            st.vision_rms_median_px,
            st.max_joint_velocity_deg_s,
            st.max_retreat_median_m,
            st.max_retreat_max_m,
            st.path_length_m.median,
        ] {
            f.push(opt(v));
        }
        f.extend(st.outcomes.iter().map(|k| k.to_string()));
        s.push_str(&f.iter().map(|x| csv_field(x)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// The cells for a terminal: grid values and controller, success rate, median and 90th
/// percentile convergence time.
pub fn cells_table(sweep: &Sweep, records: &BTreeMap<usize, TrialRecord>) -> String {
    let show = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.2}"));
    let mut by_cell: BTreeMap<usize, Vec<&TrialRecord>> = BTreeMap::new();
    records.values().for_each(|r| by_cell.entry(r.cell).or_default().push(r));
    let mut rows = Vec::new();
    for (cell, rs) in by_cell {
        let st = stats(rs.iter().copied());
        let grid: Vec<String> = sweep
            .grid_params()
            .zip(&sweep.cells[cell])
            .filter(|(p, _)| p.key != CONTROLLER)
            .map(|(p, v)| format!("{}={v}", p.key))
            .collect();
        let who = format!(
            "{}+{}",
            one_or_mixed(rs.iter().map(|r| r.controller.as_str())),
            one_or_mixed(rs.iter().map(|r| r.predictor.as_str()))
        );
        let ci = st.success_interval.map_or("".to_string(), |(lo, hi)| format!("{lo:.2}–{hi:.2}"));
        let label = format!("{} {who}", grid.join(" ")).trim().to_string();
        rows.push((label, st, ci));
    }
    // The cells' column as wide as its longest name, so that the numbers line up.
    let w = rows.iter().map(|(label, _, _)| label.chars().count()).max().unwrap_or(0).max(56);
    let mut s =
        format!("{:<w$} {:>8} {:>13} {:>14} {:>10}\n", "cell", "success", "(95 % CI)", "t conv 50 %", "90 % (s)");
    for (label, st, ci) in rows {
        s.push_str(&format!(
            "{label:<w$} {:>8} {:>13} {:>14} {:>10}\n",
            show(st.success_rate),
            ci,
            show(st.convergence_time_s.median),
            show(st.convergence_time_s.p90)
        ));
    }
    s
}

/// A parameter's value in a trial as a number on a plot's axis: the cell's grid value (a length
/// given for a vector stays that length), or the drawn value (a vector: its length).
fn x_of(sweep: &Sweep, p_index: usize, r: &TrialRecord) -> Option<f64> {
    let p = &sweep.params[p_index];
    match &p.source {
        Source::Grid(_) => {
            let g = sweep.grid_params().position(|q| q.key == p.key)?;
            sweep.cells[r.cell][g].magnitude()
        }
        Source::Random(_) => r.values[p_index].magnitude(),
        // A perturbation: how far the trial is from the base value.
        Source::Perturb { base, .. } => match (&r.values[p_index], base) {
            (Value::Vector(v), Value::Vector(b)) => {
                Some(v.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt())
            }
            (Value::Number(v), Value::Number(b)) => Some(v - b),
            _ => None,
        },
    }
}

/// One line per controller (and value of each grid parameter that is no number): its label and
/// its points.
pub type Curves = Vec<(String, Vec<XyPoint>)>;

/// One figure of a sweep's plots: file, title, y axis, curves and y range.
type Figure<'a> = (&'a str, &'a str, &'a str, &'a Curves, Option<(f64, f64)>);

/// A sweep's plotted curves against one parameter, one line per controller each.
pub struct SweepCurves {
    /// The success rate with its 95 % Wilson interval.
    pub success: Curves,
    /// The median convergence time, bar from the 10th to the 90th percentile.
    pub time: Curves,
    /// The median max retreat, bar up to the largest.
    pub retreat: Curves,
    /// The median path length, bar from the 10th to the 90th percentile.
    pub path: Curves,
    /// The median of the trials' peak joint velocities, bar up to the largest.
    pub joint_velocity: Curves,
}

/// The curves of [`SweepCurves`] for one parameter: grid parameters at their values, random ones
/// in up to eight bins of equal count.
pub fn curves(sweep: &Sweep, p_index: usize, records: &BTreeMap<usize, TrialRecord>) -> SweepCurves {
    let xs: Vec<(f64, &TrialRecord)> =
        records.values().filter_map(|r| x_of(sweep, p_index, r).map(|x| (x, r))).collect();
    // The bin (by its representative x) of each trial.
    let key_of: Box<dyn Fn(f64) -> f64> = match sweep.params[p_index].source {
        Source::Grid(_) => Box::new(|x| x),
        Source::Random(_) | Source::Perturb { .. } => {
            let mut sorted: Vec<f64> = xs.iter().map(|p| p.0).collect();
            sorted.sort_by(f64::total_cmp);
            let bins = (sorted.len() / 10).clamp(1, 8);
            let edges: Vec<f64> = (1..bins).map(|b| sorted[b * sorted.len() / bins]).collect();
            let centres: Vec<f64> = (0..bins)
                .map(|b| {
                    let part = &sorted[b * sorted.len() / bins..(b + 1) * sorted.len() / bins];
                    part.iter().sum::<f64>() / part.len().max(1) as f64
                })
                .collect();
            Box::new(move |x| centres[edges.iter().filter(|&&e| x >= e).count()])
        }
    };
    let mut groups: BTreeMap<String, BTreeMap<u64, (f64, Vec<&TrialRecord>)>> = BTreeMap::new();
    for (x, r) in &xs {
        let k = key_of(*x);
        // A grid parameter that is no number (a robot description, say) has no axis: each of
        // its values gets lines of its own rather than being pooled with the others.
        let words: Vec<String> = sweep
            .grid_params()
            .zip(&sweep.cells[r.cell])
            .filter(|(p, v)| p.key != CONTROLLER && v.magnitude().is_none())
            .map(|(p, v)| format!("{}={v}", p.key))
            .collect();
        let label = format!("{}+{} {}", r.controller, r.predictor, words.join(" ")).trim_end().to_string();
        groups.entry(label).or_default().entry(k.to_bits()).or_insert_with(|| (k, Vec::new())).1.push(r);
    }
    let mut success = Vec::new();
    let mut time = Vec::new();
    let mut retreat = Vec::new();
    let mut path = Vec::new();
    let mut joint_velocity = Vec::new();
    for (label, bins) in groups {
        let mut pts: Vec<(f64, Stats)> = bins.into_values().map(|(x, rs)| (x, stats(rs))).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        success.push((
            label.clone(),
            pts.iter()
                .filter_map(|(x, s)| {
                    let (lo, hi) = s.success_interval?;
                    Some(XyPoint { x: *x, y: s.success_rate?, lo, hi })
                })
                .collect(),
        ));
        // A median with a bar from `lo` to `hi` (each the median where missing).
        let band = |mid: &dyn Fn(&Stats) -> Option<f64>,
                    lo: &dyn Fn(&Stats) -> Option<f64>,
                    hi: &dyn Fn(&Stats) -> Option<f64>| {
            pts.iter()
                .filter_map(|(x, s)| {
                    let y = mid(s)?;
                    Some(XyPoint { x: *x, y, lo: lo(s).unwrap_or(y), hi: hi(s).unwrap_or(y) })
                })
                .collect::<Vec<_>>()
        };
        path.push((
            label.clone(),
            band(&|s| s.path_length_m.median, &|s| s.path_length_m.p10, &|s| s.path_length_m.p90),
        ));
        joint_velocity.push((
            label.clone(),
            band(&|s| s.max_joint_velocity_median_deg_s, &|s| s.max_joint_velocity_median_deg_s, &|s| {
                s.max_joint_velocity_deg_s
            }),
        ));
        retreat.push((
            label.clone(),
            band(&|s| s.max_retreat_median_m, &|s| s.max_retreat_median_m, &|s| s.max_retreat_max_m),
        ));
        time.push((
            label,
            pts.iter()
                .filter_map(|(x, s)| {
                    let y = s.convergence_time_s.median?;
                    // The 10th to the 90th percentile of the convergence time.
                    Some(XyPoint {
                        x: *x,
                        y,
                        lo: s.convergence_time_s.p10.unwrap_or(y),
                        hi: s.convergence_time_s.p90.unwrap_or(y),
                    })
                })
                .collect(),
        ));
    }
    SweepCurves { success, time, retreat, path, joint_velocity }
}

fn file_safe(key: &str) -> String {
    key.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect()
}

/// Writes trials.csv (the trials present) and, for a complete sweep, cells.csv and the plots.
pub fn write(
    sweep: &Sweep,
    dir: &Path,
    records: &BTreeMap<usize, TrialRecord>,
    complete: bool,
) -> Result<(), SweepError> {
    let io = |p: &Path, e: std::io::Error| SweepError::Write { path: p.to_path_buf(), what: "cannot write", source: e };
    let p = dir.join("trials.csv");
    write_atomic(&p, trials_csv(sweep, records).as_bytes()).map_err(|e| io(&p, e))?;
    if !complete {
        return Ok(());
    }
    let p = dir.join("cells.csv");
    write_atomic(&p, cells_csv(sweep, records).as_bytes()).map_err(|e| io(&p, e))?;
    let plot_dir = dir.join("plots");
    std::fs::create_dir_all(&plot_dir).map_err(|e| io(&plot_dir, e))?;
    for (i, p) in sweep.params.iter().enumerate() {
        if p.key == CONTROLLER || !matches!(p.shape, Shape::Scalar { .. } | Shape::Vector(_)) {
            continue;
        }
        let SweepCurves { success, time, retreat, path, joint_velocity } = curves(sweep, i, records);
        let label = match (&p.source, p.shape) {
            (Source::Perturb { .. }, Shape::Vector(_)) => format!("{}: distance from the base value", p.key),
            (Source::Perturb { .. }, _) => format!("{}: change from the base value", p.key),
            (_, Shape::Vector(_)) => format!("{} (length)", p.key),
            _ => p.key.clone(),
        };
        let plot_err = |e: crate::record::plots::PlotError| SweepError::Io {
            path: plot_dir.clone(),
            message: format!("cannot draw: {e}"),
        };
        let name = file_safe(&p.key);
        // (file, title, y axis, curves, y range)
        let figures: [Figure; 5] = [
            ("success", "Success rate (95 % Wilson interval)", "success rate", &success, Some((-0.02, 1.02))),
            ("convergence", "Convergence time (median, 10–90 %)", "convergence time (s)", &time, None),
            ("retreat", "Max retreat (median, bar to the largest)", "max retreat (m)", &retreat, None),
            ("path", "Path length of the rig (median, 10–90 %)", "path length (m)", &path, None),
            (
                "joint_velocity",
                "Peak joint velocity (median, bar to the largest)",
                "peak joint velocity (deg/s)",
                &joint_velocity,
                None,
            ),
        ];
        for (file, title, y_label, lines, range) in figures {
            plots::xy_plot(
                &plot_dir.join(format!("{file}_vs_{name}.png")),
                &format!("{title} against {}", p.key),
                &label,
                y_label,
                lines,
                range,
            )
            .map_err(plot_err)?;
        }
    }
    Ok(())
}
