#!/usr/bin/env python3
"""The `fast` level's step knobs on issue 17's 10,000-grain test: the error each costs and the time it saves.

Runs bench/requests/coupled-10k-fast.json (coupled undrained, and the same specimen dry and
drained) with `vgl run --threads T`: the reference (real masses, 0.25 /s, the level's other
knobs), the request as `fast` fills it, then one `numerics` knob changed at a time (the
eigenvalue safety, the fluid coupling interval) and both together. Every run shears the same
specimen (these knobs start with shearing), so each row's error against the reference is the
knob's: peak q, and the relative L2 distance of the q(eps) and u(eps) curves. Prints a markdown
table, writes one JSON line per run to --out.

    bench/fast_knobs.py [--vgl build/bin/vgl] [--threads 2] [--out FILE] [--lock] [--repeat N]
"""
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from density_scaling import REQUEST, arguments, request_for, run  # noqa: E402

# (label, rate 1/s, density scaling or None for the level's, numerics overrides)
# `fast` before 2026-12-22's change took 0.75 of the eigenvalue bound and a fluid step every 10.
BEFORE = {"eigenvalue_safety": 0.75, "fluid_coupling_interval": 10}
RUNS = [
    ("reference: real masses, 0.25 /s", 0.25, 1.0, {}),
    ("fast before (eigenvalue safety 0.75, interval 10)", 0.5, None, BEFORE),
    ("eigenvalue safety 0.85", 0.5, None, dict(BEFORE, eigenvalue_safety=0.85)),
    ("fluid coupling interval 25", 0.5, None, dict(BEFORE, fluid_coupling_interval=25)),
    ("fast as filled (0.85, 25)", 0.5, None, {}),
]


def curve(rows, column):
    return [(float(r["axial_strain"]), float(r[column])) for r in rows if r.get(column) not in (None, "")]


def l2_distance(a, b):
    """Relative L2 distance of curve a from b (b interpolated at a's strains, within b's range)."""
    if not a or not b:
        return None
    num = den = 0.0
    j = 0
    for x, y in a:
        if x < b[0][0] or x > b[-1][0]:
            continue
        while j + 1 < len(b) and b[j + 1][0] < x:
            j += 1
        x0, y0 = b[j]
        x1, y1 = b[min(j + 1, len(b) - 1)]
        yb = y0 if x1 == x0 else y0 + (y1 - y0) * (x - x0) / (x1 - x0)
        num += (y - yb) ** 2
        den += yb ** 2
    return (num / den) ** 0.5 if den > 0 else None


def main():
    ap = arguments(__doc__)
    ap.add_argument("--repeat", type=int, default=1, help="runs of each knob after the reference (timing noise)")
    args = ap.parse_args()
    with open(REQUEST) as f:
        base = json.load(f)
    out = open(args.out, "w") if args.out else None
    print("| test | knob | shearing steps | shearing s | fluid s | whole test s | peak q kPa | "
          "error in peak q | q L2 | u L2 |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for drainage in args.drainage.split(","):
        ref = None
        for n, (label, rate, scaling, numerics) in enumerate(RUNS):
            if drainage == "drained":
                numerics = {k: v for k, v in numerics.items() if k != "fluid_coupling_interval"}
                if label.startswith("fluid coupling"):
                    continue
            for _ in range(1 if n == 0 else args.repeat):
                req = request_for(base, drainage, rate, scaling)
                req.setdefault("numerics", {}).update(numerics)
                t0 = time.time()
                res, rows = run(args.vgl, req, args.threads, args.lock, with_curve=True)
                s, c = res["summary"], res["cost"]
                q = s["peak_q_pa"]
                qc, uc = curve(rows, "q_pa"), curve(rows, "pore_pressure_pa")
                if ref is None:
                    ref = (q, qc, uc)
                shear = c["phases"]["shearing"]
                row = {
                    "drainage": drainage, "knob": label, "rate_per_s": rate, "numerics": res["request"]["numerics"],
                    "threads": args.threads, "shearing_steps": shear["steps"], "shearing_s": shear["wall_s"],
                    "fluid_s": shear.get("stages_s", {}).get("fluid", 0.0), "wall_s": c["wall_s"],
                    "estimate_s": c["estimate"]["seconds"], "peak_q_pa": q, "peak_q_error": (q - ref[0]) / ref[0],
                    "q_l2": l2_distance(qc, ref[1]), "u_l2": l2_distance(uc, ref[2]),
                    "step_cuts": c.get("step_cuts"), "time_step_s": c.get("time_step_s"),
                    "load": os.getloadavg()[0], "ran_s": time.time() - t0,
                }
                if out:
                    out.write(json.dumps(row) + "\n")
                    out.flush()
                fmt = lambda v: "-" if v is None else f"{100 * v:.1f}%"  # noqa: E731
                print(f"| {drainage} | {label} | {row['shearing_steps']:,} | {row['shearing_s']:.1f} | "
                      f"{row['fluid_s']:.1f} | {row['wall_s']:.1f} | {q / 1e3:.1f} | "
                      f"{100 * row['peak_q_error']:+.1f}% | {fmt(row['q_l2'])} | {fmt(row['u_l2'])} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
