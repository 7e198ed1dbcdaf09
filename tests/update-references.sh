#!/usr/bin/env bash
# Rewrites the references of one test suite after a change meant to change them, and prints
# what changed: hashes (the list of the adapter it runs on, in tests/references/hashes/), render (the image references of
# tests/references/<backend>/) or dataset (tests/data/dataset-grasp-static/detect.csv).
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  hashes | render | dataset) ;;
  *)
    echo "usage: bash tests/update-references.sh hashes|render|dataset" >&2
    exit 2
    ;;
esac
STEREO_SERVO_UPDATE_REFERENCES=1 cargo test --release --test "$1"
