#include "vgl/engine/neighbour_search.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

namespace vgl::engine {

namespace {

// Grows a buffer with an eighth to spare, so that a size that creeps up by a few does not
// reallocate (and touch fresh pages) at every build; then sets it to n copies of value.
template <class T>
void assign_with_headroom(std::vector<T>& v, std::size_t n, const T& value) {
  if (v.capacity() < n) v.reserve(n + n / 8);
  v.assign(n, value);
}

// The grid's geometry; its arrays live in the scratch (start per cell into sorted, the grain
// indices by cell, each grain's cell).
struct CellGrid {
  Vec3 origin;
  double inv_cell = 1;
  int nx = 1, ny = 1, nz = 1;
  std::vector<std::uint32_t>& start;
  std::vector<std::uint32_t>& sorted;
  std::vector<std::uint32_t>& cell_of;

  int clamp_index(double v, int n) const { return std::clamp(static_cast<int>(v * inv_cell), 0, n - 1); }
  std::uint32_t cell(const Vec3& p) const {
    const int cx = clamp_index(p.x - origin.x, nx), cy = clamp_index(p.y - origin.y, ny),
              cz = clamp_index(p.z - origin.z, nz);
    return static_cast<std::uint32_t>((cz * ny + cy) * nx + cx);
  }
};

CellGrid make_grid(const Grains& g, double skin, NeighbourScratch& scratch) {
  CellGrid grid{{}, 1, 1, 1, 1, scratch.cell_start, scratch.cell_sorted, scratch.cell_of};
  const std::size_t n = g.size();
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  double rmax = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3& p = g.position[k];
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
    rmax = std::max(rmax, g.radius[k]);
  }
  double cell = 2 * rmax + skin;
  // Bound the grid to a few cells per grain so a stray grain cannot blow up memory.
  const auto cells_for = [&](double c) {
    return (std::floor((hi.x - lo.x) / c) + 1) * (std::floor((hi.y - lo.y) / c) + 1) *
           (std::floor((hi.z - lo.z) / c) + 1);
  };
  while (cells_for(cell) > 4.0 * static_cast<double>(n) + 64) cell *= 1.5;
  grid.origin = lo;
  grid.inv_cell = 1.0 / cell;
  grid.nx = static_cast<int>(std::floor((hi.x - lo.x) / cell)) + 1;
  grid.ny = static_cast<int>(std::floor((hi.y - lo.y) / cell)) + 1;
  grid.nz = static_cast<int>(std::floor((hi.z - lo.z) / cell)) + 1;
  const std::size_t ncell = static_cast<std::size_t>(grid.nx) * grid.ny * grid.nz;
  assign_with_headroom(grid.start, ncell + 1, 0u);
  assign_with_headroom(grid.cell_of, n, 0u);
  for (std::size_t k = 0; k < n; ++k) {
    grid.cell_of[k] = grid.cell(g.position[k]);
    ++grid.start[grid.cell_of[k] + 1];
  }
  for (std::size_t c = 0; c < ncell; ++c) grid.start[c + 1] += grid.start[c];
  assign_with_headroom(grid.sorted, n, 0u);
  auto& fill = scratch.fill;
  fill.assign(grid.start.begin(), grid.start.end() - 1);
  for (std::size_t k = 0; k < n; ++k) grid.sorted[fill[grid.cell_of[k]]++] = static_cast<std::uint32_t>(k);
  return grid;
}

// Candidate j > i of each grain, rows in order of i, each row sorted.
void find_candidates(const Grains& g, const CellGrid& grid, double skin, std::vector<std::uint32_t>& row_start,
                     std::vector<std::uint32_t>& js, std::vector<std::vector<std::uint32_t>>& local) {
  const std::size_t n = g.size();
  assign_with_headroom(row_start, n + 1, 0u);
  const int nthreads = omp_get_max_threads();
  local.resize(static_cast<std::size_t>(nthreads));
#pragma omp parallel num_threads(nthreads)
  {
    const int t = omp_get_thread_num();
    const std::size_t chunk = (n + nthreads - 1) / nthreads;
    const std::size_t i0 = std::min(n, chunk * t), i1 = std::min(n, i0 + chunk);
    // The thread's row buffer, moved here for the loop and back after it: the vectors of
    // `local` sit side by side, and resizing them in place (twice a grain) made the cores fight
    // over the cache line of their sizes (x1.4 per grain on two threads).
    std::vector<std::uint32_t> out = std::move(local[static_cast<std::size_t>(t)]);
    out.clear();
    out.reserve((i1 - i0) * 8);
    for (std::size_t i = i0; i < i1; ++i) {
      const Vec3 pi = g.position[i];
      const double ri = g.radius[i];
      const std::uint32_t c = grid.cell_of[i];
      const int cx = static_cast<int>(c % grid.nx), cy = static_cast<int>((c / grid.nx) % grid.ny),
                cz = static_cast<int>(c / (grid.nx * grid.ny));
      const int x0 = std::max(cx - 1, 0), x1 = std::min(cx + 1, grid.nx - 1);
      // Room for every grain of the 27 cells, then each kept without a branch: whether j > i and
      // whether it is within reach are as likely as not, and a branch on them mispredicted
      // often enough to take most of the search's time.
      std::size_t room = 0;
      for (int z = std::max(cz - 1, 0); z <= std::min(cz + 1, grid.nz - 1); ++z)
        for (int y = std::max(cy - 1, 0); y <= std::min(cy + 1, grid.ny - 1); ++y) {
          const std::size_t row = (static_cast<std::size_t>(z) * grid.ny + y) * grid.nx;
          room += grid.start[row + x1 + 1] - grid.start[row + x0];
        }
      const std::size_t row0 = out.size();
      out.resize(row0 + room);
      std::uint32_t* kept = out.data() + row0;
      std::size_t count = 0;
      for (int z = std::max(cz - 1, 0); z <= std::min(cz + 1, grid.nz - 1); ++z)
        for (int y = std::max(cy - 1, 0); y <= std::min(cy + 1, grid.ny - 1); ++y) {
          // Cells x0..x1 of a row are contiguous in the grid, so are their grains in `sorted`.
          const std::size_t row = (static_cast<std::size_t>(z) * grid.ny + y) * grid.nx;
          for (std::uint32_t s = grid.start[row + x0]; s < grid.start[row + x1 + 1]; ++s) {
            const std::uint32_t j = grid.sorted[s];
            const double reach = ri + g.radius[j] + skin;
            kept[count] = j;
            count +=
                static_cast<std::size_t>(j > i) & static_cast<std::size_t>(norm2(g.position[j] - pi) < reach * reach);
          }
        }
      out.resize(row0 + count);
      std::sort(out.begin() + static_cast<std::ptrdiff_t>(row0), out.end());
      row_start[i + 1] = static_cast<std::uint32_t>(count);
    }
    local[static_cast<std::size_t>(t)] = std::move(out);
  }
  for (std::size_t i = 0; i < n; ++i) row_start[i + 1] += row_start[i];
  js.clear();
  if (js.capacity() < row_start[n]) js.reserve(row_start[n] + row_start[n] / 8);
  for (auto& v : local) js.insert(js.end(), v.begin(), v.end());
}

// Sizes a buffer to n with an eighth to spare, as assign_with_headroom, without writing it: the
// pass over the rows below writes every element.
template <class T>
void resize_with_headroom(std::vector<T>& v, std::size_t n) {
  if (v.capacity() < n) v.reserve(n + n / 8);
  v.resize(n);
}

// Every pair's i, its history from `old` where the pair was there (zero where it is new), and
// its per-step results zeroed; a bonded pair of `old` that is not in `out` goes to lost_bonds,
// in row order. Rows are independent: the threads take contiguous rows, their lost bonds are
// joined in thread order (so in row order).
void fill_rows(const PairList& old, PairList& out, PairFeatures features,
               std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>>& lost_per_thread,
               std::vector<std::pair<std::uint32_t, std::uint32_t>>& lost_bonds) {
  const std::size_t n = out.row_start.size() - 1;
  const std::size_t np = out.j.size();
  resize_with_headroom(out.i, np);
  resize_with_headroom(out.shear_force, np);
  resize_with_headroom(out.rolling_moment, features.rolling ? np : 0);
  resize_with_headroom(out.bonded, features.bonds ? np : 0);
  resize_with_headroom(out.active, np);  // the kernel writes an apart pair only when it was active
  resize_with_headroom(out.force, np);
  resize_with_headroom(out.n_cross_fs, np);
  resize_with_headroom(out.normal_force, np);
  const bool history = old.row_start.size() == n + 1;  // else the grain count changed: none to keep
  const bool old_rolling = old.rolling_moment.size() == old.size();
  const bool old_bonds = old.bonded.size() == old.size();
  const int nthreads = omp_get_max_threads();
  lost_per_thread.resize(static_cast<std::size_t>(nthreads));
  const std::int64_t rows = static_cast<std::int64_t>(n);
#pragma omp parallel num_threads(nthreads)
  {
    auto& lost = lost_per_thread[static_cast<std::size_t>(omp_get_thread_num())];
    lost.clear();
#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < rows; ++i) {
      const std::uint32_t b0 = out.row_start[i], be = out.row_start[i + 1];
      for (std::uint32_t b = b0; b < be; ++b) {
        out.i[b] = static_cast<std::uint32_t>(i);
        out.shear_force[b] = {};
        out.active[b] = 0;
        out.force[b] = {};
        out.n_cross_fs[b] = {};
        out.normal_force[b] = 0;
        if (features.rolling) out.rolling_moment[b] = {};
        if (features.bonds) out.bonded[b] = 0;
      }
      if (!history) continue;
      std::uint32_t a = old.row_start[i], ae = old.row_start[i + 1], b = b0;
      while (a < ae) {
        while (b < be && out.j[b] < old.j[a]) ++b;
        if (b < be && out.j[b] == old.j[a]) {
          out.shear_force[b] = old.shear_force[a];
          out.active[b] = old.active[a];
          if (features.rolling && old_rolling) out.rolling_moment[b] = old.rolling_moment[a];
          if (features.bonds && old_bonds) out.bonded[b] = old.bonded[a];
        } else if (features.bonds && old_bonds && old.bonded[a]) {
          lost.emplace_back(static_cast<std::uint32_t>(i), old.j[a]);
        }
        ++a;
      }
    }
  }
  for (const auto& lost : lost_per_thread) lost_bonds.insert(lost_bonds.end(), lost.begin(), lost.end());
}

// Per grain, the pairs where it is j, k ascending (where it is i, the pairs are its row).
void build_incidence(std::size_t n, PairList& p, std::vector<std::uint32_t>& fill) {
  assign_with_headroom(p.incident_start, n + 1, 0u);
  for (std::size_t k = 0; k < p.size(); ++k) ++p.incident_start[p.j[k] + 1];
  for (std::size_t g = 0; g < n; ++g) p.incident_start[g + 1] += p.incident_start[g];
  assign_with_headroom(p.incident, p.incident_start[n], 0u);
  fill.assign(p.incident_start.begin(), p.incident_start.end() - 1);
  for (std::size_t k = 0; k < p.size(); ++k) p.incident[fill[p.j[k]]++] = static_cast<std::uint32_t>(k);
}

}  // namespace

void build_pair_list(const Grains& grains, double skin, PairFeatures features, const PairList& old, PairList& out,
                     NeighbourScratch& scratch) {
  const std::size_t n = grains.size();
  if (n == 0) {
    out = PairList{};
    out.row_start.assign(1, 0);
    return;
  }
  // Every array of `out` is set below within its capacity: a scene builds into the same
  // buffers every time (no page faults).
  const CellGrid grid = make_grid(grains, skin, scratch);
  find_candidates(grains, grid, skin, out.row_start, out.j, scratch.per_thread);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> lost;
  fill_rows(old, out, features, scratch.lost_per_thread, lost);
  if (!lost.empty()) {
    // Rare path: bonded pairs stretched beyond the skin stay in the list until the bond breaks.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> all;
    all.reserve(out.size() + lost.size());
    for (std::size_t k = 0; k < out.size(); ++k) all.emplace_back(out.i[k], out.j[k]);
    all.insert(all.end(), lost.begin(), lost.end());
    std::sort(all.begin(), all.end());
    out.row_start.assign(n + 1, 0);
    out.j.clear();
    for (auto [a, b] : all) {
      ++out.row_start[a + 1];
      out.j.push_back(b);
    }
    for (std::size_t g = 0; g < n; ++g) out.row_start[g + 1] += out.row_start[g];
    lost.clear();
    fill_rows(old, out, features, scratch.lost_per_thread, lost);
  }
  build_incidence(n, out, scratch.fill);
}

}  // namespace vgl::engine
