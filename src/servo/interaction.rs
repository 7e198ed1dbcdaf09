//! Interaction matrices: how image features move under a camera or rig twist.

use nalgebra::{Matrix2x6, Matrix3, Matrix4x6, Matrix6, SMatrix, Vector3};

/// Skew-symmetric matrix \[r\]× with \[r\]× a = r × a.
pub fn skew(r: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

/// The point interaction matrix in normalized coordinates: ṡ = L · (v, ω) for the camera's twist
/// in its own frame.
pub fn point(x: f64, y: f64, z: f64) -> Matrix2x6<f64> {
    let iz = 1.0 / z;
    Matrix2x6::new(-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y, 0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x)
}

/// The point interaction matrix in pixels: the rows of [`point`] scaled by fx and fy.
pub fn point_pixels(x: f64, y: f64, z: f64, fx: f64, fy: f64) -> Matrix2x6<f64> {
    let mut l = point(x, y, z);
    l.row_mut(0).scale_mut(fx);
    l.row_mut(1).scale_mut(fy);
    l
}

/// The depth-free part of [`point`] scaled by depth: L = [(1/Z)·Lt′ | Lω]; returns (Lt′, Lω).
pub fn point_split(x: f64, y: f64) -> (SMatrix<f64, 2, 3>, SMatrix<f64, 2, 3>) {
    let lt = SMatrix::<f64, 2, 3>::new(-1.0, 0.0, x, 0.0, -1.0, y);
    let lw = SMatrix::<f64, 2, 3>::new(x * y, -(1.0 + x * x), y, 1.0 + y * y, -x * y, -x);
    (lt, lw)
}

/// Maps a twist of the rig to the twist of a camera rigidly offset by `r` in the rig (same
/// orientation): v_cam = v + ω × r, ω_cam = ω. W(r) = \[\[I, −\[r\]×\], \[0, I\]\].
pub fn rig_to_camera(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut w = Matrix6::identity();
    w.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(r)));
    w
}

/// The 4 × 6 stereo interaction matrix of one point for the rig's twist (in the rig frame, as the README's "Frames and conventions" defines it):
/// [L(x_l, y_l, Z)·W(r_l) ; L(x_r, y_r, Z)·W(r_r)], normalized coordinates.
pub fn stereo_point(
    left: (f64, f64),
    right: (f64, f64),
    z: f64,
    r_left: &Vector3<f64>,
    r_right: &Vector3<f64>,
) -> Matrix4x6<f64> {
    let mut j = Matrix4x6::zeros();
    j.fixed_rows_mut::<2>(0).copy_from(&(point(left.0, left.1, z) * rig_to_camera(r_left)));
    j.fixed_rows_mut::<2>(2).copy_from(&(point(right.0, right.1, z) * rig_to_camera(r_right)));
    j
}
