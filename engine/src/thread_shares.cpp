#include "vgl/engine/thread_shares.hpp"

#include <algorithm>
#include <cmath>

namespace vgl::engine {

double ThreadShares::share(std::size_t t, std::size_t nt) const {
  if (start_.size() != nt + 1) return 1.0 / static_cast<double>(nt);
  return start_[t + 1] - start_[t];
}

std::int64_t ThreadShares::begin(std::size_t t, std::size_t nt, std::int64_t units, std::int64_t align) const {
  if (t == 0) return 0;
  if (t >= nt) return units;
  const double at = start_.size() == nt + 1 ? start_[t] : static_cast<double>(t) / static_cast<double>(nt);
  const std::int64_t aligned = align * std::llround(at * static_cast<double>(units) / static_cast<double>(align));
  return std::clamp<std::int64_t>(aligned, 0, units);
}

void ThreadShares::prepare(std::size_t nt) {
  if (clocks_.size() < nt) clocks_.resize(nt);
}

void ThreadShares::rebalance(std::size_t nt) {
  if (start_.size() != nt + 1) {  // a new thread count: equal shares, a fresh window
    start_.resize(nt + 1);
    for (std::size_t t = 0; t <= nt; ++t) start_[t] = static_cast<double>(t) / static_cast<double>(nt);
    for (Clock& c : clocks_) c = {};
    steps_ = 0;
    return;
  }
  if (++steps_ < kWindowSteps) return;
  steps_ = 0;
  // Each thread's speed, units a second; where one is unknown, keep the shares.
  std::vector<double> speed(nt);
  double total = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const Clock& c = clocks_[t];
    speed[t] = c.seconds > 0 && c.units > 0 ? static_cast<double>(c.units) / c.seconds : 0;
    total += speed[t];
  }
  for (Clock& c : clocks_) c = {};
  if (!(total > 0) || std::any_of(speed.begin(), speed.end(), [](double s) { return !(s > 0); })) return;
  // Halfway from the shares to the speeds' (both sum to 1), then within [equal / k, equal k]:
  // the nearest such shares that still sum to 1 (the same shift added to each, then clamped;
  // the shift found by bisection).
  const double equal = 1.0 / static_cast<double>(nt), lo = equal / kMostShareOverEqual,
               hi = equal * kMostShareOverEqual;
  std::vector<double> mixed(nt), share(nt);
  for (std::size_t t = 0; t < nt; ++t) mixed[t] = 0.5 * (start_[t + 1] - start_[t]) + 0.5 * speed[t] / total;
  const auto clamped_sum = [&](double shift) {
    double sum = 0;
    for (std::size_t t = 0; t < nt; ++t) sum += share[t] = std::clamp(mixed[t] + shift, lo, hi);
    return sum;
  };
  double below = -1, above = 1;  // clamped_sum(below) = nt lo < 1 < nt hi = clamped_sum(above)
  for (int k = 0; k < 60; ++k) {
    const double mid = 0.5 * (below + above);
    (clamped_sum(mid) < 1 ? below : above) = mid;
  }
  const double sum = clamped_sum(0.5 * (below + above));
  for (std::size_t t = 0; t < nt; ++t) start_[t + 1] = start_[t] + share[t] / sum;
  start_[nt] = 1.0;
}

}  // namespace vgl::engine
