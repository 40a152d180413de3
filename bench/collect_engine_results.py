#!/usr/bin/env python3
"""Gathers the raw output of bench/run_engine_bench.sh into one JSON file (bench/results/)."""
import argparse
import json
import os
import platform
import re
import statistics
import subprocess
from datetime import datetime, timezone


def jsonl(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip().startswith("{")]


def cpu_model():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


def liggghts_run(path):
    """The last `run` of a LIGGGHTS log: loop time, steps, atoms and the time split."""
    text = open(path).read()
    loops = list(re.finditer(r"^Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text, re.M))
    if not loops:
        return None
    last = loops[-1]
    seconds, procs, steps, atoms = float(last.group(1)), int(last.group(2)), int(last.group(3)), int(last.group(4))
    split = {}
    for m in re.finditer(r"^(\w+)\s+time \(%\) = ([\d.eE+-]+) \(([\d.eE+-]+)\)", text[last.end():], re.M):
        split[m.group(1).lower()] = float(m.group(3)) / 100.0
        if len(split) >= 6:
            break
    neighs = re.findall(r"^Ave neighs/atom = ([\d.eE+-]+)", text, re.M)
    builds = re.findall(r"^Neighbor list builds = (\d+)", text, re.M)
    return {
        "loop_s": seconds, "procs": procs, "steps": steps, "atoms": atoms,
        "particle_steps_per_s": steps * atoms / seconds,
        "time_fraction": split,
        "neighbours_per_atom": float(neighs[-1]) if neighs else None,
        "neighbour_builds": int(builds[-1]) if builds else None,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--load-before", default="")
    ap.add_argument("--load-after", default="")
    ap.add_argument("--seconds", type=float, default=0)
    a = ap.parse_args()

    engine = jsonl(os.path.join(a.work, "engine.jsonl"))
    kernels = jsonl(os.path.join(a.work, "engine_kernels.jsonl"))
    kernel_ratio = {}
    for n in sorted({e["n"] for e in kernels}):
        by = {k: [e["particle_steps_per_s"] for e in kernels if e["n"] == n and e["kernel"] == k] for k in ("scalar", "avx512")}
        if by["scalar"] and by["avx512"]:
            kernel_ratio[str(n)] = {"scalar": by["scalar"], "avx512": by["avx512"],
                                    "avx512_over_scalar": statistics.median(by["avx512"]) / statistics.median(by["scalar"]),
                                    "bitwise_same": len({e["state_hash"] for e in kernels if e["n"] == n}) == 1}
    vgl_5000 = jsonl(os.path.join(a.work, "vgl_5000.jsonl"))
    lig = [r for r in (liggghts_run(os.path.join(a.work, f"liggghts_{k}.log")) for k in (1, 2, 3)
                       if os.path.exists(os.path.join(a.work, f"liggghts_{k}.log"))) if r]
    comparison = None
    if vgl_5000 and lig:
        ours = statistics.median(r["particle_steps_per_s"] for r in vgl_5000)
        theirs = statistics.median(r["particle_steps_per_s"] for r in lig)
        comparison = {
            "n": 5000,
            "vgl_particle_steps_per_s": [r["particle_steps_per_s"] for r in vgl_5000],
            "liggghts_particle_steps_per_s": [r["particle_steps_per_s"] for r in lig],
            "vgl_median": ours,
            "liggghts_median": theirs,
            "vgl_over_liggghts": ours / theirs,
            "note": "wall clock of the timed steps, one core each, run alternately in one session",
        }
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = ""
    result = {
        "bench": "engine",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "commit": commit,
        "machine": {"nproc": os.cpu_count(), "cpu": cpu_model(), "kernel": platform.release()},
        "load_average_before": a.load_before,
        "load_average_after": a.load_after,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", ""),
        "wall_seconds": a.seconds,
        "engine": engine,
        "engine_active_wait": jsonl(os.path.join(a.work, "engine_active_wait.jsonl")),
        "stage_times": jsonl(os.path.join(a.work, "stages.jsonl")),
        "liggghts": lig,
        "vgl_next_to_liggghts": vgl_5000,
        "comparison": comparison,
        "kernels": kernel_ratio,
    }
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
