//! One stereo pair, render plus read back, at 640 × 480 and 1280 × 960, gray, 1 and 4 samples;
//! and the same pipelined (frame k+1 submitted before frame k is read); and the ground-truth
//! depth of the pair, ray cast on the CPU (datasets). The view is the simulator's: the table
//! filling it, the cube, the arm. Then the arm drawn from meshes: the UR-style arm with its
//! shipped meshes (1 612 triangles) and with the same meshes tessellated to about 100 000
//! triangles, against the PRBT's simple shapes in the same run, from the eyes and from the
//! overview camera that sees the whole arm.
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::{Intrinsics, PixelRect};
use stereo_servo::render::{self, Material, PixelFormat, RenderConfig, Renderer, Scene};
use stereo_servo::robot::{urdf, MeshOptions};
use stereo_servo::sim::world::{cube_object, face_corners, look_at, push_arm, table_object, Table};

#[path = "../examples/ur_style_meshes.rs"]
#[allow(dead_code)]
mod ur_style_meshes;

/// A realistic eye-in-hand view: the rig 0.3 m above the cube, the table filling the image.
fn scene() -> (Scene, Isometry3<f64>) {
    let prbt = urdf::prbt();
    let cube =
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3));
    let world_from_rig = look_at(&(cube * Point3::new(0.06, 0.04, 0.32)), &(cube * Point3::origin()), &Vector3::x());
    let q = prbt.inverse_kinematics("rig", &world_from_rig, &[0.0, 0.3, -1.6, 0.0, -1.24, 0.0]).unwrap();
    let mut s = Scene::default();
    s.objects.push(table_object(&Table::default()));
    s.objects.push(cube_object(cube, 0.05));
    push_arm(&mut s, &prbt, &q, &Isometry3::identity());
    (s, world_from_rig)
}

/// The pose of the scene's target cube.
fn cube_pose(scene: &Scene) -> Isometry3<f64> {
    scene.objects.iter().find(|o| o.material == Material::TargetCube).expect("a cube").world_from_object
}

fn bench(c: &mut Criterion) {
    let gpu = render::open(&render::AdapterChoice::from_env()).expect("an adapter");
    eprintln!("renderer: {}", gpu.describe());
    let mut r = Renderer::new(gpu);
    let (scene, rig) = scene();
    let off = |x: f64| rig * Isometry3::translation(x, 0.0, 0.0);
    let mut group = c.benchmark_group("stereo pair");
    for (w, h) in [(640u32, 480u32), (1280, 960)] {
        for samples in [1u32, 4] {
            let cam = Intrinsics {
                width: w,
                height: h,
                fx: 600.0 * w as f64 / 640.0,
                fy: 600.0 * w as f64 / 640.0,
                cx: (w as f64 - 1.0) / 2.0,
                cy: (h as f64 - 1.0) / 2.0,
                ..Intrinsics::default()
            };
            // The pair as the simulator renders it: one target, side by side, one pass.
            let [l, rr] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, samples)).unwrap();
            let views = [(l, off(-0.05)), (rr, off(0.05))];
            group.bench_function(BenchmarkId::new(format!("{w}x{h}"), format!("{samples} spp")), |b| {
                b.iter(|| r.render(&scene, &views).unwrap())
            });
            group.bench_function(BenchmarkId::new(format!("{w}x{h} pipelined"), format!("{samples} spp")), |b| {
                let mut pending = Some(r.submit(&scene, &views));
                b.iter(|| {
                    let next = r.submit(&scene, &views);
                    r.collect(pending.replace(next).unwrap()).unwrap();
                });
                r.collect(pending.take().unwrap()).unwrap();
            });
        }
    }
    // Areas of interest: each eye renders only the window its tracker reads around the cube's
    // top face (the face's bounding box, 12 px and a tenth of its diagonal more), against the
    // whole pair in the same run.
    let cam = Intrinsics::default();
    let [l, rr] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let views = [(l, off(-0.05)), (rr, off(0.05))];
    let windows = views.map(|(_, pose)| {
        let px: Vec<_> = face_corners(0.05)
            .iter()
            .map(|c| cam.project(&(pose.inverse() * cube_pose(&scene) * c)).expect("in front"))
            .collect();
        let (x0, x1) =
            (px.iter().map(|p| p.x).fold(f64::MAX, f64::min), px.iter().map(|p| p.x).fold(f64::MIN, f64::max));
        let (y0, y1) =
            (px.iter().map(|p| p.y).fold(f64::MAX, f64::min), px.iter().map(|p| p.y).fold(f64::MIN, f64::max));
        let m = 12.0 + 0.1 * (px[0] - px[2]).norm().max((px[1] - px[3]).norm());
        Some(PixelRect::covering(x0 - m, y0 - m, x1 + m, y1 + m, cam.width, cam.height).expect("in view"))
    });
    let w = windows[0].unwrap();
    eprintln!(
        "areas of interest: {}x{} and {}x{} px",
        w.width,
        w.height,
        windows[1].unwrap().width,
        windows[1].unwrap().height
    );
    group.bench_function(BenchmarkId::new("640x480", "whole pair"), |b| b.iter(|| r.render(&scene, &views).unwrap()));
    group.bench_function(BenchmarkId::new("640x480", "areas of interest"), |b| {
        b.iter(|| {
            let s = r.submit_windows(&scene, &views, &windows).unwrap();
            r.collect(s).unwrap()
        })
    });
    group.bench_function(BenchmarkId::new("640x480 pipelined", "areas of interest"), |b| {
        let mut pending = Some(r.submit_windows(&scene, &views, &windows).unwrap());
        b.iter(|| {
            let next = r.submit_windows(&scene, &views, &windows).unwrap();
            r.collect(pending.replace(next).unwrap()).unwrap();
        });
        r.collect(pending.take().unwrap()).unwrap();
    });
    group.finish();
    // The first, naive trial drew a lit cube alone: the same view with only the cube (drawn
    // with analytic coverage) on the background.
    let mut cube_only = Scene::default();
    cube_only.objects.extend(scene.objects.iter().filter(|o| o.material == Material::TargetCube).cloned());
    let cam =
        Intrinsics { width: 640, height: 480, fx: 600.0, fy: 600.0, cx: 319.5, cy: 239.5, ..Intrinsics::default() };
    let [l, rr] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let views = [(l, off(-0.05)), (rr, off(0.05))];
    c.bench_function("stereo pair, cube only/640x480/1 spp", |b| b.iter(|| r.render(&cube_only, &views).unwrap()));
    // The datasets' ground-truth depth: both eyes ray cast on the CPU, against the rendered pair.
    let rays = |s: &Scene| render::depth::RayScene::new(s);
    c.bench_function("depth pair, ray cast/640x480", |b| {
        b.iter(|| {
            let rs = rays(&scene);
            (rs.depth_image(&cam, &off(-0.05)), rs.depth_image(&cam, &off(0.05)))
        })
    });
}

/// The view of [`scene`] with the UR-style arm read from `urdf_path` reaching the same rig pose.
fn mesh_arm_scene(urdf_path: Option<&std::path::Path>) -> (Scene, Isometry3<f64>, usize) {
    let arm = match urdf_path {
        Some(p) => urdf::load(p, 3.49, &MeshOptions::default()).expect("the dense arm").chain,
        None => urdf::ur_style().expect("the built-in arm").chain,
    };
    let (mut s, world_from_rig) = scene();
    s.objects.retain(|o| o.material != Material::Plain);
    let q = arm.inverse_kinematics("rig", &world_from_rig, &[0.3, -2.0, -1.05, 1.5, -1.57, -1.6]).unwrap();
    push_arm(&mut s, &arm, &q, &Isometry3::identity());
    let triangles = s
        .objects
        .iter()
        .map(|o| match &o.shape {
            render::Shape::Mesh { mesh, .. } => mesh.triangles().len(),
            _ => 0,
        })
        .sum();
    (s, world_from_rig, triangles)
}

fn mesh_bench(c: &mut Criterion) {
    let gpu = render::open(&render::AdapterChoice::from_env()).expect("an adapter");
    let mut r = Renderer::new(gpu);
    // The dense arm: the shipped meshes' generator at 2 500 segments a circle, beside a copy
    // of the description (its package:// names found through the folder above it).
    let dir = std::env::temp_dir().join(format!("ss-bench-dense-{}", std::process::id())).join("ur_style");
    ur_style_meshes::write_all(&dir.join("meshes"), 2500).expect("writes the dense meshes");
    std::fs::write(dir.join("ur_style.urdf"), stereo_servo::robot::UR_STYLE_URDF).unwrap();
    let cam = Intrinsics::default();
    let [l, rr] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let overview = r.add_view(RenderConfig::new(cam, PixelFormat::Rgba, 1)).unwrap();
    let from_above = look_at(&Point3::new(1.2, -1.1, 0.9), &Point3::new(0.25, 0.0, 0.3), &Vector3::z());
    let mut group = c.benchmark_group("mesh arm");
    let (prbt, rig) = scene();
    let cases = [
        ("PRBT, simple shapes".to_string(), prbt, rig),
        {
            let (s, rig, n) = mesh_arm_scene(None);
            (format!("UR-style, {n} triangles"), s, rig)
        },
        {
            let (s, rig, n) = mesh_arm_scene(Some(&dir.join("ur_style.urdf")));
            (format!("UR-style, {n} triangles"), s, rig)
        },
    ];
    for (name, s, rig) in &cases {
        let off = |x: f64| rig * Isometry3::translation(x, 0.0, 0.0);
        let views = [(l, off(-0.05)), (rr, off(0.05))];
        group
            .bench_function(BenchmarkId::new("stereo pair 640x480", name), |b| b.iter(|| r.render(s, &views).unwrap()));
        group.bench_function(BenchmarkId::new("overview 640x480 RGBA", name), |b| {
            b.iter(|| r.render(s, &[(overview, from_above)]).unwrap())
        });
    }
    group.finish();
    let _ = std::fs::remove_dir_all(dir.parent().unwrap());
}

/// The sensor models on one 150 × 150 area of interest (what a tracking frame reads per eye):
/// the Gaussian noise on 8-bit levels, and the EMVA sensor on photons, per pixel.
fn sensor_bench(c: &mut Criterion) {
    use stereo_servo::camera::sensor::{Sensor, SensorConfig, SensorModel};
    use stereo_servo::render::sensor::PixelNoise;
    let (w, h) = (150usize, 150usize);
    let noise = PixelNoise::new(2.0, 1).unwrap();
    let mut gray = vec![128u8; w * h];
    c.bench_function("sensor: Gaussian noise, 150x150 window", |b| {
        b.iter(|| noise.apply_window(&mut gray, w, (200, 100), 640, 7, 0))
    });
    let mut sensor = Sensor::new(SensorConfig { model: SensorModel::Emva, ..Default::default() }, 1).unwrap();
    sensor.prepare(640, 480);
    let photons: Vec<f32> = (0..w * h).map(|i| 2000.0 + (i % 300) as f32 * 50.0).collect();
    let mut out = vec![0u16; w * h];
    c.bench_function("sensor: EMVA, 150x150 window", |b| {
        b.iter(|| sensor.expose(&photons, w, (200, 100), 640, 0.004, 7, 0, &mut out))
    });
}

/// The scene's own lights: the eye-in-hand pair of `scene()` with three shadowed lights
/// (directional, point, spot) and 10 distractors on the table, against the plain scene (today's
/// single unshadowed light), in one run: whole pairs and the areas of interest the tracker
/// renders; and each half of the cost (three lights without shadows, the plain scene with the
/// distractors).
fn lights_bench(c: &mut Criterion) {
    use stereo_servo::render::{Light, LightKind, SceneObject, Shape};
    let gpu = render::open(&render::AdapterChoice::from_env()).expect("an adapter");
    let mut r = Renderer::new(gpu);
    let (plain, rig) = scene();
    let off = |x: f64| rig * Isometry3::translation(x, 0.0, 0.0);
    let cam = Intrinsics::default();
    let [l, rr] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let views = [(l, off(-0.05)), (rr, off(0.05))];
    let mut cluttered = plain.clone();
    let cube = cube_pose(&plain);
    for k in 0..10 {
        let a = k as f64 * 0.63;
        let d = 0.12 + 0.025 * k as f64;
        let at = cube * Isometry3::translation(d * a.cos(), d * a.sin(), -0.025);
        let shape = if k % 2 == 0 {
            Shape::Box { size: Vector3::new(0.03, 0.04, 0.02 + 0.004 * k as f64) }
        } else {
            Shape::Cylinder { radius: 0.015, length: 0.03 }
        };
        let lift = match shape {
            Shape::Box { size } => size.z / 2.0,
            _ => 0.015,
        };
        cluttered.objects.push(SceneObject {
            world_from_object: Isometry3::translation(at.translation.x, at.translation.y, lift),
            shape,
            rgba: [0.3 + 0.05 * k as f32, 0.4, 0.5 - 0.03 * k as f32, 1.0],
            material: Material::Plain,
        });
    }
    let lights = |shadows: bool| {
        vec![
            Light {
                kind: LightKind::Directional { toward: Vector3::new(0.3, -0.4, 1.0) },
                color: [1.0; 3],
                intensity: 0.4,
                shadows,
            },
            Light {
                kind: LightKind::Point { position: Point3::new(0.2, 0.5, 1.2) },
                color: [1.0; 3],
                intensity: 0.3,
                shadows,
            },
            Light {
                kind: LightKind::Spot {
                    position: Point3::new(0.7, -0.3, 1.0),
                    axis: Vector3::new(-0.2, 0.3, -1.0),
                    inner_deg: 25.0,
                    outer_deg: 35.0,
                },
                color: [1.0; 3],
                intensity: 0.3,
                shadows,
            },
        ]
    };
    let mut lit = cluttered.clone();
    lit.lights = lights(true);
    lit.ambient = 0.2;
    let mut unshadowed = lit.clone();
    unshadowed.lights = lights(false);
    let windows: Vec<Option<PixelRect>> = views
        .iter()
        .map(|(_, pose)| {
            let corners = face_corners(0.05).map(|p| cam.project(&(pose.inverse() * cube * p)).expect("in front"));
            let (x0, x1) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.x), b.max(p.x)));
            let (y0, y1) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.y), b.max(p.y)));
            Some(
                PixelRect::covering(x0 - 20.0, y0 - 20.0, x1 + 20.0, y1 + 20.0, cam.width, cam.height)
                    .expect("in view"),
            )
        })
        .collect();
    let mut group = c.benchmark_group("lights");
    group.sample_size(20);
    for (name, s) in [
        ("plain", &plain),
        ("plain + 10 distractors", &cluttered),
        ("3 lights, no shadows + 10 distractors", &unshadowed),
        ("3 shadowed lights + 10 distractors", &lit),
    ] {
        group.bench_function(BenchmarkId::new("whole pair 640x480", name), |b| b.iter(|| r.render(s, &views).unwrap()));
        group.bench_function(BenchmarkId::new("areas of interest", name), |b| {
            b.iter(|| {
                let sub = r.submit_windows(s, &views, &windows).unwrap();
                r.collect(sub).unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench, mesh_bench, sensor_bench, lights_bench);
criterion_main!(benches);
