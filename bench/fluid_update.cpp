// What one fluid step costs on the grains' side: a prepared cylinder's grains spread into the
// lab's cells (about 4 mean diameters), the pressure solved and the forces taken back, again and
// again while the grains and the walls move a little, as in undrained shearing at low
// permeability, where a fluid step comes every DEM step. One and two threads; per run the least
// and median microseconds per update, nanoseconds per grain, and a checksum of the last
// pressures' and forces' bits (the same on both thread counts, and unchanged by a faster update
// that computes the same thing).
//
//   fluid_update [particles] [updates]      (defaults 5000 and 2000)
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/engine/pore_fluid.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace {

std::uint64_t mix(std::uint64_t h, double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return (h ^ b) * 1099511628211ull;
}

}  // namespace

int main(int argc, char** argv) {
  const int particles = argc > 1 ? std::atoi(argv[1]) : 5000;
  const int updates = argc > 2 ? std::atoi(argv[2]) : 2000;
  omp_set_num_threads(1);
  auto request = vgl::bench::cost_specimen(particles, 0.01);
  request.specimen.shape = vgl::lab::SpecimenShape::cylinder;
  vgl::lab::TriaxialCell cell(request);
  cell.prepare([](double) {}, [] { return false; });
  const vgl::engine::Grains start = cell.scene.grains;
  const vgl::engine::FluidDomain domain0 = cell.fluid_domain();

  vgl::engine::PoreFluidSettings s;
  s.permeability_m2 = 1e-15;  // the bonded preset's clayey silt: sealed, a fluid step every step
  s.min_pressure_pa = -1e5;
  const double size = 4 * cell.mean_diameter_m();
  const auto count = [&](double length) { return std::max(1, static_cast<int>(std::lround(length / size))); };
  s.n1 = count(domain0.radius);
  s.n2 = std::max(1, static_cast<int>(std::lround(std::numbers::pi * domain0.radius / size)));
  s.n3 = count(domain0.z1 - domain0.z0);
  const double dt = 2.5e-6;

  std::uint64_t first_sum = 0;
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    vgl::engine::Grains g = start;
    vgl::engine::FluidDomain d = domain0;
    vgl::engine::PoreFluid fluid(s, d, g);
    std::vector<double> us;
    us.reserve(static_cast<std::size_t>(updates));
    for (int u = 0; u < updates; ++u) {
      // Axial compression at constant volume, 1e-5 per update about the centre, and a small swirl:
      // grains cross cell faces in all three directions.
      const double ez = 1e-5, er = 0.5e-5, zc = 0.5 * (d.z0 + d.z1), swirl = 2e-5;
      for (std::size_t k = 0; k < g.size(); ++k) {
        vgl::engine::Vec3& p = g.position[k];
        const double x = p.x * (1 + er), y = p.y * (1 + er);
        p.x = x - swirl * y;
        p.y = y + swirl * x;
        p.z = zc + (p.z - zc) * (1 - ez);
      }
      d.radius *= 1 + er;
      d.z0 = zc + (d.z0 - zc) * (1 - ez);
      d.z1 = zc + (d.z1 - zc) * (1 - ez);
      const auto t0 = std::chrono::steady_clock::now();
      fluid.update(g, d, dt);
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
    std::uint64_t sum = 1469598103934665603ull;
    for (double p : fluid.pressure()) sum = mix(sum, p);
    for (const auto& f : fluid.grain_forces()) sum = mix(mix(mix(sum, f.x), f.y), f.z);
    if (first_sum == 0) first_sum = sum;
    std::sort(us.begin(), us.end());
    std::printf("{\"threads\": %d, \"grains\": %zu, \"cells\": %zu, \"updates\": %d, \"least_us\": %.2f, "
                "\"median_us\": %.2f, \"ns_per_grain\": %.2f, \"mean_pressure_pa\": %.6g, \"checksum\": \"%016llx\"}\n",
                threads, g.size(), fluid.cells(), updates, us.front(), us[us.size() / 2],
                1e3 * us[us.size() / 2] / static_cast<double>(g.size()), fluid.mean_pressure(),
                static_cast<unsigned long long>(sum));
    if (sum != first_sum) {
      std::fprintf(stderr, "the fluid's bits differ between one and two threads\n");
      return 1;
    }
  }
  return 0;
}
