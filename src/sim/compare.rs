//! The comparison table of several runs of one scenario: Markdown for the terminal, CSV and JSON.

use std::path::Path;

use super::output::{csv_field, metric_fields, metric_text, write_atomic, Metric, Summary, METRICS};

/// The columns of compare.csv, in order: the configuration, then every metric of a run.
pub fn columns() -> Vec<&'static str> {
    ["controller", "predictor"].into_iter().chain(METRICS.iter().map(|m| m.key)).collect()
}

/// The table for a terminal: the metrics with a label; an assembly's (any row that got to the
/// seat) added for assemblies.
pub fn markdown(rows: &[Summary]) -> String {
    let assembly = rows.iter().any(|r| r.place_servo_started_s.is_some());
    let shown: Vec<&Metric> = METRICS.iter().filter(|m| !m.label.is_empty() && (assembly || !m.assembly)).collect();
    let head = |m: &&Metric| if m.unit.is_empty() { m.label.to_string() } else { format!("{} ({})", m.label, m.unit) };
    let mut s = String::from("| controller | predictor |");
    shown.iter().for_each(|m| s.push_str(&format!(" {} |", head(m))));
    s.push_str("\n|---|---|");
    shown.iter().for_each(|_| s.push_str("---|"));
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} | {} |", r.controller, r.predictor));
        shown.iter().for_each(|m| s.push_str(&format!(" {} |", metric_text(r, m))));
        s.push('\n');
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
