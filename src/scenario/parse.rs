//! Reading a scenario: a built-in or a file, `KEY=VALUE` overrides, the files it names relative
//! to its folder, and errors that name the line of the key they are about.

use std::path::Path;

use super::{Scenario, ScenarioError, BUILT_IN};
use crate::setting::InvalidSetting;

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

/// Puts the keys of `camera.preset` under `[camera]` where the scenario does not set them
/// (tables merged key by key). Whether there was a preset with keys.
fn apply_preset(table: &mut toml::Table, source_name: &str) -> Result<bool, ScenarioError> {
    let Some(camera) = table.get_mut("camera").and_then(|c| c.as_table_mut()) else { return Ok(false) };
    let Some(name) = camera.get("preset") else { return Ok(false) };
    let preset: super::CameraPreset = name.clone().try_into().map_err(|_| ScenarioError::Invalid {
        source_name: source_name.to_string(),
        key: "camera.preset".into(),
        value: name.to_string(),
        message: "must be \"ideal\" (the default), \"machine-vision\" or \"rolling-cmos\"".into(),
    })?;
    let Some(text) = preset.keys() else { return Ok(false) };
    let keys: toml::Table = toml::from_str(text)
        .map_err(|e| ScenarioError::Parse { source_name: format!("camera.preset {name}"), message: e.to_string() })?;
    fn under(into: &mut toml::Table, from: toml::Table) {
        for (k, v) in from {
            match (into.get_mut(&k), v) {
                (Some(toml::Value::Table(mine)), toml::Value::Table(theirs)) => under(mine, theirs),
                (Some(_), _) => {}
                (None, v) => {
                    into.insert(k, v);
                }
            }
        }
    }
    under(camera, keys);
    Ok(true)
}

/// Sets `key` (dotted path) in a TOML table to `value` (parsed as TOML, else taken as a string).
pub fn set_key(root: &mut toml::Table, key: &str, value: &str) -> Result<(), ScenarioError> {
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}")).map(|mut t| t.remove("v"));
    let parsed: toml::Value = match parsed {
        Ok(Some(v)) => v,
        // A value written as a TOML string, list or table that does not parse is an error, never
        // its own text kept as a string, quotes and all.
        Err(e) if value.trim_start().starts_with(['"', '\'', '[', '{']) => {
            return Err(ScenarioError::NotToml {
                key: key.to_string(),
                value: value.to_string(),
                message: e.message().to_string(),
            });
        }
        // A bare word (`controller.kind=stereo`) is a string.
        _ => toml::Value::String(value.to_string()),
    };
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
        let mut scenario = Self::parse_in(&text, &source_name, overrides, folder.as_deref())?;
        if !BUILT_IN.iter().any(|(n, _)| *n == name_or_path) {
            scenario.inputs.insert(0, Path::new(name_or_path).to_path_buf());
        }
        Ok(scenario)
    }

    /// The text of a built-in scenario or a scenario file, and the name errors call it by.
    pub fn text(name_or_path: &str) -> Result<(String, String), ScenarioError> {
        let (text, source_name) = match BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, t)) => (t.to_string(), format!("built-in '{n}'")),
            None => {
                let path = Path::new(name_or_path);
                // A link counts as there (a loop of links is an error of its own, not "no such file").
                if std::fs::symlink_metadata(path).is_err() {
                    return Err(ScenarioError::Unknown {
                        name: name_or_path.to_string(),
                        available: BUILT_IN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
                    });
                }
                let text = crate::files::read_text(path, "a scenario file", 1 << 20)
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
        let mut table = table.clone();
        apply_preset(&mut table, source_name)?;
        let merged = toml::to_string(&table).map_err(|e| parse_err(e.to_string()))?;
        let scenario: Scenario = toml::from_str(&merged).map_err(|e| parse_err(e.to_string()))?;
        scenario.check_as_written(&table, source_name)?;
        let mut scenario = scenario;
        scenario.read_calibration_files(None, source_name)?;
        scenario.place_robot_files(None);
        scenario.validate(source_name)?;
        Ok(scenario)
    }

    /// `robot.urdf` and `robot.package_paths` relative to `folder` (the scenario file's; the
    /// working directory for built-ins and overrides).
    fn place_robot_files(&mut self, folder: Option<&Path>) {
        self.place_robot_paths(folder);
        if !self.robot.urdf.starts_with("builtin") {
            self.inputs.push(self.robot.urdf.clone().into());
        }
        if let Some(image) = &self.scene.table_image {
            self.inputs.push(image.into());
        }
    }

    fn place_robot_paths(&mut self, folder: Option<&Path>) {
        let Some(folder) = folder.filter(|f| !f.as_os_str().is_empty()) else { return };
        let place = |p: &str| match Path::new(p).is_relative() {
            true => folder.join(p).display().to_string(),
            false => p.to_string(),
        };
        if !self.robot.urdf.starts_with("builtin") {
            self.robot.urdf = place(&self.robot.urdf);
        }
        self.robot.package_paths = self.robot.package_paths.iter().map(|p| place(p)).collect();
        self.scene.table_image = self.scene.table_image.as_deref().map(place);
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
            let c = crate::camera::calib::load(&path).map_err(|e| bad(key, file, e.to_string()))?;
            Ok::<_, ScenarioError>((c, path))
        };
        if let Some(file) = self.camera.calibration_file.clone() {
            let (c, path) = read("camera.calibration_file", &file)?;
            self.inputs.push(path);
            let cam = &mut self.camera;
            (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.distortion) =
                (c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.distortion);
        }
        if let Some(file) = self.calibration.camera_file.clone() {
            let (c, path) = read("calibration.camera_file", &file)?;
            self.inputs.push(path);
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
        check_value(&toml::Value::Table(table.clone()), Some(&read), "").map_err(|e| ScenarioError::Invalid {
            source_name: source_name.to_string(),
            key: e.key,
            value: e.value,
            message: e.message,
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
                    format!("{source_name}{}", super::OVERRIDE_SOURCE)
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
        let preset = apply_preset(&mut table, source_name)?;
        // Re-serialize so that errors point at lines of the (overridden) document.
        let merged = toml::to_string(&table).map_err(|e| parse_err(e.to_string()))?;
        let scenario: Scenario = if overrides.is_empty() && !preset {
            toml::from_str(text).map_err(|e| parse_err(e.to_string()))?
        } else {
            match toml::from_str(&merged) {
                Ok(s) => s,
                Err(e) => {
                    return Err(blame_override(text, overrides, source_name)
                        .unwrap_or_else(|| parse_err(format!("{}: {e}", super::AFTER_OVERRIDES))))
                }
            }
        };
        scenario.check_as_written(&table, source_name)?;
        let mut scenario = scenario;
        scenario.read_calibration_files(folder, source_name)?;
        scenario.place_robot_files(folder);
        scenario.validate(source_name)?;
        Ok(scenario)
    }
}

/// The override that makes the scenario unreadable (an unknown key, a value of the wrong type),
/// as an error about that override in its own words, not about a line of the merged document the
/// user never saw: the first of `overrides` whose prefix does not parse (or the file itself, at
/// its own line, when it does not parse without them).
fn blame_override(text: &str, overrides: &[String], source_name: &str) -> Option<ScenarioError> {
    let mut table: toml::Table = toml::from_str(text).ok()?;
    // The file itself first: its own unknown key is reported at its own line.
    let mut t = table.clone();
    apply_preset(&mut t, source_name).ok()?;
    if toml::from_str::<Scenario>(&toml::to_string(&t).ok()?).is_err() {
        let e = toml::from_str::<Scenario>(text).err()?;
        return Some(ScenarioError::Parse { source_name: source_name.to_string(), message: e.to_string() });
    }
    for o in overrides {
        let (k, v) = o.split_once('=')?;
        set_key(&mut table, k.trim(), v.trim()).ok()?;
        let mut t = table.clone();
        apply_preset(&mut t, source_name).ok()?;
        let merged = toml::to_string(&t).ok()?;
        if let Err(e) = toml::from_str::<Scenario>(&merged) {
            return Some(ScenarioError::Invalid {
                source_name: source_name.to_string(),
                key: k.trim().to_string(),
                value: v.trim().to_string(),
                message: e.message().to_string(),
            });
        }
    }
    None
}

/// The line (from 1) of `text` that sets `key` (`a.b`, `a.b[2]`, `a[1].c`), when it is there.
fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::Document::parse(text).ok()?;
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

/// Walks a scenario document as written beside the scenario as read (`read`, None where the
/// reading has no counterpart): the problem of a number that is not finite or a list of a length
/// the key does not take.
fn check_value(written: &toml::Value, read: Option<&toml::Value>, path: &str) -> Result<(), InvalidSetting> {
    let key = |k: &str| if path.is_empty() { k.to_string() } else { format!("{path}.{k}") };
    match written {
        toml::Value::Float(x) if !x.is_finite() => Err(InvalidSetting::new(path, x, "must be a finite number")),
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
                    return Err(InvalidSetting::new(
                        path,
                        written,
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
