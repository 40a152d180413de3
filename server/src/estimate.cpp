#include "vgl/server/estimate.hpp"

#include <algorithm>
#include <cmath>

namespace vgl::server {

EstimateCalibration calibration_from(std::vector<double> ratios) {
  std::erase_if(ratios, [](double r) { return !(r > 0) || !std::isfinite(r); });
  EstimateCalibration c;
  c.samples = static_cast<int>(ratios.size());
  if (c.samples < EstimateCalibration::kMinSamples) return c;
  const auto mid = ratios.begin() + static_cast<std::ptrdiff_t>(ratios.size() / 2);
  std::nth_element(ratios.begin(), mid, ratios.end());
  double median = *mid;
  if (ratios.size() % 2 == 0) median = 0.5 * (median + *std::max_element(ratios.begin(), mid));
  c.factor = std::clamp(median, 0.05, 20.0);  // one odd run (a stalled machine) cannot wreck it
  return c;
}

std::optional<std::string> refusal(const RunEstimate& e, const RunLimits& limits) {
  if (e.particles > limits.max_particles)
    return "specimen.particles: " + std::to_string(e.particles) + " grains exceed this server's limit of " +
           std::to_string(limits.max_particles);
  if (e.seconds > limits.max_estimated_s)
    return "estimated run time " + std::to_string(static_cast<long long>(e.seconds)) + " s (" +
           std::to_string(e.steps) + " steps x " + std::to_string(e.particles) +
           " grains) exceeds this server's limit of " + std::to_string(static_cast<long long>(limits.max_estimated_s)) +
           " s; use fewer grains, a faster strain rate or a smaller max_axial_strain";
  return std::nullopt;
}

}  // namespace vgl::server
