#include "vgl/lab/estimate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iterator>
#include <map>
#include <mutex>
#include <numbers>
#include <span>
#include <string>
#include <thread>
#include <tuple>
#include <utility>

#include <omp.h>

#include "vgl/engine/pore_fluid.hpp"
#include "vgl/engine/scene.hpp"
#include "vgl/lab/specimen.hpp"

namespace vgl::lab {

namespace {

struct CostPoint {
  double grains;
  double seconds_per_particle_step;
};

// The model's constants, measured on the project's machine by whole tests (`vgl run`) to 15%
// axial strain from 1,000 to 100,000 grains, dry and coupled, on one and two threads.
// BEGIN fitted constants: `bench/whole_test --fit --write` rewrites this block from measured runs.
// Fitted 2026-12-25 by bench/whole_test --fit from 28 runs (vgl of 5300df6) of
// bench/results/whole-test-2026-12-25-s17-grid/ (1,000-20,000 grains, dry and coupled, one thread,
// two spinning and two passive; 100,000 grains both waits) and the presets of
// bench/results/whole-test-2026-12-25-s17-presets/, every run's seconds over its own probe's
// factor. Step counts are the lab's, the same on any machine.
constexpr double kStiffnessPerGrain = 15.86;          // k^n multiples in the critical step (shearing's steps)
constexpr double kFluidStepFactor = 0.9816;           // shearing steps with the pore fluid over dry ones
constexpr double kSearchExtraSpecimens = 0.8921;       // a porosity target's trials: 1 + this x (1,000 / N)^0.5
constexpr double kRangeSearchSpecimens = 1.727;       // trials between the range's ends (a relative density)
constexpr double kStepsPerSpecimen = 4655.0;         // a trial grown and consolidated, at 10,000 grains
constexpr double kStepsPerSpecimenSlope = 0.02298;       // ... times (N / 10,000)^slope
constexpr double kStepsPerSpecimenStressSlope = -0.2011;  // ... and ((p' / E) / (200 kPa / 50 MPa))^slope
constexpr double kDensestSteps = 4.827e+04;            // the range's densest end (no friction), at 10,000 grains
constexpr double kLoosestSteps = 1.254e+04;            // the range's loosest end, at 10,000 grains
constexpr double kRangeEndSlope = 0.2528;               // ... both times (N / 10,000)^slope
constexpr double kRangeEndStressSlope = -0.5775;        // ... and ((p' / E) / (200 kPa / 50 MPa))^slope
constexpr double kFixedFrictionSteps = 7702.0;      // one specimen at a given preparation friction
constexpr double kFluidSetupSteps = 1936.0;          // K_skel, M and the B check, as steps of the specimen
constexpr double kFluidProbeSteps = 686.9;           // the K_skel probe alone (no B check asked), the same
// (kFluidProbeSteps: 2026-12-25, the undrained runs without a B check of bench/results/estimate-holdout-2026-12-25-s21.)
constexpr double kPreparationCostFactor = 0.9399;    // a preparation particle-step over a dry shearing one
constexpr double kFluidCostFactor = 1.164;          // a coupled shearing particle-step over a dry one (a fluid step every 10)
constexpr CostPoint kCostOneThread[] = {{1000, 4.665e-08}, {2000, 4.710e-08}, {5000, 5.171e-08}, {10000, 5.249e-08}, {20000, 5.400e-08}};
constexpr CostPoint kCostTwoThreads[] = {{5000, 2.737e-08}, {10000, 2.788e-08}, {20000, 3.021e-08}, {100000, 3.388e-08}};
// kCostTwoThreads: passive waits (the server, sweeps); kCostTwoThreadsSpinning: vgl run's spinning
// waits where the cores are free. Below parallel_min_grains (4,000) the engine runs one thread, so
// the two-thread tables start at 5,000 grains (from 4,000 to 5,000: their first point).
constexpr CostPoint kCostTwoThreadsSpinning[] = {{5000, 2.598e-08}, {10000, 2.512e-08}, {20000, 2.986e-08}, {100000, 3.746e-08}};
// END fitted constants
// The eigenvalue bound's critical step over the grain bound's (result.json's critical_time_step_s
// over grain_time_step_bound_s: 1.75 on bench/time_step_bound's 2,000-grain cuboid, 1.76 in a
// 2,000-grain coupled cylinder, 1.744 in the 10,000-grain coupled test; the scene caps it at 2).
constexpr double kEigenvalueOverGrain = 1.75;

// Not refitted by the whole-test benchmark: the scalar kernels (rolling resistance, viscous
// damping, per-particle stiffness; bonds run the vector kernels since 2026-12-25) cost this
// much more per particle-step: 2.0 on the Zen 4 (docs/benchmarks.md, "How fast is a step":
// 1.39e7 against 7.1e6 at 5,000 grains); on the Zen 5 of 2026-12-22 the plain scalar kernel
// 2.7x (10,000 grains), and the bonded clay preset's shearing, then scalar, 2.6x on one thread.
constexpr double kScalarKernelFactor = 2.4;
// The AVX2 kernels (a CPU without AVX-512) cost as the AVX-512 ones: a CPU runs one or the
// other, and each runs the step about 2x the scalar kernel there (engine_throughput, 10,000
// grains, one thread: AVX2 1.85x on a Zen 3; on one Zen 5, AVX2 2.0x and AVX-512 2.7x).
// The fluid's share of a coupled step (kFluidCostFactor - 1) is its fluid step's, one every
// 10 DEM steps where fitted; it falls with the coupling interval (a fluid step every 25: the
// fluid stage 1.5 s -> 0.6 s in the 10,000-grain coupled test, bench/fast_knobs.py).
constexpr double kFittedCouplingInterval = 10;
// A fluid step's own cost per grain, in dry shearing particle-steps: its spreading, solve and
// forces (bench/fluid_update: 52 ns per grain on one thread, 36 on two, at 5,000 grains). From
// the bonded clay preset on one thread (2026-12-25, a fluid step every DEM step): its fluid
// stage, 35.2 s, over its steps' dry cost at the run's probe. The rest of kFluidCostFactor is
// paid every DEM step (the held forces, the servo).
constexpr double kFluidStepCost = 1.05;
// A fluid step on two threads over one: bench/fluid_update x1.44 (its passes are bound by the
// weights' memory traffic more than the DEM step is), the bonded preset's fluid stage x1.37.
constexpr double kFluidStepTwoThreadSpeedup = 1.4;
// K_skel / p' of the lab's packings (K_f capped at 50 K_skel gave 3.4e8 Pa at 200 kPa): where
// max_bulk_modulus_ratio caps K_f, the estimate's K_f is ratio x this x p'.
constexpr double kSkeletonModulusPerStress = 34;

// The speed probe: what a particle-step of a fixed scene costs on this CPU, over what it cost on
// the machine whose seconds the cost tables hold. A lattice of equal grains (14 x 14 in plan, 1
// mm, overlapping by 0.1% of a diameter) pressed by six walls into equilibrium, with the kernels
// of this CPU: 15 ms to warm up, then the best of sixteen runs of 20 steps.
// - One thread: 16 layers (3,136 grains), the runs 5 ms apart (the host's short slow spells read
//   up to 1.4x in one run; spread out, within 1.1x): about 50 ms of CPU and 130 ms of wall time.
// - Several threads: 51 layers (9,996 grains, above parallel_min_grains) on the run's threads,
//   with its waits (spinning or passive: GOMP_SPINCOUNT), its runs back to back: about 100 ms
//   of wall time. The same
//   CPU's two threads run from x1.8 to x2.2 over one from one hour to the next (the host's
//   placement of its two cores), which a one-thread probe cannot see.
// The tables' machine stands at the Zen 5 of 2026-12-22, on which the tables (fitted on a Zen 4
// on 2026-12-18) read 0.81-1.36 of the grid's whole tests, 1.08 on average; there the probe read
// 3.42-3.49e-8 s in six `vgl run`s (docs/benchmarks.md, "The run-time estimate"). Not refitted
// by bench/whole_test: it is the unit the tables are in (the fit divides each run's seconds by
// its factor).
constexpr double kProbeReferenceSecondsPerParticleStep = 3.467e-8;
// The several-thread probe on two threads, taken on the same Zen 5 minutes before the two-thread
// tables' runs (2026-12-22 13:55 UTC, six processes each: spinning 1.52-1.68e-8 s, passive
// 1.74-1.81e-8). Not refitted: the tables are in its units.
constexpr double kProbeReferenceTwoThreadsSpinning = 1.60e-8;
constexpr double kProbeReferenceTwoThreadsPassive = 1.76e-8;
constexpr int kProbeSteps = 20, kProbeRepeats = 16;

// Where the engine threads spin briefly at barriers (`vgl run --threads N` on free cores, which
// sets GOMP_SPINCOUNT: cli/main.cpp), two threads cost kCostTwoThreadsSpinning, else
// kCostTwoThreads (passive waits: the server, sweeps). The wait-up at each barrier costs about the
// same time per step at any size, so spinning saves most on small specimens.
bool threads_spin() {
  const char* n = std::getenv("GOMP_SPINCOUNT");
  return n && std::atof(n) > 0;
}

}  // namespace

double probe_seconds_per_particle_step(int threads) {
  threads = std::max(threads, 1);
  engine::Scene s;
  constexpr int nx = 14, ny = 14;
  const int nz = threads == 1 ? 16 : 51;
  constexpr double r = 1e-3, spacing = 2 * r * 0.999;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) s.grains.add({(x + 0.5) * spacing, (y + 0.5) * spacing, (z + 0.5) * spacing}, r, 2650);
  // Each wall overlaps its grains by half a pair's overlap at twice its stiffness: in balance.
  const engine::Vec3 top{nx * spacing, ny * spacing, nz * spacing};
  s.walls = {engine::make_plane({0, 0, 0}, {0, 0, 1}), engine::make_plane(top, {0, 0, -1}),
             engine::make_plane({0, 0, 0}, {1, 0, 0}), engine::make_plane(top, {-1, 0, 0}),
             engine::make_plane({0, 0, 0}, {0, 1, 0}), engine::make_plane(top, {0, -1, 0})};
  s.law.contact_modulus_pa = 5e7;
  s.law.friction = 0.5;
  s.settings.energy_check_interval = 0;
  // The calling thread's team size for the probe only (restored however it leaves).
  struct ThreadCount {
    int before = omp_get_max_threads();
    explicit ThreadCount(int n) { omp_set_num_threads(n); }
    ~ThreadCount() { omp_set_num_threads(before); }
  } team(threads);
  s.initialise();
  // 15 ms first: the first steps pay for the pair list's memory, and an idle core speeds up.
  const auto start = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - start < std::chrono::milliseconds(15)) s.run(10);
  double best = 1e300;
  for (int k = 0; k < kProbeRepeats; ++k) {
    // One thread: spread past a short slow spell. Several: back to back, as a run steps (a
    // sleeping partner thread and its idle core cost the next steps 20-40%).
    if (threads == 1) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const auto t0 = std::chrono::steady_clock::now();
    s.run(kProbeSteps);
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return best / (static_cast<double>(kProbeSteps) * static_cast<double>(s.grains.size()));
}

double machine_speed_factor(int threads) {
  threads = std::max(threads, 1);
  static std::mutex mutex;
  static std::map<int, double> taken;  // once a process for each thread count
  const std::lock_guard lock(mutex);
  if (const auto it = taken.find(threads); it != taken.end()) return it->second;
  double f = 1;
  if (const char* v = std::getenv("VGL_ESTIMATE_PROBE"); !v || std::string(v) != "off") {
    const double probe = probe_seconds_per_particle_step(threads);
    // Several threads: the two-thread table shared out evenly, so the probe's seconds times
    // threads / 2 over the two-thread reference of the same waits: 1 over the threads' share of
    // perfect scaling beyond two, which the bounds allow for (a probe of 9,996 grains on 64
    // threads scales worse than a large test does).
    f = threads == 1 ? probe / kProbeReferenceSecondsPerParticleStep
                     : probe * threads / 2 / (threads_spin() ? kProbeReferenceTwoThreadsSpinning : kProbeReferenceTwoThreadsPassive);
  }
  return taken[threads] = std::clamp(f, 0.25, 4.0 * std::max(1.0, threads / 2.0));
}

namespace {

// Log-log interpolation in a table sorted by grains; beyond its ends, the nearest segment's
// slope above (never falling with N) and the first point's cost below.
double seconds_per_particle_step(std::span<const CostPoint> table, double grains) {
  if (grains <= table.front().grains || table.size() == 1) return table.front().seconds_per_particle_step;
  std::size_t k = 1;
  while (k + 1 < table.size() && table[k].grains < grains) ++k;
  const CostPoint a = table[k - 1], b = table[k];
  double slope = std::log(b.seconds_per_particle_step / a.seconds_per_particle_step) / std::log(b.grains / a.grains);
  if (grains > b.grains) slope = std::max(slope, 0.0);
  return a.seconds_per_particle_step * std::pow(grains / a.grains, slope);
}

// The engine runs the vector kernels (AVX-512 or AVX2) for the common law only (engine/src/scene.cpp).
bool runs_vector_kernels(const TestRequest& r) {
  const auto& m = r.material;
  return engine::vector_kernel_available() &&
         engine::vector_kernel_covers(
             m.per_particle_stiffness ? engine::StiffnessMode::per_particle : engine::StiffnessMode::contact_modulus,
             m.rolling_friction > 0, m.viscous_damping > 0);
}

// Whether the engine runs the test's steps on several threads: below parallel_min_grains it
// runs one, whatever the thread count (engine/src/scene.cpp).
bool runs_parallel(const TestRequest& r, int threads) {
  return threads > 1 && r.specimen.particles >= static_cast<std::int64_t>(engine::SceneSettings{}.parallel_min_grains);
}

// A dry shearing particle-step, in seconds, on the tables' machine. Two threads never cost more
// than one; beyond two: the two-thread cost shared out evenly (not measured on the project's
// two-core machine; the probe on the run's threads and the server's calibration correct it).
double dry_cost(const TestRequest& r, int threads) {
  const double n = static_cast<double>(std::max(r.specimen.particles, 1));
  const double one = seconds_per_particle_step(kCostOneThread, n);
  const std::span<const CostPoint> two = threads_spin() ? std::span<const CostPoint>(kCostTwoThreadsSpinning)
                                                        : std::span<const CostPoint>(kCostTwoThreads);
  double c = !runs_parallel(r, threads) ? one : std::min(one, seconds_per_particle_step(two, n)) * 2.0 / threads;
  if (!runs_vector_kernels(r)) c *= kScalarKernelFactor;
  return c;
}

// Shearing's step as a fraction of the grain bound.
double shearing_safety(const TestRequest& r) {
  return r.numerics.time_step_bound == TimeStepBound::eigenvalue ? r.numerics.eigenvalue_safety * kEigenvalueOverGrain
                                                                  : r.numerics.time_step_safety;
}

// The fluid's stiffness on a cell's grains bounds the step as in lab/src/run.cpp (attach_fluid):
// 4 K_f / (n h^2) on the smallest cell size h, softened by the cell's drainage over the step
// (t_d ~ n mu h^2 / (6 k K_f)). It matters only at low permeability (a clay, a silt).
struct FluidTiming {
  double dt;      // the time step with the fluid's stiffness
  double held_s;  // the longest the fluid's forces may be held (engine: PoreFluid::max_held_time_s)
};
FluidTiming fluid_timing(const TestRequest& r, double dt_contacts, double mean_diameter) {
  const auto& f = *r.fluid;
  const auto& sp = r.specimen;
  const double n = sp.porosity, mu = f.viscosity_pa_s;
  const double size = f.cell_size_m.value_or(4 * mean_diameter);
  const auto count = [&](double length) { return std::max(1.0, std::round(length / size)); };
  double h;
  if (sp.shape == SpecimenShape::cylinder) {  // engine/src/pore_fluid.cpp, undrained_stiffness_per_volume()
    const double R = 0.5 * sp.diameter_m, n1 = count(R), n2 = std::max(1.0, std::round(std::numbers::pi * R / size));
    h = std::min({R * (1 - std::sqrt((n1 - 0.5) / n1)) * 2, sp.height_m / count(sp.height_m),
                  2 * std::numbers::pi * R * std::sqrt(0.5 / n1) / n2});
  } else {
    h = std::min(sp.width_m / count(sp.width_m), sp.height_m / count(sp.height_m));
  }
  double kf = f.bulk_modulus_pa;
  if (f.max_bulk_modulus_ratio > 0)
    kf = std::min(kf, f.max_bulk_modulus_ratio * kSkeletonModulusPerStress *
                          (r.test.confining_pressure_pa - r.test.back_pressure_pa));
  const double k = f.permeability_m2.value_or(f.kozeny_carman_factor * mean_diameter * mean_diameter * n * n * n /
                                              (180 * (1 - n) * (1 - n)));
  const double t_d = n * mu * h * h / (6 * std::max(k, 1e-30) * kf);
  const double undrained = 4 * kf / (n * h * h);
  const double rho = r.material.density_kg_m3 * r.numerics.density_scaling, s = shearing_safety(r);
  double dt = dt_contacts;
  for (int i = 0; i < 3; ++i)
    dt = 1 / std::sqrt(1 / (dt_contacts * dt_contacts) + undrained / (1 + dt / t_d) / (rho * s * s));
  // t^2 kappa / (1 + t / t_d) = c^2 rho, as the engine solves it.
  const double a = engine::PoreFluid::kHeldForceLimit * engine::PoreFluid::kHeldForceLimit * rho, b = a / t_d;
  return {dt, (b + std::sqrt(b * b + 4 * undrained * a)) / (2 * undrained)};
}

// The lab's time step: safety x sqrt(m / (kStiffnessPerGrain K^n)) on the smallest grain, with
// the radii scaled as the lab scales them (so that the grains fill the specimen at its porosity).
FluidTiming shearing_timing(const TestRequest& r) {
  const auto& sp = r.specimen;
  double r_min = sp.gradation.size() >= 2 ? 0.5 * sp.gradation.front().first * sp.gradation_scale : sp.radius_min_m;
  r_min = std::max(r_min * fill_scale(sp), 1e-6);
  const double mass =
      r.material.density_kg_m3 * r.numerics.density_scaling * 4.0 / 3.0 * std::numbers::pi * r_min * r_min * r_min;
  const double k = r.material.per_particle_stiffness ? 0.5 * r.material.kn_n_per_m
                                                     : r.material.contact_modulus_pa * r_min;  // 2E r r/(2r)
  double dt = shearing_safety(r) * std::sqrt(mass / std::max(kStiffnessPerGrain * k, 1e-30));
  if (!r.models_pore_fluid()) return {std::max(dt, 1e-15), 1e300};
  const FluidTiming t = fluid_timing(r, dt / kFluidStepFactor, 2 * r_min * (sp.radius_max_m / sp.radius_min_m + 1) / 2);
  return {std::max(t.dt, 1e-15), t.held_s};
}

// DEM steps per fluid step, as lab/src/run.cpp keeps it: the request's (or the quality's cap),
// at most the held-force limit. At a clay's or a silt's permeability that is every step.
int fluid_interval(const TestRequest& r, const FluidTiming& t) {
  const double limit = std::max(1.0, std::floor(t.held_s / t.dt));
  return static_cast<int>(std::min<double>(coupling_interval_asked(r), limit));
}

// The trials of a search: from the first guess, one where it lands and more on few grains
// (their porosity scatters about the guess as N^-1/2); between the range's ends, a bracket's.
double search_trials(const SpecimenSpec& sp) {
  if (needs_range(sp)) return kRangeSearchSpecimens;
  return 1 + kSearchExtraSpecimens * std::sqrt(1000.0 / std::max(sp.particles, 1));
}

// The fluid's setup, the probes lab/src/run.cpp runs (TestRequest's probes_*): a B check with
// its K_skel probe, K_skel alone, and M; an undrained test with neither probe runs none. M is
// priced as a K_skel probe (one 5,000-grain drained run: 1.4 of it).
double fluid_setup_steps(const TestRequest& r) {
  const double k_skel = r.test.b_check ? kFluidSetupSteps : r.probes_skeleton_bulk_modulus() ? kFluidProbeSteps : 0;
  return k_skel + (r.probes_constrained_modulus() ? kFluidProbeSteps : 0);
}

double specimens_made(const SpecimenSpec& sp) {
  if (sp.preparation_friction) return 1;
  return search_trials(sp) + (needs_range(sp) ? 2 : 0);
}

// A specimen is consolidated to the test's effective confining pressure p', and what sets its
// steps is p' over the contact modulus E: a grain pushed by p' r^2 against its inertia moves its
// own size in (E / p')^1/2 time steps of r (rho / E)^1/2, so the lower the stress for the
// stiffness, the more steps a consolidation's rearrangements and a range end's creep take (fitted
// with p' and E apart, their exponents come out equal and opposite). Relative to the fitted runs'
// 200 kPa on 50 MPa, p' at least 1 kPa. Per-particle stiffness has no modulus: 50 MPa stands in.
// (Until 2026-12-25, p' / 200 kPa alone: every fitted run had E = 50 MPa, and the requests of
// bench/estimate_holdout.py, with E 20-200 MPa, took up to 2.9 times the preparation's steps.)
double relative_stress(const TestRequest& r) {
  const double modulus = r.material.per_particle_stiffness ? 5e7 : r.material.contact_modulus_pa;
  return std::max(r.test.confining_pressure_pa - r.test.back_pressure_pa, 1e3) / modulus / (200e3 / 5e7);
}

// A trial's steps, grown and consolidated (a porosity search's, or one remade at a known friction).
double trial_steps(double n, double p) {
  return kStepsPerSpecimen * std::pow(n, kStepsPerSpecimenSlope) * std::pow(p, kStepsPerSpecimenStressSlope);
}

// A range end's steps over kDensestSteps' or kLoosestSteps' (theirs at 10,000 grains and 200 kPa on 50 MPa).
double range_end_scale(const TestRequest& r) {
  const double n = static_cast<double>(std::max(r.specimen.particles, 1)) / 10000;
  return std::pow(n, kRangeEndSlope) * std::pow(relative_stress(r), kRangeEndStressSlope);
}

double preparation_steps(const TestRequest& r, PreparationKnown known) {
  const SpecimenSpec& sp = r.specimen;
  if (known == PreparationKnown::specimen) return 0;
  if (sp.preparation_friction) return kFixedFrictionSteps;
  const double n = static_cast<double>(std::max(sp.particles, 1)) / 10000, p = relative_stress(r);
  // A full specimen at a known friction costs a trial's steps: 51 specimens that the presets and
  // the grid kept (2026-12-22) took 0.85-1.69 of trial_steps, median 1.02.
  if (known == PreparationKnown::friction) return trial_steps(n, p);
  const double end_scale = range_end_scale(r);
  if (known == PreparationKnown::densest_end) return kDensestSteps * end_scale;
  if (known == PreparationKnown::loosest_end) return kLoosestSteps * end_scale;
  double steps = search_trials(sp) * trial_steps(n, p);
  if (needs_range(sp) && known != PreparationKnown::range) steps += (kDensestSteps + kLoosestSteps) * end_scale;
  return steps;
}

// How far a preparation's steps scatter between seeds about the estimate's, which the request
// does not foretell (measured over estimated steps; bench/preparation_scatter.py, 2026-12-25: 48
// runs of the six presets that search, at seeds 1-16, 1-8 and 1-4; docs/benchmarks.md):
// - a porosity search makes one trial or more: quick's 600 grains made 1-6 over 16 seeds
//   (0.46-2.93 of the estimate, its own 95th percentile 2.19: 4.7 trials), the coupled preset's
//   5,000 grains one at each of 4 seeds (0.68-0.72). From one trial to 1 + this x (1,000 / N)^0.5:
constexpr double kSearchMostExtraSpecimens = 2.9;
// - one specimen at a known friction: 51 specimens (2026-12-22) took 0.85-1.69 of trial_steps
//   (a fixed preparation friction's kFixedFrictionSteps is the bonded preset's count: taken alike);
constexpr double kOneSpecimenLeast = 0.85, kOneSpecimenMost = 1.7;
// - a relative density's search (its range ends, then a bracket): 0.51-1.51 over 28 runs of
//   1,000 and 5,000 grains. The densest end's frictionless packing creeps for 18,000 to 45,000
//   steps on the same 1,000-grain cuboid, seed by seed. One end remade alone scatters the more:
//   the presets' ends took 0.44-1.68 of their estimate, a 500-grain cuboid's loosest end 2.2.
//   The bracket alone (the range known): 0.46-2.85 of its estimate over the 16 runs that made
//   one (the cyclic and dense presets at seeds 1-8).
constexpr double kRangeSearchLeast = 0.5, kRangeSearchMost = 1.55;
constexpr double kRangeEndLeast = 0.4, kRangeEndMost = 2.5;
constexpr double kBracketLeast = 0.4, kBracketMost = 2.9;
// - a porosity target below the typical densest packing's porosity and this (its error) may end
//   at the densest end (below), at up to 1.7 of its estimated steps (the presets' took 0.44-1.68).
constexpr double kDensestReach = 0.01, kDensestEndMost = 1.7;
// A particle-step's seconds against the estimate's, every phase: the cost model's error and this
// machine's noise, 0.84-1.33 in the preparation and 0.87-1.18 in shearing over the 56 preset runs of
// 2026-12-25 (bench/results/whole-test-2026-12-25-s19-presets, -s20-presets), most within:
constexpr double kCostLeast = 0.85, kCostMost = 1.2;

// The preparation's span over its estimated steps (`steps`, preparation_steps' figure).
PreparationSpan preparation_spread(const TestRequest& r, PreparationKnown known, double steps) {
  const SpecimenSpec& sp = r.specimen;
  if (known == PreparationKnown::specimen) return {};
  if (known == PreparationKnown::densest_end || known == PreparationKnown::loosest_end)
    return {kRangeEndLeast, kRangeEndMost};
  if (sp.preparation_friction || known == PreparationKnown::friction) return {kOneSpecimenLeast, kOneSpecimenMost};
  if (needs_range(sp)) return known == PreparationKnown::range ? PreparationSpan{kBracketLeast, kBracketMost}
                                                               : PreparationSpan{kRangeSearchLeast, kRangeSearchMost};
  const double trials = search_trials(sp);
  const double most = 1 + kSearchMostExtraSpecimens * std::sqrt(1000.0 / std::max(sp.particles, 1));
  PreparationSpan spread{kOneSpecimenLeast / trials, std::max(most / trials, kOneSpecimenMost)};
  // A target near the densest packing: the search may step to no friction, the densest end made
  // in full (a 1,200-grain cuboid asked 0.40 made a trial and that end, 49,000 steps of 58,000).
  // Where that end lies is known only within about 0.01 (typical_densest_porosity).
  if (sp.porosity < typical_densest_porosity(r) + kDensestReach)
    spread.most += kDensestEndMost * kDensestSteps * range_end_scale(r) / steps;
  return spread;
}

// The seconds' span: the cost model's error over the preparation's span, the fluid setup and
// the shearing seconds given (its least and most: all of it, a cyclic test's first cycle, the
// share a finished test ran).
std::pair<double, double> seconds_span(const RunEstimate& e, double shearing_least_s, double shearing_most_s) {
  const PreparationSpan prep = preparation_span(e);
  return {kCostLeast * (e.preparation.seconds * prep.least + e.b_check.seconds + shearing_least_s),
          kCostMost * (e.preparation.seconds * prep.most + e.b_check.seconds + shearing_most_s)};
}

double specimens_made(const SpecimenSpec& sp, PreparationKnown known) {
  switch (known) {
    case PreparationKnown::specimen: return 0;
    case PreparationKnown::friction:
    case PreparationKnown::densest_end:
    case PreparationKnown::loosest_end: return 1;
    case PreparationKnown::range: return search_trials(sp);
    default: return specimens_made(sp);
  }
}

}  // namespace

bool needs_range(const SpecimenSpec& sp) { return !sp.preparation_friction && sp.state == StateMeasure::relative_density; }

std::string_view name_of(PreparationKnown known) {
  switch (known) {
    case PreparationKnown::range: return "range";
    case PreparationKnown::friction: return "friction";
    case PreparationKnown::densest_end: return "densest_end";
    case PreparationKnown::loosest_end: return "loosest_end";
    case PreparationKnown::specimen: return "specimen";
    default: return "nothing";
  }
}

RunEstimate estimate_run(const TestRequest& r, int threads, bool with_speed_probe, PreparationKnown known) {
  threads = std::max(threads, 1);
  const double n = static_cast<double>(std::max(r.specimen.particles, 1));
  // The probe of the threads the steps run on (one below parallel_min_grains).
  const int probe_threads = runs_parallel(r, threads) ? threads : 1;
  const double machine = with_speed_probe ? machine_speed_factor(probe_threads) : 1.0;
  const double dry = dry_cost(r, threads) * machine;
  RunEstimate e;
  e.particles = r.specimen.particles;
  e.threads = threads;
  const FluidTiming timing = shearing_timing(r);
  e.time_step_s = timing.dt;
  e.specimens_made = specimens_made(r.specimen, known);
  e.preparation.steps = preparation_steps(r, known);
  e.known = known;
  e.preparation.seconds = n * e.preparation.steps * dry * kPreparationCostFactor;
  if (r.models_pore_fluid()) {
    e.b_check.steps = fluid_setup_steps(r);
    e.b_check.seconds = n * e.b_check.steps * dry;
  }
  const auto& ld = r.test.loading;
  const double shear_time_s = ld.type == LoadingType::cyclic      ? ld.cycles / std::max(ld.frequency_hz, 1e-9)
                              : ld.type == LoadingType::load_step ? ld.duration_s
                                                                  : ld.max_axial_strain / std::max(ld.axial_strain_rate_per_s, 1e-12);
  e.shearing.steps = std::min(shear_time_s / e.time_step_s, 1e15);
  double step_s = dry;  // a shearing particle-step
  if (r.models_pore_fluid()) {
    // The fluid steps beyond (or short of) the fitted interval's, at a fluid step's own cost and
    // its own speed-up on several threads.
    const double fluid_step_s = kFluidStepCost * dry_cost(r, 1) * machine /
                                (runs_parallel(r, threads) ? kFluidStepTwoThreadSpeedup : 1.0);
    step_s = dry * kFluidCostFactor + fluid_step_s * (1.0 / fluid_interval(r, timing) - 1.0 / kFittedCouplingInterval);
  }
  e.shearing.seconds = n * e.shearing.steps * step_s;
  const double steps = e.preparation.steps + e.b_check.steps + e.shearing.steps;
  e.steps = static_cast<std::int64_t>(std::min(steps, 1e15));
  e.particle_steps = n * steps;
  e.seconds = e.preparation.seconds + e.b_check.seconds + e.shearing.seconds;
  e.upper_bound = ld.type == LoadingType::cyclic;  // its stop criteria always apply (request.cpp)
  const PreparationSpan prep = preparation_spread(r, known, e.preparation.steps);
  e.preparation_steps_least = e.preparation.steps * prep.least;
  e.preparation_steps_most = e.preparation.steps * prep.most;
  // A cyclic test may stop in its first cycle.
  const double least_shearing = e.upper_bound ? e.shearing.seconds / std::max(ld.cycles, 1) : e.shearing.seconds;
  std::tie(e.seconds_least, e.seconds_most) = seconds_span(e, least_shearing, e.shearing.seconds);
  e.machine_factor = machine;
  e.probe_threads = probe_threads;
  return e;
}

PreparationSpan preparation_span(const RunEstimate& e) {
  if (!(e.preparation.steps > 0)) return {};
  return {e.preparation_steps_least / e.preparation.steps, e.preparation_steps_most / e.preparation.steps};
}

double seconds_for_work_done(const RunEstimate& e, double shearing_fraction_done) {
  return e.preparation.seconds + e.b_check.seconds + e.shearing.seconds * std::clamp(shearing_fraction_done, 0.0, 1.0);
}

nlohmann::json to_json(const RunEstimate& e) {
  const auto phase = [](const PhaseEstimate& p) { return nlohmann::json{{"steps", p.steps}, {"seconds", p.seconds}}; };
  nlohmann::json preparation = phase(e.preparation);
  preparation["steps_range"] = {e.preparation_steps_least, e.preparation_steps_most};
  return {{"particles", e.particles},
          {"threads", e.threads},
          {"time_step_s", e.time_step_s},
          {"specimens_made", e.specimens_made},
          {"steps", e.steps},
          {"particle_steps", e.particle_steps},
          {"seconds", e.seconds},
          {"seconds_range", {e.seconds_least, e.seconds_most}},
          {"upper_bound", e.upper_bound},
          {"machine_factor", e.machine_factor},
          {"probe_threads", e.probe_threads},
          {"cache_holds", name_of(e.known)},
          {"phases", {{"preparation", preparation}, {"b_check", phase(e.b_check)}, {"shearing", phase(e.shearing)}}}};
}

nlohmann::json to_json(const RunEstimate& e, double shearing_fraction_done) {
  nlohmann::json j = to_json(e);
  j["shearing_fraction_done"] = std::clamp(shearing_fraction_done, 0.0, 1.0);
  j["seconds_for_work_done"] = seconds_for_work_done(e, shearing_fraction_done);
  const double done = std::clamp(shearing_fraction_done, 0.0, 1.0) * e.shearing.seconds;
  const auto [least, most] = seconds_span(e, done, done);  // the span of that work
  j["seconds_range_for_work_done"] = {least, most};
  return j;
}

}  // namespace vgl::lab
