#pragma once
// Internal to the engine: what the step's scalar stages (scene.cpp) share with their AVX-512
// versions (pair_kernel_avx512.cpp, integrate_avx512.cpp) and AVX2 versions (pair_kernel_avx2.cpp,
// integrate_avx2.cpp).
#include <cstdint>
#include <vector>

#include "vgl/engine/contact_law.hpp"
#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"
#include "vgl/engine/pore_fluid.hpp"

namespace vgl::engine::detail {

struct PairKernelArgs {
  Grains& g;
  const ContactLaw& law;
  PairList& p;
  std::vector<Vec3>& torque;  // scatter only: per grain, the sum of n x F^s
  Vec3 gravity;
  double dt;
  bool parallel;
};

// True where this CPU runs the AVX-512 kernel (F, VL, BW, DQ), the AVX2 one; checked once.
bool cpu_has_avx512();
bool cpu_has_avx2();

// The vector pair kernels gather the radius by a signed 32-bit grain index: beyond this (well
// under 2^31), the scalar kernel.
constexpr std::size_t kMaxVectorGrains = 700'000'000;

// The linear contact with Coulomb slip, with contact bonds or without (`bonds`: the pair list's
// bond flags are read and broken ones cleared), no rolling or viscous term, eight pairs at a
// time, on pairs [8 block_begin, 8 block_end). It computes bitwise what the scalar kernel
// computes: the same operations in the same order, lane by lane (IEEE sqrt and division are
// exact in both, and neither contracts to a fused multiply-add). With scatter it also adds
// each touching pair's force and n x F^s into the grains, in pair order as the scalar kernel.
// Returns the number of bonds broken.
std::uint64_t linear_pair_blocks_avx512(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                        bool scatter, bool bonds);
// The same, four pairs at a time with AVX2 (each block of eight as two halves): the same bits.
std::uint64_t linear_pair_blocks_avx2(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                      bool scatter, bool bonds);

// Sums the integration stage returns (its guards' inputs).
struct IntegrateSums {
  double max_displacement2 = 0;  // largest squared displacement since the last neighbour build
  int non_finite = 0;            // grains whose position or spin is NaN or infinite
  double gravity_power = 0;      // sum of m g . v, W
};

// Local damping and the central-difference update of grains [8 block_begin, 8 block_end),
// bitwise the scalar loop's (scene.cpp, integrate); its sums are added to `sums` in grain order.
void integrate_blocks_avx512(Grains& g, const Vec3* position_at_build, double alpha, double dt, const Vec3& gravity,
                             std::int64_t block_begin, std::int64_t block_end, IntegrateSums& sums);
void integrate_blocks_avx2(Grains& g, const Vec3* position_at_build, double alpha, double dt, const Vec3& gravity,
                           std::int64_t block_begin, std::int64_t block_end, IntegrateSums& sums);

// The pore fluid's trilinear weights of eight grains (positions[0..8)), lane by lane the bits
// of PoreFluid::weights (engine/src/pore_fluid.cpp); and those grains' fluid forces from them,
// the bits of PoreFluid::update's force loop. AVX-512 only (elsewhere the scalar loops run).
void fluid_weights_avx512(const fluid_detail::Grid& grid, const Vec3* positions, fluid_detail::WeightBlock& out,
                          fluid_detail::CoreBlock& core);
void fluid_forces_avx512(const fluid_detail::WeightBlock& w, const fluid_detail::CoreBlock& core, const double* pressure,
                         const double* porosity, const double* core_pressure, const double* core_porosity,
                         const double* radius, Vec3* force);

// The widest of the two this CPU has (VectorIsa, scene.hpp), on blocks of eight.
std::uint64_t linear_pair_blocks(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end, bool scatter,
                                 bool bonds);
void integrate_blocks(Grains& g, const Vec3* position_at_build, double alpha, double dt, const Vec3& gravity,
                      std::int64_t block_begin, std::int64_t block_end, IntegrateSums& sums);

}  // namespace vgl::engine::detail
