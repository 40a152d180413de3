#!/usr/bin/env bash
# Runs the quick preset with `vgl run` and loads its snapshots.pvd with ParaView's pvpython.
# ParaView is not a build dependency (it is large): without pvpython this says so and exits 0.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
vgl="${VGL:-$here/build/bin/vgl}"
if ! command -v pvpython >/dev/null; then
  echo "check_paraview: pvpython not found (apt-get install paraview); skipped"
  exit 0
fi
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
"$vgl" run "$here/presets/quick.json" --out "$out" --quiet
pvpython --force-offscreen-rendering "$here/bench/paraview_load.py" "$out"
