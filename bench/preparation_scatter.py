#!/usr/bin/python3
"""How far a preparation's cost scatters between seeds, against the run-time estimate's model.

A state search makes as many trial specimens as its seed's grains need (a porosity target 1-6
on 600 grains), and a range end (a relative density's e_min, e_max) consolidates for as long as
its packing creeps: neither is known before the grains are made. This benchmark runs the
presets that search (a porosity or a relative density) at many seeds, each to 0.05% axial
strain so that the preparation is nearly all of it, and reads from each result.json the
preparation's steps (growth and consolidation of every specimen made) and the trials, beside
the up-front estimate's (cost.estimate.phases.preparation.steps, specimens_made).

It prints the ratio measured / estimated per preset and, pooled by kind (a porosity search, a
relative density's), its quantiles, from which the estimate's range comes (lab/src/estimate.cpp,
kSearchMostExtraSpecimens and beside it). One JSON line per run to --out, also a bench/whole_test
record: `bench/whole_test --fit --from` it refits the preparation's steps with these specimens.

    /usr/bin/python3 bench/preparation_scatter.py [--vgl build/bin/vgl] [--jobs 2] [--seeds 1-8]
                                                  [--quick-seeds 1-16] [--out FILE]
"""
import argparse
import concurrent.futures
import copy
import json
import os
import subprocess
import tempfile

from seed_sweep import seeds_of  # "1-8,12": seeds 1 to 8 and 12

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")

# (preset, kind); the series' 200 kPa member stands for the series (the same grains at four stresses).
PRESETS = [("quick", "porosity"), ("coupled-undrained-200kpa", "porosity"),
           ("cyclic-liquefaction", "relative density"), ("loose-static-liquefaction", "relative density"),
           ("dense-dilation", "relative density"), ("drained-series", "relative density")]


def preset_request(vgl, name):
    r = json.loads(subprocess.run([vgl, "presets", name], check=True, capture_output=True, text=True).stdout)
    if isinstance(r["test"]["confining_pressure_pa"], list):  # a series: its 200 kPa member
        r["test"]["confining_pressure_pa"] = 200e3
    return r


def short(r, seed):
    r = copy.deepcopy(r)
    r["specimen"]["seed"] = seed
    r["test"]["loading"] = {"type": "monotonic", "max_axial_strain": 0.0005}
    r["output"] = {"record_every_axial_strain": 0.0001}
    return r


def source_commit():
    """The checkout's commit, "+" where its files differ from it (vgl reports no commit)."""
    def git(*args):
        return subprocess.run(["git", "-C", ROOT, *args], capture_output=True, text=True).stdout.strip()
    return git("rev-parse", "--short", "HEAD") + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def run_one(vgl, name, kind, r):
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "request.json")
        with open(path, "w") as f:
            json.dump(r, f)
        p = subprocess.run([vgl, "run", path, "--out", tmp + "/o", "--threads", "1", "--quiet"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            return {"status": "failed", "kind": "preparation-scatter", "preset": name, "search": kind,
                    "seed": r["specimen"]["seed"], "error": p.stderr.strip()[-300:]}
        with open(tmp + "/o/result.json") as f:
            res = json.load(f)
    c = res["cost"]
    prep = c["phases"]["preparation"]
    steps = prep.get("steps", 0) + c["phases"].get("consolidation", {}).get("steps", 0)
    est = c["estimate"]
    # Also a bench/whole_test record (kind "preparation-scatter"): `whole_test --fit --from` this
    # file counts its specimens' steps in the preparation's fit, and nothing else.
    return {"status": "done", "kind": "preparation-scatter", "name": res["request"]["name"], "request": res["request"],
            "threads": 1, "phases": c["phases"], "estimate": est, "pair_kernel": c.get("pair_kernel"),
            "preset": name, "search": kind, "seed": r["specimen"]["seed"], "grains": c["estimate"]["particles"],
            "steps": steps, "estimate_steps": est["phases"]["preparation"]["steps"],
            "specimens": prep.get("specimens_made"), "estimate_specimens": est["specimens_made"],
            "ends": [s["growth_steps"] + s["consolidation_steps"] for s in prep.get("specimens", []) if s["range_end"]],
            "end_porosities": [s["porosity"] for s in prep.get("specimens", []) if s["range_end"]],
            "porosity": res["summary"].get("porosity_after_consolidation"),
            "wall_s": prep["wall_s"] + c["phases"].get("consolidation", {}).get("wall_s", 0),
            "estimate_s": est["phases"]["preparation"]["seconds"], "vgl_version": res.get("vgl_version"),
            "source": SOURCE}


def quantile(xs, q):
    xs = sorted(xs)
    pos = q * (len(xs) - 1)
    k = int(pos)
    return xs[k] if k + 1 >= len(xs) else xs[k] + (pos - k) * (xs[k + 1] - xs[k])


SOURCE = source_commit()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(ROOT, "build", "bin", "vgl"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seeds", default="1-8")
    ap.add_argument("--quick-seeds", default="1-16", help="the 600-grain search scatters most: more seeds")
    ap.add_argument("--series-seeds", default="1-4", help="the 5,000-grain series member costs most: fewer")
    ap.add_argument("--only", default="", help="these presets (comma-separated names; empty: all six)")
    ap.add_argument("--out")
    a = ap.parse_args()
    jobs = []
    for name, kind in PRESETS:
        if a.only and name not in a.only.split(","):
            continue
        r = preset_request(a.vgl, name)
        seeds = a.quick_seeds if name == "quick" else a.series_seeds if name in ("drained-series", "coupled-undrained-200kpa") else a.seeds
        jobs += [(name, kind, short(r, s)) for s in seeds_of(seeds)]
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as ex:
        rows = list(ex.map(lambda j: run_one(a.vgl, *j), jobs))
    if a.out:
        with open(a.out, "w") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
    print("| preset | seed | grains | specimens (estimate) | steps | estimate | measured / estimate | range ends' steps |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for row in rows:
        if "error" in row:
            print(f"| {row['preset']} | {row['seed']} | | | | | {row['error']} | |")
            continue
        print(f"| {row['preset']} | {row['seed']} | {row['grains']} | {row['specimens']} ({row['estimate_specimens']:.2f}) "
              f"| {row['steps']} | {row['estimate_steps']:.0f} | {row['steps'] / row['estimate_steps']:.2f} "
              f"| {', '.join(str(e) for e in row['ends'])} |")
    print()
    print("| kind | runs | min | 5% | median | 95% | max |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for kind in ("porosity", "relative density"):
        xs = [r["steps"] / r["estimate_steps"] for r in rows if r["search"] == kind and "error" not in r]
        if xs:
            print(f"| {kind} | {len(xs)} | {min(xs):.2f} | {quantile(xs, 0.05):.2f} | {quantile(xs, 0.5):.2f} "
                  f"| {quantile(xs, 0.95):.2f} | {max(xs):.2f} |")


if __name__ == "__main__":
    main()
