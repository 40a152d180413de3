#include "vgl/engine/walls.hpp"

namespace vgl::engine {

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
