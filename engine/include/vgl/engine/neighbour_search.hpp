#pragma once
#include <cstdint>
#include <utility>
#include <vector>

#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"

namespace vgl::engine {

struct PairFeatures {
  bool rolling = false;  // keep rolling moments
  bool bonds = false;    // keep bond flags (bonded pairs survive beyond the skin)
};

// The buffers of a build, kept by a scene: once the sizes settle a rebuild allocates nothing
// (fresh pages were a visible part of a large step: docs/design.md).
struct NeighbourScratch {
  std::vector<std::uint32_t> cell_start, cell_sorted, cell_of, fill;
  std::vector<std::vector<std::uint32_t>> per_thread;                                 // candidates found by each thread
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> lost_per_thread;  // bonds each thread lost
};

// Builds the candidate pairs (|x_i - x_j| < r_i + r_j + skin) with a cell grid in O(N), sorted
// by (i, j), and carries the history of `old` over by pair key.
void build_pair_list(const Grains& grains, double skin, PairFeatures features, const PairList& old, PairList& out,
                     NeighbourScratch& scratch);
inline void build_pair_list(const Grains& grains, double skin, PairFeatures features, const PairList& old,
                            PairList& out) {
  NeighbourScratch scratch;
  build_pair_list(grains, skin, features, old, out, scratch);
}

}  // namespace vgl::engine
