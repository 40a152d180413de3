// The pore fluid against known answers (docs/model.md section 6).
#include <catch2/catch.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "support/small_specimen.hpp"
#include "support/vector_isas.hpp"
#include "vgl/engine/pore_fluid.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/run.hpp"
#include "vgl/lab/triaxial_cell.hpp"

using namespace vgl::lab;
using vgl::engine::FluidDomain;
using vgl::engine::PoreFluid;
using vgl::engine::PoreFluidSettings;
using vgl::engine::Vec3;
using vgl::test::clay_permeability_cylinder;
using vgl::test::CollectingSink;
using vgl::test::curve_distance;

namespace {

// The shared small specimen, with the pore fluid where the test has one.
TestRequest small_test(double porosity, double preparation_friction, Drainage drainage, double kf = 2.2e9) {
  TestRequest r = vgl::test::small_test(porosity, preparation_friction, drainage);
  if (drainage != Drainage::constant_volume) {
    r.fluid = FluidSpec{};
    r.fluid->bulk_modulus_pa = kf;
  }
  return r;
}

// Terzaghi's one-way drainage over a path H: the excess pressure.
double terzaghi_pressure(double z_from_drain, double H, double tv) {
  double u = 0;
  for (int m = 0; m < 200; ++m) {
    const double M = std::numbers::pi * (2 * m + 1) / 2;
    u += 2 / M * std::sin(M * z_from_drain / H) * std::exp(-M * M * tv);
  }
  return u;
}

}  // namespace

TEST_CASE("with the grains held fixed, pressure diffuses as the 1D analytical solution", "[fluid]") {
  // A column of 1 x 1 x 20 cells, 8 grains a cell on a cubic lattice: porosity 1 - 8 V_grain / V_cell.
  const int nz = 20;
  const double h = 0.01, r = 0.002;
  vgl::engine::Grains g;
  for (int k = 0; k < 2 * nz; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) g.add({(i + 0.5) * h / 2, (j + 0.5) * h / 2, (k + 0.5) * h / 2}, r, 2650);
  const double n = 1 - 8 * (4.0 / 3.0 * std::numbers::pi * r * r * r) / (h * h * h);
  FluidDomain d;
  d.x0 = 0;
  d.x1 = h;
  d.y0 = 0;
  d.y1 = h;
  d.z0 = 0;
  d.z1 = nz * h;
  PoreFluidSettings s;
  s.bulk_modulus_pa = 2.2e9;
  s.viscosity_pa_s = 1e-3;
  s.permeability_m2 = 1e-12;
  s.n1 = 1;
  s.n2 = 1;
  s.n3 = nz;
  s.drained_top = true;  // sealed bottom and sides
  PoreFluid fluid(s, d, g);
  REQUIRE(fluid.porosity()[3] == Approx(n).epsilon(1e-9));
  const double p0 = 1e5;
  fluid.set_pressure(p0);
  const double H = nz * h;
  const double cv = s.permeability_m2 * s.bulk_modulus_pa / (s.viscosity_pa_s * n);
  const double tc = H * H / cv;
  const int steps = 4000;
  const double dt = tc / steps;
  double worst = 0;
  for (int step = 1; step <= steps / 2; ++step) {
    fluid.update(g, d, dt);
    const double tv = step * dt / tc;
    if (step % 200 != 0) continue;
    for (int k = 0; k < nz; ++k) {
      const double z_from_drain = H - (k + 0.5) * h;
      const double exact = p0 * terzaghi_pressure(z_from_drain, H, tv);
      worst = std::max(worst, std::abs(fluid.pressure()[static_cast<std::size_t>(k)] - exact) / p0);
    }
  }
  INFO("worst |P - P_exact| / P0 = " << worst);
  CHECK(worst < 0.02);
  // What left through the drained top is what the pressure lost: mass balance.
  CHECK(fluid.mass_error() < 1e-9);
}

TEST_CASE("the explicit update matches the implicit one and refuses steps beyond its limit", "[fluid]") {
  vgl::engine::Grains g;
  for (int k = 0; k < 40; ++k) g.add({0.005, 0.005, (k + 0.5) * 0.005}, 0.002, 2650);
  FluidDomain d;
  d.x0 = 0;
  d.x1 = 0.01;
  d.y0 = 0;
  d.y1 = 0.01;
  d.z0 = 0;
  d.z1 = 0.2;
  PoreFluidSettings s;
  s.bulk_modulus_pa = 1e7;
  s.permeability_m2 = 1e-12;
  s.n1 = 1;
  s.n2 = 1;
  s.n3 = 10;
  s.drained_top = true;
  PoreFluid implicit_fluid(s, d, g);
  s.implicit = false;
  PoreFluid explicit_fluid(s, d, g);
  implicit_fluid.set_pressure(1e5);
  explicit_fluid.set_pressure(1e5);
  for (int k = 0; k < 200; ++k) {
    implicit_fluid.update(g, d, 1e-3);
    explicit_fluid.update(g, d, 1e-3);
  }
  CHECK(explicit_fluid.last_substeps() >= 1);
  for (std::size_t c = 0; c < implicit_fluid.cells(); ++c)
    CHECK(explicit_fluid.pressure()[c] == Approx(implicit_fluid.pressure()[c]).margin(0.01 * 1e5));
  s.bulk_modulus_pa = 2.2e12;  // far beyond: the explicit step would need too many sub-steps
  s.permeability_m2 = 1e-6;
  PoreFluid stiff(s, d, g);
  CHECK_THROWS_WITH(stiff.update(g, d, 1e-3), Catch::Contains("implicit"));
}

TEST_CASE("Skempton's B from an undrained increment matches 1/(1 + n K_skel/K_f)", "[fluid][skempton]") {
  for (double kf : {3e6, 3e7}) {
    auto req = small_test(0.37, 0.0, Drainage::undrained, kf);
    req.test.b_check = BCheckSpec{10e3};
    req.test.loading.max_axial_strain = 0.002;
    CollectingSink sink;
    const auto res = run_triaxial(req, sink, 1);
    const double b = res.summary["skempton_b"].get<double>();
    const double k_skel = res.summary["fluid"]["skeleton_bulk_modulus_pa"].get<double>();
    const double n = res.summary["porosity_after_consolidation"].get<double>();
    const double expected = 1 / (1 + n * k_skel / kf);
    INFO("K_f " << kf << ": B " << b << ", expected " << expected << " (K_skel " << k_skel << ", n " << n << ")");
    CHECK(std::abs(b - expected) / expected < 0.05);
    // Every phase counts its steps, the probes theirs (they run on copies of the specimen).
    const auto& ph = res.cost["phases"];
    for (const char* p : {"preparation", "consolidation", "b_check", "shearing"}) {
      INFO(p);
      REQUIRE(ph.contains(p));
      CHECK(ph[p]["steps"].get<double>() > 0);
    }
    const auto& probes = ph["b_check"]["probe_steps"];
    CHECK(probes["k_skel"].get<double>() > 0);
    CHECK(probes["b_check"].get<double>() > 0);
    CHECK(probes["k_skel"].get<double>() + probes["b_check"].get<double>() == ph["b_check"]["steps"].get<double>());
    // Seconds per stage: the fluid's in shearing and in the probes' B check (run on a copy).
    for (const char* p : {"b_check", "shearing"}) {
      INFO(p);
      const auto& st = ph[p]["stages_s"];
      CHECK(st["fluid"].get<double>() > 0);
      CHECK(st["pairs"].get<double>() > 0);
      CHECK(st["servo"].get<double>() > 0);
      double counted = 0;  // inside the phase, none counted twice
      for (const auto& [k, v] : st.items())
        if (k != "other") counted += v.get<double>();
      CHECK(counted <= ph[p]["wall_s"].get<double>() * (1 + 1e-9));
    }
  }
}

TEST_CASE("coupled undrained and constant volume give the same q and u (the paper's main claim)",
          "[fluid][undrained]") {
  // A medium-dense specimen: contraction, phase transformation, then dilation (u falls below 0).
  // (A liquefying loose specimen of 600 grains is chaotic: a 10% change of the time step alone
  // moves its q curve by more than the 10% this test allows.)
  // The cylindrical cell: one lateral wall, so both methods move the same single degree of freedom
  // (in a cuboid, four independent lateral servos and a uniform volume hold are different boundaries).
  // u passes through zero, so its error is measured as the pore pressure ratio u / sigma'_3c
  // (the usual way to state it); q's as a relative L2 distance. Two specimens.
  for (std::uint64_t seed : {1u, 2u}) {
    CollectingSink coupled, cv;
    auto undrained = small_test(0.40, 0.2, Drainage::undrained),
         constant_volume = small_test(0.40, 0.2, Drainage::constant_volume);
    undrained.specimen.shape = constant_volume.specimen.shape = SpecimenShape::cylinder;
    undrained.specimen.seed = constant_volume.specimen.seed = seed;
    const auto rc = run_triaxial(undrained, coupled, 1);
    run_triaxial(constant_volume, cv, 1);
    REQUIRE(coupled.records.size() > 20);
    const auto [q_err, ru_err] = curve_distance(coupled.records, cv.records, 0.095, 100e3);
    double mass_err = 0;
    for (const auto& r : coupled.records) mass_err = std::max(mass_err, r.fluid_mass_error);
    const double k_skel_bound = 2.2e9 / 0.40 / 50;  // K_f / n > 50 K_skel holds for K_skel below this
    INFO("seed " << seed << ": relative L2 error of q " << q_err << ", RMS error of u / sigma'_3c " << ru_err);
    CHECK(q_err < 0.10);
    CHECK(ru_err < 0.05);
    // Fluid mass in the sealed specimen is conserved over the whole test.
    CHECK(mass_err < 1e-6);
    CHECK(rc.summary["fluid"]["sealed"].get<bool>());
    CHECK(k_skel_bound > 1e7);
    // Total sigma_3 held at the cell pressure while u rises.
    CHECK(coupled.records.back().sigma3_pa == Approx(100e3).epsilon(0.05));
  }
}

TEST_CASE("the paper's findings: a loose specimen is weaker undrained than drained", "[fluid][undrained]") {
  CollectingSink undrained, drained;
  auto ru = small_test(0.46, 0.5, Drainage::undrained);
  ru.test.loading.max_axial_strain = 0.06;
  auto rd = small_test(0.46, 0.5, Drainage::drained);
  rd.fluid.reset();  // a drained test run dry
  rd.test.loading.max_axial_strain = 0.06;
  run_triaxial(ru, undrained, 1);
  run_triaxial(rd, drained, 1);
  double qu = 0, qd = 0;
  for (const auto& r : undrained.records) qu = std::max(qu, r.q_pa);
  for (const auto& r : drained.records) qd = std::max(qd, r.q_pa);
  INFO("peak q undrained " << qu << ", drained " << qd);
  CHECK(qu < 0.7 * qd);
  // Loss of strength from loss of effective stress: p' fell while u rose.
  CHECK(undrained.records.back().p_eff_pa < 0.8 * undrained.records.front().p_eff_pa);
}

TEST_CASE("a drained test with a pore fluid stays drained where the permeability is high", "[fluid][drained]") {
  CollectingSink sink;
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.test.loading.max_axial_strain = 0.02;
  run_triaxial(req, sink, 1);
  double umax = 0;
  for (const auto& r : sink.records) umax = std::max(umax, std::abs(r.pore_pressure_pa));
  INFO("max |u| " << umax << " Pa");
  CHECK(umax < 0.01 * 100e3);
  double mass_err = 0;
  for (const auto& r : sink.records) mass_err = std::max(mass_err, r.fluid_mass_error);
  CHECK(mass_err < 1e-6);  // including what left through the platens
}

TEST_CASE("the paper's findings: undrained q rises with the confining pressure while the stress ratio at peak falls",
          "[fluid][undrained]") {
  // A bonded specimen, as the paper's clayey silt: cohesion weighs less at higher pressure.
  // Measured 2026-12-14 on three seeds: q/p' at peak 1.06-1.35 at 100 kPa, 0.83-0.87 at 400
  // kPa; between 100 and 200 kPa the seeds scatter (+-0.15) more than the trend, so the test
  // takes 100 and 400 kPa on two seeds, each of which must show both findings.
  for (int seed : {1, 2}) {
    std::vector<double> q, ratio;
    for (double pc : {100e3, 400e3}) {
      auto req = small_test(0.42, 0.3, Drainage::undrained);
      req.specimen.shape = SpecimenShape::cylinder;
      req.specimen.seed = static_cast<std::uint64_t>(seed);
      req.test.confining_pressure_pa = pc;
      req.material.bond_normal_strength_n = 10;
      req.material.bond_shear_strength_n = 10;
      CollectingSink sink;
      const auto res = run_triaxial(req, sink, 1);
      CHECK(res.summary["bonds_installed"].get<double>() > 0);
      q.push_back(res.summary["peak_q_pa"].get<double>());
      ratio.push_back(res.summary["peak_stress_ratio"].get<double>());
    }
    INFO("seed " << seed << ": peak q " << q[0] << ", " << q[1] << "; q/p' at peak " << ratio[0] << ", " << ratio[1]);
    CHECK(q[0] < q[1]);
    CHECK(ratio[0] > ratio[1]);
  }
}

namespace {

double mean_over(const std::vector<TriaxialRecord>& rec, double eps_from, double TriaxialRecord::*field) {
  double s = 0;
  int n = 0;
  for (const auto& r : rec)
    if (r.axial_strain >= eps_from - 1e-12) {
      s += r.*field;
      ++n;
    }
  return n ? s / n : 0;
}

std::pair<double, double> range_of(const std::vector<TriaxialRecord>& rec, double TriaxialRecord::*field) {
  double lo = 1e300, hi = -1e300;
  for (const auto& r : rec) {
    lo = std::min(lo, r.*field);
    hi = std::max(hi, r.*field);
  }
  return {lo, hi};
}

}  // namespace

TEST_CASE("real water at k = 1e-14: coupled undrained matches constant volume; an unstable interval is refused",
          "[fluid][permeability]") {
  // The medium-dense cylinder of the main-claim test, with water of 2.2 GPa and a clayey
  // silt's permeability: the coupling interval is chosen from the fluid's time scale. Six
  // specimens (seeds 1-6; bench/main_claim_seeds prints their figures: q 0.024-0.076, u's RMS
  // 0.003-0.020 of sigma'_3c, 2026-12-25), about 2 s each.
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    CollectingSink coupled, cv;
    const auto rc = run_triaxial(clay_permeability_cylinder(Drainage::undrained, seed), coupled, 1);
    run_triaxial(clay_permeability_cylinder(Drainage::constant_volume, seed), cv, 1);
    const auto [q_err, ru_err] = curve_distance(coupled.records, cv.records, 0.045, 100e3);
    const auto& fl = rc.summary["fluid"];
    const double k_skel = fl["skeleton_bulk_modulus_pa"].get<double>(),
                 n = rc.summary["porosity_after_consolidation"].get<double>();
    INFO("seed " << seed << ": relative L2 error of q " << q_err << ", RMS error of u / sigma'_3c " << ru_err
                 << "; K_skel " << k_skel << ", B " << rc.summary["skempton_b"] << ", intervals "
                 << fl["coupling_interval"]);
    // The two runs start from one specimen and part as any two realisations do (0.120 in q on
    // other last bits of every run; the references' chaos floor is 4-8% in peak q).
    CHECK(q_err < 0.15);
    CHECK(ru_err < 0.10);
    // Constant volume stands for undrained only where the water is far stiffer than the skeleton.
    CHECK(2.2e9 / n > 50 * k_skel);
    CHECK(rc.summary["skempton_b"].get<double>() == Approx(1 / (1 + n * k_skel / 2.2e9)).margin(0.05));
    CHECK(fl["coupling_interval"]["max"].get<int>() >= 1);
    // The lateral servo within 2% of the cell pressure: seeds 1-6 spanned 0.03-1.55% (2026-12-25;
    // 1% held only at some).
    const auto [s3_lo, s3_hi] = range_of(coupled.records, &TriaxialRecord::sigma3_pa);
    CHECK(s3_lo > 0.98 * 100e3);
    CHECK(s3_hi < 1.02 * 100e3);
  }
  // Forces held over 10 steps are unstable against this fluid: refused, naming the field and the limit.
  auto undrained = clay_permeability_cylinder(Drainage::undrained);
  undrained.numerics.fluid_coupling_interval = 10;
  undrained.test.b_check.reset();
  CollectingSink refused;
  CHECK_THROWS_WITH(
      run_triaxial(undrained, refused, 1),
      Catch::Contains("numerics.fluid_coupling_interval 10 is unstable") && Catch::Contains("stable limit is"));
}

TEST_CASE("a long coupling interval keeps the lateral servo on the cell pressure", "[fluid][servo]") {
  // The pressure behind the lateral wall answers only every interval: the servo's integral term,
  // summing the same error for 50 steps, swung sigma_3 from -5 to 326 kPa (and the run reported
  // a peak q) until its gain was held per fluid step.
  const auto parsed = parse_request(nlohmann::json::parse(R"({"quality": "fast",
      "specimen": {"shape": "cuboid", "particles": 1500, "porosity": 0.40, "preparation_friction": 0.2, "seed": 1},
      "fluid": {}, "numerics": {"fluid_coupling_interval": 50},
      "test": {"drainage": "undrained", "confining_pressure_pa": 100000,
               "loading": {"type": "monotonic", "axial_strain_rate_per_s": 0.2, "max_axial_strain": 0.05}},
      "output": {"record_every_axial_strain": 0.0025, "snapshot_axial_strains": []}})"));
  REQUIRE(parsed.ok());
  CollectingSink sink;
  const auto rc = run_triaxial(parsed.tests.front(), sink, 1);
  REQUIRE(rc.summary["fluid"]["coupling_interval"]["max"].get<int>() == 50);
  REQUIRE(sink.records.size() > 10);
  const auto [s3_lo, s3_hi] = range_of(sink.records, &TriaxialRecord::sigma3_pa);
  INFO("sigma_3 " << s3_lo << " .. " << s3_hi << " Pa");
  CHECK(s3_lo > 0.98 * 100e3);
  CHECK(s3_hi < 1.02 * 100e3);
}

TEST_CASE("partial drainage: from k = 1e-10 (drained) to sealed, u and the volume change move between the answers",
          "[fluid][permeability][drained]") {
  // A loose, contractive specimen with real water, drained through both platens, sheared at 1 /s
  // to 3%: the drainage time factor T = c_v t / H_dr^2 falls with k; u rises from ~0 (drained)
  // towards the sealed answer, and the contraction falls from the drained one towards 0.
  struct Point {
    double k, tv, u, ev;
  };
  std::vector<Point> points;
  for (double k : {1e-10, 1e-11, 1e-12, 1e-14, 0.0}) {  // 0: sealed
    auto req = small_test(0.44, 0.5, k > 0 ? Drainage::drained : Drainage::undrained);
    req.specimen.shape = SpecimenShape::cylinder;
    req.test.loading.max_axial_strain = 0.03;
    req.fluid->permeability_m2 = k > 0 ? k : 1e-13;
    CollectingSink sink;
    const auto res = run_triaxial(req, sink, 1);
    const double tv = res.summary["fluid"]["drainage_time_factor"].get<double>();
    points.push_back({k, tv, mean_over(sink.records, 0.02, &TriaxialRecord::pore_pressure_pa),
                      mean_over(sink.records, 0.02, &TriaxialRecord::volumetric_strain)});
    INFO("k " << k << ": T " << tv << " (" << res.summary["fluid"]["drainage_regime"] << "), u " << points.back().u
              << " Pa, eps_v " << points.back().ev << ", intervals " << res.summary["fluid"]["coupling_interval"]);
    const auto [s3_lo, s3_hi] = range_of(sink.records, &TriaxialRecord::sigma3_pa);
    CHECK(s3_lo > 0.99 * 100e3);  // the cell pressure held within 1% whatever the drainage
    CHECK(s3_hi < 1.01 * 100e3);
    if (k == 1e-10) {
      CHECK(res.summary["fluid"]["drainage_regime"] == "drained");
      const auto [u_lo, u_hi] = range_of(sink.records, &TriaxialRecord::pore_pressure_pa);
      CHECK(std::max(-u_lo, u_hi) < 0.05 * 100e3);  // |u| < 5% of sigma'_3
    }
  }
  const auto text = [&] {
    std::string t;
    for (const auto& p : points)
      t += "k " + std::to_string(p.k) + ": T " + std::to_string(p.tv) + ", u " + std::to_string(p.u) + ", eps_v " +
           std::to_string(p.ev) + "; ";
    return t;
  }();
  INFO(text);
  for (std::size_t i = 1; i + 1 < points.size(); ++i) {  // the platen-drained tests, k falling
    CHECK(points[i].tv < points[i - 1].tv);
    CHECK(points[i].u > points[i - 1].u);
    CHECK(points[i].ev < points[i - 1].ev);
  }
  const Point &tight = points[points.size() - 2], &sealed = points.back();
  CHECK(tight.tv < 0.01);
  CHECK(sealed.tv == 0);
  CHECK(std::abs(sealed.ev) < 1e-4);
  // At T < 0.01 the platen-drained test is nearly the sealed one: within 15% (the drained
  // boundary's pressure drop is spread over half a fluid cell, more than the true layer).
  CHECK(std::abs(tight.u - sealed.u) < 0.15 * sealed.u);
}

TEST_CASE("cavitation: a dense specimen without back pressure stops at the vapour pressure; 300 kPa of it does not",
          "[fluid][cavitation]") {
  // Dense and dilative at an effective 50 kPa: undrained, u falls by more than the 99 kPa an
  // unpressurised specimen's water can give (atmospheric less vapour pressure).
  std::vector<double> q_end, u_min;
  for (double back : {0.0, 300e3}) {
    auto req = small_test(0.37, 0.0, Drainage::undrained);
    req.specimen.shape = SpecimenShape::cylinder;
    req.test.back_pressure_pa = back;
    req.test.confining_pressure_pa = back + 50e3;
    req.test.loading.max_axial_strain = 0.10;
    CollectingSink sink;
    const auto res = run_triaxial(req, sink, 1);
    const auto& cav = res.summary["fluid"]["cavitation"];
    const auto [lo, hi] = range_of(sink.records, &TriaxialRecord::pore_pressure_pa);
    INFO("back pressure " << back << ": u " << lo << ".." << hi << " Pa, cavitation " << cav);
    q_end.push_back(mean_over(sink.records, 0.09, &TriaxialRecord::q_pa));
    u_min.push_back(lo - back);
    if (back == 0) {
      CHECK(cav["reached"].get<bool>());
      CHECK(lo + 101.325e3 >= 2.3e3 - 1e-6);  // never below the vapour pressure
      CHECK(lo + 101.325e3 < 2.3e3 + 10e3);   // and it reaches it
      bool noted = false;
      for (const auto& note : res.notes)
        noted = noted || note.get<std::string>().find("cavitated") != std::string::npos;
      CHECK(noted);
    } else {
      CHECK_FALSE(cav["reached"].get<bool>());
    }
  }
  INFO("excess u min " << u_min[0] << ", " << u_min[1] << "; q at the end " << q_end[0] << ", " << q_end[1]);
  CHECK(u_min[1] < -101.325e3 + 2.3e3 - 20e3);  // with back pressure the suction goes on
  CHECK(q_end[0] < 0.9 * q_end[1]);             // cavitation caps the strength
}

TEST_CASE("dense specimens that cavitate keep the cell pressure on the default settings, at every seed",
          "[fluid][cavitation][servo]") {
  // Once cells cavitate their water no longer answers the lateral wall; a servo that still
  // counted its stiffness moved the wall too slowly for the dilating skeleton and lost sigma_3
  // (62-66 kPa against 50, the run stopped) at all of seeds 1-8 on the `balanced` settings.
  for (int seed : {2, 3, 4}) {
    const std::string body = R"({
        "specimen": {"shape": "cylinder", "particles": 600, "porosity": 0.37, "preparation_friction": 0.0,
                     "seed": )" +
                             std::to_string(seed) + R"(},
        "fluid": {"bulk_modulus_pa": 2.2e9},
        "test": {"drainage": "undrained", "confining_pressure_pa": 50000, "back_pressure_pa": 0,
                 "loading": {"type": "monotonic", "axial_strain_rate_per_s": 1.0, "max_axial_strain": 0.10}},
        "output": {"record_every_axial_strain": 0.0025, "snapshot_axial_strains": []}})";
    const auto parsed = parse_request(nlohmann::json::parse(body));
    REQUIRE(parsed.ok());
    CollectingSink sink;
    const auto rc = run_triaxial(parsed.tests.front(), sink, 1);
    const auto& cav = rc.summary["fluid"]["cavitation"];
    const auto [s3_lo, s3_hi] = range_of(sink.records, &TriaxialRecord::sigma3_pa);
    INFO("seed " << seed << ": cavitation " << cav << ", sigma_3 " << s3_lo << " .. " << s3_hi << " Pa");
    REQUIRE(cav["reached"].get<bool>());
    CHECK(sink.records.back().axial_strain > 0.099);  // the whole test ran
    // Within 2%: 0.9% the most at seeds 1-8, 1.1% at seeds 2-4 on other last bits (the power
    // iteration's sums in another order), against 24-32% before.
    CHECK(s3_lo > 0.98 * 50e3);
    CHECK(s3_hi < 1.02 * 50e3);
  }
}

TEST_CASE("coupled cyclic undrained loading builds pore pressure cycle by cycle", "[fluid][cyclic]") {
  auto req = small_test(0.44, 0.5, Drainage::undrained);
  req.specimen.shape = SpecimenShape::cylinder;
  req.fluid->permeability_m2 = 1e-12;
  req.test.loading.type = LoadingType::cyclic;
  req.test.loading.deviator_amplitude_pa = 15e3;
  req.test.loading.frequency_hz = 20;
  req.test.loading.cycles = 4;
  req.test.loading.stop_pore_pressure_ratio = 0.9;
  req.test.loading.stop_double_amplitude_strain = 0.05;
  CollectingSink sink;
  const auto res = run_triaxial(req, sink, 1);
  std::vector<double> u_cycle;  // mean u over each cycle (50 records a cycle)
  for (std::size_t k = 0; k + 50 <= sink.records.size(); k += 50) {
    double s = 0;
    for (std::size_t j = k; j < k + 50; ++j) s += sink.records[j].pore_pressure_pa;
    u_cycle.push_back(s / 50);
  }
  INFO("u per cycle: " <<
       [&] {
         std::string s;
         for (double u : u_cycle) s += std::to_string(static_cast<int>(u)) + " ";
         return s;
       }() << "; cycles to liquefaction "
                       << res.summary["cycles_to_liquefaction"]);
  REQUIRE(u_cycle.size() >= 2);
  for (std::size_t k = 1; k < u_cycle.size(); ++k) CHECK(u_cycle[k] > u_cycle[k - 1]);
  CHECK(u_cycle.back() > u_cycle.front() + 5e3);
}

TEST_CASE("a skeleton sliding past the fluid grid carries its water: no pressure where nothing deforms",
          "[fluid][advection]") {
  // A sealed column of grains that grow with height (porosity 0.60 at the bottom to 0.50 at
  // the top), held still while the grid slides up by 0.4 of a cell: the skeleton does not
  // deform, so the known answer is no pressure. Without the water carried across the faces,
  // each cell would see its solid change by the porosity contrast and the water (2.2 GPa)
  // answer with K_f / n times it. The grains reach two cells beyond each end (the end cells
  // count those beyond as theirs), and the check is on the cells between.
  const int nz = 12, layers = 2 * (nz + 4);
  const double h = 0.01;
  vgl::engine::Grains g;
  for (int k = 0; k < layers; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i)
        g.add({(i + 0.5) * h / 2, (j + 0.5) * h / 2, (k + 0.5) * h / 2 - 2 * h}, 0.00228 + 0.00018 * k / layers, 2650);
  double p_max[2] = {0, 0};
  for (bool carry : {true, false}) {
    FluidDomain d;
    d.x1 = d.y1 = h;
    d.z1 = nz * h;
    PoreFluidSettings s;
    s.permeability_m2 = 1e-18;  // the water cannot flow away in the time the grid slides
    s.n1 = s.n2 = 1;
    s.n3 = nz;
    s.advect_with_grains = carry;
    PoreFluid fluid(s, d, g);
    for (int step = 0; step < 40; ++step) {
      d.z0 += 0.01 * h;
      d.z1 += 0.01 * h;
      fluid.update(g, d, 1e-6);
    }
    for (int k = 2; k < nz - 2; ++k)
      p_max[carry ? 0 : 1] = std::max(p_max[carry ? 0 : 1], std::abs(fluid.pressure()[static_cast<std::size_t>(k)]));
    CHECK(fluid.mass_error() < 1e-12);
  }
  INFO("max |P| carried " << p_max[0] << " Pa, left out " << p_max[1] << " Pa");
  CHECK(p_max[1] > 1e6);  // leaving it out: MPa where nothing deforms
  // Carried: the residual is second order (e = n / (1 - n) taken at the porosity each grain
  // left); measured 2026-12-16: 814 Pa against 1.09e7 Pa.
  CHECK(p_max[0] < 1e-3 * p_max[1]);
}

namespace {

// Radial drainage of a cylinder to its lateral wall, free strain (Rendulic): the degree of
// consolidation 1 - sum 4 / a_n^2 exp(-a_n^2 T), a_n the roots of J0, T = c_v t / R^2.
double radial_degree_free_strain(double tr) {
  double s = 0;
  for (int m = 1; m <= 60; ++m) {
    double a = (m - 0.25) * std::numbers::pi;  // McMahon's start, then Newton on J0 (J0' = -J1)
    for (int it = 0; it < 20; ++it) a += std::cyl_bessel_j(0.0, a) / std::cyl_bessel_j(1.0, a);
    s += 4 / (a * a) * std::exp(-a * a * tr);
  }
  return 1 - s;
}
// The same with equal strain (rigid platens: every vertical line settles alike; Barron 1948
// without a drain well): the mean pressure decays as exp(-8 T).
double radial_degree_equal_strain(double tr) { return 1 - std::exp(-8 * tr); }

// The time factor at which a degree of consolidation is reached (bisection; U rises with T).
double time_factor_at(double (*degree)(double), double u) {
  double lo = 1e-6, hi = 10;
  for (int it = 0; it < 100; ++it) {
    const double mid = std::sqrt(lo * hi);
    (degree(mid) < u ? lo : hi) = mid;
  }
  return std::sqrt(lo * hi);
}

// One load step through run_triaxial on an elastic skeleton (every contact bonded, bonds that do
// not break: Terzaghi's theory takes an elastic skeleton).
struct LoadStep {
  nlohmann::json summary;
  std::vector<TriaxialRecord> records;
  bool small_cells_noted = false;  // the note on fluid cells below 3 grain diameters
};
// A cylinder other than the small specimen's (its grains stay about 7.3 mm across).
struct Cylinder {
  int particles = 600;
  double diameter_m = 0.05, height_m = 0.1;
  std::uint64_t seed = 1;
};
LoadStep load_step(SpecimenShape shape, DrainageBoundary boundary, double permeability, double duration,
                   double cell_size, LateralWall lateral = LateralWall::held, const Cylinder& cylinder = {},
                   std::uint64_t cuboid_seed = 0) {
  auto req = small_test(0.38, 0.1, Drainage::drained);
  req.specimen.shape = shape;
  if (cuboid_seed > 0) req.specimen.seed = cuboid_seed;
  if (shape == SpecimenShape::cylinder) {
    req.specimen.particles = cylinder.particles;
    req.specimen.diameter_m = cylinder.diameter_m;
    req.specimen.height_m = cylinder.height_m;
    req.specimen.seed = cylinder.seed;
  }
  req.material.bond_normal_strength_n = req.material.bond_shear_strength_n = 1e9;
  req.test.drainage_boundary = boundary;
  req.test.loading.type = LoadingType::load_step;
  req.test.loading.axial_stress_increment_pa = 20e3;
  req.test.loading.duration_s = duration;
  req.test.loading.lateral = lateral;
  req.fluid->permeability_m2 = permeability;
  req.fluid->cell_size_m = cell_size;
  CollectingSink sink;
  const auto res = run_triaxial(req, sink, 1);
  bool noted = false;
  for (const auto& n : res.notes) noted = noted || n.get<std::string>().rfind("fluid.cell_size_m", 0) == 0;
  return {res.summary, sink.records, noted};
}

}  // namespace

TEST_CASE("Terzaghi's consolidation through run_triaxial: a load step drained through both platens",
          "[fluid][terzaghi][load_step]") {
  // Oedometric (lateral walls held), drained top and bottom (H_dr = H / 2), real water, the shipped
  // coupling (interval chosen, water carried with the grains). t50 and t90 from the curve's degree
  // of consolidation (settlement over the drained copy's) against Terzaghi's series with
  // c_v = k / (mu (1/M + n / K_f)), M the lab's own drained measurement under the same step.
  // Two grids within model.md's cells of 3 to 6 mean diameters (d = 7.8 mm): 2 x 2 x 4 (2.5 cm cubes)
  // and 2 x 2 x 3 (2.5 x 2.5 x 3.3 cm). Measured 2026-12-16: t50 +0.2% and +6.1%, t90 -2.0% and -5.4%.
  // One specimen of a few hundred grains scatters about that: over seeds 1-6 (2026-12-25) t50 -4.9%
  // to +9.8% and t90 -14.8% to +10.2% on the finer grid, t50 +0.3% to +6.1% and t90 -16.5% to -4.0%
  // on the coarser; their means +2.0% / -1.2% and +2.9% / -8.3% (the coarser grid's t90 runs 8% early;
  // seeds 1-3 on other last bits -10.2%). So each seed within 20%, and the mean of three within 10%
  // in t50 and 15% in t90.
  // Finer grids run ahead (3 x 3 x 6, 2.1 d: t50 -22%, t90 -13%; 4 x 4 x 8, 1.6 d: -22%, -16%): they
  // resolve the soft grain layers at the drained platens, which a layered continuum puts 26% / 15%
  // ahead of the uniform series (bench/layered_consolidation.py); the lab notes cells below 3
  // diameters (docs/model.md section 4, docs/validation.md).
  for (const double cell_size : {0.025, 0.031}) {
    double t50_error = 0, t90_error = 0;
    constexpr int kSeeds = 3;
    for (std::uint64_t seed = 1; seed <= kSeeds; ++seed) {
      const auto r = load_step(SpecimenShape::cuboid, DrainageBoundary::platens, 2e-12, 0.12, cell_size,
                               LateralWall::held, {}, seed);
      const auto& fl = r.summary["fluid"];
      const auto& c = r.summary["consolidation"];
      const double cv = fl["consolidation_coefficient_m2_s"].get<double>(), hdr = fl["drainage_path_m"].get<double>();
      const double t50 = 0.197 * hdr * hdr / cv, t90 = 0.848 * hdr * hdr / cv;
      INFO("cells " << fl["cells"] << ", M " << fl["constrained_modulus_pa"] << " Pa, c_v " << cv << " m^2/s, H_dr "
                    << hdr << " m; t50 " << c["t50_s"] << " s (Terzaghi " << t50 << "), t90 " << c["t90_s"]
                    << " s (Terzaghi " << t90 << "); end U " << c["end_degree_of_consolidation"] << ", intervals "
                    << fl["coupling_interval"]);
      REQUIRE(c["t90_s"].is_number());
      INFO("seed " << seed);
      CHECK(std::abs(c["t50_s"].get<double>() - t50) / t50 < 0.20);
      CHECK(std::abs(c["t90_s"].get<double>() - t90) / t90 < 0.20);
      t50_error += (c["t50_s"].get<double>() - t50) / t50 / kSeeds;
      t90_error += (c["t90_s"].get<double>() - t90) / t90 / kSeeds;
      // The water carries the step at first (the centre's pressure near the increment) and has left at the end.
      double u_centre = 0;
      for (const auto& rec : r.records) u_centre = std::max(u_centre, rec.pore_pressure_center_pa);
      CHECK(u_centre > 0.7 * 20e3);
      CHECK(std::abs(r.records.back().pore_pressure_pa) < 0.05 * 20e3);
      // The platen servo holds the total axial stress within the issue's 1% (before the drained platens'
      // servo answered the grains alone: 1.6%, and 10% of the increment short early on).
      const auto [s1_lo, s1_hi] =
          range_of(std::vector<TriaxialRecord>(r.records.begin() + 5, r.records.end()), &TriaxialRecord::sigma1_pa);
      CHECK(s1_lo > 120e3 - 0.01 * 120e3);
      CHECK(s1_hi < 120e3 + 0.01 * 120e3);
      CHECK_FALSE(r.small_cells_noted);  // 3.2 and 4.3 diameters: within the bound
    }
    INFO("cell " << cell_size << " m: mean of " << kSeeds << " seeds, t50 " << t50_error << ", t90 " << t90_error);
    CHECK(std::abs(t50_error) < 0.10);
    CHECK(std::abs(t90_error) < 0.15);
  }
}

TEST_CASE("radial consolidation through run_triaxial: a cylinder drained through its lateral wall only",
          "[fluid][radial][load_step]") {
  // Sealed platens, the lateral wall drained and held, the step on the platens. Rigid platens make
  // every vertical line settle alike (equal strain): the known answer is Barron's equal-strain
  // decay exp(-8 T), T = c_v t / R^2 (the free-strain Bessel series, Rendulic's, is printed).
  // The cylinder is 8.8 x 10 cm with 1,858 grains: R = 6.1 mean diameters, so that 2 rings of
  // cells are 3.1 diameters wide (model.md's bound; no small-cell note). Measured 2026-12-18,
  // seeds 1 and 2: t50 -0.8%, -1.6%, t90 -3.9%, +0.2% of equal strain (free strain: t50 +36%,
  // t90 -17%; seed 3 at k = 5.9e-12: -3.1%, -3.6%). The small specimen (R = 3.3 diameters, cells 1.8) read -12% / -10%;
  // a flat disc of the same R (H = 4 diameters) runs as free strain early (t50 -19% to -30%, t90 within 4%): its
  // unbonded end layers, soft against the platens, let the drained rim settle first, so the equal-strain answer needs a
  // specimen taller than its ends (docs/validation.md). Before the servo took the water behind a sealed platen, the
  // platen overshot to 140 kPa and the run cavitated: the total axial stress is checked here too.
  for (const std::uint64_t seed : {1, 2}) {
    const auto r = load_step(SpecimenShape::cylinder, DrainageBoundary::lateral, 6e-12, 0.02, 0.0235, LateralWall::held,
                             {1858, 0.088, 0.1, seed});
    const auto& fl = r.summary["fluid"];
    const auto& c = r.summary["consolidation"];
    const double cv = fl["consolidation_coefficient_m2_s"].get<double>(), R = fl["drainage_path_m"].get<double>();
    const double free50 = time_factor_at(radial_degree_free_strain, 0.5) * R * R / cv,
                 free90 = time_factor_at(radial_degree_free_strain, 0.9) * R * R / cv,
                 eq50 = time_factor_at(radial_degree_equal_strain, 0.5) * R * R / cv,
                 eq90 = time_factor_at(radial_degree_equal_strain, 0.9) * R * R / cv;
    INFO("seed " << seed << ": cells " << fl["cells"] << ", M " << fl["constrained_modulus_pa"] << " Pa, c_v " << cv
                 << " m^2/s, R " << R << " m; t50 " << c["t50_s"] << " s (free strain " << free50 << ", equal strain "
                 << eq50 << "), t90 " << c["t90_s"] << " s (free " << free90 << ", equal " << eq90 << "); end U "
                 << c["end_degree_of_consolidation"]);
    REQUIRE(c["t90_s"].is_number());
    CHECK(std::abs(c["t50_s"].get<double>() - eq50) / eq50 < 0.10);
    CHECK(std::abs(c["t90_s"].get<double>() - eq90) / eq90 < 0.10);
    CHECK(c["end_degree_of_consolidation"].get<double>() > 0.95);
    CHECK_FALSE(fl["cavitation"]["reached"].get<bool>());
    CHECK_FALSE(r.small_cells_noted);  // 2 rings of 2.24 cm: 3.1 mean diameters
    const auto [s1_lo, s1_hi] =
        range_of(std::vector<TriaxialRecord>(r.records.begin() + 50, r.records.end()), &TriaxialRecord::sigma1_pa);
    CHECK(s1_lo > 120e3 - 0.01 * 120e3);
    CHECK(s1_hi < 120e3 + 0.01 * 120e3);
  }
  // The small-cell note where cells are under 3 diameters: the small specimen's radial grid (1.8).
  CHECK(load_step(SpecimenShape::cylinder, DrainageBoundary::lateral, 2e-12, 0.002, 0.0125).small_cells_noted);
}

TEST_CASE("a load step at the cell pressure: sigma_3 held, u starts near a third of the step, the drained settlement",
          "[fluid][load_step][cell_pressure]") {
  // The lateral wall servoed to the cell pressure, the platens drained, k = 1e-11 (T ~ 1.7 by the
  // end). Known answers: the total lateral stress stays at the cell pressure (the issue's 1%); the
  // water takes the mean total stress change at first, Delta sigma_1 / 3 on an isotropic elastic
  // skeleton with B ~ 1 (Skempton's A = 1/3; the oedometer of the Terzaghi test takes all of it);
  // at the end the settlement is the drained copy's under the same triaxial increment and u has left.
  const auto r =
      load_step(SpecimenShape::cuboid, DrainageBoundary::platens, 1e-11, 0.03, 0.025, LateralWall::cell_pressure);
  const auto& c = r.summary["consolidation"];
  double u_centre = 0;
  for (const auto& rec : r.records) u_centre = std::max(u_centre, rec.pore_pressure_center_pa);
  const auto [s3_lo, s3_hi] =
      range_of(std::vector<TriaxialRecord>(r.records.begin() + 5, r.records.end()), &TriaxialRecord::sigma3_pa);
  INFO("sigma_3 " << s3_lo << " .. " << s3_hi << " Pa; peak centre u " << u_centre << " Pa; end U "
                  << c["end_degree_of_consolidation"] << ", end u " << r.records.back().pore_pressure_pa << " Pa");
  CHECK(s3_lo > 100e3 * 0.99);
  CHECK(s3_hi < 100e3 * 1.01);
  CHECK(u_centre > 0.2 * 20e3);
  CHECK(u_centre < 0.5 * 20e3);
  CHECK(std::abs(c["end_degree_of_consolidation"].get<double>() - 1) < 0.05);
  CHECK(std::abs(r.records.back().pore_pressure_pa) < 0.05 * 20e3);
}

TEST_CASE("the fluid alone under Terzaghi's own skeleton motion: a grid that follows the top platen",
          "[fluid][advection][terzaghi]") {
  // A unit check of the fluid with the grains moved as Terzaghi's elastic skeleton moves (no DEM):
  // a sealed bottom held still, a drained top platen that settles, the grid tied to both, so the
  // grid compresses evenly while the skeleton compresses near the drain first and the grains slide
  // through the cells. The known answer is Terzaghi's pressure. Without the water carried across
  // the faces, a cell the consolidation has not reached sees its void shrink by n times the grid's
  // strain, and the pressure there is wrong by a share of order n.
  const int nz = 16;
  const double h = 0.01, r = 0.002, H = nz * h;
  const double M = 1e7, dsigma = 1e5, kf = 2.2e9, mu = 1e-3, k = 1e-10;
  std::vector<Vec3> z0;
  vgl::engine::Grains g0;
  for (int kk = 0; kk < 2 * nz; ++kk)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        g0.add({(i + 0.5) * h / 2, (j + 0.5) * h / 2, (kk + 0.5) * h / 2}, r, 2650);
        z0.push_back(g0.position.back());
      }
  const double n = 1 - 8 * (4.0 / 3.0 * std::numbers::pi * r * r * r) / (h * h * h);
  const double cv = k / (mu * (1 / M + n / kf)), tc = H * H / cv;
  const double u0 = dsigma / (1 + n * M / kf);  // the undrained share of the step
  // Terzaghi's settlement below a height z (from the sealed bottom): int_0^z (dsigma - u) / M, the
  // series integrated term by term (cos of the m-th term vanishes at the sealed bottom).
  const auto displacement = [&](double z, double tv) {
    double s = 0;
    for (int m = 0; m < 100; ++m) {
      const double Mm = std::numbers::pi * (2 * m + 1) / 2;
      s += 2 / (Mm * Mm) * H * std::cos(Mm * (H - z) / H) * std::exp(-Mm * Mm * tv);
    }
    return (dsigma * z - u0 * s) / M;
  };
  double worst[2] = {0, 0};
  for (bool carry : {true, false}) {
    vgl::engine::Grains g = g0;
    const auto place = [&](double tv) {
      for (std::size_t q = 0; q < g.size(); ++q) g.position[q].z = z0[q].z - displacement(z0[q].z, tv);
    };
    FluidDomain d;
    d.x1 = d.y1 = h;
    const auto top = [&](double tv) { return H - displacement(H, tv); };
    place(0);
    d.z1 = top(0);
    PoreFluidSettings s;
    s.bulk_modulus_pa = kf;
    s.viscosity_pa_s = mu;
    s.permeability_m2 = k;
    s.n1 = s.n2 = 1;
    s.n3 = nz;
    s.drained_top = true;
    s.advect_with_grains = carry;
    PoreFluid fluid(s, d, g);
    fluid.set_pressure(u0);
    const int steps = 1000;
    const double dt = 0.5 * tc / steps;
    for (int step = 1; step <= steps; ++step) {
      const double tv = step * dt / tc;
      place(tv);
      d.z1 = top(tv);
      fluid.update(g, d, dt);
      if (step % 50 != 0) continue;
      for (int c = 0; c < nz; ++c) {
        const double zc = (c + 0.5) / nz * d.z1;  // the cell's centre now; Terzaghi's z is the grain's
        const double exact = u0 * terzaghi_pressure(H - (zc + displacement(zc, tv)), H, tv);
        worst[carry ? 0 : 1] =
            std::max(worst[carry ? 0 : 1], std::abs(fluid.pressure()[static_cast<std::size_t>(c)] - exact) / u0);
      }
    }
  }
  INFO("worst |P - P_Terzaghi| / u0: carried " << worst[0] << ", left out " << worst[1]);
  CHECK(worst[0] < 0.02);
  CHECK(worst[1] > 0.05);
}

TEST_CASE("a load step request: parsed, and refused naming the field and its range", "[fluid][load_step][request]") {
  using nlohmann::json;
  const auto errors_of = [](const json& body) {
    std::string t;
    for (const auto& e : parse_request(body).errors) t += e.path + ": " + e.message + "\n";
    return t;
  };
  const json ok = {{"fluid", {{"permeability_m2", 1e-12}}},
                   {"test",
                    {{"drainage", "drained"},
                     {"drainage_boundary", "lateral"},
                     {"loading", {{"type", "load_step"}, {"axial_stress_increment_pa", 20e3}, {"duration_s", 0.5}}}}}};
  const auto parsed = parse_request(ok);
  REQUIRE(parsed.ok());
  const auto& l = parsed.tests.at(0).test.loading;
  CHECK(l.type == LoadingType::load_step);
  CHECK(*l.axial_stress_increment_pa == 20e3);
  CHECK(l.lateral == LateralWall::held);
  CHECK(parsed.tests.at(0).test.drainage_boundary == DrainageBoundary::lateral);
  CHECK(parse_request(to_json(parsed.tests.at(0))).ok());  // the resolved request parses to itself
  json no_increment = ok;
  no_increment["test"]["loading"].erase("axial_stress_increment_pa");
  CHECK_THAT(errors_of(no_increment), Catch::Contains("test.loading.axial_stress_increment_pa: a load step needs") &&
                                          Catch::Contains("(0, 1e8]"));
  json negative = ok;
  negative["test"]["loading"]["duration_s"] = -1;
  CHECK_THAT(errors_of(negative), Catch::Contains("test.loading.duration_s: must be in (0, 1e6]"));
  json dry = ok;
  dry.erase("fluid");
  CHECK_THAT(errors_of(dry), Catch::Contains("fluid: a load step consolidates the pore fluid"));
  json monotonic = ok;
  monotonic["test"]["loading"]["type"] = "monotonic";
  CHECK_THAT(errors_of(monotonic), Catch::Contains("test.loading.axial_stress_increment_pa: an axial stress increment "
                                                   "needs a load step"));
  json lateral = ok;
  lateral["test"]["loading"]["lateral"] = "free";
  CHECK_THAT(errors_of(lateral), Catch::Contains("test.loading.lateral: must be \"held\" or \"cell_pressure\""));
}

TEST_CASE("drained with real water at k = 1e-10: the cell pressure within 1% on medium-dense and dense specimens",
          "[fluid][drained][permeability]") {
  // The issue's bar. As shearing began, the lateral servo's integral term learnt the drainage-driven
  // wall motion too slowly: sigma_3 dipped 1.1% (dense) to 1.4% at the first record; measured
  // 2026-12-16 with the faster lateral integral: within 0.3% on both, to 10% strain.
  for (auto [n, friction] : {std::pair{0.40, 0.2}, std::pair{0.37, 0.0}}) {
    CollectingSink sink;
    auto req = small_test(n, friction, Drainage::drained);
    req.fluid->permeability_m2 = 1e-10;
    const auto res = run_triaxial(req, sink, 1);
    const auto [s3_lo, s3_hi] = range_of(sink.records, &TriaxialRecord::sigma3_pa);
    const auto [u_lo, u_hi] = range_of(sink.records, &TriaxialRecord::pore_pressure_pa);
    INFO("porosity " << n << ": sigma_3 " << s3_lo << ".." << s3_hi << " Pa, u " << u_lo << ".." << u_hi << " Pa, T "
                     << res.summary["fluid"]["drainage_time_factor"]);
    CHECK(s3_lo > 0.99 * 100e3);
    CHECK(s3_hi < 1.01 * 100e3);
    CHECK(std::max(-u_lo, u_hi) < 0.10 * 100e3);  // drained: the pore pressure stays small
  }
}

namespace {

// Uniform numbers in [0, 1) from a fixed seed: the same grains on every platform.
struct Uniform {
  std::uint64_t seed;
  double operator()() {
    seed = seed * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<double>(seed >> 11) / 9007199254740992.0;
  }
};

// A 5 x 10 cm cylinder in the lab's cells for its 3.5 mm grains: 2 rings, 6 sectors, 7 layers.
struct CylinderCells {
  FluidDomain domain;
  PoreFluidSettings settings;
};
CylinderCells lab_cylinder(double permeability_m2) {
  CylinderCells c;
  c.domain.cylinder = true;
  c.domain.radius = 0.025;
  c.domain.z0 = 0;
  c.domain.z1 = 0.1;
  c.settings.permeability_m2 = permeability_m2;
  c.settings.n1 = 2;
  c.settings.n2 = 6;
  c.settings.n3 = 7;
  return c;
}

}  // namespace

TEST_CASE("the fluid's AVX-512 weights and forces have the scalar loops' bits, in every geometry", "[fluid][vector]") {
  using vgl::engine::VectorIsa;
  if (vgl::engine::vector_isa() != VectorIsa::avx512) {
    WARN("this CPU has no AVX-512: only the fluid's scalar loops run");
    return;
  }
  // 203 grains: 25 blocks of eight and a scalar tail of three. Among them: on the axis, near it
  // (the faded angular gradient), on the angle's seam from both sides (y = +0, -0, just below),
  // beyond every boundary (a grain's centre can sit a little past a wall), and at random.
  const auto grains_for = [](const FluidDomain& d, int shift) {
    vgl::engine::Grains g;
    Uniform uniform{12345 + static_cast<std::uint64_t>(shift)};
    const double zc = 0.5 * (d.z0 + d.z1), h = d.z1 - d.z0;
    const double rx = d.cylinder ? d.radius : 0.5 * (d.x1 - d.x0), cx = d.cylinder ? 0 : 0.5 * (d.x0 + d.x1),
                 cy = d.cylinder ? 0 : 0.5 * (d.y0 + d.y1);
    const std::vector<Vec3> special = {{cx, cy, zc},
                                       {cx + 1e-9, cy, zc},
                                       {cx + 0.3 * rx, cy + 0.0, zc},
                                       {cx + 0.3 * rx, -0.0, zc},
                                       {cx + 0.3 * rx, -1e-12, zc},
                                       {cx - 0.5 * rx, cy, d.z0 - 1e-4},
                                       {cx, cy + 1.02 * rx, zc},
                                       {cx, cy, d.z1 + 2e-4},
                                       {cx + 1.01 * rx, cy + 0.2 * rx, zc}};
    for (int k = 0; k < 203; ++k) {
      Vec3 p;
      if (k < static_cast<int>(special.size())) {
        p = special[static_cast<std::size_t>(k)];
      } else {
        p = {cx + rx * (2.1 * uniform() - 1.05), cy + rx * (2.1 * uniform() - 1.05),
             d.z0 + h * (1.04 * uniform() - 0.02)};
      }
      p.z += 1e-5 * shift;
      g.add(p, 5e-4 + 5e-4 * uniform(), 2650);
    }
    return g;
  };
  struct Case {
    const char* name;
    bool cylinder, bottom, top, lateral;
  };
  for (const Case c : {Case{"cylinder, sealed", true, false, false, false},
                       Case{"cylinder, drained bottom and side", true, true, false, true},
                       Case{"cuboid, sealed", false, false, false, false},
                       Case{"cuboid, drained everywhere", false, true, true, true}}) {
    INFO(c.name);
    FluidDomain d;
    d.cylinder = c.cylinder;
    d.radius = 0.025;
    d.x0 = -0.02;
    d.x1 = 0.03;
    d.y0 = -0.01;
    d.y1 = 0.04;
    d.z0 = 0.001;
    d.z1 = 0.101;
    PoreFluidSettings s;
    s.permeability_m2 = 1e-13;
    s.n1 = 3;
    s.n2 = c.cylinder ? 7 : 4;
    s.n3 = 5;
    s.drained_bottom = c.bottom;
    s.drained_top = c.top;
    s.drained_lateral = c.lateral;
    const auto play = [&](VectorIsa isa) {
      const vgl::test::VectorIsaLimit limit(isa);
      vgl::engine::Grains g = grains_for(d, 0);
      PoreFluid f(s, d, g);
      FluidDomain squeezed = d;
      for (int step = 1; step <= 3; ++step) {  // the grains move: the carried water's path too
        g = grains_for(d, step);
        squeezed.z1 -= 1e-5;
        f.update(g, squeezed, 1e-5);
      }
      return std::pair{f.pressure(), f.grain_forces()};
    };
    const auto [p_scalar, f_scalar] = play(VectorIsa::scalar);
    const auto [p_vector, f_vector] = play(VectorIsa::avx512);
    double biggest = 0;
    for (const auto& v : f_scalar) biggest = std::max(biggest, norm(v));
    INFO("largest fluid force " << biggest << " N");
    CHECK(biggest > 0);  // the comparison is of forces, not of zeros
    CHECK(p_scalar == p_vector);
    bool same = f_scalar.size() == f_vector.size();
    for (std::size_t k = 0; same && k < f_scalar.size(); ++k)
      same = f_scalar[k].x == f_vector[k].x && f_scalar[k].y == f_vector[k].y && f_scalar[k].z == f_vector[k].z;
    CHECK(same);
  }
}

TEST_CASE("a grain passing the cylinder's axis moves its water continuously: no jump between the inner sectors",
          "[fluid][axis]") {
  // The inner ring's sectors meet at the axis, where a grain's angle is undefined. Each grain's
  // weight went to the two sectors of its angle, so one crossing the axis (or passing close to it)
  // jumped sectors in a step: a cell's void changed by a large part of a grain, and with real water
  // the cell's pressure by MPa (a bonded clay's sealed cylinder cavitated in single inner cells,
  // at 1 MPa of back pressure, while its mean u stayed above the back pressure).
  const CylinderCells cells = lab_cylinder(1e-15);
  const FluidDomain& d = cells.domain;
  const PoreFluidSettings& s = cells.settings;
  const double r = 1.75e-3, delta = 1e-6;
  const auto with_grain_at = [&](double x, double y) {
    vgl::engine::Grains g;
    Uniform uniform{99};
    for (int k = 0; k < 2000; ++k) {  // a background of grains, fixed
      const double rho = d.radius * std::sqrt(uniform()), th = 2 * std::numbers::pi * uniform();
      g.add({rho * std::cos(th), rho * std::sin(th), 0.1 * uniform()}, 1.5e-3, 2650);
    }
    g.add({x, y, 0.043}, r, 2650);
    return g;
  };
  const double vcell = std::numbers::pi * d.radius * d.radius * 0.1 / 84;
  const double one_grain = 4.0 / 3.0 * std::numbers::pi * r * r * r / vcell;  // its volume, in porosity
  // Through the axis, and past it at a tenth and at ten times the step's distance.
  for (const double offset : {0.0, 0.1 * delta, 10 * delta}) {
    INFO("passing " << offset << " m from the axis");
    const auto before = with_grain_at(-delta, offset), after = with_grain_at(delta, offset);
    PoreFluid a(s, d, before), b(s, d, after);
    double jump = 0;
    for (std::size_t c = 0; c < a.cells(); ++c) jump = std::max(jump, std::abs(a.porosity()[c] - b.porosity()[c]));
    INFO("largest change of a cell's porosity " << jump << " (one grain: " << one_grain << ")");
    // A move of 2e-6 m shifts weight by about its distance over the cell's size (14 mm): 1e-4 of
    // the grain; 0.5 of it before.
    CHECK(jump < 1e-3 * one_grain);
    // Sealed, with real water: the step's pressure stays within kPa (it reached MPa before).
    PoreFluid f(s, d, before);
    f.update(after, d, 1e-6);
    const double p = std::max(std::abs(f.min_pressure()), std::abs(f.max_pressure()));
    INFO("largest pressure after the step " << p << " Pa");
    CHECK(p < 10e3);
  }
  // The weights still sum to one: the grains' volume is all in the cells.
  const auto g = with_grain_at(0.3 * delta, 0);
  PoreFluid f(s, d, g);
  double solid = 0, grains = 0;
  for (std::size_t c = 0; c < f.cells(); ++c) solid += (1 - f.porosity()[c]) * vcell;
  for (std::size_t k = 0; k < g.size(); ++k) grains += 4.0 / 3.0 * std::numbers::pi * std::pow(g.radius[k], 3);
  CHECK(std::abs(solid - grains) < 1e-9 * grains);
}

TEST_CASE("the fluid step over many blocks of grains: the same bits on one thread and two, scalar and vector",
          "[fluid][vector][threads]") {
  // 5,003 grains: 20 spreading blocks (the last one short, its last eight-grain block three
  // grains), above the per-grain loops' threshold for several threads. The grains move between
  // the updates (the carried water), a quarter of them within the axis core.
  const CylinderCells cells = lab_cylinder(1e-14);
  const FluidDomain& d = cells.domain;
  const PoreFluidSettings& s = cells.settings;
  const auto grains_at = [&](int step) {
    vgl::engine::Grains g;
    Uniform uniform{7};
    for (int k = 0; k < 5003; ++k) {
      const double rho = d.radius * std::sqrt(uniform()), th = 2 * std::numbers::pi * uniform(), z = 0.1 * uniform();
      const double swirl = 1e-4 * step * (uniform() - 0.5);
      g.add({rho * std::cos(th + swirl) + 2e-5 * step, rho * std::sin(th + swirl), z - 1e-5 * step},
            0.9e-3 + 0.4e-3 * uniform(), 2650);
    }
    return g;
  };
  const auto play = [&](vgl::engine::VectorIsa isa, int threads) {
    const vgl::test::VectorIsaLimit limit(isa);
    omp_set_num_threads(threads);
    PoreFluid f(s, d, grains_at(0));
    FluidDomain squeezed = d;
    for (int step = 1; step <= 3; ++step) {
      squeezed.z1 -= 2e-5;
      f.update(grains_at(step), squeezed, 1e-5);
    }
    omp_set_num_threads(1);
    return std::pair{f.pressure(), f.grain_forces()};
  };
  const auto same = [](const auto& a, const auto& b) {
    if (a.first != b.first || a.second.size() != b.second.size()) return false;
    for (std::size_t k = 0; k < a.second.size(); ++k)
      if (a.second[k].x != b.second[k].x || a.second[k].y != b.second[k].y || a.second[k].z != b.second[k].z)
        return false;
    return true;
  };
  using vgl::engine::VectorIsa;
  const auto scalar1 = play(VectorIsa::scalar, 1), scalar2 = play(VectorIsa::scalar, 2);
  double biggest = 0;
  for (const auto& v : scalar1.second) biggest = std::max(biggest, norm(v));
  INFO("largest fluid force " << biggest << " N, largest pressure "
                              << *std::max_element(scalar1.first.begin(), scalar1.first.end()));
  CHECK(biggest > 0);
  CHECK(same(scalar1, scalar2));
  if (vgl::engine::vector_isa() == VectorIsa::avx512) {
    CHECK(same(scalar1, play(VectorIsa::avx512, 1)));
    CHECK(same(scalar1, play(VectorIsa::avx512, 2)));
  } else {
    WARN("this CPU has no AVX-512: only the scalar loops compared");
  }
}
