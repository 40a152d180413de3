// The coupled test at the permeability of real soils (real water, K_f 2.2e9 Pa): cost against
// the permeability and the coupling interval, and q and u against interval 1.
// One JSON line per run. Usage: fluid_permeability [particles] [max_axial_strain] [drainage] [k...]
// (drainage: undrained | drained; the k list replaces 1e-8 1e-10 1e-12 1e-14 1e-16).
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;

namespace {

struct Curve : TestSink {
  std::vector<TriaxialRecord> rec;
  void on_record(const TriaxialRecord& r) override { rec.push_back(r); }
  void on_progress(const Progress&) override {}
  void on_snapshot(const Snapshot&) override {}
};

double at(const std::vector<TriaxialRecord>& rec, double eps, double TriaxialRecord::*f) {
  for (std::size_t k = 1; k < rec.size(); ++k)
    if (rec[k].axial_strain >= eps) {
      const double w = (eps - rec[k - 1].axial_strain) / (rec[k].axial_strain - rec[k - 1].axial_strain);
      return rec[k - 1].*f + w * (rec[k].*f - rec[k - 1].*f);
    }
  return rec.back().*f;
}

}  // namespace

int main(int argc, char** argv) {
  omp_set_num_threads(1);
  const int particles = argc > 1 ? std::atoi(argv[1]) : 600;
  const double strain = argc > 2 ? std::atof(argv[2]) : 0.01;
  const bool drained = argc > 3 && std::string(argv[3]) == "drained";
  std::vector<double> ks;
  for (int a = 4; a < argc; ++a) ks.push_back(std::atof(argv[a]));
  if (ks.empty()) ks = {1e-8, 1e-10, 1e-12, 1e-14, 1e-16};
  for (double k : ks) {
    Curve ref;
    for (int interval : {1, 0, 3, 10}) {
      TestRequest r = vgl::bench::cost_specimen(particles, strain);
      r.specimen.shape = SpecimenShape::cylinder;
      r.test.drainage = drained ? Drainage::drained : Drainage::undrained;
      r.fluid = FluidSpec{};
      r.fluid->permeability_m2 = k;
      r.numerics.fluid_coupling_interval = interval;
      r.output.record_every_axial_strain = 0.0005;
      Curve c;
      std::string error;
      nlohmann::json res;
      try {
        const TestResult out = run_triaxial(r, c, 1);
        res = {{"cost", out.cost}, {"fluid", out.summary["fluid"]}};
      } catch (const std::exception& e) {
        error = e.what();
      }
      nlohmann::json line = {{"k_m2", k}, {"interval_requested", interval}, {"drained", drained}};
      if (!error.empty()) {
        line["error"] = error.substr(0, 300);
      } else {
        line["shearing_wall_s"] = res["cost"]["phases"]["shearing"]["wall_s"];
        line["shearing_steps"] = res["cost"]["phases"]["shearing"]["steps"];
        line["time_step_s"] = res["cost"]["time_step_s"];
        line["interval_used"] = res["fluid"]["coupling_interval"];
        line["drainage_time_factor"] = res["fluid"]["drainage_time_factor"];
        for (double e : {0.0025, 0.01}) {
          if (e > strain + 1e-12) continue;
          const std::string tag = std::to_string(static_cast<int>(std::lround(e * 1e4)));
          line["q_pa_at_" + tag] = at(c.rec, e, &TriaxialRecord::q_pa);
          line["u_pa_at_" + tag] = at(c.rec, e, &TriaxialRecord::pore_pressure_pa);
          line["sigma3_pa_at_" + tag] = at(c.rec, e, &TriaxialRecord::sigma3_pa);
          if (interval == 1) continue;
          if (ref.rec.empty()) continue;
          const double qr = at(ref.rec, e, &TriaxialRecord::q_pa);
          line["q_error_vs_interval_1_at_" + tag] = (at(c.rec, e, &TriaxialRecord::q_pa) - qr) / qr;
        }
        double s3min = 1e300, s3max = -1e300;
        for (const auto& x : c.rec) {
          s3min = std::min(s3min, x.sigma3_pa);
          s3max = std::max(s3max, x.sigma3_pa);
        }
        line["sigma3_range_pa"] = {s3min, s3max};
        if (interval == 1) ref = c;
      }
      std::printf("%s\n", line.dump().c_str());
      std::fflush(stdout);
    }
  }
}
