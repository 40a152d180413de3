#include "vgl/engine/scene.hpp"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>

#include "kernels.hpp"
#include "vgl/engine/neighbour_search.hpp"

namespace vgl::engine {

namespace {

// ---- Stage: pair forces (seed eqs 3-5, contact bond, rolling resistance, viscous damping) ----

using detail::PairKernelArgs;

// Two ways to turn pair forces into grain forces, with bitwise the same sums:
//  - scatter (one thread): each pair adds its force to its two grains as soon as it is known.
//    Pairs are sorted by (i, j), so grain a receives the pairs where it is j (k ascending) and
//    then its own row: exactly the order in which the gather below sums them.
//  - gather (several threads): the kernel stores per-pair results and a second pass sums them
//    per grain, race-free.
// Scatter saves the second pass and its memory traffic; both give the same run.

// Pairs [k_begin, k_end); returns the number of bonds broken.
template <bool kScatter, bool kPerParticle, bool kBonds, bool kRolling, bool kViscous>
std::uint64_t pair_forces_range(const PairKernelArgs& a, std::int64_t k_begin, std::int64_t k_end) {
  const ContactLaw& law = a.law;
  PairList& p = a.p;
  const double dt = a.dt;
  const double mu = law.friction;
  // A bond strength of 0 beside a positive other strength means that mode never breaks.
  const double bond_sn = law.bond_normal_strength_n > 0 ? law.bond_normal_strength_n : 1e300;
  const double bond_ss = law.bond_shear_strength_n > 0 ? law.bond_shear_strength_n : 1e300;
  const double modulus2 = 2.0 * law.contact_modulus_pa, ratio = law.stiffness_ratio;
  // Raw pointers: a store through a Vec3* could otherwise alias the vectors' own pointers, and
  // the compiler would reload them for every pair.
  const std::uint32_t* __restrict pi_ = p.i.data();
  const std::uint32_t* __restrict pj_ = p.j.data();
  const Vec3* __restrict pos = a.g.position.data();
  const Vec3* __restrict vel = a.g.velocity.data();
  const Vec3* __restrict spin = a.g.angular_velocity.data();
  const double* __restrict rad = a.g.radius.data();
  const double* __restrict mass = a.g.mass.data();
  const double* __restrict gkn = a.g.kn.data();
  const double* __restrict gks = a.g.ks.data();
  Vec3* __restrict shear = p.shear_force.data();
  Vec3* __restrict rolling = p.rolling_moment.data();
  std::uint8_t* __restrict bond = p.bonded.data();
  Vec3* __restrict force = p.force.data();
  Vec3* __restrict ncf = p.n_cross_fs.data();
  double* __restrict normal = p.normal_force.data();
  std::uint8_t* __restrict active = p.active.data();
  Vec3* __restrict gforce = a.g.force.data();
  Vec3* __restrict gmoment = a.g.moment.data();
  Vec3* __restrict gtorque = a.torque.data();
  std::uint64_t broken = 0;

#pragma omp parallel for schedule(static) reduction(+ : broken) if (!kScatter && a.parallel)
  for (std::int64_t k = k_begin; k < k_end; ++k) {
    const std::uint32_t i = pi_[k], j = pj_[k];
    const Vec3 d = pos[j] - pos[i];
    const double ri = rad[i], rj = rad[j];
    const double rsum = ri + rj;
    const double dist2 = norm2(d);
    bool bonded = false;
    if constexpr (kBonds) bonded = bond[k] != 0;
    if (!bonded && dist2 >= rsum * rsum) {
      // Apart: the pair carries nothing and forgets its history (already so if it was apart).
      if (active[k]) {
        force[k] = {};
        ncf[k] = {};
        normal[k] = 0;
        shear[k] = {};
        if constexpr (kRolling) rolling[k] = {};
        active[k] = 0;
      }
      continue;
    }
    const double dist = std::sqrt(dist2);
    // One division gives three reciprocals: 1 / dist (the normal), 1 / (r_i + r_j) (the
    // stiffness) and 1 / |F^s_old|^2 (the rotation below): the divider bounds this loop
    // (docs/design.md).
    Vec3 fs = shear[k];
    const double fs_old2 = norm2(fs);
    const double fs_w = fs_old2 > 1e-200 ? fs_old2 : 1.0;  // no reciprocal of a vanishing force
    const double dist_rsum = dist * rsum;
    const double q = 1.0 / (dist_rsum * fs_w);
    const double q_w = q * fs_w;
    const Vec3 n = d * (q_w * rsum);
    const double overlap = rsum - dist;
    double kn, ks;
    if constexpr (kPerParticle) {
      const PairStiffness st = series_stiffness(gkn[i], gkn[j], gks[i], gks[j]);
      kn = st.kn;
      ks = st.ks;
    } else {
      kn = modulus2 * ri * rj * (q_w * dist);  // modulus_stiffness, with 2 E_c hoisted
      ks = ratio * kn;
    }
    double fn = kn * overlap;  // > 0 compression; < 0 tension (bonded only)

    // Relative velocity of j's contact point against i's.
    const Vec3 vrel = vel[j] - vel[i] - cross(spin[i] * ri + spin[j] * rj, n);
    const double vn = dot(vrel, n);
    const Vec3 vt = vrel - n * vn;

    // Rotate the stored shear force into the current contact plane, keep its magnitude.
    if (fs_old2 > 0) {
      const double along = dot(fs, n);
      fs -= n * along;
      // The magnitude lost is a factor sqrt(1 - c), c = sin^2 of the plane's rotation: tiny
      // from one step to the next, where 1/sqrt(1 - c) is its series to rounding (the next
      // term, 35 c^4 / 128, is below 3e-17 for c < 1e-4). Saves a square root per contact.
      const double c = along * along * (q * dist_rsum);
      if (c < 1e-4) {
        fs *= 1.0 + c * (0.5 + c * (0.375 + c * 0.3125));
      } else {
        const double fs_new2 = norm2(fs);
        if (fs_new2 > 0) fs *= std::sqrt(fs_old2 / fs_new2);
      }
    }
    fs -= vt * (ks * dt);  // eq. 4

    const auto cap_slip = [&](double normal_n) {
      const double fmax = mu * std::max(normal_n, 0.0);
      const double f2 = norm2(fs);
      if (f2 > fmax * fmax) fs *= (f2 > 0 ? fmax / std::sqrt(f2) : 0.0);  // eq. 5
    };
    if constexpr (kBonds) {
      if (bonded) {
        if (-fn >= bond_sn) {  // tension reached the normal strength: both forces vanish
          bond[k] = 0;
          bonded = false;
          ++broken;
          fn = 0;
          fs = {};
        } else if (norm2(fs) >= bond_ss * bond_ss) {  // shear strength: forces kept if admissible
          bond[k] = 0;
          bonded = false;
          ++broken;
          if (fn <= 0) {
            fn = 0;
            fs = {};
          } else {
            cap_slip(fn);
          }
        }
      } else {
        cap_slip(fn);
      }
    } else {
      cap_slip(fn);
    }
    if (!bonded && fn < 0) fn = 0;  // an unbonded contact carries no tension

    double fn_total = fn;
    if constexpr (kViscous) {
      const double m_eff = mass[i] * mass[j] / (mass[i] + mass[j]);
      fn_total -= 2.0 * law.viscous_damping * std::sqrt(m_eff * kn) * vn;
    }
    const Vec3 f = n * fn_total + fs;
    const Vec3 nxfs = cross(n, fs);
    shear[k] = fs;
    normal[k] = fn;
    force[k] = f;  // kept in both modes: diagnostics read it
    active[k] = 1;
    if constexpr (kScatter) {
      gforce[j] += f;
      gforce[i] -= f;
      gtorque[j] += nxfs;
      gtorque[i] += nxfs;
    } else {
      ncf[k] = nxfs;
    }

    if constexpr (kRolling) {
      const double r_eff = ri * rj / rsum;
      Vec3 wr = spin[j] - spin[i];
      wr -= n * dot(wr, n);  // rolling, not twisting
      Vec3 mr = rolling[k];
      mr -= n * dot(mr, n);
      mr -= wr * (ks * r_eff * r_eff * dt);
      const double mmax = law.rolling_friction * std::max(fn, 0.0) * r_eff;
      const double m2 = norm2(mr);
      if (m2 > mmax * mmax) mr *= (m2 > 0 ? mmax / std::sqrt(m2) : 0.0);
      rolling[k] = mr;
      if constexpr (kScatter) {
        gmoment[j] += mr;
        gmoment[i] -= mr;
      }
    }
  }

  return broken;
}

// Scatter only: every grain's force starts from its weight, its torque sum from zero.
template <bool kRolling>
void start_scatter(const PairKernelArgs& a) {
  const std::size_t n = a.g.size();
  for (std::size_t k = 0; k < n; ++k) {
    a.g.force[k] = a.gravity * a.g.mass[k];
    a.torque[k] = {};
    if constexpr (kRolling) a.g.moment[k] = {};
  }
}

// Scatter only: the moment on grain g is -r_g times its sum of n x F^s (plus rolling moments).
template <bool kRolling>
void finish_scatter(const PairKernelArgs& a) {
  const std::size_t n = a.g.size();
  for (std::size_t k = 0; k < n; ++k) {
    if constexpr (kRolling)
      a.g.moment[k] = a.g.moment[k] - a.torque[k] * a.g.radius[k];
    else
      a.g.moment[k] = Vec3{} - a.torque[k] * a.g.radius[k];
  }
}

// Returns the number of bonds broken in this step.
template <bool kScatter, bool kPerParticle, bool kBonds, bool kRolling, bool kViscous>
std::uint64_t pair_forces(PairKernelArgs a) {
  if constexpr (kScatter) start_scatter<kRolling>(a);
  const std::uint64_t broken = pair_forces_range<kScatter, kPerParticle, kBonds, kRolling, kViscous>(
      a, 0, static_cast<std::int64_t>(a.p.size()));
  if constexpr (kScatter) finish_scatter<kRolling>(a);
  return broken;
}

// The common case (linear contact, slip, with or without bonds; no rolling or viscous term) on
// a CPU with AVX-512 or AVX2: blocks of eight pairs, then the last few pairs by the scalar
// kernel. The same bits as pair_forces<kScatter, false, kBonds, false, false>.
template <bool kScatter, bool kBonds>
std::uint64_t linear_pair_forces_vector(PairKernelArgs a) {
  if constexpr (kScatter) start_scatter<false>(a);
  const std::int64_t np = static_cast<std::int64_t>(a.p.size()), blocks = np / 8;
  std::uint64_t broken = 0;
  if (!kScatter && a.parallel) {
#pragma omp parallel reduction(+ : broken)
    {
      const std::int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
      broken += detail::linear_pair_blocks(a, blocks * t / nt, blocks * (t + 1) / nt, false, kBonds);
    }
  } else {
    broken += detail::linear_pair_blocks(a, 0, blocks, kScatter, kBonds);
  }
  PairKernelArgs tail = a;
  tail.parallel = false;
  broken += pair_forces_range<kScatter, false, kBonds, false, false>(tail, 8 * blocks, np);
  if constexpr (kScatter) finish_scatter<false>(a);
  return broken;
}

using PairKernel = std::uint64_t (*)(PairKernelArgs);

template <bool S, bool A, bool B, bool C>
PairKernel pick_viscous(bool viscous) {
  return viscous ? &pair_forces<S, A, B, C, true> : &pair_forces<S, A, B, C, false>;
}
template <bool S, bool A, bool B>
PairKernel pick_rolling(bool rolling, bool viscous) {
  return rolling ? pick_viscous<S, A, B, true>(viscous) : pick_viscous<S, A, B, false>(viscous);
}
template <bool S, bool A>
PairKernel pick_bonds(bool bonds, bool rolling, bool viscous) {
  return bonds ? pick_rolling<S, A, true>(rolling, viscous) : pick_rolling<S, A, false>(rolling, viscous);
}
template <bool S>
PairKernel pick_stiffness(bool per_particle, bool bonds, bool rolling, bool viscous) {
  return per_particle ? pick_bonds<S, true>(bonds, rolling, viscous) : pick_bonds<S, false>(bonds, rolling, viscous);
}
PairKernel pick_pair_kernel(bool scatter, bool per_particle, bool bonds, bool rolling, bool viscous, bool vector) {
  const StiffnessMode mode = per_particle ? StiffnessMode::per_particle : StiffnessMode::contact_modulus;
  if (vector && vector_kernel_covers(mode, rolling, viscous) && vector_kernel_available()) {
    if (bonds) return scatter ? &linear_pair_forces_vector<true, true> : &linear_pair_forces_vector<false, true>;
    return scatter ? &linear_pair_forces_vector<true, false> : &linear_pair_forces_vector<false, false>;
  }
  return scatter ? pick_stiffness<true>(per_particle, bonds, rolling, viscous)
                 : pick_stiffness<false>(per_particle, bonds, rolling, viscous);
}

// ---- Stage: gather pair results per grain (race-free, same sums for any thread count) ----

// Per grain, the pairs where it is j (indirect, k ascending) and then its own row (where it is
// i, contiguous): the order of the sums is fixed by the pair list alone.
template <bool kRolling>
void gather_grain_forces(Grains& g, const PairList& p, const Vec3& gravity, std::int64_t begin, std::int64_t end) {
  for (std::int64_t a = begin; a < end; ++a) {
    Vec3 f = gravity * g.mass[a], t{}, mr{};
    for (std::uint32_t s = p.incident_start[a]; s < p.incident_start[a + 1]; ++s) {
      const std::uint32_t k = p.incident[s];
      f += p.force[k];
      if constexpr (kRolling) mr += p.rolling_moment[k];
      t += p.n_cross_fs[k];
    }
    for (std::uint32_t k = p.row_start[a]; k < p.row_start[a + 1]; ++k) {
      f -= p.force[k];
      if constexpr (kRolling) mr -= p.rolling_moment[k];
      t += p.n_cross_fs[k];
    }
    g.force[a] = f;
    g.moment[a] = mr - t * g.radius[a];
  }
}

// ---- Stage: wall contacts (normal only: walls are frictionless) ----

double wall_stiffness(const Grains& g, const ContactLaw& law, std::uint32_t k) {
  if (law.stiffness == StiffnessMode::per_particle) {
    const double kw = law.wall_kn_n_per_m > 0 ? law.wall_kn_n_per_m : g.kn[k];
    return g.kn[k] * kw / (g.kn[k] + kw);
  }
  return 2.0 * law.contact_modulus_pa * g.radius[k];  // a wall is a sphere of infinite radius
}

// Wall w's candidates among grains [begin, end) (the candidates are in grain order): each
// adds its contact force to its grain and keeps it in `hits` for the wall's sums.
void wall_forces_range(Grains& g, const std::vector<Wall>& walls,
                       const std::vector<std::vector<std::uint32_t>>& candidates, std::vector<std::vector<WallHit>>& hits,
                       const ContactLaw& law, std::int64_t begin, std::int64_t end) {
  for (std::size_t w = 0; w < walls.size(); ++w) {
    const Wall& wall = walls[w];
    const std::vector<std::uint32_t>& cand = candidates[w];
    auto at = std::lower_bound(cand.begin(), cand.end(), static_cast<std::uint32_t>(begin));
    for (; at != cand.end() && *at < end; ++at) {
      const std::uint32_t k = *at;
      WallHit& hit = hits[w][static_cast<std::size_t>(at - cand.begin())];
      const double overlap = g.radius[k] - wall.distance(g.position[k]);
      if (overlap <= 0) {
        hit.fn = 0;
        continue;
      }
      hit.kw = wall_stiffness(g, law, k);
      hit.fn = hit.kw * overlap;
      hit.f = wall.inward_normal(g.position[k]) * hit.fn;
      g.force[k] += hit.f;
    }
  }
}

// Each wall's sums over its contacts, in candidate order, and the work it did in this step.
void sum_wall_forces(std::vector<Wall>& walls, const std::vector<std::vector<WallHit>>& hits, double dt) {
  for (std::size_t w = 0; w < walls.size(); ++w) {
    Wall& wall = walls[w];
    // Summed in locals, stored once: summed in the wall's own fields, every addition went through
    // memory (the compiler cannot tell the wall from the hits), a chain of store-to-load waits.
    Vec3 force{};
    double normal_force = 0, stiffness_sum = 0;
    int contacts = 0;
    for (const WallHit& hit : hits[w]) {
      if (hit.fn <= 0) continue;
      force -= hit.f;
      normal_force += hit.fn;
      stiffness_sum += hit.kw;
      ++contacts;
    }
    wall.force = force;
    wall.normal_force = normal_force;
    wall.stiffness_sum = stiffness_sum;
    wall.contacts = contacts;
    // Power of the wall on the grains: the face moves along +normal (plane) or outward (cylinder).
    const double power = (wall.kind == WallKind::plane ? 1.0 : -1.0) * wall.normal_force * wall.velocity;
    wall.work_on_grains += power * dt;
  }
}

// ---- Stage: local damping and central-difference integration ----

// sign(v) without a branch: the signs of the velocities are random, a branch mispredicts half the time.
inline double sign_of(double v) { return static_cast<double>(static_cast<int>(v > 0) - static_cast<int>(v < 0)); }
inline double damp(double f, double v, double alpha) { return f - alpha * std::abs(f) * sign_of(v); }

// Grains [begin, end); the sums are added to `sums` in grain order.
void integrate_range(Grains& g, const Vec3* position_at_build, double alpha, double dt, const Vec3& gravity,
                     std::int64_t begin, std::int64_t end, detail::IntegrateSums& sums) {
  for (std::int64_t a = begin; a < end; ++a) {
    if (g.fixed[a]) {
      g.velocity[a] = {};
      g.angular_velocity[a] = {};
      continue;
    }
    Vec3& v = g.velocity[a];
    Vec3& w = g.angular_velocity[a];
    const Vec3& f = g.force[a];
    const Vec3& m = g.moment[a];
    const Vec3 fd{damp(f.x, v.x, alpha), damp(f.y, v.y, alpha), damp(f.z, v.z, alpha)};
    const Vec3 md{damp(m.x, w.x, alpha), damp(m.y, w.y, alpha), damp(m.z, w.z, alpha)};
    v += fd * (g.inv_mass[a] * dt);
    w += md * (g.inv_inertia[a] * dt);
    g.position[a] += v * dt;
    sums.gravity_power += g.mass[a] * dot(gravity, v);
    sums.max_displacement2 = std::max(sums.max_displacement2, norm2(g.position[a] - position_at_build[a]));
    sums.non_finite += is_finite(g.position[a]) && is_finite(w) ? 0 : 1;
  }
}

// ---- Stage: per grain, its forces completed and its motion integrated ----

// What the grain stage reads besides the grains.
struct GrainStageArgs {
  const PairList& pairs;
  const std::vector<Wall>& walls;
  const std::vector<std::vector<std::uint32_t>>& wall_candidates;
  std::vector<std::vector<WallHit>>& wall_hits;
  const std::vector<Vec3>& held_forces;  // empty: none
  const ContactLaw& law;
  const Vec3* position_at_build;
  Vec3 gravity;
  double alpha, dt;
  bool gather, rolling, simd;
};

// What each thread's share of the grain stage sums.
struct GrainSums {
  detail::IntegrateSums integrate;
  double held_power = 0;  // sum of F_held . v, W
};

// Grains [begin, end), a chunk at a time: the pair forces gathered (unless the pair stage
// scattered them), the walls' forces added in wall order, then the held forces, then local
// damping and the central-difference update. A grain's force is summed in the order of the
// separate stages this replaces (the same bits), and reads only its own grain and its pairs'
// results, so the chunks may run in any order; one pass keeps each chunk in cache.
// `begin` is a multiple of 8 where `simd`, so are the chunks but the last one's end.
void grain_stage_range(Grains& g, const GrainStageArgs& a, std::int64_t begin, std::int64_t end, GrainSums& out) {
  constexpr std::int64_t kChunk = 512;
  // Summed on this thread's stack, stored once: the threads' sums sit side by side in one cache
  // line, and updating them in place per grain made the two cores fight over it.
  GrainSums sums = out;
  for (std::int64_t c0 = begin; c0 < end; c0 += kChunk) {
    const std::int64_t c1 = std::min(end, c0 + kChunk);
    if (a.gather) {
      if (a.rolling)
        gather_grain_forces<true>(g, a.pairs, a.gravity, c0, c1);
      else
        gather_grain_forces<false>(g, a.pairs, a.gravity, c0, c1);
    }
    wall_forces_range(g, a.walls, a.wall_candidates, a.wall_hits, a.law, c0, c1);
    if (!a.held_forces.empty())
      for (std::int64_t k = c0; k < c1; ++k) {
        g.force[k] += a.held_forces[k];
        sums.held_power += dot(a.held_forces[k], g.velocity[k]);
      }
    std::int64_t rest = c0;
    if (a.simd) {
      detail::integrate_blocks(g, a.position_at_build, a.alpha, a.dt, a.gravity, c0 / 8, c1 / 8, sums.integrate);
      rest = 8 * (c1 / 8);
    }
    integrate_range(g, a.position_at_build, a.alpha, a.dt, a.gravity, rest, c1, sums.integrate);
  }
  out = sums;
}

GrainSums sum_in_thread_order(const std::vector<GrainSums>& part) {
  GrainSums total;
  for (const auto& s : part) {
    total.integrate.max_displacement2 = std::max(total.integrate.max_displacement2, s.integrate.max_displacement2);
    total.integrate.gravity_power += s.integrate.gravity_power;
    total.integrate.non_finite += s.integrate.non_finite;
    total.held_power += s.held_power;
  }
  return total;
}

// Thread t's share of the grain pass among nt (whole blocks of eight where `simd`), timed for
// the shares.
void grain_share(Grains& g, const GrainStageArgs& a, ThreadShares& shares, std::size_t t, std::size_t nt,
                 GrainSums& out) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::int64_t n = static_cast<std::int64_t>(g.size()), unit = a.simd ? 8 : 1;
  const std::int64_t begin = shares.begin(t, nt, n, unit), end = shares.begin(t + 1, nt, n, unit);
  grain_stage_range(g, a, begin, end, out);
  shares.record(t, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), end - begin);
}

// Several threads each take their share (grain_share); their sums add in thread order.
GrainSums grain_stage(Grains& g, const GrainStageArgs& a, bool parallel, ThreadShares& grain_shares) {
  const std::int64_t n = static_cast<std::int64_t>(g.size());
  GrainSums total;
  if (!parallel) {
    grain_stage_range(g, a, 0, n, total);
    return total;
  }
  std::vector<GrainSums> part(static_cast<std::size_t>(omp_get_max_threads()));
  std::size_t threads = part.size();
  grain_shares.prepare(part.size());
#pragma omp parallel num_threads(static_cast <int>(part.size()))
  {
    const auto t = static_cast<std::size_t>(omp_get_thread_num()), nt = static_cast<std::size_t>(omp_get_num_threads());
    if (t == 0) threads = nt;
    grain_share(g, a, grain_shares, t, nt, part[t]);
  }
  grain_shares.rebalance(threads);
  part.resize(threads);
  return sum_in_thread_order(part);
}

// The common case on several threads in one parallel region (one fork and join less per step):
// each thread's share of the vector pair kernel's blocks (the last thread also the last few
// pairs), a barrier, then its share of the grain pass. The same work and bits as
// linear_pair_forces_vector<false, bonds> followed by grain_stage. Each thread times its part of both
// passes, by which the shares follow the threads' speeds.
// `pairs_done` is when the barrier released (the pair stage's end, for the stage clock).
// `broken` gains the bonds broken (with `bonds`).
GrainSums linear_pairs_then_grains(const PairKernelArgs& pa, bool bonds, Grains& g, const GrainStageArgs& a,
                                   ThreadShares& pair_shares, ThreadShares& grain_shares,
                                   std::chrono::steady_clock::time_point& pairs_done, std::uint64_t& broken) {
  using Clock = std::chrono::steady_clock;
  const std::int64_t np = static_cast<std::int64_t>(pa.p.size()), blocks = np / 8;
  PairKernelArgs tail = pa;
  tail.parallel = false;
  std::vector<GrainSums> part(static_cast<std::size_t>(omp_get_max_threads()));
  std::size_t threads = part.size();
  pair_shares.prepare(part.size());
  grain_shares.prepare(part.size());
  std::uint64_t broken_here = 0;
#pragma omp parallel num_threads(static_cast <int>(part.size())) reduction(+ : broken_here)
  {
    const auto t = static_cast<std::size_t>(omp_get_thread_num()), nt = static_cast<std::size_t>(omp_get_num_threads());
    if (t == 0) threads = nt;
    const Clock::time_point t0 = Clock::now();
    const std::int64_t b0 = pair_shares.begin(t, nt, blocks, 1), b1 = pair_shares.begin(t + 1, nt, blocks, 1);
    broken_here += detail::linear_pair_blocks(pa, b0, b1, false, bonds);
    if (t == nt - 1)
      broken_here += bonds ? pair_forces_range<false, false, true, false, false>(tail, 8 * blocks, np)
                           : pair_forces_range<false, false, false, false, false>(tail, 8 * blocks, np);
    const Clock::time_point t1 = Clock::now();
    pair_shares.record(t, std::chrono::duration<double>(t1 - t0).count(), b1 - b0);
#pragma omp barrier
    if (t == 0) pairs_done = Clock::now();
    grain_share(g, a, grain_shares, t, nt, part[t]);
  }
  broken += broken_here;
  pair_shares.rebalance(threads);
  grain_shares.rebalance(threads);
  part.resize(threads);
  return sum_in_thread_order(part);
}

std::string describe(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

}  // namespace

// ---- The step ----

namespace {
std::atomic<VectorIsa> isa_limit{VectorIsa::avx512};
}

VectorIsa vector_isa() {
  static const VectorIsa cpu = detail::cpu_has_avx512() ? VectorIsa::avx512
                               : detail::cpu_has_avx2() ? VectorIsa::avx2
                                                        : VectorIsa::scalar;
  return std::min(cpu, isa_limit.load(std::memory_order_relaxed));
}
const char* name_of(VectorIsa isa) {
  return isa == VectorIsa::avx512 ? "avx512" : isa == VectorIsa::avx2 ? "avx2" : "scalar";
}
void limit_vector_isa(VectorIsa widest) { isa_limit.store(widest, std::memory_order_relaxed); }
bool vector_kernel_available() { return vector_isa() != VectorIsa::scalar; }

std::uint64_t detail::linear_pair_blocks(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                         bool scatter, bool bonds) {
  return vector_isa() == VectorIsa::avx512 ? linear_pair_blocks_avx512(a, block_begin, block_end, scatter, bonds)
                                           : linear_pair_blocks_avx2(a, block_begin, block_end, scatter, bonds);
}
void detail::integrate_blocks(Grains& g, const Vec3* position_at_build, double alpha, double dt, const Vec3& gravity,
                              std::int64_t block_begin, std::int64_t block_end, IntegrateSums& sums) {
  if (vector_isa() == VectorIsa::avx512)
    integrate_blocks_avx512(g, position_at_build, alpha, dt, gravity, block_begin, block_end, sums);
  else
    integrate_blocks_avx2(g, position_at_build, alpha, dt, gravity, block_begin, block_end, sums);
}

void Scene::initialise() {
  if (law.stiffness == StiffnessMode::per_particle &&
      (grains.kn.size() != grains.size() || grains.ks.size() != grains.size()))
    throw std::invalid_argument("per-particle stiffness needs kn and ks for every grain");
  if (settings.skin > 0) {
    skin_ = settings.skin;
  } else {
    double rsum = 0;
    for (double r : grains.radius) rsum += r;
    skin_ = grains.size() ? settings.skin_fraction * rsum / static_cast<double>(grains.size()) : 0;
  }
  force_rebuild_ = true;
  energy_reference_ = -1;
  kinetic_at_last_check_ = -1;
  rebuild_neighbours();
}

bool Scene::runs_parallel() const {
  return grains.size() >= settings.parallel_min_grains && omp_get_max_threads() > 1;
}

bool Scene::needs_rebuild() const {
  if (force_rebuild_) return true;
  double wall_moved = 0;
  for (std::size_t w = 0; w < walls.size(); ++w)
    wall_moved = std::max(wall_moved, walls[w].displacement_since(wall_ref_at_build_[w]));
  return 2 * (max_displacement_ + radius_growth_) > skin_ || max_displacement_ + radius_growth_ + wall_moved > skin_;
}

void Scene::rebuild_neighbours() {
  // The wall candidates, and the escape check on the same distances (one pass per wall).
  wall_ref_at_build_.resize(walls.size());
  wall_candidates_.resize(walls.size());
  for (std::size_t w = 0; w < walls.size(); ++w) {
    wall_ref_at_build_[w] = walls[w].reference();
    wall_candidates_[w].clear();
    for (std::size_t k = 0; k < grains.size(); ++k) {
      const double d = walls[w].distance(grains.position[k]);
      if (d < -grains.radius[k]) throw_escape(w, k);
      if (d < grains.radius[k] + skin_) wall_candidates_[w].push_back(static_cast<std::uint32_t>(k));
    }
  }
  build_pair_list(grains, skin_, {law.rolling(), pairs.bonded.size() == pairs.size() && !pairs.bonded.empty()}, pairs,
                  spare_pairs_, neighbour_scratch_);
  std::swap(pairs, spare_pairs_);  // the old list's buffers take the next build
  position_at_build_ = grains.position;
  radius_growth_ = 0;
  max_displacement_ = 0;
  force_rebuild_ = false;
  ++stats.neighbour_builds;
  update_time_step();
}

void Scene::set_time_step(TimeStepBound bound, double safety) {
  if (settings.time_step_bound == bound && settings.time_step_safety == safety) return;
  settings.time_step_bound = bound;
  settings.time_step_safety = safety;
  rebuild_neighbours();
}

void Scene::update_time_step() {
  // Conservative: every candidate pair and wall within the skin counts as a contact.
  const std::size_t n = grains.size();
  std::vector<double>& kt = stiffness_sum_;
  std::vector<double>& kr = rotational_stiffness_sum_;
  kt.assign(n, 0);
  kr.assign(n, 0);
  const bool pp = law.stiffness == StiffnessMode::per_particle;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const std::uint32_t i = pairs.i[k], j = pairs.j[k];
    const PairStiffness st = pp ? series_stiffness(grains.kn[i], grains.kn[j], grains.ks[i], grains.ks[j])
                                : modulus_stiffness(law, grains.radius[i], grains.radius[j]);
    kt[i] += st.kn + st.ks;
    kt[j] += st.kn + st.ks;
    kr[i] += st.ks;
    kr[j] += st.ks;
  }
  for (const auto& cands : wall_candidates_)
    for (std::uint32_t k : cands) kt[k] += wall_stiffness(grains, law, k);
  double dt_min = 1e300;
  for (std::size_t a = 0; a < n; ++a) {
    const double r = grains.radius[a];
    const double k_extra = extra_stiffness_per_grain + extra_stiffness_per_volume * (4.0 / 3.0) * std::numbers::pi * r * r * r;
    const double m = grains.mass[a];
    if (kt[a] + k_extra > 0) dt_min = std::min(dt_min, std::sqrt(m / (kt[a] + k_extra)));
    if (kr[a] > 0) {
      const double inertia = 1.0 / grains.inv_inertia[a];
      dt_min = std::min(dt_min, std::sqrt(inertia / (kr[a] * grains.radius[a] * grains.radius[a])));
    }
  }
  if (dt_min == 1e300) {
    // No contact anywhere: bound the step by a free grain meeting one neighbour.
    for (std::size_t a = 0; a < n; ++a) {
      const double kn = pp ? grains.kn[a] : 2.0 * law.contact_modulus_pa * grains.radius[a];
      dt_min = std::min(dt_min, std::sqrt(grains.mass[a] / (2.0 * kn)));
    }
  }
  dt_grain_ = dt_min;
  dt_critical_ = settings.time_step_bound == TimeStepBound::eigenvalue ? estimate_stability_limit() : dt_min;
  dt = settings.time_step_safety * dt_critical_;
  if (settings.max_time_step > 0) dt = std::min(dt, settings.max_time_step);
}

namespace {
// The eigenvalue bound never exceeds this many times the proven one: a backstop should the
// estimate go wrong (the real limit measured 1.7-2.0 x on dense packings, docs/benchmarks.md).
constexpr double kEigenCapOverGrain = 2.0;
// Fresh start values mixed into the warm-started vector at each build (as a fraction of its
// norm): a new contact's mode starts from this much, not from rounding.
constexpr double kFreshMix = 0.05;
// What a growing fastest mode does to the eigenvalue bound's step, and how often before it stops.
constexpr double kStepCut = 0.6;
constexpr std::uint64_t kMaxStepCuts = 3;
}  // namespace

// The eigenvalue bound: power iterations over every candidate pair and wall (and the fluid's
// stiffness), warm-started from the last build's vector; times eigen_scale_ after cuts.
double Scene::estimate_stability_limit() {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t n = grains.size();
  std::vector<WallSpring> springs;
  for (std::size_t w = 0; w < walls.size(); ++w)
    for (std::uint32_t k : wall_candidates_[w])
      springs.push_back({k, walls[w].inward_normal(grains.position[k]), wall_stiffness(grains, law, k)});
  extra_k_.clear();
  if (extra_stiffness_per_grain > 0 || extra_stiffness_per_volume > 0) {
    extra_k_.resize(n);
    for (std::size_t a = 0; a < n; ++a) {
      const double r = grains.radius[a];
      extra_k_[a] = extra_stiffness_per_grain + extra_stiffness_per_volume * (4.0 / 3.0) * std::numbers::pi * r * r * r;
    }
  }
  stiffness_operator_.parallel = runs_parallel();
  stiffness_operator_.build(grains, law, pairs, std::move(springs), extra_k_);
  const bool warm = eigen_vector_.size() == 6 * n;
  if (warm) {
    const double mix = kFreshMix / std::sqrt(static_cast<double>(6 * n));
    for (std::size_t k = 0; k < eigen_vector_.size(); ++k) {
      // A different start each build: the index runs on with the build count.
      const std::uint64_t h = (stats.neighbour_builds * 0x9e3779b97f4a7c15ULL) ^ (k * 0xbf58476d1ce4e5b9ULL);
      eigen_vector_[k] += mix * (static_cast<double>(h >> 11) * 0x1.0p-52 - 1.0);
    }
  }
  const int iterations = warm ? settings.eigen_iterations_per_build : settings.eigen_iterations_first;
  lambda_estimate_ = power_iteration(stiffness_operator_, eigen_vector_, eigen_scratch_, iterations);
  stats.eigen_iterations += static_cast<std::uint64_t>(iterations);
  const double limit = stability_limit(lambda_estimate_, settings.local_damping, law.viscous_damping);
  stats.eigen_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return std::min(eigen_scale_ * limit, kEigenCapOverGrain * dt_grain_);
}

namespace {
using StageClock = std::chrono::steady_clock;
double seconds_between(StageClock::time_point a, StageClock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}
}  // namespace

void Scene::step() {
  const bool parallel = runs_parallel();
  const StageClock::time_point t_start = StageClock::now();
  if (needs_rebuild()) rebuild_neighbours();
  const StageClock::time_point t_pairs = StageClock::now();
  stats.seconds.neighbours += seconds_between(t_start, t_pairs);
  // One thread scatters pair forces straight into the grains; several gather them afterwards.
  const bool scatter = !parallel;
  const PairKernel kernel =
      pick_pair_kernel(scatter, law.stiffness == StiffnessMode::per_particle, !pairs.bonded.empty(), law.rolling(),
                       law.viscous(), settings.vector_kernel && grains.size() <= detail::kMaxVectorGrains);
  if (scatter) torque_sum_.resize(grains.size());
  vector_pair_kernel_used_ = kernel == &linear_pair_forces_vector<true, false> ||
                             kernel == &linear_pair_forces_vector<false, false> ||
                             kernel == &linear_pair_forces_vector<true, true> ||
                             kernel == &linear_pair_forces_vector<false, true>;
  const PairKernelArgs pair_args{grains, law, pairs, torque_sum_, settings.gravity, dt, parallel};
  wall_hits_.resize(walls.size());
  for (std::size_t w = 0; w < walls.size(); ++w) wall_hits_[w].resize(wall_candidates_[w].size());
  if (!held_forces.empty() && held_forces.size() != grains.size())
    throw std::invalid_argument("Scene::held_forces has " + std::to_string(held_forces.size()) + " forces for " +
                                std::to_string(grains.size()) + " grains");
  const GrainStageArgs args{pairs,
                            walls,
                            wall_candidates_,
                            wall_hits_,
                            held_forces,
                            law,
                            position_at_build_.data(),
                            settings.gravity,
                            settings.local_damping,
                            dt,
                            !scatter,
                            law.rolling(),
                            settings.vector_kernel && vector_kernel_available()};
  GrainSums r;
  StageClock::time_point t_grains;
  const bool gathered_bonds = kernel == &linear_pair_forces_vector<false, true>;
  if (kernel == &linear_pair_forces_vector<false, false> || gathered_bonds) {
    r = linear_pairs_then_grains(pair_args, gathered_bonds, grains, args, pair_shares_, grain_shares_, t_grains,
                                 bonds_broken_);  // one region
  } else {
    bonds_broken_ += kernel(pair_args);
    t_grains = StageClock::now();
    r = grain_stage(grains, args, parallel, grain_shares_);
  }
  const StageClock::time_point t_walls = StageClock::now();
  stats.seconds.pairs += seconds_between(t_pairs, t_grains);
  stats.seconds.grains += seconds_between(t_grains, t_walls);
  sum_wall_forces(walls, wall_hits_, dt);
  if (r.integrate.non_finite > 0)
    throw SimulationFailure("a grain's position or spin became NaN or infinite at t=" + describe(time) +
                            " s: the time step (" + describe(dt) + " s, safety " + describe(settings.time_step_safety) +
                            ") is too large for the contact stiffness, or grains started with very large overlaps");
  for (auto& w : walls) w.advance(dt);
  double wall_work = 0;
  for (const auto& w : walls) wall_work += w.work_on_grains;
  external_work_ += (r.integrate.gravity_power + r.held_power) * dt;
  external_work_walls_ = wall_work;
  max_displacement_ = std::sqrt(r.integrate.max_displacement2);
  time += dt;
  ++stats.steps;
  stats.particle_steps += grains.size();
  if (settings.energy_check_interval > 0) {
    const auto interval = static_cast<std::uint64_t>(settings.energy_check_interval);
    if (stats.steps % interval == 0) {
      check_fastest_mode();
      check_energy();
    } else if ((stats.steps + 1) % interval == 0) {
      velocity_before_check_ = grains.velocity;
      spin_before_check_ = grains.angular_velocity;
    }
  }
  stats.seconds.walls += seconds_between(t_walls, StageClock::now());
}

// ---- Guards ----

void Scene::throw_escape(std::size_t w, std::size_t k) const {
  throw SimulationFailure("grain " + std::to_string(k) + " escaped through wall " + std::to_string(w) + " at t=" +
                          describe(time) +
                          " s: a wall moved faster than the grains could follow, or the time step (" + describe(dt) +
                          " s) is too large for the stiffness so overlaps grew too deep");
}

void Scene::check_energy() {
  const double e = kinetic_energy() + elastic_energy();
  const double w = external_work_ + external_work_walls_;
  if (energy_reference_ < 0) {
    energy_reference_ = e;
    work_at_reference_ = w;
    return;
  }
  const double supplied = energy_reference_ + std::abs(w - work_at_reference_);
  double mass = 0;
  for (double m : grains.mass) mass += m;
  const double floor_j = 1e-6 * mass * 1.0 + 1e-12;  // 1 micro-joule per kg: numerical noise
  if (!std::isfinite(e) || e > 2.0 * supplied + floor_j)
    throw SimulationFailure("runaway energy at t=" + describe(time) + " s: kinetic + elastic energy " + describe(e) +
                            " J exceeds twice the energy supplied (" + describe(supplied) +
                            " J) with no work to explain it: the time step (" + describe(dt) + " s, safety " +
                            describe(settings.time_step_safety) + ") is too large for the stiffness");
}

void Scene::reset_energy_reference() {
  energy_reference_ = -1;
  kinetic_at_last_check_ = -1;
}

// A step beyond the stability limit grows the fastest mode, whose velocities flip sign at every
// step, long before the energy guard sees it (docs/benchmarks.md). Caught here: the velocities
// of two successive steps mostly opposed (correlation below -1/2) while the kinetic energy grew
// since the last check, or at two checks in a row while it did not fall below half: a mode that
// grew and saturated between two checks (the grains it shakes part and touch again) no longer
// grows, but at a stable step the fastest mode decays within a check's interval. The
// eigenvalue bound then cuts its step; otherwise the run stops.
void Scene::check_fastest_mode() {
  const std::size_t n = grains.size();
  if (velocity_before_check_.size() != n || spin_before_check_.size() != n) return;
  double cross_sum = 0, before = 0, now = 0, mass = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double m = grains.mass[k], inertia = 1.0 / grains.inv_inertia[k];
    const Vec3 &v0 = velocity_before_check_[k], &v1 = grains.velocity[k];
    const Vec3 &w0 = spin_before_check_[k], &w1 = grains.angular_velocity[k];
    cross_sum += m * dot(v0, v1) + inertia * dot(w0, w1);
    before += m * norm2(v0) + inertia * norm2(w0);
    now += m * norm2(v1) + inertia * norm2(w1);
    mass += m;
  }
  const double kinetic = 0.5 * now, last = kinetic_at_last_check_;
  kinetic_at_last_check_ = kinetic;
  const double floor_j = 1e-6 * mass + 1e-12;  // as the energy guard's: numerical noise
  const bool flipping = before > 0 && now > 0 && cross_sum < -0.5 * std::sqrt(before * now);
  const bool flipped_before = flipped_at_last_check_;
  flipped_at_last_check_ = flipping;
  const bool growing = last >= 0 && kinetic > 1.2 * last;
  const bool held = flipped_before && last >= 0 && kinetic > 0.5 * last;
  if (!(flipping && (growing || held) && kinetic > floor_j)) return;
  if (settings.time_step_bound == TimeStepBound::eigenvalue && stats.step_cuts < kMaxStepCuts) {
    ++stats.step_cuts;
    eigen_scale_ *= kStepCut;
    dt_critical_ = std::min(dt_critical_ * kStepCut, kEigenCapOverGrain * dt_grain_);
    dt = settings.time_step_safety * dt_critical_;
    if (settings.max_time_step > 0) dt = std::min(dt, settings.max_time_step);
    kinetic_at_last_check_ = -1;
    return;
  }
  throw SimulationFailure("the fastest mode grows at t=" + describe(time) + " s: the velocities flip sign at every step " +
                          (growing ? "and the kinetic energy rose from " : "and the kinetic energy stayed from ") +
                          describe(last) + " J to " + describe(kinetic) + " J in " +
                          std::to_string(settings.energy_check_interval) + " steps: the time step (" +
                          describe(dt) + " s, safety " + describe(settings.time_step_safety) +
                          (settings.time_step_bound == TimeStepBound::eigenvalue
                               ? ", eigenvalue bound, cut " + std::to_string(stats.step_cuts) + " times"
                               : std::string(", grain bound")) +
                          ") is beyond the stability limit of the contact stiffness");
}

// ---- Operations used by the laboratory procedure ----

void Scene::scale_radii(double factor, double density_kg_m3, double mass_scaling) {
  // Every step of a preparation's growth: on the step's threads (each grain on its own, the
  // maximum exact in any order).
  const std::int64_t n = static_cast<std::int64_t>(grains.size());
  double growth = 0;
#pragma omp parallel for schedule(static) reduction(max : growth) if (runs_parallel())
  for (std::int64_t k = 0; k < n; ++k) {
    const double r0 = grains.radius[k];
    grains.radius[k] = r0 * factor;
    growth = std::max(growth, grains.radius[k] - r0);
    grains.update_mass(static_cast<std::size_t>(k), density_kg_m3, mass_scaling);
  }
  radius_growth_ += growth;
  skin_ *= factor;
  force_rebuild_ = force_rebuild_ || factor < 1.0;
  energy_reference_ = -1;  // the expansion itself puts energy in
}

std::size_t Scene::install_bonds() {
  pairs.bonded.assign(pairs.size(), 0);
  std::size_t n = 0;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const std::uint32_t i = pairs.i[k], j = pairs.j[k];
    const double rsum = grains.radius[i] + grains.radius[j];
    if (norm2(grains.position[j] - grains.position[i]) < rsum * rsum) {
      pairs.bonded[k] = 1;
      ++n;
    }
  }
  energy_reference_ = -1;
  return n;
}

// ---- Diagnostics ----

double Scene::kinetic_energy() const {
  double e = 0;
  for (std::size_t k = 0; k < grains.size(); ++k) {
    const double inertia = 1.0 / grains.inv_inertia[k];
    e += 0.5 * grains.mass[k] * norm2(grains.velocity[k]) + 0.5 * inertia * norm2(grains.angular_velocity[k]);
  }
  return e;
}

double Scene::elastic_energy() const {
  const bool pp = law.stiffness == StiffnessMode::per_particle;
  double e = 0;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    if (!pairs.active[k]) continue;
    const std::uint32_t i = pairs.i[k], j = pairs.j[k];
    const PairStiffness st = pp ? series_stiffness(grains.kn[i], grains.kn[j], grains.ks[i], grains.ks[j])
                                : modulus_stiffness(law, grains.radius[i], grains.radius[j]);
    const double fn = pairs.normal_force[k];
    e += 0.5 * fn * fn / st.kn + 0.5 * norm2(pairs.shear_force[k]) / st.ks;
  }
  for (std::size_t w = 0; w < walls.size(); ++w)
    for (std::uint32_t k : wall_candidates_[w]) {
      const double overlap = grains.radius[k] - walls[w].distance(grains.position[k]);
      if (overlap > 0) e += 0.5 * wall_stiffness(grains, law, k) * overlap * overlap;
    }
  return e;
}

std::size_t Scene::contact_count() const {
  std::size_t c = 0;
  for (auto a : pairs.active) c += a;
  return c;
}

double Scene::mean_overlap_ratio() const {
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    if (!pairs.active[k]) continue;
    const std::uint32_t i = pairs.i[k], j = pairs.j[k];
    const double rsum = grains.radius[i] + grains.radius[j];
    const double overlap = rsum - norm(grains.position[j] - grains.position[i]);
    if (overlap <= 0) continue;  // a bond in tension
    sum += overlap / rsum;
    ++n;
  }
  return n ? sum / static_cast<double>(n) : 0;
}

std::size_t Scene::bond_count() const {
  std::size_t c = 0;
  for (auto b : pairs.bonded) c += b;
  return c;
}

double Scene::coordination_number() const {
  return grains.size() ? 2.0 * static_cast<double>(contact_count()) / static_cast<double>(grains.size()) : 0;
}

double Scene::unbalanced_force_ratio() const {
  double net = 0, contact = 0;
  std::size_t nfree = 0, ncontact = 0;
  for (std::size_t k = 0; k < grains.size(); ++k)
    if (!grains.fixed[k]) {
      net += norm(grains.force[k]);
      ++nfree;
    }
  for (std::size_t k = 0; k < pairs.size(); ++k)
    if (pairs.active[k]) {
      contact += norm(pairs.force[k]);
      ++ncontact;
    }
  for (const auto& w : walls) {
    contact += w.normal_force;
    ncontact += static_cast<std::size_t>(w.contacts);
  }
  if (ncontact == 0 || contact <= 0) return nfree ? 1.0 : 0.0;
  return (net / static_cast<double>(std::max<std::size_t>(nfree, 1))) / (contact / static_cast<double>(ncontact));
}

double Scene::max_speed() const {
  double v2 = 0;
  for (const auto& v : grains.velocity) v2 = std::max(v2, norm2(v));
  return std::sqrt(v2);
}

}  // namespace vgl::engine
