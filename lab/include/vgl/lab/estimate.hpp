#pragma once
// The up-front run-time estimate of a test, per phase: the steps each phase takes, predicted
// from the request, times what a particle-step costs on this many threads. Used by `vgl
// validate`, result.json (cost.estimate beside the measured cost) and the server (dry runs,
// queue refusals). Its constants are measured: `bench/whole_test --fit` refits them
// (docs/benchmarks.md, "Whole tests: where the time goes").
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string_view>

#include "vgl/lab/request.hpp"

namespace vgl::lab {

struct PhaseEstimate {
  double steps = 0;    // for b_check: steps of the specimen's size that cost the same
  double seconds = 0;
};

// What the specimen cache already holds towards a request's specimen when it is estimated (a
// repeat, or a series that measured this grain set's range before): what the preparation will
// not make again. Read from the cache by known_preparation() (lab/specimen.hpp).
enum class PreparationKnown {
  nothing,      // every specimen made
  range,        // the range's ends at this stress (e_min, e_max): not made again
  friction,     // a preparation friction that reached the target: that one specimen remade
  densest_end,  // ... the densest end's (no friction): remade as that end, in full
  loosest_end,  // ... the loosest end's
  specimen,     // the specimen itself: restored, nothing made
};
std::string_view name_of(PreparationKnown known);

// Whether the specimen's state needs the grain set's range first (a relative density, unless a
// preparation friction is given): the densest packing (no friction), which compacts slowly, and
// the loosest, both consolidated in full (lab/src/specimen.cpp).
bool needs_range(const SpecimenSpec& specimen);

struct RunEstimate {
  std::int64_t particles = 0;
  int threads = 1;
  double time_step_s = 0;     // shearing's
  double specimens_made = 0;  // by the preparation (a state search makes several)
  PhaseEstimate preparation;  // grown, consolidated: every specimen the preparation makes
  PhaseEstimate b_check;      // the pore fluid's setup: K_skel and M probes, the B check
  PhaseEstimate shearing;
  std::int64_t steps = 0;     // the whole test
  double particle_steps = 0;  // the whole test
  double seconds = 0;         // the whole test, on `threads` engine threads of an idle machine
  // A cyclic test that stops at liquefaction (r_u or a double amplitude) ends where no request
  // foretells: the cycles to it scatter 15 to more than 60 between seeds at the same CSR and
  // D_r (bench/liquefaction_cycles.py). Its estimate is then all the cycles: an upper bound.
  bool upper_bound = false;
  // The span the test may take: what the request does not foretell, a state search's trials
  // and its range ends' creep (their steps scatter between seeds from 0.4x to 2x of the
  // estimate's: bench/preparation_scatter.py) and a cyclic test's stop (from its first cycle to
  // the last), and the cost model's error on the tables' machine (0.85-1.2, with its noise).
  // For a cyclic test the most is that error over its upper bound: above `seconds`.
  double seconds_least = 0, seconds_most = 0;
  double preparation_steps_least = 0, preparation_steps_most = 0;
  double machine_factor = 1;  // this CPU's speed probe over the cost tables' machine (in seconds)
  int probe_threads = 1;      // the threads of that probe: the test's where its steps run on several
  PreparationKnown known = PreparationKnown::nothing;  // what the cache held (the preparation left out)
};

// The preparation's span over its estimate: preparation_steps_least and _most over its steps
// (1 and 1 where it makes nothing).
struct PreparationSpan {
  double least = 1, most = 1;
};
PreparationSpan preparation_span(const RunEstimate& estimate);

// The estimate of the work a finished test did: its shearing cut to the share of the shearing
// time it ran (a cyclic test stopped at liquefaction), the rest as estimated. What a run's
// measured time is compared with (result.json's cost.estimate.seconds_for_work_done, the
// server's calibration).
double seconds_for_work_done(const RunEstimate& estimate, double shearing_fraction_done);

// The speed probe: seconds per particle-step of a fixed scene on this CPU: on one thread a
// 3,136-grain lattice (about 50 ms of CPU, 130 ms of wall time); on several, a 9,996-grain one
// on that many threads with the process's waits (about 150 ms of wall time).
// machine_speed_factor(threads) is its ratio to the cost tables' machine (for several threads:
// times threads / 2, over the two-thread reference of the same waits), held in [0.25, 4] (4 x
// threads / 2 beyond two threads) and taken once a process for each thread count; every estimate's seconds carry the factor of the
// threads its steps run on. VGL_ESTIMATE_PROBE=off skips the probe (factor 1: the tables as
// they are).
double probe_seconds_per_particle_step(int threads = 1);
double machine_speed_factor(int threads = 1);

// threads: the engine threads the test runs on (vgl run --threads); at least 1.
// with_speed_probe false: the tables' seconds as they are (machine_factor 1), for shares of the
// whole that the factor would not change (a run's progress), without waiting for the probe.
// known: what the specimen cache holds for this request (the preparation it saves).
RunEstimate estimate_run(const TestRequest& request, int threads = 1, bool with_speed_probe = true,
                         PreparationKnown known = PreparationKnown::nothing);

nlohmann::json to_json(const RunEstimate& estimate);
// With the work a finished test did (seconds_for_work_done).
nlohmann::json to_json(const RunEstimate& estimate, double shearing_fraction_done);

}  // namespace vgl::lab
