#pragma once
// A DEM scene and its time step. Scene::step() is the list of stages; each stage is a free
// function over whole arrays, and a stage runs only when the scene needs it.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "vgl/engine/contact_law.hpp"
#include "vgl/engine/grains.hpp"
#include "vgl/engine/neighbour_search.hpp"
#include "vgl/engine/pair_list.hpp"
#include "vgl/engine/stability.hpp"
#include "vgl/engine/thread_shares.hpp"
#include "vgl/engine/walls.hpp"

namespace vgl::engine {

// Raised when a run goes wrong; the message names what happened and the likely cause.
struct SimulationFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Which critical step `time_step_safety` multiplies (docs/model.md, "The time step").
enum class TimeStepBound {
  grain,       // min over grains of sqrt(m / sum(K^n + k^s)), every candidate pair: proven
  eigenvalue,  // 2 / sqrt((1 + alpha) lambda_max), lambda_max estimated by power iteration
};

struct SceneSettings {
  Vec3 gravity{0, 0, 0};
  double local_damping = 0.7;       // PFC's alpha
  double time_step_safety = 0.5;    // fraction of the critical step (time_step_bound's)
  TimeStepBound time_step_bound = TimeStepBound::grain;
  // Power iterations of the eigenvalue bound: from a fixed start, then warm-started at each build.
  int eigen_iterations_first = 60;
  int eigen_iterations_per_build = 4;
  double skin = 0;                  // Verlet skin, m (0: skin_fraction of the mean radius)
  double skin_fraction = 0.3;
  double max_time_step = 0;         // optional cap, s (0: none)
  int energy_check_interval = 200;  // steps between runaway-energy checks
  // Fewer grains run on one thread whatever OpenMP offers: a step's parallel regions cost more
  // than they save (the threshold's measurement: docs/benchmarks.md, "Two threads").
  std::size_t parallel_min_grains = 4000;
  // The vector pair and integration kernels (AVX-512, else AVX2) where the CPU has them and the
  // law is the common case (no bond, rolling or viscous term). Same bits as the scalar kernel;
  // off only to compare the two.
  bool vector_kernel = true;
};

// The vector kernels this CPU runs: the widest it has, or no wider than limit_vector_isa() set.
enum class VectorIsa { scalar, avx2, avx512 };
VectorIsa vector_isa();
const char* name_of(VectorIsa isa);  // "scalar", "avx2", "avx512" (result.json's pair_kernel)
// Tests and benches: run kernels no wider than `widest` (an AVX-512 CPU's AVX2 kernel, say). Set
// it before scenes step, not while they do.
void limit_vector_isa(VectorIsa widest);
// Whether this CPU runs a vector pair kernel (SceneSettings::vector_kernel): vector_isa() != scalar.
bool vector_kernel_available();
// Whether the vector pair kernels cover a law: the linear contact with slip and contact modulus,
// with or without bonds, no rolling resistance or viscous damping. Every other law runs the
// scalar kernel.
inline bool vector_kernel_covers(StiffnessMode stiffness, bool rolling, bool viscous) {
  return stiffness == StiffnessMode::contact_modulus && !rolling && !viscous;
}

// Seconds spent per stage of the step, always collected: a steady_clock read at each stage
// boundary (five a step, ~0.1 us against a 10,000-grain step's ~700 us), never per grain.
// `neighbours`: the rebuild check and the rebuilds (the pair list, wall candidates, time step).
// `pairs`: the pair forces (on several threads up to the barrier, so it holds the wait there).
// `grains`: the one pass per grain: its pair forces gathered, its wall and held forces, the
// integration. `walls`: the walls' force sums and motion, the energy guard, the rest of the step.
struct StageSeconds {
  double neighbours = 0, pairs = 0, grains = 0, walls = 0;
  double total() const { return neighbours + pairs + grains + walls; }
  StageSeconds& operator+=(const StageSeconds& o) {
    neighbours += o.neighbours;
    pairs += o.pairs;
    grains += o.grains;
    walls += o.walls;
    return *this;
  }
  friend StageSeconds operator-(StageSeconds a, const StageSeconds& b) {
    a.neighbours -= b.neighbours;
    a.pairs -= b.pairs;
    a.grains -= b.grains;
    a.walls -= b.walls;
    return a;
  }
};

// One wall contact of the last step (the scene's scratch): its force on the grain, normal force
// (0: the candidate did not touch) and stiffness.
struct WallHit {
  Vec3 f;
  double fn = 0, kw = 0;
};

struct StepStats {
  std::uint64_t steps = 0;
  std::uint64_t neighbour_builds = 0;
  std::uint64_t particle_steps = 0;
  // The eigenvalue bound: its power iterations' cost, and how often a growing fastest mode cut
  // the step (each cut: the estimated limit times kStepCut).
  std::uint64_t eigen_iterations = 0;
  double eigen_seconds = 0;
  std::uint64_t step_cuts = 0;
  StageSeconds seconds;
};

class Scene {
 public:
  Grains grains;
  std::vector<Wall> walls;
  ContactLaw law;
  SceneSettings settings;
  PairList pairs;
  // Forces held on the grains between updates of their source (the pore fluid's), added every
  // step after the contacts, before integration; empty: none, else one per grain.
  std::vector<Vec3> held_forces;

  double time = 0;
  double dt = 0;
  StepStats stats;

  // Call after grains, walls and the law are set (and after any radius change made outside
  // scale_radii): builds the neighbour list and the time step.
  void initialise();
  void step();
  void run(std::uint64_t n) {
    for (std::uint64_t k = 0; k < n; ++k) step();
  }

  // Multiplies all radii (preparation by radius expansion), masses follow the density.
  void scale_radii(double factor, double density_kg_m3, double mass_scaling);
  // Installs bonds on every touching pair (contact bond); returns how many.
  std::size_t install_bonds();
  void request_rebuild() { force_rebuild_ = true; }
  // Another bound or safety from now on: the neighbours and the step are rebuilt at once.
  void set_time_step(TimeStepBound bound, double safety);
  // Call after changing the law or the grains by hand: the energy guard starts afresh.
  void reset_energy_reference();
  // Added to every grain's stiffness sum for the critical step (the pore fluid's stiffness).
  double extra_stiffness_per_grain = 0;
  // The same per unit grain volume (N/m per m^3): the pore fluid's, which scales with the grain.
  double extra_stiffness_per_volume = 0;

  // Diagnostics, computed on demand from the last step's forces.
  double kinetic_energy() const;
  double elastic_energy() const;
  double unbalanced_force_ratio() const;  // mean |net force| / mean |contact force|
  double coordination_number() const;     // 2 * contacts / grains (grain-grain)
  std::size_t contact_count() const;
  // Mean over touching pairs of overlap / (r_i + r_j): how far the grains are from rigid.
  double mean_overlap_ratio() const;
  std::size_t bond_count() const;
  std::uint64_t bonds_broken() const { return bonds_broken_; }
  double critical_time_step() const { return dt_critical_; }
  // The proven bound, min sqrt(m / k_sum) over grains (the critical step of TimeStepBound::grain).
  double grain_time_step_bound() const { return dt_grain_; }
  // TimeStepBound::eigenvalue: the last estimate of lambda_max (1/s^2; 0: none yet).
  double lambda_max_estimate() const { return lambda_estimate_; }
  double external_work() const { return external_work_ + external_work_walls_; }
  double max_speed() const;
  // Whether the last step's pair stage ran the AVX-512 kernel (reported with a run's cost).
  bool vector_pair_kernel_used() const { return vector_pair_kernel_used_; }

 private:
  void rebuild_neighbours();
  bool needs_rebuild() const;
  // Whether a step opens parallel regions: enough grains (parallel_min_grains) and threads.
  bool runs_parallel() const;
  [[noreturn]] void throw_escape(std::size_t wall, std::size_t grain) const;
  void check_energy();
  void check_fastest_mode();
  void update_time_step();
  double estimate_stability_limit();

  PairList spare_pairs_;  // the list before the last build: its buffers are reused
  NeighbourScratch neighbour_scratch_;
  std::vector<double> stiffness_sum_, rotational_stiffness_sum_;  // update_time_step's, per grain
  std::vector<Vec3> position_at_build_;
  std::vector<Vec3> torque_sum_;  // per grain, the pair kernel's scatter scratch
  std::vector<double> wall_ref_at_build_;
  std::vector<std::vector<std::uint32_t>> wall_candidates_;
  std::vector<std::vector<WallHit>> wall_hits_;  // per wall, per candidate
  ThreadShares pair_shares_, grain_shares_;     // the threads' shares of the two passes
  double radius_growth_ = 0;     // max radius increase since the last build, m
  double max_displacement_ = 0;  // max grain displacement since the last build, m
  double skin_ = 0;
  double dt_critical_ = 0;
  double dt_grain_ = 0;
  // The eigenvalue bound's state: the top eigenvector's estimate (warm start), scratch, the
  // walls and extra stiffness as springs, the estimate and the factor left after cuts.
  std::vector<double> eigen_vector_, eigen_scratch_, extra_k_;
  ScaledStiffness stiffness_operator_;
  double lambda_estimate_ = 0;
  double eigen_scale_ = 1;
  // The fastest-mode check: velocities one step before the energy check, and its kinetic energy.
  std::vector<Vec3> velocity_before_check_, spin_before_check_;
  double kinetic_at_last_check_ = -1;
  bool flipped_at_last_check_ = false;
  bool force_rebuild_ = true;
  bool vector_pair_kernel_used_ = false;
  std::uint64_t bonds_broken_ = 0;
  double external_work_ = 0;        // by gravity and extra forces, J
  double external_work_walls_ = 0;  // by the walls, J
  double energy_reference_ = -1;    // kinetic + elastic at the first check
  double work_at_reference_ = 0;
};

}  // namespace vgl::engine
