// The eigenvalue bound on the time step (docs/model.md, section 2): its estimate of lambda_max
// against the exact largest eigenvalue of a small dense packing, and stirred packings at its
// step: energy that decays at the quality levels' safety, and a fastest-mode check that stops
// (or, for the eigenvalue bound, cuts) a step 1.5x beyond the real limit.
#include <omp.h>
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <string>

#include "vgl/engine/scene.hpp"
#include "vgl/engine/stability.hpp"
#include "vgl/lab/triaxial_cell.hpp"

using namespace vgl::engine;

namespace {

// A dense cuboid made by the laboratory (porosity 0.38), its walls stopped, settled 200 steps.
const Scene& dense_packing() {
  static const Scene settled = [] {
    vgl::lab::TestRequest request;
    request.specimen.shape = vgl::lab::SpecimenShape::cuboid;
    request.specimen.particles = 200;
    request.specimen.porosity = 0.38;
    request.specimen.preparation_friction = 0.1;
    omp_set_num_threads(1);
    vgl::lab::TriaxialCell cell(request);
    cell.prepare([](double) {}, [] { return false; });
    cell.stop_walls();
    cell.scene.run(200);
    return cell.scene;
  }();
  return settled;
}

// The scene's operator (every candidate pair and wall within the skin), built as the scene does.
ScaledStiffness operator_of(const Scene& s) {
  double rsum = 0;
  for (double r : s.grains.radius) rsum += r;
  const double skin = s.settings.skin_fraction * rsum / static_cast<double>(s.grains.size());
  std::vector<WallSpring> walls;
  for (const auto& w : s.walls)
    for (std::uint32_t k = 0; k < s.grains.size(); ++k)
      if (w.distance(s.grains.position[k]) < s.grains.radius[k] + skin)
        walls.push_back(
            {k, w.inward_normal(s.grains.position[k]), 2.0 * s.law.contact_modulus_pa * s.grains.radius[k]});
  ScaledStiffness op;
  op.build(s.grains, s.law, s.pairs, walls, {});
  return op;
}

// The operator as a dense matrix, column by column.
Eigen::MatrixXd dense(const ScaledStiffness& op) {
  const std::size_t m = 6 * op.a.size();
  Eigen::MatrixXd a(m, m);
  std::vector<double> x(m, 0.0), y;
  for (std::size_t c = 0; c < m; ++c) {
    x[c] = 1;
    op.apply(x, y);
    x[c] = 0;
    for (std::size_t r = 0; r < m; ++r) a(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = y[r];
  }
  return a;
}

double exact_lambda_max(const Scene& s) {
  const Eigen::MatrixXd a = dense(operator_of(s));
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(a, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
}

// A copy stirred with random velocities (3 mm/s per component), at a safety of a bound.
Scene stirred(double safety, TimeStepBound bound, std::uint64_t seed = 11) {
  Scene s = dense_packing();
  s.settings.time_step_safety = safety;
  s.settings.time_step_bound = bound;
  s.settings.energy_check_interval = 50;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  for (auto& v : s.grains.velocity) v = Vec3{normal(rng), normal(rng), normal(rng)} * 3e-3;
  s.request_rebuild();
  s.reset_energy_reference();
  s.stats = {};
  return s;
}

}  // namespace

TEST_CASE(
    "the mass-scaled stiffness is symmetric, has the rigid modes and its power iteration is within 2% of lambda_max",
    "[engine][time_step]") {
  const Scene& s = dense_packing();
  const ScaledStiffness op = operator_of(s);
  const Eigen::MatrixXd a = dense(op);
  CHECK((a - a.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * a.cwiseAbs().maxCoeff());
  // Without walls a rigid translation stretches no spring: K (M^1/2 t) = 0.
  ScaledStiffness free = op;
  free.walls.clear();
  std::vector<double> x(6 * s.grains.size(), 0.0), y;
  for (std::size_t k = 0; k < s.grains.size(); ++k) x[6 * k] = 1 / free.a[k];  // M^1/2 times a unit shift in x
  free.apply(x, y);
  double worst = 0, scale = 0;
  for (std::size_t k = 0; k < y.size(); ++k) worst = std::max(worst, std::abs(y[k]));
  for (std::size_t k = 0; k < s.grains.size(); ++k)
    scale = std::max(scale, a.row(static_cast<Eigen::Index>(6 * k)).cwiseAbs().sum() * std::abs(x[6 * k]));
  CHECK(worst <= 1e-9 * scale);

  const double exact =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(a, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
  std::vector<double> v, scratch;
  const double estimate = power_iteration(op, v, scratch, Scene{}.settings.eigen_iterations_first);
  INFO("lambda_max exact " << exact << ", power iteration " << estimate);
  CHECK(estimate <= exact * (1 + 1e-9));  // a Rayleigh quotient: never above
  CHECK(estimate >= 0.98 * exact);

  // The scene's own estimate (its first build) is the same operator's.
  Scene e = s;
  e.settings.time_step_bound = TimeStepBound::eigenvalue;
  e.request_rebuild();
  e.step();
  // (rebuilt from positions 200 steps on: the operator moved by rounding-level amounts)
  CHECK(e.lambda_max_estimate() <= exact * (1 + 1e-3));
  CHECK(e.lambda_max_estimate() >= 0.98 * exact);
  // The limit it gives is above the proven one (the step it buys) and within the backstop cap.
  CHECK(e.critical_time_step() > 1.3 * e.grain_time_step_bound());
  CHECK(e.critical_time_step() <= 2.0 * e.grain_time_step_bound());
}

TEST_CASE("the power iteration gives bitwise the same estimate on one thread and on two",
          "[engine][time_step][reproducible]") {
  // apply() sums each grain's terms in pair order whatever the threads, and the dot products add
  // their fixed chunks in chunk order: the step it sets, and so the whole run, do not depend on
  // the thread count.
  ScaledStiffness op = operator_of(dense_packing());
  op.parallel = true;
  auto estimate = [&](int threads) {
    omp_set_num_threads(threads);
    std::vector<double> v, scratch;
    const double lambda = power_iteration(op, v, scratch, 40);
    omp_set_num_threads(1);
    return std::make_pair(lambda, v);
  };
  const auto [one, v1] = estimate(1);
  const auto [two, v2] = estimate(2);
  CHECK(one == two);
  CHECK(v1 == v2);
  CHECK(one > 0);
}

TEST_CASE("a stirred dense packing at the eigenvalue bound's step loses energy; 1.5x beyond the real limit is caught",
          "[engine][time_step]") {
  const double limit = stability_limit(exact_lambda_max(dense_packing()), dense_packing().settings.local_damping, 0);

  // `balanced`'s and `fast`'s safeties (0.65, 0.85; `fast` had 0.75 until 2026-12-22), from three
  // stirrings (1-12 all passed, 2026-12-25): speeds decay, no cut.
  for (const double safety : {0.65, 0.75, 0.85}) {
    for (const std::uint64_t seed : {11, 1, 5}) {
      Scene s = stirred(safety, TimeStepBound::eigenvalue, seed);
      s.step();
      const double ke0 = s.kinetic_energy();
      INFO("safety " << safety << ", stirring " << seed << ", dt " << s.dt << " s, real limit " << limit << " s");
      CHECK(s.dt <= safety * limit * 1.02);
      CHECK(s.dt >= safety * limit * 0.98);
      REQUIRE_NOTHROW(s.run(3000));
      CHECK(s.stats.step_cuts == 0);
      CHECK(s.kinetic_energy() < ke0);
    }
  }

  // The grain bound at 1.5x the real limit: the fastest mode grows and the run stops, naming it.
  {
    Scene s = stirred(1.0, TimeStepBound::grain);
    s.step();
    s.settings.time_step_safety = 1.5 * limit / s.grain_time_step_bound();
    s.request_rebuild();
    std::string message;
    try {
      s.run(3000);
    } catch (const SimulationFailure& f) {
      message = f.what();
    }
    INFO(message);
    CHECK(message.find("fastest mode grows") != std::string::npos);
    CHECK(message.find("time step") != std::string::npos);
  }

  // The eigenvalue bound at 1.5x: the check cuts its step below the real limit, the fastest mode
  // decays and the run goes on.
  {
    Scene s = stirred(1.5, TimeStepBound::eigenvalue);
    s.step();
    const double ke0 = s.kinetic_energy();
    REQUIRE_NOTHROW(s.run(3000));
    INFO("dt " << s.dt << " s, real limit " << limit << " s, cuts " << s.stats.step_cuts);
    CHECK(s.stats.step_cuts >= 1);
    CHECK(s.dt < limit);
    CHECK(s.kinetic_energy() < ke0);
  }

  // The same from other stirrings. In some the mode grows and saturates (the grains it shakes
  // part and touch again) before the first check that has one before it, and its energy then
  // stays level from check to check; it still flips at every check and does not decay, which a
  // stable step never shows (of stirrings 1-12, 1 and 5 ran their 3,000 steps uncut before
  // that was caught).
  for (const std::uint64_t seed : {1, 2, 5}) {
    Scene s = stirred(1.5, TimeStepBound::eigenvalue, seed);
    s.step();
    // Where the mode saturated it shook the packing (up to ~0.3 J against 5e-6 J stirred in), which
    // then settles slowly: the check is that the cut step lets that energy decay.
    double ke_max = s.kinetic_energy();
    for (int chunk = 0; chunk < 60; ++chunk) {
      REQUIRE_NOTHROW(s.run(50));
      ke_max = std::max(ke_max, s.kinetic_energy());
    }
    INFO("stirring " << seed << ": dt " << s.dt << " s, real limit " << limit << " s, cuts " << s.stats.step_cuts
                     << ", kinetic energy at most " << ke_max << " J, at the end " << s.kinetic_energy() << " J");
    CHECK(s.stats.step_cuts >= 1);
    CHECK(s.dt < limit);
    CHECK(s.kinetic_energy() < 0.01 * ke_max);
  }
}
