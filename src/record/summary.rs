//! A run's metrics and its `summary.json`: the metrics accumulated step by step, how the run
//! ended in words, and the one list of metrics ([`METRICS`]) from which every table and CSV of
//! metrics is made.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::scenario::{Scenario, TaskKind};
use crate::servo::POINTS;
use crate::sim::run::{Phase, RunOutcome, StepRecord};
use crate::sim::task::TaskResult;

/// The metrics of a run's servo phase (the visual servo on the cube: before a grasp's approach,
/// or the whole of a tracking run), and of the whole run where they say so.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Metrics {
    pub converged: bool,
    /// The first time after which the feature error stays ≤ 2 px to the end of the servo phase.
    pub convergence_time_s: Option<f64>,
    /// The largest and the RMS feature error over the tracking window (the last `task.track_s`
    /// of the servo phase); for every run whose servo phase lasts that long.
    pub max_tracking_error_px: Option<f64>,
    pub rms_tracking_error_px: Option<f64>,
    /// The largest increase of the rig's distance to the cube over its start value, m.
    pub max_retreat_m: Option<f64>,
    /// The length of the rig's path over the servo phase, m.
    pub path_length_m: Option<f64>,
    /// Over the whole run.
    pub max_joint_velocity_deg_s: Option<f64>,
    pub final_feature_error_px: Option<f64>,
    /// Over the whole run: measured features against the exact projections.
    pub vision_rms_error_px: Option<f64>,
    /// The same per phase: the servo on the cube, the approach to it, and the placing (the
    /// servo on the fixture's seat and the insertion), each over its own steps.
    pub vision_rms_error_servo_px: Option<f64>,
    pub vision_rms_error_approach_px: Option<f64>,
    pub vision_rms_error_place_px: Option<f64>,
    /// Over the servo phase: of the corner images whose exact projection lies in the image, the
    /// fraction that vision measured (a pair that stereo matching rejects counts as missed).
    pub detection_rate: Option<f64>,
}

/// Feature error threshold of the convergence time.
pub const CONVERGED_PX: f64 = 2.0;

/// The metrics over the steps of a run, fed one step at a time (so a long run need not keep its
/// steps in memory; the tracking window is the one bounded buffer).
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    /// Steps in the tracking window.
    window: usize,
    /// The feature errors of the last `window` servo steps.
    recent: VecDeque<f64>,
    servo_steps: usize,
    /// Start of the current stretch of servo steps at or below 2 px.
    since: Option<f64>,
    /// The rig's distance to the cube at the first servo step, and the largest increase on it.
    start_distance: Option<f64>,
    retreat: f64,
    /// The rig's position at the last servo step, and the length of its path so far.
    last_rig: Option<nalgebra::Vector3<f64>>,
    path: f64,
    final_err: Option<f64>,
    max_dq: Option<f64>,
    /// Σ squared error and count, over the run and per phase (servo, approach, place).
    sq: f64,
    n: usize,
    phase_sq: [(f64, usize); 3],
    /// Servo phase: corner images in view, and of them measured.
    in_view: usize,
    detected: usize,
    steps: usize,
}

impl MetricsAccumulator {
    /// For a run whose tracking window is `track_s` of control periods `dt`.
    pub fn new(track_s: f64, dt: f64) -> Self {
        MetricsAccumulator {
            window: ((track_s / dt).round() as usize).max(1),
            recent: VecDeque::new(),
            servo_steps: 0,
            since: None,
            start_distance: None,
            retreat: 0.0,
            last_rig: None,
            path: 0.0,
            final_err: None,
            max_dq: None,
            sq: 0.0,
            n: 0,
            phase_sq: [(0.0, 0); 3],
            in_view: 0,
            detected: 0,
            steps: 0,
        }
    }

    /// For a scenario's run.
    pub fn for_scenario(sc: &Scenario) -> Self {
        Self::new(sc.task.track_s, sc.dt)
    }

    pub fn push(&mut self, r: &StepRecord) {
        self.steps += 1;
        if r.phase == Phase::Servo {
            self.servo_steps += 1;
            self.final_err = Some(r.err_px);
            if r.err_px.is_finite() && r.err_px <= CONVERGED_PX {
                self.since.get_or_insert(r.t);
            } else {
                self.since = None;
            }
            self.recent.push_back(r.err_px);
            if self.recent.len() > self.window {
                self.recent.pop_front();
            }
            let d = (r.world_from_true_rig.translation.vector - r.world_from_cube.translation.vector).norm();
            let d0 = *self.start_distance.get_or_insert(d);
            self.retreat = self.retreat.max(d - d0);
            let p = r.world_from_true_rig.translation.vector;
            if let Some(last) = self.last_rig.replace(p) {
                self.path += (p - last).norm();
            }
        }
        for v in r.dq.iter().filter(|v| v.is_finite()) {
            let d = v.abs().to_degrees();
            self.max_dq = Some(self.max_dq.map_or(d, |m| m.max(d)));
        }
        let phase = match r.phase {
            Phase::Servo => Some(0),
            Phase::Approach => Some(1),
            Phase::Place | Phase::Insert => Some(2),
            _ => None,
        };
        for i in 0..POINTS {
            for cam in 0..2 {
                let (mu, mv) = (r.measured[i][2 * cam], r.measured[i][2 * cam + 1]);
                let (tu, tv) = (r.truth[i][2 * cam], r.truth[i][2 * cam + 1]);
                if r.phase == Phase::Servo && tu.is_finite() {
                    self.in_view += 1;
                    self.detected += mu.is_finite() as usize;
                }
                if mu.is_finite() && tu.is_finite() {
                    let e2 = (mu - tu).powi(2) + (mv - tv).powi(2);
                    self.sq += e2;
                    self.n += 1;
                    if let Some(k) = phase {
                        self.phase_sq[k].0 += e2;
                        self.phase_sq[k].1 += 1;
                    }
                }
            }
        }
    }

    /// Steps pushed so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    pub fn metrics(&self) -> Metrics {
        // The tracking window: the last `window` servo steps, when the servo phase lasted that
        // long; frames with a feature missing have no error and are left out.
        let tracked: Vec<f64> = self.recent.iter().copied().filter(|e| e.is_finite()).collect();
        let full = self.servo_steps >= self.window && !tracked.is_empty();
        let max = tracked.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let rms = (tracked.iter().map(|e| e * e).sum::<f64>() / tracked.len() as f64).sqrt();
        Metrics {
            converged: self.since.is_some(),
            convergence_time_s: self.since,
            max_tracking_error_px: full.then_some(max),
            rms_tracking_error_px: full.then_some(rms),
            max_retreat_m: self.start_distance.map(|_| self.retreat),
            path_length_m: self.last_rig.map(|_| self.path),
            max_joint_velocity_deg_s: self.max_dq,
            final_feature_error_px: self.final_err.filter(|e| e.is_finite()),
            vision_rms_error_px: (self.n > 0).then(|| (self.sq / self.n as f64).sqrt()),
            vision_rms_error_servo_px: phase_rms(self.phase_sq[0]),
            vision_rms_error_approach_px: phase_rms(self.phase_sq[1]),
            vision_rms_error_place_px: phase_rms(self.phase_sq[2]),
            detection_rate: (self.in_view > 0).then(|| self.detected as f64 / self.in_view as f64),
        }
    }
}

fn phase_rms((sq, n): (f64, usize)) -> Option<f64> {
    (n > 0).then(|| (sq / n as f64).sqrt())
}

/// The metrics of a whole run of `sc` (convergence is judged over the servo phase).
pub fn metrics(sc: &Scenario, records: &[StepRecord]) -> Metrics {
    let mut m = MetricsAccumulator::for_scenario(sc);
    records.iter().for_each(|r| m.push(r));
    m.metrics()
}

/// How a run ended, in a few words: "grasped", "placed", "tracking", "missed: 6.1 mm > 5 mm",
/// "not converged", "lost at 3.2 s" (sweeps add "invalid: why" for a run that cannot start).
pub fn outcome_text(sc: &Scenario, o: &RunOutcome, m: &Metrics) -> String {
    let task = &sc.task;
    let missed = |mm: f64, deg: f64, tol_mm: f64, tol_deg: f64, what: &str| {
        if mm > tol_mm {
            format!("{what}: {mm:.1} mm > {tol_mm} mm")
        } else {
            format!("{what}: {deg:.1}° > {tol_deg}°")
        }
    };
    if let (Some(f), Some(_)) = (&sc.fixture, o.result.place_time_s) {
        return if o.result.placed {
            "placed".into()
        } else {
            let (mm, deg) = (
                o.result.placement_position_error_mm.unwrap_or(f64::NAN),
                o.result.placement_orientation_error_deg.unwrap_or(f64::NAN),
            );
            missed(mm, deg, f.tolerance_mm, f.tolerance_deg, "missed the seat")
        };
    }
    if o.result.grasp_time_s.is_some() {
        return match (o.result.grasped, task.kind) {
            (true, TaskKind::Assemble) => "grasped, not placed".into(),
            (true, _) => "grasped".into(),
            (false, _) => {
                let (mm, deg) = (
                    o.result.grasp_position_error_mm.unwrap_or(f64::NAN),
                    o.result.grasp_orientation_error_deg.unwrap_or(f64::NAN),
                );
                missed(mm, deg, task.grasp_tolerance_mm, task.grasp_tolerance_deg, "missed")
            }
        };
    }
    if let Some(t) = o.lost_since {
        return format!("lost at {t:.1} s");
    }
    match (m.converged, task.kind) {
        (true, TaskKind::Track) => "tracking".into(),
        (true, _) => "converged, no grasp in time".into(),
        (false, _) => "not converged".into(),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub t: f64,
    pub what: String,
}

/// summary.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub predictor: String,
    /// How the run ended ([`outcome_text`]).
    pub outcome: String,
    /// The metrics of the servo phase and of the whole run.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// The grasp and the placement.
    #[serde(flatten)]
    pub result: TaskResult,
    pub steps: usize,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub loop_rate_hz: f64,
    pub renderer: String,
    /// The true cameras' intrinsics (width, height, fx, fy, cx, cy; and distortion when any).
    pub camera: crate::camera::Intrinsics,
    pub baseline_m: f64,
    pub cube_size_m: f64,
    pub seed: u64,
    pub feature_source: String,
    pub noise_sigma: f64,
    /// The largest row gap stereo matching accepts anywhere in the view: `vision.row_tolerance_px`
    /// plus the calibration's largest epipolar error (`calibration.epipolar_error_px`), pixels.
    pub row_tolerance_px: f64,
    pub events: Vec<Event>,
    /// The camera's timing and how its frames were made, for a camera with an exposure or a
    /// rolling shutter (absent for an instantaneous one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure: Option<ExposureSummary>,
    /// The sensor, for an EMVA sensor model (absent for the Gaussian one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<SensorSummary>,
    /// What the scenario's `[randomize]` drew for this run, key → value (absent without one).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub randomized: std::collections::BTreeMap<String, serde_json::Value>,
}

/// summary.json's `exposure`: the camera's timing, and the sub-frames its frames took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExposureSummary {
    pub shutter: String,
    pub exposure_s: f64,
    /// The rolling shutter's readout (0 for a global one).
    pub readout_s: f64,
    /// Whether the loop stamped each measurement with its rows' time ("used") or took it as
    /// seen at the step ("ignored": `vision.ignore_capture_time`).
    pub capture_time: String,
    /// Frames rendered from sub-frames, the mean and the most sub-frames a frame took, the
    /// frames whose number `camera.max_subframes` cut, and the fastest image motion of the
    /// cube's corners a frame was split for (px/s).
    pub frames: u64,
    pub subframes_mean: f64,
    pub subframes_max: u64,
    pub frames_cut: u64,
    pub fastest_px_s: f64,
    /// The exposures the frames took (they differ with `camera.auto_exposure`), s.
    pub exposure_min_s: f64,
    pub exposure_mean_s: f64,
    pub exposure_max_s: f64,
}

/// The sensor and the lens of a run whose camera is not the ideal one (an EMVA sensor,
/// vignetting, defocus or JPEG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorSummary {
    /// "gaussian" or "emva", and its bits (8 for the Gaussian one).
    pub model: String,
    pub bits: u32,
    pub illuminance_lux: f64,
    pub f_number: f64,
    /// Whether auto exposure chose the exposures.
    pub auto_exposure: bool,
    /// "none", "cos4" or "polynomial".
    pub vignetting: String,
    pub focus_distance_m: Option<f64>,
    pub jpeg_quality: Option<u8>,
}

impl Summary {
    pub fn new(scenario: &Scenario, outcome: &RunOutcome, m: &Metrics, steps: usize, wall_time_s: f64) -> Summary {
        let c = &scenario.camera;
        Summary {
            scenario: scenario.name.clone(),
            controller: scenario.controller.kind.as_str().to_string(),
            predictor: scenario.controller.predictor.as_str().to_string(),
            outcome: outcome_text(scenario, outcome, m),
            metrics: m.clone(),
            result: outcome.result.clone(),
            steps,
            sim_time_s: steps as f64 * scenario.dt,
            wall_time_s,
            loop_rate_hz: if wall_time_s > 0.0 { steps as f64 / wall_time_s } else { 0.0 },
            renderer: outcome.renderer.clone(),
            camera: c.intrinsics(),
            baseline_m: c.baseline_m,
            cube_size_m: scenario.cube.size_m,
            seed: scenario.seed,
            feature_source: format!("{:?}", scenario.vision.source).to_lowercase(),
            noise_sigma: c.noise_sigma,
            row_tolerance_px: outcome.row_tolerance_px,
            events: outcome.events.iter().map(|(t, e)| Event { t: *t, what: e.to_string() }).collect(),
            exposure: exposure_summary(scenario, outcome),
            sensor: sensor_summary(scenario),
            randomized: scenario
                .drawn
                .iter()
                .map(|(k, v)| (k.clone(), serde_json::to_value(v).unwrap_or(serde_json::Value::Null)))
                .collect(),
        }
    }
}

/// The `sensor` object of a run whose camera is not the ideal one.
fn sensor_summary(scenario: &Scenario) -> Option<SensorSummary> {
    use crate::camera::lens::Vignetting;
    let c = &scenario.camera;
    let emva = c.sensor.model == crate::camera::sensor::SensorModel::Emva;
    if !emva && c.vignetting.is_none() && c.focus_distance_m.is_none() && c.jpeg_quality.is_none() {
        return None;
    }
    Some(SensorSummary {
        model: c.sensor.model.as_str().to_string(),
        bits: if emva { c.sensor.bits } else { 8 },
        illuminance_lux: scenario.scene.illuminance_lux,
        f_number: c.f_number,
        auto_exposure: c.auto_exposure().is_some(),
        vignetting: match c.vignetting {
            Vignetting::None => "none",
            Vignetting::Cos4 => "cos4",
            Vignetting::Polynomial(_) => "polynomial",
        }
        .to_string(),
        focus_distance_m: c.focus_distance_m,
        jpeg_quality: c.jpeg_quality,
    })
}

/// The `exposure` object of a timed camera's run.
fn exposure_summary(scenario: &Scenario, outcome: &RunOutcome) -> Option<ExposureSummary> {
    let c = &scenario.camera;
    let timing = c.timing();
    if timing.is_instant() {
        return None;
    }
    let made = outcome.subframes.unwrap_or_default();
    Some(ExposureSummary {
        shutter: c.shutter.as_str().to_string(),
        exposure_s: timing.exposure,
        readout_s: timing.readout,
        capture_time: if scenario.vision.ignore_capture_time { "ignored" } else { "used" }.to_string(),
        frames: made.frames,
        subframes_mean: if made.frames > 0 { made.subframes as f64 / made.frames as f64 } else { 0.0 },
        subframes_max: made.most,
        frames_cut: made.cut,
        fastest_px_s: made.fastest_px_s,
        exposure_min_s: if made.frames > 0 { made.exposure_min_s } else { timing.exposure },
        exposure_mean_s: if made.frames > 0 { made.exposure_sum_s / made.frames as f64 } else { timing.exposure },
        exposure_max_s: if made.frames > 0 { made.exposure_max_s } else { timing.exposure },
    })
}

/// A metric's value in one summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue<'a> {
    Bool(bool),
    Text(&'a str),
    Count(usize),
    /// None: the run has no such figure (e.g. no grasp).
    Number(Option<f64>),
}

impl MetricValue<'_> {
    /// As CSV writes it: a number in its shortest exact form, or rounded to `digits`; None for
    /// a missing or non-finite number.
    fn text(self, digits: Option<usize>) -> Option<String> {
        match (self, digits) {
            (MetricValue::Bool(b), _) => Some(b.to_string()),
            (MetricValue::Text(s), _) => Some(s.to_string()),
            (MetricValue::Count(n), _) => Some(n.to_string()),
            (MetricValue::Number(Some(x)), Some(d)) if x.is_finite() => Some(format!("{x:.d$}")),
            (MetricValue::Number(Some(x)), None) if x.is_finite() => Some(format!("{x}")),
            (MetricValue::Number(_), _) => None,
        }
    }
}

/// One metric of a run: its key in summary.json (and column name everywhere else), where it is
/// shown, and where its value is in a [`Summary`]. The summary, compare.csv and compare's table,
/// trials.csv and `run`'s report are all made from [`METRICS`]: a new metric is a field of
/// [`Metrics`] (or [`TaskResult`]) and a line here; a test checks every key against the
/// summary's JSON.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    pub key: &'static str,
    /// Its name in a terminal table (empty: not shown there) and its unit.
    pub label: &'static str,
    pub unit: &'static str,
    /// Digits after the point in a terminal table.
    pub digits: usize,
    /// Whether it is a wall-clock figure (different from run to run: kept out of trials.csv).
    pub wall_clock: bool,
    /// Whether it only means something for an assembly (shown when a run got to the seat).
    pub assembly: bool,
    /// Its value in a summary.
    pub value: for<'a> fn(&'a Summary) -> MetricValue<'a>,
}

impl Metric {
    /// Its value in `summary`.
    pub fn of<'a>(&self, summary: &'a Summary) -> MetricValue<'a> {
        (self.value)(summary)
    }
}

const fn metric(
    key: &'static str,
    label: &'static str,
    unit: &'static str,
    digits: usize,
    value: for<'a> fn(&'a Summary) -> MetricValue<'a>,
) -> Metric {
    Metric { key, label, unit, digits, wall_clock: false, assembly: false, value }
}

const fn assembly(m: Metric) -> Metric {
    Metric { assembly: true, ..m }
}

use MetricValue::{Bool, Count, Number, Text};

/// Every metric of a run, in the order of the CSV columns.
pub const METRICS: &[Metric] = &[
    metric("outcome", "outcome", "", 0, |s| Text(&s.outcome)),
    metric("converged", "converged", "", 0, |s| Bool(s.metrics.converged)),
    metric("convergence_time_s", "convergence time", "s", 2, |s| Number(s.metrics.convergence_time_s)),
    metric("max_tracking_error_px", "max tracking error", "px", 2, |s| Number(s.metrics.max_tracking_error_px)),
    metric("rms_tracking_error_px", "RMS tracking error", "px", 2, |s| Number(s.metrics.rms_tracking_error_px)),
    metric("max_retreat_m", "max retreat", "m", 3, |s| Number(s.metrics.max_retreat_m)),
    metric("path_length_m", "path length", "m", 3, |s| Number(s.metrics.path_length_m)),
    metric("max_joint_velocity_deg_s", "max joint velocity", "deg/s", 1, |s| {
        Number(s.metrics.max_joint_velocity_deg_s)
    }),
    metric("final_feature_error_px", "", "px", 2, |s| Number(s.metrics.final_feature_error_px)),
    metric("vision_rms_error_px", "vision RMS", "px", 3, |s| Number(s.metrics.vision_rms_error_px)),
    metric("vision_rms_error_servo_px", "", "px", 3, |s| Number(s.metrics.vision_rms_error_servo_px)),
    metric("vision_rms_error_approach_px", "", "px", 3, |s| Number(s.metrics.vision_rms_error_approach_px)),
    assembly(metric("vision_rms_error_place_px", "", "px", 3, |s| Number(s.metrics.vision_rms_error_place_px))),
    metric("detection_rate", "detected", "", 4, |s| Number(s.metrics.detection_rate)),
    metric("grasped", "grasped", "", 0, |s| Bool(s.result.grasped)),
    metric("grasp_position_error_mm", "grasp error", "mm", 2, |s| Number(s.result.grasp_position_error_mm)),
    metric("grasp_orientation_error_deg", "grasp error", "deg", 2, |s| Number(s.result.grasp_orientation_error_deg)),
    metric("grasp_time_s", "", "s", 2, |s| Number(s.result.grasp_time_s)),
    metric("target_lost_s", "", "s", 2, |s| Number(s.result.target_lost_s)),
    assembly(metric("placed", "placed", "", 0, |s| Bool(s.result.placed))),
    assembly(metric("placement_position_error_mm", "placement error", "mm", 2, |s| {
        Number(s.result.placement_position_error_mm)
    })),
    assembly(metric("placement_orientation_error_deg", "placement error", "deg", 2, |s| {
        Number(s.result.placement_orientation_error_deg)
    })),
    assembly(metric("cycle_time_s", "cycle time", "s", 2, |s| Number(s.result.cycle_time_s))),
    metric("steps", "", "", 0, |s| Count(s.steps)),
    metric("sim_time_s", "", "s", 2, |s| Number(Some(s.sim_time_s))),
    Metric { wall_clock: true, ..metric("loop_rate_hz", "", "steps/s", 0, |s| Number(Some(s.loop_rate_hz))) },
    metric("renderer", "", "", 0, |s| Text(&s.renderer)),
];

/// The fields of `keys` in a summary, as CSV writes them: numbers in their shortest exact form,
/// `missing` for a null (or no summary).
pub fn metric_fields<'a>(
    summary: Option<&Summary>,
    keys: impl Iterator<Item = &'a Metric>,
    missing: &str,
) -> Vec<String> {
    keys.map(|m| summary.and_then(|s| m.of(s).text(None)).unwrap_or_else(|| missing.to_string())).collect()
}

/// A CSV field: quoted when it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Metrics of a summary for a terminal: rounded to their digits; "—" for a null.
pub fn metric_texts<'a>(summary: &Summary, metrics: impl IntoIterator<Item = &'a Metric>) -> Vec<String> {
    metrics.into_iter().map(|m| m.of(summary).text(Some(m.digits)).unwrap_or_else(|| "—".into())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A summary whose every metric has a value of its own kind.
    fn sample() -> Summary {
        let text = r#"{
            "scenario": "s", "controller": "stereo", "predictor": "rls", "outcome": "grasped",
            "converged": true, "convergence_time_s": 1.5, "max_tracking_error_px": 0.25,
            "rms_tracking_error_px": 0.125, "max_retreat_m": 0.01, "path_length_m": 0.2,
            "max_joint_velocity_deg_s": 80.0, "final_feature_error_px": 0.1, "vision_rms_error_px": 0.01,
            "vision_rms_error_servo_px": 0.02, "vision_rms_error_approach_px": 0.03,
            "vision_rms_error_place_px": 0.04, "detection_rate": 0.99, "grasped": true,
            "grasp_position_error_mm": 0.17, "grasp_orientation_error_deg": 0.5, "grasp_time_s": 5.8,
            "approach_started_s": 3.0, "target_lost_s": 0.0, "placed": false,
            "placement_position_error_mm": 1.5, "placement_orientation_error_deg": 2.5,
            "place_servo_started_s": 7.0, "insert_started_s": 8.0, "place_time_s": 9.0, "cycle_time_s": 9.5,
            "steps": 300, "sim_time_s": 6.0, "wall_time_s": 2.0, "loop_rate_hz": 150.0, "renderer": "r",
            "camera": null, "baseline_m": 0.1, "cube_size_m": 0.05, "seed": 1, "feature_source": "pixels",
            "noise_sigma": 0.0, "row_tolerance_px": 1.0, "events": []
        }"#;
        let mut json: serde_json::Value = serde_json::from_str(text).expect("the sample is JSON");
        json["camera"] = serde_json::to_value(crate::camera::Intrinsics::default()).expect("intrinsics serialize");
        serde_json::from_value(json).expect("the sample is a summary")
    }

    #[test]
    fn every_metric_is_its_summary_json_key() {
        let s = sample();
        let json = serde_json::to_value(&s).expect("summaries serialize");
        for m in METRICS {
            let v = json.get(m.key).unwrap_or_else(|| panic!("{} is no key of summary.json", m.key));
            let same = match m.of(&s) {
                MetricValue::Bool(b) => v.as_bool() == Some(b),
                MetricValue::Text(t) => v.as_str() == Some(t),
                MetricValue::Count(n) => v.as_u64() == Some(n as u64),
                MetricValue::Number(x) => v.as_f64() == x,
            };
            assert!(same, "{}: summary.json holds {v}, the metric reads {:?}", m.key, m.of(&s));
        }
        // Every metric of the run is listed: each key of Metrics is one of METRICS.
        let metrics = serde_json::to_value(&s.metrics).expect("metrics serialize");
        for key in metrics.as_object().expect("an object").keys() {
            assert!(METRICS.iter().any(|m| m.key == key), "{key} is missing from METRICS");
        }
    }
}
