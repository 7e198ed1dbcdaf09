//! The random oblique views of the vision studies (`vision_study`, `edge_study`): the same
//! draws in the same order, so that both study the same views.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use stereo_servo::sim::world::look_at;

/// One view: the cube (5 cm, on the table at x = 0.45 m, a random yaw), and a camera 0.2–0.8 m
/// from its top face, 10–50° off its normal, aimed near it and rolled at random:
/// (world_from_cube, the eye, world_from_camera). The caller checks that the face is in view.
pub fn oblique_view(rng: &mut rand_chacha::ChaCha8Rng) -> (Isometry3<f64>, Point3<f64>, Isometry3<f64>) {
    let cube = Isometry3::from_parts(
        Translation3::new(0.45, 0.0, 0.025),
        UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)),
    );
    let top = cube * Point3::new(0.0, 0.0, 0.025);
    let (d, tilt, az): (f64, f64, f64) = (
        rng.random_range(0.2..0.8),
        rng.random_range(0.17..0.87),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    );
    let eye = top + Vector3::new(tilt.sin() * az.cos(), tilt.sin() * az.sin(), tilt.cos()) * d;
    let aim = top + Vector3::new(rng.random_range(-0.3..0.3) * d, rng.random_range(-0.2..0.2) * d, 0.0);
    let up = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
    (cube, eye, look_at(&eye, &aim, &up))
}

/// The exact pixels of the top face's corners when all four lie 15 px or more inside the image.
pub fn corners_in_view(
    cam: &stereo_servo::camera::Intrinsics,
    pose: &Isometry3<f64>,
    cube: &Isometry3<f64>,
) -> Option<[nalgebra::Point2<f64>; 4]> {
    let truth = stereo_servo::sim::world::face_corners(0.05).map(|c| cam.project(&(pose.inverse() * cube * c)));
    truth.iter().all(|p| p.is_some_and(|p| cam.contains(&p, 15.0))).then(|| truth.map(|p| p.expect("in view")))
}

/// The gray image of the table and the cube from `pose`.
pub fn render(
    r: &mut stereo_servo::render::Renderer,
    view: stereo_servo::render::ViewId,
    cube: &Isometry3<f64>,
    pose: &Isometry3<f64>,
) -> anyhow::Result<image::GrayImage> {
    use stereo_servo::sim::world::{cube_object, table_object, Table};
    let mut scene = stereo_servo::render::Scene::default();
    scene.objects.push(table_object(&Table::default()));
    scene.objects.push(cube_object(*cube, 0.05));
    r.render(&scene, &[(view, *pose)])?;
    Ok(r.gray_image(view))
}
