#!/usr/bin/python3
"""How many trial specimens the state search makes, against the run-time estimate's model.

The estimate counts 1 + c (1,000 / N)^0.5 trials for a porosity target (lab/src/estimate.cpp,
search_trials; c is kSearchExtraSpecimens, read from there). This benchmark runs the search on the quick preset's material (100 kPa, E 50 MPa)
for cuboids (5 x 5 x 10 cm) and cylinders (5 x 10 cm) of 600, 1,000 and 2,000 grains, porosity
targets 0.40-0.44 and two seeds (--seeds), and a 5,000-grain cylinder at 0.395-0.42, or with
--ten-thousand 10,000-grain cylinders at 0.395-0.435 (`vgl run` to 0.05%
strain, so that the preparation is nearly all of it). Prints each search's trials and porosities
and the mean by N beside the model; one JSON line per run to --out.

    /usr/bin/python3 bench/search_trials.py [--vgl build/bin/vgl] [--jobs 2] [--out FILE]
                                            [--modulus E] [--pressure P] [--radius-ratio R]
"""
import argparse
import collections
import concurrent.futures
import copy
import json
import math
import os
import re
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def search_extra_specimens():
    with open(os.path.join(HERE, "..", "lab", "src", "estimate.cpp")) as f:
        return float(re.search(r"kSearchExtraSpecimens = ([0-9.eE+-]+);", f.read()).group(1))


def cases(seeds=(1, 2), ten_thousand=False):
    if ten_thousand:  # the larger specimens, where the first guess was fitted
        return [(10000, "cylinder", target, seeds[0]) for target in (0.395, 0.405, 0.415, 0.425, 0.435)]
    out = [(n, shape, target, seed) for n in (600, 1000, 2000) for shape in ("cuboid", "cylinder")
           for target in (0.40, 0.42, 0.43, 0.44) for seed in seeds]
    return out + [(5000, "cylinder", target, seeds[0]) for target in (0.395, 0.40, 0.42)]


def graded_radii(volume, grains, ratio):
    """(smallest, largest) radius at `ratio`, small enough for `grains` to fit in `volume` at any
    porosity asked (a solid fraction of 0.45 by the mean radius): the lab grows grains to the
    porosity, never shrinks them. bench/estimate_holdout.py draws its gradings with it."""
    mean = (0.45 * volume / grains / (4 / 3 * math.pi)) ** (1 / 3)
    smallest = 2 * mean / (1 + ratio)
    return smallest, ratio * smallest


def one(vgl, base, case, radius_ratio=None):
    n, shape, target, seed = case
    r = copy.deepcopy(base)
    sp = r["specimen"]
    sp.update({"particles": n, "porosity": target, "seed": seed, "shape": shape})
    if shape == "cylinder":
        sp.pop("width_m")
        sp["diameter_m"] = 0.05
    if radius_ratio:
        volume = (math.pi / 4 if shape == "cylinder" else 1) * 0.05 ** 2 * sp["height_m"]
        sp["radius_min_m"], sp["radius_max_m"] = graded_radii(volume, n, radius_ratio)
    r["test"]["loading"]["max_axial_strain"] = 0.0005
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "r.json")
        with open(path, "w") as f:
            json.dump(r, f)
        env = dict(os.environ, OMP_WAIT_POLICY="passive")
        subprocess.run([vgl, "run", path, "--out", tmp + "/o", "--quiet"], env=env, capture_output=True, text=True)
        with open(tmp + "/o/result.json") as f:
            res = json.load(f)
    if "cost" not in res:  # refused (beyond the densest packing) or not reached
        return {"case": case, "error": str(res.get("error", res.get("status")))[:200]}
    prep = res["cost"]["phases"]["preparation"]
    made = prep["specimens"]
    return {"case": case, "trials": len([s for s in made if not s["range_end"]]),
            "porosities": [round(s["porosity"], 4) for s in made],
            "frictions": [round(s["preparation_friction"], 4) for s in made],
            "preparation_s": prep["wall_s"] + res["cost"]["phases"]["consolidation"]["wall_s"],
            "preparation_steps": sum(s["growth_steps"] + s["consolidation_steps"] for s in made)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--seeds", default="1,2", help="the grain sets' seeds (a rule tuned on 1,2 is checked on others)")
    ap.add_argument("--ten-thousand", action="store_true",
                    help="instead: 10,000-grain cylinders at porosity 0.395-0.435, the first seed only")
    ap.add_argument("--modulus", type=float, help="the contact modulus, Pa (quick's 50 MPa unless given)")
    ap.add_argument("--pressure", type=float, help="the confining pressure, Pa (quick's 100 kPa unless given)")
    ap.add_argument("--radius-ratio", type=float, help="a grading: the largest radius over the smallest (quick's 1.5 unless given)")
    args = ap.parse_args()
    with open(os.path.join(HERE, "..", "presets", "quick.json")) as f:
        base = json.load(f)["request"]
    if args.modulus:  # e.g. stiff grains at a low stress: --modulus 2e8 --pressure 100e3 (p'/E 0.0005)
        base["material"]["contact_modulus_pa"] = args.modulus
    if args.pressure:
        base["test"]["confining_pressure_pa"] = args.pressure
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        seeds = tuple(int(v) for v in args.seeds.split(","))
        rows = list(pool.map(lambda c: one(args.vgl, base, c, args.radius_ratio), cases(seeds, args.ten_thousand)))
    if args.out:
        with open(args.out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    print("| grains | shape | target | seed | trials | porosity of each specimen |")
    print("|---:|---|---:|---:|---:|---|")
    by_n = collections.defaultdict(list)
    for r in rows:
        n, shape, target, seed = r["case"]
        if "error" in r:
            print(f"| {n} | {shape} | {target} | {seed} | | {r['error'][:90]} |")
            continue
        by_n[n].append(r["trials"])
        print(f"| {n} | {shape} | {target} | {seed} | {r['trials']} | {', '.join(map(str, r['porosities']))} |")
    print("\n| grains | searches | trials: mean | min-max | the estimate's model |")
    print("|---:|---:|---:|---|---:|")
    extra = search_extra_specimens()
    for n in sorted(by_n):
        t = by_n[n]
        print(f"| {n} | {len(t)} | {sum(t) / len(t):.2f} | {min(t)}-{max(t)} | {1 + extra * math.sqrt(1000 / n):.2f} |")


if __name__ == "__main__":
    main()
