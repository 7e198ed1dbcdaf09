//! Robots drawn from meshes: reading STL, OBJ and COLLADA visuals (paths, colours, limits,
//! errors), the built-in UR-style arm, and what the renderer makes of meshes (the same pixels as
//! the simple shapes, occlusion where ray casting the triangles says).

mod common;
#[path = "../examples/ur_style_meshes.rs"]
#[allow(dead_code)]
mod ur_style_meshes;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::depth::RayScene;
use stereo_servo::render::{Material, PixelFormat, RenderConfig, Scene, SceneObject, Shape};
use stereo_servo::robot::{urdf, Geometry, MeshOptions, WarningKind};
use stereo_servo::sim::world::{cube_object, look_at, push_arm};

/// A fresh folder for one test.
fn folder(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ss-meshes-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A description of one link drawn by `visuals` (URDF elements).
fn one_link(visuals: &str) -> String {
    format!("<robot name=\"t\"><material name=\"red\"><color rgba=\"0.8 0.1 0.1 1\"/></material><link name=\"base\">{visuals}</link></robot>")
}

fn mesh_visual(filename: &str, extra: &str) -> String {
    format!("<visual><geometry><mesh filename=\"{filename}\" {extra}/></geometry></visual>")
}

/// Writes a box of `size` in each format into `dir`: box.stl, box.obj, box.dae.
fn write_boxes(dir: &Path, size: [f64; 3]) {
    let b = ur_style_meshes::cuboid([0.0; 3], size);
    ur_style_meshes::write_stl(&dir.join("box.stl"), &b).unwrap();
    ur_style_meshes::write_obj(&dir.join("box.obj"), &b).unwrap();
    ur_style_meshes::write_dae(&dir.join("box.dae"), &b, [0.2, 0.6, 0.3, 1.0]).unwrap();
}

fn load(dir: &Path, urdf_text: &str, options: &MeshOptions) -> Result<urdf::Loaded, String> {
    let path = dir.join("robot.urdf");
    std::fs::write(&path, urdf_text).unwrap();
    urdf::load(&path, 3.49, options).map_err(|e| e.to_string())
}

#[test]
fn the_shipped_meshes_are_what_their_generator_writes() {
    let dir = folder("generated");
    let triangles = ur_style_meshes::write_all(&dir, ur_style_meshes::SEGMENTS).unwrap();
    assert!(triangles > 1000, "{triangles}");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ur_style/meshes");
    let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    let mut shipped_names: Vec<_> = std::fs::read_dir(&shipped).unwrap().map(|e| e.unwrap().file_name()).collect();
    shipped_names.sort();
    assert_eq!(names, shipped_names);
    for n in names {
        assert!(
            std::fs::read(dir.join(&n)).unwrap() == std::fs::read(shipped.join(&n)).unwrap(),
            "{n:?} differs from `cargo run --release --example ur_style_meshes`'s"
        );
    }
}

#[test]
fn the_ur_style_arm_has_ur5_kinematics_and_every_link_drawn_from_its_meshes() {
    let loaded = urdf::ur_style().unwrap();
    assert!(loaded.warnings.is_empty());
    let arm = loaded.chain;
    assert_eq!(arm.dof(), 6);
    let a = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
    let d = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
    let h = std::f64::consts::FRAC_PI_2;
    let alpha = [h, 0.0, 0.0, h, -h, 0.0];
    let mut rng = common::rng(8);
    for _ in 0..100 {
        let q: Vec<f64> = (0..6).map(|_| common::uniform(&mut rng, -3.0, 3.0)).collect();
        let mut t = Isometry3::identity();
        for i in 0..6 {
            t = t
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i])
                * Translation3::new(a[i], 0.0, d[i])
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha[i]);
        }
        let fk = arm.forward(&q, "flange").unwrap();
        assert!((fk.to_homogeneous() - t.to_homogeneous()).abs().max() < 1e-9);
    }
    // Each moving link carries a mesh, of the three formats.
    let mut formats = std::collections::BTreeSet::new();
    for link in [
        "base_link",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
        "flange",
    ] {
        let meshes: Vec<_> = arm
            .visuals(link)
            .unwrap()
            .iter()
            .filter_map(|v| match &v.geometry {
                Geometry::Mesh { mesh, filename, .. } => Some((mesh.clone(), filename.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(meshes.len(), 1, "{link}");
        assert!(meshes[0].0.is_closed(), "{link}: a closed surface");
        formats.insert(meshes[0].1.rsplit('.').next().unwrap().to_string());
    }
    assert_eq!(formats.into_iter().collect::<Vec<_>>(), ["dae", "obj", "stl"]);
    // Loaded once: a second reading shares the first one's meshes.
    let again = urdf::ur_style().unwrap().chain;
    let first = |c: &stereo_servo::robot::Chain| match &c.visuals("forearm_link").unwrap()[0].geometry {
        Geometry::Mesh { mesh, .. } => mesh.id(),
        _ => unreachable!(),
    };
    assert_eq!(first(&arm), first(&again));
}

#[test]
fn mesh_files_read_with_their_scale_origin_and_colours() {
    let dir = folder("read");
    write_boxes(&dir, [0.1, 0.2, 0.3]);
    let text = one_link(&format!(
        "{}{}{}",
        mesh_visual("box.stl", "scale=\"2 1 0.5\""),
        // A file's own colour where the description gives none; the description's wins.
        mesh_visual("box.dae", ""),
        "<visual><origin xyz=\"0 0 1\"/><geometry><mesh filename=\"box.obj\"/></geometry><material name=\"red\"/></visual>"
    ));
    let chain = load(&dir, &text, &MeshOptions::default()).unwrap().chain;
    let v = chain.visuals("base").unwrap();
    assert_eq!(v.len(), 3);
    for (visual, rgba) in v.iter().zip([urdf::DEFAULT_RGBA, [0.2, 0.6, 0.3, 1.0], [0.8, 0.1, 0.1, 1.0]]) {
        assert_eq!(visual.rgba, rgba);
        let Geometry::Mesh { mesh, .. } = &visual.geometry else { panic!("a mesh") };
        let (lo, hi) = mesh.bounds();
        assert!((hi - lo - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-6, "{lo} {hi}");
        assert_eq!(mesh.triangles().len(), 12);
        assert!(mesh.is_closed());
    }
    let Geometry::Mesh { scale, .. } = &v[0].geometry else { unreachable!() };
    assert_eq!(*scale, Vector3::new(2.0, 1.0, 0.5));
    assert_eq!(v[2].link_from_shape.translation.vector, Vector3::new(0.0, 0.0, 1.0));
}

#[test]
fn a_missing_mesh_is_an_error_that_names_it_or_a_warning_when_allowed() {
    let dir = folder("missing");
    let text = one_link(&mesh_visual("package://nowhere/meshes/gone.stl", ""));
    let err = load(&dir, &text, &MeshOptions::default()).unwrap_err();
    for part in
        ["robot.urdf", "link 'base'", "package 'nowhere'", "meshes/gone.stl", "allow_missing_meshes", "package_paths"]
    {
        assert!(err.contains(part), "{part:?} not in: {err}");
    }
    let relative = load(&dir, &one_link(&mesh_visual("gone.obj", "")), &MeshOptions::default()).unwrap_err();
    assert!(relative.contains(&dir.join("gone.obj").display().to_string()), "{relative}");
    let allowed = MeshOptions { allow_missing: true, ..Default::default() };
    let loaded = load(&dir, &text, &allowed).unwrap();
    assert!(loaded.chain.visuals("base").unwrap().is_empty());
    assert_eq!(loaded.warnings.len(), 1);
    let w = &loaded.warnings[0];
    assert!(
        w.link == "base" && matches!(&w.kind, WarningKind::MeshMissing { message } if message.contains("gone.stl")),
        "{w:?}"
    );
    assert!(w.to_string().contains("gone.stl") && w.to_string().contains("'base'"), "{w}");
}

#[test]
fn bad_and_oversized_meshes_are_refused_with_what_to_do() {
    let dir = folder("bad");
    write_boxes(&dir, [0.1, 0.1, 0.1]);
    std::fs::write(dir.join("junk.stl"), b"solid x\nfacet normal oops\n").unwrap();
    let junk = load(&dir, &one_link(&mesh_visual("junk.stl", "")), &MeshOptions::default()).unwrap_err();
    assert!(junk.contains("junk.stl") && junk.contains("link 'base'"), "{junk}");
    let flat = load(&dir, &one_link(&mesh_visual("box.stl", "scale=\"0 1 1\"")), &MeshOptions::default());
    assert!(flat.unwrap_err().contains("non-zero"));
    // Limits on the file's size and on what the description's meshes hold together.
    let two = one_link(&format!("{}{}", mesh_visual("box.stl", ""), mesh_visual("box.obj", "")));
    let few = MeshOptions { max_triangles: 20, ..Default::default() };
    let err = load(&dir, &two, &few).unwrap_err();
    assert!(err.contains("24 triangles") && err.contains("at most 20") && err.contains("decimate"), "{err}");
    let small = MeshOptions { max_file_bytes: 100, ..Default::default() };
    let err = load(&dir, &two, &small).unwrap_err();
    assert!(err.contains("684 bytes") && err.contains("at most 100 bytes"), "{err}");
    assert!(load(&dir, &two, &MeshOptions::default()).is_ok());
}

#[test]
fn package_paths_of_a_scenario_are_relative_to_its_folder() {
    // A free rig whose description lies away from its package: found only through the
    // scenario's robot.package_paths.
    let dir = folder("packages");
    let meshes = dir.join("share/my_rig/meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    write_boxes(&meshes, [0.14, 0.03, 0.03]);
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::write(
        dir.join("robots/rig.urdf"),
        "<robot name=\"rig\"><link name=\"rig\"><visual><geometry><mesh filename=\"package://my_rig/meshes/box.dae\"/>\
         </geometry></visual></link><link name=\"tcp\"/><joint name=\"t\" type=\"fixed\"><parent link=\"rig\"/>\
         <child link=\"tcp\"/><origin xyz=\"0 0 0.06\"/></joint></robot>",
    )
    .unwrap();
    let scenario = dir.join("scenarios/free.toml");
    std::fs::create_dir_all(scenario.parent().unwrap()).unwrap();
    let write = |paths: &str| {
        std::fs::write(
            &scenario,
            format!("[robot]\nplatform = \"free\"\nurdf = \"../robots/rig.urdf\"\npackage_paths = [{paths}]\n[task]\nkind = \"track\"\n"),
        )
        .unwrap();
        stereo_servo::scenario::Scenario::load(scenario.to_str().unwrap(), &[]).unwrap()
    };
    let sc = write("\"../share\"");
    assert_eq!(Path::new(&sc.robot.urdf), dir.join("scenarios/../robots/rig.urdf"));
    let plan = stereo_servo::sim::plan::Plan::new(&sc).unwrap();
    // The centred mount: the tool 0.06 m straight ahead of the rig's origin.
    assert!((plan.rig_from_tcp.translation.vector - Vector3::new(0.0, 0.0, 0.06)).norm() < 1e-12);
    let err = stereo_servo::sim::plan::Plan::new(&write("")).unwrap_err().to_string();
    assert!(err.contains("package 'my_rig'") && err.contains("box.dae"), "{err}");
}

/// Pixels where `a` and `b` differ that are not edge pixels of `a` (a 3×3 neighbourhood that
/// is not all one value), and all that differ.
fn differences_off_edges(a: &[u8], b: &[u8], width: usize) -> (usize, usize) {
    let height = a.len() / width;
    let (mut off_edge, mut all) = (0, 0);
    for j in 0..height {
        for i in 0..width {
            let k = j * width + i;
            if a[k] == b[k] {
                continue;
            }
            all += 1;
            let flat = (j.saturating_sub(1)..(j + 2).min(height))
                .all(|y| (i.saturating_sub(1)..(i + 2).min(width)).all(|x| a[y * width + x] == a[k]));
            if flat {
                off_edge += 1;
            }
        }
    }
    (off_edge, all)
}

#[test]
fn a_mesh_box_renders_the_pixels_of_the_simple_box() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let dir = folder("render-box");
    let size = [0.12, 0.07, 0.05];
    write_boxes(&dir, size);
    // A unit box scaled by the description, too.
    ur_style_meshes::write_stl(&dir.join("unit.stl"), &ur_style_meshes::cuboid([0.0; 3], [1.0; 3])).unwrap();
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let pose =
        Isometry3::from_parts(Translation3::new(0.45, 0.02, 0.06), UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7));
    let object =
        |shape| SceneObject { world_from_object: pose, shape, rgba: [0.8, 0.5, 0.3, 1.0], material: Material::Plain };
    let eye = look_at(&Point3::new(0.2, -0.25, 0.45), &Point3::new(0.45, 0.02, 0.06), &Vector3::z());
    let draw = |r: &mut stereo_servo::render::Renderer, shape| {
        let mut s = common::views::scene(&common::views::world_from_cube(0.3));
        s.objects.push(object(shape));
        r.render(&s, &[(view, eye)]).unwrap();
        r.pixels(view).to_vec()
    };
    let simple = draw(&mut r, Shape::Box { size: Vector3::from(size) });
    let mut none = common::views::scene(&common::views::world_from_cube(0.3));
    r.render(&none, &[(view, eye)]).unwrap();
    let box_pixels = simple.iter().zip(r.pixels(view)).filter(|(a, b)| a != b).count();
    assert!(box_pixels > 5000, "the box covers {box_pixels} pixels");
    none.objects.clear();
    for (file, scale) in [("box.stl", [1.0; 3]), ("box.obj", [1.0; 3]), ("box.dae", [1.0; 3]), ("unit.stl", size)] {
        let text = one_link(&mesh_visual(file, &format!("scale=\"{} {} {}\"", scale[0], scale[1], scale[2])));
        let chain = load(&dir, &text, &MeshOptions::default()).unwrap().chain;
        let Geometry::Mesh { mesh, scale, .. } = chain.visuals("base").unwrap()[0].geometry.clone() else { panic!() };
        let drawn = draw(&mut r, Shape::Mesh { mesh, scale, texture: None });
        let (off_edge, all) = differences_off_edges(&simple, &drawn, cam.width as usize);
        assert_eq!(off_edge, 0, "{file}: {off_edge} pixels differ away from the edges");
        assert!(all * 200 <= box_pixels, "{file}: {all} edge pixels of {box_pixels} differ");
    }
    // A negative scale mirrors: a box 3 cm along +x in its file, scaled by (−1, 1, 1), is the
    // box 3 cm along −x, drawn from outside.
    ur_style_meshes::write_stl(&dir.join("offset.stl"), &ur_style_meshes::cuboid([0.03, 0.0, 0.0], size)).unwrap();
    let chain =
        load(&dir, &one_link(&mesh_visual("offset.stl", "scale=\"-1 1 1\"")), &MeshOptions::default()).unwrap().chain;
    let Geometry::Mesh { mesh, scale, .. } = chain.visuals("base").unwrap()[0].geometry.clone() else { panic!() };
    assert_eq!(scale, Vector3::new(1.0, 1.0, 1.0));
    let mirrored = draw(&mut r, Shape::Mesh { mesh, scale, texture: None });
    let moved = SceneObject {
        world_from_object: pose * Translation3::new(-0.03, 0.0, 0.0),
        ..object(Shape::Box { size: Vector3::from(size) })
    };
    let mut s = common::views::scene(&common::views::world_from_cube(0.3));
    s.objects.push(moved);
    r.render(&s, &[(view, eye)]).unwrap();
    let (off_edge, all) = differences_off_edges(r.pixels(view), &mirrored, cam.width as usize);
    assert_eq!(off_edge, 0, "mirrored: {off_edge} pixels differ away from the edges ({all} in all)");
}

#[test]
fn an_arm_drawn_from_meshes_hides_the_cube_where_its_triangles_do() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let arm = urdf::ur_style().unwrap().chain;
    let q = [0.3, -2.04, -1.05, 1.52, -1.57, -1.6];
    // The camera looks across the forearm at a cube behind it, off the tube's centre line so
    // that the cube shows on both sides of it.
    let forearm = arm.forward(&q, "forearm_link").unwrap();
    let mid = forearm * Point3::new(-0.2, 0.0, 0.016);
    let across = forearm.rotation * Vector3::y();
    let eye = mid - 0.6 * across;
    let cube_at = mid + 0.15 * across + forearm.rotation * Vector3::new(0.0, 0.0, 0.05);
    let camera = look_at(&eye, &cube_at, &Vector3::z());
    let cube =
        Isometry3::from_parts(Translation3::from(cube_at.coords), UnitQuaternion::from_euler_angles(0.2, 0.1, 0.4));
    let mut arm_only = Scene::default();
    push_arm(&mut arm_only, &arm, &q, &Isometry3::identity());
    let mut cube_only = Scene::default();
    cube_only.objects.push(cube_object(cube, 0.1));
    let mut both = arm_only.clone();
    both.objects.push(cube_object(cube, 0.1));

    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut draw = |s: &Scene| {
        r.render(s, &[(view, camera)]).unwrap();
        r.pixels(view).to_vec()
    };
    let (a, c, ac) = (draw(&arm_only), draw(&cube_only), draw(&both));
    let depth_arm = RayScene::new(&arm_only).depth_image(&cam, &camera);
    let depth_cube = RayScene::new(&cube_only).depth_image(&cam, &camera);
    // Per pixel, what the ray meets first: 0 nothing, 1 the arm, 2 the cube.
    let first: Vec<u8> = depth_arm
        .iter()
        .zip(&depth_cube)
        .map(|(&da, &dc)| match (da > 0.0, dc > 0.0) {
            (false, false) => 0,
            (true, false) => 1,
            (false, true) => 2,
            (true, true) if (da - dc).abs() < 1e-3 => 3,
            (true, true) => {
                if da < dc {
                    1
                } else {
                    2
                }
            }
        })
        .collect();
    let w = cam.width as usize;
    let (mut hidden, mut shown, mut wrong) = (0, 0, Vec::new());
    for j in 1..cam.height as usize - 1 {
        for i in 1..w - 1 {
            let k = j * w + i;
            // Away from every edge of what the rays meet.
            if !(j - 1..j + 2).all(|y| (i - 1..i + 2).all(|x| first[y * w + x] == first[k])) {
                continue;
            }
            let cube_behind = depth_cube[k] > 0.0;
            match first[k] {
                1 if cube_behind => {
                    hidden += 1;
                    if ac[k] != a[k] {
                        wrong.push((i, j, "the cube shows through the arm"));
                    }
                }
                2 => {
                    shown += 1;
                    if ac[k] != c[k] {
                        wrong.push((i, j, "the arm covers the cube where it is behind it"));
                    }
                }
                _ => {}
            }
        }
    }
    assert!(hidden > 2000 && shown > 2000, "the view must show both: {hidden} pixels hidden, {shown} shown");
    assert!(wrong.is_empty(), "{} pixels wrong, e.g. {:?}", wrong.len(), &wrong[..wrong.len().min(5)]);
}

/// The paper's task on the second robot: the same cube, start offset, gripper and rig; the
/// UR-style arm's joints may turn twice as fast as the PRBT's (π against π/2 rad/s), so it is
/// never held back by a joint limit where the PRBT is, and converges no later.
#[test]
fn grasp_moving_on_the_mesh_arm_grasps_with_the_prbts_metrics() {
    use stereo_servo::jobs::{self, SimulateOptions};
    use stereo_servo::scenario::Scenario;
    let Some(mut r) = common::gpu::renderer() else { return };
    let mut run = |name: &str| {
        let sc = Scenario::load(name, &[]).unwrap();
        jobs::simulate(&sc, Some(&mut r), SimulateOptions::default()).unwrap().summary
    };
    let (prbt, ur) = (run("grasp-moving"), run("grasp-moving-ur"));
    for s in [&prbt, &ur] {
        assert!(s.result.grasped, "{}: {:?}", s.scenario, s.events.iter().map(|e| &e.what).collect::<Vec<_>>());
        assert!(s.result.grasp_position_error_mm.unwrap() < 1.0 && s.result.grasp_orientation_error_deg.unwrap() < 0.5);
        assert!(s.metrics.vision_rms_error_px.unwrap() < 0.05, "{}: the arm never disturbs the vision", s.scenario);
        assert_eq!(s.metrics.detection_rate, Some(1.0));
    }
    let (p, u) = (prbt.metrics.path_length_m.unwrap(), ur.metrics.path_length_m.unwrap());
    assert!((u / p - 1.0).abs() < 0.05, "path lengths {p:.4} and {u:.4} m");
    let (p, u) = (prbt.metrics.rms_tracking_error_px.unwrap(), ur.metrics.rms_tracking_error_px.unwrap());
    assert!((u - p).abs() < 0.02, "RMS tracking errors {p:.4} and {u:.4} px");
    let (p, u) = (prbt.result.grasp_time_s.unwrap(), ur.result.grasp_time_s.unwrap());
    assert!((u - p).abs() <= 0.3, "grasped at {p} and {u} s");
    assert!(ur.metrics.convergence_time_s.unwrap() <= prbt.metrics.convergence_time_s.unwrap() + 0.1);
    assert!(
        prbt.metrics.max_joint_velocity_deg_s.unwrap() <= 90.0 + 1e-6
            && ur.metrics.max_joint_velocity_deg_s.unwrap() <= 180.0
    );
}

/// A quad of 0.2 m in z = 0 whose texture coordinates run 0 to 1 across it (OBJ with `vt`),
/// with `mtl` as its material library line, and a 64 × 64 texture: the left half dark (30), the
/// right bright (230), the top 16 rows (v near 1, the quad's +y edge) grey (130).
fn write_textured_quad(dir: &Path, mtl: &str) {
    let obj = format!(
        "{mtl}v -0.1 -0.1 0\nv 0.1 -0.1 0\nv 0.1 0.1 0\nv -0.1 0.1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n\
         f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    );
    std::fs::write(dir.join("quad.obj"), obj).unwrap();
    std::fs::write(dir.join("quad.mtl"), "newmtl paint\nKd 1 1 1\nmap_Kd texture.png\n").unwrap();
    let image = image::RgbaImage::from_fn(64, 64, |x, y| {
        let v = if y < 16 {
            130
        } else if x < 32 {
            30
        } else {
            230
        };
        image::Rgba([v, v, v, 255])
    });
    image.save(dir.join("texture.png")).unwrap();
}

#[test]
fn textures_of_mesh_files_and_of_descriptions_are_drawn_where_their_coordinates_say() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let dir = folder("textures");
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let at = Isometry3::translation(0.45, 0.0, 0.05);
    let eye = look_at(&Point3::new(0.45, -0.02, 0.55), &Point3::new(0.45, 0.0, 0.05), &Vector3::y());
    // The quad faces the light at n·l = 1/|(0.3, -0.4, 1)|: lit by ambient 0.45 and the rest.
    let light = 0.45 + 0.55 / (0.3f64 * 0.3 + 0.4 * 0.4 + 1.0).sqrt();
    let expect = |p: [f64; 2], texel: f64| {
        let px = cam.project(&(eye.inverse() * at * Point3::new(p[0], p[1], 0.0))).unwrap();
        (px, light * texel)
    };
    let probes = [expect([-0.05, -0.05], 30.0), expect([0.05, -0.05], 230.0), expect([0.0, 0.085], 130.0)];
    for (case, mtl, material) in [
        ("the file's texture", "mtllib quad.mtl\nusemtl paint\n", ""),
        ("the description's texture", "", "<material name=\"t\"><texture filename=\"texture.png\"/></material>"),
    ] {
        write_textured_quad(&dir, mtl);
        let text = one_link(&format!(
            "<visual><origin xyz=\"0.45 0 0.05\"/><geometry><mesh filename=\"quad.obj\"/></geometry>{material}</visual>"
        ));
        let loaded = load(&dir, &text, &MeshOptions::default()).unwrap();
        assert!(loaded.warnings.is_empty(), "{case}: {:?}", loaded.warnings);
        let mut scene = Scene::default();
        push_arm(&mut scene, &loaded.chain, &[], &Isometry3::identity());
        let Shape::Mesh { texture, mesh, .. } = &scene.objects[0].shape else { panic!("a mesh") };
        assert!(texture.is_some() && !mesh.is_closed(), "{case}");
        assert_eq!(scene.objects[0].rgba, [1.0; 4], "{case}: a texture without a colour is drawn as it is");
        r.render(&scene, &[(view, eye)]).unwrap();
        for (px, want) in probes {
            let got = r.pixels(view)[px.y.round() as usize * cam.width as usize + px.x.round() as usize] as f64;
            assert!((got - want).abs() <= 1.5, "{case}: pixel {px} is {got}, the texture lit gives {want:.1}");
        }
    }
    // Far away, a texture of one-texel checks is filtered through its mip chain to its mean
    // grey, not aliased to its black and white texels.
    let checks = image::RgbaImage::from_fn(64, 64, |x, y| {
        let v = if (x + y) % 2 == 0 { 0 } else { 255 };
        image::Rgba([v, v, v, 255])
    });
    write_textured_quad(&dir, "mtllib quad.mtl\nusemtl paint\n");
    checks.save(dir.join("checks.png")).unwrap();
    std::fs::write(dir.join("quad.mtl"), "newmtl paint\nKd 1 1 1\nmap_Kd checks.png\n").unwrap();
    let text =
        one_link("<visual><origin xyz=\"0.45 0 0.05\"/><geometry><mesh filename=\"quad.obj\"/></geometry></visual>");
    let mut scene = Scene::default();
    push_arm(&mut scene, &load(&dir, &text, &MeshOptions::default()).unwrap().chain, &[], &Isometry3::identity());
    let far = look_at(&Point3::new(0.45, -0.02, 5.05), &Point3::new(0.45, 0.0, 0.05), &Vector3::y());
    r.render(&scene, &[(view, far)]).unwrap();
    let centre = cam.project(&(far.inverse() * Point3::new(0.45, 0.0, 0.05))).unwrap();
    let mean = light * 127.5;
    for dy in -4i64..=4 {
        for dx in -4i64..=4 {
            let (x, y) = (centre.x.round() as i64 + dx, centre.y.round() as i64 + dy);
            let got = r.pixels(view)[(y * cam.width as i64 + x) as usize] as f64;
            assert!(
                (got - mean).abs() < 12.0,
                "pixel ({x}, {y}) of the far quad is {got}, its texture's mean {mean:.0}"
            );
        }
    }
    // What cannot be drawn is said, and the visual drawn in its colour.
    let text = one_link(
        "<visual><geometry><box size=\"0.1 0.1 0.1\"/></geometry><material name=\"t\"><texture filename=\"texture.png\"/></material></visual>\
         <visual><geometry><mesh filename=\"quad.obj\"/></geometry><material name=\"u\"><texture filename=\"gone.png\"/></material></visual>",
    );
    let loaded = load(&dir, &text, &MeshOptions::default()).unwrap();
    assert_eq!(loaded.warnings.len(), 2, "{:?}", loaded.warnings);
    assert!(
        matches!(&loaded.warnings[0].kind, WarningKind::TextureOnPrimitive { shape: "box", .. })
            && matches!(&loaded.warnings[1].kind, WarningKind::TextureUnreadable { error, .. } if error.contains("gone.png"))
            && loaded.warnings[0].to_string().contains("only on meshes"),
        "{:?}",
        loaded.warnings
    );
    let v = loaded.chain.visuals("base").unwrap();
    assert!(matches!(&v[1].geometry, Geometry::Mesh { texture: None, .. }));
}

/// The files in assets/ur_style (its package:// meshes found through the folder above the
/// description) are the built-in arm: the same run, byte for byte.
#[test]
fn the_ur_style_description_on_disk_runs_as_the_built_in_one() {
    use stereo_servo::jobs::{self, SimulateOptions};
    use stereo_servo::record::log;
    use stereo_servo::scenario::Scenario;
    let Some(mut r) = common::gpu::renderer() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ur_style/ur_style.urdf");
    let mut log = |urdf: &str| {
        let sets = vec![format!("robot.urdf={urdf:?}"), "duration_s=1.0".into()];
        let sc = Scenario::load("grasp-moving-ur", &sets).unwrap();
        log::csv(&jobs::simulate(&sc, Some(&mut r), SimulateOptions::default()).unwrap().records)
    };
    assert!(log("builtin:ur_style") == log(path.to_str().unwrap()));
}

/// Damaged mesh files (cut short, bytes flipped) are errors or meshes, never a crash.
#[test]
fn damaged_mesh_files_give_errors_not_crashes() {
    use rand::Rng;
    let dir = folder("damaged");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ur_style/meshes");
    let mut rng = common::rng(11);
    let (mut errors, mut read) = (0, 0);
    for name in ["base.stl", "shoulder.obj", "forearm.dae", "gripper.dae"] {
        let bytes = std::fs::read(shipped.join(name)).unwrap();
        for k in 0..60 {
            let mut b = bytes.clone();
            if k % 2 == 0 {
                b.truncate(rng.random_range(0..bytes.len()));
            } else {
                for _ in 0..rng.random_range(1..20) {
                    let i = rng.random_range(0..b.len());
                    b[i] = rng.random();
                }
            }
            let file = format!("d{k}-{name}");
            std::fs::write(dir.join(&file), &b).unwrap();
            match load(&dir, &one_link(&mesh_visual(&file, "")), &MeshOptions::default()) {
                Ok(_) => read += 1,
                Err(e) => {
                    assert!(e.contains(&file), "{e}");
                    errors += 1;
                }
            }
        }
    }
    assert!(errors > 20, "{errors} errors, {read} read");
    // A COLLADA file whose triangles name a vertex source it lacks: mesh-loader 0.1.13 indexes
    // it out of range (a panic inside it), which the reader turns into this error.
    let dae = std::fs::read_to_string(shipped.join("gripper.dae")).unwrap();
    let broken = dae.replace("source=\"#shape-vertices\"", "source=\"#missing\"");
    assert_ne!(broken, dae);
    std::fs::write(dir.join("broken.dae"), broken).unwrap();
    let e = load(&dir, &one_link(&mesh_visual("broken.dae", "")), &MeshOptions::default()).unwrap_err();
    assert!(e.contains("broken.dae") && e.contains("damaged"), "{e}");
}

/// An inverse-kinematics branch through the table is refused, with what to do: the UR's
/// "home" seed reaches the cube with its elbow under the table top.
#[test]
fn a_branch_of_the_arm_through_the_table_is_refused() {
    use stereo_servo::scenario::Scenario;
    use stereo_servo::sim::plan::Plan;
    let home = "robot.seed=[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]".to_string();
    let sc = Scenario::load("grasp-moving-ur", &[home]).unwrap();
    let e = Plan::new(&sc).unwrap_err().to_string();
    assert!(e.contains("below the table") && e.contains("robot.seed") && e.contains("forearm_link"), "{e}");
    // The scenario's own seed, on the branch above the table, plans.
    assert!(Plan::new(&Scenario::load("grasp-moving-ur", &[]).unwrap()).is_ok());
}
