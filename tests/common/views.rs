//! Random oblique views of the cube on the table, for the renderer and vision tests.
#![allow(dead_code)]

use nalgebra::{Isometry3, Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::Scene;
use stereo_servo::sim::world::{cube_object, face_corners, table_object, Table};

pub const SIZE: f64 = 0.05;

pub fn world_from_cube(yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(0.45, 0.0, SIZE / 2.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
}

pub fn scene(world_from_cube: &Isometry3<f64>) -> Scene {
    let mut s = Scene::default();
    s.objects.push(table_object(&Table::default()));
    s.objects.push(cube_object(*world_from_cube, SIZE));
    s
}

/// A camera `distance` from the top face's centre, `tilt` off its normal, looking near it
/// (offset `aim` in the face plane), rolled by `roll` about its optical axis.
pub fn camera_pose(
    world_from_cube: &Isometry3<f64>,
    distance: f64,
    tilt: f64,
    azimuth: f64,
    roll: f64,
    aim: Vector3<f64>,
) -> Isometry3<f64> {
    let top = world_from_cube * nalgebra::Point3::new(0.0, 0.0, SIZE / 2.0);
    let dir = Vector3::new(tilt.sin() * azimuth.cos(), tilt.sin() * azimuth.sin(), tilt.cos());
    let eye = top + dir * distance;
    let target = top + aim;
    let z = (target - eye).normalize();
    let helper = if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let x = helper.cross(&z).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
        * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(Translation3::from(eye.coords), UnitQuaternion::from_rotation_matrix(&r))
}

/// Exact projections of the top-face corners.
pub fn truth(
    camera: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    world_from_cube: &Isometry3<f64>,
) -> [Point2<f64>; 4] {
    face_corners(SIZE).map(|c| camera.project(&(world_from_camera.inverse() * world_from_cube * c)).unwrap())
}

/// A random oblique view with the whole face well inside the image: (world_from_cube, world_from_camera).
pub fn random_view(
    rng: &mut rand_chacha::ChaCha8Rng,
    camera: &Intrinsics,
    dmin: f64,
    dmax: f64,
) -> (Isometry3<f64>, Isometry3<f64>) {
    loop {
        let cube = world_from_cube(super::uniform(rng, -std::f64::consts::PI, std::f64::consts::PI));
        let d = super::uniform(rng, dmin, dmax);
        let aim = Vector3::new(super::uniform(rng, -0.3, 0.3) * d, super::uniform(rng, -0.2, 0.2) * d, 0.0);
        let cam = camera_pose(
            &cube,
            d,
            super::uniform(rng, 0.17, 0.87),
            super::uniform(rng, -std::f64::consts::PI, std::f64::consts::PI),
            super::uniform(rng, -std::f64::consts::PI, std::f64::consts::PI),
            aim,
        );
        let t = truth(camera, &cam, &cube);
        if t.iter().all(|p| camera.contains(p, 15.0)) {
            return (cube, cam);
        }
    }
}
