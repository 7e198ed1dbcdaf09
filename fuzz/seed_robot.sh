#!/usr/bin/env bash
# Seeds of the `robot` fuzz target (fuzz_targets/robot.rs), from the project's robot descriptions
# and meshes: one byte of format, two of split, the URDF (its meshes as MESH), the mesh's bytes.
set -euo pipefail
export LC_ALL=C
cd "$(dirname "$0")"
out=corpus/robot
mkdir -p "$out"
seed() { # format-byte urdf-file mesh-file name
  local urdf
  urdf=$(sed -E 's#filename="[^"]*\.(stl|obj|dae|STL|OBJ|DAE)"#filename="MESH"#g' "$2")
  local n=${#urdf}
  if (( n > 65535 )); then urdf=${urdf:0:65535}; n=65535; fi
  { printf "\\x$(printf %02x "$1")\\x$(printf %02x $((n & 255)))\\x$(printf %02x $((n >> 8)))"; printf '%s' "$urdf"; cat "$3"; } > "$out/$4"
}
i=0
for mesh in ../assets/ur_style/meshes/*; do
  case "$mesh" in *.stl) f=0;; *.obj) f=1;; *.dae) f=2;; esac
  for urdf in ../assets/ur_style/ur_style.urdf ../tests/data/*.urdf; do
    seed $f "$urdf" "$mesh" "seed-$i"; i=$((i + 1))
  done
done
seed 0 ../assets/prbt.urdf /dev/null "seed-prbt"
echo "wrote $((i + 1)) seeds into fuzz/$out"
