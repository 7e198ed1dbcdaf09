//! The stereo-servo command line: run a scenario, compare controllers, list the built-ins.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Parser, Subcommand};
use stereo_servo::jobs::sweep;
use stereo_servo::jobs::{self, eval};
use stereo_servo::record::summary::{metric_texts, METRICS};
use stereo_servo::render::{self, Renderer};
use stereo_servo::scenario::{Scenario, SourceKind, DEFAULT};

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
    /// Run one scenario and write log.csv, summary.json, plots/ (a dataset with --frames, an
    /// animation with --video).
    Run {
        #[command(flatten)]
        common: Common,
        /// Write every frame as a dataset: frames/ (left, right, overview and depth images),
        /// camera_info/, frames.csv, corners.csv, detections.csv and dataset.json.
        #[arg(long)]
        frames: bool,
        /// Write the run as an animated GIF (run.gif: the overview beside both eyes, corners and
        /// goals drawn) and a still (montage.png).
        #[arg(long)]
        video: bool,
        /// Render every frame whole: no areas of interest (by default, while the detector
        /// tracks, only the windows it reads are rendered; on lavapipe that gives the same
        /// results as whole frames, at a fraction of the cost).
        #[arg(long)]
        full_frames: bool,
    },
    /// Write the frames of a scenario as a dataset without closing the loop: the rig holds its
    /// start pose while the cube follows the scenario's scripted motion.
    Render {
        #[command(flatten)]
        common: Common,
    },
    /// Score a detector's corners (CSV: frame,camera,corner,u,v) against a dataset; exit 2 when
    /// a limit given here is missed.
    Eval {
        /// DATASET DETECTIONS.csv, and more such pairs to score together (e.g. one scenario at
        /// several noise levels). A dataset is the folder of a run written with --frames, or by
        /// `render`; detections are CSV with columns frame, camera (left/right), corner (0–3),
        /// u, v (empty or nan: not found), e.g. the dataset's own detections.csv.
        #[arg(required = true, value_name = "DATASET DETECTIONS")]
        inputs: Vec<PathBuf>,
        /// Output folder (default: out/eval-<dataset folder's name>-NNN).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the contents of an existing output folder.
        #[arg(long)]
        force: bool,
        /// Largest RMS corner error allowed (px).
        #[arg(long, value_name = "PX")]
        max_rms: Option<f64>,
        /// Largest 99th-percentile corner error allowed (px).
        #[arg(long, value_name = "PX")]
        max_p99: Option<f64>,
        /// Largest single corner error allowed (px).
        #[arg(long, value_name = "PX")]
        max_error: Option<f64>,
        /// Smallest detection rate allowed (detected visible corners / visible corners).
        #[arg(long, value_name = "RATE")]
        min_detection_rate: Option<f64>,
        /// Largest false-detection rate allowed (detections of corners out of the image / all).
        #[arg(long, value_name = "RATE")]
        max_false_rate: Option<f64>,
    },
    /// Run the controllers (mono, stereo, the switched law and the paper's strict three-stage law, with and without prediction) on one scenario and seed; print and write the comparison.
    Compare {
        #[command(flatten)]
        common: Common,
    },
    /// Run a sweep: many trials of a scenario over grids and random draws of its parameters;
    /// write trials.csv, cells.csv and plots. Rerun with the same --out to resume.
    Sweep {
        /// A built-in sweep name (see `stereo-servo sweeps`) or a path to a sweep TOML file.
        sweep: String,
        /// Output folder (default: out/sweep-<name>-NNN). A folder of the same sweep resumes.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads, each with its own renderer (default: one per core, the fastest on
        /// two cores). The results are the same for any number.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
        jobs: Option<u32>,
        /// Trials each worker steps in lock-step, rendering all their frames in one submission
        /// (1: one trial at a time). The results are the same either way.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
        batch: u32,
        /// Run only shard K of N (0 ≤ K < N: trials K, K+N, K+2N, …), e.g. --shard $SLURM_ARRAY_TASK_ID/16.
        #[arg(long, value_name = "K/N")]
        shard: Option<sweep::Shard>,
        /// Replace the contents of an output folder that holds something else.
        #[arg(long)]
        force: bool,
    },
    /// Merge the folders of a sweep's shards into one result (the same as an unsharded run).
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder (default: out/sweep-<name>-merged-NNN).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the contents of an existing output folder.
        #[arg(long)]
        force: bool,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// List the built-in sweeps.
    Sweeps,
}

fn main() {
    // Mesa's Vulkan and EGL drivers complain on stderr when XDG_RUNTIME_DIR is unset (as on a
    // headless server), though off-screen rendering never needs it; point it somewhere harmless.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    if let Err(e) = run_cli() {
        let text = error_text(&e);
        eprintln!("error: {text}");
        if let Some(hint) = cli_hint(&e) {
            eprintln!("hint: {hint}");
        }
        std::process::exit(1);
    }
}

/// The cores this process may use.
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn run_cli() -> Result<()> {
    let cli = Cli::parse();
    let simulations = match &cli.command {
        Some(Command::Sweep { jobs, .. }) => jobs.map_or_else(cores, |j| j as usize),
        _ => 1,
    };
    stereo_servo::render::share_cores_with_lavapipe(simulations);
    match cli.command {
        None => {
            let common = Common { scenario: DEFAULT.into(), out: None, force: false, seed: None, overrides: vec![] };
            run(&common, jobs::Outputs::default())
        }
        Some(Command::Run { common, frames, video, full_frames }) => {
            run(&common, jobs::Outputs { frames, video, hold: false, full_frames })
        }
        Some(Command::Render { common }) => {
            run(&common, jobs::Outputs { frames: true, hold: true, video: false, full_frames: true })
        }
        Some(Command::Eval { inputs, out, force, max_rms, max_p99, max_error, min_detection_rate, max_false_rate }) => {
            let limits = eval::Thresholds {
                max_rms_px: max_rms,
                max_p99_px: max_p99,
                max_error_px: max_error,
                min_detection_rate,
                max_false_rate,
            };
            evaluate(&inputs, out, force, limits)
        }
        Some(Command::Compare { common }) => compare(&common),
        Some(Command::Sweep { sweep, out, jobs, batch, shard, force }) => {
            let jobs = jobs.map_or_else(cores, |j| j as usize);
            run_sweep(&sweep, out, jobs, batch as usize, shard.unwrap_or_default(), force)
        }
        Some(Command::Merge { dirs, out, force }) => merge(&dirs, out, force),
        Some(Command::Sweeps) => {
            for (name, text) in sweep::spec::BUILT_IN {
                let d = sweep::Sweep::parse(text, name, None)
                    .map(|s| format!("{} ({} trials)", s.description, s.total_trials()))
                    .unwrap_or_else(|e| format!("(invalid: {e})"));
                println!("{name:<14} {d}");
            }
            Ok(())
        }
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

fn run(common: &Common, outputs: jobs::Outputs) -> Result<()> {
    let scenario = load(common)?;
    let mut renderer = open_renderer(&scenario, outputs.frames || outputs.hold || outputs.video)?;
    let progress = Progress::new((scenario.duration_s / scenario.dt).round() as u64, &scenario.name);
    let mut tick = |_: &str, k: usize, _n: usize| progress.tick(k);
    // The library's warnings name no flag; the command line says which of its flags a warning is about.
    let mut warn = |w: &jobs::Warning| match w {
        jobs::Warning::LargeFrames { .. } => eprintln!("warning: --frames: {w}"),
        _ => eprintln!("warning: {w}"),
    };
    let hooks = jobs::Hooks { progress: Some(&mut tick), warn: Some(&mut warn), stop: None };
    let result = jobs::run(&scenario, renderer.as_mut(), common.out.as_deref(), common.force, outputs, hooks);
    progress.finish();
    let (folder, s, capture) = result?;
    println!("scenario {} ({} / {}), renderer {}", s.scenario, s.controller, s.predictor, s.renderer);
    let shown: Vec<_> =
        METRICS.iter().filter(|m| !m.label.is_empty() && (scenario.fixture.is_some() || !m.assembly)).collect();
    let parts: Vec<String> = shown
        .iter()
        .zip(metric_texts(&s, shown.iter().copied()))
        .map(|(m, v)| match (v.as_str(), m.unit) {
            ("—", _) | (_, "") => format!("{} {v}", m.label),
            (_, unit) => format!("{} {v} {unit}", m.label),
        })
        .collect();
    println!("  {}", parts.join(", "));
    let share = |n: u64| if capture.frames == 0 { 0.0 } else { 100.0 * n as f64 / capture.frames as f64 };
    println!(
        "  {} steps at {:.0} steps/s; {} frames, {:.0} % as areas of interest, {:.0} % rendered ahead",
        s.steps,
        s.loop_rate_hz,
        capture.frames,
        share(capture.windowed),
        share(capture.foreseen)
    );
    for e in &s.events {
        println!("  t = {:6.2} s: {}", e.t, e.what);
    }
    println!("wrote {}", folder.display());
    Ok(())
}

fn evaluate(inputs: &[PathBuf], out: Option<PathBuf>, force: bool, limits: eval::Thresholds) -> Result<()> {
    for (name, v) in [
        ("--max-rms", limits.max_rms_px),
        ("--max-p99", limits.max_p99_px),
        ("--max-error", limits.max_error_px),
        ("--min-detection-rate", limits.min_detection_rate),
        ("--max-false-rate", limits.max_false_rate),
    ] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            anyhow::bail!("{name} {v}: give a non-negative number");
        }
    }
    if !inputs.len().is_multiple_of(2) {
        anyhow::bail!(
            "eval takes pairs DATASET DETECTIONS.csv; {} path{} given: the last dataset has no detections file",
            inputs.len(),
            if inputs.len() == 1 { "" } else { "s" }
        );
    }
    let pairs: Vec<(PathBuf, PathBuf)> = inputs.chunks(2).map(|p| (p[0].clone(), p[1].clone())).collect();
    let (folder, report) = eval::eval(&pairs, out.as_deref(), force)?;
    let f = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4}"));
    let e = &report.errors;
    println!(
        "{} frames scored ({} corner images detected of {} visible; noise σ {} gray levels)",
        report.frames_scored,
        report.detected_visible,
        report.visible,
        report.inputs.iter().map(|i| i.noise_sigma.to_string()).collect::<Vec<_>>().join(", ")
    );
    println!(
        "  error px: RMS {}, median {}, 95 % {}, 99 % {}, max {} (over {})",
        f(e.rms_px),
        f(e.median_px),
        f(e.p95_px),
        f(e.p99_px),
        f(e.max_px),
        e.count
    );
    for (phase, s) in &report.per_phase {
        println!("  {phase}: RMS {} px over {}", f(s.rms_px), s.count);
    }
    if report.by_noise.len() > 1 {
        for b in &report.by_noise {
            println!("  σ = {}: RMS {} px over {}", b.from, f(b.stats.rms_px), b.stats.count);
        }
    }
    println!(
        "  detection rate {}, false-detection rate {} ({} of {})",
        f(report.detection_rate),
        f(report.false_detection_rate),
        report.false_detections,
        report.detections
    );
    println!("wrote {}", folder.display());
    let missed = limits.missed(&report);
    if !missed.is_empty() {
        for m in &missed {
            eprintln!("limit missed: {m}");
        }
        std::process::exit(2);
    }
    Ok(())
}

fn compare(common: &Common) -> Result<()> {
    let base = load(common)?;
    let mut renderer = open_renderer(&base, false)?;
    // One bar per configuration: a new one when the label changes.
    let mut bar: Option<(String, Progress)> = None;
    let total = (base.duration_s / base.dt).round() as u64;
    let mut tick = |label: &str, k: usize, _n: usize| {
        if bar.as_ref().is_none_or(|(l, _)| l != label) {
            if let Some((_, b)) = bar.take() {
                b.finish();
            }
            bar = Some((label.to_string(), Progress::new(total, label)));
        }
        if let Some((_, b)) = &bar {
            b.tick(k);
        }
    };
    let hooks = jobs::Hooks { progress: Some(&mut tick), warn: None, stop: None };
    let result = jobs::compare(&base, renderer.as_mut(), common.out.as_deref(), common.force, hooks);
    if let Some((_, b)) = bar.take() {
        b.finish();
    }
    let (folder, rows) = result?;
    println!("{}", stereo_servo::jobs::compare::table1(&rows));
    println!("{}", stereo_servo::jobs::compare::markdown(&rows));
    println!("wrote {}", folder.display());
    Ok(())
}

/// Opens one renderer per sweep worker; names the adapter once.
fn renderer_factory() -> impl Fn() -> std::result::Result<Renderer, render::RenderError> + Sync {
    let said = std::sync::Once::new();
    move || {
        let gpu = render::open(&render::AdapterChoice::from_env())?;
        said.call_once(|| eprintln!("renderer: {}", gpu.describe()));
        Ok(Renderer::new(gpu))
    }
}

/// A progress bar on a terminal; otherwise a line every tenth of the trials.
fn sweep_progress(label: &str) -> (Option<indicatif::ProgressBar>, impl Fn(sweep::Progress) + Sync) {
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template("{msg:>16} {bar:40} {pos}/{len} trials ({per_sec}, eta {eta})")
                .expect("template"),
        );
        b.set_message(label.to_string());
        b
    });
    let shown = bar.clone();
    let last_tenth = std::sync::atomic::AtomicUsize::new(usize::MAX);
    let tick = move |p: sweep::Progress| match &shown {
        Some(b) => {
            b.set_length(p.total as u64);
            b.set_position(p.done as u64);
        }
        None => {
            let tenth = (p.done * 10).checked_div(p.total).unwrap_or(10);
            if last_tenth.swap(tenth, std::sync::atomic::Ordering::Relaxed) != tenth {
                eprintln!("trials: {}/{}", p.done, p.total);
            }
        }
    };
    (bar, tick)
}

fn print_cells(spec: &sweep::Sweep, dir: &Path) -> Result<()> {
    let records = sweep::exec::load_records(dir)?;
    print!("{}", sweep::report::cells_table(spec, &records));
    Ok(())
}

fn run_sweep(
    name: &str,
    out: Option<PathBuf>,
    jobs: usize,
    batch: usize,
    shard: sweep::Shard,
    force: bool,
) -> Result<()> {
    let spec = sweep::Sweep::load(name)?;
    let trials = spec.shard(shard).count();
    eprintln!(
        "sweep {}: {} cells × {} trials = {} trials{}",
        spec.name,
        spec.cells.len(),
        spec.trials_per_cell,
        spec.total_trials(),
        if shard.count > 1 {
            format!(", shard {}/{}: {trials} of them", shard.index, shard.count)
        } else {
            String::new()
        },
    );
    let factory = renderer_factory();
    let (bar, tick) = sweep_progress(&spec.name);
    let options = sweep::Options { jobs, batch, shard, progress: Some(&tick), stop: None };
    let result = jobs::sweep(&spec, Some(Path::new(name)), out.as_deref(), &options, force, &factory);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let jobs::SweepRun { dir, outcome } = result?;
    let ran = outcome.ran;
    let rate = if outcome.wall_s > 0.0 { ran as f64 * 60.0 / outcome.wall_s } else { 0.0 };
    println!(
        "{} trials of {} run in {:.1} s ({rate:.1} trials/min, {jobs} job{}){}; {} invalid",
        ran,
        outcome.planned,
        outcome.wall_s,
        if jobs == 1 { "" } else { "s" },
        if outcome.already_done > 0 { format!(", {} already done", outcome.already_done) } else { String::new() },
        outcome.invalid
    );
    if outcome.complete {
        print_cells(&spec, &dir)?;
        println!("wrote {} (trials.csv, cells.csv, plots/)", dir.display());
    } else {
        println!(
            "wrote {}/trials.csv for this shard; when every shard is done: stereo-servo merge <the shards' folders> --out DIR",
            dir.display()
        );
    }
    Ok(())
}

fn merge(dirs: &[PathBuf], out: Option<PathBuf>, force: bool) -> Result<()> {
    let jobs::SweepRun { dir, outcome } = jobs::merge(dirs, out.as_deref(), force)?;
    println!("merged {} trials from {} folders; {} invalid", outcome.planned, dirs.len(), outcome.invalid);
    print_cells(&sweep::exec::load_dir(&dir)?, &dir)?;
    println!("wrote {} (trials.csv, cells.csv, plots/)", dir.display());
    Ok(())
}

/// How to fix an error in the command line's own terms, where the library's words name none of its
/// flags (an output folder, an override, the workers).
fn cli_hint(e: &anyhow::Error) -> Option<&'static str> {
    use stereo_servo::jobs::Remedy;
    let remedy = e.chain().find_map(stereo_servo::jobs::remedy)?;
    Some(match remedy {
        Remedy::OtherFolderOrReplace => "pass --out DIR for another folder, or --force to replace this one's results",
        Remedy::OtherFolderSweepOnly => "pass --out DIR for another folder (--force replaces only a sweep's results)",
        Remedy::NameFolder => "--out DIR names the output folder",
        Remedy::OtherDisk => "--out DIR writes to another disk",
        Remedy::OverrideSyntax => "each --set takes KEY=VALUE",
        Remedy::FromOverride => "the value comes from a --set",
        Remedy::Workers => "--jobs N takes N ≥ 1",
        _ => return None,
    })
}

/// An error and its causes, each cause added only where the text so far does not already say it
/// (library errors quote their source in their own message); lines longer than 300 characters
/// (a parser quoting a huge line of its input) are cut in the middle: the
/// start says what failed, the end says why (the causes come last).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = match cause.downcast_ref::<std::io::Error>() {
            Some(io) => stereo_servo::io_message(io),
            None => cause.to_string(),
        };
        if !text.contains(&c) {
            text = format!("{text}: {c}");
        }
    }
    text.lines()
        .map(|l| {
            let n = l.chars().count();
            if n > 300 {
                let head: String = l.chars().take(150).collect();
                let tail: String = l.chars().skip(n - 150).collect();
                format!("{head} … [{} characters cut] … {tail}", n - 300)
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::error_text;

    #[test]
    fn a_long_error_line_keeps_its_start_and_its_cause() {
        let path = format!("/data/{}", "x".repeat(400));
        let e = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::StorageFull))
            .context(format!("cannot write {path}/summary.json"));
        let text = error_text(&e);
        assert!(text.starts_with("cannot write /data/xxx"), "{text}");
        assert!(text.contains("the disk is full"), "the cause survives the cut: {text}");
        assert!(text.contains("characters cut"), "{text}");
        assert!(text.chars().count() < 400, "{}", text.chars().count());
    }
}
