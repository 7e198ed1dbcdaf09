#!/usr/bin/env python3
"""The README's figures, each recomputed from what produces it and looked for in the README's text.

Every figure the README quotes comes from one of these, and this script holds each to it:

- a run or a comparison of a built-in scenario (the command is next to the figure in the README):
  the script runs it with the binary this checkout built and formats the summary's numbers as
  the README quotes them;
- a test: the test measures the figure, asserts it within its own tolerance and records it
  (`common::measured` in Rust, the `measured` fixture in pytest) in target/tmp/figures/, which
  this script reads after the suite;
- a study (a built-in sweep, minutes to an hour): its trials.csv and cells.csv are kept in
  docs/studies/NAME/ with the command, machine, date and duration that made them
  (docs/studies/README.md); the README's figures are computed from those files here, and
  `--rerun NAME` (or `--rerun all`) runs the sweep again and requires both files byte for byte
  (lavapipe), which the test command does for the short ones;
- a timing (a duration, a speed): it cannot be recomputed, so the README's sentence must say the
  machine and the date it was measured on; the script checks that it does.

A figure is a template: the README's own words with the numbers as fields, formatted with the
precision the README quotes. Whitespace is compared loosely (the README wraps its lines), every
other character exactly. A failure prints what the README should say and what it says nearest.

    python3 tests/readme_figures.py [--bin target/release/stereo-servo] [--rerun NAME|short|all]
"""

from __future__ import annotations

import argparse
import csv
import difflib
import json
import math
import os
import re
import shutil
import statistics
import string
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "target" / "tmp" / "figures"
STUDIES = ROOT / "docs" / "studies"
SKIPPED = ROOT / "target" / "tmp" / "skipped-checks.txt"
# The sweeps short enough to rerun in the test command (about 50 s together on two cores).
SHORT_STUDIES = ["robots", "calibration", "phase"]


class NotMeasured(Exception):
    """A figure whose source did not run here (no adapter: the tests skipped)."""


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(x: str) -> float:
    return float(x) if x not in ("", "nan", "null") else math.nan


class Sources:
    def __init__(self, exe: Path, scratch: Path):
        self.exe, self.scratch = exe, scratch
        self.cache: dict = {}
        self.gpu = not os.environ.get("STEREO_SERVO_SKIP_GPU_TESTS")

    def _cli(self, *args: str) -> Path:
        key = args
        if key not in self.cache:
            if not self.gpu:
                raise NotMeasured("STEREO_SERVO_SKIP_GPU_TESTS is set: no run")
            out = self.scratch / f"job-{len(self.cache)}"
            done = subprocess.run([str(self.exe), *args, "--out", str(out)], capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit(f"readme_figures: stereo-servo {' '.join(args)} failed:\n{done.stderr}")
            (self.scratch / f"{out.name}.txt").write_text(done.stdout + done.stderr)
            self.cache[key] = out
        return self.cache[key]

    def folder(self, scenario: str, *sets: str, video: bool = False) -> Path:
        """The output folder of `run SCENARIO --set …` (run once, then cached)."""
        return self._cli("run", scenario, *[a for s in sets for a in ("--set", s)], *(["--video"] if video else []))

    def run(self, scenario: str, *sets: str, video: bool = False) -> dict:
        return json.loads((self.folder(scenario, *sets, video=video) / "summary.json").read_text())

    def log(self, scenario: str, *sets: str) -> list[dict]:
        return rows(self.folder(scenario, *sets) / "log.csv")

    def said(self, scenario: str, *sets: str) -> str:
        """What `run` printed."""
        out = self.folder(scenario, *sets)
        return (self.scratch / f"{out.name}.txt").read_text()

    def compare(self, scenario: str) -> dict:
        table = rows(self._cli("compare", scenario) / "compare.csv")
        return {f"{r['controller']}+{r['predictor']}": r for r in table}

    def test(self, name: str) -> float:
        path = FIGURES / name
        if not path.exists():
            if SKIPPED.exists() and SKIPPED.read_text().strip():
                raise NotMeasured(f"{name}: its test skipped in this run")
            raise AssertionError(
                f"no figure '{name}' in {FIGURES}: the test that measures it did not run "
                "(run the whole suite first: bash tests/all.sh), or no longer records it"
            )
        return float(path.read_text())

    def cells(self, study: str) -> list[dict]:
        return rows(STUDIES / study / "cells.csv")

    def trials(self, study: str) -> list[dict]:
        return rows(STUDIES / study / "trials.csv")

    def example(self, name: str, *args: str) -> str:
        key = ("example", name, *args)
        if key not in self.cache:
            if not self.gpu:
                raise NotMeasured("STEREO_SERVO_SKIP_GPU_TESTS is set: no example run")
            exe = self.exe.parent / "examples" / name
            done = subprocess.run([str(exe), *args], capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit(f"readme_figures: example {name} failed:\n{done.stderr}")
            self.cache[key] = done.stdout
        return self.cache[key]


# ---------------------------------------------------------------------------------------------
# The figures. Each is (template, function of the sources giving the template's fields).


def robots_table(s: Sources) -> dict:
    gm, ur = s.run("grasp-moving"), s.run("grasp-moving-ur")
    return {"gm": gm, "ur": ur}


def velocity_limit_window(s: Sources) -> dict:
    """The first and last time a PRBT joint runs at its limit (90 °/s, within 0.5 %)."""
    log = s.log("grasp-moving")
    limit = math.radians(90.0)
    at = [num(r["t"]) for r in log if max(abs(num(r[f"dq{j}"])) for j in range(1, 7)) >= 0.995 * limit]
    gm, ur = s.run("grasp-moving"), s.run("grasp-moving-ur")
    return {
        "first": at[0],
        "last": at[-1],
        "ur_peak": ur["max_joint_velocity_deg_s"],
        "sooner": gm["convergence_time_s"] - ur["convergence_time_s"],
    }


def robots_study(s: Sources) -> dict:
    cells = s.cells("robots")
    ok = all(c["successes"] == c["trials"] and c["invalid"] == "0" for c in cells)
    if not ok:
        raise AssertionError("robots: not every trial grasps")
    by = {(c["camera.noise_sigma"], c["controller"], c["predictor"], c["robot.urdf"]): c for c in cells}
    sooner = [
        num(by[(n, k, p, "builtin")]["convergence_time_median_s"])
        - num(by[(n, k, p, "builtin:ur_style")]["convergence_time_median_s"])
        for (n, k, p, u) in by
        if u == "builtin"
    ]
    return {"trials": sum(int(c["trials"]) for c in cells), "lo": min(sooner), "hi": max(sooner)}


def compare_table(s: Sources) -> dict:
    gm, rot = s.compare("grasp-moving"), s.compare("rotate-180")

    def conv(table, key):
        return num(table[key]["convergence_time_s"])

    lost = rot["stereo+rls"]
    return {
        "gm_stereo_rls": conv(gm, "stereo+rls"),
        "gm_switched_rls": conv(gm, "switched+rls"),
        "gm_strict_rls": conv(gm, "switched_strict+rls"),
        "gm_switched_world": conv(gm, "switched+world"),
        "gm_stereo_world": conv(gm, "stereo+world"),
        "rot_lost": num(lost["target_lost_s"]),
        "rot_retreat_cm": 100 * num(lost["max_retreat_m"]),
        "rot_switched_rls": conv(rot, "switched+rls"),
        "rot_strict_rls": conv(rot, "switched_strict+rls"),
        "rot_switched_world": conv(rot, "switched+world"),
    }


def test_figures(*names: str):
    def get(s: Sources) -> dict:
        return {"t": {n: s.test(n) for n in names}}

    return get


def vision_study(s: Sources) -> dict:
    """The example's table: RMS and views detected per noise level."""
    out = {}
    for m in re.finditer(r"σ = *([\d.]+): RMS ([\d.]+) px, worst [\d.]+ px, detected (\d+)/(\d+)", s.example("vision_study")):
        sigma = int(float(m.group(1)))
        out[f"rms{sigma}"], out[f"found{sigma}"], out["views"] = float(m.group(2)), int(m.group(3)), int(m.group(4))
    every = [sg for sg in (0, 5, 10, 20, 40, 60) if out[f"found{sg}"] == out["views"]]
    # The largest σ up to which every view was found, all lower ones too.
    out["all_up_to"] = max(sg for sg in every if all(out[f"found{x}"] == out["views"] for x in (0, 5, 10, 20, 40, 60) if x <= sg))
    return out


def edge_study(s: Sources) -> dict:
    text = s.example("edge_study")
    get = lambda what: float(re.search(what + r" *: +\d+ endpoints, RMS distance ([\d.]+) px", text).group(1))
    return {"table": get("side against table"), "side": get("side against side face"), "sliver": get("side against sliver")}


def noisy_grasp_static(s: Sources) -> dict:
    out = {}
    for sigma in (10, 20, 40, 60):
        sm = s.run("grasp-static", f"camera.noise_sigma={sigma}")
        out[f"rate{sigma}"], out[f"rms{sigma}"] = sm["detection_rate"], sm["vision_rms_error_servo_px"]
    out["every_frame_up_to"] = max(sg for sg in (10, 20, 40, 60) if all(out[f"rate{x}"] == 1.0 for x in (10, 20, 40, 60) if x <= sg))
    return out


def exposure_runs(s: Sources) -> dict:
    g = s.run("grasp-moving", "camera.exposure_s=0.008")["exposure"]
    r = s.run("grasp-moving", "camera.exposure_s=0.008", 'camera.shutter="rolling"', "camera.readout_s=0.02")["exposure"]
    return {"global": g["subframes_mean"], "rolling": r["subframes_mean"]}


def windows_share(s: Sources) -> dict:
    m = re.search(r"(\d+) % as areas of interest", s.said("grasp-moving"))
    return {"share": int(m.group(1))}


def dim_light_grasp(s: Sources) -> dict:
    sm = s.run("grasp-moving", 'camera.preset="machine-vision"', "scene.illuminance_lux=300", "vision.detector.min_contrast=6")
    if not sm["grasped"]:
        raise AssertionError(f"grasp-moving at 300 lx with min_contrast = 6: {sm['outcome']}")
    return {"vision": sm["vision_rms_error_px"]}


def poses_study(s: Sources) -> dict:
    trials, cells = s.trials("poses"), s.cells("poses")
    conv = {k: sum(t["converged"] == "true" for t in trials if t["controller"] == k) for k in ("mono", "stereo", "switched")}
    n = {k: sum(t["controller"] == k for t in trials) for k in ("mono", "stereo", "switched")}
    retreat = {k: max(num(t["max_retreat_m"]) for t in trials if t["controller"] == k) for k in ("mono", "stereo", "switched")}
    by: dict = {}
    for c in cells:
        key = tuple(c[a] for a in ("target_speed", "task.start_offset", "task.start_rotation_deg[1]", "task.start_rotation_deg[2]"))
        by.setdefault(key, {})[c["controller"]] = c
    ratios = []
    for d in by.values():
        classic = [num(d[k]["convergence_time_median_s"]) for k in ("mono", "stereo")]
        classic = [x for x in classic if not math.isnan(x)]
        if classic:
            ratios.append(num(d["switched"]["convergence_time_median_s"]) / min(classic))
    unturned = [d for key, d in by.items() if num(key[3]) == 0]
    mono_first = sum(
        not math.isnan(num(d["mono"]["convergence_time_median_s"]))
        and not num(d["stereo"]["convergence_time_median_s"]) <= num(d["mono"]["convergence_time_median_s"])
        for d in unturned
    )
    slow_key, slow = max(by.items(), key=lambda kv: num(kv[1]["switched"]["convergence_time_median_s"]))
    large = [t for t in trials if t["controller"] == "stereo" and num(t["task.start_rotation_deg[2]"]) >= 90]
    half = [t for t in trials if t["controller"] == "stereo" and num(t["task.start_rotation_deg[2]"]) == 180]
    return {
        "cells": len(by),
        "n": n,
        "conv": conv,
        "retreat_mm": 1000 * retreat["switched"],
        "mono_retreat": retreat["mono"],
        "stereo_retreat": retreat["stereo"],
        "ratio_max": max(ratios),
        "ratio_median": statistics.median(ratios),
        "slow": num(slow["switched"]["convergence_time_median_s"]),
        "slow_turn": num(slow_key[3]),
        "slow_tilt": num(slow_key[2]),
        "large_not": sum(t["converged"] != "true" for t in large),
        "large": len(large),
        "half_lost": sum(t["outcome"].startswith("lost") for t in half),
        "half": len(half),
        "mono_first": mono_first,
        "unturned": len(unturned),
    }


def exposure_study(s: Sources) -> dict:
    cells = s.cells("exposure")
    if not all(c["successes"] == c["trials"] and c["invalid"] == "0" for c in cells):
        raise AssertionError("exposure: not every trial grasps")
    key = lambda c: (num(c["camera.exposure_s"]), c["camera.shutter"], c["vision.ignore_capture_time"], c["controller"])
    by = {key(c): c for c in cells}

    def span(column, pick):
        v = [num(c[column]) for c in cells if pick(*key(c))]
        return min(v), max(v)

    grasp = "grasp_position_error_median_mm"
    vision = "vision_rms_median_px"
    later = max(
        num(by[(e, sh, "true", "switched")]["convergence_time_median_s"])
        - num(by[(e, sh, "false", "switched")]["convergence_time_median_s"])
        for (e, sh, _, _) in by
    )
    return {
        "trials": sum(int(c["trials"]) for c in cells),
        "used_max": span(grasp, lambda e, sh, ig, k: ig == "false")[1],
        "r0": span(grasp, lambda e, sh, ig, k: ig == "true" and sh == "rolling" and e == 0),
        "r10": span(grasp, lambda e, sh, ig, k: ig == "true" and sh == "rolling" and e == 0.01),
        "r20": span(grasp, lambda e, sh, ig, k: ig == "true" and sh == "rolling" and e == 0.02),
        "g10": span(grasp, lambda e, sh, ig, k: ig == "true" and sh == "global" and e == 0.01),
        "later": later,
        "v0": span(vision, lambda e, sh, ig, k: sh == "global" and e == 0),
        "v10g": span(vision, lambda e, sh, ig, k: sh == "global" and e == 0.01),
        "v10r": span(vision, lambda e, sh, ig, k: sh == "rolling" and e == 0.01),
        "v20": span(vision, lambda e, sh, ig, k: e == 0.02),
    }


def gif_frames(data: bytes) -> int:
    """The images in a GIF, by walking its blocks (GIF89a: header, screen, colour table, then
    extensions and image descriptors, each followed by sub-blocks)."""
    if data[:6] not in (b"GIF87a", b"GIF89a"):
        raise AssertionError("run.gif is no GIF")
    i = 13 + (3 << ((data[10] & 7) + 1) if data[10] & 0x80 else 0)
    frames = 0

    def skip_blocks(i):
        while data[i]:
            i += data[i] + 1
        return i + 1

    while data[i] != 0x3B:
        if data[i] == 0x21:
            i = skip_blocks(i + 2)
        elif data[i] == 0x2C:
            frames += 1
            flags = data[i + 9]
            i += 10 + (3 << ((flags & 7) + 1) if flags & 0x80 else 0)
            i = skip_blocks(i + 1)
        else:
            raise AssertionError(f"run.gif: unknown block {data[i]:#x} at byte {i}")
    return frames


def video(s: Sources) -> dict:
    data = (s.folder("grasp-moving", video=True) / "run.gif").read_bytes()
    return {"mb": len(data) / 1e6, "frames": gif_frames(data)}


def blind_approach(s: Sources) -> dict:
    """Where the cameras last see a corner during the approach, how far above the grasp the rig
    is then and how long before the grasp."""
    out = {}
    for name, sets in (("plain", ()), ("tilt", ("robot.camera_tilt_deg=10",))):
        log = s.log("grasp-moving", *sets)
        sm = s.run("grasp-moving", *sets)
        approach = [r for r in log if r["phase"] == "approach" and num(r["t"]) <= sm["grasp_time_s"] + 1e-9]
        seen = [r for r in approach if any(not math.isnan(num(r[f"ul{i}"])) for i in range(4))]
        grasp_row = approach[-1]
        out[name] = {
            "above": num(seen[-1]["rig_z"]) - num(grasp_row["rig_z"]),
            "blind": sm["grasp_time_s"] - num(seen[-1]["t"]),
        }
    return out


def rotation_gains(s: Sources) -> dict:
    return {
        f"g{g}": s.run("rotate-180", f"controller.switching.rotation_gain={g}")["convergence_time_s"] for g in (3, 4)
    }


def sweep_sizes(s: Sources) -> dict:
    return {name: len(s.trials(name)) for name in ("noise", "calibration", "phase", "poses", "robots", "exposure")}


def sensor_study(s: Sources) -> dict:
    cells = s.cells("sensor")
    key = lambda c: (c["camera.auto_exposure.enabled"], num(c["scene.illuminance_lux"]))
    every = lambda c: c["successes"] == c["trials"] and c["invalid"] == "0"
    for c in cells:
        auto, lux = key(c)
        grasps = lux >= 100 if auto == "true" else lux >= 1000
        if every(c) != grasps or (not grasps and c["successes"] != "0"):
            raise AssertionError(f"sensor: auto exposure {auto} at {lux} lx: {c['successes']} of {c['trials']} grasp")

    def span(column, pick):
        v = [num(c[column]) for c in cells if pick(*key(c))]
        return min(v), max(v)

    return {
        "trials": sum(int(c["trials"]) for c in cells),
        "ae_grasp": span("grasp_position_error_median_mm", lambda a, lux: a == "true" and lux >= 100),
        "v_bright": span("vision_rms_median_px", lambda a, lux: a == "true" and lux >= 1000),
        "v_dim": span("vision_rms_median_px", lambda a, lux: a == "true" and lux in (100, 300)),
        "v3000": span("vision_rms_median_px", lambda a, lux: a == "false" and lux == 3000)[1],
        "v1000": span("vision_rms_median_px", lambda a, lux: a == "false" and lux == 1000)[1],
    }


def dim_face(s: Sources) -> dict:
    """The machine-vision preset's white face at 300 lx over 4 ms, from the photon formula and
    the preset's figures (assets/presets/machine-vision.toml)."""
    preset = {}
    for line in (ROOT / "assets" / "presets" / "machine-vision.toml").read_text().splitlines():
        m = re.match(r"\s*(\w+)\s*=\s*([\d.]+)", line)
        if m:
            preset[m.group(1)] = float(m.group(2))
    photons = 300 / (4 * preset["f_number"] ** 2) * (preset["pixel_pitch_um"] * 1e-6) ** 2 * 4.09e15 * preset["exposure_s"]
    electrons = photons * preset["quantum_efficiency"]
    dn = electrons * preset["gain_dn_per_e"]
    levels = (dn + preset["black_level_dn"]) * 255 / (2 ** preset["bits"] - 1)
    return {"e": round(electrons, -1), "dn": dn, "levels": levels}


FIGURES_LIST = [
    # "Robots and meshes": the two arms on the paper's task.
    ("| outcome | {gm[outcome]} | {ur[outcome]} |", robots_table),
    ("| convergence time | {gm[convergence_time_s]:.2f} s | {ur[convergence_time_s]:.2f} s |", robots_table),
    ("| grasped at | {gm[grasp_time_s]:.2f} s | {ur[grasp_time_s]:.2f} s |", robots_table),
    ("| path length | {gm[path_length_m]:.3f} m | {ur[path_length_m]:.3f} m |", robots_table),
    (
        "| RMS tracking error | {gm[rms_tracking_error_px]:.3f} px | {ur[rms_tracking_error_px]:.3f} px |",
        robots_table,
    ),
    (
        "| max joint velocity | {gm[max_joint_velocity_deg_s]:.1f} °/s (the PRBT's limit: 90) | "
        "{ur[max_joint_velocity_deg_s]:.1f} °/s (limit 180) |",
        robots_table,
    ),
    (
        "| grasp error | {gm[grasp_position_error_mm]:.2f} mm, {gm[grasp_orientation_error_deg]:.2f}° | "
        "{ur[grasp_position_error_mm]:.2f} mm, {ur[grasp_orientation_error_deg]:.2f}° |",
        robots_table,
    ),
    ("| vision RMS error | {gm[vision_rms_error_px]:.3f} px | {ur[vision_rms_error_px]:.3f} px |", robots_table),
    (
        "PRBT's joints reach their velocity limit (90 °/s, within 0.5 %) from {first:.2f} to {last:.2f} s and hold the rig back; "
        "the UR-style arm's peak at {ur_peak:.0f} °/s of their 180, so it converges {sooner:.1f} s sooner.",
        velocity_limit_window,
    ),
    # "Sweeps": the robots study.
    (
        "with the world predictor, 5 trials a cell, {trials} trials, 20 s on two cores (2026-12-25): every trial "
        "grasps; the UR-style arm's median convergence is {lo:.2f}–{hi:.2f} s sooner in every cell",
        robots_study,
    ),
    # "The switched controller": compare on two scenarios.
    (
        "| `grasp-moving`: convergence time | {gm_stereo_rls:.2f} s | {gm_switched_rls:.2f} s | {gm_strict_rls:.2f} s "
        "| {gm_switched_world:.2f} s (Stereo + world: {gm_stereo_world:.2f} s) |",
        compare_table,
    ),
    (
        "| `rotate-180`: convergence time | lost at {rot_lost:.1f} s (retreats {rot_retreat_cm:.0f} cm) | "
        "{rot_switched_rls:.2f} s | {rot_strict_rls:.2f} s | {rot_switched_world:.2f} s |",
        compare_table,
    ),
    # "The vision stage": the detector's study and the noisy static grasp.
    (
        "(`cargo run --release --example vision_study`; the cube 0.2 to 0.8 m away, lavapipe, one sample per pixel): "
        "{rms0:.3f} px RMS clean, {rms10:.3f} px at σ = 10, {rms40:.2f} px at σ = 40 and {rms60:.2f} px at σ = 60; "
        "every view detected up to σ = {all_up_to}, {found40} of {views} at σ = 40 and {found60} of {views} at σ = 60.",
        vision_study,
    ),
    (
        "On `grasp-static` the face is found in every servo frame up to σ = {every_frame_up_to} ({rms10:.3f} px RMS at "
        "σ = 10, {rms60:.2f} px at σ = 60, over the servo phase).",
        noisy_grasp_static,
    ),
    (
        "`cargo run --release --example edge_study` splits the clean error by what borders each side: {table:.3f} px "
        "against the table, {side:.3f} px against a side face, {sliver:.2f} px where a side face is seen nearly edge-on",
        edge_study,
    ),
    # "Commands": the video of the default scenario.
    (
        "[docs/grasp-moving.gif](docs/grasp-moving.gif) ({mb:.1f} MB, {frames} frames;",
        video,
    ),
    # "Outputs": the blind part of the approach.
    (
        "leaves their view {plain[above]:.2f} m above the grasp (with the default rig; {tilt[above]:.2f} m with "
        "`robot.camera_tilt_deg = 10`), so the last {plain[blind]:.1f} s ({tilt[blind]:.2f} s) follow",
        blind_approach,
    ),
    # "Sweeps": the built-ins' sizes.
    (
        "`noise` (σ = 0–40 gray levels × mono / stereo / switched with the world predictor and stereo with RLS, 20 "
        "trials a cell, {noise} trials, 134 s on two cores, 2026-12-25), `calibration` (focal error −5…+5 % × stereo / "
        "switched, with random principal-point, baseline and hand–eye errors, {calibration} trials) and `phase` (the "
        "moving cube's phase at 24 points of its period × stereo / switched, {phase} trials) and `poses` (start poses: "
        "turn about the optical axis 0–180° × tilt 0–30° × offset 5–20 cm × static / moving cube × mono / stereo / "
        "switched, 3 trials a cell, {poses} trials;",
        sweep_sizes,
    ),
    # "Speed": windows against whole images.
    (
        "Tested on {mp:.1f} million pixels of random windows and views (`tests/render.rs`: on lavapipe at most one pixel "
        "in 10⁵ may differ, by one gray level, where a colour interpolated across a lit cylinder rounds at its last bit; "
        "measured: {differ:.0f} pixel",
        lambda s: {"mp": s.test("render.windows_pixels_compared") / 1e6, "differ": s.test("render.windows_pixels_differ")},
    ),
    # "The switched controller": the rotation stage's gain on rotate-180.
    (
        "on `rotate-180` a gain of 3 leaves a longer exponential tail, {g3:.1f} s in all, 4 brings the run to {g4:.1f} s",
        rotation_gains,
    ),
    # "The switched controller": the poses study.
    (
        "The `poses` sweep ({cells} cells of start poses × 3 controllers, 3 trials each, all with the `world` predictor; "
        "6½ minutes with `--jobs 2` on two cores, 2026-12-25) finds the switched law converged in all {conv[switched]} of "
        "its trials, Mono-IBVS in {conv[mono]} and Stereo-IBVS in {conv[stereo]}; in every cell where one of the classic "
        "laws converges, the switched law's median convergence time is at most {ratio_max:.2f} times the faster one's "
        "({ratio_median:.2f} in the median cell); its largest retreat anywhere is {retreat_mm:.1f} mm (Mono-IBVS: "
        "{mono_retreat:.2f} m, Stereo-IBVS: {stereo_retreat:.2f} m); its slowest cell takes {slow:.1f} s (a {slow_turn:.0f}° "
        "turn tilted {slow_tilt:.0f}°, the long way round the wrist).",
        poses_study,
    ),
    (
        "converges before Stereo-IBVS in {mono_first} of the {unturned} cells without a turn).",
        poses_study,
    ),
    (
        "from 90° on Stereo-IBVS does not converge in {large_not} of its {large} trials (at 180° it loses the target in "
        "{half_lost} of {half})",
        poses_study,
    ),
    # "The camera in time", measured by tests/exposure.rs.
    (
        "(`tests/exposure.rs` measures a blurred edge's centre within {t[exposure.edge_off_mid_exposure_px]:.3f} px "
        "of the mid-exposure truth)",
        test_figures("exposure.edge_off_mid_exposure_px"),
    ),
    (
        "an edge moving at {t[exposure.edge_speed_px_s]:.0f} px/s spreads by {t[exposure.spread_5ms_px]:.2f}, "
        "{t[exposure.spread_10ms_px]:.2f} and {t[exposure.spread_20ms_px]:.2f} px over 5, 10 and 20 ms "
        "(v·e = {t[exposure.ve_5ms_px]:.2f}, {t[exposure.ve_10ms_px]:.2f}, {t[exposure.ve_20ms_px]:.2f};",
        test_figures(
            "exposure.edge_speed_px_s",
            "exposure.spread_5ms_px",
            "exposure.spread_10ms_px",
            "exposure.spread_20ms_px",
            "exposure.ve_5ms_px",
            "exposure.ve_10ms_px",
            "exposure.ve_20ms_px",
        ),
    ),
    (
        "a rolling shutter with a 20 ms readout shears it by {t[exposure.shear_px]:.2f} px over the image height "
        "(v·readout = {t[exposure.v_readout_px]:.2f} px); the automatic sub-frames of a 20 ms exposure lie within "
        "{t[exposure.rms_against_64_subframes]:.2f} gray levels RMS of a 64-sub-frame reference.",
        test_figures("exposure.shear_px", "exposure.v_readout_px", "exposure.rms_against_64_subframes"),
    ),
    (
        "`grasp-moving` with an 8 ms global exposure took {global:.1f} sub-frames a frame on average, with an 8 ms "
        "rolling one (20 ms readout) {rolling:.1f}.",
        exposure_runs,
    ),
    (
        "Measured here ({trials} trials, 8 minutes on two cores, 2026-12-25): every trial grasps; with the time stamps "
        "used the largest grasp error of any cell is {used_max:.2f} mm (medians of a cell), up to 20 ms rolling; with them "
        "ignored it grows with the delay the loop does not know of (rolling, 20 ms readout: {r0[0]:.2f}–{r0[1]:.2f} mm at "
        "0 ms, {r10[0]:.2f}–{r10[1]:.2f} mm at 10 ms, {r20[0]:.2f}–{r20[1]:.2f} mm at 20 ms; global: "
        "{g10[0]:.2f}–{g10[1]:.2f} mm at 10 ms) and the switched controller converges up to {later:.1f} s later. The "
        "detector's RMS error against the mid-exposure truth (servo phase, median of a cell) is {v0[0]:.3f}–{v0[1]:.3f} px "
        "instantaneous, {v10g[0]:.3f}–{v10g[1]:.3f} px at 10 ms global, {v10r[0]:.3f}–{v10r[1]:.3f} px at 10 ms rolling "
        "and {v20[0]:.3f}–{v20[1]:.3f} px at 20 ms.",
        exposure_study,
    ),
    # "The sensor".
    (
        "Measured here ({trials} trials, 11 minutes on two cores, 2026-12-25): with auto exposure every trial grasps "
        "from 3000 down to 100 lx ({ae_grasp[0]:.2f}–{ae_grasp[1]:.2f} mm median; the vision error against the "
        "mid-exposure truth {v_bright[0]:.3f}–{v_bright[1]:.3f} px at 3000 and 1000 lx, {v_dim[0]:.3f}–{v_dim[1]:.3f} px "
        "at 300 and 100 lx, where the exposure grows to 20 ms and blurs), none at 30 lx; with the fixed 4 ms every trial "
        "grasps at 3000 and 1000 lx (at 3000 lx the white face saturates: {v3000:.2f} px vision error against "
        "{v1000:.2f} at 1000 lx), none from 300 lx down.",
        sensor_study,
    ),
    (
        "at 300 lx and 4 ms a white face collects about {e:,.0f} e⁻ (E/(4N²)·p²·4.09·10¹⁵·t·η), {dn:.0f} DN above the "
        "black level, which the 8-bit image the outline is found on shows as {levels:.0f} levels,",
        dim_face,
    ),
    (
        "`grasp-moving` at 300 lx with `vision.detector.min_contrast = 6` grasps ({vision:.3f} px).",
        dim_light_grasp,
    ),
    # "Speed".
    ("`run` reports the share of frames captured as windows ({share} % on `grasp-moving`:", windows_share),
    # "Targets": tests/tags.rs, python/tests/test_tags.py and the grasp-tag run.
    (
        "the built-in detector's corners lie {t[tags.clean_rms_px]:.4f} px RMS (largest {t[tags.clean_largest_px]:.4f} px) "
        "from their exact projections over 40 random oblique views of 40 ids at 0.2 to 0.55 m, "
        "{t[tags.noisy_rms_px]:.3f} px RMS at σ = 8 ({t[tags.noisy_found]:.0f} of 30 views read); `grasp-tag` grasps "
        "with a vision RMS error of {tag[vision_rms_error_px]:.3f} px.",
        lambda s: {**test_figures("tags.clean_rms_px", "tags.clean_largest_px", "tags.noisy_rms_px", "tags.noisy_found")(s), "tag": s.run("grasp-tag")},
    ),
    (
        "its corners {t[tags.opencv_against_truth_mean_px]:.2f} px from the truth on average (largest "
        "{t[tags.opencv_against_truth_max_px]:.2f} px); on exact images of the same tags at the true corners (drawn by "
        "OpenCV alone, 16 × finer, box-filtered) it lands the same within {t[tags.opencv_against_ideal_mean_px]:.3f} px on "
        "average (95 % within {t[tags.opencv_against_ideal_p95_px]:.3f} px, largest {t[tags.opencv_against_ideal_max_px]:.3f} px)",
        test_figures(
            "tags.opencv_against_truth_mean_px",
            "tags.opencv_against_truth_max_px",
            "tags.opencv_against_ideal_mean_px",
            "tags.opencv_against_ideal_p95_px",
            "tags.opencv_against_ideal_max_px",
        ),
    ),
    # "Lights, shadows and highlights": tests/lights.rs.
    (
        "A soft shadow over one corner of the face (`tests/lights.rs`): largest corner error "
        "{t[lights.shadowed_face_one_level_px]:.1f} px with one level, {t[lights.shadowed_face_local_levels_px]:.1f} px "
        "with local levels;",
        test_figures("lights.shadowed_face_one_level_px", "lights.shadowed_face_local_levels_px"),
    ),
    (
        "a slab's shadow on a floor, its two edges on {t[lights.shadow_edge_rows]:.0f} rows against the CPU ray caster's "
        "(`render::depth::RayScene`, bisected to 10⁻⁹ px): at most {t[lights.shadow_edge_gap_px]:.2f} px apart (the map's "
        "texel is about 0.6 px there); a highlight's centroid (shininess 50 000) {t[lights.highlight_gap_px]:.3f} px from "
        "the mirror point the law of reflection gives.",
        test_figures("lights.shadow_edge_rows", "lights.shadow_edge_gap_px", "lights.highlight_gap_px"),
    ),
    # "The sensor": tests/sensor.rs.
    (
        "for the preset K {t[sensor.machine-vision.gain]:.4f} (0.12), σ_d {t[sensor.machine-vision.dark_noise_e]:.2f} e⁻ "
        "({t[sensor.machine-vision.dark_noise_with_current_e]:.2f} with the dark current's shot noise over 10 ms), "
        "saturation {t[sensor.machine-vision.saturation_e]:,.0f} e⁻ (32 000), PRNU {t[sensor.machine-vision.prnu]:.5f} "
        "(0.005), DSNU {t[sensor.machine-vision.dsnu_e]:.2f} e⁻ (3); for other figures K {t[sensor.other.gain]:.4f} (0.3), "
        "σ_d {t[sensor.other.dark_noise_e]:.2f} ({t[sensor.other.dark_noise_with_current_e]:.2f}), saturation "
        "{t[sensor.other.saturation_e]:,.0f} (11 000), PRNU {t[sensor.other.prnu]:.4f} (0.02), DSNU "
        "{t[sensor.other.dsnu_e]:.2f} (5).",
        test_figures(*[f"sensor.{c}.{f}" for c in ("machine-vision", "other") for f in ("gain", "dark_noise_e", "dark_noise_with_current_e", "saturation_e", "prnu", "dsnu_e")]),
    ),
    (
        "Vignetting on a flat field (the rig turned to the background) lies within "
        "{t[sensor.vignetting_cos4_percent]:.2f} % of cos⁴ and {t[sensor.vignetting_polynomial_percent]:.2f} % of a "
        "polynomial; defocus blurs the table's checker edges at {t[sensor.defocus_table_depth_m]:.3f} m by a radius (from "
        "the line spread's variance, R²/4 for a disc) of {t[sensor.defocus_1m_f1.4_px]:.2f}, {t[sensor.defocus_0.15m_f2_px]:.2f} "
        "and {t[sensor.defocus_0.6m_f1.4_px]:.2f} px against the thin lens's {t[sensor.thin_lens_1m_f1.4_px]:.2f}, "
        "{t[sensor.thin_lens_0.15m_f2_px]:.2f} and {t[sensor.thin_lens_0.6m_f1.4_px]:.2f} (f/1.4 at 1 m, f/2 at 0.15 m, "
        "f/1.4 at 0.6 m;",
        test_figures(
            "sensor.vignetting_cos4_percent", "sensor.vignetting_polynomial_percent", "sensor.defocus_table_depth_m",
            "sensor.defocus_1m_f1.4_px", "sensor.defocus_0.15m_f2_px", "sensor.defocus_0.6m_f1.4_px",
            "sensor.thin_lens_1m_f1.4_px", "sensor.thin_lens_0.15m_f2_px", "sensor.thin_lens_0.6m_f1.4_px",
        ),
    ),
    (
        "JPEG at quality 10 makes the steps where 8 × 8 blocks meet {t[sensor.blockiness_jpeg_10]:.1f} times the steps "
        "inside them ({t[sensor.blockiness_raw]:.2f} without); the detector on 12-bit images of `grasp-static` is "
        "{t[sensor.detector_12_bit_rms_px]:.4f} px RMS from the truth.",
        test_figures("sensor.blockiness_jpeg_10", "sensor.blockiness_raw", "sensor.detector_12_bit_rms_px"),
    ),
    # "A detector of your own": tests/first_hour.rs.
    (
        "a face cut by the border during the approach, rejected, grasped {t[given.border_cut_grasp_mm]:.2f} mm from the "
        "cube; one frame jumping 60 px, rejected, grasped {t[given.jump_grasp_mm]:.2f} mm from it; corners numbered one "
        "place off: the face is a square, so the servo turns the rig a quarter turn to match the goal image and the "
        "grasp (judged modulo the cube's quarter turns) holds, {t[given.numbered_off_grasp_mm]:.2f} mm from it.",
        test_figures("given.border_cut_grasp_mm", "given.jump_grasp_mm", "given.numbered_off_grasp_mm"),
    ),
]


# Timings: durations and speeds, which no script recomputes exactly (machines differ by 2–3×
# from day to day). Each README sentence that quotes one names the machine and the date.
TIMINGS = [
    "A first build takes three to four minutes on two cores (measured 2026-12-13).",
    "(measured 105–248 s on one machine in one day, 2026-12-19)",
    "400 trials, 134 s on two cores, 2026-12-25)",
    "60 trials, 20 s on two cores (2026-12-25)",
    '(`cargo bench --bench render -- "mesh arm"`, 2 cores, lavapipe, 2026-12-17,',
    "(`cargo bench --bench render -- lights`, the eye-in-hand pair, 2 cores, lavapipe, 2026-12-22)",
    "(400 trials, 8 minutes on two cores, 2026-12-25)",
    "(200 trials, 11 minutes on two cores, 2026-12-25)",
    "`cargo bench --bench render -- sensor:`, 2 cores, lavapipe, 2026-12-21)",
    "On two cores with lavapipe (2026-12-17) it changes the throughput",
    "on two cores the closed loop ran 10–12 % faster so, and a two-job sweep 20 % faster (2026-12-17)",
    "**Measured** (one session on one 2-core machine, 2026-12-17, lavapipe",
    "6½ minutes with `--jobs 2` on two cores, 2026-12-25)",
    "`cargo bench --bench sweep`, about 3 minutes on two cores, 2026-12-13)",
]
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


class Formatter(string.Formatter):
    """str.format, with the README's thousands separator: `{x:,.0f}` writes 32 083."""

    def format_field(self, value, spec):
        text = super().format_field(value, spec)
        return text.replace(",", " ") if "," in spec else text


def normalize(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def nearest(readme: str, want: str) -> str:
    """The README's passage most like `want`, for the message."""
    words = readme.split(" ")
    n = max(1, len(want.split(" ")))
    best, score = "", 0.0
    head = want.split(" ")[:3]
    for i in range(len(words)):
        if words[i : i + 1] and words[i] not in head:
            continue
        cand = " ".join(words[i : i + n])
        r = difflib.SequenceMatcher(None, cand, want).ratio()
        if r > score:
            best, score = cand, r
    return best


def rerun(names: list[str], exe: Path, scratch: Path) -> list[str]:
    """Each study run again: its trials.csv and cells.csv must be the kept ones byte for byte."""
    problems = []
    for name in names:
        out = scratch / f"study-{name}"
        print(f"readme_figures: rerunning the {name} study ...", file=sys.stderr)
        done = subprocess.run(
            [str(exe), "sweep", name, "--jobs", str(os.cpu_count() or 1), "--out", str(out)],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            problems.append(f"study {name}: the sweep failed: {done.stderr.strip()}")
            continue
        for file in ("trials.csv", "cells.csv"):
            if (out / file).read_bytes() != (STUDIES / name / file).read_bytes():
                problems.append(
                    f"study {name}: {file} differs from docs/studies/{name}/{file}: the code's results changed; "
                    f"rerun the sweep (docs/studies/README.md) and update the kept files and the README's figures"
                )
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", type=Path, default=ROOT / "target" / "release" / "stereo-servo")
    ap.add_argument("--rerun", action="append", default=[], help="a study to run again: NAME, short or all")
    args = ap.parse_args()
    readme = normalize((ROOT / "README.md").read_text())
    scratch = Path(tempfile.mkdtemp(prefix="readme-figures-"))
    problems, skipped, checked = [], [], 0
    try:
        sources = Sources(args.bin, scratch)
        for template, fields in FIGURES_LIST:
            try:
                want = normalize(Formatter().format(template, **fields(sources)))
            except NotMeasured as e:
                skipped.append(f"{template[:60]}…: {e}")
                continue
            except AssertionError as e:
                problems.append(f"{template[:60]}…: {e}")
                continue
            checked += 1
            if want not in readme:
                problems.append(f"the README should read:\n    {want}\n  it reads nearest:\n    {nearest(readme, want)}")
        for t in TIMINGS:
            checked += 1
            if not DATE.search(t) or not re.search(r"core|GPU|machine", t) and "cargo bench" not in t:
                problems.append(f"a timing without its machine and date: {t}")
            elif normalize(t) not in readme:
                problems.append(f"the README no longer says this timing (update TIMINGS with it):\n    {t}\n  it reads nearest:\n    {nearest(readme, normalize(t))}")
        names = []
        for r in args.rerun:
            names += {"short": SHORT_STUDIES, "all": sorted(p.name for p in STUDIES.iterdir() if p.is_dir())}.get(r, [r])
        if names:
            if sources.gpu and "llvmpipe" in sources.run("grasp-moving")["renderer"]:
                problems += rerun(names, args.bin, scratch)
            else:
                skipped.append(f"studies {', '.join(names)} not rerun: their kept results are lavapipe's")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    for s in skipped:
        print(f"readme_figures: skipped: {s}", file=sys.stderr)
        with open(SKIPPED, "a") as f:
            f.write(f"tests/readme_figures.py: {s}\n")
    for p in problems:
        print(f"readme_figures: {p}", file=sys.stderr)
    print(
        f"readme_figures: {checked} README figures checked, {len(problems)} wrong, {len(skipped)} skipped",
        file=sys.stderr,
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
