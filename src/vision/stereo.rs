//! Left–right matching for the parallel, rectified rig: corresponding corners lie on the same row
//! (after undistortion) and have positive disparity. Pairs that break either are rejected, never
//! forced.

use nalgebra::{Point2, Point3};

use crate::camera::{EpipolarBound, StereoRig};

/// How far apart in rows the two images of one point may lie: what the detector's own error
/// explains, plus the believed calibration's epipolar error where the pair lies.
#[derive(Debug, Clone, PartialEq)]
pub struct RowTolerance {
    pub detection_px: f64,
    pub epipolar: EpipolarBound,
}

impl RowTolerance {
    /// The same tolerance everywhere (a calibration with no epipolar error).
    pub fn constant(px: f64) -> Self {
        RowTolerance { detection_px: px, epipolar: EpipolarBound::constant(0.0) }
    }

    /// The tolerance for a pair at `left` with disparity `disparity_px`.
    pub fn at(&self, left: Point2<f64>, disparity_px: f64) -> f64 {
        self.detection_px + self.epipolar.at(left, disparity_px)
    }

    /// The largest tolerance anywhere.
    pub fn max(&self) -> f64 {
        self.detection_px + self.epipolar.max()
    }
}

/// An accepted correspondence and what it gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    pub left: Point2<f64>,
    pub right: Point2<f64>,
    pub point_in_rig: Point3<f64>,
    /// Depth along the rig's optical axis, m.
    pub depth: f64,
}

/// Why a pair was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MatchFailure {
    #[error("the pair lies {rows_apart:.2} px apart in rows (tolerance {tolerance:.2} px): not the same point")]
    RowMismatch { rows_apart: f64, tolerance: f64 },
    #[error("the pair has disparity {disparity_px:.3} px; a point in front of the rig needs a positive one")]
    NonPositiveDisparity { disparity_px: f64 },
    #[error("a pixel of the pair lies where the lens model cannot be inverted")]
    Undistortion,
}

/// Checks and triangulates one candidate pair, in pixels of the two images.
pub fn match_pair(
    rig: &StereoRig,
    left: Point2<f64>,
    right: Point2<f64>,
    tolerance: &RowTolerance,
) -> Result<StereoMatch, MatchFailure> {
    let nl = rig.left.normalized_from_pixel(left).ok_or(MatchFailure::Undistortion)?;
    let nr = rig.right.normalized_from_pixel(right).ok_or(MatchFailure::Undistortion)?;
    let disparity_px = (nl.x - nr.x) * rig.left.fx;
    if !(disparity_px > 0.0) {
        return Err(MatchFailure::NonPositiveDisparity { disparity_px });
    }
    let rows_apart = (nl.y - nr.y).abs() * rig.left.fy;
    let tolerance = tolerance.at(left, disparity_px);
    if !(rows_apart <= tolerance) {
        return Err(MatchFailure::RowMismatch { rows_apart, tolerance });
    }
    let t = rig.triangulate(left, right).map_err(|_| MatchFailure::NonPositiveDisparity { disparity_px })?;
    Ok(StereoMatch { left, right, point_in_rig: t.point_in_rig, depth: t.point_in_rig.z })
}

/// Matches the corners of both images index by index (the face's mark numbers them the same way
/// in both); None where either image lacks the corner.
pub fn match_stereo(
    rig: &StereoRig,
    left: &[Option<Point2<f64>>; 4],
    right: &[Option<Point2<f64>>; 4],
    tolerance: &RowTolerance,
) -> [Option<Result<StereoMatch, MatchFailure>>; 4] {
    std::array::from_fn(|i| match (left[i], right[i]) {
        (Some(l), Some(r)) => Some(match_pair(rig, l, r, tolerance)),
        _ => None,
    })
}
