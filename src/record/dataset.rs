//! A run's frames as a dataset: beside the images that `--frames` writes, a depth image per
//! camera, the cameras' calibration (true and believed) as ROS `camera_info` YAML, the poses of
//! every frame, the exact corners with their visibility, the built-in detector's own detections,
//! and `dataset.json`, which says what each file is, in which frame and unit. Nothing in it needs
//! this program to be read: the README's "Datasets" section and `dataset.json` describe it all.

use std::io::Write;

use super::NamedFile;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3};

use crate::camera::{calib, Intrinsics, StereoRig, Timing};
use crate::render::depth::RayScene;
use crate::render::Scene;
use crate::scenario::Scenario;
use crate::servo::POINTS;
use crate::sim::run::{Snapshot, StepRecord};
use crate::sim::world::square_corners;
use crate::vision::tags::FEATURE_OF_TAG_CORNER;

/// The unit of the depth PNGs: one count is 0.1 mm (65 535 counts: 6.55 m and beyond).
pub const DEPTH_UNIT_M: f64 = 1e-4;

/// The visibility of a corner in one camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    /// In the image, and nothing in front of it.
    Visible,
    /// In the image, hidden by a surface in front of it (another object, or its own cube seen
    /// from behind).
    Occluded,
    /// In front of the camera, projecting outside the image.
    Outside,
    /// On or behind the camera's plane (Z ≤ 0).
    Behind,
}

impl Visibility {
    pub fn as_str(&self) -> &'static str {
        match self {
            Visibility::Visible => "visible",
            Visibility::Occluded => "occluded",
            Visibility::Outside => "outside",
            Visibility::Behind => "behind",
        }
    }
}

/// One corner in one camera: exact pixel (NaN behind the camera), depth Z in that camera's
/// optical frame, and visibility.
#[derive(Debug, Clone, Copy)]
pub struct CornerTruth {
    pub u: f64,
    pub v: f64,
    pub depth: f64,
    pub visibility: Visibility,
}

/// The corners of the face the cameras work on, per camera (0 left, 1 right), per corner: each
/// where that camera saw it (the middle of the exposure of its row; the step's time for an
/// instantaneous camera).
pub fn corner_truth(snap: &Snapshot, rig: &StereoRig, rays: &RayScene) -> [[CornerTruth; POINTS]; 2] {
    std::array::from_fn(|cam| {
        let camera = rig.camera(cam);
        std::array::from_fn(|i| {
            let seen = &snap.exact.seen[cam][i];
            let world_from_camera = seen.world_from_camera;
            let eye = Point3::from(world_from_camera.translation.vector);
            let world = seen.world_from_target * square_corners(snap.target_size, snap.target_fraction)[i];
            let p = world_from_camera.inverse() * world;
            match camera.project(&p) {
                None => CornerTruth { u: f64::NAN, v: f64::NAN, depth: p.z, visibility: Visibility::Behind },
                Some(px) => {
                    let visibility = if !camera.contains(&px, 0.0) {
                        Visibility::Outside
                    } else if rays.hidden(&eye, &world) {
                        Visibility::Occluded
                    } else {
                        Visibility::Visible
                    };
                    CornerTruth { u: px.x, v: px.y, depth: p.z, visibility }
                }
            }
        })
    })
}

/// x, y, z, qw, qx, qy, qz.
fn pose_array(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
}

fn pose_cells(p: &Isometry3<f64>) -> String {
    pose_array(p).map(|v| format!("{v}")).join(",")
}

fn pose_names(prefix: &str) -> String {
    ["x", "y", "z", "qw", "qx", "qy", "qz"].map(|c| format!("{prefix}_{c}")).join(",")
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "nan".into()
    }
}

/// Writes a dataset into a run's folder as the run goes.
pub struct DatasetWriter {
    root: PathBuf,
    frames_csv: NamedFile,
    corners_csv: NamedFile,
    detections_csv: NamedFile,
    rig: StereoRig,
    /// When each frame's rows are exposed.
    timing: Timing,
    frames: usize,
    depth: bool,
}

fn create(path: &Path) -> std::io::Result<NamedFile> {
    NamedFile::create(path)
}

impl DatasetWriter {
    /// Starts a dataset in `root` (the run's folder; the images go to `root/frames`): writes the
    /// cameras' calibration files and the tables' headers. `depth` writes the depth images.
    pub fn begin(
        root: &Path,
        rig: &StereoRig,
        believed: &StereoRig,
        timing: Timing,
        depth: bool,
    ) -> std::io::Result<Self> {
        let info = root.join("camera_info");
        std::fs::create_dir_all(&info).map_err(|e| super::with_path(&info, e))?;
        std::fs::create_dir_all(root.join("frames")).map_err(|e| super::with_path(root, e))?;
        for (name, camera) in [
            ("left", &rig.left),
            ("right", &rig.right),
            ("left_believed", &believed.left),
            ("right_believed", &believed.right),
        ] {
            let path = info.join(format!("{name}.yaml"));
            std::fs::write(&path, calib::to_camera_info(camera, name)).map_err(|e| super::with_path(&path, e))?;
        }
        let mut frames_csv = create(&root.join("frames.csv"))?;
        writeln!(
            frames_csv,
            "frame,t,phase,target,target_size_m,{},{},{},{},{},exposure_start_s,exposure_end_s,readout_s",
            pose_names("rig"),
            pose_names("left"),
            pose_names("right"),
            pose_names("target"),
            pose_names("cube")
        )?;
        let mut corners_csv = create(&root.join("corners.csv"))?;
        writeln!(corners_csv, "frame,camera,corner,u,v,depth_m,visibility,t_s")?;
        let mut detections_csv = create(&root.join("detections.csv"))?;
        writeln!(detections_csv, "frame,camera,corner,u,v")?;
        Ok(DatasetWriter {
            root: root.to_path_buf(),
            frames_csv,
            corners_csv,
            detections_csv,
            rig: *rig,
            timing,
            frames: 0,
            depth,
        })
    }

    /// Adds frame `k`: `snap` and `scene` taken before the step ran, `record` what it recorded.
    pub fn frame(&mut self, k: usize, snap: &Snapshot, scene: &Scene, record: &StepRecord) -> std::io::Result<()> {
        let rays = RayScene::new(scene);
        let (start, end) = snap.timing.span(snap.t);
        writeln!(
            self.frames_csv,
            "{k},{},{},{},{},{},{},{},{},{},{start},{end},{}",
            snap.t,
            snap.phase.as_str(),
            snap.target,
            snap.target_size,
            pose_cells(&snap.world_from_true_rig),
            pose_cells(&snap.world_from_cameras[0]),
            pose_cells(&snap.world_from_cameras[1]),
            pose_cells(&snap.world_from_target),
            pose_cells(&snap.world_from_cube),
            snap.timing.readout
        )?;
        let truth = corner_truth(snap, &self.rig, &rays);
        for (cam, name) in ["left", "right"].iter().enumerate() {
            for (i, c) in truth[cam].iter().enumerate() {
                writeln!(
                    self.corners_csv,
                    "{k},{name},{i},{},{},{},{},{}",
                    num(c.u),
                    num(c.v),
                    num(c.depth),
                    c.visibility.as_str(),
                    snap.exact.seen[cam][i].t
                )?;
            }
            // The built-in detector's corners, in the format `eval` reads, for the frames it
            // looked at.
            if record.phase.looking() {
                for i in 0..POINTS {
                    let (u, v) = (record.measured[i][2 * cam], record.measured[i][2 * cam + 1]);
                    writeln!(self.detections_csv, "{k},{name},{i},{},{}", num(u), num(v))?;
                }
            }
            if self.depth {
                let camera: &Intrinsics = self.rig.camera(cam);
                let z = rays.depth_image(camera, &snap.world_from_cameras[cam]);
                let counts: Vec<u16> = z
                    .iter()
                    .map(|&z| if z > 0.0 { (z as f64 / DEPTH_UNIT_M).round().clamp(1.0, 65535.0) as u16 } else { 0 })
                    .collect();
                let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(camera.width, camera.height, counts)
                    .ok_or_else(|| std::io::Error::other("the depth image does not have the camera's size"))?;
                super::save_png(&self.root.join("frames").join(format!("depth_{name}_{k:05}.png")), &img)?;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Writes `dataset.json` and flushes the tables.
    pub fn finish(mut self, sc: &Scenario, renderer: &str) -> std::io::Result<()> {
        for f in [&mut self.frames_csv, &mut self.corners_csv, &mut self.detections_csv] {
            f.flush()?;
        }
        let json = serde_json::json!({
            "format": "stereo-servo dataset 1",
            "scenario": sc.name,
            "seed": sc.seed,
            "frames": self.frames,
            "dt_s": sc.dt,
            "image_size": [sc.camera.width, sc.camera.height],
            "noise_sigma": sc.camera.noise_sigma,
            "shutter": sc.camera.shutter.as_str(),
            "exposure_s": sc.camera.exposure_s,
            "readout_s": self.timing.readout,
            "renderer": renderer,
            "units": "SI: metres, seconds; pixels for u, v",
            "conventions": {
                "pixels": "u right, v down; the centre of pixel column i, row j is at (u, v) = (i, j)",
                "camera_frame": "optical (OpenCV/ROS): x right, y down, z forward",
                "world_frame": "z up, the table top at z = 0, the arm's base at the origin",
                "poses": "x, y, z (m), qw, qx, qy, qz: a world_from_<frame> transform, p_world = R·p + t",
                "projection": "camera_info K and plumb_bob distortion (k1, k2, p1, p2, k3) of OpenCV: \
                               (X, Y, Z) in the camera frame → (x, y) = (X/Z, Y/Z) → distorted → u = fx·x_d + cx, v = fy·y_d + cy",
            },
            "target": {
                "corners_in_target_frame_m": crate::sim::world::feature_corners(&sc.cube).iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
                "cube_size_m": sc.cube.size_m,
                "fixture_size_m": sc.fixture.as_ref().map(|f| f.size_m),
                "note": "the face the cameras work on: the cube's top face (target = cube), or in an assembly's place phases the fixture's seat (target = seat; corners scaled to fixture_size_m)",
            },
            "rig": {
                "baseline_m": self.rig.baseline,
                "rig_from_left": pose_array(&self.rig.rig_from_left()),
                "rig_from_right": pose_array(&self.rig.rig_from_right()),
            },
            "files": {
                "frames/left_NNNNN.png, frames/right_NNNNN.png": "8-bit gray images of frame NNNNN as the vision stage saw them (the lens applied, sensor noise included)",
                "frames/external_NNNNN.png": "8-bit RGBA overview of the scene from a fixed camera",
                "frames/depth_left_NNNNN.png, frames/depth_right_NNNNN.png": format!("16-bit gray depth images: Z of the first surface through each pixel's centre in that camera's optical frame, in units of {DEPTH_UNIT_M} m (0: no surface; 65535: 6.5535 m or farther); ray cast on the scene's exact shapes"),
                "camera_info/left.yaml, camera_info/right.yaml": "the true cameras (ROS camera_info: image size, K, plumb_bob distortion)",
                "camera_info/left_believed.yaml, camera_info/right_believed.yaml": "the cameras as the controller believes them (its calibration, errors included)",
                "frames.csv": "one row per frame: frame, t (s: the step's time, when the frame is read out), phase, target (cube | seat), target_size_m (the edge of the target's face: its corners are (±s/2, ±s/2, s/2) in the target's frame, numbered as corners_in_target_frame_m), then the poses at t world_from_rig (rig_*), world_from_left (left_*, the left camera's optical frame), world_from_right (right_*), world_from_target (target_*: the frame of the object whose face's corners corners.csv lists) and world_from_cube (cube_*); then the frame's exposure: exposure_start_s (the first row's exposure starts), exposure_end_s (the last row's ends: t) and readout_s (row r starts r · readout_s / height after row 0; 0 for a global shutter)",
                "corners.csv": "one row per frame, camera and corner: the exact pixel (u, v; nan behind the camera), depth_m (Z in that camera's frame) and visibility: visible | occluded (in the image, hidden by a surface) | outside (in front of the camera, out of the image) | behind; t_s: the time they refer to, the middle of the exposure of the row the corner lies on (t for an instantaneous camera)",
                "detections.csv": "the built-in detector's corners (frame, camera, corner, u, v; nan: not found) for the frames it measured: the format `stereo-servo eval` reads",
                "log.csv, summary.json": "the run's log and summary (see the README)",
            },
        });
        let mut json = json;
        if let (Some(tag), Some(spec)) = (sc.cube.tag(), &sc.cube.tag) {
            // The tag's outer corners as OpenCV's cv2.aruco numbers them, and which feature each is.
            let features = crate::sim::world::feature_corners(&sc.cube);
            let opencv: Vec<[f64; 3]> =
                FEATURE_OF_TAG_CORNER.iter().map(|&k| [features[k].x, features[k].y, features[k].z]).collect();
            json["target"]["tag"] = serde_json::json!({
                "family": spec.family,
                "id": tag.id,
                "size_fraction": tag.fraction,
                "corners_in_target_frame_m": opencv,
                "corner_of_each": FEATURE_OF_TAG_CORNER,
                "note": "an AprilTag centred on the cube's top face, its black square size_fraction of the face's side: \
                         its corners are the features (target.corners_in_target_frame_m, corners.csv); corners_in_target_frame_m: its outer corners as OpenCV (cv2.aruco) numbers them (top-left, \
                         top-right, bottom-right, bottom-left of the printed tag); corner_of_each: the corner (of \
                         target.corners_in_target_frame_m, corners.csv) each is",
            });
        }
        super::write_json(&self.root.join("dataset.json"), &json)
    }
}
