// Hard cases: requests at the edges of what the model can do. Each one either ends
// with finite, physically sensible curves, or stops with a SimulationError that names the cause.
// Every case prints one line of measured numbers (copied into docs/validation.md).
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "support/small_specimen.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;
using vgl::test::CollectingSink;

namespace {

// The shared small specimen, to 5% axial strain.
TestRequest small_test(double porosity, double preparation_friction, Drainage drainage, double confining_pa = 100e3) {
  TestRequest r = vgl::test::small_test(porosity, preparation_friction, drainage, confining_pa);
  r.test.loading.max_axial_strain = 0.05;
  return r;
}

struct Outcome {
  TestResult result;
  CollectingSink sink;
  double wall_s = 0;
};

// Grains of a snapshot further than their radius outside its walls' bounding box.
std::size_t grains_outside(const Snapshot& s) {
  std::size_t outside = 0;
  for (std::size_t k = 0; k < s.x.size(); ++k) {
    const double tol = s.radius[k];
    outside += s.x[k] < s.bounds[0] - tol || s.x[k] > s.bounds[1] + tol || s.y[k] < s.bounds[2] - tol ||
               s.y[k] > s.bounds[3] + tol || s.z[k] < s.bounds[4] - tol || s.z[k] > s.bounds[5] + tol;
  }
  return outside;
}

// The same request sheared at `fast`'s step, the eigenvalue bound (docs/model.md, section 2):
// stable, i.e. the fastest-mode check never cut it, every record finite, every grain inside its
// walls, and sigma_3 held within the cases' 5% (at most 2.6%, with zero friction; before the
// lateral servo learnt the wall's steady speed it strayed 5.6-9.8% with zero friction and at
// 30% strain).
void check_stable_at_eigenvalue_step(const TestRequest& req) {
  TestRequest r = req;
  r.numerics.time_step_bound = TimeStepBound::eigenvalue;
  r.numerics.eigenvalue_safety = settings_of(Quality::fast).eigenvalue_safety;
  CollectingSink sink;
  const TestResult result = run_triaxial(r, sink, 1);
  const double ratio = result.cost["time_step_s"].get<double>() / result.cost["grain_time_step_bound_s"].get<double>();
  double s3_err = 0;
  bool finite = true;
  for (const auto& rec : sink.records) {
    s3_err = std::max(s3_err, std::abs(rec.sigma3_pa - r.test.confining_pressure_pa) / r.test.confining_pressure_pa);
    for (std::size_t c = 0; c < kRecordColumns.size(); ++c) finite = finite && std::isfinite(column_value(rec, c));
  }
  std::printf(
      "  at the eigenvalue step: dt / grain bound %.3f, steps %llu, cuts %llu, max |sigma_3 - p_c| / p_c %.3g\n", ratio,
      static_cast<unsigned long long>(result.cost["steps"].get<std::uint64_t>()),
      static_cast<unsigned long long>(result.cost["step_cuts"].get<std::uint64_t>()), s3_err);
  CHECK(ratio > 1.2);
  CHECK(result.cost["step_cuts"].get<std::uint64_t>() == 0);
  CHECK(s3_err < 0.05);
  CHECK(finite);
  REQUIRE(!sink.snapshots.empty());
  CHECK(grains_outside(sink.snapshots.back()) == 0);
}

Outcome run(const TestRequest& req) {
  Outcome o;
  // The last state is always snapshotted: its grains must lie inside its walls.
  auto r = req;
  r.output.snapshot_axial_strains.push_back(r.test.loading.max_axial_strain);
  const auto t0 = std::chrono::steady_clock::now();
  o.result = run_triaxial(r, o.sink, 1);
  o.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  check_stable_at_eigenvalue_step(r);
  return o;
}

void print(const char* name, const Outcome& o, const std::string& extra) {
  std::printf("hard case %s: wall %.2f s, steps %llu, dt / grain bound %.3f, records %zu, %s\n", name, o.wall_s,
              static_cast<unsigned long long>(o.result.cost["steps"].get<std::uint64_t>()),
              o.result.cost["time_step_s"].get<double>() / o.result.cost["grain_time_step_bound_s"].get<double>(),
              o.sink.records.size(), extra.c_str());
  std::fflush(stdout);
}

// Runs a request that must be refused: returns the SimulationError's message ("" if none) and
// how many records were streamed before it.
struct Refusal {
  std::string message;
  std::size_t records = 0;
};
Refusal run_expecting_refusal(const char* name, const TestRequest& req) {
  CollectingSink sink;
  const auto t0 = std::chrono::steady_clock::now();
  Refusal r;
  try {
    run_triaxial(req, sink, 1);
  } catch (const SimulationError& e) {
    r.message = e.what();
  }
  r.records = sink.records.size();
  std::printf("hard case %s: wall %.2f s, records %zu, error: %s\n", name,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), r.records,
              r.message.c_str());
  return r;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

// What physics says of any triaxial curve: finite columns, porosity in (0, 1), no tension in a
// granular skeleton (p' >= 0 within noise), q >= 0 within noise, sigma_3 at the cell pressure,
// every grain inside the walls at the end.
// `q_noise`: how far below zero q may fluctuate, as a fraction of the cell pressure.
void check_sensible(const TestRequest& req, const Outcome& o, double sigma3_tolerance, double q_noise = 0.05) {
  const auto& rec = o.sink.records;
  REQUIRE(rec.size() >= 3);
  const double pc = req.test.confining_pressure_pa;
  bool finite = true;
  for (const auto& r : rec)
    for (std::size_t c = 0; c < kRecordColumns.size(); ++c) finite = finite && std::isfinite(column_value(r, c));
  CHECK(finite);
  double q_min = 1e300, p_eff_min = 1e300, n_min = 1, n_max = 0, s3_err = 0;
  for (const auto& r : rec) {
    q_min = std::min(q_min, r.q_pa);
    p_eff_min = std::min(p_eff_min, r.p_eff_pa);
    n_min = std::min(n_min, r.porosity);
    n_max = std::max(n_max, r.porosity);
    s3_err = std::max(s3_err, std::abs(r.sigma3_pa - pc) / pc);
  }
  std::printf("  sensible: q_min %.4g Pa, p'_min %.4g Pa, porosity %.4f..%.4f, max |sigma_3 - p_c| / p_c %.3g\n", q_min,
              p_eff_min, n_min, n_max, s3_err);
  INFO("q_min " << q_min << ", p'_min " << p_eff_min << ", porosity " << n_min << ".." << n_max << ", sigma_3 error "
                << s3_err);
  CHECK(q_min > -q_noise * pc);
  CHECK(p_eff_min > -0.05 * pc);
  CHECK(n_min > 0);
  CHECK(n_max < 1);
  CHECK(s3_err < sigma3_tolerance);
  REQUIRE(!o.sink.snapshots.empty());
  const Snapshot& s = o.sink.snapshots.back();
  CHECK(grains_outside(s) == 0);
  CHECK(o.result.summary["grains"].get<std::size_t>() == s.x.size());
}

}  // namespace

TEST_CASE("hard 1: real water (K_f 2.2e9) coupled undrained, implicit: mass kept, B = 1", "[hard][fluid]") {
  auto req = small_test(0.40, 0.2, Drainage::undrained);
  req.fluid = FluidSpec{};  // K_f 2.2e9, implicit
  req.test.b_check = BCheckSpec{10e3};
  req.test.loading.max_axial_strain = 0.03;
  const auto o = run(req);
  double mass_err = 0, u_max = 0, u_min = 1e300;
  for (const auto& r : o.sink.records) {
    mass_err = std::max(mass_err, r.fluid_mass_error);
    u_max = std::max(u_max, r.pore_pressure_pa);
    u_min = std::min(u_min, r.pore_pressure_pa);
  }
  const double b = o.result.summary["skempton_b"].get<double>();
  print("1", o,
        "B " + num(b) + ", max fluid_mass_error " + num(mass_err) + ", u " + num(u_min) + ".." + num(u_max) +
            " Pa, end q " + num(o.sink.records.back().q_pa));
  check_sensible(req, o, 0.10);
  CHECK(mass_err < 1e-6);
  CHECK(b == Approx(1.0).margin(0.05));
  // Sealed: the skeleton carries no tension, so u stays below the total sigma_3 (sigma'_3 >= 0,
  // the mean cell pressure against the wall's, within 2% of the cell pressure); and the water
  // cannot pull below its vapour pressure (no back pressure: u >= 2.3 kPa - 101.325 kPa).
  const double vapour_limit = 2.3e3 - 101.325e3 - req.test.back_pressure_pa;
  double s3_margin = 1e300, u_lowest = 1e300;
  for (const auto& r : o.sink.records) {
    s3_margin = std::min(s3_margin, r.sigma3_pa - r.pore_pressure_pa);
    u_lowest = std::min(u_lowest, r.pore_pressure_pa);
  }
  INFO("min sigma_3 - u " << s3_margin << " Pa, lowest u " << u_lowest << " Pa");
  CHECK(s3_margin > -0.02 * req.test.confining_pressure_pa);
  CHECK(u_lowest >= vapour_limit - 1e-6);
}

TEST_CASE("hard 2: loosest packing at constant volume liquefies statically and stays finite as contacts vanish",
          "[hard][cv]") {
  // Target porosity 0.49 with a preparation friction of 1.0 (about the loosest the preparation
  // holds); sheared with the default friction 0.5, and with 0.2, which takes p' nearer to zero.
  for (const double friction : {0.5, 0.2}) {
    auto req = small_test(0.49, 1.0, Drainage::constant_volume);
    req.material.friction = friction;
    req.test.loading.max_axial_strain = friction < 0.5 ? 0.10 : 0.05;
    const auto o = run(req);
    const auto& rec = o.sink.records;
    double z_min = 1e300, p_min = 1e300, ratio_max = 0, inertial_max = 0;
    for (const auto& r : rec) {
      z_min = std::min(z_min, r.coordination);
      p_min = std::min(p_min, r.p_eff_pa);
      ratio_max = std::max(ratio_max, r.stress_ratio);
      inertial_max = std::max(inertial_max, r.inertial_number);
    }
    print(friction < 0.5 ? "2 (friction 0.2)" : "2 (friction 0.5)", o,
          "porosity consolidated " + num(o.result.summary["porosity_after_consolidation"].get<double>()) + ", p'0 " +
              num(rec.front().p_eff_pa) + ", p'_min " + num(p_min) + ", end p' " + num(rec.back().p_eff_pa) +
              ", peak q " + num(o.result.summary["peak_q_pa"].get<double>()) + ", coordination " +
              num(rec.front().coordination) + " -> min " + num(z_min) + ", end u " + num(rec.back().pore_pressure_pa) +
              ", max q/p' " + num(ratio_max) + ", max inertial number " + num(inertial_max));
    check_sensible(req, o, 1e-9);
    CHECK(p_min < 0.1 * rec.front().p_eff_pa);
    CHECK(rec.back().pore_pressure_pa <= req.test.confining_pressure_pa * (1 + 1e-9));
    CHECK(o.result.summary["error_indicators"]["max_volume_error"].get<double>() < 1e-4);
    // sigma'_3 >= 0 bounds q/p' by 3 in compression; beyond it would be a 0/0 artefact as p' -> 0.
    CHECK(ratio_max <= 3.0);
    if (friction < 0.5) {
      CHECK(p_min < 0.02 * rec.front().p_eff_pa);
      // The contacts go with p': at least two fifths of them (4.05 -> 1.64 on these bits, 4.03 -> 2.23
      // on another realisation of the same specimen, its last bits changed).
      CHECK(z_min < 0.6 * rec.front().coordination);
    }
  }
}

TEST_CASE(
    "hard 3: 5 MPa confining: the default contact modulus is refused by name, a stiffer one gives a sensible curve",
    "[hard][stiffness]") {
  // E_c = 5e7 at 5 MPa: overlaps of ~9% of r_i + r_j and a porosity of 0.14, which no packing of
  // rigid grains reaches: a clear error rather than that curve.
  auto soft = small_test(0.40, 0.2, Drainage::drained, 5e6);
  soft.test.loading.max_axial_strain = 0.02;
  const Refusal refusal = run_expecting_refusal("3 (E_c 5e7)", soft);
  const std::string& message = refusal.message;
  CHECK_THAT(message, Catch::Contains("overlap") && Catch::Contains("contact_modulus_pa"));
  CHECK(refusal.records == 0);
  // Ten times stiffer (the advice in the message, rounded): about 1% overlap.
  auto stiff = soft;
  stiff.material.contact_modulus_pa = 5e8;
  const auto o = run(stiff);
  const auto& rec = o.sink.records;
  const double overlap = o.result.summary["error_indicators"]["mean_overlap_after_consolidation"].get<double>();
  print("3 (E_c 5e8)", o,
        "porosity consolidated " + num(o.result.summary["porosity_after_consolidation"].get<double>()) +
            ", mean overlap " + num(overlap) + ", end q " + num(rec.back().q_pa) + ", end phi " +
            num(o.result.summary["friction_angle_end_deg"].get<double>()));
  check_sensible(stiff, o, 0.05);
  CHECK(overlap < 0.02);
  CHECK(o.result.summary["porosity_after_consolidation"].get<double>() > 0.3);
}

TEST_CASE("hard 4: zero friction: q stays small, no NaN", "[hard][friction]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.material.friction = 0;
  const auto o = run(req);
  const auto& rec = o.sink.records;
  double ratio_max = 0;
  for (const auto& r : rec) ratio_max = std::max(ratio_max, r.stress_ratio);
  print("4", o,
        "end q " + num(rec.back().q_pa) + ", max q/p' " + num(ratio_max) + ", end phi " +
            num(o.result.summary["friction_angle_end_deg"].get<double>()));
  // Without friction q is small and its stick-slip fluctuations are not: it dipped to -6.1% of the
  // cell pressure on other last bits of every run (above -5% on these).
  check_sensible(req, o, 0.05, 0.10);
  CHECK(ratio_max < 0.5);
}

TEST_CASE("hard 5: radius ratio 10: the neighbour grid's cost stays bounded", "[hard][grid]") {
  auto base = small_test(0.40, 0.2, Drainage::drained);
  base.specimen.particles = 300;
  base.test.loading.max_axial_strain = 0.02;
  auto wide = base;
  wide.specimen.radius_min_m = 0.0005;
  wide.specimen.radius_max_m = 0.005;
  const auto ob = run(base);
  const auto ow = run(wide);
  const auto pss = [](const Outcome& o) { return o.result.cost["particle_steps_per_s"].get<double>(); };
  print("5 (ratio 1.5)", ob,
        "particle-steps/s " + num(pss(ob)) + ", dt " + num(ob.result.cost["time_step_s"].get<double>()) + ", builds " +
            num(ob.result.cost["neighbour_builds"].get<double>()));
  print("5 (ratio 10)", ow,
        "particle-steps/s " + num(pss(ow)) + ", dt " + num(ow.result.cost["time_step_s"].get<double>()) + ", builds " +
            num(ow.result.cost["neighbour_builds"].get<double>()) + ", end q " + num(ow.sink.records.back().q_pa));
  check_sensible(wide, ow, 0.05);
}

TEST_CASE("hard 6: 30% axial strain", "[hard][strain]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.specimen.particles = 300;
  req.test.loading.max_axial_strain = 0.30;
  req.output.record_every_axial_strain = 0.005;
  const auto o = run(req);
  const auto& rec = o.sink.records;
  print("6", o,
        "end strain " + num(rec.back().axial_strain) + ", end q " + num(rec.back().q_pa) + ", end ev " +
            num(rec.back().volumetric_strain) + ", end porosity " + num(rec.back().porosity));
  check_sensible(req, o, 0.05);
  CHECK(rec.back().axial_strain >= 0.30 - 1e-9);
}

TEST_CASE("hard 7: a bonded specimen that loses all its bonds", "[hard][bonds]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.material.bond_normal_strength_n = 0.01;
  req.material.bond_shear_strength_n = 0.01;
  const auto o = run(req);
  const auto installed = o.result.summary["bonds_installed"].get<std::size_t>();
  const auto broken = o.result.summary["bonds_broken"].get<std::size_t>();
  std::string when = "never";
  for (const auto& r : o.sink.records)
    if (r.bonds_broken >= static_cast<double>(installed)) {
      when = num(r.axial_strain);
      break;
    }
  print("7", o,
        "bonds installed " + std::to_string(installed) + ", broken " + std::to_string(broken) +
            ", all broken at axial strain " + when + ", end q " + num(o.sink.records.back().q_pa));
  check_sensible(req, o, 0.05);
  CHECK(installed > 0);
  CHECK(broken == installed);
}

TEST_CASE("hard 8: an explicit fluid solver that cannot keep up names the implicit solver", "[hard][fluid]") {
  auto req = small_test(0.40, 0.2, Drainage::undrained);
  req.fluid = FluidSpec{};
  req.fluid->solver = FluidSolver::explicit_;
  req.test.loading.max_axial_strain = 0.01;
  const Refusal refusal = run_expecting_refusal("8", req);
  const std::string& message = refusal.message;
  CHECK_THAT(message, Catch::Contains("implicit"));
}

TEST_CASE("hard 9: a time step safety far above 1 is stopped with an error naming the time step", "[hard][dt]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.numerics.time_step_safety = 5.0;  // the parser caps it at 1; a request built in C++ is not parsed
  const Refusal refusal = run_expecting_refusal("9", req);
  const std::string& message = refusal.message;
  CHECK_THAT(message, Catch::Contains("time step"));
}
