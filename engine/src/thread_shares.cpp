#include "vgl/engine/thread_shares.hpp"

#include <algorithm>
#include <cmath>

namespace vgl::engine {

namespace {
// A share stays within this factor of an equal one either way: one bad window (a thread
// descheduled for a while) cannot hand a thread all the work.
constexpr double kMostShareOverEqual = 1.5;
}  // namespace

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
  const double equal = 1.0 / static_cast<double>(nt);
  std::vector<double> share(nt);
  double sum = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const double target = speed[t] / total;
    share[t] = std::clamp(0.5 * (start_[t + 1] - start_[t]) + 0.5 * target, equal / kMostShareOverEqual,
                          equal * kMostShareOverEqual);
    sum += share[t];
  }
  for (std::size_t t = 0; t < nt; ++t) start_[t + 1] = start_[t] + share[t] / sum;
  start_[nt] = 1.0;
}

}  // namespace vgl::engine
