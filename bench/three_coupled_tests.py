#!/usr/bin/python3
"""Issue 17's goal test: the three 10,000-grain coupled undrained tests, whole, with `vgl run`.

bench/requests/coupled-10k-fast.json (the coupled-undrained-200kpa preset with 10,000 grains,
radii 1.1-1.65 mm, fast) and its two friction-0.577 variants at porosity 0.41 and 0.42, to 15%
axial strain. Each round runs the three on each thread count, one after the other; the goal is
15 s on two threads. Prints a markdown table (wall s per round, the phases of the first round,
two threads over one) and writes one JSON line per run to --out.

    /usr/bin/python3 bench/three_coupled_tests.py [--rounds 3] [--threads 2,1] [--wait vgl|passive] [--out FILE]
"""
import argparse
import json
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = ["coupled-10k-fast", "coupled-10k-fast-n41-f0577", "coupled-10k-fast-n42-f0577"]


def run(vgl, name, threads, wait):
    with tempfile.TemporaryDirectory() as tmp:
        with open("/proc/loadavg") as f:
            load = float(f.read().split()[0])
        env = dict(os.environ)  # --wait vgl: as a user gets it (vgl run chooses, cli/main.cpp)
        if wait != "vgl":
            env["OMP_WAIT_POLICY"] = wait
        subprocess.run([vgl, "run", os.path.join(HERE, "requests", name + ".json"), "--out", tmp + "/o",
                        "--threads", str(threads), "--quiet"], check=True, env=env)
        with open(tmp + "/o/result.json") as f:
            res = json.load(f)
    c = res["cost"]
    phases = {k: {"wall_s": v["wall_s"], "steps": v.get("steps"), "stages_s": v.get("stages_s"),
                  "specimens_made": v.get("specimens_made")} for k, v in c["phases"].items()}
    return {"request": name, "threads": threads, "wall_s": c["wall_s"], "load_before": load, "phases": phases,
            "wait_policy": c.get("wait_policy"), "estimate_s": c["estimate"]["seconds"], "machine_factor": c["estimate"].get("machine_factor"),
            "peak_q_pa": res["summary"]["peak_q_pa"], "porosity": res["summary"]["porosity_after_consolidation"],
            "vgl_version": res.get("vgl_version")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", default="2,1", help="thread counts of the first round; later rounds: the first only")
    ap.add_argument("--out", default=None)
    ap.add_argument("--wait", default="vgl", help="vgl (its own choice, as a user gets it), passive or active")
    args = ap.parse_args()
    counts = [int(t) for t in args.threads.split(",")]
    rows = []
    for k in range(args.rounds):
        for threads in counts if k == 0 else counts[:1]:
            for name in TESTS:
                r = dict(run(args.vgl, name, threads, args.wait), round=k + 1)
                rows.append(r)
                if args.out:
                    with open(args.out, "a") as f:
                        f.write(json.dumps(r) + "\n")
    first = counts[0]
    print(f"| test | {first} threads, round 1 (shearing, preparation, consolidation, B check) | "
          + " | ".join(f"{t} thread{'s' if t > 1 else ''}, x" for t in counts[1:])
          + " | later rounds | peak q kPa | estimate / measured |")
    print("|---|---:|" + "---:|" * len(counts[1:]) + "---:|---:|---:|")
    for name in TESTS:
        mine = [r for r in rows if r["request"] == name]
        r1 = next(r for r in mine if r["round"] == 1 and r["threads"] == first)
        p = r1["phases"]
        cells = [f"**{r1['wall_s']:.1f} s** ({p['shearing']['wall_s']:.1f}, {p['preparation']['wall_s']:.1f}, "
                 f"{p['consolidation']['wall_s']:.1f}, {p.get('b_check', {}).get('wall_s', 0):.1f})"]
        for t in counts[1:]:
            o = next(r for r in mine if r["round"] == 1 and r["threads"] == t)
            cells.append(f"{o['wall_s']:.1f} s, x{o['wall_s'] / r1['wall_s']:.2f}")
        later = [f"{r['wall_s']:.1f}" for r in mine if r["round"] > 1]
        cells.append(" / ".join(later) or "")
        cells.append(f"{r1['peak_q_pa'] / 1e3:.1f}")
        cells.append(f"{r1['estimate_s'] / r1['wall_s']:.2f}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    two = [r["wall_s"] for r in rows if r["threads"] == first]
    print(f"\n{first} threads: {min(two):.1f}-{max(two):.1f} s; within 15 s: {sum(w <= 15 for w in two)} of {len(two)}; "
          f"waits: {', '.join(sorted({str(r['wait_policy']) for r in rows}))}")


if __name__ == "__main__":
    main()
