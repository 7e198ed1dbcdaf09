//! Scenarios: everything a run needs, read from TOML. Every field has a default (so a scenario
//! file states only what differs), unknown keys are errors that name the key and its line, and
//! values are checked before a run starts.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;

mod motion;
pub mod parse;
mod validate;

use crate::servo::{ControllerConfig, JointConfig};
use crate::vision::DetectorConfig;
pub use motion::Motion;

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
    ("grasp-tag", include_str!("../../assets/scenarios/grasp-tag.toml")),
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
    #[error("override {0}: expected KEY=VALUE, e.g. camera.noise_sigma=5")]
    BadOverride(String),
    /// An override whose value is written as TOML (quoted, a list, a table) but is not TOML.
    #[error(
        "override {key}={value}: the value is not TOML ({message}); a string is written \"…\", with \\n for a new line"
    )]
    NotToml { key: String, value: String, message: String },
}

impl ScenarioError {
    /// Whether the problem is in a value an override set (its source names the override, or
    /// the document the overrides made).
    pub fn from_override(&self) -> bool {
        match self {
            ScenarioError::Invalid { source_name, .. } => source_name.ends_with(OVERRIDE_SOURCE),
            ScenarioError::Parse { message, .. } => message.starts_with(AFTER_OVERRIDES),
            ScenarioError::NotToml { .. } => true,
            _ => false,
        }
    }
}

/// What the source of an error found in an override's value ends with.
pub(crate) const OVERRIDE_SOURCE: &str = " (override)";
/// What a parse error of the document the overrides made begins with.
pub(crate) const AFTER_OVERRIDES: &str = "after the overrides";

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
    /// Each row's exposure time, s: 0 (the default) takes every image at an instant; longer
    /// exposures blur what moves (sub-frames averaged in linear light). With `readout_s` it
    /// must fit inside the frame period.
    pub exposure_s: f64,
    /// "global" (the default: every row exposed together) or "rolling" (row r starts
    /// r · readout_s / height after the first).
    pub shutter: crate::camera::Shutter,
    /// A rolling shutter's readout: the time from the first row's exposure start to the last
    /// one's plus a line time, s. Counts only for a rolling shutter.
    pub readout_s: f64,
    /// The most sub-frames one frame renders (their number follows the fastest image motion:
    /// 0.5 px between two for a global frame, 0.25 px within the rows that share one for a
    /// rolling one); the summary counts the frames this bound cut.
    pub max_subframes: usize,
    /// How far the fastest corner of the cube may move between two sub-frames of a global
    /// frame, px (0.5 by default); a rolling frame's bands hold half of it. Smaller renders
    /// more sub-frames, closer to the continuous integral.
    pub subframe_step_px: f64,
    /// A camera's settings at once: "ideal" (the default: today's 8-bit instantaneous camera),
    /// "machine-vision" (a 12-bit global-shutter industrial CMOS), "rolling-cmos" (an 8-bit
    /// rolling-shutter CMOS with JPEG; see assets/presets/). The
    /// preset's keys are defaults: any key the scenario sets wins.
    pub preset: CameraPreset,
    /// The sensor model: "gaussian" (the default: 8-bit gray levels plus `noise_sigma`) or
    /// "emva" (photons, electrons, digital numbers: see camera::sensor).
    pub sensor: crate::camera::sensor::SensorConfig,
    /// The lens's f-number: the light it lets through (∝ 1/N²) and its depth of field.
    pub f_number: f64,
    /// The pixels' pitch, µm: their light-gathering area and the focal length in metres.
    pub pixel_pitch_um: f64,
    /// The lens's fall-off of light towards the corners: "none" (the default), "cos4", or
    /// { polynomial = [a1, a2, a3] } in r² = tan²θ.
    pub vignetting: crate::camera::lens::Vignetting,
    /// Automatic exposure for an EMVA sensor: none (the default) keeps `exposure_s`.
    pub auto_exposure: Option<AutoExposure>,
    /// Where the lens is focused, m along the optical axis: a thin lens of focal length
    /// fx · pixel_pitch_um and aperture f / f_number blurs other depths by its circle of
    /// confusion. None (the default): everything sharp (a pinhole).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focus_distance_m: Option<f64>,
    /// JPEG compression of the images the vision stage sees, quality 1–100 (8-bit images
    /// only); none by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jpeg_quality: Option<u8>,
}

/// A camera's settings at once (`camera.preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraPreset {
    /// Today's camera: instantaneous, 8-bit, Gaussian noise only.
    #[default]
    Ideal,
    /// A global-shutter industrial CMOS, 12 bit (assets/presets/machine-vision.toml).
    MachineVision,
    /// An 8-bit rolling-shutter CMOS with JPEG (assets/presets/rolling-cmos.toml).
    RollingCmos,
}

impl CameraPreset {
    /// The preset's keys under `[camera]`, as TOML (none for "ideal").
    pub fn keys(&self) -> Option<&'static str> {
        match self {
            CameraPreset::Ideal => None,
            CameraPreset::MachineVision => Some(include_str!("../../assets/presets/machine-vision.toml")),
            CameraPreset::RollingCmos => Some(include_str!("../../assets/presets/rolling-cmos.toml")),
        }
    }
}

/// A camera's automatic exposure: after each frame, the exposure for the next one is scaled so
/// that the face the detector found (the mean of its inner part; without a face, the image's
/// 99th percentile) reads `target_dn`, within `[min_exposure_s, max_exposure_s]` and by at most
/// a factor of 2 a frame, as a camera's control loop does. `enabled = false` keeps
/// `camera.exposure_s` (a sweep's switch).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoExposure {
    pub target_dn: f64,
    pub max_exposure_s: f64,
    #[serde(default = "AutoExposure::default_min")]
    pub min_exposure_s: f64,
    #[serde(default = "AutoExposure::default_enabled")]
    pub enabled: bool,
}

impl AutoExposure {
    fn default_min() -> f64 {
        1e-5
    }
    fn default_enabled() -> bool {
        true
    }
}

/// The light of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneSection {
    /// The illuminance on a surface facing the light, lux: a white face there reflects it all
    /// (the renderer's gray level 1). Counts for an EMVA sensor (which needs photons).
    pub illuminance_lux: f64,
    /// The scene's own lights (`[[scene.lights]]`). None (the default): one directional light
    /// without shadows, the cube's top face lit alike from every pose.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lights: Vec<LightSection>,
    /// A built-in set of lights instead of `lights` (see `LIGHTING`): "one", "three",
    /// "dim-spot" (a sweep can grid over it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lighting: Option<String>,
    /// The ambient light (a fraction of white) with `lights`; the single default light's
    /// ambient share without. None: 0.45 (or the `lighting` preset's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ambient: Option<f64>,
    /// The materials' specular finish (with `lights`).
    #[serde(skip_serializing_if = "MaterialsSection::is_default")]
    pub materials: MaterialsSection,
    /// The shadow maps' size, texels each way (each shadowed light has one per view).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadow_map_px: Option<u32>,
    /// Distractor objects on the table (`[scene.clutter]`): none by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clutter: Option<ClutterSection>,
    /// The table's surface: "checker" (the default, 5 cm squares), "wood", "noise" or
    /// "speckle" (procedural, over the table's colour), their features `texture_scale_m` across.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_texture: Option<crate::render::TableTexture>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub texture_scale_m: Option<f64>,
    /// An image (PNG or JPEG, relative to the scenario file's folder) on the table's top instead
    /// of its colour and texture, tiled every `texture_scale_m` (default 0.5 m) along world x and y.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_image: Option<String>,
}

impl Default for SceneSection {
    fn default() -> Self {
        SceneSection {
            illuminance_lux: 1000.0,
            lights: Vec::new(),
            lighting: None,
            ambient: None,
            materials: MaterialsSection::default(),
            shadow_map_px: None,
            clutter: None,
            table_texture: None,
            texture_scale_m: None,
            table_image: None,
        }
    }
}

/// `[scene.clutter]`: `count` distractors (boxes, cylinders, spheres) placed at random from the
/// scenario's seed (and `seed`) on the table within `radius_m` of the cube's start, each
/// `size_m` across (its largest extent, uniform in the range), in random colours and yaws, never
/// on the cube's path nor between the cameras and the cube's face at the goal view (at any time
/// of its motion); `motion_m` > 0 slides each back and forth along a random direction by that
/// amplitude (at 0.05 to 0.2 Hz), the checks holding over the whole slide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClutterSection {
    pub count: usize,
    pub seed: u64,
    pub radius_m: f64,
    pub size_m: [f64; 2],
    pub motion_m: f64,
    /// Clearance kept from the cube's path and between distractors, m.
    pub clearance_m: f64,
}

impl Default for ClutterSection {
    fn default() -> Self {
        ClutterSection { count: 10, seed: 0, radius_m: 0.3, size_m: [0.02, 0.06], motion_m: 0.0, clearance_m: 0.02 }
    }
}

/// The ambient light's default share.
pub const AMBIENT: f64 = 0.45;

/// The built-in lightings (`scene.lighting`): name, what it is, its lights as TOML, its ambient.
pub const LIGHTING: [(&str, &str, &str, f64); 3] = [
    (
        "one",
        "today's light (toward (0.3, -0.4, 1)) casting shadows, lit per pixel, 45 % ambient",
        "[[lights]]\nkind = \"directional\"\ndirection = [0.3, -0.4, 1.0]\nintensity = 0.55\nshadows = true\n",
        0.45,
    ),
    (
        "three",
        "a key light, a point light and a spot, all casting shadows, 20 % ambient",
        "[[lights]]\nkind = \"directional\"\ndirection = [0.3, -0.4, 1.0]\nintensity = 0.3\nshadows = true\n\
         [[lights]]\nkind = \"point\"\nposition = [0.2, 0.5, 1.2]\nintensity = 0.3\nshadows = true\n\
         [[lights]]\nkind = \"spot\"\nposition = [0.7, -0.3, 1.0]\ndirection = [-0.2, 0.3, -1.0]\ncone_deg = 35\nintensity = 0.3\nshadows = true\n",
        0.2,
    ),
    (
        "dim-spot",
        "a dim cell: one spot high to the side (1.5 m from the cube's start, aimed at it), 20° cone, casting shadows, 5 % ambient",
        "[[lights]]\nkind = \"spot\"\nposition = [0.9, 0.5, 1.4]\ndirection = [-0.4, -0.5, -1.375]\ncone_deg = 20\nintensity = 0.6\nshadows = true\n",
        0.05,
    ),
];

/// The lights and ambient share of a built-in lighting (each parsed once: a run's scene is
/// built every frame).
pub fn lighting(name: &str) -> Option<(&'static [LightSection], f64)> {
    #[derive(Deserialize)]
    struct Lights {
        lights: Vec<LightSection>,
    }
    static PARSED: std::sync::OnceLock<Vec<Vec<LightSection>>> = std::sync::OnceLock::new();
    let parsed = PARSED.get_or_init(|| {
        LIGHTING
            .iter()
            .map(|(_, _, text, _)| {
                #[expect(clippy::expect_used, reason = "the presets are the crate's own, parsed by tests/lights.rs")]
                let l: Lights = toml::from_str(text).expect("a built-in lighting");
                l.lights
            })
            .collect()
    });
    let k = LIGHTING.iter().position(|l| l.0 == name)?;
    Some((&parsed[k], LIGHTING[k].3))
}

/// The shadow maps' default size.
pub const SHADOW_MAP_PX: u32 = 1024;

/// One light: `kind = "directional"` (`direction`: toward the light), `"point"` (`position`) or
/// `"spot"` (`position`, `direction`: its axis, away from the light; `cone_deg`: the outer
/// half-angle, `inner_deg` the inner one), with `color` (linear RGB), `intensity` (the light on
/// a surface facing it, a white one reflecting level `intensity`; point and spot lights at 1 m,
/// falling off as 1/d²) and `shadows`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    pub kind: LightKindName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    #[serde(default = "LightSection::white")]
    pub color: [f64; 3],
    #[serde(default = "LightSection::one")]
    pub intensity: f64,
    #[serde(default = "LightSection::cone")]
    pub cone_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_deg: Option<f64>,
    #[serde(default)]
    pub shadows: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightKindName {
    Directional,
    Point,
    Spot,
}

impl LightSection {
    fn white() -> [f64; 3] {
        [1.0; 3]
    }
    fn one() -> f64 {
        1.0
    }
    fn cone() -> f64 {
        30.0
    }

    /// The renderer's light (after validation: the keys its kind needs are there).
    pub fn light(&self) -> crate::render::Light {
        use crate::render::LightKind;
        let v = |a: Option<[f64; 3]>, d: [f64; 3]| {
            let [x, y, z] = a.unwrap_or(d);
            nalgebra::Vector3::new(x, y, z)
        };
        let kind = match self.kind {
            LightKindName::Directional => LightKind::Directional { toward: v(self.direction, [0.0, 0.0, 1.0]) },
            LightKindName::Point => LightKind::Point { position: v(self.position, [0.0; 3]).into() },
            LightKindName::Spot => LightKind::Spot {
                position: v(self.position, [0.0; 3]).into(),
                axis: v(self.direction, [0.0, 0.0, -1.0]),
                inner_deg: self.inner_deg.unwrap_or(0.8 * self.cone_deg),
                outer_deg: self.cone_deg,
            },
        };
        crate::render::Light { kind, color: self.color, intensity: self.intensity, shadows: self.shadows }
    }
}

/// `[scene.materials]`: a Blinn–Phong finish per kind of surface.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialsSection {
    pub table: FinishSection,
    pub cube: FinishSection,
    pub arm: FinishSection,
}

impl MaterialsSection {
    fn is_default(&self) -> bool {
        *self == MaterialsSection::default()
    }
}

/// `{ specular = k_s, shininess = α }`: the term k_s · max(n·h, 0)^α on top of the albedo's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FinishSection {
    pub specular: f64,
    pub shininess: f64,
}

impl Default for FinishSection {
    fn default() -> Self {
        FinishSection { specular: 0.0, shininess: 32.0 }
    }
}

impl FinishSection {
    pub fn finish(&self) -> crate::render::Finish {
        crate::render::Finish { specular: self.specular, shininess: self.shininess }
    }
}

impl SceneSection {
    /// Sets a renderer scene's light and the table's texture from this section.
    pub fn apply(&self, scene: &mut crate::render::Scene) {
        scene.table_texture = self.table_texture.unwrap_or_default();
        scene.texture_scale_m = self.texture_scale_m.unwrap_or(0.05);
        let (lights, ambient) = match self.lighting.as_deref().and_then(lighting) {
            Some((lights, ambient)) => (lights, ambient),
            None => (self.lights.as_slice(), AMBIENT),
        };
        scene.lights = lights.iter().map(LightSection::light).collect();
        scene.ambient = self.ambient.unwrap_or(ambient);
        scene.finishes = crate::render::Finishes {
            plain: self.materials.arm.finish(),
            target: self.materials.cube.finish(),
            table: self.materials.table.finish(),
        };
        scene.shadow_map_px = self.shadow_map_px.unwrap_or(SHADOW_MAP_PX);
    }
}

/// The default motion between two sub-frames, px.
pub const SUBFRAME_STEP_PX: f64 = 0.5;

/// The default bound on a frame's sub-frames.
pub const MAX_SUBFRAMES: usize = 64;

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
            exposure_s: 0.0,
            shutter: crate::camera::Shutter::Global,
            readout_s: 0.0,
            max_subframes: MAX_SUBFRAMES,
            subframe_step_px: SUBFRAME_STEP_PX,
            preset: CameraPreset::Ideal,
            sensor: crate::camera::sensor::SensorConfig::default(),
            f_number: 4.0,
            pixel_pitch_um: 5.86,
            vignetting: crate::camera::lens::Vignetting::None,
            auto_exposure: None,
            focus_distance_m: None,
            jpeg_quality: None,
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

    /// The lens's focus, when it has one.
    pub fn focus(&self) -> Option<crate::camera::lens::Focus> {
        self.focus_distance_m.map(|distance_m| crate::camera::lens::Focus {
            distance_m,
            fx: self.fx,
            f_number: self.f_number,
            pixel_pitch_um: self.pixel_pitch_um,
        })
    }

    /// The auto exposure, when it is on.
    pub fn auto_exposure(&self) -> Option<&AutoExposure> {
        self.auto_exposure.as_ref().filter(|a| a.enabled)
    }

    /// When the rows of a frame are exposed.
    pub fn timing(&self) -> crate::camera::Timing {
        crate::camera::Timing::new(self.shutter, self.exposure_s, self.readout_s, self.height)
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
    /// A fiducial tag on the top face instead of the mark: the features are then its black
    /// square's four corners. None (the default): the mark.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tag: Option<TagSection>,
}

impl Default for CubeSection {
    fn default() -> Self {
        CubeSection { size_m: 0.05, position: [0.5, 0.0], yaw_deg: 0.0, motion: Motion::Static, tag: None }
    }
}

/// `cube.tag = { family = "36h11", id = N, size_fraction = 0.8 }`: an AprilTag centred on the
/// cube's top face, its black square `size_fraction` of the face's side, its top-left corner
/// toward the face's corner 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSection {
    #[serde(default = "TagSection::default_family")]
    pub family: String,
    pub id: u32,
    #[serde(default = "TagSection::default_fraction")]
    pub size_fraction: f64,
}

impl TagSection {
    fn default_family() -> String {
        "36h11".to_string()
    }
    fn default_fraction() -> f64 {
        0.8
    }

    /// The tag to draw and to look for (None for a family or id the validation refuses).
    pub fn tag(&self) -> Option<crate::vision::tags::Tag> {
        let code = crate::vision::tags::family(&self.family)?.code(self.id)?;
        Some(crate::vision::tags::Tag { id: self.id, code, fraction: self.size_fraction })
    }
}

impl CubeSection {
    /// The tag on the top face, if any.
    pub fn tag(&self) -> Option<crate::vision::tags::Tag> {
        self.tag.as_ref().and_then(TagSection::tag)
    }

    /// The side of the square whose corners are the features, as a fraction of the face's: the
    /// tag's black square, or the whole face.
    pub fn feature_fraction(&self) -> f64 {
        self.tag.as_ref().map_or(1.0, |t| t.size_fraction)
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

impl FixtureSection {
    /// The fixture's pose at time `t` (on the table, turned by its yaw, moved by its motion).
    pub fn world_from_fixture(&self, t: f64) -> Isometry3<f64> {
        let p = Vector3::new(self.position[0], self.position[1], self.size_m / 2.0) + self.motion.offset(t);
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians()),
        )
    }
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
    /// Take every measurement as seen at the step's time, ignoring when its rows were exposed
    /// (the middle of each row's exposure): what a loop that does not know its camera's timing
    /// does. False (the default) stamps each corner with its row's time.
    pub ignore_capture_time: bool,
}

impl Default for VisionSection {
    fn default() -> Self {
        VisionSection {
            source: SourceKind::Pixels,
            ideal_noise_px: 0.0,
            row_tolerance_px: 1.5,
            detector: DetectorConfig::default(),
            ignore_capture_time: false,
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
    pub scene: SceneSection,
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
    /// Keys drawn per run from the seed (`[randomize]`), each a scenario key as `--set` takes
    /// it: `"scene.lighting" = { choice = ["one", "three"] }`, `"scene.ambient" = { uniform =
    /// [0.1, 0.5] }`, `"scene.clutter.count" = { integer = [0, 15] }`. None by default.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub randomize: std::collections::BTreeMap<String, RandomDraw>,
    /// What this run drew for them (`Scenario::randomized`): key and value.
    #[serde(skip)]
    pub drawn: Vec<(String, toml::Value)>,
    /// The files the scenario was read from and names, as found: its own file, the robot
    /// description and the calibration files. No job writes its output over any of them.
    #[serde(skip)]
    pub inputs: Vec<std::path::PathBuf>,
}

/// One key's draw in `[randomize]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RandomDraw {
    /// One of the values, each as likely.
    Choice(Vec<toml::Value>),
    /// A real number uniform in [a, b).
    Uniform([f64; 2]),
    /// A whole number uniform in [a, b].
    Integer([i64; 2]),
}

impl Scenario {
    /// The scenario with its `[randomize]` keys drawn from its seed (each key from its own
    /// stream: adding a key leaves the others' draws alone), validated; `drawn` says what they
    /// are. Itself when it randomizes nothing.
    pub fn randomized(&self) -> Result<Scenario, ScenarioError> {
        use rand::{Rng, SeedableRng};
        if self.randomize.is_empty() {
            return Ok(self.clone());
        }
        let invalid = |key: &str, value: String, message: String| ScenarioError::Invalid {
            source_name: self.name.clone(),
            key: format!("randomize.{key}"),
            value,
            message,
        };
        let mut table = match toml::Value::try_from(self) {
            Ok(toml::Value::Table(t)) => t,
            _ => return Err(invalid("", String::new(), "the scenario cannot be written as TOML".into())),
        };
        table.remove("randomize");
        let mut drawn = Vec::new();
        for (key, draw) in &self.randomize {
            let stream =
                key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(crate::camera::counter::mix64(self.seed ^ stream));
            let value = match draw {
                RandomDraw::Choice(values) if !values.is_empty() => values[rng.random_range(0..values.len())].clone(),
                RandomDraw::Uniform([a, b]) if a.is_finite() && b.is_finite() && a <= b => {
                    toml::Value::Float(a + (b - a) * rng.random::<f64>())
                }
                RandomDraw::Integer([a, b]) if a <= b => toml::Value::Integer(rng.random_range(*a..=*b)),
                other => {
                    return Err(invalid(
                        key,
                        format!("{other:?}"),
                        "must be { choice = [values] }, { uniform = [a, b] } with a ≤ b, or { integer = [a, b] } with a ≤ b".into(),
                    ))
                }
            };
            parse::set_value(&mut table, key, value.clone())
                .map_err(|e| invalid(key, value.to_string(), e.to_string()))?;
            drawn.push((key.clone(), value));
        }
        let mut out: Scenario = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
            invalid("", String::new(), format!("a drawn value does not fit its key: {}", e.message()))
        })?;
        out.inputs = self.inputs.clone();
        out.calibration.believed = self.calibration.believed;
        out.drawn = drawn;
        out.validate(&self.name)?;
        Ok(out)
    }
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
            scene: SceneSection::default(),
            calibration: CalibrationSection::default(),
            cube: CubeSection::default(),
            task: TaskSection::default(),
            robot: RobotSection::default(),
            vision: VisionSection::default(),
            controller: ControllerConfig::default(),
            tracker: Default::default(),
            faults: FaultsSection::default(),
            fixture: None,
            randomize: Default::default(),
            drawn: Vec::new(),
            inputs: Vec::new(),
        }
    }
}

impl Scenario {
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
        self.fixture.as_ref().map(|f| f.world_from_fixture(t))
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
