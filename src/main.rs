//! The stereo-servo command line: run a scenario, compare controllers, list the built-ins.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use stereo_servo::render::{self, Renderer};
use stereo_servo::servo::{ControllerKind, PredictorKind};
use stereo_servo::sim::driver::{self, RunOptions};
use stereo_servo::sim::output::{metric_texts, METRICS};
use stereo_servo::sim::scenario::{Scenario, SourceKind, DEFAULT};
use stereo_servo::sim::staging::StagedDir;
use stereo_servo::sim::sweep;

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
    /// Run a sweep: many trials of a scenario over grids and random draws of its parameters;
    /// write trials.csv, cells.csv and plots. Rerun with the same --out to resume.
    Sweep {
        /// A built-in sweep name (see `stereo-servo sweeps`) or a path to a sweep TOML file.
        sweep: String,
        /// Output folder (default: out/sweep-<name>-NNN). A folder of the same sweep resumes.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads, each with its own renderer.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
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
        eprintln!("error: {}", error_text(&e));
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
        Some(Command::Sweep { sweep, out, jobs, shard, force }) => {
            run_sweep(&sweep, out, jobs, shard.unwrap_or_default(), force)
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

/// The output folder, staged: written beside its target and put in place whole when complete;
/// never overwrites what a user has unless --force; refused while another run writes it.
fn output_dir(common: &Common, scenario: &Scenario) -> Result<StagedDir> {
    let dir = match &common.out {
        Some(d) => d.clone(),
        None => (1..10_000)
            .map(|k| Path::new("out").join(format!("{}-{k:03}", scenario.name)))
            .find(|p| !p.exists())
            .context("no free output folder name under out/")?,
    };
    Ok(StagedDir::begin(&dir, common.force)?)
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

/// A frames run that would write more than this (before compression) says so before it starts.
const FRAMES_WARNING_BYTES: f64 = 4e9;

fn run(common: &Common, frames: bool) -> Result<()> {
    let scenario = load(common)?;
    let staged = output_dir(common, &scenario)?;
    let dir = staged.path().to_path_buf();
    let mut renderer = open_renderer(&scenario, frames)?;
    let frames_dir = if frames {
        // Before the run: what --frames will write, at most (the PNGs compress, typically 3 to 5
        // times): two gray eye images and one RGBA overview per step.
        let steps = (scenario.duration_s / scenario.dt).round();
        let per_step = 2.0 * (scenario.camera.width as f64 * scenario.camera.height as f64) + 640.0 * 480.0 * 4.0;
        let bytes = steps * per_step;
        if bytes > FRAMES_WARNING_BYTES {
            eprintln!(
                "warning: --frames will write {:.0} steps of three images, up to {:.1} GB before compression, into {}; \
                 stop with Ctrl-C if that is not what you want (the earlier results, if any, stay as they are)",
                steps,
                bytes / 1e9,
                staged.target().display()
            );
        }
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
    println!("scenario {} ({} / {}), renderer {}", s.scenario, s.controller, s.predictor, s.renderer);
    let shown: Vec<_> =
        METRICS.iter().filter(|m| !m.label.is_empty() && (scenario.fixture.is_some() || !m.assembly)).collect();
    let parts: Vec<String> = shown
        .iter()
        .zip(metric_texts(s, shown.iter().copied()))
        .map(|(m, v)| match (v.as_str(), m.unit) {
            ("—", _) | (_, "") => format!("{} {v}", m.label),
            (_, unit) => format!("{} {v} {unit}", m.label),
        })
        .collect();
    println!("  {}", parts.join(", "));
    println!("  {} steps at {:.0} steps/s", s.steps, s.loop_rate_hz);
    for e in &s.events {
        println!("  t = {:6.2} s: {}", e.t, e.what);
    }
    println!("wrote {}", staged.commit()?.display());
    Ok(())
}

/// The configurations of the comparison: the paper's four (Table 1), the switched law with the
/// paper's predictor, and the stereo and switched laws with the world-track predictor.
pub const CONFIGURATIONS: [(ControllerKind, PredictorKind); 7] = [
    (ControllerKind::Mono, PredictorKind::None),
    (ControllerKind::Stereo, PredictorKind::None),
    (ControllerKind::Mono, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::Rls),
    (ControllerKind::Switched, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::World),
    (ControllerKind::Switched, PredictorKind::World),
];

fn compare(common: &Common) -> Result<()> {
    let base = load(common)?;
    let staged = output_dir(common, &base)?;
    let dir = staged.path().to_path_buf();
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
    println!("{}", stereo_servo::sim::compare::table1(&rows));
    println!("{}", stereo_servo::sim::compare::markdown(&rows));
    stereo_servo::sim::compare::write(&dir, &rows)?;
    println!("wrote {}", staged.commit()?.display());
    Ok(())
}

/// The first unused out/<stem>-NNN.
fn numbered_dir(stem: &str) -> Result<PathBuf> {
    (1..10_000)
        .map(|k| Path::new("out").join(format!("{stem}-{k:03}")))
        .find(|p| !p.exists())
        .context("no free output folder name under out/")
}

/// Whether two paths are the same place or one lies inside the other, once links, `.` and `..`
/// are resolved (a path that does not exist yet resolves through its nearest existing parent).
fn overlaps(a: &Path, b: &Path) -> bool {
    fn real(p: &Path) -> PathBuf {
        let absolute =
            if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir().unwrap_or_default().join(p) };
        let mut rest = Vec::new();
        let mut cur = absolute.as_path();
        loop {
            if let Ok(r) = cur.canonicalize() {
                return rest.iter().rev().fold(r, |acc: PathBuf, c: &std::ffi::OsString| acc.join(c));
            }
            match (cur.parent(), cur.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    cur = parent;
                }
                _ => return absolute,
            }
        }
    }
    let (a, b) = (real(a), real(b));
    a.starts_with(&b) || b.starts_with(&a)
}

/// Empties a folder that --force allows to be replaced.
fn is_empty_dir(dir: &Path) -> Result<bool> {
    Ok(!dir.exists()
        || std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?.next().is_none())
}

/// Opens one renderer per sweep worker; names the adapter once.
fn renderer_factory() -> impl Fn() -> std::result::Result<Renderer, String> + Sync {
    let said = std::sync::Once::new();
    move || {
        let gpu = render::open(&render::AdapterChoice::from_env()).map_err(|e| e.to_string())?;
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
            let tenth = if p.total == 0 { 10 } else { p.done * 10 / p.total };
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

fn run_sweep(name: &str, out: Option<PathBuf>, jobs: usize, shard: sweep::Shard, force: bool) -> Result<()> {
    let spec = sweep::Sweep::load(name)?;
    if jobs == 0 {
        bail!("--jobs 0: give at least one worker");
    }
    let dir = match out {
        Some(d) => d,
        None => numbered_dir(&format!("sweep-{}", spec.name))?,
    };
    if !is_empty_dir(&dir)? && !sweep::exec::is_sweep_dir(&dir) {
        // --force replaces a sweep's results, never a folder of something else.
        bail!(
            "output folder {} exists and holds something other than a sweep's results: choose another --out \
             (--force replaces only a sweep folder)",
            dir.display()
        );
    }
    if force && Path::new(name).is_file() && overlaps(Path::new(name), &dir) {
        bail!("the sweep file {name} lies inside the output folder {}: choose another --out", dir.display());
    }
    // --force starts a sweep folder over: the new sweep runs in a hidden folder beside it and
    // replaces the earlier results as a whole once it has finished (a forced run that stops or is
    // killed leaves them as they were). Without it, a folder of the same sweep resumes.
    let staged = if force && !is_empty_dir(&dir)? { Some(StagedDir::begin(&dir, true)?) } else { None };
    let work = staged.as_ref().map_or(dir.clone(), |s| s.path().to_path_buf());
    let trials = spec.shard(shard).count();
    eprintln!(
        "sweep {}: {} cells × {} trials = {} trials{}; output {}",
        spec.name,
        spec.cells.len(),
        spec.trials_per_cell,
        spec.total_trials(),
        if shard.count > 1 {
            format!(", shard {}/{}: {trials} of them", shard.index, shard.count)
        } else {
            String::new()
        },
        dir.display()
    );
    let factory = renderer_factory();
    let (bar, tick) = sweep_progress(&spec.name);
    let options = sweep::Options { jobs, shard, progress: Some(&tick) };
    let outcome = sweep::run(&spec, &work, &options, &factory);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let outcome = outcome.with_context(|| match &staged {
        Some(_) => format!("the sweep stopped; the earlier results in {} are kept as they were", dir.display()),
        None => format!("the sweep stopped; finished trials are kept: rerun with --out {} to resume", dir.display()),
    })?;
    if let Some(staged) = staged {
        staged.commit()?;
    }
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
    let first = sweep::exec::load_dir(&dirs[0])?;
    let out = match out {
        Some(d) => d,
        None => numbered_dir(&format!("sweep-{}-merged", first.name))?,
    };
    // However the paths are spelled (./, .., links): the output is none of the inputs, holds none
    // and lies in none.
    if let Some(d) = dirs.iter().find(|d| overlaps(d, &out)) {
        bail!(
            "--out {} and the folder to merge {} are the same or one holds the other: choose a new folder",
            out.display(),
            d.display()
        );
    }
    if !is_empty_dir(&out)? {
        if !force {
            bail!("output folder {} exists and is not empty: choose another --out, or pass --force to replace its contents", out.display());
        }
        if !sweep::exec::is_sweep_dir(&out) {
            bail!(
                "output folder {} holds something other than a sweep's results: choose another --out \
                 (--force replaces only a sweep folder)",
                out.display()
            );
        }
    }
    // Written beside the output and put in its place once complete: a merge that fails or is
    // killed leaves an earlier result as it was.
    let staged = StagedDir::begin(&out, force)?;
    let outcome = sweep::merge(dirs, staged.path())?;
    staged.commit()?;
    println!("merged {} trials from {} folders; {} invalid", outcome.planned, dirs.len(), outcome.invalid);
    print_cells(&first, &out)?;
    println!("wrote {} (trials.csv, cells.csv, plots/)", out.display());
    Ok(())
}

/// An error and its causes, each cause added only where the text so far does not already say it
/// (library errors quote their source in their own message); lines longer than 300 characters
/// (a parser quoting a huge line of its input) are cut.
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
            if l.chars().count() > 300 {
                format!("{}…", l.chars().take(300).collect::<String>())
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}
