// What the pore fluid costs: the same specimen sheared at constant volume and coupled undrained,
// and the coupled test against fluid cell size, K_f and the coupling interval.
// Prints one JSON line per run. Usage: fluid_cost [particles] [max_axial_strain] [only-cases-containing]
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench_specimen.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;

namespace {

struct NullSink : TestSink {
  double q_end = 0, u_end = 0;
  void on_record(const TriaxialRecord& r) override {
    q_end = r.q_pa;
    u_end = r.pore_pressure_pa;
  }
  void on_progress(const Progress&) override {}
  void on_snapshot(const Snapshot&) override {}
};

TestRequest base(int particles, double max_strain) { return vgl::bench::cost_specimen(particles, max_strain); }

std::string g_only;  // run only the cases whose label contains this

void run(const std::string& label, const TestRequest& r) {
  if (!g_only.empty() && label.find(g_only) == std::string::npos) return;
  NullSink sink;
  const auto res = run_triaxial(r, sink, 1);
  const auto& shear = res.cost["phases"]["shearing"];
  std::printf(
      "{\"case\":\"%s\",\"grains\":%d,\"shearing_wall_s\":%.3f,\"shearing_steps\":%llu,"
      "\"particle_steps_per_s\":%.4g,\"fluid_cells\":%s,\"q_end_pa\":%.0f,\"u_end_pa\":%.0f}\n",
      label.c_str(), r.specimen.particles, shear["wall_s"].get<double>(),
      static_cast<unsigned long long>(shear["steps"].get<std::uint64_t>()), shear["particle_steps_per_s"].get<double>(),
      res.summary["fluid"].is_null() ? "null" : res.summary["fluid"]["cells"].dump().c_str(), sink.q_end, sink.u_end);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  omp_set_num_threads(1);
  const int particles = argc > 1 ? std::atoi(argv[1]) : 2000;
  const double strain = argc > 2 ? std::atof(argv[2]) : 0.02;
  if (argc > 3) g_only = argv[3];
  auto cv = base(particles, strain);
  cv.test.drainage = Drainage::constant_volume;
  run("constant_volume", cv);
  auto coupled = base(particles, strain);
  coupled.test.drainage = Drainage::undrained;
  coupled.fluid = FluidSpec{};
  run("undrained interval=10 cell=4d K_f=2.2e9", coupled);
  for (int interval : {1, 5, 20}) {
    auto r = coupled;
    r.numerics.fluid_coupling_interval = interval;
    run("undrained interval=" + std::to_string(interval), r);
  }
  // Cell size in mean diameters; the preparation scales the radii so that the grains fill the
  // specimen at the target porosity, which fixes the mean diameter.
  const double a = coupled.specimen.radius_min_m, b = coupled.specimen.radius_max_m;
  const double mean_r3 = (b * b * b * b - a * a * a * a) / (4 * (b - a));
  const double volume = coupled.specimen.width_m * coupled.specimen.width_m * coupled.specimen.height_m;
  const double scale =
      std::cbrt((1 - coupled.specimen.porosity) * volume / (particles * 4.0 / 3.0 * 3.14159265358979 * mean_r3));
  const double d_mean = (a + b) * scale;
  for (double cells_d : {3.0, 6.0}) {
    auto r = coupled;
    r.fluid->cell_size_m = cells_d * d_mean;
    run("undrained cell=" + std::to_string(static_cast<int>(cells_d)) + "d", r);
  }
  for (double kf : {2.2e7, 2.2e8}) {
    auto r = coupled;
    r.fluid->bulk_modulus_pa = kf;
    run("undrained K_f=" + std::to_string(kf), r);
  }
  return 0;
}
