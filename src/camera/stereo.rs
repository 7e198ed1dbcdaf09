use nalgebra::{Isometry3, Point2, Point3, Translation3, Vector3};

use super::{CameraError, Intrinsics};

/// A parallel, rectified stereo rig (SPEC §1): the `rig` frame sits at the middle of the baseline;
/// the left camera's origin is at (−b/2, 0, 0) and the right camera's at (+b/2, 0, 0), both with
/// the rig's orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    pub left: Intrinsics,
    pub right: Intrinsics,
    pub baseline: f64,
}

/// A point triangulated from one stereo correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangulated {
    pub point_in_rig: Point3<f64>,
    /// Disparity in normalized units, x_l − x_r = b / Z.
    pub disparity: f64,
}

impl StereoRig {
    /// Two identical cameras with baseline `baseline` metres.
    pub fn new(camera: Intrinsics, baseline: f64) -> Result<Self, CameraError> {
        camera.validate()?;
        if !(baseline.is_finite() && baseline > 0.0) {
            return Err(CameraError::Invalid(format!("baseline {baseline} m must be positive")));
        }
        Ok(StereoRig { left: camera, right: camera, baseline })
    }

    /// Offset of the left (index 0) or right (index 1) camera in the rig frame.
    pub fn camera_offset(&self, index: usize) -> Vector3<f64> {
        let half = 0.5 * self.baseline;
        Vector3::new(if index == 0 { -half } else { half }, 0.0, 0.0)
    }

    pub fn rig_from_left(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.camera_offset(0)), Default::default())
    }

    pub fn rig_from_right(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.camera_offset(1)), Default::default())
    }

    pub fn camera(&self, index: usize) -> &Intrinsics {
        if index == 0 {
            &self.left
        } else {
            &self.right
        }
    }

    /// Projects a point of the rig frame into both images: (left pixel, right pixel).
    pub fn project(&self, point_in_rig: &Point3<f64>) -> Option<(Point2<f64>, Point2<f64>)> {
        let l = self.left.project(&(point_in_rig - self.camera_offset(0)))?;
        let r = self.right.project(&(point_in_rig - self.camera_offset(1)))?;
        Some((l, r))
    }

    /// Triangulates a correspondence from disparity (SPEC §4): Z = b/d, X = b(x_l + x_r)/(2d),
    /// Y = b·y/d, with y the mean of both rows. Pixels are undistorted first.
    pub fn triangulate(&self, left: Point2<f64>, right: Point2<f64>) -> Result<Triangulated, CameraError> {
        let nl = self
            .left
            .normalized_from_pixel(left)
            .ok_or_else(|| CameraError::Triangulation(format!("left pixel {left} cannot be undistorted")))?;
        let nr = self
            .right
            .normalized_from_pixel(right)
            .ok_or_else(|| CameraError::Triangulation(format!("right pixel {right} cannot be undistorted")))?;
        let d = nl.x - nr.x;
        if !(d > 0.0) {
            return Err(CameraError::Triangulation(format!(
                "disparity {:.4} px is not positive (left u {:.3}, right u {:.3}): the points do not correspond",
                d * self.left.fx,
                left.x,
                right.x
            )));
        }
        let b = self.baseline;
        let y = 0.5 * (nl.y + nr.y);
        Ok(Triangulated { point_in_rig: Point3::new(b * (nl.x + nr.x) / (2.0 * d), b * y / d, b / d), disparity: d })
    }
}
