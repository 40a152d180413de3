// What one neighbour build costs: a prepared specimen's pair list built again and again (the
// cell grid, the candidate search, the rows' history and the incidence: build_pair_list) on one
// thread and on two, wall time per build. The lists of both thread counts are checked equal, so
// a faster build is the same build. Prints one JSON line per thread count: the least and the
// median milliseconds of the repeats (a shared machine only adds), pairs and grains.
//
//   neighbour_build [particles] [repeats]      (defaults 10000 and 200)
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/engine/neighbour_search.hpp"
#include "vgl/lab/triaxial_cell.hpp"

int main(int argc, char** argv) {
  const int particles = argc > 1 ? std::atoi(argv[1]) : 10000;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 200;
  omp_set_num_threads(1);
  vgl::lab::TriaxialCell cell(vgl::bench::cost_specimen(particles, 0.01));
  cell.prepare([](double) {}, [] { return false; });
  const vgl::engine::Scene& s = cell.scene;
  double rsum = 0;
  for (double r : s.grains.radius) rsum += r;
  const double skin = s.settings.skin_fraction * rsum / static_cast<double>(s.grains.size());
  std::vector<std::uint32_t> first_i, first_j;
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    vgl::engine::NeighbourScratch scratch;
    vgl::engine::PairList lists[2];
    // The history carried from the list before, as in a run: the last build's list is `old`.
    vgl::engine::build_pair_list(s.grains, skin, {}, vgl::engine::PairList{}, lists[0], scratch);
    std::vector<double> ms;
    for (int k = 0; k < repeats; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      vgl::engine::build_pair_list(s.grains, skin, {}, lists[k % 2], lists[(k + 1) % 2], scratch);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    const vgl::engine::PairList& last = lists[repeats % 2];
    if (first_i.empty()) {
      first_i = last.i;
      first_j = last.j;
    } else if (first_i != last.i || first_j != last.j) {
      std::fprintf(stderr, "the pair lists of one and two threads differ\n");
      return 1;
    }
    std::sort(ms.begin(), ms.end());
    std::printf("{\"threads\": %d, \"grains\": %zu, \"pairs\": %zu, \"repeats\": %d, \"least_ms\": %.4f, "
                "\"median_ms\": %.4f}\n",
                threads, s.grains.size(), last.size(), repeats, ms.front(), ms[ms.size() / 2]);
  }
  return 0;
}
