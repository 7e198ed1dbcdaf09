//! Renders N stereo pairs of a realistic eye-in-hand view and reports the resident memory at the
//! start and the end (no memory may grow per frame): `render_soak [N]` (default 10 000).
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::{Intrinsics, StereoRig};
use stereo_servo::render::{self, PixelFormat, RenderConfig, Renderer, Scene};
use stereo_servo::robot::urdf;
use stereo_servo::sim::world::{cube_object, look_at, push_arm, table_object, Table};

fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn main() -> anyhow::Result<()> {
    let n: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(10_000);
    let mut r = Renderer::new(render::open(&render::AdapterChoice::from_env())?);
    println!("renderer: {}", r.adapter());
    let rig = StereoRig::new(Intrinsics::default(), 0.1)?;
    let cfg = RenderConfig::new(Intrinsics::default(), PixelFormat::Gray, 1);
    let [l, rv] = r.add_stereo_views(cfg)?;
    let prbt = urdf::prbt();
    let mut start = 0;
    let t0 = std::time::Instant::now();
    for k in 0..n {
        let a = k as f64 * 0.01;
        let cube = Isometry3::from_parts(
            Translation3::new(0.5 + 0.03 * a.sin(), 0.03 * a.cos(), 0.025),
            UnitQuaternion::from_euler_angles(0.0, 0.0, a),
        );
        let world_from_rig =
            look_at(&(cube * Point3::new(0.06, 0.04, 0.32)), &(cube * Point3::origin()), &Vector3::x());
        let q = prbt.inverse_kinematics("rig", &world_from_rig, &[0.0, 0.3, -1.6, 0.0, -1.24, 0.0])?;
        let mut scene = Scene::default();
        scene.objects.push(table_object(&Table::default()));
        scene.objects.push(cube_object(cube, 0.05));
        push_arm(&mut scene, &prbt, &q, &Isometry3::identity());
        r.render(&scene, &[(l, world_from_rig * rig.rig_from_left()), (rv, world_from_rig * rig.rig_from_right())])?;
        if k == 99 {
            start = rss_kib();
            println!("RSS after 100 pairs: {start} KiB");
        }
    }
    let end = rss_kib();
    println!(
        "RSS after {n} pairs: {end} KiB (growth {} KiB), {:.2} ms per pair",
        end as i64 - start as i64,
        t0.elapsed().as_secs_f64() * 1000.0 / n as f64
    );
    Ok(())
}
