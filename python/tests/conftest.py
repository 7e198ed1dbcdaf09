import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli():
    """The command line built from this checkout (the test command builds it first)."""
    exe = Path(os.environ.get("STEREO_SERVO_BIN", ROOT / "target" / "release" / "stereo-servo"))
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "stereo-servo"], cwd=ROOT, check=True)
    assert exe.exists(), f"no stereo-servo binary at {exe}: run cargo build --release"

    def run(*args, cwd=None):
        out = subprocess.run([str(exe), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        return out

    return run


@pytest.fixture(scope="session")
def measured():
    """Records a figure the README quotes, as this run measured it (one file per figure in
    target/tmp/figures/, beside the Rust tests' own): tests/readme_figures.py, run by the test
    command after pytest, fails when the README no longer says what the tests measure."""
    folder = ROOT / "target" / "tmp" / "figures"

    def record(name, value):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(repr(float(value)) + "\n")

    return record


@pytest.fixture
def missing_mesh_urdf(tmp_path):
    """A rig on its own whose one visual names a mesh that is not there (gone.stl)."""
    path = tmp_path / "rig.urdf"
    path.write_text(
        '<robot name="r"><link name="rig"><visual><geometry><mesh filename="gone.stl"/></geometry></visual></link>'
        '<link name="tcp"/><joint name="t" type="fixed"><parent link="rig"/><child link="tcp"/>'
        '<origin xyz="0 0 0.06"/></joint></robot>'
    )
    return path


def pytest_runtest_logreport(report):
    """A skipped test says so where the test command's log keeps it: appended to
    target/tmp/skipped-checks.txt, which tests/all.sh prints at the end (as the Rust tests' skips)."""
    if report.skipped and report.when in ("setup", "call"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        path = ROOT / "target" / "tmp" / "skipped-checks.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as f:
            f.write(f"{report.nodeid}: {reason}\n")
