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
                let p: Vec<(f64, f64)> = (0..4).map(|k| (snap.exact.px[k][2 * eye], snap.exact.px[k][2 * eye + 1])).collect();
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
