//! The run job: one scenario into a folder of its own (`stereo-servo run`, and `stereo-servo
//! render`, which is a run held where it starts: [`Outputs::hold`]).

use std::io::Write;
use std::path::{Path, PathBuf};

use super::job::{io, Hooks, JobError, Outputs, Warning};
use super::simulate::{self, SimulateOptions};
use super::staging::{Out, StagedDir};
use crate::record::summary::Summary;
use crate::render::Renderer;
use crate::scenario::Scenario;
use crate::sim::capture::CaptureStats;

/// A frames run that would write more than this (before compression) says so before it starts.
pub const FRAMES_WARNING_BYTES: f64 = 4e9;

/// Runs `scenario` into `out` (default `out/<scenario>-NNN`): `log.csv`, `summary.json`,
/// `plots/`, and what `outputs` asks for (a hold run always writes its frames). Returns the
/// folder, the summary and how the frames were captured.
pub fn run(
    scenario: &Scenario,
    renderer: Option<&mut Renderer>,
    out: Option<&Path>,
    force: bool,
    outputs: Outputs,
    hooks: Hooks,
) -> Result<(PathBuf, Summary, CaptureStats), JobError> {
    let frames = outputs.frames || outputs.hold;
    let Hooks { mut progress, mut warn, stop } = hooks;
    let staged = StagedDir::begin_out(Out::new(out, &scenario.name), force, &scenario.inputs)?;
    let dir = staged.path().to_path_buf();
    let frames_dir = if frames {
        // Before the run: what frames will write, at most (the PNGs compress, typically 3 to 5
        // times): two gray eye images (16-bit from a deeper sensor), one RGBA overview and two
        // 16-bit depth images per step.
        let steps = (scenario.duration_s / scenario.dt).round();
        let pixels = scenario.camera.width as f64 * scenario.camera.height as f64;
        let sensor = &scenario.camera.sensor;
        let deep = sensor.model == crate::camera::sensor::SensorModel::Emva && sensor.bits > 8;
        let eye_bytes = if deep { 2.0 } else { 1.0 };
        let per_step = 2.0 * eye_bytes * pixels + 640.0 * 480.0 * 4.0 + 2.0 * 2.0 * pixels;
        let bytes = steps * per_step;
        if let (true, Some(w)) = (bytes > FRAMES_WARNING_BYTES, warn.as_mut()) {
            w(&Warning::LargeFrames { steps: steps as usize, bytes, folder: staged.target().to_path_buf() });
        }
        let d = dir.join("frames");
        std::fs::create_dir_all(&d).map_err(io("cannot create", &d))?;
        Some(d)
    } else {
        None
    };
    let total = (scenario.duration_s / scenario.dt).round() as usize;
    let label = scenario.name.clone();
    let mut tick = |k: usize, n: usize| {
        if let Some(p) = progress.as_mut() {
            p(&label, k, n)
        }
    };
    // log.csv streams to a temporary file, renamed when the run is complete: an interrupted run
    // leaves no half-written log, and a long run does not hold its log in memory.
    let log_tmp = dir.join("log.csv.tmp");
    let file = std::fs::File::create(&log_tmp).map_err(io("cannot create", &log_tmp))?;
    let mut log = std::io::BufWriter::new(file);
    // Plots need no more than ~20 000 points.
    let keep_every = (total / 20_000).max(1);
    let options = SimulateOptions {
        frames: frames_dir,
        progress: Some(&mut tick),
        log: Some(&mut log),
        keep_every,
        hold: outputs.hold,
        video: outputs.video.then(|| dir.clone()),
        full_frames: outputs.full_frames,
        warn: warn.as_mut().map(|w| &mut **w as &mut dyn FnMut(&Warning)),
        stop,
    };
    let finished = simulate::simulate(scenario, renderer, options)?;
    let file = log.into_inner().map_err(|e| e.into_error()).and_then(|mut f| f.flush().and(f.sync_all()));
    file.map_err(io("cannot write", &log_tmp))?;
    std::fs::rename(&log_tmp, dir.join("log.csv")).map_err(io("cannot write log.csv into", &dir))?;
    simulate::write_summary(&dir, &finished.summary).map_err(io("cannot write summary.json into", &dir))?;
    simulate::write_plots(&dir, scenario, &finished).map_err(JobError::Plots)?;
    let folder = staged.commit()?;
    Ok((folder, finished.summary, finished.capture))
}
