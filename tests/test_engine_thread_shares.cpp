// The threads' shares of a pass (engine::ThreadShares): contiguous, aligned, covering every
// unit, moved toward the measured speeds within their bound. (That a run's bits do not depend on
// them: the one-, two- and three-thread runs of test_engine_scene.cpp, whose shares move as
// their threads' timing says.)
#include <catch2/catch.hpp>

#include <vector>

#include "vgl/engine/thread_shares.hpp"

using vgl::engine::ThreadShares;

namespace {
// One window of steps in which thread t did its share at speed[t] units a second.
void run_window(ThreadShares& s, std::size_t nt, std::int64_t units, const std::vector<double>& speed) {
  for (int k = 0; k < ThreadShares::kWindowSteps; ++k) {
    for (std::size_t t = 0; t < nt; ++t) {
      const std::int64_t share = s.begin(t + 1, nt, units, 1) - s.begin(t, nt, units, 1);
      s.record(t, static_cast<double>(share) / speed[t], share);
    }
    s.rebalance(nt);
  }
}
}  // namespace

TEST_CASE("thread shares cover every unit once, on aligned boundaries", "[engine][threads]") {
  ThreadShares s;
  s.prepare(3);
  s.rebalance(3);  // a first thread count: equal shares
  for (std::int64_t units : {0, 5, 64, 1000, 10'007}) {
    INFO("units " << units);
    CHECK(s.begin(0, 3, units, 8) == 0);
    CHECK(s.begin(3, 3, units, 8) == units);
    for (std::size_t t = 1; t < 3; ++t) {
      CHECK(s.begin(t, 3, units, 8) % 8 == 0);
      CHECK(s.begin(t, 3, units, 8) >= s.begin(t - 1, 3, units, 8));
      CHECK(s.begin(t, 3, units, 8) <= units);
    }
  }
  CHECK(s.share(1, 3) == Approx(1.0 / 3));
}

TEST_CASE("thread shares move to where the threads finish together, within 1.5x of equal", "[engine][threads]") {
  ThreadShares s;
  s.prepare(2);
  s.rebalance(2);
  // The second thread runs at 0.8 of the first: together they finish when it has 0.8 / 1.8.
  for (int w = 0; w < 12; ++w) run_window(s, 2, 100'000, {1e6, 0.8e6});
  CHECK(s.share(0, 2) == Approx(1.0 / 1.8).epsilon(0.01));
  CHECK(s.share(1, 2) == Approx(0.8 / 1.8).epsilon(0.01));
  // A thread all but stopped gets no less than an equal share over 1.5.
  for (int w = 0; w < 12; ++w) run_window(s, 2, 100'000, {1e6, 1e3});
  CHECK(s.share(1, 2) == Approx(0.5 / 1.5));
  CHECK(s.share(0, 2) + s.share(1, 2) == Approx(1.0));
  // A thread that measured nothing keeps the shares as they are.
  const double before = s.share(0, 2);
  for (int k = 0; k < ThreadShares::kWindowSteps; ++k) {
    s.record(0, 1e-3, 1000);
    s.rebalance(2);
  }
  CHECK(s.share(0, 2) == before);
  // Another thread count starts again from equal shares.
  s.prepare(4);
  s.rebalance(4);
  for (std::size_t t = 0; t < 4; ++t) CHECK(s.share(t, 4) == Approx(0.25));
}
