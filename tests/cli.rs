//! The command line as a user meets it: errors that say what is wrong, outputs never overwritten.
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stereo-servo"))
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-servo-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn scenarios_lists_the_built_ins() {
    let out = bin().arg("scenarios").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in ["grasp-moving", "grasp-static", "rotate-180", "free-camera"] {
        assert!(text.contains(name), "{text}");
    }
}

#[test]
fn a_run_writes_its_outputs_and_never_overwrites_them() {
    let dir = temp("run");
    let run = |extra: &[&str]| {
        let mut c = bin();
        c.args(["run", "grasp-static", "--set", "duration_s=0.2", "--set", "vision.source=\"ideal\"", "--out"])
            .arg(&dir);
        c.args(extra);
        c.output().unwrap()
    };
    let first = run(&[]);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    for f in ["log.csv", "summary.json", "plots/feature_error.png"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // The streamed log equals the library's log of the same run, byte for byte.
    let overrides = ["duration_s=0.2".to_string(), "vision.source=\"ideal\"".to_string()];
    let scenario = stereo_servo::sim::scenario::Scenario::load("grasp-static", &overrides).unwrap();
    let finished = stereo_servo::sim::driver::run(&scenario, None, Default::default()).unwrap();
    let streamed = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    assert_eq!(streamed, stereo_servo::sim::output::csv(&finished.records));
    assert!(!dir.join("log.csv.tmp").exists());
    let before = std::fs::read(dir.join("summary.json")).unwrap();
    let second = run(&[]);
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("exists") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(dir.join("summary.json")).unwrap(), before, "the first result is untouched");
    assert!(run(&["--force"]).status.success());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_gives_a_clear_error_and_a_non_zero_exit() {
    let cases: [(&[&str], &str); 4] = [
        (&["run", "no-such-scenario"], "built-ins"),
        (&["run", "grasp-static", "--set", "camera.fx"], "KEY=VALUE"),
        (&["run", "grasp-static", "--set", "camera.fx=-3"], "camera.fx"),
        (&["run", "grasp-static", "--set", "cube.motion={ kind = \"teleport\" }"], "teleport"),
    ];
    for (args, expected) in cases {
        let out = bin().args(args).args(["--out"]).arg(temp("bad")).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn an_unwritable_output_folder_is_reported_before_the_run() {
    // A path below a regular file can never be created.
    let file = temp("file");
    std::fs::write(&file, b"not a folder").unwrap();
    let out = bin()
        .args(["run", "grasp-static", "--set", "vision.source=\"ideal\"", "--out"])
        .arg(file.join("sub"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot create output folder"), "{err}");
    std::fs::remove_file(&file).unwrap();
}
