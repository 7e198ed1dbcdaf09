//! The world track of a servo's target: the centre of its top face, triangulated from each
//! stereo measurement, and the prediction of where it will be.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Vector3};

use crate::camera::StereoRig;
use crate::servo::POINTS;
use crate::vision::StereoMeasurement;

/// World-frame position of a face's centre, with a least-squares polynomial over a sliding window
/// of the last samples, to predict where it will be.
#[derive(Debug, Clone, Default)]
pub struct CubeTrack {
    samples: VecDeque<(f64, Vector3<f64>)>,
}

impl CubeTrack {
    /// Samples the fit uses (0.28 s at 50 Hz).
    const WINDOW: usize = 15;

    pub fn push(&mut self, t: f64, p: Vector3<f64>) {
        self.samples.push_back((t, p));
        while self.samples.len() > Self::WINDOW {
            self.samples.pop_front();
        }
    }

    /// When the face was last seen whole.
    pub fn last_seen(&self) -> Option<f64> {
        self.samples.back().map(|s| s.0)
    }

    /// The predicted position at time `t` (a quadratic fit from ten samples on, a line from
    /// three, the last sample before that).
    pub fn predict(&self, t: f64) -> Option<Vector3<f64>> {
        let n = self.samples.len();
        let (t_last, p_last) = *self.samples.back()?;
        if n < 3 {
            return Some(p_last);
        }
        // Fit p(τ) = a + b·τ + c·τ² with τ = time − t_last, per axis.
        let degree = if n >= 10 { 3 } else { 2 };
        let mut m = nalgebra::DMatrix::<f64>::zeros(n, degree);
        let mut y = nalgebra::DMatrix::<f64>::zeros(n, 3);
        for (k, (ts, p)) in self.samples.iter().enumerate() {
            let tau = ts - t_last;
            for d in 0..degree {
                m[(k, d)] = tau.powi(d as i32);
            }
            for a in 0..3 {
                y[(k, a)] = p[a];
            }
        }
        let coef = m.clone().svd(true, true).solve(&y, 1e-12).ok()?;
        let tau = t - t_last;
        let mut out = Vector3::zeros();
        for a in 0..3 {
            out[a] = (0..degree).map(|d| coef[(d, a)] * tau.powi(d as i32)).sum();
        }
        Some(out)
    }

    /// Triangulates a top face's corners (through the camera model `rig`) and, when all four
    /// were measured in both images, adds the face's centre (world frame) at time `t`.
    pub fn observe(&mut self, rig: &StereoRig, t: f64, m: &StereoMeasurement, world_from_rig: &Isometry3<f64>) {
        let mut pts = Vec::with_capacity(POINTS);
        for i in 0..POINTS {
            if let (Some(l), Some(r)) = (m.left[i], m.right[i]) {
                if let Ok(tri) = rig.triangulate(l, r) {
                    pts.push(world_from_rig * tri.point_in_rig);
                }
            }
        }
        if pts.len() == POINTS {
            let centre = pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / POINTS as f64;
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
