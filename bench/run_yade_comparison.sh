#!/usr/bin/env bash
# The same drained cuboid test in vgl and in YADE (Debian package yade), one after the other.
# Usage: bench/run_yade_comparison.sh [N=2000] [RATE=1.0] [MAX_STRAIN=0.05] [SCALING=10]
# vgl runs three times, at YADE's strain rate:
#  - with YADE's time-step safety coefficient (0.5). The two codes define it differently: YADE's
#    GlobalStiffnessTimeStepper takes the stiffness of the contacts per direction, vgl the sum
#    over every candidate pair, so vgl's step comes out about half of YADE's;
#  - with the same time step as YADE (vgl's safety 1.0 gives about YADE's dt: both are printed);
#  - with density scaling SCALING (masses x SCALING, time step x sqrt(SCALING)), reported.
# Writes bench/results/yade-<date>-N.json with every result and curve.
# VGL_REUSE_YADE=bench/results/yade-....json reruns the vgl side only, next to that YADE run.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
N="${1:-2000}"; RATE="${2:-1.0}"; STRAIN="${3:-0.05}"; SCALING="${4:-10}"
command -v yade >/dev/null || { echo "yade is not installed (apt-get install yade)" >&2; exit 1; }
out="$(mktemp -d)"
python3 - "$N" "$RATE" "$STRAIN" "$SCALING" "$out" <<'PY'
import json, sys
n, rate, strain, scaling, out = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
req = {
  "name": f"drained cuboid, {n} grains (YADE comparison)",
  "specimen": {"shape": "cuboid", "width_m": 0.05, "height_m": 0.10, "particles": n,
               "porosity": 0.40, "preparation_friction": 0.1, "seed": 1},
  "material": {"density_kg_m3": 2650, "contact_modulus_pa": 5e7, "stiffness_ratio": 0.5,
               "friction": 0.5, "local_damping": 0.7},
  "test": {"drainage": "drained", "confining_pressure_pa": 100e3,
           "loading": {"type": "monotonic", "axial_strain_rate_per_s": rate, "max_axial_strain": strain}},
  "numerics": {"time_step_safety": 0.5},
  "output": {"record_every_axial_strain": 0.001, "snapshot_axial_strains": []}}
json.dump(req, open(f"{out}/request.json", "w"))
req["numerics"]["time_step_safety"] = 1.0
req["name"] += ", same time step as YADE"
json.dump(req, open(f"{out}/request_same_dt.json", "w"))
req["numerics"]["time_step_safety"] = 0.5
req["name"] = req["name"].replace(", same time step as YADE", "")
req["numerics"]["density_scaling"] = scaling
req["name"] += f", density scaling {scaling:g}"
json.dump(req, open(f"{out}/request_scaled.json", "w"))
PY
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive
./build/bin/vgl run "$out/request.json" --out "$out/vgl" --quiet
./build/bin/vgl run "$out/request_same_dt.json" --out "$out/vgl_same_dt" --quiet
./build/bin/vgl run "$out/request_scaled.json" --out "$out/vgl_scaled" --quiet
if [[ -n "${VGL_REUSE_YADE:-}" ]]; then
  python3 - "$VGL_REUSE_YADE" "$out" <<'PY'
import json, sys
y = json.load(open(sys.argv[1]))["yade"]
with open(f"{sys.argv[2]}/yade_curve.csv", "w") as f:
    for e, q in y.pop("curve"):
        f.write(f"{e},{q}\n")
y["reused_from"] = sys.argv[1]
open(f"{sys.argv[2]}/yade.json", "w").write(json.dumps(y) + "\n")
PY
else
  yade -n -x bench/yade/drained_triaxial.py "$N" "$RATE" "$STRAIN" "$out/yade_curve.csv" 2>/dev/null | grep '^{' > "$out/yade.json"
fi
mkdir -p bench/results
python3 - "$out" "$N" "${VGL_BENCH_TAG:-}" <<'PY'
import csv, json, sys, datetime
out, n, tag = sys.argv[1], sys.argv[2], sys.argv[3]
y = json.loads(open(f"{out}/yade.json").read().strip().splitlines()[-1])
def vgl(folder):
    v = json.load(open(f"{out}/{folder}/result.json"))
    ph = v["cost"]["phases"]
    return {"wall_s_total": v["cost"]["wall_s"],
            "wall_s_preparation_consolidation": ph["preparation"]["wall_s"] + ph["consolidation"]["wall_s"],
            "wall_s_shearing": ph["shearing"]["wall_s"], "steps_total": v["cost"]["steps"],
            "peak_q_pa": v["summary"]["peak_q_pa"], "peak_axial_strain": v["summary"]["peak_axial_strain"],
            "porosity_after_consolidation": v["summary"]["porosity_after_consolidation"],
            "density_scaling": v["request"]["numerics"]["density_scaling"],
            "time_step_safety": v["request"]["numerics"]["time_step_safety"],
            "dt_s": v["cost"].get("time_step_s"),
            "particle_steps_per_s": v["cost"]["particle_steps_per_s"],
            "curve": [[float(r["axial_strain"]), float(r["q_pa"])] for r in csv.DictReader(open(f"{out}/{folder}/curve.csv"))]}
res = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="minutes"),
       "load_average": open("/proc/loadavg").read().split()[:3],
       "vgl": vgl("vgl"), "vgl_same_time_step": vgl("vgl_same_dt"), "vgl_density_scaled": vgl("vgl_scaled"), "yade": y}
res["yade"]["curve"] = [[float(a), float(b)] for a, b in csv.reader(open(f"{out}/yade_curve.csv"))]
for key, label in (("vgl", "same_safety"), ("vgl_same_time_step", "same_time_step"), ("vgl_density_scaled", "density_scaled")):
    res[f"speedup_total_{label}"] = y["wall_s_total"] / res[key]["wall_s_total"]
    res[f"peak_q_ratio_{label}"] = res[key]["peak_q_pa"] / y["peak_q_pa"]
path = f"bench/results/yade-{res['date'][:10]}-{n}{tag}.json"
json.dump(res, open(path, "w"), indent=1)
print(json.dumps({k: v for k, v in res.items() if not isinstance(v, dict)}, indent=2))
PY
