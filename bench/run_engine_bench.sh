#!/usr/bin/env bash
# The engine benchmark and its LIGGGHTS counterpart, one after the other, on this machine.
# Writes bench/results/engine-<date>.json (and the raw output under build/bench/).
#
#   bench/run_engine_bench.sh            # every N (1000 ... 50000), 1 and 2 threads: ~5-10 min
#   bench/run_engine_bench.sh --quick    # N = 1000, 5000 only
#
# OpenMP threads wait passively (OMP_WAIT_POLICY=passive, unless set): on a machine whose cores
# other processes also use, spinning threads wait a whole time slice at every barrier. One
# short run at N=5000 on 2 threads with the default (spinning) policy shows the difference.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
build=${VGL_BUILD_DIR:-build}
ns=1000,2000,5000,10000,20000,50000
stage_ns=1000,5000,50000
[[ "${1:-}" == "--quick" ]] && ns=1000,5000 && stage_ns=5000
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}

[[ -f "$build/build.ninja" || -f "$build/Makefile" ]] || cmake --preset ci
cmake --build "$build" --target engine_throughput engine_stage_times
command -v liggghts >/dev/null || { echo "liggghts not found: apt-get install liggghts" >&2; exit 1; }

work=$build/bench
mkdir -p "$work" bench/results
rm -f "$work"/*.jsonl "$work"/liggghts_*.log
tag=${VGL_BENCH_TAG:-}  # bench/run_all.sh --quick sets -quick: its files do not replace the full run's
out=bench/results/engine-$(date -u +%Y-%m-%d)$tag.json
load_before=$(cat /proc/loadavg)
t0=$(date +%s)

echo "== vgl: N = $ns, 1 and 2 threads (OMP_WAIT_POLICY=$OMP_WAIT_POLICY)" >&2
"$build/bin/engine_throughput" --n "$ns" --threads 1,2 --write-packing "$work" | tee "$work/engine.jsonl"

echo "== vgl: the scalar kernels beside the AVX-512 ones, N = $stage_ns, 1 thread each, at the same time" >&2
# Both at once, pinned to the two vCPUs and swapped in the second round: this machine's speed
# drifts by tens of percent within minutes, so one after the other would compare two machines.
for r in 1 2; do
  cs=$(( r - 1 )); cv=$(( 2 - r ))
  taskset -c $cs "$build/bin/engine_throughput" --n "$stage_ns" --threads 1 --repeats 2 --kernel scalar >> "$work/engine_kernels.jsonl" &
  taskset -c $cv "$build/bin/engine_throughput" --n "$stage_ns" --threads 1 --repeats 2 --kernel vector >> "$work/engine_kernels.jsonl" &
  wait
done
tail -n 12 "$work/engine_kernels.jsonl"

echo "== vgl: N = 5000 on 2 threads with spinning waits (OMP_WAIT_POLICY=active)" >&2
OMP_WAIT_POLICY=active "$build/bin/engine_throughput" --n 5000 --threads 2 --repeats 1 --particle-steps 2e6 \
  | tee "$work/engine_active_wait.jsonl"

echo "== vgl: time per stage (the engine's stage clock), N = $stage_ns, 1 thread" >&2
"$build/bin/engine_stage_times" --n "$stage_ns" --threads 1 --repeats 1 | tee "$work/stages.jsonl"

echo "== LIGGGHTS next to vgl: the same N=5000 packing, alternately, 3 times" >&2
for r in 1 2 3; do
  "$build/bin/engine_throughput" --n 5000 --threads 1 --repeats 1 | tee -a "$work/vgl_5000.jsonl"
  OMP_NUM_THREADS=1 liggghts -in bench/liggghts/settled_packing.in -var packing "$work/packing_5000.data" \
    -var params "$work/packing_5000.vars" -log "$work/liggghts_$r.log" -screen none
  grep "^Loop time" "$work/liggghts_$r.log" | tail -1 >&2
done

load_after=$(cat /proc/loadavg)
python3 bench/collect_engine_results.py --work "$work" --out "$out" --load-before "$load_before" \
  --load-after "$load_after" --seconds $(( $(date +%s) - t0 ))
echo "wrote $out" >&2
if /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  /usr/bin/python3 bench/plot_scaling.py "$out" -o "docs/img/step_cost_vs_n$tag.png"
else
  echo "no matplotlib for /usr/bin/python3 (apt-get install python3-matplotlib): plot skipped" >&2
fi
