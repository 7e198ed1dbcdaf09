//! The scene's own lights, checked against computations that share nothing with the raster
//! path: a shadow's edge where the CPU ray caster (`render::depth::RayScene`) puts it, a
//! highlight where the law of reflection puts it; and the scenario keys.

mod common;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::depth::RayScene;
use stereo_servo::render::{Finish, Light, LightKind, Material, PixelFormat, RenderConfig, Scene, SceneObject, Shape};

/// A camera at `eye` looking straight down (optical z = world −z, image x = world x).
fn looking_down(eye: Point3<f64>) -> Isometry3<f64> {
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    Isometry3::from_parts(Translation3::from(eye.coords), UnitQuaternion::from_rotation_matrix(&r))
}

fn plain(pose: Isometry3<f64>, size: Vector3<f64>, gray: f32) -> SceneObject {
    SceneObject {
        world_from_object: pose,
        shape: Shape::Box { size },
        rgba: [gray, gray, gray, 1.0],
        material: Material::Plain,
    }
}

/// The pixel ray of `camera` at `world_from_camera` through (u, v): origin and direction.
fn ray(camera: &Intrinsics, world_from_camera: &Isometry3<f64>, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
    let d = Vector3::new((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
    (Point3::from(world_from_camera.translation.vector), world_from_camera.rotation * d)
}

#[test]
fn a_shadows_edge_lies_where_the_ray_caster_puts_it() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let toward = Vector3::new(0.6, 0.3, 1.0);
    let mut scene = Scene::default();
    // A floor, and a slab floating 0.25 m above it, turned so that its shadow's edges are
    // oblique to the pixel grid.
    scene.objects.push(plain(Isometry3::translation(0.0, 0.0, -0.01), Vector3::new(2.0, 2.0, 0.02), 0.8));
    let slab =
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.25), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.35));
    scene.objects.push(plain(slab, Vector3::new(0.08, 0.06, 0.01), 0.5));
    scene.lights =
        vec![Light { kind: LightKind::Directional { toward }, color: [1.0; 3], intensity: 0.7, shadows: true }];
    scene.ambient = 0.25;
    // The shadow's centre: the slab's bottom (z = 0.245) carried along the light to z = 0.
    let centre = Point3::new(-0.245 * toward.x / toward.z, -0.245 * toward.y / toward.z, 0.0);
    let pose = looking_down(Point3::new(centre.x, centre.y - 0.02, 0.45));
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    r.render(&scene, &[(view, pose)]).unwrap();
    let img = r.gray_image(view);
    let rays = RayScene::new(&scene);
    // Shadowed: the first surface through the pixel is the floor, and the way from it to the
    // light meets something.
    let shadowed = |u: f64, v: f64| {
        let (o, d) = ray(&cam, &pose, u, v);
        let t = rays.first_hit(&o, &d).unwrap();
        let p = o + d * t;
        assert!(p.z.abs() < 1e-6, "the floor is what the rows cross");
        rays.first_hit(&(p + Vector3::z() * 1e-6), &toward).is_some()
    };
    let (mut compared, mut worst) = (0, 0.0f64);
    let level = |u: i32, v: i32| img.get_pixel(u as u32, v as u32)[0] as f64;
    for v in (40..440).step_by(3) {
        let vf = v as f64;
        // The row's shadowed run, by the ray caster at pixel centres.
        let inside: Vec<i32> = (0..cam.width as i32).filter(|&u| shadowed(u as f64, vf)).collect();
        let (Some(&first), Some(&last)) = (inside.first(), inside.last()) else { continue };
        if first < 20 || last > cam.width as i32 - 20 || last - first < 20 {
            continue;
        }
        let (lit, dark) = (level(first - 12, v), level((first + last) / 2, v));
        for (outside, inner) in [(first - 1, first), (last + 1, last)] {
            // The ray caster's edge: bisection between the pixel centres either side.
            let (mut a, mut b) = (outside as f64, inner as f64);
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if shadowed(m, vf) {
                    b = m;
                } else {
                    a = m;
                }
            }
            let truth = 0.5 * (a + b);
            // The image's edge: where the row's level crosses halfway between lit and dark,
            // linear between pixel centres, searched a few pixels either side.
            let half = 0.5 * (lit + dark);
            let step = if inner > outside { 1 } else { -1 };
            let mut found = None;
            let mut u = outside - 4 * step;
            while u != inner + 4 * step {
                let (l0, l1) = (level(u, v), level(u + step, v));
                if (l0 - half) * (l1 - half) <= 0.0 && l0 != l1 {
                    found = Some(u as f64 + step as f64 * (l0 - half) / (l0 - l1));
                    break;
                }
                u += step;
            }
            let found = found.expect("the image crosses half way near the edge");
            worst = worst.max((found - truth).abs());
            compared += 1;
        }
    }
    eprintln!("shadow edge: {compared} crossings, largest gap to the ray caster {worst:.3} px");
    common::measured("lights.shadow_edge_rows", compared as f64);
    common::measured("lights.shadow_edge_gap_px", worst);
    assert!(compared >= 60, "{compared} crossings");
    assert!(worst <= 1.0, "the shadow's edge lies {worst:.3} px from the ray caster's");
}

#[test]
fn a_highlight_lies_where_the_law_of_reflection_puts_it() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let toward = Vector3::new(0.25, -0.15, 1.0).normalize();
    let mut scene = Scene::default();
    scene.objects.push(plain(Isometry3::translation(0.0, 0.0, -0.01), Vector3::new(2.0, 2.0, 0.02), 0.3));
    scene.lights =
        vec![Light { kind: LightKind::Directional { toward }, color: [1.0; 3], intensity: 0.6, shadows: false }];
    scene.ambient = 0.2;
    // A tight lobe (half its peak about 6 px from it at 0.4 m), measured alone: the same view
    // without the specular term, subtracted (the diffuse light of a directional light on a plane
    // is the same everywhere, and the lobe then stands on nothing).
    let eye = Point3::new(0.02, 0.01, 0.4);
    let pose = looking_down(eye);
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::GrayLinear, 1)).unwrap();
    let mut render = |specular: f64| {
        scene.finishes.plain = Finish { specular, shininess: 50_000.0 };
        r.render(&scene, &[(view, pose)]).unwrap();
        r.linear_levels(view)
    };
    let (shiny, matte) = (render(0.5), render(0.0));
    let lobe: Vec<f64> = shiny.iter().zip(&matte).map(|(a, b)| (a - b) as f64).collect();
    let w = cam.width as usize;
    let peak = lobe.iter().copied().fold(f64::MIN, f64::max);
    assert!(peak > 0.1 * 255.0, "a highlight: {peak}");
    // Its centroid over the pixels above half its peak.
    let (mut su, mut sv, mut sw) = (0.0, 0.0, 0.0);
    for (k, &l) in lobe.iter().enumerate() {
        if l > 0.5 * peak {
            su += l * (k % w) as f64;
            sv += l * (k / w) as f64;
            sw += l;
        }
    }
    let (u, v) = (su / sw, sv / sw);
    // The mirror point: where the eye sees the light reflected, the view direction the light's
    // mirrored about the floor's normal.
    let reflected = Vector3::new(-toward.x, -toward.y, toward.z);
    let mirror = eye - reflected * (eye.z / reflected.z);
    let want = cam.project(&(pose.inverse() * mirror)).unwrap();
    let gap = ((u - want.x).powi(2) + (v - want.y).powi(2)).sqrt();
    eprintln!("highlight at ({u:.2}, {v:.2}), the law of reflection's ({:.2}, {:.2}): {gap:.3} px", want.x, want.y);
    assert!(gap <= 0.25, "the highlight lies {gap:.3} px from the mirror point");
    common::measured("lights.highlight_gap_px", gap);
}

#[test]
fn without_lights_nothing_changes_and_bad_lights_are_refused_with_the_key() {
    use stereo_servo::scenario::Scenario;
    let plain = Scenario::parse("", "t", &[]).unwrap();
    assert!(plain.scene.lights.is_empty());
    let lit = Scenario::parse(
        "[[scene.lights]]\nkind = \"spot\"\nposition = [0.5, 0.0, 1.0]\ndirection = [0.0, 0.0, -1.0]\ncone_deg = 20\nshadows = true\n",
        "t",
        &[],
    )
    .unwrap();
    let mut scene = Scene::default();
    lit.scene.apply(&mut scene);
    assert_eq!(scene.lights.len(), 1);
    assert!(
        matches!(scene.lights[0].kind, LightKind::Spot { outer_deg, inner_deg, .. } if outer_deg == 20.0 && inner_deg == 16.0)
    );
    for (text, key) in [
        ("[[scene.lights]]\nkind = \"point\"\n", "scene.lights[0].position"),
        ("[[scene.lights]]\nkind = \"directional\"\ndirection = [0, 0, 0]\n", "scene.lights[0].direction"),
        (
            "[[scene.lights]]\nkind = \"spot\"\nposition = [0, 0, 1]\ndirection = [0, 0, -1]\ncone_deg = 95\n",
            "scene.lights[0].cone_deg",
        ),
        ("[scene]\nambient = 2\n", "scene.ambient"),
        ("[scene.materials]\ntable = { shininess = 0.5 }\n", "scene.materials.table.shininess"),
        ("[scene]\nshadow_map_px = 10\n", "scene.shadow_map_px"),
    ] {
        let e = Scenario::parse(text, "t", &[]).unwrap_err().to_string();
        assert!(e.contains(key), "{text}: {e}");
    }
}

#[test]
fn the_built_in_lightings_parse_and_a_wrong_name_is_refused() {
    use stereo_servo::scenario::{Scenario, LIGHTING};
    for (name, _, _, ambient) in LIGHTING {
        let sc = Scenario::parse(&format!("[scene]\nlighting = \"{name}\"\n"), "t", &[]).unwrap();
        let mut scene = Scene::default();
        sc.scene.apply(&mut scene);
        assert!(!scene.lights.is_empty() && scene.lights.iter().all(|l| l.shadows), "{name}");
        assert_eq!(scene.ambient, ambient);
    }
    let e = Scenario::parse("[scene]\nlighting = \"studio\"\n", "t", &[]).unwrap_err().to_string();
    assert!(e.contains("scene.lighting") && e.contains("three"), "{e}");
    let both = "[scene]\nlighting = \"one\"\n[[scene.lights]]\nkind = \"point\"\nposition = [0, 0, 1]\n";
    assert!(Scenario::parse(both, "t", &[]).unwrap_err().to_string().contains("keep one"));
}

#[test]
fn a_textured_table_varies_where_the_checker_is_flat() {
    use stereo_servo::render::TableTexture;
    use stereo_servo::sim::world::{table_object, Table};
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let pose = looking_down(Point3::new(0.52, 0.01, 0.3));
    let mut spread = Vec::new();
    for texture in [TableTexture::Checker, TableTexture::Wood, TableTexture::Noise, TableTexture::Speckle] {
        let mut scene = Scene::default();
        scene.objects.push(table_object(&Table::default()));
        scene.table_texture = texture;
        r.render(&scene, &[(view, pose)]).unwrap();
        let img = r.gray_image(view);
        // Within one checker square (the image's central 20 × 20 px: under 1 cm at 0.3 m).
        let px: Vec<f64> = (230..250)
            .flat_map(|v| (310..330).map(move |u| (u, v)))
            .map(|(u, v)| img.get_pixel(u, v)[0] as f64)
            .collect();
        let mean = px.iter().sum::<f64>() / px.len() as f64;
        let sd = (px.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / px.len() as f64).sqrt();
        spread.push((texture, sd));
    }
    eprintln!("table texture spread within 1 cm: {spread:?}");
    assert_eq!(spread[0].1, 0.0, "the checker is flat within a square");
    assert!(spread[2].1 > 0.5 && spread[3].1 > 5.0, "{spread:?}");
}

/// The corners' largest error under a shadow falling across part of the face, with the face's
/// level read once (false) or on each scan line (true).
fn shadowed_face_error(local_levels: bool) -> Option<f64> {
    use stereo_servo::sim::world::{cube_object, face_corners};
    use stereo_servo::vision::{CornerDetector, DetectorConfig};
    let mut r = common::gpu::renderer()?;
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut scene = Scene::default();
    scene.objects.push(plain(Isometry3::translation(0.0, 0.0, -0.01), Vector3::new(2.0, 2.0, 0.02), 0.45));
    let cube =
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2));
    scene.objects.push(cube_object(cube, 0.05));
    // A plate above the face's +x, +y quarter: its shadow covers that corner of the face.
    scene.objects.push(plain(Isometry3::translation(0.03, 0.025, 0.12), Vector3::new(0.03, 0.03, 0.003), 0.3));
    // A soft shadow (ambient 0.8 of the light), so that the shadowed part of the face still
    // stands above the table and the outline keeps its four corners.
    scene.lights = vec![Light {
        kind: LightKind::Directional { toward: Vector3::new(0.2, 0.1, 1.0) },
        color: [1.0; 3],
        intensity: 0.2,
        shadows: true,
    }];
    scene.ambient = 0.8;
    let pose = looking_down(Point3::new(0.005, -0.01, 0.3));
    r.render(&scene, &[(view, pose)]).unwrap();
    let img = r.gray_image(view);
    let truth = face_corners(0.05).map(|p| cam.project(&(pose.inverse() * cube * p)).unwrap());
    let mut det = CornerDetector::new(DetectorConfig { local_levels, ..Default::default() });
    let q = det.detect(&img).unwrap_or_else(|e| panic!("local_levels = {local_levels}: {e}"));
    Some(q.corners.iter().zip(&truth).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max))
}

#[test]
fn reading_the_faces_level_locally_halves_a_half_shadowed_faces_error() {
    let (Some(once), Some(local)) = (shadowed_face_error(false), shadowed_face_error(true)) else { return };
    eprintln!("half-shadowed face: largest corner error {once:.3} px (one level), {local:.3} px (local levels)");
    common::measured("lights.shadowed_face_one_level_px", once);
    common::measured("lights.shadowed_face_local_levels_px", local);
    // Measured 8.2 px and 2.8 px: the shadowed corner falls below the coarse stage's threshold
    // and the outline's corner lands on the shadow's edge; reading the level per scan line lets
    // the sub-pixel stage pull it most of the way back (what remains is the outline's).
    assert!(once > 1.0 && local < 0.5 * once, "{once:.3} px, {local:.3} px");
}

#[test]
fn under_the_scenes_lights_a_windows_pixels_are_the_whole_images() {
    use stereo_servo::camera::PixelRect;
    use stereo_servo::render::TableTexture;
    use stereo_servo::sim::world::{cube_object, table_object, Table};
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let pair = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let cube =
        Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.025), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3));
    let mut scene = Scene::default();
    scene.objects.push(table_object(&Table::default()));
    scene.objects.push(cube_object(cube, 0.05));
    scene.objects.push(plain(Isometry3::translation(0.56, 0.05, 0.1), Vector3::new(0.03, 0.02, 0.01), 0.4));
    let sc = stereo_servo::scenario::Scenario::parse("[scene]\nlighting = \"three\"\n", "t", &[]).unwrap();
    sc.scene.apply(&mut scene);
    // (After `apply`, which sets the scenario's own texture: the checker.)
    scene.table_texture = TableTexture::Wood;
    let (mut compared, mut differ) = (0usize, 0usize);
    for k in 0..6 {
        let left = looking_down(Point3::new(0.47 + 0.01 * k as f64, -0.02, 0.3 + 0.02 * k as f64));
        let list = [(pair[0], left), (pair[1], left * Isometry3::translation(0.1, 0.0, 0.0))];
        r.render(&scene, &list).unwrap();
        let full = [r.pixels(pair[0]).to_vec(), r.pixels(pair[1]).to_vec()];
        let whole = PixelRect::full(cam.width, cam.height);
        let windows =
            [Some(PixelRect::new(200 + 10 * k, 150, 180, 160)), Some(PixelRect::new(120, 100 + 9 * k, 200, 150))];
        let s = r.submit_windows(&scene, &list, &windows).unwrap();
        r.collect(s).unwrap();
        for eye in 0..2 {
            let rect = windows[eye].unwrap();
            let expect = rect.crop_from(&full[eye], &whole);
            differ += expect.iter().zip(r.pixels(pair[eye])).filter(|(a, b)| a.abs_diff(**b) > 1).count();
            compared += expect.len();
        }
    }
    eprintln!("lit windows: {differ} of {compared} pixels differ by more than a level");
    assert_eq!(differ, 0, "{differ} of {compared} pixels");
}
