#pragma once
// The pore fluid (docs/model.md section 3): cells that deform with the specimen, pressure from
// pore compression, Darcy flow between face neighbours, fluid forces on grains.
//
// The grid lives in coordinates scaled by the current boundary: (x, y, z) over the box for a
// cuboid, (rho^2 / R^2, theta, z / H) for a cylinder (equal-area rings), so every cell has the
// same volume and the grid follows the specimen as the walls move.
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <cstdint>
#include <vector>

#include "vgl/engine/grains.hpp"

namespace vgl::engine {

namespace fluid_detail {
// Eight grains' trilinear (cloud-in-cell) cells, weights and the weights' gradients, corner by
// corner: [corner][grain of the eight], so that a vector kernel stores whole rows.
struct WeightBlock {
  std::uint32_t cell[8][8];
  double w[8][8];
  double grad[3][8][8];  // d(weight)/d(x, y, z)
  std::uint8_t core_lanes = 0;  // the grains (bit per lane) with a share in the axis core (CoreBlock)
};
// A cylinder's inner-ring sectors meet at the axis, where a grain's angle, and so its sector,
// is undefined: a grain passing near the axis would jump between sectors in one step (a cell's
// void by a whole grain, MPa of pressure with real water). Within the fade radius a grain's
// weight is blended, from its sectors at the fade radius to all the inner ring's sectors
// equally on the axis, layer by layer: the weights continuous, their gradients bounded.
struct CoreBlock {
  std::uint32_t layer[2][8];  // each grain's two layers of cells
  double w[2][8];             // its weight spread equally over the inner ring's sectors of each
  double grad[3][2][8];       // d(w)/d(x, y, z)
};
// The grid and the current boundary as the weights need them, taken once per spreading.
struct Grid {
  bool cylinder = false;
  int n1 = 1, n2 = 1, n3 = 1;
  bool drained_bottom = false, drained_top = false, drained_lateral = false;
  double z0 = 0, height = 1, dwz = 1;        // dwz: d(cell coordinate)/dz
  double r2 = 0, two_n1 = 0, rho_fade2 = 0;  // cylinder
  double x0 = 0, y0 = 0, lx = 1, ly = 1, dux = 1, dvy = 1;  // cuboid
};
}  // namespace fluid_detail

// The current boundary of the specimen, from the walls.
struct FluidDomain {
  bool cylinder = false;
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // cuboid
  double radius = 0;                      // cylinder (axis at x = y = 0)
  double z0 = 0, z1 = 0;
  double volume() const;
};

struct PoreFluidSettings {
  double bulk_modulus_pa = 2.2e9;
  double viscosity_pa_s = 1e-3;
  double kozeny_carman_factor = 1.0;
  double permeability_m2 = 0;   // > 0: a constant intrinsic permeability instead of Kozeny-Carman
  double grain_diameter_m = 0;  // representative d for Kozeny-Carman
  int n1 = 2, n2 = 2, n3 = 2;   // cells: cuboid nx, ny, nz; cylinder n_rings, n_sectors, nz
  bool drained_bottom = false, drained_top = false, drained_lateral = false;
  bool implicit = true;
  // Cavitation: the excess pressure cannot fall below this (vapour pressure less atmospheric
  // and back pressure, Pa); below it the cell holds vapour instead. -inf: no limit.
  double min_pressure_pa = -1e300;
  // Each grain carries its pore water (n / (1 - n) of its volume) across the moving cell faces (the
  // grid follows the walls, not the grains). Without it a cell the skeleton slides through sees its
  // void change by n times the grid's strain: tests/test_fluid.cpp, Terzaghi's own skeleton motion.
  bool advect_with_grains = true;
};

class PoreFluid {
 public:
  PoreFluid(const PoreFluidSettings& settings, const FluidDomain& domain, const Grains& grains);

  // One fluid step over dt: void volumes from the grains and the boundary, then the pressure
  // (backward Euler, or explicit sub-steps within the stability limit), then the forces.
  void update(const Grains& grains, const FluidDomain& domain, double dt);
  // The fluid force on each grain from the last update (what Scene::held_forces holds).
  const std::vector<Vec3>& grain_forces() const { return grain_force_; }
  // The same forces moved into `into` (a Scene's held_forces) without a copy; what `into` held
  // becomes the fluid's buffer, and grain_forces() is empty until the next update.
  void move_grain_forces(std::vector<Vec3>& into) {
    into.swap(grain_force_);
    grain_force_.clear();
  }

  std::size_t cells() const { return pressure_.size(); }
  const std::vector<double>& pressure() const { return pressure_; }
  const std::vector<double>& porosity() const { return porosity_; }
  double mean_pressure() const;    // void-volume weighted, Pa (excess over the back pressure)
  double centre_pressure() const;  // interpolated at the specimen's centre
  double max_pressure() const;
  double min_pressure() const;  // the lowest cell (where cavitation starts)
  // Pore pressure acting on a boundary: 0 where drained, else the mean of the adjacent cells.
  double bottom_pressure() const;
  double top_pressure() const;
  double lateral_pressure() const;
  double base_pressure() const;  // the mean of the cells on the bottom platen, drained or not
  double pressure_at(const Vec3& p) const;
  std::vector<double> grain_pressures(const Grains& grains) const;

  // Fluid mass sum V_v (1 + P / K_f), and its relative drift from the start (sealed specimens).
  double fluid_mass() const;
  double mass_error() const;
  // Fluid let out through the drained boundaries (m^3 at reference density) since the start.
  double drained_volume() const { return drained_volume_; }
  // Vapour in the pores (m^3) and the number of cells holding some (cavitation).
  double vapour_volume() const;
  int cavitated_cells() const;

  // The fluid's stiffness against the grains of a cell moving together (its stiffest mode), per
  // unit grain volume (N/m per m^3), undrained: 4 K_f / (n h^2), h the shortest cell dimension.
  double undrained_stiffness_per_volume() const;
  // The slowest cell's drainage time V_v / (K_f sum T) (s): a fluid step much longer drains.
  double drainage_time_s() const;
  // The stiffness the implicit fluid step of length dt presents: undrained / (1 + dt / t_drain).
  double stiffness_per_volume(double dt) const;
  // The longest time the fluid forces may be held between fluid steps: a force held over t
  // against a stiffness kappa(t) on grains of density rho is stable (with the local damping)
  // while t^2 kappa(t) / rho <= kHeldForceLimit^2.
  double max_held_time_s(double grain_density) const;
  static constexpr double kHeldForceLimit = 0.5;
  double mean_permeability() const;  // m^2, void-weighted
  // Stiffness against a uniform change of the specimen's volume, dP/dV (Pa/m^3), sealed.
  double sealed_volume_stiffness() const;

  int last_substeps() const { return last_substeps_; }
  void set_pressure(double p);  // uniform excess pressure (tests: an initial condition)

 private:
  using WeightBlock = fluid_detail::WeightBlock;
  using Grid = fluid_detail::Grid;
  using CoreBlock = fluid_detail::CoreBlock;
  Grid grid() const;
  // Lane `lane` of `out`: the point's 8 cells, weights and gradients (the vector kernels' bits);
  // within a cylinder's fade radius also its axis core share into `core`, and the lane's bit set.
  void weights(const Grid& f, const Vec3& p, WeightBlock& out, int lane, CoreBlock& core) const;
  // The inner ring's mean of a per-cell field, per layer (what a core share sees).
  void core_means(const std::vector<double>& field, std::vector<double>& out) const;
  // The pressure at p from its weights, with the inner ring's per-layer means `core`.
  double interpolate(const Grid& f, const Vec3& p, const std::vector<double>& core) const;
  // The solid volume per cell from the grains' new weights; with `moved`, also the water the
  // grains carried from their last weights to the new ones, per cell (m^3 at reference density).
  void spread_solid(const Grains& grains, std::vector<double>* moved = nullptr);
  void assemble_transmissibility();
  double permeability(double n) const;

  PoreFluidSettings s_;
  FluidDomain domain_;
  std::vector<double> pressure_, porosity_, void_volume_, solid_volume_;
  std::vector<double> vapour_;  // per cell, m^3 (cavitation)
  std::vector<Vec3> grain_force_;
  std::vector<WeightBlock> grain_weights_;  // of the last spreading (eight grains a block), reused for the forces
  std::vector<WeightBlock> next_weights_;   // the spreading's scratch for the new weights
  std::vector<CoreBlock> core_, next_core_;  // per block, read only where a lane's core bit is set
  std::vector<double> core_porosity_, core_pressure_;  // per layer, the inner ring's means
  std::vector<double> carried_;           // per grain, the water it carried in the last spreading
  std::size_t weighted_grains_ = 0;      // the grains the held weights are of
  std::vector<double> block_solid_, block_moved_;  // the spreading's sums per block of grains
  std::vector<double> row_sum_;                     // and their sum
  std::vector<double> moved_water_;                // per cell, of the last update
  // Face transmissibilities k A / (mu L): neighbours (a < b), and boundary faces to drained sides.
  std::vector<std::uint32_t> face_a_, face_b_;
  std::vector<int> face_dir_;
  std::vector<double> face_t_;
  std::vector<double> boundary_t_;  // per cell, to the drained boundaries
  Eigen::SparseMatrix<double> matrix_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver_;
  bool pattern_ready_ = false;
  double initial_mass_ = 0;
  double drained_volume_ = 0;
  int last_substeps_ = 1;

  std::uint32_t index(int i, int j, int k) const { return static_cast<std::uint32_t>((k * s_.n2 + j) * s_.n1 + i); }
};

}  // namespace vgl::engine
