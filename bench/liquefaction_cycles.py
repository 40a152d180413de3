#!/usr/bin/env python3
"""Cycles to liquefaction against the cyclic stress ratio and the relative density.

The run-time estimate of a cyclic test that stops at liquefaction needs the cycles it will run.
This benchmark measures them on the cyclic preset's specimen (presets/cyclic-liquefaction.json:
constant volume, 100 kPa, 5 Hz, masses x100), over a grid of cyclic stress ratios
CSR = q_amp / (2 p'_c), relative densities and seeds, with room for 60 cycles, and fits
    log N_L = a + b log CSR + c D_r
by least squares over the runs that liquefied (a run that did not is censored: it counts only
as "more than 60"). Prints a markdown table and the fit; one JSON line per run to --out.

    bench/liquefaction_cycles.py [--vgl build/bin/vgl] [--jobs 2] [--out FILE]
                                 [--csr 0.12,...] [--dr 0.1,...] [--seeds 4,5] [--particles 1000]
"""
import argparse
import concurrent.futures
import copy
import json
import math
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
PRESET = os.path.join(HERE, "..", "presets", "cyclic-liquefaction.json")


def run_one(vgl, base, csr, dr, seed, particles, pressure, cache):
    r = copy.deepcopy(base)
    r["specimen"]["relative_density"] = dr
    r["specimen"]["seed"] = seed
    r["specimen"]["particles"] = particles
    r["test"]["confining_pressure_pa"] = pressure
    ld = r["test"]["loading"]
    ld["cycles"] = 60
    ld["deviator_amplitude_pa"] = 2 * csr * pressure
    r["output"]["snapshot_axial_strains"] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "request.json")
        with open(path, "w") as f:
            json.dump(r, f)
        cmd = [vgl, "run", path, "--out", os.path.join(tmp, "out"), "--quiet", "--specimen-cache", cache]
        env = dict(os.environ, OMP_WAIT_POLICY=os.environ.get("OMP_WAIT_POLICY", "passive"))
        done = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            with open(os.path.join(tmp, "out", "result.json")) as f:
                res = json.load(f)
        except OSError:
            return {"csr": csr, "dr": dr, "seed": seed, "particles": particles, "pressure_pa": pressure,
                    "error": done.stderr.strip()[-300:]}
    s = res.get("summary", {})
    return {"csr": csr, "dr": dr, "seed": seed, "particles": particles, "pressure_pa": pressure,
            "status": res.get("status"), "cycles_done": s.get("cycles_done"),
            "cycles_to_liquefaction": s.get("cycles_to_liquefaction"),
            "relative_density": (s.get("state") or {}).get("relative_density"),
            "wall_s": res["cost"]["wall_s"], "estimate_s": res["cost"]["estimate"]["seconds"]}


def fit(rows):
    """Least squares of log N_L on (1, log CSR, D_r) over the runs that liquefied."""
    pts = [(math.log(r["csr"]), r["dr"], math.log(r["cycles_to_liquefaction"])) for r in rows
           if r.get("cycles_to_liquefaction")]
    if len(pts) < 4:
        return None
    # normal equations, 3 x 3
    a = [[0.0] * 3 for _ in range(3)]
    y = [0.0] * 3
    for lc, d, ln in pts:
        x = (1.0, lc, d)
        for i in range(3):
            y[i] += x[i] * ln
            for j in range(3):
                a[i][j] += x[i] * x[j]
    # Gauss-Jordan
    m = [a[i] + [y[i]] for i in range(3)]
    for c in range(3):
        p = max(range(c, 3), key=lambda k: abs(m[k][c]))
        m[c], m[p] = m[p], m[c]
        for k in range(3):
            if k != c:
                f = m[k][c] / m[c][c]
                m[k] = [m[k][j] - f * m[c][j] for j in range(4)]
    coef = [m[i][3] / m[i][i] for i in range(3)]
    res = [ln - (coef[0] + coef[1] * lc + coef[2] * d) for lc, d, ln in pts]
    rms = math.sqrt(sum(e * e for e in res) / len(res))
    return {"a": coef[0], "b": coef[1], "c": coef[2], "rms_log": rms, "runs": len(pts)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--csr", default="0.12,0.15,0.18,0.21,0.25,0.30")
    ap.add_argument("--dr", default="0.1,0.3,0.5,0.7")
    ap.add_argument("--seeds", default="4,5")
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--pressure", type=float, default=100e3)
    args = ap.parse_args()
    with open(PRESET) as f:
        base = json.load(f)["request"]
    grid = [(float(c), float(d), int(s)) for c in args.csr.split(",") for d in args.dr.split(",")
            for s in args.seeds.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            futures = [pool.submit(run_one, args.vgl, base, c, d, s, args.particles, args.pressure, cache)
                       for c, d, s in grid]
            for fut in futures:
                rows.append(fut.result())
                if args.out:
                    with open(args.out, "a") as f:
                        f.write(json.dumps(rows[-1]) + "\n")
    print("| CSR | D_r asked | D_r made | seed | cycles to liquefaction | wall s | estimate s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        n = r.get("cycles_to_liquefaction")
        dr_made = r.get("relative_density")
        print(f"| {r['csr']} | {r['dr']} | {dr_made if dr_made is None else round(dr_made, 3)} | {r['seed']} | "
              f"{'> 60' if not n else round(n, 1)} | {r.get('wall_s', float('nan')):.2f} | "
              f"{r.get('estimate_s', float('nan')):.2f} |")
    print("\nfit (log N_L = a + b log CSR + c D_r):", json.dumps(fit(rows)))


if __name__ == "__main__":
    main()
