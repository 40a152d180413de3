#include "vgl/server/estimate.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "vgl/engine/scene.hpp"

namespace vgl::server {

namespace {
// The cost model, fitted to whole runs on the project's machine (the measurements behind each
// constant: docs/benchmarks.md, "How the server estimates a run"):
//  - throughput per kernel: the AVX-512 kernels (the common law on a CPU that has them), or the
//    scalar ones (bonds, rolling, viscous damping, per-particle stiffness, or no AVX-512),
//    falling as a power of N once the grains leave the cache;
//  - the pore fluid's cost per step as a factor on the dry step;
//  - the critical step: vgl sums k^n + k^s (1.5 k^n) over every candidate pair within the skin,
//    and the step is the least over the grains: an effective 15 k^n on the smallest grain,
//    radii scaled as the lab scales them;
//  - preparation and consolidation: about 10,000 steps with a fixed preparation friction; a
//    state the lab searches for makes about three specimens of 11,000 steps, a relative density
//    two more for e_min / e_max (bench/preparation_cost, docs/benchmarks.md). A reused specimen
//    costs none: the estimate stays an upper bound for it.
// What the machine does at the moment (load, threads) is left to the calibration.
struct Throughput {
  double particle_steps_per_s;  // N <= kCacheGrains
  double cache_slope;           // beyond it the throughput falls as N^-cache_slope
  double fluid_cost_factor;     // cost per step with the pore fluid
};
constexpr Throughput kVectorKernels{1.5e7, 0.26, 1.31};
constexpr Throughput kScalarKernels{7e6, 0.35, 1.12};
constexpr double kCacheGrains = 5000;
constexpr double kFluidStepFactor = 1.02;  // more steps with the pore fluid
// Preparation + consolidation (+ B check), typical.
double setup_steps(const lab::SpecimenSpec& s) {
  if (s.preparation_friction) return 10000;
  return s.state == lab::StateMeasure::relative_density ? 70000 : 35000;
}
constexpr double kStiffnessPerGrain = 15;  // k^n multiples in the critical-step estimate

// The engine runs the AVX-512 kernels for the common law only (engine/src/scene.cpp).
bool runs_vector_kernels(const lab::TestRequest& r) {
  const auto& m = r.material;
  return engine::vector_kernel_available() &&
         engine::vector_kernel_covers(
             m.per_particle_stiffness ? engine::StiffnessMode::per_particle : engine::StiffnessMode::contact_modulus,
             m.bonded(), m.rolling_friction > 0, m.viscous_damping > 0);
}

double throughput(const lab::TestRequest& r) {
  const Throughput& t = runs_vector_kernels(r) ? kVectorKernels : kScalarKernels;
  const double particles = static_cast<double>(r.specimen.particles);
  double pss = t.particle_steps_per_s;
  if (particles > kCacheGrains) pss *= std::pow(kCacheGrains / particles, t.cache_slope);
  return r.models_pore_fluid() ? pss / t.fluid_cost_factor : pss;
}
}  // namespace

RunEstimate estimate_run(const lab::TestRequest& r) {
  const auto& sp = r.specimen;
  // The smallest radius as drawn, then scaled as the lab scales the radii: so that the
  // requested grain count fills the specimen at the target porosity.
  double r_min = sp.gradation.size() >= 2 ? 0.5 * sp.gradation.front().first * sp.gradation_scale : sp.radius_min_m;
  const double solid = static_cast<double>(std::max<std::int64_t>(sp.particles, 1)) * lab::mean_grain_volume(sp);
  if (solid > 0) r_min *= std::cbrt((1 - sp.porosity) * lab::specimen_volume(sp) / solid);
  r_min = std::max(r_min, 1e-6);
  const double mass =
      r.material.density_kg_m3 * r.numerics.density_scaling * 4.0 / 3.0 * std::numbers::pi * r_min * r_min * r_min;
  const double k = r.material.per_particle_stiffness ? 0.5 * r.material.kn_n_per_m
                                                     : r.material.contact_modulus_pa * r_min;  // 2E r r/(2r)
  double dt = r.numerics.time_step_safety * std::sqrt(mass / std::max(kStiffnessPerGrain * k, 1e-30));
  if (r.models_pore_fluid()) dt /= kFluidStepFactor;
  const auto& ld = r.test.loading;
  const double shear_time_s = ld.type == lab::LoadingType::cyclic      ? ld.cycles / std::max(ld.frequency_hz, 1e-9)
                              : ld.type == lab::LoadingType::load_step ? ld.duration_s
                                  : ld.max_axial_strain / std::max(ld.axial_strain_rate_per_s, 1e-12);
  RunEstimate e;
  e.particles = sp.particles;
  e.steps = static_cast<std::int64_t>(std::min(setup_steps(sp) + shear_time_s / std::max(dt, 1e-15), 1e15));
  e.particle_steps = static_cast<double>(e.particles) * static_cast<double>(e.steps);
  e.seconds = e.particle_steps / throughput(r);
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
