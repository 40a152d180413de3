#pragma once
// What the server does with a test's up-front estimate (lab/estimate.hpp: the model, per phase,
// refitted by bench/whole_test --fit): its limits, its calibration against finished tests.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "vgl/lab/estimate.hpp"
#include "vgl/lab/request.hpp"

namespace vgl::server {

using lab::estimate_run;
using lab::RunEstimate;

// What one server accepts (vgl serve's --max-* flags).
struct RunLimits {
  std::int64_t max_particles = 100000;
  double max_estimated_s = 2 * 3600.0;          // one test
  double max_request_estimated_s = 8 * 3600.0;  // all tests of one request together
  std::size_t max_series_tests = 1000;          // tests in one request, a series or a sweep (413 above)
  std::size_t max_queued = 1000;                // tests waiting (503 with Retry-After above)
};

// How this server's finished tests compared with their estimates: the median of measured wall
// time over estimated seconds. New estimates are multiplied by it, so they follow the machine
// (its speed, its load, the threads a worker uses). Below kMinSamples finished tests: 1.
struct EstimateCalibration {
  static constexpr int kMinSamples = 3;
  double factor = 1.0;
  int samples = 0;  // finished tests the factor comes from
};
// ratios: measured / estimated for recent finished tests (any order); non-positive ones ignored.
EstimateCalibration calibration_from(std::vector<double> ratios);
// Why the request is refused (422), or nothing when it is within the limits.
std::optional<std::string> refusal(const RunEstimate& estimate, const RunLimits& limits);

}  // namespace vgl::server
