//! Corner extraction at 640 × 480: full detection and tracking mode, on a rendered view.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, PixelFormat, RenderConfig, Renderer, Scene};
use stereo_servo::sim::world::{cube_object, look_at, table_object, Table};
use stereo_servo::vision::CornerDetector;

fn bench(c: &mut Criterion) {
    let mut r = Renderer::new(render::open(&render::AdapterChoice::from_env()).expect("an adapter"));
    let v = r.add_view(RenderConfig::new(Intrinsics::default(), PixelFormat::Gray, 1)).unwrap();
    let cube =
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4));
    let mut scene = Scene::default();
    scene.objects.push(table_object(&Table::default()));
    scene.objects.push(cube_object(cube, 0.05));
    let pose = look_at(&Point3::new(0.55, -0.1, 0.3), &Point3::new(0.5, 0.0, 0.03), &Vector3::x());
    r.render(&scene, &[(v, pose)]).unwrap();
    let img = r.gray_image(v);
    let mut det = CornerDetector::default();
    let found = det.detect(&img).expect("the cube is in view");
    c.bench_function("corners: full detection 640x480", |b| b.iter(|| det.detect(black_box(&img)).unwrap()));
    c.bench_function("corners: tracking 640x480", |b| b.iter(|| det.track(black_box(&img), &found.corners).unwrap()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
