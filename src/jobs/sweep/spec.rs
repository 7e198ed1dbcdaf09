//! What a sweep is: one base scenario, grids and random distributions over its parameters, and
//! N trials per cell of the grid. Everything here is pure: a sweep file in, trial plans out.
//!
//! Trials and seeds: cells are the cartesian product of the grid axes (axes in alphabetical
//! order, the last one fastest); trial `id = cell · trials + repeat`. Repeat k of *every* cell runs
//! with the same seed and the same random draws (common random numbers), so cells, controllers
//! included, are compared on the same noise and the same perturbed starts. Each parameter draws
//! from its own stream, seeded from (sweep seed, repeat, parameter name): adding a parameter
//! does not change the draws of the others.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::render::RenderError;
use crate::scenario::{self, Scenario, ScenarioError};

/// The built-in sweeps, by name (assets/sweeps, built into the binary).
pub const BUILT_IN: &[(&str, &str)] = &[
    ("noise", include_str!("../../../assets/sweeps/noise.toml")),
    ("calibration", include_str!("../../../assets/sweeps/calibration.toml")),
    ("phase", include_str!("../../../assets/sweeps/phase.toml")),
    ("poses", include_str!("../../../assets/sweeps/poses.toml")),
    ("robots", include_str!("../../../assets/sweeps/robots.toml")),
    ("exposure", include_str!("../../../assets/sweeps/exposure.toml")),
    ("sensor", include_str!("../../../assets/sweeps/sensor.toml")),
    ("scene", include_str!("../../../assets/sweeps/scene.toml")),
];

/// The most trials one sweep may plan.
pub const MAX_TRIALS: usize = 10_000_000;

/// Errors in a sweep file, or of a sweep's run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    #[error("no built-in sweep '{name}' and no such file; built-ins: {available}")]
    Unknown { name: String, available: String },
    /// `key` is the sweep file's key the problem is about, where it is about one.
    #[error("sweep {source_name}: {message}")]
    Invalid { source_name: String, key: Option<String>, message: String },
    #[error("sweep {source_name}: base scenario: {source}")]
    Scenario { source_name: String, source: ScenarioError },
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    /// A file of the sweep's folder could not be written or created.
    #[error("{path}: {what}: {}", crate::io_message(source))]
    Write { path: PathBuf, what: &'static str, source: std::io::Error },
    #[error("the renderer: {0}")]
    Render(#[from] RenderError),
    /// The output folder holds another sweep's results (a folder resumes only its own sweep).
    #[error(
        "{dir} holds another sweep (its sweep.toml or base-scenario.toml differs from this one): choose another \
         output folder, or force this sweep to replace it"
    )]
    OtherSweep { dir: PathBuf },
    /// Shards that do not hold every trial of their sweep.
    #[error("{message}")]
    Incomplete { message: String },
    /// The caller asked the sweep to stop (Ctrl-C in Python).
    #[error("stopped before its end, as asked (an interrupt)")]
    Stopped,
    /// The output folder is locked by another run, or cannot be claimed.
    #[error(transparent)]
    Folder(#[from] crate::jobs::staging::StagingError),
}

/// The file, as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    name: String,
    #[serde(default)]
    description: String,
    /// The base scenario: a built-in name or a path (relative to the sweep file's folder).
    scenario: String,
    /// `KEY=VALUE` settings applied to the base scenario before any swept value.
    #[serde(default)]
    set: Vec<String>,
    #[serde(default = "one")]
    seed: u64,
    /// Trials per cell.
    trials: usize,
    #[serde(default)]
    grid: toml::Table,
    #[serde(default)]
    random: toml::Table,
}

fn one() -> u64 {
    1
}

/// A value of a swept parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    Number(f64),
    Vector(Vec<f64>),
    Text(String),
    Flag(bool),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Number(v) => write!(f, "{v}"),
            Value::Vector(v) => {
                write!(f, "[")?;
                for (i, x) in v.iter().enumerate() {
                    write!(f, "{}{x}", if i > 0 { " " } else { "" })?;
                }
                write!(f, "]")
            }
            Value::Text(s) => write!(f, "{s}"),
            Value::Flag(b) => write!(f, "{b}"),
        }
    }
}

impl Value {
    /// The value as a number on a plot's axis: the number itself, a vector's length.
    pub fn magnitude(&self) -> Option<f64> {
        match self {
            Value::Number(v) => Some(*v),
            Value::Vector(v) => Some(v.iter().map(|x| x * x).sum::<f64>().sqrt()),
            _ => None,
        }
    }
}

/// What kind of value a parameter takes, read off the resolved base scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Scalar { integer: bool },
    Vector(usize),
    Text,
    Flag,
}

/// A distribution to draw a parameter from, once per repeat.
#[derive(Debug, Clone, PartialEq)]
pub enum Draw {
    Uniform(f64, f64),
    Normal { mean: f64, sd: f64 },
    LogUniform(f64, f64),
    Choice(Vec<Value>),
}

/// Where a parameter's values come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Grid(Vec<Value>),
    Random(Draw),
    /// A draw added to the base scenario's value (`add_uniform`, `add_normal`): a perturbation.
    Perturb {
        draw: Draw,
        base: Value,
    },
}

/// One swept parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// A dotted scenario key (as `--set` takes), or `controller` ("stereo+rls"), or
    /// `target_speed` (m/s: the base cube's motion scaled in space to this peak speed).
    pub key: String,
    pub shape: Shape,
    pub source: Source,
}

impl Param {
    /// Its columns in trials.csv: one, or one per component of a vector.
    pub fn columns(&self) -> Vec<String> {
        match self.shape {
            Shape::Vector(n) => (0..n).map(|i| format!("{}[{i}]", self.key)).collect(),
            _ => vec![self.key.clone()],
        }
    }
}

/// The parameter that picks the controller and its predictor, as "kind+predictor".
pub const CONTROLLER: &str = "controller";
/// The parameter that sets the peak speed of the cube's motion.
pub const TARGET_SPEED: &str = "target_speed";

/// A trial, planned: which cell, which repeat, its seed and its parameter values.
#[derive(Debug)]
pub struct TrialPlan {
    pub id: usize,
    pub cell: usize,
    pub repeat: usize,
    pub seed: u64,
    /// Concrete values, one per parameter of the sweep (vectors resolved to components).
    pub values: Vec<Value>,
    /// The scenario the trial runs, or why these values make no valid scenario.
    pub scenario: Result<Scenario, ScenarioError>,
}

/// A parsed, checked sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub trials_per_cell: usize,
    /// Grid parameters first, then random ones; alphabetical within each.
    pub params: Vec<Param>,
    /// Grid values per cell, one per grid parameter.
    pub cells: Vec<Vec<Value>>,
    base: toml::Table,
    base_source: String,
    base_scenario: Scenario,
    /// The base scenario with every default filled in (where a list's component starts from).
    resolved: toml::Value,
    /// The sweep file's text and the resolved base scenario: what makes two runs the same sweep.
    pub text: String,
    pub base_resolved: String,
    /// The files the sweep reads (the base scenario's file, and what it and every cell name).
    inputs: Vec<PathBuf>,
}

/// SplitMix64: a seed from a seed (well mixed, portable).
pub fn mix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a of a name: a portable hash for seeding a parameter's stream.
fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

fn lookup<'a>(root: &'a toml::Value, key: &str) -> Option<&'a toml::Value> {
    key.split('.').try_fold(root, |v, part| v.as_table()?.get(part))
}

/// A key naming one component of a list, `task.start_rotation_deg[2]`: the list's key and the
/// index.
fn component(key: &str) -> Option<(&str, usize)> {
    let (list, rest) = key.strip_suffix(']')?.rsplit_once('[')?;
    Some((list, rest.trim().parse().ok()?))
}

/// What is wrong with one key of a sweep file: the message names the key, and the key finds
/// the line that sets it.
#[derive(Debug)]
struct Problem {
    key: String,
    message: String,
}

impl Problem {
    fn new(key: &str, message: String) -> Problem {
        Problem { key: key.to_string(), message }
    }
}

/// A key's value in a scenario's table: a component of a list for `key[i]`.
fn lookup_value(root: &toml::Value, key: &str) -> Option<toml::Value> {
    match component(key) {
        Some((list, i)) => lookup(root, list)?.as_array()?.get(i).cloned(),
        None => lookup(root, key).cloned(),
    }
}

fn shape_of(resolved: &toml::Value, key: &str) -> Result<Shape, Problem> {
    match key {
        CONTROLLER => return Ok(Shape::Text),
        TARGET_SPEED => return Ok(Shape::Scalar { integer: false }),
        _ => {}
    }
    let v = lookup_value(resolved, key).ok_or_else(|| Problem::new(key, match component(key) {
        Some((list, i)) => {
            format!("'{key}': the base scenario's {list} is not a list with a component {i} (components count from 0)")
        }
        None => format!(
            "'{key}' is not a key of the base scenario (a dotted key of a scenario, e.g. camera.noise_sigma, \
             one component of a list, e.g. task.start_rotation_deg[2], or '{CONTROLLER}' or '{TARGET_SPEED}')"
        ),
    }))?;
    if component(key).is_some() && !(v.is_float() || v.is_integer()) {
        return Err(Problem::new(
            key,
            format!("'{key}' is {v}, not a number: a component swept alone must be a number"),
        ));
    }
    Ok(match &v {
        toml::Value::Integer(_) => Shape::Scalar { integer: true },
        toml::Value::Float(_) => Shape::Scalar { integer: false },
        toml::Value::String(_) => Shape::Text,
        toml::Value::Boolean(_) => Shape::Flag,
        toml::Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_float() || x.is_integer()) => {
            Shape::Vector(a.len())
        }
        _ => {
            return Err(Problem::new(
                key,
                format!("'{key}' is a table or a list that cannot be swept; sweep one of its numbers"),
            ))
        }
    })
}

fn number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// A grid (or choice) value of a parameter of this shape.
fn value_of(key: &str, shape: Shape, v: &toml::Value) -> Result<Value, Problem> {
    let bad = |what: &str| Problem::new(key, format!("{key}: {v} is not {what}"));
    match shape {
        Shape::Scalar { integer } => {
            let x = number(v).filter(|x| x.is_finite()).ok_or_else(|| bad("a number"))?;
            if integer && x.fract() != 0.0 {
                return Err(bad("a whole number"));
            }
            Ok(Value::Number(x))
        }
        Shape::Vector(n) => match v {
            toml::Value::Array(a) => {
                let xs: Option<Vec<f64>> = a.iter().map(number).collect();
                match xs {
                    Some(xs) if xs.len() == n && xs.iter().all(|x| x.is_finite()) => Ok(Value::Vector(xs)),
                    _ => Err(bad(&format!("a list of {n} numbers (or one number: a length in a random direction)"))),
                }
            }
            // A length, in a direction drawn per repeat.
            _ => number(v).filter(|x| x.is_finite()).map(Value::Number).ok_or_else(|| bad("a number or a list")),
        },
        Shape::Text => v.as_str().map(|s| Value::Text(s.to_string())).ok_or_else(|| bad("a string")),
        Shape::Flag => v.as_bool().map(Value::Flag).ok_or_else(|| bad("true or false")),
    }
}

/// A distribution, and whether it is added to the base value.
fn draw_of(key: &str, shape: Shape, v: &toml::Value) -> Result<(Draw, bool), Problem> {
    let usage = || {
        Problem::new(
            key,
            format!(
                "{key}: write a distribution as {{ uniform = [low, high] }}, {{ normal = [mean, sd] }}, \
         {{ log_uniform = [low, high] }}, {{ choice = [a, b, …] }}, or a perturbation of the base \
         scenario's value as {{ add_uniform = [low, high] }} or {{ add_normal = [mean, sd] }}"
            ),
        )
    };
    let t = v.as_table().filter(|t| t.len() == 1).ok_or_else(usage)?;
    #[expect(clippy::expect_used, reason = "the table was checked to hold exactly one entry")]
    let (kind, args) = t.iter().next().expect("one entry");
    let (kind, relative) = match kind.strip_prefix("add_") {
        Some(k @ ("uniform" | "normal")) => (k, true),
        Some(_) => return Err(usage()),
        None => (kind.as_str(), false),
    };
    let bad = |message: String| Problem::new(key, message);
    let pair = || -> Result<(f64, f64), Problem> {
        match args.as_array().map(|a| a.iter().map(number).collect::<Option<Vec<f64>>>()) {
            Some(Some(a)) if a.len() == 2 && a.iter().all(|x| x.is_finite()) => Ok((a[0], a[1])),
            _ => Err(bad(format!("{key}: {kind} takes two numbers, e.g. {kind} = [0, 1]"))),
        }
    };
    let numeric = matches!(shape, Shape::Scalar { .. } | Shape::Vector(_));
    let draw = match kind {
        "uniform" | "normal" | "log_uniform" if !numeric => {
            return Err(bad(format!("{key} is not a number: draw it with {{ choice = [...] }}")))
        }
        "uniform" => {
            let (a, b) = pair()?;
            if !(b >= a) {
                return Err(bad(format!("{key}: uniform = [{a}, {b}] needs low ≤ high")));
            }
            Draw::Uniform(a, b)
        }
        "normal" => {
            let (mean, sd) = pair()?;
            if !(sd >= 0.0) {
                return Err(bad(format!("{key}: normal = [{mean}, {sd}] needs sd ≥ 0")));
            }
            Draw::Normal { mean, sd }
        }
        "log_uniform" => {
            let (a, b) = pair()?;
            if !(a > 0.0 && b >= a) {
                return Err(bad(format!("{key}: log_uniform = [{a}, {b}] needs 0 < low ≤ high")));
            }
            Draw::LogUniform(a, b)
        }
        "choice" => {
            let a =
                args.as_array().filter(|a| !a.is_empty()).ok_or_else(|| bad(format!("{key}: choice takes a list")))?;
            Draw::Choice(a.iter().map(|x| value_of(key, shape, x)).collect::<Result<_, _>>()?)
        }
        _ => return Err(usage()),
    };
    if !reach(&draw).is_finite() {
        return Err(bad(format!("{key}: {} {OVERFLOWS}", describe(&draw))));
    }
    Ok((draw, relative))
}

fn to_toml(value: &Value, shape: Shape) -> toml::Value {
    match (value, shape) {
        (Value::Number(x), Shape::Scalar { integer: true }) => toml::Value::Integer(*x as i64),
        (Value::Number(x), _) => toml::Value::Float(*x),
        (Value::Vector(v), _) => toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect()),
        (Value::Text(s), _) => toml::Value::String(s.clone()),
        (Value::Flag(b), _) => toml::Value::Boolean(*b),
    }
}

/// A direction drawn uniformly on the unit sphere of dimension n.
fn direction(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    if n == 0 {
        return Vec::new();
    }
    loop {
        let v: Vec<f64> = (0..n).map(|_| rng.sample::<f64, _>(rand_distr::StandardNormal)).collect();
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-9 {
            return v.into_iter().map(|x| x / norm).collect();
        }
    }
}

fn sample(rng: &mut ChaCha8Rng, draw: &Draw) -> f64 {
    match *draw {
        Draw::Uniform(a, b) => a + (b - a) * rng.random::<f64>(),
        Draw::Normal { mean, sd } => mean + sd * rng.sample::<f64, _>(rand_distr::StandardNormal),
        Draw::LogUniform(a, b) => {
            let x = (a.ln() + (b.ln() - a.ln()) * rng.random::<f64>()).exp();
            // exp(ln b) may round past b = f64::MAX.
            if x.is_finite() {
                x
            } else {
                b
            }
        }
        Draw::Choice(_) => unreachable!("choices are drawn by index"),
    }
}

/// The line of a sweep file that sets `key`: a top-level key, or a parameter under `[grid]` or
/// `[random]`.
fn sweep_key_line(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let root = doc.as_item();
    let item = [root.get(key), root.get("grid").and_then(|g| g.get(key)), root.get("random").and_then(|r| r.get(key))]
        .into_iter()
        .flatten()
        .next()?;
    let start = item.span()?.start;
    Some(text.get(..start)?.matches('\n').count() + 1)
}

/// The swept parameters of a sweep file, grid ones first (in key order), then random ones.
fn parse_params(file: &SweepFile, resolved: &toml::Value, base_scenario: &Scenario) -> Result<Vec<Param>, Problem> {
    let mut params = Vec::new();
    for (key, v) in &file.grid {
        let shape = shape_of(resolved, key)?;
        let values = v
            .as_array()
            .filter(|a| !a.is_empty())
            .ok_or_else(|| Problem::new(key, format!("grid.{key}: give a non-empty list of values")))?
            .iter()
            .map(|x| value_of(key, shape, x))
            .collect::<Result<Vec<_>, _>>()?;
        params.push(Param { key: key.clone(), shape, source: Source::Grid(values) });
    }
    for (key, v) in &file.random {
        if file.grid.contains_key(key) {
            return Err(Problem::new(key, format!("{key} is both in [grid] and in [random]: pick one")));
        }
        let shape = shape_of(resolved, key)?;
        let (draw, relative) = draw_of(key, shape, v)?;
        let source = if relative {
            let base = match key.as_str() {
                TARGET_SPEED => Value::Number(base_scenario.cube.motion.peak_speed()),
                CONTROLLER => unreachable!("not numeric"),
                #[expect(clippy::expect_used, reason = "shape_of found the key in the same table just above")]
                _ => lookup_value(resolved, key).map(|v| value_of(key, shape, &v)).expect("shape_of found it")?,
            };
            let largest = match &base {
                Value::Number(x) => x.abs(),
                Value::Vector(v) => v.iter().fold(0.0f64, |m, x| m.max(x.abs())),
                _ => 0.0,
            };
            if !(largest + reach(&draw)).is_finite() {
                return Err(Problem::new(key, format!("{key}: {} {OVERFLOWS}", describe(&draw))));
            }
            Source::Perturb { draw, base }
        } else {
            Source::Random(draw)
        };
        params.push(Param { key: key.clone(), shape, source });
    }
    // Two keys for one value (`controller` and `controller.kind`, a list and one of its own
    // components): one would silently undo the other.
    let keys: Vec<&str> = params.iter().map(|p| p.key.as_str()).collect();
    for a in &keys {
        for b in &keys {
            let inside = b.strip_prefix(a).is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['));
            if inside {
                return Err(Problem::new(
                    b,
                    format!(
                        "{b} is part of {a}, which the sweep also sets: set one of them (each trial would lose one)"
                    ),
                ));
            }
        }
    }
    Ok(params)
}

/// Why a draw is refused when it could leave the floats.
const OVERFLOWS: &str = "can draw numbers past ±1.8e308, the largest a float holds (or its value plus the base's \
                         does): narrow it";

/// The largest magnitude a draw can take (a normal's: 40 standard deviations from its mean,
/// beyond any draw of the generator).
fn reach(draw: &Draw) -> f64 {
    match *draw {
        Draw::Uniform(a, b) => a.abs().max(b.abs()) + (b - a),
        Draw::Normal { mean, sd } => mean.abs() + 40.0 * sd,
        Draw::LogUniform(_, b) => b,
        Draw::Choice(_) => 0.0,
    }
}

fn describe(draw: &Draw) -> String {
    match *draw {
        Draw::Uniform(a, b) => format!("uniform = [{a}, {b}]"),
        Draw::Normal { mean, sd } => format!("normal = [{mean}, {sd}]"),
        Draw::LogUniform(a, b) => format!("log_uniform = [{a}, {b}]"),
        Draw::Choice(_) => "choice".into(),
    }
}

/// The cells of a sweep: the cartesian product of its grid axes, the last axis fastest.
fn grid_cells(params: &[Param]) -> Vec<Vec<Value>> {
    let mut cells: Vec<Vec<Value>> = vec![vec![]];
    for p in params {
        if let Source::Grid(values) = &p.source {
            cells = cells
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push(v.clone());
                        c
                    })
                })
                .collect();
        }
    }
    cells
}

impl Sweep {
    /// A built-in sweep by name, or a sweep file by path.
    pub fn load(name_or_path: &str) -> Result<Sweep, SweepError> {
        if let Some((n, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Sweep::parse(text, &format!("built-in '{n}'"), None);
        }
        let path = Path::new(name_or_path);
        if !path.is_file() {
            return Err(SweepError::Unknown {
                name: name_or_path.to_string(),
                available: BUILT_IN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            });
        }
        let text = crate::files::read_text(path, "a sweep file", 1 << 20)
            .map_err(|e| SweepError::Io { path: path.to_path_buf(), message: format!("cannot read: {e}") })?;
        Sweep::parse(&text, &path.display().to_string(), path.parent())
    }

    /// Parses a sweep; a base scenario given by path is looked up relative to `folder`.
    pub fn parse(text: &str, source_name: &str, folder: Option<&Path>) -> Result<Sweep, SweepError> {
        Sweep::parse_inner(text, source_name, folder, None)
    }

    /// Parses a sweep on a base scenario given as text (a sweep folder's stored base scenario).
    pub fn parse_on_base(text: &str, source_name: &str, base_text: &str) -> Result<Sweep, SweepError> {
        Sweep::parse_inner(text, source_name, None, Some(base_text))
    }

    /// [`Sweep::parse_unlocated`], its errors naming the line that sets the key they are about.
    fn parse_inner(
        text: &str,
        source_name: &str,
        folder: Option<&Path>,
        base_text: Option<&str>,
    ) -> Result<Sweep, SweepError> {
        Sweep::parse_unlocated(text, source_name, folder, base_text).map_err(|e| match e {
            SweepError::Invalid { source_name, key: Some(key), message } => {
                let source_name = match sweep_key_line(text, &key) {
                    Some(line) => format!("{source_name}, line {line}"),
                    None => source_name,
                };
                SweepError::Invalid { source_name, key: Some(key), message }
            }
            other => other,
        })
    }

    fn parse_unlocated(
        text: &str,
        source_name: &str,
        folder: Option<&Path>,
        base_text: Option<&str>,
    ) -> Result<Sweep, SweepError> {
        let invalid =
            |message: String| SweepError::Invalid { source_name: source_name.to_string(), key: None, message };
        let at = |key: &str, message: String| SweepError::Invalid {
            source_name: source_name.to_string(),
            key: Some(key.to_string()),
            message,
        };
        let problem = |p: Problem| at(&p.key, p.message);
        let file: SweepFile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        if file.trials == 0 {
            return Err(at("trials", "trials = 0: each cell needs at least one trial".into()));
        }
        if let Some(problem) = crate::folder_name_problem(&file.name) {
            return Err(at(
                "name",
                format!(
                    "name = {:?}: {problem}: the name names the output folder (out/sweep-<name>-NNN), so it takes \
                 letters, digits, '-', '_' and '.' only",
                    file.name
                ),
            ));
        }
        // The base scenario: a built-in, or a file next to the sweep file.
        let base_name = match folder {
            Some(f) if !scenario::BUILT_IN.iter().any(|(n, _)| *n == file.scenario) => {
                let p = f.join(&file.scenario);
                if p.exists() {
                    p.display().to_string()
                } else {
                    file.scenario.clone()
                }
            }
            _ => file.scenario.clone(),
        };
        let scenario_err = |source| SweepError::Scenario { source_name: source_name.to_string(), source };
        let base_text_given = base_text.is_some();
        let (base_text, base_source) = match base_text {
            Some(t) => (t.to_string(), format!("{source_name} (stored base scenario)")),
            None => Scenario::text(&base_name).map_err(scenario_err)?,
        };
        let mut base: toml::Table = toml::from_str(&base_text).map_err(|e| {
            scenario_err(ScenarioError::Parse { source_name: base_source.clone(), message: e.to_string() })
        })?;
        for o in &file.set {
            let (k, v) = o.split_once('=').ok_or_else(|| at("set", format!("set: '{o}' is not KEY=VALUE")))?;
            scenario::parse::set_key(&mut base, k.trim(), v.trim()).map_err(scenario_err)?;
        }
        let base_scenario = Scenario::from_table(&base, &base_source).map_err(scenario_err)?;
        let resolved = toml::Value::try_from(&base_scenario).map_err(|e| invalid(e.to_string()))?;
        let base_resolved = toml::to_string(&resolved).map_err(|e| invalid(e.to_string()))?;

        let params = parse_params(&file, &resolved, &base_scenario).map_err(problem)?;
        if params.iter().any(|p| p.key == TARGET_SPEED) && base_scenario.cube.motion.peak_speed() == 0.0 {
            return Err(invalid(format!(
                "{TARGET_SPEED} scales the cube's motion, but the base scenario's cube is static: \
                 give it a motion (cube.motion) first"
            )));
        }
        // Counted before the cells are built: a few grid lines can name more cells than memory holds.
        let n_cells = params
            .iter()
            .filter_map(|p| match &p.source {
                Source::Grid(values) => Some(values.len()),
                _ => None,
            })
            .try_fold(1usize, |n, k| n.checked_mul(k));
        let total = n_cells.and_then(|n| n.checked_mul(file.trials)).filter(|&n| n <= MAX_TRIALS);
        if total.is_none() {
            let cells = n_cells.map_or("more than 1.8e19".to_string(), |n| n.to_string());
            return Err(invalid(format!(
                "{cells} cells × {} trials is more than {MAX_TRIALS} trials: split the sweep",
                file.trials
            )));
        }
        let cells = grid_cells(&params);
        let sweep = Sweep {
            name: file.name,
            description: file.description,
            seed: file.seed,
            trials_per_cell: file.trials,
            params,
            cells,
            base,
            base_source,
            base_scenario,
            resolved,
            text: text.to_string(),
            base_resolved,
            inputs: Vec::new(),
        };
        let mut sweep = sweep;
        let base_file = Path::new(&base_name);
        if !base_text_given && base_file.is_file() {
            sweep.inputs.push(base_file.to_path_buf());
        }
        sweep.inputs.extend(sweep.base_scenario.inputs.iter().cloned());
        // Every cell's grid values must make a valid scenario (a random draw may still fall out
        // of range: such a trial is recorded as invalid, with why).
        for (cell, values) in sweep.cells.iter().enumerate() {
            let assigned: Vec<(&Param, Value)> = sweep
                .grid_params()
                .zip(values)
                .map(|(p, v)| match (p.shape, v) {
                    (Shape::Vector(n), Value::Number(len)) => {
                        (p, Value::Vector((0..n).map(|i| if i == 0 { *len } else { 0.0 }).collect()))
                    }
                    _ => (p, v.clone()),
                })
                .collect();
            match sweep.scenario_for(1, &assigned) {
                Err(e) => return Err(invalid(format!("cell {cell} ({}): {e}", sweep.describe_cell(cell)))),
                Ok(sc) => {
                    let new: Vec<_> = sc.inputs.into_iter().filter(|i| !sweep.inputs.contains(i)).collect();
                    sweep.inputs.extend(new);
                }
            }
        }
        Ok(sweep)
    }

    /// The files the sweep reads besides its own file: the base scenario's file, and the robot
    /// descriptions, calibrations and images it and its cells name. No output folder may be,
    /// hold or lie in one of them.
    pub fn inputs(&self) -> &[PathBuf] {
        &self.inputs
    }

    pub fn total_trials(&self) -> usize {
        self.cells.len() * self.trials_per_cell
    }

    /// The base scenario, with the sweep's `set` applied.
    pub fn base_scenario(&self) -> &Scenario {
        &self.base_scenario
    }

    /// The grid parameters, in cell order.
    pub fn grid_params(&self) -> impl Iterator<Item = &Param> {
        self.params.iter().filter(|p| matches!(p.source, Source::Grid(_)))
    }

    /// "key = value, …" of a cell.
    pub fn describe_cell(&self, cell: usize) -> String {
        self.grid_params()
            .zip(&self.cells[cell])
            .map(|(p, v)| format!("{} = {v}", p.key))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The seed of repeat k's random streams (the same in every cell).
    pub fn repeat_seed(&self, repeat: usize) -> u64 {
        mix(self.seed ^ mix(repeat as u64))
    }

    /// Trial `id`: its parameters and its scenario.
    pub fn trial(&self, id: usize) -> TrialPlan {
        let (cell, repeat) = (id / self.trials_per_cell, id % self.trials_per_cell);
        let streams = self.repeat_seed(repeat);
        let mut grid = self.cells[cell].iter();
        let mut values = Vec::with_capacity(self.params.len());
        for p in &self.params {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(streams ^ fnv(&p.key)));
            let v = match (&p.source, p.shape) {
                #[expect(clippy::expect_used, reason = "a cell holds one value per grid parameter, in order")]
                (Source::Grid(_), Shape::Vector(n)) => match grid.next().expect("one value per grid parameter") {
                    Value::Number(len) => Value::Vector(direction(&mut rng, n).into_iter().map(|d| d * len).collect()),
                    v => v.clone(),
                },
                #[expect(clippy::expect_used, reason = "a cell holds one value per grid parameter, in order")]
                (Source::Grid(_), _) => grid.next().expect("one value per grid parameter").clone(),
                (Source::Random(Draw::Choice(c)), _) => c[rng.random_range(0..c.len())].clone(),
                (Source::Random(d), Shape::Vector(n)) => Value::Vector((0..n).map(|_| sample(&mut rng, d)).collect()),
                (Source::Random(d), Shape::Scalar { integer }) => {
                    let x = sample(&mut rng, d);
                    Value::Number(if integer { x.round() } else { x })
                }
                (Source::Random(_), _) => unreachable!("only choices draw text and flags"),
                (Source::Perturb { draw, base: Value::Vector(b) }, _) => {
                    Value::Vector(b.iter().map(|x| x + sample(&mut rng, draw)).collect())
                }
                (Source::Perturb { draw, base: Value::Number(b) }, Shape::Scalar { integer }) => {
                    let x = b + sample(&mut rng, draw);
                    Value::Number(if integer { x.round() } else { x })
                }
                (Source::Perturb { .. }, _) => unreachable!("perturbations are numeric"),
            };
            values.push(v);
        }
        // The scenario's seed (noise, ideal-feature noise): TOML integers are signed.
        let seed = streams >> 1;
        let assigned: Vec<(&Param, Value)> = self.params.iter().zip(values.iter().cloned()).collect();
        let scenario = self.scenario_for(seed, &assigned);
        TrialPlan { id, cell, repeat, seed, values, scenario }
    }

    fn scenario_for(&self, seed: u64, assigned: &[(&Param, Value)]) -> Result<Scenario, ScenarioError> {
        let mut table = self.base.clone();
        let mut speed = None;
        for (p, v) in assigned {
            let (p, v) = (*p, v);
            match (p.key.as_str(), v) {
                (CONTROLLER, Value::Text(s)) => {
                    let (kind, predictor) = match s.split_once('+') {
                        Some((k, p)) => (k, Some(p)),
                        None => (s.as_str(), None),
                    };
                    let set = |t: &mut toml::Table, k: &str, v: &str| {
                        scenario::parse::set_value(t, k, toml::Value::String(v.trim().to_string()))
                    };
                    set(&mut table, "controller.kind", kind)?;
                    if let Some(p) = predictor {
                        set(&mut table, "controller.predictor", p)?;
                    }
                }
                (TARGET_SPEED, Value::Number(x)) => speed = Some(*x),
                (key, v @ Value::Number(_)) if component(key).is_some() => {
                    #[expect(clippy::expect_used, reason = "this arm is taken only when component(key) is Some")]
                    let (list, i) = component(key).expect("a component");
                    let current = lookup(&toml::Value::Table(table.clone()), list)
                        .or_else(|| lookup(&self.resolved, list))
                        .cloned();
                    let invalid = |message: String| ScenarioError::Invalid {
                        source_name: self.base_source.clone(),
                        key: key.to_string(),
                        value: v.to_string(),
                        message,
                    };
                    let mut items = current
                        .and_then(|v| v.as_array().cloned())
                        .ok_or_else(|| invalid(format!("{list} is not a list")))?;
                    *items.get_mut(i).ok_or_else(|| invalid(format!("{list} has no component {i}")))? =
                        to_toml(v, p.shape);
                    scenario::parse::set_value(&mut table, list, toml::Value::Array(items))?;
                }
                (key, v) => scenario::parse::set_value(&mut table, key, to_toml(v, p.shape))?,
            }
        }
        scenario::parse::set_value(&mut table, "seed", toml::Value::Integer(seed as i64))?;
        let mut sc = Scenario::from_table(&table, &self.base_source)?;
        if let Some(v) = speed {
            sc.cube.motion = sc.cube.motion.with_peak_speed(v).ok_or_else(|| ScenarioError::Invalid {
                source_name: self.base_source.clone(),
                key: TARGET_SPEED.to_string(),
                value: v.to_string(),
                message: "the cube is static".to_string(),
            })?;
            sc.validate(&self.base_source)?;
        }
        Ok(sc)
    }

    /// The trials of shard `k` of `n` (0 ≤ k < n): every n-th trial, starting at k.
    pub fn shard(&self, shard: Shard) -> impl Iterator<Item = usize> {
        (shard.index..self.total_trials()).step_by(shard.count)
    }
}

/// A part of a sweep for one machine of a batch job: trials with id ≡ index (mod count).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

/// A shard written otherwise than K/N with 0 ≤ K < N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {0}: expected K/N with 0 ≤ K < N, e.g. 0/4")]
pub struct BadShard(pub String);

impl std::str::FromStr for Shard {
    type Err = BadShard;
    /// "K/N", 0 ≤ K < N (a Slurm array index or a Kubernetes completion index, as they are).
    fn from_str(s: &str) -> Result<Shard, BadShard> {
        let usage = || BadShard(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(usage)?;
        let (index, count): (usize, usize) =
            (k.trim().parse().map_err(|_| usage())?, n.trim().parse().map_err(|_| usage())?);
        if count == 0 || index >= count {
            return Err(usage());
        }
        Ok(Shard { index, count })
    }
}
