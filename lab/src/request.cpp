// The test request: JSON -> TestRequest (every error collected, with its field path), and the
// resolved request back to JSON. docs/request.md documents the same ranges and defaults.
#include "vgl/lab/request.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <span>
#include <stdexcept>

#include "vgl/lab/json_text.hpp"

namespace vgl::lab {
namespace {

using nlohmann::json;
constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------------------------
// The quality table: the one place where a quality level's knobs are set, chosen from
// bench/speed_error against bench/reference; the error each level costs is in
// docs/benchmarks.md ("What error does each quality level buy").
struct QualityRow {
  Quality quality;
  QualitySettings settings;
};
// The inertial number column is what a monotonic shearing is brought up to by density scaling
// where the request's rate gives less (0: none): about 5% in peak q at fast's, 1% at
// balanced's ("Density scaling in shearing"). The last column caps the chosen fluid coupling
// interval: fast's 25 and 0.85 cost nothing measurable beside its rate ("The fast level's step
// knobs").
constexpr QualityRow kQualityTable[] = {
    {Quality::fast, {1500, 1.0, 0.9, TimeStepBound::eigenvalue, 0.85, 3e-4, 25}},
    {Quality::balanced, {5000, 0.5, 0.8, TimeStepBound::eigenvalue, 0.65, 1.5e-4, 10}},
    {Quality::accurate, {15000, 0.2, 0.5, TimeStepBound::grain, 0.5, 0, 10}},
};
// The most a quality level scales the grains' density (the time step grows by its square root).
constexpr double kMaxQualityDensityScaling = 100;

// Growth factors within this of 1 are 1 (so that a resolved request parses to itself).
constexpr double kSizeTolerance = 1e-9;
// The largest grain's diameter must stay below this fraction of the specimen's smallest side.
constexpr double kLargestGrainFraction = 0.25;
// Height over diameter (or width): triaxial specimens are about 2; outside this, end effects rule.
constexpr double kAspectMin = 0.5, kAspectMax = 4.0;

// ---------------------------------------------------------------------------------------------
// Enum names.
template <class E>
struct Named {
  E value;
  std::string_view name;
};
constexpr Named<Quality> kQualityNames[] = {
    {Quality::fast, "fast"}, {Quality::balanced, "balanced"}, {Quality::accurate, "accurate"}};
constexpr Named<SpecimenShape> kShapeNames[] = {{SpecimenShape::cylinder, "cylinder"},
                                                {SpecimenShape::cuboid, "cuboid"}};
constexpr Named<Drainage> kDrainageNames[] = {
    {Drainage::drained, "drained"}, {Drainage::undrained, "undrained"}, {Drainage::constant_volume, "constant_volume"}};
constexpr Named<DrainageBoundary> kBoundaryNames[] = {{DrainageBoundary::platens, "platens"},
                                                      {DrainageBoundary::all_sides, "all_sides"},
                                                      {DrainageBoundary::lateral, "lateral"}};
constexpr Named<LoadingType> kLoadingNames[] = {
    {LoadingType::monotonic, "monotonic"}, {LoadingType::cyclic, "cyclic"}, {LoadingType::load_step, "load_step"}};
constexpr Named<LateralWall> kLateralNames[] = {{LateralWall::held, "held"},
                                                {LateralWall::cell_pressure, "cell_pressure"}};
constexpr Named<FluidSolver> kSolverNames[] = {{FluidSolver::implicit, "implicit"},
                                               {FluidSolver::explicit_, "explicit"}};
constexpr Named<StateMeasure> kStateNames[] = {{StateMeasure::porosity, "porosity"},
                                               {StateMeasure::void_ratio, "void_ratio"},
                                               {StateMeasure::relative_density, "relative_density"}};
constexpr Named<TimeStepBound> kBoundNames[] = {{TimeStepBound::grain, "grain"},
                                                {TimeStepBound::eigenvalue, "eigenvalue"}};

std::span<const Named<Quality>> names(Quality) { return kQualityNames; }
std::span<const Named<SpecimenShape>> names(SpecimenShape) { return kShapeNames; }
std::span<const Named<Drainage>> names(Drainage) { return kDrainageNames; }
std::span<const Named<DrainageBoundary>> names(DrainageBoundary) { return kBoundaryNames; }
std::span<const Named<LoadingType>> names(LoadingType) { return kLoadingNames; }
std::span<const Named<LateralWall>> names(LateralWall) { return kLateralNames; }
std::span<const Named<FluidSolver>> names(FluidSolver) { return kSolverNames; }
std::span<const Named<StateMeasure>> names(StateMeasure) { return kStateNames; }
std::span<const Named<TimeStepBound>> names(TimeStepBound) { return kBoundNames; }

template <class E>
std::string_view name_in(E value) {
  for (const auto& n : names(value))
    if (n.value == value) return n.name;
  return "?";
}

// ---------------------------------------------------------------------------------------------
// Message text.

// A number as a person writes it: 6 significant digits, "1e8" rather than "1e+08".
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  std::string s(buf);
  const auto e = s.find('e');
  if (e == std::string::npos) return s;
  std::string mantissa = s.substr(0, e), exponent = s.substr(e + 1);
  const bool negative = exponent[0] == '-';
  exponent.erase(0, exponent.find_first_not_of("+-"));
  exponent.erase(0, std::min(exponent.find_first_not_of('0'), exponent.size() - 1));
  return mantissa + "e" + (negative ? "-" : "") + exponent;
}

std::string mm(double metres) { return num(metres * 1e3) + " mm"; }

// A received value, short enough for one line.
std::string shown(const json& v) {
  std::string s = v.dump();
  if (s.size() > 60) s = clipped(s, 57);
  if (v.is_string() || v.is_array() || v.is_object() || v.is_null() || v.is_boolean())
    return std::string(v.type_name()) + " " + s;
  return s;
}

template <class E>
std::string choices(E value) {
  std::string out;
  const auto all = names(value);
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (i > 0) out += i + 1 == all.size() ? " or " : ", ";
    out += '"' + std::string(all[i].name) + '"';
  }
  return out;
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// An allowed interval; open ends excluded.
struct Range {
  double lo, hi;
  bool lo_open, hi_open;
  bool contains(double v) const { return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi); }
  std::string text() const {
    if (hi == kInf) return std::string(lo_open ? "> " : ">= ") + num(lo);
    return "in " + std::string(lo_open ? "(" : "[") + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]");
  }
};
constexpr Range closed(double lo, double hi) { return {lo, hi, false, false}; }
constexpr Range above(double lo, double hi) { return {lo, hi, true, false}; }  // (lo, hi]
constexpr Range below(double lo, double hi) { return {lo, hi, false, true}; }  // [lo, hi)

// The ranges, named where several fields share one (docs/request.md lists them all).
constexpr Range kSpecimenSide = closed(0.005, 2.0);
constexpr Range kRadius = above(0, 0.1);
constexpr Range kStress = closed(1, 1e8);
constexpr Range kBondStrength = closed(0, 1e9);
constexpr Range kStiffness = above(0, 1e12);
constexpr Range kStrain = above(0, 0.5);
constexpr Range kSmallFraction = above(0, 0.1);
constexpr int kParticlesMin = 10, kParticlesMax = 2'000'000;

// ---------------------------------------------------------------------------------------------
// The field table: the one place for each field's range, unit and meaning. The parser takes
// ranges from here and request_schema() publishes it, so the UI and the parser cannot disagree.
enum class Kind { number, integer, seed, choice, text, object, gradation, pressures, strains };

template <const auto& table>
std::vector<std::string> choice_names() {
  std::vector<std::string> out;
  for (const auto& n : table) out.emplace_back(n.name);
  return out;
}

struct Field {
  std::string_view path;  // dotted, as in error messages
  Kind kind;
  Range range;             // number, integer (whole-number ends), text (length), list items
  std::string_view unit;   // SI, as in the key's name; empty: a pure number
  std::string_view label;  // as a lab sheet names it
  std::string_view help;
  std::string_view shown_unit = {};  // how people write it: value * shown_scale in shown_unit
  double shown_scale = 1;
  std::vector<std::string> (*choices)() = nullptr;
  bool nullable = false;           // null means "not given"
  std::string_view derived = {};   // where the default comes from, when not a constant
};

constexpr Range kAny = closed(0, 0);
constexpr Field kFields[] = {
    {"name", Kind::text, closed(1, 200), "", "Name", "shown in lists; a series appends each pressure"},
    {"quality", Kind::choice, kAny, "", "Quality", "fills grain count, strain rate and time-step safety not given",
     {}, 1, choice_names<kQualityNames>},
    {"specimen", Kind::object, kAny, "", "Specimen", "shape, size, grains and their packing"},
    {"specimen.shape", Kind::choice, kAny, "", "Shape", "cylinder (diameter) or cuboid (square width)", {}, 1,
     choice_names<kShapeNames>},
    {"specimen.diameter_m", Kind::number, kSpecimenSide, "m", "Diameter", "cylinder only", "mm", 1e3},
    {"specimen.width_m", Kind::number, kSpecimenSide, "m", "Width", "cuboid only (square cross-section)", "mm", 1e3},
    {"specimen.height_m", Kind::number, kSpecimenSide, "m", "Height", "height over diameter in [0.5, 4]", "mm", 1e3},
    {"specimen.particles", Kind::integer, closed(kParticlesMin, kParticlesMax), "", "Grains",
     "number of grains; more is slower and closer to the continuum", {}, 1, nullptr, false, "quality"},
    {"specimen.radius_min_m", Kind::number, kRadius, "m", "Smallest radius", "give with the largest radius", "mm",
     1e3, nullptr, false, "the grain count"},
    {"specimen.radius_max_m", Kind::number, kRadius, "m", "Largest radius", "at least the smallest radius", "mm", 1e3,
     nullptr, false, "the grain count"},
    {"specimen.gradation", Kind::gradation, kRadius, "m", "Gradation",
     "[diameter_m, percent passing] points, increasing, ending at 100; instead of the radius range"},
    {"specimen.gradation_scale", Kind::number, above(0, 1e4), "", "Gradation scale",
     "multiplies the gradation's sizes"},
    {"specimen.porosity", Kind::number, closed(0.2, 0.7), "", "Porosity",
     "when shearing starts (after consolidation); or give void_ratio or relative_density", "%", 100},
    {"specimen.void_ratio", Kind::number, closed(0.25, 7.0 / 3.0), "", "Void ratio",
     "when shearing starts; instead of porosity"},
    {"specimen.relative_density", Kind::number, closed(0, 1), "", "Relative density",
     "when shearing starts, between the measured e_max (0) and e_min (1); instead of porosity", "%", 100},
    {"specimen.preparation_friction", Kind::number, closed(0, 10), "", "Preparation friction",
     "expert override: grain friction while packing (left out, the lab finds it for the state asked)", {}, 1,
     nullptr, true},
    {"specimen.seed", Kind::seed, closed(0, 0x1p64), "", "Seed", "the random packing; same seed, same specimen"},
    {"material", Kind::object, kAny, "", "Material", "the grains and their contacts"},
    {"material.density_kg_m3", Kind::number, closed(100, 25000), "kg/m^3", "Grain density", "solid density"},
    {"material.contact_modulus_pa", Kind::number, closed(1e3, 1e12), "Pa", "Contact modulus", "E_c", "MPa", 1e-6},
    {"material.stiffness_ratio", Kind::number, above(0, 2), "", "Stiffness ratio", "k_s / k_n"},
    {"material.kn_n_per_m", Kind::number, kStiffness, "N/m", "Normal stiffness k_n",
     "per-particle stiffness instead of the contact modulus"},
    {"material.ks_n_per_m", Kind::number, kStiffness, "N/m", "Shear stiffness k_s", "only with k_n", {}, 1, nullptr,
     false, "stiffness_ratio x k_n"},
    {"material.friction", Kind::number, closed(0, 10), "", "Friction coefficient", "Coulomb mu between grains"},
    {"material.rolling_friction", Kind::number, closed(0, 1), "", "Rolling friction", "resists grain rolling"},
    {"material.local_damping", Kind::number, below(0, 1), "", "Local damping", "Cundall's non-viscous damping"},
    {"material.viscous_damping", Kind::number, closed(0, 1), "", "Viscous damping", "fraction of critical, normal"},
    {"material.bond_normal_strength_n", Kind::number, kBondStrength, "N", "Bond normal strength",
     "0 with a zero shear strength: no bonds"},
    {"material.bond_shear_strength_n", Kind::number, kBondStrength, "N", "Bond shear strength", "cemented contacts"},
    {"fluid", Kind::object, kAny, "", "Pore fluid", "needed by undrained tests", {}, 1, nullptr, true},
    {"fluid.bulk_modulus_pa", Kind::number, closed(1e3, 1e10), "Pa", "Fluid bulk modulus", "K_f; water 2.2 GPa",
     "MPa", 1e-6},
    {"fluid.viscosity_pa_s", Kind::number, closed(1e-6, 1e4), "Pa s", "Viscosity", "water 1e-3 Pa s"},
    {"fluid.kozeny_carman_factor", Kind::number, above(0, 1e6), "", "Kozeny-Carman factor",
     "multiplies the Kozeny-Carman permeability"},
    {"fluid.permeability_m2", Kind::number, closed(1e-20, 1e-6), "m^2", "Permeability",
     "constant intrinsic permeability instead of Kozeny-Carman", {}, 1, nullptr, true},
    {"fluid.cell_size_m", Kind::number, above(0, 1), "m", "Fluid cell size",
     "from the largest grain to half the smallest side", "mm", 1e3, nullptr, true, "about 4 grain diameters"},
    {"fluid.solver", Kind::choice, kAny, "", "Fluid solver", "implicit is stable for any step", {}, 1,
     choice_names<kSolverNames>},
    {"fluid.max_bulk_modulus_ratio", Kind::number, closed(0, 1e6), "", "Largest K_f / K_skeleton",
     "0 never reduces K_f; otherwise in [1, 1e6]"},
    {"test", Kind::object, kAny, "", "Test", "drainage, pressures and loading"},
    {"test.drainage", Kind::choice, kAny, "", "Drainage",
     "drained, undrained (coupled pore fluid) or constant volume", {}, 1, choice_names<kDrainageNames>},
    {"test.drainage_boundary", Kind::choice, kAny, "", "Drainage boundary", "where the fluid meets the back pressure",
     {}, 1, choice_names<kBoundaryNames>},
    {"test.confining_pressure_pa", Kind::pressures, kStress, "Pa", "Confining pressure",
     "one value, or several distinct values for a series", "kPa", 1e-3},
    {"test.back_pressure_pa", Kind::number, closed(0, 1e8), "Pa", "Back pressure",
     "pore pressures are excesses over it", "kPa", 1e-3},
    {"test.b_check", Kind::object, kAny, "", "B check", "undrained isotropic increment before shearing", {}, 1,
     nullptr, true},
    {"test.b_check.increment_pa", Kind::number, above(0, 1e7), "Pa", "B-check increment", "cell pressure step",
     "kPa", 1e-3},
    {"test.consolidation", Kind::object, kAny, "", "Consolidation", "when isotropic consolidation is done"},
    {"test.consolidation.stress_tolerance", Kind::number, kSmallFraction, "", "Stress tolerance",
     "every wall within this fraction of its target", "%", 100},
    {"test.consolidation.unbalanced_force_max", Kind::number, kSmallFraction, "", "Unbalanced force ratio",
     "largest unbalanced force ratio"},
    {"test.loading", Kind::object, kAny, "", "Loading", "the shearing"},
    {"test.loading.type", Kind::choice, kAny, "", "Loading",
     "monotonic, cyclic, or load_step (consolidation under an axial stress increment)", {}, 1,
     choice_names<kLoadingNames>},
    {"test.loading.axial_strain_rate_per_s", Kind::number, above(0, 100), "1/s", "Axial strain rate",
     "platen speed over height", "%/s", 100, nullptr, false, "quality"},
    {"test.loading.max_axial_strain", Kind::number, kStrain, "", "Largest axial strain", "the test stops here", "%",
     100},
    {"test.loading.deviator_amplitude_pa", Kind::number, above(0, 1e8), "Pa", "Deviator amplitude",
     "cyclic, stress control; below the confining pressure", "kPa", 1e-3, nullptr, true},
    {"test.loading.axial_strain_amplitude", Kind::number, kSmallFraction, "", "Axial strain amplitude",
     "cyclic, strain control", "%", 100, nullptr, true},
    {"test.loading.cycles", Kind::integer, closed(1, 100000), "", "Cycles", "cyclic: the most cycles"},
    {"test.loading.frequency_hz", Kind::number, above(0, 1000), "Hz", "Frequency", "cyclic loading frequency"},
    {"test.loading.stop_double_amplitude_strain", Kind::number, kStrain, "", "Stop at double-amplitude strain",
     "cyclic stop criterion", "%", 100},
    {"test.loading.stop_pore_pressure_ratio", Kind::number, above(0, 1), "", "Stop at r_u",
     "cyclic stop criterion, u / sigma'_3c"},
    {"test.loading.axial_stress_increment_pa", Kind::number, above(0, 1e8), "Pa", "Axial stress increment",
     "load_step: total axial stress added at once over the cell pressure", "kPa", 1e-3, nullptr, true},
    {"test.loading.duration_s", Kind::number, above(0, 1e6), "s", "Load step duration",
     "load_step: how long the increment is held (consolidation time)"},
    {"test.loading.lateral", Kind::choice, kAny, "", "Lateral wall",
     "load_step: held still (oedometric) or kept at the cell pressure", {}, 1, choice_names<kLateralNames>},
    {"numerics", Kind::object, kAny, "", "Numerics", "time step and neighbour search"},
    {"numerics.time_step_safety", Kind::number, above(0, 1), "", "Time-step safety",
     "fraction of the critical time step sqrt(m / k_sum) per grain", {}, 1, nullptr, false, "quality"},
    {"numerics.time_step_bound", Kind::choice, kAny, "", "Shearing's time-step bound",
     "grain (proven, per grain: the safety's) or eigenvalue (the contact network's, estimated)", {}, 1,
     choice_names<kBoundNames>, false, "quality"},
    {"numerics.eigenvalue_safety", Kind::number, above(0, kEigenvalueSafetyMax), "", "Eigenvalue-bound safety",
     "shearing's fraction of the estimated stability limit (time_step_bound eigenvalue)", {}, 1, nullptr, false,
     "quality"},
    {"numerics.density_scaling", Kind::number, closed(1, 1e10), "", "Density scaling",
     "shearing's grain-mass multiplier (preparation keeps the real masses); left out, a slow monotonic test is "
     "brought up to the quality level's inertial number", {}, 1, nullptr, false, "quality"},
    {"numerics.skin_fraction", Kind::number, above(0, 2), "", "Verlet skin", "fraction of the mean radius"},
    {"numerics.fluid_coupling_interval", Kind::integer, closed(0, 1000), "", "Fluid coupling interval",
     "DEM steps per fluid step (0: the longest stable one, chosen from the fluid's time scale)"},
    {"output", Kind::object, kAny, "", "Output", "what the test records"},
    {"output.record_every_axial_strain", Kind::number, kSmallFraction, "", "Record every",
     "axial strain between curve points", "%", 100},
    {"output.snapshot_axial_strains", Kind::strains, closed(0, kStrain.hi), "", "Snapshots at",
     "increasing axial strains", "%", 100, nullptr, false, "every 5% up to the largest strain"},
};

const Field& field(std::string_view path) {
  for (const auto& f : kFields)
    if (f.path == path) return f;
  throw std::logic_error("request.cpp: no row for " + std::string(path) + " in the field table");
}

// ---------------------------------------------------------------------------------------------
// Reading.

std::string join(std::string_view base, std::string_view key) {
  return base.empty() ? std::string(key) : std::string(base) + "." + std::string(key);
}
std::string item(std::string_view base, std::size_t i) { return std::string(base) + "[" + std::to_string(i) + "]"; }

struct Issues {
  std::vector<ValidationError> errors, notes;
  void error(std::string path, std::string message) { errors.push_back({std::move(path), std::move(message)}); }
  void note(std::string path, std::string message) { notes.push_back({std::move(path), std::move(message)}); }
  // Whether the field at path, or anything inside it, was refused (cross-field checks skip it).
  bool failed(std::string_view path) const {
    return std::any_of(errors.begin(), errors.end(), [&](const ValidationError& e) {
      return e.path.starts_with(path) &&
             (e.path.size() == path.size() || e.path[path.size()] == '.' || e.path[path.size()] == '[');
    });
  }
  template <class... P>
  bool any_failed(const P&... paths) const {
    return (failed(paths) || ...);
  }
};

std::optional<double> read_number(Issues& issues, const json& v, const std::string& path, Range range) {
  if (!v.is_number()) {
    issues.error(path, "must be a number " + range.text() + ", got " + shown(v));
    return std::nullopt;
  }
  const double x = v.get<double>();
  if (!range.contains(x)) {
    issues.error(path, "must be " + range.text() + ", got " + num(x));
    return std::nullopt;
  }
  return x;
}

// One JSON object of the request. Every key the code asks for is a known key; finish() refuses
// the others, so a typo is an error rather than a silently ignored field.
class Fields {
 public:
  Fields(Issues& issues, const json* object, std::string path)
      : issues_(issues), object_(object), path_(std::move(path)) {}

  std::string path(std::string_view key) const { return join(path_, key); }

  const json* get(std::string_view key) {
    known_.emplace_back(key);
    if (!object_) return nullptr;
    const auto it = object_->find(std::string(key));
    return it == object_->end() ? nullptr : &*it;
  }

  // Each reader returns whether the key was given (null counts only where the field is optional).
  bool number(std::string_view key, double& out) {
    const json* v = get(key);
    if (!v) return false;
    if (auto x = read_number(issues_, *v, path(key), field(path(key)).range)) out = *x;
    return true;
  }

  bool number(std::string_view key, std::optional<double>& out) {
    const json* v = get(key);
    if (!v || v->is_null()) return false;
    if (auto x = read_number(issues_, *v, path(key), field(path(key)).range)) out = *x;
    return true;
  }

  bool integer(std::string_view key, int& out) {
    const json* v = get(key);
    if (!v) return false;
    const Range range = field(path(key)).range;
    const int lo = static_cast<int>(range.lo), hi = static_cast<int>(range.hi);
    const std::string where = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!v->is_number() || std::floor(v->get<double>()) != v->get<double>()) {
      issues_.error(path(key), "must be " + where + ", got " + shown(*v));
    } else if (const double x = v->get<double>(); x < lo || x > hi) {
      issues_.error(path(key), "must be " + where + ", got " + v->dump());
    } else {
      out = static_cast<int>(x);
    }
    return true;
  }

  bool seed(std::string_view key, std::uint64_t& out) {
    const json* v = get(key);
    if (!v) return false;
    if (v->is_number_unsigned()) {
      out = v->get<std::uint64_t>();
    } else if (v->is_number_integer() && v->get<std::int64_t>() >= 0) {  // a C++ caller's int: text gives unsigned
      out = static_cast<std::uint64_t>(v->get<std::int64_t>());
    } else if (v->is_number_float() && v->get<double>() >= 0 && v->get<double>() < 0x1p64 &&
               std::floor(v->get<double>()) == v->get<double>()) {
      out = static_cast<std::uint64_t>(v->get<double>());
    } else {
      issues_.error(path(key), "must be an integer in [0, 2^64 - 1], got " + shown(*v));
    }
    return true;
  }

  template <class E>
  bool choice(std::string_view key, E& out) {
    const json* v = get(key);
    if (!v) return false;
    if (v->is_string()) {
      for (const auto& n : names(out))
        if (n.name == v->get_ref<const std::string&>()) {
          out = n.value;
          return true;
        }
    }
    issues_.error(path(key), "must be " + choices(out) + ", got " + shown(*v));
    return true;
  }

  bool text(std::string_view key, std::string& out) {
    const json* v = get(key);
    if (!v) return false;
    const auto max_size = static_cast<std::size_t>(field(path(key)).range.hi);
    if (!v->is_string() || v->get_ref<const std::string&>().empty() ||
        v->get_ref<const std::string&>().size() > max_size)
      issues_.error(path(key), "must be a non-empty string of at most " + std::to_string(max_size) +
                                   " characters, got " + shown(*v));
    else
      out = v->get<std::string>();
    return true;
  }

  // A nested object; nullptr where absent (or null, for an optional one) or not an object.
  const json* object(std::string_view key, bool optional = false) {
    const json* v = get(key);
    if (!v || (optional && v->is_null())) return nullptr;
    if (!v->is_object()) {
      issues_.error(path(key), std::string("must be an object") + (optional ? " or null" : "") + ", got " + shown(*v));
      return nullptr;
    }
    return v;
  }

  void finish() {
    if (!object_) return;
    for (const auto& [key, value] : object_->items()) {
      if (std::find(known_.begin(), known_.end(), key) != known_.end()) continue;
      std::string message = "unknown field";
      std::string_view closest;
      std::size_t best = 3;  // suggest only near misses
      for (const auto& k : known_)
        if (const auto d = edit_distance(key, k); d < best) best = d, closest = k;
      if (!closest.empty()) message += " (did you mean \"" + std::string(closest) + "\"?)";
      message += "; known fields" + (path_.empty() ? std::string() : " of " + path_) + ": ";
      for (std::size_t i = 0; i < known_.size(); ++i) message += (i ? ", " : "") + known_[i];
      issues_.error(path(key), message);
    }
  }

 private:
  Issues& issues_;
  const json* object_;
  std::string path_;
  std::vector<std::string> known_;
};

// Which fields the request gave (the rest are filled from the quality level or derived).
struct Given {
  bool particles = false, radius_min = false, radius_max = false, gradation = false, gradation_scale = false;
  bool diameter = false, width = false;
  bool contact_modulus = false, stiffness_ratio = false, kn = false, ks = false;
  bool kozeny = false, permeability = false;
  bool rate = false, deviator_amplitude = false, strain_amplitude = false;
  bool stress_increment = false;
  bool safety = false, bound = false, eigen_safety = false, density_scaling = false, snapshots = false;
  bool porosity = false, void_ratio = false, relative_density = false;
  bool sizes() const { return radius_min || radius_max || gradation; }
};

void read_gradation(Issues& issues, Fields& f, std::vector<std::pair<double, double>>& out, bool& given) {
  const json* v = f.get("gradation");
  if (!v) return;
  given = true;
  const std::string path = f.path("gradation");
  if (!v->is_array() || v->size() < 2) {
    issues.error(path, "must be a list of at least two [size_m, percent_passing] points, got " + shown(*v));
    return;
  }
  std::vector<std::pair<double, double>> points;
  bool ok = true;
  for (std::size_t i = 0; i < v->size(); ++i) {
    const json& p = (*v)[i];
    const std::string at = item(path, i);
    if (!p.is_array() || p.size() != 2) {
      issues.error(at, "must be a point [size_m, percent_passing], got " + shown(p));
      ok = false;
      continue;
    }
    const auto size = read_number(issues, p[0], at + "[0]", field(path).range);  // a diameter, before scaling
    const auto percent = read_number(issues, p[1], at + "[1]", closed(0, 100));
    if (!size || !percent) {
      ok = false;
      continue;
    }
    if (!points.empty() && *size <= points.back().first) {
      issues.error(at + "[0]",
                   "sizes must increase along the curve, got " + num(*size) + " after " + num(points.back().first));
      ok = false;
    }
    if (!points.empty() && *percent < points.back().second) {
      issues.error(at + "[1]", "percent passing must not decrease along the curve, got " + num(*percent) + " after " +
                                   num(points.back().second));
      ok = false;
    }
    if (i + 1 < v->size() && *percent >= 100) {
      issues.error(at + "[1]", "only the last point may reach 100 percent passing, got " + num(*percent));
      ok = false;
    }
    if (i + 1 == v->size() && *percent != 100) {
      issues.error(at + "[1]", "the last point must be 100 percent passing, got " + num(*percent));
      ok = false;
    }
    points.emplace_back(*size, *percent);
  }
  if (ok) out = std::move(points);
}

void read_specimen(Issues& issues, const json* object, SpecimenSpec& s, Given& g) {
  Fields f(issues, object, "specimen");
  f.choice("shape", s.shape);
  g.diameter = f.number("diameter_m", s.diameter_m);
  g.width = f.number("width_m", s.width_m);
  f.number("height_m", s.height_m);
  g.particles = f.integer("particles", s.particles);
  g.radius_min = f.number("radius_min_m", s.radius_min_m);
  g.radius_max = f.number("radius_max_m", s.radius_max_m);
  read_gradation(issues, f, s.gradation, g.gradation);
  g.gradation_scale = f.number("gradation_scale", s.gradation_scale);
  g.porosity = f.number("porosity", s.porosity);
  g.void_ratio = f.number("void_ratio", s.void_ratio);
  g.relative_density = f.number("relative_density", s.relative_density);
  f.number("preparation_friction", s.preparation_friction);
  f.seed("seed", s.seed);
  f.finish();
}

void read_material(Issues& issues, const json* object, MaterialSpec& m, Given& g) {
  Fields f(issues, object, "material");
  f.number("density_kg_m3", m.density_kg_m3);
  g.contact_modulus = f.number("contact_modulus_pa", m.contact_modulus_pa);
  g.stiffness_ratio = f.number("stiffness_ratio", m.stiffness_ratio);
  g.kn = f.number("kn_n_per_m", m.kn_n_per_m);
  g.ks = f.number("ks_n_per_m", m.ks_n_per_m);
  f.number("friction", m.friction);
  f.number("rolling_friction", m.rolling_friction);
  f.number("local_damping", m.local_damping);
  f.number("viscous_damping", m.viscous_damping);
  f.number("bond_normal_strength_n", m.bond_normal_strength_n);
  f.number("bond_shear_strength_n", m.bond_shear_strength_n);
  f.finish();
}

void read_fluid(Issues& issues, const json* object, FluidSpec& fl, Given& g) {
  Fields f(issues, object, "fluid");
  f.number("bulk_modulus_pa", fl.bulk_modulus_pa);
  f.number("viscosity_pa_s", fl.viscosity_pa_s);
  g.kozeny = f.number("kozeny_carman_factor", fl.kozeny_carman_factor);
  g.permeability = f.number("permeability_m2", fl.permeability_m2);
  f.number("cell_size_m", fl.cell_size_m);
  f.choice("solver", fl.solver);
  if (f.number("max_bulk_modulus_ratio", fl.max_bulk_modulus_ratio) && fl.max_bulk_modulus_ratio > 0 &&
      fl.max_bulk_modulus_ratio < 1)
    issues.error(f.path("max_bulk_modulus_ratio"),
                 "must be 0 (never reduce K_f) or in [1, 1e6], got " + num(fl.max_bulk_modulus_ratio));
  f.finish();
}

// confining_pressure_pa: a number, or a non-empty list of numbers (a series).
void read_confining(Issues& issues, Fields& f, std::vector<double>& pressures, bool& series) {
  const json* v = f.get("confining_pressure_pa");
  if (!v) return;
  const std::string path = f.path("confining_pressure_pa");
  const Range range = field(path).range;
  if (!v->is_array()) {
    if (auto x = read_number(issues, *v, path, range))
      pressures = {*x};
    else
      pressures.clear();
    return;
  }
  series = true;
  pressures.clear();
  if (v->empty()) {
    issues.error(path, "must be a number " + range.text() + " or a non-empty list of them, got an empty list");
    return;
  }
  for (std::size_t i = 0; i < v->size(); ++i) {
    const auto x = read_number(issues, (*v)[i], item(path, i), range);
    if (!x) continue;
    const auto twin = std::find(pressures.begin(), pressures.end(), *x);
    if (twin != pressures.end())
      issues.error(item(path, i), "repeats " + num(*x) + " Pa, item [" + std::to_string(twin - pressures.begin()) +
                                      "]; a series needs distinct pressures");
    pressures.push_back(*x);
  }
}

void read_loading(Issues& issues, const json* object, LoadingSpec& l, Given& g) {
  Fields f(issues, object, "test.loading");
  f.choice("type", l.type);
  g.rate = f.number("axial_strain_rate_per_s", l.axial_strain_rate_per_s);
  f.number("max_axial_strain", l.max_axial_strain);
  g.deviator_amplitude = f.number("deviator_amplitude_pa", l.deviator_amplitude_pa);
  g.strain_amplitude = f.number("axial_strain_amplitude", l.axial_strain_amplitude);
  f.integer("cycles", l.cycles);
  f.number("frequency_hz", l.frequency_hz);
  f.number("stop_double_amplitude_strain", l.stop_double_amplitude_strain);
  f.number("stop_pore_pressure_ratio", l.stop_pore_pressure_ratio);
  g.stress_increment = f.number("axial_stress_increment_pa", l.axial_stress_increment_pa);
  f.number("duration_s", l.duration_s);
  f.choice("lateral", l.lateral);
  f.finish();
}

void read_test(Issues& issues, const json* object, TestSpec& t, Given& g, std::vector<double>& pressures,
               bool& series) {
  Fields f(issues, object, "test");
  f.choice("drainage", t.drainage);
  f.choice("drainage_boundary", t.drainage_boundary);
  read_confining(issues, f, pressures, series);
  f.number("back_pressure_pa", t.back_pressure_pa);
  if (const json* b = f.object("b_check", true)) {
    Fields bf(issues, b, f.path("b_check"));
    t.b_check.emplace();
    bf.number("increment_pa", t.b_check->increment_pa);
    bf.finish();
  }
  {
    Fields cf(issues, f.object("consolidation"), f.path("consolidation"));
    cf.number("stress_tolerance", t.consolidation.stress_tolerance);
    cf.number("unbalanced_force_max", t.consolidation.unbalanced_force_max);
    cf.finish();
  }
  read_loading(issues, f.object("loading"), t.loading, g);
  f.finish();
}

void read_numerics(Issues& issues, const json* object, NumericsSpec& n, Given& g) {
  Fields f(issues, object, "numerics");
  g.safety = f.number("time_step_safety", n.time_step_safety);
  g.bound = f.choice("time_step_bound", n.time_step_bound);
  g.eigen_safety = f.number("eigenvalue_safety", n.eigenvalue_safety);
  g.density_scaling = f.number("density_scaling", n.density_scaling);
  f.number("skin_fraction", n.skin_fraction);
  f.integer("fluid_coupling_interval", n.fluid_coupling_interval);
  f.finish();
}

void read_output(Issues& issues, const json* object, OutputSpec& o, Given& g) {
  Fields f(issues, object, "output");
  f.number("record_every_axial_strain", o.record_every_axial_strain);
  if (const json* v = f.get("snapshot_axial_strains")) {
    g.snapshots = true;
    const std::string path = f.path("snapshot_axial_strains");
    if (!v->is_array()) {
      issues.error(path, "must be a list of axial strains, got " + shown(*v));
    } else {
      o.snapshot_axial_strains.clear();
      for (std::size_t i = 0; i < v->size(); ++i) {
        const auto x = read_number(issues, (*v)[i], item(path, i), field(path).range);
        if (!x) continue;
        if (!o.snapshot_axial_strains.empty() && *x <= o.snapshot_axial_strains.back())
          issues.error(item(path, i),
                       "strains must increase, got " + num(*x) + " after " + num(o.snapshot_axial_strains.back()));
        o.snapshot_axial_strains.push_back(*x);
      }
    }
  }
  f.finish();
}

// ---------------------------------------------------------------------------------------------
// Resolving (defaults that depend on other fields) and checks across fields.

const char* side_field(const SpecimenSpec& s) { return s.shape == SpecimenShape::cylinder ? "diameter_m" : "width_m"; }
double side(const SpecimenSpec& s) { return s.shape == SpecimenShape::cylinder ? s.diameter_m : s.width_m; }

double sphere_volume(double diameter) { return std::numbers::pi / 6 * diameter * diameter * diameter; }

// Half the smallest and largest scaled sizes of the gradation.
void radii_from_gradation(SpecimenSpec& s) {
  s.radius_min_m = s.gradation_scale * s.gradation.front().first / 2;
  s.radius_max_m = s.gradation_scale * s.gradation.back().first / 2;
}

void scale_sizes(SpecimenSpec& s, double factor) {
  if (!s.gradation.empty()) {
    s.gradation_scale *= factor;
    radii_from_gradation(s);
  } else {
    s.radius_min_m *= factor;
    s.radius_max_m *= factor;
  }
}

// Grain sizes: from the gradation, given, or derived from the count. Then they must fit.
void resolve_specimen(Issues& issues, SpecimenSpec& s, const Given& g) {
  if (!issues.failed("specimen.shape")) {
    if (s.shape == SpecimenShape::cuboid && g.diameter)
      issues.error("specimen.diameter_m", "a cuboid specimen (shape \"cuboid\") takes width_m, not diameter_m");
    if (s.shape == SpecimenShape::cylinder && g.width)
      issues.error("specimen.width_m", "a cylindrical specimen (shape \"cylinder\") takes diameter_m, not width_m");
  }
  if (g.gradation && (g.radius_min || g.radius_max))
    issues.error("specimen.gradation", "give gradation or radius_min_m/radius_max_m, not both");
  if (g.gradation_scale && !g.gradation)
    issues.error("specimen.gradation_scale", "gradation_scale scales a gradation; give gradation too");
  if (!g.gradation && g.radius_min != g.radius_max)
    issues.error(g.radius_min ? "specimen.radius_max_m" : "specimen.radius_min_m",
                 "give radius_min_m and radius_max_m together (or neither, to derive them from particles)");
  if (!issues.any_failed("specimen.radius_min_m", "specimen.radius_max_m") && s.radius_max_m < s.radius_min_m)
    issues.error("specimen.radius_max_m",
                 "must be >= radius_min_m (" + num(s.radius_min_m) + "), got " + num(s.radius_max_m));
  if (issues.any_failed("specimen.shape", "specimen.diameter_m", "specimen.width_m", "specimen.height_m")) return;
  if (const double aspect = s.height_m / side(s); aspect < kAspectMin || aspect > kAspectMax)
    issues.error("specimen.height_m", "height_m / " + std::string(side_field(s)) + " must be in [" + num(kAspectMin) +
                                          ", " + num(kAspectMax) + "], got " + num(s.height_m) + " / " + num(side(s)) +
                                          " = " + num(aspect));
  if (g.porosity + g.void_ratio + g.relative_density > 1)
    issues.error(g.relative_density ? "specimen.relative_density" : "specimen.void_ratio",
                 "give one of porosity, void_ratio and relative_density (the state when shearing starts)");
  if (issues.failed("specimen")) return;  // the sizes below need every specimen field
  if (g.void_ratio) {
    s.state = StateMeasure::void_ratio;
    s.porosity = s.void_ratio / (1 + s.void_ratio);
  } else if (g.relative_density) {
    s.state = StateMeasure::relative_density;
    s.porosity = kSizingPorosity;
  } else {
    s.void_ratio = s.porosity / (1 - s.porosity);
  }
  if (g.gradation) radii_from_gradation(s);

  // Preparation grows every grain by one factor until the porosity is reached; given sizes are
  // never shrunk, derived ones are sized to fit exactly.
  const double volume = specimen_volume(s);
  const double solid = (1 - s.porosity) * volume;
  const double grains = s.particles * mean_grain_volume(s);
  const double growth = std::cbrt(solid / grains);
  const std::string sizes = g.gradation ? "the gradation (times gradation_scale)" : "radius_min_m..radius_max_m";
  if (g.sizes() && growth < 1 - kSizeTolerance) {
    const auto fit = static_cast<long long>(solid / mean_grain_volume(s));
    return issues.error("specimen.particles",
                        std::to_string(s.particles) + " grains of " + sizes + " take " + num(grains) +
                            " m^3 of solid, more than the " + num(solid) + " m^3 that the specimen (" + num(volume) +
                            " m^3) holds at porosity " + num(s.porosity) +
                            "; preparation grows grains to the porosity but never shrinks them: use at most " +
                            std::to_string(fit) + " particles, smaller grains or a higher porosity");
  }
  if (std::abs(growth - 1) > kSizeTolerance) {
    scale_sizes(s, growth);
    if (g.sizes())
      issues.note("specimen", "grain sizes grown by a factor " + num(growth) + " (radius " + mm(s.radius_min_m) +
                                  " to " + mm(s.radius_max_m) + ") so that " + std::to_string(s.particles) +
                                  " grains fill the specimen at porosity " + num(s.porosity));
  }

  const double smallest = std::min(side(s), s.height_m);
  const std::string smallest_field = side(s) <= s.height_m ? side_field(s) : "height_m";
  const double limit = kLargestGrainFraction * smallest;
  if (2 * s.radius_max_m >= limit) {
    std::string message = "the largest grain (diameter " + mm(2 * s.radius_max_m) +
                          ") must be smaller than a quarter of the specimen's smallest side (" + smallest_field + " " +
                          mm(smallest) + ", so below " + mm(limit) + ")";
    if (!g.sizes()) {
      const double needed = s.particles * std::pow(2 * s.radius_max_m / limit, 3);
      message += "; the sizes follow from particles: use at least " +
                 std::to_string(static_cast<long long>(std::ceil(needed * 1.001))) + " particles";
    } else if (growth > 1 + kSizeTolerance) {
      message += "; the grains were grown by " + num(growth) + " to reach the porosity with " +
                 std::to_string(s.particles) + " particles: use more particles";
    }
    issues.error(!g.sizes()    ? "specimen.particles"
                 : g.gradation ? "specimen.gradation"
                               : "specimen.radius_max_m",
                 message);
  }
}

void resolve_material(Issues& issues, MaterialSpec& m, const Given& g) {
  if (issues.any_failed("material.contact_modulus_pa", "material.stiffness_ratio", "material.kn_n_per_m",
                        "material.ks_n_per_m"))
    return;
  if (g.kn && g.contact_modulus)
    return issues.error("material.kn_n_per_m",
                        "give contact_modulus_pa (with stiffness_ratio) or kn_n_per_m/ks_n_per_m, not both");
  if (g.ks && !g.kn) return issues.error("material.ks_n_per_m", "ks_n_per_m needs kn_n_per_m (per-particle stiffness)");
  if (!g.kn) return;
  if (g.ks && g.stiffness_ratio)
    return issues.error("material.stiffness_ratio", "give ks_n_per_m or stiffness_ratio with kn_n_per_m, not both");
  m.per_particle_stiffness = true;
  if (!g.ks) m.ks_n_per_m = m.stiffness_ratio * m.kn_n_per_m;
  m.stiffness_ratio = m.ks_n_per_m / m.kn_n_per_m;
}

void check_fluid(Issues& issues, const TestRequest& r, const Given& g) {
  if (r.test.drainage == Drainage::undrained && !r.fluid && !issues.failed("fluid") && !issues.failed("test.drainage"))
    issues.error("fluid", "drainage \"undrained\" needs a \"fluid\" object (the coupled pore fluid)");
  if (r.test.b_check && r.test.drainage != Drainage::undrained && !issues.failed("test.drainage"))
    issues.error("test.b_check", "b_check needs the coupled pore fluid (drainage \"undrained\"), got drainage \"" +
                                     std::string(name_in(r.test.drainage)) + "\"");
  if (!r.fluid) return;
  if (r.test.drainage == Drainage::constant_volume)
    issues.note("fluid", "not used: a constant_volume test models no pore fluid (u = sigma_3 - sigma'_3)");
  if (g.permeability && g.kozeny)
    issues.error("fluid.kozeny_carman_factor",
                 "kozeny_carman_factor scales the Kozeny-Carman permeability, which permeability_m2 replaces; "
                 "give one of them");
  const auto& s = r.specimen;
  if (r.fluid->cell_size_m && !issues.failed("fluid.cell_size_m") && !issues.failed("specimen")) {
    const double cell = *r.fluid->cell_size_m, largest = 2 * s.radius_max_m;
    const double most = std::min(side(s), s.height_m) / 2;
    if (cell < largest || cell > most)
      issues.error("fluid.cell_size_m", "must be in [" + num(largest) + ", " + num(most) +
                                            "] (from the largest grain's diameter to half the specimen's smallest "
                                            "side), got " +
                                            num(cell));
  }
}

void check_loading(Issues& issues, const TestRequest& r, const Given& g, const std::vector<double>& pressures) {
  const auto& l = r.test.loading;
  if (issues.any_failed("test.loading.type", "test.loading.deviator_amplitude_pa",
                        "test.loading.axial_strain_amplitude", "test.loading.max_axial_strain"))
    return;
  const std::string type = "type \"" + std::string(name_in(l.type)) + "\"";
  if (l.type != LoadingType::load_step) {
    // (duration_s and lateral are accepted and unused, as cycles are with monotonic loading.)
    if (g.stress_increment)
      issues.error("test.loading.axial_stress_increment_pa",
                   "an axial stress increment needs a load step (type \"load_step\"), got " + type);
  } else {
    if (g.deviator_amplitude || g.strain_amplitude)
      issues.error(g.deviator_amplitude ? "test.loading.deviator_amplitude_pa" : "test.loading.axial_strain_amplitude",
                   "an amplitude needs cyclic loading (type \"cyclic\"), got " + type);
    if (!l.axial_stress_increment_pa && !issues.failed("test.loading.axial_stress_increment_pa"))
      issues.error("test.loading.axial_stress_increment_pa",
                   "a load step needs its total axial stress increment, a number in " +
                       field("test.loading.axial_stress_increment_pa").range.text() + " Pa");
    // Consolidation is the pore fluid draining: without one the step would only show the skeleton's creep.
    if (!r.models_pore_fluid() && !issues.failed("fluid") && !issues.failed("test.drainage"))
      issues.error(r.fluid ? "test.drainage" : "fluid",
                   r.fluid ? "a load step consolidates the pore fluid: drainage must be \"drained\" or "
                             "\"undrained\", got \"constant_volume\""
                           : "a load step consolidates the pore fluid: give a \"fluid\" object");
    return;
  }
  if (l.type == LoadingType::monotonic) {
    if (g.deviator_amplitude || g.strain_amplitude)
      issues.error(g.deviator_amplitude ? "test.loading.deviator_amplitude_pa" : "test.loading.axial_strain_amplitude",
                   "an amplitude needs cyclic loading (type \"cyclic\"), got type \"monotonic\"");
    return;
  }
  if (g.deviator_amplitude == g.strain_amplitude)
    return issues.error(
        g.deviator_amplitude ? "test.loading.axial_strain_amplitude" : "test.loading.deviator_amplitude_pa",
        std::string("cyclic loading needs exactly one of deviator_amplitude_pa (stress control) and "
                    "axial_strain_amplitude (strain control), got ") +
            (g.deviator_amplitude ? "both" : "neither"));
  if (l.axial_strain_amplitude && *l.axial_strain_amplitude > l.max_axial_strain)
    issues.error("test.loading.axial_strain_amplitude", "must be <= max_axial_strain (" + num(l.max_axial_strain) +
                                                            "), got " + num(*l.axial_strain_amplitude));
  if (l.deviator_amplitude_pa && !pressures.empty() && !issues.failed("test.confining_pressure_pa")) {
    const double lowest = *std::min_element(pressures.begin(), pressures.end());
    if (*l.deviator_amplitude_pa >= lowest)
      issues.error("test.loading.deviator_amplitude_pa",
                   "must be below the confining pressure (" + num(lowest) +
                       " Pa), or the axial stress turns tensile in the extension half-cycle; got " +
                       num(*l.deviator_amplitude_pa));
  }
}

void resolve_output(Issues& issues, OutputSpec& o, const LoadingSpec& l, const Given& g) {
  if (issues.failed("test.loading.max_axial_strain")) return;
  if (!issues.failed("output.record_every_axial_strain") && o.record_every_axial_strain > l.max_axial_strain)
    issues.error("output.record_every_axial_strain", "must be <= max_axial_strain (" + num(l.max_axial_strain) +
                                                         "), got " + num(o.record_every_axial_strain));
  if (!g.snapshots) {
    o.snapshot_axial_strains.clear();
    for (int i = 0; i * 5 / 100.0 < l.max_axial_strain; ++i) o.snapshot_axial_strains.push_back(i * 5 / 100.0);
    o.snapshot_axial_strains.push_back(l.max_axial_strain);
    return;
  }
  for (std::size_t i = 0; i < o.snapshot_axial_strains.size(); ++i)
    if (o.snapshot_axial_strains[i] > l.max_axial_strain)
      issues.error(item("output.snapshot_axial_strains", i),
                   "must be in [0, max_axial_strain = " + num(l.max_axial_strain) + "], got " +
                       num(o.snapshot_axial_strains[i]));
}

// "200 kPa": the series member's name suffix.
std::string pressure_label(double pa) { return num(pa / 1e3) + " kPa"; }

}  // namespace

double specimen_volume(const SpecimenSpec& s) {
  return s.shape == SpecimenShape::cylinder ? std::numbers::pi / 4 * s.diameter_m * s.diameter_m * s.height_m
                                            : s.width_m * s.width_m * s.height_m;
}

// Mean grain volume by number: radii uniform in [min, max], or the gradation as the preparation
// draws it (triaxial_cell.cpp): grains between the first and last sizes, each interval holding
// the mass of its rise in percent passing, its grains taken at the interval's middle size.
double mean_grain_volume(const SpecimenSpec& s) {
  if (!s.gradation.empty()) {
    double mass = 0, grains = 0;  // per unit solid volume of the intervals
    for (std::size_t i = 1; i < s.gradation.size(); ++i) {
      const auto& [d0, p0] = s.gradation[i - 1];
      const auto& [d1, p1] = s.gradation[i];
      mass += p1 - p0;
      grains += (p1 - p0) / sphere_volume(s.gradation_scale * (d0 + d1) / 2);
    }
    return mass / grains;
  }
  const double a = s.radius_min_m, b = s.radius_max_m;
  const double mean_r3 = b > a ? (b * b * b * b - a * a * a * a) / (4 * (b - a)) : a * a * a;
  return 4.0 / 3.0 * std::numbers::pi * mean_r3;
}

// ---------------------------------------------------------------------------------------------

double fill_scale(const SpecimenSpec& s) {
  const double solid = static_cast<double>(std::max(s.particles, 1)) * mean_grain_volume(s);
  return solid > 0 ? std::cbrt((1 - s.porosity) * specimen_volume(s) / solid) : 1;
}

double mean_grain_diameter(const SpecimenSpec& s) {
  const double scale = fill_scale(s);
  if (s.gradation.empty()) return scale * (s.radius_min_m + s.radius_max_m);
  double grains = 0, sizes = 0;  // by number, as mean_grain_volume draws them
  for (std::size_t i = 1; i < s.gradation.size(); ++i) {
    const auto& [d0, p0] = s.gradation[i - 1];
    const auto& [d1, p1] = s.gradation[i];
    const double d = s.gradation_scale * (d0 + d1) / 2, n = (p1 - p0) / sphere_volume(d);
    grains += n;
    sizes += n * d;
  }
  return grains > 0 ? scale * sizes / grains : 0;
}

double starting_inertial_number(const TestRequest& r) {
  const double p_eff = r.test.confining_pressure_pa - r.test.back_pressure_pa;
  if (p_eff <= 0) return 0;
  return r.test.loading.axial_strain_rate_per_s * mean_grain_diameter(r.specimen) *
         std::sqrt(r.material.density_kg_m3 / p_eff);
}

double quality_density_scaling(const TestRequest& r) {
  const double target = settings_of(r.quality).max_inertial_number;
  const double inertial = starting_inertial_number(r);
  if (target <= 0 || inertial <= 0 || r.test.loading.type != LoadingType::monotonic) return 1;
  return std::clamp((target / inertial) * (target / inertial), 1.0, kMaxQualityDensityScaling);
}

QualitySettings settings_of(Quality quality) {
  for (const auto& row : kQualityTable)
    if (row.quality == quality) return row.settings;
  throw std::invalid_argument("unknown quality");
}

int coupling_interval_asked(const TestRequest& r) {
  const int requested = r.numerics.fluid_coupling_interval;
  return requested > 0 ? requested : settings_of(r.quality).max_fluid_coupling_interval;
}

std::string_view name_of(Quality v) { return name_in(v); }
std::string_view name_of(TimeStepBound v) { return name_in(v); }
std::string_view name_of(SpecimenShape v) { return name_in(v); }
std::string_view name_of(Drainage v) { return name_in(v); }
std::string_view name_of(DrainageBoundary v) { return name_in(v); }
std::string_view name_of(LoadingType v) { return name_in(v); }
std::string_view name_of(LateralWall v) { return name_in(v); }
std::string_view name_of(FluidSolver v) { return name_in(v); }
std::string_view name_of(StateMeasure v) { return name_in(v); }

ParsedRequest parse_request(const json& body) {
  ParsedRequest out;
  Issues issues;
  if (!body.is_object()) {
    out.errors.push_back({"", "the request must be a JSON object, got " + shown(body)});
    return out;
  }
  TestRequest r;
  Given g;
  std::vector<double> pressures{r.test.confining_pressure_pa};
  Fields top(issues, &body, "");
  top.text("name", r.name);
  top.choice("quality", r.quality);
  read_specimen(issues, top.object("specimen"), r.specimen, g);
  read_material(issues, top.object("material"), r.material, g);
  if (const json* f = top.object("fluid", true)) {
    r.fluid.emplace();
    read_fluid(issues, f, *r.fluid, g);
  }
  read_test(issues, top.object("test"), r.test, g, pressures, out.is_series);
  read_numerics(issues, top.object("numerics"), r.numerics, g);
  read_output(issues, top.object("output"), r.output, g);
  top.finish();

  // The quality level fills only what the request left out.
  if (!issues.failed("quality")) {
    const QualitySettings q = settings_of(r.quality);
    if (!g.particles) r.specimen.particles = q.particles;
    if (!g.rate) r.test.loading.axial_strain_rate_per_s = q.axial_strain_rate_per_s;
    // A safety given alone keeps shearing on the grain bound (the safety's meaning before the
    // eigenvalue bound): a careful step is not overridden.
    if (!g.safety) r.numerics.time_step_safety = q.time_step_safety;
    if (!g.bound) r.numerics.time_step_bound = g.safety ? TimeStepBound::grain : q.time_step_bound;
    if (!g.eigen_safety) r.numerics.eigenvalue_safety = q.eigenvalue_safety;
  }
  resolve_specimen(issues, r.specimen, g);
  resolve_material(issues, r.material, g);
  check_fluid(issues, r, g);
  check_loading(issues, r, g, pressures);
  resolve_output(issues, r.output, r.test.loading, g);

  out.errors = std::move(issues.errors);
  out.notes = std::move(issues.notes);
  if (!out.ok()) return out;
  for (const double p : pressures) {
    TestRequest t = r;
    t.test.confining_pressure_pa = p;
    if (out.is_series) t.name += " @ " + pressure_label(p);
    if (!g.density_scaling) t.numerics.density_scaling = quality_density_scaling(t);
    out.tests.push_back(std::move(t));
  }
  return out;
}

namespace {
json optional_number(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json name_json(auto value) { return std::string(name_of(value)); }
}  // namespace

json to_json(const TestRequest& r) {
  const auto& s = r.specimen;
  json specimen = {{"shape", name_json(s.shape)},
                   {"height_m", s.height_m},
                   {"particles", s.particles},
                   {"preparation_friction", optional_number(s.preparation_friction)},
                   {"seed", s.seed}};
  switch (s.state) {
    case StateMeasure::porosity: specimen["porosity"] = s.porosity; break;
    case StateMeasure::void_ratio: specimen["void_ratio"] = s.void_ratio; break;
    case StateMeasure::relative_density: specimen["relative_density"] = s.relative_density; break;
  }
  specimen[side_field(s)] = side(s);
  if (s.gradation.empty()) {
    specimen["radius_min_m"] = s.radius_min_m;
    specimen["radius_max_m"] = s.radius_max_m;
  } else {
    json curve = json::array();
    for (const auto& [size, percent] : s.gradation) curve.push_back({size, percent});
    specimen["gradation"] = std::move(curve);
    specimen["gradation_scale"] = s.gradation_scale;
  }

  const auto& m = r.material;
  json material = {{"density_kg_m3", m.density_kg_m3},
                   {"friction", m.friction},
                   {"rolling_friction", m.rolling_friction},
                   {"local_damping", m.local_damping},
                   {"viscous_damping", m.viscous_damping},
                   {"bond_normal_strength_n", m.bond_normal_strength_n},
                   {"bond_shear_strength_n", m.bond_shear_strength_n}};
  if (m.per_particle_stiffness) {
    material["kn_n_per_m"] = m.kn_n_per_m;
    material["ks_n_per_m"] = m.ks_n_per_m;
  } else {
    material["contact_modulus_pa"] = m.contact_modulus_pa;
    material["stiffness_ratio"] = m.stiffness_ratio;
  }

  json fluid = nullptr;
  if (r.fluid) {
    const auto& f = *r.fluid;
    fluid = {{"bulk_modulus_pa", f.bulk_modulus_pa},
             {"viscosity_pa_s", f.viscosity_pa_s},
             {"permeability_m2", optional_number(f.permeability_m2)},
             {"cell_size_m", optional_number(f.cell_size_m)},
             {"solver", name_json(f.solver)},
             {"max_bulk_modulus_ratio", f.max_bulk_modulus_ratio}};
    if (!f.permeability_m2) fluid["kozeny_carman_factor"] = f.kozeny_carman_factor;
  }

  const auto& t = r.test;
  const auto& l = t.loading;
  json test = {{"drainage", name_json(t.drainage)},
               {"drainage_boundary", name_json(t.drainage_boundary)},
               {"confining_pressure_pa", t.confining_pressure_pa},
               {"back_pressure_pa", t.back_pressure_pa},
               {"b_check", t.b_check ? json{{"increment_pa", t.b_check->increment_pa}} : json(nullptr)},
               {"consolidation",
                {{"stress_tolerance", t.consolidation.stress_tolerance},
                 {"unbalanced_force_max", t.consolidation.unbalanced_force_max}}},
               {"loading",
                {{"type", name_json(l.type)},
                 {"axial_strain_rate_per_s", l.axial_strain_rate_per_s},
                 {"max_axial_strain", l.max_axial_strain},
                 {"deviator_amplitude_pa", optional_number(l.deviator_amplitude_pa)},
                 {"axial_strain_amplitude", optional_number(l.axial_strain_amplitude)},
                 {"cycles", l.cycles},
                 {"frequency_hz", l.frequency_hz},
                 {"stop_double_amplitude_strain", l.stop_double_amplitude_strain},
                 {"stop_pore_pressure_ratio", l.stop_pore_pressure_ratio},
                 {"axial_stress_increment_pa", optional_number(l.axial_stress_increment_pa)},
                 {"duration_s", l.duration_s},
                 {"lateral", name_json(l.lateral)}}}};

  return {{"name", r.name},
          {"quality", name_json(r.quality)},
          {"specimen", std::move(specimen)},
          {"material", std::move(material)},
          {"fluid", std::move(fluid)},
          {"test", std::move(test)},
          {"numerics",
           {{"time_step_safety", r.numerics.time_step_safety},
            {"time_step_bound", name_json(r.numerics.time_step_bound)},
            {"eigenvalue_safety", r.numerics.eigenvalue_safety},
            {"density_scaling", r.numerics.density_scaling},
            {"skin_fraction", r.numerics.skin_fraction},
            {"fluid_coupling_interval", r.numerics.fluid_coupling_interval}}},
          {"output",
           {{"record_every_axial_strain", r.output.record_every_axial_strain},
            {"snapshot_axial_strains", r.output.snapshot_axial_strains}}}};
}

namespace {
// A number's bounds in JSON Schema words.
void bounds(json& node, const Range& r) {
  node[r.lo_open ? "exclusiveMinimum" : "minimum"] = r.lo;
  node[r.hi_open ? "exclusiveMaximum" : "maximum"] = r.hi;
}

json leaf_schema(const Field& f) {
  json node;
  switch (f.kind) {
    case Kind::number:
      node = {{"type", f.nullable ? json{"number", "null"} : json("number")}};
      bounds(node, f.range);
      break;
    case Kind::integer:
      node = {{"type", "integer"}, {"minimum", f.range.lo}, {"maximum", f.range.hi}};
      break;
    case Kind::seed:
      node = {{"type", "integer"}, {"minimum", 0}, {"maximum", std::numeric_limits<std::uint64_t>::max()}};
      break;
    case Kind::choice:
      node = {{"type", "string"}, {"enum", f.choices()}};
      break;
    case Kind::text:
      node = {{"type", "string"}, {"minLength", f.range.lo}, {"maxLength", f.range.hi}};
      break;
    case Kind::gradation: {
      json size = {{"type", "number"}}, percent = {{"type", "number"}};
      bounds(size, f.range);
      bounds(percent, closed(0, 100));
      node = {{"type", "array"},
              {"minItems", 2},
              {"items", {{"type", "array"}, {"prefixItems", {size, percent}}, {"minItems", 2}, {"maxItems", 2}}}};
      break;
    }
    case Kind::pressures: {
      json one = {{"type", "number"}};
      bounds(one, f.range);
      node = {{"oneOf", {one, {{"type", "array"}, {"minItems", 1}, {"uniqueItems", true}, {"items", one}}}}};
      break;
    }
    case Kind::strains: {
      json one = {{"type", "number"}};
      bounds(one, f.range);
      node = {{"type", "array"}, {"items", one}};
      break;
    }
    case Kind::object:
      node = {{"type", f.nullable ? json{"object", "null"} : json("object")},
              {"additionalProperties", false},
              {"properties", json::object()},
              {"x-order", json::array()}};
      break;
  }
  node["title"] = f.label;
  node["description"] = f.help;
  if (!f.unit.empty()) node["x-unit"] = f.unit;
  if (!f.shown_unit.empty()) node["x-shown"] = {{"unit", f.shown_unit}, {"scale", f.shown_scale}};
  if (!f.derived.empty()) node["x-default-from"] = f.derived;
  return node;
}
}  // namespace

json request_schema() {
  json root = {{"$schema", "https://json-schema.org/draft/2020-12/schema"},
               {"$id", "/api/schema"},
               {"title", "TestRequest"},
               {"description", "A triaxial test request (docs/request.md). Units are SI; x-shown gives the unit "
                               "people write (value x scale); x-order the fields' order on a lab sheet."},
               {"type", "object"},
               {"additionalProperties", false},
               {"properties", json::object()},
               {"x-order", json::array()}};
  // Defaults: the request {} resolved, except where they follow from other fields.
  json defaults = to_json(parse_request(json::object()).tests.at(0));
  const json with_fluid = to_json(
      parse_request({{"fluid", json::object()}, {"test", {{"drainage", "undrained"}, {"b_check", json::object()}}}})
          .tests.at(0));
  defaults["fluid"] = with_fluid["fluid"];
  defaults["test"]["b_check"] = with_fluid["test"]["b_check"];
  for (const Field& f : kFields) {
    json* parent = &root;
    const json* fallback = &defaults;
    std::string_view rest = f.path;
    for (auto dot = rest.find('.'); dot != std::string_view::npos; dot = rest.find('.')) {
      const std::string key(rest.substr(0, dot));
      parent = &(*parent)["properties"][key];
      fallback = fallback && fallback->is_object() && fallback->contains(key) ? &(*fallback)[key] : nullptr;
      rest.remove_prefix(dot + 1);
    }
    const std::string key(rest);
    json node = leaf_schema(f);
    if (f.derived.empty() && f.kind != Kind::object && fallback && fallback->is_object() && fallback->contains(key) &&
        !(*fallback)[key].is_null())
      node["default"] = (*fallback)[key];
    (*parent)["properties"][key] = std::move(node);
    (*parent)["x-order"].push_back(key);
  }
  return root;
}

json to_json(const std::vector<ValidationError>& errors) {
  json out = json::array();
  for (const auto& e : errors) out.push_back({{"path", e.path}, {"message", e.message}});
  return out;
}

}  // namespace vgl::lab
