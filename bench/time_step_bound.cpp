// How large a time step the contacts allow: on a settled dense packing, today's bound (every
// pair within the Verlet skin, sqrt(m / sum(kn + ks)) per grain) against the stability limit of
// the central-difference scheme for the linearised contact network, rotations included:
//   dt < 2 / sqrt(lambda_max),  lambda_max the largest eigenvalue of M^-1/2 K M^-1/2,
// and, with local damping alpha, dt < 2 / sqrt((1 + alpha) lambda_max): in the fastest
// (alternating) mode each grain's force and velocity have opposite signs at every step, where
// local damping multiplies the force by 1 + alpha.
// lambda_max is bounded above by Gershgorin's row sums (block norms, 3 x 3 blocks) and
// estimated from below by power iteration; both over the touching pairs and over all pairs
// within the skin. Then the step is tried: copies of the packing stirred with random velocities,
// run at multiples of today's step until the energy guard or a NaN stops them. Last, the
// scene's own eigenvalue bound (TimeStepBound::eigenvalue): its estimate after the first build
// and after further builds, its cost per build against a step's, and stirred runs at safeties
// around the quality levels', each with the cuts its fastest-mode check made.
//
//   time_step_bound [n] [safety]      (defaults 5000 and 0.9, the `fast` quality's)
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "bench_specimen.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace {

using vgl::engine::Scene;
using vgl::engine::Vec3;

struct Contact {
  std::uint32_t i, j;
  Vec3 n;
  double kn, ks;
};
struct WallContact {
  std::uint32_t k;
  Vec3 n;
  double kw;
};

// The walls' contacts (or candidates within the skin): normal springs of 2 E r (scene.cpp).
std::vector<WallContact> wall_contacts(const Scene& s, bool touching_only, double skin) {
  std::vector<WallContact> out;
  const auto& g = s.grains;
  for (const auto& w : s.walls)
    for (std::uint32_t k = 0; k < g.size(); ++k) {
      const double gap = w.distance(g.position[k]) - g.radius[k];
      if (gap < (touching_only ? 0 : skin))
        out.push_back({k, w.inward_normal(g.position[k]), 2.0 * s.law.contact_modulus_pa * g.radius[k]});
    }
  return out;
}

std::vector<Contact> contacts(const Scene& s, bool touching_only) {
  std::vector<Contact> out;
  const auto& g = s.grains;
  for (std::size_t k = 0; k < s.pairs.size(); ++k) {
    const std::uint32_t i = s.pairs.i[k], j = s.pairs.j[k];
    const Vec3 d = g.position[j] - g.position[i];
    const double rsum = g.radius[i] + g.radius[j];
    if (touching_only && norm2(d) >= rsum * rsum) continue;
    const auto st = vgl::engine::modulus_stiffness(s.law, g.radius[i], g.radius[j]);
    out.push_back({i, j, d * (1.0 / norm(d)), st.kn, st.ks});
  }
  return out;
}

// Gershgorin: the largest row sum of block norms of M^-1/2 K M^-1/2 (translation and rotation
// blocks per grain; a = 1/sqrt(m), b = r/sqrt(I)); walls are normal springs on the diagonal.
double gershgorin(const Scene& s, const std::vector<Contact>& cs, const std::vector<WallContact>& ws) {
  const auto& g = s.grains;
  const std::size_t n = g.size();
  std::vector<double> rx(n, 0), ry(n, 0);
  const auto a = [&](std::uint32_t k) { return std::sqrt(g.inv_mass[k]); };
  const auto b = [&](std::uint32_t k) { return g.radius[k] * std::sqrt(g.inv_inertia[k]); };
  for (const auto& c : cs) {
    const double ai = a(c.i), aj = a(c.j), bi = b(c.i), bj = b(c.j), kt = std::max(c.kn, c.ks);
    rx[c.i] += ai * (kt * (ai + aj) + c.ks * (bi + bj));
    rx[c.j] += aj * (kt * (ai + aj) + c.ks * (bi + bj));
    ry[c.i] += c.ks * bi * (ai + aj + bi + bj);
    ry[c.j] += c.ks * bj * (ai + aj + bi + bj);
  }
  for (const auto& w : ws) rx[w.k] += w.kw * g.inv_mass[w.k];
  double worst = 0;
  for (std::size_t k = 0; k < n; ++k) worst = std::max({worst, rx[k], ry[k]});
  return worst;
}

// y = M^-1/2 K M^-1/2 x, x and y 6 values per grain (translation, rotation).
void apply(const Scene& s, const std::vector<Contact>& cs, const std::vector<WallContact>& ws,
           const std::vector<double>& x, std::vector<double>& y) {
  const auto& g = s.grains;
  std::fill(y.begin(), y.end(), 0.0);
  const auto u = [&](std::uint32_t k) {
    const double a = std::sqrt(g.inv_mass[k]);
    return Vec3{x[6 * k] * a, x[6 * k + 1] * a, x[6 * k + 2] * a};
  };
  const auto th = [&](std::uint32_t k) {
    const double c = std::sqrt(g.inv_inertia[k]);
    return Vec3{x[6 * k + 3] * c, x[6 * k + 4] * c, x[6 * k + 5] * c};
  };
  const auto add = [&](std::uint32_t k, const Vec3& f, const Vec3& m) {
    const double a = std::sqrt(g.inv_mass[k]), c = std::sqrt(g.inv_inertia[k]);
    y[6 * k] += f.x * a;
    y[6 * k + 1] += f.y * a;
    y[6 * k + 2] += f.z * a;
    y[6 * k + 3] += m.x * c;
    y[6 * k + 4] += m.y * c;
    y[6 * k + 5] += m.z * c;
  };
  for (const auto& c : cs) {
    const double ri = g.radius[c.i], rj = g.radius[c.j];
    // Relative displacement of j's contact point against i's (scene.cpp's vrel, integrated).
    const Vec3 d = u(c.j) - u(c.i) + cross(c.n, th(c.i) * ri + th(c.j) * rj);
    const double dn = dot(d, c.n);
    const Vec3 f = c.n * (c.kn * dn) + (d - c.n * dn) * c.ks;  // K delta, the spring's force
    const Vec3 fxn = cross(f, c.n);
    add(c.j, f, fxn * rj);
    add(c.i, f * -1.0, fxn * ri);
  }
  for (const auto& w : ws) {
    const Vec3 f = w.n * (w.kw * dot(u(w.k), w.n));
    add(w.k, f, {});
  }
}

double power_iteration(const Scene& s, const std::vector<Contact>& cs, const std::vector<WallContact>& ws,
                       int iterations) {
  const std::size_t n = 6 * s.grains.size();
  std::vector<double> x(n), y(n);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  for (auto& v : x) v = normal(rng);
  double lambda = 0;
  for (int it = 0; it < iterations; ++it) {
    double xx = 0;
    for (double v : x) xx += v * v;
    const double scale = 1 / std::sqrt(xx);
    for (auto& v : x) v *= scale;
    apply(s, cs, ws, x, y);
    double xy = 0;
    for (std::size_t k = 0; k < n; ++k) xy += x[k] * y[k];
    lambda = xy;  // Rayleigh quotient: a lower bound on lambda_max
    std::swap(x, y);
  }
  return lambda;
}

// Whether a copy of the packing, stirred, runs `steps` steps at `safety` without the energy
// guard or a NaN stopping it.
bool stable_at(const Scene& settled, double safety, int steps, double& dt_used, double& max_speed,
               vgl::engine::TimeStepBound bound = vgl::engine::TimeStepBound::grain, std::uint64_t* cuts = nullptr) {
  Scene s = settled;
  s.settings.time_step_safety = safety;
  s.settings.time_step_bound = bound;
  s.settings.energy_check_interval = 50;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  for (auto& v : s.grains.velocity) v = Vec3{normal(rng), normal(rng), normal(rng)} * 1e-3;
  s.request_rebuild();
  s.reset_energy_reference();
  bool ok = true;
  try {
    s.run(static_cast<std::uint64_t>(steps));
  } catch (const vgl::engine::SimulationFailure&) {
    ok = false;
  }
  dt_used = s.dt;
  max_speed = s.max_speed();
  if (cuts) *cuts = s.stats.step_cuts;
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  omp_set_num_threads(1);
  const int n = argc > 1 ? std::atoi(argv[1]) : 5000;
  const double safety = argc > 2 ? std::atof(argv[2]) : 0.9;
  const vgl::lab::TestRequest request = vgl::bench::dense_packing_request(n);
  vgl::lab::TriaxialCell cell(request);
  cell.prepare([](double) {}, [] { return false; });
  cell.stop_walls();
  Scene& s = cell.scene;
  s.settings.time_step_safety = 1.0;
  s.request_rebuild();
  s.run(200);  // settle, and the bound at safety 1: the critical step itself
  const double alpha = s.settings.local_damping;
  const auto touching = contacts(s, true), all = contacts(s, false);
  double rsum = 0;
  for (double r : s.grains.radius) rsum += r;
  const double skin = s.settings.skin_fraction * rsum / static_cast<double>(s.grains.size());
  const auto walls_touching = wall_contacts(s, true, skin), walls_all = wall_contacts(s, false, skin);
  const double dt_today = s.critical_time_step();  // min sqrt(m / sum(kn + ks)), all pairs
  const auto limit = [&](double lambda) { return 2 / std::sqrt((1 + alpha) * lambda); };
  const double g_all = gershgorin(s, all, walls_all), g_touch = gershgorin(s, touching, walls_touching);
  const double p_all = power_iteration(s, all, walls_all, 300),
               p_touch = power_iteration(s, touching, walls_touching, 300);
  std::printf(
      "{\"grains\":%d,\"pairs_per_grain\":%.2f,\"touching_per_grain\":%.2f,\"local_damping\":%.2f,"
      "\"dt_today_critical_s\":%.4g,\n"
      " \"limit_gershgorin_all_pairs_s\":%.4g,\"limit_gershgorin_touching_s\":%.4g,\n"
      " \"limit_power_iteration_all_pairs_s\":%.4g,\"limit_power_iteration_touching_s\":%.4g,\n"
      " \"today_at_safety_over_limits\":{\"gershgorin_all\":%.3f,\"gershgorin_touching\":%.3f,"
      "\"power_all\":%.3f,\"power_touching\":%.3f}}\n",
      n, static_cast<double>(all.size()) / n, static_cast<double>(touching.size()) / n, alpha, dt_today,
      limit(g_all), limit(g_touch), limit(p_all), limit(p_touch), safety * dt_today / limit(g_all),
      safety * dt_today / limit(g_touch), safety * dt_today / limit(p_all), safety * dt_today / limit(p_touch));
  std::fflush(stdout);
  for (double f : {1.0, 1.4, 1.8, 2.2, 2.6, 3.0, 3.5, 4.0}) {
    double dt_used = 0, max_speed = 0;
    const bool ok = stable_at(s, safety * f, 3000, dt_used, max_speed);
    std::printf("{\"safety\":%.3f,\"times_today\":%.1f,\"dt_s\":%.4g,\"stable_3000_steps\":%s,\"max_speed_m_s\":%.3g}\n",
                safety * f, f, dt_used, ok ? "true" : "false", max_speed);
    std::fflush(stdout);
  }
  // The scene's eigenvalue bound: the first build's estimate, then 20 builds warm-started.
  using vgl::engine::TimeStepBound;
  Scene e = s;
  e.settings.time_step_bound = TimeStepBound::eigenvalue;
  e.stats = {};
  e.request_rebuild();
  e.step();
  const double lambda_first = e.lambda_max_estimate(), seconds_first = e.stats.eigen_seconds;
  for (int b = 0; b < 20; ++b) {
    e.request_rebuild();
    e.step();
  }
  const double lambda_warm = e.lambda_max_estimate();
  const double per_build = (e.stats.eigen_seconds - seconds_first) / 20;
  Scene timing = s;  // a step's cost without a build
  timing.settings.energy_check_interval = 0;
  timing.step();
  const auto t1 = std::chrono::steady_clock::now();
  timing.run(200);
  const double step_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count() / 200;
  std::printf(
      "{\"eigen_bound\":{\"lambda_first_build\":%.5g,\"lambda_after_20_builds\":%.5g,\"lambda_power_300\":%.5g,"
      "\"limit_s\":%.4g,\"limit_over_grain_bound\":%.3f,\"first_build_s\":%.3g,\"per_build_s\":%.3g,\"step_s\":%.3g,"
      "\"per_build_over_step\":%.3f,\"iterations_first\":%d,\"iterations_per_build\":%d}}\n",
      lambda_first, lambda_warm, p_all, e.critical_time_step(), e.critical_time_step() / e.grain_time_step_bound(),
      seconds_first, per_build, step_s, per_build / step_s, e.settings.eigen_iterations_first,
      e.settings.eigen_iterations_per_build);
  std::fflush(stdout);
  for (double es : {0.6, 0.7, 0.75, 0.8, 0.9, 1.0, 1.2, 1.5}) {
    double dt_used = 0, max_speed = 0;
    std::uint64_t cuts = 0;
    const bool ok = stable_at(s, es, 3000, dt_used, max_speed, TimeStepBound::eigenvalue, &cuts);
    std::printf(
        "{\"eigen_safety\":%.2f,\"dt_s\":%.4g,\"dt_over_grain_bound\":%.3f,\"stable_3000_steps\":%s,\"step_cuts\":%llu,"
        "\"max_speed_m_s\":%.3g}\n",
        es, dt_used, dt_used / dt_today, ok ? "true" : "false", static_cast<unsigned long long>(cuts), max_speed);
    std::fflush(stdout);
  }
  return 0;
}
