// The estimate's speed probe (lab/src/estimate.cpp) on each kernel this CPU runs: its seconds per
// particle-step, repeated in one process, so that its ratio between kernels can be set beside
// engine_throughput's (docs/benchmarks.md, "The run-time estimate"). One line per kernel; with
// a thread count above 1, the several-thread probe on that many threads, with the process's
// waits (GOMP_SPINCOUNT as vgl run sets it, or OMP_WAIT_POLICY=passive), after the one-thread one.
// Usage: speed_probe [repeats] [threads]   (default 3, 1)
#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "vgl/engine/scene.hpp"
#include "vgl/lab/estimate.hpp"

int main(int argc, char** argv) {
  using vgl::engine::VectorIsa;
  const int repeats = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  const int threads = argc > 2 ? std::max(1, std::atoi(argv[2])) : 1;
  for (const VectorIsa isa : {VectorIsa::avx512, VectorIsa::avx2, VectorIsa::scalar}) {
    vgl::engine::limit_vector_isa(isa);
    if (vgl::engine::vector_isa() != isa) continue;  // this CPU lacks it
    for (const int t : {1, threads}) {
      std::printf("%s, %d thread%s:", vgl::engine::name_of(isa), t, t == 1 ? "" : "s");
      for (int k = 0; k < repeats; ++k) std::printf(" %.4g", vgl::lab::probe_seconds_per_particle_step(t));
      std::printf(" s per particle-step\n");
      if (threads == 1) break;
    }
  }
}
