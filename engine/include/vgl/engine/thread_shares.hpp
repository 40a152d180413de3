#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace vgl::engine {

// How one pass of a step divides its units (pairs, grains) among the threads: contiguous shares,
// moved every few steps toward what each thread measured itself doing. The shares decide only
// which thread computes what, never a result: forces, positions and the walls' sums add in
// orders the shares do not change (only the energy guard's work sums add the threads' parts,
// so their last bits follow the split). A shared host runs one core slower than the other for minutes at a time, and the
// halves of a specimen do not cost alike: with equal counts the threads of the 10,000-grain
// coupled test waited for each other 0.7-1.1 s in 11 (docs/benchmarks.md, "Session 16").
class ThreadShares {
 public:
  // The first unit of thread t's share of `units` units among nt threads, a multiple of `align`;
  // begin(nt, ...) is `units`. Read inside a parallel region; the shares change only in rebalance.
  std::int64_t begin(std::size_t t, std::size_t nt, std::int64_t units, std::int64_t align) const;
  // Thread t's time on its share of this step (each thread its own, on its own cache line).
  void record(std::size_t t, double seconds, std::int64_t units) {
    clocks_[t].seconds += seconds;
    clocks_[t].units += units;
  }
  // Before a region on nt threads (one thread): room for each thread's record.
  void prepare(std::size_t nt);
  // After the region (one thread): every kWindowSteps steps, each share moves halfway to where
  // the measured speeds say the threads would finish together, then within kMostShareOverEqual
  // of an equal share either way.
  void rebalance(std::size_t nt);
  // Thread t's share now (a fraction; equal shares where nothing was measured yet).
  double share(std::size_t t, std::size_t nt) const;

  static constexpr int kWindowSteps = 32;
  // A share stays within this factor of an equal one: one bad window (a thread descheduled for
  // a while) cannot hand a thread all the work.
  static constexpr double kMostShareOverEqual = 1.5;

 private:
  struct alignas(64) Clock {
    double seconds = 0;
    std::int64_t units = 0;
  };
  std::vector<double> start_;  // thread t's share starts at start_[t] of the work; start_[nt] = 1
  std::vector<Clock> clocks_;
  int steps_ = 0;
};

}  // namespace vgl::engine
