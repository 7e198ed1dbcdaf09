#!/usr/bin/env bash
# Every test: the Rust suite, then the Python package built from this checkout into a virtual
# environment (.venv, or $STEREO_SERVO_VENV) and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --release

python=${PYTHON:-python3}
venv=${STEREO_SERVO_VENV:-.venv}
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
# Builds the extension with maturin (the same cargo target folder as above), with the test extras.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "./python[test]"
"$venv/bin/python" -m pytest -q python/tests
