#pragma once
// The up-front cost estimate of a test (particles x steps), in one place so it can be retuned
// against the engine's measured cost (cost.particle_steps_per_s of finished tests).
#include <cstdint>
#include <optional>
#include <string>

#include "vgl/lab/request.hpp"

namespace vgl::server {

struct RunEstimate {
  std::int64_t particles = 0;
  std::int64_t steps = 0;
  double particle_steps = 0;
  double seconds = 0;  // on one engine thread
};

struct RunLimits {
  std::int64_t max_particles = 100000;
  double max_estimated_s = 2 * 3600.0;
};

RunEstimate estimate_run(const lab::TestRequest& request);
// Why the request is refused (422), or nothing when it is within the limits.
std::optional<std::string> refusal(const RunEstimate& estimate, const RunLimits& limits);

}  // namespace vgl::server
