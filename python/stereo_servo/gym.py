"""A Gymnasium environment for learning visual-servoing controllers (``pip install stereo-servo[gym]``).

The agent commands the camera rig's twist; the simulator renders the stereo pair, measures the
cube's corners with its built-in detector (or takes them exact, with ``vision.source = "ideal"``)
and moves the arm within its joint limits.

- Observation, ``observation="features"`` (default): a float32 vector of 32 values, the measured
  corners (ul, vl, ur, vr per corner, pixels; -1 where a corner was not found) then the goal
  pixels the controller servos to (the same layout; constant within an episode). With
  ``observation="images"``: the stereo pair, uint8 of shape (2, height, width).
- Action: the rig twist (vx, vy, vz, wx, wy, wz) in the rig frame, as fractions of the scenario's
  speed limits (``robot.joints.max_linear_speed``, ``max_angular_speed``): each in [-1, 1].
- Reward: minus the feature error (the largest corner distance to its goal, pixels) divided by
  100, each step; +10 when the error falls below ``goal_px`` (the episode then terminates);
  -10 when the target is lost (no corner measured: the episode is then truncated).
- Truncated: after ``max_steps``, at the end of the scenario's duration, or when the target is
  lost.
- Start: ``reset(seed=s)`` draws the rig's start from ``s`` (``self.np_random``): the scenario's
  ``task.start_offset`` plus a uniform offset within ±``start_offset_range`` (m, per axis) and its
  ``task.start_rotation_deg`` plus a uniform turn within ±``start_rotation_range`` (degrees, per
  axis); a draw the arm cannot start from (out of reach, the cube out of view) is drawn again,
  at most 20 times. ``randomize_start=False`` (or ``options={"randomize_start": False}``) keeps
  the scenario's own start. ``info`` holds the start drawn (``start_offset``,
  ``start_rotation_deg``) and ``err_px``.
- Rendering: ``render_mode="rgb_array"`` makes ``render()`` return the overview camera's image,
  (480, 640, 3) uint8.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "stereo_servo.gym needs gymnasium: pip install 'stereo-servo[gym]' (or pip install gymnasium)"
    ) from e

from . import Error, Scenario, Simulator, _as_scenario


class StereoServoEnv(gym.Env):
    """Visual servoing of the PRBT's stereo rig onto the cube, one control step per ``step``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario="grasp-static",
        observation: str = "features",
        goal_px: float = 2.0,
        max_steps: int = 500,
        render_mode: Optional[str] = None,
        randomize_start: bool = True,
        start_offset_range: Tuple[float, float, float] = (0.02, 0.02, 0.02),
        start_rotation_range: Tuple[float, float, float] = (4.0, 4.0, 10.0),
    ):
        if observation not in ("features", "images"):
            raise ValueError(f'observation must be "features" or "images", not {observation!r}')
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f'render_mode must be None or "rgb_array", not {render_mode!r}')
        self.scenario: Scenario = _as_scenario(scenario)
        self.observation = observation
        self.goal_px = float(goal_px)
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        self.randomize_start = bool(randomize_start)
        self.start_offset_range = np.asarray(start_offset_range, dtype=float)
        self.start_rotation_range = np.asarray(start_rotation_range, dtype=float)
        if self.start_offset_range.shape != (3,) or self.start_rotation_range.shape != (3,):
            raise ValueError("start_offset_range and start_rotation_range take three values (x, y, z)")
        if (self.start_offset_range < 0).any() or (self.start_rotation_range < 0).any():
            raise ValueError("start_offset_range and start_rotation_range must not be negative")
        self._base_offset = np.asarray(self.scenario["task.start_offset"], dtype=float)
        self._base_rotation = np.asarray(self.scenario["task.start_rotation_deg"], dtype=float)
        self._sim = Simulator(self.scenario, external_view=render_mode == "rgb_array")
        self._speeds = np.array(
            [self.scenario["robot.joints.max_linear_speed"]] * 3 + [self.scenario["robot.joints.max_angular_speed"]] * 3,
            dtype=float,
        )
        w, h = self.scenario.image_size
        if observation == "features":
            # The goal lies in the image; a measured corner may lie up to a little outside it.
            self.observation_space = spaces.Box(-1.0, float(2 * max(w, h)), shape=(32,), dtype=np.float32)
        else:
            self.observation_space = spaces.Box(0, 255, shape=(2, h, w), dtype=np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        self._steps = 0
        self._features = np.full((4, 4), np.nan)
        self._goal = np.full((4, 4), np.nan)

    def _observe(self, record: Optional[Dict[str, Any]]) -> np.ndarray:
        if record is not None:
            self._features = np.array(
                [[record[f"{c}{i}"] for c in ("ul", "vl", "ur", "vr")] for i in range(4)], dtype=float
            )
        if self.observation == "images":
            pair = self._sim.render()
            if pair is None:
                raise RuntimeError('observation="images" needs rendered frames: vision.source = "pixels"')
            return np.stack(pair)
        measured = np.where(np.isfinite(self._features), self._features, -1.0).ravel()
        high = self.observation_space.high[0]
        return np.clip(np.concatenate([measured, self._goal.ravel()]), -1.0, high).astype(np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None) -> Tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        randomize = self.randomize_start if not options or "randomize_start" not in options else bool(
            options["randomize_start"]
        )
        offset, rotation = self._base_offset, self._base_rotation
        for attempt in range(20 if randomize else 1):
            if randomize:
                offset = self._base_offset + self.np_random.uniform(-1.0, 1.0, 3) * self.start_offset_range
                rotation = self._base_rotation + self.np_random.uniform(-1.0, 1.0, 3) * self.start_rotation_range
            sc = self.scenario.copy().set("task.start_offset", offset.tolist())
            sc.set("task.start_rotation_deg", rotation.tolist())
            try:
                self._sim.reset(seed, scenario=sc)
                break
            except Error:
                if attempt == (19 if randomize else 0):
                    raise
        self._steps = 0
        self._goal = np.asarray(self._sim.truth()["goal_pixels"], dtype=float)
        # The corners at the start: measured in a first step with the arm at rest.
        record = self._sim.step(twist=np.zeros(6))
        info = {
            "err_px": record["err_px"] if record else float("nan"),
            "start_offset": np.asarray(offset, dtype=float),
            "start_rotation_deg": np.asarray(rotation, dtype=float),
        }
        return self._observe(record), info

    def step(self, action) -> Tuple[np.ndarray, float, bool, bool, dict]:
        a = np.clip(np.asarray(action, dtype=float).ravel(), -1.0, 1.0)
        record = self._sim.step(twist=a * self._speeds)
        self._steps += 1
        if record is None:
            return self._observe(None), 0.0, False, True, {"err_px": float("nan")}
        err = record["err_px"]
        lost = not np.isfinite(err)
        terminated = bool(not lost and err < self.goal_px)
        reward = (-err / 100.0 if not lost else -10.0) + (10.0 if terminated else 0.0)
        truncated = bool(not terminated and (lost or self._steps >= self.max_steps or self._sim.done))
        return self._observe(record), float(reward), terminated, truncated, {"err_px": err}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        got = self._sim.render(external=True)
        return None if got is None else np.ascontiguousarray(got[2])

    def close(self):
        self._sim = None
