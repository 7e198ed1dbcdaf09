//! The world track of a servo's target: the centre of its top face, triangulated from each
//! stereo measurement over the last seconds, and a motion model fitted to it that predicts
//! where the target will be and how fast it moves.
//!
//! The models: constant (a target at rest), constant velocity, constant acceleration, and a
//! sinusoid of estimated frequency (an oscillating or circling target; each axis its own
//! amplitude and phase, one frequency). With `model = "auto"` each candidate (a model fitted
//! over the whole window or only its recent part) is scored by how well it predicted the last
//! `validation_s` from the samples before them, and the best one is refitted on everything up
//! to now. The fit is made once per new sample; predictions only evaluate it.

use crate::setting::InvalidSetting;
use std::collections::VecDeque;

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::StereoRig;
use crate::servo::POINTS;
use crate::vision::StereoMeasurement;

/// A motion model of the tracked target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionModel {
    /// Chosen per step by how well each model predicted the recent past.
    Auto,
    Constant,
    Velocity,
    Acceleration,
    Sinusoid,
}

impl MotionModel {
    pub fn as_str(&self) -> &'static str {
        match self {
            MotionModel::Auto => "auto",
            MotionModel::Constant => "constant",
            MotionModel::Velocity => "velocity",
            MotionModel::Acceleration => "acceleration",
            MotionModel::Sinusoid => "sinusoid",
        }
    }
}

/// How the world track is kept and modelled (`[tracker]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Seconds of history the models are fitted to.
    pub window_s: f64,
    /// The recent past, in seconds, that each candidate model must predict to be chosen.
    pub validation_s: f64,
    pub model: MotionModel,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig { window_s: 6.0, validation_s: 0.8, model: MotionModel::Auto }
    }
}

impl TrackerConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(self.window_s.is_finite() && self.window_s > 0.0 && self.window_s <= 600.0) {
            return Err(InvalidSetting::new("tracker.window_s", self.window_s, "must lie in (0, 600] s"));
        }
        if !(self.validation_s.is_finite() && self.validation_s > 0.0 && self.validation_s < self.window_s) {
            return Err(InvalidSetting::new(
                "tracker.validation_s",
                self.validation_s,
                format!("must be positive and shorter than tracker.window_s = {}", self.window_s),
            ));
        }
        Ok(())
    }
}

/// A fitted model: p(τ) = Σ coef_k · basis_k(τ), τ = time − `t_ref`, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    pub model: MotionModel,
    /// Angular frequency of the sinusoid, rad/s (0 for the polynomials).
    pub omega: f64,
    t_ref: f64,
    coef: [Vector3<f64>; 3],
    terms: usize,
}

impl Fit {
    fn basis(model: MotionModel, omega: f64, tau: f64) -> [f64; 3] {
        match model {
            MotionModel::Sinusoid => [1.0, (omega * tau).sin(), (omega * tau).cos()],
            _ => [1.0, tau, tau * tau],
        }
    }

    fn basis_rate(model: MotionModel, omega: f64, tau: f64) -> [f64; 3] {
        match model {
            MotionModel::Sinusoid => [0.0, omega * (omega * tau).cos(), -omega * (omega * tau).sin()],
            _ => [0.0, 1.0, 2.0 * tau],
        }
    }

    /// The model in words ("sinusoid at 0.127 Hz").
    pub fn describe(&self) -> String {
        match self.model {
            MotionModel::Sinusoid => format!("sinusoid at {:.3} Hz", self.omega / (2.0 * std::f64::consts::PI)),
            m => m.as_str().to_string(),
        }
    }

    /// The position at time `t`.
    pub fn position(&self, t: f64) -> Vector3<f64> {
        let b = Self::basis(self.model, self.omega, t - self.t_ref);
        (0..self.terms).map(|k| self.coef[k] * b[k]).sum()
    }

    /// The velocity at time `t`, m/s.
    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let b = Self::basis_rate(self.model, self.omega, t - self.t_ref);
        (0..self.terms).map(|k| self.coef[k] * b[k]).sum()
    }
}

fn terms(model: MotionModel) -> usize {
    match model {
        MotionModel::Constant => 1,
        MotionModel::Velocity => 2,
        _ => 3,
    }
}

/// Least squares of `samples` on the model's basis (τ = t − t_ref); the residual sum of squares.
fn fit_with(samples: &[(f64, Vector3<f64>)], model: MotionModel, omega: f64, t_ref: f64) -> Option<(Fit, f64)> {
    let n = terms(model);
    if samples.len() < n + 1 {
        return None;
    }
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = [Vector3::<f64>::zeros(); 3];
    let mut ptp = 0.0;
    for (t, p) in samples {
        ptp += p.norm_squared();
        let b = Fit::basis(model, omega, t - t_ref);
        for i in 0..n {
            for j in 0..n {
                ata[(i, j)] += b[i] * b[j];
            }
            atb[i] += p * b[i];
        }
    }
    for i in n..3 {
        ata[(i, i)] = 1.0;
    }
    let inv = ata.try_inverse()?;
    let mut coef = [Vector3::zeros(); 3];
    for (i, c) in coef.iter_mut().enumerate().take(n) {
        *c = (0..n).map(|j| atb[j] * inv[(i, j)]).sum();
    }
    let fit = Fit { model, omega, t_ref, coef, terms: n };
    // The residual from the normal equations: |p|² − coefᵀ·Aᵀp, summed over the axes.
    let rss = ptp - (0..n).map(|i| coef[i].dot(&atb[i])).sum::<f64>();
    rss.is_finite().then_some((fit, rss.max(0.0)))
}

/// The best fit of `model` to `samples` (for the sinusoid, over its frequency).
fn fit(samples: &[(f64, Vector3<f64>)], model: MotionModel) -> Option<Fit> {
    let t_ref = samples.last()?.0;
    if model != MotionModel::Sinusoid {
        return fit_with(samples, model, 0.0, t_ref).map(|f| f.0);
    }
    // The frequency: a coarse log-spaced search from a quarter period per window up to 3 Hz,
    // then golden-section refinement around the best.
    let span = t_ref - samples.first()?.0;
    if span <= 0.0 {
        return None;
    }
    let (lo, hi) = ((std::f64::consts::FRAC_PI_2 / span).min(6.0), 2.0 * std::f64::consts::PI * 3.0);
    let rss = |w: f64| fit_with(samples, model, w, t_ref).map_or(f64::INFINITY, |f| f.1);
    let grid: Vec<f64> = (0..28).map(|k| lo * (hi / lo).powf(k as f64 / 27.0)).collect();
    let scores: Vec<f64> = grid.iter().map(|&w| rss(w)).collect();
    let best = (0..grid.len()).min_by(|&a, &b| scores[a].total_cmp(&scores[b]))?;
    let (mut a, mut b) = (grid[best.saturating_sub(1)], grid[(best + 1).min(grid.len() - 1)]);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (rss(c), rss(d));
    for _ in 0..18 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = rss(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = rss(d);
        }
    }
    fit_with(samples, model, 0.5 * (a + b), t_ref).map(|f| f.0)
}

/// World-frame position of a face's centre over the last `window_s`, and its fitted model.
#[derive(Debug, Clone)]
pub struct CubeTrack {
    config: TrackerConfig,
    samples: VecDeque<(f64, Vector3<f64>)>,
    fit: Option<Fit>,
    /// The history the model in use is fitted over, s, and samples since it was chosen.
    fit_window: f64,
    since_choice: usize,
}

/// Samples between two choices of the model (and searches of the sinusoid's frequency); in
/// between, the chosen model is refitted on each new sample with its frequency kept.
const CHOOSE_EVERY: usize = 10;

impl Default for CubeTrack {
    fn default() -> Self {
        CubeTrack::new(TrackerConfig::default())
    }
}

impl CubeTrack {
    pub fn new(config: TrackerConfig) -> CubeTrack {
        CubeTrack { config, samples: VecDeque::new(), fit: None, fit_window: 0.0, since_choice: 0 }
    }

    /// Adds a sample and refits the model: every few samples the model is chosen anew, in
    /// between the one in use is refitted.
    pub fn push(&mut self, t: f64, p: Vector3<f64>) {
        self.samples.push_back((t, p));
        while self.samples.front().is_some_and(|(t0, _)| t - t0 > self.config.window_s) {
            self.samples.pop_front();
        }
        let samples = self.samples.make_contiguous();
        let refit = match self.fit {
            Some(f) if self.since_choice < CHOOSE_EVERY && samples.len() >= 3 => {
                let start = samples.partition_point(|(ts, _)| *ts < t - self.fit_window);
                fit_with(&samples[start..], f.model, f.omega, t).map(|x| x.0)
            }
            _ => None,
        };
        match refit {
            Some(f) => {
                self.fit = Some(f);
                self.since_choice += 1;
            }
            None => {
                let (fit, window, chosen) = choose(samples, &self.config);
                self.fit = fit;
                self.fit_window = window;
                // A model chosen without enough history to judge it is chosen again next time.
                self.since_choice = if chosen { 1 } else { CHOOSE_EVERY };
            }
        }
    }

    /// Samples in the window.
    pub fn samples(&self) -> usize {
        self.samples.len()
    }

    /// When the face was last seen whole.
    pub fn last_seen(&self) -> Option<f64> {
        self.samples.back().map(|s| s.0)
    }

    /// The model in use (None before the first sample).
    pub fn fit(&self) -> Option<&Fit> {
        self.fit.as_ref()
    }

    /// The predicted position at time `t`.
    pub fn predict(&self, t: f64) -> Option<Vector3<f64>> {
        self.fit.map(|f| f.position(t))
    }

    /// The predicted velocity at time `t` (world frame, m/s).
    pub fn velocity(&self, t: f64) -> Option<Vector3<f64>> {
        self.fit.map(|f| f.velocity(t))
    }

    /// Triangulates a top face's corners (through the camera model `rig`) and adds the face's
    /// centre (world frame) at time `t`: the mean of the four corners when all were measured in
    /// both images; with fewer, when the face's world orientation is known (`face`: its rotation
    /// and half its edge), each measured corner less its known offset from the centre.
    pub fn observe(
        &mut self,
        rig: &StereoRig,
        t: f64,
        m: &StereoMeasurement,
        world_from_rig: &Isometry3<f64>,
        face: Option<(UnitQuaternion<f64>, f64)>,
    ) {
        let mut pts = Vec::with_capacity(POINTS);
        for i in 0..POINTS {
            if let (Some(l), Some(r)) = (m.left[i], m.right[i]) {
                if let Ok(tri) = rig.triangulate(l, r) {
                    pts.push((i, world_from_rig * tri.point_in_rig));
                }
            }
        }
        if pts.len() == POINTS {
            let centre = pts.iter().map(|(_, p)| p.coords).sum::<Vector3<f64>>() / POINTS as f64;
            self.push(t, centre);
        } else if let (Some((rotation, h)), false) = (face, pts.is_empty()) {
            // Corner i of the face lies at (±h, ±h) from its centre, in the numbering of the
            // features (0 = (−h, −h), 1 = (+h, −h), 2 = (+h, +h), 3 = (−h, +h)).
            let offsets = [(-h, -h), (h, -h), (h, h), (-h, h)];
            let centre = pts
                .iter()
                .map(|(i, p)| p.coords - rotation * Vector3::new(offsets[*i].0, offsets[*i].1, 0.0))
                .sum::<Vector3<f64>>()
                / pts.len() as f64;
            self.push(t, centre);
        }
    }

    /// An object's pose at time `at` as the vision predicts it: the orientation the converged
    /// servo implies (the rig sat at `object_from_rig_goal` when it converged at
    /// `world_from_rig_at_convergence`), the position from the tracked centre of the top face,
    /// which lies `top_above_origin` above the object's origin.
    pub fn predicted_pose(
        &self,
        world_from_rig_at_convergence: &Isometry3<f64>,
        object_from_rig_goal: &Isometry3<f64>,
        top_above_origin: f64,
        at: f64,
    ) -> Isometry3<f64> {
        let mut est = world_from_rig_at_convergence * object_from_rig_goal.inverse();
        if let Some(p) = self.predict(at) {
            est.translation.vector = p - est.rotation * Vector3::new(0.0, 0.0, top_above_origin);
        }
        est
    }
}

/// Chooses the model (see the module's documentation) and fits it: the fit, the history it is
/// fitted over (s), and whether the choice was made on enough history.
fn choose(samples: &[(f64, Vector3<f64>)], config: &TrackerConfig) -> (Option<Fit>, f64, bool) {
    let all = config.window_s;
    let Some(t_last) = samples.last().map(|s| s.0) else { return (None, all, false) };
    let constant = || fit(samples, MotionModel::Constant);
    if samples.len() < 3 {
        return (constant(), all, false);
    }
    let fixed = match config.model {
        MotionModel::Auto => None,
        m => Some(m),
    };
    if let Some(m) = fixed {
        return (fit(samples, m).or_else(constant), all, true);
    }
    // Candidates: each model over the whole window and over its recent part, scored by
    // their forecasts of validation_s from three origins in the recent past (now less the
    // horizon, and half a horizon and a horizon before that).
    let h = config.validation_s;
    let models = [MotionModel::Constant, MotionModel::Velocity, MotionModel::Acceleration, MotionModel::Sinusoid];
    let windows = [config.window_s, 1.0_f64.min(config.window_s), 0.3_f64.min(config.window_s)];
    let mut best: Option<(f64, MotionModel, f64)> = None;
    for model in models {
        for &w in &windows {
            if model == MotionModel::Sinusoid && w < config.window_s {
                continue;
            }
            let mut score = 0.0;
            let mut scored = 0;
            for origin in [t_last - h, t_last - 1.5 * h, t_last - 2.0 * h] {
                let end = samples.partition_point(|(t, _)| *t <= origin);
                let start = samples.partition_point(|(t, _)| *t < origin - w);
                let ahead = &samples[end..samples.partition_point(|(t, _)| *t <= origin + h)];
                if end < start + 4 || ahead.len() < 3 {
                    continue;
                }
                let Some(f) = fit(&samples[start..end], model) else { continue };
                score +=
                    ahead.iter().map(|(t, p)| (f.position(*t) - p).norm_squared()).sum::<f64>() / ahead.len() as f64;
                scored += 1;
            }
            if scored == 0 {
                continue;
            }
            let score = score / scored as f64;
            if best.as_ref().is_none_or(|b| score < b.0) {
                best = Some((score, model, w));
            }
        }
    }
    let Some((_, model, w)) = best else {
        return (fit(samples, MotionModel::Velocity).or_else(constant), all, false);
    };
    let start = samples.partition_point(|(t, _)| *t < t_last - w);
    (fit(&samples[start..], model).or_else(constant), w, true)
}
