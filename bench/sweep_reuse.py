#!/usr/bin/python3
"""What a sweep on the server prepares, and how its estimate does (issue 17: reuse in a series).

Starts `vgl serve` on a loopback port with a fresh database and two workers, posts two sweeps of
one grain set and waits for them:
  - over the loading (the axial strain rate): one specimen, prepared once;
  - over the relative density (three states at one stress): the range's ends made once.
Each sweep has grains of its own (seeds 100 and 101), so that it starts from an empty cache.
For each test it prints the specimens made, the range ends among them, whether the specimen was
restored, the wall time and the estimate the server queued it with (POST /api/sweeps, which
counts what the sweep's earlier tests prepare: lab PreparationPlan), and the sweep's total
against the sum of its estimates. One JSON line per test goes to --out.

    /usr/bin/python3 bench/sweep_reuse.py [--grains 2000] [--workers 2] [--out FILE]
"""
import argparse
import json
import os
import socket
import subprocess
import tempfile
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(base, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, headers={"Content-Type": "application/json"},
                                 method="GET" if body is None else "POST")
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.load(r)


def wait_done(base, ids, limit_s):
    t0 = time.time()
    while time.time() - t0 < limit_s:  # bounded: a stuck server ends the benchmark
        views = [call(base, f"/api/tests/{i}") for i in ids]
        if all(v["status"] in ("done", "failed", "cancelled") for v in views):
            return views, time.time() - t0
        time.sleep(0.5)
    raise SystemExit(f"the sweep did not finish in {limit_s} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vgl", default=os.path.join(HERE, "..", "build", "bin", "vgl"))
    ap.add_argument("--grains", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    with open(os.path.join(HERE, "..", "presets", "dense-dilation.json")) as f:
        base_request = json.load(f)["request"]
    base_request["specimen"]["particles"] = a.grains
    base_request["test"]["loading"]["max_axial_strain"] = 0.05
    base_request["output"].pop("snapshot_axial_strains", None)
    sweeps = {
        "loading": [{"path": "test.loading.axial_strain_rate_per_s", "values": [0.5, 0.25]}],
        "relative density": [{"path": "specimen.relative_density", "values": [0.3, 0.6, 0.9]}],
    }
    out = open(a.out, "a") if a.out else None
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        server = subprocess.Popen([a.vgl, "serve", "--port", str(port), "--db", os.path.join(tmp, "vgl.sqlite"),
                                   "--workers", str(a.workers)], stderr=subprocess.DEVNULL)
        base = f"http://127.0.0.1:{port}"
        try:
            for _ in range(100):
                try:
                    call(base, "/api/health")
                    break
                except OSError:
                    time.sleep(0.1)
            print(f"| sweep | test | specimens made | range ends | restored | wall s | queued estimate s |")
            print("|---|---|---:|---:|---|---:|---:|")
            for k, (name, vary) in enumerate(sweeps.items()):
                request = json.loads(json.dumps(base_request))
                request["specimen"]["seed"] = 100 + k  # a grain set of its own: nothing cached yet
                posted = call(base, "/api/sweeps", {"request": request, "vary": vary})
                views, wall = wait_done(base, posted["ids"], 1800)
                total_estimate = 0.0
                for v in views:
                    prep = v["cost"]["phases"]["preparation"]
                    ends = sum(1 for s in prep.get("specimens", []) if s["range_end"])
                    est = (v.get("estimate") or {}).get("seconds") or 0.0
                    total_estimate += est
                    label = v["name"]
                    print(f"| {name} | {label} | {prep['specimens_made']} | {ends} | "
                          f"{'yes' if v['summary']['state']['reused'] else 'no'} | {v['cost']['wall_s']:.1f} | {est:.1f} |")
                    if out:
                        out.write(json.dumps({"sweep": name, "test": label, "specimens_made": prep["specimens_made"],
                                              "range_ends": ends, "reused": v["summary"]["state"]["reused"],
                                              "wall_s": v["cost"]["wall_s"], "estimated_s": est,
                                              "cache_holds": v["cost"]["estimate"].get("cache_holds"),
                                              "workers": a.workers, "grains": a.grains}) + "\n")
                print(f"| {name} | the sweep, submitted to done | | | | {wall:.1f} | {posted['estimate']['seconds']:.1f} "
                      f"(the tests' sum {total_estimate:.1f}; {a.workers} workers) |")
        finally:
            server.terminate()
            server.wait(timeout=30)


if __name__ == "__main__":
    main()
