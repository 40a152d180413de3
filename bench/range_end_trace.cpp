// How a range end consolidates: the densest (no friction) or the loosest (friction 1) packing of a
// request's grains, grown until it jams at the effective confining stress (specimen.cpp's
// kJamStressFraction is 1) and then held there by the wall servo with its own friction and the
// consolidation's criteria (every wall within the stress tolerance and the unbalanced force below
// its limit, three checks of 100 steps in a row): the first of make_jammed's two consolidations,
// where a range end's creep is (the second, with the material's friction, is not traced). Every
// `every` steps it prints the porosity, the unbalanced force ratio and the worst wall's stress
// error: how much of the porosity the last of the steps still moves.
// Usage: range_end_trace REQUEST.json [densest|loosest] [every]
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "vgl/lab/request.hpp"
#include "vgl/lab/specimen.hpp"
#include "vgl/lab/triaxial_cell.hpp"

using namespace vgl::lab;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: range_end_trace REQUEST.json [densest|loosest] [every]\n");
    return 2;
  }
  std::ifstream in(argv[1]);
  const auto parsed = parse_request(nlohmann::json::parse(in));
  if (!parsed.ok()) {
    std::fprintf(stderr, "bad request: %s\n", to_json(parsed.errors).dump().c_str());
    return 2;
  }
  const TestRequest& r = parsed.tests.at(0);  // a series: its first test
  const bool densest = argc < 3 || std::string(argv[2]) != "loosest";
  const int every = argc > 3 ? std::max(100, std::atoi(argv[3])) : 1000;
  const double target = r.test.confining_pressure_pa - r.test.back_pressure_pa;
  TriaxialCell cell(r);
  cell.prepare_jammed(densest ? kDensestFriction : kLoosestFriction, target, [](double) {}, [] { return false; });
  const auto grown = cell.scene.stats.steps;
  std::printf("{\"end\": \"%s\", \"grains\": %zu, \"stress_over_modulus\": %.3g, \"growth_steps\": %llu}\n",
              densest ? "densest" : "loosest", cell.scene.grains.size(), target / r.material.contact_modulus_pa,
              static_cast<unsigned long long>(grown));
  const auto& c = r.test.consolidation;
  const double max_speed = 1.0 * cell.height_m();  // as consolidate(): a strain rate of 1 /s at most
  int converged = 0;
  for (std::uint64_t k = 0; k < 2'000'000; ++k) {
    cell.servo_isotropic(target, max_speed);
    cell.scene.step();
    if (k % 100 != 0) continue;
    double worst = 0;
    for (std::size_t w = 0; w < cell.scene.walls.size(); ++w)
      worst = std::max(worst, std::abs(cell.wall_stress_pa(w) - target) / target);
    const double unbalanced = cell.scene.unbalanced_force_ratio();
    converged = (worst < c.stress_tolerance && unbalanced < c.unbalanced_force_max) ? converged + 1 : 0;
    if (k % every == 0 || converged >= 3)
      std::printf("{\"step\": %llu, \"porosity\": %.5f, \"unbalanced\": %.3g, \"worst_stress_error\": %.3g}\n",
                  static_cast<unsigned long long>(k), cell.porosity(), unbalanced, worst);
    if (converged >= 3) break;
  }
  return 0;
}
