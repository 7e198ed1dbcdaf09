//! SHA-256 of what a run writes, for every built-in scenario (rendered pixels and the ideal
//! feature source) and for a small sweep's `trials.csv`: proof that a refactoring changed no
//! result, bit for bit.
//!
//! `summary.json` is hashed without its wall-clock keys (`wall_time_s`, `loop_rate_hz`). The
//! reference list, `tests/references/hashes/outputs.txt`, names the adapter it was made on: the
//! hashes hold for that adapter (lavapipe's output is byte-identical from run to run; GL differs
//! by a few edge pixels) and the system libraries that come with it, so on another adapter the
//! test says so and checks nothing. A change that is meant to change results rewrites the list:
//! `bash tests/update-references.sh hashes`, and the commit says
//! which hashes changed and why (the test prints them).

use std::fmt::Write as _;

use sha2::{Digest, Sha256};
mod common;

use stereo_servo::jobs::sweep;
use stereo_servo::jobs::{self, SimulateOptions};
use stereo_servo::render::{self, Renderer};
use stereo_servo::scenario::{Scenario, SourceKind};

/// A small sweep whose `trials.csv` is hashed: noise × two controllers, two trials per cell,
/// shortened runs.
const SWEEP: &str = r#"
name = "hash-check"
scenario = "grasp-moving"
set = ["duration_s=6"]
seed = 7
trials = 2

[grid]
"camera.noise_sigma" = [0.0, 10.0]
controller = ["stereo+rls", "switched+rls"]

[random]
"calibration.focal_error" = { normal = [0.0, 0.01] }
"#;

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The hashes of log.csv and of summary.json (less its wall-clock keys) of one run.
fn run_hashes(scenario: &Scenario, renderer: Option<&mut Renderer>) -> Result<(String, String), String> {
    let mut log = Vec::new();
    let options = SimulateOptions { log: Some(&mut log), keep_every: 0, ..SimulateOptions::default() };
    let finished = jobs::simulate(scenario, renderer, options).map_err(|e| e.to_string())?;
    let mut json = serde_json::to_value(&finished.summary).map_err(|e| e.to_string())?;
    if let Some(map) = json.as_object_mut() {
        map.remove("wall_time_s");
        map.remove("loop_rate_hz");
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    Ok((hex(&log), hex(text.as_bytes())))
}

/// The lists, one per adapter, each naming its adapter on its first line: `outputs.txt` is
/// lavapipe's (the adapter CI renders on), `outputs-<adapter>.txt` any other's.
const REFERENCES: &str = "tests/references/hashes";
const REFERENCE: &str = "tests/references/hashes/outputs.txt";

/// The list made on `adapter_line` (`# adapter …`), if any: its path and text.
fn list_for(adapter_line: &str) -> Option<(std::path::PathBuf, String)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(REFERENCES);
    let mut paths: Vec<_> = std::fs::read_dir(&dir).ok()?.flatten().map(|e| e.path()).collect();
    paths.sort();
    paths
        .into_iter()
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("outputs") && n.ends_with(".txt"))
        })
        .filter_map(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
        .find(|(_, t)| t.lines().next() == Some(adapter_line))
}

/// Where a new adapter's list goes: `outputs-<its name, lower case, runs of other characters as ->.txt`.
fn new_list_path(adapter_line: &str) -> std::path::PathBuf {
    let name = adapter_line.trim_start_matches("# adapter ").to_lowercase();
    let slug: Vec<&str> = name.split(|c: char| !c.is_ascii_alphanumeric()).filter(|w| !w.is_empty()).collect();
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(REFERENCES).join(format!("outputs-{}.txt", slug.join("-")))
}

/// The hash list of this build on `renderer` (its first line names the adapter).
fn hashes(renderer: &mut Renderer) -> Vec<String> {
    let mut lines = vec![format!("# adapter {}", renderer.adapter())];
    for (name, _) in Scenario::built_ins() {
        let base = Scenario::load(&name, &[]).expect("built-ins load");
        for (mode, source) in [("pixels", SourceKind::Pixels), ("ideal", SourceKind::Ideal)] {
            let mut sc = base.clone();
            sc.vision.source = source;
            let r = if source == SourceKind::Pixels { Some(&mut *renderer) } else { None };
            match run_hashes(&sc, r) {
                Ok((log, summary)) => {
                    lines.push(format!("{name} {mode} log.csv {log}"));
                    lines.push(format!("{name} {mode} summary.json {summary}"));
                }
                Err(e) => lines.push(format!("{name} {mode} error {}", e.replace(' ', "_"))),
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("stereo-servo-hash-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = sweep::Sweep::parse(SWEEP, "hash-check", None).expect("the hash sweep parses");
    let factory = || render::open(&render::AdapterChoice::from_env()).map(Renderer::new);
    let options = sweep::Options { jobs: 2, ..Default::default() };
    match sweep::execute(&spec, &dir, &options, &factory) {
        Ok(_) => {
            let csv = std::fs::read(dir.join("trials.csv")).expect("a finished sweep writes trials.csv");
            lines.push(format!("sweep hash-check trials.csv {}", hex(&csv)));
        }
        Err(e) => lines.push(format!("sweep hash-check error {}", e.to_string().replace(' ', "_"))),
    }
    let _ = std::fs::remove_dir_all(&dir);
    lines
}

#[test]
fn every_output_hash_equals_the_reference() {
    let Some(mut renderer) = common::gpu::renderer() else { return };
    let got = hashes(&mut renderer);
    let text = got.join("\n") + "\n";
    let own = list_for(&got[0]);
    if std::env::var("STEREO_SERVO_UPDATE_REFERENCES").is_ok_and(|v| v == "1") {
        let (path, old) = own.unwrap_or_else(|| (new_list_path(&got[0]), String::new()));
        diff(&old, &text).iter().for_each(|d| eprintln!("changed: {d}"));
        std::fs::write(&path, text).expect("the reference list is writable");
        eprintln!("wrote {}", path.display());
        return;
    }
    // On an adapter without a list of its own the rendered outputs are not comparable, but the
    // runs on ideal features render nothing: they are checked against lavapipe's list.
    let same_adapter = own.is_some();
    let (path, want) = own.unwrap_or_else(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(REFERENCE);
        let want = std::fs::read_to_string(&path).expect("the reference list exists");
        (path, want)
    });
    let (want, text) = if same_adapter {
        (want, text)
    } else {
        common::skipped(
            "every_output_hash_equals_the_reference",
            &format!(
                "the rendered outputs' hashes were made on '{}', this adapter is '{}': only the ideal-feature \
                 runs are checked",
                want.lines().next().unwrap_or(""),
                got[0]
            ),
        );
        let ideal = |s: &str| s.lines().filter(|l| l.contains(" ideal ")).collect::<Vec<_>>().join("\n") + "\n";
        (ideal(&want), ideal(&text))
    };
    let differ = diff(&want, &text);
    assert!(
        differ.is_empty(),
        "{} of {} outputs differ from {}:\n  {}\n(a change meant to change results: \
         bash tests/update-references.sh hashes, and say why in the commit)",
        differ.len(),
        got.len() - 1,
        path.display(),
        differ.join("\n  ")
    );
}

/// The lines of `got` (comments aside) whose key (all but the last word) `want` holds with
/// another value, or does not hold; and the keys `want` has that `got` lacks.
fn diff(want: &str, got: &str) -> Vec<String> {
    let parse = |s: &str| -> std::collections::BTreeMap<String, String> {
        s.lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .filter_map(|l| l.rsplit_once(' ').map(|(k, v)| (k.to_string(), v.to_string())))
            .collect()
    };
    let (w, g) = (parse(want), parse(got));
    let mut out = Vec::new();
    for (k, v) in &g {
        match w.get(k) {
            Some(x) if x == v => {}
            Some(x) => out.push(format!("{k}: {x} → {v}")),
            None => out.push(format!("{k}: new ({v})")),
        }
    }
    out.extend(w.keys().filter(|k| !g.contains_key(*k)).map(|k| format!("{k}: missing")));
    out
}
