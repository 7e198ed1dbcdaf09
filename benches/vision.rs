//! Corner extraction at 640 × 480: full detection and tracking mode, on a rendered view.
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::hint::black_box;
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

/// Sensor noise (σ = 10) on a whole 640 × 480 image and on a 125 × 125 window of it (what a
/// tracking detector reads): the noise is a function of the pixel, so a window costs its share.
fn noise(c: &mut Criterion) {
    let noise = stereo_servo::render::sensor::PixelNoise::new(10.0, 1).unwrap();
    let mut full = vec![128u8; 640 * 480];
    let mut frame = 0;
    c.bench_function("pixel noise, 640 × 480", |b| {
        b.iter(|| {
            frame += 1;
            noise.apply(black_box(&mut full), 640, frame, 0)
        })
    });
    let mut window = vec![128u8; 125 * 125];
    c.bench_function("pixel noise, a 125 × 125 window of 640 × 480", |b| {
        b.iter(|| {
            frame += 1;
            noise.apply_window(black_box(&mut window), 125, (300, 200), 640, frame, 0)
        })
    });
}

criterion_group!(benches, bench, noise);
criterion_main!(benches);
