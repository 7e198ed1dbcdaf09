//! Scenarios: everything a run needs, read from TOML. Every field has a default (so a scenario
//! file states only what differs), unknown keys are errors that name the key and its line, and
//! values are checked before a run starts.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::servo::{ControllerConfig, JointConfig};
use crate::vision::DetectorConfig;

/// The built-in scenarios, by name (the TOML files of assets/scenarios, built into the binary).
pub const BUILT_IN: &[(&str, &str)] = &[
    ("grasp-moving", include_str!("../../assets/scenarios/grasp-moving.toml")),
    ("grasp-static", include_str!("../../assets/scenarios/grasp-static.toml")),
    ("rotate-180", include_str!("../../assets/scenarios/rotate-180.toml")),
    ("free-camera", include_str!("../../assets/scenarios/free-camera.toml")),
    ("track-circle", include_str!("../../assets/scenarios/track-circle.toml")),
    ("noisy-calibration", include_str!("../../assets/scenarios/noisy-calibration.toml")),
    ("fault-occlusion", include_str!("../../assets/scenarios/fault-occlusion.toml")),
    ("fault-dropout", include_str!("../../assets/scenarios/fault-dropout.toml")),
    ("fault-jump", include_str!("../../assets/scenarios/fault-jump.toml")),
    ("fault-leave-view", include_str!("../../assets/scenarios/fault-leave-view.toml")),
    ("assemble", include_str!("../../assets/scenarios/assemble.toml")),
    ("grasp-moving-ur", include_str!("../../assets/scenarios/grasp-moving-ur.toml")),
];

/// The scenario `cargo run --release` runs.
pub const DEFAULT: &str = "grasp-moving";

/// Errors in a scenario: where and what.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    #[error("no built-in scenario '{name}' and no such file; built-ins: {available}")]
    Unknown { name: String, available: String },
    #[error("cannot read scenario {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("scenario {source_name}: {message}")]
    Parse { source_name: String, message: String },
    #[error("scenario {source_name}: {key} = {value}: {message}")]
    Invalid { source_name: String, key: String, value: String, message: String },
    #[error("--set {0}: expected KEY=VALUE, e.g. --set camera.noise_sigma=5")]
    BadOverride(String),
}

/// What the cube does over time (world frame, z up).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// Stays where it is.
    #[default]
    Static,
    /// Constant velocity (m/s).
    Linear { velocity: [f64; 3] },
    /// p(t) = p0 + amplitude·sin(2π·frequency·t + phase): peak speed 2π·f·|amplitude|.
    Sinusoidal {
        amplitude: [f64; 3],
        frequency_hz: f64,
        #[serde(default)]
        phase_rad: f64,
    },
    /// A circle of `radius` in the table plane at `frequency_hz` revolutions per second.
    Circular { radius: f64, frequency_hz: f64 },
    /// Piecewise-linear through (time s, x, y, z) offsets, held after the last one.
    Waypoints { points: Vec<[f64; 4]> },
}

impl Motion {
    /// Offset of the cube from its start position at time t.
    pub fn offset(&self, t: f64) -> Vector3<f64> {
        let tau = std::f64::consts::TAU;
        match self {
            Motion::Static => Vector3::zeros(),
            Motion::Linear { velocity } => Vector3::from(*velocity) * t,
            Motion::Sinusoidal { amplitude, frequency_hz, phase_rad } => {
                Vector3::from(*amplitude) * ((tau * frequency_hz * t + phase_rad).sin() - phase_rad.sin())
            }
            Motion::Circular { radius, frequency_hz } => {
                let a = tau * frequency_hz * t;
                Vector3::new(radius * (a.cos() - 1.0), radius * a.sin(), 0.0)
            }
            Motion::Waypoints { points } => {
                let Some(first) = points.first() else { return Vector3::zeros() };
                if t <= first[0] {
                    return Vector3::new(first[1], first[2], first[3]);
                }
                for w in points.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    if t <= b[0] {
                        let s = (t - a[0]) / (b[0] - a[0]);
                        return Vector3::new(a[1], a[2], a[3]) * (1.0 - s) + Vector3::new(b[1], b[2], b[3]) * s;
                    }
                }
                let l = points[points.len() - 1];
                Vector3::new(l[1], l[2], l[3])
            }
        }
    }

    /// The largest speed of the motion, m/s.
    pub fn peak_speed(&self) -> f64 {
        let tau = std::f64::consts::TAU;
        match self {
            Motion::Static => 0.0,
            Motion::Linear { velocity } => Vector3::from(*velocity).norm(),
            Motion::Sinusoidal { amplitude, frequency_hz, .. } => tau * frequency_hz * Vector3::from(*amplitude).norm(),
            Motion::Circular { radius, frequency_hz } => tau * frequency_hz * radius.abs(),
            Motion::Waypoints { points } => points
                .windows(2)
                .map(|w| {
                    let d = Vector3::new(w[1][1] - w[0][1], w[1][2] - w[0][2], w[1][3] - w[0][3]);
                    d.norm() / (w[1][0] - w[0][0])
                })
                .fold(0.0, f64::max),
        }
    }

    /// The same path scaled in space so that its peak speed becomes `speed` (m/s); `None` for a
    /// static cube, which has no path to scale.
    pub fn with_peak_speed(&self, speed: f64) -> Option<Motion> {
        let peak = self.peak_speed();
        if !(peak > 0.0) {
            return None;
        }
        let k = speed / peak;
        let scale = |v: [f64; 3]| v.map(|x| x * k);
        Some(match self.clone() {
            Motion::Static => return None,
            Motion::Linear { velocity } => Motion::Linear { velocity: scale(velocity) },
            Motion::Sinusoidal { amplitude, frequency_hz, phase_rad } => {
                Motion::Sinusoidal { amplitude: scale(amplitude), frequency_hz, phase_rad }
            }
            Motion::Circular { radius, frequency_hz } => Motion::Circular { radius: radius * k, frequency_hz },
            Motion::Waypoints { points } => {
                Motion::Waypoints { points: points.into_iter().map(|p| [p[0], p[1] * k, p[2] * k, p[3] * k]).collect() }
            }
        })
    }

    fn validate(&self) -> Result<(), (String, String, String)> {
        match self {
            Motion::Sinusoidal { frequency_hz, .. } | Motion::Circular { frequency_hz, .. }
                if !(*frequency_hz >= 0.0) =>
            {
                Err(("cube.motion.frequency_hz".into(), frequency_hz.to_string(), "must be ≥ 0".into()))
            }
            Motion::Waypoints { points } if points.windows(2).any(|w| !(w[1][0] > w[0][0])) => {
                Err(("cube.motion.points".into(), format!("{points:?}"), "times must increase".into()))
            }
            _ => Ok(()),
        }
    }
}

/// The camera pair and its sensor model. The intrinsics here are the true ones; `calibration`
/// says what the controller believes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub baseline_m: f64,
    /// Samples per pixel of the eye-in-hand views (1, or 4 for MSAA); the target cube is always
    /// drawn with exact pixel coverage.
    pub samples: u32,
    /// Gaussian pixel noise, gray levels.
    pub noise_sigma: f64,
    /// Frames per second the cameras deliver: the control period `dt` cannot be shorter than a
    /// frame period (each control step acts on a new frame).
    pub frame_rate_hz: f64,
    /// The lens's true Brown–Conrady distortion (k1, k2, p1, p2, k3); rendered by a remap pass.
    pub distortion: crate::camera::Distortion,
    /// The true cameras from a calibration file (ROS `camera_info` or OpenCV YAML), relative to
    /// the scenario file's folder: its image size, camera matrix and distortion replace `width`,
    /// `height`, `fx`, `fy`, `cx`, `cy` and `distortion`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration_file: Option<String>,
}

impl Default for CameraSection {
    fn default() -> Self {
        let c = Intrinsics::default();
        CameraSection {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            baseline_m: 0.10,
            samples: 1,
            noise_sigma: 0.0,
            frame_rate_hz: 50.0,
            distortion: crate::camera::Distortion::default(),
            calibration_file: None,
        }
    }
}

impl CameraSection {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            distortion: self.distortion,
        }
    }
}

/// Errors of the controller's camera model against the true cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSection {
    /// Relative focal-length error: the controller uses fx·(1 + e), fy·(1 + e).
    pub focal_error: f64,
    /// Principal-point error, pixels.
    pub principal_point_error_px: [f64; 2],
    /// Relative baseline error.
    pub baseline_error: f64,
    /// Whether the controller knows the lens distortion (false: it assumes a pinhole).
    pub distortion_modelled: bool,
    /// Hand–eye error: where the camera pair really sits relative to where the robot description
    /// (and so the controller) puts it, in the modelled rig frame: a translation in mm, then roll,
    /// pitch, yaw in degrees.
    pub mount_translation_mm: [f64; 3],
    pub mount_rotation_deg: [f64; 3],
    /// What the calibration says of itself: the largest row gap (px) that the two images of one
    /// point can show after the controller's undistortion (a stereo calibration's epipolar
    /// error). Stereo matching allows it on top of `vision.row_tolerance_px`. None (the
    /// default): the gap these calibration errors give, over the cameras' view from 0.15 to 1 m,
    /// as a calibration of these cameras would have measured it.
    pub epipolar_error_px: Option<f64>,
    /// What the controller believes the cameras are, from a calibration file (ROS `camera_info`
    /// or OpenCV YAML), relative to the scenario file's folder: replaces the true intrinsics with
    /// `focal_error` and `principal_point_error_px` (which must then be 0); its image size must
    /// be the true one. `distortion_modelled = false` still drops its distortion.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_file: Option<String>,
    /// The intrinsics read from `camera_file`.
    #[serde(skip)]
    pub believed: Option<Intrinsics>,
}

impl CalibrationSection {
    /// The true rig in the modelled rig's frame (identity without a hand–eye error).
    pub fn model_rig_from_true_rig(&self) -> Isometry3<f64> {
        let [x, y, z] = self.mount_translation_mm.map(|v| v / 1000.0);
        let [r, p, w] = self.mount_rotation_deg.map(f64::to_radians);
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(r, p, w))
    }
}

impl Default for CalibrationSection {
    fn default() -> Self {
        CalibrationSection {
            focal_error: 0.0,
            principal_point_error_px: [0.0, 0.0],
            baseline_error: 0.0,
            distortion_modelled: true,
            mount_translation_mm: [0.0; 3],
            mount_rotation_deg: [0.0; 3],
            epipolar_error_px: None,
            camera_file: None,
            believed: None,
        }
    }
}

/// The target cube.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CubeSection {
    pub size_m: f64,
    /// Start position of the cube's centre on the table, world x, y (m).
    pub position: [f64; 2],
    pub yaw_deg: f64,
    pub motion: Motion,
}

impl Default for CubeSection {
    fn default() -> Self {
        CubeSection { size_m: 0.05, position: [0.5, 0.0], yaw_deg: 0.0, motion: Motion::Static }
    }
}

/// What the run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// Servo to the pre-grasp features, approach along the tool axis, grasp.
    Grasp,
    /// Servo to the pre-grasp features and keep tracking them.
    Track,
    /// Grasp, then carry the cube to the fixture, servo on the fixture's seat and put the cube
    /// on it (needs a `[fixture]`).
    Assemble,
}

/// The point the start rotation turns about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartPivot {
    /// The rig's origin: a turn moves the target across the image (a tilt of 20° moves it by
    /// about 220 px).
    Rig,
    /// The target's centre: the rig orbits the target, which stays where the offset put it in
    /// the image (start poses on a sphere about the target, for studies of large tilts).
    Target,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSection {
    pub kind: TaskKind,
    /// Distance of the tool centre point above the cube's centre at the pre-grasp pose, m.
    pub standoff_m: f64,
    /// The servo has settled when the feature error has stayed ≤ `converged_px` for `settle_s`;
    /// a grasp's approach starts after it has then tracked the target for `track_s` (the
    /// tracking window of the metrics).
    pub converged_px: f64,
    pub settle_s: f64,
    pub track_s: f64,
    /// Speed of the final approach along the tool axis, m/s.
    pub approach_speed: f64,
    /// Acceleration and braking of the closing motions (the approach, the insertion), m/s².
    pub closing_accel: f64,
    /// The grasp succeeds when the tool centre point is within these of the grasp pose.
    pub grasp_tolerance_mm: f64,
    pub grasp_tolerance_deg: f64,
    /// How the run starts: the rig's pose relative to the pre-grasp rig pose (translation in
    /// the pre-grasp rig frame, m; then roll, pitch, yaw in degrees).
    pub start_offset: [f64; 3],
    pub start_rotation_deg: [f64; 3],
    /// What `start_rotation_deg` turns about: "rig" (its origin) or "target" (the target's
    /// centre).
    pub start_pivot: StartPivot,
    /// Gain of the Cartesian servo that drives the approach, the lift and the transfer, 1/s.
    pub cartesian_gain: f64,
    /// A closing motion (the approach, the insertion) is on its reference within these.
    pub arrival_tolerance_mm: f64,
    pub arrival_tolerance_deg: f64,
    /// The gripper closes (or opens) anyway this long after a closing motion's nominal duration.
    pub closing_timeout_s: f64,
    /// After the grasp (or the release) the gripper rises this far, m, and holds this long, s.
    pub lift_m: f64,
    pub lift_hold_s: f64,
}

impl Default for TaskSection {
    fn default() -> Self {
        TaskSection {
            kind: TaskKind::Grasp,
            standoff_m: 0.28,
            converged_px: 2.0,
            settle_s: 1.0,
            track_s: 2.0,
            approach_speed: 0.25,
            closing_accel: 1.0,
            grasp_tolerance_mm: 5.0,
            grasp_tolerance_deg: 3.0,
            start_offset: [0.06, 0.05, -0.14],
            start_rotation_deg: [8.0, -6.0, 35.0],
            start_pivot: StartPivot::Rig,
            cartesian_gain: 4.0,
            arrival_tolerance_mm: 2.0,
            arrival_tolerance_deg: 0.5,
            closing_timeout_s: 2.0,
            lift_m: 0.05,
            lift_hold_s: 0.5,
        }
    }
}

/// A fixture on the table: a block whose top face, marked like the cube's, is the seat the cube
/// is put on (the vision stage finds its corners as it finds the cube's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixtureSection {
    /// Edge of the block, m (its top, the seat, is this high above the table).
    pub size_m: f64,
    /// Start position of the block's centre on the table, world x, y (m): also where the arm
    /// carries the cube before it looks for the seat (the taught place location).
    pub position: [f64; 2],
    pub yaw_deg: f64,
    /// A conveyor, as for the cube.
    pub motion: Motion,
    /// Distance of the tool centre point above the seated cube's centre at the pre-place pose, m.
    pub standoff_m: f64,
    /// Speed of the insertion along the tool axis, m/s.
    pub insert_speed: f64,
    /// The cube is placed when it sits within these of the seat.
    pub tolerance_mm: f64,
    pub tolerance_deg: f64,
    /// The transfer ends over the place location within these, or stops the run after
    /// `transfer_timeout_s`.
    pub transfer_tolerance_mm: f64,
    pub transfer_tolerance_deg: f64,
    pub transfer_timeout_s: f64,
}

impl Default for FixtureSection {
    fn default() -> Self {
        FixtureSection {
            size_m: 0.05,
            position: [0.3, 0.3],
            yaw_deg: 0.0,
            motion: Motion::Static,
            standoff_m: 0.25,
            insert_speed: 0.1,
            tolerance_mm: 2.0,
            tolerance_deg: 2.0,
            transfer_tolerance_mm: 2.0,
            transfer_tolerance_deg: 0.3,
            transfer_timeout_s: 8.0,
        }
    }
}

/// Where the camera pair is mounted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Platform {
    /// On the PRBT's flange (the robot description's `rig` frame).
    Arm,
    /// A free-flying rig with no arm (pure IBVS).
    Free,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    pub platform: Platform,
    /// "builtin" or "builtin:prbt" (assets/prbt.urdf), "builtin:ur_style" (assets/ur_style, an
    /// arm drawn from meshes), or a path to a URDF with `rig` and `tcp` links, relative to the
    /// scenario file's folder.
    pub urdf: String,
    pub acceleration_limit: f64,
    /// Seed configuration for the inverse kinematics of the start pose.
    pub seed: [f64; 6],
    /// The cameras turned toward the tool about the rig's x axis (the baseline), degrees: the
    /// cube's face then stays in view closer to the grasp. 0 keeps the robot description's rig.
    pub camera_tilt_deg: f64,
    /// An explicit start configuration (rad); when given, it replaces `task.start_offset` and
    /// `task.start_rotation_deg`, and must lie within the joint limits.
    pub start_q: Option<[f64; 6]>,
    /// A free rig's tool centre point in the rig frame (m, before `camera_tilt_deg`), its tool
    /// axis along the optical axis: where the goal view puts the target. None: the `rig` and
    /// `tcp` links of `urdf` (the built-in description's mount: 0.055 m along +y, 0.06 m along
    /// +z). An arm's tool centre point is its description's `tcp` link.
    pub tcp_offset_m: Option<[f64; 3]>,
    /// Folders searched for a mesh's `package://NAME/…` (each the package's folder or one
    /// that holds it), relative to the scenario file's folder, before `ROS_PACKAGE_PATH` and
    /// the folders above the robot description.
    pub package_paths: Vec<String>,
    /// A mesh file that cannot be found leaves its visual out with a warning, instead of an
    /// error.
    pub allow_missing_meshes: bool,
    pub joints: JointConfig,
}

impl Default for RobotSection {
    fn default() -> Self {
        RobotSection {
            platform: Platform::Arm,
            urdf: "builtin".into(),
            acceleration_limit: crate::robot::PRBT_ACCELERATION_LIMIT,
            seed: [0.0, 0.3, -1.6, 0.0, -1.24, 0.0],
            camera_tilt_deg: 0.0,
            start_q: None,
            tcp_offset_m: None,
            package_paths: Vec::new(),
            allow_missing_meshes: false,
            joints: JointConfig::default(),
        }
    }
}

/// Where features come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// Rendered pixels through the corner detector (the default).
    Pixels,
    /// Exact projections plus `ideal_noise_px` Gaussian noise, without rendering.
    Ideal,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionSection {
    pub source: SourceKind,
    pub ideal_noise_px: f64,
    /// Largest row difference of a left–right pair that the detector's own error explains,
    /// pixels; matching allows the calibration's epipolar error (`calibration.epipolar_error_px`)
    /// on top.
    pub row_tolerance_px: f64,
    pub detector: DetectorConfig,
}

impl Default for VisionSection {
    fn default() -> Self {
        VisionSection {
            source: SourceKind::Pixels,
            ideal_noise_px: 0.0,
            row_tolerance_px: 1.5,
            detector: DetectorConfig::default(),
        }
    }
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub duration_s: f64,
    /// Control period = camera frame period, s.
    pub dt: f64,
    /// Frames between capture and the command acting on the arm.
    pub latency_frames: usize,
    pub camera: CameraSection,
    pub calibration: CalibrationSection,
    pub cube: CubeSection,
    pub task: TaskSection,
    pub robot: RobotSection,
    pub vision: VisionSection,
    pub controller: ControllerConfig,
    /// The world track of the target and its motion model.
    pub tracker: crate::servo::track::TrackerConfig,
    pub faults: FaultsSection,
    /// The fixture of an assembly task (none by default).
    pub fixture: Option<FixtureSection>,
}

/// A dark plate hovering over one corner of the cube's top face for a while (a finger, a tool).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Occluder {
    pub start_s: f64,
    pub duration_s: f64,
    /// The corner it hides (0–3).
    pub corner: usize,
    #[serde(default = "default_occluder_size")]
    pub size_m: f64,
}

fn default_occluder_size() -> f64 {
    0.02
}

/// A sudden displacement of the cube (world frame, m) at time `t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Jump {
    pub t: f64,
    pub offset: [f64; 3],
}

/// Faults injected during a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsSection {
    pub occluders: Vec<Occluder>,
    /// Frames lost on the way from the cameras: [start time s, number of frames].
    pub dropped_frames: Vec<[f64; 2]>,
    pub jumps: Vec<Jump>,
}

impl FaultsSection {
    /// Whether the frame captured at time t is lost.
    pub fn frame_dropped(&self, t: f64, dt: f64) -> bool {
        self.dropped_frames.iter().any(|[start, count]| t >= start - 1e-9 && t < start + count * dt - 1e-9)
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "custom".into(),
            description: String::new(),
            seed: 1,
            duration_s: 10.0,
            dt: 0.02,
            latency_frames: 1,
            camera: CameraSection::default(),
            calibration: CalibrationSection::default(),
            cube: CubeSection::default(),
            task: TaskSection::default(),
            robot: RobotSection::default(),
            vision: VisionSection::default(),
            controller: ControllerConfig::default(),
            tracker: Default::default(),
            faults: FaultsSection::default(),
            fixture: None,
        }
    }
}

/// Keys that are not (or no longer) where a user may look for them, with where they are.
fn refuse_moved_keys(table: &toml::Table, source_name: &str) -> Result<(), ScenarioError> {
    let controller = table.get("controller").and_then(|c| c.as_table());
    if let Some(v) = controller.and_then(|c| c.get("latency_frames")) {
        return Err(ScenarioError::Invalid {
            source_name: source_name.to_string(),
            key: "controller.latency_frames".into(),
            value: v.to_string(),
            message: "latency is set in one place, the top-level `latency_frames` (the frames between capture and \
                      the command acting on the arm, which the controller's predictor also covers): move it there"
                .into(),
        });
    }
    Ok(())
}

/// Sets `key` (dotted path) in a TOML table to `value` (parsed as TOML, else taken as a string).
pub fn set_key(root: &mut toml::Table, key: &str, value: &str) -> Result<(), ScenarioError> {
    let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    set_value(root, key, parsed)
}

/// Sets `key` (dotted path) in a TOML table to `value`, creating the tables on the way.
pub fn set_value(root: &mut toml::Table, key: &str, parsed: toml::Value) -> Result<(), ScenarioError> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = root;
    for part in &parts[..parts.len() - 1] {
        let entry = table.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| ScenarioError::BadOverride(format!("{key}={parsed} ({part} is not a table)")))?;
    }
    table.insert(parts[parts.len() - 1].to_string(), parsed);
    Ok(())
}

impl Scenario {
    /// A built-in scenario by name, or a TOML file by path, with `KEY=VALUE` overrides applied.
    pub fn load(name_or_path: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        let (text, source_name) = Self::text(name_or_path)?;
        // Files a scenario names are relative to its own folder.
        let folder = (!BUILT_IN.iter().any(|(n, _)| *n == name_or_path))
            .then(|| Path::new(name_or_path).parent().map(Path::to_path_buf))
            .flatten();
        Self::parse_in(&text, &source_name, overrides, folder.as_deref())
    }

    /// The text of a built-in scenario or a scenario file, and the name errors call it by.
    pub fn text(name_or_path: &str) -> Result<(String, String), ScenarioError> {
        let (text, source_name) = match BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, t)) => (t.to_string(), format!("built-in '{n}'")),
            None => {
                let path = Path::new(name_or_path);
                if !path.exists() {
                    return Err(ScenarioError::Unknown {
                        name: name_or_path.to_string(),
                        available: BUILT_IN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
                    });
                }
                let text = crate::read_text(path, "a scenario file", 1 << 20)
                    .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
                (text, path.display().to_string())
            }
        };
        Ok((text, source_name))
    }

    /// A scenario from a TOML table (a scenario document with values set in it).
    pub fn from_table(table: &toml::Table, source_name: &str) -> Result<Scenario, ScenarioError> {
        let parse_err = |message: String| ScenarioError::Parse { source_name: source_name.to_string(), message };
        refuse_moved_keys(table, source_name)?;
        let merged = toml::to_string(table).map_err(|e| parse_err(e.to_string()))?;
        let scenario: Scenario = toml::from_str(&merged).map_err(|e| parse_err(e.to_string()))?;
        scenario.check_as_written(table, source_name)?;
        let mut scenario = scenario;
        scenario.read_calibration_files(None, source_name)?;
        scenario.validate(source_name)?;
        Ok(scenario)
    }

    /// `robot.urdf` and `robot.package_paths` relative to `folder` (the scenario file's; the
    /// working directory for built-ins and overrides).
    fn place_robot_files(&mut self, folder: Option<&Path>) {
        let Some(folder) = folder.filter(|f| !f.as_os_str().is_empty()) else { return };
        let place = |p: &str| match Path::new(p).is_relative() {
            true => folder.join(p).display().to_string(),
            false => p.to_string(),
        };
        if !self.robot.urdf.starts_with("builtin") {
            self.robot.urdf = place(&self.robot.urdf);
        }
        self.robot.package_paths = self.robot.package_paths.iter().map(|p| place(p)).collect();
    }

    /// Reads `camera.calibration_file` and `calibration.camera_file`, relative to `folder` (the
    /// scenario file's; the working directory for built-ins and overrides).
    fn read_calibration_files(&mut self, folder: Option<&Path>, source_name: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: &str, message: String| ScenarioError::Invalid {
            source_name: source_name.to_string(),
            key: key.to_string(),
            value: format!("{value:?}"),
            message,
        };
        let read = |key: &str, file: &str| {
            let path = match folder {
                Some(f) if Path::new(file).is_relative() => f.join(file),
                _ => Path::new(file).to_path_buf(),
            };
            crate::camera::calib::load(&path).map_err(|e| bad(key, file, e.to_string()))
        };
        if let Some(file) = self.camera.calibration_file.clone() {
            let c = read("camera.calibration_file", &file)?;
            let cam = &mut self.camera;
            (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.distortion) =
                (c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.distortion);
        }
        if let Some(file) = self.calibration.camera_file.clone() {
            let c = read("calibration.camera_file", &file)?;
            let e = &self.calibration;
            if e.focal_error != 0.0 || e.principal_point_error_px != [0.0, 0.0] {
                return Err(bad(
                    "calibration.camera_file",
                    &file,
                    "the file states the believed intrinsics: leave calibration.focal_error and \
                     calibration.principal_point_error_px at 0"
                        .into(),
                ));
            }
            if (c.width, c.height) != (self.camera.width, self.camera.height) {
                return Err(bad(
                    "calibration.camera_file",
                    &file,
                    format!(
                        "its images are {}×{}, the cameras' {}×{}: a calibration of other cameras",
                        c.width, c.height, self.camera.width, self.camera.height
                    ),
                ));
            }
            self.calibration.believed = Some(c);
        }
        Ok(())
    }

    /// What serde lets through: every number as written must be finite, and a list of numbers
    /// must have as many as the key takes (serde reads the first N of a longer list and drops the
    /// rest). Compared against the scenario as read back.
    fn check_as_written(&self, table: &toml::Table, source_name: &str) -> Result<(), ScenarioError> {
        let read = toml::Value::try_from(self)
            .map_err(|e| ScenarioError::Parse { source_name: source_name.to_string(), message: e.to_string() })?;
        check_value(&toml::Value::Table(table.clone()), Some(&read), "").map_err(|(key, value, message)| {
            ScenarioError::Invalid { source_name: source_name.to_string(), key, value, message }
        })
    }

    /// Parses scenario text; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Self::parse_in(text, source_name, overrides, None)
    }

    /// [`Scenario::parse`], with the files it names relative to `folder`. An error in a value
    /// names the line of `text` that sets it (or the `--set` that does).
    pub fn parse_in(
        text: &str,
        source_name: &str,
        overrides: &[String],
        folder: Option<&Path>,
    ) -> Result<Scenario, ScenarioError> {
        Self::parse_unlocated(text, source_name, overrides, folder).map_err(|e| match e {
            ScenarioError::Invalid { source_name, key, value, message } => {
                let by_override = overrides.iter().filter_map(|o| o.split_once('=')).any(|(k, _)| {
                    let k = k.trim();
                    key == k || key.starts_with(&format!("{k}.")) || key.starts_with(&format!("{k}["))
                });
                let source_name = if by_override {
                    format!("{source_name} (--set)")
                } else {
                    match key_line(text, &key) {
                        Some(line) => format!("{source_name}, line {line}"),
                        None => source_name,
                    }
                };
                ScenarioError::Invalid { source_name, key, value, message }
            }
            other => other,
        })
    }

    fn parse_unlocated(
        text: &str,
        source_name: &str,
        overrides: &[String],
        folder: Option<&Path>,
    ) -> Result<Scenario, ScenarioError> {
        let parse_err = |message: String| ScenarioError::Parse { source_name: source_name.to_string(), message };
        let mut table: toml::Table = toml::from_str(text).map_err(|e| parse_err(e.to_string()))?;
        for o in overrides {
            let (k, v) = o.split_once('=').ok_or_else(|| ScenarioError::BadOverride(o.clone()))?;
            set_key(&mut table, k.trim(), v.trim())?;
        }
        refuse_moved_keys(&table, source_name)?;
        // Re-serialize so that errors point at lines of the (overridden) document.
        let merged = toml::to_string(&table).map_err(|e| parse_err(e.to_string()))?;
        let scenario: Scenario = if overrides.is_empty() {
            toml::from_str(text).map_err(|e| parse_err(e.to_string()))?
        } else {
            toml::from_str(&merged).map_err(|e| parse_err(format!("after --set: {e}")))?
        };
        scenario.check_as_written(&table, source_name)?;
        let mut scenario = scenario;
        scenario.read_calibration_files(folder, source_name)?;
        scenario.place_robot_files(folder);
        scenario.validate(source_name)?;
        Ok(scenario)
    }

    /// Checks ranges and consistency.
    pub fn validate(&self, source_name: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, message: &str| ScenarioError::Invalid {
            source_name: source_name.to_string(),
            key: key.to_string(),
            value,
            message: message.to_string(),
        };
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, v.to_string(), "must be a positive number"))
            }
        };
        if let Some(problem) = crate::folder_name_problem(&self.name) {
            return Err(bad(
                "name",
                format!("{:?}", self.name),
                &format!(
                    "{problem}: the name names the output folder (out/<name>-NNN), so it takes letters, digits, \
                     '-', '_' and '.' only (e.g. name = \"my-grasp\")"
                ),
            ));
        }
        positive("dt", self.dt)?;
        positive("duration_s", self.duration_s)?;
        if self.latency_frames > 50 {
            return Err(bad(
                "latency_frames",
                self.latency_frames.to_string(),
                "must be at most 50 frames (a second at 50 Hz): the latency queue holds that many commands",
            ));
        }
        if self.duration_s / self.dt > 2.0e6 {
            return Err(bad("duration_s", self.duration_s.to_string(), "more than 2 000 000 control steps"));
        }
        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.width > 8192 || c.height > 8192 {
            return Err(bad("camera.width/height", format!("{}x{}", c.width, c.height), "must lie in 1..=8192"));
        }
        positive("camera.fx", c.fx)?;
        positive("camera.fy", c.fy)?;
        positive("camera.baseline_m", c.baseline_m)?;
        positive("camera.frame_rate_hz", c.frame_rate_hz)?;
        if self.dt * c.frame_rate_hz < 1.0 - 1e-9 {
            return Err(bad(
                "dt",
                self.dt.to_string(),
                &format!(
                    "the control period is shorter than the cameras' frame period (1 / camera.frame_rate_hz = {} s): \
                     the controller would act on frames that do not exist; make dt ≥ {} s or raise camera.frame_rate_hz \
                     to ≥ {}",
                    1.0 / c.frame_rate_hz,
                    1.0 / c.frame_rate_hz,
                    1.0 / self.dt
                ),
            ));
        }
        if !(c.noise_sigma >= 0.0 && c.noise_sigma.is_finite()) {
            return Err(bad("camera.noise_sigma", c.noise_sigma.to_string(), "must be ≥ 0 gray levels"));
        }
        self.camera
            .intrinsics()
            .validate()
            .map_err(|e| bad("camera.distortion", format!("{:?}", c.distortion), &e.to_string()))?;
        if c.samples != 1 && c.samples != 4 {
            return Err(bad("camera.samples", c.samples.to_string(), "allowed values: 1, 4"));
        }
        if !(self.calibration.focal_error > -0.5 && self.calibration.focal_error < 0.5) {
            return Err(bad(
                "calibration.focal_error",
                self.calibration.focal_error.to_string(),
                "must lie in (−0.5, 0.5)",
            ));
        }
        if !(self.calibration.baseline_error > -0.5 && self.calibration.baseline_error < 0.5) {
            return Err(bad(
                "calibration.baseline_error",
                self.calibration.baseline_error.to_string(),
                "must lie in (−0.5, 0.5)",
            ));
        }
        let e = &self.calibration;
        if e.principal_point_error_px.iter().any(|v| !(v.abs() < 1000.0)) {
            return Err(bad(
                "calibration.principal_point_error_px",
                format!("{:?}", e.principal_point_error_px),
                "must be finite and within ±1000 px",
            ));
        }
        if e.mount_translation_mm.iter().any(|v| !(v.abs() <= 100.0)) {
            return Err(bad(
                "calibration.mount_translation_mm",
                format!("{:?}", e.mount_translation_mm),
                "each component must lie within ±100 mm",
            ));
        }
        if e.mount_rotation_deg.iter().any(|v| !(v.abs() <= 45.0)) {
            return Err(bad(
                "calibration.mount_rotation_deg",
                format!("{:?}", e.mount_rotation_deg),
                "each angle must lie within ±45°",
            ));
        }
        positive("cube.size_m", self.cube.size_m)?;
        self.cube.motion.validate().map_err(|(k, v, m)| bad(&k, v, &m))?;
        positive("task.standoff_m", self.task.standoff_m)?;
        positive("task.approach_speed", self.task.approach_speed)?;
        positive("task.converged_px", self.task.converged_px)?;
        positive("task.cartesian_gain", self.task.cartesian_gain)?;
        positive("task.closing_accel", self.task.closing_accel)?;
        positive("task.arrival_tolerance_mm", self.task.arrival_tolerance_mm)?;
        positive("task.arrival_tolerance_deg", self.task.arrival_tolerance_deg)?;
        positive("task.lift_m", self.task.lift_m)?;
        for (key, v) in [
            ("task.settle_s", self.task.settle_s),
            ("task.track_s", self.task.track_s),
            ("task.closing_timeout_s", self.task.closing_timeout_s),
            ("task.lift_hold_s", self.task.lift_hold_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, v.to_string(), "must be a number of seconds ≥ 0"));
            }
        }
        if !(self.vision.ideal_noise_px >= 0.0 && self.vision.ideal_noise_px.is_finite()) {
            return Err(bad("vision.ideal_noise_px", self.vision.ideal_noise_px.to_string(), "must be ≥ 0"));
        }
        positive("vision.row_tolerance_px", self.vision.row_tolerance_px)?;
        if let Some(v) = e.epipolar_error_px {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(bad("calibration.epipolar_error_px", v.to_string(), "must be a row gap of 0 to 100 px"));
            }
        }
        self.vision.detector.validate().map_err(|(k, v, m)| bad(&format!("vision.detector.{k}"), v, &m))?;
        positive("robot.acceleration_limit", self.robot.acceleration_limit)?;
        if self.robot.urdf.starts_with("builtin") && !crate::robot::urdf::BUILT_IN.contains(&self.robot.urdf.as_str()) {
            return Err(bad(
                "robot.urdf",
                format!("{:?}", self.robot.urdf),
                &format!(
                    "names no built-in description (there are {}); a file's path must not start with \"builtin\"",
                    crate::robot::urdf::BUILT_IN.join(", ")
                ),
            ));
        }
        if matches!(self.robot.urdf.as_str(), "builtin" | "builtin:prbt")
            && self.robot.acceleration_limit > crate::robot::PRBT_ACCELERATION_LIMIT * (1.0 + 1e-9)
        {
            return Err(bad(
                "robot.acceleration_limit",
                self.robot.acceleration_limit.to_string(),
                &format!(
                    "the PRBT's joints accelerate at most {} rad/s²: a lower limit is allowed, a higher one is not",
                    crate::robot::PRBT_ACCELERATION_LIMIT
                ),
            ));
        }
        self.robot.joints.validate().map_err(|(k, v, m)| bad(&format!("robot.joints.{k}"), v, &m))?;
        if !(self.robot.camera_tilt_deg.abs() <= 30.0) {
            return Err(bad("robot.camera_tilt_deg", self.robot.camera_tilt_deg.to_string(), "must lie within ±30°"));
        }
        if let Some(t) = self.robot.tcp_offset_m {
            if self.robot.platform == Platform::Arm {
                return Err(bad(
                    "robot.tcp_offset_m",
                    format!("{t:?}"),
                    "is for a free rig: an arm's tool centre point is its robot description's `tcp` link",
                ));
            }
            if !t.iter().all(|x| x.is_finite() && x.abs() <= 1.0) {
                return Err(bad("robot.tcp_offset_m", format!("{t:?}"), "must be three finite lengths within ±1 m"));
            }
        }
        match (&self.fixture, self.task.kind) {
            (None, TaskKind::Assemble) => {
                return Err(bad("task.kind", "\"assemble\"".into(), "an assembly needs a [fixture] section"))
            }
            (Some(_), TaskKind::Assemble) if self.robot.platform == Platform::Free => {
                return Err(bad(
                    "robot.platform",
                    "\"free\"".into(),
                    "an assembly needs the arm (a free-flying rig has no gripper)",
                ))
            }
            (Some(f), _) => {
                positive("fixture.size_m", f.size_m)?;
                positive("fixture.standoff_m", f.standoff_m)?;
                positive("fixture.insert_speed", f.insert_speed)?;
                positive("fixture.tolerance_mm", f.tolerance_mm)?;
                positive("fixture.tolerance_deg", f.tolerance_deg)?;
                positive("fixture.transfer_tolerance_mm", f.transfer_tolerance_mm)?;
                positive("fixture.transfer_tolerance_deg", f.transfer_tolerance_deg)?;
                positive("fixture.transfer_timeout_s", f.transfer_timeout_s)?;
                f.motion.validate().map_err(|(k, v, m)| bad(&k.replace("cube.", "fixture."), v, &m))?;
                let d = (Vector3::new(f.position[0], f.position[1], 0.0)
                    - Vector3::new(self.cube.position[0], self.cube.position[1], 0.0))
                .norm();
                if d < (f.size_m + self.cube.size_m) {
                    return Err(bad(
                        "fixture.position",
                        format!("{:?}", f.position),
                        "the fixture overlaps the cube: move it at least a cube and a fixture apart",
                    ));
                }
            }
            _ => {}
        }
        for o in &self.faults.occluders {
            if o.corner > 3 || !(o.duration_s >= 0.0) || !(o.size_m > 0.0) {
                return Err(bad("faults.occluders", format!("{o:?}"), "corner must be 0–3, duration ≥ 0, size > 0"));
            }
        }
        for d in &self.faults.dropped_frames {
            if !(d[1] >= 0.0 && d[1].fract() == 0.0) {
                return Err(bad(
                    "faults.dropped_frames",
                    format!("{d:?}"),
                    "each entry is [start time s, whole number of frames]",
                ));
            }
        }
        self.controller.validate().map_err(|m| bad("controller", "…".into(), &m))?;
        self.tracker.validate().map_err(|m| bad("tracker", "…".into(), &m))?;
        Ok(())
    }

    /// The camera model the controller uses (true intrinsics with the calibration errors).
    pub fn controller_camera(&self) -> Intrinsics {
        let e = &self.calibration;
        if let Some(mut c) = e.believed {
            if !e.distortion_modelled {
                c.distortion = Default::default();
            }
            return c;
        }
        let mut c = self.camera.intrinsics();
        c.fx *= 1.0 + e.focal_error;
        c.fy *= 1.0 + e.focal_error;
        c.cx += e.principal_point_error_px[0];
        c.cy += e.principal_point_error_px[1];
        if !e.distortion_modelled {
            c.distortion = Default::default();
        }
        c
    }

    pub fn controller_baseline(&self) -> f64 {
        self.camera.baseline_m * (1.0 + self.calibration.baseline_error)
    }

    /// The cube's pose at time t.
    pub fn world_from_cube(&self, t: f64) -> Isometry3<f64> {
        let [x, y] = self.cube.position;
        let jumped: Vector3<f64> = self.faults.jumps.iter().filter(|j| t >= j.t).map(|j| Vector3::from(j.offset)).sum();
        let p = Vector3::new(x, y, self.cube.size_m / 2.0) + self.cube.motion.offset(t) + jumped;
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.cube.yaw_deg.to_radians()),
        )
    }

    /// The fixture block's pose at time t (its centre; the seat is its top face).
    pub fn world_from_fixture(&self, t: f64) -> Option<Isometry3<f64>> {
        let f = self.fixture.as_ref()?;
        let p = Vector3::new(f.position[0], f.position[1], f.size_m / 2.0) + f.motion.offset(t);
        Some(Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f.yaw_deg.to_radians()),
        ))
    }

    /// The built-in scenario names with their descriptions.
    pub fn built_ins() -> Vec<(String, String)> {
        BUILT_IN
            .iter()
            .map(|(n, t)| {
                let d = Scenario::parse(t, n, &[]).map(|s| s.description).unwrap_or_else(|e| format!("(invalid: {e})"));
                (n.to_string(), d)
            })
            .collect()
    }
}

/// Walks a scenario document as written beside the scenario as read (`read`, None where the
/// reading has no counterpart): Err((key, value, why)) for a number that is not finite or a list
/// of a length the key does not take.
/// The line (from 1) of `text` that sets `key` (`a.b`, `a.b[2]`, `a[1].c`), when it is there.
pub(crate) fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let mut item = doc.as_item();
    for part in key.split('.') {
        let (name, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        item = item.get(name)?;
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            item = item.get(index.parse::<usize>().ok()?)?;
        }
    }
    let start = match item {
        toml_edit::Item::Table(t) => t.span(),
        toml_edit::Item::ArrayOfTables(a) => a.span(),
        other => other.span(),
    }?
    .start;
    Some(text.get(..start)?.matches('\n').count() + 1)
}

fn check_value(written: &toml::Value, read: Option<&toml::Value>, path: &str) -> Result<(), (String, String, String)> {
    let key = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match written {
        toml::Value::Float(x) if !x.is_finite() => {
            Err((path.to_string(), x.to_string(), "must be a finite number".to_string()))
        }
        toml::Value::Table(t) => {
            for (k, v) in t {
                let r = read.and_then(|r| r.as_table()).and_then(|r| r.get(k));
                check_value(v, r, &key(k))?;
            }
            Ok(())
        }
        toml::Value::Array(a) => {
            if let Some(toml::Value::Array(r)) = read {
                if r.len() != a.len() {
                    return Err((
                        path.to_string(),
                        written.to_string(),
                        format!("takes {} values, not {}", r.len(), a.len()),
                    ));
                }
            }
            for (i, v) in a.iter().enumerate() {
                let r = match read {
                    Some(toml::Value::Array(r)) => r.get(i),
                    _ => None,
                };
                check_value(v, r, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}
