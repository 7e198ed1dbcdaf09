//! The target-motion predictor (the paper's §3.4 and §4): per feature and per image, a
//! recursive estimator of the feature's position and of the part of its velocity that the
//! target causes.
//!
//! State X = [x, y, ẋ_t, ẏ_t] in normalized image coordinates, measurement Z = [x, y] (eq. 38).
//! The camera-induced motion L̂·twist is a known input, so the velocity states estimate the
//! target's own image motion ∂e/∂t, which the controller feeds forward. The update is the
//! Kalman form of the paper's recursive least squares (eq. 40–41) with process noise and an
//! optional forgetting factor (which inflates the covariance before each prediction, as RLS
//! with forgetting does). Between measurements the filter predicts, which bridges lost frames.

use crate::setting::InvalidSetting;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

/// Tuning of the predictor, in normalized image units (divide pixels by fx).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorConfig {
    /// Standard deviation of the target's image acceleration (white-noise acceleration model), 1/s².
    pub process_noise: f64,
    /// Standard deviation of a measured feature position.
    pub measurement_noise: f64,
    /// RLS forgetting factor in (0, 1]; 1 disables forgetting.
    pub forgetting: f64,
    /// Frames a feature may be missing before the target is declared lost.
    pub max_lost_frames: usize,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        PredictorConfig { process_noise: 0.5, measurement_noise: 5e-4, forgetting: 1.0, max_lost_frames: 10 }
    }
}

impl PredictorConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(self.process_noise > 0.0 && self.process_noise.is_finite()) {
            return Err(InvalidSetting::new("controller.rls.process_noise", self.process_noise, "must be positive"));
        }
        if !(self.measurement_noise > 0.0 && self.measurement_noise.is_finite()) {
            return Err(InvalidSetting::new(
                "controller.rls.measurement_noise",
                self.measurement_noise,
                "must be positive",
            ));
        }
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return Err(InvalidSetting::new("controller.rls.forgetting", self.forgetting, "must lie in (0, 1]"));
        }
        Ok(())
    }
}

/// The filter of one feature in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureFilter {
    state: Vector4<f64>,
    covariance: Matrix4<f64>,
    initialized: bool,
    /// Consecutive frames without a measurement.
    pub lost_frames: usize,
}

impl Default for FeatureFilter {
    fn default() -> Self {
        FeatureFilter { state: Vector4::zeros(), covariance: Matrix4::identity(), initialized: false, lost_frames: 0 }
    }
}

impl FeatureFilter {
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.state[0], self.state[1])
    }

    /// The target-induced image velocity estimate ∂x/∂t.
    pub fn target_velocity(&self) -> Vector2<f64> {
        Vector2::new(self.state[2], self.state[3])
    }

    /// Advances the state by `dt`, with `camera_velocity` the image velocity that the camera's own
    /// motion causes over that interval (L̂·twist, a known input).
    pub fn predict(&mut self, cfg: &PredictorConfig, dt: f64, camera_velocity: Vector2<f64>) {
        if !self.initialized {
            return;
        }
        let f = Matrix4::new(1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, dt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        self.state = f * self.state;
        self.state[0] += dt * camera_velocity.x;
        self.state[1] += dt * camera_velocity.y;
        let q = cfg.process_noise * cfg.process_noise;
        let (dt2, dt3, dt4) = (dt * dt, dt * dt * dt, dt * dt * dt * dt);
        let process = Matrix4::new(
            dt4 / 4.0,
            0.0,
            dt3 / 2.0,
            0.0,
            0.0,
            dt4 / 4.0,
            0.0,
            dt3 / 2.0,
            dt3 / 2.0,
            0.0,
            dt2,
            0.0,
            0.0,
            dt3 / 2.0,
            0.0,
            dt2,
        ) * q;
        self.covariance = f * self.covariance * f.transpose() / cfg.forgetting + process;
    }

    /// Fuses a measured position.
    pub fn update(&mut self, cfg: &PredictorConfig, z: Vector2<f64>) {
        self.lost_frames = 0;
        let r = cfg.measurement_noise * cfg.measurement_noise;
        if !self.initialized {
            self.state = Vector4::new(z.x, z.y, 0.0, 0.0);
            // Velocity unknown at first: a broad prior, so the first few frames determine it.
            let v0 = (50.0 * cfg.measurement_noise).max(0.05).powi(2);
            self.covariance = Matrix4::from_diagonal(&Vector4::new(r, r, v0, v0));
            self.initialized = true;
            return;
        }
        let h = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let s = h * self.covariance * h.transpose() + Matrix2::identity() * r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.covariance * h.transpose() * s_inv;
        self.state += k * (z - h * self.state);
        // Joseph form keeps the covariance symmetric and positive.
        let i_kh = Matrix4::identity() - k * h;
        self.covariance = i_kh * self.covariance * i_kh.transpose() + k * k.transpose() * r;
    }

    /// Marks a frame without a measurement.
    pub fn miss(&mut self) {
        self.lost_frames += 1;
    }
}
