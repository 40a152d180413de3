#!/usr/bin/python3
"""The state search's step from one point, replayed on measured curves (issue 17, session 15).

Reads bench/search_trials.py's runs (each search's preparation frictions and the porosities they
gave). For every search with two trials or more away from the range's ends, it takes the first
trial as the one known point and asks where a step rule would put the second, then reads the
porosity there off that search's own measured points (piecewise linear, extended along the end
segments). Rules: the typical curve moved through the point (lab/src/specimen.cpp before session
15), a straight line at a fixed slope, and the curve step capped by such a line (`step_from`,
kLeastSearchSlope). Prints, per rule, how many second trials land within the search's tolerance
(0.003) and the median and largest miss. A replay, not a run: the porosity at a friction
scatters (by about 0.004 on 600 grains), so `bench/search_trials.py` with each binary is the
measurement; this shows why a rule should help.

    /usr/bin/python3 bench/search_step_replay.py [RUNS.jsonl ...]
"""
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TYPICAL = [(0.0, 0.385), (0.45, 0.395), (0.83, 0.44), (1 / 1.1, 0.45)]  # specimen.cpp: (axis, porosity)
TOLERANCE = 0.003
X_LO, X_HI = 0.0, 1 / 1.1  # the axis at no friction and at the loosest (friction 1)


def axis_of(mu):
    return mu / (mu + 0.1)


def segment(v, by_porosity):
    k = 1
    while k + 1 < len(TYPICAL) and v > TYPICAL[k][1 if by_porosity else 0]:
        k += 1
    return TYPICAL[k - 1], TYPICAL[k]


def typical_axis(n):
    (x0, n0), (x1, n1) = segment(n, True)
    return x0 + (n - n0) * (x1 - x0) / (n1 - n0)


def typical_porosity(x):
    (x0, n0), (x1, n1) = segment(x, False)
    return n0 + (x - x0) * (n1 - n0) / (x1 - x0)


def curve_step(x, n, target):
    return typical_axis(target + typical_porosity(x) - n)


def capped(slope):
    def rule(x, n, target):
        most = abs(target - n) / slope
        return min(max(curve_step(x, n, target), x - most), x + most)
    return rule


def line(slope):
    return lambda x, n, target: x + (target - n) / slope


def measured_at(points, x):
    xs, ns = [p[0] for p in points], [p[1] for p in points]
    if x <= xs[0]:
        return ns[0] + (x - xs[0]) * (ns[1] - ns[0]) / (xs[1] - xs[0])
    if x >= xs[-1]:
        return ns[-1] + (x - xs[-1]) * (ns[-1] - ns[-2]) / (xs[-1] - xs[-2])
    return float(np.interp(x, xs, ns))


def searches(paths):
    for path in paths:
        for text in open(path):
            r = json.loads(text)
            if "frictions" not in r:
                continue
            points = sorted((axis_of(mu), n) for mu, n in zip(r["frictions"], r["porosities"]))
            inner = [(axis_of(mu), n) for mu, n in zip(r["frictions"], r["porosities"]) if mu not in (0.0, 1.0)]
            if len(inner) >= 2:
                yield r["case"], r["case"][2], inner[0], points


def main():
    paths = sys.argv[1:] or [os.path.join(HERE, "results", "search-trials-2026-12-22", "runs.jsonl")]
    found = list(searches(paths))
    rules = {"the typical curve moved through the point": curve_step}
    for slope in (0.06, 0.08, 0.10):
        rules[f"a straight line at slope {slope}"] = line(slope)
    for slope in (0.0715, 0.08, 0.09):
        rules[f"the curve step, no further than slope {slope}"] = capped(slope)
    print(f"{len(found)} searches with two trials or more (from {', '.join(paths)})\n")
    print("| rule | second trial within the tolerance | median miss | largest miss |")
    print("|---|---:|---:|---:|")
    for name, rule in rules.items():
        misses = []
        for _, target, (x, n), points in found:
            x2 = min(max(rule(x, n, target), X_LO), X_HI)
            misses.append(abs(measured_at(points, x2) - target))
        within = sum(m <= TOLERANCE for m in misses)
        print(f"| {name} | {within} of {len(misses)} | {np.median(misses):.4f} | {max(misses):.4f} |")


if __name__ == "__main__":
    main()
