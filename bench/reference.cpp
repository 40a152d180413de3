// Reference solutions for the standard tests: drained and coupled undrained compression at 100
// and 400 kPa of one specimen, slow and careful, on several seeds (the specimen-to-specimen
// scatter), and on the first seed once more with the strain rate and the time step both halved
// (the reference's own error: halving must change peak q by less than 1%).
//
//   reference [--particles 5000] [--strain 0.05] [--seeds 1,2,3] [--only drained-100]
//             [--out bench/results/references] [--estimate-only 1] [--halved 0]
//             [--compare-with DIR] [--perturb EPS]
//
// --compare-with DIR sets each run beside the curve of the same name in DIR (peak q change and
// relative L2). With --perturb 1e-6 (the time step x (1 + 1e-6), nothing a user would call a
// change) it measures how far the DEM's chaos alone moves one specimen's curve: the floor
// under the halving check.
//
// Writes <out>/<test>-seed<S>[-halved].csv (the curve) and one JSON line per run on stdout:
// settings, peak q, wall time, steps, particle-steps per second, and for the halved run its
// change of peak q and the relative L2 distance of its q, ev and u curves; beside each, the
// server's up-front run-time estimate for the same request.
#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "curves.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/server/estimate.hpp"

using namespace vgl::lab;
using vgl::bench::Curve;

namespace {

// The reference settings: slow enough that the inertial number stays below 1e-4 at 100 kPa.
constexpr double kRate = 0.2, kSafety = 0.3;

TestRequest standard(int particles, double strain, bool undrained, double confining, std::uint64_t seed) {
  TestRequest r;
  r.name = std::string(undrained ? "undrained" : "drained") + " " + std::to_string(static_cast<int>(confining / 1e3)) +
           " kPa reference";
  r.specimen.shape = SpecimenShape::cuboid;
  r.specimen.particles = particles;
  r.specimen.porosity = 0.40;
  r.specimen.preparation_friction = 0.2;
  r.specimen.seed = seed;
  r.test.drainage = undrained ? Drainage::undrained : Drainage::drained;
  if (undrained) r.fluid = FluidSpec{};
  r.test.confining_pressure_pa = confining;
  r.test.loading.max_axial_strain = strain;
  r.test.loading.axial_strain_rate_per_s = kRate;
  r.numerics.time_step_safety = kSafety;
  r.output.record_every_axial_strain = 0.0025;
  r.output.snapshot_axial_strains = {};
  return r;
}

std::vector<std::uint64_t> parse_seeds(const std::string& s) {
  std::vector<std::uint64_t> out;
  std::size_t at = 0;
  while (at < s.size()) {
    const std::size_t comma = s.find(',', at);
    out.push_back(std::stoull(s.substr(at, comma - at)));
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 5000;
  double strain = 0.05;
  std::vector<std::uint64_t> seeds{1, 2, 3};
  std::string only, out_dir = "bench/results/references";
  bool estimate_only = false;  // print the server's estimate of each run, run nothing
  bool with_halved = true;
  std::string compare_dir;
  double perturb = 0;
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string k = argv[a], v = argv[a + 1];
    if (k == "--particles")
      particles = std::atoi(v.c_str());
    else if (k == "--strain")
      strain = std::atof(v.c_str());
    else if (k == "--seeds")
      seeds = parse_seeds(v);
    else if (k == "--only")
      only = v;
    else if (k == "--out")
      out_dir = v;
    else if (k == "--estimate-only")
      estimate_only = v == "1";
    else if (k == "--halved")
      with_halved = v != "0";
    else if (k == "--compare-with")
      compare_dir = v;
    else if (k == "--perturb")
      perturb = std::atof(v.c_str());
    else {
      std::cerr << "unknown option " << k << "\n";
      return 2;
    }
  }
  omp_set_num_threads(1);
  std::filesystem::create_directories(out_dir);

  for (bool undrained : {false, true})
    for (double confining : {100e3, 400e3}) {
      const std::string test =
          std::string(undrained ? "undrained" : "drained") + "-" + std::to_string(static_cast<int>(confining / 1e3));
      // --only drained | undrained | 100 | 400 | drained-100 ...: a group, a pressure or a test.
      const bool picked = only.empty() || test == only || test.rfind(only + "-", 0) == 0 ||
                          (test.size() > only.size() &&
                           test.compare(test.size() - only.size() - 1, std::string::npos, "-" + only) == 0);
      if (!picked) continue;
      Curve first;
      double first_peak = 0;
      for (std::size_t s = 0; s < seeds.size() + (with_halved ? 1 : 0); ++s) {
        const bool halved = s == seeds.size();  // last: the first seed, rate and time step halved
        const std::uint64_t seed = halved ? seeds.front() : seeds[s];
        TestRequest req = standard(particles, strain, undrained, confining, seed);
        if (halved) {
          req.test.loading.axial_strain_rate_per_s = kRate / 2;
          req.numerics.time_step_safety = kSafety / 2;
        }
        req.numerics.time_step_safety *= 1 + perturb;
        const auto e = vgl::server::estimate_run(req);  // the server's up-front estimate (uncalibrated)
        if (estimate_only) {
          std::cout << nlohmann::json{{"test", test},
                                      {"seed", seed},
                                      {"halved", halved},
                                      {"server_estimate_s", e.seconds},
                                      {"server_estimate_steps", e.steps}}
                           .dump()
                    << std::endl;
          continue;
        }
        Curve curve;
        const auto t0 = std::chrono::steady_clock::now();
        const TestResult res = run_triaxial(req, curve, 1);
        const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const std::string stem = out_dir + "/" + test + "-seed" + std::to_string(seed) + (halved ? "-halved" : "");
        if (!vgl::bench::write_curve_csv(stem + ".csv", curve.records)) {
          std::cerr << "cannot write " << stem << ".csv\n";
          return 1;
        }
        const double peak = res.summary["peak_q_pa"].get<double>();
        nlohmann::json line = {{"test", test},
                               {"seed", seed},
                               {"halved", halved},
                               {"particles", particles},
                               {"max_axial_strain", strain},
                               {"axial_strain_rate_per_s", req.test.loading.axial_strain_rate_per_s},
                               {"time_step_safety", req.numerics.time_step_safety},
                               {"perturb", perturb},
                               {"peak_q_pa", peak},
                               {"peak_axial_strain", res.summary["peak_axial_strain"]},
                               {"wall_s", wall},
                               {"steps", res.cost["steps"]},
                               {"particle_steps_per_s", res.cost["particle_steps_per_s"]},
                               {"server_estimate_s", e.seconds},
                               {"server_estimate_steps", e.steps},
                               {"error_indicators", res.summary["error_indicators"]},
                               {"curve", stem + ".csv"}};
        if (s == 0) {
          first = curve;
          first_peak = peak;
        }
        std::vector<TriaxialRecord> other;
        const std::string name = stem.substr(stem.rfind('/') + 1) + ".csv";
        if (!compare_dir.empty() && vgl::bench::load_curve_csv(compare_dir + "/" + name, other)) {
          double other_peak = 0;
          for (const auto& r : other) other_peak = std::max(other_peak, r.q_pa);
          line["compared_with"] = compare_dir + "/" + name;
          line["peak_q_change_vs_compared"] = (peak - other_peak) / other_peak;
          line["q_l2_vs_compared"] =
              vgl::bench::relative_l2(curve.records, other, &TriaxialRecord::q_pa, strain, other_peak);
          line["u_l2_vs_compared"] =
              vgl::bench::relative_l2(curve.records, other, &TriaxialRecord::pore_pressure_pa, strain, 1e3);
        }
        if (halved) {
          line["peak_q_change"] = (peak - first_peak) / first_peak;
          using vgl::bench::relative_l2;
          line["q_l2"] = relative_l2(curve.records, first.records, &TriaxialRecord::q_pa, strain, first_peak);
          line["ev_l2"] = relative_l2(curve.records, first.records, &TriaxialRecord::volumetric_strain, strain, 1e-3);
          line["u_l2"] = relative_l2(curve.records, first.records, &TriaxialRecord::pore_pressure_pa, strain, 1e3);
        }
        std::cout << line.dump() << std::endl;
      }
    }
  return 0;
}
