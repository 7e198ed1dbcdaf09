mod common;

use common::views;
use nalgebra::{Isometry3, Point3, Vector2};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::{Material, PixelFormat, RenderConfig, Scene, SceneObject, Shape};

/// Signed distance (pixels) of p from the convex polygon's boundary: negative inside.
fn signed_distance(p: Vector2<f64>, poly: &[Vector2<f64>]) -> f64 {
    let n = poly.len();
    let area: f64 = (0..n).map(|i| poly[i].x * poly[(i + 1) % n].y - poly[(i + 1) % n].x * poly[i].y).sum();
    let mut worst = f64::MIN;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let d = (b - a).normalize();
        // outward normal for the polygon's orientation
        let out = if area > 0.0 { Vector2::new(d.y, -d.x) } else { Vector2::new(-d.y, d.x) };
        worst = worst.max((p - a).dot(&out));
    }
    worst
}

fn convex_hull(mut pts: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).x * (b - o).y - (a - o).y * (b - o).x;
    let mut hull: Vec<Vector2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// With one sample per pixel, a pixel is lit exactly when its centre is inside the projected
/// silhouette. Every pixel whose centre is more than `tol` from the analytic silhouette edge must
/// agree with it: that bounds the rendered edges' offset from the analytic projection by `tol`.
#[test]
fn silhouette_edges_land_on_the_analytic_projection() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics { fx: 612.3, fy: 598.7, cx: 322.4, cy: 236.8, ..Intrinsics::default() };
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut rng = common::rng(40);
    let tol = 0.01;
    let mut checked = 0usize;
    let mut near_edge = 0usize;
    for k in 0..60 {
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.2, 0.8);
        // The cube alone, white, on black: its silhouette is the hull of its projected vertices.
        let mut scene = Scene { background: [0.0; 3], ambient: 1.0, ..Scene::default() };
        scene.objects.push(SceneObject {
            world_from_object: cube,
            shape: Shape::Box { size: nalgebra::Vector3::repeat(views::SIZE) },
            rgba: [1.0; 4],
            material: Material::Plain,
        });
        r.render(&scene, &[(view, pose)]).unwrap();
        let px = r.pixels(view);
        let h = views::SIZE / 2.0;
        let mut corners = Vec::new();
        for sx in [-h, h] {
            for sy in [-h, h] {
                for sz in [-h, h] {
                    let p = cam.project(&(pose.inverse() * cube * Point3::new(sx, sy, sz))).unwrap();
                    corners.push(p.coords);
                }
            }
        }
        let hull = convex_hull(corners);
        let (x0, x1) = (
            hull.iter().map(|p| p.x).fold(f64::MAX, f64::min) - 3.0,
            hull.iter().map(|p| p.x).fold(f64::MIN, f64::max) + 3.0,
        );
        let (y0, y1) = (
            hull.iter().map(|p| p.y).fold(f64::MAX, f64::min) - 3.0,
            hull.iter().map(|p| p.y).fold(f64::MIN, f64::max) + 3.0,
        );
        for y in (y0.floor() as i32).max(0)..=(y1.ceil() as i32).min(cam.height as i32 - 1) {
            for x in (x0.floor() as i32).max(0)..=(x1.ceil() as i32).min(cam.width as i32 - 1) {
                let d = signed_distance(Vector2::new(x as f64, y as f64), &hull);
                let lit = px[(y as u32 * cam.width + x as u32) as usize] > 127;
                if d.abs() > tol {
                    assert_eq!(
                        lit,
                        d < 0.0,
                        "view {k}: pixel ({x}, {y}) at {d:.4} px from the edge is {}",
                        if lit { "lit" } else { "dark" }
                    );
                    checked += 1;
                } else {
                    near_edge += 1;
                }
            }
        }
    }
    assert!(checked > 10_000, "checked {checked} pixels");
    // The band left unchecked is thin: a few pixel centres in a thousand lie within tol of an edge.
    assert!(
        near_edge * 200 < checked,
        "{near_edge} of {checked} pixels within {tol} px of an edge: the band hides too much"
    );
}

fn arm_scene() -> (Scene, Isometry3<f64>) {
    let prbt = stereo_servo::robot::urdf::prbt();
    let cube = views::world_from_cube(0.4);
    // The rig 0.3 m above the cube, looking down at it, reached by inverse kinematics.
    let eye = cube * Point3::new(0.06, 0.04, 0.32);
    let world_from_rig = stereo_servo::sim::world::look_at(&eye, &(cube * Point3::origin()), &nalgebra::Vector3::x());
    let q = prbt.inverse_kinematics("rig", &world_from_rig, &[0.0, 0.3, -1.6, 0.0, -1.24, 0.0]).unwrap();
    let mut s = views::scene(&cube);
    stereo_servo::sim::world::push_arm(&mut s, &prbt, &q, &Isometry3::identity());
    (s, world_from_rig)
}

/// The external overview camera used by the references, looking at the arm with z up.
fn overview() -> Isometry3<f64> {
    stereo_servo::sim::world::look_at(
        &Point3::new(1.2, -1.1, 0.9),
        &Point3::new(0.25, 0.0, 0.3),
        &nalgebra::Vector3::z(),
    )
}

#[test]
fn rendering_the_same_scene_twice_gives_identical_bytes() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let l = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let e = r.add_view(RenderConfig::new(cam, PixelFormat::Rgba, 1)).unwrap();
    let (scene, rig) = arm_scene();
    r.render(&scene, &[(l, rig), (e, overview())]).unwrap();
    let (a, b) = (r.pixels(l).to_vec(), r.pixels(e).to_vec());
    // Something else in between, then the same scene again.
    r.render(&views::scene(&views::world_from_cube(1.0)), &[(l, overview()), (e, rig)]).unwrap();
    r.render(&scene, &[(l, rig), (e, overview())]).unwrap();
    assert!(a == r.pixels(l), "gray view differs between two renders");
    assert!(b == r.pixels(e), "RGBA view differs between two renders");
}

#[test]
fn pipelined_submissions_return_each_frame_intact() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let v = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let poses: Vec<Isometry3<f64>> = (0..4)
        .map(|k| {
            views::camera_pose(
                &views::world_from_cube(0.0),
                0.3 + 0.1 * k as f64,
                0.3,
                0.0,
                0.0,
                nalgebra::Vector3::zeros(),
            )
        })
        .collect();
    let scene = views::scene(&views::world_from_cube(0.0));
    let mut one_by_one = Vec::new();
    for p in &poses {
        r.render(&scene, &[(v, *p)]).unwrap();
        one_by_one.push(r.pixels(v).to_vec());
    }
    // Frame k+1 submitted before frame k is read.
    let mut pending = r.submit(&scene, &[(v, poses[0])]);
    for k in 0..poses.len() {
        let next = (k + 1 < poses.len()).then(|| r.submit(&scene, &[(v, poses[k + 1])]));
        r.collect(pending).unwrap();
        assert!(r.pixels(v) == one_by_one[k].as_slice(), "frame {k}");
        match next {
            Some(n) => pending = n,
            None => break,
        }
    }
}

#[test]
fn analytic_and_rasterized_targets_agree_away_from_edges() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let a = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let b =
        r.add_view(RenderConfig { analytic_target: false, ..RenderConfig::new(cam, PixelFormat::Gray, 1) }).unwrap();
    let cube = views::world_from_cube(0.7);
    let pose = views::camera_pose(&cube, 0.3, 0.6, 0.8, 0.3, nalgebra::Vector3::zeros());
    r.render(&views::scene(&cube), &[(a, pose), (b, pose)]).unwrap();
    let (pa, pb) = (r.pixels(a), r.pixels(b));
    let same = pa.iter().zip(pb).filter(|(x, y)| (**x as i32 - **y as i32).abs() <= 1).count();
    let differ = pa.len() - same;
    // Only edge pixels may differ: at most two per pixel of projected edge length (the cube's
    // twelve edges and the mark's four, all counted, visible or not).
    let h = views::SIZE / 2.0;
    let project = |x: f64, y: f64, z: f64| cam.project(&(pose.inverse() * cube * Point3::new(x, y, z))).unwrap().coords;
    let mut length = 0.0;
    for (a, b) in [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)] {
        let v = |i: usize| {
            project(if i & 1 == 0 { -h } else { h }, if i & 2 == 0 { -h } else { h }, if i & 4 == 0 { -h } else { h })
        };
        length += (v(a) - v(b)).norm();
    }
    let (c, m) = (-0.25 * views::SIZE, 0.08 * views::SIZE);
    let mark = [(c - m, c - m), (c + m, c - m), (c + m, c + m), (c - m, c + m)].map(|(x, y)| project(x, y, h));
    length += (0..4).map(|k| (mark[k] - mark[(k + 1) % 4]).norm()).sum::<f64>();
    assert!((differ as f64) < 2.0 * length, "{differ} pixels differ, edges {length:.0} px long");
    assert!(pa.iter().zip(pb).any(|(x, y)| x != y), "the analytic path does anti-alias");
}

/// Two target cubes, one partly hiding the other: the analytic path must draw the nearer one in
/// front whatever their order in the scene, and agree with ordinary rasterization away from
/// edges.
#[test]
fn overlapping_targets_hide_each_other_by_depth_in_any_order() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let a = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let b =
        r.add_view(RenderConfig { analytic_target: false, ..RenderConfig::new(cam, PixelFormat::Gray, 1) }).unwrap();
    let near = views::world_from_cube(0.4);
    let far = Isometry3::translation(0.07, 0.03, 0.0) * views::world_from_cube(-0.2);
    // Looking from the near cube's side over it at the far one.
    let pose =
        views::camera_pose(&near, 0.25, 0.9, std::f64::consts::PI + 0.4, 0.0, nalgebra::Vector3::new(0.04, 0.015, 0.0));
    let mut images = Vec::new();
    for order in [[near, far], [far, near]] {
        let mut scene = views::scene(&order[0]);
        scene.objects.push(stereo_servo::sim::world::cube_object(order[1], views::SIZE));
        r.render(&scene, &[(a, pose), (b, pose)]).unwrap();
        let (pa, pb) = (r.pixels(a), r.pixels(b));
        let differ = pa.iter().zip(pb).filter(|(x, y)| (**x as i32 - **y as i32).abs() > 1).count();
        // Both cubes' projected edges (12 each, seen or not) bound the pixels that may differ.
        let h = views::SIZE / 2.0;
        let mut length = 0.0;
        let mut hulls = Vec::new();
        for cube in [near, far] {
            let v = |i: usize| {
                let p = Point3::new(
                    if i & 1 == 0 { -h } else { h },
                    if i & 2 == 0 { -h } else { h },
                    if i & 4 == 0 { -h } else { h },
                );
                cam.project(&(pose.inverse() * cube * p)).unwrap().coords
            };
            for (i, j) in
                [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
            {
                length += (v(i) - v(j)).norm();
            }
            hulls.push(convex_hull((0..8).map(v).collect()));
        }
        // The view is one of occlusion: a vertex of the far cube lies well inside the near one's outline.
        assert!(hulls[1].iter().any(|p| signed_distance(*p, &hulls[0]) < -5.0), "the cubes do not overlap in view");
        assert!((differ as f64) < 2.0 * length, "{differ} pixels differ, edges {length:.0} px long");
        images.push(pa.to_vec());
    }
    assert_eq!(images[0], images[1], "the scene order changed the image");
}

/// The table drawn the fast way (the view cleared to its light squares, the dark ones in sight
/// drawn without depth writes) gives the image of the general way (every square, depth written:
/// forced here by a second table far out of sight), but for pixels whose centre lies on a
/// square's edge; and a cube sunk into the table is hidden below its top either way.
#[test]
fn the_table_drawn_fast_matches_the_table_drawn_in_full() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let table = stereo_servo::sim::world::table_object(&stereo_servo::sim::world::Table::default());
    let far_table = SceneObject { world_from_object: Isometry3::translation(30.0, 0.0, -0.02), ..table };
    for sink in [0.0, 0.02] {
        let cube = Isometry3::translation(0.0, 0.0, -sink) * views::world_from_cube(0.5);
        let pose = views::camera_pose(&cube, 0.3, 0.5, 0.7, 0.2, nalgebra::Vector3::zeros());
        let fast = views::scene(&cube);
        let mut full = fast.clone();
        full.objects.push(far_table.clone());
        r.render(&fast, &[(view, pose)]).unwrap();
        let a = r.pixels(view).to_vec();
        r.render(&full, &[(view, pose)]).unwrap();
        let b = r.pixels(view).to_vec();
        // The cube's outline: where it stands on the table, the fast way anti-aliases its
        // bottom edges (the general way's table depth hides the coverage shader's pixels just
        // outside them); elsewhere the two must agree.
        let h = views::SIZE / 2.0;
        let outline = convex_hull(
            (0..8)
                .map(|i| {
                    let c = |bit: usize| if i & bit == 0 { -h } else { h };
                    cam.project(&(pose.inverse() * cube * Point3::new(c(1), c(2), c(4)))).unwrap().coords
                })
                .collect(),
        );
        let differ: Vec<(u32, u32)> = a
            .iter()
            .zip(&b)
            .enumerate()
            .filter(|(_, (x, y))| x != y)
            .map(|(i, _)| (i as u32 % cam.width, i as u32 / cam.width))
            .filter(|&(x, y)| signed_distance(Vector2::new(x as f64, y as f64), &outline).abs() > 2.0)
            .collect();
        // A 640 × 480 view of 5 cm squares from 0.3 m: some 4000 pixels of square edges, of
        // which only those with a centre within rounding of the edge may differ.
        assert!(
            differ.len() < 40,
            "sunk {sink}: {} pixels differ: {:?}",
            differ.len(),
            &differ[..differ.len().min(10)]
        );
        if sink > 0.0 {
            // Pixels just above the table's top on the sunk cube's sides are the table's, not
            // the cube's: compare with the cube drawn as ordinary (depth-tested) geometry.
            let raster = r
                .add_view(RenderConfig { analytic_target: false, ..RenderConfig::new(cam, PixelFormat::Gray, 1) })
                .unwrap();
            r.render(&fast, &[(raster, pose)]).unwrap();
            let c = r.pixels(raster);
            let far_apart = a.iter().zip(c).filter(|(x, y)| (**x as i32 - **y as i32).abs() > 1).count();
            assert!(far_apart < 1500, "{far_apart} pixels differ from the rasterized cube");
        }
    }
}

/// A plain box sunk into the table shows only what is above the table's top: its image equals
/// that of the box cut off at the top (but for pixels on the line where it meets the table).
#[test]
fn geometry_below_the_table_top_is_hidden() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let (side, sunk) = (0.06, 0.025);
    let block = |height: f64, z: f64| SceneObject {
        world_from_object: Isometry3::new(nalgebra::Vector3::new(0.45, 0.0, z), nalgebra::Vector3::z() * 0.3),
        shape: Shape::Box { size: nalgebra::Vector3::new(side, side, height) },
        rgba: [0.9, 0.3, 0.2, 1.0],
        material: Material::Plain,
    };
    let cube = views::world_from_cube(0.5);
    let pose = views::camera_pose(&cube, 0.3, 0.6, 0.7, 0.2, nalgebra::Vector3::zeros());
    let mut images = Vec::new();
    for b in [block(side, side / 2.0 - sunk), block(side - sunk, (side - sunk) / 2.0)] {
        let mut scene = views::scene(&Isometry3::translation(5.0, 0.0, 0.025));
        scene.objects.push(b);
        r.render(&scene, &[(view, pose)]).unwrap();
        images.push(r.pixels(view).to_vec());
    }
    let differ = images[0].iter().zip(&images[1]).filter(|(a, b)| (**a as i32 - **b as i32).abs() > 1).count();
    // The block's footprint on the table is some 4 × 110 px of outline in this view.
    assert!(differ < 200, "{differ} pixels differ");
}

/// A stereo pair sharing one target (one pass, side by side) renders what two separate views
/// render, but for pixel centres within rounding of a triangle's edge: with the table filling
/// both views, and with one eye seeing past its edge (the pair then cannot clear to the table's
/// colour and draws it in full).
#[test]
fn stereo_views_in_one_target_match_separate_views() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let config = RenderConfig::new(cam, PixelFormat::Gray, 1);
    let pair = r.add_stereo_views(config).unwrap();
    let single = [r.add_view(config).unwrap(), r.add_view(config).unwrap()];
    let cube = views::world_from_cube(0.3);
    let scene = views::scene(&cube);
    // Near the table's edge (y = 0.6 m) the right eye, 10 cm further along +y, sees past it.
    let edge = Isometry3::translation(0.0, 0.4, 0.0) * cube;
    for (k, (world_from_cube, tilt)) in [(cube, 0.4), (edge, 0.01)].into_iter().enumerate() {
        let left = views::camera_pose(&world_from_cube, 0.3, tilt, 0.0, 0.0, nalgebra::Vector3::zeros());
        let right = left * Isometry3::translation(0.1, 0.0, 0.0);
        let scene = if k == 0 { scene.clone() } else { views::scene(&world_from_cube) };
        r.render(&scene, &[(pair[0], left), (pair[1], right)]).unwrap();
        let a = [r.pixels(pair[0]).to_vec(), r.pixels(pair[1]).to_vec()];
        r.render(&scene, &[(single[0], left), (single[1], right)]).unwrap();
        for eye in 0..2 {
            // The right eye's triangles land 640 px further right; the vertex shaders put them on
            // the same subpixel grid point (shaders/grid.wgsl), so no edge moves: on lavapipe
            // none differ; a colour interpolated across a triangle may differ in the last bit.
            let differ = a[eye].iter().zip(r.pixels(single[eye])).filter(|(x, y)| x != y).count();
            assert!(differ <= 20, "case {k}, eye {eye}: {differ} pixels differ");
        }
        assert!(a[0] != a[1], "the eyes see differently");
        // The background's grays: only the second case's right eye sees past the table.
        let background = |img: &[u8]| img.iter().filter(|&&v| (30..=36).contains(&v)).count();
        if k == 1 {
            assert!(background(&a[1]) > 20 * background(&a[0]).max(100), "{} {}", background(&a[0]), background(&a[1]));
        }
    }
}

// ---- image regression against per-backend references --------------------------------------

fn reference_dir(backend: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/references").join(backend)
}

/// Where `actual` departs from `reference` by the rule for references written on another
/// adapter of the same backend: every pixel more than `EDGE_TOLERANCE` gray levels off must lie
/// within one pixel of an edge of the reference (a pixel whose 3 × 3 neighbourhood there spans
/// more than `EDGE_CONTRAST` levels), where rasterizers may place a sample on the other side. An
/// object missing, added or moved by a pixel shows as pixels off inside flat regions: a problem.
/// None when the images agree by this rule.
const EDGE_TOLERANCE: u8 = 3;
const EDGE_CONTRAST: u8 = 8;
fn edge_band_problem(reference: &image::GrayImage, actual: &image::GrayImage) -> Option<String> {
    let (w, h) = reference.dimensions();
    let at = |x: i64, y: i64| reference.get_pixel(x.clamp(0, w as i64 - 1) as u32, y.clamp(0, h as i64 - 1) as u32)[0];
    let edge = |x: i64, y: i64| {
        let (mut lo, mut hi) = (255u8, 0u8);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let v = at(x + dx, y + dy);
                (lo, hi) = (lo.min(v), hi.max(v));
            }
        }
        hi - lo > EDGE_CONTRAST
    };
    let mut outside = Vec::new();
    for (x, y, p) in actual.enumerate_pixels() {
        let d = p[0].abs_diff(reference.get_pixel(x, y)[0]);
        if d <= EDGE_TOLERANCE {
            continue;
        }
        let near_edge = (-1..=1).any(|dy| (-1..=1).any(|dx| edge(x as i64 + dx, y as i64 + dy)));
        if !near_edge {
            outside.push((x, y, d));
        }
    }
    (!outside.is_empty()).then(|| {
        format!(
            "{} pixels off by more than {EDGE_TOLERANCE} gray levels away from any edge, e.g. {:?}",
            outside.len(),
            &outside[..outside.len().min(5)]
        )
    })
}

/// Compares with `tests/references/<backend>/<name>.png`, written on the adapter named in
/// `tests/references/<backend>/adapter.txt`: on that adapter the images must be equal byte for
/// byte (lavapipe renders the same bytes on every run); on another adapter of the backend, by
/// the edge-band rule of [`edge_band_problem`], and the test says so among the skipped checks.
/// On failure writes `<name>-actual.png` and `<name>-difference.png` beside the reference.
/// STEREO_SERVO_UPDATE_REFERENCES=1 (`bash tests/update-references.sh render`) rewrites the
/// references and the adapter file instead; a missing reference is a failure, never written
/// silently.
fn check_reference(name: &str, backend: &str, adapter: &str, actual: &image::GrayImage) {
    let dir = reference_dir(backend);
    let path = dir.join(format!("{name}.png"));
    let adapter_file = dir.join("adapter.txt");
    if std::env::var("STEREO_SERVO_UPDATE_REFERENCES").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(&dir).unwrap();
        actual.save(&path).unwrap();
        std::fs::write(&adapter_file, format!("{adapter}\n")).unwrap();
        eprintln!("updated {}", path.display());
        return;
    }
    let reference = match image::open(&path) {
        Ok(i) => i.to_luma8(),
        Err(e) => panic!(
            "no reference image {} ({e}) for backend {backend}: review the output, then create it with \
             bash tests/update-references.sh render",
            path.display()
        ),
    };
    assert_eq!(reference.dimensions(), actual.dimensions());
    let written_on = std::fs::read_to_string(&adapter_file).unwrap_or_default();
    let exact = written_on.trim() == adapter;
    let problem = if exact {
        let differ = reference.as_raw().iter().zip(actual.as_raw()).filter(|(a, b)| a != b).count();
        (differ > 0).then(|| format!("{differ} pixels differ (the references were written on this adapter)"))
    } else {
        common::skipped(
            &format!("render::{name}"),
            &format!(
                "compared by the edge-band rule, not byte for byte: the references were written on '{}', this is '{adapter}'",
                written_on.trim()
            ),
        );
        edge_band_problem(&reference, actual)
    };
    if let Some(problem) = problem {
        let diffs: Vec<u8> = reference.as_raw().iter().zip(actual.as_raw()).map(|(a, b)| a.abs_diff(*b)).collect();
        let difference = image::GrayImage::from_raw(actual.width(), actual.height(), diffs).unwrap();
        actual.save(dir.join(format!("{name}-actual.png"))).unwrap();
        difference.save(dir.join(format!("{name}-difference.png"))).unwrap();
        panic!("{name} ({backend}) differs from its reference: {problem}; see {}", dir.display());
    }
}

/// The edge-band rule catches an object that is missing: the arm's views rendered again
/// without the cube, and without one link of the arm, each fail against the whole scene;
/// the same scene rendered again passes.
#[test]
fn the_reference_rule_catches_a_missing_object() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let e = r.add_view(RenderConfig::new(cam, PixelFormat::Rgba, 4)).unwrap();
    let (scene, _) = arm_scene();
    let mut render = |scene: &Scene| {
        r.render(scene, &[(e, overview())]).unwrap();
        image::DynamicImage::ImageRgba8(r.rgba_image(e)).to_luma8()
    };
    let whole = render(&scene);
    assert_eq!(edge_band_problem(&whole, &render(&scene)), None);
    // The cube (object 1) and a link of the arm (pushed after the table and the cube).
    for (what, index) in [("the cube", 1), ("a link of the arm", scene.objects.len() / 2)] {
        let mut less = scene.clone();
        less.objects.remove(index);
        let problem = edge_band_problem(&whole, &render(&less));
        assert!(problem.is_some(), "{what} removed: the rule passed the image");
    }
}

#[test]
fn views_match_their_reference_images() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let backend = format!("{:?}", r.gpu().info.backend).to_lowercase();
    let cam = Intrinsics::default();
    let rig = stereo_servo::camera::StereoRig::new(cam, 0.1).unwrap();
    let (l, rr) = (
        r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap(),
        r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap(),
    );
    let e = r.add_view(RenderConfig::new(cam, PixelFormat::Rgba, 4)).unwrap();
    let (scene, world_from_rig) = arm_scene();
    r.render(
        &scene,
        &[(l, world_from_rig * rig.rig_from_left()), (rr, world_from_rig * rig.rig_from_right()), (e, overview())],
    )
    .unwrap();
    let adapter = r.adapter();
    check_reference("arm-left", &backend, &adapter, &r.gray_image(l));
    check_reference("arm-right", &backend, &adapter, &r.gray_image(rr));
    check_reference("arm-overview", &backend, &adapter, &image::DynamicImage::ImageRgba8(r.rgba_image(e)).to_luma8());
}

// ---- areas of interest --------------------------------------------------------------------

/// A window of a view renders the pixels the whole image has there: the same camera and
/// projection, the viewport placed so that the window lands in a small target, every vertex on
/// the same subpixel grid point of the image (shaders/grid.wgsl). What may differ is a colour
/// interpolated across a triangle (a lit cylinder of the arm), by one gray level where it
/// rounds at the last bit: measured on lavapipe, 1 pixel of 7.2 million.
#[test]
fn windows_render_the_pixels_of_the_whole_image() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let mut rng = common::rng(17);
    let (mut compared, mut differ, mut worst) = (0usize, 0usize, 0usize);
    // The windows hold the table's squares, the cube's faces and the arm, not one flat gray.
    let mut levels = std::collections::BTreeSet::new();
    for samples in [1, 4] {
        let pair = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, samples)).unwrap();
        for trial in 0..24 {
            let (cube, left) = views::random_view(&mut rng, &cam, 0.2, 0.6);
            let right = left * Isometry3::translation(0.1, 0.0, 0.0);
            let (mut scene, _) = arm_scene();
            // The arm's links and the table around this view's cube.
            scene.objects[1] = stereo_servo::sim::world::cube_object(cube, views::SIZE);
            let list = [(pair[0], left), (pair[1], right)];
            r.render(&scene, &list).unwrap();
            let full = [r.pixels(pair[0]).to_vec(), r.pixels(pair[1]).to_vec()];
            let full_rect = stereo_servo::camera::PixelRect::full(cam.width, cam.height);
            let window = |rng: &mut rand_chacha::ChaCha8Rng| {
                let w = common::uniform(rng, 9.0, 400.0) as u32;
                let h = common::uniform(rng, 9.0, 300.0) as u32;
                let x = common::uniform(rng, 0.0, (cam.width - w) as f64) as u32;
                let y = common::uniform(rng, 0.0, (cam.height - h) as f64) as u32;
                stereo_servo::camera::PixelRect::new(x, y, w, h)
            };
            // One eye windowed and the other whole, or both windowed.
            let windows = match trial % 3 {
                0 => [Some(window(&mut rng)), None],
                _ => [Some(window(&mut rng)), Some(window(&mut rng))],
            };
            let s = r.submit_windows(&scene, &list, &windows).unwrap();
            r.collect(s).unwrap();
            for eye in 0..2 {
                let rect = windows[eye].unwrap_or(full_rect);
                assert_eq!(r.pixels_window(pair[eye]), rect);
                let expect = rect.crop_from(&full[eye], &full_rect);
                let n = expect.iter().zip(r.pixels(pair[eye])).filter(|(a, b)| a != b).count();
                for (i, (a, b)) in expect.iter().zip(r.pixels(pair[eye])).enumerate().filter(|(_, (a, b))| a != b) {
                    let (x, y) = (rect.x + i as u32 % rect.width, rect.y + i as u32 / rect.width);
                    assert!(
                        a.abs_diff(*b) <= 1,
                        "{samples} spp, trial {trial}, eye {eye}, pixel ({x}, {y}): {a} vs {b}"
                    );
                }
                compared += expect.len();
                levels.extend(expect.iter().copied());
                differ += n;
                worst = worst.max(n);
                assert!(n <= 20, "{samples} spp, trial {trial}, eye {eye}, window {rect:?}: {n} pixels differ");
            }
        }
    }
    eprintln!("{differ} of {compared} pixels differ, at most {worst} in one window");
    common::measured("render.windows_pixels_compared", compared as f64);
    common::measured("render.windows_pixels_differ", differ as f64);
    assert!(compared > 1_000_000 && levels.len() > 30, "{compared} pixels, {} gray levels", levels.len());
    assert!(differ as f64 <= 1e-5 * compared as f64, "{differ} of {compared} pixels differ");
}

#[test]
fn a_window_outside_the_image_is_refused() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let v = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let (scene, rig) = arm_scene();
    for bad in
        [stereo_servo::camera::PixelRect::new(600, 0, 100, 10), stereo_servo::camera::PixelRect::new(0, 0, 0, 10)]
    {
        let e = r.submit_windows(&scene, &[(v, rig)], &[Some(bad)]).unwrap_err().to_string();
        assert!(e.contains("not inside the 640x480 image"), "{e}");
    }
    assert!(r.submit_windows(&scene, &[(v, rig)], &[]).is_err());
}

/// Batching: frames of several simulations recorded while batching and handed to the GPU in
/// one submission come back as each renders alone, whatever their scenes (another table, the
/// arm or not), windows, or a view drawn twice in one batch (the batch so far goes first).
#[test]
fn a_batch_renders_each_frame_as_it_renders_alone() {
    use stereo_servo::camera::PixelRect;
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let config = RenderConfig::new(cam, PixelFormat::Gray, 1);
    let pairs: Vec<[stereo_servo::render::ViewId; 2]> = (0..3).map(|_| r.add_stereo_views(config).unwrap()).collect();
    let (arm, rig) = arm_scene();
    let mut other_table = views::scene(&views::world_from_cube(1.1));
    other_table.objects[0] = stereo_servo::sim::world::table_object(&stereo_servo::sim::world::Table {
        centre: nalgebra::Vector3::new(0.4, 0.1, -0.03),
        size: nalgebra::Vector3::new(0.9, 0.8, 0.06),
    });
    let plain = views::scene(&views::world_from_cube(-0.7));
    let near = |k: f64| rig * Isometry3::translation(0.01 * k, -0.02 * k, 0.03 * k);
    let window = Some(PixelRect::new(200, 120, 220, 210));
    // (pair, scene, pose, windows)
    let frames = [
        (0, &arm, near(0.0), [None, None]),
        (1, &other_table, near(1.0), [window, None]),
        (2, &plain, near(2.0), [window, window]),
        (0, &plain, near(3.0), [None, window]),
    ];
    let list = |f: &(usize, &Scene, Isometry3<f64>, [Option<PixelRect>; 2])| {
        [(pairs[f.0][0], f.2), (pairs[f.0][1], f.2 * Isometry3::translation(0.1, 0.0, 0.0))]
    };
    let mut alone = Vec::new();
    for f in &frames {
        let s = r.submit_windows(f.1, &list(f), &f.3).unwrap();
        r.collect(s).unwrap();
        alone.push([r.pixels(pairs[f.0][0]).to_vec(), r.pixels(pairs[f.0][1]).to_vec()]);
    }
    r.set_batching(true);
    let submissions: Vec<_> = frames.iter().map(|f| r.submit_windows(f.1, &list(f), &f.3).unwrap()).collect();
    r.flush();
    // (Frame 3 draws pair 0 again: frame 0 went to the GPU before it was recorded.)
    for (k, s) in submissions.into_iter().enumerate() {
        r.collect(s).unwrap();
        for eye in 0..2 {
            assert!(r.pixels(pairs[frames[k].0][eye]) == alone[k][eye], "frame {k}, eye {eye} differs in the batch");
        }
    }
    r.set_batching(false);
    assert!(alone[1][0] != alone[2][0] && alone[0][0] != alone[3][0]);
}
