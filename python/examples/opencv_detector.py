"""Close the grasp-moving loop on a corner detector written with OpenCV, and print its summary
beside the built-in detector's.

    pip install ./python[opencv]      # from the repository's root
    python python/examples/opencv_detector.py [SCENARIO]

The detector: threshold halfway between the image's median and its brightest pixels (the cube's
top face is the brightest thing in view), take the largest four-sided outer contour, refine its
vertices with cv2.cornerSubPix, and number them as the simulator does: corner 0 is the one
nearest the face's dark mark, then on around the face in the order that makes the signed area
(u right, v down) negative. A corner that cannot be found in an image is NaN.
"""

from __future__ import annotations

import sys
import time

import cv2
import numpy as np

import stereo_servo as ss


def detect(gray: np.ndarray) -> np.ndarray:
    """The face's four corners (4, 2) in pixels, or NaN where the face is not found."""
    missing = np.full((4, 2), np.nan)
    level = 0.5 * (float(np.median(gray)) + float(np.percentile(gray, 99.9)))
    _, mask = cv2.threshold(gray, level, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    quads = []
    h, w = gray.shape
    for c in contours:
        x, y, cw, ch = cv2.boundingRect(c)
        # Too small, or cut by the image's border (its corners would not be the face's).
        if cv2.contourArea(c) < 100 or x <= 1 or y <= 1 or x + cw >= w - 1 or y + ch >= h - 1:
            continue
        poly = cv2.approxPolyDP(c, 0.04 * cv2.arcLength(c, True), True)
        if len(poly) == 4 and cv2.isContourConvex(poly):
            quads.append((cv2.contourArea(c), poly.reshape(4, 2).astype(np.float32)))
    if not quads:
        return missing
    corners = max(quads, key=lambda q: q[0])[1]
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
    side = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
    win = max(2, min(7, int(side / 8)))
    corners = cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2), (win, win), (-1, -1), criteria).reshape(4, 2)
    # OpenCV's pixel centres are integers, as the simulator's are: no shift needed.
    u, v = corners[:, 0], corners[:, 1]
    if 0.5 * np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v) > 0:
        corners = corners[::-1]
    # The mark: a dark square a quarter of the diagonal in from corner 0.
    centre = corners.mean(axis=0)
    def mean_near(p):
        x, y = int(round(p[0])), int(round(p[1]))
        r = max(1, int(side * 0.05))
        patch = gray[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1]
        return float(patch.mean()) if patch.size else 255.0
    darkness = [mean_near(c + 0.5 * (centre - c)) for c in corners]
    first = int(np.argmin(darkness))
    return np.roll(corners, -first, axis=0).astype(float)


class Tracker:
    """Both images' detections, each gated against the last one found: a corner that jumps
    farther than `gate_px` in one frame (the gripper's fingers taken for the face, say) is
    reported as not found rather than handed to the controller."""

    def __init__(self, gate_px: float = 25.0):
        self.gate_px = gate_px
        self.last = np.full((4, 4), np.nan)

    def features(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """(4, 4): ul, vl, ur, vr per corner."""
        f = np.hstack([detect(left), detect(right)])
        for cam in (slice(0, 2), slice(2, 4)):
            jump = np.linalg.norm(f[:, cam] - self.last[:, cam], axis=1)
            if np.any(jump > self.gate_px):
                f[:, cam] = np.nan
        found = np.isfinite(f)
        self.last[found] = f[found]
        return f


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "grasp-moving"
    scenario = ss.Scenario.load(name)

    sim = ss.Simulator(scenario)
    tracker = Tracker()
    started = time.perf_counter()
    steps = 0
    while not sim.done:
        frame = sim.render()
        if frame is None:  # a phase that does not look: the step ignores features
            sim.step()
        else:
            sim.step(tracker.features(*frame))
        steps += 1
    opencv = sim.summary()
    opencv_rate = steps / (time.perf_counter() - started)

    builtin = ss.Simulator(scenario).run()

    keys = [
        "grasped",
        "converged",
        "convergence_time_s",
        "grasp_position_error_mm",
        "vision_rms_error_servo_px",
        "detection_rate",
        "max_retreat_m",
        "outcome",
    ]
    print(f"{name}: OpenCV detector vs the built-in one ({sim.renderer})")
    print(f"{'':28} {'opencv':>14} {'built-in':>14}")
    for k in keys:
        a, b = opencv.get(k), builtin.get(k)
        fmt = lambda x: f"{x:.4g}" if isinstance(x, float) else str(x)
        print(f"{k:28} {fmt(a):>14} {fmt(b):>14}")
    print(f"{'steps/s (Python loop)':28} {opencv_rate:>14.0f} {builtin['loop_rate_hz']:>14.0f}")


if __name__ == "__main__":
    main()
