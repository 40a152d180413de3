#!/usr/bin/env python3
"""The Slurm executor end to end, on a one-node cluster started here (tests/slurm/cluster.sh):
a small series submitted, running, done, its curves in the API; one job cancelled; a server
restart while a job runs (re-attached, finished once, not submitted again); one job killed by
Slurm's time limit and reported failed with Slurm's reason.

Usage: test_slurm_executor.py VGL_BINARY SOURCE_DIR. Where Slurm cannot start, the test fails
with Slurm's own error. Every daemon it started is stopped by pid."""
import re
import json, os, signal, subprocess, sys, tempfile, time, urllib.request, urllib.error

VGL, SOURCE = sys.argv[1], sys.argv[2]
CLUSTER = os.path.join(SOURCE, "tests", "slurm", "cluster.sh")
work = tempfile.mkdtemp(prefix="vgl-slurm-")
failures = []
passed = 0


def check(condition, what):
    global passed
    if condition:
        passed += 1
        print("ok:", what)
    else:
        failures.append(what)
        print("FAILED:", what)


def wait_for(predicate, timeout_s, what, every_s=0.2):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every_s)
    raise TimeoutError(f"{what}: not within {timeout_s} s")


class Server:
    def __init__(self, *extra):
        self.log = open(os.path.join(work, "serve.log"), "a")
        self.log_path = self.log.name
        start = os.path.getsize(self.log_path)
        self.proc = subprocess.Popen(
            [VGL, "serve", "--port", "0", "--db", os.path.join(work, "vgl.sqlite"), "--executor", "slurm",
             "--slurm-partition", "vgl", "--shared-dir", os.path.join(work, "shared"), *extra],
            stderr=self.log, stdout=self.log, env=env)

        def port():
            with open(self.log_path) as f:
                f.seek(start)
                for line in f:
                    # a JSON log line: {"msg": "vgl serve: listening on http://HOST:PORT", ...}
                    found = re.search(r"listening on http://[^\s\"]*:(\d+)", line)
                    if found:
                        return int(found.group(1))
            if self.proc.poll() is not None:
                raise RuntimeError("vgl serve exited: " + open(self.log_path).read()[-2000:])
            return None
        self.port = wait_for(port, 20, "vgl serve reports its port")

    def call(self, method, path, body=None):
        data = json.dumps(body).encode() if body is not None else None
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", data=data, method=method,
                                     headers={"Content-Type": "application/json"} if data else {})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")

    def test(self, tid):
        return self.call("GET", f"/api/tests/{tid}")[1]

    def stop(self, sig=signal.SIGTERM):
        self.proc.send_signal(sig)
        self.proc.wait(timeout=30)


def quick(particles=300, strain=0.02, name="slurm quick"):
    with open(os.path.join(SOURCE, "presets", "quick.json")) as f:
        r = json.load(f)["request"]
    r["name"] = name
    r["specimen"]["particles"] = particles
    r["test"]["loading"]["max_axial_strain"] = strain
    return r


def jobs_named(name):
    out = subprocess.run(["squeue", "-h", "-t", "all", "-n", name, "-o", "%i"], env=env, capture_output=True,
                         text=True).stdout.split()
    return out


started = subprocess.run([CLUSTER, "start", os.path.join(work, "cluster")], capture_output=True, text=True)
if started.returncode != 0:
    print(started.stdout, started.stderr)
    print("0 passed, 1 failed")
    sys.exit(1)
env = dict(os.environ, SLURM_CONF=os.path.join(work, "cluster", "slurm.conf"))
server = None
try:
    server = Server()
    # 1. A series of two, through Slurm to done, with its curve in the API.
    body = quick(1000, 0.03)
    body["test"]["confining_pressure_pa"] = [50e3, 100e3]
    status, reply = server.call("POST", "/api/tests", body)
    check(status == 201, f"the series is accepted ({status})")
    ids = reply["ids"]
    seen_running = set()
    phases_seen = set()

    def series_done():
        for tid in ids:
            t = server.test(tid)
            if t["status"] == "running":
                seen_running.add(tid)
                if t["phase"]:
                    phases_seen.add(t["phase"])
            if t["status"] in ("failed", "cancelled"):
                raise RuntimeError(f"test {tid} {t['status']}: {t.get('error')}")
        return all(server.test(tid)["status"] == "done" for tid in ids)
    wait_for(series_done, 180, "the series finishes")
    check(len(seen_running) >= 1, "a test was seen running while its job ran")
    check(len(phases_seen) > 0, f"the job's progress (its phase) reached the API while it ran ({sorted(phases_seen)})")
    for tid in ids:
        t = server.test(tid)
        curve = server.call("GET", f"/api/tests/{tid}/curve")[1]
        rows = curve["data"]["axial_strain"]
        check(len(rows) > 10, f"test {tid}: its curve is in the API ({len(rows)} records)")
        check(t["summary"] and t["cost"].get("executor", {}).get("kind") == "slurm",
              f"test {tid}: summary ingested, cost names the Slurm job")
        snaps = server.call("GET", f"/api/tests/{tid}/snapshots")[1].get("snapshots", [])
        check(len(snaps) >= 1, f"test {tid}: its snapshots were ingested ({len(snaps)})")
        if snaps:
            with urllib.request.urlopen(f"http://127.0.0.1:{server.port}{snaps[-1]['png']}", timeout=60) as r:
                png = r.read()
            check(png[:8] == b"\x89PNG\r\n\x1a\n", f"test {tid}: a snapshot of a Slurm job draws as a PNG")

    # 1b. The jobs share prepared specimens (--shared-dir/specimens): the series' first test again
    # is estimated without its preparation, and its job restores the specimen the first job made.
    again = quick(1000, 0.03)
    again["test"]["confining_pressure_pa"] = 50e3
    status, dry = server.call("POST", "/api/tests?dry_run=true", again)
    holds = dry["tests"][0]["estimate"]["cache_holds"] if status == 200 else dry
    check(holds == "specimen", f"a repeat's dry run finds its specimen in the jobs' shared folder ({status}: {holds})")
    status, reply = server.call("POST", "/api/tests", again)
    aid = reply["id"]
    t = wait_for(lambda: (lambda t: t if t["status"] in ("done", "failed", "cancelled") else None)(server.test(aid)),
                 120, "the repeat finishes")
    first = server.test(ids[0])
    check(t["status"] == "done" and t["summary"]["state"]["reused"] is True
          and t["cost"]["phases"]["preparation"]["steps"] == 0,
          f"the repeat's job restored the specimen another job prepared ({t['status']}, {t.get('error')})")
    check(t["summary"]["state"]["porosity"] == first["summary"]["state"]["porosity"],
          "the restored specimen is the first job's, bit for bit in its porosity")

    # 2. Cancel a running job.
    status, reply = server.call("POST", "/api/tests", quick(3000, 0.15, "slurm cancel"))
    cid = reply["id"]
    wait_for(lambda: server.test(cid)["status"] == "running", 60, "the job to cancel runs")
    status, _ = server.call("DELETE", f"/api/tests/{cid}")
    check(status in (200, 202), f"DELETE of a running Slurm test is accepted ({status})")
    wait_for(lambda: server.test(cid)["status"] == "cancelled", 60, "the cancelled job ends cancelled")
    check(True, "scancel ended the job and the test is cancelled")

    # 3. A restart while a job runs: re-attached, finished once.
    # Long enough to be seen running (1,500 grains to 6% came to done between two polls once the
    # state search's first guess made one specimen instead of two).
    status, reply = server.call("POST", "/api/tests", quick(3000, 0.15, "slurm restart"))
    rid = reply["id"]
    wait_for(lambda: server.test(rid)["status"] == "running", 60, "the job to follow across a restart runs")
    server.stop(signal.SIGKILL)
    server = Server()
    t = wait_for(lambda: (lambda t: t if t["status"] in ("done", "failed") else None)(server.test(rid)), 180,
                 "the re-attached test finishes")
    check(t["status"] == "done", f"the test followed across a restart is done ({t.get('error')})")
    check(len(jobs_named(f"vgl-test-{rid}")) == 1, "its job was submitted once, not again after the restart")
    rows = server.call("GET", f"/api/tests/{rid}/curve")[1]["data"]["axial_strain"]
    check(len(rows) > 10, f"its curve was read again after the restart ({len(rows)} records)")
    server.stop()

    # 4. Slurm's time limit: the job is killed and the test fails with Slurm's reason.
    server = Server("--slurm-time-limit", "1")
    # Long enough on any machine to outlast a one-minute limit (minutes of work at a slow rate).
    long_test = quick(20000, 0.3, "slurm timeout")
    long_test["test"]["loading"]["axial_strain_rate_per_s"] = 0.1
    status, reply = server.call("POST", "/api/tests", long_test)
    tid = reply["id"]
    t = wait_for(lambda: (lambda t: t if t["status"] in ("done", "failed", "cancelled") else None)(server.test(tid)),
                 240, "the job over its time limit ends", every_s=1)
    check(t["status"] == "failed" and "TIMEOUT" in (t.get("error") or ""),
          f"a job killed at its time limit is a failed test naming Slurm's TIMEOUT ({t['status']}: {t.get('error')})")
except Exception as e:  # noqa: BLE001 - report and fail
    failures.append(f"{type(e).__name__}: {e}")
    print("FAILED:", e)
    if server:
        print(open(server.log_path).read()[-3000:])
finally:
    if server and server.proc.poll() is None:
        server.stop()
    subprocess.run([CLUSTER, "stop", os.path.join(work, "cluster")])
print(f"{passed} passed, {len(failures)} failed")
sys.exit(1 if failures else 0)
