#!/usr/bin/python3
"""Processes that share a specimen folder (a Slurm job array's tasks, a cluster's jobs): what they
prepare, and what it costs them (issue 17: reuse across processes).

Runs K `vgl run` processes at once, one engine thread each, on K tests of one specimen (a sweep
over the axial strain rate of one grain set), as a job array's tasks on one node would run:
  - apart: each with a specimen folder of its own (before session 15, every task prepared);
  - shared: all with one folder (`--specimen-cache`): the first claims the preparation (an flock
    on its lock file), the others wait for it and restore the specimen.
Prints, for each way, the wall time to the last test, the CPU seconds of all processes
(getrusage of the children), the specimens prepared and restored, and each test's summary
porosity (the same specimen: the same porosity). One JSON line per way goes to --out.

    /usr/bin/python3 bench/array_reuse.py [--grains 2000] [--tasks 2,4] [--out FILE]
"""
import argparse
import json
import os
import resource
import subprocess
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
VGL = os.path.join(HERE, "..", "build", "bin", "vgl")


def preset_request():
    preset = json.loads(subprocess.run([VGL, "presets", "dense-dilation"], capture_output=True, text=True,
                                       check=True).stdout)
    return preset.get("request", preset)


def request(base, grains, rate):
    r = json.loads(json.dumps(base))
    r["specimen"]["particles"] = grains
    r["specimen"]["seed"] = 300 + grains  # grains of its own: no cache of another run holds them
    r["test"]["loading"]["max_axial_strain"] = 0.05
    r["test"]["loading"]["axial_strain_rate_per_s"] = rate
    r["output"] = {"record_every_axial_strain": 0.001}
    return r


def run_way(work, base, grains, tasks, shared):
    folder = os.path.join(work, f"{'shared' if shared else 'apart'}-{tasks}")
    os.makedirs(folder)
    procs = []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.time()
    for k in range(tasks):
        spec = os.path.join(folder, f"{k}.json")
        with open(spec, "w") as f:
            json.dump(request(base, grains, 1.0 / (1 + k)), f)
        cache = os.path.join(folder, "specimens" if shared else f"specimens-{k}")
        procs.append(subprocess.Popen([VGL, "run", spec, "--out", os.path.join(folder, f"out-{k}"), "--threads", "1",
                                       "--quiet", "--specimen-cache", cache]))
    for p in procs:
        if p.wait(timeout=1800) != 0:  # bounded: a stuck run ends the benchmark
            raise SystemExit(f"a vgl run failed ({p.returncode})")
    wall = time.time() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    results = [json.load(open(os.path.join(folder, f"out-{k}", "result.json"))) for k in range(tasks)]
    restored = sum(1 for r in results if r["summary"]["state"]["reused"])
    return {"tasks": tasks, "grains": grains, "folder": "shared" if shared else "apart", "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2), "prepared": tasks - restored, "restored": restored,
            "specimens_made": sum(r["cost"]["phases"]["preparation"].get("specimens_made", 0) for r in results),
            "test_wall_s": [round(r["cost"]["wall_s"], 2) for r in results],
            "porosity": sorted({r["summary"]["state"]["porosity"] for r in results})}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grains", type=int, default=2000)
    ap.add_argument("--tasks", default="2,4")
    ap.add_argument("--out")
    a = ap.parse_args()
    rows = []
    base = preset_request()
    with tempfile.TemporaryDirectory(prefix="vgl-array-reuse-") as work:
        for tasks in [int(t) for t in a.tasks.split(",")]:
            for shared in (False, True):
                row = run_way(work, base, a.grains, tasks, shared)
                rows.append(row)
                print(f"{row['tasks']} tasks, {row['folder']:6s}: wall {row['wall_s']:7.2f} s, CPU {row['cpu_s']:7.2f} s, "
                      f"prepared {row['prepared']}, restored {row['restored']}, specimens made "
                      f"{row['specimens_made']}, each test {row['test_wall_s']} s, porosity {row['porosity']}",
                      flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
