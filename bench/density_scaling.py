#!/usr/bin/env python3
"""Density scaling in shearing against the strain rate: the error each costs and the time it saves.

Runs issue 17's 10,000-grain test (bench/requests/coupled-10k-fast.json: coupled undrained, and
the same specimen dry and drained) with `vgl run --threads T`:
  - the real masses at 0.25 /s (the reference), 0.5 /s (the request's rate), 1 and 2 /s;
  - at 0.5 /s with the grains' masses x 3.58 (what `fast` fills), x 8 and x 14.3 in shearing.
Every run shears the same specimen (density scaling starts with shearing), so each row's error
in peak q against the reference is the knob's own. Prints a markdown table, writes one JSON
line per run to --out.

    bench/density_scaling.py [--vgl build/bin/vgl] [--threads 2] [--out FILE] [--lock]
"""
import argparse
import copy
import csv
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REQUEST = os.path.join(HERE, "requests", "coupled-10k-fast.json")
LOCK = "/tmp/vgl-machine.lock"

# (label, rate 1/s, density scaling or None for the quality level's)
RUNS = [
    ("reference: real masses, 0.25 /s", 0.25, 1.0),
    ("real masses, 0.5 /s (the rate asked)", 0.5, 1.0),
    ("real masses, 1 /s", 1.0, 1.0),
    ("real masses, 2 /s", 2.0, 1.0),
    ("0.5 /s, masses x fast's (filled)", 0.5, None),
    ("0.5 /s, masses x 8", 0.5, 8.0),
    ("0.5 /s, masses x 14.3", 0.5, 14.3),
]


def request_for(base, drainage, rate, scaling):
    r = copy.deepcopy(base)
    r["test"]["loading"]["axial_strain_rate_per_s"] = rate
    r["output"]["snapshot_axial_strains"] = []
    if scaling is not None:
        r.setdefault("numerics", {})["density_scaling"] = scaling
    if drainage == "drained":
        r["test"]["drainage"] = "drained"
        r.pop("fluid", None)
        r["test"].pop("b_check", None)
    return r


def run(vgl, request, threads, lock, with_curve=False):
    """One `vgl run`: its result.json, and with `with_curve` also curve.csv's rows."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "request.json")
        with open(path, "w") as f:
            json.dump(request, f)
        cmd = [vgl, "run", path, "--out", os.path.join(tmp, "out"), "--threads", str(threads), "--quiet"]
        if lock:
            cmd = ["flock", "-x", LOCK] + cmd
        env = dict(os.environ, OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "passive"))
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
        with open(os.path.join(tmp, "out", "result.json")) as f:
            res = json.load(f)
        if not with_curve:
            return res
        with open(os.path.join(tmp, "out", "curve.csv")) as f:
            return res, list(csv.DictReader(f))


def arguments(doc):
    """The options both benchmarks of issue 17's test take."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--lock", action="store_true", help="each run in the exclusive timing lock")
    ap.add_argument("--drainage", default="undrained,drained")
    return ap


def main():
    ap = arguments(__doc__)
    args = ap.parse_args()
    with open(REQUEST) as f:
        base = json.load(f)
    out = open(args.out, "w") if args.out else None
    print("| test | knob | density scaling | shearing steps | shearing s | whole test s | peak q kPa | "
          "error in peak q | max inertial number |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for drainage in args.drainage.split(","):
        ref_q = None
        for label, rate, scaling in RUNS:
            t0 = time.time()
            res = run(args.vgl, request_for(base, drainage, rate, scaling), args.threads, args.lock)
            s, c = res["summary"], res["cost"]
            q = s["peak_q_pa"]
            if ref_q is None:
                ref_q = q
            row = {
                "drainage": drainage, "knob": label, "rate_per_s": rate,
                "density_scaling": res["request"]["numerics"]["density_scaling"],
                "threads": args.threads, "shearing_steps": c["phases"]["shearing"]["steps"],
                "shearing_s": c["phases"]["shearing"]["wall_s"], "wall_s": c["wall_s"],
                "estimate_s": c["estimate"]["seconds"], "peak_q_pa": q,
                "peak_q_error": (q - ref_q) / ref_q,
                "max_inertial_number": s["error_indicators"]["max_inertial_number"],
                "porosity_after_consolidation": s["porosity_after_consolidation"],
                "load": os.getloadavg()[0], "ran_s": time.time() - t0,
            }
            if out:
                out.write(json.dumps(row) + "\n")
                out.flush()
            print(f"| {drainage} | {label} | {row['density_scaling']:.2f} | {row['shearing_steps']:,} | "
                  f"{row['shearing_s']:.1f} | {row['wall_s']:.1f} | {q / 1e3:.1f} | "
                  f"{100 * row['peak_q_error']:+.1f}% | {row['max_inertial_number']:.2e} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
