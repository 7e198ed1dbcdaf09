"""The Python package against the command line: the same images, the same loop, the same files;
errors as exceptions; the Gymnasium environment."""

import json
import math

import numpy as np
import pytest

import stereo_servo as ss

cv2 = pytest.importorskip("cv2")


def test_scenarios_and_keys():
    names = [n for n, _ in ss.scenarios()]
    assert "grasp-moving" in names and "grasp-static" in names
    assert "noise" in [n for n, _ in ss.sweeps()]
    sc = ss.Scenario.load("grasp-moving", camera__noise_sigma=8, **{"controller.kind": "stereo"})
    assert sc["camera.noise_sigma"] == 8.0
    assert sc["controller.kind"] == "stereo"
    sc.set("task.start_offset", [0.05, 0.0, -0.14]).set("seed", 9)
    assert sc["task.start_offset"] == [0.05, 0.0, -0.14] and sc.seed == 9
    assert "noise_sigma = 8.0" in sc.to_toml()
    assert sc.image_size == (640, 480) and math.isclose(sc.dt, 0.02)


def test_errors_raise_with_the_libraries_message():
    with pytest.raises(ss.ScenarioError, match="camera.fx"):
        ss.Scenario.load("grasp-moving", camera__fx=-1)
    with pytest.raises(ss.ScenarioError, match="no built-in scenario"):
        ss.Scenario.load("no-such-scenario")
    sc = ss.Scenario.load("grasp-static")
    with pytest.raises(ss.ScenarioError, match="must be a finite number"):
        sc.set("cube.yaw_deg", float("nan"))
    assert sc["cube.yaw_deg"] == ss.Scenario.load("grasp-static")["cube.yaw_deg"], "a refused value changes nothing"
    sim = ss.Simulator(ss.Scenario.load("grasp-static", **{"vision.source": "ideal"}))
    with pytest.raises(ss.Error, match="shape"):
        sim.step(features=np.zeros((3, 4)))
    with pytest.raises(ss.Error, match="infinite"):
        sim.step(features=np.full((4, 4), np.inf))
    with pytest.raises(ss.Error, match="6 values"):
        sim.step(twist=[0.0] * 5)
    with pytest.raises(ss.Error, match="external_view=True"):
        sim.render(external=True)
    assert issubclass(ss.ScenarioError, ss.Error) and issubclass(ss.Error, Exception)


def test_images_equal_the_clis_frames(cli, tmp_path):
    sets = ["camera.noise_sigma=6", "duration_s=0.1"]
    cli("run", "grasp-moving", "--frames", "--out", tmp_path / "cli", *sum((["--set", s] for s in sets), []))
    sim = ss.Simulator(ss.Scenario.load("grasp-moving", camera__noise_sigma=6, duration_s=0.1), external_view=True)
    k = 0
    while not sim.done:
        # Asking for the eyes in colour as well (from step 2 on) leaves the gray images alone.
        left, right, overview, *color = sim.render(external=True, rgb=k >= 2)
        assert left.dtype == np.uint8 and left.shape == (480, 640) and not left.flags.writeable
        for name, img in (("left", left), ("right", right)):
            want = cv2.imread(str(tmp_path / "cli" / "frames" / f"{name}_{k:05d}.png"), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(img, want), f"{name} image of step {k} differs from the CLI's"
        want = cv2.imread(str(tmp_path / "cli" / "frames" / f"external_{k:05d}.png"), cv2.IMREAD_COLOR)
        assert np.array_equal(overview, want[:, :, ::-1]), f"overview of step {k}"
        sim.step()
        k += 1
    assert k == 5


def test_a_12_bit_sensor_renders_its_digital_numbers_as_the_clis_16_bit_frames(cli, tmp_path):
    sets = ["camera.preset=machine-vision", "duration_s=0.06"]
    cli("run", "grasp-moving", "--frames", "--out", tmp_path / "cli", *sum((["--set", s] for s in sets), []))
    sim = ss.Simulator(ss.Scenario.load("grasp-moving", camera__preset="machine-vision", duration_s=0.06))
    k = 0
    while not sim.done:
        left, right = sim.render()
        assert left.dtype == np.uint16 and left.shape == (480, 640) and left.max() > 255 and left.max() <= 4095
        for name, img in (("left", left), ("right", right)):
            want = cv2.imread(str(tmp_path / "cli" / "frames" / f"{name}_{k:05d}.png"), cv2.IMREAD_UNCHANGED)
            assert want.dtype == np.uint16 and np.array_equal(img, want), f"{name} image of step {k}"
        sim.step()
        k += 1
    assert k == 3


def test_color_images_are_the_gray_ones_in_colour():
    sim = ss.Simulator(ss.Scenario.load("grasp-moving", camera__noise_sigma=0))
    left, right, left_rgb, right_rgb = sim.render(rgb=True)
    assert left_rgb.shape == (480, 640, 3) and left_rgb.dtype == np.uint8
    for gray, rgb in ((left, left_rgb), (right, right_rgb)):
        luma = rgb @ np.array([0.299, 0.587, 0.114])
        assert np.abs(luma - gray).max() <= 1.5, "the gray image is the colour one's luma (Rec. 601)"
    assert np.ptp(left_rgb.reshape(-1, 3).mean(axis=0)) > 1, "the colour images are not gray"


def _log(path):
    return ss.read_csv(path)


def test_exact_features_handed_in_reproduce_the_ideal_run(cli, tmp_path):
    sets = ['vision.source="ideal"', "vision.ideal_noise_px=0.0"]
    cli("run", "grasp-moving", "--out", tmp_path / "ideal", *sum((["--set", s] for s in sets), []))
    want = _log(tmp_path / "ideal" / "log.csv")
    sim = ss.Simulator(ss.Scenario.load("grasp-moving", **{"vision.source": "ideal", "vision.ideal_noise_px": 0.0}))
    rows = []
    while not sim.done:
        exact = sim.truth()["pixels"]
        rows.append(sim.step(features=exact))
    assert len(rows) == len(want["t"])
    for name, column in want.items():
        got = np.array([r[name] for r in rows], dtype=column.dtype)
        if column.dtype == object:
            assert list(got) == list(column), name
        else:
            assert np.array_equal(got, column, equal_nan=True), name
    assert sim.summary()["grasped"] is True


def test_truth_matches_the_projection_of_the_poses():
    sim = ss.Simulator(ss.Scenario.load("grasp-static", **{"vision.source": "ideal"}))
    t = sim.truth()
    sc = sim.scenario
    fx, fy, cx, cy = (sc[f"camera.{k}"] for k in ("fx", "fy", "cx", "cy"))
    b, h = sc["camera.baseline_m"], sc["cube.size_m"] / 2
    corners = np.array([[-h, -h, h, 1], [h, -h, h, 1], [h, h, h, 1], [-h, h, h, 1]])
    rig_from_cube = np.linalg.inv(t["world_from_rig"]) @ t["world_from_cube"]
    for i, p in enumerate((rig_from_cube @ corners.T).T):
        # The rig frame halfway between the cameras: the left one at x = -b/2, the right at +b/2.
        ul, vl = fx * (p[0] + b / 2) / p[2] + cx, fy * p[1] / p[2] + cy
        ur = fx * (p[0] - b / 2) / p[2] + cx
        assert np.allclose(t["pixels"][i], [ul, vl, ur, vl], atol=1e-6)
        assert math.isclose(t["depths"][i], p[2], rel_tol=1e-9)


def test_jobs_write_what_the_cli_writes(tmp_path):
    sc = ss.Scenario.load("grasp-static", **{"vision.source": "ideal"})
    r = ss.run(sc, out=tmp_path / "run")
    assert r.summary == json.loads((tmp_path / "run" / "summary.json").read_text())
    assert r.summary["grasped"] is True and len(r.log["t"]) == r.summary["steps"]
    assert (tmp_path / "run" / "plots").is_dir()
    with pytest.raises(ss.Error, match="force=True"):
        ss.run(sc, out=tmp_path / "run")
    watched = ss.run(ss.Scenario.load("grasp-static", duration_s=0.5), out=tmp_path / "video", video=True)
    assert (watched.out / "run.gif").stat().st_size > 0 and (watched.out / "montage.png").exists()
    c = ss.compare(ss.Scenario.load("grasp-static", **{"vision.source": "ideal", "duration_s": 3.0}), out=tmp_path / "cmp")
    assert len(c.summaries) == 8 and c.summaries == json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert [s["controller"] for s in c.summaries][:2] == ["mono", "stereo"]
    spec = tmp_path / "tiny.toml"
    spec.write_text(
        'name = "tiny"\nscenario = "grasp-static"\nset = ["vision.source=\\"ideal\\"", "duration_s=2.0"]\n'
        'trials = 2\n[grid]\n"camera.noise_sigma" = [0.0, 1.0]\n'
    )
    s = ss.sweep(spec, out=tmp_path / "sweep")
    assert s.complete and s.planned == 4 and s.ran == 4 and len(s.trials["trial"]) == 4
    again = ss.sweep(spec, out=tmp_path / "sweep")
    assert again.ran == 0 and again.already_done == 4, "a folder of the same sweep resumes"
    # Rendered trials, batched or one at a time: the same trials.csv; a run with every frame
    # rendered whole gives the same log.
    rendered = tmp_path / "rendered.toml"
    rendered.write_text(
        'name = "rendered"\nscenario = "grasp-static"\nset = ["duration_s=0.3"]\n'
        'trials = 2\n[grid]\n"camera.noise_sigma" = [0.0, 4.0]\n'
    )
    one = ss.sweep(rendered, out=tmp_path / "one")
    batched = ss.sweep(rendered, out=tmp_path / "batched", batch=3)
    assert (tmp_path / "one" / "trials.csv").read_text() == (tmp_path / "batched" / "trials.csv").read_text()
    assert one.complete and batched.complete and len(batched.trials["trial"]) == 4
    short = ss.Scenario.load("grasp-static", duration_s=0.3)
    windows = ss.run(short, out=tmp_path / "windows")
    whole = ss.run(short, out=tmp_path / "whole", full_frames=True)
    assert (windows.out / "log.csv").read_text() == (whole.out / "log.csv").read_text()


def test_the_gymnasium_environment_passes_its_checker():
    pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from stereo_servo.gym import StereoServoEnv

    env = StereoServoEnv(ss.Scenario.load("grasp-static", **{"vision.source": "ideal"}), max_steps=50)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (32,) and np.all(obs >= 0)
    # The second half is the goal the controller servos to.
    assert np.allclose(obs[16:], np.asarray(env._sim.truth()["goal_pixels"]).ravel(), atol=1e-3)
    # A proportional law on the features' mean (a crude controller) lowers the error.
    first = info["err_px"]
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert math.isclose(info["err_px"], first, rel_tol=0.05), "no command: the rig holds still"
    images = StereoServoEnv("grasp-static", observation="images", max_steps=3, render_mode="rgb_array")
    obs, _ = images.reset(seed=1)
    assert obs.shape == (2, 480, 640) and obs.dtype == np.uint8
    assert images.render().shape == (480, 640, 3)
    obs, *_ = images.step(images.action_space.sample())
    assert images.observation_space.contains(obs)


def test_the_gymnasium_start_is_drawn_from_the_seed_within_its_ranges():
    pytest.importorskip("gymnasium")
    from stereo_servo.gym import StereoServoEnv

    sc = ss.Scenario.load("grasp-static", **{"vision.source": "ideal"})
    env = StereoServoEnv(sc, max_steps=5)
    base_offset = np.asarray(sc["task.start_offset"])
    base_rotation = np.asarray(sc["task.start_rotation_deg"])
    starts = []
    for seed in range(100):
        _, info = env.reset(seed=seed)
        offset, rotation = info["start_offset"], info["start_rotation_deg"]
        assert np.all(np.abs(offset - base_offset) <= env.start_offset_range + 1e-12), (seed, offset)
        assert np.all(np.abs(rotation - base_rotation) <= env.start_rotation_range + 1e-12), (seed, rotation)
        starts.append(tuple(np.round(np.concatenate([offset, rotation]), 12)))
    assert len(set(starts)) == 100
    # The same seed, the same start; a fixed start on request.
    _, a = env.reset(seed=7)
    _, b = env.reset(seed=7)
    assert np.array_equal(a["start_offset"], b["start_offset"])
    _, fixed = env.reset(seed=7, options={"randomize_start": False})
    assert np.array_equal(fixed["start_offset"], base_offset)
    rig_a = env.reset(seed=1)[1]["start_offset"], env._sim.truth()["world_from_rig"].copy()
    rig_b = env.reset(seed=2)[1]["start_offset"], env._sim.truth()["world_from_rig"].copy()
    assert not np.allclose(rig_a[1], rig_b[1]), "the drawn start moves the rig"


def test_the_opencv_example_closes_the_loop():
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "opencv_detector.py"
    out = subprocess.run([sys.executable, str(example), "grasp-moving"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    grasped = [line for line in out.stdout.splitlines() if line.startswith("grasped")]
    assert grasped and grasped[0].split()[1:] == ["True", "True"], out.stdout


def test_datasets_from_python_score_a_detector(tmp_path):
    r = ss.render(ss.Scenario.load("track-circle", duration_s=0.2, camera__noise_sigma=6), out=tmp_path / "ds")
    frames = ss.read_csv(r.out / "frames.csv")
    assert len(frames["frame"]) == 10 and np.ptp(frames["rig_x"]) == 0.0, "the rig holds still"
    corners = ss.read_csv(r.out / "corners.csv")
    # A detector of one's own, here the exact corners plus 0.5 px in u, in eval's format.
    rows = ["frame,camera,corner,u,v"]
    for f, c, i, u, v in zip(corners["frame"], corners["camera"], corners["corner"], corners["u"], corners["v"]):
        rows.append(f"{int(f)},{c},{int(i)},{u + 0.5},{v}")
    (tmp_path / "mine.csv").write_text("\n".join(rows) + "\n")
    report = ss.evaluate(r.out, tmp_path / "mine.csv", out=tmp_path / "scored")
    assert math.isclose(report["errors"]["rms_px"], 0.5, rel_tol=1e-9)
    assert math.isclose(report["errors"]["mean_u_px"], 0.5, rel_tol=1e-9)
    assert (tmp_path / "scored" / "eval.json").exists()
    builtin = ss.evaluate(r.out, r.out / "detections.csv")
    assert builtin["errors"]["rms_px"] < 0.2 and builtin["detection_rate"] > 0.99
    with pytest.raises(ss.Error, match="no column 'v'"):
        (tmp_path / "bad.csv").write_text("frame,camera,corner,u\n0,left,0,1\n")
        ss.evaluate(r.out, tmp_path / "bad.csv")


def test_the_readme_example_runs_as_written(capsys):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = readme.split("## From Python", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(block, "README.md", "exec"), {})
    # The README's comment on the last line quotes the output: "# grasped 0.42…".
    quoted = block.rsplit("# ", 1)[1].strip().rstrip("…")
    out = capsys.readouterr().out
    assert out.startswith(quoted), f"the README says {quoted!r}…, the example printed {out!r}"


def test_a_missing_mesh_is_an_error_or_with_allow_missing_meshes_a_warning(tmp_path, missing_mesh_urdf):
    sc = ss.Scenario.load(
        "free-camera", **{"robot.urdf": str(missing_mesh_urdf), "duration_s": 0.1, "vision.source": "ideal"}
    )
    with pytest.raises(ss.Error, match="gone.stl"):
        ss.run(sc, out=tmp_path / "refused")
    sc.set("robot.allow_missing_meshes", True)
    with pytest.warns(UserWarning, match="gone.stl"):
        ss.run(sc, out=tmp_path / "warned")
    assert (tmp_path / "warned" / "summary.json").exists()


def test_the_exact_corners_are_opencvs_projection_with_fx_not_fy_and_tangential_terms():
    # No GPU: ideal features. The truth the loop is measured against is OpenCV's projectPoints
    # of the cube's corners, with fx ≠ fy and every Brown–Conrady term, p1 and p2 included.
    lens = {"k1": -0.08, "k2": 0.02, "p1": 0.003, "p2": -0.002, "k3": -0.004}
    sc = ss.Scenario.load("grasp-moving", **{"vision.source": "ideal", "camera.fy": 640.0, "camera.distortion": lens})
    fx, fy, cx, cy = (sc[f"camera.{k}"] for k in ("fx", "fy", "cx", "cy"))
    assert fx != fy
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist = np.array([lens["k1"], lens["k2"], lens["p1"], lens["p2"], lens["k3"]])
    s, b = sc["cube.size_m"], sc["camera.baseline_m"]
    corners = np.array([[-s / 2, -s / 2, s / 2], [s / 2, -s / 2, s / 2], [s / 2, s / 2, s / 2], [-s / 2, s / 2, s / 2]])
    sim = ss.Simulator(sc)
    checked, worst = 0, 0.0
    while True:
        t = sim.truth()
        for eye, offset in ((0, -b / 2), (1, b / 2)):
            rig_from_camera = np.eye(4)
            rig_from_camera[0, 3] = offset
            camera_from_cube = np.linalg.inv(t["world_from_rig"] @ rig_from_camera) @ t["world_from_cube"]
            points = corners @ camera_from_cube[:3, :3].T + camera_from_cube[:3, 3]
            projected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), K, dist)
            projected = projected.reshape(4, 2)
            truth = t["pixels"][:, 2 * eye : 2 * eye + 2]
            seen = np.isfinite(truth).all(axis=1)
            if seen.any():
                worst = max(worst, float(np.abs(projected[seen] - truth[seen]).max()))
                checked += int(seen.sum())
        if sim.step() is None:
            break
    assert checked > 1000, checked
    assert worst < 1e-6, worst
