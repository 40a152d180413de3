#!/usr/bin/python3
"""One request at many seeds: does what it shows hold for the scatter of its grains, not one draw?

Runs `vgl run` on a request (bench/requests/*.json or a preset) at each seed and prints, per
seed: whether it ran (or its error), the specimens its preparation made (and any friction made
twice), the relative density reached, where it cavitated, how far the records' sigma_3 left the
cell pressure (the largest |sigma_3 / test.confining_pressure_pa - 1|, as tests/test_fluid.cpp
reads it) and the cycles to liquefaction. One JSON
line per seed goes to --out.

    /usr/bin/python3 bench/seed_sweep.py REQUEST [--seeds 1-8] [--threads 1] [--out FILE]

The figures it reproduces (docs/benchmarks.md, session 16): bench/requests/cavitation-dense-50kpa.json
(sigma_3 through cavitation) and bench/requests/loose-dr01-wide-grading.json --seeds 23-30 (the
state search's specimens).
"""
import argparse
import csv
import json
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def seeds_of(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def run(vgl, request, seed, threads):
    r = json.loads(json.dumps(request))
    r["specimen"]["seed"] = seed
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "request.json")
        with open(path, "w") as f:
            json.dump(r, f)
        p = subprocess.run([vgl, "run", path, "--out", tmp + "/o", "--threads", str(threads), "--quiet"],
                           capture_output=True, text=True)
        row = {"seed": seed}
        if p.returncode != 0:
            row["error"] = (p.stderr.strip().splitlines() or ["exit " + str(p.returncode)])[-1]
            return row
        with open(tmp + "/o/result.json") as f:
            res = json.load(f)
        with open(tmp + "/o/curve.csv") as f:
            s3 = [float(x["sigma3_pa"]) for x in csv.DictReader(f)]
    s = res["summary"]
    made = res["cost"]["phases"].get("preparation", {}).get("specimens") or []
    frictions = [m["preparation_friction"] for m in made]
    cell = r["test"]["confining_pressure_pa"]
    row.update({
        "specimens": len(made),
        "made_twice": sorted({f for f in frictions if frictions.count(f) > 1}),
        "relative_density": (s.get("state") or {}).get("relative_density"),
        "cavitation_strain": ((s.get("fluid") or {}).get("cavitation") or {}).get("axial_strain"),
        # At constant volume no servo holds sigma_3: nothing to read.
        "sigma3_off": max(abs(x / cell - 1) for x in s3) if s3 and r["test"]["drainage"] != "constant_volume" else None,
        "cycles_to_liquefaction": s.get("cycles_to_liquefaction"),
        "wall_s": res["cost"]["wall_s"],
    })
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("request")
    ap.add_argument("--seeds", default="1-8")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--out")
    args = ap.parse_args()
    with open(args.request) as f:
        request = json.load(f)
    request = request.get("request", request)  # a preset file holds its request
    print("| seed | ran | specimens | made twice | D_r | cavitated at | sigma_3 off | cycles to liquefaction | wall s |")
    print("|---:|---|---:|---|---:|---:|---:|---:|---:|")
    for seed in seeds_of(args.seeds):
        row = run(args.vgl, request, seed, args.threads)
        if args.out:
            with open(args.out, "a") as f:
                f.write(json.dumps(row) + "\n")
        if "error" in row:
            print(f"| {seed} | {row['error'][:120]} | | | | | | | |")
            continue
        fmt = lambda v, p: "" if v is None else f"{v:.{p}f}"
        print(f"| {seed} | yes | {row['specimens']} | {', '.join(f'{x:.4f}' for x in row['made_twice'])} | "
              f"{fmt(row['relative_density'], 3)} | {fmt(row['cavitation_strain'], 4)} | "
              f"{fmt(100 * row['sigma3_off'], 2) + '%' if row['sigma3_off'] is not None else ''} | "
              f"{fmt(row['cycles_to_liquefaction'], 1)} | {row['wall_s']:.1f} |")


if __name__ == "__main__":
    main()
