#include "vgl/engine/pore_fluid.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>

#include "kernels.hpp"
#include "vgl/engine/scene.hpp"

namespace vgl::engine {

namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kPorosityMin = 0.02, kPorosityMax = 0.98;
constexpr int kMaxExplicitSubsteps = 100000;
// The per-grain loops run on several threads from this many grains (Scene's threshold, for the
// same reason: below it a parallel region costs more than it saves).
constexpr std::size_t kParallelMinGrains = 4000;
bool parallel_for(std::size_t grains) { return grains >= kParallelMinGrains && omp_get_max_threads() > 1; }
// The spreading sums into the cells a block of grains at a time, each block into its own row,
// and the rows add in block order: the same bits on any number of threads (the block size
// depends on the grain count alone). At least 256 grains: the blocks share out evenly over two
// threads from a few thousand grains, and a block's old and new weights (about 150 KB) stay in
// the core's cache from their computation to the row's sums. At most 32 blocks: each row is as
// long as the cells, and they are zeroed and summed every fluid step.
constexpr std::size_t kSpreadBlockMin = 256, kSpreadBlocksMax = 32;
std::size_t spread_block(std::size_t grains) {
  const std::size_t even = (grains + kSpreadBlocksMax - 1) / kSpreadBlocksMax;
  return std::max(kSpreadBlockMin, (even + 7) / 8 * 8);  // whole blocks of eight: one thread each
}
static_assert(kSpreadBlockMin % 8 == 0);

double clamp_porosity(double n) { return std::clamp(n, kPorosityMin, kPorosityMax); }
double harmonic(double a, double b) { return a + b > 0 ? 2 * a * b / (a + b) : 0; }
std::string describe(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

// Cloud-in-cell along one axis of cell coordinates: two cells, weights, d(weight)/du.
// Between the outermost cell centre and the boundary the weights hold the cell's value (what
// the solid spreading needs: they sum to 1). The derivative there is the pressure field's:
// flat at a sealed boundary (no flux), and falling linearly to the back pressure across the
// half-cell at a drained one, so the grains there feel the gradient that drives the outflow.
struct Axis {
  int i[2];
  double w[2], dw[2];
};
Axis axis_weights(double u, int n, bool periodic, bool drained_low = false, bool drained_high = false) {
  Axis a;
  const double c = u - 0.5;
  int i0 = static_cast<int>(std::floor(c));
  const double f = c - i0;
  a.w[0] = 1 - f;
  a.w[1] = f;
  a.dw[0] = -1;
  a.dw[1] = 1;
  int i1 = i0 + 1;
  if (periodic) {
    // The angle's coordinate lies in [0, n]: one wrap at most (a division costs more than the rest).
    if (i0 < 0) i0 += n;
    if (i1 >= n) i1 -= n;
    if (i0 < 0 || i0 >= n || i1 < 0 || i1 >= n) {
      i0 = ((i0 % n) + n) % n;
      i1 = ((i1 % n) + n) % n;
    }
  } else if (i0 < 0 || i1 > n - 1) {
    const bool low = i0 < 0;
    i0 = i1 = low ? 0 : n - 1;
    // P = P_cell (u / 0.5) at a drained low side, P_cell (n - u) / 0.5 at a drained high side:
    // dP/du = +-2 P_cell, split over the two (identical) entries.
    const double slope = low ? (drained_low ? 1.0 : 0.0) : (drained_high ? -1.0 : 0.0);
    a.dw[0] = a.dw[1] = slope;
  }
  a.i[0] = i0;
  a.i[1] = i1;
  return a;
}
}  // namespace

double FluidDomain::volume() const { return (cylinder ? kPi * radius * radius : (x1 - x0) * (y1 - y0)) * (z1 - z0); }

PoreFluid::PoreFluid(const PoreFluidSettings& settings, const FluidDomain& domain, const Grains& grains)
    : s_(settings), domain_(domain) {
  if (s_.n1 < 1 || s_.n2 < 1 || s_.n3 < 1) throw std::invalid_argument("fluid cells: at least one per direction");
  if (s_.bulk_modulus_pa <= 0 || s_.viscosity_pa_s <= 0) throw std::invalid_argument("fluid: K_f and mu must be > 0");
  const std::size_t n = static_cast<std::size_t>(s_.n1) * s_.n2 * s_.n3;
  pressure_.assign(n, 0);
  porosity_.assign(n, 0);
  void_volume_.assign(n, 0);
  solid_volume_.assign(n, 0);
  boundary_t_.assign(n, 0);
  vapour_.assign(n, 0);
  // Face list (fixed topology): +1 neighbours in each direction; sectors wrap around.
  for (int k = 0; k < s_.n3; ++k)
    for (int j = 0; j < s_.n2; ++j)
      for (int i = 0; i < s_.n1; ++i) {
        if (i + 1 < s_.n1) {
          face_a_.push_back(index(i, j, k));
          face_b_.push_back(index(i + 1, j, k));
          face_dir_.push_back(0);
        }
        const bool wrap = domain_.cylinder && s_.n2 > 1 && j + 1 == s_.n2;
        if (j + 1 < s_.n2 || wrap) {
          face_a_.push_back(index(i, j, k));
          face_b_.push_back(index(i, (j + 1) % s_.n2, k));
          face_dir_.push_back(1);
        }
        if (k + 1 < s_.n3) {
          face_a_.push_back(index(i, j, k));
          face_b_.push_back(index(i, j, k + 1));
          face_dir_.push_back(2);
        }
      }
  face_t_.assign(face_a_.size(), 0);
  spread_solid(grains);
  assemble_transmissibility();
  initial_mass_ = fluid_mass();
  grain_force_.assign(grains.size(), {});
}

PoreFluid::Grid PoreFluid::grid() const {
  Grid f;
  f.cylinder = domain_.cylinder;
  f.n1 = s_.n1;
  f.n2 = s_.n2;
  f.n3 = s_.n3;
  f.drained_bottom = s_.drained_bottom;
  f.drained_top = s_.drained_top;
  f.drained_lateral = s_.drained_lateral;
  f.z0 = domain_.z0;
  f.height = domain_.z1 - domain_.z0;
  f.dwz = s_.n3 / f.height;
  if (domain_.cylinder) {
    f.r2 = domain_.radius * domain_.radius;
    f.two_n1 = 2 * s_.n1;
    f.rho_fade2 = 0.5 * f.r2 / s_.n1;  // the inner ring's centre: within it every weight is of ring 0
  } else {
    f.x0 = domain_.x0;
    f.y0 = domain_.y0;
    f.lx = domain_.x1 - domain_.x0;
    f.ly = domain_.y1 - domain_.y0;
    f.dux = s_.n1 / f.lx;
    f.dvy = s_.n2 / f.ly;
  }
  return f;
}

// The scaled coordinates' gradients: u and v in the plane (the cylinder's both depend on x and
// y, the cuboid's u on x alone and v on y alone: there du1 = dv0 = 0), w on z alone. The terms
// that are zero by construction are left out or added as +-0, which can change only the sign of
// a zero, and a zero's sign does not survive the forces' sums (they start from +0).
// The AVX-512 kernel (fluid_kernels_avx512.cpp) does these operations in this order: its bits.
void PoreFluid::weights(const Grid& f, const Vec3& p, WeightBlock& out, int l, CoreBlock& core) const {
  const double w = f.n3 * (p.z - f.z0) / f.height;
  const bool lat = f.drained_lateral;
  const Axis c = axis_weights(w, f.n3, false, f.drained_bottom, f.drained_top);
  Axis a, b;
  double du0, du1, dv0, dv1;
  double fade = 1, dfade0 = 0, dfade1 = 0;  // the sectors' share (1 beyond the fade radius)
  if (f.cylinder) {
    const double rho2 = p.x * p.x + p.y * p.y;
    const double u = f.n1 * rho2 / f.r2;
    du0 = f.two_n1 * p.x / f.r2;
    du1 = f.two_n1 * p.y / f.r2;
    double theta = std::atan2(p.y, p.x);
    if (theta < 0) theta += 2 * kPi;
    const double v = f.n2 * theta / (2 * kPi);
    const double inv = rho2 > 0 ? f.n2 / (2 * kPi * rho2) : 0;
    dv0 = -p.y * inv;
    dv1 = p.x * inv;
    a = axis_weights(u, f.n1, false, false, lat);  // u = 0 is the axis
    b = axis_weights(v, f.n2, true, lat, lat);
    if (rho2 < f.rho_fade2) {
      fade = rho2 / f.rho_fade2;
      dfade0 = 2 * p.x / f.rho_fade2;
      dfade1 = 2 * p.y / f.rho_fade2;
    }
  } else {
    a = axis_weights(f.n1 * (p.x - f.x0) / f.lx, f.n1, false, lat, lat);
    b = axis_weights(f.n2 * (p.y - f.y0) / f.ly, f.n2, false, lat, lat);
    du0 = f.dux;
    dv1 = f.dvy;
    du1 = dv0 = 0;
  }
  int m = 0;
  for (int kk = 0; kk < 2; ++kk)
    for (int jj = 0; jj < 2; ++jj)
      for (int ii = 0; ii < 2; ++ii, ++m) {
        out.cell[m][l] = index(a.i[ii], b.i[jj], c.i[kk]);
        const double ab = a.w[ii] * b.w[jj];
        out.w[m][l] = ab * c.w[kk];
        const double gu = a.dw[ii] * b.w[jj] * c.w[kk], gv = a.w[ii] * b.dw[jj] * c.w[kk], gw = ab * c.dw[kk];
        out.grad[0][m][l] = gu * du0 + gv * dv0;
        out.grad[1][m][l] = gu * du1 + gv * dv1;
        out.grad[2][m][l] = gw * f.dwz;
      }
  const auto bit = static_cast<std::uint8_t>(1u << l);
  if (fade == 1) {
    out.core_lanes &= static_cast<std::uint8_t>(~bit);
    return;
  }
  // The sectors' share fade (w, and the product rule for the gradients; fade / rho stays
  // bounded), the core's 1 - fade of each layer's weight.
  out.core_lanes |= bit;
  for (m = 0; m < 8; ++m) {
    const double t = out.w[m][l];
    out.w[m][l] = fade * t;
    out.grad[0][m][l] = fade * out.grad[0][m][l] + t * dfade0;
    out.grad[1][m][l] = fade * out.grad[1][m][l] + t * dfade1;
    out.grad[2][m][l] = fade * out.grad[2][m][l];
  }
  for (int kk = 0; kk < 2; ++kk) {
    core.layer[kk][l] = static_cast<std::uint32_t>(c.i[kk]);
    core.w[kk][l] = (1 - fade) * c.w[kk];
    core.grad[0][kk][l] = -dfade0 * c.w[kk];
    core.grad[1][kk][l] = -dfade1 * c.w[kk];
    core.grad[2][kk][l] = (1 - fade) * c.dw[kk] * f.dwz;
  }
}

void PoreFluid::core_means(const std::vector<double>& field, std::vector<double>& out) const {
  out.assign(static_cast<std::size_t>(s_.n3), 0.0);
  if (!domain_.cylinder) return;
  for (int k = 0; k < s_.n3; ++k) {
    double t = 0;
    for (int j = 0; j < s_.n2; ++j) t += field[index(0, j, k)];
    out[static_cast<std::size_t>(k)] = t / s_.n2;
  }
}

// Block by block of grains (spread_block), each on one thread: each grain's new weights and the
// water it carries (from the weights it leaves), then the block's row of the cells, grain by
// grain. The rows, and their sums in block order, have the same bits on any number of threads.
void PoreFluid::spread_solid(const Grains& g, std::vector<double>* moved) {
  const std::size_t nc = cells(), ng = g.size(), nb8 = (ng + 7) / 8;
  // The water each grain carries, n / (1 - n) of its volume at the porosity it left, moves from
  // its old weights (those still held) to its new ones.
  const bool carry = moved && grain_weights_.size() == nb8 && weighted_grains_ == ng;
  next_weights_.resize(nb8);
  next_core_.resize(nb8);
  if (carry) {
    carried_.resize(ng);
    core_means(porosity_, core_porosity_);
  }
  const Grid fr = grid();
  const bool vector = vector_isa() == VectorIsa::avx512;
  const std::size_t block = spread_block(ng), blocks = (ng + block - 1) / block;
  const std::size_t layers = static_cast<std::size_t>(s_.n3), row = nc + layers;  // cells, then the layers' cores
  block_solid_.assign(blocks * row, 0.0);
  if (carry) block_moved_.assign(blocks * row, 0.0);
  const auto b8_per_block = static_cast<std::int64_t>(block / 8);
#pragma omp parallel for schedule(static) if (parallel_for(ng))
  for (std::int64_t b = 0; b < static_cast<std::int64_t>(blocks); ++b) {
    const std::int64_t b8_end = std::min<std::int64_t>(static_cast<std::int64_t>(nb8), (b + 1) * b8_per_block);
    for (std::int64_t b8 = b * b8_per_block; b8 < b8_end; ++b8) {
      const std::size_t k0 = 8 * static_cast<std::size_t>(b8), lanes = std::min<std::size_t>(8, ng - k0);
      if (carry) {
        const WeightBlock& old = grain_weights_[b8];
        for (std::size_t l = 0; l < lanes; ++l) {
          const double r = g.radius[k0 + l];
          const double vol = 4.0 / 3.0 * kPi * r * r * r;
          double nloc = 0;
          for (int m = 0; m < 8; ++m) nloc += old.w[m][l] * porosity_[old.cell[m][l]];
          if (old.core_lanes >> l & 1) {
            const CoreBlock& oc = core_[b8];
            for (int kk = 0; kk < 2; ++kk) nloc += oc.w[kk][l] * core_porosity_[oc.layer[kk][l]];
          }
          carried_[k0 + l] = nloc / (1 - nloc) * vol;
        }
      }
      WeightBlock& nw = next_weights_[b8];
      nw.core_lanes = 0;
      if (vector && lanes == 8)
        detail::fluid_weights_avx512(fr, g.position.data() + k0, nw, next_core_[b8]);
      else
        for (std::size_t l = 0; l < lanes; ++l)
          weights(fr, g.position[k0 + l], nw, static_cast<int>(l), next_core_[b8]);
    }
    double* solid = block_solid_.data() + b * row;
    double* water = carry ? block_moved_.data() + b * row : nullptr;
    const std::size_t k1 = std::min(ng, static_cast<std::size_t>(b + 1) * block);
    for (std::size_t k = static_cast<std::size_t>(b) * block; k < k1; ++k) {
      const double r = g.radius[k];
      const double vol = 4.0 / 3.0 * kPi * r * r * r;
      const WeightBlock& wt = next_weights_[k / 8];
      const std::size_t l = k % 8;
      // A core share goes into its layer's core entry (after the cells in each row), spread
      // over the inner ring's sectors when the rows are summed.
      const bool core_now = wt.core_lanes >> l & 1;
      const CoreBlock& nc8 = next_core_[k / 8];
      if (carry) {
        const WeightBlock& old = grain_weights_[k / 8];
        const double carried = carried_[k];
        for (int m = 0; m < 8; ++m) water[old.cell[m][l]] -= carried * old.w[m][l];
        if (old.core_lanes >> l & 1) {
          const CoreBlock& oc = core_[k / 8];
          for (int kk = 0; kk < 2; ++kk) water[nc + oc.layer[kk][l]] -= carried * oc.w[kk][l];
        }
        for (int m = 0; m < 8; ++m) solid[wt.cell[m][l]] += vol * wt.w[m][l];
        for (int m = 0; m < 8; ++m) water[wt.cell[m][l]] += carried * wt.w[m][l];
        if (core_now)
          for (int kk = 0; kk < 2; ++kk) {
            solid[nc + nc8.layer[kk][l]] += vol * nc8.w[kk][l];
            water[nc + nc8.layer[kk][l]] += carried * nc8.w[kk][l];
          }
      } else {
        for (int m = 0; m < 8; ++m) solid[wt.cell[m][l]] += vol * wt.w[m][l];
        if (core_now)
          for (int kk = 0; kk < 2; ++kk) solid[nc + nc8.layer[kk][l]] += vol * nc8.w[kk][l];
      }
    }
  }
  weighted_grains_ = ng;
  grain_weights_.swap(next_weights_);  // the new weights are the forces' and the next spreading's old
  core_.swap(next_core_);
  // The rows' sums in block order; each layer's core, an equal share in its inner sectors.
  // (Row by row, contiguously: each entry's sum in block order all the same.)
  const auto sum_rows = [&](const std::vector<double>& rows, std::vector<double>& out) {
    row_sum_.assign(row, 0.0);
    for (std::size_t b = 0; b < blocks; ++b) {
      const double* r = rows.data() + b * row;
      for (std::size_t c = 0; c < row; ++c) row_sum_[c] += r[c];
    }
    std::copy(row_sum_.begin(), row_sum_.begin() + static_cast<std::ptrdiff_t>(nc), out.begin());
    for (std::size_t c = nc; c < row; ++c) {
      if (row_sum_[c] == 0) continue;
      const double share = row_sum_[c] / s_.n2;
      for (int j = 0; j < s_.n2; ++j) out[index(0, j, static_cast<int>(c - nc))] += share;
    }
  };
  sum_rows(block_solid_, solid_volume_);
  if (moved) {
    moved->assign(nc, 0.0);
    if (carry) sum_rows(block_moved_, *moved);
  }
  const double vc = domain_.volume() / static_cast<double>(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    porosity_[c] = clamp_porosity(1.0 - solid_volume_[c] / vc);
    void_volume_[c] = porosity_[c] * vc;
  }
}

double PoreFluid::permeability(double n) const {
  if (s_.permeability_m2 > 0) return s_.permeability_m2;
  const double d = s_.grain_diameter_m;
  return s_.kozeny_carman_factor * d * d * n * n * n / (180.0 * (1 - n) * (1 - n));
}

void PoreFluid::assemble_transmissibility() {
  const double mu = s_.viscosity_pa_s;
  const double H = domain_.z1 - domain_.z0, dz = H / s_.n3;
  std::fill(boundary_t_.begin(), boundary_t_.end(), 0.0);
  if (domain_.cylinder) {
    const double R = domain_.radius, dth = 2 * kPi / s_.n2;
    const auto r_edge = [&](int i) { return R * std::sqrt(static_cast<double>(i) / s_.n1); };
    const auto r_centre = [&](int i) { return R * std::sqrt((i + 0.5) / s_.n1); };
    for (std::size_t f = 0; f < face_a_.size(); ++f) {
      const std::uint32_t a = face_a_[f], b = face_b_[f];
      const int i = static_cast<int>(a % s_.n1);
      double area, len;
      if (face_dir_[f] == 0) {
        area = r_edge(i + 1) * dth * dz;
        len = r_centre(i + 1) - r_centre(i);
      } else if (face_dir_[f] == 1) {
        area = (r_edge(i + 1) - r_edge(i)) * dz;
        len = r_centre(i) * dth;
      } else {
        area = kPi * R * R / (s_.n1 * s_.n2);
        len = dz;
      }
      face_t_[f] = harmonic(permeability(porosity_[a]), permeability(porosity_[b])) * area / (mu * len);
    }
    for (int k = 0; k < s_.n3; ++k)
      for (int j = 0; j < s_.n2; ++j)
        for (int i = 0; i < s_.n1; ++i) {
          const std::uint32_t c = index(i, j, k);
          const double kc = permeability(porosity_[c]);
          const double axial_area = kPi * R * R / (s_.n1 * s_.n2);
          if ((k == 0 && s_.drained_bottom)) boundary_t_[c] += kc * axial_area / (mu * 0.5 * dz);
          if ((k == s_.n3 - 1 && s_.drained_top)) boundary_t_[c] += kc * axial_area / (mu * 0.5 * dz);
          if (i == s_.n1 - 1 && s_.drained_lateral) boundary_t_[c] += kc * R * dth * dz / (mu * (R - r_centre(i)));
        }
  } else {
    const double dx = (domain_.x1 - domain_.x0) / s_.n1, dy = (domain_.y1 - domain_.y0) / s_.n2;
    const double area[3] = {dy * dz, dx * dz, dx * dy}, len[3] = {dx, dy, dz};
    for (std::size_t f = 0; f < face_a_.size(); ++f) {
      const int d = face_dir_[f];
      face_t_[f] =
          harmonic(permeability(porosity_[face_a_[f]]), permeability(porosity_[face_b_[f]])) * area[d] / (mu * len[d]);
    }
    for (int k = 0; k < s_.n3; ++k)
      for (int j = 0; j < s_.n2; ++j)
        for (int i = 0; i < s_.n1; ++i) {
          const std::uint32_t c = index(i, j, k);
          const double kc = permeability(porosity_[c]) / mu;
          if (k == 0 && s_.drained_bottom) boundary_t_[c] += kc * area[2] / (0.5 * dz);
          if (k == s_.n3 - 1 && s_.drained_top) boundary_t_[c] += kc * area[2] / (0.5 * dz);
          if (s_.drained_lateral) {
            if (i == 0 || i == s_.n1 - 1) boundary_t_[c] += kc * area[0] / (0.5 * dx) * ((i == 0) + (i == s_.n1 - 1));
            if (j == 0 || j == s_.n2 - 1) boundary_t_[c] += kc * area[1] / (0.5 * dy) * ((j == 0) + (j == s_.n2 - 1));
          }
        }
  }
}

void PoreFluid::update(const Grains& grains, const FluidDomain& domain, double dt) {
  const std::vector<double> old_void = void_volume_;
  // The liquid in each cell at the start of the step (vapour, where a cell cavitated, holds none).
  std::vector<double> old_mass(cells());
  for (std::size_t c = 0; c < cells(); ++c)
    old_mass[c] = (void_volume_[c] - vapour_[c]) * (1 + pressure_[c] / s_.bulk_modulus_pa);
  domain_ = domain;
  // Grid-relative motion: a grain that crossed a face (in the grid's scaled coordinates) took its
  // pore water along; without this a skeleton sliding past the grid would compress the water in
  // the cells it enters by its porosity contrast (K_f / n times it), although it did not deform.
  spread_solid(grains, s_.advect_with_grains ? &moved_water_ : nullptr);
  if (s_.advect_with_grains)
    for (std::size_t c = 0; c < cells(); ++c) old_mass[c] += moved_water_[c];
  assemble_transmissibility();
  const double kf = s_.bulk_modulus_pa;
  const std::size_t n = cells();
  if (s_.implicit) {
    // Backward Euler on the fluid mass V_v (1 + P/K_f): exactly conservative, stable for any dt.
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(n + 4 * face_a_.size());
    for (std::size_t c = 0; c < n; ++c) t.emplace_back(c, c, void_volume_[c] / kf + dt * boundary_t_[c]);
    for (std::size_t f = 0; f < face_a_.size(); ++f) {
      const double x = dt * face_t_[f];
      t.emplace_back(face_a_[f], face_a_[f], x);
      t.emplace_back(face_b_[f], face_b_[f], x);
      t.emplace_back(face_a_[f], face_b_[f], -x);
      t.emplace_back(face_b_[f], face_a_[f], -x);
    }
    matrix_.resize(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
    matrix_.setFromTriplets(t.begin(), t.end());
    if (!pattern_ready_) {
      solver_.analyzePattern(matrix_);  // the topology never changes: order once
      pattern_ready_ = true;
    }
    solver_.factorize(matrix_);
    if (solver_.info() != Eigen::Success)
      throw SimulationFailure("pore fluid: the pressure system could not be factorised (a cell lost its void volume?)");
    Eigen::VectorXd rhs(static_cast<Eigen::Index>(n));
    for (std::size_t c = 0; c < n; ++c) rhs[c] = old_mass[c] - void_volume_[c];
    const Eigen::VectorXd p = solver_.solve(rhs);
    for (std::size_t c = 0; c < n; ++c) pressure_[c] = p[c];
    last_substeps_ = 1;
  } else {
    // Explicit: sub-steps within dt <= V_v / (K_f sum T), the void change spread evenly.
    double limit = 1e300;
    std::vector<double> tsum(boundary_t_);
    for (std::size_t f = 0; f < face_a_.size(); ++f) {
      tsum[face_a_[f]] += face_t_[f];
      tsum[face_b_[f]] += face_t_[f];
    }
    for (std::size_t c = 0; c < n; ++c)
      if (tsum[c] > 0) limit = std::min(limit, void_volume_[c] / (kf * tsum[c]));
    const double m = std::ceil(dt / (0.9 * limit));
    if (m > kMaxExplicitSubsteps)
      throw SimulationFailure("pore fluid: the explicit update needs " +
                              std::to_string(static_cast<long long>(std::min(m, 9e18))) +
                              " sub-steps for one fluid step of " + describe(dt) + " s (stability limit " +
                              describe(limit) + " s, at most " + std::to_string(kMaxExplicitSubsteps) +
                              "); use the implicit solver, or a smaller K_f or permeability");
    const int steps = std::max(1, static_cast<int>(m));
    const double h = dt / steps;
    std::vector<double> mass(n), flux(n);
    for (std::size_t c = 0; c < n; ++c) mass[c] = old_mass[c];
    for (int s = 0; s < steps; ++s) {
      const double frac = static_cast<double>(s + 1) / steps;
      std::fill(flux.begin(), flux.end(), 0.0);
      for (std::size_t f = 0; f < face_a_.size(); ++f) {
        const double q = face_t_[f] * (pressure_[face_b_[f]] - pressure_[face_a_[f]]);
        flux[face_a_[f]] += q;
        flux[face_b_[f]] -= q;
      }
      for (std::size_t c = 0; c < n; ++c) {
        mass[c] += h * (flux[c] - boundary_t_[c] * pressure_[c]);
        drained_volume_ += h * boundary_t_[c] * pressure_[c];
        const double vv = old_void[c] + frac * (void_volume_[c] - old_void[c]);
        pressure_[c] = kf * (mass[c] / vv - 1);
      }
    }
    last_substeps_ = steps;
  }
  if (s_.implicit)
    for (std::size_t c = 0; c < n; ++c) drained_volume_ += dt * boundary_t_[c] * pressure_[c];
  // Cavitation: where the liquid no longer fills the pores at the vapour pressure, the rest is
  // vapour and the pressure stays at the limit; the liquid mass is kept (first order: this
  // step's flow used the unclamped pressure).
  for (std::size_t c = 0; c < n; ++c) {
    vapour_[c] = 0;
    if (pressure_[c] >= s_.min_pressure_pa) continue;
    const double liquid = void_volume_[c] * (1 + pressure_[c] / kf);
    pressure_[c] = s_.min_pressure_pa;
    vapour_[c] = std::max(0.0, void_volume_[c] - liquid / (1 + pressure_[c] / kf));
  }
  // Forces: F_i = -V_i / (1 - n) grad P, grad P from the same weights as the spreading (the
  // grains have not moved since).
  const std::size_t ng = grains.size(), nb8 = (ng + 7) / 8;
  grain_force_.resize(ng);
  const bool vector = vector_isa() == VectorIsa::avx512;
  core_means(pressure_, core_pressure_);
  core_means(porosity_, core_porosity_);
#pragma omp parallel for schedule(static) if (parallel_for(ng))
  for (std::int64_t b8 = 0; b8 < static_cast<std::int64_t>(nb8); ++b8) {
    const std::size_t k0 = 8 * static_cast<std::size_t>(b8), lanes = std::min<std::size_t>(8, ng - k0);
    const WeightBlock& wt = grain_weights_[b8];
    const CoreBlock& cw = core_[b8];
    if (vector && lanes == 8) {
      detail::fluid_forces_avx512(wt, cw, pressure_.data(), porosity_.data(), core_pressure_.data(),
                                  core_porosity_.data(), grains.radius.data() + k0, grain_force_.data() + k0);
      continue;
    }
    for (std::size_t l = 0; l < lanes; ++l) {
      Vec3 grad{};
      double nloc = 0;
      for (int m = 0; m < 8; ++m) {
        const double p = pressure_[wt.cell[m][l]];
        grad += Vec3{wt.grad[0][m][l], wt.grad[1][m][l], wt.grad[2][m][l]} * p;
        nloc += wt.w[m][l] * porosity_[wt.cell[m][l]];
      }
      if (wt.core_lanes >> l & 1)
        for (int kk = 0; kk < 2; ++kk) {
          const double p = core_pressure_[cw.layer[kk][l]];
          grad += Vec3{cw.grad[0][kk][l], cw.grad[1][kk][l], cw.grad[2][kk][l]} * p;
          nloc += cw.w[kk][l] * core_porosity_[cw.layer[kk][l]];
        }
      const double r = grains.radius[k0 + l];
      const double vol = 4.0 / 3.0 * kPi * r * r * r;
      grain_force_[k0 + l] = grad * (-vol / (1 - nloc));
    }
  }
}

double PoreFluid::mean_pressure() const {
  double s = 0, v = 0;
  for (std::size_t c = 0; c < cells(); ++c) {
    s += pressure_[c] * void_volume_[c];
    v += void_volume_[c];
  }
  return v > 0 ? s / v : 0;
}

double PoreFluid::pressure_at(const Vec3& p) const {
  std::vector<double> core;
  core_means(pressure_, core);
  return interpolate(grid(), p, core);
}

double PoreFluid::interpolate(const Grid& f, const Vec3& p, const std::vector<double>& core) const {
  WeightBlock wt;
  CoreBlock cw;
  weights(f, p, wt, 0, cw);
  double s = 0;
  for (int m = 0; m < 8; ++m) s += wt.w[m][0] * pressure_[wt.cell[m][0]];
  if (wt.core_lanes & 1)
    for (int kk = 0; kk < 2; ++kk) s += cw.w[kk][0] * core[cw.layer[kk][0]];
  return s;
}

double PoreFluid::centre_pressure() const {
  if (!domain_.cylinder)
    return pressure_at(
        {0.5 * (domain_.x0 + domain_.x1), 0.5 * (domain_.y0 + domain_.y1), 0.5 * (domain_.z0 + domain_.z1)});
  // On the axis: the inner ring's mean at mid-height (of the middle layer, or the two beside it).
  std::vector<double> core;
  core_means(pressure_, core);
  const std::size_t k = static_cast<std::size_t>(s_.n3 / 2);
  return s_.n3 % 2 == 1 ? core[k] : 0.5 * (core[k] + core[k - 1]);
}

double PoreFluid::max_pressure() const { return *std::max_element(pressure_.begin(), pressure_.end()); }
double PoreFluid::min_pressure() const { return *std::min_element(pressure_.begin(), pressure_.end()); }

double PoreFluid::bottom_pressure() const {
  if (s_.drained_bottom) return 0;
  double s = 0;
  for (int j = 0; j < s_.n2; ++j)
    for (int i = 0; i < s_.n1; ++i) s += pressure_[index(i, j, 0)];
  return s / (s_.n1 * s_.n2);
}

double PoreFluid::top_pressure() const {
  if (s_.drained_top) return 0;
  double s = 0;
  for (int j = 0; j < s_.n2; ++j)
    for (int i = 0; i < s_.n1; ++i) s += pressure_[index(i, j, s_.n3 - 1)];
  return s / (s_.n1 * s_.n2);
}

double PoreFluid::base_pressure() const {
  double s = 0;
  for (int j = 0; j < s_.n2; ++j)
    for (int i = 0; i < s_.n1; ++i) s += pressure_[index(i, j, 0)];
  return s / (s_.n1 * s_.n2);
}

double PoreFluid::lateral_pressure() const {
  if (s_.drained_lateral) return 0;
  double s = 0;
  int count = 0;
  for (int k = 0; k < s_.n3; ++k)
    for (int j = 0; j < s_.n2; ++j)
      for (int i = 0; i < s_.n1; ++i) {
        const bool outer = domain_.cylinder ? i == s_.n1 - 1 : (i == 0 || i == s_.n1 - 1 || j == 0 || j == s_.n2 - 1);
        if (!outer) continue;
        s += pressure_[index(i, j, k)];
        ++count;
      }
  return count ? s / count : 0;
}

std::vector<double> PoreFluid::grain_pressures(const Grains& g) const {
  std::vector<double> p(g.size());
  const Grid f = grid();
  std::vector<double> core;
  core_means(pressure_, core);
  for (std::size_t k = 0; k < g.size(); ++k) p[k] = interpolate(f, g.position[k], core);
  return p;
}

double PoreFluid::fluid_mass() const {
  double m = 0;
  for (std::size_t c = 0; c < cells(); ++c)
    m += (void_volume_[c] - vapour_[c]) * (1 + pressure_[c] / s_.bulk_modulus_pa);
  return m;
}

double PoreFluid::vapour_volume() const {
  double v = 0;
  for (double x : vapour_) v += x;
  return v;
}

int PoreFluid::cavitated_cells() const {
  return static_cast<int>(std::count_if(vapour_.begin(), vapour_.end(), [](double v) { return v > 0; }));
}

double PoreFluid::mass_error() const {
  return initial_mass_ > 0 ? std::abs(fluid_mass() + drained_volume_ - initial_mass_) / initial_mass_ : 0;
}

double PoreFluid::undrained_stiffness_per_volume() const {
  const std::size_t n = cells();
  double h;
  if (domain_.cylinder) {
    const double R = domain_.radius, H = domain_.z1 - domain_.z0;
    const double ring = R * (1 - std::sqrt((s_.n1 - 0.5) / s_.n1)) * 2;  // the outer ring's width
    // The angular gradient is faded out within the inner half-ring: the narrowest arc is at its edge.
    h = std::min({ring, H / s_.n3, 2 * kPi * R * std::sqrt(0.5 / s_.n1) / s_.n2});
  } else {
    h = std::min({(domain_.x1 - domain_.x0) / s_.n1, (domain_.y1 - domain_.y0) / s_.n2, (domain_.z1 - domain_.z0) / s_.n3});
  }
  double n_min = 1;
  for (std::size_t c = 0; c < n; ++c) n_min = std::min(n_min, porosity_[c]);
  // The cell's grains moving by x together shift V_s x / h of solid into the next cell; the
  // pressure answers with K_f / V_v times that, and its gradient pushes back on V_s / (1 - n):
  // a grid wave of speed sqrt(K_f / (n rho)); the shortest wavelength (2 h) gives 4 K_f / (n h^2).
  return 4 * s_.bulk_modulus_pa / (n_min * h * h);
}

double PoreFluid::drainage_time_s() const {
  std::vector<double> tsum(boundary_t_);
  for (std::size_t f = 0; f < face_a_.size(); ++f) {
    tsum[face_a_[f]] += face_t_[f];
    tsum[face_b_[f]] += face_t_[f];
  }
  double t = 0;
  for (std::size_t c = 0; c < cells(); ++c)
    t = std::max(t, tsum[c] > 0 ? void_volume_[c] / (s_.bulk_modulus_pa * tsum[c]) : 1e300);
  return t;
}

double PoreFluid::stiffness_per_volume(double dt) const {
  return undrained_stiffness_per_volume() / (1 + dt / drainage_time_s());
}

double PoreFluid::max_held_time_s(double grain_density) const {
  // t^2 kappa / (1 + t / t_d) = c^2 rho: kappa t^2 - (c^2 rho / t_d) t - c^2 rho = 0.
  const double kappa = undrained_stiffness_per_volume(), td = drainage_time_s();
  const double a = kHeldForceLimit * kHeldForceLimit * grain_density, b = a / td;
  return (b + std::sqrt(b * b + 4 * kappa * a)) / (2 * kappa);
}

double PoreFluid::mean_permeability() const {
  double s = 0, v = 0;
  for (std::size_t c = 0; c < cells(); ++c) {
    s += permeability(porosity_[c]) * void_volume_[c];
    v += void_volume_[c];
  }
  return v > 0 ? s / v : 0;
}

double PoreFluid::sealed_volume_stiffness() const {
  double vv = 0;
  for (double v : void_volume_) vv += v;
  return s_.bulk_modulus_pa / vv;
}

void PoreFluid::set_pressure(double p) {
  std::fill(pressure_.begin(), pressure_.end(), p);
  std::fill(vapour_.begin(), vapour_.end(), 0.0);
  initial_mass_ = fluid_mass();
  drained_volume_ = 0;
}

}  // namespace vgl::engine
