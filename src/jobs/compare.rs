//! The compare job (`stereo-servo compare`): one scenario under every controller configuration,
//! and the comparison table of their runs: Markdown for the terminal, CSV and JSON.

use std::path::{Path, PathBuf};

use super::job::{io, Hooks, JobError};
use super::simulate::{self, SimulateOptions};
use super::staging::{Out, StagedDir};
use crate::record::summary::{csv_field, metric_fields, metric_texts, Metric, Summary, METRICS};
use crate::record::write_atomic;
use crate::render::Renderer;
use crate::scenario::Scenario;
use crate::servo::{ControllerKind, PredictorKind};

/// The columns of compare.csv, in order: the configuration, then every metric of a run.
pub fn columns() -> Vec<&'static str> {
    ["controller", "predictor"].into_iter().chain(METRICS.iter().map(|m| m.key)).collect()
}

/// The table for a terminal: the metrics with a label; an assembly's (any row that got to the
/// seat) added for assemblies.
pub fn markdown(rows: &[Summary]) -> String {
    let assembly = rows.iter().any(|r| r.result.place_servo_started_s.is_some());
    let shown: Vec<&Metric> = METRICS.iter().filter(|m| !m.label.is_empty() && (assembly || !m.assembly)).collect();
    let head = |m: &&Metric| if m.unit.is_empty() { m.label.to_string() } else { format!("{} ({})", m.label, m.unit) };
    let mut s = String::from("| controller | predictor |");
    shown.iter().for_each(|m| s.push_str(&format!(" {} |", head(m))));
    s.push_str("\n|---|---|");
    shown.iter().for_each(|_| s.push_str("---|"));
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} | {} |", r.controller, r.predictor));
        metric_texts(r, shown.iter().copied()).iter().for_each(|v| s.push_str(&format!(" {v} |")));
        s.push('\n');
    }
    s
}

/// The name of a configuration as the paper's Table 1 writes it ("Stereo-IBVS + RLS").
pub fn system_name(controller: &str, predictor: &str) -> String {
    let law = match controller {
        "mono" => "Mono-IBVS",
        "stereo" => "Stereo-IBVS",
        "switched" => "Switched stereo",
        "switched_strict" => "Strict three-stage stereo (paper)",
        other => other,
    };
    match predictor {
        "none" => law.to_string(),
        "rls" => format!("{law} + RLS"),
        p => format!("{law} + {p}"),
    }
}

/// The paper's Table 1 layout (tracking and grasping a moving cube): per vision system the
/// tracking error over the tracking window, the joint velocity and the convergence time, with
/// how the run ended beside them.
pub fn table1(rows: &[Summary]) -> String {
    let cell = |v: Option<f64>, d: usize| v.map_or("—".to_string(), |x| format!("{x:.d$}"));
    let mut s = String::from(
        "| vision system | max tracking error (px) | RMS tracking error (px) | max joint velocity (deg/s) | convergence time (s) | outcome |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            system_name(&r.controller, &r.predictor),
            cell(r.metrics.max_tracking_error_px, 2),
            cell(r.metrics.rms_tracking_error_px, 2),
            cell(r.metrics.max_joint_velocity_deg_s, 1),
            cell(r.metrics.convergence_time_s, 2),
            r.outcome
        ));
    }
    s
}

pub fn csv(rows: &[Summary]) -> String {
    let mut s = columns().join(",");
    s.push('\n');
    for r in rows {
        let mut fields = vec![r.controller.clone(), r.predictor.clone()];
        fields.extend(metric_fields(Some(r), METRICS.iter(), "null"));
        s.push_str(&fields.iter().map(|f| csv_field(f)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// Writes compare.csv and compare.json into `dir`.
pub fn write(dir: &Path, rows: &[Summary]) -> std::io::Result<()> {
    write_atomic(&dir.join("compare.csv"), csv(rows).as_bytes())?;
    crate::record::write_json(&dir.join("compare.json"), &rows)
}

/// The configurations of the comparison: the paper's four (Table 1), the switched law and the
/// paper's strict three-stage law with the paper's predictor, and the stereo and switched laws
/// with the world-track predictor.
pub const CONFIGURATIONS: [(ControllerKind, PredictorKind); 8] = [
    (ControllerKind::Mono, PredictorKind::None),
    (ControllerKind::Stereo, PredictorKind::None),
    (ControllerKind::Mono, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::Rls),
    (ControllerKind::Switched, PredictorKind::Rls),
    (ControllerKind::SwitchedStrict, PredictorKind::Rls),
    (ControllerKind::Stereo, PredictorKind::World),
    (ControllerKind::Switched, PredictorKind::World),
];

/// Runs `base` with each of [`CONFIGURATIONS`] into `out` (default `out/<scenario>-NNN`): one
/// folder per configuration (`<controller>-<predictor>/`), and `compare.csv` and `compare.json`.
/// Returns the folder and the summaries in the order of [`CONFIGURATIONS`].
pub fn compare(
    base: &Scenario,
    mut renderer: Option<&mut Renderer>,
    out: Option<&Path>,
    force: bool,
    hooks: Hooks,
) -> Result<(PathBuf, Vec<Summary>), JobError> {
    let Hooks { mut progress, stop, .. } = hooks;
    let staged = StagedDir::begin_out(Out::new(out, &base.name), force, &base.inputs)?;
    let dir = staged.path().to_path_buf();
    let mut rows = Vec::new();
    for (kind, predictor) in CONFIGURATIONS {
        let mut scenario = base.clone();
        scenario.controller.kind = kind;
        scenario.controller.predictor = predictor;
        let label = format!("{} + {}", kind.as_str(), predictor.as_str());
        let mut tick = |k: usize, n: usize| {
            if let Some(p) = progress.as_mut() {
                p(&label, k, n)
            }
        };
        let finished = simulate::simulate(
            &scenario,
            renderer.as_deref_mut(),
            SimulateOptions { progress: Some(&mut tick), stop, ..SimulateOptions::default() },
        )?;
        let sub = dir.join(format!("{}-{}", kind.as_str(), predictor.as_str()));
        std::fs::create_dir_all(&sub).map_err(io("cannot create", &sub))?;
        simulate::write_outputs(&sub, &finished).map_err(io("cannot write results into", &sub))?;
        simulate::write_plots(&sub, &scenario, &finished).map_err(JobError::Plots)?;
        rows.push(finished.summary);
    }
    write(&dir, &rows).map_err(io("cannot write the comparison into", &dir))?;
    let folder = staged.commit()?;
    Ok((folder, rows))
}
