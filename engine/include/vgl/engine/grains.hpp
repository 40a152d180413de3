#pragma once
// Grain state as structure-of-arrays: one array per attribute, indexed by grain.
#include <cstdint>
#include <vector>

#include "vgl/engine/vec3.hpp"

namespace vgl::engine {

struct Grains {
  std::vector<Vec3> position, velocity, angular_velocity;
  std::vector<Vec3> force, moment;  // resultants of the current step (before damping)
  std::vector<double> radius, mass, inv_mass, inv_inertia;
  std::vector<double> kn, ks;       // per-particle stiffnesses (PFC convention); empty otherwise
  std::vector<std::uint8_t> fixed;  // 1: the grain does not move (held in place)

  std::size_t size() const { return radius.size(); }
  void reserve(std::size_t n);
  // Adds a grain of the given density; mass and inertia from the radius (solid sphere).
  std::size_t add(const Vec3& p, double r, double density_kg_m3);
  // Re-derives mass and inertia from radius, density and a mass scaling factor.
  void update_mass(std::size_t i, double density_kg_m3, double mass_scaling);
  double volume() const;  // total solid volume, m^3
};

}  // namespace vgl::engine
