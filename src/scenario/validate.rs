//! Checking a scenario: ranges and consistency, one function per section, in the order the
//! sections are checked (the first problem found is the one reported).

use nalgebra::Vector3;

use super::{Platform, Scenario, ScenarioError, TaskKind};
use crate::setting::InvalidSetting;

/// Makes the errors of one scenario: `source_name` names it.
struct Check<'a> {
    source_name: &'a str,
}

impl Check<'_> {
    /// A component's own check of its section, reported as this scenario's.
    fn setting(&self, e: InvalidSetting) -> ScenarioError {
        ScenarioError::Invalid {
            source_name: self.source_name.to_string(),
            key: e.key,
            value: e.value,
            message: e.message,
        }
    }

    fn bad(&self, key: &str, value: String, message: &str) -> ScenarioError {
        ScenarioError::Invalid {
            source_name: self.source_name.to_string(),
            key: key.to_string(),
            value,
            message: message.to_string(),
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.bad(key, v.to_string(), "must be a positive number"))
        }
    }
}

impl Scenario {
    /// Checks ranges and consistency.
    pub fn validate(&self, source_name: &str) -> Result<(), ScenarioError> {
        let ck = Check { source_name };
        self.validate_run(&ck)?;
        self.validate_camera(&ck)?;
        self.validate_calibration(&ck)?;
        self.validate_cube(&ck)?;
        self.validate_lights(&ck)?;
        self.validate_task(&ck)?;
        self.validate_vision(&ck)?;
        self.validate_robot(&ck)?;
        self.validate_fixture(&ck)?;
        self.validate_faults(&ck)?;
        self.validate_control(&ck)
    }

    /// The top level: the name, the control period, the duration and the latency.
    fn validate_run(&self, ck: &Check) -> Result<(), ScenarioError> {
        if let Some(problem) = crate::folder_name_problem(&self.name) {
            return Err(ck.bad(
                "name",
                format!("{:?}", self.name),
                &format!(
                    "{problem}: the name names the output folder (out/<name>-NNN), so it takes letters, digits, \
                     '-', '_' and '.' only (e.g. name = \"my-grasp\")"
                ),
            ));
        }
        ck.positive("dt", self.dt)?;
        ck.positive("duration_s", self.duration_s)?;
        if self.latency_frames > 50 {
            return Err(ck.bad(
                "latency_frames",
                self.latency_frames.to_string(),
                "must be at most 50 frames (a second at 50 Hz): the latency queue holds that many commands",
            ));
        }
        if self.duration_s / self.dt > 2.0e6 {
            return Err(ck.bad("duration_s", self.duration_s.to_string(), "more than 2 000 000 control steps"));
        }
        Ok(())
    }

    /// `[camera]`: the image, the intrinsics, the frame rate against the control period, the noise.
    fn validate_camera(&self, ck: &Check) -> Result<(), ScenarioError> {
        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.width > 8192 || c.height > 8192 {
            return Err(ck.bad("camera.width/height", format!("{}x{}", c.width, c.height), "must lie in 1..=8192"));
        }
        ck.positive("camera.fx", c.fx)?;
        ck.positive("camera.fy", c.fy)?;
        ck.positive("camera.baseline_m", c.baseline_m)?;
        ck.positive("camera.frame_rate_hz", c.frame_rate_hz)?;
        if self.dt * c.frame_rate_hz < 1.0 - 1e-9 {
            return Err(ck.bad(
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
            return Err(ck.bad("camera.noise_sigma", c.noise_sigma.to_string(), "must be ≥ 0 gray levels"));
        }
        self.camera
            .intrinsics()
            .validate()
            .map_err(|e| ck.bad("camera.distortion", format!("{:?}", c.distortion), &e.to_string()))?;
        if c.samples != 1 && c.samples != 4 {
            return Err(ck.bad("camera.samples", c.samples.to_string(), "allowed values: 1, 4"));
        }
        self.validate_timing(ck)?;
        self.validate_sensor(ck)
    }

    /// The sensor, the lens's light and the scene's light level.
    fn validate_sensor(&self, ck: &Check) -> Result<(), ScenarioError> {
        use crate::camera::sensor::SensorModel;
        let c = &self.camera;
        if !(c.f_number >= 0.5 && c.f_number <= 64.0) {
            return Err(ck.bad("camera.f_number", c.f_number.to_string(), "must lie in [0.5, 64]"));
        }
        if !(c.pixel_pitch_um >= 0.5 && c.pixel_pitch_um <= 50.0) {
            return Err(ck.bad("camera.pixel_pitch_um", c.pixel_pitch_um.to_string(), "must lie in [0.5, 50] µm"));
        }
        ck.positive("scene.illuminance_lux", self.scene.illuminance_lux)?;
        c.vignetting.validate(&c.intrinsics()).map_err(|e| ck.bad(&e.key, e.value, &e.message))?;
        if let Some(d) = c.focus_distance_m {
            let f = c.fx * c.pixel_pitch_um * 1e-6;
            if !(d.is_finite() && d > 2.0 * f) {
                return Err(ck.bad(
                    "camera.focus_distance_m",
                    d.to_string(),
                    &format!(
                        "must be a distance beyond twice the focal length ({:.4} m = fx · pixel_pitch_um)",
                        2.0 * f
                    ),
                ));
            }
        }
        if let Some(q) = c.jpeg_quality {
            if !(1..=100).contains(&q) {
                return Err(ck.bad("camera.jpeg_quality", q.to_string(), "must lie in 1..=100"));
            }
            if c.sensor.model == SensorModel::Emva && c.sensor.bits > 8 {
                return Err(ck.bad(
                    "camera.jpeg_quality",
                    q.to_string(),
                    &format!(
                        "JPEG holds 8-bit images: set camera.sensor.bits = 8 (it is {}) or leave jpeg_quality out",
                        c.sensor.bits
                    ),
                ));
            }
        }
        let invalid = |e: crate::setting::InvalidSetting| {
            let e = e.within("camera.sensor");
            ck.bad(&e.key, e.value, &e.message)
        };
        match c.sensor.model {
            SensorModel::Gaussian => {
                if let Some(a) = c.auto_exposure() {
                    return Err(ck.bad(
                        "camera.auto_exposure",
                        format!("{a:?}"),
                        "adjusts an EMVA sensor's exposure to its digital numbers: set camera.sensor.model = \"emva\" \
                         (or camera.preset = \"machine-vision\"), or leave auto_exposure out",
                    ));
                }
            }
            SensorModel::Emva => {
                c.sensor.validate().map_err(invalid)?;
                if c.noise_sigma != 0.0 {
                    return Err(ck.bad(
                        "camera.noise_sigma",
                        c.noise_sigma.to_string(),
                        "is the Gaussian model's noise; an EMVA sensor's noise follows from [camera.sensor] \
                         (dark_noise_e, the shot noise of its light): leave noise_sigma at 0",
                    ));
                }
                if c.exposure_s <= 0.0 {
                    return Err(ck.bad(
                        "camera.exposure_s",
                        c.exposure_s.to_string(),
                        "an EMVA sensor gathers light over its exposure: set camera.exposure_s > 0 (e.g. 0.004), \
                         the first exposure when camera.auto_exposure is on",
                    ));
                }
                if let Some(a) = c.auto_exposure() {
                    let period = 1.0 / c.frame_rate_hz;
                    let max = c.sensor.max_dn() as f64;
                    if !(a.target_dn > c.sensor.black_level_dn && a.target_dn < max) {
                        return Err(ck.bad(
                            "camera.auto_exposure.target_dn",
                            a.target_dn.to_string(),
                            &format!("must lie between the black level {} and {max} DN", c.sensor.black_level_dn),
                        ));
                    }
                    if !(a.min_exposure_s > 0.0 && a.min_exposure_s <= a.max_exposure_s && a.max_exposure_s <= period) {
                        return Err(ck.bad(
                            "camera.auto_exposure.max_exposure_s",
                            a.max_exposure_s.to_string(),
                            &format!(
                                "must satisfy 0 < min_exposure_s ({}) ≤ max_exposure_s ≤ the frame period {period} s",
                                a.min_exposure_s
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The exposure and the readout, which must fit inside the frame period.
    fn validate_timing(&self, ck: &Check) -> Result<(), ScenarioError> {
        let c = &self.camera;
        if !(c.exposure_s >= 0.0 && c.exposure_s.is_finite()) {
            return Err(ck.bad("camera.exposure_s", c.exposure_s.to_string(), "must be ≥ 0 s (0: an instant)"));
        }
        if !(c.readout_s >= 0.0 && c.readout_s.is_finite()) {
            return Err(ck.bad("camera.readout_s", c.readout_s.to_string(), "must be ≥ 0 s"));
        }
        if !(c.subframe_step_px > 0.0 && c.subframe_step_px.is_finite()) {
            return Err(ck.bad("camera.subframe_step_px", c.subframe_step_px.to_string(), "must be positive (px)"));
        }
        if !(1..=1024).contains(&c.max_subframes) {
            return Err(ck.bad("camera.max_subframes", c.max_subframes.to_string(), "must lie in 1..=1024"));
        }
        // Each row's exposure ends before its next frame's begins, and a frame is read out
        // before the next one's readout starts: each fits inside the frame period.
        let period = 1.0 / c.frame_rate_hz;
        let timing = c.timing();
        for (key, value, what) in
            [("camera.exposure_s", timing.exposure, "exposure"), ("camera.readout_s", timing.readout, "readout")]
        {
            if value > period * (1.0 + 1e-9) {
                return Err(ck.bad(
                    key,
                    value.to_string(),
                    &format!(
                        "the {what} is longer than the frame period 1 / camera.frame_rate_hz = {period} s: shorten it \
                         to ≤ {period} s, or lower camera.frame_rate_hz (and make dt ≥ 1 / camera.frame_rate_hz) to ≤ {}",
                        1.0 / value
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `[calibration]`: the errors of what the controller believes.
    fn validate_calibration(&self, ck: &Check) -> Result<(), ScenarioError> {
        if !(self.calibration.focal_error > -0.5 && self.calibration.focal_error < 0.5) {
            return Err(ck.bad(
                "calibration.focal_error",
                self.calibration.focal_error.to_string(),
                "must lie in (−0.5, 0.5)",
            ));
        }
        if !(self.calibration.baseline_error > -0.5 && self.calibration.baseline_error < 0.5) {
            return Err(ck.bad(
                "calibration.baseline_error",
                self.calibration.baseline_error.to_string(),
                "must lie in (−0.5, 0.5)",
            ));
        }
        let e = &self.calibration;
        if e.principal_point_error_px.iter().any(|v| !(v.abs() < 1000.0)) {
            return Err(ck.bad(
                "calibration.principal_point_error_px",
                format!("{:?}", e.principal_point_error_px),
                "must be finite and within ±1000 px",
            ));
        }
        if e.mount_translation_mm.iter().any(|v| !(v.abs() <= 100.0)) {
            return Err(ck.bad(
                "calibration.mount_translation_mm",
                format!("{:?}", e.mount_translation_mm),
                "each component must lie within ±100 mm",
            ));
        }
        if e.mount_rotation_deg.iter().any(|v| !(v.abs() <= 45.0)) {
            return Err(ck.bad(
                "calibration.mount_rotation_deg",
                format!("{:?}", e.mount_rotation_deg),
                "each angle must lie within ±45°",
            ));
        }
        Ok(())
    }

    /// `[[scene.lights]]`, `scene.ambient`, `[scene.materials]`, `scene.shadow_map_px`.
    fn validate_lights(&self, ck: &Check) -> Result<(), ScenarioError> {
        use crate::render::light::{MAX_LIGHTS, MAX_SHADOWED};
        use crate::scenario::LightKindName;
        let sc = &self.scene;
        if let Some(name) = &sc.lighting {
            if crate::scenario::lighting(name).is_none() {
                let names: Vec<&str> = crate::scenario::LIGHTING.iter().map(|l| l.0).collect();
                return Err(ck.bad(
                    "scene.lighting",
                    format!("{name:?}"),
                    &format!("is not a built-in lighting: use one of {}", names.join(", ")),
                ));
            }
            if !sc.lights.is_empty() {
                return Err(ck.bad(
                    "scene.lighting",
                    format!("{name:?}"),
                    "and [[scene.lights]] both give the lights: keep one",
                ));
            }
        }
        if sc.lights.len() > MAX_LIGHTS {
            return Err(ck.bad(
                "scene.lights",
                format!("{} lights", sc.lights.len()),
                &format!("at most {MAX_LIGHTS} lights: merge some"),
            ));
        }
        let shadowed = sc.lights.iter().filter(|l| l.shadows).count();
        if shadowed > MAX_SHADOWED {
            return Err(ck.bad(
                "scene.lights",
                format!("{shadowed} with shadows = true"),
                &format!("at most {MAX_SHADOWED} lights cast shadows: set shadows = false on the others"),
            ));
        }
        let finite3 = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        for (i, l) in sc.lights.iter().enumerate() {
            let key = |k: &str| format!("scene.lights[{i}].{k}");
            let need = |name: &str, v: &Option<[f64; 3]>, what: &str| match v {
                Some(v) if finite3(v) && (name != "direction" || v.iter().any(|x| *x != 0.0)) => Ok(()),
                Some(v) => Err(ck.bad(&key(name), format!("{v:?}"), &format!("must be {what}"))),
                None => {
                    Err(ck.bad(&key(name), "missing".into(), &format!("a {:?} light needs its {name}: {what}", l.kind)))
                }
            };
            match l.kind {
                LightKindName::Directional => {
                    need("direction", &l.direction, "the direction toward the light, [x, y, z] (world, not zero)")?
                }
                LightKindName::Point => need("position", &l.position, "where the light is, [x, y, z] (world, m)")?,
                LightKindName::Spot => {
                    need("position", &l.position, "where the light is, [x, y, z] (world, m)")?;
                    need("direction", &l.direction, "the spot's axis, away from the light, [x, y, z] (not zero)")?;
                    if !(l.cone_deg > 0.0 && l.cone_deg < 90.0) {
                        return Err(ck.bad(
                            &key("cone_deg"),
                            l.cone_deg.to_string(),
                            "must lie in (0, 90): the cone's outer half-angle, degrees",
                        ));
                    }
                    if let Some(inner) = l.inner_deg {
                        if !(inner >= 0.0 && inner < l.cone_deg) {
                            return Err(ck.bad(
                                &key("inner_deg"),
                                inner.to_string(),
                                "must lie in [0, cone_deg): where the spot's light starts to fall off",
                            ));
                        }
                    }
                }
            }
            if !(finite3(&l.color) && l.color.iter().all(|c| *c >= 0.0)) {
                return Err(ck.bad(&key("color"), format!("{:?}", l.color), "must be linear RGB, each at least 0"));
            }
            if !(l.intensity.is_finite() && l.intensity >= 0.0) {
                return Err(ck.bad(&key("intensity"), l.intensity.to_string(), "must be at least 0"));
            }
        }
        if let Some(a) = sc.ambient {
            if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
                return Err(ck.bad("scene.ambient", a.to_string(), "must lie in [0, 1]: a fraction of white light"));
            }
        }
        if let Some(px) = sc.shadow_map_px {
            if !(256..=8192).contains(&px) {
                return Err(ck.bad("scene.shadow_map_px", px.to_string(), "must lie in [256, 8192] texels"));
            }
        }
        if let (Some(image), Some(t)) = (&sc.table_image, sc.table_texture) {
            if t != crate::render::TableTexture::Checker {
                return Err(ck.bad(
                    "scene.table_image",
                    format!("{image:?}"),
                    "and scene.table_texture both dress the table: keep one",
                ));
            }
        }
        if let Some(t) = sc.texture_scale_m {
            if !(t.is_finite() && (0.001..=1.0).contains(&t)) {
                return Err(ck.bad("scene.texture_scale_m", t.to_string(), "must lie in [0.001, 1] m"));
            }
        }
        if let Some(c) = &sc.clutter {
            if c.count > 200 {
                return Err(ck.bad("scene.clutter.count", c.count.to_string(), "at most 200 distractors"));
            }
            if !(c.radius_m.is_finite() && c.radius_m > 0.05 && c.radius_m <= 1.0) {
                return Err(ck.bad("scene.clutter.radius_m", c.radius_m.to_string(), "must lie in (0.05, 1] m"));
            }
            let [lo, hi] = c.size_m;
            if !(lo.is_finite() && hi.is_finite() && lo > 0.002 && lo <= hi && hi <= 0.3) {
                return Err(ck.bad(
                    "scene.clutter.size_m",
                    format!("{:?}", c.size_m),
                    "must be [smallest, largest] with 0.002 < smallest ≤ largest ≤ 0.3 m",
                ));
            }
            if !(c.motion_m.is_finite() && (0.0..=0.5).contains(&c.motion_m)) {
                return Err(ck.bad("scene.clutter.motion_m", c.motion_m.to_string(), "must lie in [0, 0.5] m"));
            }
            if !(c.clearance_m.is_finite() && (0.0..=0.2).contains(&c.clearance_m)) {
                return Err(ck.bad("scene.clutter.clearance_m", c.clearance_m.to_string(), "must lie in [0, 0.2] m"));
            }
        }
        let m = &sc.materials;
        for (name, f) in [("table", m.table), ("cube", m.cube), ("arm", m.arm)] {
            if !(f.specular.is_finite() && f.specular >= 0.0) {
                return Err(ck.bad(
                    &format!("scene.materials.{name}.specular"),
                    f.specular.to_string(),
                    "must be at least 0",
                ));
            }
            if !(f.shininess.is_finite() && f.shininess >= 1.0) {
                return Err(ck.bad(
                    &format!("scene.materials.{name}.shininess"),
                    f.shininess.to_string(),
                    "must be at least 1 (the Blinn–Phong exponent)",
                ));
            }
        }
        Ok(())
    }

    /// `[cube]`.
    fn validate_cube(&self, ck: &Check) -> Result<(), ScenarioError> {
        ck.positive("cube.size_m", self.cube.size_m)?;
        self.cube.motion.validate().map_err(|e| ck.setting(e))?;
        if let Some(t) = &self.cube.tag {
            let Some(family) = crate::vision::tags::family(&t.family) else {
                return Err(ck.bad(
                    "cube.tag.family",
                    format!("{:?}", t.family),
                    "is not a tag family this build knows: use \"36h11\" (AprilTag 36h11)",
                ));
            };
            if family.code(t.id).is_none() {
                return Err(ck.bad(
                    "cube.tag.id",
                    t.id.to_string(),
                    &format!("is not an id of the {} family: use 0 to {}", family.name, family.codes.len() - 1),
                ));
            }
            if !(t.size_fraction >= 0.3 && t.size_fraction <= 0.9) {
                return Err(ck.bad(
                    "cube.tag.size_fraction",
                    t.size_fraction.to_string(),
                    "must lie in [0.3, 0.9]: the tag's black square as a fraction of the face, leaving \
                     a white border around it for the detector to find the face by",
                ));
            }
            if self.fixture.is_some() {
                return Err(ck.bad(
                    "cube.tag",
                    format!("id {}", t.id),
                    "cannot be combined with a [fixture] yet (its seat is found by its mark): leave one out",
                ));
            }
        }
        Ok(())
    }

    /// `[task]`.
    fn validate_task(&self, ck: &Check) -> Result<(), ScenarioError> {
        ck.positive("task.standoff_m", self.task.standoff_m)?;
        ck.positive("task.approach_speed", self.task.approach_speed)?;
        ck.positive("task.converged_px", self.task.converged_px)?;
        ck.positive("task.cartesian_gain", self.task.cartesian_gain)?;
        ck.positive("task.closing_accel", self.task.closing_accel)?;
        ck.positive("task.arrival_tolerance_mm", self.task.arrival_tolerance_mm)?;
        ck.positive("task.arrival_tolerance_deg", self.task.arrival_tolerance_deg)?;
        ck.positive("task.lift_m", self.task.lift_m)?;
        for (key, v) in [
            ("task.settle_s", self.task.settle_s),
            ("task.track_s", self.task.track_s),
            ("task.closing_timeout_s", self.task.closing_timeout_s),
            ("task.lift_hold_s", self.task.lift_hold_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ck.bad(key, v.to_string(), "must be a number of seconds ≥ 0"));
            }
        }
        Ok(())
    }

    /// `[vision]`, with the calibration's epipolar allowance on the matching.
    fn validate_vision(&self, ck: &Check) -> Result<(), ScenarioError> {
        if !(self.vision.ideal_noise_px >= 0.0 && self.vision.ideal_noise_px.is_finite()) {
            return Err(ck.bad("vision.ideal_noise_px", self.vision.ideal_noise_px.to_string(), "must be ≥ 0"));
        }
        ck.positive("vision.row_tolerance_px", self.vision.row_tolerance_px)?;
        // The calibration's epipolar error is the matching's allowance on top of its row tolerance.
        if let Some(v) = self.calibration.epipolar_error_px {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(ck.bad("calibration.epipolar_error_px", v.to_string(), "must be a row gap of 0 to 100 px"));
            }
        }
        self.vision.detector.validate().map_err(|e| ck.setting(e.within("vision.detector")))?;
        Ok(())
    }

    /// `[robot]`.
    fn validate_robot(&self, ck: &Check) -> Result<(), ScenarioError> {
        ck.positive("robot.acceleration_limit", self.robot.acceleration_limit)?;
        if self.robot.urdf.starts_with("builtin") && !crate::robot::urdf::BUILT_IN.contains(&self.robot.urdf.as_str()) {
            return Err(ck.bad(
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
            return Err(ck.bad(
                "robot.acceleration_limit",
                self.robot.acceleration_limit.to_string(),
                &format!(
                    "the PRBT's joints accelerate at most {} rad/s²: a lower limit is allowed, a higher one is not",
                    crate::robot::PRBT_ACCELERATION_LIMIT
                ),
            ));
        }
        self.robot.joints.validate().map_err(|e| ck.setting(e.within("robot.joints")))?;
        if !(self.robot.camera_tilt_deg.abs() <= 30.0) {
            return Err(ck.bad(
                "robot.camera_tilt_deg",
                self.robot.camera_tilt_deg.to_string(),
                "must lie within ±30°",
            ));
        }
        if let Some(t) = self.robot.tcp_offset_m {
            if self.robot.platform == Platform::Arm {
                return Err(ck.bad(
                    "robot.tcp_offset_m",
                    format!("{t:?}"),
                    "is for a free rig: an arm's tool centre point is its robot description's `tcp` link",
                ));
            }
            if !t.iter().all(|x| x.is_finite() && x.abs() <= 1.0) {
                return Err(ck.bad("robot.tcp_offset_m", format!("{t:?}"), "must be three finite lengths within ±1 m"));
            }
        }
        Ok(())
    }

    /// `[fixture]` against the task.
    fn validate_fixture(&self, ck: &Check) -> Result<(), ScenarioError> {
        match (&self.fixture, self.task.kind) {
            (None, TaskKind::Assemble) => {
                return Err(ck.bad("task.kind", "\"assemble\"".into(), "an assembly needs a [fixture] section"))
            }
            (Some(_), TaskKind::Assemble) if self.robot.platform == Platform::Free => {
                return Err(ck.bad(
                    "robot.platform",
                    "\"free\"".into(),
                    "an assembly needs the arm (a free-flying rig has no gripper)",
                ))
            }
            (Some(f), _) => {
                ck.positive("fixture.size_m", f.size_m)?;
                ck.positive("fixture.standoff_m", f.standoff_m)?;
                ck.positive("fixture.insert_speed", f.insert_speed)?;
                ck.positive("fixture.tolerance_mm", f.tolerance_mm)?;
                ck.positive("fixture.tolerance_deg", f.tolerance_deg)?;
                ck.positive("fixture.transfer_tolerance_mm", f.transfer_tolerance_mm)?;
                ck.positive("fixture.transfer_tolerance_deg", f.transfer_tolerance_deg)?;
                ck.positive("fixture.transfer_timeout_s", f.transfer_timeout_s)?;
                f.motion
                    .validate()
                    .map_err(|e| ck.setting(InvalidSetting { key: e.key.replace("cube.", "fixture."), ..e }))?;
                let d = (Vector3::new(f.position[0], f.position[1], 0.0)
                    - Vector3::new(self.cube.position[0], self.cube.position[1], 0.0))
                .norm();
                if d < (f.size_m + self.cube.size_m) {
                    return Err(ck.bad(
                        "fixture.position",
                        format!("{:?}", f.position),
                        "the fixture overlaps the cube: move it at least a cube and a fixture apart",
                    ));
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// `[faults]`.
    fn validate_faults(&self, ck: &Check) -> Result<(), ScenarioError> {
        for o in &self.faults.occluders {
            if o.corner > 3 || !(o.duration_s >= 0.0) || !(o.size_m > 0.0) {
                return Err(ck.bad("faults.occluders", format!("{o:?}"), "corner must be 0–3, duration ≥ 0, size > 0"));
            }
        }
        for d in &self.faults.dropped_frames {
            if !(d[1] >= 0.0 && d[1].fract() == 0.0) {
                return Err(ck.bad(
                    "faults.dropped_frames",
                    format!("{d:?}"),
                    "each entry is [start time s, whole number of frames]",
                ));
            }
        }
        Ok(())
    }

    /// `[controller]` and `[tracker]`.
    fn validate_control(&self, ck: &Check) -> Result<(), ScenarioError> {
        self.controller.validate().map_err(|e| ck.setting(e))?;
        self.tracker.validate().map_err(|e| ck.setting(e))?;
        Ok(())
    }
}
