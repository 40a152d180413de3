#pragma once
// The up-front run-time estimate of a test, per phase: the steps each phase takes, predicted
// from the request, times what a particle-step costs on this many threads. Used by `vgl
// validate`, result.json (cost.estimate beside the measured cost) and the server (dry runs,
// queue refusals). Its constants are measured: `bench/whole_test --fit` refits them
// (docs/benchmarks.md, "Whole tests: where the time goes").
#include <nlohmann/json.hpp>

#include <cstdint>

#include "vgl/lab/request.hpp"

namespace vgl::lab {

struct PhaseEstimate {
  double steps = 0;    // for b_check: steps of the specimen's size that cost the same
  double seconds = 0;
};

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
};

// threads: the engine threads the test runs on (vgl run --threads); at least 1.
RunEstimate estimate_run(const TestRequest& request, int threads = 1);

nlohmann::json to_json(const RunEstimate& estimate);

}  // namespace vgl::lab
