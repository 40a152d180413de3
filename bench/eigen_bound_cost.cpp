// What the eigenvalue bound costs per neighbour build, on one and two threads: the operator's
// build (ScaledStiffness::build) and its products (apply, the power iteration's whole cost per
// iteration), on a settled dense packing (bench/engine_throughput's: a cuboid at porosity 0.38).
// Each figure is the least of `repeats` timings of `reps` calls (a shared machine only adds).
// The products' results are hashed: they must be the same on every thread count.
//
//   eigen_bound_cost [n] [reps] [repeats]     (defaults 10000, 200, 5)
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "vgl/engine/stability.hpp"
#include "bench_specimen.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace {

using Clock = std::chrono::steady_clock;

std::uint64_t hash_of(const std::vector<double>& v) {
  std::uint64_t h = 1469598103934665603ULL;
  for (double d : v) {
    std::uint64_t b;
    std::memcpy(&b, &d, sizeof b);
    h = (h ^ b) * 1099511628211ULL;
  }
  return h;
}

template <class F>
double least_seconds(int repeats, int reps, F&& f) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    for (int k = 0; k < reps; ++k) f();
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count() / reps);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace vgl::engine;
  const int n = argc > 1 ? std::atoi(argv[1]) : 10000;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 200;
  const int repeats = argc > 3 ? std::atoi(argv[3]) : 5;
  const vgl::lab::TestRequest request = vgl::bench::dense_packing_request(n);
  vgl::lab::TriaxialCell cell(request);
  cell.prepare([](double) {}, [] { return false; });
  cell.stop_walls();
  Scene& s = cell.scene;
  s.request_rebuild();
  s.run(200);
  std::vector<WallSpring> springs;
  for (const auto& w : s.walls)
    for (std::uint32_t k = 0; k < s.grains.size(); ++k)
      if (w.distance(s.grains.position[k]) < s.grains.radius[k])
        springs.push_back({k, w.inward_normal(s.grains.position[k]), 2.0 * s.law.contact_modulus_pa * s.grains.radius[k]});
  const int max_threads = omp_get_max_threads();
  for (int threads : {1, 2}) {
    if (threads > max_threads) break;
    omp_set_num_threads(threads);
    ScaledStiffness op;
    op.parallel = threads > 1;
    const double build_s = least_seconds(repeats, std::max(1, reps / 10), [&] { op.build(s.grains, s.law, s.pairs, springs, {}); });
    std::vector<double> x(6 * s.grains.size()), y;
    for (std::size_t k = 0; k < x.size(); ++k) x[k] = std::sin(0.37 * static_cast<double>(k));
    const double apply_s = least_seconds(repeats, reps, [&] { op.apply(x, y); });
    const std::uint64_t apply_hash = hash_of(y);
    std::vector<double> v, w;
    const double lambda = power_iteration(op, v, w, 60);
    const double iteration_s = least_seconds(repeats, std::max(1, reps / 4), [&] { power_iteration(op, v, w, 4); }) / 4;
    // The scene's own bound at a neighbour build, warm (its eigen_seconds: the springs, the
    // operator's build, the fresh start values and the iterations).
    Scene e = s;
    e.settings.time_step_bound = vgl::engine::TimeStepBound::eigenvalue;
    e.request_rebuild();
    e.step();
    double scene_build_s = 1e300;
    for (int r = 0; r < repeats; ++r) {
      const double before = e.stats.eigen_seconds;
      const int builds = std::max(1, reps / 20);
      for (int b = 0; b < builds; ++b) {
        e.request_rebuild();
        e.step();
      }
      scene_build_s = std::min(scene_build_s, (e.stats.eigen_seconds - before) / builds);
    }
    std::printf(
        "{\"bench\":\"eigen_bound_cost\",\"grains\":%d,\"pairs\":%zu,\"threads\":%d,\"build_s\":%.4g,\"apply_s\":%.4g,"
        "\"iteration_s\":%.4g,\"scene_per_build_s\":%.4g,\"iterations_per_build\":%d,\"lambda_60\":%.6g,"
        "\"apply_hash\":\"%016llx\"}\n",
        n, s.pairs.size(), threads, build_s, apply_s, iteration_s, scene_build_s, e.settings.eigen_iterations_per_build,
        lambda, static_cast<unsigned long long>(apply_hash));
    std::fflush(stdout);
  }
}
