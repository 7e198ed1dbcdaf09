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
    let scenario = stereo_servo::scenario::Scenario::load("grasp-static", &overrides).unwrap();
    let finished = stereo_servo::jobs::simulate(&scenario, None, Default::default()).unwrap();
    let streamed = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    assert_eq!(streamed, stereo_servo::record::log::csv(&finished.records));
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

/// A frames run that would write gigabytes says so before it starts; stopped, it leaves no
/// results behind (the folder it was writing does not appear).
#[test]
fn a_huge_frames_run_says_so_before_it_starts() {
    use std::io::BufRead;
    let dir = temp("huge-frames");
    let mut child = bin()
        .args(["run", "grasp-static", "--frames", "--set", "camera.width=4096", "--set", "camera.height=4096"])
        .args([
            "--set",
            "camera.cx=2047.5",
            "--set",
            "camera.cy=2047.5",
            "--set",
            "camera.fx=3800",
            "--set",
            "camera.fy=3800",
        ])
        .arg("--out")
        .arg(&dir)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Should the warning not come, the run is ended after a while instead of running its
    // 450 huge frames to the end.
    let pid = child.id();
    std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_secs(60));
        let _ = std::process::Command::new("kill").arg(pid.to_string()).status();
    });
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let warning = stderr.lines().map_while(Result::ok).take(5).find(|l| l.starts_with("warning: --frames"));
    child.kill().unwrap();
    child.wait().unwrap();
    let warning = warning.expect("a warning before the run");
    assert!(warning.contains("GB") && warning.contains("450 steps"), "{warning}");
    assert!(!dir.exists(), "a stopped run leaves no results folder");
    // What a killed run leaves: its hidden partial folder and lock, which the next run on that
    // folder takes over.
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    for entry in std::fs::read_dir(std::env::temp_dir()).unwrap().map_while(Result::ok) {
        if entry.file_name().to_string_lossy().starts_with(&format!(".{name}.")) {
            let p = entry.path();
            let _ = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        }
    }
}

/// sweep and merge never delete their own inputs or anything that is not theirs, however the
/// paths are spelled: --force replaces only a sweep's results, and merge's output is none of its
/// inputs, holds none and lies in none.
#[test]
fn sweep_and_merge_never_delete_what_is_not_theirs() {
    let root = temp("not-theirs");
    std::fs::create_dir_all(root.join("papers")).unwrap();
    std::fs::write(root.join("papers/thesis.tex"), "mine").unwrap();
    let sweep_file = root.join("tiny.toml");
    std::fs::write(
        &sweep_file,
        "name = \"tiny\"\nscenario = \"grasp-static\"\nset = [\"vision.source=\\\"ideal\\\"\", \"duration_s=0.3\"]\ntrials = 2\n[grid]\n\"calibration.focal_error\" = [0.0, 0.01]\n",
    )
    .unwrap();
    let run = |args: &[&std::ffi::OsStr]| bin().current_dir(&root).args(args).output().unwrap();
    let os = |s: &str| std::ffi::OsString::from(s);
    // --force on a folder of something else: refused, its contents kept (also as ".", or "./papers/..").
    for out in ["papers", ".", "./papers/.."] {
        let o = run(&[&os("sweep"), &os("tiny.toml"), &os("--out"), &os(out), &os("--force")]);
        assert!(!o.status.success(), "{out}");
        let err = String::from_utf8_lossy(&o.stderr);
        // "." holds the sweep file itself: refused for that first.
        let why = if out == "papers" { "something other than a sweep" } else { "is, holds or lies in" };
        assert!(err.contains(why), "{out}: {err}");
        assert_eq!(std::fs::read_to_string(root.join("papers/thesis.tex")).unwrap(), "mine");
    }
    assert!(sweep_file.exists());
    // Two shards, then merges whose output is one of them, spelled otherwise, or holds one.
    for k in 0..2 {
        let shard = format!("{}/2", k);
        let o =
            run(&[&os("sweep"), &os("tiny.toml"), &os("--shard"), &os(&shard), &os("--out"), &os(&format!("s{k}"))]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    std::fs::create_dir_all(root.join("all")).unwrap();
    std::fs::rename(root.join("s1"), root.join("all/s1")).unwrap();
    for out in ["./s0", "s0/../s0", "all"] {
        let o = run(&[&os("merge"), &os("s0"), &os("all/s1"), &os("--out"), &os(out), &os("--force")]);
        assert!(!o.status.success(), "{out}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("is, holds or lies in"), "{out}: {err}");
    }
    assert!(root.join("s0/trials.csv").exists() && root.join("all/s1/trials.csv").exists(), "the shards are intact");
    let o = run(&[&os("merge"), &os("s0"), &os("all/s1"), &os("--out"), &os("merged")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&root).unwrap();
}
