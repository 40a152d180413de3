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

// The power iteration's sums per fixed chunk of the vector (added in chunk order: the same bits on
// any thread count), eight lanes each within a chunk (eight chains of additions in flight).
constexpr std::int64_t kDotChunk = 384;  // 64 grains' values
struct Dots {
  double xy = 0, yy = 0;
};
Dots chunk_dots(const double* __restrict xs, const double* __restrict ys, std::int64_t begin, std::int64_t end) {
  double a[8] = {}, b[8] = {};
  std::int64_t k = begin;
  for (; k + 8 <= end; k += 8)
    for (std::int64_t l = 0; l < 8; ++l) {
      a[l] += xs[k + l] * ys[k + l];
      b[l] += ys[k + l] * ys[k + l];
    }
  for (std::int64_t l = 0; k < end; ++k, ++l) {
    a[l] += xs[k] * ys[k];
    b[l] += ys[k] * ys[k];
  }
  const auto tree = [](const double* v) { return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7])); };
  return {tree(a), tree(b)};
}

bool finite_positive(double v) { return v > 0 && std::isfinite(v); }

// x . y and y . y, and y scaled to unit length where y . y is finite and positive (else y is
// left as it was). The chunks are dealt to the threads as apply() deals the grains (static, in
// order), so each thread reads and scales what it wrote.
Dots dots_and_scale(const std::vector<double>& x, std::vector<double>& y, bool parallel, std::vector<Dots>& part) {
  const std::int64_t m = static_cast<std::int64_t>(y.size()), chunks = (m + kDotChunk - 1) / kDotChunk;
  part.resize(static_cast<std::size_t>(chunks));
  const double* xs = x.data();
  double* ys = y.data();
  Dots total;
#pragma omp parallel if (parallel)
  {
#pragma omp for schedule(static)
    for (std::int64_t c = 0; c < chunks; ++c)
      part[static_cast<std::size_t>(c)] = chunk_dots(xs, ys, kDotChunk * c, std::min(m, kDotChunk * (c + 1)));
    Dots d;  // every thread adds the chunks alike
    for (const Dots& e : part) {
      d.xy += e.xy;
      d.yy += e.yy;
    }
    if (finite_positive(d.yy)) {  // alike on every thread: all or none take the loop
      const double s = 1 / std::sqrt(d.yy);
#pragma omp for schedule(static)
      for (std::int64_t c = 0; c < chunks; ++c)
        for (std::int64_t k = kDotChunk * c; k < std::min(m, kDotChunk * (c + 1)); ++k) ys[k] *= s;
    }
#pragma omp single nowait
    total = d;
  }
  return total;
}

}  // namespace

void ScaledStiffness::build(const Grains& g, const ContactLaw& law, const PairList& pairs,
                            std::vector<WallSpring> wall_springs, const std::vector<double>& extra) {
  const std::int64_t n = static_cast<std::int64_t>(g.size()), np = static_cast<std::int64_t>(pairs.size());
  a.resize(static_cast<std::size_t>(n));
  c.resize(static_cast<std::size_t>(n));
  for (std::int64_t k = 0; k < n; ++k) {
    a[k] = g.fixed[k] ? 0.0 : std::sqrt(g.inv_mass[k]);
    c[k] = g.fixed[k] ? 0.0 : std::sqrt(g.inv_inertia[k]);
  }
  diagonal.assign(extra.empty() ? 0 : static_cast<std::size_t>(n), 0.0);
  for (std::size_t k = 0; k < diagonal.size(); ++k) diagonal[k] = a[k] * a[k] * extra[k];
  walls = std::move(wall_springs);
  const bool pp = law.stiffness == StiffnessMode::per_particle, rolling = law.rolling();
  this->pairs = &pairs;
  const std::uint32_t* i = pairs.i.data();
  const std::uint32_t* j = pairs.j.data();
  const std::size_t m = static_cast<std::size_t>(np);
  normal.resize(m);
  kn.resize(m);
  ks.resize(m);
  ri.resize(m);
  rj.resize(m);
  k_roll.resize(rolling ? m : 0);
#pragma omp parallel for schedule(static) if (parallel)
  for (std::int64_t k = 0; k < np; ++k) {
    const std::uint32_t p = i[k], q = j[k];
    const Vec3 d = g.position[q] - g.position[p];
    const double dist = norm(d);
    const double rp = g.radius[p], rq = g.radius[q];
    const PairStiffness st = pp ? series_stiffness(g.kn[p], g.kn[q], g.ks[p], g.ks[q]) : modulus_stiffness(law, rp, rq);
    const bool apart = !(dist > 0);  // coincident centres: no direction, the pair counts for nothing
    normal[k] = apart ? Vec3{} : d * (1 / dist);
    kn[k] = apart ? 0.0 : st.kn;
    ks[k] = apart ? 0.0 : st.ks;
    ri[k] = rp;
    rj[k] = rq;
    if (rolling) {
      const double r_eff = rp * rq / (rp + rq);
      k_roll[k] = ks[k] * r_eff * r_eff;
    }
  }
}

void ScaledStiffness::apply(const std::vector<double>& x, std::vector<double>& y) const {
  const std::int64_t n = static_cast<std::int64_t>(a.size()), np = static_cast<std::int64_t>(pairs->size());
  const std::uint32_t* i = pairs->i.data();
  const std::uint32_t* j = pairs->j.data();
  const std::uint32_t* row_start = pairs->row_start.data();
  const std::uint32_t* incident_start = pairs->incident_start.data();
  const std::uint32_t* incident = pairs->incident.data();
  y.resize(static_cast<std::size_t>(6 * n));
  force.resize(static_cast<std::size_t>(np));
  f_cross_n.resize(static_cast<std::size_t>(np));
  rolling_moment.resize(k_roll.empty() ? 0 : static_cast<std::size_t>(np));
  const double* __restrict xs = x.data();
  double* __restrict ys = y.data();
  const bool rolling = !k_roll.empty();
#pragma omp parallel if (parallel)
  {
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < np; ++k) {
      const std::uint32_t p = i[k], q = j[k];
      const Vec3 nrm = normal[k];
      const double ap = a[p], aq = a[q], cp = c[p], cq = c[q];
      const Vec3 tp = load3(xs + 6 * p + 3) * cp, tq = load3(xs + 6 * q + 3) * cq;
      // The relative displacement of q's contact point against p's (the step's vrel, integrated).
      const Vec3 delta = load3(xs + 6 * q) * aq - load3(xs + 6 * p) * ap + cross(nrm, tp * ri[k] + tq * rj[k]);
      const double dn = dot(delta, nrm);
      const Vec3 f = nrm * ((kn[k] - ks[k]) * dn) + delta * ks[k];
      force[k] = f;
      f_cross_n[k] = cross(f, nrm);
      if (rolling) {  // the rolling spring on the relative rotation in the contact plane
        Vec3 wr = tq - tp;
        wr -= nrm * dot(wr, nrm);
        rolling_moment[k] = wr * k_roll[k];
      }
    }
    // Grain g's terms in pair order: the pairs where it is j (all before its row), then its row.
#pragma omp for schedule(static)
    for (std::int64_t g = 0; g < n; ++g) {
      const double ag = a[g], cg = c[g];
      Vec3 f{}, m{};
      for (std::uint32_t s = incident_start[g]; s < incident_start[g + 1]; ++s) {
        const std::uint32_t k = incident[s];
        f += force[k] * ag;
        Vec3 mq = f_cross_n[k] * rj[k];
        if (rolling) mq += rolling_moment[k];
        m += mq * cg;
      }
      for (std::uint32_t k = row_start[g]; k < row_start[g + 1]; ++k) {
        f += force[k] * -ag;
        Vec3 mp = f_cross_n[k] * ri[k];
        if (rolling) mp -= rolling_moment[k];
        m += mp * cg;
      }
      double* yg = ys + 6 * g;
      yg[0] = f.x;
      yg[1] = f.y;
      yg[2] = f.z;
      yg[3] = m.x;
      yg[4] = m.y;
      yg[5] = m.z;
    }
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
  std::vector<Dots> part;
  if (x.size() != m || !finite_positive(dots_and_scale(x, x, op.parallel, part).yy)) {
    x.resize(m);
    for (std::size_t k = 0; k < m; ++k) x[k] = start_value(k);
    dots_and_scale(x, x, op.parallel, part);
  }
  double best = 0;
  for (int it = 0; it < iterations; ++it) {
    op.apply(x, y);
    const Dots d = dots_and_scale(x, y, op.parallel, part);
    best = std::max(best, d.xy);        // every Rayleigh quotient is a lower bound on lambda_max
    if (!finite_positive(d.yy)) break;  // no stiffness at all: keep x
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
