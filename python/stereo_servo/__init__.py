"""stereo-servo from Python: renderer-in-the-loop stereo visual servoing of a PILZ PRBT arm.

The simulator is the project's Rust code (the same that ``stereo-servo run`` runs); this package
hands its rendered images, ground truth and step records to Python as numpy arrays and lets a
detector of your own close the loop::

    import stereo_servo as ss

    sim = ss.Simulator(ss.Scenario.load("grasp-moving", **{"camera.noise_sigma": 4}))
    while not sim.done:
        left, right = sim.render()            # uint8 arrays, (height, width)
        features = my_detector(left, right)   # (4, 4): ul, vl, ur, vr per corner, NaN if not found
        record = sim.step(features)           # log.csv's columns, as a dict
    print(sim.summary()["grasped"])

Frames and units are the project's: pixels with the origin at the centre of the top-left pixel,
u right and v down; poses as 4x4 world-from-frame matrices in metres (world z up); twists in the
rig frame (m/s, rad/s). Corners are numbered as in ``log.csv`` (0..3 around the cube's top face).
"""

from __future__ import annotations

import csv as _csv
import math as _math
import os as _os
import warnings as _warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as _np

# Mesa's Vulkan and EGL drivers complain on stderr when XDG_RUNTIME_DIR is unset (as on a
# headless server), though off-screen rendering never needs it; the command line does the same.
if "XDG_RUNTIME_DIR" not in _os.environ:
    import tempfile as _tempfile

    _os.environ["XDG_RUNTIME_DIR"] = _tempfile.gettempdir()

from . import _core
from ._core import Error, ScenarioError

__all__ = [
    "Error",
    "ScenarioError",
    "Scenario",
    "Simulator",
    "Frame",
    "RunResult",
    "CompareResult",
    "SweepResult",
    "scenarios",
    "sweeps",
    "run",
    "compare",
    "sweep",
    "render",
    "evaluate",
    "read_csv",
    "__version__",
]

__version__ = _core.__version__


def __dir__() -> List[str]:
    # The API, not the modules it is built with.
    return sorted(__all__)


def _toml(value: Any) -> str:
    """A Python value as a TOML value (numbers, booleans, strings, lists, tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, _np.integer)):
        return str(int(value))
    if isinstance(value, (float, _np.floating)):
        v = float(value)
        if _math.isnan(v):
            return "nan"
        if _math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        # A TOML basic string: backslash, quote and every control character escaped (a new line
        # is \n, never a raw line break, which TOML's basic strings cannot hold).
        out = []
        for ch in value:
            if ch == "\\":
                out.append("\\\\")
            elif ch == '"':
                out.append('\\"')
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append({"\n": "\\n", "\t": "\\t", "\r": "\\r"}.get(ch, f"\\u{ord(ch):04x}"))
            else:
                out.append(ch)
        escaped = "".join(out)
        return f'"{escaped}"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple, _np.ndarray)):
        return "[" + ", ".join(_toml(v) for v in list(value)) + "]"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) as a scenario value")


def _key(name: str) -> str:
    # Keyword arguments cannot hold dots: camera__noise_sigma means camera.noise_sigma.
    return name.replace("__", ".")


class Scenario:
    """A scenario: a built-in (see :func:`scenarios`) or a TOML file, with keys set on it.

    ``Scenario.load("grasp-moving", **{"camera.noise_sigma": 8})`` or
    ``Scenario.load("grasp-moving", camera__noise_sigma=8)``; then ``.set(key, value)`` (chainable),
    ``["camera.noise_sigma"]`` to read a key, ``.to_toml()`` for the whole document. A value the
    scenario cannot take raises :class:`ScenarioError` naming the key.
    """

    def __init__(self, inner: "_core.Scenario"):
        self._inner = inner

    @classmethod
    def load(cls, name_or_path: Union[str, _os.PathLike], **overrides: Any) -> "Scenario":
        sets = [f"{_key(k)}={_toml(v)}" for k, v in overrides.items()]
        return cls(_core.Scenario.load(_os.fspath(name_or_path), sets))

    def set(self, key: str, value: Any) -> "Scenario":
        """Sets ``key`` (dotted, e.g. ``camera.noise_sigma``) to ``value``; returns the scenario."""
        self._inner.set(key, _toml(value))
        return self

    def copy(self) -> "Scenario":
        """A copy, to set keys on without changing this one."""
        return Scenario(self._inner.copy())

    def __getitem__(self, key: str) -> Any:
        return self._inner.get(key)

    def to_toml(self) -> str:
        """The scenario as TOML, every key written (defaults included)."""
        return self._inner.to_toml()

    name = property(lambda self: self._inner.name, doc="The scenario's name.")
    description = property(lambda self: self._inner.description)
    dt = property(lambda self: self._inner.dt, doc="Control period, s.")
    duration_s = property(lambda self: self._inner.duration_s, doc="Duration, s.")
    image_size = property(lambda self: self._inner.image_size, doc="(width, height), pixels.")
    overrides = property(lambda self: self._inner.overrides, doc='The "KEY=VALUE" overrides set.')

    @property
    def seed(self) -> int:
        return self._inner.seed

    @seed.setter
    def seed(self, value: int) -> None:
        self._inner.seed = int(value)

    def __repr__(self) -> str:
        return repr(self._inner)


def scenarios() -> List[Tuple[str, str]]:
    """The built-in scenarios: (name, description)."""
    return _core.scenarios()


def sweeps() -> List[Tuple[str, str]]:
    """The built-in sweeps: (name, description)."""
    return _core.sweeps()


def _as_scenario(s: Union[Scenario, str, _os.PathLike]) -> Scenario:
    return s if isinstance(s, Scenario) else Scenario.load(s)


class Frame(tuple):
    """What :meth:`Simulator.render` returns: the tuple ``(left, right)``, then the overview when
    asked (``external=True``), then ``(left_rgb, right_rgb)`` when asked (``rgb=True``), so that
    ``left, right = sim.render()`` unpacks it; each part is also an attribute (``.left``,
    ``.right``, ``.overview``, ``.left_rgb``, ``.right_rgb``; None where not asked)."""

    left: "_np.ndarray"
    right: "_np.ndarray"
    overview: Optional["_np.ndarray"]
    left_rgb: Optional["_np.ndarray"]
    right_rgb: Optional["_np.ndarray"]

    def __new__(cls, left, right, overview=None, left_rgb=None, right_rgb=None):
        parts = (left, right)
        if overview is not None:
            parts += (overview,)
        if left_rgb is not None:
            parts += (left_rgb, right_rgb)
        self = super().__new__(cls, parts)
        self.left, self.right, self.overview, self.left_rgb, self.right_rgb = left, right, overview, left_rgb, right_rgb
        return self

    def _asdict(self) -> Dict[str, Any]:
        return {k: getattr(self, k) for k in ("left", "right", "overview", "left_rgb", "right_rgb")}


class Simulator:
    """One run of a scenario, stepped from Python.

    ``render()`` gives the stereo pair the next step sees, ``truth()`` the exact corner pixels,
    depths and poses, ``step(features=None, twist=None)`` runs one control step and returns its
    record. The renderer (a GPU, or Mesa's lavapipe on a CPU) opens when the scenario renders
    (``vision.source = "pixels"``, the default) or ``external_view`` is on.
    """

    def __init__(self, scenario: Union[Scenario, str, _os.PathLike], external_view: bool = False):
        self.scenario = _as_scenario(scenario)
        self._core = _core.Simulator(self.scenario._inner, external_view)
        # What reading the robot description let pass (a mesh left out), as ``run`` warns it.
        for w in self._core.warnings():
            _warnings.warn(w, UserWarning, stacklevel=2)

    def reset(self, seed: Optional[int] = None, scenario: Optional[Scenario] = None) -> None:
        """Starts the run over from its first step (with ``seed`` for the noise, if given), on
        ``scenario`` if given (the renderer is kept: a new start without opening the device
        again)."""
        if scenario is not None:
            self._core.reset(seed, scenario._inner)
            self.scenario = scenario
        else:
            self._core.reset(seed)

    def render(self, external: bool = False, rgb: bool = False):
        """The stereo pair the next step sees, noise included: ``(left, right)`` as read-only
        ``uint8`` arrays of shape (height, width) (``uint16`` digital numbers from a sensor deeper
        than 8 bits, ``camera.sensor.bits``), the next step's own frame (rendered once).
        ``external=True`` adds the overview camera's RGB image (480, 640, 3) (the simulator must
        be made with ``external_view=True``); ``rgb=True`` adds both eyes in colour, (height,
        width, 3) each (the lens applied, without the sensor's noise). None when nothing is
        rendered (``vision.source = "ideal"``) or the run is over."""
        got = self._core.render(external, rgb)
        if got is None:
            return None
        w, h, left, right, ext, color, deep = got
        # numpy views of the bytes objects: shared, not copied.
        if deep is not None:
            _, dl, dr = deep
            eyes = (_np.frombuffer(dl, "<u2").reshape(h, w), _np.frombuffer(dr, "<u2").reshape(h, w))
        else:
            eyes = (_np.frombuffer(left, _np.uint8).reshape(h, w), _np.frombuffer(right, _np.uint8).reshape(h, w))
        overview = None
        if external:
            ew, eh, rgba = ext
            overview = _np.frombuffer(rgba, _np.uint8).reshape(eh, ew, 4)[:, :, :3]
        colour = (None, None)
        if rgb:
            colour = tuple(_np.frombuffer(c, _np.uint8).reshape(h, w, 4)[:, :, :3] for c in color)
        return Frame(*eyes, overview, *colour)

    def truth(self) -> Dict[str, Any]:
        """The state before the next step: ``t``, ``step``, ``phase``, ``pixels`` (4, 4) exact
        (ul, vl, ur, vr) per corner (NaN out of view), ``depths`` (4,) in the rig frame (m),
        ``goal_pixels`` (4, 4), and ``world_from_rig``, ``world_from_cube``,
        ``world_from_fixture`` as 4x4 matrices (m)."""
        d = self._core.truth()
        for k in ("pixels", "depths", "goal_pixels", "world_from_rig", "world_from_cube"):
            d[k] = _np.asarray(d[k], dtype=float)
        if d["world_from_fixture"] is not None:
            d["world_from_fixture"] = _np.asarray(d["world_from_fixture"], dtype=float)
        return d

    def step(self, features=None, twist=None) -> Optional[Dict[str, Any]]:
        """Runs one control step; returns its record (log.csv's columns: ``t``, ``phase``,
        ``stage``, ``q1``..``q6``, ``err_px``, …) or None when the run is over.

        ``features``: (4, 4) array-like of (ul, vl, ur, vr) pixels per corner, NaN for a corner
        not found: the loop closes on them instead of the built-in detector. ``twist``: (6,)
        (vx, vy, vz, wx, wy, wz) in the rig frame, m/s and rad/s: replaces the controller's
        command (held within the arm's limits; the task's phases then do not advance)."""
        f = None
        if features is not None:
            a = _np.asarray(features, dtype=float)
            if a.shape != (4, 4):
                raise Error(f"features must have shape (4, 4): (ul, vl, ur, vr) per corner, not {a.shape}")
            f = a.tolist()
        t = None
        if twist is not None:
            v = _np.asarray(twist, dtype=float).ravel()
            if v.shape != (6,):
                raise Error(f"twist must hold 6 values (vx, vy, vz, wx, wy, wz), not {v.shape}")
            t = v.tolist()
        return self._core.step(f, t)

    def summary(self) -> Dict[str, Any]:
        """The run's summary (summary.json's keys) so far, or at its end."""
        return self._core.summary()

    def run(self) -> Dict[str, Any]:
        """Steps to the end with the built-in detector and controller; returns the summary."""
        while self._core.step(None, None) is not None:
            pass
        return self.summary()

    phase = property(lambda self: self._core.phase, doc="The task's phase: servo, approach, grasp, …, done.")
    done = property(lambda self: self._core.done, doc="Whether the run is over.")
    steps = property(lambda self: self._core.steps_taken, doc="Control steps run so far (0 after a reset).")
    max_steps = property(lambda self: self._core.steps, doc="Control steps the scenario's duration holds.")
    renderer = property(lambda self: self._core.renderer, doc="The graphics adapter in use.")
    columns = staticmethod(_core.Simulator.columns)


def read_csv(path: Union[str, _os.PathLike]) -> Dict[str, _np.ndarray]:
    """A CSV file the simulator wrote (log.csv, trials.csv, cells.csv) as columns: numbers as
    float arrays (``nan`` kept), other columns as arrays of strings."""
    with open(path, newline="") as f:
        rows = list(_csv.reader(f))
    header, body = rows[0], rows[1:]
    out: Dict[str, _np.ndarray] = {}
    for i, name in enumerate(header):
        col = [r[i] for r in body]
        try:
            out[name] = _np.array([float(x) for x in col], dtype=float)
        except ValueError:
            out[name] = _np.array(col, dtype=object)
    return out


@dataclass
class RunResult:
    """What ``stereo-servo run`` writes: the folder, its summary, its log (columns)."""

    out: Path
    summary: Dict[str, Any]
    log: Dict[str, _np.ndarray] = field(repr=False)


@dataclass
class CompareResult:
    """What ``stereo-servo compare`` writes: the folder and one summary per configuration."""

    out: Path
    summaries: List[Dict[str, Any]]


@dataclass
class SweepResult:
    """What ``stereo-servo sweep`` writes: the folder, the trials and cells tables (columns;
    cells only once every trial is done), and the counts of the run."""

    out: Path
    trials: Dict[str, _np.ndarray] = field(repr=False)
    cells: Optional[Dict[str, _np.ndarray]] = field(repr=False)
    planned: int = 0
    ran: int = 0
    already_done: int = 0
    invalid: int = 0
    complete: bool = False
    wall_s: float = 0.0


def run(
    scenario: Union[Scenario, str, _os.PathLike],
    out: Optional[Union[str, _os.PathLike]] = None,
    force: bool = False,
    frames: bool = False,
    video: bool = False,
    full_frames: bool = False,
) -> RunResult:
    """Runs a scenario into ``out`` (default ``out/<scenario>-NNN``) as ``stereo-servo run``:
    with ``frames`` the run as a dataset, with ``video`` run.gif and montage.png, with
    ``full_frames`` every frame rendered whole (no areas of interest; the same results)."""
    out = None if out is None else _os.fspath(out)
    dir_, summary = _core.run(_as_scenario(scenario)._inner, out, force, frames, video, False, full_frames)
    dir_ = Path(dir_)
    return RunResult(dir_, summary, read_csv(dir_ / "log.csv"))


def compare(
    scenario: Union[Scenario, str, _os.PathLike],
    out: Optional[Union[str, _os.PathLike]] = None,
    force: bool = False,
) -> CompareResult:
    """Runs the controller comparison into ``out`` as ``stereo-servo compare``."""
    dir_, rows = _core.compare(_as_scenario(scenario)._inner, None if out is None else _os.fspath(out), force)
    return CompareResult(Path(dir_), rows)


def sweep(
    name_or_path: Union[str, _os.PathLike],
    out: Optional[Union[str, _os.PathLike]] = None,
    jobs: int = 1,
    shard: Sequence[int] = (0, 1),
    force: bool = False,
    batch: int = 1,
) -> SweepResult:
    """Runs a sweep into ``out`` as ``stereo-servo sweep`` (a folder of the same sweep resumes);
    ``batch`` trials per worker in lock-step, their frames rendered together (the same results)."""
    k, n = shard
    out = None if out is None else _os.fspath(out)
    dir_, o = _core.run_sweep(_os.fspath(name_or_path), out, jobs, batch, (k, n), force)
    dir_ = Path(dir_)
    cells = read_csv(dir_ / "cells.csv") if (dir_ / "cells.csv").exists() else None
    return SweepResult(dir_, read_csv(dir_ / "trials.csv"), cells, **o)


def render(
    scenario: Union[Scenario, str, _os.PathLike],
    out: Optional[Union[str, _os.PathLike]] = None,
    force: bool = False,
) -> RunResult:
    """Writes the scenario's frames as a dataset without closing the loop (the rig held where it
    starts, the cube on its scripted motion), as ``stereo-servo render``."""
    out = None if out is None else _os.fspath(out)
    dir_, summary = _core.run(_as_scenario(scenario)._inner, out, force, True, False, True)
    dir_ = Path(dir_)
    return RunResult(dir_, summary, read_csv(dir_ / "log.csv"))


def evaluate(
    dataset: Union[str, _os.PathLike],
    detections: Union[str, _os.PathLike],
    out: Optional[Union[str, _os.PathLike]] = None,
) -> Dict[str, Any]:
    """Scores a detections CSV (frame, camera, corner, u, v) against a dataset (a run written
    with ``frames=True``, or by :func:`render`) as ``stereo-servo eval``: returns eval.json's
    report (``errors``, ``per_camera``, ``per_phase``, ``detection_rate``, …) and, with ``out``,
    writes eval.json, eval.csv, bins.csv and the plots there."""
    return _core.evaluate(_os.fspath(dataset), _os.fspath(detections), None if out is None else _os.fspath(out))
