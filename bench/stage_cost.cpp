// What each optional stage of a step costs: the same specimen sheared as each test type
// (drained dry, drained with a fluid, constant volume, coupled undrained, bonded), timed over
// shearing only by the process CPU clock (the machine is shared: wall time is not the cost).
// Prints one JSON line per case, the least CPU time of its repeats (a shared machine only adds).
// Usage: stage_cost [particles] [max_axial_strain] [repeats]
#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>

#include "bench_specimen.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;

namespace {

// CPU time from the first record (the start of shearing) to the last.
struct TimingSink : TestSink {
  std::clock_t first = 0, last = 0;
  bool started = false;
  double q_end = 0;
  void on_record(const TriaxialRecord& r) override {
    last = std::clock();
    if (!started) first = last;
    started = true;
    q_end = r.q_pa;
  }
  void on_progress(const Progress&) override {}
  void on_snapshot(const Snapshot&) override {}
};

TestRequest base(int particles, double max_strain) { return vgl::bench::cost_specimen(particles, max_strain); }

int g_repeats = 3;

void run(const std::string& label, const TestRequest& r) {
  TimingSink sink;
  TestResult res;
  double cpu = 1e300;
  for (int k = 0; k < g_repeats; ++k) {
    sink = {};
    res = run_triaxial(r, sink, 1);
    cpu = std::min(cpu, static_cast<double>(sink.last - sink.first) / CLOCKS_PER_SEC);
  }
  const auto steps = res.cost["phases"]["shearing"]["steps"].get<std::uint64_t>();
  std::printf(
      "{\"case\":\"%s\",\"grains\":%d,\"shearing_cpu_s\":%.3f,\"shearing_steps\":%llu,\"cpu_us_per_step\":%.2f,"
      "\"bonds_installed\":%s,\"bonds_broken\":%s,\"q_end_pa\":%.0f}\n",
      label.c_str(), r.specimen.particles, cpu, static_cast<unsigned long long>(steps),
      steps ? 1e6 * cpu / static_cast<double>(steps) : 0.0, res.summary["bonds_installed"].dump().c_str(),
      res.summary["bonds_broken"].dump().c_str(), sink.q_end);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  omp_set_num_threads(1);
  const int particles = argc > 1 ? std::atoi(argv[1]) : 1000;
  const double strain = argc > 2 ? std::atof(argv[2]) : 0.05;
  if (argc > 3) g_repeats = std::max(1, std::atoi(argv[3]));
  auto dry = base(particles, strain);
  run("drained dry", dry);
  auto wet = dry;
  wet.fluid = FluidSpec{};
  wet.fluid->permeability_m2 = 1e-8;  // free drainage
  run("drained with fluid", wet);
  auto cv = base(particles, strain);
  cv.test.drainage = Drainage::constant_volume;
  run("constant volume", cv);
  auto undrained = cv;
  undrained.test.drainage = Drainage::undrained;
  undrained.fluid = FluidSpec{};
  run("coupled undrained", undrained);
  auto bonded = dry;  // strong bonds: they stay, the bond kernel runs throughout
  bonded.material.bond_normal_strength_n = 1e3;
  bonded.material.bond_shear_strength_n = 1e3;
  run("drained bonded (bonds kept)", bonded);
  auto weak = dry;  // weak bonds: all break within the first 0.3% of strain
  weak.material.bond_normal_strength_n = 0.01;
  weak.material.bond_shear_strength_n = 0.01;
  run("drained bonded (all bonds break)", weak);
  return 0;
}
