#pragma once
// Candidate grain pairs (i < j, within r_i + r_j + skin), sorted by (i, j), with the contact
// history that must survive steps and rebuilds: shear force, rolling moment, bond state.
// Per-step results live beside them so that forces are gathered per grain without races.
#include <cstdint>
#include <vector>

#include "vgl/engine/vec3.hpp"

namespace vgl::engine {

struct PairList {
  std::vector<std::uint32_t> i, j;
  std::vector<std::uint32_t> row_start;  // pairs of grain g: [row_start[g], row_start[g+1])

  // History (carried across rebuilds by pair key).
  std::vector<Vec3> shear_force;     // on j, N
  std::vector<Vec3> rolling_moment;  // on j, N m (sized only with rolling resistance)
  std::vector<std::uint8_t> bonded;  // sized only with bonds

  // Results of the current step.
  std::vector<Vec3> force;           // total contact force on j (on i: the opposite), N
  std::vector<Vec3> n_cross_fs;      // n x F^s; moment on grain g is -r_g n x F^s
  std::vector<double> normal_force;  // signed, N (tension < 0, bonded only)
  std::vector<std::uint8_t> active;  // 1 where the grains touch or are bonded

  // Incidence for the gather: per grain, the pairs where it is j, ascending (the pairs where it
  // is i are its row). The gather sums the first, then the second: a fixed order.
  std::vector<std::uint32_t> incident_start, incident;

  std::size_t size() const { return i.size(); }
};

}  // namespace vgl::engine
