#!/bin/bash
# Preparation, consolidation and the B check of two vgl builds on the same coupled requests,
# back to back: the coupled-undrained-200kpa preset at quality fast, radii 1.1-1.65 mm (scaled
# by the lab with N), porosity 0.42, shearing one record. One JSON line per build and size.
# Usage: bench/preparation_compare.sh BEFORE_VGL AFTER_VGL N... (THREADS, default 2;
# PREPARATION_FRICTION fixes it, so that both builds make the same specimen).
# Run it under the exclusive timing lock: flock -x /tmp/vgl-machine.lock bench/preparation_compare.sh ...
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
before="$1" after="$2"; shift 2
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
uptime
for n in "$@"; do
  python3 - "$here/presets/coupled-undrained-200kpa.json" "$n" "${PREPARATION_FRICTION:-}" > "$work/req.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["request"]
r["quality"] = "fast"
r["specimen"].update(particles=int(sys.argv[2]), radius_min_m=0.0011, radius_max_m=0.00165, porosity=0.42)
if sys.argv[3]: r["specimen"]["preparation_friction"] = float(sys.argv[3])
r["test"]["loading"]["max_axial_strain"] = 1e-4
r["output"] = {"record_every_axial_strain": 1e-4, "snapshot_axial_strains": []}
print(json.dumps(r))
PY
  for which in before after; do
    bin="$before"; [ "$which" = after ] && bin="$after"
    /usr/bin/time -f "%U %S" -o "$work/time" "$bin" run "$work/req.json" --out "$work/$which" --threads "${THREADS:-2}" --quiet
    python3 - "$work/$which/result.json" "$work/time" "$which" "$n" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); cpu = open(sys.argv[2]).read().split()
ph, f, st = r["cost"]["phases"], r["summary"]["fluid"], r["summary"]["state"]
out = {"which": sys.argv[3], "grains": int(sys.argv[4]), "cpu_s": round(float(cpu[0]) + float(cpu[1]), 2)}
for p in ("preparation", "consolidation", "b_check"):
    if p in ph: out[p] = {"steps": ph[p]["steps"], "wall_s": round(ph[p]["wall_s"], 2)}
out.update(specimens=ph["preparation"].get("specimens_made"), porosity=round(st["porosity"], 4),
           k_skel_pa=f["skeleton_bulk_modulus_pa"], b=r["summary"]["skempton_b"], b_theory=f["skempton_b_theory"])
print(json.dumps(out))
PY
  done
done
uptime
