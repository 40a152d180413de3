#pragma once
// The vector kernels this CPU runs (AVX2, and AVX-512 where it has both), each to be compared
// with the scalar kernel; a guard that lifts the limit a test set.
#include <vector>

#include "vgl/engine/scene.hpp"

namespace vgl::test {

inline std::vector<vgl::engine::VectorIsa> vector_isas_here() {
  using vgl::engine::VectorIsa;
  std::vector<VectorIsa> isas;
  for (VectorIsa isa : {VectorIsa::avx2, VectorIsa::avx512}) {
    vgl::engine::limit_vector_isa(isa);
    if (vgl::engine::vector_isa() == isa) isas.push_back(isa);
  }
  vgl::engine::limit_vector_isa(VectorIsa::avx512);
  return isas;
}

struct VectorIsaLimit {
  explicit VectorIsaLimit(vgl::engine::VectorIsa widest) { vgl::engine::limit_vector_isa(widest); }
  ~VectorIsaLimit() { vgl::engine::limit_vector_isa(vgl::engine::VectorIsa::avx512); }
  VectorIsaLimit(const VectorIsaLimit&) = delete;
  VectorIsaLimit& operator=(const VectorIsaLimit&) = delete;
};

}  // namespace vgl::test
