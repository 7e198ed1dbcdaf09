use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, PixelFormat, RenderConfig, Renderer, Scene};
use stereo_servo::sim::world::{cube_object, face_corners, look_at, table_object, Table};
use stereo_servo::vision::CornerDetector;
fn main() {
    let mut r = Renderer::new(render::open(&render::AdapterChoice::from_env()).expect("an adapter"));
    for samples in [1, 4] {
    let cam = Intrinsics::default();
    let v = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, samples)).unwrap();
    let cube =
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4));
    let mut scene = Scene::default();
    scene.objects.push(table_object(&Table::default()));
    scene.objects.push(cube_object(cube, 0.05));
    let pose = look_at(&Point3::new(0.55, -0.1, 0.3), &Point3::new(0.5, 0.0, 0.03), &Vector3::x());
    r.render(&scene, &[(v, pose)]).unwrap();
    let img = r.gray_image(v);
    let mut det = CornerDetector::default();
    let q = det.detect(&img).unwrap();
    let truth = face_corners(0.05).map(|c| cam.project(&(pose.inverse() * cube * c)).unwrap());
    let sq: f64 = q.corners.iter().zip(&truth).map(|(a, b)| (a - b).norm_squared()).sum();
    println!("samples {samples}: RMS {:.4}", (sq / 4.0).sqrt());
    for (a, b) in q.corners.iter().zip(&truth) { println!("  {:+.4} {:+.4}", a.x - b.x, a.y - b.y); }
    }
}
