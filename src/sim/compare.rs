//! The comparison table of several runs of one scenario: Markdown for the terminal, CSV and JSON.

use std::path::Path;

use super::output::{csv_field, metric_fields, metric_texts, write_atomic, Metric, Summary, METRICS};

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
            cell(r.max_tracking_error_px, 2),
            cell(r.rms_tracking_error_px, 2),
            cell(r.max_joint_velocity_deg_s, 1),
            cell(r.convergence_time_s, 2),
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
    let json = serde_json::to_string_pretty(rows).expect("serializes");
    write_atomic(&dir.join("compare.json"), json.as_bytes())
}
