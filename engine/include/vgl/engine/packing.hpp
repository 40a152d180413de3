#pragma once
// Random non-overlapping placement of spheres in a box or a vertical cylinder.
#include <cstdint>
#include <vector>

#include "vgl/engine/vec3.hpp"

namespace vgl::engine {

struct PlacementRegion {
  bool cylinder = false;
  Vec3 lo, hi;  // box; for the cylinder, the axis is at the centre of lo..hi in x and y
  double cylinder_radius = 0;
};

// Places spheres of the given radii (largest first) at random where they overlap nothing,
// fully inside the region. Throws std::runtime_error naming how many could be placed.
std::vector<Vec3> place_without_overlap(const std::vector<double>& radii, const PlacementRegion& region,
                                        std::uint64_t seed, int attempts_per_grain = 5000);

}  // namespace vgl::engine

namespace vgl::engine {

// A permutation of the points along a Morton (Z-order) curve: grains numbered in this order sit
// near their neighbours in memory, so the pair loop reads them from cache. Ties keep input order.
std::vector<std::uint32_t> spatial_order(const std::vector<Vec3>& points);

}  // namespace vgl::engine
