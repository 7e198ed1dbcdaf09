//! Datasets: written by `run --frames` and `render`, read back with nothing but their
//! documentation (dataset.json, the README), scored by `eval`; and the checked-in dataset of a
//! short scenario as the vision stage's regression reference.
mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use stereo_servo::jobs::eval::{self, Thresholds};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-servo-dataset-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stereo-servo")).args(args).output().unwrap()
}

fn run_frames(out: &Path, scenario: &str, sets: &[&str], command: &str) {
    let mut args = vec![command, scenario, "--out", out.to_str().unwrap()];
    if command == "run" {
        args.push("--frames");
    }
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = cli(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A CSV as rows of name → text.
fn csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

fn f(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row[key].parse().unwrap_or_else(|_| panic!("{key} = {}", row[key]))
}

/// The camera of a camera_info file, read as its format documents it.
struct Camera {
    k: [f64; 9],
    d: [f64; 5],
    width: f64,
    height: f64,
}

fn camera_info(path: &Path) -> Camera {
    let y: serde_yaml_ng::Value = serde_yaml_ng::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let data =
        |k: &str| -> Vec<f64> { y[k]["data"].as_sequence().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
    assert_eq!(y["distortion_model"].as_str(), Some("plumb_bob"));
    Camera {
        k: data("camera_matrix").try_into().unwrap(),
        d: data("distortion_coefficients").try_into().unwrap(),
        width: y["image_width"].as_f64().unwrap(),
        height: y["image_height"].as_f64().unwrap(),
    }
}

/// OpenCV's pinhole + plumb_bob projection of a point of the camera's optical frame.
fn project(c: &Camera, p: [f64; 3]) -> (f64, f64) {
    let (x, y) = (p[0] / p[2], p[1] / p[2]);
    let [k1, k2, p1, p2, k3] = c.d;
    let r2 = x * x + y * y;
    let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
    let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    (c.k[0] * xd + c.k[2], c.k[4] * yd + c.k[5])
}

/// Rotates v by the unit quaternion (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let u = [x, y, z];
    let cross =
        |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [v[0] + w * t[0] + ut[0], v[1] + w * t[1] + ut[1], v[2] + w * t[2] + ut[2]]
}

fn pose(row: &BTreeMap<String, String>, p: &str) -> ([f64; 3], [f64; 4]) {
    let g = |c: &str| f(row, &format!("{p}_{c}"));
    ([g("x"), g("y"), g("z")], [g("qw"), g("qx"), g("qy"), g("qz")])
}

#[test]
fn a_dataset_reads_back_with_nothing_but_its_documentation() {
    if common::gpu::renderer().is_none() {
        return;
    }
    let dir = temp("documented");
    // A distorted lens, so that the documented projection is tested whole.
    run_frames(
        &dir,
        "grasp-moving",
        &[
            "duration_s=0.3",
            "camera.noise_sigma=3",
            "camera.distortion={k1=-0.12, k2=0.03, p1=0.0004, p2=-0.0003, k3=0.0}",
        ],
        "run",
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(meta["format"], "stereo-servo dataset 1");
    assert_eq!(meta["frames"], 15);
    let corners_in_target: Vec<[f64; 3]> = meta["target"]["corners_in_target_frame_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap()])
        .collect();
    let cams = [camera_info(&dir.join("camera_info/left.yaml")), camera_info(&dir.join("camera_info/right.yaml"))];
    let frames = csv(&dir.join("frames.csv"));
    let corners = csv(&dir.join("corners.csv"));
    let log = csv(&dir.join("log.csv"));
    assert_eq!(frames.len(), 15);
    assert_eq!(corners.len(), 15 * 2 * 4);
    let mut worst: f64 = 0.0;
    for row in &corners {
        let k: usize = row["frame"].parse().unwrap();
        let cam = if row["camera"] == "left" { 0 } else { 1 };
        let i: usize = row["corner"].parse().unwrap();
        let fr = &frames[k];
        assert_eq!(fr["frame"], row["frame"]);
        // The corner in world: target pose times its corner, scaled to the target's size.
        let (tp, tq) = pose(fr, "target");
        let s = f(fr, "target_size_m") / meta["target"]["cube_size_m"].as_f64().unwrap();
        let c = rotate(tq, corners_in_target[i].map(|v| v * s));
        let world = [tp[0] + c[0], tp[1] + c[1], tp[2] + c[2]];
        // Into the camera: world_from_camera inverted.
        let (cp, cq) = pose(fr, ["left", "right"][cam]);
        let rel = [world[0] - cp[0], world[1] - cp[1], world[2] - cp[2]];
        let p = rotate([cq[0], -cq[1], -cq[2], -cq[3]], rel);
        let (u, v) = project(&cams[cam], p);
        let e = (u - f(row, "u")).hypot(v - f(row, "v"));
        worst = worst.max(e);
        assert!((p[2] - f(row, "depth_m")).abs() < 1e-9);
        let inside = u >= -0.5 && v >= -0.5 && u <= cams[cam].width - 0.5 && v <= cams[cam].height - 0.5;
        assert_eq!(row["visibility"] != "outside", inside, "{row:?}");
        // The log's truth columns are the same corners.
        let name = ["l", "r"][cam];
        assert!((f(&log[k], &format!("u{name}{i}_true")) - f(row, "u")).abs() < 1e-6);
    }
    assert!(worst <= 0.01, "corners recomputed from the poses and intrinsics differ by {worst} px");
    eprintln!("corners recomputed from the documentation: worst {worst:.2e} px");
    // The depth image at the face's centre: the centre's Z, to the unit (0.1 mm) and the lens'
    // sub-pixel offset.
    let fr = &frames[0];
    let (tp, tq) = pose(fr, "target");
    let h = corners_in_target[0][2];
    let top = rotate(tq, [0.0, 0.0, h]);
    let world = [tp[0] + top[0], tp[1] + top[1], tp[2] + top[2]];
    let (cp, cq) = pose(fr, "left");
    let p = rotate([cq[0], -cq[1], -cq[2], -cq[3]], [world[0] - cp[0], world[1] - cp[1], world[2] - cp[2]]);
    let (u, v) = project(&cams[0], p);
    let depth = image::open(dir.join("frames/depth_left_00000.png")).unwrap().into_luma16();
    let z = depth.get_pixel(u.round() as u32, v.round() as u32)[0] as f64 * 1e-4;
    assert!((z - p[2]).abs() < 1.5e-3, "depth {z} m at the face's centre, {} m by the poses", p[2]);
    // Beyond the cube: the table, farther away.
    assert!(depth.get_pixel(5, 5)[0] as f64 * 1e-4 > p[2]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_reproduces_the_runs_vision_figures_and_catches_a_bias() {
    if common::gpu::renderer().is_none() {
        return;
    }
    let dir = temp("eval");
    run_frames(&dir, "grasp-moving", &["duration_s=1.0", "camera.noise_sigma=12"], "run");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let (report, scored) = eval::evaluate(&dir, &dir.join("detections.csv")).unwrap();
    let rms = summary["vision_rms_error_px"].as_f64().unwrap();
    assert!((report.errors.rms_px.unwrap() - rms).abs() < 1e-9, "{:?} vs {rms}", report.errors.rms_px);
    let servo = summary["vision_rms_error_servo_px"].as_f64().unwrap();
    assert!((report.per_phase["servo"].rms_px.unwrap() - servo).abs() < 1e-9);
    assert_eq!(report.noise_sigma, Some(12.0));
    assert_eq!(report.false_detections, 0);
    assert!(report.detection_rate.unwrap() > 0.99);
    assert_eq!(scored.len(), report.frames_scored * 8);
    // Limits the built-in detector keeps, and a detections file biased by 0.5 px that misses one.
    let limits = Thresholds { max_rms_px: Some(0.3), min_detection_rate: Some(0.99), ..Default::default() };
    assert!(limits.missed(&report).is_empty(), "{:?}", limits.missed(&report));
    let text = std::fs::read_to_string(dir.join("detections.csv")).unwrap();
    let mut biased = String::from("frame,camera,corner,u,v\n");
    for line in text.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let u: f64 = c[3].parse().unwrap();
        biased.push_str(&format!("{},{},{},{},{}\n", c[0], c[1], c[2], u + 0.5, c[4]));
    }
    let biased_path = dir.join("biased.csv");
    std::fs::write(&biased_path, biased).unwrap();
    let (b, _) = eval::evaluate(&dir, &biased_path).unwrap();
    assert!((b.errors.mean_u_px.unwrap() - 0.5 - report.errors.mean_u_px.unwrap()).abs() < 1e-9);
    let missed = limits.missed(&b);
    assert!(missed.len() == 1 && missed[0].contains("RMS"), "{missed:?}");
    // An output folder inside the dataset it reads is refused, before anything is scored.
    let inside = dir.join("scored");
    let o = cli(&["eval", dir.to_str().unwrap(), biased_path.to_str().unwrap(), "--out", inside.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("which this job reads"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!inside.exists());
    // The command line: writes its folder, and exits 2 on a missed limit.
    let out = temp("eval-scored");
    let o = cli(&[
        "eval",
        dir.to_str().unwrap(),
        biased_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--max-rms",
        "0.3",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("limit missed: RMS error"));
    for f in ["eval.json", "eval.csv", "bins.csv", "error_vs_distance.png", "error_vs_view_angle.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let o = cli(&[
        "eval",
        dir.to_str().unwrap(),
        dir.join("detections.csv").to_str().unwrap(),
        "--out",
        out.join("again").to_str().unwrap(),
        "--max-rms",
        "0.3",
    ]);
    assert!(o.status.success());
    // The error against the noise: the same scenario at σ = 2 scored with it.
    let quiet = temp("eval-quiet");
    run_frames(&quiet, "grasp-moving", &["duration_s=1.0", "camera.noise_sigma=2"], "run");
    let pairs = [(dir.clone(), dir.join("detections.csv")), (quiet.clone(), quiet.join("detections.csv"))];
    let (both, _) = eval::evaluate_all(&pairs).unwrap();
    assert_eq!(both.noise_sigma, None);
    let levels: Vec<(f64, f64)> = both.by_noise.iter().map(|b| (b.from, b.stats.rms_px.unwrap())).collect();
    assert_eq!(levels.len(), 2);
    assert!(levels[0].0 == 2.0 && levels[1].0 == 12.0 && levels[0].1 < levels[1].1, "{levels:?}");
    assert!((levels[1].1 - rms).abs() < 1e-9);
    let (d, q) = (dir.join("detections.csv"), quiet.join("detections.csv"));
    let noise_out = out.join("noise");
    let o = cli(&[
        "eval",
        dir.to_str().unwrap(),
        d.to_str().unwrap(),
        quiet.to_str().unwrap(),
        q.to_str().unwrap(),
        "--out",
        noise_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(noise_out.join("error_vs_noise.png").is_file());
    let o = cli(&["eval", dir.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("pairs DATASET DETECTIONS.csv"));
    let _ = std::fs::remove_dir_all(&quiet);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_detection_files_say_what_is_wrong() {
    // A dataset without a renderer: the ideal source writes no images, so a small hand-made one.
    let dir = temp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("dataset.json"), r#"{"frames": 1, "noise_sigma": 0}"#).unwrap();
    std::fs::write(
        dir.join("frames.csv"),
        "frame,t,phase,target,target_size_m,left_x,left_y,left_z,left_qw,left_qx,left_qy,left_qz,right_x,right_y,right_z,right_qw,right_qx,right_qy,right_qz,target_x,target_y,target_z,target_qw,target_qx,target_qy,target_qz\n\
         0,0,servo,cube,0.05,-0.05,0,0,1,0,0,0,0.05,0,0,1,0,0,0,0,0,0.5,1,0,0,0\n",
    )
    .unwrap();
    let mut corners = String::from("frame,camera,corner,u,v,depth_m,visibility\n");
    for cam in ["left", "right"] {
        for i in 0..4 {
            corners.push_str(&format!("0,{cam},{i},{},{},0.475,visible\n", 300 + 10 * i, 200));
        }
    }
    std::fs::write(dir.join("corners.csv"), corners).unwrap();
    let check = |text: &str, want: &str| {
        let p = dir.join("det.csv");
        std::fs::write(&p, text).unwrap();
        let e = eval::evaluate(&dir, &p).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains(want), "{text:?}: {e}");
    };
    check("frame,camera,corner,u\n0,left,0,1\n", "no column 'v'");
    check("frame,camera,corner,u,v\n0,middle,0,1,2\n", "line 2: camera 'middle'");
    check("frame,camera,corner,u,v\n7,left,0,1,2\n", "frame 7 is not one of the dataset's 0..1");
    check("frame,camera,corner,u,v\n0,left,4,1,2\n", "corner 4 must be 0 to 3");
    check(
        "frame,camera,corner,u,v\n0,left,0,1,2\n0,left,0,1,2\n",
        "line 3: frame 0, left camera, corner 0 is given twice",
    );
    check("frame,camera,corner,u,v\n0,left,0,inf,2\n", "infinite");
    check("frame,camera,corner,u,v\n0,left,0,abc,2\n", "'abc' is not a number");
    check("", "is empty");
    let e = eval::evaluate(&dir.join("nothing"), &dir.join("det.csv")).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("is") && e.contains("a dataset"), "{e}");
    // A corner left out, or given as nan, is a corner not found; a good file scores.
    let p = dir.join("det.csv");
    std::fs::write(&p, "frame,camera,corner,u,v\n0,left,0,300.5,200\n0,right,1,nan,\n").unwrap();
    let (r, _) = eval::evaluate(&dir, &p).unwrap();
    assert_eq!((r.visible, r.detected_visible, r.detections), (8, 1, 1));
    assert_eq!(r.errors.rms_px, Some(0.5));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_holds_the_rig_and_datasets_repeat_byte_for_byte() {
    if common::gpu::renderer().is_none() {
        return;
    }
    let (a, b) = (temp("render-a"), temp("render-b"));
    for d in [&a, &b] {
        run_frames(d, "track-circle", &["duration_s=0.2", "camera.noise_sigma=5"], "render");
    }
    let frames = csv(&a.join("frames.csv"));
    assert_eq!(frames.len(), 10);
    assert!(
        frames.iter().all(|r| r["rig_x"] == frames[0]["rig_x"] && r["rig_qw"] == frames[0]["rig_qw"]),
        "the rig holds still"
    );
    assert!(frames.iter().any(|r| r["cube_x"] != frames[0]["cube_x"]), "the cube follows its motion");
    // The same scenario, seed and backend: the same files, byte for byte.
    let mut files = vec![];
    for sub in ["", "frames", "camera_info"] {
        for e in std::fs::read_dir(a.join(sub)).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_file() && name != "summary.json" {
                files.push(Path::new(sub).join(name));
            }
        }
    }
    assert!(files.len() > 40);
    for f in &files {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{} differs", f.display());
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn a_run_to_watch_is_an_animation_and_a_montage() {
    if common::gpu::renderer().is_none() {
        return;
    }
    use image::AnimationDecoder;
    let dir = temp("video");
    let o = cli(&["run", "grasp-moving", "--video", "--set", "duration_s=1.0", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file = std::io::BufReader::new(std::fs::File::open(dir.join("run.gif")).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(file).unwrap().into_frames().collect_frames().unwrap();
    // 50 steps at 10 frames a second of 50 Hz control: every 5th step.
    assert_eq!(frames.len(), 10);
    let first = frames[0].buffer();
    // The overview (320 wide) beside both eyes (320 each), under a 28-pixel strip of text.
    assert_eq!(first.dimensions(), (960, 268));
    assert_eq!(frames[0].delay().numer_denom_ms(), (100, 1));
    // What it shows: in the eyes' panels the cube's white face, the measured corners as green
    // crosses and their goals as red circles; and the scene moves from the first frame to the last.
    let count = |img: &image::RgbaImage, x0: u32, pick: &dyn Fn(&image::Rgba<u8>) -> bool| {
        img.enumerate_pixels().filter(|(x, y, p)| *x >= x0 && *y >= 28 && pick(p)).count()
    };
    let green = count(first, 320, &|p| p[1] > 150 && p[0] < 100 && p[2] < 100);
    let red = count(first, 320, &|p| p[0] > 150 && p[1] < 100 && p[2] < 100);
    let white = count(first, 320, &|p| p[0] > 200 && p[1] > 200 && p[2] > 200);
    assert!(
        green > 20 && red > 20 && white > 500,
        "{green} green, {red} red, {white} white pixels in the eyes' panels"
    );
    let last = frames[frames.len() - 1].buffer();
    let moved = first.pixels().zip(last.pixels()).filter(|(a, b)| a != b).count();
    assert!(moved > 1000, "{moved} pixels changed from the first frame to the last");
    let montage = image::open(dir.join("montage.png")).unwrap().to_rgba8();
    assert_eq!(montage.width(), 1920, "two panels a row");
    let montage_white = montage.pixels().filter(|p| p[0] > 200 && p[1] > 200 && p[2] > 200).count();
    assert!(montage_white > 1000, "the montage shows the cube's face: {montage_white} white pixels");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The dataset of a short scenario, checked in (`tests/data/dataset-grasp-static`: three frames
/// of grasp-static at σ = 4, without the depth and overview images): the built-in detector must
/// find its corners as it did when the dataset was written (`detect.csv`, a regression
/// reference) and within 0.15 px of the truth; and on lavapipe the images render again byte for
/// byte, so the reference stays what the renderer makes.
#[test]
fn the_checked_in_dataset_is_the_vision_stages_reference() {
    use stereo_servo::vision::{CornerDetector, DetectorConfig};
    let root = common::data("dataset-grasp-static");
    let truth = csv(&root.join("corners.csv"));
    let mut found = String::from("frame,camera,corner,u,v\n");
    let mut worst: f64 = 0.0;
    for k in 0..3 {
        for cam in ["left", "right"] {
            let img = image::open(root.join(format!("frames/{cam}_{k:05}.png"))).unwrap().into_luma8();
            let quad = CornerDetector::new(DetectorConfig::default()).detect(&img).expect("the face is found");
            for (i, p) in quad.corners.iter().enumerate() {
                let t = truth
                    .iter()
                    .find(|r| r["frame"] == k.to_string() && r["camera"] == cam && r["corner"] == i.to_string())
                    .unwrap();
                worst = worst.max((p.x - f(t, "u")).hypot(p.y - f(t, "v")));
                found.push_str(&format!("{k},{cam},{i},{},{}\n", p.x, p.y));
            }
        }
    }
    assert!(worst < 0.15, "the detector is {worst} px from the truth");
    let reference = root.join("detect.csv");
    if std::env::var("STEREO_SERVO_UPDATE_REFERENCES").is_ok_and(|v| v == "1") {
        std::fs::write(&reference, &found).unwrap();
    }
    let want = csv(&reference);
    let got: Vec<BTreeMap<String, String>> = {
        let p = temp("detect.csv");
        std::fs::write(&p, &found).unwrap();
        let rows = csv(&p);
        let _ = std::fs::remove_file(&p);
        rows
    };
    assert_eq!(want.len(), got.len());
    for (w, g) in want.iter().zip(&got) {
        let d = (f(w, "u") - f(g, "u")).hypot(f(w, "v") - f(g, "v"));
        assert!(d < 1e-9, "the detector moved by {d} px on frame {}, {} camera, corner {} (STEREO_SERVO_UPDATE_REFERENCES=1 rewrites detect.csv when that is meant)", w["frame"], w["camera"], w["corner"]);
    }
    // The images again, on the backend that wrote them.
    let Some(renderer) = common::gpu::renderer() else { return };
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("dataset.json")).unwrap()).unwrap();
    if renderer.adapter() != meta["renderer"].as_str().unwrap() {
        eprintln!(
            "renderer {} is not the dataset's ({}): its images are not compared",
            renderer.adapter(),
            meta["renderer"]
        );
        return;
    }
    let dir = temp("reference");
    run_frames(&dir, "grasp-static", &["duration_s=0.06", "camera.noise_sigma=4"], "run");
    for k in 0..3 {
        for cam in ["left", "right"] {
            let name = format!("frames/{cam}_{k:05}.png");
            assert!(
                std::fs::read(dir.join(&name)).unwrap() == std::fs::read(root.join(&name)).unwrap(),
                "{name} renders otherwise now"
            );
        }
    }
    for name in ["corners.csv", "frames.csv", "detections.csv"] {
        assert_eq!(
            std::fs::read_to_string(dir.join(name)).unwrap(),
            std::fs::read_to_string(root.join(name)).unwrap(),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
