#!/usr/bin/python3
"""Speed against error: wall time against the error of peak q for each knob of bench/speed_error.

    bench/plot_speed_error.py [bench/results/speed-error-*.jsonl] [-o docs/img/speed_error.png]

Needs Debian's python3-matplotlib (hence /usr/bin/python3).
"""
import argparse
import glob
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("results", nargs="?", default=None)
    ap.add_argument("-o", "--output", default="docs/img/speed_error.png")
    a = ap.parse_args()
    path = a.results or sorted(glob.glob("bench/results/speed-error-*.jsonl"))[-1]
    rows = [json.loads(line) for line in open(path) if line.strip().startswith("{")]
    # CPU time where the sweep has it (a shared machine: wall time is not the cost).
    key = "cpu_s" if any("cpu_s" in r for r in rows) else "wall_s"
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, group in zip(axes, ("drained", "undrained")):
        ref = [r for r in rows if r["group"] == group and "peak_q_error" not in r]
        runs = [r for r in rows if r["group"] == group and "peak_q_error" in r and key in r]
        for r in runs:
            ax.scatter(r[key], 100 * r["peak_q_error"], s=18)
            ax.annotate(r["knob"], (r[key], 100 * r["peak_q_error"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
        if ref and key in ref[0]:
            ax.axvline(ref[0][key], color="grey", lw=0.8, ls="--")
            ax.annotate("reference", (ref[0][key], 0), fontsize=7, rotation=90, va="bottom")
        halved = [r for r in rows if r["group"] == group and r["knob"].startswith("rate and time step halved")]
        if halved:
            ax.axhline(100 * halved[0]["peak_q_error"], color="C3", lw=0.8, ls=":")
            ax.annotate("halved reference", (ax.get_xlim()[0], 100 * halved[0]["peak_q_error"]), fontsize=7, color="C3")
        ax.set_xscale("log")
        ax.set_xlabel("CPU time of the whole test (s, one core)" if key == "cpu_s" else "wall time of the whole test (s, one core)")
        ax.set_ylabel("error of peak q against the reference (%)")
        ax.set_title(f"{group}, {runs[0]['grains'] if runs else '?'} grains")
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Speed against error ({path.split('/')[-1]})", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.output, dpi=110)
    print(a.output)


if __name__ == "__main__":
    main()
