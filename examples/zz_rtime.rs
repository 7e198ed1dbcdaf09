use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, PixelFormat, RenderConfig, Renderer, Scene};
use stereo_servo::robot::urdf;
use stereo_servo::sim::world::{cube_object, look_at, push_arm, table_object, Table};
fn main() {
    let prbt = urdf::prbt();
    let cube =
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3));
    let rig = look_at(&(cube * Point3::new(0.06, 0.04, 0.32)), &(cube * Point3::origin()), &Vector3::x());
    let q = prbt.inverse_kinematics("rig", &rig, &[0.0, 0.3, -1.6, 0.0, -1.24, 0.0]).unwrap();
    let gpu = render::open(&render::AdapterChoice::from_env()).unwrap();
    let mut r = Renderer::new(gpu);
    let cam = Intrinsics::default();
    let l = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let rr = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let views =
        [(l, rig * Isometry3::translation(-0.05, 0.0, 0.0)), (rr, rig * Isometry3::translation(0.05, 0.0, 0.0))];
    for what in ["full", "table", "cube", "arm", "empty", "table+cube"] {
        let mut s = Scene::default();
        if what.contains("table") || what == "full" {
            s.objects.push(table_object(&Table::default()));
        }
        if what.contains("cube") || what == "full" {
            s.objects.push(cube_object(cube, 0.05));
        }
        if what == "arm" || what == "full" {
            push_arm(&mut s, &prbt, &q, &Isometry3::identity());
        }
        for _ in 0..20 {
            r.render(&s, &views).unwrap();
        }
        let n = 200;
        let t = std::time::Instant::now();
        for _ in 0..n {
            r.render(&s, &views).unwrap();
        }
        println!("{what:<12} {:.3} ms/pair", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    }
}
