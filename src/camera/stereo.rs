use nalgebra::{Isometry3, Point2, Point3, Translation3, Vector3};

use super::error::CameraError;
use super::intrinsics::Intrinsics;

/// A parallel, rectified stereo rig (the README's "Frames and conventions"): the `rig` frame sits at the middle of the baseline;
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

    /// Camera `index`'s optical frame in the rig frame (0 left, 1 right).
    pub fn rig_from(&self, index: usize) -> Isometry3<f64> {
        if index == 0 {
            self.rig_from_left()
        } else {
            self.rig_from_right()
        }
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

    /// Triangulates a correspondence from disparity: Z = b/d, X = b(x_l + x_r)/(2d),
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

/// A believed model's epipolar error as a field: the largest row gap, in the model's pixels,
/// between the two images of one true point once the model has undistorted them, by where the
/// point lies in the left image and how far away. This is what a stereo calibration reports of
/// itself (its epipolar error, here over the whole view rather than as one figure), and the
/// allowance that matching must give a true pair there. Zero for a model that is right.
#[derive(Debug, Clone, PartialEq)]
pub struct EpipolarBound {
    /// A constant bound (`calibration.epipolar_error_px` given), or the measured field.
    field: Option<Field>,
    constant: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Field {
    /// Grid spacing in the left image, pixels; nodes per row and column.
    cell: f64,
    cols: usize,
    rows: usize,
    /// Depths of the layers, metres (log-spaced), and the model's baseline·fx to turn a
    /// disparity into a depth.
    depths: Vec<f64>,
    bf: f64,
    /// gap[(layer · rows + row) · cols + col], pixels.
    gap: Vec<f32>,
}

impl EpipolarBound {
    /// The same bound everywhere.
    pub fn constant(px: f64) -> Self {
        EpipolarBound { field: None, constant: px }
    }

    /// The field of `model` as a model of the true rig `truth`: measured on a 16 px grid over
    /// the left image, at twelve depths from 0.1 to 2 m.
    pub fn between(truth: &StereoRig, model: &StereoRig) -> Self {
        // Errors of focal length and principal point common to both cameras, and of the baseline,
        // keep the two images of a point on one row; only a lens the model gets wrong moves them
        // apart (as would a relative rotation of the cameras, which this rig does not have).
        if truth.left.distortion == model.left.distortion && truth.right.distortion == model.right.distortion {
            return EpipolarBound::constant(0.0);
        }
        let cell = 16.0;
        let cols = (truth.left.width as f64 / cell).ceil() as usize + 1;
        let rows = (truth.left.height as f64 / cell).ceil() as usize + 1;
        let depths: Vec<f64> = (0..12).map(|k| 0.1 * 20f64.powf(k as f64 / 11.0)).collect();
        let mut gap = Vec::with_capacity(depths.len() * rows * cols);
        for &z in &depths {
            for r in 0..rows {
                for c in 0..cols {
                    let px = Point2::new(c as f64 * cell - 0.5, r as f64 * cell - 0.5);
                    let g = truth.left.normalized_from_pixel(px).and_then(|ray| {
                        let point = Point3::new(ray.x * z, ray.y * z, z) + truth.camera_offset(0);
                        let (l, r) = truth.project(&point)?;
                        let (nl, nr) = (model.left.normalized_from_pixel(l)?, model.right.normalized_from_pixel(r)?);
                        Some((nl.y - nr.y).abs() * model.left.fy)
                    });
                    gap.push(g.unwrap_or(0.0) as f32);
                }
            }
        }
        EpipolarBound {
            field: Some(Field { cell, cols, rows, depths, bf: model.baseline * model.left.fx, gap }),
            constant: 0.0,
        }
    }

    /// The largest gap anywhere.
    pub fn max(&self) -> f64 {
        match &self.field {
            Some(f) => f.gap.iter().fold(0.0f32, |a, &b| a.max(b)) as f64,
            None => self.constant,
        }
    }

    /// The bound for a pair seen at `left` (pixels) with disparity `disparity_px` (the model's
    /// pixels): the largest gap at the grid's nodes around it, in the two depth layers around
    /// its depth (the field is smooth, so its neighbours bound it), plus a quarter and 0.05 px for
    /// how it curves between the nodes.
    pub fn at(&self, left: Point2<f64>, disparity_px: f64) -> f64 {
        let Some(f) = &self.field else { return self.constant };
        let z = if disparity_px > 0.0 { f.bf / disparity_px } else { f64::INFINITY };
        let layer = f.depths.iter().position(|&d| d >= z).unwrap_or(f.depths.len() - 1);
        let layers = [layer.saturating_sub(1), layer];
        let (u, v) = ((left.x + 0.5) / f.cell, (left.y + 0.5) / f.cell);
        if !(u.is_finite() && v.is_finite()) {
            return self.max();
        }
        let c0 = (u.floor().max(0.0) as usize).min(f.cols - 1);
        let r0 = (v.floor().max(0.0) as usize).min(f.rows - 1);
        let mut worst = 0.0f32;
        for l in layers {
            for r in [r0, (r0 + 1).min(f.rows - 1)] {
                for c in [c0, (c0 + 1).min(f.cols - 1)] {
                    worst = worst.max(f.gap[(l * f.rows + r) * f.cols + c]);
                }
            }
        }
        1.25 * worst as f64 + 0.05
    }
}
