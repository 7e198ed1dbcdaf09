//! Scoring a detector's corners against a dataset's exact ones (`stereo-servo eval`): error
//! statistics overall, per camera, per corner and per phase, detection and false-detection
//! rates, the error against distance and viewing angle, and thresholds a vision pipeline's CI
//! can hold a detector to.
//!
//! A detections file is CSV with the columns `frame,camera,corner,u,v` (any order, other columns
//! ignored): `camera` is `left` or `right` (or 0, 1), `corner` 0–3 numbered as the dataset's, `u`
//! and `v` pixels; an empty, `nan` or absent value is a corner not found. The frames the file
//! names are scored, every corner of both cameras of each (a corner without a row is not found);
//! frames it does not name are not scored.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::record::plots::{xy_plot, XyPoint};
use crate::servo::POINTS;

/// Why a dataset or a detections file cannot be scored.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    #[error("{path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}, line {line}: {message}")]
    Line { path: PathBuf, line: usize, message: String },
    #[error(transparent)]
    Folder(#[from] super::staging::StagingError),
    #[error("cannot write the evaluation into {path}: {}", crate::io_message(error))]
    Write { path: PathBuf, error: std::io::Error },
}

fn read_err(path: &Path, message: impl std::fmt::Display) -> EvalError {
    EvalError::Read { path: path.to_path_buf(), message: message.to_string() }
}

/// The most bytes of one table (frames.csv, corners.csv, a detections file): a dataset of
/// 10⁶ frames. Read into memory once; scoring keeps some 100 bytes per corner of the frames
/// scored, whatever the file.
pub const MAX_TABLE_BYTES: u64 = 1 << 28;

/// A CSV table: its header's columns by name, and its text, split into rows as they are read
/// (no copy of a cell is kept).
struct Table {
    path: PathBuf,
    columns: BTreeMap<String, usize>,
    text: String,
    /// Where the rows start: after the header line.
    body: usize,
    /// The header's line number (1-based).
    header_line: usize,
}

impl Table {
    fn read(path: &Path, max_bytes: u64) -> Result<Table, EvalError> {
        let text =
            crate::files::read_text(path, "a table", max_bytes).map_err(|e| read_err(path, crate::io_message(&e)))?;
        let (mut offset, mut header) = (0, None);
        for (i, line) in text.split_inclusive('\n').enumerate() {
            offset += line.len();
            if !line.trim().is_empty() {
                header = Some((i + 1, line));
                break;
            }
        }
        let (header_line, header) = header.ok_or_else(|| read_err(path, "is empty: a header line is needed"))?;
        let mut columns = BTreeMap::new();
        for (i, c) in header.split(',').enumerate() {
            if columns.insert(c.trim().to_string(), i).is_some() {
                return Err(read_err(path, format!("its header names the column '{}' twice", c.trim())));
            }
        }
        Ok(Table { path: path.to_path_buf(), columns, body: offset, header_line, text })
    }

    /// The rows after the header that are not blank: (line number, cells).
    fn rows(&self) -> impl Iterator<Item = (usize, Vec<&str>)> {
        self.text[self.body..]
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| (self.header_line + 1 + i, l.split(',').map(str::trim).collect()))
    }

    fn column(&self, name: &str) -> Result<usize, EvalError> {
        self.columns.get(name).copied().ok_or_else(|| {
            read_err(
                &self.path,
                format!(
                    "has no column '{name}' (columns: {})",
                    self.columns.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })
    }

    fn cell<'a>(&self, row: &[&'a str], line: usize, col: usize) -> Result<&'a str, EvalError> {
        row.get(col).copied().ok_or_else(|| EvalError::Line {
            path: self.path.clone(),
            line,
            message: format!("has {} values, fewer than the header's columns", row.len()),
        })
    }

    fn number(&self, row: &[&str], line: usize, col: usize) -> Result<f64, EvalError> {
        let c = self.cell(row, line, col)?;
        if c.is_empty() || c.eq_ignore_ascii_case("nan") {
            return Ok(f64::NAN);
        }
        c.parse::<f64>().map_err(|_| EvalError::Line {
            path: self.path.clone(),
            line,
            message: format!("'{c}' is not a number"),
        })
    }

    /// A whole number in `0..end` (a frame, a corner): anything else is an error that says so.
    fn index(&self, row: &[&str], line: usize, col: usize, what: &str, end: usize) -> Result<usize, EvalError> {
        let x = self.number(row, line, col)?;
        if x >= 0.0 && x.fract() == 0.0 && x < end as f64 {
            Ok(x as usize)
        } else {
            Err(EvalError::Line {
                path: self.path.clone(),
                line,
                message: format!("{what} {} must be a whole number from 0 to {}", self.cell(row, line, col)?, end - 1),
            })
        }
    }
}

/// The names of the phases a dataset's frames.csv may hold.
const PHASES: &[&str] = &["servo", "approach", "lift", "transfer", "place", "insert", "retreat", "done"];
/// The visibilities of a corner in corners.csv.
const VISIBILITIES: &[&str] = &["visible", "occluded", "outside", "behind"];

fn camera_index(name: &str) -> Option<usize> {
    match name {
        "left" | "0" => Some(0),
        "right" | "1" => Some(1),
        _ => None,
    }
}

/// One scored corner image.
#[derive(Debug, Clone, Serialize)]
pub struct Scored {
    /// The dataset's sensor noise (gray levels).
    pub noise_sigma: f64,
    pub frame: usize,
    pub camera: &'static str,
    pub corner: usize,
    pub phase: &'static str,
    pub visibility: &'static str,
    pub u: f64,
    pub v: f64,
    pub u_true: f64,
    pub v_true: f64,
    /// Distance from the exact pixel (NaN when not detected or no exact pixel in the image).
    pub error_px: f64,
    pub depth_m: f64,
    /// Between the line of sight and the face's normal, degrees (0: seen head-on).
    pub view_angle_deg: f64,
}

/// Error statistics of a set of detections, pixels.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ErrorStats {
    pub count: usize,
    pub rms_px: Option<f64>,
    pub median_px: Option<f64>,
    pub p95_px: Option<f64>,
    pub p99_px: Option<f64>,
    pub max_px: Option<f64>,
    pub mean_u_px: Option<f64>,
    pub mean_v_px: Option<f64>,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    // Linear interpolation between order statistics (numpy's default).
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < sorted.len() {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    } else {
        sorted[i]
    }
}

impl ErrorStats {
    fn of<'a>(scored: impl Iterator<Item = &'a Scored>) -> ErrorStats {
        let hits: Vec<&Scored> = scored.filter(|s| s.error_px.is_finite()).collect();
        let mut e: Vec<f64> = hits.iter().map(|s| s.error_px).collect();
        e.sort_by(f64::total_cmp);
        let n = e.len();
        let some = |v: f64| (n > 0).then_some(v);
        // Each term divided before it is summed, and the RMS scaled by the largest error: an error
        // near f64::MAX (a detector's garbage) counts as the huge error it is, never as ∞ or NaN
        // that the statistics would leave out.
        let mean = |f: &dyn Fn(&Scored) -> f64| {
            some(hits.iter().map(|s| f(s).clamp(-f64::MAX, f64::MAX) / n as f64).sum::<f64>())
        };
        let largest = e.last().copied().unwrap_or(0.0);
        let rms = if largest > 0.0 {
            largest * (e.iter().map(|x| (x / largest).powi(2)).sum::<f64>() / n as f64).sqrt()
        } else {
            0.0
        };
        ErrorStats {
            count: n,
            rms_px: some(rms),
            median_px: (n > 0).then(|| quantile(&e, 0.5)),
            p95_px: (n > 0).then(|| quantile(&e, 0.95)),
            p99_px: (n > 0).then(|| quantile(&e, 0.99)),
            max_px: e.last().copied(),
            mean_u_px: mean(&|s| s.u - s.u_true),
            mean_v_px: mean(&|s| s.v - s.v_true),
        }
    }
}

/// A bin of the error against a quantity.
#[derive(Debug, Clone, Serialize)]
pub struct Bin {
    pub from: f64,
    pub to: f64,
    pub stats: ErrorStats,
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The (dataset, detections) pairs scored, each with its noise level and frames.
    pub inputs: Vec<Input>,
    /// The datasets' sensor noise (gray levels), when they all share one.
    pub noise_sigma: Option<f64>,
    pub frames_scored: usize,
    /// Over the corner images whose exact pixel lies in the image (visible or occluded).
    pub errors: ErrorStats,
    pub per_camera: BTreeMap<String, ErrorStats>,
    pub per_corner: BTreeMap<String, ErrorStats>,
    /// servo, approach, place (place and insert), and the other phases.
    pub per_phase: BTreeMap<String, ErrorStats>,
    /// Detected visible corners / visible corners.
    pub detection_rate: Option<f64>,
    pub visible: usize,
    pub detected_visible: usize,
    /// Detections of corners hidden by a surface (counted in the errors, as the run's summary
    /// counts them).
    pub detected_occluded: usize,
    /// Detections of corners outside the image or behind the camera / all detections.
    pub false_detection_rate: Option<f64>,
    pub false_detections: usize,
    pub detections: usize,
    pub by_distance: Vec<Bin>,
    pub by_view_angle: Vec<Bin>,
    /// One bin per noise level among the datasets (`from` = `to` = σ).
    pub by_noise: Vec<Bin>,
}

/// One scored pair of files.
#[derive(Debug, Clone, Serialize)]
pub struct Input {
    pub dataset: String,
    pub detections: String,
    pub noise_sigma: f64,
    pub frames_scored: usize,
}

fn phase_group(phase: &str) -> &str {
    match phase {
        "servo" | "approach" => phase,
        "place" | "insert" => "place",
        _ => "other",
    }
}

/// Scores `detections` against the dataset in `dataset` (a run's folder with dataset.json).
pub fn evaluate(dataset: &Path, detections: &Path) -> Result<(Report, Vec<Scored>), EvalError> {
    evaluate_all(&[(dataset.to_path_buf(), detections.to_path_buf())])
}

/// Scores several (dataset, detections) pairs as one (e.g. the same scenario at several noise
/// levels: the report's `by_noise` then holds the error against the noise).
pub fn evaluate_all(pairs: &[(PathBuf, PathBuf)]) -> Result<(Report, Vec<Scored>), EvalError> {
    let mut inputs = Vec::new();
    let mut scored = Vec::new();
    for (dataset, detections) in pairs {
        let (noise_sigma, frames, mut s) = score(dataset, detections)?;
        inputs.push(Input {
            dataset: dataset.display().to_string(),
            detections: detections.display().to_string(),
            noise_sigma,
            frames_scored: frames,
        });
        scored.append(&mut s);
    }
    Ok((summarize(inputs, &scored), scored))
}

/// A frame of a dataset as scoring needs it.
struct FrameInfo {
    phase: &'static str,
    eyes: [Point3<f64>; 2],
    /// The face's corners (world) and its normal.
    corners: [Point3<f64>; POINTS],
    normal: Vector3<f64>,
}

/// The frames of a dataset (frames.csv): phase, the cameras' centres and the target's face.
fn read_frames(dataset: &Path, n_frames: usize) -> Result<BTreeMap<usize, FrameInfo>, EvalError> {
    let frames = Table::read(&dataset.join("frames.csv"), MAX_TABLE_BYTES)?;
    let col = |t: &Table, n: &str| t.column(n);
    let (f_frame, f_phase, f_size) = (col(&frames, "frame")?, col(&frames, "phase")?, col(&frames, "target_size_m")?);
    let pose_cols = |t: &Table, p: &str| -> Result<Vec<usize>, EvalError> {
        ["x", "y", "z", "qw", "qx", "qy", "qz"].iter().map(|c| t.column(&format!("{p}_{c}"))).collect()
    };
    let (left_cols, right_cols, target_cols) =
        (pose_cols(&frames, "left")?, pose_cols(&frames, "right")?, pose_cols(&frames, "target")?);
    let mut info: BTreeMap<usize, FrameInfo> = BTreeMap::new();
    for (line, row) in frames.rows() {
        let (line, row) = (&line, &row[..]);
        let k = frames.index(row, *line, f_frame, "frame", n_frames)?;
        let pose = |cols: &[usize]| -> Result<(Point3<f64>, UnitQuaternion<f64>), EvalError> {
            let v: Vec<f64> = cols.iter().map(|&c| frames.number(row, *line, c)).collect::<Result<_, _>>()?;
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]));
            Ok((Point3::new(v[0], v[1], v[2]), q))
        };
        let (l, _) = pose(&left_cols)?;
        let (r, _) = pose(&right_cols)?;
        let (target_p, target_q) = pose(&target_cols)?;
        let size = frames.number(row, *line, f_size)?;
        let corners = crate::sim::world::face_corners(size).map(|c| target_p + target_q * c.coords);
        let phase = frames.cell(row, *line, f_phase)?;
        let phase = PHASES.iter().copied().find(|p| *p == phase).ok_or_else(|| EvalError::Line {
            path: frames.path.clone(),
            line: *line,
            message: format!("phase '{phase}' is none of {}", PHASES.join(", ")),
        })?;
        let this = FrameInfo { phase, eyes: [l, r], corners, normal: target_q * Vector3::z() };
        if info.insert(k, this).is_some() {
            return Err(EvalError::Line {
                path: frames.path.clone(),
                line: *line,
                message: format!("frame {k} is given twice"),
            });
        }
    }
    Ok(info)
}

/// A corner of one camera in one frame: (frame, camera, corner).
type Key = (usize, usize, usize);
/// The exact corners: (u, v, depth, visibility) by key.
type Truth = BTreeMap<Key, (f64, f64, f64, &'static str)>;
/// The detected corners: (u, v) by key.
type Found = BTreeMap<Key, (f64, f64)>;

/// The exact corners of a dataset (corners.csv): (u, v, depth, visibility) by key.
fn read_truth(dataset: &Path, n_frames: usize) -> Result<Truth, EvalError> {
    let col = |t: &Table, n: &str| t.column(n);
    let corners = Table::read(&dataset.join("corners.csv"), MAX_TABLE_BYTES)?;
    let (c_frame, c_cam, c_corner, c_u, c_v, c_depth, c_vis) = (
        col(&corners, "frame")?,
        col(&corners, "camera")?,
        col(&corners, "corner")?,
        col(&corners, "u")?,
        col(&corners, "v")?,
        col(&corners, "depth_m")?,
        col(&corners, "visibility")?,
    );
    let mut truth = Truth::new();
    for (line, row) in corners.rows() {
        let (line, row) = (&line, &row[..]);
        let bad = |message: String| EvalError::Line { path: corners.path.clone(), line: *line, message };
        let cam =
            camera_index(corners.cell(row, *line, c_cam)?).ok_or_else(|| bad("camera must be left or right".into()))?;
        let key = (
            corners.index(row, *line, c_frame, "frame", n_frames)?,
            cam,
            corners.index(row, *line, c_corner, "corner", POINTS)?,
        );
        let vis = corners.cell(row, *line, c_vis)?;
        let vis = VISIBILITIES
            .iter()
            .copied()
            .find(|v| *v == vis)
            .ok_or_else(|| bad(format!("visibility '{vis}' is none of {}", VISIBILITIES.join(", "))))?;
        let old = truth.insert(
            key,
            (
                corners.number(row, *line, c_u)?,
                corners.number(row, *line, c_v)?,
                corners.number(row, *line, c_depth)?,
                vis,
            ),
        );
        if old.is_some() {
            return Err(bad(format!(
                "frame {}, {} camera, corner {} is given twice",
                key.0,
                ["left", "right"][cam],
                key.2
            )));
        }
    }
    Ok(truth)
}

/// The detections (a detections CSV): (u, v) by key, and the frames named, each checked against
/// the dataset's `n_frames`.
fn read_detections(detections: &Path, n_frames: usize) -> Result<(Found, BTreeSet<usize>), EvalError> {
    let col = |t: &Table, n: &str| t.column(n);
    let det = Table::read(detections, MAX_TABLE_BYTES)?;
    let (d_frame, d_cam, d_corner, d_u, d_v) =
        (col(&det, "frame")?, col(&det, "camera")?, col(&det, "corner")?, col(&det, "u")?, col(&det, "v")?);
    let mut found = Found::new();
    let mut scored_frames = BTreeSet::new();
    for (line, row) in det.rows() {
        let (line, row) = (&line, &row[..]);
        let bad = |message: String| EvalError::Line { path: det.path.clone(), line: *line, message };
        let frame = det.number(row, *line, d_frame)?;
        if !(frame >= 0.0 && frame.fract() == 0.0 && (frame as usize) < n_frames) {
            return Err(bad(format!("frame {frame} is not one of the dataset's 0..{n_frames}")));
        }
        let cam = camera_index(det.cell(row, *line, d_cam)?).ok_or_else(|| {
            bad(format!("camera '{}' must be left or right (or 0, 1)", det.cell(row, *line, d_cam).unwrap_or("")))
        })?;
        let corner = det.number(row, *line, d_corner)?;
        if !(corner >= 0.0 && corner.fract() == 0.0 && (corner as usize) < POINTS) {
            return Err(bad(format!("corner {corner} must be 0 to {}", POINTS - 1)));
        }
        let (u, v) = (det.number(row, *line, d_u)?, det.number(row, *line, d_v)?);
        if u.is_infinite() || v.is_infinite() {
            return Err(bad("an infinite pixel: use nan (or leave it empty) for a corner not found".into()));
        }
        let key = (frame as usize, cam, corner as usize);
        scored_frames.insert(key.0);
        if found.insert(key, (u, v)).is_some() {
            return Err(bad(format!(
                "frame {}, {} camera, corner {} is given twice",
                key.0,
                ["left", "right"][cam],
                key.2
            )));
        }
    }
    Ok((found, scored_frames))
}

fn score(dataset: &Path, detections: &Path) -> Result<(f64, usize, Vec<Scored>), EvalError> {
    let meta_path = dataset.join("dataset.json");
    let meta: serde_json::Value =
        serde_json::from_str(&crate::files::read_text(&meta_path, "dataset.json", 1 << 20).map_err(|e| {
            read_err(
                &meta_path,
                format!(
                    "{} (is {} a dataset, the folder of a run that wrote its frames?)",
                    crate::io_message(&e),
                    dataset.display()
                ),
            )
        })?)
        .map_err(|e| read_err(&meta_path, e))?;
    let n_frames = meta["frames"].as_u64().ok_or_else(|| read_err(&meta_path, "has no 'frames' count"))? as usize;
    let noise_sigma = meta["noise_sigma"].as_f64().unwrap_or(f64::NAN);
    let info = read_frames(dataset, n_frames)?;
    let truth = read_truth(dataset, n_frames)?;
    let (found, scored_frames) = read_detections(detections, n_frames)?;
    // Score every corner of both cameras of every frame named.
    let mut scored = Vec::new();
    for &frame in &scored_frames {
        let fi =
            info.get(&frame).ok_or_else(|| read_err(&dataset.join("frames.csv"), format!("has no frame {frame}")))?;
        for cam in 0..2 {
            for corner in 0..POINTS {
                let (ut, vt, depth, vis) = truth.get(&(frame, cam, corner)).copied().ok_or_else(|| {
                    read_err(
                        &dataset.join("corners.csv"),
                        format!("has no row for frame {frame}, camera {cam}, corner {corner}"),
                    )
                })?;
                let (u, v) = found.get(&(frame, cam, corner)).copied().unwrap_or((f64::NAN, f64::NAN));
                let detected = u.is_finite() && v.is_finite();
                let in_image = vis == "visible" || vis == "occluded";
                // Finite however far off: a detection at 1e308 px is an error of f64::MAX, which
                // every limit fails, not an overflow to ∞ that the statistics would leave out.
                let error_px = if detected && in_image { (u - ut).hypot(v - vt).min(f64::MAX) } else { f64::NAN };
                // The line of sight to the corner, against the face's normal.
                let c = fi.corners[corner];
                let sight = fi.eyes[cam] - c;
                let view_angle_deg = (sight.dot(&fi.normal).abs() / sight.norm()).clamp(0.0, 1.0).acos().to_degrees();
                scored.push(Scored {
                    noise_sigma,
                    frame,
                    camera: ["left", "right"][cam],
                    corner,
                    phase: fi.phase,
                    visibility: vis,
                    u,
                    v,
                    u_true: ut,
                    v_true: vt,
                    error_px,
                    depth_m: depth,
                    view_angle_deg,
                });
            }
        }
    }
    Ok((noise_sigma, scored_frames.len(), scored))
}

fn bins(scored: &[Scored], value: impl Fn(&Scored) -> f64, width: f64) -> Vec<Bin> {
    let mut groups: BTreeMap<i64, Vec<&Scored>> = BTreeMap::new();
    for s in scored.iter().filter(|s| s.error_px.is_finite() && value(s).is_finite()) {
        groups.entry((value(s) / width).floor() as i64).or_default().push(s);
    }
    groups
        .into_iter()
        .map(|(k, g)| Bin { from: k as f64 * width, to: (k + 1) as f64 * width, stats: ErrorStats::of(g.into_iter()) })
        .collect()
}

fn summarize(inputs: Vec<Input>, scored: &[Scored]) -> Report {
    let visible = scored.iter().filter(|s| s.visibility == "visible").count();
    let detected = |s: &&Scored| s.u.is_finite() && s.v.is_finite();
    let detected_visible = scored.iter().filter(|s| s.visibility == "visible").filter(detected).count();
    let detected_occluded = scored.iter().filter(|s| s.visibility == "occluded").filter(detected).count();
    let detections = scored.iter().filter(detected).count();
    let false_detections =
        scored.iter().filter(|s| s.visibility == "outside" || s.visibility == "behind").filter(detected).count();
    let mut per_camera = BTreeMap::new();
    for cam in ["left", "right"] {
        per_camera.insert(cam.to_string(), ErrorStats::of(scored.iter().filter(|s| s.camera == cam)));
    }
    let mut per_corner = BTreeMap::new();
    for c in 0..POINTS {
        per_corner.insert(c.to_string(), ErrorStats::of(scored.iter().filter(|s| s.corner == c)));
    }
    let mut per_phase = BTreeMap::new();
    for p in ["servo", "approach", "place", "other"] {
        let stats = ErrorStats::of(scored.iter().filter(|s| phase_group(s.phase) == p));
        if stats.count > 0 {
            per_phase.insert(p.to_string(), stats);
        }
    }
    Report {
        noise_sigma: inputs
            .first()
            .map(|i| i.noise_sigma)
            .filter(|&n| inputs.iter().all(|i| i.noise_sigma == n || (n.is_nan() && i.noise_sigma.is_nan()))),
        frames_scored: inputs.iter().map(|i| i.frames_scored).sum(),
        errors: ErrorStats::of(scored.iter()),
        per_camera,
        per_corner,
        per_phase,
        detection_rate: (visible > 0).then(|| detected_visible as f64 / visible as f64),
        visible,
        detected_visible,
        detected_occluded,
        false_detection_rate: (detections > 0).then(|| false_detections as f64 / detections as f64),
        false_detections,
        detections,
        by_distance: bins(scored, |s| s.depth_m, 0.05),
        by_view_angle: bins(scored, |s| s.view_angle_deg, 10.0),
        by_noise: {
            let mut levels: Vec<f64> = inputs.iter().map(|i| i.noise_sigma).filter(|n| n.is_finite()).collect();
            levels.sort_by(f64::total_cmp);
            levels.dedup();
            levels
                .into_iter()
                .map(|n| Bin { from: n, to: n, stats: ErrorStats::of(scored.iter().filter(|s| s.noise_sigma == n)) })
                .collect()
        },
        inputs,
    }
}

/// Limits a detector must keep (each optional); [`Thresholds::missed`] says which it did not.
#[derive(Debug, Clone, Copy, Default)]
pub struct Thresholds {
    pub max_rms_px: Option<f64>,
    pub max_p99_px: Option<f64>,
    pub max_error_px: Option<f64>,
    pub min_detection_rate: Option<f64>,
    pub max_false_rate: Option<f64>,
}

impl Thresholds {
    /// The limits the report misses, each as a sentence (none scored counts as a miss).
    pub fn missed(&self, r: &Report) -> Vec<String> {
        let mut out = Vec::new();
        let mut above = |name: &str, limit: Option<f64>, value: Option<f64>| {
            if let Some(l) = limit {
                match value {
                    Some(v) if v <= l => {}
                    Some(v) => out.push(format!("{name} {v:.4} is above the limit {l}")),
                    None => out.push(format!("{name}: nothing scored (limit {l})")),
                }
            }
        };
        above("RMS error (px)", self.max_rms_px, r.errors.rms_px);
        above("99th percentile error (px)", self.max_p99_px, r.errors.p99_px);
        above("largest error (px)", self.max_error_px, r.errors.max_px);
        above("false-detection rate", self.max_false_rate, r.false_detection_rate.or(Some(0.0)));
        if let Some(l) = self.min_detection_rate {
            match r.detection_rate {
                Some(v) if v >= l => {}
                Some(v) => out.push(format!("detection rate {v:.4} is below the limit {l}")),
                None => out.push(format!("detection rate: no visible corner scored (limit {l})")),
            }
        }
        out
    }
}

/// Writes eval.json (the report), eval.csv (every scored corner image), bins.csv and the plots
/// (error against distance and viewing angle) into `dir`, which must exist.
pub fn write(dir: &Path, report: &Report, scored: &[Scored]) -> std::io::Result<()> {
    use std::io::Write;
    crate::record::write_json(&dir.join("eval.json"), report)?;
    let num = |v: f64| if v.is_finite() { format!("{v}") } else { "nan".to_string() };
    let mut csv =
        String::from("frame,camera,corner,phase,visibility,u,v,u_true,v_true,error_px,depth_m,view_angle_deg\n");
    for s in scored {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            s.frame,
            s.camera,
            s.corner,
            s.phase,
            s.visibility,
            num(s.u),
            num(s.v),
            num(s.u_true),
            num(s.v_true),
            num(s.error_px),
            num(s.depth_m),
            num(s.view_angle_deg)
        ));
    }
    crate::record::write_atomic(&dir.join("eval.csv"), csv.as_bytes())?;
    let mut bins_csv = Vec::new();
    writeln!(bins_csv, "quantity,from,to,count,rms_px,median_px,p95_px,max_px")?;
    let opt = |v: Option<f64>| v.map_or("nan".to_string(), |v| format!("{v}"));
    for (name, bins) in [
        ("distance_m", &report.by_distance),
        ("view_angle_deg", &report.by_view_angle),
        ("noise_sigma", &report.by_noise),
    ] {
        for b in bins {
            writeln!(
                bins_csv,
                "{name},{},{},{},{},{},{},{}",
                b.from,
                b.to,
                b.stats.count,
                opt(b.stats.rms_px),
                opt(b.stats.median_px),
                opt(b.stats.p95_px),
                opt(b.stats.max_px)
            )?;
        }
    }
    crate::record::write_atomic(&dir.join("bins.csv"), &bins_csv)?;
    let series = |bins: &[Bin], scale: f64| -> Vec<(String, Vec<XyPoint>)> {
        let point = |b: &Bin, y: Option<f64>| XyPoint::new(0.5 * (b.from + b.to) * scale, y.unwrap_or(f64::NAN));
        vec![
            ("RMS".to_string(), bins.iter().map(|b| point(b, b.stats.rms_px)).collect()),
            ("95th percentile".to_string(), bins.iter().map(|b| point(b, b.stats.p95_px)).collect()),
        ]
    };
    let plot = |name: &str, title: &str, x: &str, s: Vec<(String, Vec<XyPoint>)>| {
        xy_plot(&dir.join(name), title, x, "corner error (px)", &s, None)
            .map_err(|e| std::io::Error::other(e.to_string()))
    };
    if !report.by_distance.is_empty() {
        plot(
            "error_vs_distance.png",
            "Corner error against distance",
            "depth (cm)",
            series(&report.by_distance, 100.0),
        )?;
        plot(
            "error_vs_view_angle.png",
            "Corner error against viewing angle",
            "angle to the face's normal (deg)",
            series(&report.by_view_angle, 1.0),
        )?;
    }
    if report.by_noise.len() > 1 {
        // Each level is a bin of zero width: its midpoint is the level.
        let s = series(&report.by_noise, 1.0);
        plot("error_vs_noise.png", "Corner error against sensor noise", "noise σ (gray levels)", s)?;
    }
    Ok(())
}

/// The eval job (`stereo-servo eval`): scores each pair (a dataset's folder, a detections file)
/// and writes `eval.json`, `eval.csv`, `bins.csv` and the plots into `out` (default
/// `out/eval-<first dataset>-NNN`), whole. An `out` that is, holds or lies in a dataset or a
/// detections file is refused, and so is a non-empty one without `force`.
pub fn eval(pairs: &[(PathBuf, PathBuf)], out: Option<&Path>, force: bool) -> Result<(PathBuf, Report), EvalError> {
    let stem = pairs
        .first()
        .and_then(|(d, _)| d.canonicalize().ok())
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()));
    let stem = format!("eval-{}", stem.unwrap_or_else(|| "dataset".into()));
    let inputs: Vec<PathBuf> = pairs.iter().flat_map(|(d, f)| [d.clone(), f.clone()]).collect();
    let staged = super::staging::StagedDir::begin_out(super::staging::Out::new(out, &stem), force, &inputs)?;
    let target = staged.target().to_path_buf();
    let (report, scored) = evaluate_all(pairs)?;
    write(staged.path(), &report, &scored).map_err(|error| EvalError::Write { path: target.clone(), error })?;
    Ok((staged.commit()?, report))
}
