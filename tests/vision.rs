mod common;

use common::views;
use nalgebra::{Isometry3, Point2};
use stereo_servo::camera::{Intrinsics, StereoRig};
use stereo_servo::render::{sensor::PixelNoise, PixelFormat, RenderConfig};
use stereo_servo::vision::{stereo, CornerDetector, DetectionFailure, MatchFailure};

/// RMS corner error, detection count and views, and the largest corner error, over `n` random
/// views at noise σ.
fn accuracy(n: usize, sigma: f64, seed: u64) -> Option<(f64, usize, usize, f64)> {
    let mut r = common::gpu::renderer()?;
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 4)).unwrap();
    let mut rng = common::rng(seed);
    let noise = PixelNoise::new(sigma, seed).unwrap();
    let mut det = CornerDetector::default();
    let (mut sq, mut count, mut found, mut largest) = (0.0, 0, 0, 0.0f64);
    for k in 0..n {
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.2, 0.8);
        r.render(&views::scene(&cube), &[(view, pose)]).unwrap();
        let mut img = r.gray_image(view);
        noise.apply(&mut img, cam.width as usize, k as u64, 0);
        let truth = views::truth(&cam, &pose, &cube);
        match det.detect(&img) {
            Ok(q) => {
                found += 1;
                let worst = q.corners.iter().zip(&truth).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
                largest = largest.max(worst);
                for (a, b) in q.corners.iter().zip(&truth) {
                    sq += (a - b).norm_squared();
                    count += 1;
                }
            }
            Err(e) => eprintln!("view {k}: {e}"),
        }
    }
    Some(((sq / count.max(1) as f64).sqrt(), found, n, largest))
}

#[test]
fn corners_are_accurate_on_clean_rendered_images() {
    let Some((rms, found, n, _)) = accuracy(80, 0.0, 30) else {
        return;
    };
    eprintln!("clean: RMS {rms:.4} px, {found}/{n} detected");
    assert_eq!(found, n);
    assert!(rms <= 0.03, "RMS {rms:.4} px");
}

#[test]
fn corners_are_accurate_under_noise() {
    let Some((rms, found, n, _)) = accuracy(60, 10.0, 31) else {
        return;
    };
    eprintln!("σ = 10: RMS {rms:.4} px, {found}/{n} detected");
    assert_eq!(found, n);
    assert!(rms <= 0.15, "RMS {rms:.4} px");
}

#[test]
fn detection_survives_heavy_noise() {
    // The coarse outline on a box-filtered image, the mark from its square's mean level and the
    // edges' outside level over three scan lines: detection holds far into the noise.
    for (sigma, seed, rate, rms_max) in [(20.0, 32, 1.0, 0.2), (40.0, 34, 0.99, 0.35), (60.0, 35, 0.95, 0.5)] {
        let Some((rms, found, n, largest)) = accuracy(60, sigma, seed) else {
            return;
        };
        eprintln!("σ = {sigma}: RMS {rms:.4} px, largest {largest:.3} px, {found}/{n} detected");
        assert!(found as f64 >= rate * n as f64, "σ = {sigma}: {found}/{n}");
        assert!(rms <= rms_max, "σ = {sigma}: RMS {rms:.4} px");
    }
}

fn render_one(
    r: &mut stereo_servo::render::Renderer,
    view: stereo_servo::render::ViewId,
    scene: &stereo_servo::render::Scene,
    pose: nalgebra::Isometry3<f64>,
) -> image::GrayImage {
    r.render(scene, &[(view, pose)]).unwrap();
    r.gray_image(view)
}

#[test]
fn every_failure_outcome_is_produced_by_a_test_image() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let cube = views::world_from_cube(0.3);
    let mut det = CornerDetector::default();
    let above = |d: f64, aim: nalgebra::Vector3<f64>| views::camera_pose(&cube, d, 0.3, 0.5, 0.2, aim);

    // Nothing there: the camera looks at an empty table.
    let empty = views::scene(&nalgebra::Isometry3::translation(5.0, 5.0, -3.0));
    let img = render_one(&mut r, view, &empty, above(0.4, nalgebra::Vector3::zeros()));
    assert!(matches!(det.detect(&img), Err(DetectionFailure::NotFound { .. })), "{:?}", det.detect(&img));

    // Too small: 2.6 m away the face covers about 130 px².
    let img = render_one(&mut r, view, &views::scene(&cube), above(2.6, nalgebra::Vector3::zeros()));
    assert!(matches!(det.detect(&img), Err(DetectionFailure::TooSmall { .. })), "{:?}", det.detect(&img));

    // Partly out of view: aimed beside the cube until the image border cuts the face.
    let cut = (0..100)
        .map(|k| above(0.3, nalgebra::Vector3::new(0.0, 0.04 + 0.002 * k as f64, 0.0)))
        .find(|pose| {
            let inside = views::truth(&cam, pose, &cube).iter().filter(|p| cam.contains(p, 0.0)).count();
            inside == 2
        })
        .expect("a pose with two corners out of view");
    let img = render_one(&mut r, view, &views::scene(&cube), cut);
    assert_eq!(det.detect(&img).unwrap_err(), DetectionFailure::PartlyOutOfView);

    // Occluded: a dark finger across the middle of one side.
    let pose = above(0.35, nalgebra::Vector3::zeros());
    let mut scene = views::scene(&cube);
    let corner = cube * nalgebra::Point3::new(0.025, 0.0, 0.05);
    scene.objects.push(stereo_servo::render::SceneObject {
        world_from_object: nalgebra::Isometry3::translation(corner.x, corner.y, corner.z + 0.02),
        shape: stereo_servo::render::Shape::Box { size: nalgebra::Vector3::new(0.024, 0.012, 0.01) },
        rgba: [0.2, 0.2, 0.2, 1.0],
        material: stereo_servo::render::Material::Plain,
    });
    let img = render_one(&mut r, view, &scene, pose);
    assert!(matches!(det.detect(&img), Err(DetectionFailure::Occluded { .. })), "{:?}", det.detect(&img));

    // The mark hidden: a bright plate over it (the outline stays a clean quadrilateral).
    let mut scene = views::scene(&cube);
    let mark = cube * nalgebra::Point3::new(-0.0125, -0.0125, 0.026);
    scene.objects.push(stereo_servo::render::SceneObject {
        world_from_object: nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(mark.x, mark.y, mark.z),
            cube.rotation,
        ),
        shape: stereo_servo::render::Shape::Box { size: nalgebra::Vector3::new(0.012, 0.012, 0.001) },
        rgba: [0.97, 0.97, 0.97, 1.0],
        material: stereo_servo::render::Material::Plain,
    });
    r.render(&stereo_servo::render::Scene { ambient: 1.0, ..scene }, &[(view, pose)]).unwrap();
    let mut img = r.gray_image(view);
    assert_eq!(det.detect(&img).unwrap_err(), DetectionFailure::MarkNotFound);
    // Heavy noise does not conjure a mark where there is none.
    PixelNoise::new(60.0, 5).unwrap().apply(&mut img, cam.width as usize, 0, 0);
    assert_eq!(det.detect(&img).unwrap_err(), DetectionFailure::MarkNotFound);

    // Too noisy to trust: a bright marked square whose right side is ragged (±3 px from row
    // to row), so that no straight edge fits it.
    let mut ragged = image::GrayImage::from_pixel(640, 480, image::Luma([110]));
    for y in 200..260u32 {
        let end = if (y / 2) % 2 == 0 { 363 } else { 357 };
        for x in 300..end {
            let mark = (308..318).contains(&x) && (242..252).contains(&y);
            ragged.put_pixel(x, y, image::Luma([if mark { 30 } else { 220 }]));
        }
    }
    assert!(matches!(det.detect(&ragged), Err(DetectionFailure::TooNoisy { .. })), "{:?}", det.detect(&ragged));

    // Too faint: a face that stands out from its surroundings by less than the contrast floor
    // is no face (the automatic threshold finds no bright region).
    let mut low = image::GrayImage::from_pixel(640, 480, image::Luma([110]));
    for y in 200..260 {
        for x in 300..360 {
            low.put_pixel(
                x,
                y,
                image::Luma([if (310..318).contains(&x) && (245..253).contains(&y) { 100 } else { 125 }]),
            );
        }
    }
    assert!(matches!(det.detect(&low), Err(DetectionFailure::NotFound { .. })), "{:?}", det.detect(&low));
}

#[test]
fn tracking_finds_the_same_corners_and_falls_back_when_the_prediction_is_wrong() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut rng = common::rng(33);
    let mut det = CornerDetector::default();
    for _ in 0..10 {
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.25, 0.6);
        let img = render_one(&mut r, view, &views::scene(&cube), pose);
        let full = det.detect(&img).unwrap();
        let predicted = full.corners.map(|p| p + nalgebra::Vector2::new(3.0, -2.0));
        let tracked = det.track(&img, &predicted).unwrap();
        // The window's threshold is carried from the last face, not the image's own: the coarse
        // outline differs by a pixel here and there, the refined corners by rounding.
        for (a, b) in full.corners.iter().zip(&tracked.corners) {
            assert!((a - b).norm() < 0.005, "{a} {b}");
        }
        let wrong =
            [Point2::new(20.0, 20.0), Point2::new(60.0, 20.0), Point2::new(60.0, 60.0), Point2::new(20.0, 60.0)];
        let fallback = det.track(&img, &wrong).unwrap();
        assert!((fallback.corners[0] - full.corners[0]).norm() < 0.005);
    }
}

#[test]
fn matching_rejects_wrong_pairs_and_depth_is_accurate_at_half_a_metre() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let rig = StereoRig::new(cam, 0.1).unwrap();
    let (l, rv) = (
        r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap(),
        r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap(),
    );
    let mut rng = common::rng(34);
    let mut worst: f64 = 0.0;
    for _ in 0..12 {
        let cube = views::world_from_cube(common::uniform(&mut rng, -3.0, 3.0));
        let aim =
            nalgebra::Vector3::new(common::uniform(&mut rng, -0.03, 0.03), common::uniform(&mut rng, -0.03, 0.03), 0.0);
        let world_from_rig = views::camera_pose(
            &cube,
            0.5,
            common::uniform(&mut rng, 0.0, 0.5),
            1.0,
            common::uniform(&mut rng, -3.0, 3.0),
            aim,
        );
        let left_pose = world_from_rig * rig.rig_from_left();
        let right_pose = world_from_rig * rig.rig_from_right();
        r.render(&views::scene(&cube), &[(l, left_pose), (rv, right_pose)]).unwrap();
        let ql = CornerDetector::default().detect(&r.gray_image(l)).unwrap();
        let qr = CornerDetector::default().detect(&r.gray_image(rv)).unwrap();
        let matches = stereo::match_stereo(
            &rig,
            &ql.corners.map(Some),
            &qr.corners.map(Some),
            &stereo::RowTolerance::constant(1.0),
        );
        for (i, m) in matches.iter().enumerate() {
            let m = m.unwrap().unwrap();
            let truth = world_from_rig.inverse() * cube * stereo_servo::sim::world::face_corners(views::SIZE)[i];
            worst = worst.max((m.depth - truth.z).abs() / truth.z);
        }
        // A deliberately wrong pair: corner 0 on the left with corner 2 on the right.
        let wrong = stereo::match_pair(&rig, ql.corners[0], qr.corners[2], &stereo::RowTolerance::constant(1.0));
        assert!(
            matches!(wrong, Err(MatchFailure::RowMismatch { .. }) | Err(MatchFailure::NonPositiveDisparity { .. })),
            "{wrong:?}"
        );
        // Left and right swapped: negative disparity.
        let swapped = stereo::match_pair(&rig, qr.corners[1], ql.corners[1], &stereo::RowTolerance::constant(1.0));
        assert!(matches!(swapped, Err(MatchFailure::NonPositiveDisparity { .. })), "{swapped:?}");
    }
    eprintln!("worst relative depth error at 0.5 m: {:.4} %", worst * 100.0);
    assert!(worst <= 0.002, "depth error {:.3} %", worst * 100.0);
}

/// The corner extractor on the inputs the fuzzer (fuzz/fuzz_targets/corners.rs) found to fail,
/// rebuilt the way that target builds them: corners found lie inside the image, or a typed failure.
/// The `far-crossing-*` inputs (a 108 × 28 image whose outline's fitted sides cross far outside
/// it) took up to 7 s a call and exhausted memory before the fitted corners were checked ahead of
/// each refinement; they now fail at once (about 50 µs).
#[test]
fn fuzzer_findings_give_corners_inside_the_image_or_a_failure() {
    let dir = common::data("fuzz-corners");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let data = std::fs::read(entry.unwrap().path()).unwrap();
        let w = 1 + u16::from_le_bytes([data[0], data[1]]) as u32 % 320;
        let h = 1 + u16::from_le_bytes([data[2], data[3]]) as u32 % 240;
        let predicted: [Point2<f64>; 4] = std::array::from_fn(|i| {
            Point2::new(data[4 + 2 * i] as f64 * w as f64 / 255.0, data[5 + 2 * i] as f64 * h as f64 / 255.0)
        });
        let body = &data[12..];
        let pixels: Vec<u8> = (0..(w * h) as usize).map(|k| body[k % body.len()]).collect();
        let img = image::GrayImage::from_raw(w, h, pixels).unwrap();
        let mut detector = CornerDetector::new(Default::default());
        let inside = |q: &[Point2<f64>; 4]| {
            q.iter().all(|p| p.x >= -1.0 && p.y >= -1.0 && p.x <= w as f64 + 1.0 && p.y <= h as f64 + 1.0)
        };
        for q in [detector.detect(&img), detector.track(&img, &predicted)].into_iter().flatten() {
            assert!(inside(&q.corners), "{:?} outside {w}x{h}", q.corners);
        }
        n += 1;
    }
    assert!(n >= 1);
}

/// The window's threshold does not depend on how much of the window the face fills: faces
/// filling 20 to 95 % of the window, and windows cut by the image's edge, give the full image's
/// corners, and a detector that has not seen the face yet either finds the same or fails; it never
/// accepts a corner more than 1 px from the truth.
#[test]
fn windows_filled_by_the_face_give_the_full_images_corners() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let (mut checked, mut fullest, mut fresh_found) = (0, 0.0f64, 0);
    for (k, (yaw, distance, aim_x, aim_y)) in [
        (0.0, 0.14, 0.0, 0.0),
        (0.05, 0.22, 0.0, 0.0),
        (-0.03, 0.18, 0.0, 0.0),
        (0.04, 0.25, 0.07, 0.0),
        (0.0, 0.25, -0.07, 0.05),
    ]
    .into_iter()
    .enumerate()
    {
        // Head-on (the face a near-square) and, for the last two, near the image's edge (their
        // wider windows cut by it).
        let cube = views::world_from_cube(yaw);
        let pose = views::camera_pose(&cube, distance, 0.0, 0.0, 0.0, nalgebra::Vector3::new(aim_x, aim_y, 0.0));
        let img = render_one(&mut r, view, &views::scene(&cube), pose);
        let truth = views::truth(&cam, &pose, &cube);
        let mut det = CornerDetector::default();
        let full = det.detect(&img).unwrap_or_else(|e| panic!("pose {k}: {e}"));
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in &truth {
            (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
        }
        let area =
            (0..4).map(|i| truth[i].x * truth[(i + 1) % 4].y - truth[(i + 1) % 4].x * truth[i].y).sum::<f64>().abs()
                / 2.0;
        for fill in [0.2, 0.4, 0.6, 0.8, 0.9, 0.95] {
            // A window around the face's bounding box, widened evenly until the face fills `fill`
            // of it (or the image's edge cuts it).
            let (bw, bh) = (x1 - x0, y1 - y0);
            let grow = {
                // (bw + 2g)(bh + 2g) = area / fill
                let (a, b, c) = (4.0, 2.0 * (bw + bh), bw * bh - area / fill);
                ((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)).max(2.0)
            };
            let wx0 = (x0 - grow).floor().max(0.0) as u32;
            let wy0 = (y0 - grow).floor().max(0.0) as u32;
            let wx1 = ((x1 + grow).ceil() as u32).min(cam.width);
            let wy1 = ((y1 + grow).ceil() as u32).min(cam.height);
            let window = (wx0, wy0, wx1 - wx0, wy1 - wy0);
            let filled = area / ((wx1 - wx0) as f64 * (wy1 - wy0) as f64);
            fullest = fullest.max(filled);
            let tracked = det
                .detect_window(&img, window)
                .unwrap_or_else(|e| panic!("pose {k}, face filling {:.0} % of {window:?}: {e}", 100.0 * filled));
            for (a, b) in full.corners.iter().zip(&tracked.corners) {
                assert!((a - b).norm() < 0.005, "pose {k}, fill {filled:.2}: {a} against {b}");
            }
            // A fresh detector: the window's own histogram. Right corners or a failure.
            if let Ok(q) = CornerDetector::default().detect_window(&img, window) {
                for (a, t) in q.corners.iter().zip(&truth) {
                    assert!((a - t).norm() < 1.0, "pose {k}, fill {filled:.2}, fresh: {a} against the truth {t}");
                }
                fresh_found += 1;
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 30);
    // A fresh detector, with no face found before to set its threshold, finds the face in some
    // of these windows, each 20 % to 95 % face (measured: 10 of 30), and is right where it does:
    // the check above is not passed by failures alone.
    assert!(fresh_found >= 8, "a fresh detector found the face in {fresh_found} of 30 windows");
    assert!(fullest > 0.93, "the fullest window held {fullest:.2} face");
}

/// The pixel pipeline on areas of interest: two pipelines primed on the same frame, then shown
/// the next frame, one whole and one as the windows its trackers asked for (rendered alone,
/// with the whole image's noise there), find the same corners over many poses; with a tracker
/// lost (a jump too far for its window) the windows are refused, and the pipeline is unchanged.
#[test]
fn the_pipeline_finds_the_same_corners_in_its_areas_of_interest_as_in_whole_images() {
    use stereo_servo::camera::PixelRect;
    use stereo_servo::vision::{FeatureSource, ImageWindow, PixelPipeline, RowTolerance, Truth};
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let rig = StereoRig::new(cam, 0.1).unwrap();
    let pair = r.add_stereo_views(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let noise = PixelNoise::new(3.0, 9).unwrap();
    let mut rng = common::rng(35);
    let full = PixelRect::full(cam.width, cam.height);
    let truth = Truth::default();
    let (mut compared, mut refused, mut worst) = (0, 0, 0.0f64);
    for k in 0..40u64 {
        let cube = views::world_from_cube(common::uniform(&mut rng, -3.0, 3.0));
        let aim =
            nalgebra::Vector3::new(common::uniform(&mut rng, -0.05, 0.05), common::uniform(&mut rng, -0.04, 0.04), 0.0);
        let tilt = common::uniform(&mut rng, 0.0, 0.5);
        let roll = common::uniform(&mut rng, -3.0, 3.0);
        let d = common::uniform(&mut rng, 0.25, 0.6);
        let at = |step: f64| views::camera_pose(&cube, d - 0.01 * step, tilt, 1.0, roll + 0.02 * step, aim);
        let scene = views::scene(&cube);
        // Every fifth trial jumps 8 cm between the frames: the trackers' windows miss the face.
        let jump = if k % 5 == 4 { Isometry3::translation(0.08, 0.0, 0.0) } else { Isometry3::identity() };
        let poses = [at(0.0), jump * at(1.0)];
        let images = |r: &mut stereo_servo::render::Renderer, pose: Isometry3<f64>, windows: [Option<PixelRect>; 2]| {
            let list = [(pair[0], pose * rig.rig_from_left()), (pair[1], pose * rig.rig_from_right())];
            let s = r.submit_windows(&scene, &list, &windows).unwrap();
            r.collect(s).unwrap();
            [0, 1].map(|eye| {
                let mut img = r.gray_image(pair[eye]);
                let rect = r.pixels_window(pair[eye]);
                let w = img.width() as usize;
                noise.apply_window(&mut img, w, (rect.x as usize, rect.y as usize), cam.width as usize, k, eye as u32);
                (img, rect)
            })
        };
        let mut whole = PixelPipeline::new(rig, Default::default(), RowTolerance::constant(1.0));
        let mut windowed = PixelPipeline::new(rig, Default::default(), RowTolerance::constant(1.0));
        let [(l0, _), (r0, _)] = images(&mut r, poses[0], [None, None]);
        let first = whole.measure(Some(&l0), Some(&r0), &truth);
        assert_eq!(windowed.measure(Some(&l0), Some(&r0), &truth), first);
        if first.left.iter().chain(&first.right).any(|c| c.is_none()) {
            continue;
        }
        let asked = windowed.areas_of_interest();
        assert!(asked.iter().all(|a| a.is_some_and(|a| a.area() < full.area() / 4)), "{asked:?}");
        let [(l1, _), (r1, _)] = images(&mut r, poses[1], [None, None]);
        let expect = whole.measure(Some(&l1), Some(&r1), &truth);
        let [(lw, lr), (rw, rr)] = images(&mut r, poses[1], asked);
        assert_eq!((lr, rr), (asked[0].unwrap(), asked[1].unwrap()));
        match windowed.measure_windows(ImageWindow::new(&lw, lr), ImageWindow::new(&rw, rr), &truth) {
            Some(m) => {
                for (a, b) in m.left.iter().chain(&m.right).zip(expect.left.iter().chain(&expect.right)) {
                    let (a, b) = (a.unwrap(), b.unwrap());
                    worst = worst.max((a - b).norm());
                }
                assert_eq!(m.left_failure, expect.left_failure);
                compared += 1;
            }
            None => {
                assert!(k % 5 == 4, "trial {k}: the windows were refused without a jump");
                refused += 1;
                // Unchanged: the whole images give what the other pipeline found.
                assert_eq!(windowed.measure(Some(&l1), Some(&r1), &truth), expect);
            }
        }
        // The windows hold exactly the whole image's pixels (noise included).
        assert_eq!(lw.as_raw(), &lr.crop_from(l1.as_raw(), &full));
    }
    eprintln!("{compared} frames from windows (worst corner {worst:.2e} px apart), {refused} refused");
    assert!(compared >= 25 && refused >= 5, "{compared} compared, {refused} refused");
    assert!(worst <= 0.005, "corners {worst} px apart");
}
