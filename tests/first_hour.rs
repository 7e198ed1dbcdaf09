//! What a new user reads when something is wrong: the override they wrote (not a line of a
//! document they never saw), the folders they named (not a hidden one), the right advice, every
//! adapter there is, the right count of files.

mod common;

use std::path::PathBuf;

use stereo_servo::jobs::{self, sweep};
use stereo_servo::scenario::Scenario;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-servo-first-hour-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn an_unknown_or_mistyped_override_is_reported_as_the_override() {
    for (set, said) in [
        ("camera.nonsense=3", "camera.nonsense = 3: unknown field `nonsense`"),
        ("camera.fx=\"abc\"", "camera.fx = \"abc\": invalid type: string \"abc\""),
    ] {
        let e = Scenario::load("grasp-static", &["seed=2".into(), set.into()]).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("(override)") && text.contains(said), "{set}: {text}");
        assert!(!text.contains("line "), "no line of a merged document: {text}");
        assert!(e.from_override());
    }
    // The file's own unknown key is the file's, at its own line, whatever the overrides.
    let dir = temp("override");
    let file = dir.join("mine.toml");
    std::fs::write(&file, "name = \"mine\"\n\n[camera]\nnonsense = 1\n").unwrap();
    let e = Scenario::load(file.to_str().unwrap(), &["seed=3".into()]).unwrap_err().to_string();
    assert!(e.contains("line 4") && e.contains("nonsense") && !e.contains("(override)"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sweep_and_merge_messages_name_what_the_user_named() {
    let root = temp("sweeps");
    let spec = |name: &str| {
        sweep::Sweep::parse(
            &format!("name = \"{name}\"\nscenario = \"grasp-static\"\nset = [\"vision.source=\\\"ideal\\\"\", \"duration_s=0.3\"]\ntrials = 2\n"),
            "s.toml",
            None,
        )
        .unwrap()
    };
    let no_renderer = || -> Result<stereo_servo::render::Renderer, stereo_servo::render::RenderError> {
        Err(stereo_servo::render::RenderError::NoAdapter { tried: "none: ideal features".into() })
    };
    let options = sweep::Options::default();
    let a = root.join("a");
    jobs::sweep(&spec("a"), None, Some(&a), &options, false, &no_renderer).unwrap();
    // Another sweep into that folder: refused before any trial, with the remedy, and no word of
    // trials kept or resuming.
    let e = jobs::sweep(&spec("b"), None, Some(&a), &options, false, &no_renderer).unwrap_err();
    assert_eq!(jobs::remedy(&e), Some(jobs::Remedy::OtherFolderOrReplace));
    let e = e.to_string();
    assert!(e.contains("holds another sweep") && !e.contains("resume") && !e.contains("kept"), "{e}");
    // A merge of an unfinished shard names the shard, not the hidden folder it writes into.
    let shard = root.join("half");
    let options = sweep::Options { shard: "0/2".parse().unwrap(), ..Default::default() };
    jobs::sweep(&spec("a"), None, Some(&shard), &options, false, &no_renderer).unwrap();
    let e = jobs::merge(std::slice::from_ref(&shard), Some(&root.join("merged")), false).unwrap_err().to_string();
    assert!(e.contains("cannot merge") && e.contains("half") && !e.contains(".partial"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn an_adapter_name_that_matches_nothing_lists_every_adapter() {
    let Some(r) = common::gpu::renderer() else { return };
    let found = r.adapter().to_string();
    let choice = stereo_servo::render::AdapterChoice { backends: None, name: Some("no-such-adapter".into()) };
    let e = stereo_servo::render::open(&choice).map(|_| ()).unwrap_err().to_string();
    // The adapter the default choice opens is among those listed, whichever backend it is on.
    assert!(e.contains(&found), "{found} not in: {e}");
}

#[test]
fn the_frames_warning_counts_the_files_a_step_writes() {
    let w = jobs::Warning::LargeFrames { steps: 10, bytes: 5e9, folder: "out/x".into() };
    let text = w.to_string();
    assert!(text.contains("five images") && text.contains("depth"), "{text}");
}

/// The README's and docs/target-face.svg's words on the corners' order hold in every view: seen
/// from the face's side, 0 → 1 → 2 → 3 has a negative signed area in (u, v), both cameras, every
/// step of runs that look from many angles.
#[test]
fn the_corners_run_as_the_figure_draws_them_in_every_view() {
    let mut views = 0;
    for name in ["grasp-static", "grasp-moving", "rotate-180", "track-circle"] {
        let sc = Scenario::load(name, &["vision.source=\"ideal\"".into()]).unwrap();
        let mut sim = stereo_servo::sim::run::Simulator::new(sc, None, false).unwrap();
        loop {
            let snap = sim.snapshot();
            for eye in 0..2 {
                let p: Vec<(f64, f64)> =
                    (0..4).map(|k| (snap.exact.px[k][2 * eye], snap.exact.px[k][2 * eye + 1])).collect();
                if p.iter().all(|(u, v)| u.is_finite() && v.is_finite()) {
                    let area: f64 = (0..4).map(|i| p[i].0 * p[(i + 1) % 4].1 - p[(i + 1) % 4].0 * p[i].1).sum();
                    assert!(area < 0.0, "{name}, step {}, eye {eye}: signed area {area}", snap.step);
                    views += 1;
                }
            }
            if sim.step(None).unwrap().is_none() {
                break;
            }
        }
    }
    assert!(views > 1000, "{views} views");
}

/// A detector of one's own, from the scene's geometry: the face's corners projected into each
/// camera (unclipped), then spoiled by `spoil(step, phase, corners)`; a corner out of the image
/// is put on its border, as a detector that reads the face cut by the image's edge reports one.
type Spoil<'a> = &'a dyn Fn(usize, stereo_servo::sim::run::Phase, &mut [[f64; 4]; 4]);

fn run_with_own_detector(name: &str, spoil: Spoil) -> stereo_servo::sim::task::RunOutcome {
    use stereo_servo::vision::StereoMeasurement;
    let sc = Scenario::load(name, &["vision.source=\"ideal\"".into()]).unwrap();
    let camera = sc.camera.intrinsics();
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut sim = stereo_servo::sim::run::Simulator::new(sc, None, false).unwrap();
    loop {
        let snap = sim.snapshot();
        let corners = stereo_servo::sim::world::square_corners(snap.target_size, snap.target_fraction);
        let mut px = [[f64::NAN; 4]; 4];
        for (k, c) in corners.iter().enumerate() {
            for eye in 0..2 {
                let in_camera = snap.world_from_cameras[eye].inverse() * snap.world_from_target * c;
                if let Some(p) = camera.project(&in_camera) {
                    px[k][2 * eye] = p.x.clamp(0.0, w - 1.0);
                    px[k][2 * eye + 1] = p.y.clamp(0.0, h - 1.0);
                }
            }
        }
        spoil(snap.step, snap.phase, &mut px);
        let point = |u: f64, v: f64| (u.is_finite() && v.is_finite()).then(|| nalgebra::Point2::new(u, v));
        let m = StereoMeasurement {
            left: std::array::from_fn(|k| point(px[k][0], px[k][1])),
            right: std::array::from_fn(|k| point(px[k][2], px[k][3])),
            ..Default::default()
        };
        if sim.step_given(m, None).unwrap().is_none() {
            break;
        }
    }
    sim.outcome().clone()
}

fn said(o: &stereo_servo::sim::task::RunOutcome, what: &str) -> usize {
    o.events.iter().filter(|(_, e)| e.to_string().contains(what)).count()
}

/// A user's detector that reports the corners of a face cut by the image's border (during the
/// approach, when the face outgrows the image): those images are rejected, the approach goes on
/// on the world track, and the grasp lands within 2 mm.
#[test]
fn a_face_cut_by_the_border_is_rejected_and_the_grasp_holds() {
    let o = run_with_own_detector("grasp-moving", &|_, _, _| {});
    let cut = said(&o, "lies on the image's border");
    assert!(cut > 0, "the run met a cut face: {:?}", o.events);
    assert!(o.result.grasped, "{:?}", o.events);
    let mm = o.result.grasp_position_error_mm.unwrap();
    assert!(mm <= 2.0, "grasp {mm} mm from the cube");
    common::measured("given.border_cut_grasp_mm", mm);
}

/// One frame whose corners all jump 60 px (a detector's glitch) is rejected as a jump no
/// motion explains; the grasp lands within 2 mm.
#[test]
fn a_one_frame_jump_is_rejected_and_the_grasp_holds() {
    use stereo_servo::sim::run::Phase;
    let o = run_with_own_detector("grasp-static", &|step, phase, px| {
        if step == 30 && phase == Phase::Servo {
            px.iter_mut().for_each(|r| {
                r[0] += 60.0;
                r[2] += 60.0;
            });
        }
    });
    assert!(said(&o, "more than the rig and the cube can move it") >= 1, "{:?}", o.events);
    assert!(o.result.grasped, "{:?}", o.events);
    assert!(o.result.grasp_position_error_mm.unwrap() <= 2.0);
    common::measured("given.jump_grasp_mm", o.result.grasp_position_error_mm.unwrap());
}

/// Corners numbered one place off (corner k reported as k + 1): the face is a square, so the
/// servo turns the rig a quarter turn to match the goal image, and the grasp (judged modulo the
/// cube's quarter turns) holds within 2 mm. (`given::diagnose`'s own tests cover the miss that
/// names the numbering.)
#[test]
fn corners_numbered_one_place_off_turn_the_rig_a_quarter_turn_and_the_grasp_holds() {
    let o = run_with_own_detector("grasp-static", &|_, _, px| {
        let original = *px;
        for k in 0..4 {
            px[k] = original[(k + 1) % 4];
        }
    });
    assert!(o.result.grasped, "{:?}", o.events);
    let mm = o.result.grasp_position_error_mm.unwrap();
    assert!(mm <= 2.0, "grasp {mm} mm from the cube: {:?}", o.events);
    common::measured("given.numbered_off_grasp_mm", mm);
}

/// The sweep's success intervals are Wilson's 95 % score intervals: published values
/// (Newcombe 1998, Table I; Wilson 1927), not the formula the code uses.
#[test]
fn the_success_intervals_are_wilsons() {
    use stereo_servo::jobs::sweep::report::wilson;
    for (k, n, lo, hi) in [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (10, 10, 0.7225, 1.0),
        (8, 10, 0.4902, 0.9433),
    ] {
        let (a, b) = wilson(k, n).unwrap();
        assert!((a - lo).abs() < 6e-5 && (b - hi).abs() < 6e-5, "{k}/{n}: ({a:.4}, {b:.4}), published ({lo}, {hi})");
    }
    assert_eq!(wilson(0, 0), None);
}

/// fx and fy are not confused anywhere between a pixel and a depth: with fx ≠ fy and every
/// distortion term, a point of the rig frame projected into both cameras triangulates back to
/// itself, and the normalized coordinates are (u − cx)/fx, (v − cy)/fy (no distortion).
#[test]
fn fx_and_fy_are_not_confused_from_pixels_to_depth() {
    use nalgebra::{Point2, Point3};
    use stereo_servo::camera::{Distortion, Intrinsics, StereoRig};
    let plain = Intrinsics { fx: 600.0, fy: 690.0, ..Intrinsics::default() };
    let n = plain.normalized_from_pixel(Point2::new(319.5 + 60.0, 239.5 + 138.0)).unwrap();
    assert!((n.x - 0.1).abs() < 1e-12 && (n.y - 0.2).abs() < 1e-12, "{n}");
    let lens = Distortion { k1: -0.08, k2: 0.02, p1: 0.003, p2: -0.002, k3: -0.004 };
    let rig = StereoRig::new(Intrinsics { distortion: lens, ..plain }, 0.1).unwrap();
    for p in [Point3::new(0.02, -0.03, 0.4), Point3::new(-0.08, 0.05, 0.7), Point3::new(0.1, 0.09, 0.35)] {
        let (l, r) = rig.project(&p).unwrap();
        let back = rig.triangulate(l, r).unwrap().point_in_rig;
        assert!((back - p).norm() < 1e-9, "{p} → {back}");
    }
}

/// The README's example study (its `toml` block under "Sweeps") starts every one of its trials:
/// each trial's scenario is valid and its start pose reachable, so a user who runs it sees no
/// `invalid` trial.
#[test]
fn the_readmes_example_study_starts_every_trial() {
    use stereo_servo::jobs::sweep::spec::Sweep;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme.find("```toml\nname = \"study\"").expect("the README's example study");
    let text = &readme[start + 8..];
    let text = &text[..text.find("```").unwrap()];
    let sweep = Sweep::parse(text, "README.md", Some(root)).unwrap();
    assert!(sweep.total_trials() >= 90, "{} trials", sweep.total_trials());
    let mut invalid = Vec::new();
    for id in 0..sweep.total_trials() {
        let trial = sweep.trial(id);
        let sc = trial.scenario.unwrap_or_else(|e| panic!("trial {id}: {e}"));
        if let Err(e) = stereo_servo::sim::plan::Plan::new(&sc) {
            invalid.push(format!("trial {id}: {e}"));
        }
    }
    assert!(invalid.is_empty(), "{} of {} trials cannot start: {:?}", invalid.len(), sweep.total_trials(), invalid);
}
