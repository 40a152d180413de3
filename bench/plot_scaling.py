#!/usr/bin/python3
"""Cost of one engine step against N, log-log, with an O(N) reference line.

    bench/plot_scaling.py [bench/results/engine-DATE.json] [-o docs/img/step_cost_vs_n.png]

Without a results file, the newest bench/results/engine-*.json is used. Needs Debian's
python3-matplotlib (hence /usr/bin/python3).
"""
import argparse
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("results", nargs="?")
    ap.add_argument("-o", "--out", default=os.path.join(here, "..", "docs", "img", "step_cost_vs_n.png"))
    a = ap.parse_args()
    path = a.results or sorted(glob.glob(os.path.join(here, "results", "engine-*.json")))[-1]
    with open(path) as f:
        r = json.load(f)

    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    for threads, marker in ((1, "o"), (2, "s")):
        rows = sorted((e for e in r["engine"] if e["threads"] == threads), key=lambda e: e["n"])
        if not rows:
            continue
        n = [e["n"] for e in rows]
        ms = [1e3 * e["n"] / e["particle_steps_per_s"] for e in rows]
        ax.loglog(n, ms, marker=marker, label=f"vgl, {threads} thread{'s' if threads > 1 else ''}")
    one = sorted((e for e in r["engine"] if e["threads"] == 1), key=lambda e: e["n"])
    if one:
        n0, c0 = one[0]["n"], 1e3 * one[0]["n"] / one[0]["particle_steps_per_s"]
        n1 = one[-1]["n"]
        ax.loglog([n0, n1], [c0, c0 * n1 / n0], "k--", lw=1, label="O(N) through the smallest N")
        target = [1e3 * n / 1e7 for n in (n0, n1)]
        ax.loglog([n0, n1], target, ":", color="grey", lw=1, label="target: 1e7 particle-steps/s")
    # The pairs measured alternately with LIGGGHTS (same minutes, same load): compare these.
    for k, v in enumerate(r.get("vgl_next_to_liggghts", [])):
        ax.loglog([v["n"]], [1e3 * v["n"] / v["particle_steps_per_s"]], "o", mfc="none", mec="C0", ms=8,
                  label="vgl, 1 thread, alternating with LIGGGHTS" if k == 0 else None)
    for lig in r.get("liggghts", []):
        ax.loglog([lig["atoms"]], [1e3 * lig["atoms"] / lig["particle_steps_per_s"]], "r^", ms=8,
                  label="LIGGGHTS 3.8, 1 core" if lig is r["liggghts"][0] else None)
    ax.set_xlabel("grains N")
    ax.set_ylabel("wall time per step (ms)")
    ax.set_title(f"Step cost, settled dense packing ({r['date'][:10]}, load {r['load_average_before'].split()[0]})",
                 fontsize=10)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    fig.savefig(a.out)
    print(f"wrote {a.out} from {path}")


if __name__ == "__main__":
    main()
