#include "vgl/server/estimate.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace vgl::server {

namespace {
// Tuning constants: retune from measured costs.
// Measured 2026-12-14 (AMD EPYC, one thread): 3e6 to 7e6 particle-steps/s; preparation and
// consolidation took 7700 to 8500 steps for the quick preset at 600 and 2000 grains.
constexpr double kParticleStepsPerS = 3e6;   // one engine thread, linear contacts, conservative
constexpr double kSetupSteps = 10000;        // preparation + consolidation (+ B check), typical
constexpr double kCoordination = 6;          // contacts per grain in the critical-step estimate
constexpr double kFluidStepFactor = 1.5;     // the pore fluid's stiffness shortens the step
}  // namespace

RunEstimate estimate_run(const lab::TestRequest& r) {
  const auto& sp = r.specimen;
  double r_min = sp.radius_min_m;
  if (!sp.gradation.empty()) r_min = 0.5 * sp.gradation.front().first * sp.gradation_scale;
  r_min = std::max(r_min, 1e-6);
  const double mass = r.material.density_kg_m3 * r.numerics.density_scaling * 4.0 / 3.0 * std::numbers::pi * r_min * r_min * r_min;
  const double k = r.material.per_particle_stiffness ? 0.5 * r.material.kn_n_per_m
                                                     : r.material.contact_modulus_pa * r_min;  // 2E r r/(2r)
  double dt = r.numerics.time_step_safety * std::sqrt(mass / std::max(kCoordination * k, 1e-30));
  if (r.models_pore_fluid()) dt /= kFluidStepFactor;
  const auto& ld = r.test.loading;
  const double shear_time_s = ld.type == lab::LoadingType::cyclic
                                  ? ld.cycles / std::max(ld.frequency_hz, 1e-9)
                                  : ld.max_axial_strain / std::max(ld.axial_strain_rate_per_s, 1e-12);
  RunEstimate e;
  e.particles = sp.particles;
  e.steps = static_cast<std::int64_t>(std::min(kSetupSteps + shear_time_s / std::max(dt, 1e-15), 1e15));
  e.particle_steps = static_cast<double>(e.particles) * static_cast<double>(e.steps);
  e.seconds = e.particle_steps / kParticleStepsPerS;
  return e;
}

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
