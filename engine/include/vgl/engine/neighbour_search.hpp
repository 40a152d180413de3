#pragma once
#include "vgl/engine/grains.hpp"
#include "vgl/engine/pair_list.hpp"

namespace vgl::engine {

struct PairFeatures {
  bool rolling = false;  // keep rolling moments
  bool bonds = false;    // keep bond flags (bonded pairs survive beyond the skin)
};

// Builds the candidate pairs (|x_i - x_j| < r_i + r_j + skin) with a cell grid in O(N), sorted
// by (i, j), and carries the history of `old` over by pair key.
void build_pair_list(const Grains& grains, double skin, PairFeatures features, const PairList& old,
                     PairList& out);

}  // namespace vgl::engine
