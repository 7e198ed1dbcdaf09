//! Renders the cube on the table with a dark box above it, from one camera: `out/snapshot.png`.
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{self, Material, PixelFormat, RenderConfig, Renderer, Scene, SceneObject, Shape};

fn main() -> anyhow::Result<()> {
    let gpu = render::open(&render::AdapterChoice::from_env())?;
    println!("adapter: {}", gpu.describe());
    let mut r = Renderer::new(gpu);
    let v = r.add_view(RenderConfig::new(Intrinsics::default(), PixelFormat::Rgba, 1))?;
    let mut scene = Scene::default();
    scene.objects.push(SceneObject {
        world_from_object: Isometry3::translation(0.0, 0.0, -0.01),
        shape: Shape::Box { size: Vector3::new(1.2, 0.8, 0.02) },
        rgba: [0.5, 0.45, 0.4, 1.0],
        material: Material::Checker,
    });
    scene.objects.push(SceneObject {
        world_from_object: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.025),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        ),
        shape: Shape::Box { size: Vector3::repeat(0.05) },
        rgba: [1.0; 4],
        material: Material::TargetCube,
    });
    scene.objects.push(SceneObject {
        world_from_object: Isometry3::translation(0.02, 0.0, 0.08),
        shape: Shape::Box { size: Vector3::new(0.024, 0.012, 0.01) },
        rgba: [0.9, 0.1, 0.1, 1.0],
        material: Material::Plain,
    });
    let cam = Isometry3::from_parts(
        Translation3::new(0.05, -0.15, 0.35),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.4, 0.0, 0.0),
    );
    r.render(&scene, &[(v, cam)])?;
    std::fs::create_dir_all("out")?;
    r.rgba_image(v).save("out/snapshot.png")?;
    Ok(())
}
