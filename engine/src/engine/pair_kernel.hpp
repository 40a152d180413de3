#pragma once
// Internal to the engine: the arguments of the pair-force stage, shared by the scalar kernels
// (scene.cpp) and the AVX-512 kernel of the common case (pair_kernel_avx512.cpp).
#include <cstdint>
#include <vector>

#include "vgl/engine/contact_law.hpp"
#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"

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

// True where this CPU runs the AVX-512 kernel (F, VL, BW, DQ); checked once.
bool cpu_has_avx512();

// The linear contact with Coulomb slip and no bond, rolling or viscous term, eight pairs at a
// time, on pairs [8 block_begin, 8 block_end). It computes bitwise what the scalar kernel
// computes: the same operations in the same order, lane by lane (IEEE sqrt and division are
// exact in both, and neither contracts to a fused multiply-add). With scatter it also adds
// each touching pair's force and n x F^s into the grains, in pair order as the scalar kernel.
void linear_pair_blocks_avx512(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                               bool scatter);

}  // namespace vgl::engine::detail
