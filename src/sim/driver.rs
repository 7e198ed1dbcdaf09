//! Runs a scenario to the end and writes its outputs into a folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::output::{self, Summary};
use super::run::{RunOutcome, SimError, Simulator, StepRecord};
use super::scenario::Scenario;
use crate::render::Renderer;

/// The result of a finished run.
pub struct Finished {
    pub records: Vec<StepRecord>,
    pub outcome: RunOutcome,
    pub summary: Summary,
}

/// Options of a run.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Write left, right and external PNGs of every frame into this folder.
    pub frames: Option<PathBuf>,
    /// Called after each step with (step, total).
    pub progress: Option<&'a mut dyn FnMut(usize, usize)>,
}

/// Runs `scenario` to its end.
pub fn run(
    scenario: &Scenario,
    renderer: Option<&mut Renderer>,
    mut options: RunOptions,
) -> Result<Finished, SimError> {
    let started = Instant::now();
    let mut sim = Simulator::new(scenario.clone(), renderer, options.frames.is_some())?;
    let total = sim.steps();
    let mut records = Vec::with_capacity(total);
    let mut frame_error: Option<String> = None;
    loop {
        let record = match &options.frames {
            Some(dir) => {
                let dir = dir.clone();
                let mut sink = |k: usize, l: &image::GrayImage, r: &image::GrayImage, e: Option<&image::RgbaImage>| {
                    let save = || -> Result<(), image::ImageError> {
                        l.save(dir.join(format!("left_{k:05}.png")))?;
                        r.save(dir.join(format!("right_{k:05}.png")))?;
                        if let Some(e) = e {
                            e.save(dir.join(format!("external_{k:05}.png")))?;
                        }
                        Ok(())
                    };
                    if let Err(err) = save() {
                        frame_error.get_or_insert(err.to_string());
                    }
                };
                sim.step(Some(&mut sink))?
            }
            None => sim.step(None)?,
        };
        let Some(record) = record else { break };
        records.push(record);
        if let Some(p) = options.progress.as_mut() {
            p(records.len(), total);
        }
        if let Some(e) = frame_error.take() {
            return Err(SimError::Invalid(format!("cannot write frames: {e}")));
        }
    }
    let outcome = sim.outcome.clone();
    let summary = Summary::new(scenario, &outcome, &records, started.elapsed().as_secs_f64());
    Ok(Finished { records, outcome, summary })
}

/// Writes log.csv and summary.json into `dir` (which must exist).
pub fn write_outputs(dir: &Path, finished: &Finished) -> std::io::Result<()> {
    output::write_atomic(&dir.join("log.csv"), output::csv(&finished.records).as_bytes())?;
    let json = serde_json::to_string_pretty(&finished.summary).expect("summary serializes");
    output::write_atomic(&dir.join("summary.json"), json.as_bytes())
}

/// Writes the figures of a run into `dir/plots`.
pub fn write_plots(dir: &Path, scenario: &Scenario, finished: &Finished) -> Result<(), String> {
    // The velocity limit line: the built-in PRBT's (the same on every joint), read from its URDF.
    let limit = (scenario.robot.platform == super::scenario::Platform::Arm && scenario.robot.urdf == "builtin")
        .then(|| crate::robot::urdf::prbt().limits()[0].velocity);
    super::plots::write(
        &dir.join("plots"),
        &finished.records,
        &finished.outcome,
        (scenario.camera.width, scenario.camera.height),
        limit,
    )
    .map_err(|e| e.to_string())
}
