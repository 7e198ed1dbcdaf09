//! Sweeps: trial numbering and seeds, the values a trial gets, shards that merge into the same
//! result as one run, a killed sweep that resumes with every trial exactly once, and bad sweep
//! files.
mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use stereo_servo::jobs::sweep::{self, Shard, Sweep, SweepError, Value};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-servo-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Ideal features (no renderer needed), a few seconds of simulated time.
const TINY: &str = r#"
name = "tiny"
scenario = "grasp-moving"
set = ["vision.source=\"ideal\"", "vision.ideal_noise_px=0.05", "duration_s=5.0"]
seed = 11
trials = 3

[grid]
"calibration.focal_error" = [0.0, 0.03]
controller = ["stereo+rls", "switched+rls"]
"calibration.principal_point_error_px" = [2.0]

[random]
"calibration.baseline_error" = { normal = [0.0, 0.02] }
"task.approach_speed" = { add_uniform = [-0.02, 0.02] }
latency_frames = { uniform = [0.0, 2.0] }
"#;

fn tiny() -> Sweep {
    Sweep::parse(TINY, "tiny.toml", None).unwrap()
}

fn no_renderer() -> Result<stereo_servo::render::Renderer, stereo_servo::render::RenderError> {
    Err(stereo_servo::render::RenderError::NoAdapter {
        tried: "none: these trials use ideal features and never render".into(),
    })
}

#[test]
fn trials_are_numbered_by_cell_and_repeat_with_common_random_numbers() {
    let s = tiny();
    // Axes alphabetical: calibration.focal_error (2) × calibration.principal_point_error_px (1) × controller (2).
    assert_eq!(s.cells.len(), 4);
    assert_eq!(s.total_trials(), 12);
    let keys: Vec<&str> = s.params.iter().map(|p| p.key.as_str()).collect();
    assert_eq!(
        keys,
        [
            "calibration.focal_error",
            "calibration.principal_point_error_px",
            "controller",
            "calibration.baseline_error",
            "latency_frames",
            "task.approach_speed"
        ]
    );
    for id in 0..s.total_trials() {
        let t = s.trial(id);
        assert_eq!((t.cell, t.repeat), (id / 3, id % 3));
        let sc = t.scenario.as_ref().unwrap();
        assert_eq!(sc.seed, t.seed);
        // The grid values of its cell.
        assert_eq!(sc.calibration.focal_error, [0.0, 0.0, 0.03, 0.03][t.cell]);
        assert_eq!(sc.controller.kind.as_str(), ["stereo", "switched"][t.cell % 2]);
        // A length given for a vector: that length, in a direction drawn per repeat.
        let pp = sc.calibration.principal_point_error_px;
        assert!((pp[0].hypot(pp[1]) - 2.0).abs() < 1e-12, "{pp:?}");
        // Integer keys get whole numbers.
        assert!(sc.latency_frames <= 2);
        // A perturbation stays around the base value.
        assert!((sc.task.approach_speed - 0.25).abs() <= 0.02 + 1e-12, "{}", sc.task.approach_speed);
        // Repeat k of every cell: the same seed and the same draws.
        let first = s.trial(t.repeat);
        assert_eq!(t.seed, first.seed);
        assert_eq!(t.values[1], first.values[1]);
        assert_eq!(t.values[3..], first.values[3..]);
    }
    assert_ne!(s.trial(0).seed, s.trial(1).seed);
    assert_ne!(s.trial(0).values[3], s.trial(1).values[3]);
}

#[test]
fn adding_a_parameter_leaves_the_draws_of_the_others_alone() {
    let more = TINY.replace("[random]", "[random]\n\"camera.noise_sigma\" = { uniform = [0.0, 3.0] }");
    let (a, b) = (tiny(), Sweep::parse(&more, "more.toml", None).unwrap());
    let value = |s: &Sweep, id: usize, key: &str| {
        let i = s.params.iter().position(|p| p.key == key).unwrap();
        s.trial(id).values[i].clone()
    };
    for id in 0..a.total_trials() {
        for key in ["calibration.baseline_error", "task.approach_speed", "calibration.principal_point_error_px"] {
            assert_eq!(value(&a, id, key), value(&b, id, key), "{key}, trial {id}");
        }
        assert_eq!(a.trial(id).seed, b.trial(id).seed);
    }
}

#[test]
fn target_speed_scales_the_motion_to_the_peak_speed_asked() {
    let text = r#"
name = "speed"
scenario = "grasp-moving"
trials = 1
[grid]
target_speed = [0.02, 0.08]
"#;
    let s = Sweep::parse(text, "speed.toml", None).unwrap();
    for (id, v) in [(0, 0.02), (1, 0.08)] {
        let m = &s.trial(id).scenario.unwrap().cube.motion;
        assert!((m.peak_speed() - v).abs() < 1e-12);
        // Independently: the largest finite-difference speed of the path over a period.
        let dt = 1e-4;
        let fd = (0..80_000)
            .map(|k| (m.offset((k + 1) as f64 * dt) - m.offset(k as f64 * dt)).norm() / dt)
            .fold(0.0, f64::max);
        assert!((fd - v).abs() < 1e-5 * v.max(1.0), "{fd} vs {v}");
    }
    let on_static = text.replace("grasp-moving", "grasp-static");
    let e = Sweep::parse(&on_static, "speed.toml", None).unwrap_err().to_string();
    assert!(e.contains("static") && e.contains("cube.motion"), "{e}");
}

#[test]
fn one_component_of_a_list_sweeps_alone() {
    let text = r#"
name = "turns"
scenario = "grasp-moving"
trials = 2
[grid]
"task.start_rotation_deg[2]" = [0.0, 90.0]
[random]
"task.start_rotation_deg[0]" = { add_uniform = [-1.0, 1.0] }
"#;
    let s = Sweep::parse(text, "turns.toml", None).unwrap();
    let base = s.base_scenario().task.start_rotation_deg;
    for id in 0..s.total_trials() {
        let trial = s.trial(id);
        let r = trial.scenario.unwrap().task.start_rotation_deg;
        // The swept component takes the cell's value, the drawn one its draw about the base
        // value, and the third keeps the base scenario's.
        assert_eq!(r[2], [0.0, 90.0][trial.cell]);
        assert!((r[0] - base[0]).abs() <= 1.0 && r[0] != base[0]);
        assert_eq!(r[1], base[1]);
        assert_eq!(trial.values[1], sweep::spec::Value::Number(r[0]));
    }
    assert_eq!(
        s.params.iter().flat_map(|p| p.columns()).collect::<Vec<_>>(),
        ["task.start_rotation_deg[2]", "task.start_rotation_deg[0]"]
    );
    for (key, expected) in
        [("task.start_rotation_deg[3]", "not a list with a component 3"), ("seed[0]", "not a list with a component 0")]
    {
        let bad = text.replace("task.start_rotation_deg[2]", key);
        let e = Sweep::parse(&bad, "turns.toml", None).unwrap_err().to_string();
        assert!(e.contains(expected), "{key}: {e}");
    }
    // A component that is itself a list (a dropout's [start, frames]) is no number to sweep.
    let nested =
        "name = \"x\"\nscenario = \"fault-dropout\"\ntrials = 1\n[grid]\n\"faults.dropped_frames[0]\" = [1.0]\n";
    let e = Sweep::parse(nested, "nested.toml", None).unwrap_err().to_string();
    assert!(e.contains("not a number"), "{e}");
}

#[test]
fn bad_sweep_files_say_what_is_wrong() {
    // What each error says, and the line of the key it is about where it is about one.
    let cases: [(&str, &str, Option<usize>); 9] = [
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 0\n", "at least one trial", Some(3)),
        ("name = \"x\"\nscenario = \"nope\"\ntrials = 1\n", "no built-in scenario 'nope'", None),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[grid]\n\"camera.nosie_sigma\" = [1.0]\n", "camera.nosie_sigma' is not a key", Some(5)),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[grid]\n\"camera.noise_sigma\" = []\n", "non-empty list", Some(5)),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[grid]\n\"camera.noise_sigma\" = [-1.0]\n", "camera.noise_sigma", None),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[random]\n\"camera.noise_sigma\" = { gauss = [0, 1] }\n", "normal = [mean, sd]", Some(5)),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[random]\n\"camera.noise_sigma\" = { uniform = [2, 1] }\n", "low ≤ high", Some(5)),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\n[grid]\nlatency_frames = [1.5]\n", "whole number", Some(5)),
        ("name = \"x\"\nscenario = \"grasp-moving\"\ntrials = 1\nspeed = 3\n", "unknown field `speed`", None),
    ];
    for (text, expected, line) in cases {
        let e = Sweep::parse(text, "bad.toml", None).unwrap_err();
        let key_is_located = matches!(&e, SweepError::Invalid { key: Some(_), .. });
        let e = e.to_string();
        assert!(e.contains(expected), "expected '{expected}' in: {e}");
        assert!(e.contains("bad.toml"), "names the file: {e}");
        if let Some(line) = line {
            assert!(key_is_located && e.contains(&format!("bad.toml, line {line}:")), "line {line} in: {e}");
        }
    }
    for s in ["3/3", "1", "a/2", "0/0"] {
        assert!(s.parse::<Shard>().is_err(), "{s}");
    }
    assert_eq!("2/5".parse::<Shard>().unwrap(), Shard { index: 2, count: 5 });
}

#[test]
fn the_built_in_sweeps_parse() {
    // The trial counts the README's "Sweeps" gives for each.
    let want = [
        ("noise", 400),
        ("calibration", 50),
        ("phase", 48),
        ("poses", 810),
        ("robots", 60),
        ("exposure", 400),
        ("sensor", 200),
        ("scene", 240),
    ];
    assert_eq!(sweep::spec::BUILT_IN.len(), want.len(), "a built-in sweep the README does not count");
    for (name, _) in sweep::spec::BUILT_IN {
        let s = Sweep::load(name).unwrap();
        let n = want.iter().find(|(w, _)| w == name).unwrap_or_else(|| panic!("{name}: not in the README")).1;
        assert_eq!(s.total_trials(), n, "{name}");
        assert_eq!(s.base_scenario().name, "grasp-moving");
        for id in 0..s.total_trials() {
            if let Err(e) = s.trial(id).scenario {
                panic!("{name}: trial {id} has no valid scenario: {e}");
            }
        }
    }
}

/// The fields of a CSV line (quoted fields may hold commas).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

fn csv_rows(path: &Path) -> (String, BTreeMap<usize, String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines.map(|l| (l.split(',').next().unwrap().parse().unwrap(), l.to_string())).collect();
    (header, rows)
}

#[test]
fn shards_merge_into_the_same_result_as_one_run() {
    let s = tiny();
    let whole = temp("whole");
    let outcome = sweep::execute(&s, &whole, &sweep::Options { jobs: 2, ..Default::default() }, &no_renderer).unwrap();
    assert!(outcome.complete);
    assert_eq!((outcome.ran, outcome.planned), (12, 12));
    let shards: Vec<PathBuf> = (0..3).map(|k| temp(&format!("shard{k}"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        let o = sweep::execute(
            &s,
            dir,
            &sweep::Options { shard: Shard { index: k, count: 3 }, ..Default::default() },
            &no_renderer,
        )
        .unwrap();
        assert_eq!(o.planned, 4);
        assert!(!o.complete);
        // Shard k holds trials k, k+3, k+6, k+9.
        let (_, rows) = csv_rows(&dir.join("trials.csv"));
        assert_eq!(rows.keys().copied().collect::<Vec<_>>(), (k..12).step_by(3).collect::<Vec<_>>());
    }
    // Merging before every shard is done names what is missing.
    let early = temp("early");
    let e = sweep::merge_shards(&shards[..2], &early).unwrap_err().to_string();
    assert!(e.contains("4 of 12 trials are in none") && e.contains("trials 2, 5, 8, 11"), "{e}");
    let merged = temp("merged");
    sweep::merge_shards(&shards, &merged).unwrap();
    // The same trials.csv, byte for byte (rows are in trial order), and the same cells.csv.
    for f in ["trials.csv", "cells.csv"] {
        let (a, b) = (std::fs::read(whole.join(f)).unwrap(), std::fs::read(merged.join(f)).unwrap());
        assert!(a == b, "{f} differs");
    }
    let (header, rows) = csv_rows(&whole.join("trials.csv"));
    assert_eq!(rows.len(), 12);
    // summary.json names, and the values of the records behind them.
    for col in [
        "trial",
        "seed",
        "calibration.focal_error",
        "calibration.principal_point_error_px[1]",
        "controller",
        "predictor",
        "converged",
        "convergence_time_s",
        "max_tracking_error_px",
        "grasped",
        "grasp_position_error_mm",
        "vision_rms_error_px",
        "status",
        "success",
    ] {
        assert!(header.split(',').any(|h| h == col), "{col} in {header}");
    }
    let records = sweep::exec::load_records(&whole).unwrap();
    for (id, r) in &records {
        let plan = s.trial(*id);
        assert_eq!(r.values, plan.values);
        assert_eq!(r.seed, plan.seed);
        // Rerunning the trial's scenario alone gives the same result.
        if *id % 5 == 0 && r.status == "ok" {
            let sc = plan.scenario.unwrap();
            let f = stereo_servo::jobs::simulate(&sc, None, Default::default()).unwrap();
            let m = r.summary.as_ref().unwrap();
            assert_eq!(m.metrics.convergence_time_s, f.summary.metrics.convergence_time_s);
            assert_eq!(m.metrics.vision_rms_error_px, f.summary.metrics.vision_rms_error_px);
            assert_eq!(m.result.grasped, f.summary.result.grasped);
        }
    }
    // cells.csv: per cell, the success rate and percentiles, recomputed here from trials.csv.
    let (ch, cells) = csv_rows(&whole.join("cells.csv"));
    let ch: Vec<&str> = ch.split(',').collect();
    let col = |name: &str| ch.iter().position(|h| *h == name).unwrap();
    let th: Vec<&str> = header.split(',').collect();
    let tcol = |name: &str| th.iter().position(|h| *h == name).unwrap();
    let mut converged_cells = 0;
    for (cell, line) in &cells {
        let f = fields(line);
        let trials: Vec<Vec<String>> =
            rows.values().map(|l| fields(l)).filter(|t| t[tcol("cell")] == cell.to_string()).collect();
        assert_eq!(f[col("trials")], trials.len().to_string());
        let successes = trials.iter().filter(|t| t[tcol("success")] == "true").count();
        assert_eq!(f[col("successes")], successes.to_string());
        let valid = trials.iter().filter(|t| t[tcol("status")] == "ok").count();
        assert_eq!(f[col("invalid")], (trials.len() - valid).to_string());
        if valid > 0 {
            let rate: f64 = f[col("success_rate")].parse().unwrap();
            assert!((rate - successes as f64 / valid as f64).abs() < 1e-12);
        }
        let mut times: Vec<f64> = trials
            .iter()
            .map(|t| t[tcol("convergence_time_s")].parse::<f64>().unwrap())
            .filter(|x| !x.is_nan())
            .collect();
        times.sort_by(f64::total_cmp);
        converged_cells += usize::from(times.len() == 3);
        if times.len() == 3 {
            assert_eq!(f[col("convergence_time_median_s")].parse::<f64>().unwrap(), times[1]);
            // 90th percentile of three: 80 % of the way from the second to the third.
            let p90 = times[1] + 0.8 * (times[2] - times[1]);
            assert!((f[col("convergence_time_p90_s")].parse::<f64>().unwrap() - p90).abs() < 1e-12);
        }
    }
    assert!(converged_cells >= 2, "the percentile checks ran on {converged_cells} cells");
    for p in [
        "success_vs_calibration_focal_error.png",
        "convergence_vs_calibration_baseline_error.png",
        "retreat_vs_calibration_focal_error.png",
        "path_vs_calibration_focal_error.png",
        "joint_velocity_vs_calibration_baseline_error.png",
    ] {
        assert!(whole.join("plots").join(p).exists(), "{p}");
    }
    // The same trial with another result in two shards is refused, naming both.
    let t0 = std::fs::read_to_string(shards[0].join("trials/00000000.json")).unwrap();
    let mut tampered: serde_json::Value = serde_json::from_str(&t0).unwrap();
    let flipped = !tampered["success"].as_bool().unwrap();
    tampered["success"] = serde_json::Value::Bool(flipped);
    std::fs::write(shards[1].join("trials/00000000.json"), tampered.to_string()).unwrap();
    let e = sweep::merge_shards(&shards, &temp("tampered")).unwrap_err().to_string();
    assert!(e.contains("trial 0 has another result"), "{e}");
    // A second run on the finished folder runs nothing and changes nothing.
    let again = sweep::execute(&s, &whole, &Default::default(), &no_renderer).unwrap();
    assert_eq!((again.ran, again.already_done), (0, 12));
    // A folder of another sweep is refused.
    let other = Sweep::parse(&TINY.replace("seed = 11", "seed = 12"), "other.toml", None).unwrap();
    let e = sweep::execute(&other, &whole, &Default::default(), &no_renderer).unwrap_err().to_string();
    assert!(e.contains("holds another sweep"), "{e}");
    for d in [whole, early, merged].iter().chain(&shards) {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// A worker's renderer, as the command line opens one.
fn open_renderer() -> Result<stereo_servo::render::Renderer, stereo_servo::render::RenderError> {
    stereo_servo::render::open(&stereo_servo::render::AdapterChoice::from_env())
        .map(stereo_servo::render::Renderer::new)
}

#[test]
fn rendered_trials_give_the_same_results_on_one_worker_or_two() {
    let Some(probe) = common::gpu::renderer() else { return };
    drop(probe);
    let text = r#"
name = "rendered"
scenario = "grasp-moving"
set = ["duration_s=0.6"]
trials = 2
[grid]
"camera.noise_sigma" = [0.0, 8.0]
"#;
    let s = Sweep::parse(text, "rendered.toml", None).unwrap();
    let factory = open_renderer;
    let (a, b) = (temp("r1"), temp("r2"));
    sweep::execute(&s, &a, &sweep::Options { jobs: 1, ..Default::default() }, &factory).unwrap();
    sweep::execute(&s, &b, &sweep::Options { jobs: 2, ..Default::default() }, &factory).unwrap();
    let ta = std::fs::read_to_string(a.join("trials.csv")).unwrap();
    assert_eq!(ta, std::fs::read_to_string(b.join("trials.csv")).unwrap());
    let records = sweep::exec::load_records(&a).unwrap();
    assert!(records.values().all(|r| r.status == "ok"), "{ta}");
    // Noise shows in the vision error: the trials really ran on rendered pixels.
    let rms = |id: usize| records[&id].summary.as_ref().unwrap().metrics.vision_rms_error_px.unwrap();
    assert!(rms(2) > rms(0) && rms(0) < 0.1, "{} {}", rms(0), rms(2));
    let _ = (std::fs::remove_dir_all(a), std::fs::remove_dir_all(b));
}

/// Batched trials (a worker stepping several in lock-step, their frames rendered in one
/// submission) give the records of trials run one at a time: runs of different lengths that
/// leave the batch at different steps, and trials that render nothing among them.
#[test]
fn batched_trials_give_the_same_results_as_trials_run_one_at_a_time() {
    let Some(probe) = common::gpu::renderer() else { return };
    drop(probe);
    let text = r#"
name = "batched"
scenario = "grasp-moving"
trials = 1
[grid]
"camera.noise_sigma" = [0.0, 8.0]
"vision.source" = ["pixels", "ideal"]
duration_s = [0.3, 0.6]
"#;
    let s = Sweep::parse(text, "batched.toml", None).unwrap();
    let factory = open_renderer;
    let dirs = [temp("b1"), temp("b2"), temp("b3")];
    for (dir, (jobs, batch)) in dirs.iter().zip([(1, 1), (1, 5), (2, 3)]) {
        sweep::execute(&s, dir, &sweep::Options { jobs, batch, ..Default::default() }, &factory).unwrap();
    }
    let csv = |d: &std::path::Path| std::fs::read_to_string(d.join("trials.csv")).unwrap();
    let one = csv(&dirs[0]);
    assert_eq!(one, csv(&dirs[1]), "a batch of 5 on one worker");
    assert_eq!(one, csv(&dirs[2]), "batches of 3 on two workers");
    let records = sweep::exec::load_records(&dirs[0]).unwrap();
    assert_eq!(records.len(), 8);
    assert!(records.values().all(|r| r.status == "ok"), "{one}");
    let steps: std::collections::BTreeSet<usize> =
        records.values().filter_map(|r| r.summary.as_ref().map(|m| m.steps)).collect();
    assert_eq!(steps.into_iter().collect::<Vec<_>>(), vec![15, 30]);
    for d in dirs {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_killed_sweep_resumes_and_finishes_every_trial_exactly_once() {
    // Long ideal-feature tracking trials (~0.1–0.3 s each), so that the kill lands mid-sweep.
    let dir = temp("killed");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.with_extension("toml");
    std::fs::write(
        &spec,
        r#"
name = "killed"
scenario = "track-circle"
set = ["vision.source=\"ideal\"", "vision.ideal_noise_px=0.05", "duration_s=120.0"]
trials = 6
[grid]
"camera.noise_sigma" = [0.0, 1.0]
"#,
    )
    .unwrap();
    let out = dir.join("out");
    let sweep_cmd = || {
        let mut c = Command::new(env!("CARGO_BIN_EXE_stereo-servo"));
        c.arg("sweep").arg(&spec).arg("--out").arg(&out);
        c
    };
    let mut child =
        sweep_cmd().stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let trials = out.join("trials");
    let count = || {
        std::fs::read_dir(&trials)
            .map(|d| d.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "json")).count())
            .unwrap_or(0)
    };
    let started = std::time::Instant::now();
    while count() < 3 && started.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before: BTreeMap<PathBuf, Vec<u8>> = std::fs::read_dir(&trials)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    assert!(before.len() >= 3 && before.len() < 12, "killed after {} trials: make the trials longer", before.len());
    assert!(!out.join("cells.csv").exists(), "an interrupted sweep writes no cells.csv");
    let resumed = sweep_cmd().output().unwrap();
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(resumed.status.success(), "{stdout}{}", String::from_utf8_lossy(&resumed.stderr));
    assert!(stdout.contains(&format!("{} trials of 12 run", 12 - before.len())), "{stdout}");
    assert!(stdout.contains(&format!("{} already done", before.len())), "{stdout}");
    // The trials finished before the kill were kept as they were, not run again.
    for (p, bytes) in &before {
        assert_eq!(&std::fs::read(p).unwrap(), bytes, "{}", p.display());
    }
    // Every trial exactly once.
    let (_, rows) = csv_rows(&out.join("trials.csv"));
    assert_eq!(rows.keys().copied().collect::<Vec<_>>(), (0..12).collect::<Vec<_>>());
    let text = std::fs::read_to_string(out.join("trials.csv")).unwrap();
    assert_eq!(text.lines().count(), 13);
    assert!(out.join("cells.csv").exists());
    // And the result equals an uninterrupted run's.
    let fresh = dir.join("fresh");
    let mut c = Command::new(env!("CARGO_BIN_EXE_stereo-servo"));
    assert!(c
        .arg("sweep")
        .arg(&spec)
        .arg("--out")
        .arg(&fresh)
        .arg("--jobs")
        .arg("2")
        .output()
        .unwrap()
        .status
        .success());
    assert_eq!(text, std::fs::read_to_string(fresh.join("trials.csv")).unwrap());

    // --force starts the folder over. A stale record (here: one whose success was flipped, as a
    // record written by an older build might differ) is what a plain rerun keeps...
    let record0 = trials.join("00000000.json");
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(&record0).unwrap()).unwrap();
    let success = json["success"].as_bool().unwrap();
    json["success"] = serde_json::Value::Bool(!success);
    let stale = serde_json::to_vec_pretty(&json).unwrap();
    std::fs::write(&record0, &stale).unwrap();
    let kept = sweep_cmd().output().unwrap();
    assert!(kept.status.success());
    assert_ne!(std::fs::read_to_string(out.join("trials.csv")).unwrap(), text, "a plain rerun resumes");
    let stale_csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
    // ...a forced one that is killed midway leaves the earlier results exactly as they were...
    let hidden = || -> Vec<PathBuf> {
        std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(".out."))
            .collect()
    };
    let mut forced = sweep_cmd()
        .arg("--force")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let partial = dir.join(format!(".out.partial-{}", forced.id()));
    let in_partial = || {
        std::fs::read_dir(partial.join("trials"))
            .map(|d| d.filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "json")).count())
            .unwrap_or(0)
    };
    let started = std::time::Instant::now();
    while in_partial() < 3 && started.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(in_partial() < 12, "the forced run finished before the kill: make the trials longer");
    forced.kill().unwrap();
    forced.wait().unwrap();
    assert_eq!(std::fs::read_to_string(out.join("trials.csv")).unwrap(), stale_csv);
    assert_eq!(std::fs::read(&record0).unwrap(), stale);
    assert!(!hidden().is_empty(), "the killed run leaves its lock and partial folder, hidden");
    // ...and one run to the end replaces them as a whole: the stale record is gone, the killed
    // run's lock and partial folder are taken over and removed.
    let replaced = sweep_cmd().arg("--force").output().unwrap();
    assert!(replaced.status.success(), "{}", String::from_utf8_lossy(&replaced.stderr));
    assert_eq!(std::fs::read_to_string(out.join("trials.csv")).unwrap(), text);
    assert_eq!(hidden(), Vec::<PathBuf>::new());
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&spec);
}

#[test]
fn the_sweep_command_never_replaces_what_a_user_has() {
    let dir = temp("cli");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let out =
        Command::new(env!("CARGO_BIN_EXE_stereo-servo")).args(["sweep", "noise", "--out"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("holds something other than a sweep") && e.contains("--force"), "{e}");
    assert_eq!(std::fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine");
    let out =
        Command::new(env!("CARGO_BIN_EXE_stereo-servo")).args(["sweep", "noise", "--shard", "4/4"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("0 ≤ K < N"));
    let out = Command::new(env!("CARGO_BIN_EXE_stereo-servo")).args(["merge"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is this a sweep's output folder"));
    let out = Command::new(env!("CARGO_BIN_EXE_stereo-servo")).arg("sweeps").output().unwrap();
    let listed = String::from_utf8_lossy(&out.stdout);
    assert!(listed.contains("noise") && listed.contains("calibration"), "{listed}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn values_print_as_trials_csv_writes_them() {
    assert_eq!(Value::Number(0.5).to_string(), "0.5");
    assert_eq!(Value::Vector(vec![1.0, -2.5]).to_string(), "[1 -2.5]");
    assert_eq!(sweep::report::quantile(&[3.0, 1.0, 2.0, 4.0], 0.5), Some(2.5));
    assert_eq!(sweep::report::quantile(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.9), Some(4.6));
    assert_eq!(sweep::report::quantile(&[f64::NAN], 0.5), None);
}

#[test]
fn every_built_in_scenario_survives_the_round_trip_a_sweep_folder_stores() {
    // A sweep folder keeps its base scenario resolved (every key written out); merging shards
    // reads it back, so it must parse to the same scenario.
    for (name, _) in stereo_servo::scenario::BUILT_IN {
        let s = stereo_servo::scenario::Scenario::load(name, &[]).unwrap();
        let text = toml::to_string(&toml::Value::try_from(&s).unwrap()).unwrap();
        let back = stereo_servo::scenario::Scenario::parse(&text, "resolved", &[]).unwrap();
        assert_eq!(s, back, "{name}");
    }
}

/// merge refuses trial records its sweep does not define: an id beyond the plan, a seed or
/// values other than the plan's (a record edited, or copied from another sweep's folder).
#[test]
fn merge_refuses_records_the_sweep_does_not_define() {
    let s = tiny();
    let dir = temp("honest");
    sweep::execute(&s, &dir, &sweep::Options { jobs: 2, ..Default::default() }, &no_renderer).unwrap();
    let trials = dir.join("trials");
    let record = |id: usize| std::fs::read_to_string(trials.join(format!("{id:08}.json"))).unwrap();
    let original = record(3);
    let mut cases: Vec<(String, usize, &str)> = Vec::new();
    // A record under an id the sweep does not have.
    let beyond = original.replacen("\"trial\": 3,", "\"trial\": 12,", 1);
    cases.push((beyond, 12, "beyond the sweep's 12 trials"));
    // A seed other than the plan's.
    let v: serde_json::Value = serde_json::from_str(&original).unwrap();
    let mut reseeded = v.clone();
    reseeded["seed"] = serde_json::json!(v["seed"].as_u64().unwrap() + 1);
    cases.push((serde_json::to_string_pretty(&reseeded).unwrap(), 3, "seed"));
    // Values other than the plan's.
    let mut revalued = v.clone();
    revalued["values"][0] = serde_json::json!(0.123);
    cases.push((serde_json::to_string_pretty(&revalued).unwrap(), 3, "parameter values"));
    for (text, id, why) in cases {
        let path = trials.join(format!("{id:08}.json"));
        std::fs::write(&path, &text).unwrap();
        let e = sweep::merge_shards(std::slice::from_ref(&dir), &temp("honest-merged")).unwrap_err().to_string();
        assert!(e.contains("is not a trial of this sweep") && e.contains(why), "{why}: {e}");
        std::fs::write(trials.join("00000003.json"), &original).unwrap();
        if id != 3 {
            std::fs::remove_file(&path).unwrap();
        }
    }
    sweep::merge_shards(std::slice::from_ref(&dir), &temp("honest-merged")).expect("the untouched records merge");
}

/// A grid parameter that is no number (a robot description) has no axis to plot against: each
/// of its values gets lines of its own, and the table lines up however long a cell's name.
#[test]
fn a_grid_of_robots_plots_a_line_per_robot_and_controller() {
    let text = r#"
name = "arms"
scenario = "grasp-moving"
set = ["vision.source=\"ideal\"", "duration_s=2.0"]
trials = 1
[grid]
"robot.urdf" = ["builtin", "builtin:ur_style"]
"calibration.focal_error" = [0.0, 0.02]
controller = ["stereo+world", "switched+world"]
"#;
    let s = Sweep::parse(text, "arms.toml", None).unwrap();
    let dir = temp("arms");
    sweep::execute(&s, &dir, &sweep::Options { jobs: 1, ..Default::default() }, &no_renderer).unwrap();
    let records = sweep::exec::load_records(&dir).unwrap();
    assert!(records.values().all(|r| r.status == "ok"));
    let p = s.params.iter().position(|p| p.key == "calibration.focal_error").unwrap();
    let curves = sweep::report::curves(&s, p, &records);
    let labels: Vec<&str> = curves.success.iter().map(|(l, _)| l.as_str()).collect();
    assert_eq!(
        labels,
        [
            "stereo+world robot.urdf=builtin",
            "stereo+world robot.urdf=builtin:ur_style",
            "switched+world robot.urdf=builtin",
            "switched+world robot.urdf=builtin:ur_style"
        ]
    );
    assert!(curves.success.iter().all(|(_, pts)| pts.len() == 2), "two focal errors on each line");
    let table = sweep::report::cells_table(&s, &records);
    let columns: Vec<usize> = table.lines().map(|l| l.chars().count()).collect();
    assert!(columns.iter().all(|&n| n == columns[0]), "{table}");
    let _ = std::fs::remove_dir_all(dir);
}
