#pragma once
// The step's stability limit from the contact network itself: central differences are stable
// while dt < 2 / sqrt((1 + alpha) lambda_max), lambda_max the largest eigenvalue of
// M^-1/2 K M^-1/2 (K the linearised springs of every candidate pair and wall, translations and
// rotations; alpha the local damping, which multiplies the force of the fastest, alternating
// mode by 1 + alpha). docs/model.md, section 2.
#include <cstdint>
#include <vector>

#include "vgl/engine/contact_law.hpp"
#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"

namespace vgl::engine {

// A wall candidate as a normal spring on one grain.
struct WallSpring {
  std::uint32_t grain;
  Vec3 normal;
  double k;
};

// M^-1/2 K M^-1/2 as arrays, built once per neighbour build: every pair of the list counts as
// touching (the bound must hold until the next build), its normal from the positions at the
// build. 6 values per grain (translation, then rotation); a fixed grain's rows are zero.
// apply() runs on every thread: the pairs' terms in one pass, then each grain sums its own in
// pair order (the pair list's incidence, then its row), as one thread's scatter adds them: the
// same bits for any thread count. The pair list it was built from is read, not copied: it must
// stay as it was until the last apply().
struct ScaledStiffness {
  const PairList* pairs = nullptr;
  std::vector<Vec3> normal;
  std::vector<double> kn, ks, ri, rj, k_roll;  // k_roll: k^s r_eff^2 (rolling resistance only)
  std::vector<double> a, c;                    // per grain: 1 / sqrt(m), 1 / sqrt(I)
  std::vector<double> diagonal;                // per grain: (wall-free) extra stiffness / m
  std::vector<WallSpring> walls;
  // apply()'s per-pair terms: the spring force, f x n, and the rolling moment (rolling only);
  // each grain's moment is made from them as the scatter made it.
  mutable std::vector<Vec3> force, f_cross_n, rolling_moment;
  bool parallel = true;  // false: build and apply on the calling thread only (small scenes)

  // `extra`: added to each grain's translational stiffness (the pore fluid's), empty: none.
  void build(const Grains& g, const ContactLaw& law, const PairList& pairs, std::vector<WallSpring> wall_springs,
             const std::vector<double>& extra);
  void apply(const std::vector<double>& x, std::vector<double>& y) const;
};

// Power iteration from x (warm start: the last call's vector; empty or the wrong size: a fixed
// pseudo-random start). Returns the largest Rayleigh quotient met, a lower bound on lambda_max;
// x is left normalised, the estimate of the top eigenvector. `y` is scratch. The dot products
// run on the threads apply() runs on, over fixed chunks added in order (the same bits on any
// thread count), each thread on the part of y it wrote.
double power_iteration(const ScaledStiffness& op, std::vector<double>& x, std::vector<double>& y, int iterations);

// The stability limit for an estimate of lambda_max: 2 / sqrt((1 + alpha) lambda), times
// sqrt(1 + zeta^2) - zeta for a viscous damping ratio zeta (central differences with damping).
double stability_limit(double lambda_max, double local_damping, double viscous_damping);

}  // namespace vgl::engine
