#!/usr/bin/env bash
# Every benchmark the docs quote, one after the other (they time themselves: never two at once),
# then every figure. Results go to bench/results/ (dated), figures to docs/img/.
#
#   bench/run_all.sh            # the full set: about 2 hours on this 2-core machine
#   bench/run_all.sh --quick    # smaller sizes, files named -quick: about 10 minutes
#
# Needs what ./scripts/install-deps installs, plus (benchmarks only) the Debian packages yade,
# liggghts, wrk and python3-matplotlib. A missing peer code skips its comparison with a note.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
quick=0
[[ "${1:-}" == "--quick" ]] && quick=1
build=${VGL_BUILD_DIR:-build}
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
day=$(date -u +%Y-%m-%d)
# --quick writes its own files (-quick in the name), never over a full run's results or figures.
tag=$([[ $quick == 1 ]] && echo -quick || true)
export VGL_BENCH_TAG=$tag
mkdir -p bench/results docs/img
[[ -f "$build/build.ninja" || -f "$build/Makefile" ]] || cmake --preset release
cmake --build "$build"
cmake --build "$build" --target engine_stage_times
log() { echo "== $(date -u +%H:%M:%S) $*" >&2; }

log "engine throughput against N, next to LIGGGHTS (#3)"
if command -v liggghts >/dev/null; then
  bench/run_engine_bench.sh $([[ $quick == 1 ]] && echo --quick)
else
  echo "liggghts not installed: engine sweep without the peer comparison" >&2
  "$build/bin/engine_throughput" --n "$([[ $quick == 1 ]] && echo 1000,5000 || echo 1000,2000,5000,10000,20000,50000)" \
    --threads 1,2 > "bench/results/engine-$day$tag.jsonl"
fi

log "one neighbour build, one and two threads (#17)"
"$build/bin/neighbour_build" $([[ $quick == 1 ]] && echo "2000 50" || echo "10000 200") > "bench/results/neighbour-build-$day$tag.jsonl"

log "the eigenvalue bound per neighbour build, one and two threads (#17)"
"$build/bin/eigen_bound_cost" $([[ $quick == 1 ]] && echo "2000 50 3" || echo "10000 200 5") > "bench/results/eigen-bound-cost-$day$tag.jsonl"

log "the paper's main claim at k = 1e-14 over seeds (coupled against constant volume)"
"$build/bin/main_claim_seeds" 1 $([[ $quick == 1 ]] && echo 2 || echo 6) > "bench/results/main-claim-seeds-$day$tag.jsonl"

log "one fluid step's grain-side cost (spreading, solve, forces), one and two threads (#17)"
"$build/bin/fluid_update" $([[ $quick == 1 ]] && echo "2000 300" || echo "5000 2000") > "bench/results/fluid-update-$day$tag.jsonl"

log "what each optional stage costs (#6)"
"$build/bin/stage_cost" $([[ $quick == 1 ]] && echo "600 0.02 2" || echo "2000 0.05 3") > "bench/results/stage-cost-$day$tag.jsonl"

log "what the pore fluid costs (#4)"
"$build/bin/fluid_cost" $([[ $quick == 1 ]] && echo "600 0.02" || echo "2000 0.05") > "bench/results/fluid-cost-$day$tag.jsonl"
for drainage in undrained drained; do
  "$build/bin/fluid_permeability" 600 $([[ $quick == 1 ]] && echo 0.0025 || echo 0.005) $drainage > "bench/results/fluid-permeability-$drainage-$day$tag.jsonl"
done

log "reference solutions: drained and undrained, 100 and 400 kPa, seeds and halving (#6)"
if [[ $quick == 1 ]]; then
  n_ref=1000; ref_dir=bench/results/references-quick
  "$build/bin/reference" --particles 1000 --strain 0.05 --seeds 1,2 --out "$ref_dir" > "bench/results/references-quick-$day.jsonl"
else
  n_ref=5000; ref_dir=bench/results/references
  "$build/bin/reference" --particles 5000 --strain 0.05 --seeds 1,2,3 --out "$ref_dir" > "bench/results/references-$day.jsonl"
fi

log "the chaos floor: the seed-1 requests with the time step x (1 + 1e-6), beside the stored curves (#6)"
"$build/bin/reference" --particles "$n_ref" --strain 0.05 --seeds 1 --halved 0 --only 100 --perturb 1e-6 \
  --out "$ref_dir-perturbed" --compare-with "$ref_dir" >> "bench/results/references$([[ $quick == 1 ]] && echo -quick)-$day.jsonl"
python3 bench/summarise_references.py "bench/results/references$([[ $quick == 1 ]] && echo -quick)-$day.jsonl" \
  > "bench/results/references$([[ $quick == 1 ]] && echo -quick)-$day.md"

log "speed against error, every knob, against the 100 kPa references (#6)"
"$build/bin/speed_error" "$n_ref" 0.05 "" "$ref_dir" > "bench/results/speed-error-$n_ref-$day.jsonl"
python3 bench/summarise_speed_error.py "bench/results/speed-error-$n_ref-$day.jsonl" > "bench/results/speed-error-$n_ref-$day.md"

log "the same drained test in YADE (#6, #7)"
if command -v yade >/dev/null; then
  bench/run_yade_comparison.sh $([[ $quick == 1 ]] && echo "2000 1.0 0.05 10" || echo "5000 1.0 0.10 10")
else
  echo "yade not installed: comparison skipped" >&2
fi

log "whole tests, 1,000 to 100,000 grains, dry and coupled, 1 and 2 threads, beside YADE (#17)"
# Writes bench/results/whole-test-<date>/ (runs.jsonl, whole-test.md, whole-test.png); the full
# set is hours (100,000 grains alone is 10+ minutes a test), --quick a few minutes.
py=$(/usr/bin/python3 -c "import matplotlib" 2>/dev/null && echo /usr/bin/python3 || echo python3)
if [[ $quick == 1 ]]; then
  $py bench/whole_test --sizes 1000,2000,5000 --threads 1,2 --yade "$(command -v yade >/dev/null && echo 1000)"
else
  $py bench/whole_test --yade "$(command -v yade >/dev/null && echo 1000,2000,5000)"
fi

log "the estimate's speed probe on each kernel, one thread and two, both waits (#17)"
{ GOMP_SPINCOUNT=3000 "$build/bin/speed_probe" 3 2 | sed 's/^/spinning /'
  OMP_WAIT_POLICY=passive "$build/bin/speed_probe" 3 2 | sed 's/^/passive /'; } > "bench/results/speed-probe-$day$tag.txt"

log "the estimate's limits: cycles to liquefaction, the search's trials, the preparation's scatter (#17)"
mkdir -p "bench/results/liquefaction-cycles-$day$tag" "bench/results/search-trials-$day$tag"
/usr/bin/python3 bench/liquefaction_cycles.py $([[ $quick == 1 ]] && echo --csr 0.21,0.3 --dr 0.1,0.3) \
  --out "bench/results/liquefaction-cycles-$day$tag/grid.jsonl" > "bench/results/liquefaction-cycles-$day$tag/grid.md"
[[ $quick == 1 ]] || /usr/bin/python3 bench/liquefaction_cycles.py --csr 0.21,0.27 --dr 0.3 --seeds 1,2,3,4,5,6,7,8,9,10 \
  --out "bench/results/liquefaction-cycles-$day$tag/seeds.jsonl" > "bench/results/liquefaction-cycles-$day$tag/seeds.md"
/usr/bin/python3 bench/search_trials.py --out "bench/results/search-trials-$day$tag/runs.jsonl" \
  > "bench/results/search-trials-$day$tag/table.md"
/usr/bin/python3 bench/search_step_replay.py "bench/results/search-trials-$day$tag/runs.jsonl" \
  > "bench/results/search-trials-$day$tag/step-replay.md"
# The preparation's scatter over seeds, which the estimate's span is built from.
mkdir -p "bench/results/preparation-scatter-$day$tag"
/usr/bin/python3 bench/preparation_scatter.py $([[ $quick == 1 ]] && echo --seeds 1-2 --quick-seeds 1-4 --series-seeds 1) \
  --out "bench/results/preparation-scatter-$day$tag/runs.jsonl" > "bench/results/preparation-scatter-$day$tag/table.md"
# Stiff grains at a low stress (p'/E 0.0005): the first guess below the fitted stresses.
/usr/bin/python3 bench/search_trials.py --modulus 2e8 --pressure 100e3 \
  --out "bench/results/search-trials-$day$tag/stiff.jsonl" > "bench/results/search-trials-$day$tag/stiff.md"
# The estimate on requests drawn off the grid it was fitted on (seed 18: out of its sample).
/usr/bin/python3 bench/estimate_holdout.py --seed 19 $([[ $quick == 1 ]] && echo --count 6) \
  --out "bench/results/estimate-holdout-$day$tag"
# Which stress sets the preparation's steps: p' alone or p'/E (the holdout's specimens and the grid's).
/usr/bin/python3 bench/preparation_stress_variable.py "bench/results/estimate-holdout-$day$tag/runs.jsonl" \
  "bench/results/whole-test-$day$tag/runs.jsonl" > "bench/results/estimate-holdout-$day$tag/stress-variable.md"

log "requests at many seeds: sigma_3 through cavitation, the loose state search; the spin choice's looks (#17)"
mkdir -p "bench/results/seed-sweep-$day$tag"
/usr/bin/python3 bench/seed_sweep.py bench/requests/cavitation-dense-50kpa.json \
  > "bench/results/seed-sweep-$day$tag/cavitation.md"
/usr/bin/python3 bench/seed_sweep.py bench/requests/loose-dr01-wide-grading.json --seeds 23-30 \
  > "bench/results/seed-sweep-$day$tag/loose-dr01.md"
/usr/bin/python3 bench/loadavg_looks.py > "bench/results/loadavg-looks-$day$tag.txt"

log "reuse: the presets again from their specimen cache; a server sweep's shared preparation; processes sharing a folder (#17)"
$py bench/whole_test --presets --repeat --threads 1,2 --out "bench/results/whole-test-$day$tag-repeat" \
  $([[ $quick == 1 ]] && echo --only quick,dense-dilation,loose-static-liquefaction)
mkdir -p "bench/results/sweep-reuse-$day$tag"
/usr/bin/python3 bench/sweep_reuse.py --out "bench/results/sweep-reuse-$day$tag/runs.jsonl" \
  > "bench/results/sweep-reuse-$day$tag/table.md"
mkdir -p "bench/results/array-reuse-$day$tag"
/usr/bin/python3 bench/array_reuse.py --tasks "$([[ $quick == 1 ]] && echo 2,4 || echo 2,4,8)" \
  --out "bench/results/array-reuse-$day$tag/runs.jsonl" > "bench/results/array-reuse-$day$tag/table.md"

log "the server under load (#5)"
if command -v wrk >/dev/null; then bench/server_load.sh 10 64 > "bench/results/server-load-$day$tag.txt"; fi

log "figures"
if /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  /usr/bin/python3 bench/plot_speed_error.py "bench/results/speed-error-$n_ref-$day.jsonl" -o "docs/img/speed_error$tag.png"
  /usr/bin/python3 bench/plot_curves.py references "$([[ $quick == 1 ]] && echo bench/results/references-quick || echo bench/results/references)" \
    -o "docs/img/references$([[ $quick == 1 ]] && echo -quick).png"
  if command -v yade >/dev/null; then
    n_yade=$([[ $quick == 1 ]] && echo 2000 || echo 5000)
    /usr/bin/python3 bench/plot_curves.py yade "bench/results/yade-$day-$n_yade$tag.json" -o "docs/img/yade_vs_vgl$tag.png"
  fi
else
  echo "no matplotlib for /usr/bin/python3 (apt-get install python3-matplotlib): figures skipped" >&2
fi
log "done: bench/results/*-$day.*, docs/img/"
