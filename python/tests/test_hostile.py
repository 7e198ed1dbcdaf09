"""The package under a hostile user: Ctrl-C during a job, a warning that must come first, a
simulator used from another thread, strings that need escaping, a robot description nested to
overflow a parser's stack."""

import _thread
import signal
import threading
import time
import warnings

import pytest

import stereo_servo as ss


@pytest.fixture(autouse=True)
def _ctrl_c_raises():
    """Ctrl-C raises KeyboardInterrupt in these tests however the suite was started: a shell
    starts a background job with SIGINT ignored, and Python then leaves it ignored (and
    `_thread.interrupt_main` does nothing)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _long_ideal():
    # A free rig with ideal features runs its whole duration: 10⁶ steps, far more than the test waits.
    return ss.Scenario.load("free-camera", duration_s=20000, **{"vision.source": "ideal"})


def test_ctrl_c_stops_a_run_at_once_and_leaves_nothing(tmp_path):
    timer = threading.Timer(0.5, _thread.interrupt_main)
    started = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        ss.run(_long_ideal(), out=tmp_path / "stopped")
    timer.cancel()
    assert time.monotonic() - started < 10, "interrupted within a step, not at the end of the run"
    assert not (tmp_path / "stopped").exists()
    assert [p.name for p in tmp_path.iterdir()] == [], "no partial folder or lock left"


def test_a_warning_arrives_before_the_run_not_after_it(tmp_path, missing_mesh_urdf):
    sc = _long_ideal().set("robot.urdf", str(missing_mesh_urdf)).set("robot.allow_missing_meshes", True)
    # Warnings as errors: the warning, raised as it is given, stops the job before its long run.
    started = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UserWarning, match="gone.stl"):
            ss.run(sc, out=tmp_path / "warned")
    assert time.monotonic() - started < 10
    assert not (tmp_path / "warned").exists()


def test_a_simulator_works_from_another_thread():
    sim = ss.Simulator(ss.Scenario.load("grasp-static", **{"vision.source": "ideal"}))
    out = {}

    def step():
        try:
            out["record"] = sim.step()
        except BaseException as e:  # noqa: BLE001 - what arrives is the test's subject
            out["error"] = e

    t = threading.Thread(target=step)
    t.start()
    t.join()
    assert "error" not in out, repr(out.get("error"))
    assert out["record"]["t"] == pytest.approx(0.0), "the first step's record"
    assert sim.step() is not None, "and back on this thread"


def test_strings_with_new_lines_and_quotes_are_stored_as_written():
    text = 'two\nlines, a "quote", a tab\tand a backslash \\'
    sc = ss.Scenario.load("grasp-static").set("description", text)
    assert sc.description == text
    # A value written as a quoted TOML string that does not parse is an error, not its own text.
    with pytest.raises(ss.ScenarioError, match="not TOML"):
        ss._core.Scenario.load("grasp-static", ['description="unterminated'])


def test_a_description_nested_to_overflow_the_stack_is_an_error(tmp_path):
    deep = "<visual>" * 100_000 + "</visual>" * 100_000
    (tmp_path / "deep.urdf").write_text(f'<robot name="r"><link name="rig">{deep}</link></robot>')
    with pytest.raises(ss.Error, match="nested more than 100 deep"):
        sc = ss.Scenario.load("free-camera", **{"robot.urdf": str(tmp_path / "deep.urdf"), "vision.source": "ideal"})
        ss.Simulator(sc)


def test_ctrl_c_stops_a_sweep_within_its_trial_and_keeps_what_finished(tmp_path):
    (tmp_path / "long.toml").write_text(
        'name = "long"\nscenario = "free-camera"\nset = ["vision.source=\\"ideal\\"", "duration_s=20000"]\ntrials = 3\n'
    )
    timer = threading.Timer(0.5, _thread.interrupt_main)
    started = time.monotonic()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        ss.sweep(tmp_path / "long.toml", out=tmp_path / "sw")
    timer.cancel()
    assert time.monotonic() - started < 10, "stopped within the trial in flight"
    # The sweep's folder stays, to resume: its trial in flight left no record.
    assert (tmp_path / "sw" / "sweep.toml").exists()
    assert list((tmp_path / "sw" / "trials").iterdir()) == []
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_the_namespace_holds_the_api_only():
    for name in ("np", "os", "csv", "math", "tempfile", "_np"):
        assert name not in dir(ss), name
    for name in ("np", "os", "csv", "tempfile"):
        assert not hasattr(ss, name), name
    assert dir(ss) == sorted(ss.__all__)
    assert all(hasattr(ss, name) for name in ss.__all__)


def test_the_stubs_match_the_extension_module():
    import subprocess
    import sys

    pytest.importorskip("mypy", reason="mypy is not installed: tests/all.sh installs it beside the test extras")
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "stereo_servo._core"], capture_output=True, text=True, cwd="/"
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_steps_counts_the_steps_taken_and_a_frame_names_its_parts():
    sim = ss.Simulator(ss.Scenario.load("grasp-static"), external_view=True)
    assert sim.steps == 0 and sim.max_steps == round(sim.scenario.duration_s / sim.scenario.dt)
    frame = sim.render(external=True, rgb=True)
    left, right, overview, left_rgb, right_rgb = frame
    assert frame.left is left and frame.right is right and frame.overview is overview
    assert frame.left_rgb is left_rgb and frame.right_rgb is right_rgb
    assert left.shape == (480, 640) and overview.shape == (480, 640, 3) and left_rgb.shape == (480, 640, 3)
    plain = sim.render()
    assert len(plain) == 2 and plain.overview is None and plain.left_rgb is None
    for _ in range(3):
        sim.step()
    assert sim.steps == 3
    sim.reset()
    assert sim.steps == 0


def test_a_simulator_warns_what_run_warns(missing_mesh_urdf):
    sc = ss.Scenario.load(
        "free-camera",
        **{"robot.urdf": str(missing_mesh_urdf), "robot.allow_missing_meshes": True, "vision.source": "ideal"},
    )
    with pytest.warns(UserWarning, match="gone.stl"):
        ss.Simulator(sc)
