#include "vgl/engine/packing.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

namespace vgl::engine {

std::vector<Vec3> place_without_overlap(const std::vector<double>& radii, const PlacementRegion& region,
                                        std::uint64_t seed, int attempts_per_grain) {
  const std::size_t n = radii.size();
  std::vector<Vec3> pos(n);
  if (n == 0) return pos;
  const double rmax = *std::max_element(radii.begin(), radii.end());
  const double cell = 2 * rmax;
  const Vec3 ext = region.hi - region.lo;
  const int nx = std::max(1, static_cast<int>(ext.x / cell)), ny = std::max(1, static_cast<int>(ext.y / cell)),
            nz = std::max(1, static_cast<int>(ext.z / cell));
  const double cx = ext.x / nx, cy = ext.y / ny, cz = ext.z / nz;  // cells >= 2 rmax
  std::vector<std::vector<std::uint32_t>> cells(static_cast<std::size_t>(nx) * ny * nz);
  const auto cell_index = [&](const Vec3& p, int& ix, int& iy, int& iz) {
    ix = std::clamp(static_cast<int>((p.x - region.lo.x) / cx), 0, nx - 1);
    iy = std::clamp(static_cast<int>((p.y - region.lo.y) / cy), 0, ny - 1);
    iz = std::clamp(static_cast<int>((p.z - region.lo.z) / cz), 0, nz - 1);
  };
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return radii[a] > radii[b]; });
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double axis_x = 0.5 * (region.lo.x + region.hi.x), axis_y = 0.5 * (region.lo.y + region.hi.y);
  std::size_t placed = 0;
  for (std::size_t idx : order) {
    const double r = radii[idx];
    bool ok = false;
    for (int attempt = 0; attempt < attempts_per_grain && !ok; ++attempt) {
      Vec3 p;
      if (region.cylinder) {
        const double R = region.cylinder_radius - r;
        if (R <= 0) break;
        const double rho = R * std::sqrt(u(rng)), th = 2 * 3.14159265358979323846 * u(rng);
        p = {axis_x + rho * std::cos(th), axis_y + rho * std::sin(th), region.lo.z + r + (ext.z - 2 * r) * u(rng)};
      } else {
        p = {region.lo.x + r + (ext.x - 2 * r) * u(rng), region.lo.y + r + (ext.y - 2 * r) * u(rng),
             region.lo.z + r + (ext.z - 2 * r) * u(rng)};
      }
      int ix, iy, iz;
      cell_index(p, ix, iy, iz);
      ok = true;
      for (int z = std::max(iz - 1, 0); z <= std::min(iz + 1, nz - 1) && ok; ++z)
        for (int y = std::max(iy - 1, 0); y <= std::min(iy + 1, ny - 1) && ok; ++y)
          for (int x = std::max(ix - 1, 0); x <= std::min(ix + 1, nx - 1) && ok; ++x)
            for (std::uint32_t o : cells[(static_cast<std::size_t>(z) * ny + y) * nx + x]) {
              const double reach = r + radii[o];
              if (norm2(pos[o] - p) < reach * reach) {
                ok = false;
                break;
              }
            }
      if (ok) {
        pos[idx] = p;
        cells[(static_cast<std::size_t>(iz) * ny + iy) * nx + ix].push_back(static_cast<std::uint32_t>(idx));
      }
    }
    if (!ok)
      throw std::runtime_error(
          "could place only " + std::to_string(placed) + " of " + std::to_string(n) +
          " grains without overlap: the region is too small for the grains at the placement radius");
    ++placed;
  }
  return pos;
}

}  // namespace vgl::engine

namespace vgl::engine {

namespace {
// Spreads the low 21 bits of v so that two zero bits follow each.
std::uint64_t spread_bits(std::uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffull;
  v = (v | v << 16) & 0x1f0000ff0000ffull;
  v = (v | v << 8) & 0x100f00f00f00f00full;
  v = (v | v << 4) & 0x10c30c30c30c30c3ull;
  v = (v | v << 2) & 0x1249249249249249ull;
  return v;
}
}  // namespace

std::vector<std::uint32_t> spatial_order(const std::vector<Vec3>& points) {
  const std::size_t n = points.size();
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  if (n < 2) return order;
  Vec3 lo = points[0], hi = points[0];
  for (const Vec3& p : points) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  const double extent = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z, 1e-300});
  const double scale = static_cast<double>((1u << 21) - 1) / extent;
  std::vector<std::uint64_t> key(n);
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3 q = (points[k] - lo) * scale;
    key[k] = spread_bits(static_cast<std::uint64_t>(q.x)) | spread_bits(static_cast<std::uint64_t>(q.y)) << 1 |
             spread_bits(static_cast<std::uint64_t>(q.z)) << 2;
  }
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  return order;
}

}  // namespace vgl::engine
