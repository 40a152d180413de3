// The contact law against known answers (docs/model.md section 6 and the seed's eqs 3-5).
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <utility>

#include "support/vector_isas.hpp"
#include "vgl/engine/scene.hpp"

using namespace vgl::engine;

namespace {

constexpr double kDensity = 2650;

Scene two_grains(double r, double gap, const ContactLaw& law) {
  Scene s;
  s.law = law;
  s.settings.local_damping = 0;
  s.settings.gravity = {};
  s.settings.energy_check_interval = 0;  // kinematic driving puts in work the guard cannot see
  s.grains.add({0, 0, 0}, r, kDensity);
  s.grains.add({2 * r + gap, 0, 0}, r, kDensity);
  return s;
}

// Isolated pairs in a row for the vector kernels' tests: 43 pairs (five blocks of eight and a
// scalar tail of three), grain i fixed, grain j beside it overlapping it by `overlap` x 1-4, the
// radii growing along the row; with the vector kernel or not.
constexpr int kRowPairs = 43;
Scene row_of_pairs(const ContactLaw& law, double overlap, bool vector) {
  Scene s;
  s.law = law;
  s.settings.gravity = {};
  s.settings.local_damping = 0;
  s.settings.energy_check_interval = 0;
  s.settings.vector_kernel = vector;
  const double r = 1e-3;
  for (int k = 0; k < kRowPairs; ++k) {
    const Vec3 c{0.01 * k, 0, 0};
    s.grains.add(c, r, kDensity);
    s.grains.fixed.back() = 1;
    s.grains.add(c + Vec3{2 * r * (1 + 0.005 * k) - overlap * (1 + k % 4), 0, 0}, r * (1 + 0.01 * k), kDensity);
  }
  s.initialise();
  return s;
}

// Holds grain 1 on a prescribed path (kinematic control) while the contact law acts.
struct Kinematic {
  Vec3 position, velocity, spin;
};
void drive(Scene& s, std::size_t g, const Kinematic& k) {
  s.grains.position[g] = k.position;
  s.grains.velocity[g] = k.velocity;
  s.grains.angular_velocity[g] = k.spin;
}

}  // namespace

TEST_CASE("two grains collide elastically: duration pi sqrt(m_eff/Kn), no energy loss", "[engine][contact]") {
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.5;
  const double r = 1e-3;
  Scene s = two_grains(r, 1e-5, law);
  s.grains.fixed[0] = 0;
  const double v0 = 0.05;
  s.grains.velocity[0] = {v0, 0, 0};
  s.grains.velocity[1] = {-v0, 0, 0};
  s.settings.time_step_safety = 0.02;  // resolve the contact with ~150 steps
  s.initialise();
  const double ke0 = s.kinetic_energy();
  const double kn = modulus_stiffness(law, r, r).kn;
  const double m_eff = 0.5 * s.grains.mass[0];
  const double expected = std::numbers::pi * std::sqrt(m_eff / kn);

  double t_start = -1, t_end = -1;
  for (int k = 0; k < 200000 && t_end < 0; ++k) {
    s.step();
    const bool touching = s.contact_count() > 0;
    if (touching && t_start < 0) t_start = s.time - s.dt;
    if (!touching && t_start >= 0) t_end = s.time - s.dt;
  }
  REQUIRE(t_start >= 0);
  REQUIRE(t_end > t_start);
  const double duration = t_end - t_start;
  INFO("duration " << duration << " s, expected " << expected << " s, dt " << s.dt);
  CHECK(std::abs(duration - expected) / expected < 0.01);
  const double ke1 = s.kinetic_energy();
  INFO("kinetic energy before " << ke0 << " J, after " << ke1 << " J");
  CHECK(std::abs(ke1 - ke0) / ke0 < 1e-3);
  CHECK(s.grains.velocity[0].x < 0);  // rebounded
}

TEST_CASE("a grain sliding on a grain: the shear force stops at mu |Fn|", "[engine][contact]") {
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.3;
  const double r = 1e-3;
  Scene s = two_grains(r, 0, law);
  const double overlap = 2e-5, dist = 2 * r - overlap;
  s.grains.position[1] = {dist, 0, 0};
  s.grains.fixed[0] = 1;
  s.settings.time_step_safety = 0.1;
  s.initialise();
  const PairStiffness st = modulus_stiffness(law, r, r);
  const double fn = st.kn * overlap;
  const double vt = 1e-3;  // grain 1 slides around grain 0 on a circle: the overlap stays exact
  double angle = 0, max_fs = 0;
  bool reached = false;
  for (int k = 0; k < 20000; ++k) {
    const Vec3 p{dist * std::cos(angle), dist * std::sin(angle), 0};
    const Vec3 v{-vt * std::sin(angle), vt * std::cos(angle), 0};
    drive(s, 1, {p, v, {}});
    s.step();
    angle += vt * s.dt / dist;
    const double fs = norm(s.pairs.shear_force[0]);
    REQUIRE(s.pairs.normal_force[0] == Approx(fn).epsilon(1e-6));
    max_fs = std::max(max_fs, fs);
    if (fs >= 0.999999 * law.friction * fn) reached = true;
    // Below the limit the force grows by ks * vt * dt per step (eq. 4).
    if (k < 5) CHECK(fs == Approx(st.ks * vt * s.dt * (k + 1)).epsilon(1e-6));
  }
  CHECK(reached);
  CHECK(max_fs <= law.friction * fn * (1 + 1e-12));
  CHECK(norm(s.pairs.shear_force[0]) == Approx(law.friction * fn).epsilon(1e-9));
  // The shear force stays in the contact plane and opposes the sliding of grain 1.
  const Vec3 n{std::cos(angle), std::sin(angle), 0};
  const Vec3 t{-std::sin(angle), std::cos(angle), 0};
  CHECK(std::abs(dot(s.pairs.shear_force[0], n)) < 1e-6 * fn);
  CHECK(dot(s.pairs.shear_force[0], t) < 0);
}

TEST_CASE("contact bond: carries tension and breaks at the normal strength, forces zeroed", "[engine][bond]") {
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.5;
  law.bond_normal_strength_n = 0.5;
  law.bond_shear_strength_n = 0.5;
  const double r = 1e-3;
  Scene s = two_grains(r, 0, law);
  Vec3 p1{2 * r - 1e-7, 0, 0};
  s.grains.position[1] = p1;
  s.grains.fixed[0] = 1;
  s.settings.time_step_safety = 0.1;
  s.initialise();
  REQUIRE(s.install_bonds() == 1);
  const double kn = modulus_stiffness(law, r, r).kn;
  const double v = 1e-4;  // pull apart
  bool saw_tension = false, broke = false;
  for (int k = 0; k < 200000 && !broke; ++k) {
    drive(s, 1, {p1, {v, 0, 0}, {}});
    s.step();
    const double u = 2 * r - (p1.x);
    if (s.bond_count() == 1) {
      CHECK(s.pairs.normal_force[0] == Approx(kn * u).epsilon(1e-9));
      if (s.pairs.normal_force[0] < 0) saw_tension = true;
      CHECK(-s.pairs.normal_force[0] < law.bond_normal_strength_n);
    } else {
      broke = true;
      // Broke exactly when the tension reached the strength.
      CHECK(-kn * u >= law.bond_normal_strength_n);
      CHECK(-kn * (u + v * s.dt) < law.bond_normal_strength_n);
      CHECK(s.pairs.normal_force[0] == 0);
      CHECK(norm(s.pairs.force[0]) == 0);
      CHECK(s.bonds_broken() == 1);
    }
    p1.x += v * s.dt;
  }
  CHECK(saw_tension);
  CHECK(broke);
}

TEST_CASE("contact bond: shear failure keeps admissible forces, otherwise the friction law takes over",
          "[engine][bond]") {
  const double r = 1e-3;
  const double overlap = 1e-5;
  auto run_shear = [&](double shear_strength, double friction) {
    ContactLaw law;
    law.contact_modulus_pa = 1e8;
    law.friction = friction;
    law.bond_normal_strength_n = 100;
    law.bond_shear_strength_n = shear_strength;
    Scene s = two_grains(r, 0, law);
    const double dist = 2 * r - overlap;
    s.grains.position[1] = {dist, 0, 0};
    s.grains.fixed[0] = 1;
    s.settings.time_step_safety = 0.1;
    s.initialise();
    REQUIRE(s.install_bonds() == 1);
    const double vt = 1e-3;  // on a circle around grain 0: the overlap stays exact
    double angle = 0, fs_before = 0, fs_after = 0;
    for (int k = 0; k < 400000; ++k) {
      drive(
          s, 1,
          {{dist * std::cos(angle), dist * std::sin(angle), 0}, {-vt * std::sin(angle), vt * std::cos(angle), 0}, {}});
      const bool bonded = s.bond_count() == 1;
      s.step();
      angle += vt * s.dt / dist;
      if (bonded && s.bond_count() == 0) {
        fs_after = norm(s.pairs.shear_force[0]);
        break;
      }
      fs_before = norm(s.pairs.shear_force[0]);
    }
    return std::tuple{s.bond_count(), fs_before, fs_after, modulus_stiffness(law, r, r).kn * overlap};
  };
  SECTION("shear strength below the friction limit: forces kept at break") {
    auto [bonds, before, after, fn] = run_shear(0.3, 0.5);  // mu Fn = 0.5
    REQUIRE(fn == Approx(1.0));
    CHECK(bonds == 0);
    CHECK(before < 0.3);
    CHECK(after >= 0.3);
    CHECK(after < 0.3 + 1e-3);  // kept, not capped
  }
  SECTION("bonded contacts do not slip; past the friction limit the force is capped at break") {
    auto [bonds, before, after, fn] = run_shear(0.8, 0.5);  // mu Fn = 0.5 < strength
    CHECK(bonds == 0);
    CHECK(before > 0.5);  // exceeded mu Fn while bonded: no slip
    CHECK(after == Approx(0.5 * fn).epsilon(1e-9));
  }
}

TEST_CASE("rolling resistance caps the rolling moment at mu_r |Fn| r_eff", "[engine][rolling]") {
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.5;
  law.rolling_friction = 0.1;
  const double r = 1e-3, overlap = 1e-5;
  Scene s = two_grains(r, 0, law);
  Vec3 p1{2 * r - overlap, 0, 0};
  s.grains.position[1] = p1;
  s.grains.fixed[0] = 1;
  s.settings.time_step_safety = 0.1;
  s.initialise();
  const double fn = modulus_stiffness(law, r, r).kn * overlap;
  const double limit = law.rolling_friction * fn * (r * r / (2 * r));
  double max_m = 0;
  for (int k = 0; k < 20000; ++k) {
    drive(s, 1, {p1, {}, {0, 0, 1.0}});  // rolls about z
    s.step();
    max_m = std::max(max_m, norm(s.pairs.rolling_moment[0]));
  }
  CHECK(max_m <= limit * (1 + 1e-12));
  CHECK(norm(s.pairs.rolling_moment[0]) == Approx(limit).epsilon(1e-9));
  CHECK(s.pairs.rolling_moment[0].z < 0);  // opposes the rolling of grain 1
}

TEST_CASE("per-particle stiffness combines in series (PFC), the modulus scales with size (YADE)", "[engine][contact]") {
  ContactLaw law;
  const auto a = modulus_stiffness(law, 1e-3, 1e-3);
  const auto b = modulus_stiffness(law, 2e-3, 2e-3);
  CHECK(b.kn == Approx(2 * a.kn));  // K ~ r: stress-strain independent of grain scale
  CHECK(a.ks == Approx(law.stiffness_ratio * a.kn));
  const auto c = series_stiffness(1e5, 3e5, 2e4, 2e4);
  CHECK(c.kn == Approx(1e5 * 3e5 / 4e5));
  CHECK(c.ks == Approx(1e4));
}

TEST_CASE("the vector pair kernels (AVX2, AVX-512) take the contact law's rare branches with the scalar kernel's bits",
          "[engine][contact]") {
  // 43 isolated pairs (5 blocks of eight and a scalar tail of three): each pair slides until
  // its shear force has history, then every other pair's contact plane turns by 5 degrees in
  // one step (the rotation's large-angle branch) and every fifth pair is pulled apart (an
  // active pair becoming apart); the block of pairs 32-39 is moved apart whole (no contact).
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.3;
  const auto make = [&](bool vector) { return row_of_pairs(law, 2e-6, vector); };
  // Grain j slides past the fixed grain i at a prescribed velocity (kinematic): the shear force
  // builds up, on some pairs to mu F^n.
  const auto step = [](Scene& s) {
    for (int k = 0; k < kRowPairs; ++k)
      s.grains.velocity[2 * static_cast<std::size_t>(k) + 1] = {0, 2e-3 * (1 + k % 3), 1e-3 * (k % 2)};
    s.step();
  };
  const auto disturb = [](Scene& s) {
    for (int k = 0; k < kRowPairs; ++k) {
      const std::size_t i = 2 * static_cast<std::size_t>(k), j = i + 1;
      Vec3 d = s.grains.position[j] - s.grains.position[i];
      if (k % 2 == 0) {  // turn the normal by 5 degrees about z
        const double a = 5.0 * std::numbers::pi / 180;
        d = {d.x * std::cos(a) - d.y * std::sin(a), d.x * std::sin(a) + d.y * std::cos(a), d.z};
      }
      if (k % 5 == 0 || (k >= 32 && k < 40)) d = d * 1.01;  // apart
      s.grains.position[j] = s.grains.position[i] + d;
    }
    s.request_rebuild();
  };
  const auto play = [&](bool vector) {  // 40 steps, the disturbance, 3 steps
    Scene s = make(vector);
    for (int n = 0; n < 40; ++n) step(s);
    std::size_t sliding = 0;
    for (std::size_t k = 0; k < s.pairs.size(); ++k)
      sliding += norm(s.pairs.shear_force[k]) >= 0.999999 * 0.3 * s.pairs.normal_force[k] ? 1 : 0;
    disturb(s);
    for (int n = 0; n < 3; ++n) step(s);
    return std::pair{s, sliding};
  };
  const auto [scalar, sliding] = play(false);
  INFO("pairs " << scalar.pairs.size() << ", sliding before the disturbance " << sliding << ", contacts after "
                << scalar.contact_count());
  REQUIRE(scalar.pairs.size() == 43);
  CHECK(sliding > 0);
  CHECK(sliding < 43);
  CHECK(scalar.contact_count() == 43 - 9 - 8 + 1);  // k % 5 == 0 (9 pairs) and block 32-39 (8), 35 in both
  const auto isas = vgl::test::vector_isas_here();
  if (isas.empty()) WARN("this CPU has neither AVX2 nor AVX-512: only the scalar kernel runs");
  for (const auto isa : isas) {
    const vgl::test::VectorIsaLimit limit(isa);
    INFO("kernel " << vgl::engine::name_of(isa));
    const Scene vector = play(true).first;
    CHECK(vector.vector_pair_kernel_used());
    bool same = true;
    for (std::size_t k = 0; k < scalar.pairs.size(); ++k) {
      const Vec3 a = scalar.pairs.force[k], b = vector.pairs.force[k];
      const Vec3 sa = scalar.pairs.shear_force[k], sb = vector.pairs.shear_force[k];
      same = same && a.x == b.x && a.y == b.y && a.z == b.z && sa.x == sb.x && sa.y == sb.y && sa.z == sb.z &&
             scalar.pairs.active[k] == vector.pairs.active[k];
    }
    for (std::size_t g = 0; g < scalar.grains.size(); ++g) {
      const Vec3 a = scalar.grains.position[g], b = vector.grains.position[g];
      same = same && a.x == b.x && a.y == b.y && a.z == b.z;
    }
    CHECK(same);
  }
}

TEST_CASE("the vector pair kernels break bonds as the scalar kernel does, with its bits", "[engine][contact][bond]") {
  // 43 bonded pairs (5 blocks of eight and a scalar tail of three), each driven its own way:
  // pulled apart (the bond breaks in tension: forces dropped), slid (it breaks in shear under
  // compression: forces kept, capped by friction), slid while pulled (it breaks in shear in
  // tension: dropped), or held (it stays). Then the block of pairs 32-39 is set apart whole, just
  // beyond contact: its bonds that held carry tension in a block where no pair touches.
  constexpr int kPairs = kRowPairs;
  ContactLaw law;
  law.contact_modulus_pa = 1e8;
  law.friction = 0.3;
  law.bond_normal_strength_n = 0.05;
  law.bond_shear_strength_n = 0.03;
  const auto make = [&](bool vector) { return row_of_pairs(law, 2e-7, vector); };
  const auto step = [](Scene& s) {
    for (int k = 0; k < kPairs; ++k) {
      const int way = k % 4;
      const double pull = way == 0 ? 0.01 * (1 + k % 3) : way == 2 ? 0.004 : 0.0;
      const double slide = way == 1 || way == 2 ? 0.02 * (1 + k % 3) : 0.0;
      s.grains.velocity[2 * static_cast<std::size_t>(k) + 1] = {pull, slide, 0};
    }
    s.step();
  };
  struct Play {
    Scene s;
    std::uint64_t installed = 0;
    int dropped = 0, kept = 0, tension_held = 0;
  };
  const auto play = [&](bool vector) {
    Play p{make(vector)};
    p.installed = p.s.install_bonds();
    for (int n = 0; n < 60; ++n) {
      const std::vector<std::uint8_t> before = p.s.pairs.bonded;
      step(p.s);
      for (std::size_t k = 0; k < p.s.pairs.size(); ++k) {
        if (!before[k] || p.s.pairs.bonded[k]) continue;
        (p.s.pairs.normal_force[k] > 0 ? p.kept : p.dropped) += 1;
      }
    }
    for (int k = 32; k < 40; ++k) {  // apart by 1e-8 m: a tension of about 1e-3 N where the bond held
      const std::size_t i = 2 * static_cast<std::size_t>(k), j = i + 1;
      const Vec3 d = p.s.grains.position[j] - p.s.grains.position[i];
      const double gap = p.s.grains.radius[i] + p.s.grains.radius[j] + 1e-8;
      p.s.grains.position[j] = p.s.grains.position[i] + d * (gap / norm(d));
      p.s.grains.velocity[j] = {};
    }
    p.s.request_rebuild();
    p.s.step();
    for (std::size_t k = 0; k < p.s.pairs.size(); ++k)
      p.tension_held += p.s.pairs.bonded[k] && p.s.pairs.normal_force[k] < 0 ? 1 : 0;
    return p;
  };
  const Play scalar = play(false);
  INFO("bonds " << scalar.installed << ", broken with the forces dropped " << scalar.dropped << ", kept " << scalar.kept
                << ", holding in tension at the end " << scalar.tension_held << ", bonds left "
                << scalar.s.bond_count());
  REQUIRE(scalar.installed == kPairs);
  CHECK(scalar.dropped > 0);
  CHECK(scalar.kept > 0);
  CHECK(scalar.tension_held > 0);
  CHECK(scalar.s.bond_count() > 0);
  CHECK(scalar.s.bonds_broken() == static_cast<std::uint64_t>(scalar.dropped + scalar.kept));
  const auto isas = vgl::test::vector_isas_here();
  if (isas.empty()) WARN("this CPU has neither AVX2 nor AVX-512: only the scalar kernel runs");
  for (const auto isa : isas) {
    const vgl::test::VectorIsaLimit limit(isa);
    INFO("kernel " << vgl::engine::name_of(isa));
    const Play vector = play(true);
    CHECK(vector.s.vector_pair_kernel_used());
    CHECK(vector.s.bonds_broken() == scalar.s.bonds_broken());
    CHECK(vector.dropped == scalar.dropped);
    CHECK(vector.kept == scalar.kept);
    bool same = vector.s.pairs.bonded == scalar.s.pairs.bonded;
    for (std::size_t k = 0; k < scalar.s.pairs.size(); ++k) {
      const Vec3 a = scalar.s.pairs.force[k], b = vector.s.pairs.force[k];
      const Vec3 sa = scalar.s.pairs.shear_force[k], sb = vector.s.pairs.shear_force[k];
      same = same && a.x == b.x && a.y == b.y && a.z == b.z && sa.x == sb.x && sa.y == sb.y && sa.z == sb.z &&
             scalar.s.pairs.normal_force[k] == vector.s.pairs.normal_force[k] &&
             scalar.s.pairs.active[k] == vector.s.pairs.active[k];
    }
    for (std::size_t g = 0; g < scalar.s.grains.size(); ++g) {
      const Vec3 a = scalar.s.grains.position[g], b = vector.s.grains.position[g];
      same = same && a.x == b.x && a.y == b.y && a.z == b.z;
    }
    CHECK(same);
  }
}
