#!/usr/bin/env python3
"""The reference table of docs/benchmarks.md, from bench/reference's JSON lines.

    bench/summarise_references.py bench/results/references-*.jsonl

Per standard test: peak q on each seed (the specimen-to-specimen scatter: the spread over the
mean), the halved run's change of peak q and L2 distances (the reference's own error), the
cost, and beside them the chaos floor if a --compare-with run is among the lines.
"""
import json
import statistics
import sys


def main(paths):
    rows = [json.loads(line) for p in paths for line in open(p) if line.strip()]
    tests = sorted({r["test"] for r in rows}, key=lambda t: (t.startswith("undrained"), int(t.split("-")[1])))
    print("| test | peak q per seed (kPa) | seed scatter (max-min)/mean | halved: peak q change | halved: q L2 | halved: u L2 | "
          "wall s per run (steps) | max inertial number |")
    print("|---|---|---|---|---|---|---|---|")
    for t in tests:
        ref = [r for r in rows if r["test"] == t and not r["halved"] and "compared_with" not in r]
        half = [r for r in rows if r["test"] == t and r["halved"]]
        peaks = [r["peak_q_pa"] / 1e3 for r in sorted(ref, key=lambda r: r["seed"])]
        if not peaks:
            continue
        spread = (max(peaks) - min(peaks)) / statistics.mean(peaks)
        h = half[0] if half else None
        walls = ", ".join(f"{r['wall_s']:.0f}" for r in ref)
        steps = ref[0]["steps"]
        inertial = max(r["error_indicators"]["max_inertial_number"] for r in ref)
        print(f"| {t.replace('-', ' ')} kPa | {', '.join(f'{p:.1f}' for p in peaks)} | {100 * spread:.1f}% | "
              + (f"{100 * h['peak_q_change']:+.1f}% | {100 * h['q_l2']:.1f}% | {100 * h['u_l2']:.1f}% | " if h else "- | - | - | ")
              + f"{walls} ({steps:,}) | {inertial:.1e} |")
    chaos = [r for r in rows if "compared_with" in r]
    if chaos:
        print()
        print("| chaos floor: seed 1 rerun, time step x (1 + 1e-6) | peak q change | q L2 | u L2 |")
        print("|---|---|---|---|")
        for r in chaos:
            print(f"| {r['test']} seed {r['seed']} | {100 * r['peak_q_change_vs_compared']:+.1f}% | "
                  f"{100 * r['q_l2_vs_compared']:.1f}% | {100 * r['u_l2_vs_compared']:.1f}% |")


if __name__ == "__main__":
    main(sys.argv[1:])
