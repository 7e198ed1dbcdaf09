//! The comparison table of several runs of one scenario: Markdown for the terminal, CSV and JSON.

use std::path::Path;

use super::output::{write_atomic, Summary};

fn opt(v: Option<f64>) -> String {
    v.map_or("null".to_string(), |v| format!("{v}"))
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".to_string(), |v| format!("{v:.digits$}"))
}

/// The columns of compare.csv, in order.
pub const COLUMNS: [&str; 17] = [
    "controller",
    "predictor",
    "converged",
    "convergence_time_s",
    "max_tracking_error_px",
    "max_joint_velocity_deg_s",
    "final_feature_error_px",
    "vision_rms_error_px",
    "grasped",
    "grasp_position_error_mm",
    "grasp_orientation_error_deg",
    "steps",
    "loop_rate_hz",
    "placed",
    "placement_position_error_mm",
    "placement_orientation_error_deg",
    "cycle_time_s",
];

/// The table for a terminal; assemblies (any row that got to the seat) add the placement.
pub fn markdown(rows: &[Summary]) -> String {
    let assembly = rows.iter().any(|r| r.place_servo_started_s.is_some());
    let mut s = String::from(
        "| controller | predictor | converged | convergence time (s) | max tracking error (px) | max joint velocity (deg/s) | grasped | grasp error (mm / deg) | vision RMS (px) |",
    );
    s.push_str(if assembly { " placed | placement error (mm / deg) | cycle time (s) |\n" } else { "\n" });
    s.push_str("|---|---|---|---|---|---|---|---|---|");
    s.push_str(if assembly { "---|---|---|\n" } else { "\n" });
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} / {} | {} |",
            r.controller,
            r.predictor,
            r.converged,
            cell(r.convergence_time_s, 2),
            cell(r.max_tracking_error_px, 2),
            cell(r.max_joint_velocity_deg_s, 1),
            r.grasped,
            cell(r.grasp_position_error_mm, 2),
            cell(r.grasp_orientation_error_deg, 2),
            cell(r.vision_rms_error_px, 3),
        ));
        if assembly {
            s.push_str(&format!(
                " {} | {} / {} | {} |",
                r.placed,
                cell(r.placement_position_error_mm, 2),
                cell(r.placement_orientation_error_deg, 2),
                cell(r.cycle_time_s, 2)
            ));
        }
        s.push('\n');
    }
    s
}

pub fn csv(rows: &[Summary]) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for r in rows {
        let fields = [
            r.controller.clone(),
            r.predictor.clone(),
            r.converged.to_string(),
            opt(r.convergence_time_s),
            opt(r.max_tracking_error_px),
            opt(r.max_joint_velocity_deg_s),
            opt(r.final_feature_error_px),
            opt(r.vision_rms_error_px),
            r.grasped.to_string(),
            opt(r.grasp_position_error_mm),
            opt(r.grasp_orientation_error_deg),
            r.steps.to_string(),
            format!("{}", r.loop_rate_hz),
            r.placed.to_string(),
            opt(r.placement_position_error_mm),
            opt(r.placement_orientation_error_deg),
            opt(r.cycle_time_s),
        ];
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// Writes compare.csv and compare.json into `dir`.
pub fn write(dir: &Path, rows: &[Summary]) -> std::io::Result<()> {
    write_atomic(&dir.join("compare.csv"), csv(rows).as_bytes())?;
    let json = serde_json::to_string_pretty(rows).expect("serializes");
    write_atomic(&dir.join("compare.json"), json.as_bytes())
}
