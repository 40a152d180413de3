#!/usr/bin/python3
"""The state search's first guess: how far trial specimens lie from the typical porosity curve.

Reads every trial specimen that the stored whole-test runs made (result.json's
cost.phases.preparation.specimens, kept in bench/results/**/runs.jsonl), and fits the offset of
its porosity from lab/src/specimen.cpp's typical curve at the same preparation friction:

    n - typical(x) = c + beta * (A / V) d + gamma * p' / E

with A / V the specimen's wall area over its volume (4 / side + 2 / height), d the number-mean
grain diameter and p' / E the effective stress over the contact modulus. The range's ends (no
friction, the loosest) are left out: they are always made in full. Trials given up early hold an
estimated porosity and weigh 0.3. Prints the coefficients (specimen.cpp's kOffset* constants),
each specimen's error from the typical curve and from the fitted one, and how many land within
the search's tolerance (0.003).

    /usr/bin/python3 bench/first_guess.py [RUNS.jsonl or folders ...]
"""
import glob
import json
import os
import re
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TYPICAL = [(0.0, 0.385), (0.45, 0.395), (0.83, 0.44), (1 / 1.1, 0.45)]  # specimen.cpp: (axis, porosity)
TOLERANCE = 0.003


def typical(x):
    k = 1
    while k + 1 < len(TYPICAL) and x > TYPICAL[k][0]:
        k += 1
    (x0, n0), (x1, n1) = TYPICAL[k - 1], TYPICAL[k]
    return n0 + (x - x0) * (n1 - n0) / (x1 - x0)


def files(args):
    if not args:
        args = [os.path.join(HERE, "results")]
    for a in args:
        if os.path.isdir(a):
            yield from glob.glob(os.path.join(a, "**", "*.jsonl"), recursive=True)
        else:
            yield a


def trials(paths):
    seen = set()
    for path in paths:
        for line in open(path):
            try:
                r = json.loads(line)
                made = r["phases"]["preparation"]["specimens"]
                req = r["request"]
                s, m, t = req["specimen"], req["material"], req["test"]
            except (ValueError, KeyError, TypeError):
                continue
            if not made or s.get("gradation") or not m.get("contact_modulus_pa"):
                continue
            side = s["diameter_m"] if s["shape"] == "cylinder" else s["width_m"]
            wall_share = (4 / side + 2 / s["height_m"]) * (s["radius_min_m"] + s["radius_max_m"])
            stress = (t["confining_pressure_pa"] - t.get("back_pressure_pa", 0)) / m["contact_modulus_pa"]
            for sp in made:
                if sp["range_end"]:
                    continue
                mu = sp["preparation_friction"]
                key = (round(wall_share, 4), round(stress, 6), round(mu, 4), round(sp["porosity"], 4))
                if key in seen:
                    continue
                seen.add(key)
                yield {"x": mu / (mu + 0.1), "wall_share": wall_share, "stress": stress, "porosity": sp["porosity"],
                       "given_up": sp["given_up"], "grains": r["grains"], "shape": s["shape"],
                       "radius_ratio": s["radius_max_m"] / s["radius_min_m"]}


def main():
    pts = list(trials(files(sys.argv[1:])))
    if len(pts) < 4:
        print("fewer than 4 trial specimens found")
        return 1
    a = np.array([[1.0, p["wall_share"], p["stress"]] for p in pts])
    y = np.array([p["porosity"] - typical(p["x"]) for p in pts])
    w = np.array([0.3 if p["given_up"] else 1.0 for p in pts])
    coef = np.linalg.lstsq(a * w[:, None], y * w, rcond=None)[0]
    fit = a @ coef
    print("| shape | grains | (A/V) d | p'/E | axis x | porosity | typical curve's error | fitted curve's error |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for p, yy, ff in sorted(zip(pts, y, fit), key=lambda t: (t[0]["shape"], t[0]["grains"], t[0]["x"])):
        print(f"| {p['shape']} | {p['grains']:,} | {p['wall_share']:.3f} | {p['stress']:.4f} | {p['x']:.3f} | "
              f"{p['porosity']:.4f}{' (given up)' if p['given_up'] else ''} | {-yy:+.4f} | {ff - yy:+.4f} |")
    print()
    print(f"kOffsetAt0 = {coef[0]:.5f}, kOffsetPerWallShare = {coef[1]:.4f}, kOffsetPerStressOverModulus = {coef[2]:.3g}")
    print(f"{len(pts)} trials; rms error: typical curve {np.sqrt(np.mean(y ** 2)):.4f}, fitted "
          f"{np.sqrt(np.mean((fit - y) ** 2)):.4f}; within {TOLERANCE}: typical {np.mean(np.abs(y) <= TOLERANCE):.0%}, "
          f"fitted {np.mean(np.abs(fit - y) <= TOLERANCE):.0%}")
    grading(pts, y, w)
    return 0


def specimen_constants():
    """typical_offset's constants as lab/src/specimen.cpp has them."""
    text = open(os.path.join(HERE, "..", "lab", "src", "specimen.cpp")).read()
    return {name: float(re.search(name + r" = ([-\d.e+]+)", text).group(1))
            for name in ("kOffsetAt0", "kOffsetPerWallShare", "kOffsetPerStressOverModulus")}


def grading(pts, y, w):
    """The grading term alone, the other three as specimen.cpp has them (its stress term held above
    p'/E 0.008): kOffsetPerRatioAboveTypical per unit of radius ratio above 1.5, held at 2.5."""
    c = specimen_constants()
    code = np.array([c["kOffsetAt0"] + c["kOffsetPerWallShare"] * p["wall_share"]
                     + c["kOffsetPerStressOverModulus"] * min(p["stress"], 0.008) for p in pts])
    above = np.array([max(0.0, min(p["radius_ratio"], 2.5) - 1.5) for p in pts])
    if not above.any():
        print("no trial with a radius ratio above 1.5: no grading term")
        return
    d = float(np.sum(w * w * above * (y - code)) / np.sum(w * w * above * above))
    print()
    print("| radius ratio | trials | mean error without the term | within | with it | within |")
    print("|---|---:|---:|---:|---:|---:|")
    for lo, hi in ((1.0, 1.45), (1.45, 1.55), (1.55, 1.9), (1.9, 10)):
        sel = [i for i, p in enumerate(pts) if lo <= p["radius_ratio"] < hi]
        if sel:
            e0, e1 = (code - y)[sel], (code + d * above - y)[sel]
            print(f"| {lo}-{hi} | {len(sel)} | {e0.mean():+.4f} | {np.mean(np.abs(e0) <= TOLERANCE):.0%} | "
                  f"{e1.mean():+.4f} | {np.mean(np.abs(e1) <= TOLERANCE):.0%} |")
    print(f"\nkOffsetPerRatioAboveTypical = {d:.4f}")


if __name__ == "__main__":
    sys.exit(main())
