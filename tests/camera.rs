mod common;

use nalgebra::{Point2, Point3, Vector2, Vector4};
use stereo_servo::camera::{calib, Distortion, Intrinsics, StereoRig};

fn distorted_camera() -> Intrinsics {
    Intrinsics {
        distortion: Distortion { k1: -0.21, k2: 0.045, p1: 0.0008, p2: -0.0011, k3: -0.002 },
        ..Intrinsics::default()
    }
}

#[test]
fn projection_and_unprojection_round_trip_across_the_image() {
    for cam in [Intrinsics::default(), distorted_camera()] {
        let mut worst: f64 = 0.0;
        for j in (0..480).step_by(8) {
            for i in (0..640).step_by(8) {
                let pixel = Point2::new(i as f64 + 0.25, j as f64 - 0.25);
                let p = cam.unproject(pixel, 0.7).unwrap();
                let back = cam.project(&p).unwrap();
                worst = worst.max((back - pixel).norm());
            }
        }
        assert!(worst <= 1e-6, "worst round trip {worst:e} px");
    }
}

#[test]
fn distortion_round_trips_and_its_jacobian_matches_differences() {
    let d = distorted_camera().distortion;
    let mut rng = common::rng(10);
    for _ in 0..2000 {
        let p = Vector2::new(common::uniform(&mut rng, -0.55, 0.55), common::uniform(&mut rng, -0.42, 0.42));
        let back = d.undistort(d.distort(p)).unwrap();
        assert!((back - p).norm() * 600.0 <= 1e-6, "{p} -> {back}");
        let h = 1e-7;
        let jac = d.jacobian(p);
        for k in 0..2 {
            let mut e = Vector2::zeros();
            e[k] = h;
            let fd = (d.distort(p + e) - d.distort(p - e)) / (2.0 * h);
            assert!((jac.column(k) - fd).norm() < 1e-7);
        }
    }
}

#[test]
fn clip_matrix_reproduces_the_pinhole() {
    let cam = Intrinsics { fx: 610.0, fy: 590.0, cx: 322.3, cy: 236.1, ..Intrinsics::default() };
    let clip = cam.clip_from_camera(0.01, 10.0);
    let mut rng = common::rng(11);
    for _ in 0..500 {
        let z = common::uniform(&mut rng, 0.05, 5.0);
        let p = Point3::new(common::uniform(&mut rng, -0.5, 0.5) * z, common::uniform(&mut rng, -0.4, 0.4) * z, z);
        let c = clip * Vector4::new(p.x, p.y, p.z, 1.0);
        let ndc = c.xyz() / c.w;
        // wgpu's viewport transform, then OpenCV's pixel centres at integers.
        let u = (ndc.x + 1.0) * 0.5 * cam.width as f64 - 0.5;
        let v = (1.0 - ndc.y) * 0.5 * cam.height as f64 - 0.5;
        let expected = cam.project(&p).unwrap();
        assert!((u - expected.x).abs() < 1e-9 && (v - expected.y).abs() < 1e-9);
        assert!(ndc.z > 0.0 && ndc.z < 1.0);
    }
    // near maps to depth 0, far to 1
    let near = clip * Vector4::new(0.0, 0.0, 0.01, 1.0);
    let far = clip * Vector4::new(0.0, 0.0, 10.0, 1.0);
    assert!((near.z / near.w).abs() < 1e-12 && (far.z / far.w - 1.0).abs() < 1e-12);
}

#[test]
fn supersampled_camera_projects_onto_the_same_pixels() {
    let cam = Intrinsics::default();
    let big = cam.scaled(4);
    let p = Point3::new(0.05, -0.03, 0.6);
    let (a, b) = (cam.project(&p).unwrap(), big.project(&p).unwrap());
    // pixel u of the small image covers big pixels 4u-1.5 … 4u+1.5 (centre 4u + 1.5)
    assert!(((b.x - 1.5) / 4.0 - a.x).abs() < 1e-12 && ((b.y - 1.5) / 4.0 - a.y).abs() < 1e-12);
}

#[test]
fn triangulation_is_exact_on_synthetic_points() {
    for cam in [Intrinsics::default(), distorted_camera()] {
        let rig = StereoRig::new(cam, 0.1).unwrap();
        let mut rng = common::rng(12);
        for _ in 0..500 {
            let z = common::uniform(&mut rng, 0.15, 3.0);
            let p = Point3::new(common::uniform(&mut rng, -0.3, 0.3) * z, common::uniform(&mut rng, -0.3, 0.3) * z, z);
            let (l, r) = rig.project(&p).unwrap();
            let t = rig.triangulate(l, r).unwrap();
            assert!((t.point_in_rig - p).norm() < 1e-9 * z.max(1.0), "{p} vs {}", t.point_in_rig);
            assert!((t.disparity - 0.1 / z).abs() < 1e-12);
        }
        // Z = fx·b/(u_l − u_r) in pixels, without distortion
        if cam.distortion.is_zero() {
            let (l, r) = rig.project(&Point3::new(0.0, 0.0, 0.5)).unwrap();
            assert!((600.0 * 0.1 / (l.x - r.x) - 0.5).abs() < 1e-12);
        }
    }
}

#[test]
fn triangulation_rejects_non_positive_disparity() {
    let rig = StereoRig::new(Intrinsics::default(), 0.1).unwrap();
    let err = rig.triangulate(Point2::new(300.0, 200.0), Point2::new(310.0, 200.0)).unwrap_err();
    assert!(err.to_string().contains("disparity"), "{err}");
    assert!(StereoRig::new(Intrinsics::default(), 0.0).is_err());
    assert!(StereoRig::new(Intrinsics { fx: -1.0, ..Intrinsics::default() }, 0.1).is_err());
}

#[test]
fn calibration_files_load_in_ros_and_opencv_formats() {
    let ros = calib::load(&common::data("camera_info.yaml")).unwrap();
    assert_eq!((ros.width, ros.height), (640, 480));
    assert_eq!((ros.fx, ros.fy, ros.cx, ros.cy), (612.5, 611.75, 321.25, 238.5));
    assert_eq!(ros.distortion, Distortion { k1: -0.12, k2: 0.034, p1: 0.0005, p2: -0.0007, k3: 0.0 });
    let cv = calib::load(&common::data("opencv_calib.yml")).unwrap();
    assert_eq!((cv.width, cv.height, cv.fx, cv.cx), (1280, 960, 1200.0, 639.5));
    assert_eq!(cv.distortion.k3, 0.001);
}

#[test]
fn broken_calibration_files_name_the_file_and_the_problem() {
    let err = calib::load(&common::data("calib_missing.yaml")).unwrap_err().to_string();
    assert!(err.contains("calib_missing.yaml") && err.contains("image_height"), "{err}");
    let err = calib::load(&common::data("no_such.yaml")).unwrap_err().to_string();
    assert!(err.contains("no_such.yaml") && err.contains("cannot read"), "{err}");
    let err = calib::parse("image_width: [", "inline.yaml").unwrap_err().to_string();
    assert!(err.contains("inline.yaml") && err.contains("YAML"), "{err}");
    let bad_k = "image_width: 640\nimage_height: 480\ncamera_matrix: {data: [0, 0, 1, 0, 600, 2, 0, 0, 1]}\ndistortion_coefficients: {data: [0,0,0,0,0]}\n";
    let err = calib::parse(bad_k, "k.yaml").unwrap_err().to_string();
    assert!(err.contains("fx"), "{err}");
}

#[test]
fn distorting_then_rectifying_an_image_gives_it_back() {
    use stereo_servo::camera::remap::Remap;
    let cam = distorted_camera();
    let (pinhole, distort) = Remap::distorting(&cam);
    assert!(pinhole.width > cam.width && pinhole.distortion.is_zero(), "barrel distortion needs a larger canvas");
    // A smooth pattern on the pinhole canvas, in terms of the ray it sees.
    let pattern = |x: f64, y: f64| (127.0 + 100.0 * (9.0 * x).sin() * (7.0 * y).cos()).round() as u8;
    let src: Vec<u8> = (0..pinhole.height)
        .flat_map(|j| (0..pinhole.width).map(move |i| (i, j)))
        .map(|(i, j)| pattern((i as f64 - pinhole.cx) / pinhole.fx, (j as f64 - pinhole.cy) / pinhole.fy))
        .collect();
    let mut raw = vec![0u8; (cam.width * cam.height) as usize];
    distort.apply(&src, &mut raw);
    // The distorted image shows, at pixel p, the ray undistort(p).
    let n = cam.normalized_from_pixel(Point2::new(100.0, 80.0)).unwrap();
    assert!((raw[(80 * cam.width + 100) as usize] as i32 - pattern(n.x, n.y) as i32).abs() <= 3);
    let mut back = vec![0u8; raw.len()];
    Remap::rectifying(&cam).apply(&raw, &mut back);
    for (i, j) in [(320u32, 240u32), (100, 100), (500, 400), (50, 300)] {
        let expected = pattern((i as f64 - cam.cx) / cam.fx, (j as f64 - cam.cy) / cam.fy);
        let got = back[(j * cam.width + i) as usize];
        assert!((got as i32 - expected as i32).abs() <= 6, "({i}, {j}): {got} vs {expected}");
    }
}

/// The epipolar error of a believed model: none for errors common to both cameras (focal
/// length, principal point, baseline), and, for a lens the model ignores, a field that bounds
/// the row gap of every true pair, small near the image's centre at working distance and large
/// toward its corners and close up.
#[test]
fn the_epipolar_bound_covers_every_true_pair() {
    use stereo_servo::camera::EpipolarBound;
    let lens = Intrinsics { distortion: Distortion { k1: -0.3, k2: 0.1, ..Default::default() }, ..Default::default() };
    let truth = StereoRig::new(lens, 0.1).unwrap();
    let mut common_errors = Intrinsics { fx: lens.fx * 1.03, fy: lens.fy * 1.03, cx: lens.cx + 2.0, ..lens };
    let model = StereoRig::new(common_errors, 0.098).unwrap();
    assert_eq!(EpipolarBound::between(&truth, &model), EpipolarBound::constant(0.0));
    common_errors.distortion = Distortion::default();
    let pinhole = StereoRig::new(common_errors, 0.098).unwrap();
    let bound = EpipolarBound::between(&truth, &pinhole);
    let mut rng = common::rng(41);
    let (mut checked, mut centre_worst) = (0, 0.0f64);
    while checked < 2000 {
        let z = common::uniform(&mut rng, 0.12, 1.8);
        let px = Point2::new(common::uniform(&mut rng, 0.0, 639.0), common::uniform(&mut rng, 0.0, 479.0));
        let Some(ray) = truth.left.normalized_from_pixel(px) else { continue };
        let point = Point3::new(ray.x * z, ray.y * z, z) + truth.camera_offset(0);
        let Some((l, r)) = truth.project(&point) else { continue };
        if !truth.right.contains(&r, 0.0) {
            continue;
        }
        let (nl, nr) =
            (pinhole.left.normalized_from_pixel(l).unwrap(), pinhole.right.normalized_from_pixel(r).unwrap());
        let gap = (nl.y - nr.y).abs() * pinhole.left.fy;
        let disparity = (nl.x - nr.x) * pinhole.left.fx;
        let allowed = bound.at(l, disparity);
        assert!(gap <= allowed + 1e-6, "{l} at {z:.2} m: gap {gap:.3} px, bound {allowed:.3} px");
        // Where the servo works: near the centre, 0.25 to 0.5 m away.
        if (l - Point2::new(320.0, 240.0)).norm() < 60.0 && (0.25..0.5).contains(&z) {
            centre_worst = centre_worst.max(allowed);
        }
        checked += 1;
    }
    assert!(centre_worst < 4.0, "near the centre the bound is {centre_worst:.2} px");
    assert!(bound.max() > 10.0, "toward the corners it is {:.1} px", bound.max());
}
