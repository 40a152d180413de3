// What it costs to bring a specimen to its state: per phase (preparation: placement and growth
// of every specimen the search made; consolidation; b_check: the K_skel / M probes and the B
// check) the steps and wall seconds for N grains, how close the porosity at the start of shearing
// lands to the target, and the measured K_skel and B. One JSON line per size.
// Usage: preparation_cost [dry|coupled] [porosity] [confining_pa] N...
//   dry:     the cost benchmarks' cuboid (bench_specimen.hpp), no fluid.
//   coupled: the coupled-undrained-200kpa preset (a cylinder with water and a B check) at
//            quality fast, radii 1.1-1.65 mm at 10,000 grains (scaled as the lab scales them).
// THREADS (default 1) sets the threads; PREPARATION_FRICTION fixes the preparation friction.
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/lab/presets.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;

namespace {
struct NullSink : TestSink {
  void on_record(const TriaxialRecord&) override {}
  void on_progress(const Progress&) override {}
  void on_snapshot(const Snapshot&) override {}
};

TestRequest coupled_request(int n) {
  const auto presets = load_presets(default_presets_dir());
  const Preset* p = find_preset(presets, "coupled-undrained-200kpa");
  if (!p) throw std::runtime_error("preset coupled-undrained-200kpa not found (set VGL_PRESETS_DIR)");
  nlohmann::json j = p->request;
  j["quality"] = "fast";
  j["specimen"]["particles"] = n;
  j["specimen"]["radius_min_m"] = 0.0011;
  j["specimen"]["radius_max_m"] = 0.00165;
  const auto parsed = parse_request(j);
  if (!parsed.ok()) throw std::runtime_error("the coupled request does not parse: " + parsed.errors.at(0).message);
  return parsed.tests.at(0);
}
}  // namespace

int main(int argc, char** argv) {
  int arg = 1;
  bool coupled = false;
  if (argc > arg && (std::string(argv[arg]) == "coupled" || std::string(argv[arg]) == "dry"))
    coupled = std::string(argv[arg++]) == "coupled";
  const double porosity = argc > arg ? std::atof(argv[arg++]) : (coupled ? 0.42 : 0.40);
  const double confining = argc > arg ? std::atof(argv[arg++]) : (coupled ? 200e3 : 100e3);
  std::vector<int> sizes;
  for (; arg < argc; ++arg) sizes.push_back(std::atoi(argv[arg]));
  if (sizes.empty()) sizes = {1000, 5000, 10000};
  const int threads = std::getenv("THREADS") ? std::atoi(std::getenv("THREADS")) : 1;
  for (const int n : sizes) {
    TestRequest r = coupled ? coupled_request(n) : vgl::bench::cost_specimen(n, 1e-4);
    r.specimen.porosity = porosity;
    r.specimen.state = StateMeasure::porosity;
    r.specimen.preparation_friction.reset();  // the lab finds it
    if (const char* mu = std::getenv("PREPARATION_FRICTION")) r.specimen.preparation_friction = std::atof(mu);
    r.test.confining_pressure_pa = confining;
    r.test.loading.max_axial_strain = 1e-4;  // shearing is one record: the state is the point
    r.output.record_every_axial_strain = 1e-4;
    r.output.snapshot_axial_strains = {};
    NullSink sink;
    const std::clock_t c0 = std::clock();
    const TestResult res = run_triaxial(r, sink, threads);
    const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    const auto& ph = res.cost["phases"];
    nlohmann::json line = {{"grains", n},
                           {"case", coupled ? "coupled" : "dry"},
                           {"threads", threads},
                           {"porosity_target", porosity},
                           {"confining_pa", confining}};
    double steps = 0, wall = 0;
    for (const char* p : {"preparation", "consolidation", "b_check"}) {
      if (!ph.contains(p)) continue;
      line[p] = {{"steps", ph[p]["steps"]}, {"wall_s", ph[p]["wall_s"]}};
      if (ph[p].contains("probe_steps")) line[p]["probe_steps"] = ph[p]["probe_steps"];
      steps += ph[p]["steps"].get<double>();
      wall += ph[p]["wall_s"].get<double>();
    }
    line["specimens_made"] = ph["preparation"].value("specimens_made", 0);
    line["steps_before_shearing"] = steps;
    line["wall_s_before_shearing"] = wall;
    line["process_cpu_s"] = cpu;
    const double reached = res.summary["porosity_after_consolidation"].get<double>();
    line["porosity_at_shearing"] = reached;
    line["error"] = reached - porosity;
    const auto& f = res.summary["fluid"];
    if (f.is_object() && f.contains("skeleton_bulk_modulus_pa")) line["k_skel_pa"] = f["skeleton_bulk_modulus_pa"];
    line["skempton_b"] = res.summary["skempton_b"];
    std::printf("%s\n", line.dump().c_str());
    std::fflush(stdout);
  }
}
