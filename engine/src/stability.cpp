#include "vgl/engine/stability.hpp"

#include <algorithm>
#include <cmath>

namespace vgl::engine {

namespace {

// A fixed pseudo-random value in [-1, 1) per index (splitmix64): the start does not depend on a
// generator's state, so a run is the same whatever ran before it.
double start_value(std::uint64_t k) {
  std::uint64_t z = k + 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-52 - 1.0;
}

Vec3 load3(const double* x) { return {x[0], x[1], x[2]}; }
void add3(double* y, const Vec3& v) {
  y[0] += v.x;
  y[1] += v.y;
  y[2] += v.z;
}

bool normalise(std::vector<double>& x) {
  double xx = 0;
  for (double v : x) xx += v * v;
  if (!(xx > 0) || !std::isfinite(xx)) return false;
  const double s = 1 / std::sqrt(xx);
  for (double& v : x) v *= s;
  return true;
}

}  // namespace

void ScaledStiffness::build(const Grains& g, const ContactLaw& law, const PairList& pairs,
                            std::vector<WallSpring> wall_springs, const std::vector<double>& extra) {
  const std::size_t n = g.size(), np = pairs.size();
  a.resize(n);
  c.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    a[k] = g.fixed[k] ? 0.0 : std::sqrt(g.inv_mass[k]);
    c[k] = g.fixed[k] ? 0.0 : std::sqrt(g.inv_inertia[k]);
  }
  diagonal.assign(extra.empty() ? 0 : n, 0.0);
  for (std::size_t k = 0; k < diagonal.size(); ++k) diagonal[k] = a[k] * a[k] * extra[k];
  walls = std::move(wall_springs);
  const bool pp = law.stiffness == StiffnessMode::per_particle, rolling = law.rolling();
  i.clear();
  j.clear();
  normal.clear();
  kn.clear();
  ks.clear();
  ri.clear();
  rj.clear();
  k_roll.clear();
  for (std::size_t k = 0; k < np; ++k) {
    const std::uint32_t p = pairs.i[k], q = pairs.j[k];
    const Vec3 d = g.position[q] - g.position[p];
    const double dist = norm(d);
    if (!(dist > 0)) continue;
    const double rp = g.radius[p], rq = g.radius[q];
    const PairStiffness st = pp ? series_stiffness(g.kn[p], g.kn[q], g.ks[p], g.ks[q]) : modulus_stiffness(law, rp, rq);
    i.push_back(p);
    j.push_back(q);
    normal.push_back(d * (1 / dist));
    kn.push_back(st.kn);
    ks.push_back(st.ks);
    ri.push_back(rp);
    rj.push_back(rq);
    if (rolling) {
      const double r_eff = rp * rq / (rp + rq);
      k_roll.push_back(st.ks * r_eff * r_eff);
    }
  }
}

void ScaledStiffness::apply(const std::vector<double>& x, std::vector<double>& y) const {
  const std::size_t n = a.size();
  y.assign(6 * n, 0.0);
  const double* __restrict xs = x.data();
  double* __restrict ys = y.data();
  const bool rolling = !k_roll.empty();
  for (std::size_t k = 0; k < i.size(); ++k) {
    const std::uint32_t p = i[k], q = j[k];
    const Vec3 nrm = normal[k];
    const double ap = a[p], aq = a[q], cp = c[p], cq = c[q];
    const Vec3 tp = load3(xs + 6 * p + 3) * cp, tq = load3(xs + 6 * q + 3) * cq;
    // The relative displacement of q's contact point against p's (the step's vrel, integrated).
    const Vec3 delta = load3(xs + 6 * q) * aq - load3(xs + 6 * p) * ap + cross(nrm, tp * ri[k] + tq * rj[k]);
    const double dn = dot(delta, nrm);
    const Vec3 f = nrm * ((kn[k] - ks[k]) * dn) + delta * ks[k];
    const Vec3 fxn = cross(f, nrm);
    add3(ys + 6 * q, f * aq);
    add3(ys + 6 * p, f * -ap);
    Vec3 mp = fxn * ri[k], mq = fxn * rj[k];
    if (rolling) {  // the rolling spring on the relative rotation in the contact plane
      Vec3 wr = tq - tp;
      wr -= nrm * dot(wr, nrm);
      const Vec3 m = wr * k_roll[k];
      mq += m;
      mp -= m;
    }
    add3(ys + 6 * q + 3, mq * cq);
    add3(ys + 6 * p + 3, mp * cp);
  }
  for (const WallSpring& w : walls) {
    const double ak = a[w.grain];
    add3(ys + 6 * w.grain, w.normal * (w.k * ak * ak * dot(load3(xs + 6 * w.grain), w.normal)));
  }
  for (std::size_t k = 0; k < diagonal.size(); ++k)
    for (int m = 0; m < 3; ++m) ys[6 * k + m] += diagonal[k] * xs[6 * k + m];
}

double power_iteration(const ScaledStiffness& op, std::vector<double>& x, std::vector<double>& y, int iterations) {
  const std::size_t m = 6 * op.a.size();
  if (x.size() != m || !normalise(x)) {
    x.resize(m);
    for (std::size_t k = 0; k < m; ++k) x[k] = start_value(k);
    normalise(x);
  }
  double best = 0;
  for (int it = 0; it < iterations; ++it) {
    op.apply(x, y);
    double xy = 0;
    for (std::size_t k = 0; k < m; ++k) xy += x[k] * y[k];
    best = std::max(best, xy);  // every Rayleigh quotient is a lower bound on lambda_max
    if (!normalise(y)) break;   // no stiffness at all: keep x
    std::swap(x, y);
  }
  return best;
}

double stability_limit(double lambda_max, double local_damping, double viscous_damping) {
  if (!(lambda_max > 0)) return 1e300;
  const double z = std::max(viscous_damping, 0.0);
  return 2 / std::sqrt((1 + local_damping) * lambda_max) * (std::sqrt(1 + z * z) - z);
}

}  // namespace vgl::engine
