#include "vgl/engine/walls.hpp"

namespace vgl::engine {

double Wall::distance(const Vec3& p) const {
  if (kind == WallKind::plane) return dot(p - point, normal);
  const double dx = p.x - axis_x, dy = p.y - axis_y;
  return radius - std::sqrt(dx * dx + dy * dy);
}

Vec3 Wall::inward_normal(const Vec3& p) const {
  if (kind == WallKind::plane) return normal;
  const double dx = p.x - axis_x, dy = p.y - axis_y;
  const double rho = std::sqrt(dx * dx + dy * dy);
  if (rho < 1e-300) return {-1, 0, 0};
  return {-dx / rho, -dy / rho, 0};
}

void Wall::advance(double dt) {
  if (kind == WallKind::plane)
    point += normal * (velocity * dt);
  else
    radius += velocity * dt;
}

Wall make_plane(const Vec3& point, const Vec3& inward_normal) {
  Wall w;
  w.kind = WallKind::plane;
  w.point = point;
  w.normal = inward_normal * (1.0 / norm(inward_normal));
  return w;
}

Wall make_cylinder(double axis_x, double axis_y, double radius) {
  Wall w;
  w.kind = WallKind::cylinder_inside;
  w.axis_x = axis_x;
  w.axis_y = axis_y;
  w.radius = radius;
  return w;
}

}  // namespace vgl::engine
