#pragma once
// The test request: the public contract shared by `vgl run`, the server, the UI and the tests.
// Parsed and validated in request.cpp; documented in docs/request.md. Every field has a value
// after parsing (defaults and the quality level filled in), so the engine never sees "unset".
#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace vgl::lab {

enum class Quality { fast, balanced, accurate };
enum class SpecimenShape { cylinder, cuboid };
enum class Drainage { drained, undrained, constant_volume };
// Where a drained test (or the fluid of any test) meets the back pressure.
// lateral: the lateral wall only (radial drainage).
enum class DrainageBoundary { platens, all_sides, lateral };
// load_step: a total axial stress increment held for a duration (consolidation under a load step).
enum class LoadingType { monotonic, cyclic, load_step };
// A load step's lateral wall: held still (oedometric) or servoed to the cell pressure.
enum class LateralWall { held, cell_pressure };
enum class FluidSolver { implicit, explicit_ };
// How the request gives the specimen's state when shearing starts (one of three).
enum class StateMeasure { porosity, void_ratio, relative_density };
// Shearing's critical step (docs/model.md, section 2): grain, min sqrt(m / k_sum) per grain
// (proven; time_step_safety times it, as in every phase before shearing); eigenvalue, the contact
// network's stability limit from a power-iteration estimate of its largest eigenvalue
// (eigenvalue_safety times it).
enum class TimeStepBound { grain, eigenvalue };
// The largest safety the eigenvalue bound takes: its estimate is from below (docs/model.md).
inline constexpr double kEigenvalueSafetyMax = 0.85;

struct SpecimenSpec {
  SpecimenShape shape = SpecimenShape::cylinder;
  double diameter_m = 0.05;  // cylinder
  double width_m = 0.05;     // cuboid (square cross-section)
  double height_m = 0.10;
  int particles = 5000;  // default: from the quality level
  // Radii drawn uniformly between min and max. Not given: this range's shape (max/min = 1.5),
  // scaled so that `particles` grains fill the specimen at the target porosity. Given: grown
  // by one common factor where needed to reach the porosity (never shrunk); the parsed
  // request holds the sizes the specimen gets.
  double radius_min_m = 0.0012;
  double radius_max_m = 0.0018;
  // Alternative to the radius range: [[size_m, percent_passing], ...], sizes are diameters,
  // multiplied by gradation_scale (to scale a real soil's curve up to DEM grain sizes). When
  // given, radius_min_m/radius_max_m are half its smallest/largest scaled size.
  std::vector<std::pair<double, double>> gradation;
  double gradation_scale = 1.0;
  // The state when shearing starts (after consolidation): porosity, void ratio or relative
  // density. `porosity` also sizes the grains (for a relative density: kSizingPorosity).
  StateMeasure state = StateMeasure::porosity;
  double porosity = 0.42;
  double void_ratio = 0.42 / 0.58;
  double relative_density = 0.5;  // (e_max - e) / (e_max - e_min) of this grain set at this stress
  // Expert override: the friction while the grains grow and consolidate (low: dense, high:
  // loose). Not given: the lab finds the one that reaches the state.
  std::optional<double> preparation_friction;
  std::uint64_t seed = 1;

  bool operator==(const SpecimenSpec&) const = default;
};

struct MaterialSpec {
  double density_kg_m3 = 2650;
  // Stiffness: either the contact modulus (YADE: K^n = 2 E_c r1 r2/(r1+r2), k^s = ratio k^n)
  // or per-particle stiffnesses in series (PFC). Exactly one is used.
  bool per_particle_stiffness = false;
  double contact_modulus_pa = 5e7;
  double stiffness_ratio = 0.5;
  double kn_n_per_m = 1e5;
  double ks_n_per_m = 5e4;
  double friction = 0.5;
  double rolling_friction = 0.0;
  double local_damping = 0.7;
  double viscous_damping = 0.0;  // fraction of critical, normal direction
  double bond_normal_strength_n = 0;
  double bond_shear_strength_n = 0;
  bool bonded() const { return bond_normal_strength_n > 0 || bond_shear_strength_n > 0; }

  bool operator==(const MaterialSpec&) const = default;
};

struct FluidSpec {
  double bulk_modulus_pa = 2.2e9;
  double viscosity_pa_s = 1e-3;
  double kozeny_carman_factor = 1.0;
  std::optional<double> permeability_m2;  // constant intrinsic permeability instead of Kozeny-Carman
  std::optional<double> cell_size_m;      // default: about 4 mean grain diameters
  FluidSolver solver = FluidSolver::implicit;
  // K_f may be reduced to at most this multiple of the skeleton's bulk modulus to keep the
  // DEM step practical; 0 = never reduce. The reduction and its B are reported.
  double max_bulk_modulus_ratio = 0;

  bool operator==(const FluidSpec&) const = default;
};

struct ConsolidationSpec {
  double stress_tolerance = 0.005;     // every wall within 0.5% of target
  double unbalanced_force_max = 1e-3;  // unbalanced force ratio

  bool operator==(const ConsolidationSpec&) const = default;
};

struct BCheckSpec {
  double increment_pa = 10e3;

  bool operator==(const BCheckSpec&) const = default;
};

struct LoadingSpec {
  LoadingType type = LoadingType::monotonic;
  double axial_strain_rate_per_s = 0.5;
  double max_axial_strain = 0.15;
  // cyclic: stress control (deviator_amplitude_pa) or strain control (axial_strain_amplitude)
  std::optional<double> deviator_amplitude_pa;
  std::optional<double> axial_strain_amplitude;
  int cycles = 20;
  double frequency_hz = 1.0;
  double stop_double_amplitude_strain = 0.05;
  double stop_pore_pressure_ratio = 0.95;
  // load_step: the total axial stress increment (Pa) applied at once and held for duration_s.
  std::optional<double> axial_stress_increment_pa;
  double duration_s = 1.0;
  LateralWall lateral = LateralWall::held;

  bool operator==(const LoadingSpec&) const = default;
};

struct TestSpec {
  Drainage drainage = Drainage::drained;
  DrainageBoundary drainage_boundary = DrainageBoundary::platens;
  double confining_pressure_pa = 100e3;  // one value per test; a list in JSON makes a series
  double back_pressure_pa = 0;
  std::optional<BCheckSpec> b_check;
  ConsolidationSpec consolidation;
  LoadingSpec loading;

  bool operator==(const TestSpec&) const = default;
};

struct NumericsSpec {
  double time_step_safety = 0.5;     // fraction of the grain bound sqrt(m / k_sum)
  TimeStepBound time_step_bound = TimeStepBound::grain;  // shearing's
  double eigenvalue_safety = 0.5;    // shearing's fraction of the eigenvalue bound, where it is used
  double density_scaling = 1.0;      // shearing's mass multiplier (quasi-static); the quality fills it
  double skin_fraction = 0.3;        // Verlet skin as a fraction of the mean radius
  // DEM steps per fluid step (the fluid forces are held between); 0: chosen from the fluid's time
  // scale (the longest stable, at most 10). A request beyond the stable limit is refused.
  int fluid_coupling_interval = 0;

  bool operator==(const NumericsSpec&) const = default;
};

struct OutputSpec {
  double record_every_axial_strain = 0.001;
  // Not given: every 0.05 of axial strain up to max_axial_strain, and max_axial_strain itself.
  std::vector<double> snapshot_axial_strains{0.0, 0.05, 0.10, 0.15};

  bool operator==(const OutputSpec&) const = default;
};

struct TestRequest {
  std::string name = "triaxial test";
  Quality quality = Quality::balanced;
  SpecimenSpec specimen;
  MaterialSpec material;
  std::optional<FluidSpec> fluid;  // present when the test has a pore fluid
  TestSpec test;
  NumericsSpec numerics;
  OutputSpec output;

  // The pore fluid is modelled only where the test needs it (not at constant volume).
  bool models_pore_fluid() const { return fluid.has_value() && test.drainage != Drainage::constant_volume; }
  // The fluid setup's probes before shearing (lab/src/run.cpp runs them, the estimate prices
  // them): the skeleton's bulk modulus K_skel for a B check or where K_f may be reduced to a
  // multiple of it; the constrained modulus M where the specimen drains.
  bool probes_skeleton_bulk_modulus() const {
    return models_pore_fluid() && (test.b_check || fluid->max_bulk_modulus_ratio > 0);
  }
  bool probes_constrained_modulus() const { return models_pore_fluid() && test.drainage != Drainage::undrained; }

  bool operator==(const TestRequest&) const = default;
};

struct ValidationError {
  std::string path;     // e.g. "specimen.porosity"
  std::string message;  // what is wrong, with the allowed range
};

// A parsed request: one test, or a series (a list of confining pressures) of several.
struct ParsedRequest {
  std::vector<TestRequest> tests;  // empty when errors is not
  bool is_series = false;
  std::vector<ValidationError> errors;
  // Accepted but worth telling the user (a fluid that the test does not model, grains grown
  // to reach the porosity); never a reason to refuse.
  std::vector<ValidationError> notes;
  bool ok() const { return errors.empty(); }
};

// The knobs a quality level fills where the request does not give them (the table is in request.cpp).
struct QualitySettings {
  int particles = 0;
  double axial_strain_rate_per_s = 0;
  double time_step_safety = 0;
  TimeStepBound time_step_bound = TimeStepBound::grain;
  double eigenvalue_safety = 0;
  double max_inertial_number = 0;  // monotonic shearing's, reached by density scaling (0: none)
  int max_fluid_coupling_interval = 10;  // the chosen coupling interval's cap (DEM steps per fluid step)
};
QualitySettings settings_of(Quality quality);
// DEM steps per fluid step before the held-force limit: the request's interval, or where it
// leaves it to be chosen (0) its quality level's cap.
int coupling_interval_asked(const TestRequest& request);

// The factor the lab scales the drawn radii by so that the grains fill the specimen at its
// porosity (about 1 once the request is resolved: resolution grows the sizes to fit).
double fill_scale(const SpecimenSpec& specimen);
// The number-mean grain diameter once the radii are scaled to fill the specimen (m), and the
// inertial number rate d sqrt(rho / p') a monotonic shearing starts at (unscaled density).
double mean_grain_diameter(const SpecimenSpec& specimen);
double starting_inertial_number(const TestRequest& request);
// The density scaling the request's quality level gives its shearing where the request names
// none: the level's inertial number over the starting one, squared, within [1, 100]; 1 for
// cyclic and load-step tests (their rates are not the monotonic levels').
double quality_density_scaling(const TestRequest& request);

// The porosity that sizes the grains of a specimen given by its relative density (its porosity
// is known only once e_min and e_max are measured).
inline constexpr double kSizingPorosity = 0.40;

// The specimen's volume (m^3), and the mean volume of one grain by number as the preparation
// draws them (m^3, before the radii are scaled to fill the specimen at its porosity).
double specimen_volume(const SpecimenSpec& specimen);
double mean_grain_volume(const SpecimenSpec& specimen);

ParsedRequest parse_request(const nlohmann::json& body);
// The resolved request (every default filled in), as written to result.json.
nlohmann::json to_json(const TestRequest& request);
nlohmann::json to_json(const std::vector<ValidationError>& errors);
// JSON Schema of the request, from the parser's own field table (ranges, units, defaults).
nlohmann::json request_schema();

std::string_view name_of(Quality);
std::string_view name_of(SpecimenShape);
std::string_view name_of(Drainage);
std::string_view name_of(DrainageBoundary);
std::string_view name_of(LoadingType);
std::string_view name_of(LateralWall);
std::string_view name_of(FluidSolver);
std::string_view name_of(StateMeasure);
std::string_view name_of(TimeStepBound);

}  // namespace vgl::lab
