#pragma once
// Rigid, frictionless walls: planes (platens, the sides of a cuboid) and the inside of a
// vertical cylinder (the lateral membrane of the triaxial cell). Position or velocity control.
#include <cmath>
#include <cstdint>
#include <vector>

#include "vgl/engine/vec3.hpp"

namespace vgl::engine {

enum class WallKind : std::uint8_t { plane, cylinder_inside };

struct Wall {
  WallKind kind = WallKind::plane;
  // plane: a point on it and the unit normal pointing into the specimen
  Vec3 point, normal{0, 0, 1};
  double velocity = 0;  // plane: along the normal (positive moves into the specimen);
                        // cylinder: radial (positive opens the cylinder)
  // cylinder: vertical axis through (axis_x, axis_y), radius
  double axis_x = 0, axis_y = 0, radius = 0;

  // Summed every step over the wall's contacts:
  Vec3 force;                // force the grains exert on the wall, N
  double normal_force = 0;   // compressive force along the wall's normal (cylinder: radial), N
  double stiffness_sum = 0;  // sum of contact stiffnesses, N/m (servo gain)
  int contacts = 0;
  double work_on_grains = 0;  // cumulative work done by the wall on the grains, J

  // Current signed gap between a sphere centre and the wall's face (positive inside). Inline,
  // as inward_normal: the grain pass calls both for every candidate at every step.
  double distance(const Vec3& p) const {
    if (kind == WallKind::plane) return dot(p - point, normal);
    const double dx = p.x - axis_x, dy = p.y - axis_y;
    return radius - std::sqrt(dx * dx + dy * dy);
  }
  // Unit vector from the wall into the specimen at the point nearest p.
  Vec3 inward_normal(const Vec3& p) const {
    if (kind == WallKind::plane) return normal;
    const double dx = p.x - axis_x, dy = p.y - axis_y;
    const double rho = std::sqrt(dx * dx + dy * dy);
    if (rho < 1e-300) return {-1, 0, 0};
    return {-dx / rho, -dy / rho, 0};
  }
  void advance(double dt);
  // How far the wall moved since the last neighbour build (a Verlet skin criterion).
  double displacement_since(double ref) const {
    return kind == WallKind::plane ? std::abs(offset() - ref) : std::abs(radius - ref);
  }
  double offset() const { return dot(point, normal); }
  double reference() const { return kind == WallKind::plane ? offset() : radius; }
};

Wall make_plane(const Vec3& point, const Vec3& inward_normal);
Wall make_cylinder(double axis_x, double axis_y, double radius);

}  // namespace vgl::engine
