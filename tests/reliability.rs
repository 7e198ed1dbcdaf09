//! Hostile input: every value is checked where it is read (non-finite numbers, lists of the wrong
//! length, limits of the wrong sign or beyond the robot's), solvers never spin on NaN, and a
//! property test that draws random overrides, non-finite and out of range included, and asserts
//! that every run ends in a clear error or stays within the robot's limits.
use nalgebra::{DMatrix, Matrix6xX, Vector2, Vector6};
use stereo_servo::jobs::{self, SimulateOptions};
use stereo_servo::scenario::Scenario;
use stereo_servo::servo::joints::{bounded_svd, damped_inverse, JointConfig};
use stereo_servo::servo::{Controller, ControllerConfig, Ibvs, Observation, Stage};
use stereo_servo::sim::plan::Plan;

mod common;
use common::servo_sim;

fn refused(overrides: &[&str]) -> String {
    let set: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match Scenario::load("grasp-static", &set) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("{overrides:?} was accepted"),
    }
}

#[test]
fn non_finite_numbers_are_refused_by_key() {
    for (set, key) in [
        ("cube.yaw_deg=nan", "cube.yaw_deg"),
        ("task.start_offset=[0.06, inf, -0.14]", "task.start_offset[1]"),
        ("controller.rls.measurement_noise=inf", "measurement_noise"),
        ("cube.motion={kind=\"sinusoidal\", amplitude=[0, 0.05, 0], frequency_hz=nan}", "cube.motion.frequency_hz"),
        ("robot.seed=[0, 0, -inf, 0, 0, 0]", "robot.seed[2]"),
    ] {
        let e = refused(&[set]);
        assert!(e.contains(key), "{set}: {e}");
    }
}

/// A value's error names the line of the file that sets it, or the `--set` that does.
#[test]
fn errors_name_the_line_that_sets_the_value() {
    use stereo_servo::scenario::Scenario;
    let scenario = "name = \"lines\"\n\n[camera]\nnoise_sigma = 2.0\nfx = -5.0\n\n[cube.motion]\nkind = \"linear\"\nvelocity = [0.1, 0.0, nan]\n";
    let e = Scenario::parse(scenario, "lines.toml", &[]).unwrap_err().to_string();
    assert!(e.contains("lines.toml, line 9") && e.contains("cube.motion.velocity[2]"), "{e}");
    let fixed = scenario.replace("nan", "0.0");
    let e = Scenario::parse(&fixed, "lines.toml", &[]).unwrap_err().to_string();
    assert!(e.contains("lines.toml, line 5") && e.contains("camera.fx"), "{e}");
    let e = Scenario::parse(&fixed, "lines.toml", &["camera.fx=-2".into()]).unwrap_err().to_string();
    assert!(e.contains("(override)") && !e.contains("line 5"), "{e}");
    let e = Scenario::parse(
        "name = \"t\"\n[[faults.occluders]]\nstart_s = 1.0\nduration_s = inf\ncorner = 1\n",
        "o.toml",
        &[],
    );
    let e = e.unwrap_err().to_string();
    assert!(e.contains("o.toml, line 4") && e.contains("faults.occluders[0].duration_s"), "{e}");
    use stereo_servo::jobs::sweep::Sweep;
    for (body, line) in [
        ("trials = 0\n", 3),
        ("trials = 2\n[grid]\n\"camera.noise_sigma\" = [1.0, nan]\n", 5),
        ("trials = 2\n\n[random]\n\"camera.noise_sigma\" = { uniform = [3.0, 1.0] }\n", 6),
    ] {
        let text = format!("name = \"s\"\nscenario = \"grasp-static\"\n{body}");
        let e = Sweep::parse(&text, "s.toml", None).unwrap_err().to_string();
        assert!(e.contains(&format!("s.toml, line {line}")), "{body}: {e}");
    }
    let urdf = "<robot name=\"r\">\n<link name=\"a\"/>\n<link name=\"b\"/>\n<joint name=\"j\" type=\"revolute\">\n<parent link=\"a\"/><child link=\"b\"/>\n<limit lower=\"-1\" upper=\"1\" velocity=\"-2\" effort=\"1\"/>\n</joint>\n</robot>";
    let e = stereo_servo::robot::urdf::parse(urdf, "r.urdf", 1.0).err().unwrap().to_string();
    assert!(e.contains("r.urdf, line 4") && e.contains("velocity limit -2"), "{e}");
}

#[test]
fn lists_of_the_wrong_length_are_refused_never_truncated() {
    for (set, key, takes) in [
        ("task.start_offset=[0.1, 0.1, 0.1, 0.1]", "task.start_offset", "takes 3 values, not 4"),
        ("robot.seed=[0, 0, 0, 0, 0, 0, 0]", "robot.seed", "takes 6 values, not 7"),
        ("faults.dropped_frames=[[1.0, 2.0, 3.0]]", "faults.dropped_frames[0]", "takes 2 values, not 3"),
        ("calibration.mount_rotation_deg=[1, 2]", "mount_rotation_deg", "length 2"),
    ] {
        let e = refused(&[set]);
        assert!(e.contains(key) && e.contains(takes), "{set}: {e}");
    }
}

#[test]
fn limits_of_the_wrong_sign_or_beyond_the_robot_are_refused() {
    for (set, key) in [
        ("robot.joints.max_linear_speed=-0.25", "robot.joints.max_linear_speed"),
        ("robot.joints.max_angular_speed=0", "robot.joints.max_angular_speed"),
        ("robot.joints.velocity_scale=1.5", "robot.joints.velocity_scale"),
        ("robot.joints.velocity_scale=-1", "robot.joints.velocity_scale"),
        ("robot.acceleration_limit=20", "robot.acceleration_limit"),
        ("vision.row_tolerance_px=-1", "vision.row_tolerance_px"),
        ("vision.detector.edge_window=0", "vision.detector.edge_window"),
    ] {
        let e = refused(&[set]);
        assert!(e.contains(key), "{set}: {e}");
    }
    // An adaptive gain given in part says what is missing.
    let e = refused(&["controller.gain.at_zero=2"]);
    assert!(e.contains("at_infinity") && e.contains("slope_at_zero"), "{e}");
}

#[test]
fn a_urdf_without_a_velocity_limit_is_refused() {
    let urdf = |limit: &str| {
        format!(
            r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>{limit}</joint></robot>"#
        )
    };
    for (limit, why) in [
        (r#"<limit lower="-1" upper="1" velocity="0" effort="1"/>"#, "velocity limit 0"),
        (r#"<limit lower="-1" upper="1" velocity="-2" effort="1"/>"#, "velocity limit -2"),
        (r#"<limit lower="-1" upper="1" velocity="NaN" effort="1"/>"#, "velocity limit NaN"),
        (r#"<limit lower="-inf" upper="1" velocity="1" effort="1"/>"#, "position limits"),
    ] {
        let e = stereo_servo::robot::urdf::parse(&urdf(limit), "test.urdf", 1.0).err().map(|e| e.to_string());
        let e = e.unwrap_or_else(|| panic!("{limit} was accepted"));
        assert!(e.contains(why) && e.contains("'j'"), "{limit}: {e}");
    }
}

/// Solvers turn a non-finite input into a stop, at once: nalgebra's SVD without a bound spins
/// forever on NaN (found by the override probe: a measurement noise of 1e12 made the features
/// NaN and the run hang).
#[test]
fn non_finite_inputs_stop_the_solvers_instead_of_spinning() {
    let mut m = DMatrix::<f64>::identity(6, 6);
    m[(2, 3)] = f64::NAN;
    assert!(bounded_svd(m).is_none());
    let mut j = Matrix6xX::<f64>::from_element(6, 0.1);
    j[(0, 0)] = f64::INFINITY;
    let (dq, _) = damped_inverse(&j, &Vector6::repeat(0.1), &JointConfig::default());
    assert!(dq.iter().all(|v| *v == 0.0));
    let (dq, _) = damped_inverse(&Matrix6xX::from_element(6, 0.1), &Vector6::repeat(f64::NAN), &JointConfig::default());
    assert!(dq.iter().all(|v| *v == 0.0));
    // The controller: NaN features are no features; a NaN depth makes no law and stops the arm.
    let rig = servo_sim::rig();
    let mut ctl = Ibvs::new(ControllerConfig::default(), rig, servo_sim::goal()).unwrap();
    let start = servo_sim::world_from_rig_goal() * nalgebra::Isometry3::translation(0.02, 0.0, 0.0);
    let mut obs: Observation = servo_sim::observe(&rig, &start.inverse());
    obs.left[0] = Some(Vector2::new(f64::NAN, 0.1));
    let out = ctl.step(&obs, 0.02);
    assert_ne!(out.stage, Stage::Lost, "three corners remain in the left image, four in the right");
    assert!(out.twist.iter().all(|v| v.is_finite()));
    // All of them NaN: the predictor bridges its frames, then the arm stops.
    obs.left = [Some(Vector2::new(f64::NAN, f64::NAN)); 4];
    obs.right = [Some(Vector2::new(f64::INFINITY, 0.0)); 4];
    let frames = ControllerConfig::default().rls.max_lost_frames;
    let out = (0..=frames).map(|_| ctl.step(&obs, 0.02)).last().unwrap();
    assert_eq!(out.stage, Stage::Lost);
    assert_eq!(out.twist, Vector6::zeros());
}

/// Keys the property test draws, with a plausible range for each.
const KEYS: &[(&str, f64, f64)] = &[
    ("camera.fx", 100.0, 2000.0),
    ("camera.baseline_m", 0.01, 0.5),
    ("camera.noise_sigma", 0.0, 30.0),
    ("calibration.focal_error", -0.1, 0.1),
    ("calibration.baseline_error", -0.1, 0.1),
    ("cube.size_m", 0.02, 0.1),
    ("cube.yaw_deg", -180.0, 180.0),
    ("task.standoff_m", 0.15, 0.4),
    ("task.converged_px", 0.5, 5.0),
    ("task.approach_speed", 0.05, 0.5),
    ("task.closing_accel", 0.2, 3.0),
    ("controller.switching.rotation_gain", 0.5, 6.0),
    ("controller.switching.translation_gain", 0.5, 6.0),
    ("controller.rls.process_noise", 1e-6, 1.0),
    ("controller.rls.measurement_noise", 1e-6, 1.0),
    ("controller.rls.forgetting", 0.5, 1.0),
    ("robot.acceleration_limit", 0.5, 3.49),
    ("robot.joints.velocity_scale", 0.1, 1.0),
    ("robot.joints.max_linear_speed", 0.05, 1.0),
    ("robot.joints.max_angular_speed", 0.1, 1.5),
    ("robot.joints.singular_threshold", 0.001, 0.2),
    ("robot.joints.position_margin", 0.0, 0.3),
    ("tracker.window_s", 0.5, 10.0),
    ("latency_frames", 0.0, 4.0),
];

/// Random overrides of three keys per case, a quarter of the values hostile (non-finite, negative,
/// zero, huge): each scenario is refused with an error that names one of its keys, or fails to
/// plan with a clear error, or runs (a second, exact projections) with every joint within its
/// velocity and acceleration limits. Seeded: the same 150 cases every time.
#[test]
fn random_overrides_end_in_a_clear_error_or_stay_within_the_limits() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let hostile = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 0.0, 1e12, -1e-9];
    let (mut refused, mut unplanned, mut ran) = (0, 0, 0);
    for _ in 0..150 {
        let mut set = vec!["vision.source=\"ideal\"".to_string(), "duration_s=1.0".to_string()];
        let mut named = Vec::new();
        for _ in 0..3 {
            let (key, lo, hi) = KEYS[rng.random_range(0..KEYS.len())];
            let v = if rng.random_bool(0.25) {
                hostile[rng.random_range(0..hostile.len())]
            } else {
                rng.random_range(lo..=hi)
            };
            let text = if key == "latency_frames" && v.is_finite() && (0.0..1e6).contains(&v) {
                format!("{}", v.round() as i64)
            } else if v.is_nan() {
                "nan".to_string()
            } else if v.is_infinite() {
                if v > 0.0 {
                    "inf".into()
                } else {
                    "-inf".into()
                }
            } else {
                format!("{v:?}")
            };
            set.push(format!("{key}={text}"));
            named.push(key.rsplit('.').next().unwrap().to_string());
        }
        let sc = match Scenario::load("grasp-static", &set) {
            Err(e) => {
                let e = e.to_string();
                assert!(named.iter().any(|k| e.contains(k.as_str())), "{set:?}: the error names no key: {e}");
                refused += 1;
                continue;
            }
            Ok(sc) => sc,
        };
        let plan = match Plan::new(&sc) {
            Ok(p) => p,
            Err(e) => {
                // A valid but impossible setting (the cube out of view at the start, say): the
                // error says where the plan failed, and the keys' values that made it so are
                // not an internal error or a renderer's.
                use stereo_servo::SimError;
                assert!(
                    matches!(
                        e,
                        SimError::StartUnreachable(_)
                            | SimError::GoalUnreachable(_)
                            | SimError::PlaceUnreachable(..)
                            | SimError::NotInView { .. }
                            | SimError::Invalid(_)
                            | SimError::Setting(_)
                    ),
                    "{set:?}: planning failed with an unexpected kind of error: {e:?}"
                );
                let text = e.to_string();
                assert!(text.len() > 20 && !text.contains("panicked"), "{set:?}: {text}");
                unplanned += 1;
                continue;
            }
        };
        let f = jobs::simulate(&sc, None, SimulateOptions::default()).unwrap_or_else(|e| panic!("{set:?}: {e}"));
        let limits = plan.chain.as_ref().expect("the arm").limits();
        let mut previous = [0.0; 6];
        for r in &f.records {
            for i in 0..6 {
                let (v, a) = (r.dq[i], (r.dq[i] - previous[i]) / sc.dt);
                assert!(v.is_finite(), "{set:?}: q̇{} = {v} at t = {}", i + 1, r.t);
                let vmax = limits[i].velocity * sc.robot.joints.velocity_scale;
                assert!(v.abs() <= vmax + 1e-9, "{set:?}: |q̇{}| = {v} over {vmax} at t = {}", i + 1, r.t);
                let amax = sc.robot.acceleration_limit;
                assert!(
                    a.abs() <= amax * (1.0 + 1e-6) + 1e-9,
                    "{set:?}: |q̈{}| = {a} over {amax} at t = {}",
                    i + 1,
                    r.t
                );
                previous[i] = r.dq[i];
            }
        }
        ran += 1;
    }
    eprintln!("{refused} refused, {unplanned} refused at planning, {ran} ran within the limits");
    assert!(refused >= 20 && ran >= 20, "both ends are exercised: {refused} refused, {ran} ran");
}

/// Output folders are replaced whole, and only by one run at a time.
#[test]
fn output_folders_are_replaced_whole_and_locked() {
    use stereo_servo::jobs::staging::{StagedDir, StagingError};
    let root = std::env::temp_dir().join(format!("stereo-servo-staging-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let target = root.join("run");
    std::fs::create_dir_all(target.join("frames")).unwrap();
    std::fs::write(target.join("summary.json"), "old").unwrap();
    // Without --force a folder with results is refused; with it, a run killed before it is
    // complete (dropped without a commit) leaves the old results as they were, and no trace.
    assert!(matches!(StagedDir::begin(&target, false, &[]), Err(StagingError::NotEmpty(_))));
    let staged = StagedDir::begin(&target, true, &[]).unwrap();
    std::fs::write(staged.path().join("summary.json"), "new").unwrap();
    drop(staged);
    assert_eq!(std::fs::read_to_string(target.join("summary.json")).unwrap(), "old");
    assert_eq!(std::fs::read_dir(&root).unwrap().count(), 1, "only the target remains");
    // A complete run replaces the folder whole: the old frames/ does not survive beside it.
    let staged = StagedDir::begin(&target, true, &[]).unwrap();
    std::fs::write(staged.path().join("summary.json"), "new").unwrap();
    assert_eq!(staged.commit().unwrap(), target.canonicalize().unwrap());
    assert_eq!(std::fs::read_to_string(target.join("summary.json")).unwrap(), "new");
    assert!(!target.join("frames").exists());
    // A second run on the same folder, however the path is spelled, is refused while the first
    // writes (the lock is the system's, held by an open file: it goes with its process, however
    // that ends). A lock file that no live process holds, whatever it says, claims nothing.
    let first = StagedDir::begin(&target, true, &[]).unwrap();
    let lock = root.join(".run.lock");
    let spelled = root.join("..").join(root.file_name().unwrap()).join("run");
    let e = StagedDir::begin(&spelled, true, &[]).unwrap_err();
    assert!(matches!(e, StagingError::Locked { .. }) && e.to_string().contains("another run"), "{e}");
    assert!(e.to_string().contains(&format!("process {}", std::process::id())), "{e}");
    drop(first);
    assert!(!lock.exists(), "the lock goes with its run");
    std::fs::write(&lock, std::os::unix::process::parent_id().to_string()).unwrap();
    let taken = StagedDir::begin(&target, true, &[]).expect("a lock file no process holds claims nothing");
    drop(taken);
    assert!(!lock.exists());
    // A sweep folder and a merge's output take the same lock: a second sweep or merge writing
    // there while the first is alive is refused, and writes nothing.
    use stereo_servo::jobs::staging::FolderLock;
    use stereo_servo::jobs::sweep::{self, Sweep};
    let spec = Sweep::parse(
        "name = \"locked\"\nscenario = \"grasp-static\"\nset = [\"vision.source=\\\"ideal\\\"\", \"duration_s=0.5\"]\ntrials = 1\n",
        "locked.toml",
        None,
    )
    .unwrap();
    let no_renderer = || -> Result<stereo_servo::render::Renderer, stereo_servo::render::RenderError> {
        Err(stereo_servo::render::RenderError::NoAdapter { tried: "none: ideal features".into() })
    };
    let sweep_dir = root.join("sweep");
    let sweep_lock = root.join(".sweep.lock");
    let held = FolderLock::take(&sweep_dir).unwrap();
    for dir in
        [sweep_dir.clone(), root.join(".").join("sweep"), root.join("..").join(root.file_name().unwrap()).join("sweep")]
    {
        let e = sweep::execute(&spec, &dir, &sweep::Options::default(), &no_renderer).unwrap_err();
        assert!(e.to_string().contains("being written by another run"), "{}: {e}", dir.display());
        assert!(!sweep_dir.exists(), "a refused sweep writes nothing");
    }
    drop(held);
    sweep::execute(&spec, &sweep_dir, &sweep::Options::default(), &no_renderer).unwrap();
    assert!(!sweep_lock.exists(), "the lock goes with the sweep");
    let held = FolderLock::take(&root.join("merged")).unwrap();
    let e = sweep::merge_shards(std::slice::from_ref(&sweep_dir), &root.join("merged")).unwrap_err();
    assert!(e.to_string().contains("being written by another run"), "{e}");
    assert!(!root.join("merged").exists());
    drop(held);
    std::fs::remove_dir_all(&root).unwrap();
}

/// A full disk is reported as such, with what to do, wherever the program writes.
#[test]
fn a_full_disk_is_reported_as_such() {
    // /dev/full answers every write with ENOSPC, as a full disk does.
    let Ok(mut full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        common::skipped("a_full_disk_is_reported_as_such", "no /dev/full on this system");
        return;
    };
    use std::io::Write;
    let enospc = full.write_all(&[0u8; 4096]).and_then(|_| full.flush()).unwrap_err();
    let said = stereo_servo::io_message(&enospc);
    assert!(said.contains("the disk is full") && said.contains("another disk") && !said.contains("--"), "{said}");
    for kind in [std::io::ErrorKind::StorageFull, std::io::ErrorKind::QuotaExceeded] {
        assert!(stereo_servo::io_message(&std::io::Error::from(kind)).contains("the disk is full"));
    }
    assert!(stereo_servo::io_message(&std::io::Error::from(std::io::ErrorKind::FileTooLarge)).contains("larger"));
    // Other errors keep the system's words.
    let other = std::io::Error::from(std::io::ErrorKind::PermissionDenied);
    assert_eq!(stereo_servo::io_message(&other), other.to_string());
    // The run's log goes through the same words: a run whose log lands on a full disk says so.
    let scenario = stereo_servo::scenario::Scenario::load(
        "grasp-static",
        &["vision.source=\"ideal\"".into(), "duration_s=0.2".into()],
    )
    .unwrap();
    let mut log =
        std::io::BufWriter::with_capacity(16, std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap());
    let options = stereo_servo::jobs::SimulateOptions { log: Some(&mut log), ..Default::default() };
    let Err(e) = stereo_servo::jobs::simulate(&scenario, None, options) else { panic!("a log on a full disk") };
    let e = e.to_string();
    assert!(e.contains("cannot write log.csv") && e.contains("the disk is full"), "{e}");
}

/// No input makes the program allocate or parse out of proportion to the run it describes.
#[test]
fn inputs_out_of_proportion_are_refused() {
    for (set, key) in [
        ("latency_frames=1000000000", "latency_frames"),
        ("latency_frames=51", "latency_frames"),
        ("duration_s=1e9", "duration_s"),
    ] {
        let e = refused(&[set]);
        assert!(e.contains(key), "{set}: {e}");
    }
    let dir = std::env::temp_dir().join(format!("stereo-servo-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A scenario file of 2 MB, and one nested 100 000 lists deep (a parser's recursion).
    let big = dir.join("big.toml");
    std::fs::write(&big, format!("# {}\n", "x".repeat(2 << 20))).unwrap();
    let e = Scenario::load(big.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(e.contains("at most 1048576 bytes"), "{e}");
    let deep = dir.join("deep.toml");
    std::fs::write(&deep, format!("seed = {}{}\n", "[".repeat(100_000), "]".repeat(100_000))).unwrap();
    let e = Scenario::load(deep.to_str().unwrap(), &[]).unwrap_err().to_string();
    // toml's own words: "recursion limit" (0.8), "max recursion depth" (0.9).
    assert!(
        e.contains("recursion limit") || e.contains("max recursion depth"),
        "{}",
        &e[e.len().saturating_sub(300)..]
    );
    // A robot description of 300 links in a chain (its paths from the root cost links × depth).
    let mut urdf = String::from("<robot name=\"long\"><link name=\"l0\"/>");
    for k in 1..300 {
        urdf += &format!(
            "<link name=\"l{k}\"/><joint name=\"j{k}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{k}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>",
            k - 1
        );
    }
    urdf += "</robot>";
    let e = stereo_servo::robot::urdf::parse(&urdf, "long.urdf", 1.0).unwrap_err().to_string();
    assert!(e.contains("300 links") && e.contains("at most 256"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Calibration files in use: the true cameras and the controller's belief from ROS/OpenCV YAML,
/// relative to the scenario's folder; a broken file is an error that names the key and says
/// what is wrong.
#[test]
fn calibration_files_give_the_cameras_and_the_belief() {
    let data = common::data("camera_info.yaml");
    let dir = std::env::temp_dir().join(format!("stereo-servo-calib-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&data, dir.join("cam.yaml")).unwrap();
    let file = dir.join("scenario.toml");
    std::fs::write(&file, "name = \"calibrated\"\n[camera]\ncalibration_file = \"cam.yaml\"\n[calibration]\ncamera_file = \"cam.yaml\"\ndistortion_modelled = false\n").unwrap();
    let sc = Scenario::load(file.to_str().unwrap(), &[]).unwrap();
    let truth = stereo_servo::camera::calib::load(&data).unwrap();
    assert_eq!(sc.camera.intrinsics(), truth, "the true cameras are the file's");
    let believed = sc.controller_camera();
    assert_eq!((believed.fx, believed.cy), (truth.fx, truth.cy));
    assert!(believed.distortion.is_zero(), "distortion_modelled = false drops the file's lens");
    for (set, why) in [
        (format!("calibration.camera_file={:?}", common::data("opencv_calib.yml").display().to_string()), "1280×960"),
        (
            format!("calibration.camera_file={:?}", common::data("calib_missing.yaml").display().to_string()),
            "image_height",
        ),
        ("camera.calibration_file=\"no-such-file.yaml\"".to_string(), "no-such-file.yaml"),
        (format!("calibration.camera_file={:?}", data.display().to_string()), "leave calibration.focal_error"),
    ] {
        let mut overrides = vec![set.clone()];
        if why.starts_with("leave") {
            overrides.push("calibration.focal_error=0.02".into());
        }
        let e = Scenario::load("grasp-static", &overrides).unwrap_err().to_string();
        assert!(e.contains(why) && e.contains("_file"), "{set}: {e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A name from a file names an output folder (out/<name>-NNN): it never makes a path outside it.
#[test]
fn names_from_files_never_make_paths_outside_the_output_folder() {
    use stereo_servo::jobs::sweep::Sweep;
    use stereo_servo::scenario::Scenario;
    for name in ["../../evil", "a/b", ".hidden", "x\\\\y", "", "with space"] {
        let e = Scenario::parse(&format!("name = \"{name}\"\n"), "n.toml", &[]).unwrap_err().to_string();
        assert!(e.contains("n.toml, line 1: name = ") && e.contains("names the output folder"), "{name:?}: {e}");
        let e = Sweep::parse(&format!("name = \"{name}\"\nscenario = \"grasp-static\"\ntrials = 1\n"), "s.toml", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("names the output folder"), "{name:?}: {e}");
    }
    let e = refused(&["name=\"../x\""]);
    assert!(e.contains("(override): name"), "{e}");
    assert!(Scenario::parse("name = \"my-grasp_2.v1\"\n", "n.toml", &[]).is_ok());
    // Whatever a caller builds in code, the default folder stays one component under out/.
    let dir = stereo_servo::jobs::numbered_dir("../../x/y").unwrap();
    assert_eq!(dir.parent(), Some(std::path::Path::new("out")), "{}", dir.display());
    // Taken at once, created empty: removed here.
    std::fs::remove_dir(&dir).unwrap();
}

/// `--force` replaces this program's results and nothing else: an output folder that is, holds
/// or lies in one of a job's inputs is refused (forced or not), and so is forcing a job over a
/// folder that holds a file this program did not write. Whatever is refused is left as it was.
#[test]
fn force_never_deletes_a_users_files() {
    let root = std::env::temp_dir().join(format!("stereo-servo-force-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let scenario_text = "name = \"forced\"\nduration_s = 0.2\n[vision]\nsource = \"ideal\"\n";
    let run_into = |sc: &Scenario, out: &std::path::Path, force: bool| {
        jobs::run(sc, None, Some(out), force, jobs::Outputs::default(), jobs::Hooks::default())
    };
    // A scenario file inside the output folder: refused with and without --force.
    let mine = root.join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    let path = mine.join("forced.toml");
    std::fs::write(&path, scenario_text).unwrap();
    let sc = Scenario::load(path.to_str().unwrap(), &[]).unwrap();
    assert!(sc.inputs.iter().any(|p| p == &path), "{:?}", sc.inputs);
    for force in [false, true] {
        let e = run_into(&sc, &mine, force).unwrap_err().to_string();
        assert!(e.contains("which this job reads") && e.contains("forced.toml"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), scenario_text);
    }
    // The folder that holds it, and one inside it (the scenario's folder is no input, but the
    // folder above holds the file).
    assert!(run_into(&sc, &root, true).unwrap_err().to_string().contains("which this job reads"));
    // A robot description and a calibration file are inputs too.
    let urdf_dir = root.join("robot");
    std::fs::create_dir_all(&urdf_dir).unwrap();
    let urdf = urdf_dir.join("prbt.urdf");
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/prbt.urdf"), &urdf).unwrap();
    let with_urdf = Scenario::load(path.to_str().unwrap(), &[format!("robot.urdf=\"{}\"", urdf.display())]).unwrap();
    let e = run_into(&with_urdf, &urdf_dir, true).unwrap_err().to_string();
    assert!(e.contains("prbt.urdf"), "{e}");
    assert!(urdf.is_file());
    let calib_dir = root.join("calib");
    std::fs::create_dir_all(&calib_dir).unwrap();
    let calib = calib_dir.join("left.yaml");
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/camera_info.yaml"), &calib).unwrap();
    let calibrated =
        Scenario::load(path.to_str().unwrap(), &[format!("camera.calibration_file=\"{}\"", calib.display())]).unwrap();
    let e = run_into(&calibrated, &calib_dir, true).unwrap_err().to_string();
    assert!(e.contains("left.yaml"), "{e}");
    assert!(calib.is_file());
    // A folder of a user's own files is not this program's results: --force is refused and the
    // file survives; an earlier run's folder is replaced.
    let theirs = root.join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), "mine").unwrap();
    std::fs::write(theirs.join("summary.json"), "{}").unwrap();
    let e = run_into(&sc, &theirs, true).unwrap_err().to_string();
    assert!(e.contains("'notes.txt'") && e.contains("none of this program's results"), "{e}");
    assert_eq!(std::fs::read_to_string(theirs.join("notes.txt")).unwrap(), "mine");
    let earlier = root.join("earlier");
    run_into(&sc, &earlier, false).unwrap();
    assert!(run_into(&sc, &earlier, false).is_err(), "a non-empty folder needs --force");
    run_into(&sc, &earlier, true).expect("--force replaces an earlier run's results");
    for name in ["log.csv", "summary.json", "plots"] {
        assert!(earlier.join(name).exists(), "{name}");
    }
    // The comparison and the merge take the same check.
    let e = jobs::compare(&sc, None, Some(&mine), true, jobs::Hooks::default()).unwrap_err().to_string();
    assert!(e.contains("which this job reads"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

/// The CLI's and Python's hints come from the error's type, not its words: each remedy is found
/// through the chain of sources.
#[test]
fn a_remedy_is_read_from_the_error_types() {
    use stereo_servo::jobs::sweep::SweepError;
    use stereo_servo::jobs::{remedy, JobError, Kept, Remedy};
    assert_eq!(remedy(&JobError::NoWorkers), Some(Remedy::Workers));
    assert_eq!(remedy(&JobError::NotSweepResults("x".into())), Some(Remedy::OtherFolderSweepOnly));
    let full = || std::io::Error::from(std::io::ErrorKind::StorageFull);
    let io = JobError::Io { what: "cannot write", path: "x".into(), source: full() };
    assert_eq!(remedy(&io), Some(Remedy::OtherDisk));
    // Two levels down: a sweep that stopped on a trial it could not write.
    let stopped = JobError::SweepStopped {
        source: Box::new(SweepError::Write { path: "t.json".into(), what: "cannot write", source: full() }),
        dir: "out".into(),
        kept: Kept::Finished,
    };
    assert_eq!(remedy(&stopped), Some(Remedy::OtherDisk));
    assert!(stopped.to_string().contains("the disk is full") && stopped.to_string().contains("run it again"));
    let bad = stereo_servo::Scenario::load("grasp-moving", &["camera.fx".to_string()]).unwrap_err();
    assert_eq!(remedy(&bad), Some(Remedy::OverrideSyntax));
    let bad = stereo_servo::Scenario::load("grasp-moving", &["camera.fx=-1".to_string()]).unwrap_err();
    assert_eq!(remedy(&bad), Some(Remedy::FromOverride), "{bad}");
    let permission =
        JobError::Io { what: "cannot write", path: "x".into(), source: std::io::ErrorKind::PermissionDenied.into() };
    assert_eq!(remedy(&permission), None);
    // Through a transparent wrapper, whose source() skips the error it wraps.
    let root = std::env::temp_dir().join(format!("stereo-servo-remedy-{}", std::process::id()));
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("mine.txt"), "a user's file").unwrap();
    let staged = stereo_servo::jobs::staging::StagedDir::begin(&root, false, &[]).map(|_| ()).unwrap_err();
    let wrapped = JobError::from(staged);
    assert_eq!(remedy(&wrapped), Some(Remedy::OtherFolderOrReplace), "{wrapped}");
    let _ = std::fs::remove_dir_all(&root);
}
