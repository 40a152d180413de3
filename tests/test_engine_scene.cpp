// Whole scenes: gravity settling, walls, neighbour search, reproducibility, guards.
#include <omp.h>
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "support/vector_isas.hpp"
#include "vgl/engine/neighbour_search.hpp"
#include "vgl/engine/packing.hpp"
#include "vgl/engine/scene.hpp"
#include "vgl/lab/triaxial_cell.hpp"

using namespace vgl::engine;

namespace {

constexpr double kDensity = 2650;

// A box [0,L]^2 x [0,H] with frictionless walls and grains placed at random.
Scene box_scene(int n, double L, double H, double rmin, double rmax, std::uint64_t seed) {
  Scene s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(rmin, rmax);
  std::vector<double> radii(n);
  for (auto& r : radii) r = u(rng);
  PlacementRegion region{false, {0, 0, 0}, {L, L, H}, 0};
  const auto pos = place_without_overlap(radii, region, seed);
  for (int k = 0; k < n; ++k) s.grains.add(pos[k], radii[k], kDensity);
  s.walls = {make_plane({0, 0, 0}, {0, 0, 1}),  make_plane({0, 0, H}, {0, 0, -1}), make_plane({0, 0, 0}, {1, 0, 0}),
             make_plane({L, 0, 0}, {-1, 0, 0}), make_plane({0, 0, 0}, {0, 1, 0}),  make_plane({0, L, 0}, {0, -1, 0})};
  s.law.contact_modulus_pa = 2e7;
  s.law.friction = 0.5;
  return s;
}

// Two runs' per-grain vectors (positions, spins) equal to the last bit.
bool same_bits(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (!(a[k].x == b[k].x && a[k].y == b[k].y && a[k].z == b[k].z)) return false;
  return true;
}

}  // namespace

TEST_CASE("a packing settled under gravity presses on the floor with its weight", "[engine][walls]") {
  const double L = 0.02;
  Scene s = box_scene(400, L, 0.035, 0.8e-3, 1.2e-3, 7);
  s.settings.gravity = {0, 0, -9.81};
  // Viscous contact damping settles the pile without slowing the free fall (local damping would).
  s.settings.local_damping = 0;
  s.law.viscous_damping = 0.5;
  s.initialise();
  double weight = 0;
  for (double m : s.grains.mass) weight += m * 9.81;
  s.run(100000);  // ~0.25 s: the pile has landed (see the kinetic energy check below)
  const double ke_landed = s.kinetic_energy();
  // Momentum balance: over a window the floor carries the weight, less the change of momentum.
  double floor_sum = 0, lid = 0;
  const int window = 40000;
  for (int k = 0; k < window; ++k) {
    s.step();
    floor_sum += s.walls[0].normal_force;
    lid += s.walls[1].normal_force;
  }
  const double floor_pressure = floor_sum / window / (L * L);
  const double expected = weight / (L * L);
  INFO("floor pressure " << floor_pressure << " Pa, weight over area " << expected << " Pa, kinetic energy "
                         << ke_landed << " J against potential scale " << weight * 0.01 << " J");
  CHECK(ke_landed < 1e-3 * weight * 0.01);
  CHECK(std::abs(floor_pressure - expected) / expected < 0.01);
  CHECK(lid == 0);  // the lid is not touched
}

TEST_CASE("the force on each wall equals and opposes the sum of its contacts", "[engine][walls]") {
  Scene s = box_scene(300, 0.016, 0.016, 0.9e-3, 1.1e-3, 3);
  s.initialise();
  // Squeeze slowly: all walls move inwards until each one carries load.
  for (auto& w : s.walls) w.velocity = 0.02;
  for (int k = 0; k < 400000; ++k) {
    s.step();
    bool loaded = true;  // about 100 kPa on every wall
    for (const auto& w : s.walls) loaded = loaded && w.normal_force > 1e5 * 0.016 * 0.016;
    if (loaded) break;
  }
  for (auto& w : s.walls) w.velocity = 0;
  s.step();
  // Wall contributions per grain = grain force minus its pair contributions (the gather's other input).
  std::vector<Vec3> from_pairs(s.grains.size());
  for (std::size_t k = 0; k < s.pairs.size(); ++k) {
    from_pairs[s.pairs.j[k]] += s.pairs.force[k];
    from_pairs[s.pairs.i[k]] -= s.pairs.force[k];
  }
  Vec3 wall_on_grains{};
  for (std::size_t g = 0; g < s.grains.size(); ++g) wall_on_grains += s.grains.force[g] - from_pairs[g];
  Vec3 grains_on_walls{};
  int touching = 0;
  for (const auto& w : s.walls) {
    grains_on_walls += w.force;
    touching += w.contacts;
    CHECK(w.contacts > 0);
    // A plane wall's force is along its normal, and equals its summed normal force.
    CHECK(dot(w.force, w.normal) == Approx(-w.normal_force).epsilon(1e-12));
  }
  const double scale = s.walls[0].normal_force;
  CHECK(norm(wall_on_grains + grains_on_walls) < 1e-9 * scale);
  // Opposite walls of a box at rest carry equal forces.
  for (int k = 0; k < 20000; ++k) s.step();
  for (int pair = 0; pair < 3; ++pair) {
    const double a = s.walls[2 * pair].normal_force, b = s.walls[2 * pair + 1].normal_force;
    CHECK(std::abs(a - b) / std::max(a, b) < 0.05);
  }
}

TEST_CASE("the cell-grid pair list finds exactly the brute-force pairs", "[engine][neighbours]") {
  Grains g;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1), ur(0.005, 0.05);  // radius ratio 10
  for (int k = 0; k < 2000; ++k) g.add({u(rng), u(rng), u(rng)}, ur(rng), kDensity);
  const double skin = 0.01;
  PairList empty, out;
  build_pair_list(g, skin, {}, empty, out);
  std::size_t brute = 0;
  for (std::size_t i = 0; i < g.size(); ++i)
    for (std::size_t j = i + 1; j < g.size(); ++j) {
      const double reach = g.radius[i] + g.radius[j] + skin;
      if (norm2(g.position[i] - g.position[j]) < reach * reach) ++brute;
    }
  CHECK(out.size() == brute);
  for (std::size_t k = 1; k < out.size(); ++k)
    CHECK((out.i[k - 1] < out.i[k] || (out.i[k - 1] == out.i[k] && out.j[k - 1] < out.j[k])));
}

TEST_CASE("the same scene gives bitwise the same run, on one thread and on two", "[engine][reproducible]") {
  auto run = [](int threads) {
    omp_set_num_threads(threads);
    Scene s = box_scene(500, 0.02, 0.04, 0.8e-3, 1.2e-3, 5);
    s.settings.gravity = {0, 0, -9.81};
    s.settings.parallel_min_grains = 0;  // two threads really run: the gather path, not the scatter
    s.initialise();
    for (int k = 0; k < 3000; ++k) s.step();
    return s.grains.position;
  };
  const auto a = run(1), b = run(1), c = run(2);
  omp_set_num_threads(1);
  REQUIRE(a.size() == b.size());
  CHECK(same_bits(a, b));
  CHECK(same_bits(a, c));
}

TEST_CASE("bonds, rolling, viscous damping and per-particle stiffness: the same run on one, two and three threads",
          "[engine][reproducible]") {
  // The scalar kernel on several threads: grains in random order, so that most pairs join grains
  // of different threads' shares; bonds break and rolling moments build as the top wall moves.
  auto run = [](int threads) {
    omp_set_num_threads(threads);
    Scene s = box_scene(700, 0.02, 0.03, 0.8e-3, 1.2e-3, 13);
    s.settings.gravity = {0, 0, -9.81};
    s.settings.parallel_min_grains = 0;
    s.law.stiffness = StiffnessMode::per_particle;
    s.grains.kn.assign(s.grains.size(), 2e4);
    s.grains.ks.assign(s.grains.size(), 1e4);
    s.law.rolling_friction = 0.1;
    s.law.viscous_damping = 0.2;
    s.law.bond_normal_strength_n = 0.05;
    s.law.bond_shear_strength_n = 0.05;
    // Radii grown by 5% so that many grains touch, and bonded where they do.
    for (auto& r : s.grains.radius) r *= 1.05;
    s.initialise();
    s.install_bonds();
    s.walls[1].velocity = -0.05;
    for (int k = 0; k < 2500; ++k) s.step();
    return s;
  };
  const Scene a = run(1), b = run(2), c = run(3);
  omp_set_num_threads(1);
  INFO("bonds left " << a.bond_count() << " of " << a.pairs.bonded.size() << ", contacts " << a.contact_count());
  CHECK(a.bond_count() > 0);
  CHECK(a.stats.steps == 2500);
  for (const Scene* o : {&b, &c}) {
    CHECK(same_bits(a.grains.position, o->grains.position));
    CHECK(same_bits(a.grains.angular_velocity, o->grains.angular_velocity));
  }
  CHECK(a.bond_count() == b.bond_count());
  CHECK(a.bond_count() == c.bond_count());
}

TEST_CASE("a 5,000-grain cylinder on two threads: every grain's force the same as on one, step by step",
          "[engine][reproducible]") {
  // Big enough that one thread's grains move while the other still computes its pairs: a stage
  // that read grains another thread is moving would differ here now and then (a trial of
  // per-thread scatter zones did, before its fix).
  vgl::lab::TestRequest request;
  request.specimen.particles = 5000;
  request.specimen.porosity = 0.42;
  omp_set_num_threads(1);
  vgl::lab::TriaxialCell cell(request);
  cell.prepare([](double) {}, [] { return false; });
  Scene one = cell.scene, two = cell.scene;
  one.settings.parallel_min_grains = two.settings.parallel_min_grains = 0;
  const double height = one.walls[1].point.z - one.walls[0].point.z;
  one.walls[1].velocity = two.walls[1].velocity = 0.02 * height / (400 * one.dt);  // squeezed by 2%
  std::size_t differing = 0, first_step = 0;
  for (int k = 0; k < 400 && differing == 0; ++k) {
    omp_set_num_threads(1);
    one.step();
    omp_set_num_threads(2);
    two.step();
    for (std::size_t g = 0; g < one.grains.size(); ++g) {
      const Vec3 &f1 = one.grains.force[g], &f2 = two.grains.force[g];
      const Vec3 &m1 = one.grains.moment[g], &m2 = two.grains.moment[g];
      differing += !(f1.x == f2.x && f1.y == f2.y && f1.z == f2.z && m1.x == m2.x && m1.y == m2.y && m1.z == m2.z);
    }
    first_step = static_cast<std::size_t>(k);
  }
  omp_set_num_threads(1);
  INFO("grains differing " << differing << " at step " << first_step);
  CHECK(differing == 0);
  INFO("contacts " << one.contact_count());
  CHECK(one.contact_count() > one.grains.size());
}

TEST_CASE("held forces, walls and several chunks of the grain pass: the same run on one thread and on two",
          "[engine][reproducible]") {
  // 1,500 grains: three chunks of the grain pass, split unevenly between two threads; a held
  // force field (as the pore fluid's) pushing the grains up against gravity at one side.
  auto run = [](int threads) {
    omp_set_num_threads(threads);
    Scene s = box_scene(1500, 0.025, 0.04, 0.8e-3, 1.2e-3, 9);
    s.settings.gravity = {0, 0, -9.81};
    s.settings.parallel_min_grains = 0;
    s.initialise();
    s.held_forces.resize(s.grains.size());
    for (std::size_t k = 0; k < s.grains.size(); ++k)
      s.held_forces[k] = Vec3{0, 0, 1.5 * 9.81 * s.grains.mass[k] * (s.grains.position[k].x / 0.025)};
    for (int k = 0; k < 2000; ++k) s.step();
    return s;
  };
  const Scene a = run(1), b = run(2);
  omp_set_num_threads(1);
  CHECK(same_bits(a.grains.position, b.grains.position));
  for (std::size_t w = 0; w < a.walls.size(); ++w) {
    CHECK(a.walls[w].normal_force == b.walls[w].normal_force);
    CHECK(a.walls[w].contacts == b.walls[w].contacts);
  }
  // The held forces acted: at x > 0.68 L they outweigh gravity and the grains there rose on
  // average, at x < 0.32 L they fell (1.5 g x / L up, g down).
  const Scene start = [] {
    Scene s = box_scene(1500, 0.025, 0.04, 0.8e-3, 1.2e-3, 9);
    s.initialise();
    return s;
  }();
  double dz_low = 0, dz_high = 0;
  int n_low = 0, n_high = 0;
  for (std::size_t k = 0; k < a.grains.size(); ++k) {
    const double x = start.grains.position[k].x, dz = a.grains.position[k].z - start.grains.position[k].z;
    if (x < 0.008) dz_low += dz, ++n_low;
    if (x > 0.017) dz_high += dz, ++n_high;
  }
  REQUIRE(n_low > 0);
  REQUIRE(n_high > 0);
  CHECK(dz_high / n_high > 0);
  CHECK(dz_low / n_low < 0);
}

TEST_CASE("the vector kernels (AVX2, AVX-512: pairs, integration) give bitwise the scalar kernels' run",
          "[engine][reproducible]") {
  // A dense specimen made by the laboratory, then squeezed by its top platen: contacts stick,
  // slide, open and close, so every branch of the contact law is taken.
  vgl::lab::TestRequest request;
  request.specimen.shape = vgl::lab::SpecimenShape::cuboid;
  request.specimen.particles = 800;
  request.specimen.porosity = 0.38;
  omp_set_num_threads(1);
  vgl::lab::TriaxialCell cell(request);
  cell.prepare([](double) {}, [] { return false; });
  cell.stop_walls();
  const Scene start = cell.scene;
  int steps_with_tail = 0;  // steps whose last few pairs went through the scalar tail
  auto run = [&](int threads, bool vector) {
    omp_set_num_threads(threads);
    Scene s = start;
    s.settings.parallel_min_grains = 0;
    s.settings.vector_kernel = vector;
    const double height = s.walls[1].point.z - s.walls[0].point.z;
    s.walls[1].velocity = 0.02 * height / (1500 * s.dt);  // 2% axial strain in the run
    steps_with_tail = 0;
    for (int k = 0; k < 1500; ++k) {
      s.step();
      steps_with_tail += s.pairs.size() % 8 != 0 ? 1 : 0;
    }
    return s;
  };
  const auto isas = vgl::test::vector_isas_here();
  if (isas.empty()) WARN("this CPU has neither AVX2 nor AVX-512: only the scalar kernel runs");
  const Scene scalar = run(1, false);
  REQUIRE(steps_with_tail > 0);  // the lists' sizes change with the rebuilds: some leave a tail
  std::size_t sliding = 0;
  for (std::size_t k = 0; k < scalar.pairs.size(); ++k)
    if (scalar.pairs.active[k] &&
        norm(scalar.pairs.shear_force[k]) >= 0.999999 * scalar.law.friction * scalar.pairs.normal_force[k])
      ++sliding;
  INFO("contacts " << scalar.contact_count() << ", sliding " << sliding << ", pairs " << scalar.pairs.size());
  CHECK(sliding > 0);
  CHECK(sliding < scalar.contact_count());
  for (const auto isa : isas) {
    const vgl::test::VectorIsaLimit limit(isa);
    INFO("kernel " << vgl::engine::name_of(isa));
    const Scene vector1 = run(1, true), vector2 = run(2, true);
    omp_set_num_threads(1);
    CHECK(vector1.vector_pair_kernel_used());
    CHECK(same_bits(scalar.grains.position, vector1.grains.position));
    CHECK(same_bits(scalar.grains.angular_velocity, vector1.grains.angular_velocity));
    CHECK(same_bits(scalar.grains.position, vector2.grains.position));
  }
}

TEST_CASE("a time step far above the critical one stops with an error naming the time step", "[engine][guards]") {
  Scene s = box_scene(300, 0.02, 0.02, 0.9e-3, 1.1e-3, 3);
  s.settings.time_step_safety = 4.0;
  s.initialise();
  for (auto& w : s.walls) w.velocity = 0.05;
  bool failed = false;
  try {
    for (int k = 0; k < 20000; ++k) s.step();
  } catch (const SimulationFailure& e) {
    failed = true;
    const std::string msg = e.what();
    INFO(msg);
    CHECK(msg.find("time step") != std::string::npos);
  }
  CHECK(failed);
}

TEST_CASE("a grain outside every wall stops the run with an error naming the escape", "[engine][guards]") {
  Scene s = box_scene(50, 0.02, 0.02, 0.9e-3, 1.1e-3, 3);
  s.initialise();
  s.grains.velocity[0] = {0, 0, -1e3};  // shot through the floor
  bool failed = false;
  try {
    for (int k = 0; k < 20000; ++k) s.step();
  } catch (const SimulationFailure& e) {
    failed = true;
    CHECK(std::string(e.what()).find("escaped") != std::string::npos);
  }
  CHECK(failed);
}

TEST_CASE("stable runs keep the energy guard quiet and lose energy to damping", "[engine][guards]") {
  Scene s = box_scene(300, 0.02, 0.02, 0.9e-3, 1.1e-3, 3);
  s.initialise();
  for (auto& v : s.grains.velocity) v = {0.1, -0.05, 0.02};
  const double ke0 = s.kinetic_energy();
  REQUIRE_NOTHROW(s.run(5000));
  CHECK(s.kinetic_energy() < ke0);
}
