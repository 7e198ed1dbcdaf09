//! The third adversarial round's classes of defects, one test (or more) a class: inputs that
//! crash, work sized before it is bounded, `--force` and a job's inputs, races for a folder, what
//! is found before the work, numbers that overflow, contradictions, messages, leftovers. Each
//! goes through the one place that fixes its class (the bounded reader of `files`, the staging
//! of `jobs::staging`, the sweep's parser), so a new input or command inherits the fix.

mod common;

use std::path::{Path, PathBuf};

use stereo_servo::jobs::{self, staging::StagedDir};
use stereo_servo::scenario::Scenario;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stereo-servo-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn mkfifo(path: &Path) {
    let ok = std::process::Command::new("mkfifo").arg(path).status().unwrap().success();
    assert!(ok, "mkfifo {}", path.display());
}

fn ideal(name: &str) -> Scenario {
    Scenario::parse(&format!("name = \"{name}\"\nduration_s = 0.2\n[vision]\nsource = \"ideal\"\n"), "t.toml", &[])
        .unwrap()
}

fn run_into(sc: &Scenario, out: &Path, force: bool) -> Result<PathBuf, jobs::JobError> {
    jobs::run(sc, None, Some(out), force, jobs::Outputs::default(), jobs::Hooks::default()).map(|r| r.0)
}

/// Class 1: nesting deep enough to overflow a parser's stack, in a robot description and in a
/// COLLADA mesh it names, is refused before the parser sees it, on a thread with a stack far
/// smaller than a sweep worker's (so nothing recursive runs on it).
#[test]
fn deep_nesting_in_descriptions_and_meshes_is_refused_not_a_crash() {
    let dir = temp("nesting");
    let deep = |n: usize, tag: &str| format!("{}{}", format!("<{tag}>").repeat(n), format!("</{tag}>").repeat(n));
    let urdf = format!("<robot name=\"r\"><link name=\"a\">{}</link></robot>", deep(100_000, "visual"));
    let mesh_urdf = "<robot name=\"r\"><link name=\"a\"><visual><geometry><mesh filename=\"deep.dae\"/></geometry>\
                     </visual></link></robot>";
    std::fs::write(dir.join("deep.urdf"), &urdf).unwrap();
    std::fs::write(dir.join("mesh.urdf"), mesh_urdf).unwrap();
    std::fs::write(
        dir.join("deep.dae"),
        format!("<?xml version=\"1.0\"?><COLLADA>{}</COLLADA>", deep(100_000, "node")),
    )
    .unwrap();
    let d = dir.clone();
    let errors = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || {
            let options = stereo_servo::robot::MeshOptions::default();
            [
                stereo_servo::robot::urdf::load(&d.join("deep.urdf"), 1.0, &options).map(|_| ()).unwrap_err(),
                stereo_servo::robot::urdf::load(&d.join("mesh.urdf"), 1.0, &options).map(|_| ()).unwrap_err(),
            ]
            .map(|e| e.to_string())
        })
        .unwrap()
        .join()
        .expect("no stack overflow");
    for e in &errors {
        assert!(e.contains("nested more than 100 deep"), "{e}");
    }
    assert!(errors[1].contains("deep.dae"), "{}", errors[1]);
    // The same description through a scenario: a clear error when it is read or when the run
    // starts, never a crash.
    let sets =
        [format!("robot.urdf={:?}", dir.join("deep.urdf").display().to_string()), "vision.source=\"ideal\"".into()];
    let e = match Scenario::load("grasp-static", &sets) {
        Err(e) => e.to_string(),
        Ok(sc) => jobs::simulate(&sc, None, jobs::SimulateOptions::default()).map(|_| ()).unwrap_err().to_string(),
    };
    assert!(e.contains("nested more than 100 deep"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Class 2: an input that is a device or a FIFO is refused by what it is, at once (a FIFO
/// with no writer would block a plain read forever; a device reports 0 bytes and yields
/// gigabytes); a sweep naming more cells than memory holds is refused before one is built.
#[test]
fn devices_fifos_and_huge_grids_are_refused_before_any_work() {
    let dir = temp("devices");
    let fifo = dir.join("fifo.toml");
    mkfifo(&fifo);
    let started = std::time::Instant::now();
    let e = Scenario::load(fifo.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(e.contains("a FIFO"), "{e}");
    for set in [
        "robot.urdf=\"/dev/zero\"".to_string(),
        format!("robot.urdf={:?}", fifo.display().to_string()),
        format!("camera.calibration_file={:?}", fifo.display().to_string()),
        "camera.calibration_file=\"/dev/zero\"".to_string(),
    ] {
        let e = match Scenario::load("grasp-static", &[set.clone(), "vision.source=\"ideal\"".into()]) {
            Err(e) => e.to_string(),
            Ok(sc) => jobs::simulate(&sc, None, jobs::SimulateOptions::default()).map(|_| ()).unwrap_err().to_string(),
        };
        assert!(e.contains("a FIFO") || e.contains("a device"), "{set}: {e}");
    }
    // A mesh that is a FIFO is not "missing": it is a FIFO.
    std::fs::write(
        dir.join("fifo-mesh.urdf"),
        "<robot name=\"r\"><link name=\"a\"><visual><geometry><mesh filename=\"m.stl\"/></geometry></visual></link></robot>",
    )
    .unwrap();
    mkfifo(&dir.join("m.stl"));
    let options = stereo_servo::robot::MeshOptions::default();
    let e = stereo_servo::robot::urdf::load(&dir.join("fifo-mesh.urdf"), 1.0, &options).map(|_| ()).unwrap_err();
    assert!(e.to_string().contains("a FIFO") && !e.to_string().contains("missing"), "{e}");
    // eval's tables and a sweep's stored files.
    let e = stereo_servo::jobs::eval::evaluate(&common::data("dataset-grasp-static"), &fifo).unwrap_err().to_string();
    assert!(e.contains("a FIFO"), "{e}");
    assert!(started.elapsed().as_secs() < 30, "nothing waited on a FIFO");
    // Eight grid axes of 300 values each name 6.6e19 cells in under 6 KB of sweep file.
    let mut text = String::from("name = \"huge\"\nscenario = \"grasp-static\"\ntrials = 1\n[grid]\n");
    for (k, key) in ["camera.noise_sigma", "seed", "calibration.focal_error", "calibration.baseline_error"]
        .iter()
        .chain(&["task.start_offset[0]", "task.start_offset[1]", "task.start_offset[2]", "cube.size_m"])
        .enumerate()
    {
        let values: Vec<String> = (0..300).map(|i| format!("{}", 0.0001 * (i + 1) as f64 + k as f64 * 1e-7)).collect();
        let values = if *key == "seed" {
            (0..300).map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
        } else {
            values.join(", ")
        };
        text += &format!("\"{key}\" = [{values}]\n");
    }
    let started = std::time::Instant::now();
    let e = stereo_servo::jobs::sweep::Sweep::parse(&text, "huge.toml", None).unwrap_err().to_string();
    assert!(e.contains("more than") && e.contains("split the sweep"), "{e}");
    assert!(started.elapsed().as_secs() < 10, "refused before the cells are built");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Class 3: `--force` never deletes an input: a sweep's base scenario and what it names are
/// inputs as the sweep file is; a folder whose names are all result names but that holds no
/// file only a job writes is not this program's results.
#[test]
fn force_refuses_every_input_and_every_folder_that_is_not_results() {
    let root = temp("force");
    // A sweep's own stored base scenario used as the base of a new sweep into that folder.
    let sweep_file = root.join("s.toml");
    std::fs::write(
        &sweep_file,
        "name = \"s\"\nscenario = \"grasp-static\"\nset = [\"vision.source=\\\"ideal\\\"\", \"duration_s=0.2\"]\ntrials = 1\n",
    )
    .unwrap();
    let no_renderer = || -> Result<stereo_servo::render::Renderer, stereo_servo::render::RenderError> {
        Err(stereo_servo::render::RenderError::NoAdapter { tried: "none: ideal features".into() })
    };
    let options = jobs::sweep::Options::default();
    let spec = jobs::sweep::Sweep::load(sweep_file.to_str().unwrap()).unwrap();
    let first = root.join("first");
    jobs::sweep(&spec, Some(&sweep_file), Some(&first), &options, false, &no_renderer).unwrap();
    let again = root.join("again.toml");
    std::fs::write(&again, "name = \"again\"\nscenario = \"first/base-scenario.toml\"\ntrials = 1\n").unwrap();
    let base = first.join("base-scenario.toml");
    let before = std::fs::read(&base).unwrap();
    let spec = jobs::sweep::Sweep::load(again.to_str().unwrap()).unwrap();
    assert!(spec.inputs().iter().any(|p| p.ends_with("first/base-scenario.toml")), "{:?}", spec.inputs());
    let e = jobs::sweep(&spec, Some(&again), Some(&first), &options, true, &no_renderer).unwrap_err().to_string();
    assert!(e.contains("which this job reads") && e.contains("base-scenario.toml"), "{e}");
    assert_eq!(std::fs::read(&base).unwrap(), before);
    // A calibration file the sweep's base sets, and a robot description its cells name.
    let calib = root.join("calib");
    std::fs::create_dir_all(&calib).unwrap();
    std::fs::copy(common::data("camera_info.yaml"), calib.join("cam.yaml")).unwrap();
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/prbt.urdf"), calib.join("arm.urdf")).unwrap();
    let cells = root.join("cells.toml");
    let text = |cam: bool| {
        let set = if cam {
            format!(
                "set = [{:?}]\n",
                format!("camera.calibration_file={:?}", calib.join("cam.yaml").display().to_string())
            )
        } else {
            String::new()
        };
        format!(
            "name = \"cells\"\nscenario = \"grasp-static\"\ntrials = 1\n{set}[grid]\n\"robot.urdf\" = [\"builtin:prbt\", {:?}]\n",
            calib.join("arm.urdf").display().to_string()
        )
    };
    for (cam, file) in [(true, "cam.yaml"), (false, "arm.urdf")] {
        std::fs::write(&cells, text(cam)).unwrap();
        let spec = jobs::sweep::Sweep::load(cells.to_str().unwrap()).unwrap();
        let e = jobs::sweep(&spec, Some(&cells), Some(&calib), &options, true, &no_renderer).unwrap_err().to_string();
        assert!(e.contains("which this job reads") && e.contains(file), "{e}");
    }
    assert!(calib.join("cam.yaml").is_file() && calib.join("arm.urdf").is_file());
    // A user's folder of plots/ and frames/: every name is one a job writes, but nothing in it
    // says a job wrote it.
    let theirs = root.join("theirs");
    std::fs::create_dir_all(theirs.join("plots")).unwrap();
    std::fs::create_dir_all(theirs.join("frames")).unwrap();
    std::fs::write(theirs.join("plots/figure-3.png"), "mine").unwrap();
    let e = run_into(&ideal("theirs"), &theirs, true).unwrap_err().to_string();
    assert!(e.contains("not this program's results"), "{e}");
    assert_eq!(std::fs::read_to_string(theirs.join("plots/figure-3.png")).unwrap(), "mine");
    // eval: an output folder that is the dataset, or holds the detections file.
    let dataset = root.join("dataset");
    std::fs::create_dir_all(&dataset).unwrap();
    for f in ["dataset.json", "frames.csv", "corners.csv", "detections.csv"] {
        std::fs::copy(common::data("dataset-grasp-static").join(f), dataset.join(f)).unwrap();
    }
    let pairs = [(dataset.clone(), dataset.join("detections.csv"))];
    for out in [dataset.clone(), root.clone()] {
        let e = jobs::eval::eval(&pairs, Some(&out), true).unwrap_err().to_string();
        assert!(e.contains("which this job reads"), "{e}");
    }
    assert!(dataset.join("detections.csv").is_file());
    std::fs::remove_dir_all(&root).unwrap();
}

/// Class 4: one lock protocol (the system's lock on a file beside the folder): of writers that
/// race for a folder, exactly one wins, every time; a lock whose holder has not yet written its
/// id is still held; jobs without an output folder that start together take different numbers.
#[test]
fn writers_racing_for_a_folder_never_both_win() {
    use stereo_servo::jobs::staging::{FolderLock, Out};
    let root = temp("race");
    for round in 0..50 {
        let target = root.join(format!("run-{round}"));
        let (start, tried) = (std::sync::Barrier::new(8), std::sync::Barrier::new(8));
        let won: Vec<bool> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    s.spawn(|| {
                        start.wait();
                        let lock = FolderLock::take(&target);
                        // Held until every writer has tried, as a job holds it while it writes.
                        tried.wait();
                        lock.is_ok()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(won.iter().filter(|w| **w).count(), 1, "round {round}: {won:?}");
    }
    // A lock file emptied (as when its holder has created it but not yet written its id) is
    // still held: the second writer is refused, not let in.
    let target = root.join("held");
    let held = FolderLock::take(&target).unwrap();
    std::fs::write(root.join(".held.lock"), "").unwrap();
    let e = FolderLock::take(&target).unwrap_err().to_string();
    assert!(e.contains("another run"), "{e}");
    drop(held);
    FolderLock::take(&target).expect("released with its holder");
    // Numbered folders: eight jobs started at once, eight folders, in each of 20 rounds (each
    // round's jobs also race the earlier rounds' commits for the numbers).
    let stem = format!("hostile-race-{}", std::process::id());
    let mut dirs: Vec<PathBuf> = Vec::new();
    for _ in 0..20 {
        let barrier = std::sync::Barrier::new(8);
        let round: Vec<PathBuf> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        let staged = StagedDir::begin_out(Out::Numbered(&stem), false, &[]).unwrap();
                        std::fs::write(staged.path().join("summary.json"), "{}").unwrap();
                        staged.commit().unwrap()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        dirs.extend(round);
    }
    let distinct: std::collections::BTreeSet<_> = dirs.iter().collect();
    assert_eq!(distinct.len(), 160, "{dirs:?}");
    assert!(dirs.iter().all(|d| d.join("summary.json").is_file()));
    // A numbered job that fails to start leaves no empty folder behind.
    let refused = StagedDir::begin_out(Out::Numbered(&stem), false, &[PathBuf::from("out")]);
    assert!(refused.is_err());
    for d in &dirs {
        std::fs::remove_dir_all(d).unwrap();
    }
    let left: Vec<_> = std::fs::read_dir("out")
        .unwrap()
        .map_while(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(&stem))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Class 5: an output folder that could not be replaced at the end (a link to nothing, a file,
/// a mount point) is refused before the run, not after it.
#[test]
fn an_output_that_cannot_be_replaced_is_refused_before_the_run() {
    let root = temp("unreplaceable");
    let dangling = root.join("dangling");
    std::os::unix::fs::symlink(root.join("nowhere"), &dangling).unwrap();
    let file = root.join("file");
    std::fs::write(&file, "x").unwrap();
    // Any mount point of this system: /dev/shm and /proc are on nearly every Linux.
    let mount = ["/dev/shm", "/proc", "/sys", "/dev"]
        .iter()
        .map(Path::new)
        .find(|p| {
            use std::os::unix::fs::MetadataExt;
            let (Ok(m), Some(Ok(parent))) = (std::fs::metadata(p), p.parent().map(std::fs::metadata)) else {
                return false;
            };
            m.dev() != parent.dev()
        })
        .expect("a mount point");
    let mut sc = ideal("unreplaceable");
    // Long enough that a check after the run would be seen to come late.
    sc.duration_s = 30.0;
    for (out, why) in [(dangling.as_path(), "a link to nothing"), (&file, "is a file"), (mount, "mount point")] {
        let started = std::time::Instant::now();
        let e = run_into(&sc, out, true).unwrap_err().to_string();
        assert!(e.contains(why), "{}: {e}", out.display());
        assert!(started.elapsed().as_secs_f64() < 2.0, "refused before the run: {:?}", started.elapsed());
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// Class 6: numbers that overflow: a detection off by ~1e308 px counts in the statistics and
/// fails every limit; a draw that could leave the floats is refused when the sweep is read; a
/// huge finite twist moves the rig at its limit.
#[test]
fn overflowing_numbers_are_counted_refused_or_saturated() {
    let root = temp("overflow");
    let dataset = common::data("dataset-grasp-static");
    let det = root.join("det.csv");
    std::fs::write(&det, "frame,camera,corner,u,v\n0,left,0,1.7e308,1.7e308\n0,left,1,-1.7e308,1e308\n").unwrap();
    let (report, _) = stereo_servo::jobs::eval::evaluate(&dataset, &det).unwrap();
    assert_eq!(report.errors.count, 2, "{:?}", report.errors);
    assert_eq!(report.errors.max_px, Some(f64::MAX));
    assert!(report.errors.rms_px.is_some_and(|r| r.is_finite() && r > 1e307), "{:?}", report.errors);
    let limits = stereo_servo::jobs::eval::Thresholds { max_rms_px: Some(1.0), ..Default::default() };
    assert!(!limits.missed(&report).is_empty(), "the limit fails");
    for (draw, ok) in [
        ("{ uniform = [-1e308, 1e308] }", false),
        ("{ normal = [0.0, 1e307] }", false),
        ("{ log_uniform = [1.0, 1.7e308] }", true),
        ("{ add_normal = [0.0, 1e307] }", false),
        ("{ uniform = [-1e300, 1e300] }", true),
    ] {
        let text = format!(
            "name = \"o\"\nscenario = \"grasp-static\"\ntrials = 20\n[random]\n\"camera.noise_sigma\" = {draw}\n"
        );
        let parsed = stereo_servo::jobs::sweep::Sweep::parse(&text, "o.toml", None);
        match (parsed, ok) {
            (Err(e), false) => assert!(e.to_string().contains("largest a float holds"), "{draw}: {e}"),
            (Ok(sweep), true) => {
                // Every draw is a finite number that a trial record can hold.
                for id in 0..20 {
                    let plan = sweep.trial(id);
                    for v in &plan.values {
                        if let stereo_servo::jobs::sweep::Value::Number(x) = v {
                            assert!(x.is_finite(), "{draw}: {x}");
                        }
                    }
                }
            }
            (r, _) => panic!("{draw}: {:?}", r.map(|_| ())),
        }
    }
    let twist = nalgebra::Vector6::new(1e300, 1e300, 1e300, 0.0, 0.0, -1e300);
    let t = stereo_servo::servo::joints::saturate_twist(&twist, 0.25, 1.0);
    assert!((t.fixed_rows::<3>(0).norm() - 0.25).abs() < 1e-12, "{t}");
    assert!(t.fixed_rows::<3>(3).norm() <= 1.0 + 1e-12, "{t}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Class 7: two keys of a sweep for one value are refused, naming both.
#[test]
fn overlapping_sweep_keys_are_refused() {
    for (a, b) in [("controller", "controller.kind"), ("task.start_rotation_deg", "task.start_rotation_deg[1]")] {
        let value = |k: &str| match k {
            "controller" => "[\"stereo\", \"switched\"]",
            "controller.kind" => "[\"mono\"]",
            "task.start_rotation_deg" => "[5.0, 10.0]",
            _ => "[1.0, 2.0]",
        };
        for random_b in [false, true] {
            let b_line = if random_b && b.contains('[') {
                format!("[random]\n\"{b}\" = {{ uniform = [0.0, 1.0] }}\n")
            } else {
                format!("\"{b}\" = {}\n", value(b))
            };
            let text = format!(
                "name = \"o\"\nscenario = \"grasp-static\"\ntrials = 1\n[grid]\n\"{a}\" = {}\n{b_line}",
                value(a)
            );
            let e = match stereo_servo::jobs::sweep::Sweep::parse(&text, "o.toml", None) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("{a} with {b} accepted"),
            };
            assert!(e.contains(a) && e.contains(b) && e.contains("set one of them"), "{a} / {b}: {e}");
        }
    }
}

/// Class 9: what a user reads: a full disk named with its file (datasets, plots, eval); a
/// 250-byte folder name; a BOM in a CSV header; a tampered dataset; duplicate names in a
/// description.
#[test]
fn messages_name_the_file_and_the_fault() {
    let root = temp("messages");
    if Path::new("/dev/full").exists() {
        // eval's files: eval.json goes through its temporary file, which here is the full disk.
        let out = root.join("eval");
        std::fs::create_dir_all(&out).unwrap();
        std::os::unix::fs::symlink("/dev/full", out.join("eval.json.tmp")).unwrap();
        let data = common::data("dataset-grasp-static");
        let (report, scored) = stereo_servo::jobs::eval::evaluate(&data, &data.join("detect.csv")).unwrap();
        let e = stereo_servo::jobs::eval::write(&out, &report, &scored).unwrap_err();
        let said = stereo_servo::io_message(&e);
        assert!(said.contains("the disk is full") && said.contains("eval.json"), "{said}");
        // A run's plots.
        let sc = ideal("plots");
        let finished = jobs::simulate(&sc, None, jobs::SimulateOptions::default()).unwrap();
        let dir = root.join("run");
        std::fs::create_dir_all(dir.join("plots")).unwrap();
        std::os::unix::fs::symlink("/dev/full", dir.join("plots/features_left.png")).unwrap();
        let e = jobs::write_plots(&dir, &sc, &finished).unwrap_err().to_string();
        assert!(e.contains("the disk is full") && e.contains(".png"), "{e}");
        // A dataset's tables (and the log, and the animation) stream through one writer whose
        // every error names its file.
        let ds = root.join("ds");
        std::fs::create_dir_all(&ds).unwrap();
        std::os::unix::fs::symlink("/dev/full", ds.join("frames.csv")).unwrap();
        let mut w = stereo_servo::record::NamedFile::create(&ds.join("frames.csv")).unwrap();
        use std::io::Write;
        let e = w.write_all(&[b'x'; 100_000]).and_then(|_| w.finish()).unwrap_err();
        let said = stereo_servo::io_message(&e);
        assert!(said.contains("the disk is full") && said.contains("frames.csv"), "{said}");
    }
    // A folder name of 250 bytes is legal; its lock and staging names still fit.
    let long = root.join("l".repeat(250));
    let staged = StagedDir::begin(&long, false, &[]).unwrap();
    std::fs::write(staged.path().join("summary.json"), "{}").unwrap();
    assert!(staged.commit().unwrap().join("summary.json").is_file());
    // A BOM before a detections file's header (as Excel writes one).
    let data = common::data("dataset-grasp-static");
    let plain = std::fs::read_to_string(data.join("detect.csv")).unwrap();
    let bom = root.join("bom.csv");
    std::fs::write(&bom, format!("\u{feff}{plain}")).unwrap();
    let (with_bom, _) = stereo_servo::jobs::eval::evaluate(&data, &bom).unwrap();
    let (without, _) = stereo_servo::jobs::eval::evaluate(&data, &data.join("detect.csv")).unwrap();
    assert_eq!(with_bom.errors, without.errors);
    // A tampered dataset: each change is an error on its line, never a silent score.
    let corners = std::fs::read_to_string(data.join("corners.csv")).unwrap();
    let frames = std::fs::read_to_string(data.join("frames.csv")).unwrap();
    let second_corner_row = corners.lines().nth(1).unwrap().to_string();
    for (file, tampered, why) in [
        ("corners.csv", format!("{corners}{second_corner_row}\n"), "given twice"),
        ("corners.csv", corners.replacen("\n0,left,0,", "\n-1,left,0,", 1), "frame -1"),
        ("corners.csv", corners.replacen("visible", "Visible", 1), "visibility 'Visible'"),
        ("corners.csv", corners.replacen("\n0,left,0,", "\nnan,left,0,", 1), "frame nan"),
        ("frames.csv", frames.replacen("\n0,0,servo", "\nnan,0,servo", 1), "frame nan"),
        ("frames.csv", frames.replacen(",servo,", ",Servo,", 1), "phase 'Servo'"),
    ] {
        let ds = root.join("tampered");
        let _ = std::fs::remove_dir_all(&ds);
        std::fs::create_dir_all(&ds).unwrap();
        for f in ["dataset.json", "frames.csv", "corners.csv"] {
            std::fs::copy(data.join(f), ds.join(f)).unwrap();
        }
        std::fs::write(ds.join(file), &tampered).unwrap();
        let e = stereo_servo::jobs::eval::evaluate(&ds, &data.join("detect.csv")).unwrap_err().to_string();
        assert!(e.contains(why) && e.contains(file) && e.contains("line"), "{why}: {e}");
    }
    // A loop of links is not "no such file"; "." is no folder a job can replace; a quoted value
    // that is not TOML is not kept as its own text.
    std::os::unix::fs::symlink(root.join("b.toml"), root.join("a.toml")).unwrap();
    std::os::unix::fs::symlink(root.join("a.toml"), root.join("b.toml")).unwrap();
    let e = Scenario::load(root.join("a.toml").to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(e.contains("symbolic links") && !e.contains("no such file"), "{e}");
    let e = StagedDir::begin(Path::new("."), true, &[]).unwrap_err().to_string();
    assert!(e.contains("names no folder of its own"), "{e}");
    let e = Scenario::load("grasp-static", &["description=\"unterminated".into()]).unwrap_err().to_string();
    assert!(e.contains("not TOML"), "{e}");
    // Duplicate names in a robot description are named as such.
    let joint = |name: &str, parent: &str, child: &str| {
        format!(
            "<joint name=\"{name}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>"
        )
    };
    let links = "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>";
    for (urdf, why) in [
        (
            format!("<robot name=\"r\">{links}{}{}</robot>", joint("j", "a", "b"), joint("j", "b", "c")),
            "two joints are named 'j'",
        ),
        (
            format!("<robot name=\"r\">{links}<link name=\"b\"/>{}</robot>", joint("j", "a", "b")),
            "two links are named 'b'",
        ),
    ] {
        let e = stereo_servo::robot::urdf::parse(&urdf, "dup.urdf", 1.0).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains(why), "{why}: {e}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// Class 10: what killed jobs leave beside a folder (their partial folders, the earlier results
/// a commit had moved aside, lock files) is cleared by the next job on that folder; earlier
/// results cut off from their name go back in place. A commit that cannot put its folder in
/// place puts the earlier results back and says where the new ones are.
#[test]
fn leftovers_of_killed_jobs_are_cleared_or_put_back() {
    let root = temp("leftovers");
    let target = root.join("run");
    // A run killed after moving the earlier results aside, before renaming the new ones in.
    std::fs::create_dir_all(root.join(".run.old-4194301")).unwrap();
    std::fs::write(root.join(".run.old-4194301/summary.json"), "earlier").unwrap();
    std::fs::create_dir_all(root.join(".run.partial-4194302/plots")).unwrap();
    std::fs::write(root.join(".run.lock"), "4194302").unwrap();
    let staged = StagedDir::begin(&target, true, &[]).unwrap();
    assert_eq!(std::fs::read_to_string(target.join("summary.json")).unwrap(), "earlier", "put back in place");
    assert!(!root.join(".run.partial-4194302").exists() && !root.join(".run.old-4194301").exists());
    std::fs::write(staged.path().join("summary.json"), "new").unwrap();
    staged.commit().unwrap();
    // A killed run after both renames, before removing the earlier results: they go.
    std::fs::create_dir_all(root.join(".run.old-4194303")).unwrap();
    drop(StagedDir::begin(&target, true, &[]).unwrap());
    assert!(!root.join(".run.old-4194303").exists());
    let names: Vec<String> =
        std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["run"], "only the target is left");
    // A commit whose rename into place fails (here: its new folder is gone) puts the earlier
    // results back under their name.
    let staged = StagedDir::begin(&target, true, &[]).unwrap();
    std::fs::remove_dir_all(staged.path()).unwrap();
    let e = staged.commit().unwrap_err().to_string();
    assert!(e.contains("cannot put the results in place"), "{e}");
    assert_eq!(std::fs::read_to_string(target.join("summary.json")).unwrap(), "new");
    // A forced sweep killed in a child process, for real: what it leaves beside the folder (its
    // partial folder, the partial folder's lock file, the folder's lock file) goes with the next
    // job on that folder, here a resume of the sweep it held.
    let write = |name: &str, trials: usize| {
        std::fs::write(
            root.join(name),
            format!("name = \"{name}\"\nscenario = \"grasp-static\"\nset = [\"vision.source=\\\"ideal\\\"\"]\ntrials = {trials}\n"),
        )
        .unwrap();
    };
    write("quick.toml", 1);
    write("long.toml", 2000);
    let sweep = |spec: &str, force: bool| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_stereo-servo"));
        c.current_dir(&root).args(["sweep", spec, "--jobs", "1", "--out", "sw"]);
        if force {
            c.arg("--force");
        }
        c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped());
        c
    };
    assert!(sweep("quick.toml", false).status().unwrap().success());
    let mut child = sweep("long.toml", true).spawn().unwrap();
    let started = std::time::Instant::now();
    let partial = loop {
        let found = std::fs::read_dir(&root)
            .unwrap()
            .map_while(Result::ok)
            .map(|e| e.path())
            .find(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(".sw.partial-")));
        if let Some(p) = found.filter(|p| std::fs::read_dir(p.join("trials")).map_or(0, |d| d.count()) >= 2) {
            break p;
        }
        assert!(started.elapsed().as_secs() < 120, "the sweep started");
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    let hidden = |root: &Path| -> Vec<String> {
        std::fs::read_dir(root)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect()
    };
    assert!(partial.exists() && hidden(&root).len() >= 2, "the kill left its traces: {:?}", hidden(&root));
    let out = sweep("quick.toml", false).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(hidden(&root).is_empty(), "{:?}", hidden(&root));
    assert!(root.join("sw/cells.csv").is_file(), "the earlier sweep is as it was");
    std::fs::remove_dir_all(&root).unwrap();
}
