//! AprilTag targets: the rendered tag read back by the built-in detector, its corners against
//! their exact projections, its id and its turn; the scenario key and what a run records.

mod common;

use common::views;
use nalgebra::{Isometry3, Point2};
use stereo_servo::camera::Intrinsics;
use stereo_servo::render::sensor::PixelNoise;
use stereo_servo::render::{PixelFormat, RenderConfig, Scene};
use stereo_servo::sim::world::{square_corners, table_object, target_object, Table};
use stereo_servo::vision::tags::{tag36h11, Tag};
use stereo_servo::vision::{CornerDetector, DetectionFailure};

const FRACTION: f64 = 0.8;

fn tag(id: u32) -> Tag {
    Tag { id, code: tag36h11().code(id).unwrap(), fraction: FRACTION }
}

fn scene(world_from_cube: &Isometry3<f64>, tag: Tag) -> Scene {
    let mut s = Scene::default();
    s.objects.push(table_object(&Table::default()));
    s.objects.push(target_object(*world_from_cube, views::SIZE, Some(tag)));
    s
}

fn truth(cam: &Intrinsics, world_from_camera: &Isometry3<f64>, world_from_cube: &Isometry3<f64>) -> [Point2<f64>; 4] {
    square_corners(views::SIZE, FRACTION)
        .map(|c| cam.project(&(world_from_camera.inverse() * world_from_cube * c)).unwrap())
}

/// RMS and largest corner error, and detections, over `n` random views at noise σ.
fn accuracy(n: usize, sigma: f64, seed: u64) -> Option<(f64, f64, usize)> {
    let mut r = common::gpu::renderer()?;
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let mut rng = common::rng(seed);
    let noise = PixelNoise::new(sigma, seed).unwrap();
    let (mut sq, mut count, mut found, mut largest) = (0.0, 0, 0, 0.0f64);
    for k in 0..n {
        let id = (k * 37 % 587) as u32;
        let mut det = CornerDetector::default().with_tag(Some(tag(id)));
        let (cube, pose) = views::random_view(&mut rng, &cam, 0.2, 0.55);
        r.render(&scene(&cube, tag(id)), &[(view, pose)]).unwrap();
        let mut img = r.gray_image(view);
        noise.apply(&mut img, cam.width as usize, k as u64, 0);
        let want = truth(&cam, &pose, &cube);
        match det.detect(&img) {
            Ok(q) => {
                found += 1;
                for (a, b) in q.corners.iter().zip(&want) {
                    sq += (a - b).norm_squared();
                    largest = largest.max((a - b).norm());
                    count += 1;
                }
            }
            Err(e) => eprintln!("view {k} (tag {id}): {e}"),
        }
    }
    Some(((sq / count.max(1) as f64).sqrt(), largest, found))
}

#[test]
fn the_tags_corners_are_found_numbered_and_accurate_in_random_views() {
    // Each view a different id, the cube at any yaw: the corners numbered by the code alone.
    let Some((rms, largest, found)) = accuracy(40, 0.0, 71) else { return };
    eprintln!("tags, clean: RMS {rms:.4} px, largest {largest:.4} px, {found}/40 found");
    common::measured("tags.clean_rms_px", rms);
    common::measured("tags.clean_largest_px", largest);
    common::measured("tags.clean_found", found as f64);
    assert_eq!(found, 40);
    assert!(rms <= 0.03 && largest <= 0.1, "RMS {rms:.4} px, largest {largest:.4} px");
}

#[test]
fn the_tag_is_read_under_noise() {
    let Some((rms, _, found)) = accuracy(30, 8.0, 72) else { return };
    eprintln!("tags, σ = 8: RMS {rms:.4} px, {found}/30 found");
    common::measured("tags.noisy_rms_px", rms);
    common::measured("tags.noisy_found", found as f64);
    assert!(found >= 29, "{found}/30");
    assert!(rms <= 0.15, "RMS {rms:.4} px");
}

#[test]
fn another_tag_or_the_mark_is_not_taken_for_the_tag() {
    let Some(mut r) = common::gpu::renderer() else { return };
    let cam = Intrinsics::default();
    let view = r.add_view(RenderConfig::new(cam, PixelFormat::Gray, 1)).unwrap();
    let cube = views::world_from_cube(0.4);
    let pose = views::camera_pose(&cube, 0.35, 0.3, 0.5, 0.2, nalgebra::Vector3::zeros());
    r.render(&scene(&cube, tag(5)), &[(view, pose)]).unwrap();
    let img = r.gray_image(view);
    let mut det = CornerDetector::default().with_tag(Some(tag(6)));
    assert_eq!(det.detect(&img).unwrap_err(), DetectionFailure::WrongTag { found: 5, expected: 6 });
    // The marked cube is no tag, and the tag is no mark.
    r.render(&views::scene(&cube), &[(view, pose)]).unwrap();
    let marked = r.gray_image(view);
    assert!(det.detect(&marked).is_err());
    let mut mark = CornerDetector::default();
    assert!(mark.detect(&img).is_err());
}

#[test]
fn a_tagged_scenario_records_the_tags_corners_and_refuses_what_it_cannot_draw() {
    use stereo_servo::scenario::Scenario;
    let text = |tag: &str| format!("[cube]\ntag = {tag}\n");
    let ok = Scenario::parse(&text("{ id = 3 }"), "t", &[]).unwrap();
    assert_eq!(ok.cube.tag().map(|t| (t.id, t.fraction)), Some((3, 0.8)));
    let corners = stereo_servo::sim::world::feature_corners(&ok.cube);
    assert!((corners[2].x - 0.02).abs() < 1e-12 && (corners[2].z - 0.025).abs() < 1e-12);
    for (bad, key) in [
        ("{ id = 587 }", "cube.tag.id"),
        ("{ id = 1, family = \"16h5\" }", "cube.tag.family"),
        ("{ id = 1, size_fraction = 0.95 }", "cube.tag.size_fraction"),
    ] {
        let e = Scenario::parse(&text(bad), "t", &[]).unwrap_err().to_string();
        assert!(e.contains(key), "{bad}: {e}");
    }
}

#[test]
fn the_loop_grasps_the_tagged_cube_on_its_rendered_pixels() {
    use stereo_servo::scenario::Scenario;
    let Some(mut r) = common::gpu::renderer() else { return };
    let scenario = Scenario::load("grasp-tag", &[]).unwrap();
    let mut sim = stereo_servo::sim::run::Simulator::new(scenario.clone(), Some(&mut r), false).unwrap();
    let mut records = Vec::new();
    while let Some(rec) = sim.step(None).unwrap() {
        records.push(rec);
    }
    let m = stereo_servo::record::summary::metrics(&scenario, &records);
    let vision = m.vision_rms_error_px.unwrap();
    eprintln!("grasp-tag: grasped {}, vision RMS {vision:.4} px", sim.outcome().result.grasped);
    assert!(sim.outcome().result.grasped);
    assert!(vision < 0.02, "vision RMS {vision:.4} px");
}
