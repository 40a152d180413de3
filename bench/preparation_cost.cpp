// What it costs to bring a specimen to its state: preparation and consolidation steps and CPU
// seconds for N grains, and how close the porosity at the start of shearing lands to the target.
// One JSON line per size. Usage: preparation_cost [porosity] [confining_pa] N...
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;

namespace {
struct NullSink : TestSink {
  void on_record(const TriaxialRecord&) override {}
  void on_progress(const Progress&) override {}
  void on_snapshot(const Snapshot&) override {}
};
}  // namespace

int main(int argc, char** argv) {
  omp_set_num_threads(1);
  const double porosity = argc > 1 ? std::atof(argv[1]) : 0.40;
  const double confining = argc > 2 ? std::atof(argv[2]) : 100e3;
  std::vector<int> sizes;
  for (int k = 3; k < argc; ++k) sizes.push_back(std::atoi(argv[k]));
  if (sizes.empty()) sizes = {1000, 5000, 10000};
  for (const int n : sizes) {
    TestRequest r = vgl::bench::cost_specimen(n, 1e-4);  // shearing is one record: the state is the point
    r.specimen.porosity = porosity;
    r.specimen.preparation_friction.reset();  // the lab finds it
    if (const char* mu = std::getenv("PREPARATION_FRICTION")) r.specimen.preparation_friction = std::atof(mu);
    r.test.confining_pressure_pa = confining;
    r.output.record_every_axial_strain = 1e-4;
    NullSink sink;
    const std::clock_t c0 = std::clock();
    const TestResult res = run_triaxial(r, sink, 1);
    const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    const auto& ph = res.cost["phases"];
    const auto steps = [&](const char* p) { return ph.contains(p) ? ph[p]["steps"].get<double>() : 0.0; };
    const auto wall = [&](const char* p) { return ph.contains(p) ? ph[p]["wall_s"].get<double>() : 0.0; };
    const double reached = res.summary["porosity_after_consolidation"].get<double>();
    std::printf(
        "{\"grains\":%d,\"porosity_target\":%.4f,\"confining_pa\":%.0f,\"preparation_steps\":%.0f,"
        "\"preparation_wall_s\":%.2f,\"consolidation_steps\":%.0f,\"consolidation_wall_s\":%.2f,"
        "\"process_cpu_s\":%.2f,\"porosity_at_shearing\":%.4f,\"error\":%.4f}\n",
        n, porosity, confining, steps("preparation"), wall("preparation"), steps("consolidation"),
        wall("consolidation"), cpu, reached, reached - porosity);
    std::fflush(stdout);
  }
}
