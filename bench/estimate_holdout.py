#!/usr/bin/python3
"""The run-time estimate on requests it was not fitted on (issue 17).

The estimate's constants come from the size grid (bench/whole_test: one specimen, 200 kPa,
1,000-100,000 grains) and the presets. A user asks other things: other sizes and shapes, wide
gradings, other stresses, moduli, frictions and states, the balanced quality. This benchmark
draws such requests from a fixed random seed (the same list every run), runs each (`vgl run`,
one test at a time, one or two threads as drawn) and reads each result.json's cost: the measured
wall time against the up-front estimate (cost.estimate.seconds) and its stated span
(cost.estimate.seconds_range), per phase too. A request whose estimate exceeds --most-s is
left out before it runs (the list's time stays bounded), and so is one the lab refuses (`vgl
validate`); both are counted.

One bench/whole_test record per run (kind "holdout") to DIR/runs.jsonl, so that
`bench/whole_test --check --from DIR` re-estimates them with a later vgl; DIR/holdout.md has the
table docs/benchmarks.md quotes.

    /usr/bin/python3 bench/estimate_holdout.py [--count 24] [--seed 17] [--most-s 60]
                                               [--vgl build/bin/vgl] [--out DIR]
"""
import argparse
import datetime
import importlib.machinery
import importlib.util
import json
import math
import os
import random
import re
import shutil
import statistics
import subprocess
import tempfile

from search_trials import graded_radii

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def load_whole_test():
    """bench/whole_test (a script without a .py name) as a module: its run_vgl and records."""
    loader = importlib.machinery.SourceFileLoader("whole_test", os.path.join(HERE, "whole_test"))
    spec = importlib.util.spec_from_loader("whole_test", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


WATER = {"bulk_modulus_pa": 2.2e9, "viscosity_pa_s": 1e-3, "kozeny_carman_factor": 1.0, "max_bulk_modulus_ratio": 50}


def draw(rng, k):
    """One request as a user of the lab might write it; the ranges are the request contract's
    common ones (docs/request.md), not the grid's."""
    quality = "balanced" if rng.random() < 0.3 else "fast"
    # log-uniform grain counts; the balanced level's slower shearing keeps to the smaller ones
    grains = int(round(math.exp(rng.uniform(math.log(1000), math.log(15000 if quality == "fast" else 5000))), -2))
    shape = "cuboid" if rng.random() < 0.3 else "cylinder"
    side = rng.choice([0.038, 0.05, 0.07, 0.1])
    spec = {"shape": shape, "height_m": round(2 * side, 3), "particles": grains, "seed": rng.randint(1, 1000)}
    spec["diameter_m" if shape == "cylinder" else "width_m"] = side
    if rng.random() < 0.5:  # a grading: the radii's ratio given (the lab grows them to fill the volume)
        ratio = rng.uniform(1.2, 2.5)
        volume = (math.pi / 4 if shape == "cylinder" else 1) * side ** 2 * 2 * side
        # Sized to fit at any target (search_trials.graded_radii). ea83d68's draw (seeds 17 and 18
        # of 2026-12-25) sized them at a solid fraction of 0.58: the lab refused 29 of 35 graded
        # draws as too large.
        smallest, largest = graded_radii(volume, grains, ratio)
        spec["radius_min_m"] = float(f"{smallest:.3g}")
        spec["radius_max_m"] = float(f"{largest:.3g}")
    if rng.random() < 0.35:
        spec["relative_density"] = round(rng.uniform(0.15, 0.85), 2)
        state = f"D_r {spec['relative_density']}"
    else:
        spec["porosity"] = round(rng.uniform(0.395, 0.435), 3)
        state = f"n {spec['porosity']}"
    if "radius_min_m" in spec:
        state += f", r {spec['radius_max_m'] / spec['radius_min_m']:.1f}"
    friction = round(rng.uniform(0.3, 0.7), 2)
    modulus = float(f"{math.exp(rng.uniform(math.log(2e7), math.log(2e8))):.2g}")
    pressure = float(f"{math.exp(rng.uniform(math.log(50e3), math.log(800e3))):.2g}")
    drainage = rng.choices(["drained", "constant_volume", "undrained"], [0.45, 0.25, 0.3])[0]
    strain = rng.choice([0.05, 0.1, 0.15, 0.2])
    req = {
        "name": f"holdout {k}: {grains} grains, {shape}, {drainage}, {pressure / 1e3:.0f} kPa, {quality}",
        "quality": quality,
        "specimen": spec,
        "material": {"density_kg_m3": 2650, "contact_modulus_pa": modulus, "stiffness_ratio": 0.5,
                     "friction": friction, "local_damping": 0.7},
        "test": {"drainage": drainage, "confining_pressure_pa": pressure,
                 "loading": {"type": "monotonic", "max_axial_strain": strain}},
        "output": {"record_every_axial_strain": 0.002, "snapshot_axial_strains": []},
    }
    if drainage == "undrained":
        req["fluid"] = dict(WATER)
        if rng.random() < 0.5:
            req["test"]["b_check"] = {"increment_pa": 10e3}
    threads = rng.choice([1, 2])
    return req, threads, state


def validate(vgl, req, threads):
    """`vgl validate`: (estimated seconds, None) or (None, the lab's refusal)."""
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(req, f)
    try:
        p = subprocess.run([vgl, "validate", f.name, "--threads", str(threads)], capture_output=True, text=True)
    finally:
        os.unlink(f.name)
    if p.returncode != 0:  # the errors, without the summary line that names the temporary file
        lines = [l for l in (p.stderr or p.stdout).splitlines() if l.strip() and not l.startswith(f.name)]
        return None, " ".join(lines)[:300]
    m = re.search(r"estimated (?:at most )?([0-9.e+-]+) s", p.stderr + p.stdout)  # cli's seconds_text
    if not m:
        return None, "no estimate in vgl validate's output"
    return float(m.group(1)), None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(ROOT, "build", "bin", "vgl"))
    ap.add_argument("--count", type=int, default=24, help="requests run, failures included (drawn until this many ran)")
    ap.add_argument("--seed", type=int, default=17, help="the draw's seed: the same list every run")
    ap.add_argument("--most-s", type=float, default=60, help="leave out a request estimated longer than this")
    ap.add_argument("--out")
    a = ap.parse_args()
    wt = load_whole_test()
    out = a.out or os.path.join(HERE, "results", f"estimate-holdout-{datetime.date.today().isoformat()}")
    os.makedirs(out, exist_ok=True)
    rng = random.Random(a.seed)
    rows, refused, too_long = [], [], 0
    with open(os.path.join(out, "runs.jsonl"), "w") as jsonl:
        k = 0
        while len(rows) < a.count and k < 10 * a.count:
            k += 1
            req, threads, state = draw(rng, k)
            est, why = validate(a.vgl, req, threads)
            if why:
                refused.append((req["name"], why))
                continue
            if est > a.most_s:
                too_long += 1
                continue
            folder = os.path.join(out, f"run-{k}")
            recs = wt.run_vgl(a.vgl, req, threads, folder, False)
            shutil.rmtree(folder, ignore_errors=True)
            for rec in recs:
                rec.update(kind="holdout", draw=k, asked_state=state)
                jsonl.write(json.dumps(rec) + "\n")
                jsonl.flush()
                rows.append(rec)
                print(summary_line(rec), flush=True)
    write_table(out, rows, refused, too_long, a)


def summary_line(rec):
    if rec.get("status") != "done":
        return f"draw {rec.get('draw')}: {rec.get('status')} {str(rec.get('error'))[:200]}"
    e = rec["estimate"]
    lo, hi = e["seconds_range"]
    return (f"draw {rec['draw']}: {rec['name']}, {rec['threads']}t: measured {rec['wall_s']:.1f} s, "
            f"estimate {e['seconds']:.1f} s ({lo:.1f}-{hi:.1f}), ratio {e['seconds'] / rec['wall_s']:.2f}")


def phase_ratio(rec, phase):
    """Estimate over measured for one phase (preparation includes its trials' consolidation)."""
    p, e = rec["phases"], rec["estimate"]["phases"]
    measured = p.get(phase, {}).get("wall_s", 0) + (p.get("consolidation", {}).get("wall_s", 0) if phase == "preparation" else 0)
    est = e.get(phase, {}).get("seconds", 0)
    return f"{est / measured:.2f}" if measured > 0.05 and est > 0 else ""


def write_table(out, rows, refused, too_long, a):
    done = [r for r in rows if r.get("status") == "done"]
    lines = [f"Estimate against measured on requests drawn at seed {a.seed} (bench/estimate_holdout.py; "
             f"{len(done)} ran, {too_long} left out as estimated over {a.most_s:g} s, {len(refused)} refused by the lab, "
             f"{len(rows) - len(done)} failed).", "",
             "| draw | grains | shape | drainage | p' kPa | quality | state | threads | measured s | estimate s | "
             "estimate / measured | preparation | b_check | shearing | span s | within |",
             "|---:|---:|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    ratios, inside = [], 0
    for r in done:
        q = r["request"]
        e = r["estimate"]
        lo, hi = e["seconds_range"]
        ratio = e["seconds"] / r["wall_s"]
        ratios.append(ratio)
        within = lo <= r["wall_s"] <= hi
        inside += within
        sp = q["specimen"]
        lines.append(f"| {r['draw']} | {r['grains']} | {sp['shape']} | {q['test']['drainage']} | "
                     f"{(q['test']['confining_pressure_pa'] - q['test'].get('back_pressure_pa', 0)) / 1e3:.0f} | "
                     f"{q['quality']} | {r.get('asked_state', '')} | {r['threads']} | {r['wall_s']:.1f} | {e['seconds']:.1f} | "
                     f"**{ratio:.2f}** | {phase_ratio(r, 'preparation')} | {phase_ratio(r, 'b_check')} | "
                     f"{phase_ratio(r, 'shearing')} | {lo:.1f}-{hi:.1f} | {'yes' if within else '**no**'} |")
    if ratios:
        ratios.sort()
        within20 = sum(1 for x in ratios if 0.8 <= x <= 1.2)
        lines += ["", f"Within 20% by the one figure: **{within20} of {len(ratios)}**; within the stated span: "
                      f"**{inside} of {len(ratios)}**; estimate / measured {ratios[0]:.2f}-{ratios[-1]:.2f}, "
                      f"median {statistics.median(ratios):.2f}."]
    if refused:
        lines += ["", "Refused by the lab (`vgl validate`), not run:", ""]
        lines += [f"- {name}: {why}" for name, why in refused]
    text = "\n".join(lines) + "\n"
    open(os.path.join(out, "holdout.md"), "w").write(text)
    print(text)


if __name__ == "__main__":
    main()
