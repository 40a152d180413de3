#!/usr/bin/python3
"""The curves the docs show side by side.

    bench/plot_curves.py yade [bench/results/yade-DATE-N.json] [-o docs/img/yade_vs_vgl.png]
    bench/plot_curves.py references [bench/results/references] [-o docs/img/references.png]

yade: q against axial strain for YADE and for vgl (with YADE's numerics, and density-scaled).
references: q (and, undrained, u) against axial strain for every seed and the halved run of
each standard test written by bench/reference. Needs Debian's python3-matplotlib.
"""
import argparse
import csv
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def newest(pattern):
    files = sorted(glob.glob(pattern), key=os.path.getmtime)
    if not files:
        raise SystemExit(f"no file matches {pattern}")
    return files[-1]


def plot_yade(path, out):
    res = json.load(open(path))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for key, label, style in (("yade", "YADE 2023.02a", "k-"),
                              ("vgl", "vgl, YADE's safety coefficient", "C0-"),
                              ("vgl_same_time_step", "vgl, YADE's time step", "C2-"),
                              ("vgl_density_scaled", "vgl, density scaling x%g" % res.get("vgl_density_scaled", {}).get("density_scaling", 0), "C1--")):
        if key not in res:
            continue
        c = res[key]["curve"]
        wall = res[key]["wall_s_total"]
        ax.plot([100 * e for e, _ in c], [q / 1e3 for _, q in c], style, lw=1.2, label=f"{label} ({wall:.0f} s)")
    ax.set_xlabel("axial strain (%)")
    ax.set_ylabel("q (kPa)")
    n = res["yade"]["grains"]
    ax.set_title(f"Drained cuboid, {n} grains, 100 kPa ({res['date'][:10]})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def read_curve(path):
    rows = list(csv.DictReader(open(path)))
    return ([100 * float(r["axial_strain"]) for r in rows], [float(r["q_pa"]) / 1e3 for r in rows],
            [float(r["pore_pressure_pa"]) / 1e3 for r in rows])


def plot_references(folder, out):
    tests = ["drained-100", "drained-400", "undrained-100", "undrained-400"]
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.6))
    for ax, test in zip(axes, tests):
        files = sorted(glob.glob(f"{folder}/{test}-seed*.csv"))
        if not files:
            ax.set_title(f"{test}: not run")
            continue
        for f in files:
            eps, q, u = read_curve(f)
            name = os.path.basename(f)[len(test) + 1:-4]
            halved = name.endswith("halved")
            ax.plot(eps, q, "k--" if halved else "-", lw=1.0, label=f"q, {name}")
            if test.startswith("undrained"):
                ax.plot(eps, u, ":" if not halved else "k:", lw=1.0, label=f"u, {name}")
        ax.set_title(test.replace("-", " ") + " kPa")
        ax.set_xlabel("axial strain (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    axes[0].set_ylabel("kPa")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["yade", "references"])
    ap.add_argument("source", nargs="?")
    ap.add_argument("-o", "--out")
    a = ap.parse_args()
    if a.what == "yade":
        plot_yade(a.source or newest("bench/results/yade-*.json"), a.out or "docs/img/yade_vs_vgl.png")
    else:
        plot_references(a.source or "bench/results/references", a.out or "docs/img/references.png")


if __name__ == "__main__":
    main()
