//! Distractors on the table (`scene.clutter`): drawn from the seed, never over the cube's face at
//! its goal view (checked by rendering that view with and without them), never on its path.

mod common;

use nalgebra::Point2;
use stereo_servo::render::{PixelFormat, RenderConfig, Scene};
use stereo_servo::scenario::Scenario;
use stereo_servo::sim::plan::Plan;
use stereo_servo::sim::world::{face_corners, table_object, target_object, Table};

fn scenario(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::load("grasp-moving", &sets).unwrap()
}

#[test]
fn distractors_come_from_the_seed_and_keep_off_the_cubes_path() {
    let a = Plan::new(&scenario(&["scene.clutter={count=10}"])).unwrap();
    let b = Plan::new(&scenario(&["scene.clutter={count=10}"])).unwrap();
    let c = Plan::new(&scenario(&["scene.clutter={count=10, seed=3}"])).unwrap();
    assert_eq!(a.clutter.len(), 10);
    assert_eq!(a.clutter, b.clutter, "the same seed, the same distractors");
    assert_ne!(a.clutter, c.clutter, "scene.clutter.seed draws others");
    let sc = scenario(&[]);
    for d in &a.clutter {
        for k in 0..=120 {
            let t = k as f64 * 0.1;
            let p = d.object(t).world_from_object.translation.vector;
            let q = sc.world_from_cube(t).translation.vector;
            assert!((p.xy() - q.xy()).norm() > 0.035 + 0.02, "a distractor on the cube's path at {t} s");
        }
    }
    let e = Plan::new(&scenario(&["scene.clutter={count=200, radius_m=0.08}"])).err().unwrap().to_string();
    assert!(e.contains("scene.clutter") && e.contains("of 200"), "{e}");
}

#[test]
fn the_goal_view_of_the_face_is_never_covered() {
    let Some(mut r) = common::gpu::renderer() else { return };
    for (sets, label) in [
        (&["scene.clutter={count=12, size_m=[0.03, 0.08]}"][..], "static"),
        (&["scene.clutter={count=8, motion_m=0.06}"][..], "sliding"),
    ] {
        let sc = scenario(sets);
        let plan = Plan::new(&sc).unwrap();
        let cam = plan.true_rig.left;
        let [left, right] = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
        let mut checked = 0;
        for k in 0..12 {
            let t = k as f64;
            let cube = sc.world_from_cube(t);
            let rig = cube * plan.cube.object_from_rig_goal * plan.model_rig_from_true_rig;
            let eyes = [rig * plan.true_rig.rig_from_left(), rig * plan.true_rig.rig_from_right()];
            let mut bare = Scene::default();
            bare.objects.push(table_object(&Table::default()));
            bare.objects.push(target_object(cube, sc.cube.size_m, None));
            let mut cluttered = bare.clone();
            cluttered.objects.extend(plan.clutter.iter().map(|d| d.object(t)));
            let views = [(left, eyes[0]), (right, eyes[1])];
            r.render(&bare, &views).unwrap();
            let clean = [r.gray_image(left), r.gray_image(right)];
            r.render(&cluttered, &views).unwrap();
            let busy = [r.gray_image(left), r.gray_image(right)];
            for eye in 0..2 {
                let camera = plan.true_rig.camera(eye);
                let corners: Vec<Point2<f64>> = face_corners(sc.cube.size_m)
                    .iter()
                    .map(|p| camera.project(&(eyes[eye].inverse() * cube * p)).unwrap())
                    .collect();
                let centre = corners.iter().map(|p| p.coords).sum::<nalgebra::Vector2<f64>>() / 4.0;
                // Pixels well inside the face: the same with and without the distractors.
                for v in 0..cam.height {
                    for u in 0..cam.width {
                        let p = nalgebra::Vector2::new(u as f64, v as f64);
                        let inside = (0..4).all(|i| {
                            let (a, b) = (corners[i].coords, corners[(i + 1) % 4].coords);
                            let n = nalgebra::Vector2::new(b.y - a.y, a.x - b.x).normalize();
                            let s = if n.dot(&(centre - a)) > 0.0 { 1.0 } else { -1.0 };
                            s * n.dot(&(p - a)) > 2.0
                        });
                        if inside {
                            assert_eq!(
                                clean[eye].get_pixel(u, v),
                                busy[eye].get_pixel(u, v),
                                "{label}: t = {t} s, eye {eye}: ({u}, {v}) covered"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 10_000, "{label}: {checked} face pixels compared");
        r.release_view(left);
        r.release_view(right);
    }
}

#[test]
fn randomize_draws_each_key_from_the_seed_and_says_what_it_drew() {
    let text = "[randomize]\n\"scene.lighting\" = { choice = [\"one\", \"three\", \"dim-spot\"] }\n\
                \"scene.clutter.count\" = { integer = [0, 12] }\n\"scene.ambient\" = { uniform = [0.1, 0.4] }\n";
    let base = Scenario::parse(text, "t", &[]).unwrap();
    let draw = |seed: u64| {
        let mut s = base.clone();
        s.seed = seed;
        s.randomized().unwrap()
    };
    let (a, b) = (draw(7), draw(7));
    assert_eq!(a.drawn, b.drawn, "the same seed, the same draws");
    assert!(a.randomize.is_empty() && a.drawn.len() == 3);
    let lightings: std::collections::BTreeSet<String> = (0..40).map(|s| draw(s).scene.lighting.unwrap()).collect();
    assert_eq!(lightings.len(), 3, "every choice comes up: {lightings:?}");
    for s in 0..40 {
        let r = draw(s);
        let count = r.scene.clutter.as_ref().unwrap().count;
        let ambient = r.scene.ambient.unwrap();
        assert!(count <= 12 && (0.1..0.4).contains(&ambient), "seed {s}: {count}, {ambient}");
    }
    // A drawn value is validated as if written: a lighting that does not exist is refused.
    let bad = Scenario::parse("[randomize]\n\"scene.lighting\" = { choice = [\"studio\"] }\n", "t", &[]).unwrap();
    assert!(bad.randomized().unwrap_err().to_string().contains("scene.lighting"));
    let empty = Scenario::parse("[randomize]\n\"scene.ambient\" = { uniform = [0.5, 0.1] }\n", "t", &[]).unwrap();
    assert!(empty.randomized().unwrap_err().to_string().contains("randomize.scene.ambient"));
}

#[test]
fn a_table_image_is_drawn_on_the_table_and_a_bad_one_is_refused_with_its_key() {
    use stereo_servo::sim::run::Simulator;
    let dir = std::env::temp_dir().join(format!("stereo-servo-table-image-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Stripes 16 px wide, black and white: tiled every 0.2 m, 1.25 cm each on the table.
    let img = image::RgbaImage::from_fn(128, 128, |x, _| {
        if (x / 16) % 2 == 0 {
            image::Rgba([250, 250, 250, 255])
        } else {
            image::Rgba([10, 10, 10, 255])
        }
    });
    img.save(dir.join("stripes.png")).unwrap();
    let file = dir.join("scenario.toml");
    std::fs::write(
        &file,
        "name = \"image\"\nduration_s = 0.1\n[scene]\ntable_image = \"stripes.png\"\ntexture_scale_m = 0.2\n",
    )
    .unwrap();
    let sc = Scenario::load(file.to_str().unwrap(), &[]).unwrap();
    assert!(sc.inputs.iter().any(|p| p.ends_with("stripes.png")), "the image is an input no job overwrites");
    let Some(mut r) = common::gpu::renderer() else { return };
    let mut sim = Simulator::new(sc, Some(&mut r), false).unwrap();
    let frame = sim.frame_now(false).unwrap().unwrap();
    let left = &frame.left;
    // A row across the view: the stripes, dark and light, where the checker would give two levels
    // 20 % apart.
    let row: Vec<u8> = (0..left.width()).map(|u| left.get_pixel(u, 100)[0]).collect();
    let (lo, hi) = (row.iter().min().unwrap(), row.iter().max().unwrap());
    let changes = row.windows(2).filter(|w| (w[0] as i32 - w[1] as i32).abs() > 40).count();
    assert!(*hi as i32 - *lo as i32 > 120 && changes >= 6, "levels {lo}–{hi}, {changes} steps");
    drop(sim);
    std::fs::write(&file, "name = \"image\"\n[scene]\ntable_image = \"missing.png\"\n").unwrap();
    let e = Simulator::new(Scenario::load(file.to_str().unwrap(), &[]).unwrap(), Some(&mut r), false)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("scene.table_image") && e.contains("missing.png"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
