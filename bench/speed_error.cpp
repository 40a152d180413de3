// Speed against error: a drained test (and a coupled undrained one) run at a reference
// setting and with each knob that trades accuracy for time turned alone; the error of peak q
// and the relative L2 distance of the q(eps), ev(eps) and u(eps) curves against the reference.
// Prints one JSON line per run.
//   speed_error [particles] [max_axial_strain] [only-label] [reference-dir]
// The reference is bench/reference's 100 kPa test on seed 1 (0.2 /s, time-step safety 0.3);
// with a reference-dir holding its curves (drained-100-seed1.csv, ...-halved.csv and the
// undrained ones, written by bench/reference for the same grains and strain) they are read
// instead of being run again.
#include <omp.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <tuple>
#include <vector>

#include "curves.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;
using vgl::bench::Curve;

namespace {

struct Outcome {
  Curve curve;
  double wall_s = 0;
  double cpu_s = 0;  // process CPU time: what the run cost on a machine shared with other work
  double peak_q = 0;
  unsigned long long steps = 0;
};

double relative_l2(const Outcome& a, const Outcome& ref, double TriaxialRecord::*f, double max_strain, double scale) {
  return vgl::bench::relative_l2(a.curve.records, ref.curve.records, f, max_strain, scale * 1e-6);
}

// A curve written by bench/reference.
bool load_curve(const std::string& path, Outcome& o) {
  if (!vgl::bench::load_curve_csv(path, o.curve.records)) return false;
  for (const auto& r : o.curve.records) o.peak_q = std::max(o.peak_q, r.q_pa);
  return true;
}

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Outcome run(const TestRequest& r, int threads) {
  Outcome o;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = cpu_seconds();
  const auto res = run_triaxial(r, o.curve, threads);
  o.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  o.cpu_s = cpu_seconds() - c0;
  o.peak_q = res.summary["peak_q_pa"].get<double>();
  o.steps = res.cost["steps"].get<unsigned long long>();
  return o;
}

std::string g_only;

void report(const std::string& group, const std::string& knob, const TestRequest& r, int threads, const Outcome* ref,
            double max_strain) {
  if (!g_only.empty() && (group + " " + knob).find(g_only) == std::string::npos) return;
  const Outcome o = run(r, threads);
  double peak_err = 0, q_l2 = 0, ev_l2 = 0, u_l2 = 0;
  if (ref) {
    peak_err = std::abs(o.peak_q - ref->peak_q) / ref->peak_q;
    q_l2 = relative_l2(o, *ref, &TriaxialRecord::q_pa, max_strain, ref->peak_q);
    ev_l2 = relative_l2(o, *ref, &TriaxialRecord::volumetric_strain, max_strain, 1e-3);
    u_l2 = relative_l2(o, *ref, &TriaxialRecord::pore_pressure_pa, max_strain, 1e3);
  }
  std::printf(
      "{\"group\":\"%s\",\"knob\":\"%s\",\"grains\":%d,\"threads\":%d,\"wall_s\":%.2f,\"cpu_s\":%.2f,\"steps\":%llu,"
      "\"peak_q_pa\":%.0f,\"peak_q_error\":%.4f,\"q_l2\":%.4f,\"ev_l2\":%.4f,\"u_l2\":%.4f}\n",
      group.c_str(), knob.c_str(), r.specimen.particles, threads, o.wall_s, o.cpu_s, o.steps, o.peak_q, peak_err, q_l2,
      ev_l2, u_l2);
  std::fflush(stdout);
}

TestRequest base(int particles, double max_strain, Drainage drainage) {
  TestRequest r;
  r.specimen.shape = SpecimenShape::cuboid;
  r.specimen.particles = particles;
  r.specimen.porosity = 0.40;
  r.specimen.preparation_friction = 0.2;
  r.test.drainage = drainage;
  r.test.confining_pressure_pa = 100e3;
  r.test.loading.max_axial_strain = max_strain;
  r.output.record_every_axial_strain = 0.0025;
  r.output.snapshot_axial_strains = {};
  // The reference: slow and careful (bench/reference's settings, seed 1).
  r.specimen.seed = 1;
  r.test.loading.axial_strain_rate_per_s = 0.2;
  r.numerics.time_step_safety = 0.3;
  if (drainage == Drainage::undrained) r.fluid = FluidSpec{};
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const int particles = argc > 1 ? std::atoi(argv[1]) : 1000;
  const double strain = argc > 2 ? std::atof(argv[2]) : 0.05;
  if (argc > 3) g_only = argv[3];
  const std::string ref_dir = argc > 4 ? argv[4] : "";
  omp_set_num_threads(1);

  // Drained: the reference, its halved twin (the reference's own error), then one knob at a time.
  const TestRequest ref_req = base(particles, strain, Drainage::drained);
  // Run here too (its cost is the baseline); bench/reference's curve for the same request must
  // be bitwise the same (one thread, one seed).
  const Outcome ref = run(ref_req, 1);
  Outcome stored;
  const bool have_stored = !ref_dir.empty() && load_curve(ref_dir + "/drained-100-seed1.csv", stored);
  std::printf(
      "{\"group\":\"drained\",\"knob\":\"reference rate 0.2/s safety "
      "0.3\",\"grains\":%d,\"wall_s\":%.2f,\"cpu_s\":%.2f,\"steps\":%llu,\"peak_q_pa\":%.0f,\"same_peak_as_reference_"
      "bench\":%s}\n",
      particles, ref.wall_s, ref.cpu_s, ref.steps, ref.peak_q,
      have_stored ? (std::abs(stored.peak_q - ref.peak_q) <= 0.5 ? "true" : "false") : "null");
  std::fflush(stdout);
  auto half = ref_req;
  half.test.loading.axial_strain_rate_per_s = 0.1;
  half.numerics.time_step_safety = 0.15;
  Outcome halved;
  if (!ref_dir.empty() && load_curve(ref_dir + "/drained-100-seed1-halved.csv", halved)) {
    std::printf(
        "{\"group\":\"drained\",\"knob\":\"rate and time step halved\",\"grains\":%d,\"peak_q_pa\":%.0f,"
        "\"peak_q_error\":%.4f,\"q_l2\":%.4f,\"ev_l2\":%.4f,\"from\":\"%s\"}\n",
        particles, halved.peak_q, std::abs(halved.peak_q - ref.peak_q) / ref.peak_q,
        relative_l2(halved, ref, &TriaxialRecord::q_pa, strain, ref.peak_q),
        relative_l2(halved, ref, &TriaxialRecord::volumetric_strain, strain, 1e-3),
        (ref_dir + "/drained-100-seed1-halved.csv").c_str());
  } else {
    report("drained", "rate and time step halved", half, 1, &ref, strain);
  }
  for (double rate : {0.5, 1.0, 2.0, 5.0}) {
    auto r = ref_req;
    r.test.loading.axial_strain_rate_per_s = rate;
    report("drained", "strain rate " + std::to_string(rate).substr(0, 4) + " /s", r, 1, &ref, strain);
  }
  for (double safety : {0.5, 0.7, 1.0}) {
    auto r = ref_req;
    r.numerics.time_step_safety = safety;
    report("drained", "time step safety " + std::to_string(safety).substr(0, 3), r, 1, &ref, strain);
  }
  // The eigenvalue bound (a fraction of the contact network's estimated stability limit, about
  // 1.7 times the grain bound on these packings).
  for (double safety : {0.65, 0.75, 0.85}) {
    auto r = ref_req;
    r.numerics.time_step_bound = TimeStepBound::eigenvalue;  // in shearing; the preparation is the reference's
    r.numerics.eigenvalue_safety = safety;
    report("drained", "eigenvalue bound safety " + std::to_string(safety).substr(0, 4), r, 1, &ref, strain);
  }
  // The quality levels' steps at their strain rates: the grain bound they had, the eigenvalue
  // bound they have (fast: 0.75 until 2026-12-22, 0.85 since).
  for (const auto& [rate, grain, eigens] :
       {std::tuple{1.0, 0.9, std::vector<double>{0.75, 0.85}}, std::tuple{0.5, 0.8, std::vector<double>{0.65}}}) {
    auto r = ref_req;
    r.test.loading.axial_strain_rate_per_s = rate;
    r.numerics.time_step_safety = grain;
    const std::string at = "rate " + std::to_string(rate).substr(0, 3) + " /s, ";
    report("drained", at + "grain bound safety " + std::to_string(grain).substr(0, 3), r, 1, &ref, strain);
    r.numerics.time_step_bound = TimeStepBound::eigenvalue;
    for (const double eigen : eigens) {
      r.numerics.eigenvalue_safety = eigen;
      report("drained", at + "eigenvalue bound safety " + std::to_string(eigen).substr(0, 4), r, 1, &ref, strain);
    }
  }
  for (double scaling : {10.0, 100.0}) {
    auto r = ref_req;
    r.numerics.density_scaling = scaling;
    report("drained", "density scaling " + std::to_string(static_cast<int>(scaling)), r, 1, &ref, strain);
  }
  report("drained", "threads 2", ref_req, 2, &ref, strain);
  for (int n : {particles / 4, particles / 2}) {
    auto r = ref_req;
    r.specimen.particles = n;
    report("drained", "grains " + std::to_string(n), r, 1, &ref, strain);
  }

  // Coupled undrained: the fluid's knobs.
  const TestRequest uref_req = base(particles, strain, Drainage::undrained);
  if (g_only.empty() || g_only.find("undrained") != std::string::npos) {
    const Outcome uref = run(uref_req, 1);
    std::printf(
        "{\"group\":\"undrained\",\"knob\":\"reference interval 10, K_f "
        "2.2e9\",\"grains\":%d,\"wall_s\":%.2f,\"cpu_s\":%.2f,\"steps\":%llu,\"peak_q_pa\":%.0f}\n",
        particles, uref.wall_s, uref.cpu_s, uref.steps, uref.peak_q);
    std::fflush(stdout);
    for (int interval : {1, 25, 50}) {
      auto r = uref_req;
      r.numerics.fluid_coupling_interval = interval;
      report("undrained", "coupling interval " + std::to_string(interval), r, 1, &uref, strain);
    }
    for (double ratio : {50.0, 10.0}) {
      auto r = uref_req;
      r.fluid->max_bulk_modulus_ratio = ratio;
      report("undrained", "K_f reduced to " + std::to_string(static_cast<int>(ratio)) + " K_skel", r, 1, &uref, strain);
    }
    for (double cell : {3.0, 6.0}) {
      auto r = uref_req;
      const double a = r.specimen.radius_min_m, b = r.specimen.radius_max_m;
      const double mean_r3 = (b * b * b * b - a * a * a * a) / (4 * (b - a));
      const double volume = r.specimen.width_m * r.specimen.width_m * r.specimen.height_m;
      const double scale =
          std::cbrt((1 - r.specimen.porosity) * volume / (particles * 4.0 / 3.0 * 3.14159265358979 * mean_r3));
      r.fluid->cell_size_m = cell * (a + b) * scale;
      report("undrained", "cell size " + std::to_string(static_cast<int>(cell)) + " d", r, 1, &uref, strain);
    }
    for (double safety : {0.75, 0.85}) {
      auto r = uref_req;
      r.numerics.time_step_bound = TimeStepBound::eigenvalue;
      r.numerics.eigenvalue_safety = safety;
      report("undrained", "eigenvalue bound safety " + std::to_string(safety).substr(0, 4), r, 1, &uref, strain);
    }
    auto cv = uref_req;
    cv.test.drainage = Drainage::constant_volume;
    cv.fluid.reset();
    report("undrained", "constant volume instead", cv, 1, &uref, strain);
  }
  return 0;
}
