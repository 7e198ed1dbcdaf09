#!/usr/bin/env bash
# Every test: clippy over every target (warnings are errors), the Rust suite, then the Python
# package built from this checkout into a virtual environment (.venv, or $STEREO_SERVO_VENV)
# and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."

if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --all-targets -- -D warnings
else
  echo "clippy is not installed, so the lint step is left out: rustup component add clippy" >&2
fi

skipped=target/tmp/skipped-checks.txt
rm -f "$skipped"
# The figures the tests measure for the README (tests/readme_figures.py reads them at the end).
rm -rf target/tmp/figures
cargo test --release

python=${PYTHON:-python3}
venv=${STEREO_SERVO_VENV:-.venv}
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
# Builds the extension with maturin (the same cargo target folder as above), with the test extras.
echo "building the Python package into $venv (cargo, release; the target folder above is reused) ..." >&2
started=$(date +%s)
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "./python[test]"
echo "built in $(( $(date +%s) - started )) s" >&2
# mypy's stubtest holds the type stubs to the module (python/tests/test_hostile.py); where it
# cannot be installed that test skips and says so.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "mypy>=1.8" \
  || echo "mypy could not be installed: the stub test will skip" >&2
"$venv/bin/python" -m pytest -q python/tests

# Every figure the README quotes, against what produces it: the runs, the tests' measurements
# above, the kept studies in docs/studies/ (the short ones rerun, byte for byte).
"$venv/bin/python" tests/readme_figures.py --rerun short

# Checks that skipped say so here (cargo hides a passing test's stderr).
if [ -s "$skipped" ]; then
  echo "checks skipped in this run ($(wc -l < "$skipped")):" >&2
  sed 's/^/  /' "$skipped" >&2
else
  echo "no check skipped in this run" >&2
fi
