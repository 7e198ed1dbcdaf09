//! `log.csv`: one row per control step, every number in its shortest exact form (the README's
//! "log.csv" lists the columns).

use nalgebra::Isometry3;

use crate::servo::POINTS;
use crate::sim::StepRecord;

/// The header of log.csv.
pub fn csv_header() -> String {
    let mut cols: Vec<String> = vec!["t".into(), "phase".into(), "stage".into()];
    cols.extend((1..=6).map(|i| format!("q{i}")));
    cols.extend((1..=6).map(|i| format!("dq{i}")));
    for frame in ["flange", "rig", "cube", "fixture"] {
        for c in ["x", "y", "z", "qw", "qx", "qy", "qz"] {
            cols.push(format!("{frame}_{c}"));
        }
    }
    for i in 0..POINTS {
        cols.extend([format!("ul{i}"), format!("vl{i}"), format!("ur{i}"), format!("vr{i}")]);
        cols.extend([format!("ul{i}_true"), format!("vl{i}_true"), format!("ur{i}_true"), format!("vr{i}_true")]);
        cols.extend([format!("z{i}"), format!("z{i}_true")]);
    }
    cols.extend(["err_px", "cond", "vx", "vy", "vz", "wx", "wy", "wz"].map(String::from));
    cols.join(",")
}

fn num(out: &mut String, v: f64) {
    use std::fmt::Write;
    out.push(',');
    if v.is_finite() {
        // Shortest representation that round-trips: deterministic and exact.
        let _ = write!(out, "{v}");
    } else {
        out.push_str("nan");
    }
}

fn pose(out: &mut Vec<f64>, p: Option<&Isometry3<f64>>) {
    match p {
        Some(p) => {
            let t = p.translation.vector;
            let q = p.rotation.quaternion();
            out.extend([t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
        }
        None => out.extend([f64::NAN; 7]),
    }
}

/// The numeric columns of a log row, in [`csv_header`]'s order without `phase` and `stage`
/// (`t` first, then `q1` on): what bindings hand out as numbers.
pub fn row_values(r: &StepRecord) -> Vec<f64> {
    let mut v = Vec::with_capacity(96);
    v.push(r.t);
    v.extend(r.q);
    v.extend(r.dq);
    pose(&mut v, r.world_from_flange.as_ref());
    pose(&mut v, Some(&r.world_from_true_rig));
    pose(&mut v, Some(&r.world_from_cube));
    pose(&mut v, r.world_from_fixture.as_ref());
    for i in 0..POINTS {
        v.extend(r.measured[i]);
        v.extend(r.truth[i]);
        v.extend([r.depth[i], r.depth_true[i]]);
    }
    v.extend([r.err_px, r.cond]);
    v.extend(r.twist.iter());
    v
}

/// One row of log.csv.
pub fn csv_row(r: &StepRecord) -> String {
    let mut s = String::with_capacity(1024);
    let values = row_values(r);
    s.push_str(&format!("{}", r.t));
    s.push(',');
    s.push_str(r.phase.as_str());
    s.push(',');
    s.push_str(r.stage);
    values[1..].iter().for_each(|&v| num(&mut s, v));
    s
}

/// log.csv as one string.
pub fn csv(records: &[StepRecord]) -> String {
    let mut s = csv_header();
    s.push('\n');
    for r in records {
        s.push_str(&csv_row(r));
        s.push('\n');
    }
    s
}
