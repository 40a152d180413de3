// The laboratory procedure: preparation, isotropic consolidation, (bonds), shearing.
#include "vgl/lab/run.hpp"

#include <omp.h>

#include <algorithm>
#include <cstdlib>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <numbers>
#include <sstream>

#include "vgl/engine/pore_fluid.hpp"
#include "vgl/lab/estimate.hpp"
#include "vgl/lab/specimen.hpp"
#include "vgl/lab/triaxial_cell.hpp"

namespace vgl::lab {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Adds the seconds of its scope to a stage's count (a clock read at each end, never per grain).
struct StageTimer {
  double& seconds;
  Clock::time_point t0 = Clock::now();
  explicit StageTimer(double& s) : seconds(s) {}
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;
  ~StageTimer() { seconds += seconds_since(t0); }
};

// The lab's stages around the engine's step: the fluid steps (PoreFluid::update and what
// follows it), the wall servos, and the records (measure, the sink, snapshots).
struct LabSeconds {
  double fluid = 0, servo = 0, records = 0;
};
// Where the stage clocks stood when a phase began.
struct StageMark {
  engine::StageSeconds engine;
  LabSeconds lab;
};

// A phase's seconds per stage, as cost.phases.<phase>.stages_s has them: the engine's four, the
// lab's three, and "other" (the phase's wall time not in any of them: setup, probes' fluid
// setup, the progress reports).
nlohmann::json stages_json(const engine::StageSeconds& e, const LabSeconds& lab, double wall_s) {
  const double counted = e.total() + lab.fluid + lab.servo + lab.records;
  return {{"neighbours", e.neighbours}, {"pairs", e.pairs},       {"grains", e.grains},
          {"walls", e.walls},           {"fluid", lab.fluid},     {"servo", lab.servo},
          {"records", lab.records},     {"other", std::max(0.0, wall_s - counted)}};
}

// How the engine threads wait at barriers (vgl chooses it at start, cli/main.cpp): "spin N"
// (GOMP_SPINCOUNT), or OMP_WAIT_POLICY's value, or "default".
std::string wait_policy() {
  if (const char* n = std::getenv("GOMP_SPINCOUNT")) return std::string("spin ") + n;
  if (const char* p = std::getenv("OMP_WAIT_POLICY")) return p;
  return "default";
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

// Shares of the whole test's work, for progress and the ETA.
struct PhasePlan {
  double preparation = 0.15, consolidation = 0.15, shearing = 0.70;
};

class Run {
 public:
  Run(const TestRequest& r, TestSink& sink, SpecimenCache* cache)
      : req_(r), sink_(sink), cell_(r), cache_(cache), known_(known_preparation(r, cache)),
        known_besides_specimen_(known_ == PreparationKnown::specimen ? known_preparation(r, cache, false) : known_) {
    // The shares from the up-front estimate (for the threads this run has), so the ETA is right early.
    const RunEstimate e = estimate_run(r, omp_get_max_threads(), false, known_);  // shares: the probe's factor cancels
    if (e.seconds > 0 && e.shearing.seconds > 0) {
      plan_.shearing = std::clamp(e.shearing.seconds / e.seconds, 0.05, 0.95);
      plan_.preparation = plan_.consolidation = 0.5 * (1 - plan_.shearing);
    }
  }

  TestResult execute();

 private:
  void report(const std::string& phase, double phase_start, double phase_share, double phase_fraction);
  void poll_cancel() const {
    if (sink_.cancelled()) throw TestCancelled();
  }
  void obtain_specimen();
  void check_overlap();
  void shear();
  void shear_monotonic();
  void shear_cyclic();
  void shear_load_step();
  void lateral_control();
  TriaxialRecord measure() const;
  void mark_shearing_start();
  void use_shearing_time_step();
  void take_snapshot(double axial_strain);
  void check_specimen() const;
  void count_phase(const std::string& name, Clock::time_point t0, std::uint64_t steps0, const StageMark& mark,
                   std::uint64_t extra_steps = 0);
  StageMark stage_mark() const {
    engine::StageSeconds e = cell_.scene.stats.seconds;
    e += probe_seconds_;
    return {e, lab_seconds_};
  }
  void record();
  void step();
  engine::PoreFluidSettings fluid_settings(bool sealed) const;
  void attach_fluid(TriaxialCell& cell, engine::PoreFluid& fluid, bool sealed) const;
  int coupling_interval(const engine::PoreFluid& fluid, double dt) const;
  struct FluidClock {  // when the next fluid step is due
    std::uint64_t steps_since = 0;
    int interval = 1;
    double time = 0;
  };
  void couple_fluid(TriaxialCell& cell, engine::PoreFluid& fluid, FluidClock& clock);
  double measure_skeleton_bulk_modulus(double increment_pa);
  double measure_constrained_modulus(double increment_pa);
  // A drained copy's response to an axial increment: its axial strain and the stress change measured.
  struct DrainedStep {
    double axial_strain, axial_stress_change_pa;
    double gauge_strain;  // between the interior gauge's bands (0 without one)
  };
  DrainedStep drained_step(double increment_pa, bool lateral_servo, const std::string& what);
  struct Gauge;
  static Gauge interior_gauge(const TriaxialCell& cell);
  void note_small_fluid_cells();
  TriaxialCell drained_probe() const;
  double run_b_check(double increment_pa, double bulk_modulus_pa);
  void settle_isotropic(TriaxialCell& cell, engine::PoreFluid* fluid, double target_pa, double tolerance_pa,
                        const std::string& what, bool axial_only = false, std::optional<double> lateral_pa = {},
                        const std::function<double()>& measured = {});
  double grain_density() const { return req_.material.density_kg_m3 * cell_.mass_scaling(); }
  std::string fluid_description() const;
  nlohmann::json fluid_stage_summary();
  nlohmann::json consolidation_summary() const;

  const TestRequest& req_;
  TestSink& sink_;
  TriaxialCell cell_;
  SpecimenCache* cache_;
  PreparationKnown known_;  // what the cache held as the run began: the estimate's preparation
  PreparationKnown known_besides_specimen_;  // ... should its specimen prove unreadable
  PhasePlan plan_;
  Clock::time_point start_ = Clock::now();
  nlohmann::json cost_phases_ = nlohmann::json::object();
  nlohmann::json notes_ = nlohmann::json::array();
  std::vector<TriaxialRecord> records_;
  int snapshot_index_ = 0;
  std::size_t next_snapshot_ = 0;

  // State at the start of shearing.
  double h0_ = 0, r0_ = 0, wx0_ = 0, wy0_ = 0, v0_ = 0;
  double confining_ = 0;
  double time0_ = 0;
  double porosity_consolidated_ = 0;
  nlohmann::json state_ = nullptr;                            // how the specimen was obtained
  nlohmann::json packing_start_ = nullptr, packing_end_ = nullptr;  // coordination and fabric
  double overlap_consolidated_ = 0;  // mean overlap / (r_i + r_j) at the end of consolidation
  std::size_t bonds_installed_ = 0;
  int cycles_done_ = 0;
  double shearing_fraction_done_ = 1;  // of the shearing time asked (a cyclic test may stop early)
  std::optional<double> cycles_to_liquefaction_;
  double max_volume_error_ = 0;
  // When shearing began (mark_shearing_start), per grain.
  std::vector<engine::Vec3> position0_;
  std::vector<std::uint8_t> layer_;
  std::vector<int> bonds0_;

  // The pore fluid, present only when the test models one (undrained, or drained with a fluid).
  std::unique_ptr<engine::PoreFluid> fluid_;
  double back_pressure_ = 0;
  double bulk_modulus_used_ = 0;
  nlohmann::json fluid_summary_ = nullptr;
  std::optional<double> skempton_b_;
  FluidClock fluid_clock_;
  int interval_min_ = 1 << 30, interval_max_ = 0;  // coupling intervals used in shearing
  double cavitation_strain_ = -1;                  // axial strain where a cell first cavitated
  double lowest_cell_pressure_ = 1e300;            // the lowest cell's excess pressure in shearing (Pa)
  std::uint64_t probe_steps_ = 0;                  // steps of the probes' copies (settle_isotropic)
  engine::StageSeconds probe_seconds_;             // and their engine's seconds per stage
  LabSeconds lab_seconds_;
  // A load step: the settlement the drained skeleton reaches under it (from a drained copy),
  // the denominator of the degree of consolidation.
  double final_settlement_m_ = 0;
  // A load step's interior gauge (a local strain gauge, clear of the platens' soft contact layer):
  // the grains of two bands at a quarter and three quarters of the height, their mean heights'
  // distance at the start, its drained copy's shortening, and its shortening at each record.
  struct Gauge {
    std::vector<std::uint32_t> low, high;
    double z_low = 0, z_high = 0;  // the bands' mean heights above the bottom platen at the start
    double length(const engine::Grains& g) const;
  };
  std::optional<Gauge> gauge_;
  double gauge_final_m_ = 0;
  std::vector<double> gauge_shortening_;
};

// Absolute pressures for cavitation (model.md section 7): water at 20 C, the sea-level atmosphere.
constexpr double kVapourPressurePa = 2.3e3, kAtmosphericPa = 101.325e3;

void Run::report(const std::string& phase, double phase_start, double phase_share, double phase_fraction) {
  Progress p;
  p.phase = phase;
  p.fraction = std::clamp(phase_start + phase_share * std::clamp(phase_fraction, 0.0, 1.0), 0.0, 1.0);
  const double elapsed = seconds_since(start_);
  p.eta_s = p.fraction > 1e-3 ? elapsed * (1 - p.fraction) / p.fraction : 0;
  sink_.on_progress(p);
}

void Run::count_phase(const std::string& name, Clock::time_point t0, std::uint64_t steps0, const StageMark& mark,
                      std::uint64_t extra_steps) {
  const double wall = seconds_since(t0);
  const std::uint64_t steps = cell_.scene.stats.steps - steps0 + extra_steps;
  const double ps = static_cast<double>(steps) * static_cast<double>(cell_.scene.grains.size());
  const StageMark now = stage_mark();
  const LabSeconds lab{now.lab.fluid - mark.lab.fluid, now.lab.servo - mark.lab.servo,
                       now.lab.records - mark.lab.records};
  cost_phases_[name] = {{"wall_s", wall},
                        {"steps", steps},
                        {"particle_steps_per_s", wall > 0 ? ps / wall : 0},
                        {"stages_s", stages_json(now.engine - mark.engine, lab, wall)}};
}

// A record of the test's state, to the sink.
void Run::record() {
  const StageTimer timer{lab_seconds_.records};
  records_.push_back(measure());
  sink_.on_record(records_.back());
  check_specimen();
}

// DEM steps per fluid step: the request's, or the longest within the held-force limit (at most
// the quality level's cap). A request beyond the limit is refused when the fluid is attached;
// later, as the time step or the drainage changes, the interval is kept within it.
int Run::coupling_interval(const engine::PoreFluid& fluid, double dt) const {
  const int limit = std::max(1, static_cast<int>(fluid.max_held_time_s(grain_density()) / dt));
  return std::min(coupling_interval_asked(req_), limit);
}

// The fluid step where one is due, before a DEM step; the fluid's stiffness follows into the time step.
void Run::couple_fluid(TriaxialCell& cell, engine::PoreFluid& fluid, FluidClock& clock) {
  auto& scene = cell.scene;
  if (clock.steps_since > 0 && clock.steps_since < static_cast<std::uint64_t>(clock.interval)) {
    ++clock.steps_since;
    return;
  }
  const StageTimer timer{lab_seconds_.fluid};
  fluid.update(scene.grains, cell.fluid_domain(), scene.time - clock.time);
  fluid.move_grain_forces(scene.held_forces);  // held until the next fluid step
  const int cavitated = fluid.cavitated_cells();
  cell.liquid_cell_fraction =
      cavitated > 0 ? 1 - static_cast<double>(cavitated) / static_cast<double>(fluid.cells()) : 1;
  clock.time = scene.time;
  clock.steps_since = 1;
  clock.interval = coupling_interval(fluid, scene.dt);
  scene.extra_stiffness_per_volume = fluid.stiffness_per_volume(scene.dt);
}

// One DEM step, with the fluid step before it where the test has a pore fluid.
void Run::step() {
  if (fluid_) {
    couple_fluid(cell_, *fluid_, fluid_clock_);
    if (fluid_clock_.steps_since == 1) {  // a fluid step: the interval to the next
      interval_min_ = std::min(interval_min_, fluid_clock_.interval);
      interval_max_ = std::max(interval_max_, fluid_clock_.interval);
      if (h0_ > 0) lowest_cell_pressure_ = std::min(lowest_cell_pressure_, fluid_->min_pressure());
    }
    if (cavitation_strain_ < 0 && fluid_->cavitated_cells() > 0 && h0_ > 0)
      cavitation_strain_ = (h0_ - cell_.height_m()) / h0_;
  }
  cell_.scene.step();
}

std::string Run::fluid_description() const {
  const FluidSpec& f = *req_.fluid;
  return "K_f " + fmt(bulk_modulus_used_) + " Pa, permeability " +
         (f.permeability_m2 ? fmt(*f.permeability_m2) + " m^2" : std::string("Kozeny-Carman")) +
         ", coupling interval " + std::to_string(interval_min_ <= interval_max_ ? interval_max_ : 0);
}

engine::PoreFluidSettings Run::fluid_settings(bool sealed) const {
  const FluidSpec& f = *req_.fluid;
  engine::PoreFluidSettings s;
  s.bulk_modulus_pa = bulk_modulus_used_ > 0 ? bulk_modulus_used_ : f.bulk_modulus_pa;
  s.viscosity_pa_s = f.viscosity_pa_s;
  s.kozeny_carman_factor = f.kozeny_carman_factor;
  s.permeability_m2 = f.permeability_m2.value_or(0);
  s.grain_diameter_m = cell_.mean_diameter_m();
  s.implicit = f.solver == FluidSolver::implicit;
  s.min_pressure_pa = kVapourPressurePa - kAtmosphericPa - back_pressure_;
  // Cells of about 4 mean diameters (model.md: 3 to 6), at least one per direction.
  const double size = f.cell_size_m.value_or(4 * cell_.mean_diameter_m());
  const auto count = [&](double length) { return std::max(1, static_cast<int>(std::lround(length / size))); };
  const double H = cell_.height_m();
  if (cell_.cylinder()) {
    const double R = cell_.radius_m();
    s.n1 = count(R);
    s.n2 = std::max(1, static_cast<int>(std::lround(std::numbers::pi * R / size)));
    s.n3 = count(H);
  } else {
    s.n1 = count(cell_.width_x_m());
    s.n2 = count(cell_.width_y_m());
    s.n3 = count(H);
  }
  if (!sealed) {
    const DrainageBoundary b = req_.test.drainage_boundary;
    s.drained_bottom = s.drained_top = b != DrainageBoundary::lateral;
    s.drained_lateral = b != DrainageBoundary::platens;
  }
  return s;
}

// Wires a fluid into a cell: the pressure on its walls, the servo gain, forces on the grains.
void Run::attach_fluid(TriaxialCell& cell, engine::PoreFluid& fluid, bool sealed) const {
  const double u0 = back_pressure_;
  cell.pore_pressure = [&cell, &fluid, u0](std::size_t w) {
    if (w == cell.bottom()) return u0 + fluid.bottom_pressure();
    if (w == cell.top()) return u0 + fluid.top_pressure();
    return u0 + fluid.lateral_pressure();
  };
  cell.scene.held_forces = fluid.grain_forces();
  // The time step: the stiffness the fluid presents to a cell's grains moving together, over one step.
  auto& scene = cell.scene;
  const double rho = grain_density();
  const double dt_contacts = scene.dt;
  double dt = dt_contacts;
  for (int k = 0; k < 3; ++k) {  // dt and the drained stiffness over dt settle in a few rounds
    const double kappa = fluid.stiffness_per_volume(dt);
    const double safety = scene.settings.time_step_safety;  // dt_contacts is safety sqrt(m / k)
    dt = 1 / std::sqrt(1 / (dt_contacts * dt_contacts) + kappa / (rho * safety * safety));
  }
  scene.extra_stiffness_per_volume = fluid.stiffness_per_volume(dt);
  const int requested = req_.numerics.fluid_coupling_interval;
  const int limit = std::max(1, static_cast<int>(fluid.max_held_time_s(rho) / dt));
  if (requested > limit)
    throw SimulationError("numerics.fluid_coupling_interval " + std::to_string(requested) +
                          " is unstable for this pore fluid: the fluid forces held over " + std::to_string(requested) +
                          " steps of " + fmt(dt) + " s outrun the fluid's stiffness on a cell's grains (K_f " +
                          fmt(fluid_settings(sealed).bulk_modulus_pa) + " Pa, drainage time " +
                          fmt(fluid.drainage_time_s()) + " s); the stable limit is " + std::to_string(limit) +
                          " (leave it out to have it chosen)");
  // The servo's fluid term: the pressure behind the lateral wall answers the volume it sweeps,
  // measured by one fluid step of a coupling interval on a fresh copy of the fluid (sealed: all
  // of K_f / V_v; drained: what the drainage leaves of it). The pressure answers only at the next
  // fluid step, so the servo sees it as stiffer by the interval, or it would overshoot by that.
  const int m = std::min(coupling_interval_asked(req_), limit);
  engine::PoreFluid probe(fluid_settings(sealed), cell.fluid_domain(), scene.grains);
  engine::FluidDomain squeezed = cell.fluid_domain();
  constexpr double kSqueeze = 1e-6;
  if (squeezed.cylinder) {
    squeezed.radius *= 1 - kSqueeze;
  } else {
    squeezed.x0 *= 1 - kSqueeze;
    squeezed.x1 *= 1 - kSqueeze;
    squeezed.y0 *= 1 - kSqueeze;
    squeezed.y1 *= 1 - kSqueeze;
  }
  const double dv = cell.fluid_domain().volume() - squeezed.volume();
  cell.fluid_coupling_interval = m;
  probe.update(scene.grains, squeezed, m * dt);
  cell.fluid_volume_stiffness = std::max(probe.lateral_pressure(), 0.0) / dv * m;
  // The same behind the platens (sealed where only the lateral wall drains): the lateral wall's term
  // is the stiffer of the two, or a sealed platen's servo overshoots against the water. Where the
  // platens drain, no water stands behind them: their servo answers the grains alone (with the
  // lateral wall's term it lagged a load step by 10% of the increment early on, and with its integral
  // term added it swung the load by 1.6%).
  engine::PoreFluid axial_probe(fluid_settings(sealed), cell.fluid_domain(), scene.grains);
  engine::FluidDomain pressed = cell.fluid_domain();
  pressed.z1 -= kSqueeze * (pressed.z1 - pressed.z0);
  axial_probe.update(scene.grains, pressed, m * dt);
  const double dv_axial = cell.fluid_domain().volume() - pressed.volume();
  cell.platen_fluid_volume_stiffness = std::max(axial_probe.top_pressure(), 0.0) / dv_axial * m;
  cell.fluid_volume_stiffness = std::max(cell.fluid_volume_stiffness, cell.platen_fluid_volume_stiffness);
  if (sealed) cell.fluid_volume_stiffness = std::max(cell.fluid_volume_stiffness, fluid.sealed_volume_stiffness() * m);
  if (sealed || req_.test.drainage_boundary == DrainageBoundary::lateral) cell.platen_fluid_volume_stiffness = cell.fluid_volume_stiffness;
  scene.request_rebuild();  // the time step now accounts for the fluid
  scene.reset_energy_reference();
}

// A probe's increment ends when what it measures has settled: the change still to come,
// extrapolated geometrically from the last three checks, below this fraction of the change so
// far (the stresses are measured too, so they need only be near the increment). Against full
// equilibrium (the stress within 2% of the increment): K_skel within 0.3%, B within 0.2%, the
// b_check phase 1.4-2.6x cheaper (docs/benchmarks.md, "Preparation to a state").
constexpr double kProbeSettled = 0.01;
constexpr double kProbeStressTolerance = 0.1;  // of the increment, where the stresses are measured

// Brings every wall of a cell to the same total stress and waits for equilibrium, or, given
// what a probe measures, until that has settled near it.
// axial_only: the platens servoed, the lateral walls held (a constrained, oedometric increment).
// lateral_pa (with axial_only): the lateral walls servoed to it instead of held.
void Run::settle_isotropic(TriaxialCell& cell, engine::PoreFluid* fluid, double target, double tolerance_pa,
                           const std::string& what, bool axial_only, std::optional<double> lateral_pa,
                           const std::function<double()>& measured) {
  const double max_speed = 1.0 * cell.height_m();
  const double unbalanced_max = req_.test.consolidation.unbalanced_force_max;
  int converged = 0;
  FluidClock clock;
  clock.time = cell.scene.time;
  const double q0 = measured ? measured() : 0;
  double q1 = q0, d1 = 0;  // the last check's value and change
  // A probe's copy steps its own scene: its engine seconds count in the phase (the cell's own
  // are in its scene's stats already).
  const engine::StageSeconds e0 = cell.scene.stats.seconds;
  const auto count_probe = [&] {
    if (&cell != &cell_) probe_seconds_ += cell.scene.stats.seconds - e0;
  };
  for (std::uint64_t k = 0; k < 1'000'000; ++k) {
    if (fluid) couple_fluid(cell, *fluid, clock);
    {
      const StageTimer timer{lab_seconds_.servo};
      if (axial_only) {
        cell.stop_walls();
        cell.servo_axial(target, max_speed);
        if (lateral_pa) cell.servo_lateral(*lateral_pa, max_speed);
      } else {
        cell.servo_isotropic(target, max_speed);
      }
    }
    cell.scene.step();
    if (k % 100 != 0) continue;
    poll_cancel();
    double worst = 0;
    for (std::size_t w = 0; w < cell.scene.walls.size(); ++w) {
      const bool platen = w == cell.bottom() || w == cell.top();
      if (!axial_only || platen) worst = std::max(worst, std::abs(cell.total_stress_pa(w) - target));
      if (axial_only && !platen && lateral_pa) worst = std::max(worst, std::abs(cell.total_stress_pa(w) - *lateral_pa));
    }
    bool settled = worst < tolerance_pa && cell.scene.unbalanced_force_ratio() < unbalanced_max;
    if (measured) {
      const double q = measured(), d = q - q1;
      // Changes shrinking by r per check leave d r / (1 - r) to come.
      const double r = d1 != 0 ? std::abs(d / d1) : 1;
      settled = settled && k >= 200 && r < 1 && std::abs(d) * r / (1 - r) < kProbeSettled * std::abs(q - q0);
      q1 = q;
      d1 = d;
      converged = settled ? 3 : 0;
    } else {
      converged = settled ? converged + 1 : 0;
    }
    if (converged >= 3) {
      cell.stop_walls();
      probe_steps_ += k + 1;
      count_probe();
      return;
    }
  }
  count_probe();
  throw SimulationError(what + " did not reach equilibrium in 1,000,000 steps");
}

// A copy of the specimen without its pore fluid, at the material's friction: the drained
// skeleton the modulus probes load (the specimen itself is untouched).
TriaxialCell Run::drained_probe() const {
  TriaxialCell probe = cell_;
  probe.pore_pressure = {};
  probe.fluid_volume_stiffness = probe.platen_fluid_volume_stiffness = 0;
  probe.scene.held_forces.clear();
  probe.scene.extra_stiffness_per_grain = 0;
  probe.scene.extra_stiffness_per_volume = 0;
  probe.scene.law.friction = req_.material.friction;
  probe.scene.reset_energy_reference();
  return probe;
}

// K_skel = dp / dev from a drained isotropic increment on a copy of the specimen, with the
// material's friction, both measured (a lower friction than the preparation's lets some
// contacts slip in the rest).
double Run::measure_skeleton_bulk_modulus(double increment_pa) {
  TriaxialCell probe = drained_probe();
  const double target = req_.test.confining_pressure_pa - back_pressure_;
  // The copy first rests at the consolidation stress: consolidation's criteria leave a creep
  // that, in the increment, took K_skel 10% low (10,000 grains, porosity 0.436).
  settle_isotropic(probe, nullptr, target, 0.02 * increment_pa, "the rest before the drained increment for K_skel");
  const auto mean_stress = [&probe] { return (probe.axial_stress_pa() + 2 * probe.lateral_stress_pa()) / 3; };
  const double v0 = probe.volume_m3(), p0 = mean_stress();
  settle_isotropic(probe, nullptr, target + increment_pa, kProbeStressTolerance * increment_pa,
                   "the drained increment for K_skel", false, {}, [&probe] { return probe.volume_m3(); });
  const double ev = (v0 - probe.volume_m3()) / v0;
  if (ev <= 0) throw SimulationError("the drained increment for K_skel did not compress the specimen");
  return (mean_stress() - p0) / ev;
}

// The drained constrained modulus M = dsigma_a / de_a (for c_v): the platens take an increment,
// the lateral walls held.
double Run::measure_constrained_modulus(double increment_pa) {
  const DrainedStep r = drained_step(increment_pa, false, "the constrained increment for M");
  return r.axial_stress_change_pa / r.axial_strain;
}

// The axial strain a drained copy of the specimen reaches under an axial increment, the lateral
// walls held or kept at the (effective) cell pressure.
Run::DrainedStep Run::drained_step(double increment_pa, bool lateral_servo, const std::string& what) {
  TriaxialCell probe = drained_probe();
  const double target = req_.test.confining_pressure_pa - back_pressure_;
  settle_isotropic(probe, nullptr, target, 0.02 * increment_pa, "the rest before " + what);
  const double h0 = probe.height_m(), s0 = probe.axial_stress_pa();
  const double g0 = gauge_ ? gauge_->length(probe.scene.grains) : 0;
  settle_isotropic(probe, nullptr, target + increment_pa, kProbeStressTolerance * increment_pa, what, true,
                   lateral_servo ? std::optional<double>(target) : std::nullopt, [&probe] { return probe.height_m(); });
  const double ea = (h0 - probe.height_m()) / h0;
  if (ea <= 0) throw SimulationError(what + " did not compress the specimen");
  const double eg = gauge_ ? (g0 - gauge_->length(probe.scene.grains)) / g0 : 0;
  return {ea, probe.axial_stress_pa() - s0, eg};
}

// Model.md's fluid cells are 3 to 6 mean grain diameters. Below 3 the coupled consolidation was
// measured ahead of Terzaghi's series (a drained load step, 2026-12-16: t50 -22% at 2.1 and 1.6
// diameters, within 6% at 3.2 and 4.3): a drained test on such cells is noted, not refused (the
// request may want the finer pressure field, and an undrained test is not affected).
void Run::note_small_fluid_cells() {
  constexpr double kMinCellDiameters = 3;
  const engine::PoreFluidSettings s = fluid_settings(false);
  const double H = cell_.height_m();
  const double cell = cell_.cylinder() ? std::min(cell_.radius_m() / s.n1, H / s.n3)
                                       : std::min({cell_.width_x_m() / s.n1, cell_.width_y_m() / s.n2, H / s.n3});
  const double diameters = cell / cell_.mean_diameter_m();
  if (diameters < kMinCellDiameters)
    notes_.push_back("fluid.cell_size_m: the fluid cells are " + fmt(diameters) +
                     " mean grain diameters across at their narrowest, below the 3 to 6 the model is checked at "
                     "(docs/model.md section 4); on such cells a drained load step consolidated up to 22% ahead of "
                     "Terzaghi's series");
}

// The interior gauge: the grains whose centres lie within 0.2-0.3 and 0.7-0.8 of the height.
Run::Gauge Run::interior_gauge(const TriaxialCell& cell) {
  const engine::FluidDomain d = cell.fluid_domain();
  const double H = d.z1 - d.z0;
  Gauge g;
  const auto& pos = cell.scene.grains.position;
  for (std::size_t k = 0; k < pos.size(); ++k) {
    const double f = (pos[k].z - d.z0) / H;
    if (f >= 0.2 && f <= 0.3) g.low.push_back(static_cast<std::uint32_t>(k));
    if (f >= 0.7 && f <= 0.8) g.high.push_back(static_cast<std::uint32_t>(k));
  }
  if (g.low.empty() || g.high.empty()) throw SimulationError("the load step's interior gauge found no grains in its bands");
  const auto mean_z = [&](const std::vector<std::uint32_t>& band) {
    double z = 0;
    for (std::uint32_t k : band) z += pos[k].z;
    return z / static_cast<double>(band.size()) - d.z0;
  };
  g.z_low = mean_z(g.low);
  g.z_high = mean_z(g.high);
  return g;
}

double Run::Gauge::length(const engine::Grains& grains) const {
  const auto mean_z = [&](const std::vector<std::uint32_t>& band) {
    double z = 0;
    for (std::uint32_t k : band) z += grains.position[k].z;
    return z / static_cast<double>(band.size());
  };
  return mean_z(high) - mean_z(low);
}

// Skempton's B: an undrained isotropic increment on a copy of the specimen, B = du / dsigma.
double Run::run_b_check(double increment_pa, double bulk_modulus_pa) {
  TriaxialCell probe = cell_;
  probe.scene.law.friction = req_.material.friction;  // the B of the soil tested, not of its preparation
  engine::PoreFluidSettings settings = fluid_settings(true);
  settings.bulk_modulus_pa = bulk_modulus_pa;
  engine::PoreFluid fluid(settings, probe.fluid_domain(), probe.scene.grains);
  attach_fluid(probe, fluid, true);
  const double target = req_.test.confining_pressure_pa;
  const auto mean_total_stress = [&probe] {  // p = (sigma_1 + 2 sigma_3) / 3
    return (probe.total_axial_stress_pa() + 2 * probe.total_lateral_stress_pa()) / 3;
  };
  // As in the laboratory, the sealed specimen first rests at its consolidation stress until the
  // pore pressure is steady: a loose packing still creeps, and against water as stiff as 2.2 GPa
  // a pore volume change of 1e-5 is 22 kPa. B is then the pressure change over the stress change.
  double u_ref = fluid.mean_pressure();
  for (int rest = 0; rest < 50; ++rest) {  // steady: less than 0.5% of the increment per rest
    settle_isotropic(probe, &fluid, target, kProbeStressTolerance * increment_pa, "the b_check rest before the increment");
    const double u = fluid.mean_pressure();
    const bool steady = std::abs(u - u_ref) < 0.005 * increment_pa;
    u_ref = u;
    if (steady) break;
  }
  const double stress_ref = mean_total_stress();
  settle_isotropic(probe, &fluid, target + increment_pa, kProbeStressTolerance * increment_pa, "the b_check increment",
                   false, {}, [&fluid] { return fluid.mean_pressure(); });
  return (fluid.mean_pressure() - u_ref) / (mean_total_stress() - stress_ref);
}

void Run::check_specimen() const {
  // A triaxial specimen whose grains all lost contact, or whose stresses are not finite, has gone wrong.
  const double s1 = cell_.axial_stress_pa(), s3 = cell_.lateral_stress_pa();
  if (!std::isfinite(s1) || !std::isfinite(s3))
    throw SimulationError("wall stresses became non-finite: the time step is too large for the stiffness");
  // A lateral servo that lost its stress would go on reporting a test at another confinement
  // (it holds sigma_3 within 0.1% where it works). Beyond a fifth of the cell pressure: stop.
  const auto& t = req_.test;
  const bool servoed = t.drainage != Drainage::constant_volume &&
                       (t.loading.type != LoadingType::load_step || t.loading.lateral != LateralWall::held);
  const double s3_total = cell_.total_lateral_stress_pa();
  if (servoed && std::abs(s3_total - confining_) > 0.2 * confining_ + 2e3) {
    std::string why = "the specimen deformed faster than the servo could follow (a slower strain rate lets it)";
    if (fluid_)
      why = "with a pore fluid its pressure answers the wall only every " +
            std::to_string(fluid_clock_.interval) + " steps (numerics.fluid_coupling_interval): a shorter one keeps the servo in step";
    throw SimulationError("the lateral servo lost the confining pressure: sigma_3 is " + fmt(s3_total / 1e3) +
                          " kPa against " + fmt(confining_ / 1e3) + " kPa at axial strain " +
                          fmt((h0_ - cell_.height_m()) / h0_) + "; " + why);
  }
}

// Linear contacts under a high pressure overlap so deeply that the porosity is no longer that
// of rigid grains (5 MPa on E_c = 5e7: overlaps of 9% and a porosity of 0.14). Overlap scales as
// sigma / E_c: refuse beyond 5% of r_i + r_j, note beyond 1%, and say what stiffness would do.
void Run::check_overlap() {
  constexpr double kNote = 0.01, kLimit = 0.05;
  const double ov = overlap_consolidated_;
  if (ov <= kNote) return;
  const auto& m = req_.material;
  const double factor = ov / kNote;  // stiffness multiple that brings the overlap to 1%
  const std::string advice = m.per_particle_stiffness
                                 ? "kn_n_per_m (and ks_n_per_m) of about " + fmt(factor * m.kn_n_per_m) + " N/m"
                                 : "contact_modulus_pa of about " + fmt(factor * m.contact_modulus_pa) + " Pa";
  const std::string what = "the mean contact overlap after consolidation is " + fmt(100 * ov) + "% of r_i + r_j at " +
                           fmt(req_.test.confining_pressure_pa - back_pressure_) + " Pa (porosity " +
                           fmt(porosity_consolidated_) + ")";
  if (ov > kLimit)
    throw SimulationError("consolidation: " + what +
                          ": the contacts are too soft for the confining pressure, so the grains no longer behave as "
                          "rigid and the porosity and strains are not those of the soil; use " +
                          advice + " (1% overlap; overlap scales as pressure / stiffness)");
  notes_.push_back(what + ": above 1%, strains include grain interpenetration; a " + advice + " would bring it to 1%");
}

// The specimen at its state (docs/request.md): from the cache or prepared, then restored into
// the cell. Shearing always starts from the value, so a reused specimen gives a fresh one's bits.
void Run::obtain_specimen() {
  const auto t0 = Clock::now();
  PreparationHooks hooks;
  hooks.progress = [&](double f) { report("preparation", 0, plan_.preparation + plan_.consolidation, f); };
  hooks.poll = [&] { poll_cancel(); };
  SpecimenReport how;
  const auto specimen = lab::obtain_specimen(req_, cache_, hooks, how);
  // The cache held no usable specimen after all (evicted, or written by an older layout): the
  // estimate result.json keeps is then of the preparation that ran (its curve may remain).
  if (known_ == PreparationKnown::specimen && !how.reused) known_ = known_besides_specimen_;
  cell_.restore(*specimen);
  state_ = state_summary(req_, *specimen, how.reused);
  const double wall = seconds_since(t0);
  const PreparationCost& c = how.cost;  // zero when reused
  const double n = static_cast<double>(specimen->radius.size());
  const double consolidation_wall = std::min(wall, c.consolidation_wall_s), growth_wall = wall - consolidation_wall;
  const auto rate = [n](std::uint64_t steps, double s) { return s > 0 ? static_cast<double>(steps) * n / s : 0; };
  // Preparation: placement, growth, the search and the restore; consolidation: the servo of every trial.
  nlohmann::json made = nlohmann::json::array();
  for (const SpecimenCost& m : c.made)
    made.push_back({{"preparation_friction", m.friction},
                    {"porosity", m.porosity},
                    {"growth_steps", m.growth_steps},
                    {"consolidation_steps", m.consolidation_steps},
                    {"range_end", m.range_end},
                    {"given_up", m.given_up}});
  // The preparation's servos and records are not split out: they are in "other".
  cost_phases_["preparation"] = {{"wall_s", growth_wall},
                                 {"steps", c.growth_steps},
                                 {"specimens_made", c.specimens},
                                 {"specimens", std::move(made)},
                                 {"reused", how.reused},
                                 {"particle_steps_per_s", rate(c.growth_steps, growth_wall)},
                                 {"stages_s", stages_json(c.growth_stages, {}, growth_wall)}};
  cost_phases_["consolidation"] = {{"wall_s", consolidation_wall},
                                   {"steps", c.consolidation_steps},
                                   {"particle_steps_per_s", rate(c.consolidation_steps, consolidation_wall)},
                                   {"stages_s", stages_json(c.consolidation_stages, {}, consolidation_wall)}};
}

TriaxialRecord Run::measure() const {
  const auto& scene = cell_.scene;
  TriaxialRecord r;
  r.time_s = scene.time - time0_;
  const double h = cell_.height_m();
  r.axial_strain = (h0_ - h) / h0_;
  r.radial_strain = cell_.cylinder() ? (r0_ - cell_.radius_m()) / r0_
                                     : 0.5 * ((wx0_ - cell_.width_x_m()) / wx0_ + (wy0_ - cell_.width_y_m()) / wy0_);
  const double v = cell_.volume_m3();
  r.volumetric_strain = (v0_ - v) / v0_;
  const double s1_eff = cell_.axial_stress_pa(), s3_eff = cell_.lateral_stress_pa();
  double u = back_pressure_;
  if (fluid_) {
    u = back_pressure_ + fluid_->mean_pressure();
    r.pore_pressure_center_pa = back_pressure_ + fluid_->centre_pressure();
    r.pore_pressure_max_pa = back_pressure_ + fluid_->max_pressure();
    r.pore_pressure_min_pa = back_pressure_ + fluid_->min_pressure();
    r.fluid_mass_error = fluid_->mass_error();
    r.sigma1_pa = cell_.total_axial_stress_pa();
    r.sigma3_pa = cell_.total_lateral_stress_pa();
  } else {
    if (req_.test.drainage == Drainage::constant_volume) u = confining_ - s3_eff;  // equivalent pore pressure
    r.pore_pressure_center_pa = u;
    r.pore_pressure_max_pa = u;
    r.pore_pressure_min_pa = u;
    r.sigma1_pa = s1_eff + u;
    r.sigma3_pa = s3_eff + u;
  }
  r.pore_pressure_pa = u;
  r.q_pa = r.sigma1_pa - r.sigma3_pa;
  r.p_pa = (r.sigma1_pa + 2 * r.sigma3_pa) / 3;
  r.p_eff_pa = r.p_pa - u;
  r.stress_ratio = r.p_eff_pa > 0 ? r.q_pa / r.p_eff_pa : 0;
  r.porosity = cell_.porosity();
  r.void_ratio = r.porosity / (1 - r.porosity);
  r.coordination = scene.coordination_number();
  r.fabric_anisotropy = packing_state(scene.grains, scene.pairs).fabric_anisotropy;
  r.bonds_broken = static_cast<double>(scene.bonds_broken());
  r.unbalanced_force = scene.unbalanced_force_ratio();
  const double rate = req_.test.loading.type == LoadingType::monotonic ? req_.test.loading.axial_strain_rate_per_s : 0;
  const double rho = req_.material.density_kg_m3 * cell_.mass_scaling();
  r.inertial_number = r.p_eff_pa > 0 ? rate * cell_.mean_diameter_m() * std::sqrt(rho / r.p_eff_pa) : 0;
  r.settlement_m = h0_ - h;
  r.pore_pressure_base_pa = fluid_ ? back_pressure_ + fluid_->base_pressure() : u;
  r.degree_of_consolidation = final_settlement_m_ > 0 ? r.settlement_m / final_settlement_m_ : 0;
  return r;
}

// Bonds each grain holds now (0 everywhere without bonds).
std::vector<int> bonds_per_grain(const engine::Scene& scene) {
  std::vector<int> count(scene.grains.size(), 0);
  const auto& p = scene.pairs;
  if (p.bonded.size() != p.size()) return count;
  for (std::size_t k = 0; k < p.size(); ++k)
    if (p.bonded[k]) {
      ++count[p.i[k]];
      ++count[p.j[k]];
    }
  return count;
}

// Positions, layers and bonds when shearing begins: displacements, the layer colouring and
// broken bonds are measured from them. Taken once; snapshots only read them.
// Shearing's time step: the request's bound and density scaling. Preparation, consolidation and the probes keep the
// grain bound, so the specimen (and the specimen cache) does not depend on it: the densest
// packing a preparation finds moved with the larger step (docs/benchmarks.md).
void Run::use_shearing_time_step() {
  cell_.set_mass_scaling(req_.numerics.density_scaling);
  if (req_.numerics.time_step_bound == TimeStepBound::eigenvalue)
    cell_.scene.set_time_step(engine::TimeStepBound::eigenvalue, req_.numerics.eigenvalue_safety);
}

void Run::mark_shearing_start() {
  const auto& g = cell_.scene.grains;
  position0_ = g.position;
  layer_.assign(g.size(), 0);
  const double zb = cell_.scene.walls[cell_.bottom()].point.z, h = cell_.height_m();
  for (std::size_t k = 0; k < g.size(); ++k)
    layer_[k] = static_cast<std::uint8_t>(std::clamp(static_cast<int>((g.position[k].z - zb) / h * kLayerCount), 0,
                                                     kLayerCount - 1));
  bonds0_ = bonds_per_grain(cell_.scene);
}

void Run::take_snapshot(double axial_strain) {
  const StageTimer timer{lab_seconds_.records};
  const auto& scene = cell_.scene;
  const auto& g = scene.grains;
  Snapshot s;
  s.index = snapshot_index_++;
  s.axial_strain = axial_strain;
  s.stage = "shearing";
  s.test_name = req_.name;
  s.confining_pressure_pa = req_.test.confining_pressure_pa;
  s.back_pressure_pa = back_pressure_;
  s.record = measure();
  s.shape = cell_.cylinder() ? "cylinder" : "cuboid";
  const std::size_t n = g.size();
  for (auto* v : {&s.x, &s.y, &s.z, &s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s}) v->resize(n);
  s.radius = g.radius;
  const std::vector<int> bonds = bonds_per_grain(scene);
  s.broken_bonds.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const engine::Vec3& p = g.position[k];
    const engine::Vec3 d = p - position0_[k];
    s.x[k] = p.x;
    s.y[k] = p.y;
    s.z[k] = p.z;
    s.vx[k] = g.velocity[k].x;
    s.vy[k] = g.velocity[k].y;
    s.vz[k] = g.velocity[k].z;
    s.dx[k] = d.x;
    s.dy[k] = d.y;
    s.dz[k] = d.z;
    s.rotation_rate_rad_s[k] = engine::norm(g.angular_velocity[k]);
    s.broken_bonds[k] = static_cast<std::uint16_t>(std::max(0, bonds0_[k] - bonds[k]));
  }
  s.layer = layer_;
  // Grain-grain contacts: the force on j split along the line of centres (i to j) and across it.
  const auto& pr = scene.pairs;
  for (std::size_t k = 0; k < pr.size(); ++k) {
    if (!pr.active[k]) continue;
    const engine::Vec3 c = g.position[pr.j[k]] - g.position[pr.i[k]];
    const double len = engine::norm(c);
    if (!(len > 0)) continue;
    const engine::Vec3 nrm = c * (1.0 / len);
    const double fn = engine::dot(pr.force[k], nrm);
    s.contact_i.push_back(pr.i[k]);
    s.contact_j.push_back(pr.j[k]);
    s.contact_normal_force_n.push_back(fn);
    s.contact_shear_force_n.push_back(engine::norm(pr.force[k] - nrm * fn));
  }
  if (fluid_) {
    s.pore_pressure_pa = fluid_->grain_pressures(g);
    for (auto& p : s.pore_pressure_pa) p += back_pressure_;
  }
  const auto& w = scene.walls;
  if (cell_.cylinder()) {
    const double R = cell_.radius_m();
    s.bounds[0] = -R;
    s.bounds[1] = R;
    s.bounds[2] = -R;
    s.bounds[3] = R;
  } else {
    s.bounds[0] = w[2].point.x;
    s.bounds[1] = w[3].point.x;
    s.bounds[2] = w[4].point.y;
    s.bounds[3] = w[5].point.y;
  }
  s.bounds[4] = w[0].point.z;
  s.bounds[5] = w[1].point.z;
  sink_.on_snapshot(s);
}

void Run::lateral_control() {
  const StageTimer timer{lab_seconds_.servo};
  const double max_speed = 1.0 * cell_.height_m();
  if (req_.test.drainage == Drainage::constant_volume) {
    cell_.hold_volume(v0_);
  } else if (fluid_) {
    // With a pore fluid the specimen changes volume only as fast as the fluid drains (grains and
    // water are nearly incompressible), so a proportional servo alone lags far behind. Feed
    // forward the lateral motion that keeps the volume; the servo, with the fluid's stiffness
    // in its gain and its integral term, adds what drains. (Feeding forward the last fluid
    // step's outflow as well fed the wall's own motion back at k = 1e-8 and interval 1:
    // sigma_3 swung from 88 to 122 kPa.)
    cell_.hold_volume(cell_.volume_m3());
    std::vector<double> feed_forward;
    for (std::size_t w : cell_.lateral()) feed_forward.push_back(cell_.scene.walls[w].velocity);
    cell_.servo_lateral(confining_, max_speed);
    for (std::size_t k = 0; k < cell_.lateral().size(); ++k)
      cell_.scene.walls[cell_.lateral()[k]].velocity += feed_forward[k];
  } else {
    cell_.servo_lateral(confining_, max_speed);
  }
}

void Run::shear() {
  auto& scene = cell_.scene;
  scene.law.friction = req_.material.friction;  // preparation friction ends with consolidation
  scene.reset_energy_reference();
  h0_ = cell_.height_m();
  v0_ = cell_.volume_m3();
  if (cell_.cylinder()) {
    r0_ = cell_.radius_m();
  } else {
    wx0_ = cell_.width_x_m();
    wy0_ = cell_.width_y_m();
  }
  confining_ = req_.test.confining_pressure_pa;
  time0_ = scene.time;
  mark_shearing_start();
  packing_start_ = to_json(packing_state(scene.grains, scene.pairs));
  if (req_.test.loading.type == LoadingType::monotonic)
    shear_monotonic();
  else if (req_.test.loading.type == LoadingType::cyclic)
    shear_cyclic();
  else
    shear_load_step();
}

void Run::shear_monotonic() {
  const auto& L = req_.test.loading;
  const auto& out = req_.output;
  const double closing = L.axial_strain_rate_per_s * h0_;
  double next_record = 0;
  const auto& snaps = out.snapshot_axial_strains;
  for (std::uint64_t k = 0;; ++k) {
    const double eps = (h0_ - cell_.height_m()) / h0_;
    if (eps >= next_record - 1e-12) {
      record();
      next_record += out.record_every_axial_strain;
    }
    while (next_snapshot_ < snaps.size() && eps >= snaps[next_snapshot_] - 1e-12) {
      take_snapshot(eps);
      ++next_snapshot_;
    }
    if (eps >= L.max_axial_strain) break;
    if (k % 500 == 0) {
      poll_cancel();
      report("shearing", plan_.preparation + plan_.consolidation, plan_.shearing, eps / L.max_axial_strain);
    }
    cell_.move_platens(closing);
    lateral_control();
    step();
    if (req_.test.drainage == Drainage::constant_volume)
      max_volume_error_ = std::max(max_volume_error_, std::abs(cell_.volume_m3() - v0_) / v0_);
  }
  cell_.stop_walls();
}

void Run::shear_cyclic() {
  auto& scene = cell_.scene;
  const auto& L = req_.test.loading;
  const double period = 1.0 / L.frequency_hz;
  const int samples_per_cycle = 50;
  const double record_dt = period / samples_per_cycle;
  double next_record = 0;
  const double max_speed = 1.0 * h0_;
  double cycle_min = 1e300, cycle_max = -1e300;
  int cycle = 0;
  const double sigma3_eff0 = cell_.lateral_stress_pa();
  for (std::uint64_t k = 0;; ++k) {
    const double t = scene.time - time0_;
    const double eps = (h0_ - cell_.height_m()) / h0_;
    cycle_min = std::min(cycle_min, eps);
    cycle_max = std::max(cycle_max, eps);
    if (t >= next_record) {
      record();
      next_record += record_dt;
      const auto& r = records_.back();
      const double ru = sigma3_eff0 > 0 ? (r.pore_pressure_pa - back_pressure_) / sigma3_eff0 : 0;
      if (!cycles_to_liquefaction_ &&
          (ru >= L.stop_pore_pressure_ratio || cycle_max - cycle_min >= L.stop_double_amplitude_strain)) {
        cycles_to_liquefaction_ = t / period;
        take_snapshot(eps);
        break;
      }
    }
    const int c = static_cast<int>(t / period);
    if (c > cycle) {  // a new cycle: the double amplitude is measured over each cycle
      cycle = c;
      cycles_done_ = c;
      cycle_min = cycle_max = eps;
      if (cycle >= L.cycles) break;
    }
    if (k % 500 == 0) {
      poll_cancel();
      report("shearing", plan_.preparation + plan_.consolidation, plan_.shearing, t / (period * L.cycles));
    }
    const double phase = std::sin(2 * std::numbers::pi * t / period);
    if (L.deviator_amplitude_pa) {
      const StageTimer timer{lab_seconds_.servo};
      cell_.servo_axial(cell_.total_lateral_stress_pa() + *L.deviator_amplitude_pa * phase, max_speed);
    } else {
      // Strain control: platens follow eps(t) = amplitude sin(2 pi f t).
      const double omega = 2 * std::numbers::pi / period;
      const double target_eps = *L.axial_strain_amplitude * std::sin(omega * (t + scene.dt));
      cell_.move_platens((target_eps - eps) * h0_ / scene.dt);
    }
    lateral_control();
    step();
    if (req_.test.drainage == Drainage::constant_volume)
      max_volume_error_ = std::max(max_volume_error_, std::abs(cell_.volume_m3() - v0_) / v0_);
  }
  shearing_fraction_done_ = std::min(1.0, (scene.time - time0_) / (period * L.cycles));
  cell_.stop_walls();
}

// Consolidation under a load step: the total axial stress rises by the increment at once (as fast
// as the platen servo brings it) and is held; the lateral walls are held (oedometric) or kept at
// the cell pressure. Recorded at even times; the degree of consolidation is the settlement over
// the drained copy's.
void Run::shear_load_step() {
  auto& scene = cell_.scene;
  const auto& L = req_.test.loading;
  constexpr int kRecords = 250;
  const double target = confining_ + *L.axial_stress_increment_pa, record_dt = L.duration_s / kRecords;
  const double max_speed = 1.0 * h0_;
  double next_record = 0;
  take_snapshot(0);
  for (std::uint64_t k = 0;; ++k) {
    const double t = scene.time - time0_;
    const double eps = (h0_ - cell_.height_m()) / h0_;
    const bool done = t >= L.duration_s || eps >= L.max_axial_strain;
    if (t >= next_record || done) {
      record();
      if (gauge_) gauge_shortening_.push_back(gauge_->z_high - gauge_->z_low - gauge_->length(scene.grains));
      next_record += record_dt;
    }
    if (done) break;
    if (k % 500 == 0) {
      poll_cancel();
      report("shearing", plan_.preparation + plan_.consolidation, plan_.shearing, t / L.duration_s);
    }
    {
      const StageTimer timer{lab_seconds_.servo};
      cell_.servo_axial(target, max_speed);
      if (L.lateral == LateralWall::held)
        for (std::size_t w : cell_.lateral()) scene.walls[w].velocity = 0;
    }
    if (L.lateral != LateralWall::held) lateral_control();
    step();
  }
  if (records_.back().axial_strain >= L.max_axial_strain)
    notes_.push_back("the load step stopped at max_axial_strain (" + fmt(L.max_axial_strain) + ") before its duration");
  take_snapshot(records_.back().axial_strain);
  cell_.stop_walls();
}

// What the fluid did in shearing: the coupling intervals, the drainage time factor, cavitation.
nlohmann::json Run::fluid_stage_summary() {
  nlohmann::json s = nlohmann::json::object();
  s["coupling_interval"] = {{"min", interval_min_ <= interval_max_ ? interval_min_ : 0}, {"max", interval_max_}};
  // T = c_v t / H_dr^2, c_v = k / (mu (1/M + n / K_f)); the drainage path H_dr is half the height
  // through the platens (both), the radius (or half-width) through the lateral wall alone.
  const double t = records_.empty() ? 0 : records_.back().time_s;
  const bool sealed = fluid_summary_.value("sealed", true);
  const double path = req_.test.drainage_boundary == DrainageBoundary::lateral
                          ? (cell_.cylinder() ? r0_ : 0.5 * std::min(wx0_, wy0_))
                          : 0.5 * h0_;
  s["drainage_path_m"] = sealed ? nlohmann::json(nullptr) : nlohmann::json(path);
  if (sealed) {
    s["drainage_time_factor"] = 0.0;
    s["drainage_regime"] = "undrained (sealed)";
  } else {
    const double m = fluid_summary_["constrained_modulus_pa"].get<double>();
    const double k = fluid_->mean_permeability(), mu = req_.fluid->viscosity_pa_s;
    const double cv = k / (mu * (1 / m + porosity_consolidated_ / bulk_modulus_used_));
    const double tv = cv * t / (path * path);
    s["consolidation_coefficient_m2_s"] = cv;
    s["drainage_time_factor"] = tv;
    // Terzaghi's consolidation is 99% done at T = 1.8: beyond T = 2 the test drained as it went.
    s["drainage_regime"] = tv < 0.01 ? "undrained" : (tv > 2 ? "drained" : "partially drained");
  }
  double u_min = 1e300;
  for (const auto& r : records_) u_min = std::min(u_min, r.pore_pressure_pa);
  s["cavitation"] = {{"reached", cavitation_strain_ >= 0},
                     {"axial_strain", cavitation_strain_ >= 0 ? nlohmann::json(cavitation_strain_) : nullptr},
                     // The lowest cell at any fluid step (where cavitation starts), and the lowest
                     // mean of the records: a sealed cell can sit hundreds of kPa below the mean.
                     {"min_absolute_pore_pressure_pa",
                      lowest_cell_pressure_ < 1e300
                          ? nlohmann::json(back_pressure_ + lowest_cell_pressure_ + kAtmosphericPa)
                          : nlohmann::json(nullptr)},
                     {"min_mean_absolute_pore_pressure_pa", records_.empty() ? nlohmann::json(nullptr)
                                                                              : nlohmann::json(u_min + kAtmosphericPa)},
                     {"vapour_volume_m3", fluid_->vapour_volume()}};
  return s;
}

// A load step's consolidation: the drained copy's settlement, and when the degree of consolidation
// reached 50% and 90% (interpolated between records; null where it did not).
nlohmann::json Run::consolidation_summary() const {
  const auto time_at = [&](const std::function<double(std::size_t)>& degree, double u) -> nlohmann::json {
    for (std::size_t k = 1; k < records_.size(); ++k) {
      const double a = degree(k - 1), b = degree(k);
      if (b >= u && a < u) return records_[k - 1].time_s + (u - a) / (b - a) * (records_[k].time_s - records_[k - 1].time_s);
    }
    return nullptr;
  };
  const auto platens = [&](std::size_t k) { return records_[k].degree_of_consolidation; };
  nlohmann::json interior = nullptr;
  if (gauge_ && gauge_final_m_ > 0 && gauge_shortening_.size() == records_.size()) {
    const auto gauge = [&](std::size_t k) { return gauge_shortening_[k] / gauge_final_m_; };
    const double length = gauge_->z_high - gauge_->z_low;
    interior = {{"gauge_low_m", gauge_->z_low},
                {"gauge_high_m", gauge_->z_high},
                {"final_shortening_m", gauge_final_m_},
                {"constrained_modulus_pa", *req_.test.loading.axial_stress_increment_pa * length / gauge_final_m_},
                {"t50_s", time_at(gauge, 0.5)},
                {"t90_s", time_at(gauge, 0.9)},
                {"end_degree_of_consolidation", records_.empty() ? 0.0 : gauge(records_.size() - 1)}};
  }
  return {{"axial_stress_increment_pa", *req_.test.loading.axial_stress_increment_pa},
          {"final_settlement_m", final_settlement_m_},
          {"t50_s", time_at(platens, 0.5)},
          {"t90_s", time_at(platens, 0.9)},
          {"end_degree_of_consolidation", records_.empty() ? 0.0 : records_.back().degree_of_consolidation},
          {"interior", interior}};
}

nlohmann::json summarise(const std::vector<TriaxialRecord>& rec, bool undrained_like) {
  nlohmann::json s = nlohmann::json::object();
  if (rec.empty()) return s;
  std::size_t ipeak = 0;
  for (std::size_t k = 0; k < rec.size(); ++k)
    if (rec[k].q_pa > rec[ipeak].q_pa) ipeak = k;
  const auto phi = [](const TriaxialRecord& r) {
    const double s1 = r.sigma1_pa - r.pore_pressure_pa, s3 = r.sigma3_pa - r.pore_pressure_pa;
    return s1 + s3 > 0 ? std::asin(std::clamp((s1 - s3) / (s1 + s3), -1.0, 1.0)) * 180 / std::numbers::pi : 0.0;
  };
  const auto& last = rec.back();
  s["peak_q_pa"] = rec[ipeak].q_pa;
  s["peak_axial_strain"] = rec[ipeak].axial_strain;
  s["peak_p_eff_pa"] = rec[ipeak].p_eff_pa;
  s["peak_stress_ratio"] = rec[ipeak].stress_ratio;
  s["end_q_pa"] = last.q_pa;
  s["end_p_eff_pa"] = last.p_eff_pa;
  s["end_volumetric_strain"] = last.volumetric_strain;
  s["friction_angle_peak_deg"] = phi(rec[ipeak]);
  s["friction_angle_end_deg"] = phi(last);
  if (undrained_like) {
    // Phase transformation: where p' stops falling and starts to rise (the minimum of p').
    std::size_t imin = 0;
    for (std::size_t k = 0; k < rec.size(); ++k)
      if (rec[k].p_eff_pa < rec[imin].p_eff_pa) imin = k;
    if (imin > 0 && imin + 1 < rec.size())
      s["phase_transformation"] = {
          {"axial_strain", rec[imin].axial_strain}, {"q_pa", rec[imin].q_pa}, {"p_eff_pa", rec[imin].p_eff_pa}};
    else
      s["phase_transformation"] = nullptr;
    double umax = rec[0].pore_pressure_pa;
    for (const auto& r : rec) umax = std::max(umax, r.pore_pressure_pa);
    s["max_pore_pressure_pa"] = umax;
  }
  return s;
}

TestResult Run::execute() {
  if (req_.test.drainage == Drainage::undrained && !req_.fluid)
    throw SimulationError("drainage \"undrained\" needs a \"fluid\" object (the coupled pore fluid)");
  // The parser caps the safety at 1; a request built in code is not parsed. Central differences
  // are unstable beyond 2 sqrt(m/k): say so now rather than let a grain escape in the preparation.
  const double safety = req_.numerics.time_step_safety;
  if (!(safety > 0 && safety <= 1))
    throw SimulationError("numerics.time_step_safety is " + fmt(safety) +
                          ": the time step must be a fraction in (0, 1] of the critical time step sqrt(m / k)");
  const double eigen_safety = req_.numerics.eigenvalue_safety;
  if (req_.numerics.time_step_bound == TimeStepBound::eigenvalue && !(eigen_safety > 0 && eigen_safety <= kEigenvalueSafetyMax))
    throw SimulationError("numerics.eigenvalue_safety is " + fmt(eigen_safety) + ": it must be in (0, " +
                          fmt(kEigenvalueSafetyMax) + "] (the estimated stability limit is an upper bound on the real one)");
  back_pressure_ = req_.test.back_pressure_pa;
  auto& scene = cell_.scene;
  // Preparation and consolidation: the specimen at its state.
  report("preparation", 0, plan_.preparation, 0);
  obtain_specimen();
  auto t0 = Clock::now();
  std::uint64_t s0 = scene.stats.steps;
  porosity_consolidated_ = cell_.porosity();
  overlap_consolidated_ = scene.mean_overlap_ratio();
  check_overlap();
  if (req_.material.bonded()) {
    bonds_installed_ = scene.install_bonds();
  }
  // The pore fluid: K_skel where needed, the B check, then the fluid stage for shearing.
  if (req_.models_pore_fluid()) try {
      t0 = Clock::now();
      s0 = scene.stats.steps;
      const StageMark mark = stage_mark();
      const FluidSpec& f = *req_.fluid;
      const bool sealed = req_.test.drainage == Drainage::undrained;
      const double increment =
          req_.test.b_check ? req_.test.b_check->increment_pa : 0.05 * req_.test.confining_pressure_pa;
      std::optional<double> k_skel, m_drained;
      nlohmann::json probe_steps = nlohmann::json::object();
      probe_steps_ = 0;
      if (req_.probes_skeleton_bulk_modulus()) {
        k_skel = measure_skeleton_bulk_modulus(increment);
        probe_steps["k_skel"] = probe_steps_;
      }
      const auto& L = req_.test.loading;
      const bool step_load = L.type == LoadingType::load_step;
      if (step_load) gauge_ = interior_gauge(cell_);
      std::optional<DrainedStep> held_step;
      if (req_.probes_constrained_modulus()) {
        probe_steps_ = 0;
        // For c_v and the time factor; a load step's M is the skeleton's under that step.
        if (step_load && L.lateral == LateralWall::held) {
          held_step = drained_step(*L.axial_stress_increment_pa, false, "the constrained increment for M");
          m_drained = held_step->axial_stress_change_pa / held_step->axial_strain;
        } else {
          m_drained = measure_constrained_modulus(step_load ? *L.axial_stress_increment_pa : increment);
        }
        probe_steps["constrained_modulus"] = probe_steps_;
      }
      if (step_load) {
        const double inc = *L.axial_stress_increment_pa;
        DrainedStep r{};
        if (held_step) {
          r = *held_step;
        } else {
          probe_steps_ = 0;
          r = drained_step(inc, L.lateral == LateralWall::cell_pressure, "the drained load step");
          probe_steps["drained_load_step"] = probe_steps_;
        }
        const double scale = inc / r.axial_stress_change_pa;  // the secant, to the full increment
        final_settlement_m_ = cell_.height_m() * r.axial_strain * scale;
        gauge_final_m_ = (gauge_->z_high - gauge_->z_low) * r.gauge_strain * scale;
      }
      bulk_modulus_used_ = f.bulk_modulus_pa;
      if (f.max_bulk_modulus_ratio > 0 && f.bulk_modulus_pa > f.max_bulk_modulus_ratio * *k_skel) {
        bulk_modulus_used_ = f.max_bulk_modulus_ratio * *k_skel;
        notes_.push_back("fluid bulk modulus reduced from " + fmt(f.bulk_modulus_pa) + " Pa to " +
                         fmt(bulk_modulus_used_) + " Pa (" + fmt(f.max_bulk_modulus_ratio) +
                         " x K_skel), which implies Skempton B = " +
                         fmt(1 / (1 + porosity_consolidated_ * *k_skel / bulk_modulus_used_)));
      }
      fluid_summary_ = {{"bulk_modulus_requested_pa", f.bulk_modulus_pa},
                        {"bulk_modulus_used_pa", bulk_modulus_used_},
                        {"sealed", sealed}};
      if (m_drained) fluid_summary_["constrained_modulus_pa"] = *m_drained;
      if (k_skel) {
        fluid_summary_["skeleton_bulk_modulus_pa"] = *k_skel;
        fluid_summary_["skempton_b_theory"] = 1 / (1 + porosity_consolidated_ * *k_skel / bulk_modulus_used_);
      }
      if (req_.test.b_check) {
        report("b_check", plan_.preparation + plan_.consolidation, 0, 0);
        probe_steps_ = 0;
        skempton_b_ = run_b_check(req_.test.b_check->increment_pa, bulk_modulus_used_);
        probe_steps["b_check"] = probe_steps_;
      }
      // The probes run on copies of the specimen: their steps are theirs, not the cell's.
      std::uint64_t steps = 0;
      for (const auto& [name, n] : probe_steps.items()) steps += n.get<std::uint64_t>();
      count_phase("b_check", t0, s0, mark, steps);
      cost_phases_["b_check"]["probe_steps"] = probe_steps;
      use_shearing_time_step();  // before the fluid's stiffness is set from the step
      fluid_ = std::make_unique<engine::PoreFluid>(fluid_settings(sealed), cell_.fluid_domain(), scene.grains);
      fluid_clock_ = {};
      fluid_clock_.time = scene.time;
      attach_fluid(cell_, *fluid_, sealed);
      fluid_summary_["cells"] = fluid_->cells();
      if (!sealed) note_small_fluid_cells();
      fluid_summary_["drainage_time_s"] = fluid_->drainage_time_s();
      fluid_summary_["max_held_time_s"] = fluid_->max_held_time_s(grain_density());
    } catch (const engine::SimulationFailure& e) {
      throw SimulationError(std::string("the pore fluid's setup (K_skel, B check): ") + e.what());
    }
  // Shearing.
  use_shearing_time_step();
  t0 = Clock::now();
  s0 = scene.stats.steps;
  const StageMark shear_mark = stage_mark();
  try {
    shear();
  } catch (const engine::SimulationFailure& e) {
    if (fluid_)  // the walls and the grains were stable before the fluid came in
      throw SimulationError("shearing with the pore fluid (" + fluid_description() +
                            "): the fluid coupling went unstable or drove the grains beyond the walls: " + e.what());
    throw SimulationError(std::string("shearing: ") + e.what());
  }
  count_phase("shearing", t0, s0, shear_mark);
  packing_end_ = to_json(packing_state(scene.grains, scene.pairs));
  report("done", 1, 0, 1);

  TestResult result;
  const bool undrained_like = req_.test.drainage != Drainage::drained;
  result.summary = summarise(records_, undrained_like);
  result.summary["state"] = state_;
  result.summary["porosity_target"] = state_["porosity_target"];
  result.summary["porosity_after_consolidation"] = porosity_consolidated_;
  result.summary["packing_start_of_shearing"] = packing_start_;
  result.summary["packing_end_of_shearing"] = packing_end_;
  result.summary["void_ratio_after_consolidation"] = porosity_consolidated_ / (1 - porosity_consolidated_);
  result.summary["grains"] = scene.grains.size();
  result.summary["radius_scale"] = cell_.radius_scale();
  result.summary["mean_diameter_m"] = cell_.mean_diameter_m();
  result.summary["bonds_installed"] = bonds_installed_;
  result.summary["bonds_broken"] = scene.bonds_broken();
  result.summary["skempton_b"] = skempton_b_ ? nlohmann::json(*skempton_b_) : nlohmann::json(nullptr);
  if (fluid_) fluid_summary_.update(fluid_stage_summary());
  result.summary["fluid"] = fluid_summary_;
  if (req_.test.loading.type == LoadingType::load_step) result.summary["consolidation"] = consolidation_summary();
  if (req_.test.loading.type == LoadingType::cyclic) {
    result.summary["cycles_done"] = cycles_done_;
    result.summary["cycles_to_liquefaction"] =
        cycles_to_liquefaction_ ? nlohmann::json(*cycles_to_liquefaction_) : nlohmann::json(nullptr);
  }
  // Error indicators.
  double max_unbalanced = 0, max_inertial = 0;
  for (const auto& r : records_) {
    max_unbalanced = std::max(max_unbalanced, r.unbalanced_force);
    max_inertial = std::max(max_inertial, r.inertial_number);
  }
  result.summary["error_indicators"] = {{"max_unbalanced_force", max_unbalanced},
                                        {"max_inertial_number", max_inertial},
                                        {"max_volume_error", max_volume_error_},
                                        {"mean_overlap_after_consolidation", overlap_consolidated_},
                                        {"fluid_mass_error", fluid_ ? fluid_->mass_error() : 0.0}};
  const double wall = seconds_since(start_);
  const double ps = static_cast<double>(scene.stats.particle_steps);
  result.cost = {{"wall_s", wall},
                 {"steps", scene.stats.steps},
                 {"neighbour_builds", scene.stats.neighbour_builds},
                 {"particle_steps_per_s", wall > 0 ? ps / wall : 0},
                 {"time_step_s", scene.dt},
                 {"critical_time_step_s", scene.critical_time_step()},
                 {"time_step_bound", std::string(name_of(req_.numerics.time_step_bound))},
                 {"grain_time_step_bound_s", scene.grain_time_step_bound()},
                 {"eigen_iterations", scene.stats.eigen_iterations},
                 {"eigen_s", scene.stats.eigen_seconds},
                 {"step_cuts", scene.stats.step_cuts},
                 {"threads", omp_get_max_threads()},
                 {"wait_policy", wait_policy()},
                 {"pair_kernel", scene.vector_pair_kernel_used() ? vgl::engine::name_of(vgl::engine::vector_isa()) : "scalar"},  // in shearing
                 {"phases", cost_phases_},
                 // the up-front one, beside, and its share for the work this test did
                 {"estimate", to_json(estimate_run(req_, omp_get_max_threads(), true, known_), shearing_fraction_done_)}};
  if (scene.stats.step_cuts > 0)
    notes_.push_back("the time step was cut " + std::to_string(scene.stats.step_cuts) +
                     " times in shearing: the fastest mode grew at the eigenvalue bound's step (to " + fmt(scene.dt) +
                     " s; lower numerics.eigenvalue_safety or use time_step_bound \"grain\")");
  if (req_.numerics.density_scaling != 1.0)
    notes_.push_back("grain masses x" + fmt(req_.numerics.density_scaling) +
                     " in shearing (density scaling; the specimen was prepared with the real ones): the inertia of a " +
                     fmt(std::sqrt(req_.numerics.density_scaling)) +
                     "x faster rate, the pore fluid's time of the rate asked (numerics.density_scaling 1 shears with "
                     "the real masses)");
  if (cell_.radius_scale() < 0.98 || cell_.radius_scale() > 1.02)
    notes_.push_back("grain radii scaled by " + fmt(cell_.radius_scale()) +
                     " so that the requested particle count fills the specimen at the target porosity");
  // The expert's fixed preparation friction sizes the grains for the porosity but does not search
  // for it: say how far the state is from the one asked for, so nobody reads the target as reached.
  if (req_.specimen.preparation_friction && state_.contains("porosity_error") &&
      std::abs(state_["porosity_error"].get<double>()) > kPorosityTolerance)
    notes_.push_back("the specimen's porosity when shearing starts is " + fmt(state_["porosity"].get<double>()) +
                     ", not the " + fmt(state_["porosity_target"].get<double>()) +
                     " asked for: specimen.preparation_friction (given) fixes the preparation instead of searching "
                     "for the state; leave it out to have the porosity within " + fmt(kPorosityTolerance));
  if (fluid_ && cavitation_strain_ >= 0)
    notes_.push_back("the pore water cavitated (absolute pressure at the vapour pressure, " + fmt(kVapourPressurePa) +
                     " Pa) from " + fmt(100 * cavitation_strain_) + "% axial strain: u can fall no further, so q is "
                     "capped there; a back pressure (laboratories use 200-500 kPa) keeps the water liquid");
  result.notes = notes_;
  return result;
}

}  // namespace

TestResult run_triaxial(const TestRequest& request, TestSink& sink, int threads) {
  return run_triaxial_reusing(request, sink, threads, nullptr);
}

TestResult run_triaxial_reusing(const TestRequest& request, TestSink& sink, int threads, SpecimenCache* cache) {
  if (threads > 0) omp_set_num_threads(threads);
  Run run(request, sink, cache);
  return run.execute();
}

}  // namespace vgl::lab
