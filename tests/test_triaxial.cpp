// The triaxial procedure against what soil mechanics knows of sand.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "support/small_specimen.hpp"
#include "vgl/engine/scene.hpp"
#include "vgl/lab/run.hpp"

using namespace vgl::lab;
using vgl::test::CollectingSink;
using vgl::test::small_test;

namespace {

const TriaxialRecord& peak(const std::vector<TriaxialRecord>& rec) {
  return *std::max_element(rec.begin(), rec.end(), [](auto& a, auto& b) { return a.q_pa < b.q_pa; });
}

// Mean of q over the last few records (smooths the DEM's stick-slip noise).
double end_q(const std::vector<TriaxialRecord>& rec, std::size_t n = 5) {
  double s = 0;
  for (std::size_t k = rec.size() - n; k < rec.size(); ++k) s += rec[k].q_pa;
  return s / static_cast<double>(n);
}

}  // namespace

TEST_CASE("drained: a dense specimen peaks, softens and dilates; a loose one contracts without a marked peak",
          "[triaxial]") {
  CollectingSink dense, loose;
  auto dense_request = small_test(0.36, 0.0, Drainage::drained);
  dense_request.output.snapshot_axial_strains = {0.0, 0.05};
  const auto rd = run_triaxial(dense_request, dense, 1);
  const auto rl = run_triaxial(small_test(0.46, 0.5, Drainage::drained), loose, 1);
  REQUIRE(dense.records.size() > 30);
  REQUIRE(loose.records.size() > 30);
  INFO("dense: porosity " << rd.summary["porosity_after_consolidation"] << ", peak q " << peak(dense.records).q_pa
                          << " at " << peak(dense.records).axial_strain << ", end q " << end_q(dense.records)
                          << ", end ev " << dense.records.back().volumetric_strain);
  INFO("loose: porosity " << rl.summary["porosity_after_consolidation"] << ", peak q " << peak(loose.records).q_pa
                          << ", end q " << end_q(loose.records) << ", end ev "
                          << loose.records.back().volumetric_strain);
  CHECK(rd.summary["porosity_after_consolidation"].get<double>() <
        rl.summary["porosity_after_consolidation"].get<double>());
  // Dense: a peak well inside the test, then softening, and dilation (volumetric strain < 0).
  CHECK(peak(dense.records).axial_strain < 0.07);
  CHECK(end_q(dense.records) < 0.9 * peak(dense.records).q_pa);
  CHECK(dense.records.back().volumetric_strain < -0.01);
  // Loose: contraction, and q at the end close to its maximum.
  CHECK(loose.records.back().volumetric_strain > 0.005);
  CHECK(end_q(loose.records) > 0.85 * peak(loose.records).q_pa);
  // Dense is stronger.
  CHECK(peak(dense.records).q_pa > 1.3 * peak(loose.records).q_pa);
  // Confining pressure held by the lateral servo (total sigma_3, no fluid).
  for (const auto& r : dense.records) CHECK(r.sigma3_pa == Approx(100e3).epsilon(0.05));
  // The cost and the error indicators are reported.
  CHECK(rd.cost["particle_steps_per_s"].get<double>() > 0);
  CHECK(rd.cost["pair_kernel"] == (vgl::engine::vector_kernel_available() ? vgl::engine::name_of(vgl::engine::vector_isa()) : "scalar"));
  // Where the time went, per stage of each phase (docs/request.md, "Cost"): a dry test has no
  // fluid seconds.
  const auto& shearing = rd.cost["phases"]["shearing"];
  const auto& st = shearing["stages_s"];
  double stage_sum = 0;
  for (const char* k : {"neighbours", "pairs", "grains", "walls", "fluid", "servo", "records", "other"}) {
    INFO(k);
    REQUIRE(st.contains(k));
    CHECK(st[k].get<double>() >= 0);
    stage_sum += st[k].get<double>();
  }
  CHECK(st.size() == 8);
  CHECK(st["fluid"].get<double>() == 0);
  CHECK(st["pairs"].get<double>() > 0);
  CHECK(st["servo"].get<double>() > 0);
  CHECK(st["records"].get<double>() > 0);
  // The stages lie inside the phase (none counted twice): without "other" they fit its wall time.
  CHECK(stage_sum - st["other"].get<double>() <= shearing["wall_s"].get<double>() * (1 + 1e-9));
  for (const char* p : {"preparation", "consolidation"}) CHECK(rd.cost["phases"][p]["stages_s"]["pairs"].get<double>() > 0);
  CHECK(rd.summary["error_indicators"]["max_inertial_number"].get<double>() < 1e-2);
  CHECK(dense.snapshots.size() == 2);
}

TEST_CASE("drained: q at the end rises with the confining pressure, the friction angle stays about the same",
          "[triaxial]") {
  std::vector<double> q, phi;
  for (double pc : {100e3, 200e3, 400e3}) {
    CollectingSink sink;
    auto req = small_test(0.40, 0.2, Drainage::drained, pc);
    req.test.loading.max_axial_strain = 0.08;
    const auto res = run_triaxial(req, sink, 1);
    q.push_back(end_q(sink.records));
    phi.push_back(res.summary["friction_angle_end_deg"].get<double>());
  }
  INFO("q_end " << q[0] << ", " << q[1] << ", " << q[2] << " Pa; phi_end " << phi[0] << ", " << phi[1] << ", "
                << phi[2]);
  CHECK(q[1] > 1.5 * q[0]);
  CHECK(q[2] > 1.5 * q[1]);
  const auto [lo, hi] = std::minmax_element(phi.begin(), phi.end());
  CHECK(*hi - *lo < 5.0);
  CHECK(*lo > 12.0);
  CHECK(*hi < 35.0);
}

TEST_CASE("constant volume holds the volume within 1e-4; a loose specimen liquefies statically", "[triaxial][cv]") {
  // 600 grains are few: one specimen's fabric moves the curve a lot, so three seeds each must
  // soften and lose most of p', and on average q must fall well below its peak.
  double ratio_sum = 0;
  const std::vector<std::uint64_t> seeds{1, 2, 3};
  for (std::uint64_t seed : seeds) {
    CollectingSink sink;
    auto req = small_test(0.46, 0.8, Drainage::constant_volume);
    req.specimen.seed = seed;
    const auto res = run_triaxial(req, sink, 1);
    REQUIRE(!sink.records.empty());
    double max_ev = 0;
    for (const auto& r : sink.records) max_ev = std::max(max_ev, std::abs(r.volumetric_strain));
    CHECK(max_ev < 1e-4);
    CHECK(res.summary["error_indicators"]["max_volume_error"].get<double>() < 1e-4);
    const auto& p = peak(sink.records);
    const auto& last = sink.records.back();
    INFO("seed " << seed << ": peak q " << p.q_pa << " at " << p.axial_strain << ", end q " << last.q_pa << ", end p' "
                 << last.p_eff_pa << ", end u " << last.pore_pressure_pa);
    CHECK(end_q(sink.records) < 0.75 * p.q_pa);
    CHECK(last.p_eff_pa < 0.25 * sink.records.front().p_eff_pa);
    // Equivalent pore pressure u = sigma_3 - sigma'_3 rose towards the confining pressure.
    CHECK(last.pore_pressure_pa > 0.6 * 100e3);
    CHECK(last.sigma3_pa == Approx(100e3).epsilon(1e-9));
    CHECK(res.summary.contains("phase_transformation"));
    ratio_sum += end_q(sink.records) / p.q_pa;
  }
  CHECK(ratio_sum / static_cast<double>(seeds.size()) < 0.6);
}

TEST_CASE("constant volume in the cylindrical cell holds its volume too", "[triaxial][cv]") {
  CollectingSink sink;
  auto req = small_test(0.40, 0.2, Drainage::constant_volume);
  req.specimen.shape = SpecimenShape::cylinder;
  req.test.loading.max_axial_strain = 0.03;
  run_triaxial(req, sink, 1);
  double max_ev = 0;
  for (const auto& r : sink.records) max_ev = std::max(max_ev, std::abs(r.volumetric_strain));
  CHECK(max_ev < 1e-4);
  // Radial strain follows: (1 - eps_r)^2 (1 - eps_a) = 1.
  const auto& last = sink.records.back();
  CHECK((1 - last.radial_strain) * (1 - last.radial_strain) * (1 - last.axial_strain) == Approx(1.0).epsilon(1e-4));
}

TEST_CASE("cyclic loading of a loose specimen builds pore pressure cycle by cycle and stops at the criterion",
          "[triaxial][cyclic]") {
  CollectingSink sink;
  auto req = small_test(0.44, 0.5, Drainage::constant_volume);
  req.test.loading.type = LoadingType::cyclic;
  req.test.loading.deviator_amplitude_pa = 15e3;
  req.test.loading.frequency_hz = 10;
  req.test.loading.cycles = 15;
  req.test.loading.stop_pore_pressure_ratio = 0.9;
  req.test.loading.stop_double_amplitude_strain = 0.05;
  const auto res = run_triaxial(req, sink, 1);
  REQUIRE(!sink.records.empty());
  // Pore pressure at the end of each cycle (50 records a cycle).
  std::vector<double> u_cycle;
  for (std::size_t k = 50; k < sink.records.size(); k += 50) u_cycle.push_back(sink.records[k].pore_pressure_pa);
  INFO("cycles to liquefaction " << res.summary["cycles_to_liquefaction"] << ", u per cycle: " << [&] {
    std::string s;
    for (double u : u_cycle) s += std::to_string(static_cast<int>(u)) + " ";
    return s;
  }());
  REQUIRE(u_cycle.size() >= 2);
  for (std::size_t k = 1; k < u_cycle.size(); ++k) CHECK(u_cycle[k] > u_cycle[k - 1] - 2e3);
  CHECK(u_cycle.back() > u_cycle.front() + 10e3);
  REQUIRE(!res.summary["cycles_to_liquefaction"].is_null());
  CHECK(res.summary["cycles_to_liquefaction"].get<double>() < 15);
  // The up-front estimate was all 15 cycles, an upper bound; the work done is the cycles run.
  const auto& est = res.cost.at("estimate");
  CHECK(est.at("upper_bound").get<bool>());
  CHECK(est.at("shearing_fraction_done").get<double>() ==
        Approx(res.summary["cycles_to_liquefaction"].get<double>() / 15).epsilon(0.02));
  CHECK(est.at("seconds_for_work_done").get<double>() < est.at("seconds").get<double>());
  const auto& last = sink.records.back();
  const bool ru_reached = last.pore_pressure_pa >= 0.9 * sink.records.front().p_eff_pa * 0.99;
  double emin = 1, emax = -1;
  for (std::size_t k = sink.records.size() > 50 ? sink.records.size() - 50 : 0; k < sink.records.size(); ++k) {
    emin = std::min(emin, sink.records[k].axial_strain);
    emax = std::max(emax, sink.records[k].axial_strain);
  }
  CHECK((ru_reached || emax - emin >= 0.05 * 0.99));
}

TEST_CASE("the same request and seed give the same curve", "[triaxial][reproducible]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.specimen.particles = 300;
  req.test.loading.max_axial_strain = 0.02;
  CollectingSink a, b;
  run_triaxial(req, a, 1);
  run_triaxial(req, b, 1);
  REQUIRE(a.records.size() == b.records.size());
  bool same = true;
  for (std::size_t k = 0; k < a.records.size(); ++k)
    for (std::size_t c = 0; c < kRecordColumns.size(); ++c)
      same = same && column_value(a.records[k], c) == column_value(b.records[k], c);
  CHECK(same);
  req.specimen.seed = 2;
  CollectingSink other;
  run_triaxial(req, other, 1);
  CHECK(other.records.back().q_pa != a.records.back().q_pa);
}

TEST_CASE("an undrained request without a pore fluid is refused with a clear error", "[triaxial]") {
  auto req = small_test(0.40, 0.2, Drainage::undrained);
  CollectingSink sink;
  CHECK_THROWS_WITH(run_triaxial(req, sink, 1), Catch::Contains("fluid"));
}

TEST_CASE("a strain rate the lateral servo cannot follow stops with an error that says so", "[triaxial]") {
  // At 50 /s the specimen pushes on the lateral wall faster than the servo opens it (sigma_3
  // reached 133 kPa of 100): a test at another confinement, not a result.
  auto req = small_test(0.43, 0.2, Drainage::drained);
  req.test.loading.axial_strain_rate_per_s = 50;
  req.test.loading.max_axial_strain = 0.1;
  CollectingSink sink;
  CHECK_THROWS_WITH(run_triaxial(req, sink, 1),
                    Catch::Contains("lateral servo lost the confining pressure") && Catch::Contains("strain rate"));
}

TEST_CASE("numerics.skin_fraction sets the Verlet skin: a thinner skin rebuilds the neighbours more often",
          "[triaxial][numerics]") {
  std::vector<double> builds, q;
  for (double skin : {0.1, 0.6}) {
    auto req = small_test(0.40, 0.2, Drainage::drained);
    req.test.loading.max_axial_strain = 0.01;
    req.output.record_every_axial_strain = 0.0005;
    req.numerics.skin_fraction = skin;
    CollectingSink sink;
    const auto res = run_triaxial(req, sink, 1);
    builds.push_back(res.cost["neighbour_builds"].get<double>());
    // q over 0.5-1% axial strain (11 records): one record of 600 grains carries stick-slip
    // noise that no two runs share (q at 1% alone came 10.04% apart on other last bits).
    double sum = 0;
    int n = 0;
    for (const auto& r : sink.records)
      if (r.axial_strain >= 0.005 - 1e-9) {
        sum += r.q_pa;
        ++n;
      }
    REQUIRE(n >= 10);
    q.push_back(sum / n);
  }
  INFO("neighbour builds " << builds[0] << ", " << builds[1] << "; mean q over 0.5-1% " << q[0] << ", " << q[1]);
  // The skin bounds the motion between builds: a sixth of the skin, several times the builds.
  CHECK(builds[0] > 2 * builds[1]);
  // It changes when pairs are found, not the contacts: the same curve within the stick-slip noise.
  CHECK(std::abs(q[0] - q[1]) < 0.1 * q[1]);
}

// Dimensional analysis: with masses x s the grains' dynamics run sqrt(s) times slower, so a
// quasi-static shearing at rate r has the inertia of one at sqrt(s) r with real masses, at
// 1/sqrt(s) of the steps; the preparation keeps the real masses (the same specimen).
TEST_CASE("density scaling x4 in shearing: the same specimen, half the steps, the curve of twice the rate",
          "[triaxial][numerics]") {
  const auto run = [](double rate, double scaling) {
    auto req = small_test(0.40, 0.2, Drainage::drained);
    req.test.loading.axial_strain_rate_per_s = rate;
    req.test.loading.max_axial_strain = 0.03;
    req.numerics.density_scaling = scaling;
    CollectingSink sink;
    const auto res = run_triaxial(req, sink, 1);
    return std::pair{sink.records, res.cost["phases"]["shearing"]["steps"].get<double>()};
  };
  const auto [slow, slow_steps] = run(0.25, 1);
  const auto [scaled, scaled_steps] = run(0.25, 4);
  const auto [fast, fast_steps] = run(0.5, 1);
  REQUIRE(scaled.size() == fast.size());
  REQUIRE(slow.size() == fast.size());
  // The specimen does not depend on the shearing's masses.
  CHECK(scaled.front().porosity == slow.front().porosity);
  CHECK(scaled.front().q_pa == slow.front().q_pa);
  CHECK(scaled_steps / slow_steps == Approx(0.5).margin(0.02));
  CHECK(scaled_steps / fast_steps == Approx(1).margin(0.02));
  double scaled_fast = 0, slow_fast = 0, norm = 0;
  for (std::size_t k = 1; k < fast.size(); ++k) {
    scaled_fast += std::pow(scaled[k].q_pa - fast[k].q_pa, 2);
    slow_fast += std::pow(slow[k].q_pa - fast[k].q_pa, 2);
    norm += std::pow(fast[k].q_pa, 2);
  }
  scaled_fast = std::sqrt(scaled_fast / norm);
  slow_fast = std::sqrt(slow_fast / norm);
  INFO("q curve, relative L2 from the rate 0.5 /s run: scaled x4 at 0.25 /s " << scaled_fast << ", real masses at 0.25 /s "
                                                                           << slow_fast);
  CHECK(scaled_fast < 0.03);
  CHECK(scaled_fast < slow_fast);  // 1.0% against 2.5% (measured): the inertia, not the real rate, moved it
}

TEST_CASE("a slow monotonic test at fast quality shears at the level's inertial number", "[triaxial][numerics]") {
  auto req = small_test(0.40, 0.2, Drainage::drained);
  req.quality = Quality::fast;
  req.test.loading.axial_strain_rate_per_s = 0.1;  // I ~ 1.3e-4 with the real masses
  req.test.loading.max_axial_strain = 0.005;
  req.numerics.density_scaling = quality_density_scaling(req);
  CHECK(req.numerics.density_scaling > 4);
  CollectingSink sink;
  run_triaxial(req, sink, 1);
  REQUIRE(sink.records.size() > 1);
  // The lab's own measure (its grains' mean diameter, the stress it holds) at the first record.
  CHECK(sink.records.front().inertial_number == Approx(settings_of(Quality::fast).max_inertial_number).epsilon(0.03));
}
