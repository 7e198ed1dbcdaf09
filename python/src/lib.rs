//! `stereo_servo._core`: the simulator's Rust code as a Python extension module. The Python
//! package (`python/stereo_servo/`) wraps it: numpy arrays, keyword overrides, the Gymnasium
//! environment. Every error of the library arrives as `stereo_servo.Error` (or its subclass
//! `ScenarioError`) carrying the library's message.

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Isometry3, Point2, Vector6};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

use stereo_servo::jobs;
use stereo_servo::jobs::sweep;
use stereo_servo::record::log;
use stereo_servo::record::summary::{MetricsAccumulator, Summary};
use stereo_servo::render::{self, Renderer};
use stereo_servo::scenario::{Scenario as Sc, SourceKind};
use stereo_servo::servo::POINTS;
use stereo_servo::sim::run::{Simulator as Sim, StepRecord};
use stereo_servo::vision::StereoMeasurement;

create_exception!(
    _core,
    Error,
    PyException,
    "An error of stereo-servo; its message says what is wrong and how to fix it."
);
create_exception!(_core, ScenarioError, Error, "A scenario or sweep that cannot be read or is not valid.");

/// An error of the library, with how to fix it in this package's terms where its words name an
/// output folder.
fn err(e: impl std::fmt::Display) -> PyErr {
    Error::new_err(e.to_string())
}

/// A job's error, with how to fix it in this package's terms where the library knows a remedy.
fn job_text(e: &jobs::JobError) -> String {
    use jobs::Remedy;
    let hint = match jobs::remedy(e) {
        Some(Remedy::OtherFolderOrReplace) => " (out= names another folder; force=True replaces this one's results)",
        Some(Remedy::OtherFolderSweepOnly) => {
            " (out= names another folder; force=True replaces only a sweep's results)"
        }
        Some(Remedy::NameFolder) => " (out= names the output folder)",
        Some(Remedy::OtherDisk) => " (out= can name a folder on another disk)",
        Some(Remedy::Workers) => " (jobs= takes at least 1)",
        _ => "",
    };
    format!("{e}{hint}")
}

/// Runs `job` with the GIL released, in a thread of its own, while this thread watches for
/// Ctrl-C every 20 ms (Python runs its signal handlers in the main thread only, so a job on this
/// thread could not see them until it ends). On a signal the job is asked to stop (`stop()` turns
/// true), ends at its next step or trial, and the signal's exception (KeyboardInterrupt) is
/// raised. `warn` hands the job a warning to raise as a Python warning at once, not after the
/// run; a warning that raises (a filter set to "error") stops the job the same way.
fn interruptible<T: Send>(
    py: Python<'_>,
    job: impl FnOnce(&(dyn Fn() -> bool + Sync), &(dyn Fn(String) + Sync)) -> T + Send,
) -> PyResult<T> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    let raised: std::sync::Mutex<Option<PyErr>> = std::sync::Mutex::new(None);
    let keep = |e: PyErr| {
        raised.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
        stop.store(true, Ordering::Relaxed);
    };
    let asked = || stop.load(Ordering::Relaxed);
    let warn = |w: String| {
        let warned = Python::attach(|py| py.import("warnings")?.call_method1("warn", (w,)).map(|_| ()));
        if let Err(e) = warned {
            keep(e);
        }
    };
    let outcome = py.detach(|| {
        std::thread::scope(|scope| {
            let handle = scope.spawn(|| job(&asked, &warn));
            while !handle.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(20));
                if !asked() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        keep(e);
                    }
                }
            }
            handle.join()
        })
    });
    if let Some(e) = raised.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    outcome.map_err(|_| err("the job stopped on an internal error (a panic in stereo-servo): please report it"))
}

fn scenario_err(e: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

fn json<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(err)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A scenario: a built-in or a file, with keys set on it.
#[pyclass(module = "stereo_servo._core", from_py_object)]
#[derive(Clone)]
pub struct Scenario {
    name_or_path: String,
    overrides: Vec<String>,
    inner: Sc,
}

#[pymethods]
impl Scenario {
    /// Loads a built-in scenario by name or a TOML file by path, with `overrides` ("KEY=VALUE",
    /// VALUE in TOML) set on it.
    #[staticmethod]
    #[pyo3(signature = (name_or_path, overrides=Vec::new()))]
    fn load(name_or_path: &str, overrides: Vec<String>) -> PyResult<Scenario> {
        let inner = Sc::load(name_or_path, &overrides).map_err(scenario_err)?;
        Ok(Scenario { name_or_path: name_or_path.to_string(), overrides, inner })
    }

    /// Sets KEY to VALUE (VALUE in TOML: `8`, `"stereo"`, `[0.1, 0, 0]`); the scenario is checked
    /// again as a whole, and left unchanged when the value is refused.
    fn set(&mut self, key: &str, value_toml: &str) -> PyResult<()> {
        let mut overrides = self.overrides.clone();
        overrides.push(format!("{key}={value_toml}"));
        let seed = self.inner.seed;
        let mut inner = Sc::load(&self.name_or_path, &overrides).map_err(scenario_err)?;
        if key != "seed" {
            inner.seed = seed;
        }
        self.inner = inner;
        self.overrides = overrides;
        Ok(())
    }

    /// A copy, to set keys on without changing this one.
    fn copy(&self) -> Scenario {
        self.clone()
    }

    /// The value of a key (`camera.noise_sigma`, `task`), as Python values.
    fn get<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let table = toml::Value::try_from(&self.inner).map_err(err)?;
        let mut v = &table;
        for part in key.split('.') {
            v = v.get(part).ok_or_else(|| scenario_err(format!("no key {key} in scenario {}", self.inner.name)))?;
        }
        json(py, v)
    }

    /// The scenario as a TOML document (every key, defaults included).
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.inner).map_err(err)
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    #[setter]
    fn set_seed(&mut self, seed: u64) {
        self.inner.seed = seed;
    }

    /// Control period (s) and duration (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }

    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.duration_s
    }

    /// Image size (width, height) in pixels.
    #[getter]
    fn image_size(&self) -> (u32, u32) {
        (self.inner.camera.width, self.inner.camera.height)
    }

    /// The "KEY=VALUE" overrides set so far.
    #[getter]
    fn overrides(&self) -> Vec<String> {
        self.overrides.clone()
    }

    fn __repr__(&self) -> String {
        format!("Scenario({:?}, overrides={:?})", self.name_or_path, self.overrides)
    }
}

/// The built-in scenarios: (name, description).
#[pyfunction]
fn scenarios() -> Vec<(String, String)> {
    Sc::built_ins()
}

/// The built-in sweeps: (name, description).
#[pyfunction]
fn sweeps() -> PyResult<Vec<(String, String)>> {
    sweep::spec::BUILT_IN
        .iter()
        .map(|(name, text)| {
            let s = sweep::Sweep::parse(text, name, None).map_err(scenario_err)?;
            Ok((name.to_string(), s.description.clone()))
        })
        .collect()
}

/// The graphics adapter the renderer opens (from WGPU_BACKEND / WGPU_ADAPTER_NAME), with the
/// install hint when there is none.
fn open_renderer() -> PyResult<Renderer> {
    let gpu = render::open(&render::AdapterChoice::from_env()).map_err(err)?;
    Ok(Renderer::new(gpu))
}

/// A renderer when `needed` (for the jobs, which run without the GIL).
fn renderer_if(needed: bool) -> Result<Option<Renderer>, String> {
    if !needed {
        return Ok(None);
    }
    Ok(Some(Renderer::new(render::open(&render::AdapterChoice::from_env()).map_err(|e| e.to_string())?)))
}

fn needs_renderer(sc: &Sc, external_view: bool) -> bool {
    sc.vision.source == SourceKind::Pixels || external_view
}

/// One run of a scenario, stepped from Python: usable from any thread (one at a time; a second
/// thread's call while one runs is an `Error`, not a crash).
#[pyclass(module = "stereo_servo._core", frozen)]
pub struct Simulator {
    state: std::sync::Mutex<SimState>,
}

struct SimState {
    scenario: Sc,
    external_view: bool,
    sim: Option<Sim<'static>>,
    metrics: MetricsAccumulator,
    started: Instant,
    adapter: String,
}

impl Simulator {
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, SimState>> {
        match self.state.try_lock() {
            Ok(g) => Ok(g),
            Err(std::sync::TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) => Err(err(
                "the simulator is in use by another thread: use one simulator per thread, or take turns with a lock",
            )),
        }
    }
}

impl SimState {
    fn sim(&mut self) -> PyResult<&mut Sim<'static>> {
        self.sim.as_mut().ok_or_else(|| err("the simulator has no run: call reset()"))
    }

    fn start(&mut self, renderer: Option<Renderer>) -> PyResult<()> {
        let sim = Sim::owning(self.scenario.clone(), renderer, self.external_view).map_err(err)?;
        self.adapter = sim.outcome().renderer.clone();
        self.metrics = MetricsAccumulator::for_scenario(&self.scenario);
        self.started = Instant::now();
        self.sim = Some(sim);
        Ok(())
    }
}

fn measurement(features: Vec<Vec<f64>>) -> PyResult<StereoMeasurement> {
    if features.len() != POINTS || features.iter().any(|r| r.len() != 4) {
        return Err(err(format!(
            "features must be {POINTS} rows of (ul, vl, ur, vr) pixels, NaN for a corner not found; got {} rows",
            features.len()
        )));
    }
    let mut m = StereoMeasurement::default();
    for (i, row) in features.iter().enumerate() {
        if row.iter().any(|v| v.is_infinite()) {
            return Err(err(format!("features row {i} holds an infinite value: use NaN for a corner not found")));
        }
        let point = |u: f64, v: f64| (u.is_finite() && v.is_finite()).then(|| Point2::new(u, v));
        m.left[i] = point(row[0], row[1]);
        m.right[i] = point(row[2], row[3]);
    }
    Ok(m)
}

fn matrix(p: &Isometry3<f64>) -> Vec<Vec<f64>> {
    let m = p.to_homogeneous();
    (0..4).map(|r| (0..4).map(|c| m[(r, c)]).collect()).collect()
}

fn record_dict<'py>(py: Python<'py>, r: &StepRecord) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let header = log::csv_header();
    let values = log::row_values(r);
    let mut numbers = values.iter();
    for name in header.split(',') {
        match name {
            "phase" => d.set_item(name, r.phase.as_str())?,
            "stage" => d.set_item(name, r.stage)?,
            _ => d.set_item(name, *numbers.next().expect("one value per numeric column"))?,
        }
    }
    Ok(d)
}

#[pymethods]
impl Simulator {
    /// Prepares a run of `scenario`; the renderer opens when the scenario renders (vision.source
    /// = "pixels") or `external_view` asks for the overview camera.
    #[new]
    #[pyo3(signature = (scenario, external_view=false))]
    fn new(scenario: &Scenario, external_view: bool) -> PyResult<Simulator> {
        let sc = scenario.inner.clone();
        let renderer = if needs_renderer(&sc, external_view) { Some(open_renderer()?) } else { None };
        let mut s = SimState {
            metrics: MetricsAccumulator::for_scenario(&sc),
            scenario: sc,
            external_view,
            sim: None,
            started: Instant::now(),
            adapter: String::new(),
        };
        s.start(renderer)?;
        Ok(Simulator { state: std::sync::Mutex::new(s) })
    }

    /// Starts the run again from its first step, with `seed` if given, and on `scenario` if
    /// given (the renderer is kept; the scenario left as it was when the new one cannot start).
    #[pyo3(signature = (seed=None, scenario=None))]
    fn reset(&self, seed: Option<u64>, scenario: Option<&Scenario>) -> PyResult<()> {
        let mut guard = self.lock()?;
        let this = &mut *guard;
        if let Some(sc) = scenario {
            this.scenario = sc.inner.clone();
        }
        if let Some(seed) = seed {
            this.scenario.seed = seed;
        }
        let renderer = this.sim.take().and_then(|s| s.into_renderer());
        // A run that could not start took its renderer with it: open another when one is needed.
        let renderer = match renderer {
            None if needs_renderer(&this.scenario, this.external_view) => Some(open_renderer()?),
            r => r,
        };
        this.start(renderer)
    }

    /// The frame the next step sees: (width, height, left, right, external, color, deep) with
    /// the gray images as bytes (row-major, one byte a pixel), the overview as (width, height,
    /// RGBA bytes) or None, with `rgb` the eyes in colour as (left RGBA, right RGBA) bytes or
    /// None, and from a sensor deeper than 8 bits its digital numbers as (bits, left, right),
    /// each little-endian u16 bytes (else None). None when nothing renders (ideal features) or
    /// the run is over.
    #[pyo3(signature = (external=false, rgb=false))]
    fn render<'py>(&self, py: Python<'py>, external: bool, rgb: bool) -> PyResult<Option<Bound<'py, PyTuple>>> {
        let mut guard = self.lock()?;
        let this = &mut *guard;
        if external && !this.external_view {
            return Err(err("the overview needs Simulator(scenario, external_view=True)"));
        }
        let sim = this.sim()?;
        if rgb && !sim.color_enabled() {
            sim.enable_color().map_err(err)?;
        }
        let Some(f) = sim.frame_now(external).map_err(err)? else { return Ok(None) };
        let bytes = |b: &[u8]| PyBytes::new(py, b);
        let ext = f.external.as_ref().filter(|_| external).map(|e| (e.width(), e.height(), bytes(e.as_raw())));
        let color = f.color.as_ref().filter(|_| rgb).map(|(l, r)| (bytes(l.as_raw()), bytes(r.as_raw())));
        let le = |img: &stereo_servo::vision::Gray16Image| {
            PyBytes::new(py, &img.as_raw().iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
        };
        let deep = f.deep.as_ref().map(|d| (d.bits, le(&d.left), le(&d.right)));
        let t = (f.left.width(), f.left.height(), bytes(f.left.as_raw()), bytes(f.right.as_raw()), ext, color, deep);
        Ok(Some(t.into_pyobject(py)?))
    }

    /// The state before the next step: time, phase, exact corner pixels ((ul, vl, ur, vr) per
    /// corner, NaN where out of view), their depths in the rig frame (m), the goal pixels, and
    /// the world-from-rig, world-from-cube (and fixture) poses as 4×4 matrices.
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut guard = self.lock()?;
        let this = &mut *guard;
        let sim = this.sim()?;
        let s = sim.snapshot();
        let d = PyDict::new(py);
        d.set_item("step", s.step)?;
        d.set_item("t", s.t)?;
        d.set_item("phase", s.phase.as_str())?;
        d.set_item("pixels", s.exact.px.iter().map(|r| r.to_vec()).collect::<Vec<_>>())?;
        d.set_item("depths", s.exact.depth.to_vec())?;
        d.set_item("goal_pixels", sim.goal_px().iter().map(|r| r.to_vec()).collect::<Vec<_>>())?;
        d.set_item("world_from_rig", matrix(&s.world_from_true_rig))?;
        d.set_item("world_from_cube", matrix(&s.world_from_cube))?;
        d.set_item("world_from_fixture", s.world_from_fixture.as_ref().map(matrix))?;
        Ok(d)
    }

    /// Runs one control step and returns its record (log.csv's columns), or None when the run is
    /// over. `features` ((ul, vl, ur, vr) per corner, NaN where not found) replace the built-in
    /// detector for this step; `twist` (vx, vy, vz, wx, wy, wz in the rig frame) replaces the
    /// controller's command.
    #[pyo3(signature = (features=None, twist=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        features: Option<Vec<Vec<f64>>>,
        twist: Option<Vec<f64>>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let mut guard = self.lock()?;
        let this = &mut *guard;
        let given = features.map(measurement).transpose()?;
        let twist = match twist {
            Some(t) if t.len() == 6 => Some(Vector6::from_column_slice(&t)),
            Some(t) => return Err(err(format!("twist must hold 6 values (vx, vy, vz, wx, wy, wz), not {}", t.len()))),
            None => None,
        };
        let sim = this.sim()?;
        let record = match (twist, given) {
            (Some(t), given) => sim.step_commanded(t, given, None),
            (None, Some(m)) => sim.step_given(m, None),
            (None, None) => sim.step(None),
        }
        .map_err(err)?;
        match record {
            Some(r) => {
                this.metrics.push(&r);
                Ok(Some(record_dict(py, &r)?))
            }
            None => Ok(None),
        }
    }

    /// The run's summary so far (summary.json's keys), or at its end.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut guard = self.lock()?;
        let this = &mut *guard;
        let wall = this.started.elapsed().as_secs_f64();
        let sim = this.sim.as_ref().ok_or_else(|| err("the simulator has no run: call reset()"))?;
        let summary = Summary::new(&this.scenario, sim.outcome(), &this.metrics.metrics(), this.metrics.steps(), wall);
        json(py, &summary)
    }

    /// The phase of the task ("servo", "approach", "grasp", …, "done").
    #[getter]
    fn phase(&self) -> PyResult<String> {
        Ok(self.lock()?.sim()?.phase().as_str().to_string())
    }

    /// Whether the run is over.
    #[getter]
    fn done(&self) -> PyResult<bool> {
        Ok(self.lock()?.sim()?.done())
    }

    /// The control steps run so far (since the start or the last reset).
    #[getter]
    fn steps_taken(&self) -> PyResult<usize> {
        Ok(self.lock()?.metrics.steps())
    }

    /// What reading the robot description let pass (a mesh left out), as `run` warns it.
    fn warnings(&self) -> PyResult<Vec<String>> {
        let mut guard = self.lock()?;
        Ok(guard.sim()?.plan().warnings.iter().map(|w| w.to_string()).collect())
    }

    /// The number of control steps the scenario's duration holds.
    #[getter]
    fn steps(&self) -> PyResult<usize> {
        Ok(self.lock()?.sim()?.steps())
    }

    /// The graphics adapter, or "none (ideal features)".
    #[getter]
    fn renderer(&self) -> PyResult<String> {
        Ok(self.lock()?.adapter.clone())
    }

    /// log.csv's column names, in order.
    #[staticmethod]
    fn columns() -> Vec<String> {
        log::csv_header().split(',').map(String::from).collect()
    }
}

/// Runs a scenario into a folder as `stereo-servo run` does (with `frames`, `run --frames`; with
/// `video`, `run --video`; with `hold`, `stereo-servo render`: the frames as a dataset, the rig
/// held while the cube follows its scripted motion; with `full_frames`, `run --full-frames`);
/// returns (folder, summary).
#[pyfunction]
#[pyo3(signature = (scenario, out=None, force=false, frames=false, video=false, hold=false, full_frames=false))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    out: Option<PathBuf>,
    force: bool,
    frames: bool,
    video: bool,
    hold: bool,
    full_frames: bool,
) -> PyResult<(PathBuf, Bound<'py, PyAny>)> {
    let sc = scenario.inner.clone();
    let outputs = jobs::Outputs { frames: frames || hold, video, hold, full_frames };
    // What the run lets pass with a warning (a mesh left out) is a Python warning, raised as the
    // CLI prints it: before the run.
    let result = interruptible(py, |stop, warned| -> Result<_, String> {
        let mut renderer = renderer_if(sc.vision.source == SourceKind::Pixels || frames || video || hold)?;
        let mut warn = |w: &jobs::Warning| warned(w.to_string());
        let hooks = jobs::Hooks { warn: Some(&mut warn), stop: Some(stop), ..Default::default() };
        jobs::run(&sc, renderer.as_mut(), out.as_deref(), force, outputs, hooks).map_err(|e| job_text(&e))
    })?;
    let (dir, summary, _) = result.map_err(err)?;
    Ok((dir, json(py, &summary)?))
}

/// Scores a detections CSV against a dataset as `stereo-servo eval` does; returns the report
/// (eval.json's keys) and, with `out`, writes eval.json, eval.csv, bins.csv and the plots there.
#[pyfunction]
#[pyo3(signature = (dataset, detections, out=None))]
fn evaluate<'py>(
    py: Python<'py>,
    dataset: PathBuf,
    detections: PathBuf,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let report = match out {
        Some(dir) => stereo_servo::jobs::eval::eval(&[(dataset, detections)], Some(&dir), false).map_err(err)?.1,
        None => stereo_servo::jobs::eval::evaluate(&dataset, &detections).map_err(err)?.0,
    };
    json(py, &report)
}

/// Runs the controller comparison as `stereo-servo compare` does; returns (folder, summaries).
#[pyfunction]
#[pyo3(signature = (scenario, out=None, force=false))]
fn compare<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    out: Option<PathBuf>,
    force: bool,
) -> PyResult<(PathBuf, Bound<'py, PyAny>)> {
    let sc = scenario.inner.clone();
    let result = interruptible(py, |stop, _| -> Result<_, String> {
        let mut renderer = renderer_if(sc.vision.source == SourceKind::Pixels)?;
        let hooks = jobs::Hooks { stop: Some(stop), ..Default::default() };
        jobs::compare(&sc, renderer.as_mut(), out.as_deref(), force, hooks).map_err(|e| job_text(&e))
    })?;
    let (dir, rows) = result.map_err(err)?;
    Ok((dir, json(py, &rows)?))
}

/// Runs a sweep as `stereo-servo sweep` does (`batch`: `--batch`); returns (folder, {planned,
/// ran, already_done, invalid, complete, wall_s}).
#[pyfunction]
#[pyo3(signature = (name_or_path, out=None, jobs=1, batch=1, shard=(0, 1), force=false),
    text_signature = "(name_or_path, out=None, jobs=1, batch=1, shard=(0, 1), force=False)")]
fn run_sweep<'py>(
    py: Python<'py>,
    name_or_path: &str,
    out: Option<PathBuf>,
    jobs: usize,
    batch: usize,
    shard: (usize, usize),
    force: bool,
) -> PyResult<(PathBuf, Bound<'py, PyDict>)> {
    let spec = sweep::Sweep::load(name_or_path).map_err(scenario_err)?;
    let shard: sweep::Shard = format!("{}/{}", shard.0, shard.1).parse().map_err(err)?;
    let path = std::path::Path::new(name_or_path).to_path_buf();
    let result = interruptible(py, |stop, _| {
        let factory = || Ok(Renderer::new(render::open(&render::AdapterChoice::from_env())?));
        let options = sweep::Options { jobs, batch: batch.max(1), shard, progress: None, stop: Some(stop) };
        jobs::sweep(&spec, Some(&path), out.as_deref(), &options, force, &factory).map_err(|e| job_text(&e))
    })?;
    let run = result.map_err(err)?;
    let o = &run.outcome;
    let d = PyDict::new(py);
    d.set_item("planned", o.planned)?;
    d.set_item("ran", o.ran)?;
    d.set_item("already_done", o.already_done)?;
    d.set_item("invalid", o.invalid)?;
    d.set_item("complete", o.complete)?;
    d.set_item("wall_s", o.wall_s)?;
    Ok((run.dir, d))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add_class::<Scenario>()?;
    m.add_class::<Simulator>()?;
    m.add_function(wrap_pyfunction!(scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(run_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
