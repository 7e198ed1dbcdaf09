//! Camera intrinsics from the calibration YAML that ROS and OpenCV users already have: the
//! `camera_info` format of `camera_calibration_parsers` (`image_width`, `image_height`,
//! `camera_matrix`, `distortion_coefficients`), and OpenCV `FileStorage` files with the same keys
//! (their `%YAML:1.0` header and `!!opencv-matrix` tags are accepted).

use std::path::Path;

use serde_yaml_ng::Value;

use super::error::CameraError;
use super::intrinsics::{Distortion, Intrinsics};

/// Reads a calibration file.
pub fn load(path: &Path) -> Result<Intrinsics, CameraError> {
    let name = path.display().to_string();
    let text = crate::files::read_text(path, "a calibration file", 1 << 20)
        .map_err(|source| CameraError::Io { path: name.clone(), source })?;
    parse(&text, &name)
}

/// Parses calibration text; `source` names it in errors.
pub fn parse(text: &str, source: &str) -> Result<Intrinsics, CameraError> {
    let err = |message: String| CameraError::Calibration { path: source.to_string(), message };
    // OpenCV's FileStorage writes a YAML 1.0 directive and custom tags that YAML 1.2 parsers reject.
    let cleaned: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .map(|l| l.replace("!!opencv-matrix", ""))
        .collect::<Vec<_>>()
        .join("\n");
    let doc: Value = serde_yaml_ng::from_str(&cleaned).map_err(|e| err(format!("not valid YAML: {e}")))?;
    let field = |key: &str| {
        doc.get(key).ok_or_else(|| {
            err(format!(
                "missing field '{key}' (a camera_info file needs image_width, image_height, camera_matrix and distortion_coefficients)"
            ))
        })
    };
    let size = |key: &str| -> Result<u32, CameraError> {
        field(key)?
            .as_u64()
            .and_then(|v| u32::try_from(v).ok())
            .filter(|&v| v > 0)
            .ok_or_else(|| err(format!("field '{key}' must be a positive integer")))
    };
    let width = size("image_width")?;
    let height = size("image_height")?;
    let k = matrix_data(field("camera_matrix")?, "camera_matrix", &err)?;
    if k.len() != 9 {
        return Err(err(format!("camera_matrix.data has {} entries, expected 9 (a 3x3 matrix, row major)", k.len())));
    }
    let distortion = match doc.get("distortion_coefficients") {
        None => return Err(err("missing field 'distortion_coefficients' (use data: [0, 0, 0, 0, 0] for none)".into())),
        Some(v) => {
            let d = matrix_data(v, "distortion_coefficients", &err)?;
            if let Some(model) = doc.get("distortion_model").and_then(Value::as_str) {
                if model != "plumb_bob" && model != "rational_polynomial" {
                    return Err(err(format!(
                        "distortion_model '{model}' is not supported (use plumb_bob: k1, k2, p1, p2, k3)"
                    )));
                }
            }
            if d.len() < 4 || d[5.min(d.len())..].iter().any(|&c| c != 0.0) {
                return Err(err(format!(
                    "distortion_coefficients has {} entries; expected 4 or 5 (k1, k2, p1, p2[, k3]), or more only if the extra ones are 0",
                    d.len()
                )));
            }
            Distortion { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d.get(4).copied().unwrap_or(0.0) }
        }
    };
    let intrinsics = Intrinsics { width, height, fx: k[0], fy: k[4], cx: k[2], cy: k[5], distortion };
    if k[1] != 0.0 {
        return Err(err(format!("camera_matrix has skew {} (entry [0][1]); only zero skew is supported", k[1])));
    }
    intrinsics.validate().map_err(|e| err(e.to_string()))?;
    Ok(intrinsics)
}

fn matrix_data(v: &Value, key: &str, err: &dyn Fn(String) -> CameraError) -> Result<Vec<f64>, CameraError> {
    let data =
        v.get("data").and_then(Value::as_sequence).ok_or_else(|| err(format!("field '{key}' needs a 'data' list")))?;
    data.iter()
        .enumerate()
        .map(|(i, x)| x.as_f64().ok_or_else(|| err(format!("{key}.data[{i}] is not a number"))))
        .collect()
}

/// The camera as a ROS `camera_info` YAML document (`camera_calibration_parsers`' format:
/// plumb_bob distortion, identity rectification, P = [K | 0]), which [`parse`] reads back.
pub fn to_camera_info(c: &Intrinsics, name: &str) -> String {
    let d = c.distortion;
    let num = |v: f64| format!("{v:?}");
    let k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0].map(num).join(", ");
    let p = [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0].map(num).join(", ");
    let dist = [d.k1, d.k2, d.p1, d.p2, d.k3].map(num).join(", ");
    format!(
        "image_width: {}\nimage_height: {}\ncamera_name: {name}\n\
         camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{k}]\n\
         distortion_model: plumb_bob\n\
         distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{dist}]\n\
         rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n\
         projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{p}]\n",
        c.width, c.height
    )
}

#[cfg(test)]
mod writer_tests {
    use super::*;

    #[test]
    fn a_written_camera_info_reads_back_exactly() {
        let c = Intrinsics {
            width: 640,
            height: 480,
            fx: 601.25,
            fy: 598.5,
            cx: 320.125,
            cy: 241.0,
            distortion: Distortion { k1: -0.21, k2: 0.05, p1: 1e-4, p2: -2e-4, k3: 0.001 },
        };
        assert_eq!(parse(&to_camera_info(&c, "left"), "written").unwrap(), c);
    }
}
