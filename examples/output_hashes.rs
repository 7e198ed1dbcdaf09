//! SHA-256 of what a run writes, for every built-in scenario (rendered pixels and the ideal
//! feature source) and for a small sweep's `trials.csv`: proof that a refactoring changed no
//! result, bit for bit.
//!
//! ```sh
//! cargo run --release --example output_hashes                       # print the hashes
//! cargo run --release --example output_hashes -- --check FILE       # compare with a list; exit 1 on a difference
//! cargo run --release --example output_hashes -- --ideal-only ...   # no renderer needed
//! ```
//!
//! `summary.json` is hashed without its wall-clock keys (`wall_time_s`, `loop_rate_hz`). The
//! rendered hashes hold for one backend (lavapipe's output is byte-identical from run to run; GL
//! differs by a few edge pixels), so a list names the adapter it was made on. The reference lists
//! are in `tests/references/hashes/`; `tests/hashes.rs` checks the ideal ones on every test run.

use std::fmt::Write as _;

use sha2::{Digest, Sha256};
use stereo_servo::render::{self, Renderer};
use stereo_servo::sim::driver::{self, RunOptions};
use stereo_servo::sim::scenario::{Scenario, SourceKind};
use stereo_servo::sim::sweep;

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
    let options = RunOptions { log: Some(&mut log), keep_every: 0, ..RunOptions::default() };
    let finished = driver::run(scenario, renderer, options).map_err(|e| e.to_string())?;
    let mut json = serde_json::to_value(&finished.summary).map_err(|e| e.to_string())?;
    if let Some(map) = json.as_object_mut() {
        map.remove("wall_time_s");
        map.remove("loop_rate_hz");
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    Ok((hex(&log), hex(text.as_bytes())))
}

fn main() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let ideal_only = args.iter().any(|a| a == "--ideal-only");
    let check = args.iter().position(|a| a == "--check").and_then(|i| args.get(i + 1)).cloned();
    let mut lines = Vec::new();
    let mut renderer = None;
    if !ideal_only {
        match render::open(&render::AdapterChoice::from_env()) {
            Ok(gpu) => {
                lines.push(format!("# adapter {}", gpu.describe()));
                renderer = Some(Renderer::new(gpu));
            }
            Err(e) => {
                eprintln!("no renderer ({e}); pass --ideal-only to hash the ideal runs alone");
                std::process::exit(2);
            }
        }
    }
    for (name, _) in Scenario::built_ins() {
        let base = Scenario::load(&name, &[]).expect("built-ins load");
        let mut modes = vec![("ideal", SourceKind::Ideal)];
        if !ideal_only {
            modes.insert(0, ("pixels", SourceKind::Pixels));
        }
        for (mode, source) in modes {
            let mut sc = base.clone();
            sc.vision.source = source;
            let r = if source == SourceKind::Pixels { renderer.as_mut() } else { None };
            match run_hashes(&sc, r) {
                Ok((log, summary)) => {
                    lines.push(format!("{name} {mode} log.csv {log}"));
                    lines.push(format!("{name} {mode} summary.json {summary}"));
                }
                Err(e) => lines.push(format!("{name} {mode} error {}", e.replace(' ', "_"))),
            }
            eprintln!("{}", lines[lines.len() - 1]);
        }
    }
    if !ideal_only {
        let dir = std::env::temp_dir().join(format!("stereo-servo-hash-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let spec = sweep::Sweep::parse(SWEEP, "hash-check", None).expect("the hash sweep parses");
        let factory = || render::open(&render::AdapterChoice::from_env()).map(Renderer::new).map_err(|e| e.to_string());
        let options = sweep::Options { jobs: 2, ..Default::default() };
        match sweep::exec::run(&spec, &dir, &options, &factory) {
            Ok(_) => {
                let csv = std::fs::read(dir.join("trials.csv")).expect("a finished sweep writes trials.csv");
                lines.push(format!("sweep hash-check trials.csv {}", hex(&csv)));
            }
            Err(e) => lines.push(format!("sweep hash-check error {}", e.to_string().replace(' ', "_"))),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    let out = lines.join("\n") + "\n";
    match check {
        None => print!("{out}"),
        Some(path) => {
            let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
                eprintln!("cannot read {path}: {e}");
                std::process::exit(2)
            });
            let differ = diff(&want, &out);
            if differ.is_empty() {
                println!("all {} hashes equal those of {path}", lines.iter().filter(|l| !l.starts_with('#')).count());
            } else {
                println!("{} differ from {path}:", differ.len());
                differ.iter().for_each(|d| println!("  {d}"));
                std::process::exit(1);
            }
        }
    }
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
