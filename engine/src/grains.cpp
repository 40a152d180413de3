#include "vgl/engine/grains.hpp"

#include <numbers>

namespace vgl::engine {

void Grains::reserve(std::size_t n) {
  for (auto* v : {&position, &velocity, &angular_velocity, &force, &moment}) v->reserve(n);
  for (auto* v : {&radius, &mass, &inv_mass, &inv_inertia}) v->reserve(n);
  fixed.reserve(n);
}

std::size_t Grains::add(const Vec3& p, double r, double density_kg_m3) {
  position.push_back(p);
  velocity.push_back({});
  angular_velocity.push_back({});
  force.push_back({});
  moment.push_back({});
  radius.push_back(r);
  mass.push_back(0);
  inv_mass.push_back(0);
  inv_inertia.push_back(0);
  fixed.push_back(0);
  update_mass(size() - 1, density_kg_m3, 1.0);
  return size() - 1;
}

void Grains::update_mass(std::size_t i, double density_kg_m3, double mass_scaling) {
  const double r = radius[i];
  const double m = mass_scaling * density_kg_m3 * 4.0 / 3.0 * std::numbers::pi * r * r * r;
  mass[i] = m;
  inv_mass[i] = 1.0 / m;
  inv_inertia[i] = 1.0 / (0.4 * m * r * r);
}

double Grains::volume() const {
  double v = 0;
  for (double r : radius) v += r * r * r;
  return 4.0 / 3.0 * std::numbers::pi * v;
}

}  // namespace vgl::engine
