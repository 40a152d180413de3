// Engine throughput: the cost of Scene::step() on a settled dense packing, against N and the
// number of OpenMP threads. One JSON line per (N, threads) on stdout, progress on stderr.
//
//   engine_throughput [--n 1000,5000] [--threads 1,2] [--particle-steps 1e7] [--repeats 3]
//                     [--max-seconds 6] [--prepare-threads 1] [--write-packing DIR]
//                     [--kernel vector|avx2|scalar] [--parallel-min-grains N]
//
// --write-packing writes DIR/packing_<N>.data (a LAMMPS/LIGGGHTS data file, atom_style
// granular) and DIR/packing_<N>.vars (the walls, the mean contact stiffness, our time step and
// step count as LIGGGHTS variables) for bench/liggghts/settled_packing.in.
//
// The packing is made by the laboratory itself (TriaxialCell::prepare: radius expansion in a
// cuboid to porosity 0.38 at a preparation friction of 0.1), then relaxed with the walls fixed.
// Every timed repeat starts from a copy of the same settled scene, so 1 and 2 threads do the
// same work, and the final positions must agree bit for bit (reported as "bitwise_same").
// --kernel scalar times the scalar pair kernel where the CPU would run a vector one, --kernel
// avx2 the AVX2 kernels where it would run the AVX-512 ones (all give the same bits, so the
// packing and the final hash are the same).
// It also reports the time per stage of the step (the engine's stage clock, StageSeconds).
#include <omp.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_specimen.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
// CPU time of the whole process (all threads), s: on a loaded machine the wall clock also
// counts the time other processes held the cores, the CPU time does not.
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::vector<long> parse_list(const std::string& s) {
  std::vector<long> out;
  std::size_t at = 0;
  while (at < s.size()) {
    const std::size_t comma = s.find(',', at);
    out.push_back(static_cast<long>(std::stod(s.substr(at, comma - at))));
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  return out;
}

std::string load_average() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

// FNV-1a over the bits of every position: equal hashes mean bitwise equal runs.
std::uint64_t state_hash(const vgl::engine::Grains& g) {
  std::uint64_t h = 1469598103934665603ull;
  for (const auto& p : g.position)
    for (double v : {p.x, p.y, p.z}) {
      std::uint64_t bits;
      std::memcpy(&bits, &v, sizeof bits);
      for (int b = 0; b < 8; ++b) {
        h ^= (bits >> (8 * b)) & 0xffu;
        h *= 1099511628211ull;
      }
    }
  return h;
}

std::string hex(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

struct Settled {
  vgl::engine::Scene scene;
  double prepare_s = 0, porosity = 0, unbalanced = 0;
  std::uint64_t prepare_steps = 0;
};

Settled settle(int n, int threads) {
  const vgl::lab::TestRequest request = vgl::bench::dense_packing_request(n);
  omp_set_num_threads(threads);
  const auto t0 = Clock::now();
  vgl::lab::TriaxialCell cell(request);  // keeps a reference to the request: both live here
  Settled out;
  out.porosity = cell.prepare([](double) {}, [] { return false; });
  cell.stop_walls();
  auto& s = cell.scene;
  constexpr int kMaxExtraSteps = 10000;
  for (int k = 0; k < kMaxExtraSteps && s.unbalanced_force_ratio() >= 1e-2; k += 100) s.run(100);
  out.prepare_s = seconds_since(t0);
  out.unbalanced = s.unbalanced_force_ratio();
  out.prepare_steps = s.stats.steps;
  out.scene = s;
  return out;
}

// The settled packing for LIGGGHTS: the same grains, walls, stiffness and time step.
void write_packing(const std::string& dir, const vgl::engine::Scene& s, std::uint64_t steps) {
  const auto& g = s.grains;
  const std::string base = dir + "/packing_" + std::to_string(g.size());
  const double xlo = s.walls[2].point.x, xhi = s.walls[3].point.x, ylo = s.walls[4].point.y, yhi = s.walls[5].point.y,
               zlo = s.walls[0].point.z, zhi = s.walls[1].point.z;
  std::ofstream data(base + ".data");
  data.precision(17);
  data << "vgl settled packing: " << g.size() << " grains (bench/engine_throughput)\n\n"
       << g.size() << " atoms\n1 atom types\n\n"
       << xlo << " " << xhi << " xlo xhi\n"
       << ylo << " " << yhi << " ylo yhi\n"
       << zlo << " " << zhi << " zlo zhi\n\n"
       << "Atoms\n\n";
  for (std::size_t k = 0; k < g.size(); ++k) {
    const double volume = 4.0 / 3.0 * 3.14159265358979323846 * g.radius[k] * g.radius[k] * g.radius[k];
    data << k + 1 << " 1 " << 2 * g.radius[k] << " " << g.mass[k] / volume << " " << g.position[k].x << " "
         << g.position[k].y << " " << g.position[k].z << "\n";
  }
  // Mean stiffness over the touching pairs (ours grows with the radii; LIGGGHTS' is one value).
  double kn_sum = 0;
  std::size_t touching = 0;
  for (std::size_t k = 0; k < s.pairs.size(); ++k)
    if (s.pairs.active[k]) {
      const double ri = g.radius[s.pairs.i[k]], rj = g.radius[s.pairs.j[k]];
      kn_sum += vgl::engine::modulus_stiffness(s.law, ri, rj).kn;
      ++touching;
    }
  const double kn = touching ? kn_sum / static_cast<double>(touching) : 0;
  std::ofstream vars(base + ".vars");
  vars.precision(10);
  vars << "# written by bench/engine_throughput for bench/liggghts/settled_packing.in\n"
       << "variable xlo equal " << xlo << "\nvariable xhi equal " << xhi << "\n"
       << "variable ylo equal " << ylo << "\nvariable yhi equal " << yhi << "\n"
       << "variable zlo equal " << zlo << "\nvariable zhi equal " << zhi << "\n"
       << "variable kn equal " << kn << "\nvariable kt equal " << s.law.stiffness_ratio * kn << "\n"
       << "variable friction equal " << s.law.friction << "\n"
       << "variable dt equal " << s.dt << "\nvariable steps equal " << steps << "\n";
  // LIGGGHTS' Verlet skin in absolute units: the same as ours (0.3 of the mean radius).
  double rsum = 0;
  for (double r : g.radius) rsum += r;
  vars << "variable skin equal " << 0.3 * rsum / static_cast<double>(g.size()) << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<long> ns{1000, 2000, 5000, 10000, 20000, 50000}, threads{1, 2};
  double particle_steps = 1e7;  // per timed repeat: about 1 s at 1e7 particle-steps/s
  int repeats = 3;
  std::string packing_dir;
  int prepare_threads = 1;  // the packing does not depend on it (bitwise), only its time
  double max_seconds = 6;   // per (N, threads): no further repeat once this is spent
  std::string kernel = "vector";
  long parallel_min_grains = -1;  // -1: SceneSettings' default
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string k = argv[a], v = argv[a + 1];
    if (k == "--n")
      ns = parse_list(v);
    else if (k == "--threads")
      threads = parse_list(v);
    else if (k == "--particle-steps")
      particle_steps = std::stod(v);
    else if (k == "--repeats")
      repeats = std::max(1, std::stoi(v));
    else if (k == "--write-packing")
      packing_dir = v;
    else if (k == "--prepare-threads")
      prepare_threads = std::max(1, std::stoi(v));
    else if (k == "--max-seconds")
      max_seconds = std::stod(v);
    else if (k == "--parallel-min-grains")
      parallel_min_grains = std::max(0L, std::stol(v));
    else if (k == "--kernel" && (v == "vector" || v == "scalar"))
      kernel = v;
    else if (k == "--kernel" && v == "avx2")
      vgl::engine::limit_vector_isa(vgl::engine::VectorIsa::avx2);
    else {
      std::cerr << "unknown option " << k << "\n";
      return 2;
    }
  }
  for (long n : ns) {
    std::cerr << "N=" << n << ": preparing the packing on " << prepare_threads << " thread(s)\n";
    const Settled settled = settle(static_cast<int>(n), prepare_threads);
    const auto& s0 = settled.scene;
    const std::uint64_t steps = std::max<std::uint64_t>(200, static_cast<std::uint64_t>(particle_steps / n));
    if (!packing_dir.empty()) write_packing(packing_dir, s0, steps);
    std::string first_hash;
    for (long t : threads) {
      omp_set_num_threads(static_cast<int>(t));
      std::vector<double> rates, cpu_rates;
      double timed_s = 0;
      vgl::engine::Scene last;
      for (int r = 0; r < repeats; ++r) {
        vgl::engine::Scene s = s0;
        s.stats = {};
        s.settings.vector_kernel = kernel == "vector";
        if (parallel_min_grains >= 0) s.settings.parallel_min_grains = static_cast<std::size_t>(parallel_min_grains);
        const auto t0 = Clock::now();
        const double c0 = cpu_seconds();
        s.run(steps);
        const double secs = seconds_since(t0), cpu = cpu_seconds() - c0;
        rates.push_back(static_cast<double>(s.stats.particle_steps) / secs);
        cpu_rates.push_back(static_cast<double>(s.stats.particle_steps) / cpu);
        timed_s += secs;
        // On a crowded machine a repeat can take many times its budget: stop repeating then.
        const bool enough = r + 1 == repeats || timed_s > max_seconds;
        if (enough) {
          last = std::move(s);
          break;
        }
      }
      const auto median_of = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
      };
      const double median = median_of(rates), best = *std::max_element(rates.begin(), rates.end());
      const std::string h = hex(state_hash(last.grains));
      if (first_hash.empty()) first_hash = h;
      nlohmann::json line = {
          {"bench", "engine_throughput"},
          {"n", n},
          {"threads", t},
          {"kernel", kernel == "vector" ? vgl::engine::name_of(vgl::engine::vector_isa()) : "scalar"},
          {"steps", steps},
          {"parallel_min_grains", last.settings.parallel_min_grains},
          {"repeats", rates.size()},
          {"particle_steps_per_s", median},
          {"particle_steps_per_s_best", best},
          {"particle_steps_per_s_all", rates},
          {"ns_per_particle_step", 1e9 / median},
          {"particle_steps_per_cpu_s", median_of(cpu_rates)},
          {"cpu_ns_per_particle_step", 1e9 / median_of(cpu_rates)},
          {"coordination_number", last.coordination_number()},
          {"pairs_per_grain", static_cast<double>(last.pairs.size()) / static_cast<double>(n)},
          {"neighbour_builds", last.stats.neighbour_builds},
          {"dt_s", last.dt},
          {"porosity", settled.porosity},
          {"unbalanced_force_ratio_at_start", settled.unbalanced},
          {"prepare_steps", settled.prepare_steps},
          {"prepare_s", settled.prepare_s},
          {"state_hash", h},
          {"bitwise_same_as_first_thread_count", h == first_hash},
          {"load_average", load_average()},
      };
      const auto& st = last.stats.seconds;
      const double total = st.total();
      line["stage_fraction"] = {{"neighbours", st.neighbours / total},
                                {"pairs", st.pairs / total},
                                {"grains", st.grains / total},
                                {"walls", st.walls / total}};
      std::cout << line.dump() << std::endl;
    }
  }
  return 0;
}
