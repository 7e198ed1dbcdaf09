//! The stereo-servo command line: run a scenario, compare controllers, list the built-ins.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use stereo_servo::render::{self, Renderer};
use stereo_servo::servo::{ControllerKind, PredictorKind};
use stereo_servo::sim::driver::{self, RunOptions};
use stereo_servo::sim::scenario::{Scenario, SourceKind, DEFAULT};

#[derive(Parser)]
#[command(name = "stereo-servo", version, about = "Renderer-in-the-loop stereo visual servoing of a PILZ PRBT arm")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(clap::Args, Clone)]
struct Common {
    /// A built-in scenario name or a path to a TOML file.
    #[arg(default_value = DEFAULT)]
    scenario: String,
    /// Output folder (default: out/<scenario>-NNN, the first unused number).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the contents of an existing output folder.
    #[arg(long)]
    force: bool,
    /// Seed for noise and random choices (overrides the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Override a scenario key, e.g. --set camera.noise_sigma=5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario and write log.csv, summary.json (and frames/ with --frames).
    Run {
        #[command(flatten)]
        common: Common,
        /// Write left, right and external PNGs of every frame into frames/.
        #[arg(long)]
        frames: bool,
    },
    /// Run the five controllers on one scenario and seed; print and write the comparison.
    Compare {
        #[command(flatten)]
        common: Common,
    },
    /// List the built-in scenarios.
    Scenarios,
}

fn main() {
    // Mesa's Vulkan and EGL drivers complain on stderr when XDG_RUNTIME_DIR is unset (as on a
    // headless server), though off-screen rendering never needs it; point it somewhere harmless.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    if let Err(e) = run_cli() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run_cli() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => {
            run(&Common { scenario: DEFAULT.into(), out: None, force: false, seed: None, overrides: vec![] }, false)
        }
        Some(Command::Run { common, frames }) => run(&common, frames),
        Some(Command::Compare { common }) => compare(&common),
        Some(Command::Scenarios) => {
            for (name, description) in Scenario::built_ins() {
                println!("{name:<20} {description}");
            }
            Ok(())
        }
    }
}

fn load(common: &Common) -> Result<Scenario> {
    let mut scenario = Scenario::load(&common.scenario, &common.overrides)?;
    if let Some(seed) = common.seed {
        scenario.seed = seed;
    }
    Ok(scenario)
}

/// The output folder: never overwrites what a user has unless --force.
fn output_dir(common: &Common, scenario: &Scenario) -> Result<PathBuf> {
    let dir = match &common.out {
        Some(d) => d.clone(),
        None => (1..10_000)
            .map(|k| Path::new("out").join(format!("{}-{k:03}", scenario.name)))
            .find(|p| !p.exists())
            .context("no free output folder name under out/")?,
    };
    if dir.exists() {
        let non_empty =
            std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?.next().is_some();
        if non_empty && !common.force {
            bail!("output folder {} exists and is not empty: choose another --out, or pass --force to replace its contents", dir.display());
        }
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create output folder {}", dir.display()))?;
    // Probe that the folder is writable before spending time on a run.
    let probe = dir.join(".write-test");
    std::fs::write(&probe, b"").with_context(|| format!("output folder {} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(dir)
}

fn open_renderer(scenario: &Scenario, frames: bool) -> Result<Option<Renderer>> {
    if scenario.vision.source == SourceKind::Ideal && !frames {
        return Ok(None);
    }
    let gpu = render::open(&render::AdapterChoice::from_env())?;
    eprintln!("renderer: {}", gpu.describe());
    Ok(Some(Renderer::new(gpu)))
}

struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    /// Advances the bar (if any) to step `k`.
    fn tick(&self, k: usize) {
        if let Some(b) = &self.bar {
            b.set_position(k as u64);
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }

    fn new(total: u64, label: &str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template("{msg:>24} {bar:40} {pos}/{len} steps ({per_sec}, eta {eta})")
                    .expect("template"),
            );
            b.set_message(label.to_string());
            b
        });
        Progress { bar }
    }
}

fn run(common: &Common, frames: bool) -> Result<()> {
    let scenario = load(common)?;
    let dir = output_dir(common, &scenario)?;
    let mut renderer = open_renderer(&scenario, frames)?;
    let frames_dir = if frames {
        let d = dir.join("frames");
        std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
        Some(d)
    } else {
        None
    };
    let total = (scenario.duration_s / scenario.dt).round() as u64;
    let progress = Progress::new(total, &scenario.name);
    let mut tick = |k: usize, _n: usize| progress.tick(k);
    // log.csv streams to a temporary file, renamed when the run is complete: an interrupted run
    // leaves no half-written log, and a long run does not hold its log in memory.
    let log_tmp = dir.join("log.csv.tmp");
    let file = std::fs::File::create(&log_tmp).with_context(|| format!("cannot create {}", log_tmp.display()))?;
    let mut log = std::io::BufWriter::new(file);
    // Plots need no more than ~20 000 points.
    let keep_every = (total as usize / 20_000).max(1);
    let options = RunOptions { frames: frames_dir, progress: Some(&mut tick), log: Some(&mut log), keep_every };
    let finished = driver::run(&scenario, renderer.as_mut(), options)?;
    progress.finish();
    let file = log.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all().map(|_| f));
    file.with_context(|| format!("cannot write {}", log_tmp.display()))?;
    std::fs::rename(&log_tmp, dir.join("log.csv"))
        .with_context(|| format!("cannot write log.csv into {}", dir.display()))?;
    driver::write_summary(&dir, &finished.summary)
        .with_context(|| format!("cannot write results into {}", dir.display()))?;
    driver::write_plots(&dir, &scenario, &finished).map_err(|e| anyhow::anyhow!("cannot draw the plots: {e}"))?;
    let s = &finished.summary;
    let show = |v: Option<f64>, unit: &str| v.map_or("—".to_string(), |v| format!("{v:.2} {unit}"));
    println!("scenario {} ({} / {}), renderer {}", s.scenario, s.controller, s.predictor, s.renderer);
    println!(
        "  converged {} at {}, max tracking error {}, max joint velocity {}",
        s.converged,
        show(s.convergence_time_s, "s"),
        show(s.max_tracking_error_px, "px"),
        show(s.max_joint_velocity_deg_s, "deg/s")
    );
    println!(
        "  grasped {} ({} / {}), vision RMS {}, {} steps at {:.0} steps/s",
        s.grasped,
        show(s.grasp_position_error_mm, "mm"),
        show(s.grasp_orientation_error_deg, "deg"),
        show(s.vision_rms_error_px, "px"),
        s.steps,
        s.loop_rate_hz
    );
    for e in &s.events {
        println!("  t = {:6.2} s: {}", e.t, e.what);
    }
    println!("wrote {}", dir.display());
    Ok(())
}

/// The five configurations of the comparison (SPEC §8 and the switched controller).
pub const CONFIGURATIONS: [(ControllerKind, PredictorKind); 5] = [
    (ControllerKind::Mono, PredictorKind::None),
    (ControllerKind::Stereo, PredictorKind::None),
    (ControllerKind::Mono, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::Rls),
    (ControllerKind::Switched, PredictorKind::Rls),
];

fn compare(common: &Common) -> Result<()> {
    let base = load(common)?;
    let dir = output_dir(common, &base)?;
    let mut renderer = open_renderer(&base, false)?;
    let mut rows = Vec::new();
    for (kind, predictor) in CONFIGURATIONS {
        let mut scenario = base.clone();
        scenario.controller.kind = kind;
        scenario.controller.predictor = predictor;
        let total = (scenario.duration_s / scenario.dt).round() as u64;
        let progress = Progress::new(total, &format!("{} + {}", kind.as_str(), predictor.as_str()));
        let mut tick = |k: usize, _n: usize| progress.tick(k);
        let finished = driver::run(
            &scenario,
            renderer.as_mut(),
            RunOptions { progress: Some(&mut tick), ..RunOptions::default() },
        )?;
        progress.finish();
        let sub = dir.join(format!("{}-{}", kind.as_str(), predictor.as_str()));
        std::fs::create_dir_all(&sub)?;
        driver::write_outputs(&sub, &finished)?;
        driver::write_plots(&sub, &scenario, &finished).map_err(|e| anyhow::anyhow!("cannot draw the plots: {e}"))?;
        rows.push(finished.summary);
    }
    let table = stereo_servo::sim::compare::markdown(&rows);
    println!("{table}");
    stereo_servo::sim::compare::write(&dir, &rows)?;
    println!("wrote {}", dir.display());
    Ok(())
}
