#!/usr/bin/env bash
# The same drained cuboid test in vgl and in YADE (Debian package yade), one after the other.
# Usage: bench/run_yade_comparison.sh [N=2000] [RATE=1.0] [MAX_STRAIN=0.05]
# Writes bench/results/yade-<date>-N.json with both results.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
N="${1:-2000}"; RATE="${2:-1.0}"; STRAIN="${3:-0.05}"
command -v yade >/dev/null || { echo "yade is not installed (apt-get install yade)" >&2; exit 1; }
out="$(mktemp -d)"
python3 - "$N" "$RATE" "$STRAIN" > "$out/request.json" <<'PY'
import json, sys
n, rate, strain = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
print(json.dumps({
  "name": f"drained cuboid, {n} grains (YADE comparison)",
  "specimen": {"shape": "cuboid", "width_m": 0.05, "height_m": 0.10, "particles": n,
               "porosity": 0.40, "preparation_friction": 0.1, "seed": 1},
  "material": {"density_kg_m3": 2650, "contact_modulus_pa": 5e7, "stiffness_ratio": 0.5,
               "friction": 0.5, "local_damping": 0.7},
  "test": {"drainage": "drained", "confining_pressure_pa": 100e3,
           "loading": {"type": "monotonic", "axial_strain_rate_per_s": rate, "max_axial_strain": strain}},
  "numerics": {"time_step_safety": 0.5},
  "output": {"record_every_axial_strain": 0.001, "snapshot_axial_strains": []}}))
PY
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive
./build/bin/vgl run "$out/request.json" --out "$out/vgl" --quiet
yade -n -x bench/yade/drained_triaxial.py "$N" "$RATE" "$STRAIN" 2>/dev/null | grep '^{' > "$out/yade.json"
mkdir -p bench/results
python3 - "$out" "$N" <<'PY'
import json, sys, datetime
out, n = sys.argv[1], sys.argv[2]
v = json.load(open(f"{out}/vgl/result.json"))
y = json.loads(open(f"{out}/yade.json").read().strip().splitlines()[-1])
ph = v["cost"]["phases"]
res = {"date": datetime.date.today().isoformat(),
       "vgl": {"wall_s_total": v["cost"]["wall_s"],
               "wall_s_preparation_consolidation": ph["preparation"]["wall_s"] + ph["consolidation"]["wall_s"],
               "wall_s_shearing": ph["shearing"]["wall_s"], "steps_total": v["cost"]["steps"],
               "peak_q_pa": v["summary"]["peak_q_pa"],
               "porosity_after_consolidation": v["summary"]["porosity_after_consolidation"],
               "particle_steps_per_s": v["cost"]["particle_steps_per_s"]},
       "yade": y}
res["speedup_total"] = y["wall_s_total"] / v["cost"]["wall_s"]
res["peak_q_ratio"] = v["summary"]["peak_q_pa"] / y["peak_q_pa"]
path = f"bench/results/yade-{res['date']}-{n}.json"
json.dump(res, open(path, "w"), indent=2)
print(json.dumps(res, indent=2))
PY
