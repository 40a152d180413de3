#!/usr/bin/python3
"""How often `vgl run`'s look at /proc/loadavg sees a core busy on an idle machine.

`vgl run --threads N` spins at barriers only where N cores are free (cli/main.cpp): it looks five
times, 10 ms apart, at the runnable tasks (/proc/loadavg's fourth field) besides itself. This
takes the same five looks a number of times (--trials) and counts, per trial, the looks that saw
too many tasks for --threads threads on this machine's CPUs. Run it on an idle machine.

    /usr/bin/python3 bench/loadavg_looks.py [--trials 200] [--threads 2]
"""
import argparse
import collections
import os
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    cpus = os.cpu_count()
    busy_looks = collections.Counter()
    for _ in range(args.trials):
        busy = 0
        for look in range(5):
            if look:
                time.sleep(0.01)
            with open("/proc/loadavg") as f:
                running = int(f.read().split()[3].split("/")[0])
            busy += (running - 1) + args.threads > cpus  # this process is one of the running
        busy_looks[busy] += 1
    print(f"{args.trials} trials of five looks, {args.threads} threads on {cpus} CPUs:")
    for k in sorted(busy_looks):
        print(f"  {k} busy looks: {busy_looks[k]} trials")


if __name__ == "__main__":
    main()
