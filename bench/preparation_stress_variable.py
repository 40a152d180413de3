#!/usr/bin/python3
"""Which stress variable sets a preparation's steps: p' alone, or p' over the contact modulus?

Reads every specimen made (result.json's cost.phases.preparation.specimens, kept in
runs.jsonl files), and fits log(steps) = a + b log(N / 10,000) + c log(s) by least squares for
each kind (a trial, the densest range end, the loosest), once with s = p' / 200 kPa and once
with s = (p' / E) / (200 kPa / 50 MPa), the run-time estimate's stress_ratio since 2026-12-25
(lab/src/estimate.cpp). Prints each fit's coefficients and rms error of log(steps); trials given
up early are left out, repeats are counted.

    /usr/bin/python3 bench/preparation_stress_variable.py RUNS.jsonl [RUNS.jsonl ...]
"""
import json
import math
import os
import sys

import numpy as np


def specimens(paths):
    for path in paths:
        if not os.path.exists(path):
            print(f"({path}: not there, left out)", file=sys.stderr)
            continue
        for line in open(path):
            r = json.loads(line)
            if r.get("status") != "done" or "phases" not in r:
                continue
            q = r["request"]
            modulus = q["material"].get("contact_modulus_pa")
            if not modulus:  # per-particle stiffness: no modulus
                continue
            p = q["test"]["confining_pressure_pa"] - q["test"].get("back_pressure_pa", 0)
            for s in r["phases"]["preparation"].get("specimens", []):
                if s["given_up"]:
                    continue
                kind = ("densest end" if s["preparation_friction"] == 0 else "loosest end") if s["range_end"] else "trial"
                yield kind, r["grains"], p, modulus, s["growth_steps"] + s["consolidation_steps"]


def fit(rows, with_modulus):
    x = np.array([[1, math.log(n / 1e4), math.log(p / e / (200e3 / 5e7) if with_modulus else p / 200e3)]
                  for _, n, p, e, _ in rows])
    y = np.array([math.log(steps) for *_, steps in rows])
    coef = np.linalg.lstsq(x, y, rcond=None)[0]
    return coef, float(np.sqrt(np.mean((x @ coef - y) ** 2)))


def main():
    rows = list(specimens(sys.argv[1:]))
    print("| kind | specimens | p' alone: rms of log (slopes in N, p') | p'/E: rms of log (slopes in N, p'/E) |")
    print("|---|---:|---|---|")
    for kind in ("trial", "densest end", "loosest end"):
        sel = [r for r in rows if r[0] == kind]
        if len(sel) < 4:
            continue
        (c0, e0), (c1, e1) = fit(sel, False), fit(sel, True)
        print(f"| {kind} | {len(sel)} | {e0:.3f} ({c0[1]:+.2f}, {c0[2]:+.2f}) | {e1:.3f} ({c1[1]:+.2f}, {c1[2]:+.2f}) |")


if __name__ == "__main__":
    main()
